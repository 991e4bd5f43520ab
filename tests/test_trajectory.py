"""Seeded rig trajectories, TUM / EuRoC files, and a synthetic IMU that integrates back."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from scenes import trajectory as tj
from scenes.errors import InputError

LO, HI = np.array([-3.0, -3.0, 0.0]), np.array([3.0, 3.0, 3.0])


def _exp(w):
    """Rotation matrices (n, 3, 3) of rotation vectors (n, 3) (Rodrigues)."""
    th = np.linalg.norm(w, axis=1)[:, None, None]
    K = np.zeros((len(w), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    K -= np.swapaxes(K, 1, 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        a = np.where(th > 0, np.sin(th) / th, 1.0)
        b = np.where(th > 0, (1 - np.cos(th)) / th**2, 0.5)
    return np.eye(3) + a * K + b * K @ K


def _integrate(imu, T0, v0, gyro, accel):
    """Strapdown integration (trapezoid on rates, exponential map on rotations)."""
    t = imu["t"]
    steps = _exp(0.5 * (gyro[:-1] + gyro[1:]) * np.diff(t)[:, None])
    R, p, v = T0[:3, :3].copy(), T0[:3, 3].copy(), v0.copy()
    Rs, ps = [R], [p]
    for k in range(len(t) - 1):
        dt = t[k + 1] - t[k]
        Rn = R @ steps[k]
        a0 = R @ accel[k] + tj.GRAVITY
        a1 = Rn @ accel[k + 1] + tj.GRAVITY
        p = p + v * dt + (a0 / 3 + a1 / 6) * dt * dt
        v = v + 0.5 * (a0 + a1) * dt
        R = Rn
        Rs.append(R)
        ps.append(p)
    return np.array(Rs), np.array(ps)


def _angle(Ra, Rb):
    return np.linalg.norm(Rotation.from_matrix(np.swapaxes(Ra, 1, 2) @ Rb).as_rotvec(), axis=1)


@pytest.mark.parametrize("kind", tj.KINDS)
def test_trajectory_is_seeded_smooth_and_inside(kind):
    a = tj.Trajectory(kind, 6.0, LO, HI, seed=4)
    b = tj.Trajectory(kind, 6.0, LO, HI, seed=4)
    t = np.linspace(0, 6.0, 301)
    assert np.array_equal(a.poses(t), b.poses(t))
    assert not np.allclose(a.poses(t), tj.Trajectory(kind, 6.0, LO, HI, seed=5).poses(t))
    P = a.poses(t)[:, :3, 3]
    assert np.all(P >= LO) and np.all(P <= HI)
    assert np.allclose(a.poses([0.0])[0][:3, :3], np.eye(3))  # starts with the world's axes
    # the derivatives are the trajectory's own (central differences agree)
    h = 1e-5
    fd = (a.position(t[1:-1] + h) - a.position(t[1:-1] - h)) / (2 * h)
    assert np.max(np.abs(fd - a.velocity(t[1:-1]))) < 1e-5
    R0, R1 = a.poses(t[1:-1])[:, :3, :3], a.poses(t[1:-1] + h)[:, :3, :3]
    w = Rotation.from_matrix(np.swapaxes(R0, 1, 2) @ R1).as_rotvec() / h
    assert np.max(np.abs(w - a.angular_rate(t[1:-1]))) < 1e-3
    if kind == "robot":
        eul = Rotation.from_matrix(a.poses(t)[:, :3, :3]).as_euler("ZYX")
        assert np.max(np.abs(eul[:, 1:])) < 1e-9 and np.ptp(P[:, 2]) < 1e-9


def test_noiseless_imu_integrates_back_to_the_trajectory():
    tr = tj.Trajectory("walk", 8.0, LO, HI, seed=2)
    err = {}
    for rate in (200.0, 400.0):
        imu = tr.imu(tj.ImuNoise(0.0, 0.0, 0.0, 0.0, rate), seed=0)
        T = tr.poses(imu["t"])
        Rs, ps = _integrate(imu, T[0], tr.velocity([0.0])[0], imu["gyro"], imu["accel"])
        err[rate] = (
            np.max(_angle(Rs, T[:, :3, :3])),
            np.max(np.linalg.norm(ps - T[:, :3, 3], axis=1)),
        )
    assert err[200.0][0] < 2e-4 and err[200.0][1] < 5e-3  # rad, m over 8 s at 200 Hz
    # what is left is the integrator's own second-order error: it falls ~4x when dt halves
    assert err[400.0][0] < err[200.0][0] / 3 and err[400.0][1] < err[200.0][1] / 3


def test_noisy_gyro_drifts_as_its_stated_noise_says():
    tr = tj.Trajectory("handheld", 6.0, LO, HI, seed=3)
    noise = tj.ImuNoise(gyroscope_random_walk=0.0, accelerometer_random_walk=0.0)
    errs = []
    for s in range(12):
        imu = tr.imu(noise, seed=s)
        T = tr.poses(imu["t"])
        Rs, _ = _integrate(imu, T[0], tr.velocity([0.0])[0], imu["gyro"] - imu["b_g"], imu["f"])
        errs.append(_angle(Rs[-1:], T[-1:, :3, :3])[0])
    # angle random walk: each axis ~ sigma_g sqrt(T); the norm's rms ~ sqrt(3) of that
    want = noise.gyroscope_noise_density * math.sqrt(6.0) * math.sqrt(3)
    rms = float(np.sqrt(np.mean(np.square(errs))))
    assert 0.5 * want < rms < 2.0 * want


def test_tum_and_euroc_files_hold_the_poses():
    tr = tj.Trajectory("robot", 3.0, LO, HI, seed=1)
    t = np.arange(0, 3.0, 0.1)
    T = tr.poses(t)
    rows = np.loadtxt(tj.tum_text(t, T).splitlines(), comments="#")
    assert rows.shape == (len(t), 8)
    R = Rotation.from_quat(rows[:, 4:8]).as_matrix()  # TUM: qx qy qz qw
    assert np.allclose(R, T[:, :3, :3], atol=1e-8) and np.allclose(rows[:, 1:4], T[:, :3, 3])
    imu = tr.imu(tj.ImuNoise(), seed=7)
    gt = tj.euroc_groundtruth_csv(
        t, T, tr.velocity(t), np.zeros((len(t), 3)), np.zeros((len(t), 3))
    )
    g = np.loadtxt(gt.splitlines(), delimiter=",", comments="#")
    assert np.array_equal(g[:, 0].astype(np.int64), np.rint(t * 1e9).astype(np.int64))
    Rq = Rotation.from_quat(g[:, [5, 6, 7, 4]]).as_matrix()  # EuRoC: w x y z
    assert np.allclose(Rq, T[:, :3, :3], atol=1e-8)
    im = np.loadtxt(tj.euroc_imu_csv(imu["t"], imu["gyro"], imu["accel"]).splitlines(),
                    delimiter=",", comments="#")  # fmt: skip
    assert im.shape == (len(imu["t"]), 7) and np.allclose(im[:, 1:4], imu["gyro"], atol=1e-8)
    assert "gyroscope_noise_density: 0.00017" in tj.ImuNoise().kalibr_yaml()


def test_bad_trajectories_are_refused():
    with pytest.raises(InputError):
        tj.Trajectory("fly", 3.0, LO, HI, seed=0)
    with pytest.raises(InputError):
        tj.Trajectory("walk", 0.1, LO, HI, seed=0)
    with pytest.raises(InputError):
        tj.Trajectory("walk", 3.0, LO, LO + 0.1, seed=0)
    with pytest.raises(InputError):
        tj.ImuNoise(update_rate=0.0)

import math

import numpy as np
import pytest

from optimize.error_model import CameraArrays, point_errors, worst_error
from scenes.camera import OmniCamera, cam2world_from_axis
from tests.tolerances import TOL


def two_cameras(
    eps=(2.0, 2.3),
    fov=60,
    size=600,
    pos=((-1.0, -0.2, 0.3), (1.2, -0.1, 0.0)),
    axes=((0.3, 1.0, 0.05), (-0.35, 1.0, -0.1)),
):
    cams = [OmniCamera.from_fov(e, fov, size) for e in eps]
    T = np.stack([cam2world_from_axis(p, a) for p, a in zip(pos, axes, strict=True)])
    arr = CameraArrays.from_cameras(cams, T)
    return cams, T, arr.take(0), arr.take(1)


def points_in_both(rng, cams, T, n):
    P = rng.uniform([-3, 0.2, -2], [3, 4, 2], size=(4 * n, 3))
    keep = np.ones(len(P), bool)
    for cam, Ti in zip(cams, T, strict=True):
        keep &= cam.in_view((P - Ti[:3, 3]) @ Ti[:3, :3])
    return P[keep][:n]


def test_theorem2_is_the_first_order_propagation_of_eq12(rng):
    """E(P) = max over sign choices of |dT| with d(theta_i) = +-sqrt(dA / R_i) (eqs. 13, 19).

    Built independently of error_model: the triangulation Jacobian of eq. (12) in the plane of
    the two cameras and P, the angular errors from eq. (10) via the camera's own resolution.
    """
    cams, T, c1, c2 = two_cameras()
    P = points_in_both(rng, cams, T, 200)
    E = point_errors(P, c1, c2)
    O1, O2 = T[0, :3, 3], T[1, :3, 3]
    for k in range(len(P)):
        # plane frame: X along the baseline, Y toward P, origin at the baseline's middle
        ex = (O2 - O1) / np.linalg.norm(O2 - O1)
        mid = 0.5 * (O1 + O2)
        w = P[k] - mid - np.dot(P[k] - mid, ex) * ex
        ey = w / np.linalg.norm(w)
        D = 0.5 * np.linalg.norm(O2 - O1)
        px, py = np.dot(P[k] - mid, ex), np.dot(P[k] - mid, ey)
        th1, th2 = math.atan2(py, px + D), math.atan2(py, px - D)
        s = math.sin(th2 - th1)
        J = (2 * D / s**2) * np.array(
            [
                [math.sin(th2) * math.cos(th2), -math.sin(th1) * math.cos(th1)],
                [math.sin(th2) ** 2, -(math.sin(th1) ** 2)],
            ]
        )
        dth = []
        for cam, Ti in zip(cams, T, strict=True):
            d = P[k] - Ti[:3, 3]
            phi = math.acos(np.dot(d, Ti[:3, 2]) / np.linalg.norm(d))
            dth.append(1.0 / math.sqrt(cam.resolution(phi)))
        worst = max(
            np.linalg.norm(J @ (dth[0] * s1, dth[1] * s2)) for s1 in (1, -1) for s2 in (1, -1)
        )
        assert E[k] == pytest.approx(worst, rel=TOL["first_order_rel"])


def test_theorem2_predicts_real_triangulation_of_turned_rays(rng):
    """Turn each ray by d(theta) = eps*sqrt(1/R) in the epipolar plane, intersect: |P_e - P|."""
    cams, T, c1, c2 = two_cameras()
    P = points_in_both(rng, cams, T, 100)
    E = point_errors(P, c1, c2)
    O1, O2 = T[0, :3, 3], T[1, :3, 3]
    h = 1e-5
    for k in range(len(P)):
        n = np.cross(O2 - O1, P[k] - O1)
        n /= np.linalg.norm(n)
        worst = 0.0
        for s1 in (1, -1):
            for s2 in (1, -1):
                rays = []
                for cam, Ti, s in ((cams[0], T[0], s1), (cams[1], T[1], s2)):
                    d = P[k] - Ti[:3, 3]
                    d /= np.linalg.norm(d)
                    phi = math.acos(np.dot(d, Ti[:3, 2]))
                    a = s * h / math.sqrt(cam.resolution(phi))
                    rays.append(d * math.cos(a) + np.cross(n, d) * math.sin(a))
                # exact intersection in the plane: O1 + t1 r1 = O2 + t2 r2
                A = np.stack([rays[0], -rays[1]], 1)
                t, *_ = np.linalg.lstsq(A, O2 - O1, rcond=None)
                Pe = O1 + t[0] * rays[0]
                worst = max(worst, np.linalg.norm(Pe - P[k]) / h)
        assert E[k] == pytest.approx(worst, rel=TOL["linearization_rel"])


def test_degenerate_points_are_inf_never_nan():
    _cams, _T, c1, c2 = two_cameras(pos=((-1, 0, 0), (1, 0, 0)), axes=((0, 1, 0), (0, 1, 0)))
    P = np.array(
        [
            [0.0, 0.0, 0.0],  # on the baseline, between the cameras
            [3.0, 0.0, 0.0],  # on the baseline's line, outside
            [-1.0, 0.0, 0.0],  # at a camera centre
            [0.0, -5.0, 0.0],  # behind both cameras: outside the view
            [0.0, 2.0, 0.0],  # a good point
        ]
    )
    E = point_errors(P, c1, c2)
    assert not np.isnan(E).any()
    assert np.isinf(E[:4]).all()
    assert np.isfinite(E[4]) and E[4] > 0


def test_coincident_cameras_give_inf():
    _cams, _T, c1, c2 = two_cameras(pos=((0, 0, 0), (0, 0, 0)))
    E = point_errors(np.array([[0.0, 2.0, 0.0], [1.0, 3.0, 0.5]]), c1, c2)
    assert np.isinf(E).all()


def test_vectorized_over_candidates_equals_one_at_a_time(rng):
    k = 40
    pos1 = rng.uniform([-3, -1, 0], [-0.5, 0, 1], (k, 3))
    pos2 = rng.uniform([0.5, -1, 0], [3, 0, 1], (k, 3))
    ax1 = np.column_stack([rng.uniform(0, 0.5, k), np.ones(k), rng.uniform(-0.1, 0.1, k)])
    ax2 = np.column_stack([rng.uniform(-0.5, 0, k), np.ones(k), rng.uniform(-0.1, 0.1, k)])
    ax1 /= np.linalg.norm(ax1, axis=1, keepdims=True)
    ax2 /= np.linalg.norm(ax2, axis=1, keepdims=True)
    eps = rng.uniform(1.6, 3.0, k)
    f = np.full(k, 519.6)
    phim = np.full(k, 1.4)
    c1 = CameraArrays(pos1, ax1, eps, f, phim)
    c2 = CameraArrays(pos2, ax2, eps[::-1].copy(), f, phim)
    P = rng.uniform([-2, 0.5, -1], [2, 3, 1], (60, 3))
    E = point_errors(P, c1, c2)
    assert E.shape == (k, 60)
    for i in range(k):
        np.testing.assert_array_equal(E[i], point_errors(P, c1.take(i), c2.take(i)))
    np.testing.assert_array_equal(worst_error(P, c1, c2), E.max(axis=1))


def test_error_scales_with_sqrt_dA_and_inverse_focal_length(rng):
    cams, T, c1, c2 = two_cameras()
    P = points_in_both(rng, cams, T, 50)
    E = point_errors(P, c1, c2)
    np.testing.assert_allclose(point_errors(P, c1, c2, dA=4.0), 2 * E, rtol=1e-14)
    _cams2, _T2, d1, d2 = two_cameras(size=1200)  # double the pixels: f doubles
    np.testing.assert_allclose(point_errors(P, d1, d2), E / 2, rtol=1e-12)


# ------------------------------------------------------------------ compiled kernel (issue 9)
def _random_rigs(rng, k):
    pos1 = rng.uniform([-3, -1, 0], [-0.5, 0, 1], (k, 3))
    pos2 = rng.uniform([0.5, -1, 0], [3, 0, 1], (k, 3))
    ax = rng.normal(0, 0.4, (2, k, 3)) + np.array([0.0, 1.0, 0.0])
    ax /= np.linalg.norm(ax, axis=2, keepdims=True)
    eps = rng.uniform(1.2, 4.0, (2, k))
    f = rng.uniform(300, 900, (2, k))
    phim = rng.uniform(0.8, 1.6, (2, k))
    return (
        CameraArrays(pos1, ax[0], eps[0], f[0], phim[0]),
        CameraArrays(pos2, ax[1], eps[1], f[1], phim[1]),
    )


def _points_with_degenerate_cases(rng, c1, c2):
    P = rng.uniform([-4, -2, -2], [4, 5, 2], (400, 3))
    k = 0
    O1, O2 = c1.position[k], c2.position[k]
    special = [
        O1,  # at camera 1's centre
        O2,
        0.5 * (O1 + O2),  # on the baseline
        O1 + 2.0 * (O2 - O1),  # on the baseline's line, outside
        O1 - 3.0 * c1.axis[k],  # behind camera 1
    ]
    return np.concatenate([P, special])


def test_compiled_kernel_equals_numpy_reference(rng):
    from optimize import kernels
    from optimize.error_model import point_errors_numpy

    assert kernels.get("point_errors") is not None, "numba kernel not available"
    c1, c2 = _random_rigs(rng, 30)
    P = _points_with_degenerate_cases(rng, c1, c2)
    E = point_errors(P, c1, c2, dA=2.5)
    E0 = point_errors_numpy(P, c1, c2, dA=2.5)
    assert E.shape == E0.shape == (30, len(P))
    assert not np.isnan(E).any()
    fin = np.isfinite(E0)
    assert 0.05 < fin.mean() < 0.95  # both in-view and out-of-view points are exercised
    np.testing.assert_array_equal(np.isfinite(E), fin)
    assert np.isinf(E[0, -5:]).all()  # the degenerate points of rig 0
    np.testing.assert_allclose(E[fin], E0[fin], rtol=TOL["kernel_rel"], atol=0)


def test_compiled_kernel_broadcasts_like_numpy(rng):
    from optimize.error_model import point_errors_numpy

    c1, c2 = _random_rigs(rng, 6)
    one = c2.take(2)  # () leading shape against (6,)
    P = rng.uniform([-2, 0.5, -1], [2, 3, 1], (50, 3))
    scalar_f = CameraArrays(c1.position, c1.axis, c1.eps, 519.6, c1.phi_max)
    for a, b in ((c1, one), (one, c1), (scalar_f, c2), (one, one)):
        E, E0 = point_errors(P, a, b), point_errors_numpy(P, a, b)
        assert E.shape == E0.shape
        fin = np.isfinite(E0)
        np.testing.assert_array_equal(np.isfinite(E), fin)
        np.testing.assert_allclose(E[fin], E0[fin], rtol=TOL["kernel_rel"], atol=0)
    assert point_errors(np.zeros((0, 3)), c1, c2).shape == (6, 0)


def test_numpy_fallback_when_kernels_are_disabled(rng, monkeypatch):
    from optimize.error_model import point_errors_numpy

    cams, T, c1, c2 = two_cameras()
    P = points_in_both(rng, cams, T, 40)
    monkeypatch.setenv("OMNISTEREO_NO_JIT", "1")
    np.testing.assert_array_equal(point_errors(P, c1, c2), point_errors_numpy(P, c1, c2))


# ------------------------------------------------------------------ calibrated cameras
def test_calibrated_cameras_take_resolution_from_their_jacobian(rng):
    """A designed camera written as a Mei camera (as_mei) gives the same E through the
    general path (resolution_dir, the model's own view test) as through eq. (10)."""
    cams, T, c1, c2 = two_cameras()
    P = points_in_both(rng, cams, T, 300)
    P = np.concatenate([P, [[0.0, -5.0, 0.0], T[0, :3, 3]]])  # behind both; a camera centre
    E = point_errors(P, c1, c2)
    mei = CameraArrays.from_cameras([c.as_mei() for c in cams], T)
    assert mei.models is not None
    E_mei = point_errors(P, mei.take(0), mei.take(1))
    assert not np.isnan(E_mei).any() and np.isinf(E_mei[-2:]).all()
    np.testing.assert_allclose(E_mei[:-2], E[:-2], rtol=TOL["resolution_dir_rel"])
    mixed = CameraArrays.from_cameras([cams[0], cams[1].as_mei()], T)
    np.testing.assert_allclose(
        point_errors(P[:-2], mixed.take(0), mixed.take(1)), E[:-2], rtol=TOL["resolution_dir_rel"]
    )


def test_calibrated_camera_with_distortion(rng):
    from dataclasses import replace

    cams, T, c1, c2 = two_cameras()
    P = points_in_both(rng, cams, T, 300)
    m0 = [c.as_mei() for c in cams]
    m1 = [replace(m, k1=-0.08, k2=0.01, p1=1e-3, mask=None, width=700, height=700) for m in m0]
    a = CameraArrays.from_cameras(m1, T)
    E1 = point_errors(P, a.take(0), a.take(1))
    E0 = point_errors(P, c1, c2)
    seen = np.isfinite(E1)
    assert not np.isnan(E1).any() and seen.mean() > 0.5
    assert np.abs(E1[seen] / E0[seen] - 1).max() > 1e-3  # distortion changes the resolution
    big = [replace(m, fx=2 * m.fx, fy=2 * m.fy, cx=2 * m.cx, cy=2 * m.cy, width=1400,
                   height=1400) for m in m1]  # fmt: skip
    b = CameraArrays.from_cameras(big, T)
    E2 = point_errors(P, b.take(0), b.take(1))
    np.testing.assert_array_equal(np.isfinite(E2), seen)
    np.testing.assert_allclose(E2[seen], E1[seen] / 2, rtol=1e-12)  # twice the pixels


def test_small_work_does_not_load_the_kernels():
    """A fresh process that computes E for one rig on a few points stays in numpy (loading
    numba costs more than it saves)."""
    import subprocess
    import sys

    code = (
        "import sys, numpy as np\n"
        "from optimize.error_model import CameraArrays, point_errors\n"
        "c = CameraArrays(np.array([-1.0, 0, 0]), np.array([0, 1.0, 0]), 2.0, 500.0, 1.4)\n"
        "d = CameraArrays(np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), 2.0, 500.0, 1.4)\n"
        "point_errors(np.random.default_rng(0).uniform(-1, 3, (1000, 3)), c, d)\n"
        "print('numba' in sys.modules)\n"
    )
    env = {k: v for k, v in __import__("os").environ.items() if not k.startswith("OMNISTEREO")}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    )
    assert out.stdout.split()[-1] == "False"

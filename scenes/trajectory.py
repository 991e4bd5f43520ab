r"""A rig moving through a room: seeded smooth trajectories, their poses in the TUM and EuRoC
formats, and a synthetic IMU consistent with them.

Convention
----------
The **body** frame is the rig's: at ``t = 0`` it has the world's axes and its origin at the
mean of the rig's camera positions; cameras are rigidly attached, so camera ``k`` at time
``t`` is ``T_world_body(t) @ T_body_cam_k`` with ``T_body_cam_k`` from the rig at rest. The
IMU sits at the body origin with the body's axes. ``R(t)`` (body -> world) and ``p(t)``
(body origin, world, metres) are C2 cubic splines through seeded keyframes (positions:
``scipy.interpolate.CubicSpline``; rotations: ``scipy.spatial.transform.RotationSpline``,
whose first derivative is the body-frame angular rate), so velocity, acceleration and angular
rate are exact derivatives, not finite differences.

IMU (Kalibr's ``imu.yaml`` noise model, continuous-time densities)::

    gyro  = omega_body(t)                        + b_g(t) + n_g,  n_g ~ N(0, sg^2 * rate)
    accel = R(t)^T (a_world(t) - g_world)        + b_a(t) + n_a,  n_a ~ N(0, sa^2 * rate)
    b(t+dt) = b(t) + sb * sqrt(dt) * N(0, 1)     (bias random walk), g_world = (0, 0, -9.81)

Motion kinds: ``walk`` (a person carrying the rig at ~1.2 m/s, keyframes every 0.5 s, a 2 Hz
2 cm step bob added in closed form, the heading following the path, ~1.5 degrees of sway),
``handheld`` (a slow 0.15 m/s drift with keyframes every 0.1 s carrying ~1 degree and ~1 cm of
hand jitter, so the jitter reaches ~5 Hz), ``robot`` (planar at a constant height, yaw
following the path, no roll or pitch).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scenes.errors import InputError

GRAVITY = np.array([0.0, 0.0, -9.81])
KINDS = ("walk", "handheld", "robot")
MAX_DURATION_S = 3600.0


@dataclass(frozen=True)
class ImuNoise:
    """Kalibr's IMU noise parameters (continuous-time densities) and rate."""

    gyroscope_noise_density: float = 1.7e-4  # rad / s / sqrt(Hz)
    gyroscope_random_walk: float = 1.9e-5  # rad / s^2 / sqrt(Hz)
    accelerometer_noise_density: float = 2.0e-3  # m / s^2 / sqrt(Hz)
    accelerometer_random_walk: float = 3.0e-3  # m / s^3 / sqrt(Hz)
    update_rate: float = 200.0  # Hz

    def __post_init__(self):
        for k, v in self.__dict__.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(f"IMU {k} must be a finite number, got {v!r}")
            if v < 0 or (k == "update_rate" and not 1.0 <= v <= 10_000.0):
                raise InputError(f"IMU {k} out of range: {v!r}")

    def kalibr_yaml(self, topic: str = "/imu0") -> str:
        keys = (
            "accelerometer_noise_density",
            "accelerometer_random_walk",
            "gyroscope_noise_density",
            "gyroscope_random_walk",
        )
        lines = [f"rostopic: {topic}", f"update_rate: {self.update_rate!r}"]
        lines += [f"{k}: {getattr(self, k)!r}" for k in keys]
        return "\n".join(lines) + "\n"


class Trajectory:
    """A seeded smooth body trajectory (see the module docstring)."""

    def __init__(self, kind: str, duration: float, lo, hi, seed: int, start=None):
        from scipy.interpolate import CubicSpline
        from scipy.spatial.transform import Rotation, RotationSpline

        if kind not in KINDS:
            raise InputError(f"trajectory kind must be one of {', '.join(KINDS)}, got {kind!r}")
        if not (isinstance(duration, (int, float)) and 0.5 <= duration <= MAX_DURATION_S):
            raise InputError(f"trajectory duration must be in [0.5, {MAX_DURATION_S:g}] s")
        lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
        if lo.shape != (3,) or hi.shape != (3,) or np.any(hi - lo < 0.4):
            raise InputError("the trajectory's box must be at least 0.4 m on every side")
        rng = np.random.default_rng(seed)
        step = {"walk": 0.5, "handheld": 0.1, "robot": 0.75}[kind]
        n = max(4, math.ceil(duration / step) + 1)
        t = np.linspace(0.0, duration, n)
        p0 = (lo + hi) / 2 if start is None else np.asarray(start, dtype=float)
        speed = {"walk": 1.2, "handheld": 0.15, "robot": 0.6}[kind]
        heading = rng.uniform(-math.pi, math.pi)
        P = [p0]
        yaw = [heading]
        turn = {"walk": 0.5, "handheld": 1.0, "robot": 0.3}[kind] * math.sqrt(step)  # rad
        for _ in range(n - 1):
            heading += rng.normal(0.0, turn)
            d = speed * step * np.array([math.cos(heading), math.sin(heading), 0.0])
            q = P[-1] + d
            for ax in (0, 1):  # turn back at the walls
                if not lo[ax] + 0.2 <= q[ax] <= hi[ax] - 0.2:
                    d[ax] = -d[ax]
                    heading = math.atan2(d[1], d[0])
            q = np.clip(P[-1] + d, lo + 0.2, hi - 0.2)
            P.append(q)
            yaw.append(heading)
        P = np.array(P)
        yaw = np.unwrap(np.array(yaw))
        P[:, 2] = p0[2]
        if kind == "handheld":
            P[1:] += rng.normal(0.0, 0.01, (n - 1, 3))
        P[:, 2] = np.clip(P[:, 2], lo[2] + 0.05, hi[2] - 0.05)
        # the step bob, in closed form (keyframes every 0.5 s cannot carry 2 Hz)
        self._bob = (0.02, 2.0, rng.uniform(0, 2 * math.pi)) if kind == "walk" else (0.0, 0.0, 0.0)
        if kind == "handheld":  # the hand turns slowly, whatever way it drifts
            yaw = np.cumsum(rng.normal(0.0, 0.1 * math.sqrt(step), n))
            yaw += rng.normal(0.0, math.radians(1.0), n)
        yaw = yaw - yaw[0]  # the body starts with the world's axes
        rp = np.zeros((n, 2))
        if kind == "walk":
            rp = rng.normal(0.0, math.radians(1.5), (n, 2))
        elif kind == "handheld":
            rp = rng.normal(0.0, math.radians(1.0), (n, 2))
        rp[0] = 0.0
        rot = Rotation.from_euler("ZYX", np.column_stack([yaw, rp]), degrees=False)
        self.kind, self.duration, self.seed = kind, float(duration), int(seed)
        self._p = CubicSpline(t, P, bc_type="clamped")  # starts and ends at rest
        self._r = RotationSpline(t, rot)

    # ---- poses and derivatives (vectorized over times)
    def position(self, times, order: int = 0) -> np.ndarray:
        """Body origin (n, 3) in the world, or its ``order``-th time derivative."""
        ts = np.atleast_1d(np.asarray(times, dtype=float))
        p = self._p(ts, order)
        A, f, ph = self._bob
        if A:  # d^k/dt^k of A sin(w t + ph) = A w^k sin(w t + ph + k pi/2)
            w = 2 * math.pi * f
            bob = A * w**order * np.sin(w * ts + ph + order * math.pi / 2)
            p[:, 2] += bob - (A * math.sin(ph) if order == 0 else 0.0)  # z(0) stays the start
        return p

    def poses(self, times) -> np.ndarray:
        """Body -> world (n, 4, 4) at ``times`` (s)."""
        ts = np.atleast_1d(np.asarray(times, dtype=float))
        T = np.tile(np.eye(4), (len(ts), 1, 1))
        T[:, :3, :3] = self._r(ts).as_matrix()
        T[:, :3, 3] = self.position(ts)
        return T

    def velocity(self, times) -> np.ndarray:
        return self.position(times, 1)

    def acceleration(self, times) -> np.ndarray:
        return self.position(times, 2)

    def angular_rate(self, times) -> np.ndarray:
        """Body-frame angular rate (n, 3), rad/s."""
        return np.atleast_2d(self._r(np.atleast_1d(times), 1))

    # ---- IMU
    def imu(self, noise: ImuNoise, seed: int, duration: float | None = None) -> dict:
        """Synthetic IMU samples at ``noise.update_rate``: ``t`` (n,), ``gyro``, ``accel``
        (n, 3) as measured, and the truth ``omega``, ``f`` (specific force), ``b_g``, ``b_a``."""
        rate = noise.update_rate
        T = self.duration if duration is None else float(duration)
        t = np.arange(math.floor(T * rate) + 1) / rate
        R = self._r(t).as_matrix()
        omega = self.angular_rate(t)
        f = np.einsum("nji,nj->ni", R, self.acceleration(t) - GRAVITY)
        rng = np.random.default_rng(seed)
        dt = 1.0 / rate

        def walk(sb):
            steps = sb * math.sqrt(dt) * rng.standard_normal((len(t), 3))
            steps[0] = 0.0
            return np.cumsum(steps, axis=0)

        b_g = walk(noise.gyroscope_random_walk)
        b_a = walk(noise.accelerometer_random_walk)
        n_g = noise.gyroscope_noise_density * math.sqrt(rate) * rng.standard_normal((len(t), 3))
        n_a = noise.accelerometer_noise_density * math.sqrt(rate) * rng.standard_normal((len(t), 3))
        return {
            "t": t,
            "gyro": omega + b_g + n_g,
            "accel": f + b_a + n_a,
            "omega": omega,
            "f": f,
            "b_g": b_g,
            "b_a": b_a,
        }


# --------------------------------------------------------------------------- file formats
def _quat_xyzw(R) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(R).as_quat()  # x, y, z, w
    return np.where(q[:, 3:4] < 0, -q, q)


def tum_text(times, poses) -> str:
    """TUM RGB-D trajectory: ``timestamp tx ty tz qx qy qz qw`` per line (seconds, metres,
    the pose of the frame in the world: frame -> world)."""
    poses = np.asarray(poses, dtype=float)
    q = _quat_xyzw(poses[:, :3, :3])
    rows = np.column_stack([np.asarray(times, dtype=float), poses[:, :3, 3], q])
    body = "\n".join(" ".join(f"{v:.9f}" for v in r) for r in rows)
    return "# timestamp tx ty tz qx qy qz qw\n" + body + "\n"


def _ns(times) -> np.ndarray:
    return np.rint(np.asarray(times, dtype=float) * 1e9).astype(np.int64)


def euroc_groundtruth_csv(times, poses, velocities, b_g, b_a) -> str:
    """EuRoC ``state_groundtruth_estimate0/data.csv`` (ns timestamps; p, q (w, x, y, z), v,
    gyro and accelerometer biases)."""
    poses = np.asarray(poses, dtype=float)
    q = _quat_xyzw(poses[:, :3, :3])[:, [3, 0, 1, 2]]
    head = (
        "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], "
        "q_RS_z [], v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], "
        "b_w_RS_S_x [rad s^-1], b_w_RS_S_y [rad s^-1], b_w_RS_S_z [rad s^-1], "
        "b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], b_a_RS_S_z [m s^-2]"
    )
    vals = np.column_stack([poses[:, :3, 3], q, velocities, b_g, b_a])
    lines = [
        f"{ts}," + ",".join(f"{v:.9f}" for v in row)
        for ts, row in zip(_ns(times), vals, strict=True)
    ]
    return head + "\n" + "\n".join(lines) + "\n"


def euroc_imu_csv(times, gyro, accel) -> str:
    """EuRoC ``imu0/data.csv``: ns timestamp, angular rate (rad/s), acceleration (m/s^2)."""
    head = (
        "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
        "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]"
    )
    vals = np.column_stack([gyro, accel])
    lines = [
        f"{ts}," + ",".join(f"{v:.9f}" for v in row)
        for ts, row in zip(_ns(times), vals, strict=True)
    ]
    return head + "\n" + "\n".join(lines) + "\n"

"""E(P) of Theorem 2 on 100,000 points against TR by finite differences and a Python loop.

Baselines: the TR covariance measure with the paper's finite differences (forward, 1e-10 px,
through project -> unproject -> mid-point, vectorized numpy), TR with the analytic Jacobian,
and E itself written as a per-point Python loop.

Prints times and their ratio, measured in this one run (machines here are shared and noisy:
compare ratios, not seconds).

    python benchmarks/bench_error_model.py
"""

from __future__ import annotations

import math
import time

import numpy as np

from optimize.covariance import covariance, covariance_fd, measures
from optimize.error_model import CameraArrays, point_errors
from scenes.camera import OmniCamera, cam2world_from_axis


def table2_rig():
    """Sec. VII.B.2: cameras at (+-0.7, -0.1, 0), 60 deg pinholes, 600 px, facing +Y."""
    cams, Ts = [], []
    P = table2_points(4)
    for x in (-0.7, 0.7):
        T = cam2world_from_axis([x, -0.1, 0.0], [0.0, 1.0, 0.0])
        phi = np.arccos(((P - T[:3, 3]) @ T[:3, 2]) / np.linalg.norm(P - T[:3, 3], axis=1)).max()
        cams.append(OmniCamera.designed(float(phi) + 1e-9, 60.0, 600))
        Ts.append(T)
    arr = CameraArrays.from_cameras(cams, np.stack(Ts))
    return cams, np.stack(Ts), arr.take(0), arr.take(1)


def table2_points(n_side: int = 317) -> np.ndarray:
    """The measurement square (-1, 0, -1)-(1, 0, 1), n_side^2 points (317^2 ~ 100,000)."""
    g = np.linspace(-1.0, 1.0, n_side)
    X, Z = np.meshgrid(g, g, indexing="xy")
    return np.stack([X.ravel(), np.zeros(X.size), Z.ravel()], -1)


def naive_E(P, c1: CameraArrays, c2: CameraArrays):
    """Theorem 2 point by point in plain Python (the baseline, not used anywhere else)."""
    out = []
    for p in P.tolist():
        G = []
        d = []
        for c in (c1, c2):
            v = [p[i] - float(c.position[i]) for i in range(3)]
            r = math.sqrt(sum(x * x for x in v))
            u = [x / r for x in v]
            phi = math.acos(max(-1.0, min(1.0, sum(u[i] * float(c.axis[i]) for i in range(3)))))
            e, f = float(c.eps), float(c.f)
            R = (e * e - 1) ** 2 * (e * e + 2 * e * math.cos(phi) + 1)
            R /= (2 * e + (e * e + 1) * math.cos(phi)) ** 3
            G.append(r / math.sqrt(R * f * f))
            d.append(u)
        cb = sum(d[0][i] * d[1][i] for i in range(3))
        sb = math.sqrt(max(0.0, 1 - cb * cb))
        out.append(math.sqrt(G[0] ** 2 + 2 * G[0] * G[1] * abs(cb) + G[1] ** 2) / sb)
    return np.array(out)


def best_of(fn, repeat=5):
    best = math.inf
    for _ in range(repeat):
        t = time.perf_counter()
        res = fn()
        best = min(best, time.perf_counter() - t)
    return best, res


def main():
    _, _, c1, c2 = table2_rig()
    P = table2_points()
    t_vec, E = best_of(lambda: point_errors(P, c1, c2))
    t_loop, E_loop = best_of(lambda: naive_E(P, c1, c2), repeat=1)
    assert np.allclose(E, E_loop, rtol=1e-9), "naive loop disagrees with the model"
    cams, T, _, _ = table2_rig()
    t_fd, _ = best_of(lambda: covariance_fd(P, cams, T), repeat=2)
    t_an, _ = best_of(lambda: measures(*covariance(P, c1, c2))["trace"], repeat=2)
    n = len(P)
    print(f"E on {n} points (numpy):                   {1e3 * t_vec:8.2f} ms")
    print(
        f"TR, finite differences h=1e-10 (numpy):    {1e3 * t_fd:8.2f} ms  "
        f"ratio {t_fd / t_vec:6.1f}x   (paper: 273.97 / 8.56 = 32.0x)"
    )
    print(
        f"TR, analytic Jacobian (numpy):             {1e3 * t_an:8.2f} ms  "
        f"ratio {t_an / t_vec:6.1f}x"
    )
    print(
        f"E as a per-point Python loop:              {1e3 * t_loop:8.1f} ms  "
        f"ratio {t_loop / t_vec:6.1f}x"
    )


if __name__ == "__main__":
    main()

"""E(P) of Theorem 2 on 100,000 points: compiled kernels against numpy and against TR.

Timed in this one run (machines here are shared and noisy: compare ratios, not seconds):

* E with the numba kernel (the one :mod:`optimize.kernels` uses), warm; and the cost of a
  fresh process's first call, cold (empty compile cache) and warm (cache on disk) -- what
  ``kernels.LOAD_SECONDS`` stands for (below it, a process that has not loaded the kernels
  uses numpy);
* E in numpy (the reference the kernel is tested against);
* E with Dr.Jit's LLVM backend (the other candidate; camera values opaque so a new camera
  reuses the kernel), including the numpy -> drjit -> numpy transfers a caller pays;
* the TR covariance measure with the paper's finite differences (forward, 1e-10 px, through
  project -> unproject -> mid-point, vectorized numpy), TR with the analytic Jacobian, and E
  as a per-point Python loop.

    python benchmarks/bench_error_model.py
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from optimize.covariance import covariance, covariance_fd, measures
from optimize.error_model import CameraArrays, point_errors, point_errors_numpy
from scenes.camera import OmniCamera, cam2world_from_axis

ROOT = Path(__file__).resolve().parents[1]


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


def drjit_E(P, c1: CameraArrays, c2: CameraArrays, dA: float = 1.0, tol: float = 1e-12):
    """E with Dr.Jit's LLVM backend (the candidate not chosen), numpy in, numpy out."""
    import drjit as dr
    from drjit.llvm import Float64 as F

    px, py, pz = (F(np.ascontiguousarray(P[:, k])) for k in range(3))

    def ray(cam):
        o = [dr.opaque(F, float(v)) for v in np.ravel(cam.position)]
        a = [dr.opaque(F, float(v)) for v in np.ravel(cam.axis)]
        eps, f = dr.opaque(F, float(cam.eps)), dr.opaque(F, float(cam.f))
        cmax = dr.opaque(F, math.cos(float(cam.phi_max)))
        vx, vy, vz = px - o[0], py - o[1], pz - o[2]
        r = dr.sqrt(vx * vx + vy * vy + vz * vz)
        inv = 1.0 / r
        dx, dy, dz = vx * inv, vy * inv, vz * inv
        cphi = dx * a[0] + dy * a[1] + dz * a[2]
        e2 = eps * eps
        den = 2.0 * eps + (e2 + 1.0) * cphi
        R = (e2 - 1.0) * (e2 - 1.0) * (e2 + 2.0 * eps * cphi + 1.0) / (den * den * den) * f * f
        ok = (r > 0) & (cphi >= cmax - tol) & (R > 0)
        return ok, dx, dy, dz, r / dr.sqrt(dr.select(ok, R, 1.0))

    ok1, ax, ay, az, G1 = ray(c1)
    ok2, bx, by, bz, G2 = ray(c2)
    cb = ax * bx + ay * by + az * bz
    cx, cy, cz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    sb = dr.sqrt(cx * cx + cy * cy + cz * cz)
    E = dr.sqrt(G1 * G1 + 2.0 * G1 * G2 * dr.abs(cb) + G2 * G2) * (math.sqrt(dA) / sb)
    return np.asarray(dr.select(ok1 & ok2 & (sb > 0), E, math.inf))


def best_of(fn, repeat=5):
    best = math.inf
    for _ in range(repeat):
        t = time.perf_counter()
        res = fn()
        best = min(best, time.perf_counter() - t)
    return best, res


_FIRST_CALL = """
import time
t0 = time.perf_counter()
import sys
sys.path.insert(0, {bench!r})
from bench_error_model import table2_points, table2_rig
from optimize.error_model import point_errors
_, _, c1, c2 = table2_rig()
P = table2_points()
t1 = time.perf_counter()
point_errors(P, c1, c2)
print(time.perf_counter() - t1)
"""


def first_call_seconds(cache_dir: str) -> float:
    """A fresh process's first point_errors call (numba import, compile or cache load)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir, OMNISTEREO_JIT="1")
    code = _FIRST_CALL.format(bench=str(ROOT / "benchmarks"))
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, cwd=ROOT, capture_output=True, text=True, check=True
    )
    return float(out.stdout.split()[-1])


def main():
    from optimize import kernels

    _, _, c1, c2 = table2_rig()
    P = table2_points()
    n = len(P)
    jit = kernels.get("point_errors") is not None
    t_np, E_np = best_of(lambda: point_errors_numpy(P, c1, c2), repeat=5)
    if jit:
        point_errors(P, c1, c2)
        t_vec, E = best_of(lambda: point_errors(P, c1, c2), repeat=20)
        fin = np.isfinite(E_np)
        assert (np.isfinite(E) == fin).all()
        assert np.allclose(E[fin], E_np[fin], rtol=1e-12, atol=0), "kernel disagrees with numpy"
    else:
        t_vec, E = t_np, E_np
    t_loop, E_loop = best_of(lambda: naive_E(P, c1, c2), repeat=1)
    assert np.allclose(E, E_loop, rtol=1e-9), "naive loop disagrees with the model"
    cams, T, _, _ = table2_rig()
    t_fd, _ = best_of(lambda: covariance_fd(P, cams, T), repeat=2)
    t_an, _ = best_of(lambda: measures(*covariance(P, c1, c2))["trace"], repeat=2)
    kind = "numba kernel" if jit else "numpy: no kernel here"
    print(f"E on {n} points ({kind}):     {1e3 * t_vec:8.2f} ms")
    print(f"E, numpy (the reference):                  {1e3 * t_np:8.2f} ms  ", end="")
    print(f"ratio {t_np / t_vec:6.1f}x")
    try:
        from render.variants import llvm_status

        ok, why = llvm_status()
    except Exception as exc:  # drjit missing or broken: the candidate is not timed
        ok, why = False, str(exc)
    if ok:
        t_first, _ = best_of(lambda: drjit_E(P, c1, c2), repeat=1)
        t_dr, E_dr = best_of(lambda: drjit_E(P, c1, c2), repeat=20)
        fin = np.isfinite(E_np)
        assert np.allclose(E_dr[fin], E_np[fin], rtol=1e-12, atol=0)
        print(
            f"E, Dr.Jit LLVM, with numpy transfers:     {1e3 * t_dr:8.2f} ms  "
            f"ratio {t_dr / t_vec:6.1f}x   ({why}, first call {1e3 * t_first:.0f} ms, "
            f"{dr_threads()} threads; the numba kernel: 1)"
        )
    else:
        print(f"E, Dr.Jit LLVM: not timed ({why})")
    print(
        f"TR, finite differences h=1e-10 (numpy):    {1e3 * t_fd:8.2f} ms  "
        f"ratio {t_fd / t_vec:6.1f}x   (paper: 273.97 / 8.56 = 32.0x; numpy E: "
        f"{t_fd / t_np:.1f}x)"
    )
    print(
        f"TR, analytic Jacobian (numpy):             {1e3 * t_an:8.2f} ms  "
        f"ratio {t_an / t_vec:6.1f}x"
    )
    print(
        f"E as a per-point Python loop:              {1e3 * t_loop:8.1f} ms  "
        f"ratio {t_loop / t_vec:6.1f}x"
    )
    if jit:
        with tempfile.TemporaryDirectory() as cache:
            cold = first_call_seconds(cache)
            warm = first_call_seconds(cache)
        print(
            f"first call in a fresh process: cold (compiles) {cold:.2f} s, "
            f"warm (compile cache on disk) {warm:.2f} s; later calls as above"
        )


def dr_threads() -> int:
    import drjit as dr

    return int(dr.thread_count())


if __name__ == "__main__":
    main()

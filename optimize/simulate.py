r"""Monte Carlo checks of the error model (Sec. VII.A.2 Table I, Sec. VII.B.2 Table II).

A simulation projects points with the camera model, perturbs the pixels (Gaussian with
standard deviation ``sigma``, or uniform in ``[-k, k]``), back-projects them, triangulates
by mid-point (Hartley & Sturm) and measures the distance to the truth; per-point errors are
averaged over repetitions. Seeded: the same seed gives the same numbers.

Table II compares maps of the simulated mean error with maps of E and of the four covariance
measures by PSNR. Normalisation used here: each method's map ``X`` is fitted to the simulated
map ``S`` by the least-squares scale ``s = <X, S> / <X, X>``; then
``PSNR = 10 log10(max(S)^2 / mean((s X - S)^2))``. The covariance measures are compared both
as the paper defines them (variances: DET in m^6, the others in m^2) and in length units
(``DET^(1/6)``, ``sqrt`` of the others), which is the fairer comparison with an error map.
"""

from __future__ import annotations

import io
import math
import time

import numpy as np

from optimize.covariance import covariance, covariance_fd, measures
from optimize.error_model import CameraArrays, point_errors
from optimize.multi import fused_errors
from scenes.camera import OmniCamera, cam2world_from_axis, world_to_camera
from scenes.errors import InputError
from scenes.outputs import atomic_dir, write_bytes, write_figure, write_json
from scenes.triangulation import midpoint


def monte_carlo(
    cams,
    cam2worlds,
    P_world,
    noise: str = "gauss",
    level: float = 1.0,
    reps: int = 10,
    seed: int = 0,
):
    """Mean 3D error per point over ``reps`` noisy measurements.

    Parameters
    ----------
    cams : two :class:`OmniCamera`
    cam2worlds : (2, 4, 4)
    P_world : (n, 3) metres
    noise : ``"gauss"`` (sigma = level px per coordinate) or ``"uniform"`` (+- level px)

    Returns
    -------
    mean_err : (n,) metres, NaN for points not seen by both cameras
    first_err : (n,) metres, the first repetition's errors (one draw per point)
    """
    if len(cams) != 2:
        raise InputError("monte_carlo takes two cameras (monte_carlo_n: any number)")
    # two cameras: the one pair is every point's best pair, so this is monte_carlo_n's
    # mid-point path, draw for draw
    return monte_carlo_n(cams, cam2worlds, P_world, "best-pair", noise, level, reps, seed)


def cone_rig(positions, region_points, fov_deg: float, size: int):
    """Cameras at ``positions`` oriented and designed by Sec. VI.B + Theorem 1."""
    from optimize.cones import hull_vertices, smallest_cones

    axis, half = smallest_cones(np.asarray(positions, dtype=float), hull_vertices(region_points))
    cams = [OmniCamera.designed(float(h), fov_deg, size) for h in half]
    T = np.stack([cam2world_from_axis(p, a) for p, a in zip(positions, axis, strict=True)])
    return cams, T


def psnr(X, S) -> float:
    """PSNR of ``X`` against ``S`` after the least-squares scale fit (see module docstring)."""
    m = np.isfinite(X) & np.isfinite(S)
    x, s = X[m], S[m]
    k = float(x @ s / (x @ x))
    mse = float(np.mean((k * x - s) ** 2))
    return 10.0 * math.log10(float(s.max()) ** 2 / mse)


def _best_ms(fn, repeat=3):
    best = math.inf
    out = None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return 1e3 * best, out


def table2(out_dir, n_side: int = 317, reps: int = 20, seed: int = 0, images: bool = True):
    """Sec. VII.B.2 / Table II and Fig. 17, written to ``out_dir`` (atomically, as one
    directory); returns the table."""
    with atomic_dir(out_dir, kind="simulate") as out:
        return _table2(out, n_side, reps, seed, images)


def _table2(out, n_side, reps, seed, images):
    g = np.linspace(-1.0, 1.0, n_side)
    X, Z = np.meshgrid(g, g, indexing="xy")
    P = np.stack([X.ravel(), np.zeros(X.size), Z.ravel()], -1)
    cams, T = cone_rig([(-0.7, -0.1, 0.0), (0.7, -0.1, 0.0)], P, 60.0, 600)
    arr = CameraArrays.from_cameras(cams, T)
    c1, c2 = arr.take(0), arr.take(1)
    sim, _ = monte_carlo(cams, T, P, "uniform", 1.0, reps, seed)
    t_E, E = _best_ms(lambda: point_errors(P, c1, c2))
    t_cov, (S, ok) = _best_ms(lambda: covariance(P, c1, c2), repeat=1)
    t_meas, meas = _best_ms(lambda: measures(S, ok), repeat=1)
    t_fd, S_fd = _best_ms(lambda: covariance_fd(P, cams, T), repeat=1)
    tr_fd = np.trace(S_fd, axis1=1, axis2=2)
    maps = {
        "E": E,
        "DET": meas["det"],
        "TR": meas["trace"],
        "MAXEIG": meas["maxeig"],
        "MAXDIAG": meas["maxdiag"],
    }
    length = {
        "DET": maps["DET"] ** (1 / 6),
        "TR": np.sqrt(maps["TR"]),
        "MAXEIG": np.sqrt(maps["MAXEIG"]),
        "MAXDIAG": np.sqrt(maps["MAXDIAG"]),
    }
    cov_ms = t_cov + t_meas
    res = {"methods": {}}
    for name, M in maps.items():
        entry = {"psnr_db": psnr(M, sim), "time_ms": t_E if name == "E" else cov_ms}
        if name in length:
            entry["psnr_db_length_units"] = psnr(length[name], sim)
        res["methods"][name] = entry
    res["methods"]["TR"]["time_ms_finite_differences"] = t_fd
    res["methods"]["TR"]["psnr_db_finite_differences"] = psnr(tr_fd, sim)
    res["setup"] = {
        "points": len(P),
        "cameras": T[:, :3, 3].tolist(),
        "axes": T[:, :3, 2].tolist(),
        "eccentricity": [c.eccentricity for c in cams],
        "noise": "uniform +-1 px",
        "reps": reps,
        "seed": seed,
        "normalisation": "least-squares scale of each map onto the simulated one; "
        "PSNR = 10 log10(max(sim)^2 / MSE)",
        "paper_psnr_db": {"E": 23.67, "DET": 12.07, "TR": 17.60, "MAXEIG": 15.32, "MAXDIAG": 15.24},
        "paper_time_ms": {
            "E": 8.56,
            "DET": 273.22,
            "TR": 273.97,
            "MAXEIG": 344.03,
            "MAXDIAG": 277.24,
        },
    }
    write_json(out / "table2.json", res)
    if images:
        _fig17(out / "fig17.png", n_side, {"simulation": sim, **maps})
    return res


def _fig17(path, n, maps):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(12, 8))
    for ax, (name, M) in zip(axes.ravel(), maps.items(), strict=True):
        img = M.reshape(n, n)
        finite = np.isfinite(img)
        lo, hi = np.percentile(img[finite], [1, 99]) if finite.any() else (0, 1)
        ax.imshow(
            np.where(finite, img, np.nan),
            origin="lower",
            extent=(-1, 1, -1, 1),
            cmap="gray",
            vmin=lo,
            vmax=hi,
        )
        ax.set_title(name)
        ax.set_xlabel("X [m]")
        ax.set_ylabel("Z [m]")
    fig.suptitle("Fig. 17 analogue: 3D error maps on (-1,0,-1)-(1,0,1), darker = smaller")
    fig.tight_layout()
    write_figure(path, fig, dpi=80)
    plt.close(fig)


def _stats_cm(x) -> dict:
    x = x[np.isfinite(x)] * 100.0
    return {"min": float(x.min()), "max": float(x.max()), "std": float(x.std())}


def table1(out_dir, room=None, seed: int = 0, step: float = 0.25):
    """Sec. VII.A.2 / Table I for the paper room, written to ``out_dir`` (atomically);
    returns the table."""
    with atomic_dir(out_dir, kind="simulate") as out:
        res = _table1(room, seed, step)
        write_json(out / "table1.json", res)
    return res


def _table1(room, seed, step):
    from optimize.design import design
    from scenes.room import EXAMPLES, load_room

    room = room or load_room(EXAMPLES / "paper-room.toml")
    P = room.measurement.box.grid(step)
    fov, size = room.camera.perspective_fov_deg, room.camera.image_size
    found = {
        "S1*": design(room, "search"),
        "S2*": design(room, "bisection"),
        "S3*": design(room, "analytic"),
    }
    positions = {k: [c.position for c in r.cameras] for k, r in found.items()}
    for name, x in (("S1", 2.5), ("S2", 1.67), ("S3", 3.33)):
        positions[name] = [(-x, -0.5, 2.5), (x, -0.5, 2.5)]
    res = {
        "rigs": {},
        "setup": {
            "points": len(P),
            "step_m": step,
            "noise": "gauss sigma = 1 px",
            "seed": seed,
            "axes_and_mirrors": "smallest cone over the measurement box (Sec. VI.B) + Theorem 1",
            "E_scaling": "E scaled so that its std equals the simulated errors' std",
        },
    }
    for name, pos in positions.items():
        cams, T = cone_rig(pos, P, fov, size)
        _, err = monte_carlo(cams, T, P, "gauss", 1.0, 1, seed)
        arr = CameraArrays.from_cameras(cams, T)
        E = point_errors(P, arr.take(0), arr.take(1))
        sim = _stats_cm(err)
        Ef = E[np.isfinite(E)]
        scale = sim["std"] / float(np.std(Ef * 100.0))
        est = _stats_cm(E * scale)
        res["rigs"][name] = {
            "positions": [list(map(float, p)) for p in pos],
            "eccentricity": [c.eccentricity for c in cams],
            "simulated_m": {k: v / 100 for k, v in sim.items()},
            "estimated": {k: v / 100 for k, v in est.items()},
            "E_w_m_per_px": float(Ef.max()),
        }
    return res


def monte_carlo_n(cams, cam2worlds, P_world, fusion, noise="gauss", level=1.0, reps=10, seed=0):
    """:func:`monte_carlo` for N >= 2 cameras under a fusion of :mod:`optimize.multi`: each
    point by its best pair (the pair of smallest E at the point, as E_bp defines it;
    mid-point) or by all the cameras that see it (:func:`optimize.multi.fuse_rays`: inverse-
    variance weighted least squares, or the best pair where its E at the estimate is lower).
    Pixels are perturbed camera by camera in the rig's order. Returns (mean_err, first_err)
    as :func:`monte_carlo`."""
    from optimize.multi import best_pair_errors, fuse_rays

    if noise not in ("gauss", "uniform"):
        raise InputError(f"unknown noise {noise!r} (gauss or uniform)")
    if reps < 1:
        raise InputError("reps must be >= 1")
    rng = np.random.default_rng(seed)
    P = np.asarray(P_world, dtype=float)
    T = np.asarray(cam2worlds, dtype=float)
    uv, vis = [], []
    for cam, Ti in zip(cams, T, strict=True):
        q, ok = cam.project(world_to_camera(Ti, P))
        uv.append(q)
        vis.append(ok)
    vis = np.array(vis)
    arr = CameraArrays.from_cameras(cams, T)
    _, win, pairs = best_pair_errors(P, arr, vis)
    total, count, first = np.zeros(len(P)), np.zeros(len(P)), None
    O = np.broadcast_to(T[:, None, :3, 3], (len(cams), len(P), 3))
    for _ in range(reps):
        rays, good = [], vis.copy()
        for k, (cam, Ti, q) in enumerate(zip(cams, T, uv, strict=True)):
            dq = (
                rng.normal(0.0, level, q.shape)
                if noise == "gauss"
                else rng.uniform(-level, level, q.shape)
            )
            r, ok = cam.unproject(q + dq)
            good[k] &= ok
            rays.append(np.nan_to_num(r @ Ti[:3, :3].T))
        rays = np.array(rays)
        X = np.full((len(P), 3), np.nan)
        valid = np.zeros(len(P), bool)
        if fusion == "all-views":
            X, valid, _ = fuse_rays(arr, O, rays, good)
            # a sample counts where every ray E counted kept its pixel (as a best pair's two
            # rays must): a point on a view's rim loses that ray for half the samples
            valid &= (good == vis).all(axis=0)
        else:
            for w, (i, j) in enumerate(pairs):
                sel = win == w
                if sel.any():
                    Xi, ok, _ = midpoint(T[i, :3, 3], rays[i][sel], T[j, :3, 3], rays[j][sel])
                    X[sel], valid[sel] = Xi, ok & good[i][sel] & good[j][sel]
        err = np.linalg.norm(X - P, axis=1)
        if first is None:
            first = np.where(valid, err, np.nan)
        total += np.where(valid, err, 0.0)
        count += valid
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(count > 0, total / count, np.nan)
    return mean, first


def simulate_rig(rig, P_world, out_dir, noise="gauss", level=1.0, reps=10, seed=0) -> dict:
    """Monte Carlo of a rig at given points; writes simulation.json and points.csv into
    ``out_dir`` (atomically, as one directory). Two cameras: the paper's mid-point against
    Theorem 2; more: every camera, under the rig's fusion (best pair or all views) against
    that fusion's E (:mod:`optimize.multi`)."""
    if len(rig.cameras) < 2:
        raise InputError("simulation needs a rig with at least two cameras")
    with atomic_dir(out_dir, kind="simulate") as out:
        return _simulate_rig(rig, P_world, out, noise, level, reps, seed)


def _simulate_rig(rig, P_world, out, noise, level, reps, seed) -> dict:
    cams = rig.omni_cameras()
    T = rig.cam2worlds()
    arr = CameraArrays.from_cameras(cams, T)
    # two cameras: the pair's mid-point against Theorem 2 (best pair, bit for bit; all views
    # of two rays is the same point and the same E)
    fusion = (rig.criterion or {}).get("fusion", "best-pair") if len(cams) > 2 else "best-pair"
    mean, _ = monte_carlo_n(cams, T, P_world, fusion, noise, level, reps, seed)
    E = fused_errors(P_world, arr, fusion)
    seen = np.isfinite(mean) & np.isfinite(E)
    if not seen.any():
        raise InputError(
            "no point is seen by " + ("both cameras" if len(cams) == 2 else "two cameras")
        )
    m, e = mean[seen], E[seen]
    res = {
        "cameras": [c.name for c in rig.cameras],
        "points": len(P_world),
        "points_seen": int(seen.sum()),
        "noise": {"kind": noise, "level_px": level, "reps": reps, "seed": seed},
        "simulated_m": {
            "min": float(m.min()),
            "mean": float(m.mean()),
            "max": float(m.max()),
            "std": float(m.std()),
        },
        "E_m_per_px": {"min": float(e.min()), "max": float(e.max())},
        "correlation_E_vs_simulated": float(np.corrcoef(e, m)[0, 1]),
        "psnr_db_E": psnr(E, mean),
    }
    if len(cams) > 2:
        res["fusion"] = fusion
    write_json(out / "simulation.json", res)
    rows = np.column_stack([P_world[seen], m, e])
    buf = io.StringIO()
    np.savetxt(buf, rows, delimiter=",", header="x,y,z,sim_mean_err_m,E_m_per_px", comments="")
    write_bytes(out / "points.csv", buf.getvalue().encode())
    return res

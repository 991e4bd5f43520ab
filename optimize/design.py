"""``design``: from a room to a rig, by one of the optimizers, with the numbers a designer reads."""

from __future__ import annotations

import math
import time

import numpy as np

from optimize.coverage import (  # noqa: F401  (rig_arrays, DEFAULT_MEASUREMENT_STEP: re-exported)
    DEFAULT_MEASUREMENT_STEP,
    coverage_3d,
    rig_arrays,
)
from optimize.regular import design_regular
from scenes.camera import phi_from_tau
from scenes.errors import InputError
from scenes.rig import CameraEntry, Rig

REGULAR_METHODS = ("bisection", "analytic")
METHODS = (*REGULAR_METHODS, "search")
CRITERION_UNITS = {
    "E": "m/px",
    "det": "m^6/px^6",
    "trace": "m^2/px^2",
    "maxeig": "m^2/px^2",
    "maxdiag": "m^2/px^2",
}


def _entry(name, pos, axis, eps, phi_max, room) -> CameraEntry:
    cam = room.camera
    return CameraEntry(
        name=name,
        position=tuple(float(x) for x in pos),
        axis=tuple(float(x) for x in axis),
        eccentricity=float(eps),
        perspective_fov_deg=float(cam.perspective_fov_deg),
        image_size=int(cam.image_size),
        phi_max_deg=math.degrees(phi_max),
        **({"mirror_rim_radius": cam.mirror_rim_radius} if cam.mirror_rim_radius else {}),
        body=cam.body,
    )


def design_search(
    room,
    criterion: str = "E",
    prune: bool = True,
    symmetric: bool = False,
    measurement_step=None,
    placement_step=None,
    cameras: int = 2,
    fusion: str = "best-pair",
    exact: bool | None = None,
    refine: bool | None = None,
) -> Rig:
    """Sec. VI search (optimize.general) -> rig, with the search statistics; with
    ``cameras`` > 2 (or all-views fusion) the N-camera search of :mod:`optimize.multi`.

    ``refine`` (default: on for the N-camera search, off for today's pair search): add the
    worst points of the whole region's 3D grid to the measurement samples and search again
    until the rig's E_w over that grid (obstacles counted) is the one it was designed for
    (:func:`_refined`)."""
    from optimize.general import candidates, sample_room

    t0 = time.perf_counter()
    M, C = sample_room(room, measurement_step, placement_step)
    multi = cameras != 2 or fusion != "best-pair"
    if multi and criterion != "E":
        raise InputError("--criterion applies to 2 cameras (best-pair); N cameras use E")
    if multi and not prune:
        raise InputError("--no-prune applies to 2 cameras (best-pair)")
    if refine if refine is not None else multi:
        kw = {"prune": prune, "symmetric": symmetric, "cameras": cameras, "fusion": fusion}
        return _refined(room, M, C, criterion, kw, exact, t0)
    cand = candidates(room, M, C)
    if multi:
        return _design_n(room, cand, M, C, cameras, fusion, exact, t0, symmetric)
    return _design_pair(room, cand, M, C, criterion, prune, symmetric, t0)


def _design_pair(room, cand, M, C, criterion, prune, symmetric, t0) -> Rig:
    """Today's pair search's rig (``left``, ``right``)."""
    from optimize.general import search_pairs

    x0 = _mid_x(room) if symmetric else None
    res = search_pairs(cand, M, criterion, prune=prune, symmetric_about=x0)
    i, j = sorted((res.i, res.j), key=lambda n: cand.position[n][0])
    cams = [
        _entry(
            name,
            cand.position[n],
            cand.axis[n],
            cand.eps[n],
            float(phi_from_tau(cand.eps[n], math.radians(room.camera.perspective_fov_deg) / 2)),
            room,
        )
        for name, n in (("left", i), ("right", j))
    ]
    stats = dict(res.stats)
    stats["seconds_total"] = time.perf_counter() - t0
    stats["placement_samples"] = len(C)
    rig = Rig(
        method="search",
        criterion={
            "name": "E_w" if criterion == "E" else criterion,
            "value": res.value,
            "unit": CRITERION_UNITS[criterion],
            "over": f"{len(M)} measurement samples",
        },
        cameras=cams,
        search=stats,
        seconds=stats["seconds_total"],
    )
    return rig


def _mid_x(room) -> float:
    lo, hi = room.measurement.bounds(getattr(room, "base_dir", None))
    return 0.5 * (lo[0] + hi[0])


def _design_n(room, cand, M, C, n, fusion, exact, t0, symmetric=False) -> Rig:
    """The N-camera search's rig: cameras ``cam1..camN`` by increasing x."""
    from optimize.multi import search_cameras, search_symmetric

    if symmetric:
        S, value, stats = search_symmetric(cand, M, n, fusion, _mid_x(room))
        stats.update(fusion=fusion, cameras=n, placements_feasible=len(cand.position))
        stats["measurement_samples"] = len(M)
    else:
        S, value, stats = search_cameras(cand, M, n, fusion, exact)
    S = sorted(S.tolist(), key=lambda i: tuple(cand.position[i]))
    tau = math.radians(room.camera.perspective_fov_deg) / 2
    cams = [
        _entry(
            f"cam{k + 1}",
            cand.position[i],
            cand.axis[i],
            cand.eps[i],
            float(phi_from_tau(cand.eps[i], tau)),
            room,
        )
        for k, i in enumerate(S)
    ]
    stats["seconds_total"] = time.perf_counter() - t0
    stats["placement_samples"] = len(C)
    return Rig(
        method="search",
        criterion={
            "name": "E_w",
            "value": value,
            "unit": CRITERION_UNITS["E"],
            "over": f"{len(M)} measurement samples",
            "fusion": fusion,
        },
        cameras=cams,
        search=stats,
        seconds=stats["seconds_total"],
    )


#: worst grid points added to the samples per refinement round, and rounds at most
REFINE_POINTS, REFINE_ROUNDS = 64, 12


def _refined(room, M, C, criterion, kw, exact, t0) -> Rig:
    """Search, check the rig on the region's 3D grid (the step :func:`coverage_3d` reports,
    obstacles counted), add the grid points worse than the design's E_w (the worst
    :data:`REFINE_POINTS` first) to the samples, and search again, until the grid holds no
    worse point (then the rig's E_w is its E_w over the whole grid) or
    :data:`REFINE_ROUNDS` rounds have passed (the rig says so)."""
    from optimize.coverage import region_field
    from optimize.general import candidates

    added = rounds = 0
    while rounds < REFINE_ROUNDS:
        rounds += 1
        cand = candidates(room, M, C)
        if kw["cameras"] != 2 or kw["fusion"] != "best-pair":
            rig = _design_n(
                room, cand, M, C, kw["cameras"], kw["fusion"], exact, t0, kw["symmetric"]
            )
        else:
            rig = _design_pair(room, cand, M, C, criterion, kw["prune"], kw["symmetric"], t0)
        step, P, fld = region_field(rig, room)
        v = rig.criterion["value"]
        worse = np.nonzero(~(fld.E <= v * (1 + 1e-9)))[0]
        if not len(worse):
            break
        worst = worse[np.argsort(-fld.E[worse], kind="stable")[:REFINE_POINTS]]
        M = np.unique(np.vstack([M, P[worst]]), axis=0)
        added += len(worst)
    rig.search["sample_refinement"] = {
        "rounds": rounds,
        "grid_step_m": step,
        "grid_points": len(P),
        "points_added": added,
        "converged": not len(worse),
        "E_w_grid": float(np.max(fld.E)),
    }
    rig.criterion["over"] += f" (incl. {added} worst points of the {step:g} m grid)"
    return rig


def design_auto(room, budget_m: float, fusion: str = "best-pair", **kw) -> Rig:
    """The rig of the fewest cameras (2..MAX_DESIGN_CAMERAS) whose E_w over the whole
    region's 3D grid (every N refined, :func:`_refined`) is within ``budget_m`` metres per
    pixel; the values tried are in ``rig.search["tried"]``."""
    from optimize.multi import MAX_DESIGN_CAMERAS

    tried = []
    kw.setdefault("refine", True)
    for n in range(2, MAX_DESIGN_CAMERAS + 1):
        try:
            rig = design(room, "search", "E", cameras=n, fusion=fusion, **kw)
        except InputError:
            if not tried:
                raise
            break  # e.g. fewer feasible placements than n: the budget message says the rest
        tried.append(_marginal(tried, n, rig.criterion["value"]))
        if rig.criterion["value"] <= budget_m:
            rig.search["tried"] = tried
            return rig
    best = min(tried, key=lambda t: t["E_w"])
    raise InputError(
        f"no rig of 2..{tried[-1]['cameras']} cameras meets {100 * budget_m:g} cm/px "
        f"(best: {100 * best['E_w']:.3f} cm/px with {best['cameras']}; E_w by N: "
        + ", ".join(f"{t['cameras']}: {100 * t['E_w']:.3f}" for t in tried)
        + ")"
    )


#: a camera whose marginal gain is below this fraction of E_w does not pay
MARGINAL_PAYS = 0.02


def _marginal(tried, n, value) -> dict:
    """One row of ``--cameras auto``'s table: E_w with ``n`` cameras and what the n-th camera
    gained over ``n - 1`` (m/px and relative; ``pays``: above :data:`MARGINAL_PAYS`)."""
    row = {"cameras": n, "E_w": float(value)}
    if tried:
        prev = tried[-1]["E_w"]
        row["gain_m"] = float(prev - value)
        row["gain_rel"] = float((prev - value) / prev) if prev > 0 else 0.0
        row["pays"] = bool(row["gain_rel"] >= MARGINAL_PAYS)
    return row


def design(room, method: str = "bisection", criterion: str = "E", **search_kw) -> Rig:
    """Optimize a rig for ``room`` with ``method`` and return it in the rig file's form."""
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    if method == "search":
        rig = design_search(room, criterion, **search_kw)
        rig.coverage_3d = coverage_3d(rig, room)
        return rig
    if criterion != "E":
        raise InputError("the regular methods optimize E; --criterion needs --method search")
    if search_kw.get("cameras", 2) != 2 or search_kw.get("fusion", "best-pair") != "best-pair":
        raise InputError("--cameras and --fusion need --method search")
    res = design_regular(room, method)
    cams = []
    for name, pos, axis, omni in res.cameras:
        cams.append(
            CameraEntry(
                name=name,
                position=tuple(float(x) for x in pos),
                axis=tuple(float(x) for x in axis),
                eccentricity=omni.eccentricity,
                perspective_fov_deg=float(room.camera.perspective_fov_deg),
                image_size=omni.image_size,
                phi_max_deg=math.degrees(omni.phi_max),
                mirror_rim_radius=omni.rim_radius,
                body=room.camera.body,
            )
        )
    fr = res.frame
    rig = Rig(
        method=method,
        criterion={
            "name": "E_w",
            "value": res.E_w,
            "unit": "m/px",
            "over": "near edge W1W2 at the cameras' height",
            "normalized_value": res.E_w / fr.unit,
        },
        cameras=cams,
        regular={
            "unit_m": fr.unit,
            "xi_y": fr.xi_y,
            "D_y": fr.Dy,
            "D_x": res.Dx,
            "D_x_unclipped": res.Dx_unclipped,
            "notes": res.notes,
        },
        seconds=res.seconds,
    )
    rig.coverage_3d = coverage_3d(rig, room)
    return rig

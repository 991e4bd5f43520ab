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


def _entry(name, pos, axis, eps, phi_max, room, fov_deg=None, rim=None) -> CameraEntry:
    cam = room.camera
    rim = cam.mirror_rim_radius if rim is None else rim
    return CameraEntry(
        name=name,
        position=tuple(float(x) for x in pos),
        axis=tuple(float(x) for x in axis),
        eccentricity=float(eps),
        perspective_fov_deg=float(cam.perspective_fov_deg if fov_deg is None else fov_deg),
        image_size=int(cam.image_size),
        phi_max_deg=math.degrees(phi_max),
        **({"mirror_rim_radius": float(rim)} if rim else {}),
        body=cam.body,
    )


def _cand_entry(name, cand, n, room) -> CameraEntry:
    """The rig entry of candidate ``n``: its placement, axis and mirror (a catalogue
    mirror brings its own lens angle and rim)."""
    tau = (
        math.radians(room.camera.perspective_fov_deg) / 2
        if cand.tau is None
        else float(cand.tau[n])
    )
    fov = None if cand.tau is None else math.degrees(2 * tau)
    rim = None if cand.rim is None else float(cand.rim[n])
    phi = float(phi_from_tau(cand.eps[n], tau))
    return _entry(name, cand.position[n], cand.axis[n], cand.eps[n], phi, room, fov, rim)


def _mirror_notes(cand, S) -> dict:
    """The catalogue mirrors a rig uses: {camera index: name}, and their total price."""
    if cand.mirror is None:
        return {}
    ms = [cand.catalogue[int(cand.mirror[i])] for i in S]
    prices = [m.price for m in ms]
    d = {"mirrors": [m.name for m in ms]}
    if all(p is not None for p in prices):
        d["price"] = float(sum(prices))
    return d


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
    mirrors=None,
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
        return _refined(room, M, C, criterion, kw, exact, t0, mirrors)
    cand = candidates(room, M, C, mirrors)
    if multi:
        return _design_n(room, cand, M, C, cameras, fusion, exact, t0, symmetric)
    return _design_pair(room, cand, M, C, criterion, prune, symmetric, t0)


def _design_pair(room, cand, M, C, criterion, prune, symmetric, t0) -> Rig:
    """Today's pair search's rig (``left``, ``right``)."""
    from optimize.general import search_pairs

    x0 = _mid_x(room) if symmetric else None
    res = search_pairs(cand, M, criterion, prune=prune, symmetric_about=x0)
    i, j = sorted((res.i, res.j), key=lambda n: cand.position[n][0])
    cams = [_cand_entry(name, cand, n, room) for name, n in (("left", i), ("right", j))]
    stats = dict(res.stats)
    stats.update(_mirror_notes(cand, (i, j)))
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
    cams = [_cand_entry(f"cam{k + 1}", cand, i, room) for k, i in enumerate(S)]
    stats.update(_mirror_notes(cand, S))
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


def _refined(room, M, C, criterion, kw, exact, t0, mirrors=None) -> Rig:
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
        cand = candidates(room, M, C, mirrors)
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
        + ", ".join(
            f"{t['cameras']}: {100 * t['E_w']:.3f}"
            + (f" (gain {100 * t['gain_rel']:.1f}%)" if "gain_rel" in t else "")
            for t in tried
        )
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
    mirrors = search_kw.get("mirrors")
    if method == "search":
        rig = design_search(room, criterion, **search_kw)
        if mirrors is not None and mirrors.catalogue is not None:
            from optimize.mirrors import MirrorSpec

            free = design_search(
                room, criterion, **{**search_kw, "mirrors": MirrorSpec(mirrors.limits)}
            )
            _catalogue_cost(rig, free.criterion["value"])
            for k in ("mirrors", "price"):
                if k in rig.search:
                    rig.criterion[k] = rig.search[k]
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
    catalogue = None
    if mirrors is not None and mirrors.catalogue is not None:
        cams, catalogue = _regular_from_catalogue(room, cams, mirrors.catalogue)
    else:
        _check_limits(cams, mirrors, method)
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
    if catalogue is not None:
        rig.criterion.update(
            value=catalogue["E_w"],
            over=catalogue["over"],
            mirrors=catalogue["mirrors"],
        )
        rig.criterion.pop("normalized_value")
        if catalogue.get("price") is not None:
            rig.criterion["price"] = catalogue["price"]
        _catalogue_cost(rig, catalogue["free_E_w"])
    rig.coverage_3d = coverage_3d(rig, room)
    return rig


def _catalogue_cost(rig, free_value: float) -> None:
    """Record what buying from the catalogue costs: E_w free (within the limits) against
    E_w from the catalogue."""
    v = rig.criterion["value"]
    rig.criterion["free_value"] = float(free_value)
    rig.criterion["catalogue_cost_rel"] = float(v / free_value - 1.0)


def _check_limits(cams, mirrors, method) -> None:
    """A regular design (eps in closed form) outside the manufacturable limits is refused,
    never returned silently."""
    from optimize.mirrors import MirrorSpec

    lim = (mirrors or MirrorSpec()).limits
    for e in cams:
        cam = e.camera()
        two_c = 2 * cam.c
        if not lim.eps_min <= cam.eccentricity <= lim.eps_max:
            what = f"eccentricity {cam.eccentricity:.4g} outside [{lim.eps_min:g}, {lim.eps_max:g}]"
        elif not lim.rim_min <= cam.rim_radius <= lim.rim_max:
            what = f"rim radius {cam.rim_radius:g} m outside [{lim.rim_min:g}, {lim.rim_max:g}]"
        elif not lim.two_c_min <= two_c <= lim.two_c_max:
            what = f"2c {two_c:.4g} m outside [{lim.two_c_min:g}, {lim.two_c_max:g}]"
        else:
            continue
        raise InputError(
            f"--method {method} designed camera {e.name} with {what} (the manufacturable "
            "limits); widen them, give --mirrors, or use --method search (which keeps to them)"
        )


def _regular_from_catalogue(room, cams, catalogue):
    """The regular design's placements with catalogue mirrors: every pair of mirrors whose
    views hold what each camera was designed to see, the pair of smallest E_w over the
    room's measurement samples (brute force; catalogues are short). Returns (entries, info)."""
    import itertools

    from optimize.error_model import CameraArrays, point_errors
    from optimize.general import sample_room

    M, _ = sample_room(room)
    W = room.camera.image_size
    from scenes.camera import focal_from_tau

    def arrays(e, m):
        return CameraArrays(
            np.array(e.position, dtype=float),
            np.array(e.axis, dtype=float),
            np.float64(m.eccentricity),
            np.float64(focal_from_tau(W, m.tau_max)),
            np.float64(m.phi_max),
        )

    free = []
    for e in cams:
        c = e.camera()
        free.append(
            CameraArrays(
                np.array(e.position, dtype=float),
                np.array(e.axis, dtype=float),
                np.float64(c.eccentricity),
                np.float64(c.f),
                np.float64(c.phi_max),
            )
        )
    E_free = point_errors(M, free[0], free[1])
    # the points the regular design measures (it views the region from its near edge; the
    # far corners may lie outside its cones), for both
    seen = np.isfinite(E_free)
    if not seen.any():
        raise InputError("the regular design sees none of the measurement samples")
    M = M[seen]
    free_E = float(E_free[seen].max())
    fits = [
        [m for m in catalogue if m.phi_max >= math.radians(e.phi_max_deg) - 1e-12] for e in cams
    ]
    if not all(fits):
        raise InputError("no catalogue mirror views what the regular design needs")
    best = None
    for m1, m2 in itertools.product(*fits):
        v = float(point_errors(M, arrays(cams[0], m1), arrays(cams[1], m2)).max())
        if best is None or v < best[0]:
            best = (v, m1, m2)
    v, *ms = best
    out = []
    for e, m in zip(cams, ms, strict=True):
        out.append(
            _entry(
                e.name,
                e.position,
                e.axis,
                m.eccentricity,
                m.phi_max,
                room,
                math.degrees(2 * m.tau_max),
                m.rim_radius,
            )
        )
    prices = [m.price for m in ms]
    info = {
        "E_w": v,
        "free_E_w": free_E,
        "over": f"{len(M)} measurement samples the regular design sees (its placements, "
        "catalogue mirrors)",
        "mirrors": [m.name for m in ms],
        "price": float(sum(prices)) if all(p is not None for p in prices) else None,
    }
    return out, info

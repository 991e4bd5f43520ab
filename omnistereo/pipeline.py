"""The closed loop (Sec. VII.B.3, Fig. 19, Table III): design -> render -> detect -> triangulate.

``evaluate`` takes a room (designs a rig first) or a rig, places checkerboards on planes
Y = y0, y0 + 1, y0 + 2 across the measurement region (or the boards given), renders them all
together (and each board alone only when boards hide part of each other from a camera: see
:func:`occluded_boards`), finds the corners automatically in both omni-images,
optionally adds uniform noise to them (the paper's +-5 px), triangulates by mid-point and
compares with the exact corners, beside the error model's prediction E at the same points.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import cv2
import numpy as np

from calibrate.corners import find_board_on_plane
from calibrate.triangulate import backproject, triangulate_pair
from omnistereo.report import BOARD_COLUMNS, agreement_line, board_rows, fmt
from optimize.error_model import CameraArrays, point_errors
from render.engine import check_render_request, render_rig
from render.labels import square_for
from render.settings import RenderSettings
from scenes.errors import InputError
from scenes.occlusion import Occluders
from scenes.outputs import (
    atomic_dir,
    check_output,
    output_lock,
    write_figure,
    write_json,
    write_text,
)
from scenes.rig import Rig
from scenes.targets import Checkerboard

#: samples per side of the grid over a board's full extent (border included) tested for
#: occlusion by the other boards
OCCLUSION_GRID = 17

#: pixels per square wanted in the camera that sees a board worst
SQUARE_PX = 10.0
#: smallest angle between a default evaluation board's plane and the cameras' rays to it
MIN_GRAZING_DEG = 15.0


def grazing_deg(rig: Rig, center, normal) -> float:
    """Smallest angle (degrees) between a board's plane and the rays from the rig's cameras to
    its centre: 90 = seen face-on, 0 = edge-on."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    d = np.asarray(center, float) - np.array([c.position for c in rig.cameras], float)
    s = np.abs(d @ n) / np.linalg.norm(d, axis=1)
    return float(np.degrees(np.arcsin(np.clip(s, 0.0, 1.0))).min())


def evaluation_boards(rig: Rig, room=None, rows: int = 7, cols: int = 10) -> list[Checkerboard]:
    """Boards on the planes Y = y0, y0 + 1, y0 + 2 (those inside the measurement box), centred
    in x, at the cameras' mean height, facing -Y (the cameras), sized for ~10 px squares;
    a plane the cameras see at less than :data:`MIN_GRAZING_DEG` is skipped (no detector
    finds such a board reliably: on the paper room's Y = 0 plane, seen at 7 deg, detection
    errors reached 1-3 px)."""
    cz = float(np.mean([c.position[2] for c in rig.cameras]))
    if room is not None:
        lo, hi = room.measurement.bounds(getattr(room, "base_dir", None))
    else:
        P = np.array([c.position for c in rig.cameras])
        lo = np.array([P[:, 0].min(), P[:, 1].max() + 0.5, cz])
        hi = np.array([P[:, 0].max(), P[:, 1].max() + 2.5, cz])
    boards = []
    for k in range(3):
        y = lo[1] + k
        if y > hi[1] + 1e-9:
            break
        center = (0.5 * (lo[0] + hi[0]), y, float(np.clip(cz, lo[2], hi[2])))
        if grazing_deg(rig, center, (0.0, -1.0, 0.0)) < MIN_GRAZING_DEG:
            continue
        # eq. 10 sizing (no refinement from the labels): a board seen at a grazing angle keeps
        # a physical size and is reported absent, rather than grown to metres until its
        # foreshortened squares reach SQUARE_PX (which would hide the boards behind it)
        sq = square_for(rig, center, SQUARE_PX, normal=(0.0, -1.0, 0.0), iterations=0)
        boards.append(
            # no '.' in the name: Mitsuba reserves it in object keys (a rig at y = 0.02)
            Checkerboard(
                f"Y{y:g}".replace(".", "_"), rows, cols, sq, center, (0.0, -1.0, 0.0), (0, 0, 1.0)
            )
        )
    return boards


def occluded_boards(rig: Rig, boards) -> list[str]:
    """Names of the boards part of whose extent (pattern and white border) another board
    hides from one of the rig's cameras (the boards as :class:`scenes.occlusion.Occluders`)
    or overlaps in its plane (which one a camera sees there is undecided, so it counts as
    occlusion). Only these need a render of their own: elsewhere the joint image holds
    exactly what the board's own render would (the detector reads the board's extent only)."""
    occ = Occluders(boards=list(boards))
    O = [e.position for e in rig.cameras]
    hidden = []
    for k, b in enumerate(boards):
        P = b.extent_grid(OCCLUSION_GRID)
        if occ.blocked(O, P, board=k).any() or any(
            o.covers(P).any() for j, o in enumerate(boards) if j != k
        ):
            hidden.append(b.name)
    return hidden


def _stats(x) -> dict:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return {"n": 0}
    return {
        "n": len(x),
        "min": float(x.min()),
        "mean": float(x.mean()),
        "max": float(x.max()),
        "std": float(x.std()),
    }


def _obs_array(obs) -> np.ndarray:
    """Labels' ``[[u, v] or None, ...]`` as (n, 2) with NaN rows."""
    return np.array([[np.nan, np.nan] if q is None else q for q in obs], dtype=float)


def _sources(render_dir: Path, alone_dir: Path | None) -> dict:
    """``{board: {camera: (image path, exact corners [[u, v] or None, ...])}}``: a board's own
    render where ``alone_dir/<board>/`` holds one (a render directory of that board alone),
    else the joint render (a ``per_board`` render directory is read the same way)."""
    labels = json.loads((render_dir / "labels.json").read_text())
    own = labels.get("per_board", {})
    truth = labels.get("observations_alone", labels["observations"])
    out = {}
    for b in labels["targets"]:
        name = b["name"]
        d = alone_dir / name if alone_dir is not None else None
        if d is not None and (d / "labels.json").exists():
            lab = json.loads((d / "labels.json").read_text())
            out[name] = {
                cam: (d / c["image"], lab["observations"][cam][name])
                for cam, c in lab["cameras"].items()
            }
        else:
            out[name] = {
                cam: (render_dir / own.get(cam, {}).get(name, c["image"]), truth[cam][name])
                for cam, c in labels["cameras"].items()
            }
    return out


#: bootstrap resamples of the agreement's interval, and the interval's coverage
BOOTSTRAP, CONFIDENCE = 2000, 0.95
#: agreement is called weak when the interval's lower end is below this correlation
WEAK_CORRELATION = 0.3


def agreement(pred, err, det=None, seed: int = 0) -> dict:
    """How well the predicted E (m/px) of corners ranks their measured 3-D errors (m):
    Pearson's r with a percentile bootstrap interval (:data:`BOOTSTRAP` resamples of the
    corners, seeded), the measured error per predicted metre (``error / E``: the pixels of
    detection error the corner behaved as, median and 95th percentile), and, with ``det``
    (per-corner detection error against the labels, px), r of ``E * det`` too: the
    prediction once the detection error actually made is known. ``weak`` with the
    reasons when the interval's lower end is below :data:`WEAK_CORRELATION`."""
    pred, err = np.asarray(pred, float), np.asarray(err, float)
    good = np.isfinite(pred) & np.isfinite(err)
    out = {"n": int(good.sum())}
    if good.sum() < 3:
        out.update(weak=True, reasons=[f"{int(good.sum())} corners: too few to compare"])
        return out
    p, e = pred[good], err[good]
    r = _corr(p, e)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(p), (BOOTSTRAP, len(p)))
    rb = _corr_rows(p[idx], e[idx])
    lo, hi = np.nanquantile(rb, [(1 - CONFIDENCE) / 2, (1 + CONFIDENCE) / 2])
    ratio = e / p
    out.update(
        r=r,
        interval=[float(lo), float(hi)],
        confidence=CONFIDENCE,
        error_per_E_px={
            "median": float(np.median(ratio)),
            "p95": float(np.quantile(ratio, 0.95)),
        },
        E_spread=float(p.std() / p.mean()),
    )
    if det is not None:
        d = np.asarray(det, float)[good]
        f = np.isfinite(d)
        if f.sum() >= 3:
            out["r_E_times_detection"] = _corr(p[f] * d[f], e[f])
            out["r_detection"] = _corr(d[f], e[f])
    reasons = []
    if not (lo >= WEAK_CORRELATION):
        if len(p) < 10:
            reasons.append(f"{len(p)} corners: too few for a narrow interval")
        scatter = float(ratio.std() / ratio.mean()) if ratio.mean() > 0 else float("inf")
        out["error_per_E_scatter"] = scatter
        if out["E_spread"] < scatter:
            reasons.append(
                f"predicted E varies less over these corners ({100 * out['E_spread']:.0f}% of "
                f"its mean) than the measured error per E scatters ({100 * scatter:.0f}%): E "
                "bounds the error for the worst pixel error, it cannot rank corners whose E "
                "is this alike"
            )
        rd, red = out.get("r_detection"), out.get("r_E_times_detection")
        if rd is not None and red is not None and red > r + 0.2:
            reasons.append(
                f"the detection error differs from corner to corner (r of E x detection "
                f"error {red:.2f} against {r:.2f}): E assumes the same pixel error everywhere"
            )
        if not reasons:
            reasons.append("no cause found among: few corners, flat E, uneven detection")
    out["weak"] = bool(reasons)
    if reasons:
        out["reasons"] = reasons
    return out


def _corr(x, y) -> float:
    if np.std(x) == 0 or np.std(y) == 0:
        return float("nan")
    return float(np.corrcoef(x, y)[0, 1])


def _corr_rows(X, Y):
    """Pearson r of each row pair, (b,)."""
    X = X - X.mean(axis=1, keepdims=True)
    Y = Y - Y.mean(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (X * Y).sum(1) / np.sqrt((X * X).sum(1) * (Y * Y).sum(1))


def agreement_report(points, noise_px: float, seed: int = 0) -> dict:
    """:func:`agreement` of every corner and of each board's corners."""

    def col(pts, k):
        return np.array([np.nan if p.get(k) is None else p[k] for p in pts], dtype=float)

    boards = {}
    for name in dict.fromkeys(p["board"] for p in points):
        pts = [p for p in points if p["board"] == name]
        boards[name] = agreement(
            col(pts, "predicted_E"), col(pts, "error_m"), col(pts, "detection_px"), seed
        )
    overall = agreement(
        col(points, "predicted_E"), col(points, "error_m"), col(points, "detection_px"), seed
    )
    if overall.get("weak") and noise_px == 0 and "r" in overall:
        overall["reasons"].append(
            "no noise was added: the errors are the renderer's and detector's (their size and "
            "direction vary from board to board), not a uniform pixel error; --noise-px "
            "tests the model"
        )
    return {"overall": overall, "boards": boards, "noise_px": noise_px}


def _triangulate_board(cams, found, noise_px, rng, method, truth, arr):
    """One board's corners from every camera that found it: the best pair's point (the pair
    of smallest predicted E at the all-views estimate) and the all-views point
    (:func:`optimize.multi.fuse_rays`: inverse-variance weighted least squares, or the best
    pair where its E is lower), with the pairs' and all-views' predicted E at the true
    corners."""
    from optimize.multi import all_view_errors, fuse_rays, unbounded_views

    seen = [k for k, e in enumerate(cams) if found[e.name] is not None]
    rays = {}
    for k in seen:  # noise drawn camera by camera, in the rig's order
        uv = found[cams[k].name].copy()
        if noise_px > 0:
            uv += rng.uniform(-noise_px, noise_px, uv.shape)
        rays[k] = backproject(cams[k], uv)
    n = len(truth)
    O = np.stack([np.broadcast_to(rays[k][0], (n, 3)) for k in seen])
    D = np.stack([rays[k][1] for k in seen])
    ok_ray = np.stack([rays[k][2] for k in seen])
    sub = arr.take(np.array(seen))
    P_av, ok_av, _ = fuse_rays(sub, O, np.nan_to_num(D), ok_ray)
    E_av = all_view_errors(truth, sub)[0]
    # ranking at the estimate: the rays were measured, so no view test there (a corner on
    # a view's rim would lose its pair for half the estimates)
    wide = unbounded_views(arr)
    pair_P, pair_ok, pair_pred, pair_rank = [], [], [], []
    pairs = [(a, b) for i, a in enumerate(seen) for b in seen[i + 1 :]]
    for a, b in pairs:
        (O1, d1, ok1), (O2, d2, ok2) = rays[a], rays[b]
        P, ok = triangulate_pair(O1, d1, O2, d2, method)
        pair_P.append(P)
        pair_ok.append(ok & ok1 & ok2)
        pair_pred.append(point_errors(truth, arr.take(a), arr.take(b)))
        # the choice a user can make without the truth: E at the all-views estimate
        at = np.where(ok_av[:, None], P_av, truth)
        pair_rank.append(point_errors(at, wide.take(a), wide.take(b)))
    if len(pairs) == 1:
        win = np.zeros(n, dtype=int)
    else:
        rank = np.where(np.array(pair_ok), np.array(pair_rank), np.inf)
        win = np.argmin(rank, axis=0)
    idx = np.arange(n)
    P_bp = np.array(pair_P)[win, idx]
    ok_bp = np.array(pair_ok)[win, idx]
    E_bp = np.array(pair_pred)[win, idx]
    names = [cams[k].name for k in seen]
    return {
        "P": P_bp,
        "ok": ok_bp,
        "E": E_bp,
        "pair": [(cams[pairs[w][0]].name, cams[pairs[w][1]].name) for w in win],
        "cameras": names,
        "P_av": P_av,
        "ok_av": ok_av,
        "E_av": E_av,
    }


def measure(
    rig: Rig,
    boards,
    render_dir,
    noise_px: float = 0.0,
    seed: int = 0,
    method: str = "midpoint",
    alone_dir=None,
) -> dict:
    """Detect, (perturb,) triangulate and compare, from a render directory (and, for boards
    that others hide, their own renders under ``alone_dir``), with every camera of the rig:
    each corner by the best pair of the cameras that found its board (``measured``,
    ``error_m``: the paper's mid-point of two rays) and by all of them (least squares,
    ``measured_all_views``). With two cameras both are the mid-point of the pair."""
    src = _sources(Path(render_dir), None if alone_dir is None else Path(alone_dir))
    cams = list(rig.cameras)
    rng = np.random.default_rng(seed)
    arr = CameraArrays.from_cameras(rig.omni_cameras(), rig.cam2worlds())
    points, per_board = [], {}
    det_all = []
    t_detect = 0.0
    for b in boards:
        found = {}
        det_err = []
        det_cam = {}
        for e in cams:
            path, truth_uv = src[b.name][e.name]
            img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
            t0 = time.perf_counter()
            uv = find_board_on_plane(img, e.camera(), e.cam2world(), b)
            t_detect += time.perf_counter() - t0
            found[e.name] = uv
            if uv is not None:
                truth = _obs_array(truth_uv)
                det_err.append(np.linalg.norm(uv - truth, axis=1))
                det_cam[e.name] = det_err[-1]
        det_err = np.concatenate(det_err) if det_err else np.array([])
        det_all.append(det_err)
        entry = {
            "detected": {k: v is not None for k, v in found.items()},
            "detection_px": _stats(det_err),
        }
        if sum(v is not None for v in found.values()) >= 2:
            truth = b.corners_world()
            t = _triangulate_board(cams, found, noise_px, rng, method, truth, arr)
            err = np.linalg.norm(t["P"] - truth, axis=1)
            err_av = np.linalg.norm(t["P_av"] - truth, axis=1)
            sq = np.square(np.stack(list(det_cam.values())))  # rms over the cameras found it
            with np.errstate(invalid="ignore", divide="ignore"):
                det_pt = np.sqrt(np.nansum(sq, 0) / np.isfinite(sq).sum(0))
            for n, (r, c) in enumerate(b.corner_ids()):
                if not t["ok"][n]:
                    continue
                e_, e_av = t["E"][n], t["E_av"][n]
                pt = {
                    "board": b.name,
                    "row": int(r),
                    "col": int(c),
                    "measured": t["P"][n].tolist(),
                    "truth": truth[n].tolist(),
                    "predicted_E": float(e_) if np.isfinite(e_) else None,
                    "error_m": float(err[n]),
                    "detection_px": float(det_pt[n]) if np.isfinite(det_pt[n]) else None,
                }
                if len(cams) > 2:
                    pt["cameras"] = t["cameras"]
                    pt["pair"] = list(t["pair"][n])
                    pt["measured_all_views"] = t["P_av"][n].tolist() if t["ok_av"][n] else None
                    pt["error_all_views_m"] = float(err_av[n]) if t["ok_av"][n] else None
                    pt["predicted_E_all_views"] = float(e_av) if np.isfinite(e_av) else None
                points.append(pt)
            entry["error_3d_m"] = _stats(err[t["ok"]])
            if len(cams) > 2:
                entry["error_3d_all_views_m"] = _stats(err_av[t["ok_av"]])
        per_board[b.name] = entry
    det = np.concatenate(det_all) if det_all else np.array([])
    err = np.array([p["error_m"] for p in points])
    pred = np.array([np.nan if p["predicted_E"] is None else p["predicted_E"] for p in points])
    good = np.isfinite(pred) & np.isfinite(err)
    corr = float(np.corrcoef(pred[good], err[good])[0, 1]) if good.sum() > 2 else None
    n_det = sum(sum(int(x) for x in v["detected"].values()) for v in per_board.values())
    rep = {
        "cameras": [e.name for e in cams],
        "noise_px": noise_px,
        "seed": seed,
        "triangulation": method,
        "detection_px": {k: v for k, v in _stats(det).items() if k in ("n", "mean", "max")},
        "error_3d_m": _stats(err),
        "predicted_E_m_per_px": _stats(pred),
        "correlation_predicted_measured": corr,
        "agreement": agreement_report(points, noise_px, seed),
        "boards": per_board,
        "points": points,
        "detection_ms_per_board_image": 1e3 * t_detect / max(1, n_det),
    }
    if len(cams) > 2:
        av = [p["error_all_views_m"] for p in points if p["error_all_views_m"] is not None]
        rep["error_3d_all_views_m"] = _stats(av)
        pairs = {}
        for p in points:
            key = "+".join(p["pair"])
            pairs[key] = pairs.get(key, 0) + 1
        rep["best_pair_counts"] = pairs
    return rep


def compare_criteria(
    room_path, out_dir, noise_px=0.0, spp=16, seed=0, symmetric=True, mode="analytic"
):
    """Table III analogue: the whole loop for the rigs chosen by E and the four covariance
    measures (symmetric pairs by default, to keep the covariance searches short). The whole
    ``out_dir`` (one evaluate directory per criterion and ``table3.json``) is one atomic
    result."""
    rows = {}
    with atomic_dir(check_output(out_dir, kind="evaluate"), kind="evaluate") as tmp:
        for crit in ("E", "det", "trace", "maxeig", "maxdiag"):
            t0 = time.perf_counter()
            rep = evaluate(
                room_path,
                tmp / crit,
                noise_px,
                spp=spp,
                seed=seed,
                criterion=crit,
                mode=mode,
                search_kw={"symmetric": symmetric},
            )
            rows[crit] = {
                "positions": rep["rig"]["positions"],
                "max_3d_error_m": rep["error_3d_m"].get("max"),
                "mean_3d_error_m": rep["error_3d_m"].get("mean"),
                "design_seconds": rep["design_seconds"],
                "total_seconds": time.perf_counter() - t0,
            }
        write_json(tmp / "table3.json", {"criteria": rows})
    return rows


def evaluate(
    source,
    out_dir,
    noise_px: float = 0.0,
    boards=None,
    spp: int = 16,
    seed: int = 0,
    method: str = "search",
    criterion: str = "E",
    mode: str = "analytic",
    search_kw=None,
    per_board: bool | None = None,
) -> dict:
    """The whole loop; writes ``report.json``, ``report.md``, ``rig.json``, plots and
    ``render/`` as one atomic directory (an earlier result at ``out_dir`` stays whole until
    the new one is complete; a second writer is refused before any work).

    ``per_board``: render each board alone too (True), never (False), or only when
    :func:`occluded_boards` finds boards hiding each other (None, the default).
    """
    src = Path(source)
    if src.suffix.lower() not in (".toml", ".json"):
        raise InputError(f"{src}: give a room (.toml) or a rig (.json)")
    out = check_output(out_dir, kind="evaluate")
    with output_lock(out):
        return _evaluate(
            src, out, noise_px, boards, spp, seed, method, criterion, mode, search_kw, per_board
        )


def _evaluate(src, out, noise_px, boards, spp, seed, method, criterion, mode, search_kw, per_board):
    from optimize.design import design
    from scenes.rig import load_rig
    from scenes.room import load_room

    room = None
    settings = RenderSettings(mode=mode, spp=spp, seed=seed)  # validated once, here
    t0 = time.perf_counter()
    if src.suffix.lower() == ".toml":
        room = load_room(src)
        check_render_request([room.camera.image_size], settings)  # before the design
        rig = design(room, method, criterion, **(search_kw or {}))
    elif src.suffix.lower() == ".json":
        rig = load_rig(src)
        check_render_request([max(e.camera().size) for e in rig.cameras], settings)
    else:
        raise InputError(f"{src}: give a room (.toml) or a rig (.json)")
    t_design = time.perf_counter() - t0
    if len(rig.cameras) < 2:
        raise InputError("evaluate needs a rig with at least two cameras")
    boards = boards or evaluation_boards(rig, room)
    if not boards:
        raise InputError(
            f"no board plane Y = y0, y0 + 1, y0 + 2 is seen at >= {MIN_GRAZING_DEG:g} deg by "
            "both cameras: give boards with --boards"
        )
    walls = room.walls() if room is not None else None
    hidden = occluded_boards(rig, boards)
    if per_board is None:
        alone = hidden
    else:
        alone = [b.name for b in boards] if per_board else []
    kw = {"walls": walls, "progress": False}
    with atomic_dir(out, lock=False, kind="evaluate") as tmp:
        write_text(tmp / "rig.json", rig.to_json())
        render_rig(rig, boards, tmp / "render", settings, **kw)
        for b in boards:
            if b.name in alone:
                render_rig(rig, [b], tmp / "render_alone" / b.name, settings, **kw)
        rep = _report(rig, boards, tmp, noise_px, seed, src, t_design, hidden, alone)
    return rep


def _report(rig, boards, tmp, noise_px, seed, src, t_design, hidden, alone) -> dict:
    rep = measure(rig, boards, tmp / "render", noise_px, seed, alone_dir=tmp / "render_alone")
    rep["occluded_boards"] = hidden
    rep["boards_rendered_alone"] = alone
    rep["source"] = str(src)
    rep["render"] = "render"
    rep["rig"] = {
        "method": rig.method,
        "criterion": rig.criterion,
        "positions": [list(c.position) for c in rig.cameras],
        "eccentricity": [c.eccentricity for c in rig.cameras],
    }
    rep["design_seconds"] = t_design
    write_json(tmp / "report.json", rep)
    _report_md(rep, boards, tmp)
    from omnistereo.report_html import write_report_html  # report.html + preview/ beside it

    write_report_html(rep, boards, tmp, rig)
    return rep


def _report_md(rep, boards, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = rep["points"]
    names = [b.name for b in boards if any(p["board"] == b.name for p in pts)]
    if names:
        # one colour scale for every board (a darker square is a larger error on any board)
        vmax = max(100 * p["error_m"] for p in pts if p["board"] in names)
        fig, axes = plt.subplots(1, len(names), figsize=(4.5 * len(names), 3.6), squeeze=False)
        for ax, b in zip(axes[0], [b for b in boards if b.name in names], strict=True):
            grid = np.full((b.rows, b.cols), np.nan)
            for p in pts:
                if p["board"] == b.name:
                    grid[p["row"], p["col"]] = 100 * p["error_m"]
            im = ax.imshow(grid, cmap="gray_r", vmin=0.0, vmax=vmax)
            ax.set_title(f"board {b.name}: 3D error (cm)")
            ax.set_xlabel("col")
            ax.set_ylabel("row")
            fig.colorbar(im, ax=ax)
        fig.tight_layout()
        write_figure(out / "error_per_corner.png", fig, dpi=80)
        plt.close(fig)
        fig, ax = plt.subplots(figsize=(4.5, 4))
        for name in names:  # one colour per board
            sel = [p for p in pts if p["board"] == name and p["predicted_E"] is not None]
            ax.scatter(
                [100 * p["predicted_E"] for p in sel],
                [100 * p["error_m"] for p in sel],
                s=6,
                label=f"board {name}",
            )
        ax.set_xlabel("predicted E (cm/px)")
        ax.set_ylabel("measured 3D error (cm)")
        ax.set_title(f"r = {fmt(rep['correlation_predicted_measured'])}")
        ax.legend(fontsize=7, markerscale=2)
        fig.tight_layout()
        write_figure(out / "predicted_vs_measured.png", fig, dpi=80)
        plt.close(fig)
    d, e3 = rep["detection_px"], rep["error_3d_m"]
    lines = [
        "# omnistereo evaluate report",
        "",
        f"source: `{rep['source']}`; rig: {rep['rig']['method']}, cameras at "
        + ", ".join("(" + ", ".join(f"{x:.3f}" for x in p) + ")" for p in rep["rig"]["positions"]),
        f"noise added to detected corners: uniform +-{rep['noise_px']} px (seed {rep['seed']})",
        "",
        "| quantity | value |",
        "|---|---|",
        f"| corners detected (both images) | {d.get('n', 0)} |",
        f"| detection error vs labels, mean / max (px) | {d.get('mean', float('nan')):.4f} / "
        f"{d.get('max', float('nan')):.4f} |",
    ]
    if e3.get("n"):
        lines += [
            f"| 3D error min / mean / max / std (cm) | {100 * e3['min']:.3f} / "
            f"{100 * e3['mean']:.3f} / {100 * e3['max']:.3f} / {100 * e3['std']:.3f} |",
            f"| correlation of predicted E with measured error | "
            f"{fmt(rep['correlation_predicted_measured'])} |",
        ]
        if "agreement" in rep:
            lines.append(f"| agreement, predicted vs measured | {agreement_line(rep)} |")
    av = rep.get("error_3d_all_views_m", {})
    if av.get("n"):
        lines += [
            f"| 3D error, all views (weighted) min / mean / max (cm) | "
            f"{100 * av['min']:.3f} / {100 * av['mean']:.3f} / {100 * av['max']:.3f} |",
            "| corners by best pair | "
            + ", ".join(f"{k}: {v}" for k, v in sorted(rep["best_pair_counts"].items()))
            + " |",
        ]
    lines += ["", "| " + " | ".join(BOARD_COLUMNS) + " |", "|---|---|---|---|"]
    lines += ["| " + " | ".join(row) + " |" for row in board_rows(rep)]
    lines += [
        "",
        "![error per corner](error_per_corner.png)",
        "![predicted vs measured](predicted_vs_measured.png)",
        "",
    ]
    write_text(out / "report.md", "\n".join(lines))

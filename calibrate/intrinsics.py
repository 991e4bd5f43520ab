r"""Intrinsic calibration of a catadioptric camera from checkerboard views (Mei's model).

The fitted camera is :class:`scenes.camera.MeiCamera` (the one model): ``xi`` free (para
``xi ~ 1``, hyperbolic ``xi < 1``; with distortion the fit may give ``xi > 1``, as OpenCV's),
focal lengths, principal point and, by model,

============  =================================================================
``ideal``     ``xi, gamma, cx, cy`` (``fx = fy``, no distortion: the designed camera)
``mei``       ``xi, fx, fy, cx, cy, k1, k2``
``mei-radtan`` ``xi, fx, fy, cx, cy, k1, k2, p1, p2`` (OpenCV omnidir's, skew fixed 0)
============  =================================================================

Images may have any size. The pipeline:

1. The boards where the raw image shows them (:func:`calibrate.corners.detect_raw`: OpenCV's
   classic detector, its SB detector where that fails, ``cornerSubPix``), no model needed.
   The mirror rim (:func:`calibrate.rim.find_rim`) gives the initial centre and a parabolic
   start (``xi = 1``, the rim at 100 deg from the axis); only when the raw images give fewer
   than three boards are they searched in virtual perspective views of that start
   (:func:`calibrate.corners.find_board_anywhere`).
2. ``gamma`` by a 1-D search over the pose fits of at most :data:`BOOT_VIEWS` boards, then all
   parameters and every board's pose by non-linear least squares on the reprojection error
   (grouped finite-difference Jacobian, MINPACK's LM).
3. Iterate with the current model: the boards the raw image missed are searched once in
   virtual views sized to the boards' angular extent, over the band of elevations where the
   others are (whole, else partial); every board is re-detected on its own plane resampled
   through the model and its pose (:func:`calibrate.corners.find_board_on_plane`), those
   corners kept unless they fit clearly worse than the present ones (:func:`_better`); refit.
   Views that do not fit (rms above ``max(0.1 px, 4 x median)``) are dropped one at a time
   and listed. Then every model up to the one fitted, in order, each from the previous
   one's optimum (:func:`calibrate.fit.nested_fits`: none ends above its submodel);
   ``auto`` (fitted as ``mei-radtan``) keeps the simplest that no richer one beats beyond
   chance and on held-out views by a practical amount (:func:`calibrate.fit.select_model`;
   docs/calibrate.md). A repeated image is used once (listed, warned).
4. Uncertainty: the covariance ``sigma^2 (J^T J)^+`` at the optimum (``sigma^2`` the residual
   variance), propagated to ``eps`` and ``f`` by the delta method. A centre known to worse
   than :data:`CENTRE_WARN_PX` is reported as poorly determined; where xi and k1 trade
   (:data:`calibrate.result.XI_K1_CORR`) xi, eps, f and k1 are reported not determined.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np

from calibrate.corners import (
    _gray,
    board_polarity,
    board_view,
    corner_support,
    corners_on_plane,
    detect_raw,
    find_board_anywhere,
    find_board_on_plane,
    find_subgrid_anywhere,
)
from calibrate.fit import (
    MIN_VIEWS,
    PARAMS,
    _adjust,
    _board_in_cam,
    _fit,
    _init_pose,
    _per_view,
    _pose_rms,
    _start_vector,
    _view_rms,
    board_points,
    choose_model,
    fitted_camera,
    intrinsics_of,
    nested_fits,
    select_model,
)

# MODELS, _poses, CENTRE_WARN_PX: re-exported (callers imported them from here before the
# split into calibrate.fit / calibrate.result / this pipeline)
from calibrate.fit import MODELS as MODELS
from calibrate.fit import _poses as _poses
from calibrate.images import MIN_SIDE, check_board
from calibrate.result import CENTRE_WARN_PX as CENTRE_WARN_PX
from calibrate.result import Calibration, _result
from calibrate.rim import find_rim
from scenes.errors import InputError

#: detection-and-fit rounds after the first fit
ROUNDS = 3
#: the parabolic start: the rim is imaged at this angle from the axis
START_RIM_DEG = 100.0


#: at most this many views start the model (a fit needs three; a few more steady it)
BOOT_VIEWS = 5


def calibrate(
    images,
    rows: int,
    cols: int,
    square: float,
    model: str = "auto",
    names=None,
    center=None,
    radius=None,
    radial: bool = False,
) -> Calibration:
    """Calibrate one catadioptric camera from images of a rows x cols (inner corners) board.

    Parameters
    ----------
    images : list of (H, W) or (H, W, 3) images, one size (any aspect ratio)
    rows, cols, square : the board's inner corners and square size (metres)
    model : ``auto``, ``ideal``, ``mei`` or ``mei-radtan`` (see the module docstring)
    names : the images' names as the user gave them (paths), for the per-view report
    center, radius : optional mirror-circle centre (x, y) and radius, pixels (else found)
    radial : old spelling of ``model="mei"``
    """
    if len(images) < MIN_VIEWS:
        raise InputError(f"need at least {MIN_VIEWS} images (10 or more recommended)")
    names = list(names) if names is not None else [f"view{k}" for k in range(len(images))]
    gray = [_gray(im) for im in images]
    if len({g.shape for g in gray}) != 1:
        raise InputError("all images must be of one size")
    H, W = gray[0].shape
    size = (W, H)
    check_board(rows, cols, square)
    _check_views(gray, names, center, radius)
    # an image given twice (byte-identical pixels) is one view: used once, said so
    same = _duplicates(gray)
    warnings = [f"{names[i]}: the same image as {names[j]}; used once" for i, j in same.items()]
    if same:
        keep = [i for i in range(len(gray)) if i not in same]
        duplicates = [
            {"image": names[i], "rms_px": None, "reason": f"the same image as {names[j]}"}
            for i, j in same.items()
        ]
        gray, names = [gray[i] for i in keep], [names[i] for i in keep]
        if len(gray) < MIN_VIEWS:
            raise InputError(
                f"need at least {MIN_VIEWS} different images; {len(gray)} after "
                f"{len(same)} repeated one(s)"
            )
    else:
        duplicates = []
    rim = find_rim(gray, center, radius)
    auto = model == "auto" and not radial
    model = "mei" if radial and model == "auto" else choose_model(model)
    obj = board_points(rows, cols, square)

    # 1. the boards where the raw image shows them (OpenCV's detectors, no model needed)
    raw = _each(gray, detect_raw, rows, cols)
    dets = {i: uv for i, (uv, _grid) in enumerate(raw) if uv is not None}
    #: parts of boards (cut by the frame or the rim) the raw image shows: placed in the
    #: board through the model once there is one
    grids = {i: grid for i, (uv, grid) in enumerate(raw) if uv is None and grid is not None}
    #: the real board's colours against the convention (placing parts and partial boards
    #: go by the board's own dark/light polarity)
    polarity = board_polarity([gray[i] for i in sorted(dets)], [dets[i] for i in sorted(dets)],
                              rows, cols)  # fmt: skip
    # a parabolic start from the rim
    a = math.radians(START_RIM_DEG)
    g0 = rim.radius * (math.cos(a) + 1.0) / math.sin(a)
    intr = {"xi": 1.0, "fx": g0, "fy": g0, "cx": rim.center[0], "cy": rim.center[1]}
    intr.update(k1=0.0, k2=0.0, p1=0.0, p2=0.0)
    if len(dets) < MIN_VIEWS:  # too few to start from: the full-pattern SB detector on the
        # images with a part, then virtual views of the start model
        for i in sorted(grids):
            uv, _grid = detect_raw(gray[i], rows, cols, whole_sb=True)
            if uv is not None:
                dets[i] = uv
                del grids[i]
    if len(dets) < MIN_VIEWS:
        cam0 = fitted_camera(intr, size, rim, margin=2.0)
        for i, g in enumerate(gray):
            if i not in dets:
                uv = find_board_anywhere(g, cam0, rows, cols)
                if uv is not None:
                    dets[i] = uv
    if len(dets) < MIN_VIEWS:
        raise InputError(
            f"the board was found in only {len(dets)} of {len(images)} images (check "
            f"--board; the mirror circle was taken at centre ({rim.center[0]:.0f}, "
            f"{rim.center[1]:.0f}) radius {rim.radius:.0f} px"
            f"{'' if rim.found else ', not measured'}: give --center X,Y --radius R if wrong)"
        )
    # 2. bootstrap: gamma by a 1-D search on the pose fits of a few views, then everything
    ids = sorted(dets)
    boot = ids[:: max(1, len(ids) // BOOT_VIEWS)][:BOOT_VIEWS]
    scales = np.geomspace(0.4, 2.5, 33)
    scores = {}

    def score(k):
        if k not in scores:
            trial = dict(intr, fx=g0 * scales[k], fy=g0 * scales[k])
            scores[k] = float(np.median(_view_rms(trial, size, [dets[i] for i in boot], obj)))
        return scores[k]

    # coarse to fine: every 4th scale, then the neighbours of the best (the same choice as
    # trying all 33 wherever the score has one minimum near it; 15 pose fits, not 33)
    k0 = min(range(0, 33, 4), key=score)
    k = min(range(max(0, k0 - 3), min(33, k0 + 4)), key=score)
    intr = start = dict(intr, fx=g0 * scales[k], fy=g0 * scales[k])
    sol, ids = _fit(intr, size, [dets[i] for i in ids], ids, obj, model)
    # 3. iterate with the current model: boards the raw image missed searched in virtual
    # views sized to the boards' extent, every board re-detected on its own plane (kept
    # where its corners fit better), refit
    rejected: list = []
    for rnd in range(ROUNDS):
        intr = intrinsics_of(sol.x, model)
        poses = sol.x[len(PARAMS[model]) :].reshape(-1, 6)
        try:
            cam = fitted_camera(intr, size, rim, margin=1.0)
        except InputError:
            break
        changed = False
        extent, band = _board_extent(poses, rows, cols, square)
        missing = [i for i in range(len(gray)) if i not in dets] if rnd == 0 else []
        if missing:  # once, with the bootstrapped model
            per = _per_view(sol, [dets[k] for k in ids])
            limit = max(OUTLIER_PX, 4.0 * float(np.median(per)))

            found = _each(
                [(gray[i], grids.get(i)) for i in missing],
                _search_missing,
                (cam, rows, cols, square, obj, extent, band, intr, size, limit, polarity),
            )
            for i, uv in zip(missing, found, strict=True):
                if uv is not None:
                    dets[i] = uv
                    changed = True
        pose_of = dict(zip(ids, poses, strict=True))
        todo = [i for i in sorted(dets) if i in pose_of]
        items = [(gray[i], dets[i], pose_of[i]) for i in todo]
        args = (cam, intr, rows, cols, square, obj, polarity)
        for i, uv in zip(todo, _each(items, _plane_corners, args), strict=True):
            if uv is not None:
                dets[i] = uv
                changed = True
        ids_all = sorted(dets)
        p = _start_vector(sol, ids, ids_all, intr, size, dets, obj, model)
        sol = _adjust(obj, [dets[i] for i in ids_all], p, model)
        ids = ids_all
        if _drop_outliers(sol, ids, dets):
            sol = _adjust(obj, [dets[i] for i in ids], sol.x, model)
        elif not changed:
            break
    sol, ids = _reject(sol, obj, dets, ids, model, rejected, names)
    # the xi - focal - k1 valley is flat: a fit that wandered along it while other views
    # were in play can stall there; a fresh start on the final corners, keep the better
    # (``auto``: the nested fits below are such fresh starts, through the simpler models;
    # measured on both real sets and seven synthetic ones: the same result, 0.15 s less)
    if not auto:
        try:
            fresh, ids2 = _fit(start, size, [dets[i] for i in ids], ids, obj, model)
            if ids2 == ids and fresh.cost < sol.cost:
                sol = fresh
        except InputError:
            pass
    # every model nested in the one fitted, each from its submodel's optimum: none ends
    # above its submodel's cost; ``auto`` keeps the simplest one not beaten in practice
    obs = [dets[i] for i in ids]
    fits = nested_fits(sol, obj, obs, model)
    choice = None
    if auto:
        model, choice = select_model(fits, obj, obs)
    sol = fits[model]
    cal = _result(sol, ids, dets, obj, model, size, rim, rejected, names, choice, warnings)
    cal.rejected.extend(duplicates)
    return cal


def _plane_corners(item, args):
    """One view's corners re-detected on its board's plane (through the current model and
    the view's fitted pose); the present corners where those fit clearly better. Either way
    the corners whose squares are not all inside the mirror are left out (the rim pulls
    them, whichever detector found them). None: nothing to change."""
    g, old, q = item
    cam, intr, rows, cols, square, obj, polarity = args
    R, _ = cv2.Rodrigues(q[:3])
    b = _board_in_cam(R, q[3:], rows, cols, square)
    bv = board_view(cam, np.eye(4), b, 16.0)  # one plane map for the three uses
    support = corner_support(cam, np.eye(4), b, bv=bv)
    kept = np.where(support[:, None], old, np.nan)
    if np.isfinite(kept[:, 0]).sum() < MIN_PARTIAL * len(kept):
        kept = old  # the pose is too rough to judge the rim by
    uv = find_board_on_plane(g, cam, np.eye(4), b, bv=bv)
    if uv is not None:
        uv = np.where(support[:, None], uv, np.nan)
    else:  # a partial board: the corners it shows
        uv, _ = corners_on_plane(g, cam, np.eye(4), b, bv=bv, polarity=polarity)
        if np.isfinite(uv[:, 0]).sum() < MIN_PARTIAL * len(uv):
            uv = None
    if uv is not None and _better(intr, uv, kept, q, obj):
        return uv
    same = np.array_equal(np.isfinite(kept[:, 0]), np.isfinite(old[:, 0]))
    return None if same else kept


def _search_missing(item, args):
    """A board the raw image did not show whole: the part it showed (``grid``) placed in
    the board through the current model (:func:`place_grid`), else searched in virtual views
    of the model sized to the boards' extent (whole, else partial). A partial board from the
    virtual views must fit the current model as well as the others do, within ``limit`` px
    (a misdetection there is possible); a placed raw part is taken as it is (the raw detector
    found the rectangle and the board's polarity confirmed its place; the bootstrapped model
    is still rough where such boards lie -- MiniOmni12 fits it at 1.6 px, the final model at
    0.6 px -- and the final rejection judges every view with the final model)."""
    g, grid = item
    cam, rows, cols, square, obj, extent, band, intr, size, limit, polarity = args
    if grid is not None:
        rays, ok = cam.unproject(grid.reshape(-1, 2))
        rays = np.where(ok[:, None], rays, np.nan).reshape(grid.shape[0], grid.shape[1], 3)
        uv = place_grid(g, cam, rows, cols, square, obj, rays, grid, polarity)
        if uv is not None:
            return uv
    uv = find_board_anywhere(g, cam, rows, cols, thorough=False, extent=extent, band=band)
    if uv is None:
        uv = find_partial_board(g, cam, rows, cols, square, obj, extent, band, polarity)
        if uv is not None and _view_rms(intr, size, [uv], obj)[0] > limit:
            uv = None
    return uv


def _check_views(gray, names, center, radius):
    """Refused before any work: an image smaller than a board can be seen in, a mirror
    circle outside the frame."""
    H, W = gray[0].shape
    if min(W, H) < MIN_SIDE:
        raise InputError(f"images are {W}x{H}: at least {MIN_SIDE} px a side needed")
    if center is not None and not (0 <= center[0] <= W - 1 and 0 <= center[1] <= H - 1):
        raise InputError(f"--center ({center[0]:g}, {center[1]:g}) is outside the {W}x{H} image")
    if radius is not None and not (0 < radius <= math.hypot(W, H)):
        raise InputError(f"--radius {radius:g} px does not fit a {W}x{H} image")


def _duplicates(gray) -> dict:
    """Images whose pixels repeat an earlier one's: {index: index of its first copy} (one
    view counted twice would weigh it double and fake the fit's confidence)."""
    import hashlib

    seen, same = {}, {}
    for k, g in enumerate(gray):
        h = hashlib.sha256(np.ascontiguousarray(g).tobytes()).digest()
        if h in seen:
            same[k] = seen[h]
        else:
            seen[h] = k
    return same


def _each(items, fn, *args):
    """``[fn(x, *args) for x in items]`` on a thread per core (OpenCV's detectors release
    the GIL; each item is independent, so the results do not depend on the threads)."""
    n = min(len(items), os.cpu_count() or 1)
    if n <= 1:
        return [fn(x, *args) for x in items]
    with ThreadPoolExecutor(n) as ex:
        return list(ex.map(lambda x: fn(x, *args), items))


def _board_extent(poses, rows, cols, square):
    """(extent, band) of the fitted boards: the largest angular half-extent (half the
    diagonal over the distance, radians; the scan views are sized to it) and the range of
    their centres' angles from the axis (where a missing board is looked for)."""
    half = 0.5 * square * math.hypot(cols + 1, rows + 1)
    t = np.asarray(poses, dtype=float).reshape(-1, 6)[:, 3:]
    d = np.linalg.norm(t, axis=1)
    phi = np.arccos(np.clip(t[:, 2] / np.maximum(d, 1e-12), -1.0, 1.0))
    return float(np.max(np.arctan2(half, np.maximum(d, 1e-9)))), (
        float(phi.min()),
        float(phi.max()),
    )


def _better(intr, new, old, q, obj) -> bool:
    """Per view, by measurement: the plane corners ``new`` replace the raw ``old`` unless
    they fit the current model (pose refitted, over the corners both have) clearly worse --
    by more than the rms's own scatter, a factor ``1 + 1/sqrt(n)`` -- or keep too few
    corners. (The model was fitted to ``old``: a plain comparison would favour them.)"""
    both = np.isfinite(new[:, 0]) & np.isfinite(old[:, 0])
    if both.sum() < 4:
        return False
    a = _pose_rms(intr, np.where(both[:, None], new, np.nan), obj, q)
    b = _pose_rms(intr, np.where(both[:, None], old, np.nan), obj, q)
    n_new, n_old = int(np.isfinite(new[:, 0]).sum()), int(np.isfinite(old[:, 0]).sum())
    return a <= b * (1.0 + 1.0 / math.sqrt(both.sum())) and n_new >= 0.9 * n_old


#: a partial board is used when at least this fraction of its corners is seen
MIN_PARTIAL = 0.5


def find_partial_board(
    gray, cam, rows, cols, square, obj, extent=None, band=None, polarity: float = 1.0
):
    """A board with corners missing (beyond the rim, hidden): its largest fully visible
    rectangle of corners in the model's virtual views
    (:func:`calibrate.corners.find_subgrid_anywhere`) placed in the board
    (:func:`place_grid`). Returns (rows*cols, 2) pixels with NaN rows for the corners not
    seen, or None (fewer than ``MIN_PARTIAL`` of them)."""
    found = find_subgrid_anywhere(
        gray, cam, max(2, rows // 2), max(2, cols // 2), extent=extent, band=band
    )
    if found is None:
        return None
    rays, (sr, sc) = found
    return place_grid(
        gray, cam, rows, cols, square, obj, rays.reshape(sr, sc, 3), polarity=polarity
    )


#: placements of a part re-scored on the full plane view (the best by the coarse score)
PLACE_RESCORE = 3


def place_grid(gray, cam, rows, cols, square, obj, grid, pixels=None, polarity: float = 1.0):
    """A rectangle of a board's corners (``grid``: (n_rows, n_cols, 3) unit rays, row-major
    as OpenCV found them; NaN where unknown) placed in the board every possible way
    (offsets, either end first, either axis): each placement gives a pose, and the pose
    whose predicted corners show the board's own dark/light polarity best wins
    (:func:`calibrate.corners.corners_on_plane`). ``pixels`` (n_rows, n_cols, 2): the
    rectangle's own corners in the image (raw detections), kept for the corners they give.

    Returns (rows*cols, 2) pixels with NaN rows for the corners not seen, or None (fewer
    than ``MIN_PARTIAL`` of them)."""
    full = np.arange(rows * cols).reshape(rows, cols)
    pix = None if pixels is None else np.asarray(pixels, dtype=float)
    cands = []
    for t in (False, True):
        g = grid.transpose(1, 0, 2) if t else grid
        px = None if pix is None else (pix.transpose(1, 0, 2) if t else pix)
        gr, gc = g.shape[:2]
        if gr > rows or gc > cols:
            continue
        for fr, fc in ((1, 1), (-1, 1), (1, -1), (-1, -1)):
            rr = g[::fr, ::fc].reshape(-1, 3)
            for orow in range(rows - gr + 1):
                for ocol in range(cols - gc + 1):
                    ids = full[orow : orow + gr, ocol : ocol + gc].ravel()
                    try:
                        rvec, tv = _init_pose(rr, obj[ids])
                    except (InputError, cv2.error):
                        continue
                    R, _ = cv2.Rodrigues(rvec)
                    if R[:, 2] @ tv <= 0:  # a mirrored placement: the board seen from behind
                        continue
                    b = _board_in_cam(R, tv, rows, cols, square)
                    # ranked on a coarse plane view (8 px a square: a quarter of the work)
                    _uv, score = corners_on_plane(
                        gray, cam, np.eye(4), b, px_per_square=8.0, polarity=polarity
                    )
                    own = None if px is None else (ids, px[::fr, ::fc].reshape(-1, 2))
                    cands.append((score, len(cands), b, own))
    if not cands:
        return None
    best = None
    for _score, _k, b, own in sorted(cands, key=lambda c: (-c[0], c[1]))[:PLACE_RESCORE]:
        uv, score = corners_on_plane(gray, cam, np.eye(4), b, polarity=polarity)
        if best is None or score > best[0]:
            best = (score, uv, own)
    uv = best[1]
    if best[2] is not None:  # the raw corners where the placement sees a corner too
        ids, own = best[2]
        seen = np.isfinite(uv[ids, 0])
        uv[ids[seen]] = own[seen]
    if np.isfinite(uv[:, 0]).sum() < MIN_PARTIAL * rows * cols:
        return None
    return uv


#: a corner is left out when its residual exceeds max(OUTLIER_PX, OUTLIER_K x the rms)
OUTLIER_PX = 0.5
OUTLIER_K = 6.0


def _drop_outliers(sol, ids, dets):
    """Leave out single corners that do not fit (a corner against the rim, a smudge): NaN in
    ``dets``. Returns how many were dropped."""
    r = np.linalg.norm(sol.fun.reshape(len(ids), -1, 2), axis=2)
    used = np.stack([np.isfinite(dets[i][:, 0]) for i in ids])
    rms = math.sqrt(float(np.sum(r[used] ** 2)) / max(1, int(used.sum())))
    bad = used & (r > max(OUTLIER_PX, OUTLIER_K * rms))
    for k, i in enumerate(ids):
        if bad[k].any():
            dets[i] = dets[i].copy()
            dets[i][bad[k]] = np.nan
    return int(bad.sum())


def _reject(sol, obj, dets, ids, model, rejected, names):
    """Drop views that do not fit (a misdetection, a board half cut by the rim), one at a
    time, refitting after each: rms above max(0.1 px, 4 x the median view's)."""
    n_i = len(PARAMS[model])
    while len(ids) > MIN_VIEWS:
        per = _per_view(sol, [dets[i] for i in ids])
        worst = int(np.argmax(per))
        if per[worst] <= max(0.1, 4.0 * float(np.median(per))):
            break
        rejected.append(
            {
                "image": names[ids[worst]],
                "rms_px": float(per[worst]),
                "reason": f"does not fit: {per[worst]:.3f} px vs median {np.median(per):.3f} px",
            }
        )
        keep = [k for k in range(len(ids)) if k != worst]
        x = np.concatenate([sol.x[:n_i], sol.x[n_i:].reshape(-1, 6)[keep].ravel()])
        ids = [ids[k] for k in keep]
        sol = _adjust(obj, [dets[i] for i in ids], x, model)
    return sol, ids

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
   and listed. ``auto``: the fit runs with ``mei-radtan``, then the simplest model whose
   residual is not worse beyond its noise is kept (:func:`_simplest_model`).
4. Uncertainty: the covariance ``sigma^2 (J^T J)^+`` at the optimum (``sigma^2`` the residual
   variance), propagated to ``eps`` and ``f`` by the delta method. A centre known to worse
   than :data:`CENTRE_WARN_PX` is reported as poorly determined.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from calibrate.corners import (
    _gray,
    board_view,
    corner_support,
    corners_on_plane,
    detect_raw,
    find_board_anywhere,
    find_board_on_plane,
    find_subgrid_anywhere,
)
from calibrate.images import MIN_SIDE, check_board
from calibrate.rim import Rim, find_rim
from scenes.camera import (
    MeiCamera,
    ValidMask,
    eccentricity_from_xi,
    focal_from_gamma,
    mei_distort,
    mei_project,
)
from scenes.errors import InputError
from scenes.targets import Checkerboard

MIN_VIEWS = 3
MODELS = ("ideal", "mei", "mei-radtan")
#: parameters fitted by each model, in the order of the parameter vector
PARAMS = {
    "ideal": ("xi", "gamma", "cx", "cy"),
    "mei": ("xi", "fx", "fy", "cx", "cy", "k1", "k2"),
    "mei-radtan": ("xi", "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"),
}
#: a principal point known worse than this (1 sigma, px) is flagged in the result
CENTRE_WARN_PX = 0.2
#: detection-and-fit rounds after the first fit
ROUNDS = 3
#: the parabolic start: the rim is imaged at this angle from the axis
START_RIM_DEG = 100.0


def board_points(rows, cols, square):
    """Board-frame corner coordinates (z = 0, x right, y down), row-major, (rows*cols, 3)."""
    r, c = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    return np.stack(
        [
            (c.ravel() - (cols - 1) / 2) * square,
            (r.ravel() - (rows - 1) / 2) * square,
            np.zeros(rows * cols),
        ],
        -1,
    )


def _init_pose(rays, obj):
    """Board pose (rvec, tvec: board -> camera) from unit rays of its corners."""
    m = np.nanmean(rays, axis=0)
    m /= np.linalg.norm(m)
    x = np.cross([0.0, 1.0, 0.0], m) if abs(m[1]) < 0.9 else np.cross([1.0, 0, 0], m)
    x /= np.linalg.norm(x)
    y = np.cross(m, x)
    V = np.stack([x, y, m], 0)  # camera -> virtual frame looking along m
    q = rays @ V.T
    keep = np.isfinite(q).all(axis=1) & (q[:, 2] > 1e-6)
    if keep.sum() < 4:
        raise InputError("could not initialise a board pose")
    img = (q[keep, :2] / q[keep, 2:3]).astype(np.float64)
    ok, rvec, tvec = cv2.solvePnP(
        obj[keep].astype(np.float64), img, np.eye(3), None, flags=cv2.SOLVEPNP_ITERATIVE
    )
    if not ok:
        raise InputError("could not initialise a board pose")
    Rv, _ = cv2.Rodrigues(rvec)
    R = V.T @ Rv
    t = V.T @ tvec.ravel()
    return cv2.Rodrigues(R)[0].ravel(), t


# --------------------------------------------------------------------------- parameters
def intrinsics_of(p, model) -> dict:
    """Named intrinsics (xi, fx, fy, cx, cy, k1, k2, p1, p2) of a parameter vector."""
    d = dict(zip(PARAMS[model], (float(x) for x in p[: len(PARAMS[model])]), strict=True))
    if model == "ideal":
        d["fx"] = d["fy"] = d.pop("gamma")
    for k in ("k1", "k2", "p1", "p2"):
        d.setdefault(k, 0.0)
    return d


def params_of(intr: dict, model) -> np.ndarray:
    d = dict(intr)
    if model == "ideal":
        d["gamma"] = 0.5 * (d["fx"] + d["fy"])
    return np.array([d.get(k, 0.0) for k in PARAMS[model]], dtype=float)


def project_points(P_cam, intr: dict):
    """Mei's projection with radial-tangential distortion, no view checks (for the fit):
    :func:`scenes.camera.mei_project` to the normalized plane, then
    :func:`scenes.camera.mei_distort` and ``K`` (skew 0), as :meth:`MeiCamera.project`."""
    m = mei_project(P_cam, intr["xi"], 1.0, 0.0, 0.0)
    xd, yd = mei_distort(m[:, 0], m[:, 1], intr["k1"], intr["k2"], intr["p1"], intr["p2"])
    return np.stack([intr["fx"] * xd + intr["cx"], intr["fy"] * yd + intr["cy"]], -1)


def board_points_in_cameras(poses, obj) -> np.ndarray:
    """Board corners in the camera frame for every view: (n_views * n, 3), view-major.
    ``poses`` (n_views, 6): rotation vector then translation (board -> camera)."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 6)
    R = Rotation.from_rotvec(poses[:, :3]).as_matrix()
    return (np.einsum("vij,nj->vni", R, obj) + poses[:, None, 3:]).reshape(-1, 3)


def _residuals(p, obj, obs, model):
    """Reprojection residuals of all views at once, (2 * n_views * n,). ``obs`` is the
    stacked (n_views * n, 2) corners, NaN where a corner is left out (outlier, rim)."""
    n_i = len(PARAMS[model])
    intr = intrinsics_of(p, model)
    r = project_points(board_points_in_cameras(p[n_i:], obj), intr) - obs
    r[np.isnan(obs)] = 0.0
    return np.where(np.isfinite(r), r, 1e3).ravel()  # a point behind the mirror: large


def _jacobian(p, obj, obs, model):
    """Forward-difference Jacobian (dense), grouped: each intrinsic alone, then each of the
    six pose components of every view at once (views do not share residuals)."""
    n_i = len(PARAMS[model])
    n_v = (len(p) - n_i) // 6
    f0 = _residuals(p, obj, obs, model)
    row_view = np.repeat(np.arange(n_v), len(f0) // max(1, n_v))
    return grouped_jacobian(lambda q: _residuals(q, obj, obs, model), p, f0, n_i, row_view)


def grouped_jacobian(residuals, p, f0, n_single: int, row_group) -> np.ndarray:
    """Forward-difference Jacobian (dense) of ``residuals`` at ``p`` (``f0`` its value):
    each of the first ``n_single`` parameters alone, then the six pose components of every
    group at once (parameters ``n_single + 6 g + c``; groups share no residual rows: row r
    belongs to group ``row_group[r]``). Intrinsic and rig calibration both use it."""
    J = np.zeros((len(f0), len(p)))
    for c in range(n_single):
        h = _FD_STEP * max(1.0, abs(p[c]))
        q = p.copy()
        q[c] += h
        J[:, c] = (residuals(q) - f0) / h
    n_g = (len(p) - n_single) // 6
    rows = np.arange(len(f0))
    for c in range(6):
        cols = n_single + 6 * np.arange(n_g) + c
        h = _FD_STEP * np.maximum(1.0, np.abs(p[cols]))
        q = p.copy()
        q[cols] += h
        J[rows, cols[row_group]] = (residuals(q) - f0) / h[row_group]
    return J


_FD_STEP = 1.5e-8


def _adjust(obj, obs, p0, model, max_nfev=2000):
    stacked = np.concatenate(obs).astype(float)
    return least_squares(
        _residuals,
        p0,
        jac=_jacobian,
        args=(obj, stacked, model),
        method="lm",  # MINPACK's QR: small dense problems, no BLAS threads to contend for
        x_scale="jac",
        xtol=1e-12,
        ftol=1e-12,
        max_nfev=max_nfev,
    )


def fitted_camera(intr, size, rim: Rim | None, margin=0.0) -> MeiCamera:
    mask = None
    if rim is not None:
        mask = ValidMask(
            rim.center,
            max(1.0, rim.radius - margin),
            rim.dead_radius + margin if rim.dead_radius > 0 else 0.0,
        )
    return MeiCamera(**intr, width=size[0], height=size[1], mask=mask)


def _poses(intr, size, obs, obj):
    """Initial poses of each view's board under intrinsics ``intr`` (None where impossible)."""
    cam = fitted_camera(intr, size, None)
    out = []
    for uv in obs:
        rays, _ok = cam.unproject(uv)
        try:
            out.append(np.concatenate(_init_pose(rays, obj)))
        except (InputError, cv2.error, ValueError):
            out.append(None)
    return out


def _view_rms(intr, size, obs, obj):
    """Per-view reprojection rms after a pose-only fit under fixed intrinsics."""
    res = []
    for uv, q in zip(obs, _poses(intr, size, obs, obj), strict=True):
        if q is None:
            res.append(np.inf)
            continue
        R, _ = cv2.Rodrigues(q[:3])
        e = project_points(obj @ R.T + q[3:], intr) - uv
        res.append(float(np.sqrt(np.nanmean(np.sum(e**2, axis=1)))))
    return np.array(res)


# --------------------------------------------------------------------------- the result
@dataclass
class Calibration:
    camera: MeiCamera
    model: str
    rms_px: float
    std: dict
    views: list  # [{"image", "rms_px", "corners"}]
    rejected: list = field(default_factory=list)  # [{"image", "rms_px" or None, "reason"}]
    rim: Rim | None = None
    warnings: list = field(default_factory=list)
    poses: list = field(default_factory=list)  # (rvec, tvec) board -> camera per used view

    @property
    def xi(self) -> float:
        return self.camera.xi

    @property
    def gamma(self) -> float:
        return 0.5 * (self.camera.fx + self.camera.fy)

    @property
    def cx(self) -> float:
        return self.camera.cx

    @property
    def cy(self) -> float:
        return self.camera.cy

    @property
    def size(self) -> tuple[int, int]:
        return self.camera.size

    @property
    def eccentricity(self) -> float | None:
        """The hyperbolic mirror's eccentricity (None for ``xi >= 1``: no hyperbola)."""
        return float(eccentricity_from_xi(self.xi)) if 0 < self.xi < 1 else None

    @property
    def f(self) -> float | None:
        e = self.eccentricity
        return float(focal_from_gamma(self.gamma, e)) if e is not None else None

    def to_dict(self) -> dict:
        c = self.camera
        W, H = c.size
        K = c.K.tolist()
        return {
            "model": self.model,
            "camera": c.to_dict(),
            "eccentricity": self.eccentricity,
            "xi": c.xi,
            "gamma": self.gamma,
            "f": self.f,
            "principal_point": [c.cx, c.cy],
            "radial": [c.k1, c.k2],
            "distortion": {"k1": c.k1, "k2": c.k2, "p1": c.p1, "p2": c.p2},
            "rms_px": self.rms_px,
            "std": self.std,
            "image_size": W if W == H else [W, H],
            "size": [W, H],
            "mask": None if c.mask is None else c.mask.to_dict(),
            "views": self.views,
            "views_rejected": self.rejected,
            "warnings": self.warnings,
            "opencv_omnidir": {
                "K": K,
                "xi": c.xi,
                "D": [c.k1, c.k2, c.p1, c.p2],
                "image_size": [W, H],
            },
        }


# --------------------------------------------------------------------------- calibration
def choose_model(model: str, size=None, rim: Rim | None = None) -> str:
    """The model the fit uses: the one asked for; ``auto`` fits ``mei-radtan`` (the most
    general) and :func:`_simplest_model` then keeps the simplest model the data do not
    reject."""
    if model == "auto":
        return "mei-radtan"
    if model not in MODELS:
        raise InputError(f"--model must be one of auto, {', '.join(MODELS)}; got {model!r}")
    return model


#: ``auto`` keeps a simpler model unless its residual exceeds the full model's by more than
#: chance allows: the likelihood-ratio statistic (SSR_simple - SSR_full) / sigma^2 above the
#: chi-square quantile at this level (degrees of freedom: the parameters dropped)
MODEL_TEST_P = 1e-3


def _simplest_model(sol, obj, dets, ids, full):
    """``auto``: ``ideal``, then ``mei``, each refitted on the final corners from the full
    fit; the first whose residual increase is within its noise (:data:`MODEL_TEST_P`) is
    kept, else the full model. Returns (model, solution)."""
    from scipy.special import chdtri  # chi-square quantile (scipy.stats: 0.5 s to import)

    obs = [dets[i] for i in ids]
    n_i = len(PARAMS[full])
    m = 2 * sum(int(np.isfinite(o[:, 0]).sum()) for o in obs)
    ssr = 2.0 * sol.cost
    s2 = ssr / max(1, m - len(sol.x))
    intr = intrinsics_of(sol.x, full)
    for simple in MODELS[: MODELS.index(full)]:
        start = dict(intr, k1=0.0, k2=0.0, p1=0.0, p2=0.0)
        p = np.concatenate([params_of(start, simple), sol.x[n_i:]])
        alt = _adjust(obj, obs, p, simple)
        dof = n_i - len(PARAMS[simple])
        if (2.0 * alt.cost - ssr) / max(s2, 1e-300) <= chdtri(dof, MODEL_TEST_P):
            return simple, alt
    return full, sol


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
    rim = find_rim(gray, center, radius)
    auto = model == "auto" and not radial
    model = "mei" if radial and model == "auto" else choose_model(model)
    obj = board_points(rows, cols, square)

    # 1. the boards where the raw image shows them (OpenCV's detectors, no model needed)
    dets = {i: uv for i, uv in enumerate(_each(gray, detect_raw, rows, cols)) if uv is not None}
    # a parabolic start from the rim
    a = math.radians(START_RIM_DEG)
    g0 = rim.radius * (math.cos(a) + 1.0) / math.sin(a)
    intr = {"xi": 1.0, "fx": g0, "fy": g0, "cx": rim.center[0], "cy": rim.center[1]}
    intr.update(k1=0.0, k2=0.0, p1=0.0, p2=0.0)
    if len(dets) < MIN_VIEWS:  # too few to start from: virtual views of the start model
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
    best = None
    for s in np.geomspace(0.4, 2.5, 33):
        trial = dict(intr, fx=g0 * s, fy=g0 * s)
        score = float(np.median(_view_rms(trial, size, [dets[i] for i in boot], obj)))
        if best is None or score < best[0]:
            best = (score, trial)
    intr = start = best[1]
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
                [gray[i] for i in missing],
                _search_missing,
                (cam, rows, cols, square, obj, extent, band, intr, size, limit),
            )
            for i, uv in zip(missing, found, strict=True):
                if uv is not None:
                    dets[i] = uv
                    changed = True
        pose_of = dict(zip(ids, poses, strict=True))
        todo = [i for i in sorted(dets) if i in pose_of]
        items = [(gray[i], dets[i], pose_of[i]) for i in todo]
        args = (cam, intr, rows, cols, square, obj)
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
    try:
        fresh, ids2 = _fit(start, size, [dets[i] for i in ids], ids, obj, model)
        if ids2 == ids and fresh.cost < sol.cost:
            sol = fresh
    except InputError:
        pass
    if auto:
        model, sol = _simplest_model(sol, obj, dets, ids, model)
    return _result(sol, ids, dets, obj, model, size, rim, rejected, names)


def _plane_corners(item, args):
    """One view's corners re-detected on its board's plane (through the current model and
    the view's fitted pose); the present corners where those fit clearly better. Either way
    the corners whose squares are not all inside the mirror are left out (the rim pulls
    them, whichever detector found them). None: nothing to change."""
    g, old, q = item
    cam, intr, rows, cols, square, obj = args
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
        uv, _ = corners_on_plane(g, cam, np.eye(4), b, bv=bv)
        if np.isfinite(uv[:, 0]).sum() < MIN_PARTIAL * len(uv):
            uv = None
    if uv is not None and _better(intr, uv, kept, q, obj):
        return uv
    same = np.array_equal(np.isfinite(kept[:, 0]), np.isfinite(old[:, 0]))
    return None if same else kept


def _search_missing(g, args):
    """A board the raw image missed, in virtual views of the current model sized to the
    boards' extent (whole, else partial: a partial board must fit the current model as
    well as the others do, within ``limit`` px)."""
    cam, rows, cols, square, obj, extent, band, intr, size, limit = args
    uv = find_board_anywhere(g, cam, rows, cols, thorough=False, extent=extent, band=band)
    if uv is None:
        uv = find_partial_board(g, cam, rows, cols, square, obj, extent, band)
        if uv is not None and _view_rms(intr, size, [uv], obj)[0] > limit:
            uv = None
    return uv


def _check_views(gray, names, center, radius):
    """Refused before any work: an image smaller than a board can be seen in, the same image
    twice (one view counted as many), a mirror circle outside the frame."""
    import hashlib

    H, W = gray[0].shape
    if min(W, H) < MIN_SIDE:
        raise InputError(f"images are {W}x{H}: at least {MIN_SIDE} px a side needed")
    seen = {}
    for g, n in zip(gray, names, strict=True):
        h = hashlib.sha256(np.ascontiguousarray(g).tobytes()).digest()
        if h in seen:
            raise InputError(f"{n}: the same image as {seen[h]} (each view once)")
        seen[h] = n
    if center is not None and not (0 <= center[0] <= W - 1 and 0 <= center[1] <= H - 1):
        raise InputError(f"--center ({center[0]:g}, {center[1]:g}) is outside the {W}x{H} image")
    if radius is not None and not (0 < radius <= math.hypot(W, H)):
        raise InputError(f"--radius {radius:g} px does not fit a {W}x{H} image")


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


def _pose_rms(intr, uv, obj, q):
    """rms reprojection (px) of one view's corners (NaN rows left out) after a pose-only fit
    from pose ``q`` under fixed intrinsics; inf when fewer than 4 corners."""
    ok = np.isfinite(uv[:, 0])
    if ok.sum() < 4:
        return np.inf
    o, u = obj[ok], uv[ok]

    def res(x):
        R = Rotation.from_rotvec(x[:3]).as_matrix()
        r = project_points(o @ R.T + x[3:], intr) - u
        return np.where(np.isfinite(r), r, 1e3).ravel()

    sol = least_squares(res, np.asarray(q, dtype=float), method="lm", xtol=1e-6, ftol=1e-6)
    return float(np.sqrt(2.0 * sol.cost / ok.sum()))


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


def find_partial_board(gray, cam, rows, cols, square, obj, extent=None, band=None):
    """A board with corners missing (beyond the rim, hidden): its largest fully visible
    rectangle of corners (:func:`calibrate.corners.find_subgrid_anywhere`) is placed in the
    board every possible way (offsets, either end first, either axis), each placement gives
    a pose, and the pose whose predicted corners show the board's own polarity best wins
    (:func:`calibrate.corners.corners_on_plane`). Returns (rows*cols, 2) pixels with NaN rows
    for the corners not seen, or None (fewer than ``MIN_PARTIAL`` of them)."""
    found = find_subgrid_anywhere(
        gray, cam, max(2, rows // 2), max(2, cols // 2), extent=extent, band=band
    )
    if found is None:
        return None
    rays, (sr, sc) = found
    grid = rays.reshape(sr, sc, 3)
    full = np.arange(rows * cols).reshape(rows, cols)
    best = None
    for g in (grid, grid.transpose(1, 0, 2)):
        gr, gc = g.shape[:2]
        if gr > rows or gc > cols:
            continue
        for order in (g, g[::-1], g[:, ::-1], g[::-1, ::-1]):
            rr = order.reshape(-1, 3)
            for orow in range(rows - gr + 1):
                for ocol in range(cols - gc + 1):
                    ids = full[orow : orow + gr, ocol : ocol + gc].ravel()
                    try:
                        rvec, t = _init_pose(rr, obj[ids])
                    except (InputError, cv2.error):
                        continue
                    R, _ = cv2.Rodrigues(rvec)
                    if R[:, 2] @ t <= 0:  # a mirrored placement: the board seen from behind
                        continue
                    b = _board_in_cam(R, t, rows, cols, square)
                    uv, score = corners_on_plane(gray, cam, np.eye(4), b)
                    if best is None or score > best[0]:
                        best = (score, uv)
    if best is None or np.isfinite(best[1][:, 0]).sum() < MIN_PARTIAL * rows * cols:
        return None
    return best[1]


def _fit(intr, size, obs, ids, obj, model):
    """Poses under ``intr``, then the joint fit; views whose pose cannot start are dropped."""
    poses = _poses(intr, size, obs, obj)
    keep = [k for k, q in enumerate(poses) if q is not None]
    if len(keep) < MIN_VIEWS:
        raise InputError("could not initialise the board poses")
    p = np.concatenate([params_of(intr, model), *[poses[k] for k in keep]])
    sol = _adjust(obj, [obs[k] for k in keep], p, model)
    return sol, [ids[k] for k in keep]


def _start_vector(sol, ids, ids_all, intr, size, dets, obj, model):
    """The previous fit's parameters, with initial poses for views found since."""
    n_i = len(PARAMS[model])
    old = dict(zip(ids, sol.x[n_i:].reshape(-1, 6), strict=True))
    new = [i for i in ids_all if i not in old]
    if new:
        for i, q in zip(new, _poses(intr, size, [dets[i] for i in new], obj), strict=True):
            if q is not None:
                old[i] = q
    missing = [i for i in ids_all if i not in old]
    for i in missing:
        ids_all.remove(i)
    return np.concatenate([sol.x[:n_i], *[old[i] for i in ids_all]])


def _per_view(sol, obs):
    """rms reprojection error of each view over its corners in use, pixels."""
    r = np.sum(sol.fun.reshape(len(obs), -1, 2) ** 2, axis=2)
    n = np.array([max(1, int(np.isfinite(o[:, 0]).sum())) for o in obs])
    return np.sqrt(r.sum(axis=1) / n)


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


def _result(sol, ids, dets, obj, model, size, rim, rejected, names):
    n_i = len(PARAMS[model])
    intr = intrinsics_of(sol.x, model)
    cam = fitted_camera(intr, size, rim)
    per = _per_view(sol, [dets[i] for i in ids])
    n_used = sum(int(np.isfinite(dets[i][:, 0]).sum()) for i in ids)
    rms = float(np.sqrt(np.sum(sol.fun**2) / max(1, n_used)))
    views = [
        {
            "image": names[i],
            "rms_px": float(r),
            "corners": [None if np.isnan(c[0]) else [float(c[0]), float(c[1])] for c in dets[i]],
        }
        for i, r in zip(ids, per, strict=True)
    ]
    used = {names[i] for i in ids}
    gone = {r["image"] for r in rejected}
    rejected = rejected + [
        {"image": n, "rms_px": None, "reason": "board not found"}
        for n in names
        if n not in used and n not in gone
    ]
    std, corr = _uncertainty(sol, model, 2 * n_used)
    warnings = []
    if rim is not None and not rim.found:
        warnings.append(
            f"mirror rim not measured in the images: the valid mask is the frame's inscribed "
            f"circle, centre ({rim.center[0]:.1f}, {rim.center[1]:.1f}) radius "
            f"{rim.radius:.1f} px; give --center X,Y --radius R to set it"
        )
    s_c = max(std["cx"], std["cy"])
    if s_c > CENTRE_WARN_PX:
        warnings.append(
            f"principal point poorly determined: +-({std['cx']:.2f}, {std['cy']:.2f}) px "
            "(1 sigma); add views spread all around the mirror, near its rim and its centre"
        )
    if model != "ideal" and abs(corr.get("xi_k1", 0.0)) > 0.99:
        warnings.append(
            f"xi and k1 are nearly interchangeable here (correlation {corr['xi_k1']:.3f}): "
            "their individual values are uncertain, the projection is not"
        )
    poses = [(q[:3].tolist(), q[3:].tolist()) for q in sol.x[n_i:].reshape(-1, 6)]
    return Calibration(cam, model, rms, std, views, rejected, rim, warnings, poses)


def _uncertainty(sol, model, m):
    """1-sigma of the intrinsics (and eps, f) from ``sigma^2 (J^T J)^+`` at the optimum;
    ``m`` residuals in use (corners left out contribute none)."""
    J = sol.jac.toarray() if hasattr(sol.jac, "toarray") else np.asarray(sol.jac)
    n = J.shape[1]
    s2 = float(np.sum(sol.fun**2) / max(1, m - n))
    C = s2 * np.linalg.pinv(J.T @ J)
    names = PARAMS[model]
    n_i = len(names)
    sd = np.sqrt(np.maximum(np.diag(C)[:n_i], 0.0))
    std = {k: float(v) for k, v in zip(names, sd, strict=True)}
    if model == "ideal":
        std["fx"] = std["fy"] = std["gamma"]
    else:
        std["gamma"] = float(0.5 * math.sqrt(max(C[1, 1] + C[2, 2] + 2 * C[1, 2], 0.0)))
    corr = {}
    if "k1" in names:
        i, j = names.index("xi"), names.index("k1")
        corr["xi_k1"] = float(C[i, j] / max(1e-300, math.sqrt(C[i, i] * C[j, j])))
    # eps and f exist for a hyperbola (0 < xi < 1) only
    xi = float(sol.x[0])
    gi = [names.index("gamma")] if model == "ideal" else [1, 2]
    gamma = float(np.mean(sol.x[gi]))
    if 0 < xi < 1:

        def derived(x, g):
            e = float(eccentricity_from_xi(x))
            return np.array([e, float(focal_from_gamma(g, e))])

        h = 1e-7
        base = derived(xi, gamma)
        G = np.stack(
            [
                (derived(xi + h, gamma) - base) / h,
                (derived(xi, gamma + h * gamma) - base) / (h * gamma),
            ],
            1,
        )
        # covariance of (xi, gamma): gamma = mean of the focal entries
        A = np.zeros((2, n))
        A[0, 0] = 1.0
        A[1, gi] = 1.0 / len(gi)
        Cd = G @ (A @ C @ A.T) @ G.T
        std["eccentricity"] = float(math.sqrt(max(Cd[0, 0], 0.0)))
        std["f"] = float(math.sqrt(max(Cd[1, 1], 0.0)))
    else:
        std["eccentricity"] = None
        std["f"] = None
    return std, corr


def _board_in_cam(R, t, rows, cols, square) -> Checkerboard:
    """The calibration board as a Checkerboard in the camera frame (board x right, y down)."""
    center = np.asarray(t, dtype=float)
    right = R[:, 0]
    up = -R[:, 1]
    normal = np.cross(right, up)  # -z of the board frame: toward the camera that sees it
    return Checkerboard("calib", rows, cols, square, tuple(center), tuple(normal), tuple(up))

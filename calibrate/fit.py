r"""Mei's model as a parameter vector, and its least-squares fit to board corners.

The parameters of each calibration model (:data:`PARAMS`), the board's corner coordinates,
the projection used by the fit (:func:`project_points`: Mei's projection, radial-tangential
distortion and ``K``, as :class:`scenes.camera.MeiCamera`), the residuals of all views in one
vectorized call, the grouped forward-difference Jacobian (shared with the rig calibration),
MINPACK's LM (:func:`_adjust`), pose starts from rays, the ``auto`` model test and the
covariance ``sigma^2 (J^T J)^+`` at the optimum (:func:`_uncertainty`). The pipeline that
finds the corners and calls these is :mod:`calibrate.intrinsics`.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from calibrate.rim import Rim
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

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
from dataclasses import dataclass

import cv2
import numpy as np

from calibrate.rim import Rim
from scenes.camera import (
    MeiCamera,
    ValidMask,
    eccentricity_from_xi,
    focal_from_gamma,
    mei_distort,
    mei_distort_jacobian,
    mei_project,
    mei_project_jacobian,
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


def rotations(rv) -> np.ndarray:
    """Rotation matrices of rotation vectors ``rv`` (n, 3) -> (n, 3, 3) (Rodrigues, as
    ``cv2.Rodrigues``; vectorized, and no scipy.spatial: 0.6 s of a process's start-up)."""
    rv = np.asarray(rv, dtype=float).reshape(-1, 3)
    th = np.linalg.norm(rv, axis=1)
    small = th < 1e-8
    ts = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th**2 / 6.0, np.sin(ts) / ts)
    b = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(ts)) / ts**2)
    K = _skew(rv)
    return np.eye(3) + a[:, None, None] * K + b[:, None, None] * (K @ K)


def _skew(rv) -> np.ndarray:
    """The cross-product matrices ``[v]_x`` of vectors (n, 3) -> (n, 3, 3)."""
    K = np.zeros((len(rv), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -rv[:, 2], rv[:, 1], -rv[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = rv[:, 2], -rv[:, 1], rv[:, 0]
    return K


def board_points_in_cameras(poses, obj) -> np.ndarray:
    """Board corners in the camera frame for every view: (n_views * n, 3), view-major.
    ``poses`` (n_views, 6): rotation vector then translation (board -> camera)."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 6)
    R = rotations(poses[:, :3])
    return (np.einsum("vij,nj->vni", R, obj) + poses[:, None, 3:]).reshape(-1, 3)


def _residuals(p, obj, obs, model, P_cam=None):
    """Reprojection residuals of all views at once, (2 * n_views * n,). ``obs`` is the
    stacked (n_views * n, 2) corners, NaN where a corner is left out (outlier, rim).
    ``P_cam``: the corners in the camera frame when known (the poses of ``p`` unchanged)."""
    n_i = len(PARAMS[model])
    intr = intrinsics_of(p, model)
    if P_cam is None:
        P_cam = board_points_in_cameras(p[n_i:], obj)
    return _residuals_at(P_cam, intr, obs)


def _residuals_at(P_cam, intr, obs):
    """The residuals of :func:`_residuals` at camera-frame points ``P_cam``."""
    r = project_points(P_cam, intr) - obs
    r[np.isnan(obs)] = 0.0
    return np.where(np.isfinite(r), r, 1e3).ravel()  # a point behind the mirror: large


def _left_jacobian(rv):
    """The left Jacobian ``J_l`` of SO(3) at rotation vectors ``rv`` (n, 3) -> (n, 3, 3):
    ``R(rv + d) ~ exp([J_l d]_x) R(rv)``, so d(R x)/d(rv) = ``-[R x]_x J_l``."""
    th = np.linalg.norm(rv, axis=1)
    small = th < 1e-8
    ts = np.where(small, 1.0, th)
    a = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(ts)) / ts**2)
    b = np.where(small, 1.0 / 6.0 - th**2 / 120.0, (ts - np.sin(ts)) / ts**3)
    K = _skew(rv)
    return np.eye(3) + a[:, None, None] * K + b[:, None, None] * (K @ K)


def projection_jacobians(P, intr: dict, names=()):
    """d(u, v) of :func:`project_points` at camera-frame points ``P`` (N, 3): with respect to
    the intrinsics ``names`` (a model's :data:`PARAMS`; ``gamma`` moves fx and fy together),
    (N, 2, len(names)), and with respect to ``P``, (N, 2, 3)."""
    xi, fx, fy = intr["xi"], intr["fx"], intr["fy"]
    m = mei_project(P, xi, 1.0, 0.0, 0.0)
    mx, my = m[:, 0], m[:, 1]
    k = (intr["k1"], intr["k2"], intr["p1"], intr["p2"])
    a, b, c, d = mei_distort_jacobian(mx, my, *k)
    Kd = np.stack([np.stack([fx * a, fx * b], -1), np.stack([fy * c, fy * d], -1)], -2)
    JP = Kd @ mei_project_jacobian(P, xi, 1.0)  # d(u, v)/dP, (N, 2, 3)
    cols = {}
    if len(names):
        rho = np.linalg.norm(P, axis=1)
        w = P[:, 2] + xi * rho
        cols["xi"] = np.einsum("nij,nj->ni", Kd, -m * (rho / w)[:, None])  # via dm/dxi
        xd, yd = mei_distort(mx, my, *k)
        zero, one = np.zeros_like(mx), np.ones_like(mx)
        cols["gamma"] = np.stack([xd, yd], -1)
        cols["fx"] = np.stack([xd, zero], -1)
        cols["fy"] = np.stack([zero, yd], -1)
        cols["cx"] = np.stack([one, zero], -1)
        cols["cy"] = np.stack([zero, one], -1)
        r2 = mx * mx + my * my
        cols["k1"] = np.stack([fx * mx * r2, fy * my * r2], -1)
        cols["k2"] = np.stack([fx * mx * r2 * r2, fy * my * r2 * r2], -1)
        cols["p1"] = np.stack([fx * 2.0 * mx * my, fy * (r2 + 2.0 * my * my)], -1)
        cols["p2"] = np.stack([fx * (r2 + 2.0 * mx * mx), fy * 2.0 * mx * my], -1)
    Jk = np.stack([cols[n] for n in names], -1) if len(names) else np.zeros((len(P), 2, 0))
    return Jk, JP


def _jacobian_blocks(p, obj, obs, model, f0=None):
    """Jacobian of :func:`_residuals` (analytic) in two blocks: ``Ji`` (m, n_i), the
    intrinsics, and ``D`` (m, 6), each view's six pose components on its own rows:
    ``J[r, n_i + 6 v + c] = D[r, c]`` for row ``r`` of view ``v`` (views share no residuals).
    ``model`` None: the poses only (``p`` the poses, ``obj``'s intrinsics fixed: ``obj`` is
    then ``(obj, intr)``). Rows left out (NaN corners, points behind the mirror) are zero."""
    if model is None:
        obj, intr = obj
        n_i, names = 0, ()
    else:
        n_i, names = len(PARAMS[model]), PARAMS[model]
        intr = intrinsics_of(p, model)
    poses = np.asarray(p[n_i:], dtype=float).reshape(-1, 6)
    X = np.einsum("vij,nj->vni", rotations(poses[:, :3]), obj)
    P = (X + poses[:, None, 3:]).reshape(-1, 3)
    Ji, JP = projection_jacobians(P, intr, names)
    # d(u, v)/d(rv) = -JP [X]_x J_l: each row a of JP gives -a^T [X]_x = (X x a)^T
    Xr = X.reshape(-1, 1, 3)
    Xa = np.stack(
        [
            Xr[..., 1] * JP[..., 2] - Xr[..., 2] * JP[..., 1],
            Xr[..., 2] * JP[..., 0] - Xr[..., 0] * JP[..., 2],
            Xr[..., 0] * JP[..., 1] - Xr[..., 1] * JP[..., 0],
        ],
        -1,
    )
    n_v = len(poses)
    JR = Xa.reshape(n_v, -1, 3) @ _left_jacobian(poses[:, :3])
    D = np.concatenate([JR.reshape(-1, 3), JP.reshape(-1, 3)], axis=1)
    Ji = Ji.reshape(2 * len(P), n_i)
    if f0 is None:
        f0 = _residuals_at(P, intr, obs)
    out = (np.asarray(obs) != np.asarray(obs)).ravel() | (f0 == 1e3) | ~np.isfinite(D).all(axis=1)
    Ji[out] = 0.0
    D[out] = 0.0
    return np.nan_to_num(Ji), D


def _fd_blocks(residuals, p, f0, n_single: int, row_group):
    """(Ji, D) of :func:`grouped_jacobian`: ``residuals(q, intr_only)`` (``intr_only``: only
    one of the first ``n_single`` parameters changed)."""
    Ji = np.empty((len(f0), n_single))
    for c in range(n_single):
        h = _FD_STEP * max(1.0, abs(p[c]))
        q = p.copy()
        q[c] += h
        Ji[:, c] = (residuals(q, True) - f0) / h
    n_g = (len(p) - n_single) // 6
    D = np.empty((len(f0), 6))
    for c in range(6):
        cols = n_single + 6 * np.arange(n_g) + c
        h = _FD_STEP * np.maximum(1.0, np.abs(p[cols]))
        q = p.copy()
        q[cols] += h
        D[:, c] = (residuals(q, False) - f0) / h[row_group]
    return Ji, D


def grouped_jacobian(residuals, p, f0, n_single: int, row_group) -> np.ndarray:
    """Forward-difference Jacobian (dense) of ``residuals`` at ``p`` (``f0`` its value):
    each of the first ``n_single`` parameters alone, then the six pose components of every
    group at once (parameters ``n_single + 6 g + c``; groups share no residual rows: row r
    belongs to group ``row_group[r]``). Intrinsic and rig calibration both use it."""
    Ji, D = _fd_blocks(lambda q, _intr_only: residuals(q), p, f0, n_single, row_group)
    return _dense(Ji, D, row_group, len(p))


def _dense(Ji, D, row_group, n):
    """The dense Jacobian of blocks ``(Ji, D)`` (:func:`_fd_blocks`) with ``n`` columns."""
    n_single = Ji.shape[1]
    J = np.zeros((len(Ji), n))
    J[:, :n_single] = Ji
    rows = np.arange(len(Ji))
    for c in range(6):
        J[rows, n_single + 6 * np.asarray(row_group) + c] = D[:, c]
    return J


_FD_STEP = 1.5e-8


@dataclass
class LMResult:
    """The fit's optimum: parameters ``x``, residuals ``fun``, ``cost`` (half their sum of
    squares), the dense Jacobian ``jac`` at ``x``, and the counts of evaluations."""

    x: np.ndarray
    fun: np.ndarray
    cost: float
    jac: np.ndarray
    nfev: int
    njev: int
    H: np.ndarray | None = None  # J^T J at x (the normal equations' matrix)


def _normal_equations(Ji, D, f, n_v):
    """``J^T J`` and ``J^T f`` of the block Jacobian (``Ji``, ``D``; rows view-major, the same
    number per view) without forming ``J``: the intrinsics' block, the views' 6 x 6 blocks
    and their coupling, each summed per view (O(m (n_i + 6)^2), not O(m n^2))."""
    n_i = Ji.shape[1]
    k = len(f) // n_v
    Jv = Ji.reshape(n_v, k, n_i)
    Dv = D.reshape(n_v, k, 6)
    fv = f.reshape(n_v, k)
    n = n_i + 6 * n_v
    H = np.zeros((n, n))
    H[:n_i, :n_i] = Ji.T @ Ji
    Dt = Dv.transpose(0, 2, 1)
    B = (Jv.transpose(0, 2, 1) @ Dv).transpose(1, 0, 2).reshape(n_i, 6 * n_v)
    H[:n_i, n_i:] = B
    H[n_i:, :n_i] = B.T
    idx = n_i + 6 * np.arange(n_v)[:, None] + np.arange(6)[None, :]
    H[idx[:, :, None], idx[:, None, :]] = Dt @ Dv
    g = np.concatenate([Ji.T @ f, (Dt @ fv[:, :, None]).ravel()])
    return H, g


def _adjust(obj, obs, p0, model, max_iter=200, ftol=1e-12, xtol=1e-12):
    """Levenberg-Marquardt on the reprojection error of all views (:func:`_residuals`),
    with the block structure of its Jacobian: the normal equations summed per view
    (:func:`_normal_equations`), Marquardt's scaling by their diagonal (kept at its largest,
    as MINPACK does), the damping adapted by the gain ratio (Nielsen). Stops, as MINPACK's
    ``lmder``, when a step lowers the cost by less than ``ftol`` relative, or changes the
    scaled parameters by less than ``xtol`` relative. Returns an :class:`LMResult`."""
    stacked = np.concatenate(obs).astype(float)
    n_v = (len(p0) - len(PARAMS[model])) // 6
    return _lm(
        lambda q: _residuals(q, obj, stacked, model),
        lambda q, f: _jacobian_blocks(q, obj, stacked, model, f),
        p0,
        n_v,
        max_iter,
        ftol,
        xtol,
    )


def _lm(fun, blocks, p0, n_v, max_iter, ftol, xtol) -> LMResult:
    """The Levenberg-Marquardt loop of :func:`_adjust` for residuals ``fun(p)`` whose
    Jacobian ``blocks(p, f)`` is in the two blocks of :func:`_fd_blocks` over ``n_v`` views
    (rows view-major, the same number per view)."""
    p = np.asarray(p0, dtype=float).copy()
    f = fun(p)
    cost = 0.5 * float(f @ f)
    nfev, njev = 1, 0
    Ji, D = blocks(p, f)
    njev += 1
    H, g = _normal_equations(Ji, D, f, n_v)
    scale = np.maximum(np.diag(H), 1e-300)
    lam, nu = 1e-3, 2.0
    for _ in range(max_iter):
        if not np.any(g):
            break
        try:
            step = np.linalg.solve(H + lam * np.diag(scale), -g)
        except np.linalg.LinAlgError:
            lam, nu = lam * nu, 2.0 * nu
            continue
        q = p + step
        fq = fun(q)
        nfev += 1
        cq = 0.5 * float(fq @ fq)
        pred = -(g @ step + 0.5 * step @ H @ step)
        rho = (cost - cq) / pred if pred > 0 else -1.0
        small = np.sqrt(scale @ step**2) <= xtol * np.sqrt(scale @ p**2)
        if rho > 0 and cq < cost:
            done = (cost - cq) <= ftol * cost or small
            p, f, cost = q, fq, cq
            lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
            Ji, D = blocks(p, f)
            njev += 1
            H, g = _normal_equations(Ji, D, f, n_v)
            scale = np.maximum(scale, np.diag(H))
            if done:
                break
        else:
            if small:
                break
            lam, nu = lam * nu, 2.0 * nu
    row_view = np.repeat(np.arange(n_v), len(f) // max(1, n_v))
    return LMResult(p, f, cost, _dense(Ji, D, row_view, len(p)), nfev, njev, H)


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
        return _residuals_at(board_points_in_cameras(x, o), intr, u)

    sol = _lm(
        res,
        lambda x, f: _jacobian_blocks(x, (o, intr), u, None, f),
        np.asarray(q, dtype=float),
        1,
        200,
        1e-6,
        1e-6,
    )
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
    general), then :func:`nested_fits` and :func:`select_model` keep the simplest model
    that is not beaten beyond chance and beyond a practical floor."""
    if model == "auto":
        return "mei-radtan"
    if model not in MODELS:
        raise InputError(f"--model must be one of auto, {', '.join(MODELS)}; got {model!r}")
    return model


#: ``auto`` keeps a simpler model unless a richer one fits better beyond chance: the
#: likelihood-ratio statistic (SSR_simple - SSR_rich) / sigma^2 above the chi-square quantile
#: at this level (degrees of freedom: the parameters added) ...
MODEL_TEST_P = 1e-3
#: ... and only where it predicts held-out views better by more than this practical floor
#: (pixels: sqrt(held_simple^2 - held_rich^2), the held-out misfit the richer model removes).
#: The chi-square test's noise model is independent corner noise; the corner detector's own
#: bias is not (systematic over the image, 0.01 px levels on renders), so the test alone, and
#: even held-out views, call a richer model needed where it only fits that bias -- and let
#: xi trade with k1. Measured here (docs/calibrate.md): renders of cameras without
#: distortion gain up to 0.0069 px on held-out views from distortion terms (400 px, 70 deg);
#: real-style sets with k1 = -0.02 to -0.08 gain 0.02-0.24 px. Tangential terms of 2e-4
#: gain 0.007 px: below the floor, not kept (the fit without them is 0.001 px worse).
PRACTICAL_PX = 0.01


def chi2_quantile(dof: int, p: float) -> float:
    """The chi-square quantile exceeded with probability ``p`` at ``dof`` degrees of freedom
    (Wilson-Hilferty; within 3 % of the exact value for dof >= 1 at p = 1e-3: a model
    test's threshold, without importing scipy.special at start-up)."""
    from statistics import NormalDist

    z = NormalDist().inv_cdf(1.0 - p)
    k = float(dof)
    return k * (1.0 - 2.0 / (9.0 * k) + z * math.sqrt(2.0 / (9.0 * k))) ** 3


def nested_fits(sol, obj, obs, model):
    """The fits of every model up to ``model`` (:data:`MODELS` order, each nested in the
    next) on the same corners, each started from the previous model's optimum (the richer
    model's extra parameters zero), so that none ends above its submodel's cost (LM accepts
    only steps that lower it). ``sol``: a fit of ``model`` reached otherwise (the pipeline's);
    kept where its cost is lower, and without the refit where it is already no worse than
    its submodel's. ``ideal`` starts from ``sol``'s intrinsics without distortion. Returns
    {model: LMResult}."""
    n_i = len(PARAMS[model])
    poses = sol.x[n_i:]
    intr = intrinsics_of(sol.x, model)
    out = {}
    prev = None
    for m in MODELS[: MODELS.index(model) + 1]:
        if prev is None:
            start = dict(intr, k1=0.0, k2=0.0, p1=0.0, p2=0.0)
        else:
            start = intrinsics_of(out[prev].x, prev)
            poses = out[prev].x[len(PARAMS[prev]) :]
        if m == model and prev is not None and sol.cost <= out[prev].cost:
            fit = sol  # already no worse than its submodel: no refit needed
        else:
            fit = _adjust(obj, obs, np.concatenate([params_of(start, m), poses]), m)
            if m == model and sol.cost < fit.cost:
                fit = sol
        if prev is not None and fit.cost > out[prev].cost:  # cannot happen (see above)
            raise AssertionError(f"{m} ended above {prev}'s cost")
        out[m] = fit
        prev = m
    return out


def held_out_ssr(fit, obj, obs, model) -> float:
    """Leave-one-view-out prediction error of a fit: for each view, the intrinsics refitted
    without it, its pose refitted under them, its residuals' sum of squares; summed over the
    views. Linearized at the optimum (one Gauss-Newton step per fold on the intrinsics'
    normal equations with every pose eliminated: n_i x n_i algebra per view, no refits):
    view v's reduced curvature ``S_v = A_v - B_v C_v^-1 B_v^T`` and gradient ``g_v``; the
    fold's step ``d = -(S - S_v)^-1 (g - g_v)``; the held-out view's error
    ``f_v^T P_v f_v + 2 g_v . d + d^T S_v d`` (``P_v`` the projection off its pose's
    columns). A richer model that only fits the views' own noise predicts the others no
    better."""
    stacked = np.concatenate(obs).astype(float)
    f = fit.fun
    Ji, D = _jacobian_blocks(fit.x, obj, stacked, model, f)
    n_v = len(obs)
    n_i = Ji.shape[1]
    Jv = Ji.reshape(n_v, -1, n_i)
    Dv = D.reshape(n_v, -1, 6)
    fv = f.reshape(n_v, -1)
    Dt = Dv.transpose(0, 2, 1)
    C = Dt @ Dv + 1e-12 * np.eye(6)  # (n_v, 6, 6)
    B = Jv.transpose(0, 2, 1) @ Dv  # (n_v, n_i, 6)
    A = Jv.transpose(0, 2, 1) @ Jv
    d = (Dt @ fv[:, :, None])[:, :, 0]  # (n_v, 6)
    a = np.einsum("vmi,vm->vi", Jv, fv)
    CiBt = np.linalg.solve(C, B.transpose(0, 2, 1))  # (n_v, 6, n_i)
    Cid = np.linalg.solve(C, d[:, :, None])[:, :, 0]
    S_v = A - B @ CiBt
    g_v = a - np.einsum("vic,vc->vi", B, Cid)
    ff = np.einsum("vm,vm->v", fv, fv) - np.einsum("vc,vc->v", d, Cid)
    S, g = S_v.sum(axis=0), g_v.sum(axis=0)
    total = 0.0
    for v in range(n_v):  # n_v solves of n_i x n_i
        step = -np.linalg.lstsq(S - S_v[v], g - g_v[v], rcond=1e-12)[0]
        total += float(ff[v] + 2.0 * g_v[v] @ step + step @ S_v[v] @ step)
    return total


def select_model(fits: dict, obj, obs) -> tuple[str, dict]:
    """``auto``'s choice among nested fits (:func:`nested_fits`): the simplest model that no
    richer one beats on three counts at once: its fit beyond chance (:data:`MODEL_TEST_P`),
    its prediction of held-out views (:func:`held_out_ssr`) better, by more than the
    practical floor (:data:`PRACTICAL_PX`, the held-out misfit it removes). Returns (model,
    the numbers it was decided on: per model rms and held-out rms in px, per comparison the
    statistic, its threshold, the held-out gain)."""
    names = list(fits)
    n_c = sum(int(np.isfinite(o[:, 0]).sum()) for o in obs)
    m_resid = 2 * n_c
    rich = fits[names[-1]]
    s2 = 2.0 * rich.cost / max(1, m_resid - len(rich.x))
    rms = {m: math.sqrt(2.0 * f.cost / max(1, n_c)) for m, f in fits.items()}
    held = {
        m: math.sqrt(max(0.0, held_out_ssr(f, obj, obs, m)) / max(1, n_c)) for m, f in fits.items()
    }
    info = {
        "models": {m: {"rms_px": rms[m], "held_out_rms_px": held[m]} for m in names},
        "tests": [],
        "rule": (
            f"the simplest model no richer one beats beyond chance (chi-square, p = "
            f"{MODEL_TEST_P:g}) and on held-out views by more than {PRACTICAL_PX:g} px"
        ),
    }
    chosen = names[-1]
    for i, m in enumerate(names):
        needed = False
        for r in names[i + 1 :]:
            dof = len(PARAMS[r]) - len(PARAMS[m])
            stat = 2.0 * (fits[m].cost - fits[r].cost) / max(s2, 1e-300)
            gain = math.copysign(math.sqrt(abs(held[m] ** 2 - held[r] ** 2)), held[m] - held[r])
            beats = stat > chi2_quantile(dof, MODEL_TEST_P) and gain > PRACTICAL_PX
            info["tests"].append(
                {
                    "simple": m,
                    "rich": r,
                    "chi2": stat,
                    "chi2_limit": chi2_quantile(dof, MODEL_TEST_P),
                    "held_out_gain_px": gain,
                    "rich_needed": beats,
                }
            )
            needed |= beats
        if not needed:
            chosen = m
            break
    info["chosen"] = chosen
    return chosen, info


def _uncertainty(sol, model, m):
    """1-sigma of the intrinsics (and eps, f) from ``sigma^2 (J^T J)^+`` at the optimum;
    ``m`` residuals in use (corners left out contribute none). Returns (std, correlations,
    the intrinsics' covariance in :data:`PARAMS` order)."""
    names = PARAMS[model]
    n_i = len(names)
    if getattr(sol, "H", None) is not None:  # the block LM's normal equations at the optimum
        n = sol.H.shape[0]
        Cii = _intrinsics_block_of_inverse(sol.H, n_i)
    else:
        J = sol.jac.toarray() if hasattr(sol.jac, "toarray") else np.asarray(sol.jac)
        n = J.shape[1]
        Cii = np.linalg.pinv(J.T @ J)[:n_i, :n_i]
    s2 = float(np.sum(sol.fun**2) / max(1, m - n))
    C = s2 * Cii  # the intrinsics' block of the covariance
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
        A = np.zeros((2, n_i))
        A[0, 0] = 1.0
        A[1, gi] = 1.0 / len(gi)
        Cd = G @ (A @ C @ A.T) @ G.T
        std["eccentricity"] = float(math.sqrt(max(Cd[0, 0], 0.0)))
        std["f"] = float(math.sqrt(max(Cd[1, 1], 0.0)))
    else:
        std["eccentricity"] = None
        std["f"] = None
    return std, corr, C


def _intrinsics_block_of_inverse(H, n_i):
    """The first ``n_i`` x ``n_i`` block of ``H^+`` for normal equations whose other
    parameters come in independent 6 x 6 blocks (each view's pose): the inverse of the Schur
    complement ``A - sum_v B_v C_v^-1 B_v^T`` (tiny solves; no dense 100 x 100 SVD, which
    OpenBLAS's threads made cost 0.2-0.5 s on the loaded 2-core machine)."""
    n_v = (H.shape[0] - n_i) // 6
    idx = n_i + 6 * np.arange(n_v)[:, None] + np.arange(6)[None, :]
    Cb = H[idx[:, :, None], idx[:, None, :]]  # (n_v, 6, 6)
    B = H[:n_i, n_i:].reshape(n_i, n_v, 6).transpose(1, 0, 2)  # (n_v, n_i, 6)
    X = np.linalg.solve(Cb, B.transpose(0, 2, 1))  # C_v^-1 B_v^T, (n_v, 6, n_i)
    S = H[:n_i, :n_i] - np.einsum("vic,vcj->ij", B, X)
    return np.linalg.pinv(0.5 * (S + S.T))


def _board_in_cam(R, t, rows, cols, square) -> Checkerboard:
    """The calibration board as a Checkerboard in the camera frame (board x right, y down)."""
    center = np.asarray(t, dtype=float)
    right = R[:, 0]
    up = -R[:, 1]
    normal = np.cross(right, up)  # -z of the board frame: toward the camera that sees it
    return Checkerboard("calib", rows, cols, square, tuple(center), tuple(normal), tuple(up))

r"""Intrinsic calibration of an omni-camera from checkerboard views (Mei's unified model).

Parameters: ``xi`` (mirror, ``xi = 2 eps / (1 + eps^2)``), ``gamma`` (generalized focal length,
``gamma = f (eps^2 - 1) / (eps^2 + 1)``), principal point ``(cx, cy)``, optional radial terms
``k1, k2`` on the normalized sphere-projection coordinates, and each view's board pose.
Without radial terms this is exactly :mod:`scenes.camera`'s projection.

1. Corners: with no pose known, each image is searched through virtual perspective views
   (:func:`calibrate.corners.find_board_anywhere`) under a generic initial model.
2. Poses: each board's pose from its rays under the current model (PnP on the rays turned
   into a virtual pinhole frame), then all parameters by non-linear least squares
   (``scipy.optimize.least_squares``) on the reprojection error.
3. Corners again, on each board's plane resampled with the estimated pose and model
   (:func:`calibrate.corners.find_board_on_plane`, saddle-point refinement), and a final
   adjustment. Uncertainties: ``sigma^2 (J^T J)^-1`` at the optimum, propagated to ``eps`` and
   ``f`` by the delta method.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import least_squares

from calibrate.corners import _gray, find_board_anywhere, find_board_on_plane
from scenes.camera import (
    OmniCamera,
    eccentricity_from_xi,
    focal_from_gamma,
    mei_project,
)
from scenes.errors import InputError
from scenes.targets import Checkerboard

MIN_VIEWS = 3


def _board_points(rows, cols, square):
    """Board-frame corner coordinates (z = 0), row-major, (rows*cols, 3)."""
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
    m = rays.mean(axis=0)
    m /= np.linalg.norm(m)
    x = np.cross([0.0, 1.0, 0.0], m) if abs(m[1]) < 0.9 else np.cross([1.0, 0, 0], m)
    x /= np.linalg.norm(x)
    y = np.cross(m, x)
    V = np.stack([x, y, m], 0)  # camera -> virtual frame looking along m
    q = rays @ V.T
    img = (q[:, :2] / q[:, 2:3]).astype(np.float64)
    ok, rvec, tvec = cv2.solvePnP(
        obj.astype(np.float64), img, np.eye(3), None, flags=cv2.SOLVEPNP_ITERATIVE
    )
    if not ok:
        raise InputError("could not initialise a board pose")
    Rv, _ = cv2.Rodrigues(rvec)
    R = V.T @ Rv
    t = V.T @ tvec.ravel()
    return cv2.Rodrigues(R)[0].ravel(), t


@dataclass
class Calibration:
    xi: float
    gamma: float
    cx: float
    cy: float
    k: tuple
    rms_px: float
    std: dict
    views: list
    size: int
    rejected: list = None

    @property
    def eccentricity(self) -> float:
        return float(eccentricity_from_xi(self.xi))

    @property
    def f(self) -> float:
        return float(focal_from_gamma(self.gamma, self.eccentricity))

    def to_dict(self) -> dict:
        K = [[self.gamma, 0.0, self.cx], [0.0, self.gamma, self.cy], [0.0, 0.0, 1.0]]
        return {
            "eccentricity": self.eccentricity,
            "xi": self.xi,
            "gamma": self.gamma,
            "f": self.f,
            "principal_point": [self.cx, self.cy],
            "radial": list(self.k),
            "rms_px": self.rms_px,
            "std": self.std,
            "image_size": self.size,
            "views": self.views,
            "views_rejected": self.rejected or [],
            "opencv_omnidir": {
                "K": K,
                "xi": self.xi,
                "D": [float(self.k[0]), float(self.k[1]), 0.0, 0.0],
            },
        }


def _unpack(p, n_views, radial):
    k = (p[4], p[5]) if radial else (0.0, 0.0)
    off = 6 if radial else 4
    poses = p[off:].reshape(n_views, 6)
    return p[0], p[1], p[2], p[3], k, poses


def _residuals(p, obj, obs, radial):
    xi, gamma, cx, cy, k, poses = _unpack(p, len(obs), radial)
    res = []
    for (rv, tv), uv in zip(((q[:3], q[3:]) for q in poses), obs, strict=True):
        R, _ = cv2.Rodrigues(rv)
        X = obj @ R.T + tv
        res.append((mei_project(X, xi, gamma, cx, cy, *k) - uv).ravel())
    return np.concatenate(res)


def _adjust(obj, obs, params0, radial):
    sol = least_squares(
        _residuals,
        params0,
        args=(obj, obs, radial),
        method="trf",
        x_scale="jac",
        xtol=1e-12,
        ftol=1e-12,
        max_nfev=200,
    )
    return sol


def _model_camera(xi, gamma, size):
    """Our OmniCamera with the same projection (for resampling), or None if not physical."""
    try:
        return OmniCamera.from_mei(xi, gamma, size)
    except (InputError, ValueError):
        return None


def calibrate(
    images, rows: int, cols: int, square: float, radial: bool = False, names=None
) -> Calibration:
    """Calibrate one omni-camera from images of a rows x cols (inner corners) board."""
    if len(images) < MIN_VIEWS:
        raise InputError(f"need at least {MIN_VIEWS} images (10 or more recommended)")
    names = names or [f"view{k}" for k in range(len(images))]
    gray = [_gray(im) for im in images]
    sizes = {g.shape for g in gray}
    if len(sizes) != 1 or gray[0].shape[0] != gray[0].shape[1]:
        raise InputError("all images must be square and of one size")
    W = gray[0].shape[0]
    # a generic start: eps 2 (xi 0.8) behind a 60 deg pinhole
    guess = OmniCamera.from_fov(2.0, 60.0, W)
    obj = _board_points(rows, cols, square)
    dets, used = [], []
    for g, name in zip(gray, names, strict=True):
        uv = find_board_anywhere(g, guess, rows, cols)
        if uv is not None:
            dets.append(uv)
            used.append(name)
    if len(dets) < MIN_VIEWS:
        raise InputError(f"the board was found in only {len(dets)} of {len(images)} images")
    xi0, g0, c0 = guess.xi, guess.gamma, (W - 1) / 2.0

    def poses_for(xi, gamma, cx, cy, obs):
        cam = _model_camera(xi, gamma, W) or guess
        out = []
        for uv in obs:
            d = uv - [cx, cy]
            rays, _ = cam.unproject(np.stack([d[:, 0], d[:, 1]], -1) + cam.principal_point)
            out.append(np.concatenate(_init_pose(rays, obj)))
        return np.concatenate(out)

    p = np.concatenate(
        [[xi0, g0, c0, c0], [0.0, 0.0] if radial else [], poses_for(xi0, g0, c0, c0, dets)]
    )
    sol = _adjust(obj, dets, p, radial)
    rejected = []
    sol, dets, used, _ = _reject(sol, obj, dets, used, dets, radial, rejected)
    # then corners on each board's plane under the estimated model and pose, twice
    first = dets
    for _ in range(2):
        xi, gamma, cx, cy, k, poses = _unpack(sol.x, len(dets), radial)
        cam = _model_camera(xi, gamma, W)
        if cam is None or abs(cx - c0) > 5 or abs(cy - c0) > 5:
            break
        refined = []
        for g, q, uv in zip([gray[names.index(n)] for n in used], poses, first, strict=True):
            R, _ = cv2.Rodrigues(q[:3])
            # board in our camera frame, the image shifted onto the model's centre
            b = _board_in_cam(R, q[3:], rows, cols, square)
            img = _shift(g, c0 - cx, c0 - cy)
            uv2 = find_board_on_plane(img, cam, np.eye(4), b)
            refined.append(uv if uv2 is None else uv2 - [c0 - cx, c0 - cy])
        dets = refined
        sol = _adjust(obj, dets, sol.x, radial)
    sol, dets, used, first = _reject(sol, obj, dets, used, first, radial, rejected)
    xi, gamma, cx, cy, k, poses = _unpack(sol.x, len(dets), radial)
    res = sol.fun.reshape(-1, 2)
    rms = float(np.sqrt(np.mean(np.sum(res**2, axis=1))))
    std = _uncertainty(sol, radial)
    per_view = np.sqrt(np.mean(np.sum(res.reshape(len(dets), -1, 2) ** 2, axis=2), axis=1))
    views = [{"image": n, "rms_px": float(r)} for n, r in zip(used, per_view, strict=True)]
    return Calibration(
        float(xi),
        float(gamma),
        float(cx),
        float(cy),
        (float(k[0]), float(k[1])),
        rms,
        std,
        views,
        W,
        rejected
        + [
            {"image": n, "rms_px": None}
            for n in names
            if n not in used and all(r["image"] != n for r in rejected)
        ],
    )


def _reject(sol, obj, dets, used, first, radial, rejected):
    """Drop views that do not fit (a misdetection, a board half cut by the rim), one at a
    time, refitting after each: rms above max(0.1 px, 4 x the median view's)."""
    off = 6 if radial else 4
    while len(dets) > MIN_VIEWS:
        per = np.sqrt(np.mean(np.sum(sol.fun.reshape(len(dets), -1, 2) ** 2, axis=2), axis=1))
        worst = int(np.argmax(per))
        if per[worst] <= max(0.1, 4.0 * float(np.median(per))):
            break
        rejected.append({"image": used[worst], "rms_px": float(per[worst])})
        keep = [i for i in range(len(dets)) if i != worst]
        x = np.concatenate([sol.x[:off], sol.x[off:].reshape(-1, 6)[keep].ravel()])
        dets, used, first = ([v[i] for i in keep] for v in (dets, used, first))
        sol = _adjust(obj, dets, x, radial)
    return sol, dets, used, first


def _board_in_cam(R, t, rows, cols, square) -> Checkerboard:
    """The calibration board as a Checkerboard in the camera frame (board x right, y down)."""
    center = np.asarray(t, dtype=float)
    right = R[:, 0]
    up = -R[:, 1]
    normal = np.cross(right, up)  # -z of the board frame: toward the camera that sees it
    return Checkerboard("calib", rows, cols, square, tuple(center), tuple(normal), tuple(up))


def _shift(img, dx, dy):
    """Translate an image by (dx, dy) px (sub-pixel), so its centre sits on the model's."""
    if abs(dx) < 1e-9 and abs(dy) < 1e-9:
        return img
    M = np.float32([[1, 0, dx], [0, 1, dy]])
    return cv2.warpAffine(img, M, (img.shape[1], img.shape[0]), flags=cv2.INTER_CUBIC)


def _uncertainty(sol, radial) -> dict:
    J = sol.jac
    m, n = J.shape
    s2 = float(np.sum(sol.fun**2) / max(1, m - n))
    try:
        C = s2 * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        C = np.full((n, n), np.nan)
    xi, gamma = sol.x[0], sol.x[1]

    def derived(x):
        e = float(eccentricity_from_xi(x[0]))
        return np.array([e, float(focal_from_gamma(x[1], e))])

    h = 1e-7
    base = derived(sol.x[:2])
    G = np.zeros((2, 2))
    for k in range(2):
        d = np.zeros(2)
        d[k] = h * max(1.0, abs(sol.x[k]))
        G[:, k] = (derived(sol.x[:2] + d) - base) / d[k]
    Cd = G @ C[:2, :2] @ G.T
    out = {
        "xi": math.sqrt(C[0, 0]),
        "gamma": math.sqrt(C[1, 1]),
        "cx": math.sqrt(C[2, 2]),
        "cy": math.sqrt(C[3, 3]),
        "eccentricity": math.sqrt(Cd[0, 0]),
        "f": math.sqrt(Cd[1, 1]),
    }
    if radial:
        out["k1"], out["k2"] = math.sqrt(C[4, 4]), math.sqrt(C[5, 5])
    del xi, gamma
    return out

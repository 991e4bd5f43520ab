r"""Stereo (rig) calibration: two or more catadioptric cameras watching one board together.

Each camera is calibrated on its own (:func:`calibrate.intrinsics.calibrate`), which also
gives every board's pose in that camera. Image ``k`` of every camera shows the board at one
instant, so for the views both cameras used

.. math:: T_{c_1 \to c_j} = T_{b_k \to c_j}\, T_{b_k \to c_1}^{-1}

for each ``k``; the start is the chordal mean of these rotations and the mean translation,
then the relative poses and the boards' poses in camera 1 are refined together by least
squares on the reprojection errors in all cameras, together with every camera's intrinsics
(a bundle adjustment of the rig; each camera's own fit is the start).

World frame: camera 1's (the rig's first camera at the origin, its axes the world's) or,
with ``world_board``, the board frame of that view (x right, y down the board, z away from
the cameras' side of it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import cv2
import numpy as np
from scipy.optimize import least_squares

from calibrate.fit import (
    PARAMS,
    _uncertainty,
    board_points,
    fitted_camera,
    grouped_jacobian,
    intrinsics_of,
    params_of,
    project_points,
)
from calibrate.intrinsics import calibrate
from calibrate.result import Calibration
from scenes.errors import InputError
from scenes.rig import CameraEntry, Rig

#: fewer views shared by every camera than this: the relative poses rest on few boards (a
#: 3-view rig calibration was seen 9 % off in baseline) and calibrate-rig says so
MIN_SHARED_VIEWS = 6
_NAMES = ("xi", "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2")


def _T(rvec, tvec) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rvec, dtype=float))[0]
    T[:3, 3] = np.asarray(tvec, dtype=float)
    return T


def _rt(T):
    return cv2.Rodrigues(T[:3, :3])[0].ravel(), T[:3, 3].copy()


def mean_rotation(Rs) -> np.ndarray:
    """Chordal L2 mean of rotation matrices (the projection of their sum onto SO(3))."""
    U, _, Vt = np.linalg.svd(np.sum(Rs, axis=0))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


@dataclass
class RigCalibration:
    names: list
    calibrations: list  # Calibration per camera
    cam2world: list  # (4, 4) per camera
    rms_px: float  # joint reprojection rms over the shared views
    shared_views: list  # view indices used by every camera
    relative: list  # T_c1->cj, (4, 4) per camera (identity for the first)
    boards: dict = None  # view index -> board -> camera 1, (4, 4)
    #: the rig's own 1-sigma, from the joint adjustment: per camera its intrinsics (as
    #: Calibration.std) and, for cameras 2..N, its translation from camera 1 (m), the
    #: baseline |t| (m) and the rotation vector (deg)
    std: list = None
    warnings: list = None

    def rig(self, world_board=None) -> Rig:
        entries = [
            CameraEntry.from_camera(n, c.camera, T)
            for n, c, T in zip(self.names, self.calibrations, self.cam2world, strict=True)
        ]
        extra = {
            "method": "calibrate-rig",
            "calibration": {
                "rms_px": self.rms_px,
                "shared_views": self.shared_views,
                "world": "camera 1" if world_board is None else f"board of view {world_board}",
                "cameras": [
                    {"name": n, "rms_px": c.rms_px, "views": len(c.views), "std": c.std}
                    for n, c in zip(self.names, self.calibrations, strict=True)
                ],
                **({"rig_std": self.std} if self.std is not None else {}),
                **({"warnings": self.warnings} if self.warnings else {}),
            },
        }
        return Rig(cameras=entries, **extra)


def calibrate_rig(
    image_sets,
    names,
    rows: int,
    cols: int,
    square: float,
    model: str = "auto",
    world_board: int | None = None,
    image_names=None,
) -> RigCalibration:
    """Calibrate N cameras and their poses from synchronized views of one board.

    Parameters
    ----------
    image_sets : per camera, a list of images (view ``k`` of every camera at one instant)
    names : camera names
    world_board : optional view index whose board frame becomes the world
    image_names : per camera, the images' names (paths) for the reports
    """
    if len(image_sets) < 2:
        raise InputError("calibrate-rig needs at least two --camera sets")
    n_views = {len(s) for s in image_sets}
    if len(n_views) != 1:
        raise InputError(
            "every --camera needs the same number of images (synchronized views), got "
            + ", ".join(str(len(s)) for s in image_sets)
        )
    image_names = image_names or [
        [f"{n}/view{k}" for k in range(len(s))] for n, s in zip(names, image_sets, strict=True)
    ]
    cals: list[Calibration] = [
        calibrate(s, rows, cols, square, model=model, names=list(nm))
        for s, nm in zip(image_sets, image_names, strict=True)
    ]
    # board pose and corners per (camera, view index)
    pose, corners = [], []
    for cal, nm in zip(cals, image_names, strict=True):
        k_of = [nm.index(v["image"]) for v in cal.views]
        pose.append({k: _T(*q) for k, q in zip(k_of, cal.poses, strict=True)})
        corners.append(
            {
                k: np.array([[np.nan, np.nan] if q is None else q for q in v["corners"]])
                for k, v in zip(k_of, cal.views, strict=True)
            }
        )
    shared = sorted(set.intersection(*(set(p) for p in pose)))
    if len(shared) < 2:
        raise InputError(
            f"only {len(shared)} views have the board found by every camera: need at least 2"
        )
    if world_board is not None and world_board not in shared:
        raise InputError(
            f"--world-board {world_board}: that view's board was not found by every camera "
            f"(usable: {', '.join(map(str, shared))})"
        )
    rel0 = [np.eye(4)]
    for j in range(1, len(cals)):
        Ts = [pose[j][k] @ np.linalg.inv(pose[0][k]) for k in shared]
        T = np.eye(4)
        T[:3, :3] = mean_rotation(np.stack([t[:3, :3] for t in Ts]))
        T[:3, 3] = np.mean([t[:3, 3] for t in Ts], axis=0)
        rel0.append(T)
    views = sorted(set.union(*(set(p) for p in pose)))
    boards0 = []
    for k in views:
        j = next(j for j in range(len(cals)) if k in pose[j])
        boards0.append(np.linalg.inv(rel0[j]) @ pose[j][k])  # board -> camera 1
    cams, rel, boards, rms, std = _refine(cals, rel0, boards0, views, corners, rows, cols, square)
    cals = [replace(c, camera=cam) for c, cam in zip(cals, cams, strict=True)]
    board_of = dict(zip(views, boards, strict=True))
    cam2world = world_frames(rel, board_of, world_board)
    warnings = []
    if len(shared) < MIN_SHARED_VIEWS:
        warnings.append(
            f"only {len(shared)} views have the board found by every camera "
            f"({MIN_SHARED_VIEWS} or more recommended): the relative poses rest on few boards"
        )
    return RigCalibration(list(names), cals, cam2world, rms, shared, rel, board_of, std, warnings)


def world_frames(rel, board_of, world_board=None):
    """cam2world of every camera: world = camera 1's frame, or the board frame of view
    ``world_board`` (``board_of[k]``: board -> camera 1)."""
    world2c1 = np.eye(4) if world_board is None else board_of[world_board]
    return [np.linalg.inv(R @ world2c1) for R in rel]


def _refine(cals, rel0, boards0, views, corners, rows, cols, square):
    """Bundle adjustment of the rig: every camera's intrinsics, the relative poses of cameras
    2..N and every board's pose in camera 1, on the reprojection errors of all the views each
    camera used. ``corners[j][k]``: (rows*cols, 2) corners of view k in camera j (NaN: left
    out). Returns (cameras, relative poses, board poses, rms px)."""
    obj = board_points(rows, cols, square)
    n_cam, n_b = len(cals), len(views)
    n_i = [len(PARAMS[c.model]) for c in cals]
    i0 = np.concatenate([[0], np.cumsum(n_i)]).astype(int)
    r0 = int(i0[-1])
    b0 = r0 + 6 * (n_cam - 1)
    obs = [
        (k_i, j, corners[j][k])
        for k_i, k in enumerate(views)
        for j in range(n_cam)
        if k in corners[j]
    ]
    p0 = np.concatenate(
        [params_of({n: getattr(c.camera, n) for n in _NAMES}, c.model) for c in cals]
        + [np.concatenate(_rt(T)) for T in rel0[1:]]
        + [np.concatenate(_rt(T)) for T in boards0]
    )

    def unpack(p):
        intr = [intrinsics_of(p[i0[j] : i0[j + 1]], cals[j].model) for j in range(n_cam)]
        rels = [np.eye(4)] + [
            _T(p[r0 + 6 * j : r0 + 6 * j + 3], p[r0 + 6 * j + 3 : r0 + 6 * j + 6])
            for j in range(n_cam - 1)
        ]
        bs = [
            _T(p[b0 + 6 * k : b0 + 6 * k + 3], p[b0 + 6 * k + 3 : b0 + 6 * k + 6])
            for k in range(n_b)
        ]
        return intr, rels, bs

    def residuals(p):
        intr, rels, bs = unpack(p)
        out = []
        for k, j, uv in obs:
            T = rels[j] @ bs[k]
            r = project_points(obj @ T[:3, :3].T + T[:3, 3], intr[j]) - uv
            r[np.isnan(uv)] = 0.0
            out.append(np.where(np.isfinite(r), r, 1e3).ravel())
        return np.concatenate(out)

    m = 2 * len(obj)
    row_board = np.repeat([k for k, _, _ in obs], m)

    def jacobian(p):
        """Forward differences, grouped: each intrinsic and relative-pose column alone, each
        of the six board-pose components of every board at once (boards share no rows)."""
        return grouped_jacobian(residuals, p, residuals(p), b0, row_board)

    sol = least_squares(
        residuals, p0, jac=jacobian, method="lm", x_scale="jac", xtol=1e-12, ftol=1e-12
    )
    intr, rels, bs = unpack(sol.x)
    cams = [fitted_camera(d, c.camera.size, c.rim) for d, c in zip(intr, cals, strict=True)]
    n_used = sum(int(np.isfinite(uv[:, 0]).sum()) for _, _, uv in obs)
    rms = float(math.sqrt(np.sum(sol.fun**2) / max(1, n_used)))
    return cams, rels, bs, rms, _rig_std(sol, cals, i0, r0, rels, 2 * n_used)


def _rig_std(sol, cals, i0, r0, rels, m) -> list:
    """1-sigma from the joint adjustment's ``sigma^2 (J^T J)^+``: each camera's intrinsics
    (:func:`calibrate.fit._uncertainty` on the columns put camera j's first), and for
    cameras 2..N the relative translation, the baseline and the rotation vector."""
    from types import SimpleNamespace

    J = np.asarray(sol.jac)
    n = J.shape[1]
    C = float(np.sum(sol.fun**2) / max(1, m - n)) * np.linalg.pinv(J.T @ J)
    out = []
    for j, cal in enumerate(cals):
        first = np.arange(i0[j], i0[j + 1])
        perm = np.concatenate([first, np.setdiff1d(np.arange(n), first)])
        view = SimpleNamespace(jac=J[:, perm], fun=sol.fun, x=sol.x[perm])
        d = {"intrinsics": _uncertainty(view, cal.model, m)[0]}
        if j > 0:
            k = r0 + 6 * (j - 1)
            t = rels[j][:3, 3]
            g = t / max(np.linalg.norm(t), 1e-300)
            Ct = C[k + 3 : k + 6, k + 3 : k + 6]
            d["translation_m"] = [float(math.sqrt(max(v, 0.0))) for v in np.diag(Ct)]
            d["baseline_m"] = float(math.sqrt(max(g @ Ct @ g, 0.0)))
            d["rotation_deg"] = [
                float(math.degrees(math.sqrt(max(v, 0.0)))) for v in np.diag(C)[k : k + 3]
            ]
        out.append(d)
    return out

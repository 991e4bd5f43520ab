"""Calibration images of a board through a calibrated (Mei) camera, made by inverse mapping.

For each pixel (supersampled ``ss x ss``): pixel -> ray through the camera's own
:meth:`scenes.camera.MeiCamera.unproject` -> the board plane's hit -> the checker's value.
This is exact for the model (no mesh, no sampler noise) and needs no renderer, so the
calibration benchmark and tests can make real-camera-style sets quickly: rectangular
frames, the mirror circle off-centre inside them, lens distortion, the camera body's dark
disc in the middle, a dark frame outside the mirror, then blur, noise and 8-bit quantization.

Board frame (as :func:`calibrate.intrinsics.board_points`): corner ``(row, col)`` at
``((col - (cols-1)/2) s, (row - (rows-1)/2) s, 0)``, x right, y down; a pose ``(R, t)``
maps board to camera, ``X_cam = R X_b + t``. Square ``(p, q)`` is dark when ``p + q`` is
even (the square outside corner (0, 0) is dark), a white margin one square wide around it,
as :mod:`scenes.targets` draws boards.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from scenes.camera import MeiCamera
from scenes.targets import BORDER_SQUARES


def board_value(xb, yb, rows, cols, square):
    """Reflectance of board-frame points (arrays, metres): 0.06 dark, 0.92 white, NaN off."""
    c = xb / square + (cols - 1) / 2.0
    r = yb / square + (rows - 1) / 2.0
    fc, fr = np.floor(c), np.floor(r)
    on = (c >= -1.0 - BORDER_SQUARES) & (c <= cols + BORDER_SQUARES)
    on &= (r >= -1.0 - BORDER_SQUARES) & (r <= rows + BORDER_SQUARES)
    pattern = (fc >= -1) & (fc <= cols - 1) & (fr >= -1) & (fr <= rows - 1)
    dark = pattern & ((fc + fr) % 2 == 0)
    return np.where(on, np.where(dark, 0.06, 0.92), np.nan)


def _background(d):
    """A smooth, direction-dependent scene behind the boards (not a flat grey)."""
    az = np.arctan2(d[..., 1], d[..., 0])
    return 0.42 + 0.12 * np.sin(3.0 * az) * np.cos(2.0 * d[..., 2]) + 0.06 * d[..., 2]


def render_views(
    cam: MeiCamera,
    poses,
    rows: int,
    cols: int,
    square: float,
    ss: int = 3,
    blur_px: float = 0.6,
    noise: float = 2.0,
    seed: int = 0,
    outside: float = 0.03,
    body: float = 0.1,
    occluders=None,
):
    """8-bit images of one board in several poses.

    Parameters
    ----------
    cam : MeiCamera (its ``mask`` draws the mirror circle and the camera body)
    poses : list of (R (3, 3), t (3,)) board -> camera, metres
    rows, cols, square : inner corners and square size (metres)
    ss : supersampling per pixel side (box filter of the sensor)
    blur_px : Gaussian blur sigma (optics), pixels; noise : sigma of added noise, grey levels
    occluders : optional per-view list of (u0, v0, u1, v1) pixel boxes painted grey (a hand)

    Returns
    -------
    images : list of (H, W) uint8
    """
    W, H = cam.width, cam.height
    rng = np.random.default_rng(seed)
    off = (np.arange(ss) + 0.5) / ss - 0.5
    poses = [(np.asarray(R, dtype=float), np.asarray(t, dtype=float)) for R, t in poses]
    imgs = np.empty((len(poses), H, W))
    chunk = max(1, 400_000 // (W * ss * ss))
    for v0 in range(0, H, chunk):
        # the rays of a block of pixel samples, once for every pose
        v1 = min(H, v0 + chunk)
        vv, uu = np.mgrid[v0:v1, 0:W].astype(float)
        su = (uu[..., None, None] + off[None, None, None, :]).repeat(ss, axis=2)
        sv = (vv[..., None, None] + off[None, None, :, None]).repeat(ss, axis=3)
        uv = np.stack([su.ravel(), sv.ravel()], -1)
        d, ok = cam.unproject(uv)
        base = np.full(len(uv), outside)
        if cam.mask is not None:
            m = cam.mask
            r2 = (uv[:, 0] - m.center[0]) ** 2 + (uv[:, 1] - m.center[1]) ** 2
            base[r2 < m.dead_radius**2] = body
        dd = d[ok]
        base[ok] = _background(dd)
        idx_ok = np.flatnonzero(ok)
        for k, (R, t) in enumerate(poses):
            n = R[:, 2]
            with np.errstate(divide="ignore", invalid="ignore"):
                s = (n @ t) / (dd @ n)
            hit = np.isfinite(s) & (s > 0)
            Xb = (dd[hit] * s[hit, None] - t) @ R
            bv = board_value(Xb[:, 0], Xb[:, 1], rows, cols, square)
            on = np.isfinite(bv)
            val = base.copy()
            val[idx_ok[hit][on]] = bv[on]
            imgs[k, v0:v1] = val.reshape(v1 - v0, W, ss * ss).mean(-1)
    out = []
    for k, img in enumerate(imgs):
        if occluders is not None and occluders[k] is not None:
            for u0, w0, u1, w1 in occluders[k]:
                img[int(w0) : int(w1), int(u0) : int(u1)] = 0.5
        if blur_px > 0:
            img = cv2.GaussianBlur(img, (0, 0), blur_px)
        img = img * 255.0 + rng.normal(0.0, noise, img.shape)
        out.append(np.clip(np.rint(img), 0, 255).astype(np.uint8))
    return out


def corners_truth(cam: MeiCamera, poses, rows, cols, square):
    """Exact corner pixels of each pose, (n_views, rows*cols, 2), through OpenCV's own
    ``cv2.omnidir.projectPoints`` (an implementation independent of ours); NaN where
    :meth:`MeiCamera.project` says the corner is not seen."""
    from calibrate.intrinsics import board_points

    obj = board_points(rows, cols, square)
    K = cam.K
    D = np.array(cam.distortion, dtype=float).reshape(1, 4)
    res = []
    for R, t in poses:
        rvec = cv2.Rodrigues(np.asarray(R, dtype=float))[0]
        uv, _ = cv2.omnidir.projectPoints(
            obj.reshape(-1, 1, 3), rvec, np.asarray(t, dtype=float).reshape(3, 1), K, cam.xi, D
        )
        uv = uv.reshape(-1, 2)
        _, ok = cam.project(obj @ np.asarray(R).T + np.asarray(t))
        uv[~ok] = np.nan
        res.append(uv)
    return np.stack(res)


def look_at_pose(direction, distance, tilt=(0.0, 0.0), roll=0.0):
    """Board pose facing the viewpoint from ``direction`` (camera frame) at ``distance`` m,
    turned by ``tilt`` (two angles about its own axes, radians) and ``roll`` about its normal.
    Returns (R, t) board -> camera."""
    z = np.asarray(direction, dtype=float)
    z = z / np.linalg.norm(z)  # board +z points away from the camera: the pattern faces it
    a = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(a, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z], 1)
    Rt = cv2.Rodrigues(np.array([tilt[0], tilt[1], roll], dtype=float))[0]
    return R @ Rt, z * distance


def ring_poses(n, phi_lo, phi_hi, distance, seed=0, tilt_deg=20.0):
    """``n`` board poses around the camera: azimuths spread over the circle, viewing angles
    alternating between ``phi_lo`` and ``phi_hi`` (radians), seeded random tilts and rolls."""
    rng = np.random.default_rng(seed)
    poses = []
    for k in range(n):
        phi = (phi_lo, phi_hi)[k % 2] + rng.uniform(-0.05, 0.05)
        az = 2 * math.pi * k / n + rng.uniform(-0.15, 0.15)
        d = np.array([math.sin(phi) * math.cos(az), math.sin(phi) * math.sin(az), math.cos(phi)])
        tilt = np.radians(rng.uniform(-tilt_deg, tilt_deg, 2))
        poses.append(look_at_pose(d, distance * rng.uniform(0.9, 1.1), tilt, rng.uniform(-3, 3)))
    return poses

"""Exact labels of a render: each corner's model projection per camera, or None where unseen."""

from __future__ import annotations

import numpy as np

from scenes.rig import CameraEntry, Rig
from scenes.targets import Checkerboard, ray_hits_boards


def corner_visibility(entry: CameraEntry, boards: list[Checkerboard]):
    """Per board: (uv (n, 2) with NaN where unseen, visible (n,) bool).

    A corner is seen when it is inside the omni view (``phi <= phi_max``), its board's
    patterned side faces the camera, and no other board blocks the segment from the viewpoint.
    """
    cam = entry.camera()
    T = entry.cam2world()
    R, O = T[:3, :3], T[:3, 3]
    out = {}
    for k, b in enumerate(boards):
        Pw = b.corners_world()
        uv, ok = cam.project((Pw - O) @ R)
        _, _, n = b.frame()
        facing = (O - Pw) @ n > 0
        blocked = ray_hits_boards(O, Pw, boards, skip=k)
        vis = ok & facing & ~blocked
        uv = uv.copy()
        uv[~vis] = np.nan
        out[b.name] = (uv, vis)
    return out


def _json_points(uv, vis) -> list:
    return [[float(p[0]), float(p[1])] if v else None for p, v in zip(uv, vis, strict=True)]


def observations(rig: Rig, boards: list[Checkerboard]) -> dict:
    """``{camera: {board: [[u, v] or None, ...]}}`` in corner order (JSON-ready, no NaN)."""
    return {
        entry.name: {
            name: _json_points(uv, vis)
            for name, (uv, vis) in corner_visibility(entry, boards).items()
        }
        for entry in rig.cameras
    }


def observations_single(entry: CameraEntry, board: Checkerboard) -> list:
    """One board's corners as seen with no other board in the scene."""
    uv, vis = corner_visibility(entry, [board])[board.name]
    return _json_points(uv, vis)


def square_for(rig: Rig, center, square_px: float) -> float:
    """Square size (m, rounded to mm) that spans ``square_px`` pixels at ``center`` in the rig's
    camera that resolves it worst (``sqrt(R)`` pixels per radian, eq. 10)."""
    sq = 0.0
    for entry in rig.cameras:
        cam = entry.camera()
        v = np.asarray(center, dtype=float) - np.asarray(entry.position)
        r = float(np.linalg.norm(v))
        phi = float(np.arccos(np.clip(v @ np.asarray(entry.axis) / r, -1, 1)))
        sq = max(sq, square_px * r / float(np.sqrt(cam.resolution(phi))))
    return float(round(sq, 3))


def default_boards(rig: Rig, rows: int = 7, cols: int = 10, square_px: float = 12.0):
    """One board both cameras see: ahead of the rig's middle, facing it, world-Z up.

    Distance along the mean optical axis: a quarter of the baseline (at least 0.5 m). Square
    size: ``square_px`` pixels in the camera that resolves the board's centre worst (from the
    resolution R of eq. 10: ``sqrt(R)`` pixels per radian).
    """
    P = np.array([c.position for c in rig.cameras], dtype=float)
    A = np.array([c.axis for c in rig.cameras], dtype=float)
    mid = P.mean(axis=0)
    axis = A.mean(axis=0)
    if np.linalg.norm(axis) < 1e-9:
        axis = A[0]
    axis = axis / np.linalg.norm(axis)
    base = np.linalg.norm(P.max(axis=0) - P.min(axis=0))
    dist = max(0.5, base / 4)
    center = mid + dist * axis
    square = square_for(rig, center, square_px)
    up = (0.0, 0.0, 1.0) if abs(axis[2]) < 0.9 else (0.0, 1.0, 0.0)
    return [
        Checkerboard(
            "board0",
            rows,
            cols,
            square,
            tuple(float(x) for x in center),
            tuple(float(-x) for x in axis),
            up,
        )
    ]

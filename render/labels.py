"""Exact labels of a render: each corner's model projection per camera, or None where unseen."""

from __future__ import annotations

import dataclasses

import numpy as np

from scenes import occlusion
from scenes.occlusion import Occluders
from scenes.rig import CameraEntry, Rig
from scenes.targets import Checkerboard


def corner_visibility(entry: CameraEntry, boards: list[Checkerboard], occluders=None):
    """Per board: (uv (n, 2) with NaN where unseen, visible (n,) bool): the one corner
    visibility (:func:`scenes.occlusion.corner_visibility`: in the omni view, the patterned
    side facing the camera, no occluder on the segment from the viewpoint) with the boards
    hiding each other (``occluders``: a :class:`scenes.occlusion.Occluders` for more: its
    boards are replaced by ``boards``)."""
    occ = Occluders() if occluders is None else occluders
    return occlusion.corner_visibility(entry, dataclasses.replace(occ, boards=list(boards)))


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


def corner_spacing(entry: CameraEntry, board: Checkerboard) -> float:
    """Image spacing (px) of ``board``'s corners in ``entry``: the smaller of the median
    distances between neighbours along rows and along columns, over the corners it sees
    (NaN when no neighbouring pair is seen). A board seen obliquely is foreshortened in one
    direction only: this is the direction that limits detection."""
    uv, _ = corner_visibility(entry, [board])[board.name]
    g = uv.reshape(board.rows, board.cols, 2)
    across = np.linalg.norm(np.diff(g, axis=1), axis=2)  # neighbours in a row
    down = np.linalg.norm(np.diff(g, axis=0), axis=2)  # neighbours in a column
    med = [np.median(d[np.isfinite(d)]) for d in (across, down) if np.isfinite(d).any()]
    return float(min(med)) if med else float("nan")


def _square_from_resolution(rig: Rig, center, square_px: float) -> float:
    """First guess: ``square_px`` pixels at ``center`` from eq. 10 (``sqrt(R)`` px/radian)."""
    sq = 0.0
    for entry in rig.cameras:
        cam = entry.camera()
        v = np.asarray(center, dtype=float) - np.asarray(entry.position)
        r = float(np.linalg.norm(v))
        phi = float(np.arccos(np.clip(v @ np.asarray(entry.axis) / r, -1, 1)))
        sq = max(sq, square_px * r / float(np.sqrt(cam.resolution(phi))))
    return sq


def square_for(
    rig: Rig,
    center,
    square_px: float,
    *,
    normal=None,
    up=(0.0, 0.0, 1.0),
    rows: int = 7,
    cols: int = 10,
    iterations: int = 4,
) -> float:
    """Square size (m, rounded to mm) whose corner spacing in the board's tighter direction
    (rows or columns, :func:`corner_spacing`) is ``square_px`` pixels in the rig's camera
    that sees the board worst.

    Measured from the labels themselves (:func:`corner_spacing` of a ``rows x cols`` board at
    ``center`` facing ``normal``; default: facing the cameras' mean position), starting from
    the resolution of eq. 10 and rescaling a few times (the spacing is nearly proportional
    to the square at a fixed centre). Cameras that see none of the board are ignored; if no
    camera sees it, the eq. 10 guess is returned.
    """
    center = np.asarray(center, dtype=float)
    if normal is None:
        mid = np.mean([c.position for c in rig.cameras], axis=0)
        normal = mid - center
    normal = tuple(float(x) for x in normal)
    if abs(np.dot(np.asarray(up, float), normal)) > 0.9 * np.linalg.norm(normal):
        up = (0.0, 1.0, 0.0)
    sq = _square_from_resolution(rig, center, square_px)
    for _ in range(iterations):
        b = Checkerboard("size", rows, cols, sq, tuple(center), normal, tuple(up))
        worst = np.nanmin([corner_spacing(e, b) for e in rig.cameras] + [np.inf])
        if not np.isfinite(worst) or worst <= 0:
            break
        sq *= float(np.clip(square_px / worst, 1 / 3, 3))
    return float(max(round(sq, 3), 0.001))


def default_boards(rig: Rig, rows: int = 7, cols: int = 10, square_px: float = 12.0):
    """One board both cameras see: ahead of the rig's middle, facing it, world-Z up.

    Distance along the mean optical axis: a quarter of the baseline (at least 0.5 m). Square
    size: :func:`square_for`: the smallest corner spacing, in either direction, is
    ``square_px`` pixels in the camera that sees the board worst.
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
    normal = tuple(float(-x) for x in axis)
    up = (0.0, 0.0, 1.0) if abs(axis[2]) < 0.9 else (0.0, 1.0, 0.0)
    square = square_for(rig, center, square_px, normal=normal, up=up, rows=rows, cols=cols)
    return [Checkerboard("board0", rows, cols, square, tuple(float(x) for x in center), normal, up)]


def camera_label(entry: CameraEntry, **files) -> dict:
    """A camera's entry in ``labels.json`` (render directories and dataset samples): its
    files, image size, OpenCV omnidir export and the rig entry."""
    cam = entry.camera()
    return {
        **files,
        "width": cam.width,
        "height": cam.height,
        "opencv_omnidir": cam.opencv_omnidir(entry.cam2world()),
        "rig": entry.model_dump(mode="json"),
    }


def target_label(board: Checkerboard, **extra) -> dict:
    """A board's entry in ``labels.json``: its definition and world corners."""
    return {**board.to_dict(), "corners_world": board.corners_world().tolist(), **extra}

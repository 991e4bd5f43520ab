"""Checkerboard corners in omni-images, through virtual perspective views of the camera model.

The mirror bends a board's straight edges into curves that OpenCV's detectors do not expect.
So the omni-image is resampled, around the board's direction, into a *virtual pinhole view*
from the effective viewpoint (``cv2.remap`` through :meth:`OmniCamera.project`): there the
board is a plain perspective image of a plane. ``findChessboardCorners`` finds the grid,
``cornerSubPix`` refines it in the view, and each corner maps back through the model
(view pixel -> ray -> ``project``) to omni-image pixels. Optionally a last ``cornerSubPix``
runs on the omni-image itself (``refine_omni``).

Identities: corner ``(row, col)`` in the board's own frame (:mod:`scenes.targets`). OpenCV
returns the grid row-major but may start from either end; the end is fixed by the board's
pattern (the square outside corner (0, 0) is dark; with odd x even corners the opposite end's
is light) and, when a predicted position is given, checked against it. A board cut by the
rim or partly hidden is not found and reported absent, never mislabelled.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from scenes.camera import OmniCamera, world_to_camera

_SUBPIX = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)
#: grey level of view pixels outside the camera's view (beyond the rim, the camera body):
#: white, so that a board next to the rim keeps the quiet zone OpenCV's detector needs
OUTSIDE = 255
#: largest side of a scan view (the search for a board with no prior), pixels
SCAN_MAX_SIZE = 640
#: largest side of a view sized to the boards' extent (wide views, fewer of them)
SCAN_WIDE_SIZE = 400


@dataclass
class VirtualView:
    """A pinhole view from the omni viewpoint: pixel (x, y) looks along ``R @ K^-1 [x, y, 1]``."""

    R: np.ndarray  # (3, 3) view -> omni camera frame
    f: float  # pixels
    size: int
    map_u: np.ndarray  # (size, size) float32 omni u of each view pixel
    map_v: np.ndarray

    def rays(self, xy) -> np.ndarray:
        """Unit rays (omni camera frame) of view pixels (n, 2)."""
        c = (self.size - 1) / 2.0
        xy = np.asarray(xy, dtype=float)
        d = np.stack([(xy[:, 0] - c) / self.f, (xy[:, 1] - c) / self.f, np.ones(len(xy))], -1)
        d = d @ self.R.T
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def pixels(self, rays_cam) -> np.ndarray:
        """View pixels of rays (omni camera frame), (n, 2)."""
        v = np.asarray(rays_cam, dtype=float) @ self.R
        c = (self.size - 1) / 2.0
        return np.stack([c + self.f * v[:, 0] / v[:, 2], c + self.f * v[:, 1] / v[:, 2]], -1)


def virtual_view(
    cam: OmniCamera,
    direction,
    half_fov: float,
    px_per_rad: float,
    up=(0.0, -1.0, 0.0),
    max_size: int = 1400,
) -> VirtualView:
    """A square pinhole view centred on ``direction`` (omni camera frame), ``half_fov`` rad.

    Memoized: a calibration searches every image through the same views of the
    same model, so each distinct (camera, view) is built once; the maps are read-only.
    """
    key = (
        tuple(float(x) for x in np.asarray(direction, dtype=float).ravel()),
        float(half_fov),
        float(px_per_rad),
        tuple(float(x) for x in np.asarray(up, dtype=float).ravel()),
        int(max_size),
    )
    try:
        return _cached_view(cam, *key)
    except TypeError:  # an unhashable camera: build it every time
        return _build_view(cam, *key)


@functools.lru_cache(maxsize=64)
def _cached_view(cam, direction, half_fov, px_per_rad, up, max_size) -> VirtualView:
    return _build_view(cam, direction, half_fov, px_per_rad, up, max_size)


def _build_view(cam, direction, half_fov, px_per_rad, up, max_size) -> VirtualView:
    z = np.asarray(direction, dtype=float)
    z = z / np.linalg.norm(z)
    u = np.asarray(up, dtype=float)
    if abs(np.dot(u, z)) > 0.99:
        u = np.array([1.0, 0.0, 0.0])
    x = np.cross(-u, z)  # view x to the right of "up"
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=1)
    half_fov = min(half_fov, math.radians(75))
    f = px_per_rad
    size = int(min(max_size, 2 * math.ceil(f * math.tan(half_fov)) + 1))
    f = min(f, ((size - 1) / 2.0) / math.tan(half_fov))
    c = (size - 1) / 2.0
    yy, xx = np.mgrid[0:size, 0:size].astype(float)
    d = np.stack([(xx - c) / f, (yy - c) / f, np.ones_like(xx)], -1).reshape(-1, 3) @ R.T
    uv, ok = cam.project(d)
    uv[~ok] = -1.0  # outside the mirror's view: sampled as border (OUTSIDE)
    mu = uv[:, 0].reshape(size, size).astype(np.float32)
    mv = uv[:, 1].reshape(size, size).astype(np.float32)
    for a in (R, mu, mv):
        a.flags.writeable = False
    return VirtualView(R, f, size, mu, mv)


def resample(gray, view, interp: int = cv2.INTER_CUBIC) -> np.ndarray:
    """``gray`` seen through a view's ``map_u``/``map_v`` (a virtual or board-plane view);
    pixels outside the omni-image read as ``OUTSIDE`` (white, the border detectors need)."""
    return cv2.remap(
        gray, view.map_u, view.map_v, interp, borderMode=cv2.BORDER_CONSTANT, borderValue=OUTSIDE
    )


def _gray(img) -> np.ndarray:
    a = np.asarray(img)
    if a.ndim == 3:
        a = cv2.cvtColor(a, cv2.COLOR_BGR2GRAY) if a.dtype == np.uint8 else a[..., :3].mean(-1)
    if a.dtype != np.uint8:
        a = np.clip(a * 255.0 + 0.5, 0, 255).astype(np.uint8)
    return a


def _orient(corners, rows, cols, gray, predicted=None):
    """Put OpenCV's grid (row-major, unknown end) into the board's (row, col) order."""
    g = corners.reshape(rows, cols, 2)
    options = [g, g[::-1, ::-1]]
    if predicted is not None:
        P = np.asarray(predicted, dtype=float).reshape(rows, cols, 2)
        err = [np.nanmean(np.linalg.norm(o - P, axis=2)) for o in options]
        return options[int(np.argmin(err))].reshape(-1, 2)
    # the first square inside the grid (between corners (0, 0) and (1, 1)) is dark, as the
    # one just outside corner (0, 0) is; inside, because outside may lie beyond the rim (dark
    # housing) on a board the rim cuts. Where rows + cols is even both ends are dark: the
    # pattern is symmetric and either labelling is the board
    h, w = gray.shape
    vals = []
    for o in options:
        p = 0.25 * (o[0, 0] + o[0, 1] + o[1, 0] + o[1, 1])
        x, y = round(p[0]), round(p[1])
        vals.append(float(gray[min(max(y, 0), h - 1), min(max(x, 0), w - 1)]))
    return options[int(np.argmin(vals))].reshape(-1, 2)


def saddle_refine(gray, pts, half: int = 4, sigma: float = 1.2, iters: int = 3):
    """Refine X-corners to the saddle point of a quadratic fitted to the smoothed image.

    ``z = a x^2 + b xy + c y^2 + d x + e y + f`` over a ``(2 half + 1)^2`` window around each
    corner (least squares); the saddle solves ``[[2a, b], [b, 2c]] p = -[d, e]``. On
    fronto-parallel squares this beats cornerSubPix's gradient-orthogonality estimate.
    Points whose fit is not a saddle or that move more than ``half`` px keep their input.
    """
    img = cv2.GaussianBlur(gray.astype(np.float64), (0, 0), sigma)
    h, w = img.shape
    yy, xx = np.mgrid[-half : half + 1, -half : half + 1].astype(float)
    A = np.stack(
        [
            xx.ravel() ** 2,
            (xx * yy).ravel(),
            yy.ravel() ** 2,
            xx.ravel(),
            yy.ravel(),
            np.ones(xx.size),
        ],
        -1,
    )
    pinv = np.linalg.pinv(A)
    out = np.asarray(pts, dtype=float).copy()
    start = out.copy()
    for _ in range(iters):
        xs = np.rint(out[:, 0]).astype(int)
        ys = np.rint(out[:, 1]).astype(int)
        inside = (xs - half >= 0) & (ys - half >= 0) & (xs + half < w) & (ys + half < h)
        k = np.nonzero(inside)[0]
        if not len(k):
            break
        # every point's window at once: (n, (2 half + 1)^2) patches, six coefficients each
        yy_i = ys[k, None] + yy.astype(int).ravel()[None, :]
        xx_i = xs[k, None] + xx.astype(int).ravel()[None, :]
        a, b, c, d, e, _ = (img[yy_i, xx_i] @ pinv.T).T
        det = 4 * a * c - b * b  # of [[2a, b], [b, 2c]]
        saddle = det < 0
        with np.errstate(divide="ignore", invalid="ignore"):
            px = (-2 * c * d + b * e) / det
            py = (b * d - 2 * a * e) / det
        move = saddle & (np.abs(px) <= half) & (np.abs(py) <= half)
        out[k[move], 0] = xs[k[move]] + px[move]
        out[k[move], 1] = ys[k[move]] + py[move]
    moved = np.linalg.norm(out - start, axis=1) > half
    out[moved] = start[moved]
    return out


def _refine_on_omni(gray, uv, rows, cols):
    """A last cornerSubPix on the omni-image itself (window ~0.3 of the corner spacing)."""
    spacing = np.median(np.linalg.norm(np.diff(uv.reshape(rows, cols, 2), axis=1), axis=2))
    win = int(max(2, min(6, round(spacing * 0.3))))
    c = cv2.cornerSubPix(
        gray, uv.reshape(-1, 1, 2).astype(np.float32), (win, win), (-1, -1), _SUBPIX
    )
    return c.reshape(-1, 2).astype(float)


def detect_in_view(gray_view, rows: int, cols: int, saddle: bool = False, fast: bool = False):
    """findChessboardCorners + cornerSubPix in a (perspective) view; (rows*cols, 2) or None.

    ``fast`` adds OpenCV's quick rejection of views with no board (``CALIB_CB_FAST_CHECK``):
    a failed search costs a fraction of a full one, so the scan for boards uses it.
    """
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH + cv2.CALIB_CB_NORMALIZE_IMAGE
    if fast:
        flags += cv2.CALIB_CB_FAST_CHECK
    found, c = cv2.findChessboardCorners(gray_view, (cols, rows), flags=flags)
    if not found or c is None or len(c) != rows * cols:
        return None
    c = c.reshape(-1, 2)
    spacing = np.median(np.linalg.norm(np.diff(c.reshape(rows, cols, 2), axis=1), axis=2))
    win = int(max(2, min(12, round(spacing * 0.5))))
    c = cv2.cornerSubPix(
        gray_view, c.reshape(-1, 1, 2).astype(np.float32), (win, win), (-1, -1), _SUBPIX
    )
    c = c.reshape(-1, 2).astype(float)
    if saddle:
        c = saddle_refine(
            gray_view, c, half=int(max(2, round(spacing * 0.3))), sigma=max(0.8, spacing / 16)
        )
    return c


#: cornerSubPix in the raw image: OpenCV's own pipeline's 5 x 5 half-window, smaller on
#: small boards (about a third of the corner spacing)
RAW_SUBPIX_HALF = 5
_RAW_SUBPIX = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01)


#: the classic detector's passes on the raw image, cheapest first: the global threshold alone
#: (one binarization, ~3-15 ms; it finds boards against the frame's edge that the adaptive
#: pass misses), then OpenCV's own adaptive threshold + normalize (7 x 8 binarizations: 0.1-0.2 s
#: to fail on a cut board)
RAW_CLASSIC_FLAGS = (0, cv2.CALIB_CB_ADAPTIVE_THRESH + cv2.CALIB_CB_NORMALIZE_IMAGE)


def detect_raw(gray, rows: int, cols: int, whole_sb: bool = False):
    """The board in the omni-image itself, as OpenCV's own pipeline finds it: the classic
    detector (adaptive threshold + normalize); where it fails, OpenCV's SB detector with a
    half-size pattern and ``CALIB_CB_LARGER`` (the largest rectangle of corners it can
    follow: the whole board, or the part the frame or the rim leaves; ~0.06 s where the
    full-pattern SB detector spends 0.2-0.4 s failing on a cut board); ``whole_sb`` then
    also tries the full-pattern SB detector (when there is no model yet to place a part
    with). Every corner is refined by ``cornerSubPix``. A board seen whole in the raw image
    needs no model at all.

    Returns (uv, grid): ``uv`` (rows*cols, 2) pixels in the board's (row, col) order
    (:func:`_orient`) for a whole board, else None; ``grid`` (n_rows, n_cols, 2) pixels of a
    part in OpenCV's row-major order (its place in the board unknown: placed later through a
    model, :func:`calibrate.intrinsics.place_grid`), else None.
    """
    g = _gray(gray)
    for flags in RAW_CLASSIC_FLAGS:
        ok, c = cv2.findChessboardCorners(g, (cols, rows), flags=flags)
        if ok and c is not None and len(c) == rows * cols:
            return _orient(_raw_subpix(g, c.reshape(rows, cols, 2)), rows, cols, g), None
    grid = raw_grid(g, rows, cols)
    if grid is not None and grid.shape[:2] == (rows, cols):
        return _orient(grid.reshape(-1, 2), rows, cols, g), None
    if whole_sb:
        ok, c = cv2.findChessboardCornersSB(g, (cols, rows), flags=cv2.CALIB_CB_NORMALIZE_IMAGE)
        if ok and c is not None and len(c) == rows * cols:
            return _orient(_raw_subpix(g, c.reshape(rows, cols, 2)), rows, cols, g), None
    return None, grid


def raw_grid(gray, rows: int, cols: int):
    """The largest rectangle of a board's corners in the raw image (OpenCV's SB detector,
    a pattern of at least half the board each way, ``CALIB_CB_LARGER``), refined by
    ``cornerSubPix``: (n_rows, n_cols, 2) pixels, row-major as OpenCV gives them, or None
    (nothing found, or more corners a side than the board has)."""
    pat = (max(2, cols // 2), max(2, rows // 2))
    flags = cv2.CALIB_CB_LARGER + cv2.CALIB_CB_NORMALIZE_IMAGE
    ok, c, meta = cv2.findChessboardCornersSBWithMeta(gray, pat, flags=flags)
    if not ok or c is None or meta is None:
        return None
    h, w = meta.shape[:2]
    if h * w != len(c) or not ((h <= rows and w <= cols) or (h <= cols and w <= rows)):
        return None
    return _raw_subpix(gray, c.reshape(h, w, 2))


def _raw_subpix(gray, grid):
    """``cornerSubPix`` on a (n_rows, n_cols, 2) grid of raw-image corners: OpenCV's own
    pipeline's 5 x 5 half-window, smaller on small boards (0.3 of the spacing along a row)."""
    h, w = grid.shape[:2]
    c = grid.reshape(-1, 2).astype(np.float32)
    sp = float(np.min(np.linalg.norm(np.diff(c.reshape(h, w, 2), axis=1), axis=2)))
    win = int(max(2, min(RAW_SUBPIX_HALF, round(0.3 * sp))))
    c = cv2.cornerSubPix(gray, c.reshape(-1, 1, 2), (win, win), (-1, -1), _RAW_SUBPIX)
    return c.reshape(h, w, 2).astype(float)


def find_board(
    img,
    cam: OmniCamera,
    rows: int,
    cols: int,
    direction_cam,
    extent: float,
    predicted_uv=None,
    refine_omni: bool = False,
    oversample: float = 2.0,
):
    """Corners of one board in an omni-image.

    Parameters
    ----------
    img : (W, W) or (W, W, 3) image (uint8 or float in [0, 1])
    cam : the omni-camera (model orientation, as rendered)
    rows, cols : inner corners of the board
    direction_cam : (3,) direction of the board's centre in the camera frame (approximate)
    extent : half the angle the board spans, radians (approximate)
    predicted_uv : optional (rows*cols, 2) rough positions, to check the grid's orientation
    refine_omni : run a last cornerSubPix on the omni-image

    Returns
    -------
    uv : (rows*cols, 2) float pixels in board (row, col) order, or None when not found
    """
    gray = _gray(img)
    d = np.asarray(direction_cam, dtype=float)
    d = d / np.linalg.norm(d)
    phi = math.acos(max(-1.0, min(1.0, d[2])))
    scale = oversample * math.sqrt(float(cam.resolution(phi)))
    view = virtual_view(cam, d, 1.4 * extent + 0.05, scale)
    v = resample(gray, view)
    c = detect_in_view(v, rows, cols)
    if c is None:
        return None
    pred_view = None
    if predicted_uv is not None:
        r, ok = cam.unproject(np.asarray(predicted_uv, dtype=float))
        pred_view = np.where(ok[:, None], view.pixels(np.where(ok[:, None], r, 0.0)), np.nan)
    c = _orient(c, rows, cols, v, pred_view)
    uv, ok = cam.project(view.rays(c))
    if not ok.all():
        return None
    return _refine_on_omni(gray, uv, rows, cols) if refine_omni else uv


@dataclass
class BoardView:
    """The omni-image resampled on the board's plane: view pixel (x, y) is the plane point
    ``center + (x - cx) s right - (y - cy) s up`` (``s`` metres per pixel), so squares are
    squares whatever the mirror does. Corners found here map back exactly through the same
    plane point -> ray -> ``project`` map (the pose prior only shapes the sampling)."""

    origin: np.ndarray
    right: np.ndarray
    up: np.ndarray
    s: float
    w: int
    h: int
    map_u: np.ndarray
    map_v: np.ndarray

    def points(self, xy) -> np.ndarray:
        xy = np.asarray(xy, dtype=float)
        cx, cy = (self.w - 1) / 2.0, (self.h - 1) / 2.0
        return (
            self.origin
            + ((xy[:, 0] - cx) * self.s)[:, None] * self.right
            - ((xy[:, 1] - cy) * self.s)[:, None] * self.up
        )


def board_view(cam: OmniCamera, cam2world, board, px_per_square: float = 24.0) -> BoardView:
    """Resample an omni-image on a board's (approximate) plane, pattern and border included."""
    T = np.asarray(cam2world, dtype=float)
    right, up, _ = board.frame()
    bw, bh = board.board_half_size
    s = board.square / px_per_square
    w, h = 2 * math.ceil(bw / s) + 1, 2 * math.ceil(bh / s) + 1
    c = np.asarray(board.center, dtype=float)
    # c + x right - y up, a row and a column broadcast (the same operations per pixel as on
    # full (h, w) grids, so the same bits, at a quarter of the time)
    x = (np.arange(w, dtype=float) - (w - 1) / 2.0) * s
    y = (np.arange(h, dtype=float) - (h - 1) / 2.0) * s
    P = ((c + x[:, None] * right)[None, :, :] - (y[:, None] * up)[:, None, :]).reshape(-1, 3)
    uv, ok = cam.project(world_to_camera(T, P))
    uv[~ok] = -1.0
    return BoardView(
        c,
        right,
        up,
        s,
        w,
        h,
        uv[:, 0].reshape(h, w).astype(np.float32),
        uv[:, 1].reshape(h, w).astype(np.float32),
    )


def find_board_on_plane(
    img,
    cam: OmniCamera,
    cam2world,
    board,
    refine_omni: bool = False,
    px_per_square: float = 16.0,
    saddle: bool = True,
    bv: BoardView | None = None,
):
    """Corners of ``board`` (its pose approximately known) via :func:`board_view` (``bv``:
    that view, already built at ``px_per_square``).

    Returns (rows*cols, 2) omni pixels in the board's (row, col) order, or None.
    """
    gray = _gray(img)
    bv = board_view(cam, cam2world, board, px_per_square) if bv is None else bv
    v = resample(gray, bv)
    c = detect_in_view(v, board.rows, board.cols, saddle)
    if c is None:
        return None
    # on the plane the board's own layout predicts the grid: (row, col) -> view pixel
    ids = board.corner_ids()
    pred = np.stack(
        [
            (bv.w - 1) / 2.0 + (ids[:, 1] - (board.cols - 1) / 2.0) * px_per_square,
            (bv.h - 1) / 2.0 + (ids[:, 0] - (board.rows - 1) / 2.0) * px_per_square,
        ],
        -1,
    )
    c = _orient(c, board.rows, board.cols, v, pred)
    T = np.asarray(cam2world, dtype=float)
    uv, ok = cam.project(world_to_camera(T, bv.points(c)))
    if not ok.all():
        return None
    return _refine_on_omni(gray, uv, board.rows, board.cols) if refine_omni else uv


def _plane_pred(bv, board, px_per_square):
    ids = board.corner_ids()
    return np.stack(
        [
            (bv.w - 1) / 2.0 + (ids[:, 1] - (board.cols - 1) / 2.0) * px_per_square,
            (bv.h - 1) / 2.0 + (ids[:, 0] - (board.rows - 1) / 2.0) * px_per_square,
        ],
        -1,
    )


def _squares_inside(bv, pred, px_per_square):
    """(n,) bool: the four squares around each predicted corner lie inside the camera's view
    (a corner against the rim is pulled by the rim's edge and the fill beyond it)."""
    ok = np.ones(len(pred), dtype=bool)
    e = 0.6 * px_per_square
    for dx, dy in ((e, e), (e, -e), (-e, e), (-e, -e)):
        x = np.clip(np.rint(pred[:, 0] + dx).astype(int), 0, bv.w - 1)
        y = np.clip(np.rint(pred[:, 1] + dy).astype(int), 0, bv.h - 1)
        ok &= bv.map_u[y, x] >= 0
    return ok


def corner_support(cam, cam2world, board, px_per_square: float = 16.0, bv=None):
    """(rows*cols,) bool: corners of ``board`` (at its pose) whose four squares are all
    inside the camera's view; a detection's other corners are not to be trusted."""
    bv = board_view(cam, cam2world, board, px_per_square) if bv is None else bv
    return _squares_inside(bv, _plane_pred(bv, board, px_per_square), px_per_square)


def corners_on_plane(
    img,
    cam,
    cam2world,
    board,
    px_per_square: float = 16.0,
    min_contrast: float = 25.0,
    bv=None,
    polarity: float = 1.0,
):
    """The corners of ``board`` that show where its pose puts them: a partial board (cut by
    the rim, partly hidden) gives the corners it has.

    In the board-plane view (:func:`board_view`) each predicted corner is tested for an
    X-corner of the board's own polarity -- the square up-left of corner ``(r, c)`` is dark
    when ``r + c`` is even -- by the quadrant contrast at +-0.3 squares (at least
    ``min_contrast`` grey levels), then refined to its saddle point (:func:`saddle_refine`).

    Returns
    -------
    uv : (rows*cols, 2) omni pixels, NaN rows for corners not seen
    score : float, the sum of the signed contrasts (a pose one square off, or turned by
        180 degrees, scores low: the polarity flips)

    ``polarity`` -1: the real board's squares are the other colour (:func:`board_polarity`).
    """
    gray = _gray(img)
    bv = board_view(cam, cam2world, board, px_per_square) if bv is None else bv
    v = resample(gray, bv, cv2.INTER_LINEAR).astype(np.float64)
    ids = board.corner_ids()
    pred = np.stack(
        [
            (bv.w - 1) / 2.0 + (ids[:, 1] - (board.cols - 1) / 2.0) * px_per_square,
            (bv.h - 1) / 2.0 + (ids[:, 0] - (board.rows - 1) / 2.0) * px_per_square,
        ],
        -1,
    )
    a = 0.3 * px_per_square

    def at(dx, dy):
        x = np.clip(np.rint(pred[:, 0] + dx).astype(int), 0, bv.w - 1)
        y = np.clip(np.rint(pred[:, 1] + dy).astype(int), 0, bv.h - 1)
        return v[y, x]

    s = 0.5 * (at(a, -a) + at(-a, a) - at(-a, -a) - at(a, a))
    signed = s * np.where((ids[:, 0] + ids[:, 1]) % 2 == 0, 1.0, -1.0) * polarity
    ok = signed >= min_contrast
    ok &= _squares_inside(bv, pred, px_per_square)
    uv = np.full((len(ids), 2), np.nan)
    if ok.any():
        half = int(max(2, round(0.3 * px_per_square)))
        c = saddle_refine(v, pred[ok], half=half, sigma=max(0.8, px_per_square / 16))
        T = np.asarray(cam2world, dtype=float)
        q, okp = cam.project(world_to_camera(T, bv.points(c)))
        idx = np.flatnonzero(ok)
        uv[idx[okp]] = q[okp]
    return uv, float(np.sum(signed))


def board_polarity(grays, boards, rows: int, cols: int) -> float:
    """+1 when the real board's squares have the convention's colours in the labelling the
    detections got (the square inside corners (r, c)..(r+1, c+1) dark when r + c is even),
    -1 when they are the other colour: measured on whole boards (``boards``: (rows*cols, 2)
    pixels each, with the image it is in: ``grays``). With an odd ``rows + cols``
    :func:`_orient` labels by the colours, so the answer is +1; with an even one the grid is
    symmetric and a board of the other colouring is labelled the same (MiniOmni's is)."""
    diff = 0.0
    for g, uv in zip(grays, boards, strict=True):
        c = np.asarray(uv, dtype=float).reshape(rows, cols, 2)
        mid = 0.25 * (c[:-1, :-1] + c[:-1, 1:] + c[1:, :-1] + c[1:, 1:])
        h, w = g.shape
        x = np.clip(np.rint(mid[..., 0]).astype(int), 0, w - 1)
        y = np.clip(np.rint(mid[..., 1]).astype(int), 0, h - 1)
        v = g[y, x].astype(float)
        r, k = np.meshgrid(np.arange(rows - 1), np.arange(cols - 1), indexing="ij")
        even = (r + k) % 2 == 0
        if even.any() and (~even).any():
            diff += float(v[even].mean() - v[~even].mean())
    return 1.0 if diff <= 0 else -1.0


def board_direction(board, cam2world):
    """Direction (camera frame) and angular half-extent of a board seen from a camera."""
    T = np.asarray(cam2world, dtype=float)
    c = np.asarray(board.center, dtype=float) - T[:3, 3]
    dist = float(np.linalg.norm(c))
    hw, hh = board.board_half_size
    return (c @ T[:3, :3]) / dist, math.atan2(math.hypot(hw, hh), dist)


def scan_views(cam: OmniCamera, n_ring: int = 10, step: float | None = None, band=None):
    """Directions covering the omni view, for searching boards with no prior (calibration).

    ``step`` (radians): rings of directions about that far apart, each ring with as many as
    its circumference needs (views sized to a board's angular extent), over the band of
    angles from the axis ``band`` = (lo, hi) (where the other boards are) or the whole
    view; else 4 rings of ``n_ring`` and the axis."""
    if step is None:
        dirs = [np.array([0.0, 0.0, 1.0])]
        phis = np.linspace(0.35, cam.phi_max - 0.15, 4)
        counts = [n_ring] * len(phis)
    else:
        lo, hi = band if band is not None else (0.0, cam.phi_max - 0.15)
        hi = min(hi, cam.phi_max - 0.15)
        lo = min(max(lo, 0.0), hi)
        n = max(1, math.ceil((hi - lo) / step))
        phis = np.linspace(lo, hi, n + 1)[1:] - 0.5 * (hi - lo) / n if hi > lo else [hi]
        dirs = [np.array([0.0, 0.0, 1.0])] if lo < 0.5 * step else []
        counts = [max(3, math.ceil(2 * math.pi * math.sin(p) / step)) for p in phis]
    for phi, m in zip(phis, counts, strict=True):
        for k in range(m):
            a = 2 * math.pi * k / m
            dirs.append(
                np.array([math.sin(phi) * math.cos(a), math.sin(phi) * math.sin(a), math.cos(phi)])
            )
    return dirs


def scan_fov(extent: float | None):
    """(half_fov, step) of the scan views for boards of angular half-extent ``extent`` rad
    (None: the fixed 43-degree views): each view holds a whole board that lies within
    ``step / 2`` of its centre."""
    if extent is None:
        return 0.75, None
    half_fov = min(math.radians(75), extent + 0.5)
    return half_fov, max(0.25, 2.0 * (half_fov - extent))


def find_board_anywhere(
    img,
    cam: OmniCamera,
    rows: int,
    cols: int,
    half_fov: float = 0.75,
    with_rays: bool = False,
    thorough: bool = True,
    extent: float | None = None,
    band=None,
):
    """Search the whole omni-image for one board (no prior): try views around the sphere and
    keep the detection whose grid sits nearest its view's centre. ``extent``: the boards'
    angular half-extent (radians) when known, the views sized to it (:func:`scan_fov`).

    Views are first screened with the fast check; only when no view passes (and
    ``thorough``) is the full detector run on each (the same answer where the fast check
    finds the board).
    ``with_rays`` also returns the corners' unit rays (camera frame) from the view, so a
    caller needs no inverse projection.
    """
    gray = _gray(img)
    step = None
    if extent is not None:
        half_fov, step = scan_fov(extent)
    for fast in (True, False) if thorough else (True,):
        best = _scan(gray, cam, rows, cols, half_fov, fast, step, band)
        if best is not None:
            break
    if best is None:
        return None
    rays = best[1].rays(best[2])
    uv, ok = cam.project(rays)
    if not ok.all():
        return None
    return (uv, rays) if with_rays else uv


def _scan_images(gray, cam: OmniCamera, half_fov: float, step: float | None = None, band=None):
    """The scan's virtual perspective views of ``gray``: (view, resampled image) pairs, each
    at about 1.5x the omni-image's linear resolution in its direction (memoized views)."""
    for d in scan_views(cam, step=step, band=band):
        phi = math.acos(d[2])
        scale = 1.5 * math.sqrt(float(cam.resolution(phi)))
        size = SCAN_MAX_SIZE if step is None else SCAN_WIDE_SIZE
        view = virtual_view(cam, d, half_fov, scale, max_size=size)
        v = resample(gray, view)
        yield view, v


def find_subgrid_anywhere(
    img, cam: OmniCamera, rows: int, cols: int, half_fov: float = 0.75, extent=None, band=None
):
    """The largest fully visible rectangle of corners, at least ``rows x cols``, of a board
    that is not wholly visible (cut by the rim, partly hidden): OpenCV's SB detector with
    ``CALIB_CB_LARGER`` in virtual views of the model.

    Returns (rays (n, 3), (n_rows, n_cols)) in OpenCV's row-major order, or None.
    """
    gray = _gray(img)
    flags = cv2.CALIB_CB_LARGER + cv2.CALIB_CB_NORMALIZE_IMAGE
    best = None
    step = None
    if extent is not None:
        half_fov, step = scan_fov(extent)
    for view, v in _scan_images(gray, cam, half_fov, step, band):
        ok, c = cv2.findChessboardCornersSB(v, (cols, rows), flags=flags)
        if not ok or c is None:
            continue
        c = c.reshape(-1, 2).astype(float)
        step = np.linalg.norm(np.diff(c, axis=0), axis=1)
        jump = np.flatnonzero(step > 1.8 * np.median(step))
        per_row = int(jump[0] + 1) if len(jump) else len(c)
        if len(c) % per_row:
            continue
        shape = (len(c) // per_row, per_row)
        if best is None or len(c) > len(best[0]):
            best = (view.rays(c), shape)
    return best


def _scan(gray, cam, rows, cols, half_fov, fast, step=None, band=None):
    best = None
    for view, v in _scan_images(gray, cam, half_fov, step, band):
        c = detect_in_view(v, rows, cols, fast=fast)
        if c is None:
            continue
        off = float(np.linalg.norm(c.mean(axis=0) - (view.size - 1) / 2.0)) / view.size
        if best is None or off < best[0]:
            c = _orient(c, rows, cols, v)
            best = (off, view, c)
            if off < 0.15:  # well inside this view: no other view will do better
                break
    return best

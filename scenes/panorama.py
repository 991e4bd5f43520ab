r"""Exact unwarped views of an omni camera: equirectangular panoramas, cube maps, and
rectified stereo pairs (equirect pairs whose pole is the baseline).

A designed camera, and a calibrated one, is central (one viewpoint ``O``), so every direction
it sees has one image point: a panorama pixel's source position is the camera's own
projection of that pixel's direction (:meth:`project` of the one model in
:mod:`scenes.camera`), not an approximation. The maps hold those positions in float64; the
resampling that uses them (:func:`remap`) is bilinear for images and nearest for labels
(depth, masks, instance ids), so a label is never a blend of two surfaces.

Convention
----------
**Panorama frame.** Axes as OpenCV's camera (``x`` right, ``y`` down, ``z`` forward); a
rotation ``pano2cam`` (3, 3) takes its directions to the camera frame. A unit direction
``d = (x, y, z)`` has longitude ``lon = atan2(x, z)`` in ``[-pi, pi)`` (0 straight ahead,
positive to the right) and latitude ``lat = asin(y)`` in ``[-pi/2, pi/2]`` (negative up).
The default ``pano2cam`` (:func:`axis_up`) puts the panorama's zenith (``-y``) on the camera's
optical axis ``+z_c`` (so ``lat = phi - 90 deg``: row 0 looks along the axis) and its forward
``+z`` on ``+x_c``; :func:`world_up` gives the panorama whose zenith is world up and whose
forward is world ``+X``.

**Equirect pixels** (``W x H``, OpenCV's pixel-centre convention, integer coordinates are
pixel centres)::

    i = (lon + pi)   * W / (2 pi) - 0.5        column
    j = (lat + pi/2) * H / pi     - 0.5        row

This is COLMAP's ``EQUIRECTANGULAR`` camera (``params = [W, H]``) with its half-pixel
offset (COLMAP puts pixel centres at ``+0.5``): tested against pycolmap.

**Cube map**: six ``S x S`` pinhole faces with a 90 degree field of view, focal ``S/2``,
principal point ``((S-1)/2, (S-1)/2)``; each face is an OpenCV camera looking along an axis
of the panorama frame with the ``down`` vector of :data:`CUBE_FACES`.

**Rectified pair**: both cameras get the same panorama-to-world rotation whose zenith is the
baseline ``C2 - C1`` (camera 2 "above"): a point has the same longitude (column) in both and
its latitudes differ along the column. :func:`triangulate_rectified` recovers the point from
``(lon, lat1, lat2)`` and the baseline length.

Depth: a central camera's ray distance is the distance from ``O`` along the pixel's ray, the
same quantity in the omni image and the panorama (see :mod:`scenes.depth`).

Non-central cameras (:class:`~scenes.camera.BuiltCamera` with assembly errors) have no single
viewpoint: :func:`non_centrality` states how far their rays pass from the best single point
and what a central unwarp costs in pixels at given depths.
"""

from __future__ import annotations

import math

import numpy as np

from scenes.errors import InputError

#: cube faces: (name, forward axis, down axis) in the panorama frame
CUBE_FACES = (
    ("front", (0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
    ("right", (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    ("back", (0.0, 0.0, -1.0), (0.0, 1.0, 0.0)),
    ("left", (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    ("up", (0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
    ("down", (0.0, 1.0, 0.0), (0.0, 0.0, -1.0)),
)

MAX_PANO_PIXELS = 64_000_000


def _check_size(width: int, height: int) -> None:
    for name, v in (("width", width), ("height", height)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise InputError(f"panorama {name} must be a positive integer, got {v!r}")
    if int(width) * int(height) > MAX_PANO_PIXELS:
        raise InputError(f"panorama {width} x {height} exceeds {MAX_PANO_PIXELS} pixels")


def equirect_dirs(width: int, height: int) -> np.ndarray:
    """Unit directions (panorama frame) of every equirect pixel centre, (H, W, 3)."""
    _check_size(width, height)
    lon = -math.pi + (np.arange(width) + 0.5) * (2.0 * math.pi / width)
    lat = -math.pi / 2 + (np.arange(height) + 0.5) * (math.pi / height)
    cl = np.cos(lat)[:, None]
    return np.stack(
        [
            cl * np.sin(lon)[None, :],
            np.broadcast_to(np.sin(lat)[:, None], (height, width)),
            cl * np.cos(lon)[None, :],
        ],
        axis=-1,
    )


def lon_lat(d) -> tuple[np.ndarray, np.ndarray]:
    """Longitude and latitude (radians) of directions (..., 3) in the panorama frame."""
    d = np.asarray(d, dtype=float)
    n = np.linalg.norm(d, axis=-1)
    return np.arctan2(d[..., 0], d[..., 2]), np.arcsin(np.clip(d[..., 1] / n, -1.0, 1.0))


def dirs_to_equirect(d, width: int, height: int) -> np.ndarray:
    """Equirect pixel coordinates ``(i, j)`` (float; pixel centres integer) of directions
    (..., 3) in the panorama frame: the inverse of :func:`equirect_dirs`."""
    lon, lat = lon_lat(d)
    i = (lon + math.pi) * (width / (2.0 * math.pi)) - 0.5
    j = (lat + math.pi / 2) * (height / math.pi) - 0.5
    return np.stack([i, j], axis=-1)


def _frame(up, forward) -> np.ndarray:
    """Panorama axes (columns x, y, z) from a zenith ``up`` and a ``forward`` reference
    (projected off ``up``)."""
    y = -np.asarray(up, dtype=float)
    y /= np.linalg.norm(y)
    f = np.asarray(forward, dtype=float)
    z = f - (f @ y) * y
    if np.linalg.norm(z) < 1e-9:
        raise InputError("the panorama's forward direction is parallel to its zenith")
    z /= np.linalg.norm(z)
    return np.stack([np.cross(y, z), y, z], axis=1)


def axis_up() -> np.ndarray:
    """The default ``pano2cam``: zenith on the optical axis ``+z_c``, forward ``+x_c``."""
    return _frame((0.0, 0.0, 1.0), (1.0, 0.0, 0.0))


def world_up(cam2world) -> np.ndarray:
    """``pano2cam`` of the panorama whose zenith is world up ``+Z`` and forward world ``+X``."""
    R = np.asarray(cam2world, dtype=float)[:3, :3]
    return R.T @ _frame((0.0, 0.0, 1.0), (1.0, 0.0, 0.0))


def rectified_pano2world(c1, c2) -> np.ndarray:
    """Panorama-to-world rotation of a rectified pair: zenith along the baseline ``c2 - c1``,
    forward toward world up ``+Z`` projected off it (world ``+X`` for a vertical baseline)."""
    b = np.asarray(c2, dtype=float) - np.asarray(c1, dtype=float)
    B = float(np.linalg.norm(b))
    if not B > 0.0:
        raise InputError("a rectified pair needs two cameras at different positions")
    fwd = (1.0, 0.0, 0.0) if abs(b[2]) > 0.99 * B else (0.0, 0.0, 1.0)
    return _frame(b / B, fwd)


def triangulate_rectified(lon, lat1, lat2, baseline: float) -> np.ndarray:
    r"""Points in the rectified panorama frame of camera 1 (camera 2 at
    ``(0, -baseline, 0)``, its zenith) from their common longitude and two latitudes.

    With :math:`\rho` the distance from the baseline's line,
    :math:`y_1 = \rho\tan\mathrm{lat}_1` and :math:`y_2 = y_1 + B`, so
    :math:`\rho = B / (\tan\mathrm{lat}_2 - \tan\mathrm{lat}_1)`; NaN where the rays do
    not converge.
    """
    lon, t1, t2 = (np.asarray(x, dtype=float) for x in (lon, lat1, lat2))
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = baseline / (np.tan(t2) - np.tan(t1))
    rho = np.where(rho > 0, rho, np.nan)
    return np.stack([rho * np.sin(lon), rho * np.tan(t1), rho * np.cos(lon)], axis=-1)


def _project(cam, d_cam, depth: float | None):
    """Image points of camera-frame directions: exact for a central camera; a non-central
    one sees the point at ``depth`` metres along the direction from its best viewpoint."""
    if hasattr(cam, "is_central") and not cam.is_central:
        c = non_centrality(cam)["centre"]
        D = 10.0 if depth is None else float(depth)
        return cam.project(c + D * d_cam)
    return cam.project(d_cam)


def lookup(cam, dirs_pano, pano2cam=None, depth: float | None = None):
    """Source image positions of panorama directions.

    Parameters
    ----------
    cam : a camera of :mod:`scenes.camera` (``project`` of camera-frame points)
    dirs_pano : (..., 3) float, unit directions in the panorama frame
    pano2cam : (3, 3) float or None (:func:`axis_up`)
    depth : metres, only for a non-central camera (default 10 m)

    Returns
    -------
    uv : (..., 2) float64, pixels of the omni image; NaN where the camera does not see
    ok : (...,) bool
    """
    d = np.asarray(dirs_pano, dtype=float)
    R = axis_up() if pano2cam is None else np.asarray(pano2cam, dtype=float)
    d_cam = d.reshape(-1, 3) @ R.T
    uv, ok = _project(cam, d_cam, depth)
    if hasattr(cam, "valid_mask") and ok.any():
        # the camera's own valid region (rim, dead disc, frame) decides what it sees
        m = cam.valid_mask()
        q = np.rint(np.nan_to_num(uv, nan=-1.0)).astype(int)
        H, W = m.shape
        inside = (q[:, 0] >= 0) & (q[:, 0] < W) & (q[:, 1] >= 0) & (q[:, 1] < H)
        ok = ok & inside
        ok[ok] = m[q[ok, 1], q[ok, 0]]
    uv = np.where(ok[:, None], uv, np.nan)
    return uv.reshape(*d.shape[:-1], 2), ok.reshape(d.shape[:-1])


def equirect_map(cam, width: int, height: int, pano2cam=None, depth: float | None = None):
    """(H, W, 2) source positions and (H, W) validity of an equirect panorama of ``cam``."""
    return lookup(cam, equirect_dirs(width, height), pano2cam, depth)


def cube_dirs(size: int) -> dict[str, np.ndarray]:
    """Per cube face (:data:`CUBE_FACES`), unit directions (panorama frame) of its pixel
    centres, (S, S, 3)."""
    _check_size(size, size)
    f = size / 2.0
    c = (size - 1) / 2.0
    x = (np.arange(size) - c) / f
    X, Y = np.meshgrid(x, x)
    out = {}
    for name, fwd, down in CUBE_FACES:
        z_ax, y_ax = np.asarray(fwd), np.asarray(down)
        x_ax = np.cross(y_ax, z_ax)
        d = X[..., None] * x_ax + Y[..., None] * y_ax + z_ax
        out[name] = d / np.linalg.norm(d, axis=-1, keepdims=True)
    return out


def cube_maps(cam, size: int, pano2cam=None, depth: float | None = None) -> dict:
    """Per face name: ((S, S, 2) source positions, (S, S) validity)."""
    return {k: lookup(cam, d, pano2cam, depth) for k, d in cube_dirs(size).items()}


def remap(img, uv, ok, nearest: bool = False, fill=0):
    """Resample ``img`` (H, W) or (H, W, C) at float64 positions ``uv`` (..., 2).

    Bilinear for images (float64 arithmetic, so the position's precision is kept), nearest
    for labels; ``fill`` where ``ok`` is False or a neighbour lies outside the image.
    """
    a = np.asarray(img)
    H, W = a.shape[:2]
    u = np.where(ok, uv[..., 0], 0.0)
    v = np.where(ok, uv[..., 1], 0.0)
    chan = a.shape[2:]
    if nearest:
        iu, iv = np.rint(u).astype(int), np.rint(v).astype(int)
        good = ok & (iu >= 0) & (iu < W) & (iv >= 0) & (iv < H)
        out = np.full(uv.shape[:-1] + chan, fill, dtype=a.dtype)
        out[good] = a[iv[good], iu[good]]
        return out
    u0, v0 = np.floor(u).astype(int), np.floor(v).astype(int)
    fu, fv = u - u0, v - v0
    good = ok & (u0 >= 0) & (u0 + 1 < W + (fu == 0)) & (v0 >= 0) & (v0 + 1 < H + (fv == 0))
    u1, v1 = np.minimum(u0 + 1, W - 1), np.minimum(v0 + 1, H - 1)
    u0c, v0c = np.clip(u0, 0, W - 1), np.clip(v0, 0, H - 1)
    af = a.astype(np.float64)
    if chan:
        fu, fv = fu[..., None], fv[..., None]
    val = (
        af[v0c, u0c] * (1 - fu) * (1 - fv)
        + af[v0c, u1] * fu * (1 - fv)
        + af[v1, u0c] * (1 - fu) * fv
        + af[v1, u1] * fu * fv
    )
    g = good[..., None] if chan else good
    val = np.where(g, val, fill)
    if np.issubdtype(a.dtype, np.integer):
        info = np.iinfo(a.dtype)
        val = np.clip(np.rint(val), info.min, info.max)
    return val.astype(a.dtype)


def non_centrality(cam, n: int = 64) -> dict:
    """How far a camera is from central, over its valid pixels (an ``n x n`` grid).

    Returns ``centre`` (3,) the point nearest (least squares) to every pixel's ray, camera
    frame, metres; ``rms_mm`` / ``max_mm`` the rays' distances from it. A central camera
    gives zeros (its rays meet at ``O``).
    """
    if not (hasattr(cam, "is_central") and not cam.is_central):
        return {"centre": np.zeros(3), "rms_mm": 0.0, "max_mm": 0.0}
    W, H = cam.size
    g = np.stack(np.meshgrid(np.linspace(0, W - 1, n), np.linspace(0, H - 1, n)), -1)
    o, r, ok = cam.unproject(g.reshape(-1, 2))
    o, r = o[ok], r[ok]
    # sum over rays of (I - r r^T) (c - o) = 0
    P = np.eye(3)[None] - r[:, :, None] * r[:, None, :]
    A = P.sum(0)
    b = np.einsum("nij,nj->i", P, o)
    c = np.linalg.solve(A, b)
    w = o - c
    dist = np.linalg.norm(w - (w * r).sum(1, keepdims=True) * r, axis=1)
    return {
        "centre": c,
        "rms_mm": float(1e3 * np.sqrt(np.mean(dist**2))),
        "max_mm": float(1e3 * dist.max()),
    }


def unwarp_cost_px(cam, depths=(0.5, 1.0, 2.0, 5.0), n: int = 48) -> dict:
    """Pixels a central unwarp of a non-central camera is off, per depth (metres): each
    valid pixel's ray is taken as leaving the best viewpoint (:func:`non_centrality`) and the
    point at that depth is projected through the exact camera; rms and max of the shift."""
    nc = non_centrality(cam, n)
    if nc["max_mm"] == 0.0:
        return {float(D): {"rms_px": 0.0, "max_px": 0.0} for D in depths}
    W, H = cam.size
    g = np.stack(np.meshgrid(np.linspace(0, W - 1, n), np.linspace(0, H - 1, n)), -1)
    g = g.reshape(-1, 2)
    _, r, ok = cam.unproject(g)
    g, r = g[ok], r[ok]
    out = {}
    for D in depths:
        uv, seen = cam.project(nc["centre"] + float(D) * r)
        e = np.linalg.norm(uv[seen] - g[seen], axis=1)
        out[float(D)] = {"rms_px": float(np.sqrt(np.mean(e**2))), "max_px": float(e.max())}
    return out

r"""Depth, stated both ways, and its 16-bit PNG form.

================ ===========================================================================
ray distance     ``|P_cam|``: metres from the camera's viewpoint ``O`` (the mirror's inner
                 focus) to the surface along the pixel's ray; what the renderer's ``depth``
                 AOV holds; the same number in the omni image and in a panorama
z-depth          ``P_cam . z_c``: the signed distance along the optical axis ``+z_c``
                 (camera frame of :mod:`scenes.camera`); ``= ray distance * cos(phi)``, so it
                 is **negative** for rays beyond 90 degrees from the axis (an omni camera
                 sees behind its own image plane) and 0 at ``phi = 90``: not invertible there
PNG16 (mm)       ``uint16`` millimetres, rounded; ``0`` = no surface (no hit, outside the
                 mirror, invalid pixel); ``65535`` = at or beyond 65.535 m; negative z-depth
                 cannot be stored (use float EXR/NPY)
================ ===========================================================================

Float files (EXR, NPY) hold metres with ``0`` where there is no surface, as the dataset's
``<cam>_depth.exr`` does.
"""

from __future__ import annotations

import numpy as np

from scenes.errors import InputError

#: the PNG16 value of "no surface"
PNG16_INVALID = 0
#: the PNG16 value of "at or beyond 65.535 m"
PNG16_FAR = 65535


def pixel_rays(cam) -> tuple[np.ndarray, np.ndarray]:
    """Unit camera-frame rays (H, W, 3) of every pixel centre and their validity (H, W)."""
    W, H = cam.size
    u, v = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
    out = cam.unproject(np.stack([u, v], -1).reshape(-1, 2))
    rays, ok = out[-2], out[-1]  # a non-central camera also returns origins first
    return rays.reshape(H, W, 3), ok.reshape(H, W)


def z_from_ray_distance(depth, rays_cam) -> np.ndarray:
    """z-depth (H, W) from ray distance (H, W) and the pixels' unit rays (H, W, 3); 0 stays
    0 (no surface)."""
    d = np.asarray(depth, dtype=float)
    z = d * np.nan_to_num(np.asarray(rays_cam, dtype=float)[..., 2])
    return np.where(d > 0, z, 0.0)


def ray_distance_from_z(zdepth, rays_cam, min_cos: float = 1e-6) -> np.ndarray:
    """Ray distance from z-depth: ``z / cos(phi)``; NaN where ``|cos phi| < min_cos`` (the
    rays near 90 degrees, where z-depth does not determine the distance); 0 stays 0."""
    z = np.asarray(zdepth, dtype=float)
    c = np.nan_to_num(np.asarray(rays_cam, dtype=float)[..., 2])
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.where(np.abs(c) >= min_cos, z / c, np.nan)
    return np.where(z == 0, 0.0, d)


def to_png16_mm(depth_m) -> np.ndarray:
    """Metres (>= 0, 0 = no surface) as uint16 millimetres (see the table above)."""
    d = np.asarray(depth_m, dtype=float)
    if np.any(d < 0):
        raise InputError("PNG16 depth holds distances >= 0 (negative z-depth needs EXR/NPY)")
    mm = np.rint(np.nan_to_num(d, nan=0.0) * 1000.0)
    out = np.where(mm >= PNG16_FAR, PNG16_FAR, mm)
    out = np.where((d > 0) & (out == 0), 1, out)  # a surface closer than 0.5 mm is not "none"
    return out.astype(np.uint16)


def from_png16_mm(png) -> np.ndarray:
    """uint16 millimetres back to metres: 0 stays 0 (no surface), 65535 becomes ``inf``
    (at or beyond 65.535 m)."""
    a = np.asarray(png)
    if a.dtype != np.uint16:
        raise InputError(f"PNG16 depth must be uint16, got {a.dtype}")
    m = a.astype(np.float64) / 1000.0
    return np.where(a == PNG16_FAR, np.inf, m)

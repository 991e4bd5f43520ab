r"""Frames: the camera's pose in the world and the rotations between them.

Convention
----------
- **World**: right-handed, metres, Z up, floor ``Z = 0``.
- **Camera frame**: origin at the mirror's inner focus ``O`` (the single effective viewpoint);
  ``+z_c`` is the optical axis ``a`` (from ``O`` toward the pinhole and the scene).
- **cam2world** from the axis ``a`` and world up ``U = (0, 0, 1)`` (``U = (0, 1, 0)`` when
  ``a`` is parallel to it): ``x_c = normalize(a x U)``, ``y_c = a x x_c``, ``z_c = a``
  (x right, y down, z forward, as OpenCV). ``P_world = R @ P_cam + O``.
- Transforms are named ``A2B`` (``cam2world``, ``world2cam``); points ``P_world``, ``P_cam``;
  stacked vectors are ``(..., 3)`` float64 arrays.

>>> import numpy as np
>>> axis_rotation([0.0, 1.0, 0.0]).round(12).tolist()
[[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]
"""

from __future__ import annotations

import math

import numpy as np

from scenes.errors import InputError


def axis_rotation(axis):
    """cam2world rotation from optical axes (the frame rule of the module docstring).

    Parameters
    ----------
    axis : (..., 3) float
        Optical axes in world (any length but zero).

    Returns
    -------
    R : (..., 3, 3) float
        Columns ``x_c, y_c, z_c`` in world coordinates, so ``P_world = R @ P_cam + O``.
    """
    a = np.asarray(axis, dtype=float)
    n = np.linalg.norm(a, axis=-1, keepdims=True)
    if np.any(n == 0) or not np.all(np.isfinite(a)):
        raise InputError("optical axis must be a finite non-zero vector")
    z = a / n
    up = np.broadcast_to(np.array([0.0, 0.0, 1.0]), z.shape).copy()
    parallel = np.abs(z[..., 2]) > 1.0 - 1e-12
    up[parallel] = (0.0, 1.0, 0.0)
    x = np.cross(z, up)
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


def cam2world_from_axis(position, axis):
    """4x4 cam2world transform of a camera at ``position`` (metres) looking along ``axis``."""
    T = np.eye(4)
    T[:3, :3] = axis_rotation(axis)
    T[:3, 3] = np.asarray(position, dtype=float)
    return T


def world_to_camera(cam2world, P_world) -> np.ndarray:
    """World points (n, 3) in the frame of the camera posed at ``cam2world`` (4x4):
    ``R^T (P - O)``, the one place this is written (a rig entry's :meth:`to_camera` too)."""
    T = np.asarray(cam2world, dtype=float)
    return (np.asarray(P_world, dtype=float) - T[:3, 3]) @ T[:3, :3]


def camera_to_world_dirs(cam2world, d_cam) -> np.ndarray:
    """Directions (n, 3) of a camera's frame in world (``R d``)."""
    return np.asarray(d_cam, dtype=float) @ np.asarray(cam2world, dtype=float)[:3, :3].T


def world_to_camera_dirs(cam2world, d_world) -> np.ndarray:
    """World directions (or world vectors from the viewpoint) (n, 3) in a camera's frame
    (``R^T d``); ``cam2world`` 4x4, or its 3x3 rotation."""
    return np.asarray(d_world, dtype=float) @ np.asarray(cam2world, dtype=float)[:3, :3]


def _world2cam_rvec_tvec(cam2world):
    import cv2  # local: the model itself does not need OpenCV

    T = np.asarray(cam2world, dtype=float)
    R_w2c = T[:3, :3].T
    t_w2c = -R_w2c @ T[:3, 3]
    rvec, _ = cv2.Rodrigues(R_w2c)
    return rvec.ravel().tolist(), t_w2c.tolist()


def rotate(R, v):
    """``R @ v`` for stacked vectors ``v`` (..., 3) (``v @ R.T`` without BLAS: for (n, 3)
    arrays numpy's matmul goes through a threaded GEMM, 10-40x slower here under load)."""
    return np.einsum("ij,...j->...i", R, v)


def rotation_from_vector_deg(rv_deg):
    """Rotation matrix of a rotation vector given in degrees (Rodrigues), (3, 3)."""
    r = np.radians(np.asarray(rv_deg, dtype=float))
    t = float(np.linalg.norm(r))
    if t == 0.0:
        return np.eye(3)
    k = r / t
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(t) * K + (1.0 - math.cos(t)) * (K @ K)

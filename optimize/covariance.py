r"""Covariance baselines of Sec. VII.B.1: DET, TR, MAXEIG, MAXDIAG.

The mid-point triangulated point ``P = f(u1, v1, u2, v2)`` has covariance (eq. 72)

.. math:: \Sigma_P = J\,\Sigma_p\,J^T,\qquad J = \partial f / \partial(u_1, v_1, u_2, v_2)

with ``Sigma_p = I`` as in the paper. ``J`` is computed analytically: the mid-point
Jacobian of :func:`scenes.triangulation.midpoint_jacobian` composed with each camera's ray
Jacobian (:func:`scenes.camera.mei_ray_jacobian`), so
``Sigma_P = J1 A1 A1^T J1^T + J2 A2 A2^T J2^T``. The paper's finite differences (step
``1e-10`` px) are :func:`covariance_fd`, for comparison and the benchmark.

The four measures: ``det``, ``trace``, largest eigenvalue, largest diagonal element of
``Sigma_P`` (units m^6, m^2, m^2, m^2 per px^2). Points outside a view or on the baseline: inf.
"""

from __future__ import annotations

import numpy as np

from optimize.error_model import CameraArrays
from scenes.camera import (
    camera_to_world_dirs,
    gamma_from_focal,
    mei_ray_jacobian,
    world_to_camera,
    xi_from_eccentricity,
)
from scenes.triangulation import midpoint, midpoint_jacobian

CRITERIA = ("det", "trace", "maxeig", "maxdiag")


def _rays(P, cam: CameraArrays):
    pos = np.asarray(cam.position, dtype=float)
    v = P - pos[..., None, :]
    r = np.linalg.norm(v, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        d = v / r[..., None]
    cphi = np.einsum("...nk,...k->...n", d, np.asarray(cam.axis, dtype=float))
    ok = (r > 0) & (cphi >= np.cos(np.asarray(cam.phi_max, dtype=float))[..., None] - 1e-12)
    return d, ok


def ray_jacobians_world(P, cam: CameraArrays):
    """d(world ray)/d(u, v) at each (camera, point), (..., n, 3, 2), and in-view flags."""
    d, ok = _rays(P, cam)
    R = cam.rotation  # (..., 3, 3)
    d_cam = np.einsum("...ji,...nj->...ni", R, d)  # R^T d
    eps = np.asarray(cam.eps, dtype=float)
    xi = xi_from_eccentricity(eps)[..., None]
    gamma = gamma_from_focal(cam.f, eps)[..., None]
    with np.errstate(invalid="ignore", divide="ignore"):
        A = mei_ray_jacobian(d_cam, xi, gamma)
    return np.einsum("...ij,...njk->...nik", R, A), d, ok


def covariance(P_world, cam1: CameraArrays, cam2: CameraArrays):
    """Sigma_P at each point for each camera pair, (..., n, 3, 3); NaN where degenerate."""
    P = np.asarray(P_world, dtype=float)
    A1, d1, ok1 = ray_jacobians_world(P, cam1)
    A2, d2, ok2 = ray_jacobians_world(P, cam2)
    O1 = np.broadcast_to(np.asarray(cam1.position, dtype=float)[..., None, :], d1.shape)
    O2 = np.broadcast_to(np.asarray(cam2.position, dtype=float)[..., None, :], d2.shape)
    with np.errstate(invalid="ignore", divide="ignore"):
        J1, J2 = midpoint_jacobian(O1, d1, O2, d2)
        K1 = J1 @ A1
        K2 = J2 @ A2
        S = K1 @ np.swapaxes(K1, -1, -2) + K2 @ np.swapaxes(K2, -1, -2)
    sin_b = np.linalg.norm(np.cross(d1, d2), axis=-1)
    ok = ok1 & ok2 & (sin_b > 1e-12)
    return np.where(ok[..., None, None], S, np.nan), ok


def measures(S, ok=None) -> dict:
    """The four scalar measures of covariance matrices (..., 3, 3); inf where not ok."""
    if ok is None:
        ok = np.isfinite(S).all(axis=(-1, -2))
    Ss = np.where(ok[..., None, None], S, np.eye(3))
    out = {
        "det": np.linalg.det(Ss),
        "trace": np.trace(Ss, axis1=-2, axis2=-1),
        "maxeig": np.linalg.eigvalsh(Ss)[..., -1],
        "maxdiag": np.diagonal(Ss, axis1=-2, axis2=-1).max(axis=-1),
    }
    return {k: np.where(ok, v, np.inf) for k, v in out.items()}


def covariance_fd(P_world, cams, cam2worlds, h: float = 1e-10, central: bool = False):
    """Sigma_P by finite differences through project -> perturb -> unproject -> mid-point.

    The paper's method (forward differences, ``h = 1e-10`` px). ``cams``: two
    :class:`scenes.camera.OmniCamera`, ``cam2worlds``: their (4, 4) poses. Returns (n, 3, 3).
    """
    P = np.asarray(P_world, dtype=float)
    T1, T2 = (np.asarray(T, dtype=float) for T in cam2worlds)
    uv = []
    for cam, T in zip(cams, (T1, T2), strict=True):
        uv.append(cam.project(world_to_camera(T, P))[0])
    base = np.concatenate(uv, axis=1)  # (n, 4)

    def tri(q):
        rays = []
        for k, (cam, T) in enumerate(zip(cams, (T1, T2), strict=True)):
            r, _ = cam.unproject(q[:, 2 * k : 2 * k + 2])
            rays.append(camera_to_world_dirs(T, r))
        return midpoint(T1[:3, 3], rays[0], T2[:3, 3], rays[1])[0]

    P0 = tri(base) if not central else None
    J = np.empty((len(P), 3, 4))
    for k in range(4):
        e = np.zeros(4)
        e[k] = h
        if central:
            J[:, :, k] = (tri(base + e) - tri(base - e)) / (2 * h)
        else:
            J[:, :, k] = (tri(base + e) - P0) / h
    return J @ np.swapaxes(J, -1, -2)

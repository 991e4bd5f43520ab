r"""The paper's analytic 3D measurement error E(P) (Theorem 2), in 3D and vectorized.

For a point ``P`` seen by two omni-cameras at ``O1``, ``O2``:

.. math::
    E(P) = \max(E_1, E_2) = \frac{\sqrt{G_1^2 + 2 G_1 G_2 |\cos\beta| + G_2^2}\,\sqrt{dA}}
                                {\sin\beta},\qquad
    G_i = \frac{|O_i P|}{\sqrt{R(\varepsilon_i, f_i, \phi_i)}}

where ``beta`` (the paper's ``theta2 - theta1``) is the parallax angle at ``P`` between the two
viewing rays, ``phi_i`` the angle between ray ``i`` and camera ``i``'s own optical axis, and ``R``
the resolution of eq. (10) taken from :mod:`scenes.camera`. The paper derives it in the plane
of the two cameras and the point; the same expression holds in 3D because ``beta`` and the
distances are those of that plane. ``dA`` is the image area of the detection error, px^2
(default 1): with it ``E`` is in the units of the positions (metres) per pixel.

Degenerate points, on the baseline (``sin beta = 0``), at a camera centre, or outside a
camera's view (``phi > phi_max``), get ``+inf``; never NaN.

References
----------
Theorem 2, eqs. (20)-(21); eq. (25) for ``E_w``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from optimize import kernels
from scenes.camera import OmniCamera, axis_rotation, resolution_cos, world_to_camera_dirs

# cos(phi) may exceed cos(phi_max) by rounding on points exactly on the cone.
_CONE_TOL = 1e-12


@dataclass(frozen=True)
class CameraArrays:
    """Many cameras at once, as arrays that broadcast against each other.

    Attributes
    ----------
    position : (..., 3) float, metres (world)
    axis : (..., 3) float, unit optical axes (world)
    eps : (...) float, mirror eccentricities (NaN for a calibrated camera)
    f : (...) float, pinhole focal lengths, pixels (NaN for a calibrated camera)
    phi_max : (...) float, half omni viewing angles, radians
    models : None, or one camera object per camera (leading shape flattened): the cameras
        are not all designed hyperbolic ones, and E takes the resolution from each model's
        ``resolution_dir`` and the view from its ``in_view`` (numpy; see :func:`point_errors`)
    rotations : None, or (..., 3, 3) cam2world rotations of ``models`` (their full poses)
    """

    position: np.ndarray
    axis: np.ndarray
    eps: np.ndarray
    f: np.ndarray
    phi_max: np.ndarray
    models: tuple | None = None
    rotations: np.ndarray | None = None

    @classmethod
    def from_cameras(cls, cameras: list, cam2worlds) -> CameraArrays:
        """From camera objects and their (N, 4, 4) poses. Designed cameras
        (:class:`scenes.camera.OmniCamera`) give the closed-form arrays; any other camera
        (e.g. a calibrated :class:`scenes.camera.MeiCamera`) makes the set general."""
        T = np.asarray(cam2worlds, dtype=float)
        hyper = all(isinstance(c, OmniCamera) for c in cameras)
        nan = math.nan
        return cls(
            position=T[..., :3, 3],
            axis=T[..., :3, 2],
            eps=np.array([c.eccentricity if isinstance(c, OmniCamera) else nan for c in cameras]),
            f=np.array([c.f if isinstance(c, OmniCamera) else nan for c in cameras]),
            phi_max=np.array([c.phi_max for c in cameras]),
            models=None if hyper else tuple(cameras),
            rotations=None if hyper else T[..., :3, :3],
        )

    @property
    def rotation(self) -> np.ndarray:
        """(..., 3, 3) cam2world rotations (the frame rule of :mod:`scenes.camera`, or the
        models' own poses)."""
        if self.rotations is not None:
            return np.asarray(self.rotations, dtype=float)
        return axis_rotation(self.axis)

    def take(self, index) -> CameraArrays:
        """Select cameras along the leading axis."""
        models = rotations = None
        if self.models is not None:
            sel = np.arange(len(self.models))[index]
            models = tuple(self.models[k] for k in np.atleast_1d(sel))
            rotations = np.asarray(self.rotations)[index]
        return CameraArrays(
            self.position[index],
            self.axis[index],
            np.asarray(self.eps)[index],
            np.asarray(self.f)[index],
            np.asarray(self.phi_max)[index],
            models,
            rotations,
        )


def _ray_terms_models(px, py, pz, cam: CameraArrays):
    """:func:`ray_terms` for general cameras: resolution from each model's Jacobian
    (``resolution_dir``, pixel area per steradian along the ray), view from ``in_view``.
    A loop over cameras (few), vectorized over points."""
    pos = np.asarray(cam.position, dtype=float)
    lead = pos.shape[:-1]
    pos = pos.reshape(-1, 3)
    rot = np.asarray(cam.rotations, dtype=float).reshape(-1, 3, 3)
    P = np.stack([px, py, pz], axis=-1)
    K, n = len(cam.models), len(px)
    D, G, OK = np.empty((K, n, 3)), np.empty((K, n)), np.empty((K, n), bool)
    for k, model in enumerate(cam.models):
        v = P - pos[k]
        r = np.linalg.norm(v, axis=-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            d = v / r[:, None]
        ok = (r > 0) & np.asarray(model.in_view(world_to_camera_dirs(rot[k], v)), dtype=bool)
        # resolution only where the ray is seen (undefined elsewhere)
        R = np.ones(n)
        R[ok] = model.resolution_dir(world_to_camera_dirs(rot[k], d[ok]))
        ok &= np.isfinite(R) & (R > 0)
        D[k], OK[k] = d, ok
        with np.errstate(divide="ignore", invalid="ignore"):
            G[k] = np.where(ok, r / np.sqrt(np.where(ok, R, 1.0)), np.inf)
    D = D.reshape(*lead, n, 3)
    return (D[..., 0], D[..., 1], D[..., 2]), G.reshape(*lead, n), OK.reshape(*lead, n)


def ray_terms(px, py, pz, cam: CameraArrays):
    """Unit rays (components) from one camera to the points, G = |OP| / sqrt(R), in-view flag.

    Component arrays instead of (n, 3) stacks: this is the hot path of every optimizer.
    """
    if cam.models is not None:
        return _ray_terms_models(px, py, pz, cam)
    pos = np.asarray(cam.position, dtype=float)
    ax = np.asarray(cam.axis, dtype=float)
    vx = px - pos[..., 0, None]
    vy = py - pos[..., 1, None]
    vz = pz - pos[..., 2, None]
    r = np.sqrt(vx * vx + vy * vy + vz * vz)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_r = 1.0 / r
        dx, dy, dz = vx * inv_r, vy * inv_r, vz * inv_r
        cphi = dx * ax[..., 0, None] + dy * ax[..., 1, None] + dz * ax[..., 2, None]
    eps = np.asarray(cam.eps, dtype=float)[..., None]
    f = np.asarray(cam.f, dtype=float)[..., None]
    cmax = np.cos(np.asarray(cam.phi_max, dtype=float))[..., None]
    with np.errstate(divide="ignore", invalid="ignore"):
        R = resolution_cos(eps, f, cphi)
        ok = (r > 0) & (cphi >= cmax - _CONE_TOL) & (R > 0)
        G = np.where(ok, r / np.sqrt(np.where(ok, R, 1.0)), np.inf)
    return (dx, dy, dz), G, ok


def _pack(cam: CameraArrays, lead) -> np.ndarray:
    """(K, 9) float rows (position, axis, eps, f, cos phi_max) broadcast to ``lead``."""
    cols = [
        np.broadcast_to(np.asarray(cam.position, dtype=float), (*lead, 3)),
        np.broadcast_to(np.asarray(cam.axis, dtype=float), (*lead, 3)),
        np.broadcast_to(np.asarray(cam.eps, dtype=float)[..., None], (*lead, 1)),
        np.broadcast_to(np.asarray(cam.f, dtype=float)[..., None], (*lead, 1)),
        np.broadcast_to(np.cos(np.asarray(cam.phi_max, dtype=float))[..., None], (*lead, 1)),
    ]
    return np.ascontiguousarray(np.concatenate(cols, axis=-1).reshape(-1, 9))


def _lead_shape(cam: CameraArrays) -> tuple:
    return np.broadcast_shapes(
        np.shape(cam.position)[:-1],
        np.shape(cam.axis)[:-1],
        np.shape(cam.eps),
        np.shape(cam.f),
        np.shape(cam.phi_max),
    )


def point_errors(P_world, cam1: CameraArrays, cam2: CameraArrays, dA: float = 1.0):
    """E(P) of Theorem 2 for every (camera pair, point).

    The compiled kernel (:mod:`optimize.kernels`) when it is available, else
    :func:`point_errors_numpy` (the reference it is tested against). Cameras that are not
    designed hyperbolic ones (``cam.models``, e.g. calibrated Mei cameras) go through numpy
    with each model's ``resolution_dir`` (the projection Jacobian's pixel area per
    steradian) in place of eq. (10)'s ``R`` and the model's own view test.

    Parameters
    ----------
    P_world : (n, 3) float, metres
    cam1, cam2 : CameraArrays with leading shape ``(...)`` (e.g. ``(k,)`` candidate rigs or
        ``()`` for one rig)
    dA : float, px^2
        Image area of the detection error.

    Returns
    -------
    E : (..., n) float, metres (per sqrt(dA) pixel); ``+inf`` at degenerate points
    """
    if cam1.models is not None or cam2.models is not None:
        return point_errors_numpy(P_world, cam1, cam2, dA)
    P = np.asarray(P_world, dtype=float)
    lead = np.broadcast_shapes(_lead_shape(cam1), _lead_shape(cam2))
    work = math.prod(lead) * len(P) * kernels.NUMPY_E_SECONDS
    kernel = kernels.get("point_errors", numpy_seconds=work)
    if kernel is None:
        return point_errors_numpy(P_world, cam1, cam2, dA)
    px, py, pz = (np.ascontiguousarray(P[:, k]) for k in range(3))
    out = np.empty((math.prod(lead), len(P)))
    kernel(px, py, pz, _pack(cam1, lead), _pack(cam2, lead), math.sqrt(dA), _CONE_TOL, out)
    return out.reshape(*lead, len(P))


def point_errors_numpy(P_world, cam1: CameraArrays, cam2: CameraArrays, dA: float = 1.0):
    """:func:`point_errors` in numpy: the reference (and the fallback without numba)."""
    P = np.asarray(P_world, dtype=float)
    px, py, pz = (np.ascontiguousarray(P[:, k]) for k in range(3))
    (ax, ay, az), G1, ok1 = ray_terms(px, py, pz, cam1)
    (bx, by, bz), G2, ok2 = ray_terms(px, py, pz, cam2)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        cos_b = ax * bx + ay * by + az * bz
        cx, cy, cz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
        sin_b = np.sqrt(cx * cx + cy * cy + cz * cz)
        ok = ok1 & ok2 & (sin_b > 0)
        num = G1 * G1 + 2.0 * G1 * G2 * np.abs(cos_b) + G2 * G2
        E = np.sqrt(num) * (math.sqrt(dA) / sin_b)
    return np.where(ok, E, np.inf)


def worst_error(P_world, cam1: CameraArrays, cam2: CameraArrays, dA: float = 1.0):
    """``E_w`` = max of E over the points (eq. 25), shape ``(...)``."""
    return point_errors(P_world, cam1, cam2, dA).max(axis=-1)

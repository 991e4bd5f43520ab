r"""The catadioptric omni-camera: a hyperboloidal mirror watched by a pinhole at its outer focus.

This is the one camera model of omnistereo; every stage (optimizer, renderer, detector,
triangulation, calibration) goes through it.

Frames
------
**Camera frame** (paper Fig. 3). Origin at the mirror's inner focus ``O``, the single
effective viewpoint. ``+z`` is the optical axis, pointing from ``O`` toward the pinhole and
the scene. The mirror is the sheet

.. math:: \frac{(z-c)^2}{a^2} - \frac{x^2+y^2}{b^2} = 1,\quad z < c,\quad c=\sqrt{a^2+b^2},
          \quad \varepsilon = c/a > 1

and the pinhole sits at ``(0, 0, 2c)`` looking down ``-z`` at it. ``phi`` is the angle between
a viewing ray (from ``O`` toward a scene point) and ``+z``; ``tau`` is the angle between the
reflected ray and the pinhole's axis.

**Image**. ``u`` along ``x_c``, ``v`` along ``y_c``; OpenCV's pixel-centre convention (integer
coordinates are pixel centres, a ``W``-pixel image spans ``[-0.5, W-0.5]``); principal point
``((W-1)/2, (W-1)/2)``. The mirror rim fills the image's inscribed circle:
``f = (W/2) / tan(tau_max)``. The physical pinhole image is the mirror image of this one; the
renderer stores images in the model's orientation, so ``project`` is where a point appears.

**World pose**. ``cam2world`` is built from the optical axis ``a`` and world up ``U = (0,0,1)``
(``U = (0,1,0)`` when ``a`` is parallel to it): ``x_c = normalize(a x U)``,
``y_c = a x x_c``, ``z_c = a`` (x right, y down, z forward, as OpenCV).

Equivalence
-----------
The projection is Mei's unified model with :math:`\xi = 2\varepsilon/(1+\varepsilon^2)` and
:math:`\gamma = f(\varepsilon^2-1)/(\varepsilon^2+1)`, no distortion:

.. math:: u = \gamma\,\frac{x}{z + \xi\,\|P\|} + c_x,\qquad
          v = \gamma\,\frac{y}{z + \xi\,\|P\|} + c_y

which is what ``cv2.omnidir.projectPoints`` computes with the export of
:meth:`OmniCamera.opencv_omnidir`.

References
----------
S.-E. Shih and W.-H. Tsai, "Optimal design and placement of omni-cameras in binocular vision
systems for accurate 3D data measurement": eq. (1) mirror, eq. (2)-(3) projection, Theorem 1
eq. (4) eccentricity, eq. (10) resolution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from scenes.errors import InputError

#: default physical rim radius of the mirror, metres (only renders care about scale)
DEFAULT_RIM_RADIUS = 0.03

# Rays exactly on the rim must count as inside despite rounding in the closed forms.
_VIEW_TOL = 1e-12

#: the calibrated model's domain ends where the radial distortion's slope falls to this
_FOLD_SLOPE = 0.2


# --------------------------------------------------------------------------- formulas
def eccentricity_for_view(phi_max, tau_max, check=True):
    r"""Eccentricity of the mirror whose rim is seen at ``tau_max`` and views up to ``phi_max``.

    .. math:: \varepsilon = \frac{\sin\phi_{max} + \sin\tau_{max}}{\sin(\phi_{max} - \tau_{max})}

    Parameters
    ----------
    phi_max : float or array, radians
        Half the omni viewing angle, in ``(tau_max, pi - tau_max)``: at ``pi - tau_max`` the
        rim runs off to infinity along the mirror's asymptote (``eps = 1/cos(tau_max)``).
    tau_max : float or array, radians
        Half the pinhole's viewing angle, in ``(0, pi/2)``.

    Returns
    -------
    eps : float or array, > 1

    check : bool
        Validate the angles (default). Vectorized callers that screen many candidates pass
        ``False`` and get NaN/inf/negative values where the request is impossible.

    Raises
    ------
    InputError
        when ``phi_max <= tau_max`` (a mirror cannot narrow the view),
        ``phi_max >= pi - tau_max`` (no finite mirror) or ``tau_max`` outside ``(0, pi/2)``.

    References
    ----------
    Theorem 1, eq. (4).
    """
    phi = np.asarray(phi_max, dtype=float)
    tau = np.asarray(tau_max, dtype=float)
    if not check:
        with np.errstate(divide="ignore", invalid="ignore"):
            eps = (np.sin(phi) + np.sin(tau)) / np.sin(phi - tau)
        return np.where((phi > tau) & (phi < math.pi - tau), eps, np.nan)
    _check_tau(tau)
    if np.any(~np.isfinite(phi)) or np.any(phi <= tau) or np.any(phi >= math.pi - tau):
        fov = float(np.degrees(2 * tau).max())
        raise InputError(
            "omni viewing angle 2*phi_max must lie between the pinhole's viewing angle "
            f"{fov:.3f} deg and {360 - fov:.3f} deg (got {float(np.degrees(2 * phi).max()):.3f})"
        )
    eps = (np.sin(phi) + np.sin(tau)) / np.sin(phi - tau)
    return float(eps) if eps.ndim == 0 else eps


class NumpyOps:
    """Array operations the closed forms need; :mod:`render` passes a Dr.Jit equivalent so that
    the renderer's sensor runs these very formulas on the JIT."""

    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    atan = staticmethod(np.arctan)
    atan2 = staticmethod(np.arctan2)
    sqrt = staticmethod(np.sqrt)
    select = staticmethod(np.where)


def phi_from_tau(eps, tau, ops=NumpyOps):
    r"""Viewing angle ``phi`` of the scene ray imaged at pinhole angle ``tau`` (paper eq. 2).

    .. math:: \tan\phi = \frac{(\varepsilon^2-1)\sin\tau}{(\varepsilon^2+1)\cos\tau - 2\varepsilon}

    written with ``atan2`` so that rays beyond 90 deg come out in ``(pi/2, pi)``.

    Parameters
    ----------
    eps : float or array, > 1
    tau : float or array, radians, >= 0
    ops : namespace of array functions (numpy by default)

    Returns
    -------
    phi : array, radians in ``[0, pi)``
    """
    if ops is NumpyOps:
        eps = np.asarray(eps, dtype=float)
        tau = np.asarray(tau, dtype=float)
    e2 = eps * eps
    return ops.atan2((e2 - 1.0) * ops.sin(tau), (e2 + 1.0) * ops.cos(tau) - 2.0 * eps)


def rays_from_offsets(du, dv, f, eps, ops=NumpyOps):
    """Unit viewing rays (camera frame) of image offsets from the principal point (eqs. 2-3).

    Parameters
    ----------
    du, dv : arrays, pixels from the principal point
    f : float, pinhole focal length, pixels
    eps : float, mirror eccentricity
    ops : namespace of array functions (numpy by default, Dr.Jit in the renderer)

    Returns
    -------
    x, y, z : arrays, the unit ray's components
    tau : array, the pinhole angle (the rim is at ``tau_max``)
    """
    rho = ops.sqrt(du * du + dv * dv)
    tau = ops.atan(rho / f)
    phi = phi_from_tau(eps, tau, ops)
    sphi = ops.sin(phi)
    has_dir = rho > 0
    inv = ops.select(has_dir, 1.0 / ops.select(has_dir, rho, 1.0), 0.0)
    return sphi * du * inv, sphi * dv * inv, ops.cos(phi), tau


def tau_from_phi(eps, phi):
    r"""Inverse of :func:`phi_from_tau`: pinhole angle ``tau`` at which ray ``phi`` is imaged.

    .. math:: \tan\tau = \frac{(\varepsilon^2-1)\sin\phi}{(\varepsilon^2+1)\cos\phi + 2\varepsilon}

    (from the hyperbola's focal property; valid while the ray meets the mirror,
    ``1 + eps cos(phi) > 0``).
    """
    eps = np.asarray(eps, dtype=float)
    phi = np.asarray(phi, dtype=float)
    e2 = eps * eps
    return np.arctan2((e2 - 1.0) * np.sin(phi), (e2 + 1.0) * np.cos(phi) + 2.0 * eps)


def resolution(eps, f, phi):
    r"""Resolution ``R = dA/dnu`` of the omni-image at viewing angle ``phi`` (paper eq. 10).

    .. math:: R(\varepsilon, f, \phi) = \frac{(\varepsilon^2-1)^2
              (\varepsilon^2 + 2\varepsilon\cos\phi + 1)}
              {[2\varepsilon + (\varepsilon^2+1)\cos\phi]^3} f^2

    Parameters
    ----------
    eps : float or array, > 1
    f : float or array, pixels
        Focal length of the pinhole.
    phi : float or array, radians

    Returns
    -------
    R : array, px^2 per steradian (image area per solid angle). Non-positive where the ray
        misses the mirror; callers treat that as outside the view.

    References
    ----------
    eq. (10), after Baker and Nayar. Checked against a finite-difference Jacobian of
    :meth:`OmniCamera.project` in the tests.
    """
    return resolution_cos(eps, f, np.cos(np.asarray(phi, dtype=float)))


def resolution_cos(eps, f, cphi):
    """:func:`resolution` from ``cos(phi)`` (what vectorized callers have at hand)."""
    eps = np.asarray(eps, dtype=float)
    f = np.asarray(f, dtype=float)
    e2 = eps * eps
    den = 2.0 * eps + (e2 + 1.0) * cphi
    return (e2 - 1.0) ** 2 * (e2 + 2.0 * eps * cphi + 1.0) / den**3 * f * f


def gamma_from_focal(f, eps):
    """Mei's generalized focal length ``gamma = f (eps^2 - 1) / (eps^2 + 1)``, pixels."""
    e2 = np.asarray(eps, dtype=float) ** 2
    return np.asarray(f, dtype=float) * (e2 - 1.0) / (e2 + 1.0)


def focal_from_gamma(gamma, eps):
    """Inverse of :func:`gamma_from_focal`: the pinhole focal length, pixels."""
    e2 = np.asarray(eps, dtype=float) ** 2
    return np.asarray(gamma, dtype=float) * (e2 + 1.0) / (e2 - 1.0)


def mei_project(P_cam, xi, gamma, cx, cy, k1=0.0, k2=0.0):
    """Mei's unified projection ``u = gamma x / (z + xi |P|) (1 + k1 r^2 + k2 r^4) + cx``.

    With ``k1 = k2 = 0`` this is :meth:`OmniCamera.project` (no view check here).

    Parameters
    ----------
    P_cam : (n, 3) float, camera frame
    xi, gamma, cx, cy, k1, k2 : floats (gamma, cx, cy in pixels)

    Returns
    -------
    uv : (n, 2) float, pixels (inf/NaN where ``z + xi |P| <= 0``)
    """
    P = np.asarray(P_cam, dtype=float)
    r = np.linalg.norm(P, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        w = P[..., 2] + xi * r
        mx, my = P[..., 0] / w, P[..., 1] / w
    if k1 or k2:
        r2 = mx * mx + my * my
        g = 1.0 + k1 * r2 + k2 * r2 * r2
        mx, my = mx * g, my * g
    return np.stack([gamma * mx + cx, gamma * my + cy], -1)


def mei_project_jacobian(P_cam, xi, gamma):
    """d(u, v)/d(P_cam) of the projection ``u = gamma x / (z + xi |P|) + c``, (..., 2, 3).

    ``xi`` and ``gamma`` broadcast against ``P_cam[..., 0]`` (one camera or many).
    """
    P = np.asarray(P_cam, dtype=float)
    xi = np.asarray(xi, dtype=float)[..., None]
    r = np.linalg.norm(P, axis=-1, keepdims=True)
    w = P[..., 2:3] + xi * r
    dw = xi * P / r
    dw[..., 2] += 1.0
    J = np.empty((*P.shape[:-1], 2, 3))
    for k in range(2):
        J[..., k, :] = -P[..., k : k + 1] * dw / w**2
        J[..., k, k] += 1.0 / w[..., 0]
    return np.asarray(gamma, dtype=float)[..., None, None] * J


def mei_ray_jacobian(d_cam, xi, gamma):
    """d(unit ray)/d(u, v) at unit rays ``d_cam``, (..., 3, 2): the tangent-plane inverse of
    :func:`mei_project_jacobian` (its null space is the ray itself, so the pseudo-inverse
    ``J^T (J J^T)^-1`` maps pixel changes to ray changes orthogonal to the ray)."""
    return _tangent_pinv(mei_project_jacobian(d_cam, xi, gamma))


def xi_from_eccentricity(eps):
    """Mei's mirror parameter ``xi = 2 eps / (1 + eps^2)``, in (0, 1) for eps > 1."""
    eps = np.asarray(eps, dtype=float)
    return 2.0 * eps / (1.0 + eps * eps)


def eccentricity_from_xi(xi):
    """Inverse of :func:`xi_from_eccentricity` on the branch ``eps > 1``."""
    xi = np.asarray(xi, dtype=float)
    return (1.0 + np.sqrt(1.0 - xi * xi)) / xi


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


def focal_from_tau(width, tau_max):
    """The pinhole's focal length when the rim fills the image's inscribed circle:
    ``f = (W/2) / tan(tau_max)``, in the unit of ``width`` (pixels; mm for a sensor width)."""
    return (width / 2.0) / math.tan(tau_max)


def rim_mask(size: int) -> np.ndarray:
    """(W, W) bool: pixel centres inside the rim circle, the image's inscribed circle (the
    only pixels the designed model defines)."""
    c = (size - 1) / 2.0
    y, x = np.mgrid[0:size, 0:size]
    return (x - c) ** 2 + (y - c) ** 2 <= (size / 2.0) ** 2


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


def _check_tau(tau):
    tau = np.asarray(tau, dtype=float)
    if np.any(~np.isfinite(tau)) or np.any(tau <= 0) or np.any(tau >= math.pi / 2):
        raise InputError("perspective_fov_deg (2*tau_max) must lie in (0, 180) degrees")


# --------------------------------------------------------------------------- the camera
@dataclass(frozen=True)
class OmniCamera:
    """A hyperboloidal-mirror omni-camera in its own frame (see the module docstring).

    Parameters
    ----------
    eccentricity : float
        Mirror eccentricity ``eps = c/a > 1``.
    tau_max : float, radians
        Half the pinhole's viewing angle; the rim is imaged at ``tau_max``.
    image_size : int, pixels
        Side of the square omni-image.
    rim_radius : float, metres
        Radius of the mirror's rim; fixes the mirror's physical size (``a``, ``b``, ``c``).
    """

    eccentricity: float
    tau_max: float
    image_size: int
    rim_radius: float = DEFAULT_RIM_RADIUS

    def __post_init__(self):
        eps = self.eccentricity
        if not (isinstance(eps, (int, float)) and math.isfinite(eps) and eps > 1.0):
            raise InputError(f"eccentricity must be a finite number > 1, got {eps!r}")
        _check_tau(self.tau_max)
        if eps <= 1.0 / math.cos(self.tau_max):
            raise InputError(
                f"eccentricity {eps:g} is too small for a {math.degrees(2 * self.tau_max):g} deg "
                f"pinhole: its edge ray misses the mirror (needs eps > 1/cos(tau_max) = "
                f"{1.0 / math.cos(self.tau_max):.6g})"
            )
        if int(self.image_size) != self.image_size or self.image_size < 2:
            raise InputError(f"image_size must be an integer >= 2, got {self.image_size!r}")
        if not (math.isfinite(self.rim_radius) and self.rim_radius > 0):
            raise InputError(f"mirror_rim_radius must be > 0 metres, got {self.rim_radius!r}")
        object.__setattr__(self, "eccentricity", float(eps))
        object.__setattr__(self, "tau_max", float(self.tau_max))
        object.__setattr__(self, "image_size", int(self.image_size))
        object.__setattr__(self, "rim_radius", float(self.rim_radius))

    # ---- construction
    @classmethod
    def from_fov(cls, eccentricity, perspective_fov_deg, image_size, rim_radius=None):
        """Camera from ``eps`` and the pinhole's full viewing angle in degrees."""
        _check_fov_deg(perspective_fov_deg)
        return cls(
            float(eccentricity),
            math.radians(perspective_fov_deg) / 2.0,
            image_size,
            DEFAULT_RIM_RADIUS if rim_radius is None else rim_radius,
        )

    @classmethod
    def from_mei(cls, xi, gamma, image_size, rim_radius=None):
        """The camera whose projection is Mei's (xi, gamma) centred in a square image."""
        eps = float(eccentricity_from_xi(xi))
        f = float(focal_from_gamma(gamma, eps))
        tau = math.atan((image_size / 2.0) / f)
        return cls(eps, tau, image_size, DEFAULT_RIM_RADIUS if rim_radius is None else rim_radius)

    @classmethod
    def designed(cls, phi_max, perspective_fov_deg, image_size, rim_radius=None):
        """Camera whose mirror is designed by Theorem 1 to view up to ``phi_max`` (radians)."""
        _check_fov_deg(perspective_fov_deg)
        tau = math.radians(perspective_fov_deg) / 2.0
        eps = eccentricity_for_view(phi_max, tau)
        return cls(eps, tau, image_size, DEFAULT_RIM_RADIUS if rim_radius is None else rim_radius)

    # ---- intrinsics
    @property
    def perspective_fov_deg(self) -> float:
        return math.degrees(2.0 * self.tau_max)

    @property
    def f(self) -> float:
        """Pinhole focal length, pixels: the rim fills the inscribed circle."""
        return focal_from_tau(self.image_size, self.tau_max)

    @property
    def principal_point(self) -> tuple[float, float]:
        c = (self.image_size - 1) / 2.0
        return (c, c)

    @property
    def phi_max(self) -> float:
        """Half the omni viewing angle: the ray imaged on the rim, radians."""
        return float(phi_from_tau(self.eccentricity, self.tau_max))

    @property
    def xi(self) -> float:
        return float(xi_from_eccentricity(self.eccentricity))

    @property
    def gamma(self) -> float:
        """Mei's generalized focal length, pixels."""
        return float(gamma_from_focal(self.f, self.eccentricity))

    # ---- mirror geometry (metres, camera frame)
    @property
    def a(self) -> float:
        eps, phi = self.eccentricity, self.phi_max
        # rim point: distance s from O along phi, r_rim = s sin(phi), s = a(eps^2-1)/(1+eps cos phi)
        return self.rim_radius * (1.0 + eps * math.cos(phi)) / ((eps**2 - 1.0) * math.sin(phi))

    @property
    def b(self) -> float:
        return self.a * math.sqrt(self.eccentricity**2 - 1.0)

    @property
    def c(self) -> float:
        return self.a * self.eccentricity

    @property
    def pinhole(self) -> np.ndarray:
        """Pinhole (outer focus) in the camera frame, metres."""
        return np.array([0.0, 0.0, 2.0 * self.c])

    @property
    def rim_z(self) -> float:
        """Height of the rim in the camera frame, metres."""
        return float(self.mirror_z(self.rim_radius))

    def mirror_z(self, r):
        """Mirror height ``z(r) = c - a sqrt(1 + r^2/b^2)`` at radius ``r`` (metres)."""
        r = np.asarray(r, dtype=float)
        return self.c - self.a * np.sqrt(1.0 + (r / self.b) ** 2)

    def mirror_normals(self, P_mirror):
        """Unit normals of the mirror at points on it, facing the pinhole (+z side).

        Parameters
        ----------
        P_mirror : (n, 3) float, metres, camera frame

        Returns
        -------
        n : (n, 3) float
        """
        P = np.asarray(P_mirror, dtype=float)
        n = np.stack(
            [P[..., 0] / self.b**2, P[..., 1] / self.b**2, (self.c - P[..., 2]) / self.a**2],
            axis=-1,
        )
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def mirror_point(self, rays):
        """Where the viewing rays meet the mirror: ``s d`` with ``s = b^2 / (a (1 + eps cos phi))``.

        Parameters
        ----------
        rays : (n, 3) float, unit, camera frame

        Returns
        -------
        P_mirror : (n, 3) float, metres (NaN where the ray misses the mirror)
        """
        d = np.asarray(rays, dtype=float)
        den = self.a * (1.0 + self.eccentricity * d[..., 2])
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(den > 0, self.b**2 / den, np.nan)
        return d * s[..., None]

    # ---- projection
    def in_view(self, P_cam):
        """True where a point is inside the omni view (``0 < |P|`` and ``phi <= phi_max``)."""
        P = np.asarray(P_cam, dtype=float)
        r = np.linalg.norm(P, axis=-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            cphi = P[..., 2] / r
        return (r > 0) & np.isfinite(cphi) & (cphi >= math.cos(self.phi_max) - _VIEW_TOL)

    def project(self, P_cam):
        """Image coordinates of points in the camera frame.

        Parameters
        ----------
        P_cam : (n, 3) float, metres

        Returns
        -------
        uv : (n, 2) float, pixels; NaN rows where the point is outside the view
        ok : (n,) bool, False where ``phi > phi_max`` or the point is the viewpoint itself
        """
        P = np.asarray(P_cam, dtype=float)
        ok = self.in_view(P)
        uv = mei_project(P, self.xi, self.gamma, *self.principal_point)
        uv[~ok] = np.nan
        return uv, ok

    def project_jacobian(self, P_cam):
        """d(u, v)/d(P_cam) of :meth:`project`, shape (n, 2, 3), pixels per metre."""
        return mei_project_jacobian(P_cam, self.xi, self.gamma)

    def ray_jacobian(self, rays):
        """d(unit ray)/d(u, v) at unit rays (camera frame), shape (n, 3, 2), radians per px."""
        return mei_ray_jacobian(rays, self.xi, self.gamma)

    def unproject(self, uv):
        """Unit viewing rays of image points (eq. 2 and 3).

        Parameters
        ----------
        uv : (n, 2) float, pixels

        Returns
        -------
        rays : (n, 3) float, unit vectors in the camera frame; NaN rows outside the mirror
        ok : (n,) bool, False beyond the rim circle (``tau > tau_max``) or non-finite input
        """
        uv = np.asarray(uv, dtype=float)
        cx, cy = self.principal_point
        x, y, z, tau = rays_from_offsets(
            uv[..., 0] - cx, uv[..., 1] - cy, self.f, self.eccentricity
        )
        ok = np.isfinite(tau) & (tau <= self.tau_max + _VIEW_TOL)
        rays = np.stack([x, y, z], axis=-1)
        rays[~ok] = np.nan
        return rays, ok

    def resolution(self, phi):
        """Resolution ``R(eps, f, phi)`` of this camera (eq. 10), px^2 per steradian."""
        return resolution(self.eccentricity, self.f, phi)

    def resolution_dir(self, rays_cam):
        """Pixel area per steradian along unit rays (camera frame), (n,): ``sqrt(det(J J^T))``
        of :meth:`project_jacobian` -- the same interface as :meth:`MeiCamera.resolution_dir`;
        equals eq. (10)'s ``R(eps, f, phi)`` (tested)."""
        return _area_per_sr(self.project_jacobian(rays_cam))

    # ---- the general interface (shared with MeiCamera)
    @property
    def width(self) -> int:
        return self.image_size

    @property
    def height(self) -> int:
        return self.image_size

    @property
    def size(self) -> tuple[int, int]:
        """(width, height), pixels."""
        return (self.image_size, self.image_size)

    @property
    def phi_min(self) -> float:
        """No camera body in the designed image: every angle from 0 is seen."""
        return 0.0

    def valid_mask(self) -> np.ndarray:
        """(W, W) bool: pixel centres inside the rim circle (the only pixels the model defines)."""
        return rim_mask(self.image_size)

    def as_mei(self) -> MeiCamera:
        """The same camera as a :class:`MeiCamera` (``fx = fy = gamma``, no distortion, mask =
        the rim circle): the same projections (tested to 1e-9 px)."""
        cx, cy = self.principal_point
        return MeiCamera(
            xi=self.xi,
            fx=self.gamma,
            fy=self.gamma,
            cx=cx,
            cy=cy,
            width=self.image_size,
            height=self.image_size,
            mask=ValidMask((cx, cy), self.image_size / 2.0),
        )

    # ---- export
    def opencv_omnidir(self, cam2world):
        """This camera in OpenCV's omnidir (Mei) convention.

        Parameters
        ----------
        cam2world : (4, 4) float

        Returns
        -------
        dict with ``K`` (3, 3), ``xi``, ``D`` (4,) zeros, ``image_size`` (W, H) and
        world->camera ``rvec``, ``tvec`` (3,) so that
        ``cv2.omnidir.projectPoints(P_world, rvec, tvec, K, xi, D)`` equals :meth:`project`
        of the same points.
        """
        rvec, tvec = _world2cam_rvec_tvec(cam2world)
        cx, cy = self.principal_point
        K = np.array([[self.gamma, 0.0, cx], [0.0, self.gamma, cy], [0.0, 0.0, 1.0]])
        return {
            "K": K.tolist(),
            "xi": self.xi,
            "D": [0.0, 0.0, 0.0, 0.0],
            "rvec": rvec,
            "tvec": tvec,
            "image_size": [self.image_size, self.image_size],
        }


def _check_fov_deg(fov_deg):
    if not (isinstance(fov_deg, (int, float)) and math.isfinite(fov_deg) and 0 < fov_deg < 180):
        raise InputError(f"perspective_fov_deg must lie in (0, 180) degrees, got {fov_deg!r}")


# --------------------------------------------------------------------------- Mei (calibrated)
def mei_distort(x, y, k1, k2, p1, p2):
    r"""Radial-tangential distortion of normalized coordinates (OpenCV omnidir's order).

    .. math:: x_d = x(1 + k_1 r^2 + k_2 r^4) + 2p_1xy + p_2(r^2 + 2x^2),\quad
              y_d = y(1 + k_1 r^2 + k_2 r^4) + p_1(r^2 + 2y^2) + 2p_2xy

    Pure arithmetic, so numpy and Dr.Jit arrays both work.
    """
    r2 = x * x + y * y
    g = 1.0 + (k1 + k2 * r2) * r2
    xy = x * y
    return x * g + 2.0 * p1 * xy + p2 * (r2 + 2.0 * x * x), y * g + p1 * (r2 + 2.0 * y * y) + (
        2.0 * p2 * xy
    )


def mei_distort_jacobian(x, y, k1, k2, p1, p2):
    """d(x_d, y_d)/d(x, y) of :func:`mei_distort` as its four entries ``(a, b, c, d)``:
    ``[[a, b], [c, d]]``."""
    r2 = x * x + y * y
    g = 1.0 + (k1 + k2 * r2) * r2
    dg = 2.0 * k1 + 4.0 * k2 * r2  # dg/dx = x dg, dg/dy = y dg
    a = g + x * x * dg + 2.0 * p1 * y + 6.0 * p2 * x
    b = x * y * dg + 2.0 * p1 * x + 2.0 * p2 * y
    d = g + y * y * dg + 6.0 * p1 * y + 2.0 * p2 * x
    return a, b, b, d


def _is_number(x) -> bool:
    return isinstance(x, (int, float, np.floating, np.integer))


def _nonzero(x) -> bool:
    """Whether a distortion term takes part: a number unless it is 0; an array (an opaque
    Dr.Jit parameter) always -- so the kernel's shape depends only on which terms are used."""
    return bool(x) if _is_number(x) else True


def _radial_inverse(rho, k1, k2, r_hi, iters, ops):
    """Solve ``r (1 + k1 r^2 + k2 r^4) = rho`` on ``[0, r_hi]`` where the map is monotone:
    Newton's steps kept inside a shrinking bracket, bisection where a step leaves it (a fixed
    number of vectorized steps). Returns ``r`` (``r_hi`` where ``rho`` is beyond the domain)."""
    lo = rho * 0.0
    hi = lo + r_hi
    r = ops.select(rho < hi, rho, 0.5 * hi)
    for _ in range(iters):
        r2 = r * r
        f = r * (1.0 + (k1 + k2 * r2) * r2) - rho
        df = 1.0 + (3.0 * k1 + 5.0 * k2 * r2) * r2
        above = f > 0.0
        hi = ops.select(above, r, hi)
        lo = ops.select(above, lo, r)
        rn = r - f / df
        r = ops.select((rn >= lo) & (rn <= hi), rn, 0.5 * (lo + hi))
        if ops is NumpyOps and not np.any(np.abs(f) > 1e-15 * (1.0 + rho)):
            break  # numpy may stop early; Dr.Jit runs the fixed count
    return r


def mei_undistort(xd, yd, k1, k2, p1, p2, iters=12, r2_max=math.inf, ops=NumpyOps):
    """Invert :func:`mei_distort`: the radial part by a bracketed 1-D Newton solve on the
    unfolded domain ``r^2 <= r2_max`` (so the folded branch's second preimage is never
    reached), then 2-D Newton steps that add the tangential terms.

    A fixed number of vectorized steps (no data-dependent control flow), so the renderer runs
    the same code on Dr.Jit arrays (terms and ``r2_max`` may be opaque Dr.Jit values; a
    Python 0 skips its part). Callers check the residual where it matters.
    """
    x, y = xd, yd
    radial, tangential = _nonzero(k1) or _nonzero(k2), _nonzero(p1) or _nonzero(p2)
    if radial:
        rho = ops.sqrt(xd * xd + yd * yd)
        if _is_number(r2_max) and not math.isfinite(r2_max):
            # no fold: the slope stays above _FOLD_SLOPE, so r <= rho / _FOLD_SLOPE
            hi = rho / _FOLD_SLOPE + 1e-12
        else:
            hi = rho * 0.0 + ops.sqrt(r2_max)
        r = _radial_inverse(rho, k1, k2, hi, 2 * iters + 16, ops)
        has = rho > 0.0
        scale = ops.select(has, r / ops.select(has, rho, 1.0), 1.0)
        x, y = xd * scale, yd * scale
    if tangential:
        for _ in range(iters):
            ex, ey = mei_distort(x, y, k1, k2, p1, p2)
            ex, ey = ex - xd, ey - yd
            a, b, c, d = mei_distort_jacobian(x, y, k1, k2, p1, p2)
            inv = 1.0 / (a * d - b * c)
            sx, sy = (d * ex - b * ey) * inv, (a * ey - c * ex) * inv
            x, y = x - sx, y - sy
            if ops is NumpyOps and not np.any(np.abs(sx) + np.abs(sy) > 1e-15 * (1.0 + np.abs(x))):
                break  # numpy may stop early (NaN counts as done); Dr.Jit runs the fixed count
    return x, y


def mei_lift(x, y, xi, ops=NumpyOps):
    r"""Unit viewing ray of undistorted normalized coordinates (the unit sphere's point).

    .. math:: \lambda = \frac{\xi + \sqrt{1 + (1-\xi^2) r^2}}{1 + r^2},\qquad
              d = (\lambda x, \lambda y, \lambda - \xi)

    Returns ``(dx, dy, dz, ok)``; ``ok`` is False where the square root's argument is negative
    (``xi > 1``: beyond the outermost ray).
    """
    r2 = x * x + y * y
    disc = 1.0 + (1.0 - xi * xi) * r2
    ok = disc >= 0.0
    lam = (xi + ops.sqrt(ops.select(ok, disc, 0.0))) / (1.0 + r2)
    return lam * x, lam * y, lam - xi, ok


def mei_rays_from_pixels(
    u, v, xi, fx, fy, skew, cx, cy, k1, k2, p1, p2, ops=NumpyOps, iters=12, r2_max=math.inf
):
    """Unit rays (camera frame) of pixels under Mei's model: K^-1, undistortion, lift.

    Written once for numpy and Dr.Jit (``ops``), like :func:`rays_from_offsets`.

    Returns
    -------
    dx, dy, dz : arrays, the unit ray; ok : array of bool (the lift exists)
    xd, yd, x, y : distorted and undistorted normalized coordinates (residual checks)
    """
    yd = (v - cy) / fy
    xd = (u - cx - skew * yd) / fx
    if any(_nonzero(k) for k in (k1, k2, p1, p2)):
        x, y = mei_undistort(xd, yd, k1, k2, p1, p2, iters, r2_max, ops)
    else:
        x, y = xd, yd
    dx, dy, dz, ok = mei_lift(x, y, xi, ops)
    return dx, dy, dz, ok, xd, yd, x, y


def _tangent_pinv(J):
    """``J^T (J J^T)^-1`` of (..., 2, 3) projection Jacobians at unit rays: pixel changes to
    ray changes orthogonal to the ray (the ray itself is J's null space)."""
    JJt = J @ np.swapaxes(J, -1, -2)
    return np.swapaxes(J, -1, -2) @ np.linalg.inv(JJt)


def _area_per_sr(J):
    """Pixel area per steradian from (..., 2, 3) Jacobians at unit rays: ``sqrt(det(J J^T))``
    (J maps the tangent plane, where a unit displacement is a radian, onto the image)."""
    JJt = J @ np.swapaxes(J, -1, -2)
    return np.sqrt(np.maximum(np.linalg.det(JJt), 0.0))


@dataclass(frozen=True)
class ValidMask:
    """Pixels the camera defines: inside the mirror circle, outside the camera body's dead disc.

    Parameters
    ----------
    center : (2,) float, pixels (the mirror circle's centre, image convention)
    radius : float, pixels (the mirror rim)
    dead_radius : float, pixels (the reflected camera body; 0 = none)
    """

    center: tuple[float, float]
    radius: float
    dead_radius: float = 0.0

    def __post_init__(self):
        c = tuple(float(x) for x in self.center)
        if len(c) != 2 or not all(math.isfinite(x) for x in c):
            raise InputError(f"mask center must be two finite numbers, got {self.center!r}")
        r, r0 = float(self.radius), float(self.dead_radius)
        if not (math.isfinite(r) and r > 0):
            raise InputError(f"mask radius must be > 0 px, got {self.radius!r}")
        if not (math.isfinite(r0) and 0 <= r0 < r):
            raise InputError(f"mask dead_radius must lie in [0, radius), got {self.dead_radius!r}")
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "radius", r)
        object.__setattr__(self, "dead_radius", r0)

    def contains(self, uv, tol=1e-9):
        """(n,) bool: pixels within the annulus (boundary included)."""
        uv = np.asarray(uv, dtype=float)
        d2 = (uv[..., 0] - self.center[0]) ** 2 + (uv[..., 1] - self.center[1]) ** 2
        with np.errstate(invalid="ignore"):
            return (d2 <= (self.radius + tol) ** 2) & (d2 >= max(self.dead_radius - tol, 0.0) ** 2)

    def to_dict(self) -> dict:
        return {"center": list(self.center), "radius": self.radius, "dead_radius": self.dead_radius}


def _positive_roots(a, b, c):
    """Positive finite real roots of ``a s^2 + b s + c`` (numerically stable, any tiny ``a``)."""
    if a == 0.0:
        roots = [-c / b] if b != 0.0 else []
    else:
        disc = b * b - 4.0 * a * c
        if disc < 0.0:
            return []
        q = -0.5 * (b + math.copysign(math.sqrt(disc), b))
        roots = [c / q] if q != 0.0 else []
        with np.errstate(over="ignore"):
            roots.append(q / a)
    return [r for r in roots if math.isfinite(r) and r > 0.0]


def _pixel_grid(width, height):
    v, u = np.mgrid[0:height, 0:width].astype(float)
    return np.stack([u, v], -1)


@dataclass(frozen=True, kw_only=True)
class MeiCamera:
    r"""A calibrated catadioptric camera: Mei's unified model with radial-tangential distortion.

    .. math:: m = \frac{(x, y)}{z + \xi\|P\|},\quad m_d = \mathrm{distort}(m),\quad
              u = f_x m_{d,x} + s\, m_{d,y} + c_x,\quad v = f_y m_{d,y} + c_y

    exactly ``cv2.omnidir.projectPoints`` with ``K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]]``,
    ``D = [k1, k2, p1, p2]``. Same frames and pixel convention as :class:`OmniCamera` (which is
    the special case ``fx = fy = gamma``, no skew, no distortion, centred, rim = inscribed
    circle: :meth:`OmniCamera.as_mei`).

    Parameters
    ----------
    xi : float, >= 0 (para ~ 1, hyperbolic < 1; > 1 happens when fitted with distortion)
    fx, fy, skew, cx, cy : float, pixels
    k1, k2, p1, p2 : float, distortion of the normalized coordinates
    width, height : int, pixels
    mask : ValidMask or None (None: every pixel of the image)
    """

    xi: float
    fx: float
    fy: float
    skew: float = 0.0
    cx: float
    cy: float
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    width: int
    height: int
    mask: ValidMask | None = None

    def __post_init__(self):
        for name in ("xi", "fx", "fy", "skew", "cx", "cy", "k1", "k2", "p1", "p2"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(f"camera {name} must be a finite number, got {v!r}")
            object.__setattr__(self, name, float(v))
        if self.xi < 0:
            raise InputError(f"camera xi must be >= 0, got {self.xi!r}")
        if self.fx <= 0 or self.fy <= 0:
            raise InputError(f"camera fx, fy must be > 0 px, got {self.fx!r}, {self.fy!r}")
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < 2:
                raise InputError(f"camera {name} must be an integer >= 2, got {v!r}")
            object.__setattr__(self, name, int(v))
        if isinstance(self.mask, dict):
            object.__setattr__(self, "mask", ValidMask(**self.mask))
        # the radial map r -> r g(r) folds where its slope 1 + 3 k1 r^2 + 5 k2 r^4 reaches 0:
        # points beyond image twice. The domain stops where the slope falls to _FOLD_SLOPE, so
        # that the tangential terms cannot fold it either and Newton's inverse stays unique
        s = _positive_roots(5.0 * self.k2, 3.0 * self.k1, 1.0 - _FOLD_SLOPE)
        object.__setattr__(self, "_r2_fold", min(s) if s else math.inf)
        object.__setattr__(self, "_zmin", min(self.xi, 1.0 / self.xi) if self.xi > 0 else 0.0)

    @property
    def r2_max(self) -> float:
        """Squared radius of undistorted normalized coordinates where the domain ends
        (``inf`` without radial distortion), slightly inside the fold margin."""
        return self._r2_fold * (1.0 - 1e-9)

    # ---- construction / serialization
    @classmethod
    def from_dict(cls, d: dict) -> MeiCamera:
        """From a rig entry / CALIB dict (keys as :meth:`to_dict`; ``model`` ignored)."""
        keys = ("xi", "fx", "fy", "skew", "cx", "cy", "k1", "k2", "p1", "p2", "width", "height")
        kw = {k: d[k] for k in keys if k in d and d[k] is not None}
        m = d.get("mask")
        if m is not None:
            kw["mask"] = m if isinstance(m, ValidMask) else ValidMask(**m)
        try:
            return cls(**kw)
        except TypeError as err:
            raise InputError(f"mei camera: {err}") from None

    def to_dict(self) -> dict:
        """``{"model": "mei", xi, fx, fy, skew, cx, cy, k1, k2, p1, p2, width, height, mask}``."""
        out = {"model": "mei"}
        for k in ("xi", "fx", "fy", "skew", "cx", "cy", "k1", "k2", "p1", "p2", "width", "height"):
            out[k] = getattr(self, k)
        if self.mask is not None:
            out["mask"] = self.mask.to_dict()
        return out

    # ---- intrinsics
    @property
    def size(self) -> tuple[int, int]:
        """(width, height), pixels."""
        return (self.width, self.height)

    @property
    def principal_point(self) -> tuple[float, float]:
        return (self.cx, self.cy)

    @property
    def distortion(self) -> tuple[float, float, float, float]:
        return (self.k1, self.k2, self.p1, self.p2)

    @property
    def has_distortion(self) -> bool:
        return any(self.distortion)

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, self.skew, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def in_image(self, uv, tol=1e-9):
        """(n,) bool: inside the image rectangle ``[-0.5, W-0.5] x [-0.5, H-0.5]`` and the mask."""
        uv = np.asarray(uv, dtype=float)
        with np.errstate(invalid="ignore"):
            ok = (
                (uv[..., 0] >= -0.5 - tol)
                & (uv[..., 0] <= self.width - 0.5 + tol)
                & (uv[..., 1] >= -0.5 - tol)
                & (uv[..., 1] <= self.height - 0.5 + tol)
            )
        if self.mask is not None:
            ok &= self.mask.contains(uv, tol)
        return ok

    # ---- projection
    def _normalized(self, P):
        P = np.asarray(P, dtype=float)
        r = np.linalg.norm(P, axis=-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            w = P[..., 2] + self.xi * r
            # the sphere's points seen once: z/|P| > -xi (xi <= 1) or > -1/xi (xi > 1, where
            # the lift's other root images the far side onto the same pixels)
            ok = (r > 0) & np.isfinite(w) & (P[..., 2] > -self._zmin * r)
            x, y = P[..., 0] / w, P[..., 1] / w
            ok &= x * x + y * y < self._r2_fold
        return x, y, ok

    def project(self, P_cam):
        """Image coordinates of points in the camera frame.

        Parameters
        ----------
        P_cam : (n, 3) float, metres

        Returns
        -------
        uv : (n, 2) float, pixels; NaN rows where not seen
        ok : (n,) bool: on the sphere's once-imaged part (``z/|P| > -min(xi, 1/xi)``), inside the
            distortion's unfolded domain, and imaged inside the image and the valid mask
        """
        x, y, ok = self._normalized(P_cam)
        with np.errstate(invalid="ignore", over="ignore"):
            xd, yd = mei_distort(x, y, *self.distortion)
            uv = np.stack([self.fx * xd + self.skew * yd + self.cx, self.fy * yd + self.cy], -1)
        ok &= self.in_image(uv)
        uv[~ok] = np.nan
        return uv, ok

    def in_view(self, P_cam):
        """True where a point is imaged inside the image and the valid mask."""
        return self.project(P_cam)[1]

    def unproject(self, uv):
        """Unit viewing rays of image points (K^-1, Newton undistortion, lift to the sphere).

        Returns
        -------
        rays : (n, 3) float, unit, camera frame; NaN rows where ``ok`` is False
        ok : (n,) bool, False outside the image/mask, where no ray exists, or where the
            undistortion did not converge (residual > 1e-12) or left the unfolded domain
        """
        uv = np.asarray(uv, dtype=float)
        inside = self.in_image(uv)
        rays = np.full((*uv.shape[:-1], 3), np.nan)
        ok = np.zeros(uv.shape[:-1], bool)
        rays[inside], ok[inside] = self._unproject_inside(uv[inside])
        return rays, ok

    def _unproject_inside(self, uv):
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            dx, dy, dz, ok, xd, yd, x, y = mei_rays_from_pixels(
                uv[..., 0],
                uv[..., 1],
                self.xi,
                self.fx,
                self.fy,
                self.skew,
                self.cx,
                self.cy,
                *self.distortion,
                iters=20,
                r2_max=self.r2_max,
            )
            if self.has_distortion:
                ex, ey = mei_distort(x, y, *self.distortion)
                ok &= np.hypot(ex - xd, ey - yd) <= 1e-12 * (1.0 + np.hypot(xd, yd))
                ok &= x * x + y * y < self._r2_fold
        ok &= np.isfinite(dx) & np.isfinite(dy)
        rays = np.stack([dx, dy, dz], -1)
        rays[~ok] = np.nan
        return rays, ok

    def project_jacobian(self, P_cam):
        """d(u, v)/d(P_cam) of :meth:`project`, shape (n, 2, 3), pixels per metre."""
        P = np.asarray(P_cam, dtype=float)
        Jm = mei_project_jacobian(P, self.xi, 1.0)
        r = np.linalg.norm(P, axis=-1)
        w = P[..., 2] + self.xi * r
        a, b, c, d = mei_distort_jacobian(P[..., 0] / w, P[..., 1] / w, *self.distortion)
        D = np.stack([np.stack([a, b], -1), np.stack([c, d], -1)], -2)
        K2 = np.array([[self.fx, self.skew], [0.0, self.fy]])
        return K2 @ D @ Jm

    def ray_jacobian(self, rays):
        """d(unit ray)/d(u, v) at unit rays (camera frame), shape (n, 3, 2), radians per px."""
        return _tangent_pinv(self.project_jacobian(rays))

    def resolution_dir(self, rays_cam):
        """Pixel area per steradian along unit rays, (n,): ``sqrt(det(J J^T))`` of
        :meth:`project_jacobian` (what eq. 10's R is for the hyperbolic camera)."""
        return _area_per_sr(self.project_jacobian(rays_cam))

    def valid_mask(self) -> np.ndarray:
        """(H, W) bool: pixel centres the model defines (mask annulus, a ray exists)."""
        return self.unproject(_pixel_grid(self.width, self.height).reshape(-1, 2))[1].reshape(
            self.height, self.width
        )

    def _boundary_pixels(self, n=720):
        """Pixels on the border of the defined region (mirror circle clipped to the image)."""
        t = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
        if self.mask is not None:
            cx, cy = self.mask.center
            uv = np.stack(
                [cx + self.mask.radius * np.cos(t), cy + self.mask.radius * np.sin(t)], -1
            )
        else:
            s = np.linspace(0.0, 1.0, n // 4, endpoint=False)
            W, H = self.width - 0.5, self.height - 0.5
            uv = np.concatenate(
                [
                    np.stack([-0.5 + s * (W + 0.5), np.full_like(s, -0.5)], -1),
                    np.stack([np.full_like(s, W), -0.5 + s * (H + 0.5)], -1),
                    np.stack([W - s * (W + 0.5), np.full_like(s, H)], -1),
                    np.stack([np.full_like(s, -0.5), H - s * (H + 0.5)], -1),
                ]
            )
        uv[:, 0] = np.clip(uv[:, 0], -0.5, self.width - 0.5)
        uv[:, 1] = np.clip(uv[:, 1], -0.5, self.height - 0.5)
        return uv

    @property
    def phi_max(self) -> float:
        """Half-angle of the widest cone about +z seen entirely: the smallest viewing angle on
        the border of the defined region, radians (for the designed camera: its phi_max)."""
        rays, ok = self.unproject(self._boundary_pixels())
        if not ok.any():  # the rays end inside the region (xi > 1): the outermost ray seen
            g = _pixel_grid(self.width, self.height)[::4, ::4].reshape(-1, 2)
            rays, ok = self.unproject(g)
            if not ok.any():
                raise InputError("camera: no pixel of the valid region has a viewing ray")
            return float(np.arccos(np.clip(rays[ok, 2], -1.0, 1.0)).max())
        return float(np.arccos(np.clip(rays[ok, 2], -1.0, 1.0)).min())

    @property
    def phi_min(self) -> float:
        """Viewing angle hidden by the camera body: the largest angle on the dead disc's
        border, radians (0 without a dead disc)."""
        if self.mask is None or self.mask.dead_radius == 0:
            return 0.0
        t = np.linspace(0.0, 2.0 * math.pi, 360, endpoint=False)
        cx, cy = self.mask.center
        r0 = self.mask.dead_radius
        rays, ok = self.unproject(np.stack([cx + r0 * np.cos(t), cy + r0 * np.sin(t)], -1))
        return float(np.arccos(np.clip(rays[ok, 2], -1.0, 1.0)).max()) if ok.any() else 0.0

    def resolution(self, phi):
        """Resolution at viewing angle ``phi`` (radians), px^2 per steradian: the mean of
        :meth:`resolution_dir` over 16 azimuths (the calibrated camera is not symmetric)."""
        phi = np.asarray(phi, dtype=float)
        t = np.linspace(0.0, 2.0 * math.pi, 16, endpoint=False)
        s = np.sin(phi)[..., None]
        d = np.stack(
            [
                s * np.cos(t),
                s * np.sin(t),
                np.cos(phi)[..., None] * np.ones(16),
            ],
            -1,
        )
        return self.resolution_dir(d).mean(axis=-1)

    # ---- export
    def opencv_omnidir(self, cam2world):
        """This camera in OpenCV's omnidir convention: ``K``, ``xi``, ``D = [k1, k2, p1, p2]``,
        ``image_size`` (W, H) and world->camera ``rvec``, ``tvec`` (see
        :meth:`OmniCamera.opencv_omnidir`)."""
        rvec, tvec = _world2cam_rvec_tvec(cam2world)
        return {
            "K": self.K.tolist(),
            "xi": self.xi,
            "D": list(self.distortion),
            "rvec": rvec,
            "tvec": tvec,
            "image_size": [self.width, self.height],
        }

    def as_mei(self) -> MeiCamera:
        return self


def _world2cam_rvec_tvec(cam2world):
    import cv2  # local: the model itself does not need OpenCV

    T = np.asarray(cam2world, dtype=float)
    R_w2c = T[:3, :3].T
    t_w2c = -R_w2c @ T[:3, 3]
    rvec, _ = cv2.Rodrigues(R_w2c)
    return rvec.ravel().tolist(), t_w2c.tolist()


def camera_from_dict(d: dict):
    """The camera of a rig entry / calibration dict: ``"model": "mei"`` -> :class:`MeiCamera`,
    otherwise the designed hyperbolic :class:`OmniCamera` (eccentricity, FOV, size)."""
    if d.get("model", "hyperbolic") == "mei":
        return MeiCamera.from_dict(d)
    return OmniCamera.from_fov(
        d["eccentricity"], d["perspective_fov_deg"], d["image_size"], d.get("mirror_rim_radius")
    )


# --------------------------------------------------------------------------- as built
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


@dataclass(frozen=True)
class AssemblyErrors:
    """How one catadioptric camera was really built, against the ideal of :class:`OmniCamera`.

    All offsets are in the nominal camera frame (``x_c, y_c`` across the axis, ``z_c`` along
    it, toward the pinhole); every field is zero / ``None`` for the ideal camera.

    Parameters
    ----------
    pinhole_offset_mm : (3,) float
        Pinhole centre minus the mirror's outer focus ``(0, 0, 2c)``, millimetres.
    camera_tilt_deg : (2,) float
        The pinhole camera turned about its own centre: rotation vector ``(x, y, 0)``, degrees.
    mirror_decentre_mm : (2,) float
        The mirror moved across the axis, millimetres.
    mirror_tilt_deg : (2,) float
        The mirror turned about its vertex: rotation vector ``(x, y, 0)``, degrees.
    eccentricity : float or None
        The eccentricity the mirror was made with (None: as ordered). The mirror keeps the
        ordered focal distance ``2c`` (the pinhole mount is machined for it), so
        ``a = c / eps``.
    rim_radius : float or None
        The rim radius it was cut to, metres (None: as ordered). Moves only the image's rim.
    mount_offset_mm : (3,) float
        The whole camera (mirror and pinhole) displaced from its designed pose, millimetres.
    mount_rotation_deg : (3,) float
        The whole camera turned about its designed viewpoint: rotation vector, degrees
        (x, y tilt the axis, z rolls the image).
    """

    pinhole_offset_mm: tuple = (0.0, 0.0, 0.0)
    camera_tilt_deg: tuple = (0.0, 0.0)
    mirror_decentre_mm: tuple = (0.0, 0.0)
    mirror_tilt_deg: tuple = (0.0, 0.0)
    eccentricity: float | None = None
    rim_radius: float | None = None
    mount_offset_mm: tuple = (0.0, 0.0, 0.0)
    mount_rotation_deg: tuple = (0.0, 0.0, 0.0)

    #: vector fields and their lengths
    VECTORS: ClassVar[dict[str, int]] = {
        "pinhole_offset_mm": 3,
        "camera_tilt_deg": 2,
        "mirror_decentre_mm": 2,
        "mirror_tilt_deg": 2,
        "mount_offset_mm": 3,
        "mount_rotation_deg": 3,
    }

    def __post_init__(self):
        for name, n in self.VECTORS.items():
            v = tuple(float(x) for x in getattr(self, name))
            if len(v) != n or not all(math.isfinite(x) for x in v):
                raise InputError(f"assembly {name} must be {n} finite numbers, got {v!r}")
            object.__setattr__(self, name, v)
        for name in ("eccentricity", "rim_radius"):
            v = getattr(self, name)
            if v is not None:
                if isinstance(v, bool) or not math.isfinite(float(v)) or float(v) <= 0:
                    raise InputError(f"assembly {name} must be a finite number > 0, got {v!r}")
                object.__setattr__(self, name, float(v))

    def is_zero(self, nominal: OmniCamera | None = None) -> bool:
        """True when nothing differs from the ideal (``eccentricity`` / ``rim_radius`` equal to
        the nominal camera's count as unchanged)."""
        if any(any(getattr(self, k)) for k in self.VECTORS):
            return False
        for k, nk in (("eccentricity", "eccentricity"), ("rim_radius", "rim_radius")):
            v = getattr(self, k)
            if v is not None and (nominal is None or v != getattr(nominal, nk)):
                return False
        return True

    def to_dict(self) -> dict:
        """Only the fields that differ from zero / None (an ideal camera gives ``{}``)."""
        out = {k: list(getattr(self, k)) for k in self.VECTORS if any(getattr(self, k))}
        for k in ("eccentricity", "rim_radius"):
            if getattr(self, k) is not None:
                out[k] = getattr(self, k)
        return out


#: Newton steps of the reflection-point solve (it converges in 3-6 from the central guess)
_REFLECT_ITERS = 40


@dataclass(frozen=True)
class BuiltCamera:
    r"""A misassembled (non-central) catadioptric camera: :class:`OmniCamera` as built.

    The image is the pinhole's view of the real mirror: the pinhole (focal length and
    principal point of the nominal camera, tilted and displaced by ``errors``) looks at the
    exact quadric (built eccentricity, decentred and tilted), whose reflection sends each
    pixel's ray into the scene. Without errors this is :class:`OmniCamera` exactly (tested to
    1e-9 px); with them the viewpoints spread over a caustic (Swaminathan, Grossberg and
    Nayar, "Non-single viewpoint catadioptric cameras", CUCS-004-01), so :meth:`unproject`
    returns rays with their own origins (on the mirror) and :meth:`project` solves for the
    reflection point.

    Coordinates ``P_cam`` are in the **nominal** camera frame (the frame the rig pose gives);
    the mounting error moves the real camera inside it.

    Parameters
    ----------
    nominal : OmniCamera
        The camera as designed (its ``f``, principal point and image size are the lens's).
    errors : AssemblyErrors
    """

    nominal: OmniCamera
    errors: AssemblyErrors = AssemblyErrors()

    def __post_init__(self):
        nom, e = self.nominal, self.errors
        c = nom.c
        eps = nom.eccentricity if e.eccentricity is None else e.eccentricity
        if eps <= 1.0:
            raise InputError(f"assembly eccentricity must be > 1, got {eps!r}")
        a = c / eps
        b = math.sqrt(c * c - a * a)
        rim = nom.rim_radius if e.rim_radius is None else e.rim_radius
        mm = 1e-3
        # mirror frame (built mirror's canonical frame, origin its inner focus) -> assembly
        V = np.array([0.0, 0.0, c - a])  # the vertex, pivot of the mirror's tilt
        R_mir = rotation_from_vector_deg((*e.mirror_tilt_deg, 0.0))
        t_mir = V - R_mir @ V + mm * np.array([*e.mirror_decentre_mm, 0.0])
        # assembly -> nominal camera frame (the mounting error)
        R_mnt = rotation_from_vector_deg(e.mount_rotation_deg)
        t_mnt = mm * np.asarray(e.mount_offset_mm)
        R_mc, t_mc = R_mnt @ R_mir, R_mnt @ t_mir + t_mnt
        F_A = np.array([0.0, 0.0, 2.0 * c]) + mm * np.asarray(e.pinhole_offset_mm)
        R_cam = rotation_from_vector_deg((*e.camera_tilt_deg, 0.0))
        F_C = R_mnt @ F_A + t_mnt
        geo = {
            "a": a,
            "b": b,
            "c": c,
            "eps": eps,
            "rim": rim,
            "R_mc": R_mc,  # mirror frame -> nominal camera frame
            "t_mc": t_mc,
            "F_m": R_mc.T @ (F_C - t_mc),  # pinhole centre, mirror frame
            "R_pm": R_mc.T @ R_mnt @ R_cam,  # pinhole frame -> mirror frame
        }
        object.__setattr__(self, "_geo", geo)

    # ---- the interface shared with OmniCamera
    @property
    def image_size(self) -> int:
        return self.nominal.image_size

    width = height = image_size

    @property
    def size(self) -> tuple[int, int]:
        return self.nominal.size

    @property
    def f(self) -> float:
        return self.nominal.f

    @property
    def principal_point(self) -> tuple[float, float]:
        return self.nominal.principal_point

    @property
    def is_central(self) -> bool:
        return self.errors.is_zero(self.nominal)

    @property
    def mirror(self) -> dict:
        """The built mirror: ``a, b, c, eps, rim`` (metres) and its pose in the nominal camera
        frame (``R_mc`` (3, 3), ``t_mc`` (3,): ``P_cam = R_mc P_mirror + t_mc``)."""
        g = self._geo
        return {k: g[k] for k in ("a", "b", "c", "eps", "rim", "R_mc", "t_mc")}

    @property
    def pinhole(self) -> tuple[np.ndarray, np.ndarray]:
        """Pinhole centre (3,) and its rotation (pinhole frame -> nominal camera frame; the
        pinhole looks along its ``-z``), nominal camera frame."""
        g = self._geo
        return g["R_mc"] @ g["F_m"] + g["t_mc"], g["R_mc"] @ g["R_pm"]

    def in_image(self, uv, tol=1e-9):
        uv = np.asarray(uv, dtype=float)
        hi = self.image_size - 0.5 + tol
        u, v = uv[..., 0], uv[..., 1]
        with np.errstate(invalid="ignore"):
            return (u >= -0.5 - tol) & (u <= hi) & (v >= -0.5 - tol) & (v <= hi)

    # ---- geometry in the mirror frame
    def _height(self, x, y):
        """Mirror surface ``z = c - a sqrt(1 + r^2/b^2)`` and its first and second derivatives."""
        g = self._geo
        a, b, c = g["a"], g["b"], g["c"]
        b2 = b * b
        s = np.sqrt(1.0 + (x * x + y * y) / b2)
        h = c - a * s
        hx, hy = -a * x / (b2 * s), -a * y / (b2 * s)
        k = a / (b2 * b2 * s**3)
        hxx = -a / (b2 * s) + k * x * x
        hyy = -a / (b2 * s) + k * y * y
        hxy = k * x * y
        return h, hx, hy, hxx, hxy, hyy

    def _normals(self, M):
        g = self._geo
        n = np.stack(
            [M[..., 0] / g["b"] ** 2, M[..., 1] / g["b"] ** 2, (g["c"] - M[..., 2]) / g["a"] ** 2],
            -1,
        )
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def reflection_points(self, P_mirror):
        r"""Mirror points (mirror frame) that reflect the pinhole's rays to ``P_mirror``.

        Fermat: the optical path ``L = |M - F| + |M - P|`` is stationary on the surface
        ``M = (x, y, h(x, y))`` -- a minimum, the mirror being convex toward the pinhole.
        Newton's method on ``grad L = 0`` (analytic gradient and Hessian; a scaled gradient
        step where the Hessian is not positive definite), each step halved until ``L``
        decreases, vectorized over points, from the single-viewpoint solution (the ray from
        the inner focus). Points still moving after :data:`_REFLECT_ITERS` steps are returned
        with ``ok`` False.

        Returns
        -------
        M : (n, 3) float, metres, mirror frame
        ok : (n,) bool
        """
        g = self._geo
        a, b, eps, F = g["a"], g["b"], g["eps"], g["F_m"]
        P = np.asarray(P_mirror, dtype=float)
        r = np.linalg.norm(P, axis=-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            d = P / r[..., None]
            den = a * (1.0 + eps * d[..., 2])
            s = np.where(den > 0, b * b / den, np.nan)
        x, y = d[..., 0] * s, d[..., 1] * s
        scale = g["rim"]

        def path(x, y):
            M = np.stack([x, y, self._height(x, y)[0]], -1)
            return np.linalg.norm(M - F, axis=-1) + np.linalg.norm(M - P, axis=-1)

        step = np.full(x.shape, np.inf)
        for _ in range(_REFLECT_ITERS):
            sx, sy = self._newton_step(x, y, P)
            L0 = path(x, y)
            t = np.ones_like(x)
            with np.errstate(invalid="ignore"):
                for _ in range(30):  # halve where the path does not get shorter
                    worse = path(x - t * sx, y - t * sy) > L0 + 1e-15 * np.abs(L0)
                    if not worse.any():
                        break
                    t = np.where(worse, 0.5 * t, t)
            x, y = x - t * sx, y - t * sy
            step = t * np.hypot(sx, sy)
            with np.errstate(invalid="ignore"):
                if not np.any(step > 1e-14 * scale):
                    break  # NaN rows (no solution) count as done
        h = self._height(x, y)[0]
        with np.errstate(invalid="ignore"):
            # converged to a stationary point (not stalled); 1e-9 rim radii is ~1e-7 px
            ok = np.isfinite(h) & (step <= 1e-9 * scale)
            sx, sy = self._newton_step(x, y, P)
            ok &= np.hypot(sx, sy) <= 1e-9 * scale
        return np.stack([x, y, h], -1), ok

    def _newton_step(self, x, y, P):
        """Newton step of ``grad L = 0`` at ``(x, y)`` (a scaled gradient step where the
        Hessian is not positive definite), capped at the rim radius."""
        F = self._geo["F_m"]
        h, hx, hy, hxx, hxy, hyy = self._height(x, y)
        M = np.stack([x, y, h], -1)
        vF, vP = M - F, M - P
        lF = np.linalg.norm(vF, axis=-1)
        lP = np.linalg.norm(vP, axis=-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            uF, uP = vF / lF[..., None], vP / lP[..., None]
        gv = uF + uP
        Mx = np.stack([np.ones_like(x), np.zeros_like(x), hx], -1)
        My = np.stack([np.zeros_like(x), np.ones_like(x), hy], -1)

        def quad(p, q):
            # p^T [(I - uF uF^T)/lF + (I - uP uP^T)/lP] q
            pq = _dot3(p, q)
            return (pq - _dot3(p, uF) * _dot3(q, uF)) / lF + (pq - _dot3(p, uP) * _dot3(q, uP)) / lP

        gx, gy = _dot3(gv, Mx), _dot3(gv, My)
        Hxx = quad(Mx, Mx) + gv[..., 2] * hxx
        Hxy = quad(Mx, My) + gv[..., 2] * hxy
        Hyy = quad(My, My) + gv[..., 2] * hyy
        with np.errstate(divide="ignore", invalid="ignore"):
            det = Hxx * Hyy - Hxy * Hxy
            pd = (det > 0) & (Hxx > 0)
            sx = np.where(pd, (Hyy * gx - Hxy * gy) / det, gx / (np.abs(Hxx) + np.abs(Hyy)))
            sy = np.where(pd, (Hxx * gy - Hxy * gx) / det, gy / (np.abs(Hxx) + np.abs(Hyy)))
            norm = np.hypot(sx, sy)
            cap = np.where(norm > self._geo["rim"], self._geo["rim"] / norm, 1.0)
        return sx * cap, sy * cap

    # ---- projection
    def project(self, P_cam):
        """Image coordinates of points (nominal camera frame) through the real reflection.

        Parameters
        ----------
        P_cam : (n, 3) float, metres

        Returns
        -------
        uv : (n, 2) float, pixels; NaN where not seen
        ok : (n,) bool: a reflection point exists on the mirror within its rim, the point lies
            on the mirror's reflecting side, in front of the pinhole, imaged inside the image
        """
        g = self._geo
        P = rotate(g["R_mc"].T, np.asarray(P_cam, dtype=float) - g["t_mc"])
        M, ok = self.reflection_points(P)
        q = rotate(g["R_pm"].T, M - g["F_m"])  # pinhole frame
        n = self._normals(M)
        with np.errstate(invalid="ignore", divide="ignore"):
            ok &= q[..., 2] < 0
            ok &= _dot3(P - M, n) > 0
            ok &= M[..., 0] ** 2 + M[..., 1] ** 2 <= (g["rim"] * (1.0 + 1e-12)) ** 2
            cx, cy = self.principal_point
            f = self.f
            uv = np.stack([cx + f * q[..., 0] / -q[..., 2], cy + f * q[..., 1] / -q[..., 2]], -1)
        ok &= self.in_image(uv)
        uv[~ok] = np.nan
        return uv, ok

    def in_view(self, P_cam):
        return self.project(P_cam)[1]

    def unproject(self, uv):
        """World rays of image points: from the pinhole, off the exact quadric.

        Parameters
        ----------
        uv : (n, 2) float, pixels

        Returns
        -------
        origins : (n, 3) float, metres, nominal camera frame: the reflection points
        rays : (n, 3) float, unit, nominal camera frame
        ok : (n,) bool, False where the pixel's ray misses the mirror within its rim or
            lies outside the image
        """
        g = self._geo
        d, M, ok = self._pixel_hits(uv)
        n = self._normals(M)
        rdir = d - 2.0 * _dot3(d, n)[..., None] * n
        origins = rotate(g["R_mc"], M) + g["t_mc"]
        rays = rotate(g["R_mc"], rdir)
        origins[~ok] = np.nan
        rays[~ok] = np.nan
        return origins, rays, ok

    def _pixel_hits(self, uv):
        """Pinhole rays of pixels (mirror frame, unit) and their mirror points within the rim:
        ``(d, M, ok)``."""
        g = self._geo
        uv = np.asarray(uv, dtype=float)
        cx, cy = self.principal_point
        q = np.stack(
            [(uv[..., 0] - cx) / self.f, (uv[..., 1] - cy) / self.f, -np.ones(uv.shape[:-1])], -1
        )
        d = rotate(g["R_pm"], q)
        d /= np.sqrt(_dot3(d, d))[..., None]
        M, ok = mirror_hit(g["F_m"], d, g["a"], g["b"], g["c"])
        with np.errstate(invalid="ignore"):
            ok &= M[..., 0] ** 2 + M[..., 1] ** 2 <= (g["rim"] * (1.0 + 1e-12)) ** 2
        ok &= self.in_image(uv)
        return d, M, ok

    def project_jacobian(self, P_cam, step=1e-7):
        """d(u, v)/d(P_cam), (n, 2, 3), pixels per metre, by central differences (the reflection
        point has no closed form; ``step`` is relative to ``max(|P|, 1 m)``)."""
        P = np.asarray(P_cam, dtype=float)
        h = step * np.maximum(np.linalg.norm(P, axis=-1), 1.0)
        J = np.empty((*P.shape[:-1], 2, 3))
        for k in range(3):
            e = np.zeros(3)
            e[k] = 1.0
            up = self.project(P + h[..., None] * e)[0]
            dn = self.project(P - h[..., None] * e)[0]
            J[..., :, k] = (up - dn) / (2.0 * h[..., None])
        return J

    def mirror_pose(self) -> np.ndarray:
        """4x4 mirror frame -> nominal camera frame of the built mirror."""
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self._geo["R_mc"], self._geo["t_mc"]
        return T

    def pinhole_pose(self) -> np.ndarray:
        """4x4 transform ``T`` with which the nominal camera's pinhole ``(0, 0, 2c)`` and axes
        land on the built pinhole: ``T (0, 0, 2c) = F`` and ``T``'s rotation is the built
        pinhole's (nominal camera frame)."""
        F, R = self.pinhole
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = F - R @ np.array([0.0, 0.0, 2.0 * self._geo["c"]])
        return T

    def mirror_camera(self) -> OmniCamera:
        r"""An ideal :class:`OmniCamera` whose mirror is the built one (same ``a, b, c``, rim):
        the built mirror's stand-in for mesh builders. Its rim is seen at ``phi`` with
        ``rim (1 + eps cos phi) = a (eps^2 - 1) sin phi``, solved in closed form."""
        g = self._geo
        eps, a, rim = g["eps"], g["a"], g["rim"]
        A, B = rim * eps, a * (eps * eps - 1.0)
        phi = math.acos(-rim / math.hypot(A, B)) - math.atan2(B, A)
        tau = float(tau_from_phi(eps, phi))
        return OmniCamera(eps, tau, self.image_size, rim)

    def valid_mask(self) -> np.ndarray:
        """(H, W) bool: pixel centres whose ray meets the mirror within its rim."""
        W = self.image_size
        return self._pixel_hits(_pixel_grid(W, W).reshape(-1, 2))[2].reshape(W, W)


def _dot3(x, y):
    return np.einsum("...k,...k->...", x, y)


def mirror_hit(F, d, a, b, c):
    r"""First hit of rays ``F + t d`` (t > 0) with the mirror sheet of the quadric
    :math:`(z-c)^2/a^2 - (x^2+y^2)/b^2 = 1,\ z < c` (mirror frame).

    Returns ``(M (n, 3), ok (n,))``; NaN rows where the ray misses the sheet.
    """
    F = np.broadcast_to(np.asarray(F, dtype=float), np.shape(d))
    d = np.asarray(d, dtype=float)
    a2, b2 = a * a, b * b
    fz = F[..., 2] - c
    A = d[..., 2] ** 2 / a2 - (d[..., 0] ** 2 + d[..., 1] ** 2) / b2
    B = 2.0 * (fz * d[..., 2] / a2 - (F[..., 0] * d[..., 0] + F[..., 1] * d[..., 1]) / b2)
    C = fz * fz / a2 - (F[..., 0] ** 2 + F[..., 1] ** 2) / b2 - 1.0
    with np.errstate(invalid="ignore", divide="ignore"):
        disc = B * B - 4.0 * A * C
        sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
        qq = -0.5 * (B + np.copysign(sq, B))
        t = np.full(A.shape, np.inf)
        for root in (qq / A, C / qq):  # the nearer of the two roots on the sheet z < c
            good = np.isfinite(root) & (root > 0) & (F[..., 2] + root * d[..., 2] < c)
            t = np.where(good, np.minimum(t, root), t)
    ok = np.isfinite(t)
    M = F + np.where(ok, t, np.nan)[..., None] * d
    return M, ok


def built_camera(nominal: OmniCamera, errors: AssemblyErrors | None):
    """The camera as built: ``nominal`` itself when there are no errors (so every result of an
    ideal rig stays byte-identical), else a :class:`BuiltCamera`."""
    if errors is None or errors.is_zero(nominal):
        return nominal
    return BuiltCamera(nominal, errors)

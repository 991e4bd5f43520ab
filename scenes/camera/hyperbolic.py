r"""The designed camera: a hyperboloidal mirror watched by a pinhole at its outer focus
(Theorem 1's eccentricity, the projection of eq. (2)-(3), the resolution of eq. (10)) and
:class:`OmniCamera`.

Convention
----------
- Mirror (camera frame, :mod:`scenes.camera.frames`): ``(z-c)^2/a^2 - (x^2+y^2)/b^2 = 1``,
  ``z < c``, ``c = sqrt(a^2 + b^2)``, ``eps = c/a > 1``; the pinhole sits at ``(0, 0, 2c)``
  looking down ``-z`` at it.
- ``phi``: angle between a viewing ray (from ``O`` toward a scene point) and ``+z``; ``tau``:
  angle between the reflected ray and the pinhole's axis; radians throughout.
- Image: square, ``W`` pixels; principal point ``((W-1)/2, (W-1)/2)``; the rim fills the
  inscribed circle, ``f = (W/2) / tan(tau_max)``; OpenCV's pixel-centre convention.
- Equivalent to Mei's model with ``xi = 2 eps / (1 + eps^2)``,
  ``gamma = f (eps^2 - 1) / (eps^2 + 1)``, no distortion (:meth:`OmniCamera.as_mei`).

>>> import math
>>> round(eccentricity_for_view(math.radians(77.5), math.radians(30.0)), 4)
2.0024
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scenes.camera.frames import _world2cam_rvec_tvec
from scenes.camera.mei import (
    MeiCamera,
    ValidMask,
    _area_per_sr,
    mei_project,
    mei_project_jacobian,
    mei_ray_jacobian,
)
from scenes.camera.ops import NumpyOps
from scenes.errors import InputError

#: default physical rim radius of the mirror, metres (only renders care about scale)
DEFAULT_RIM_RADIUS = 0.03

# Rays exactly on the rim must count as inside despite rounding in the closed forms.
_VIEW_TOL = 1e-12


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


def xi_from_eccentricity(eps):
    """Mei's mirror parameter ``xi = 2 eps / (1 + eps^2)``, in (0, 1) for eps > 1."""
    eps = np.asarray(eps, dtype=float)
    return 2.0 * eps / (1.0 + eps * eps)


def eccentricity_from_xi(xi):
    """Inverse of :func:`xi_from_eccentricity` on the branch ``eps > 1``."""
    xi = np.asarray(xi, dtype=float)
    return (1.0 + np.sqrt(1.0 - xi * xi)) / xi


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

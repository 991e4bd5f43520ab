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

import numpy as np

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
    J = mei_project_jacobian(d_cam, xi, gamma)
    JJt = J @ np.swapaxes(J, -1, -2)
    return np.swapaxes(J, -1, -2) @ np.linalg.inv(JJt)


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
        return (self.image_size / 2.0) / math.tan(self.tau_max)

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

    # ---- export
    def opencv_omnidir(self, cam2world):
        """This camera in OpenCV's omnidir (Mei) convention.

        Parameters
        ----------
        cam2world : (4, 4) float

        Returns
        -------
        dict with ``K`` (3, 3), ``xi``, ``D`` (4,) zeros, and world->camera ``rvec``, ``tvec``
        (3,) so that ``cv2.omnidir.projectPoints(P_world, rvec, tvec, K, xi, D)`` equals
        :meth:`project` of the same points.
        """
        import cv2  # local: the model itself does not need OpenCV

        T = np.asarray(cam2world, dtype=float)
        R_w2c = T[:3, :3].T
        t_w2c = -R_w2c @ T[:3, 3]
        rvec, _ = cv2.Rodrigues(R_w2c)
        cx, cy = self.principal_point
        K = np.array([[self.gamma, 0.0, cx], [0.0, self.gamma, cy], [0.0, 0.0, 1.0]])
        return {
            "K": K.tolist(),
            "xi": self.xi,
            "D": [0.0, 0.0, 0.0, 0.0],
            "rvec": rvec.ravel().tolist(),
            "tvec": t_w2c.tolist(),
        }


def _check_fov_deg(fov_deg):
    if not (isinstance(fov_deg, (int, float)) and math.isfinite(fov_deg) and 0 < fov_deg < 180):
        raise InputError(f"perspective_fov_deg must lie in (0, 180) degrees, got {fov_deg!r}")

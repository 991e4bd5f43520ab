r"""Mei's unified model (the calibrated camera): projection, radial-tangential distortion,
the lift back to rays, the valid-pixel mask and :class:`MeiCamera`.

Convention
----------
- ``P_cam`` (n, 3) in the camera frame (:mod:`scenes.camera.frames`), metres; rays are unit
  vectors from the single viewpoint.
- Normalized coordinates ``m = (x, y) / (z + xi |P|)``, distorted by ``D = [k1, k2, p1, p2]``
  (OpenCV omnidir's order), then ``u = fx m_x + skew m_y + cx``, ``v = fy m_y + cy``: exactly
  ``cv2.omnidir.projectPoints``.
- Pixels: OpenCV's pixel-centre convention (integer coordinates are pixel centres; a
  ``W``-pixel row spans ``[-0.5, W - 0.5]``); ``uv`` is (n, 2) ``(u, v)``.
- Points outside the model's domain project to NaN; :meth:`MeiCamera.unproject` returns
  ``(rays, ok)`` with NaN rays where ``ok`` is False.

>>> import numpy as np
>>> uv = mei_project(np.array([[0.0, 0.0, 1.0]]), xi=0.9, gamma=200.0, cx=99.5, cy=99.5)
>>> uv.tolist()
[[99.5, 99.5]]
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scenes.camera.frames import _world2cam_rvec_tvec
from scenes.camera.ops import NumpyOps
from scenes.errors import InputError

#: the calibrated model's domain ends where the radial distortion's slope falls to this
_FOLD_SLOPE = 0.2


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

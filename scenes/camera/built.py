r"""The camera as built: assembly errors and the non-central camera they make
(:class:`BuiltCamera`), which solves for the reflection point on the exact quadric.

Convention
----------
- ``P_cam`` is in the **nominal** camera frame (the frame the rig pose gives,
  :mod:`scenes.camera.frames`); the mounting error moves the real camera inside it.
- Offsets are millimetres, angles degrees (rotation vectors), as in a rig entry's
  ``assembly``; every error zero (the default) is the ideal camera exactly
  (:func:`built_camera` then returns the nominal :class:`~scenes.camera.OmniCamera`).
- :meth:`BuiltCamera.unproject` returns rays with their own origins (on the mirror); the mirror
  frame of :func:`mirror_hit` has the quadric ``(z-c)^2/a^2 - (x^2+y^2)/b^2 = 1``, ``z < c``.

>>> from scenes.camera import OmniCamera
>>> nominal = OmniCamera.from_fov(1.6, 60.0, 200)
>>> built_camera(nominal, AssemblyErrors()) is nominal
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from scenes.camera.frames import rotate, rotation_from_vector_deg
from scenes.camera.hyperbolic import OmniCamera, tau_from_phi
from scenes.camera.mei import _pixel_grid
from scenes.errors import InputError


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

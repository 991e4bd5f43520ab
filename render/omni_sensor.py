"""``omni_analytic``: the omni-camera as a Mitsuba sensor, exact through the camera model.

Each film sample is mapped through :func:`scenes.camera.rays_from_offsets` (the same code as
``OmniCamera.unproject``, run on Dr.Jit arrays) and the ray starts at the effective viewpoint,
the mirror's inner focus. So the image is exactly the model's, and ``aov`` depth/position
report the scene (with a mirror mesh in the scene they would report the mirror).

=============== ======= ====================================================================
Parameter       Type    Description
=============== ======= ====================================================================
eccentricity    float   mirror eccentricity eps > 1
tau_max         float   half the pinhole's viewing angle, radians (the rim)
to_world        transf. cam2world of the omni-camera (origin = effective viewpoint)
film            film    square film; its width is the omni-image size
sampler         sampler pixel sampler
=============== ======= ====================================================================

eps, tau_max, f, the rotation and the origin enter the kernel as opaque Dr.Jit values
(parameters, not literals), so a new pose or mirror of the same image size reuses the compiled
kernel (tested by counting compilations in ``dr.kernel_history()``).

``omni_mei`` is a calibrated camera (:class:`scenes.camera.MeiCamera`, Mei's unified model
with radial-tangential distortion) on a rectangular film: each sample goes through
:func:`scenes.camera.mei_rays_from_pixels` (the same code as ``MeiCamera.unproject``: K^-1,
the bracketed Newton undistortion, the lift to the sphere) and gets weight 0 outside the
valid-pixel mask (mirror circle, camera body's dead disc) or where no ray exists. Its
parameters (opaque like the above): ``xi, fx, fy, skew, cx, cy, k1, k2, p1, p2`` (a zero
distortion term stays a literal zero, so its part of the solve is skipped), ``r2_max`` (the
model's unfolded domain), ``mask_u, mask_v, mask_r, mask_r0``, ``to_world``, ``film``
(width x height). Build it with :func:`mei_sensor_dict`.

Pixels whose sample falls outside the rim circle get weight 0 (black). Samples follow the
OpenCV pixel-centre convention: film position ``s`` in [0, 1] is pixel coordinate ``s W - 0.5``.
Python sensors need a JIT variant (``llvm_ad_rgb`` or ``cuda_ad_rgb``): in ``scalar_rgb``
they are called once per sample and take minutes per frame.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from scenes.camera import (
    MeiCamera,
    ValidMask,
    focal_from_tau,
    mei_rays_from_pixels,
    rays_from_offsets,
)

#: parameters of ``omni_mei`` (see the module docstring)
MEI_KEYS = (
    "xi", "fx", "fy", "skew", "cx", "cy", "k1", "k2", "p1", "p2",
    "r2_max", "mask_u", "mask_v", "mask_r", "mask_r0",
)  # fmt: skip
#: Newton steps of the undistortion on the JIT (float32 converges in fewer; 1.5e-4 px measured)
MEI_ITERS = 6
# float32 bound standing in for an unbounded domain (r2_max = inf)
R2_CAP = 1e30


def mei_sensor_dict(cam: MeiCamera, cam2world, spp: int, seed: int, sampler=None) -> dict:
    """Mitsuba dict of the ``omni_mei`` sensor for a calibrated camera at ``cam2world``."""
    from render import scene as scn

    W, H = cam.width, cam.height
    m = cam.mask or ValidMask(((W - 1) / 2.0, (H - 1) / 2.0), float(W + H))  # no mask: all
    d = {k: float(getattr(cam, k)) for k in MEI_KEYS[:10]}
    d.update(r2_max=min(cam.r2_max, R2_CAP), mask_u=m.center[0], mask_v=m.center[1])
    d.update(mask_r=m.radius, mask_r0=m.dead_radius)
    return {
        "type": "omni_mei",
        **d,
        "to_world": scn._transform(cam2world),
        "film": {**scn.film_dict(W), "height": int(H)},
        "sampler": scn.sampler_dict(spp, seed, sampler),
    }


def _matrix(props) -> list:
    if "to_world" in props:
        return [[float(v) for v in row] for row in np.array(props["to_world"].matrix)]
    return np.eye(4).tolist()


_registered: set[str] = set()


def register() -> None:
    """Register ``omni_analytic`` and ``omni_mei`` for the current Mitsuba variant
    (idempotent)."""
    import drjit as dr
    import mitsuba as mi

    variant = mi.variant()
    if variant in _registered:
        return
    ops = SimpleNamespace(
        sin=dr.sin, cos=dr.cos, atan=dr.atan, atan2=dr.atan2, sqrt=dr.sqrt, select=dr.select
    )

    def opaque(v):
        # a kernel parameter, not a literal: a new pose or mirror reuses the compiled kernel
        return dr.opaque(mi.Float, float(v))

    class _OmniSensor(mi.Sensor):
        """What both omni sensors share: an opaque cam2world pose, rays turned into world
        and started at the effective viewpoint, weight 1 where the model sees, else 0."""

        def _set_pose(self, props):
            M = _matrix(props)
            self.params["origin"] = [M[0][3], M[1][3], M[2][3]]
            self.R = [[opaque(v) for v in row[:3]] for row in M[:3]]
            self.origin = mi.Point3f(opaque(M[0][3]), opaque(M[1][3]), opaque(M[2][3]))
            self.m_needs_sample_3 = False

        def _world_ray(self, time, x, y, z, seen):
            R = self.R
            d = mi.Vector3f(
                R[0][0] * x + R[0][1] * y + R[0][2] * z,
                R[1][0] * x + R[1][1] * y + R[1][2] * z,
                R[2][0] * x + R[2][1] * y + R[2][2] * z,
            )
            ray = mi.Ray3f(o=self.origin, d=dr.normalize(d), time=time, wavelengths=[])
            return ray, mi.Color3f(dr.select(seen, 1.0, 0.0))

        def sample_ray(self, time, sample1, sample2, sample3, active=True):
            return self._ray(time, sample2)

        def sample_ray_differential(self, time, sample1, sample2, sample3, active=True):
            ray, w = self._ray(time, sample2)
            return mi.RayDifferential3f(ray), w

        def bbox(self):
            return mi.ScalarBoundingBox3f(mi.ScalarPoint3f(*self.params["origin"]))

        def traverse(self, callback):
            pass

    class OmniAnalyticSensor(_OmniSensor):
        def __init__(self, props):
            super().__init__(props)
            eps = float(props["eccentricity"])
            tau_max = float(props["tau_max"])
            size = self.film().size()
            self.size = int(size[0])  # a literal: the film size fixes the kernel's width anyway
            self.c0 = (self.size - 1) / 2.0
            self.params = {"eps": eps, "tau_max": tau_max, "R": [r[:3] for r in _matrix(props)[:3]]}
            self._set_pose(props)
            self.eps = opaque(eps)
            self.tau_max = opaque(tau_max)
            self.f = opaque(focal_from_tau(self.size, tau_max))

        def _ray(self, time, sample2):
            du = sample2.x * self.size - 0.5 - self.c0
            dv = sample2.y * self.size - 0.5 - self.c0
            x, y, z, tau = rays_from_offsets(du, dv, self.f, self.eps, ops)
            return self._world_ray(time, x, y, z, tau <= self.tau_max)

        def to_string(self):
            p = self.params
            return f"OmniAnalyticSensor[eps={p['eps']}, tau_max={p['tau_max']}]"

    mi.register_sensor("omni_analytic", lambda props: OmniAnalyticSensor(props))

    class OmniMeiSensor(_OmniSensor):
        """A calibrated camera (``scenes.camera.MeiCamera``): rays through Mei's model."""

        def __init__(self, props):
            super().__init__(props)
            size = self.film().size()
            self.width, self.height = int(size[0]), int(size[1])
            p = {k: float(props[k]) for k in MEI_KEYS}
            self.params = dict(p)
            self._set_pose(props)
            # zero terms stay Python zeros (their part of the solve is skipped): the kernel
            # depends on which terms are used, not on their values
            self.k = {k: (opaque(p[k]) if p[k] else 0.0) for k in ("k1", "k2", "p1", "p2")}
            self.v = {k: opaque(p[k]) for k in ("xi", "fx", "fy", "skew", "cx", "cy")}
            self.mask = [opaque(p[k]) for k in ("mask_u", "mask_v", "mask_r", "mask_r0")]
            self.r2_max = opaque(min(p["r2_max"], R2_CAP))

        def _ray(self, time, sample2):
            u = sample2.x * self.width - 0.5
            v = sample2.y * self.height - 0.5
            c, k = self.v, self.k
            x, y, z, ok, _, _, mx, my = mei_rays_from_pixels(
                u, v, c["xi"], c["fx"], c["fy"], c["skew"], c["cx"], c["cy"],
                k["k1"], k["k2"], k["p1"], k["p2"], ops=ops, iters=MEI_ITERS,
                r2_max=self.r2_max,
            )  # fmt: skip
            mu, mv, mr, mr0 = self.mask
            d2 = (u - mu) * (u - mu) + (v - mv) * (v - mv)
            ok = ok & (d2 <= mr * mr) & (d2 >= mr0 * mr0)
            # the undistortion stops at the domain's edge where a pixel has no preimage
            ok = ok & (mx * mx + my * my < self.r2_max * (1.0 - 1e-6))
            return self._world_ray(time, x, y, z, ok)

        def to_string(self):
            p = self.params
            return f"OmniMeiSensor[xi={p['xi']}, fx={p['fx']}, fy={p['fy']}]"

    mi.register_sensor("omni_mei", lambda props: OmniMeiSensor(props))
    _registered.add(variant)

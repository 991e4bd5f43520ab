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

Pixels whose sample falls outside the rim circle get weight 0 (black). Samples follow the
OpenCV pixel-centre convention: film position ``s`` in [0, 1] is pixel coordinate ``s W - 0.5``.
Python sensors need a JIT variant (``llvm_ad_rgb`` or ``cuda_ad_rgb``): in ``scalar_rgb``
they are called once per sample and take minutes per frame.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from scenes.camera import rays_from_offsets

_registered: set[str] = set()


def register() -> None:
    """Register ``omni_analytic`` for the current Mitsuba variant (idempotent)."""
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

    class OmniAnalyticSensor(mi.Sensor):
        def __init__(self, props):
            super().__init__(props)
            eps = float(props["eccentricity"])
            tau_max = float(props["tau_max"])
            if "to_world" in props:
                M = [[float(v) for v in row] for row in np.array(props["to_world"].matrix)]
            else:
                M = np.eye(4).tolist()
            size = self.film().size()
            self.size = int(size[0])  # a literal: the film size fixes the kernel's width anyway
            self.c0 = (self.size - 1) / 2.0
            self.params = {"eps": eps, "tau_max": tau_max, "R": [r[:3] for r in M[:3]]}
            self.params["origin"] = [M[0][3], M[1][3], M[2][3]]
            self.eps = opaque(eps)
            self.tau_max = opaque(tau_max)
            self.f = opaque((self.size / 2.0) / math.tan(tau_max))
            self.R = [[opaque(v) for v in row[:3]] for row in M[:3]]
            self.origin = mi.Point3f(opaque(M[0][3]), opaque(M[1][3]), opaque(M[2][3]))
            self.m_needs_sample_3 = False

        def _ray(self, time, sample2):
            du = sample2.x * self.size - 0.5 - self.c0
            dv = sample2.y * self.size - 0.5 - self.c0
            x, y, z, tau = rays_from_offsets(du, dv, self.f, self.eps, ops)
            R = self.R
            d = mi.Vector3f(
                R[0][0] * x + R[0][1] * y + R[0][2] * z,
                R[1][0] * x + R[1][1] * y + R[1][2] * z,
                R[2][0] * x + R[2][1] * y + R[2][2] * z,
            )
            ray = mi.Ray3f(o=self.origin, d=dr.normalize(d), time=time, wavelengths=[])
            w = dr.select(tau <= self.tau_max, 1.0, 0.0)
            return ray, mi.Color3f(w)

        def sample_ray(self, time, sample1, sample2, sample3, active=True):
            return self._ray(time, sample2)

        def sample_ray_differential(self, time, sample1, sample2, sample3, active=True):
            ray, w = self._ray(time, sample2)
            return mi.RayDifferential3f(ray), w

        def bbox(self):
            return mi.ScalarBoundingBox3f(mi.ScalarPoint3f(*self.params["origin"]))

        def traverse(self, callback):
            pass

        def to_string(self):
            p = self.params
            return f"OmniAnalyticSensor[eps={p['eps']}, tau_max={p['tau_max']}]"

    mi.register_sensor("omni_analytic", lambda props: OmniAnalyticSensor(props))
    _registered.add(variant)

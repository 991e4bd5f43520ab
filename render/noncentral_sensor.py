"""``omni_noncentral``: a misassembled catadioptric camera as a Mitsuba sensor, exact.

Each film sample is the built pinhole's ray (:class:`scenes.camera.BuiltCamera`: focal length
and principal point of the nominal lens, the pinhole displaced and tilted), intersected with
the exact quadric of the built mirror (decentred, tilted, its own eccentricity and rim) and
reflected there: the same geometry as ``BuiltCamera.unproject``, in float64 on the JIT
(``mi.Float64``), turned into a float32 ray at the end. The ray starts on the mirror, so
``aov`` depth/position report the scene; there is no mirror mesh and no faceting, and a
misassembled camera renders as fast as the ideal one.

=============== ======= ====================================================================
Parameter       Type    Description
=============== ======= ====================================================================
mirror_a, _b,   float   the built mirror ``(z-c)^2/a^2 - (x^2+y^2)/b^2 = 1, z < c`` (metres,
mirror_c                its own frame, origin its inner focus)
rim             float   the mirror's rim radius, metres (weight 0 beyond it)
focal           float   the pinhole's focal length, pixels (the nominal camera's ``f``)
p0 .. p11       float   the pinhole in the mirror frame: rotation (pinhole -> mirror, row-major
                        ``p0..p8``; the pinhole looks along its ``-z``) and centre ``p9..p11``
to_world        transf. mirror frame -> world (the rig pose composed with the mirror's pose)
film            film    square film; its width is the omni-image size
sampler         sampler pixel sampler
=============== ======= ====================================================================

Every number enters the kernel as an opaque Dr.Jit value, so a new pose or new assembly
errors of the same image size reuse the compiled kernel. Build it with
:func:`noncentral_sensor_dict`. Needs a JIT variant (as ``render.omni_sensor``).
"""

from __future__ import annotations

import numpy as np

from scenes.camera import BuiltCamera

#: parameters of ``omni_noncentral`` besides ``to_world``, ``film`` and ``sampler``
KEYS = ("mirror_a", "mirror_b", "mirror_c", "rim", "focal", *(f"p{i}" for i in range(12)))


def noncentral_sensor_dict(
    cam: BuiltCamera, cam2world, spp: int, seed: int, sampler: str | None = None
) -> dict:
    """Mitsuba dict of the ``omni_noncentral`` sensor for a built camera at ``cam2world``."""
    from render import scene as scn

    m = cam.mirror
    g = cam._geo
    d = {"mirror_a": m["a"], "mirror_b": m["b"], "mirror_c": m["c"], "rim": m["rim"]}
    d["focal"] = cam.f
    for i, v in enumerate([*np.asarray(g["R_pm"]).ravel(), *np.asarray(g["F_m"])]):
        d[f"p{i}"] = float(v)
    T = np.asarray(cam2world, dtype=float) @ cam.mirror_pose()
    return {
        "type": "omni_noncentral",
        **{k: float(v) for k, v in d.items()},
        "to_world": scn._transform(T),
        "film": scn.film_dict(cam.image_size),
        "sampler": scn.sampler_dict(spp, seed, sampler),
    }


def built_scene_parts(cam: BuiltCamera, cam2world, mode, spp, seed, frame, ring_px, sampler):
    """``(mirror shape or None, sensor dict)`` of a misassembled camera for the scene builder:
    mesh mode, the built pinhole (a perspective sensor) looking at the built mirror's mesh
    (``BuiltCamera.mirror_camera`` at ``BuiltCamera.mirror_pose``) in the render ``frame``;
    analytic mode, the exact ``omni_noncentral`` sensor (registered here)."""
    from render import scene as scn

    T = np.asarray(cam2world, dtype=float)
    if mode == "mesh":
        mirror = scn.mirror_mesh_shape(cam.mirror_camera(), T @ cam.mirror_pose(), frame, ring_px)
        pin = scn.pinhole_sensor(cam.nominal, T @ cam.pinhole_pose(), spp, seed, frame, sampler)
        return mirror, pin
    register()
    return None, noncentral_sensor_dict(cam, T, spp, seed, sampler)


_registered: set[str] = set()


def register() -> None:
    """Register ``omni_noncentral`` for the current Mitsuba variant (idempotent)."""
    import drjit as dr
    import mitsuba as mi

    variant = mi.variant()
    if variant in _registered:
        return
    F64 = mi.Float64

    def opaque(v):
        return dr.opaque(F64, float(v))

    class NonCentralSensor(mi.Sensor):
        def __init__(self, props):
            super().__init__(props)
            self.size = int(self.film().size()[0])
            self.c0 = (self.size - 1) / 2.0
            p = {k: float(props[k]) for k in KEYS}
            self.params = p
            M = np.array(props["to_world"].matrix, dtype=float)
            self.origin_bbox = [float(x) for x in M[:3, 3]]
            self.W = [[opaque(v) for v in row] for row in M[:3, :4]]
            self.P = [opaque(p[f"p{i}"]) for i in range(12)]
            # reciprocals: float64 division is the kernel's slowest operation on the CPU
            self.ia2 = opaque(1.0 / p["mirror_a"] ** 2)
            self.ib2 = opaque(1.0 / p["mirror_b"] ** 2)
            self.c = opaque(p["mirror_c"])
            self.rim2 = opaque(p["rim"] ** 2 * (1.0 + 1e-9))
            self.inv_f = opaque(1.0 / p["focal"])
            self.m_needs_sample_3 = False

        def _ray(self, time, sample2):
            P, W = self.P, self.W
            qx = (F64(sample2.x) * self.size - (0.5 + self.c0)) * self.inv_f
            qy = (F64(sample2.y) * self.size - (0.5 + self.c0)) * self.inv_f
            # pinhole ray in the mirror frame (q = (qx, qy, -1)); its length does not matter
            # to the intersection (t scales) nor to the reflection (normalized at the end)
            dx = P[0] * qx + P[1] * qy - P[2]
            dy = P[3] * qx + P[4] * qy - P[5]
            dz = P[6] * qx + P[7] * qy - P[8]
            fx, fy, fz = P[9], P[10], P[11] - self.c
            ia2, ib2 = self.ia2, self.ib2
            A = dz * dz * ia2 - (dx * dx + dy * dy) * ib2
            B = 2.0 * (fz * dz * ia2 - (fx * dx + fy * dy) * ib2)
            C = fz * fz * ia2 - (fx * fx + fy * fy) * ib2 - 1.0
            disc = B * B - 4.0 * A * C
            hit = disc >= 0.0
            q = -0.5 * (B + dr.select(B >= 0.0, 1.0, -1.0) * dr.sqrt(dr.maximum(disc, 0.0)))
            t1, t2 = q / A, C / q
            g1 = hit & (t1 > 0.0) & (fz + t1 * dz < 0.0)
            g2 = hit & (t2 > 0.0) & (fz + t2 * dz < 0.0)
            ok = g1 | g2
            # a miss traces a finite ray (from the pinhole) with weight 0: NaN rays are slow
            t = dr.select(ok, dr.select(g1 & (~g2 | (t1 < t2)), t1, t2), 0.0)
            mx, my, mz = fx + t * dx, fy + t * dy, P[11] + t * dz
            ok = ok & (mx * mx + my * my <= self.rim2)
            nx, ny, nz = mx * ib2, my * ib2, (self.c - mz) * ia2
            # reflect: r = d - 2 (d.n) n / |n|^2 (n unnormalized)
            k = 2.0 * (dx * nx + dy * ny + dz * nz) / (nx * nx + ny * ny + nz * nz)
            rx, ry, rz = dx - k * nx, dy - k * ny, dz - k * nz
            o = [W[i][0] * mx + W[i][1] * my + W[i][2] * mz + W[i][3] for i in range(3)]
            r = [W[i][0] * rx + W[i][1] * ry + W[i][2] * rz for i in range(3)]
            ray = mi.Ray3f(
                o=mi.Point3f(mi.Float(o[0]), mi.Float(o[1]), mi.Float(o[2])),
                d=dr.normalize(mi.Vector3f(mi.Float(r[0]), mi.Float(r[1]), mi.Float(r[2]))),
                time=time,
                wavelengths=[],
            )
            return ray, mi.Color3f(dr.select(mi.Bool(ok), 1.0, 0.0))

        def sample_ray(self, time, sample1, sample2, sample3, active=True):
            return self._ray(time, sample2)

        def sample_ray_differential(self, time, sample1, sample2, sample3, active=True):
            ray, w = self._ray(time, sample2)
            return mi.RayDifferential3f(ray), w

        def bbox(self):
            return mi.ScalarBoundingBox3f(mi.ScalarPoint3f(*self.origin_bbox))

        def traverse(self, callback):
            pass

        def to_string(self):
            return f"NonCentralSensor[a={self.params['mirror_a']}, b={self.params['mirror_b']}]"

    mi.register_sensor("omni_noncentral", lambda props: NonCentralSensor(props))
    _registered.add(variant)

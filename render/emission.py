"""``emission_chain``: the integrator of the self-lit ("emitter") renders, as a Mitsuba plugin.

Boards and walls are area emitters on black BSDFs and the mirror is a perfect conductor, so
a pixel's radiance is the emission at the end of a chain of specular bounces: viewpoint ->
emitter (analytic mode, ``max_depth = 1``) or pinhole -> mirror -> emitter (mesh mode,
``max_depth = 2``). This integrator follows exactly that chain: intersect, add the emitter's
radiance times the throughput, sample the BSDF (delta for the conductor), go on. No emitter
sampling, no MIS, no Russian roulette: Mitsuba's ``path`` integrator computes the same sum
for these scenes (every MIS weight is 1 after a delta bounce or at the first hit) but
evaluates, masked, everything it would need for diffuse light too.

Measured (600 px, 16 spp, analytic, two boards): the same image bytes as ``path`` with
``max_depth = 1`` in 0.67x its time (``tests/test_render_perf.py`` checks the bytes).

=============== ======= ====================================================================
Parameter       Type    Description
=============== ======= ====================================================================
max_depth       int     segments followed (1: direct view of emitters; 2: one bounce)
hide_emitters   bool    accepted for symmetry with ``path``; must be false
aovs            string  optional ``name:type`` pairs as Mitsuba's ``aov`` integrator takes
                        (types ``depth``, ``position``, ``sh_normal``, ``shape_index``), from
                        the chain's first intersection
=============== ======= ====================================================================

AOVs here, not through an ``aov`` integrator around this one: Mitsuba's ``aov`` integrator
renders its inner integrator once for the image and then again, whole, with the AOVs (two
kernels over every sample); this one renders once. The values are the ``aov`` integrator's
(``si.t``, ``si.p``, ``si.sh_frame.n``, the shape's registry id; 0 where nothing is hit), the
same bytes (measured, 600 px 16 spp depth: 0.13 s instead of 0.30 s per camera).
"""

from __future__ import annotations

_registered: set[str] = set()
#: AOV types the chain reports -> channel suffixes (Mitsuba's ``aov`` integrator's names)
_AOV_SUFFIXES = {
    "depth": "T",
    "position": "XYZ",
    "sh_normal": "XYZ",
    "shape_index": "I",
    "albedo": "RGB",
}


def _parse_aovs(spec: str, who: str) -> tuple[list, list]:
    """``"dd:depth,pp:position"`` -> (AOV types, film channel names as Mitsuba's ``aov``)."""
    kinds, names = [], []
    for item in filter(None, str(spec).split(",")):
        name, kind = (t.strip() for t in item.split(":"))
        if kind not in _AOV_SUFFIXES:
            raise ValueError(f"{who}: unknown AOV type {kind!r}")
        kinds.append(kind)
        names += [f"{name}.{c}" for c in _AOV_SUFFIXES[kind]]
    return kinds, names


def _aov_values(kinds, si, valid) -> list:
    """The AOV channels of a first intersection, as Mitsuba's ``aov`` integrator computes
    them (0 where nothing is hit)."""
    import drjit as dr
    import mitsuba as mi

    out = []
    for kind in kinds:
        if kind == "depth":
            out.append(dr.select(valid, si.t, 0.0))
        elif kind == "position":
            out += [dr.select(valid, v, 0.0) for v in (si.p.x, si.p.y, si.p.z)]
        elif kind == "sh_normal":
            n = si.sh_frame.n
            out += [dr.select(valid, v, 0.0) for v in (n.x, n.y, n.z)]
        elif kind == "albedo":  # as Mitsuba's aov: the BSDF's diffuse reflectance
            a = si.bsdf().eval_diffuse_reflectance(si, valid)
            out += [dr.select(valid, a[i], 0.0) for i in range(3)]
        else:  # shape_index: the shape's registry id, as Mitsuba's aov reports it
            sid = mi.Float(dr.reinterpret_array(mi.UInt32, si.shape))
            out.append(dr.select(valid, sid, 0.0))
    return out


def register() -> None:
    """Register ``emission_chain`` and ``aov_once`` for the current Mitsuba variant
    (idempotent)."""
    import drjit as dr
    import mitsuba as mi

    variant = mi.variant()
    if variant in _registered:
        return

    class EmissionChain(mi.SamplingIntegrator):
        def __init__(self, props):
            super().__init__(props)
            self.max_depth = int(props.get("max_depth", 1))
            if props.get("hide_emitters", False):
                raise ValueError("emission_chain shows emitters: hide_emitters must be false")
            self.aovs, self.names = _parse_aovs(props.get("aovs", ""), "emission_chain")

        def sample(self, scene, sampler, ray, medium=None, active=True):
            L = mi.Spectrum(0.0)
            beta = mi.Spectrum(1.0)
            active = mi.Bool(active)
            first_valid = mi.Bool(False)
            ray = mi.Ray3f(ray)
            for depth in range(self.max_depth):  # unrolled: max_depth is 1 or 2 here
                si = scene.ray_intersect(
                    ray, ray_flags=mi.RayFlags.All, coherent=depth == 0, active=active
                )
                valid = active & si.is_valid()
                if depth == 0:
                    first_valid = valid
                    aovs = _aov_values(self.aovs, si, valid)
                emitter = si.emitter(scene, valid)
                L = L + dr.select(valid, beta * emitter.eval(si, valid), 0.0)
                if depth + 1 == self.max_depth:
                    break
                bsdf = si.bsdf(ray)
                ctx = mi.BSDFContext()
                bs, w = bsdf.sample(ctx, si, sampler.next_1d(valid), sampler.next_2d(valid), valid)
                beta = beta * w
                active = valid & (bs.pdf > 0) & dr.any(beta != 0.0)
                ray = mi.Ray3f(si.spawn_ray(si.to_world(bs.wo)))
            return L, first_valid, aovs

        def aov_names(self):
            return list(self.names)

        def to_string(self):
            return f"EmissionChain[max_depth={self.max_depth}]"

    mi.register_integrator("emission_chain", lambda props: EmissionChain(props))

    class AovOnce(mi.SamplingIntegrator):
        """AOVs around a nested integrator in one render: the first intersection's AOVs,
        then the nested integrator's sample (Mitsuba's ``aov`` integrator renders the nested
        one a second time, whole, for the image)."""

        def __init__(self, props):
            super().__init__(props)
            self.inner = props["integrator"]
            self.aovs, self.names = _parse_aovs(props.get("aovs", ""), "aov_once")

        def sample(self, scene, sampler, ray, medium=None, active=True):
            active = mi.Bool(active)
            si = scene.ray_intersect(ray, ray_flags=mi.RayFlags.All, coherent=True, active=active)
            aovs = _aov_values(self.aovs, si, active & si.is_valid())
            L, valid, inner = self.inner.sample(scene, sampler, ray, medium, active)
            return L, valid, aovs + list(inner)

        def aov_names(self):
            return self.names + list(self.inner.aov_names())

        def to_string(self):
            return f"AovOnce[{self.names}, {self.inner}]"

    mi.register_integrator("aov_once", lambda props: AovOnce(props))
    _registered.add(variant)

"""The render settings and their bounds, stated once (every command and the dataset spec
take them from here). Imports nothing heavy: the command line reads these bounds before it
imports a renderer."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from scenes import inputs
from scenes.errors import InputError
from scenes.inputs import MAX_SEED, MAX_SPP  # noqa: F401  (one bound each; re-exported)

#: the pixel samplers Mitsuba offers that this renderer accepts
SAMPLERS = ("independent", "multijitter", "stratified", "ldsampler", "orthogonal")
#: the default sampler, chosen by ``benchmarks/bench_corners.py``: cornerSubPix at the labels
#: on 600 px renders scatters as much at 16 spp as ``independent`` at 256 (see the README)
DEFAULT_SAMPLER = "multijitter"
#: light transport: self-lit boards/walls (noise-free) or Mitsuba's path tracer
INTEGRATORS = ("emitter", "path")
#: AOV name -> Mitsuba ``aov`` integrator type (analytic mode only)
AOV_TYPES = {
    "depth": "depth",
    "position": "position",
    "normal": "sh_normal",
    "shape_index": "shape_index",
    "albedo": "albedo",  # the first hit's diffuse reflectance (the denoiser's guide)
}
#: mesh mode's tessellation: one mirror ring per 2 px of image radius (180k triangles at
#: 600 px). Measured against the analytic sensor at 600 px, 32 spp: mean cornerSubPix shift
#: 0.0018 / 0.0013 px (phi = 0 / 45 deg) at 2 px, 0.0018 / 0.0023 at 1 px, while the scene
#: loads 4x faster (BVH) and renders ~20 % faster
MESH_RING_PX = 2.0
#: default path length of ``integrator="path"`` (bounces after the viewpoint / the mirror)
PATH_MAX_DEPTH = 6

#: render modes: the camera model as a Mitsuba sensor, or a pinhole looking at a mirror mesh
MODES = ("analytic", "mesh")
#: the render command's samples per pixel: with the multijitter sampler cornerSubPix's
#: sampling noise at 8 spp equals the independent sampler's at 64 (benchmarks/bench_corners.py)
DEFAULT_SPP = 8
#: samples (W * H * spp) Mitsuba takes in one pass
MAX_SAMPLES = 2**32


def as_int(value, what: str) -> int:
    import numbers

    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise InputError(f"{what} must be an integer, got {value!r}")
    return int(value)


def check_spp(spp) -> int:
    """Any integer type (numpy's too) in the one spp range (:data:`scenes.inputs.MAX_SPP`)."""
    return inputs.check_spp(as_int(spp, "--spp"))


def check_seed(seed) -> int:
    """Any integer type (numpy's too) in the one seed range (:data:`scenes.inputs.MAX_SEED`)."""
    return inputs.check_seed(as_int(seed, "--seed"))


def resolve_aovs(aov: bool, aovs) -> tuple[str, ...]:
    """``aovs`` in :data:`AOV_TYPES` order (unknown names kept, last, for the error), plus
    depth and position with ``aov``."""
    want = list(aovs or ())
    if aov:
        want += ["depth", "position"]
    return tuple(a for a in AOV_TYPES if a in want) + tuple(
        dict.fromkeys(a for a in want if a not in AOV_TYPES)
    )


@dataclass(frozen=True)
class RenderSettings:
    """How to render, validated once when made (every renderer entry takes one, or these
    fields as keywords: :meth:`make`).

    mode : ``"analytic"`` (rays from the effective viewpoint through the model) or ``"mesh"``
        (pinhole + mirror mesh)
    spp, seed : samples per pixel (1..MAX_SPP) and sampler seed (0..MAX_SEED)
    sampler : one of :data:`SAMPLERS` (None: :data:`DEFAULT_SAMPLER`); ``spp`` is rounded up
        where the sampler needs (the labels say what was taken)
    integrator : ``"emitter"`` (self-lit boards/walls seen directly or through the mirror,
        noise-free; ``render.emission``'s specular chain) or ``"path"`` (Mitsuba's path
        tracer with light sampling, for lit diffuse scenes)
    max_depth : path length after the viewpoint (mesh mode adds the mirror bounce); None: 1
        for ``emitter``, :data:`PATH_MAX_DEPTH` for ``path``
    aovs : any of :data:`AOV_TYPES` (analytic mode); each pixel's AOV is the box-filtered
        mean of its samples, so at an object's outline it mixes the two sides
        (``shape_index`` reports -1 there)
    ring_px : mesh mode's mirror tessellation (:data:`MESH_RING_PX`)
    """

    mode: str = "analytic"
    spp: int = DEFAULT_SPP
    seed: int = 0
    sampler: str | None = None
    integrator: str = "emitter"
    max_depth: int | None = None
    aovs: tuple[str, ...] = ()
    ring_px: float = MESH_RING_PX

    def __post_init__(self):
        spp = as_int(self.spp, "--spp")
        seed = as_int(self.seed, "--seed")
        aovs = resolve_aovs(False, self.aovs)
        if self.mode not in MODES:
            raise InputError(f"unknown mode {self.mode!r} (analytic or mesh)")
        if self.sampler is not None and self.sampler not in SAMPLERS:
            raise InputError(f"unknown sampler {self.sampler!r} (one of {', '.join(SAMPLERS)})")
        if self.integrator not in INTEGRATORS:
            raise InputError(f"unknown integrator {self.integrator!r} (emitter or path)")
        bad = [a for a in aovs if a not in AOV_TYPES]
        if bad:
            raise InputError(f"unknown AOV {bad[0]!r} (one of {', '.join(AOV_TYPES)})")
        if aovs and self.mode != "analytic":
            raise InputError(
                "AOVs need --mode analytic (through a mirror mesh they report the mirror)"
            )
        check_spp(spp)
        check_seed(seed)
        if self.max_depth is not None:
            depth = as_int(self.max_depth, "max_depth")
            if depth < 1:
                raise InputError(f"max_depth must be >= 1, got {depth}")
            object.__setattr__(self, "max_depth", depth)
        object.__setattr__(self, "spp", spp)
        object.__setattr__(self, "seed", seed)
        object.__setattr__(self, "aovs", aovs)

    @classmethod
    def make(cls, settings: RenderSettings | None = None, *, aov: bool = False, **kw):
        """``settings`` (default: the defaults) with the fields in ``kw`` replaced; ``aov``
        adds the depth and position AOVs. Unknown keywords are a TypeError (a caller's bug)."""
        base = settings if settings is not None else cls()
        unknown = set(kw) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise TypeError(f"unknown render setting(s): {', '.join(sorted(unknown))}")
        if aov:
            kw["aovs"] = resolve_aovs(True, kw.get("aovs", base.aovs))
        return dataclasses.replace(base, **kw) if kw else base

    @property
    def sampler_name(self) -> str:
        return self.sampler or DEFAULT_SAMPLER

    @property
    def depth(self) -> int:
        """The scene's path length: ``max_depth`` (or its default) + the mirror in mesh mode."""
        d = self.max_depth
        if d is None:
            d = 1 if self.integrator == "emitter" else PATH_MAX_DEPTH
        return d + (1 if self.mode == "mesh" else 0)

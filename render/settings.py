"""The render settings and their bounds, stated once (every command and the dataset spec
take them from here). Imports nothing heavy: the command line reads these bounds before it
imports a renderer."""

from __future__ import annotations

from scenes.errors import InputError

#: render modes: the camera model as a Mitsuba sensor, or a pinhole looking at a mirror mesh
MODES = ("analytic", "mesh")
#: the render command's samples per pixel: with the multijitter sampler cornerSubPix's
#: sampling noise at 8 spp equals the independent sampler's at 64 (benchmarks/bench_corners.py)
DEFAULT_SPP = 8
#: most samples per pixel accepted (beyond it corner accuracy no longer improves measurably)
MAX_SPP = 4096
#: seeds are Mitsuba's uint32 (numpy's generators take them too): 0..MAX_SEED inclusive
MAX_SEED = 2**32 - 1
#: samples (W * H * spp) Mitsuba takes in one pass
MAX_SAMPLES = 2**32


def as_int(value, what: str) -> int:
    import numbers

    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise InputError(f"{what} must be an integer, got {value!r}")
    return int(value)


def check_spp(spp) -> int:
    spp = as_int(spp, "--spp")
    if not 1 <= spp <= MAX_SPP:
        raise InputError(f"--spp must be in 1..{MAX_SPP}, got {spp}")
    return spp


def check_seed(seed) -> int:
    seed = as_int(seed, "--seed")
    if not 0 <= seed <= MAX_SEED:
        raise InputError(f"--seed must be in 0..2**32-1 = {MAX_SEED}, got {seed}")
    return seed

"""Draws from the spec's ranges (a number, or a [lo, hi] pair drawn uniformly): used by the
spec, the frame and the scene modules alike."""

from __future__ import annotations


def _u(rng, r) -> float:
    if isinstance(r, (tuple, list)):
        return float(rng.uniform(r[0], r[1])) if r[1] > r[0] else float(r[0])
    return float(r)


def _i(rng, r) -> int:
    if isinstance(r, (tuple, list)):
        return int(rng.integers(r[0], r[1] + 1))
    return int(r)

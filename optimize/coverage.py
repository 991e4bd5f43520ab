"""Coverage and E at points: the one function the design, the preview and evaluate use.

E is Theorem 2 (:func:`optimize.error_model.point_errors`) with ``dA = 1 px^2``: metres of 3D
error per pixel of detection error. With more than two cameras a point's E is the best
pair's, or the all-views error (inverse-variance weighted least squares, or the best pair
where that is lower) for rigs designed with that fusion (:mod:`optimize.multi`). A camera
"sees" a point when the point is inside its mirror's view (``phi <= phi_max``) and no
obstacle of the room crosses the segment from the viewpoint to the point
(:class:`scenes.occlusion.Occluders`). :func:`error_field` is that rule;
:func:`coverage_3d` (the numbers a designed rig carries) and the preview's maps and
statistics are read from it, so a page cannot contradict the rig it shows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from optimize.error_model import CameraArrays
from optimize.multi import all_view_errors, best_pair_errors
from scenes.occlusion import Occluders
from scenes.rig import Rig

#: default spacing of measurement samples used to report 3D coverage, metres
DEFAULT_MEASUREMENT_STEP = 0.25
#: coverage classes of a point
NONE, ONE, BOTH, HIDDEN = 0, 1, 2, 3


def rig_arrays(rig: Rig) -> CameraArrays:
    """All cameras of a rig as :class:`CameraArrays` with leading shape (N,)."""
    return CameraArrays.from_cameras(rig.omni_cameras(), rig.cam2worlds())


def _occluders(occluders) -> Occluders:
    return occluders if isinstance(occluders, Occluders) else Occluders()


def visibility(rig: Rig, P, occluders=None) -> tuple[np.ndarray, np.ndarray]:
    """Per camera and point: inside the mirror's view, and blocked by an occluder; (N, n)
    bool each. ``occluders``: :class:`scenes.occlusion.Occluders`, the one set (the room's
    obstacles; boards, props and the other cameras' bodies where given; None: nothing)."""
    P = np.asarray(P, dtype=float)
    occ = _occluders(occluders)
    in_view = np.array([e.in_view(P) for e in rig.cameras])
    if not occ:
        return in_view, np.zeros_like(in_view)
    O = np.array([e.cam2world()[:3, 3] for e in rig.cameras])
    return in_view, occ.blocked(O, P, [e.name for e in rig.cameras])


@dataclass
class ErrorField:
    """E (m/px) and coverage class at points, with obstacles."""

    E: np.ndarray  # (n,) metres per pixel, inf where no pair sees the point
    coverage: np.ndarray  # (n,) int: NONE, ONE, BOTH or HIDDEN
    seen: np.ndarray | None = None  # (N, n) bool: camera sees the point past the obstacles
    winner: np.ndarray | None = None  # (n,) int: the best pair's index in ``pairs``, or -1
    pairs: np.ndarray | None = None  # (npairs, 2) camera index pairs


def rig_fusion(rig: Rig) -> str:
    """The fusion a rig was designed for (best-pair unless its criterion says otherwise)."""
    return (rig.criterion or {}).get("fusion", "best-pair")


def error_field(rig: Rig, P, occluders=None, fusion: str | None = None) -> ErrorField:
    """E at each point by ``fusion`` (:mod:`optimize.multi`; default the rig's own: the best
    camera pair that sees it, Theorem 2), with the cameras that see it past the obstacles,
    and its coverage class (HIDDEN: fewer than two cameras see it and an obstacle hides it
    from one that would). ``winner``: the index into ``pairs`` of the best pair (-1: none)."""
    P = np.asarray(P, dtype=float)
    cams = rig_arrays(rig)
    in_view, blocked = visibility(rig, P, occluders)
    seen = in_view & ~blocked
    E, winner, pairs = best_pair_errors(P, cams, seen)
    if (fusion or rig_fusion(rig)) == "all-views":
        E = all_view_errors(P, cams, seen)[0]
    n_seen = seen.sum(axis=0)
    cov = np.where(n_seen >= 2, BOTH, np.where(n_seen == 1, ONE, NONE))
    cov = np.where((n_seen < 2) & (in_view & blocked).any(axis=0), HIDDEN, cov)
    return ErrorField(E, cov, seen, winner, pairs)


def coverage_fractions(cov: np.ndarray) -> dict:
    n = max(1, len(cov))
    return {
        "both": float(np.sum(cov == BOTH) / n),
        "one": float(np.sum(cov == ONE) / n),
        "none": float(np.sum(cov == NONE) / n),
        "hidden_by_obstacles": float(np.sum(cov == HIDDEN) / n),
    }


def e_stats(E_m, P) -> dict:
    """Points, points seen, E min/mean/max in cm/px and the worst point of an E array."""
    fin = np.isfinite(E_m)
    if not fin.any():
        return {"points": len(E_m), "points_seen": 0}
    k = int(np.argmax(np.where(fin, E_m, -np.inf)))
    e = 100.0 * E_m[fin]
    return {
        "points": len(E_m),
        "points_seen": int(fin.sum()),
        "min_cm_per_px": float(e.min()),
        "mean_cm_per_px": float(e.mean()),
        "max_cm_per_px": float(e.max()),
        "worst_point_m": [float(x) for x in P[k]],
    }


def region_field(rig: Rig, room, step=None):
    """(step, samples, :class:`ErrorField`) over the room's measurement region sampled every
    ``step`` metres (default: the region's own step, else :data:`DEFAULT_MEASUREMENT_STEP`),
    with the room's obstacles."""
    step = step or room.measurement.step or DEFAULT_MEASUREMENT_STEP
    P = room.measurement.samples(step, getattr(room, "base_dir", None))
    return step, P, error_field(rig, P, Occluders.of_room(room))


def coverage_3d(rig: Rig, room, step=None) -> dict:
    """How the rig does over the whole measurement region, not just the plane it was
    designed in: the fraction of samples two cameras see (obstacles counted, best pair) and
    E_w (metres per pixel) over those samples."""
    step, P, fld = region_field(rig, room, step)
    seen = (fld.coverage == BOTH) & np.isfinite(fld.E)
    return {
        "step_m": step,
        "samples": len(P),
        "in_both_views": float(seen.mean()),
        "E_w_seen": float(fld.E[seen].max()) if seen.any() else None,
    }

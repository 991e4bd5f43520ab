"""The one occlusion test: does the segment from a viewpoint to a point cross an obstacle?

Used by the design search (placements that cannot see the measurement region), the coverage
function (optimize/coverage.py: which camera sees which point) and the renderer's labels
(render/world.py: a corner behind clutter is not observed). Boxes are tested exactly with
the slab method, triangle meshes by their first hit along the ray (trimesh).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: a hit closer than this fraction of the segment to either end does not count (the point
#: itself on an obstacle's face, a viewpoint on one)
MARGIN = 1e-9
#: origins per chunk of the slab test (memory: chunk x points x 3 floats)
_CHUNK = 256


def mesh_blocked(mesh, origin, P, margin: float = MARGIN) -> np.ndarray:
    """(n,) True where the segment ``origin -> P[i]`` crosses the trimesh ``mesh``."""
    P = np.asarray(P, dtype=float)
    hidden = np.zeros(len(P), dtype=bool)
    if len(P) == 0:
        return hidden
    O = np.broadcast_to(np.asarray(origin, dtype=float), P.shape)
    d = P - O
    dist = np.linalg.norm(d, axis=1)
    u = d / np.maximum(dist, 1e-300)[:, None]
    locs, ray_idx, _ = mesh.ray.intersects_location(O, u, multiple_hits=False)
    if len(ray_idx):
        t = np.einsum("ij,ij->i", locs - O[ray_idx], u[ray_idx])
        hit = (t > margin * dist[ray_idx]) & (t < dist[ray_idx] * (1 - margin))
        hidden[ray_idx[hit]] = True
    return hidden


def box_blocked(lo, hi, O, P, margin: float = MARGIN) -> np.ndarray:
    """(k, n) True where the segment ``O[a] -> P[i]`` crosses the box ``[lo, hi]`` (slabs)."""
    O = np.atleast_2d(np.asarray(O, dtype=float))
    P = np.asarray(P, dtype=float)
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    out = np.zeros((len(O), len(P)), dtype=bool)
    for s in range(0, len(O), _CHUNK):
        c = O[s : s + _CHUNK, None, :]
        d = P[None, :, :] - c
        with np.errstate(divide="ignore", invalid="ignore"):
            t0 = (lo - c) / d
            t1 = (hi - c) / d
        tmin = np.nanmax(np.minimum(t0, t1), axis=-1)
        tmax = np.nanmin(np.maximum(t0, t1), axis=-1)
        out[s : s + _CHUNK] = (tmax >= np.maximum(tmin, margin)) & (tmin < 1 - margin)
    return out


@dataclass
class Occluders:
    """A room's obstacles as occluders: boxes ``(lo, hi)`` and triangle meshes (trimesh)."""

    boxes: list = field(default_factory=list)
    meshes: list = field(default_factory=list)

    @classmethod
    def of_room(cls, room) -> Occluders:
        if room is None or not getattr(room, "obstacle", None):
            return cls()
        from scenes.room import load_mesh

        base = Path(getattr(room, "base_dir", None) or ".")
        occ = cls()
        for ob in room.obstacle:
            if ob.box is not None:
                occ.boxes.append((np.asarray(ob.box.lo, float), np.asarray(ob.box.hi, float)))
            else:
                occ.meshes.append(load_mesh(base / ob.mesh))
        return occ

    def __bool__(self) -> bool:
        return bool(self.boxes or self.meshes)

    def blocked(self, O, P) -> np.ndarray:
        """(k, n) True where the segment from viewpoint ``O[a]`` to ``P[i]`` is blocked."""
        O = np.atleast_2d(np.asarray(O, dtype=float))
        P = np.asarray(P, dtype=float)
        out = np.zeros((len(O), len(P)), dtype=bool)
        for lo, hi in self.boxes:
            out |= box_blocked(lo, hi, O, P)
        for mesh in self.meshes:
            for a in range(len(O)):
                todo = ~out[a]
                if todo.any():
                    out[a, todo] |= mesh_blocked(mesh, O[a], P[todo])
        return out

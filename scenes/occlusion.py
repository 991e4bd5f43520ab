"""Visibility: one set of occluders and one rule for which corners a camera sees.

:class:`Occluders` is everything that can stand between a viewpoint and a point: the
checkerboards (each hides the others over its full extent, white border included), props
and assets (triangle meshes: clutter, furniture, people, hands), the cameras' hardware (each
camera's body and mirror-holder struts hide what lies behind them from the *other* cameras;
a camera's own hardware is its blind cone, :meth:`scenes.rig.CameraEntry.in_view`) and the
room's obstacles (boxes, meshes). :meth:`Occluders.blocked` is the one segment test and
:func:`corner_visibility` the one rule for corners (in the view, the patterned side facing
the camera, no occluder on the segment): the render labels (render/labels.py), the dataset
(omnistereo/dataset/scene.py), evaluate's occlusion check (omnistereo/pipeline.py) and the
coverage function (optimize/coverage.py) all call these.

The pure geometry lives here too: segment against box (slabs), triangle mesh (trimesh's first
hit, or Moller-Trumbore over every triangle) and finite cylinder; a segment against a board
is :meth:`scenes.targets.Checkerboard.segments_hit`. Pure numpy (trimesh for the meshes): no
renderer, no stage.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

#: a hit closer than this fraction of the segment to either end does not count (the point
#: itself on an obstacle's face, a viewpoint on one): the room's obstacles
MARGIN = 1e-9
#: the same for boards and props (their corners and surfaces are the points tested)
SURFACE_MARGIN = 1e-6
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


def segments_hit_triangles(O, P, V, F, margin: float = SURFACE_MARGIN) -> np.ndarray:
    """(n,) True where the segment ``O -> P[i]`` crosses a triangle ``V[F]`` strictly between
    its ends (parameter in ``(margin, 1 - margin)``): Moller-Trumbore over every segment and
    triangle at once, in chunks (no Python loop over rays)."""
    P = np.asarray(P, dtype=float)
    O = np.asarray(O, dtype=float)
    T = np.asarray(V, dtype=float)[np.asarray(F)]
    a, e1, e2 = T[:, 0], T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]
    out = np.zeros(len(P), dtype=bool)
    step = max(1, 200_000 // max(len(T), 1))
    for s in range(0, len(P), step):
        d = P[s : s + step] - O  # (k, 3), t in [0, 1] along it
        h = np.cross(d[:, None, :], e2[None])  # (k, m, 3)
        det = np.einsum("kmi,mi->km", h, e1)
        ok = np.abs(det) > 1e-14
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        sv = O - a  # (m, 3)
        u = np.einsum("kmi,mi->km", h, sv) * inv
        q = np.cross(sv, e1)  # (m, 3)
        v = (d @ q.T) * inv
        t = np.einsum("mi,mi->m", q, e2)[None, :] * inv
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > margin) & (t < 1 - margin)
        out[s : s + step] = hit.any(axis=1)
    return out


def segments_hit_cylinder(O, P, T, r, z0, z1) -> np.ndarray:
    """(n,) True where the segment ``O -> P[i]`` (world) crosses the closed cylinder of radius
    ``r`` about the z axis of the frame ``T`` (4x4 frame -> world), ``z0 <= z <= z1``: the
    segment's parameter interval inside the slab meets the one inside the tube."""
    R, t = T[:3, :3], T[:3, 3]
    a = (np.asarray(O, dtype=float) - t) @ R  # into the cylinder's frame
    d = (np.asarray(P, dtype=float) - t) @ R - a
    n = len(d)
    lo, hi = np.zeros(n), np.ones(n)
    with np.errstate(divide="ignore", invalid="ignore"):
        flat = d[:, 2] == 0  # parallel to the caps: inside the slab or never
        s0, s1 = (z0 - a[2]) / d[:, 2], (z1 - a[2]) / d[:, 2]
        in_slab = z0 <= a[2] <= z1
        lo = np.where(flat, lo if in_slab else np.inf, np.maximum(lo, np.minimum(s0, s1)))
        hi = np.where(flat, hi, np.minimum(hi, np.maximum(s0, s1)))
        A = d[:, 0] ** 2 + d[:, 1] ** 2
        B = 2 * (a[0] * d[:, 0] + a[1] * d[:, 1])
        C = a[0] ** 2 + a[1] ** 2 - r * r
        disc = B * B - 4 * A * C
        q = np.sqrt(np.maximum(disc, 0.0))
        axial = A == 0  # along the axis: inside the tube or never
        t0 = np.where(axial, -np.inf if C <= 0 else np.inf, (-B - q) / (2 * A))
        t1 = np.where(axial, np.inf, (-B + q) / (2 * A))
    lo = np.maximum(lo, np.where(disc >= 0, t0, np.inf))
    hi = np.minimum(hi, t1)
    return lo < hi


def props_blocked(origin, P, props, margin: float = SURFACE_MARGIN) -> np.ndarray:
    """(n,) True where the segment from ``origin`` to ``P[i]`` passes through a prop (a
    triangle mesh with ``vertices``, ``faces``, ``parts`` and ``trimesh()``, as
    ``render.world.Prop``), tested on the segments that cross the prop's bounding box
    (slightly padded): plain props by :func:`mesh_blocked` (trimesh's first hit), assets'
    props (many small parts) by :func:`segments_hit_triangles` (every triangle)."""
    P = np.asarray(P, dtype=float)
    hidden = np.zeros(len(P), dtype=bool)
    for p in props:
        V = np.asarray(p.vertices, dtype=float)
        pad = 1e-6 * (1.0 + np.abs(V).max())
        near = box_blocked(V.min(axis=0) - pad, V.max(axis=0) + pad, origin, P, 0.0)[0]
        near &= ~hidden
        if not near.any():
            continue
        if p.parts:
            hidden[near] |= segments_hit_triangles(origin, P[near], V, p.faces, margin)
        else:
            hidden[near] |= mesh_blocked(p.trimesh(), origin, P[near], margin)
    return hidden


def bodies_blocked(O, P, hardware, skip: str | None) -> np.ndarray:
    """(n,) True where the segment ``O -> P[i]`` crosses the body (:class:`scenes.rig.Body`:
    lens barrel, body, mirror-holder struts) of a camera of ``hardware`` (a rig: the designed
    entries) other than the one named ``skip``."""
    P = np.asarray(P, dtype=float)
    hid = np.zeros(len(P), dtype=bool)
    for o in hardware.cameras if hardware is not None else ():
        if o.name == skip or o.body is None:
            continue
        T, cam = o.cam2world(), o.camera()
        for r, z0, z1 in o.body.cylinders(cam.c):
            hid |= segments_hit_cylinder(O, P, T, r, z0, z1)
        for x, y, r, z0, z1 in o.body.strut_cylinders(cam):  # its mirror holder's struts
            S = T.copy()
            S[:3, 3] = T[:3, :3] @ (x, y, 0.0) + T[:3, 3]
            hid |= segments_hit_cylinder(O, P, S, r, z0, z1)
    return hid


@dataclass
class Occluders:
    """Everything that hides a point from a viewpoint (the one set every stage uses).

    ``boards``: :class:`scenes.targets.Checkerboard` (full extent); ``props``: triangle meshes
    (``render.world.Prop``: clutter, assets, hands); ``hardware``: a rig whose cameras'
    bodies and struts hide from the other cameras (None: no bodies); ``boxes``: ``(lo, hi)``
    and ``meshes``: trimeshes, the room's obstacles."""

    boards: list = field(default_factory=list)
    props: list = field(default_factory=list)
    hardware: object = None
    boxes: list = field(default_factory=list)
    meshes: list = field(default_factory=list)

    @classmethod
    def of_room(cls, room, **kw) -> Occluders:
        """The room's obstacles (boxes and meshes), with the other occluders of ``kw``."""
        occ = cls(**kw)
        if room is None or not getattr(room, "obstacle", None):
            return occ
        from scenes.room import load_mesh

        base = Path(getattr(room, "base_dir", None) or ".")
        for ob in room.obstacle:
            if ob.box is not None:
                occ.boxes.append((np.asarray(ob.box.lo, float), np.asarray(ob.box.hi, float)))
            else:
                occ.meshes.append(load_mesh(base / ob.mesh))
        return occ

    def _has_bodies(self) -> bool:
        return self.hardware is not None and any(o.body is not None for o in self.hardware.cameras)

    def __bool__(self) -> bool:
        return bool(self.boards or self.props or self.boxes or self.meshes or self._has_bodies())

    def blocked(self, O, P, cameras=None, board: int | None = None) -> np.ndarray:
        """(k, n) True where the segment from viewpoint ``O[a]`` to ``P[i]`` is blocked.

        ``cameras``: the name of the camera at each viewpoint (its own body is not an
        occluder; None: no camera's is skipped); ``board``: the index of the board the points
        lie on (not tested against itself)."""
        O = np.atleast_2d(np.asarray(O, dtype=float))
        P = np.asarray(P, dtype=float)
        out = np.zeros((len(O), len(P)), dtype=bool)
        for lo, hi in self.boxes:
            out |= box_blocked(lo, hi, O, P)
        bodies = self._has_bodies()
        if not (self.boards or self.meshes or self.props or bodies):
            return out
        for a in range(len(O)):
            todo = ~out[a]
            for k, b in enumerate(self.boards):
                if k != board and todo.any():
                    out[a, todo] |= b.segments_hit(O[a], P[todo])
                    todo = ~out[a]
            for mesh in self.meshes:
                if todo.any():
                    out[a, todo] |= mesh_blocked(mesh, O[a], P[todo])
                    todo = ~out[a]
            if self.props and todo.any():
                out[a, todo] |= props_blocked(O[a], P[todo], self.props)
                todo = ~out[a]
            if bodies and todo.any():
                skip = None if cameras is None else cameras[a]
                out[a, todo] |= bodies_blocked(O[a], P[todo], self.hardware, skip)
        return out


def corner_visibility(entry, occluders: Occluders) -> dict:
    """Which corners of ``occluders.boards`` the camera ``entry`` (a
    :class:`scenes.rig.CameraEntry`) sees: ``{board: (uv (n, 2) NaN where unseen, visible
    (n,) bool)}``. A corner is seen when it is inside the view of the camera as built (its
    projection is valid: ``phi <= phi_max``, outside the body's blind cone), its board's
    patterned side faces the viewpoint, and no occluder blocks the segment from the
    viewpoint (:meth:`Occluders.blocked`: the other boards, props, the other cameras'
    hardware, the room's obstacles)."""
    cam = entry.built_camera()  # as built: a misassembled camera's real projection
    O = entry.cam2world()[:3, 3]
    out = {}
    for k, b in enumerate(occluders.boards):
        Pw = b.corners_world()
        uv, ok = entry.project(Pw, cam)
        vis = ok & ((O - Pw) @ b.frame()[2] > 0)  # in view, facing
        if vis.any():
            vis[vis] = ~occluders.blocked(O, Pw[vis], [entry.name], board=k)[0]
        uv = uv.copy()
        uv[~vis] = np.nan
        out[b.name] = (uv, vis)
    return out


def rig_visibility(rig, occluders: Occluders) -> dict:
    """``{camera: {board: (uv, visible)}}``: :func:`corner_visibility` for each camera."""
    return {e.name: corner_visibility(e, occluders) for e in rig.cameras}

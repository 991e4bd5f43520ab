"""The preview's numbers: the room the page shows (given or assumed), E and coverage on
slices of the measurement region and over its samples (through the one coverage function,
:mod:`optimize.coverage`), the spec sheet, the methods side by side."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from optimize.coverage import (
    coverage_fractions,
    e_stats,
    error_field,
    region_field,
    rig_fusion,
)
from scenes.errors import InputError
from scenes.occlusion import Occluders
from scenes.rig import Rig

METHODS = (("bisection", "E"), ("analytic", "E"), ("search", "E"))
COVARIANCE_CRITERIA = ("det", "trace", "maxeig", "maxdiag")
#: samples along the longest side of an E-map slice
SLICE_SAMPLES = 161
#: coverage classes of a point: value -> (label, colour)
COVERAGE = {
    0: ("seen by no camera", "#d9d9d9"),
    1: ("seen by one camera", "#fdae61"),
    2: ("seen by both (stereo)", "#1a9850"),
    3: ("hidden by obstacles", "#7b3294"),
}
#: margin of the room shell around the regions, metres (as evaluate's walls)
WALL_MARGIN = 0.5


# ------------------------------------------------------------------ the room the page shows
@dataclass
class Scene:
    """A rig, its room (given or assumed) and the room's shell, metres (world)."""

    rig: Rig
    room: object  # scenes.room.Room
    room_assumed: bool
    source: str
    shell_lo: np.ndarray = field(init=False)
    shell_hi: np.ndarray = field(init=False)
    props: list = field(init=False)  # obstacles as render.world props (drawings, renders)
    occluders: Occluders = field(init=False)  # the same obstacles for coverage and E

    def __post_init__(self):
        lo, hi = region_bounds(self.room.measurement, self.base_dir)
        plo, phi = region_bounds(self.room.placement, self.base_dir)
        P = np.array([c.position for c in self.rig.cameras])
        parts_lo = [lo, plo, P.min(axis=0)]
        parts_hi = [hi, phi, P.max(axis=0)]
        self.props = obstacle_props(self.room)
        self.occluders = Occluders.of_room(self.room)
        for p in self.props:
            parts_lo.append(p.vertices.min(axis=0))
            parts_hi.append(p.vertices.max(axis=0))
        lo_all = np.min(parts_lo, axis=0) - WALL_MARGIN
        hi_all = np.max(parts_hi, axis=0) + WALL_MARGIN
        # the floor is the floor (Z = 0) unless something lies below it
        lo_all[2] = min(0.0, float(np.min(parts_lo, axis=0)[2]))
        self.shell_lo, self.shell_hi = lo_all, hi_all

    @property
    def base_dir(self):
        return getattr(self.room, "base_dir", None)


def region_bounds(region, base_dir=None) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = region.bounds(base_dir)
    return np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)


def obstacle_props(room) -> list:
    """The room's obstacles as :mod:`render.world` props (drawings and renders)."""
    from render.world import box_prop, mesh_prop
    from scenes.room import load_mesh

    base = Path(getattr(room, "base_dir", None) or ".")
    props = []
    for k, ob in enumerate(room.obstacle):
        if ob.box is not None:
            props.append(box_prop(f"obstacle{k}", ob.box.lo, ob.box.hi, k + 1))
        else:
            props.append(mesh_prop(f"obstacle{k}", load_mesh(base / ob.mesh), k + 1))
    return props


def optical_axis(entry) -> np.ndarray:
    """A rig camera's optical axis in world (its pose's z column: also for calibrated
    cameras given by a rotation), (3,) unit."""
    return entry.cam2world()[:3, 2]


def assumed_room(rig: Rig):
    """A room for a rig given alone: a box ahead of the rig (along its mean optical axis) as
    the measurement region, the cameras' bounding box as the placement region."""
    from scenes.room import parse_room

    P = np.array([c.position for c in rig.cameras], dtype=float)
    A = np.array([optical_axis(c) for c in rig.cameras])
    axis = A.mean(axis=0)
    if np.linalg.norm(axis) < 1e-9:
        axis = A[0]
    axis = axis / np.linalg.norm(axis)
    base = float(np.linalg.norm(P.max(axis=0) - P.min(axis=0)))
    half = max(1.0, base / 2)
    center = P.mean(axis=0) + (half + 0.5) * axis
    lo = center - half
    hi = center + half
    lo[2] = max(lo[2], 0.0) if P[:, 2].min() >= 0 else lo[2]
    hi[2] = max(hi[2], lo[2] + 0.5)
    c0 = rig.cameras[0]
    # a calibrated (Mei) camera has no designed pinhole: the room's camera section is only a
    # placeholder then (its largest image side; the usual 60 deg)
    fov = c0.perspective_fov_deg if c0.perspective_fov_deg is not None else 60.0
    size = c0.image_size if c0.image_size is not None else max(c0.camera().size)
    data = {
        "camera": {"perspective_fov_deg": fov, "image_size": size},
        "measurement": {"box": {"min": lo.tolist(), "max": hi.tolist()}},
        "placement": {"box": {"min": P.min(axis=0).tolist(), "max": P.max(axis=0).tolist()}},
    }
    return parse_room(data, "assumed room")


@dataclass
class Slice:
    """One plane of E and coverage samples over the measurement region."""

    key: str
    title: str
    axes: tuple[int, int]  # world axes along (u, v)
    fixed: tuple[int, float]  # (world axis, value)
    u: np.ndarray  # (nu,) metres
    v: np.ndarray  # (nv,) metres
    E_cm: np.ndarray  # (nv, nu) cm/px, NaN outside the region or where unseen
    coverage: np.ndarray  # (nv, nu) int, -1 outside the region
    stats: dict
    # more than two cameras only: (nv, nu) int, -1 outside the region
    winner: np.ndarray | None = None  # index into pair_names(rig) of the pair E comes from
    count: np.ndarray | None = None  # how many cameras see the point (past the obstacles)

    def worst_uv(self):
        w = self.stats.get("worst_point_m")
        return None if w is None else (w[self.axes[0]], w[self.axes[1]])


def _slice(scene: Scene, occluders, key, title, axes, fixed, lo, hi) -> Slice:
    """E and coverage on the plane ``fixed = (axis, value)`` over the region's bounds;
    ``title`` is formatted with the plane's value. A plane that misses the region (the
    bounding planes of a curved mesh touch it in a point) moves inside, 2 to 20 % of the
    region's extent, until it cuts it."""
    k, value = fixed
    mid = 0.5 * (lo[k] + hi[k])
    for frac in (0.0, 0.02, 0.05, 0.1, 0.2):
        plane = (k, float(value + frac * (hi[k] - lo[k]) * np.sign(mid - value)))
        s = _slice_at(scene, occluders, key, title.format(plane[1]), axes, plane, lo, hi)
        if s.stats["points"] > 0:
            break
    s.stats["moved_inside_m"] = abs(plane[1] - value)
    return s


def _slice_at(scene: Scene, occluders, key, title, axes, fixed, lo, hi) -> Slice:
    ext = max(hi[axes[0]] - lo[axes[0]], hi[axes[1]] - lo[axes[1]], 1e-9)
    step = ext / (SLICE_SAMPLES - 1)

    def line(k):
        n = max(2, round((hi[k] - lo[k]) / step) + 1)
        return np.linspace(lo[k], hi[k], n)

    u, v = line(axes[0]), line(axes[1])
    U, V = np.meshgrid(u, v)
    P = np.empty((U.size, 3))
    P[:, axes[0]] = U.ravel()
    P[:, axes[1]] = V.ravel()
    P[:, fixed[0]] = fixed[1]
    inside = scene.room.measurement.contains(P, scene.base_dir, plane=fixed)
    fld = error_field(scene.rig, P, occluders)
    E_cm = np.where(inside & np.isfinite(fld.E), 100.0 * fld.E, np.nan).reshape(U.shape)
    cov = np.where(inside, fld.coverage, -1).reshape(U.shape)
    stats = e_stats(np.where(inside, fld.E, np.inf), P)
    stats["points"] = int(inside.sum())
    stats["plane"] = {"axis": "xyz"[fixed[0]], "value_m": float(fixed[1])}
    stats["coverage"] = coverage_fractions(fld.coverage[inside])
    s = Slice(key, title, axes, fixed, u, v, E_cm, cov, stats)
    if len(scene.rig.cameras) > 2:
        count = fld.seen.sum(axis=0)
        s.count = np.where(inside, count, -1).reshape(U.shape)
        if rig_fusion(scene.rig) == "best-pair":
            s.winner = np.where(inside, fld.winner, -1).reshape(U.shape)
        stats.update(n_camera_stats(scene.rig, fld, inside))
    return s


# ------------------------------------------------------------------ more than two cameras
def pair_names(rig: Rig) -> list[str]:
    """Names of the camera pairs in :func:`optimize.multi.pairs_of` order (``"a-b"``)."""
    from optimize.multi import pairs_of

    names = [c.name for c in rig.cameras]
    return [f"{names[i]}-{names[j]}" for i, j in pairs_of(len(names))]


def n_camera_stats(rig: Rig, fld, keep) -> dict:
    """Shares of the points ``keep`` (bool mask) of an :class:`optimize.coverage.ErrorField`
    seen by 0..N cameras (past the obstacles) and, with best-pair fusion, each pair's wins
    (of the points some pair sees)."""
    count = fld.seen[:, keep].sum(axis=0)
    ncount = np.bincount(count, minlength=len(rig.cameras) + 1)
    out = {"seen_by": {str(k): float(c / max(1, len(count))) for k, c in enumerate(ncount)}}
    if rig_fusion(rig) == "best-pair":
        names = pair_names(rig)
        win = fld.winner[keep]
        win = win[win >= 0]
        nwin = np.bincount(win, minlength=len(names))
        out["winning_pair"] = {
            n: float(c / max(1, len(win))) for n, c in zip(names, nwin, strict=True)
        }
    return out


def near_face(scene: Scene, lo, hi) -> tuple[int, float]:
    """The measurement region's vertical face nearest the cameras: (world axis, value)."""
    A = np.array([optical_axis(c) for c in scene.rig.cameras]).mean(axis=0)
    P = np.array([c.position for c in scene.rig.cameras]).mean(axis=0)
    k = int(np.argmax(np.abs(A[:2])))
    if abs(A[k]) < 1e-9:  # cameras look straight up or down: the face nearest their middle
        gaps = [min(abs(P[i] - lo[i]), abs(P[i] - hi[i])) for i in (0, 1)]
        k = int(np.argmin(gaps))
        return k, float(lo[k] if abs(P[k] - lo[k]) <= abs(P[k] - hi[k]) else hi[k])
    return k, float(lo[k] if A[k] > 0 else hi[k])


def e_slices(scene: Scene, occluders=None) -> list[Slice]:
    """Horizontal slices at the floor, the cameras' height and the top of the measurement
    region, and its near face (``occluders``: default the scene's obstacles)."""
    if occluders is None:
        occluders = scene.occluders
    lo, hi = region_bounds(scene.room.measurement, scene.base_dir)
    cz = float(np.mean([c.position[2] for c in scene.rig.cameras]))
    cz = float(np.clip(cz, lo[2], hi[2]))
    out = [
        _slice(
            scene,
            occluders,
            "floor",
            "floor of the region, Z = {:.2f} m",
            (0, 1),
            (2, float(lo[2])),
            lo,
            hi,
        ),
        _slice(
            scene,
            occluders,
            "camera_height",
            "camera height, Z = {:.2f} m",
            (0, 1),
            (2, cz),
            lo,
            hi,
        ),
        _slice(
            scene,
            occluders,
            "top",
            "top of the region, Z = {:.2f} m",
            (0, 1),
            (2, float(hi[2])),
            lo,
            hi,
        ),
    ]
    k, val = near_face(scene, lo, hi)
    other = 1 - k
    out.append(
        _slice(
            scene,
            occluders,
            "near_face",
            f"near face, {'XY'[k]} = " + "{:.2f} m",
            (other, 2),
            (k, val),
            lo,
            hi,
        )
    )
    return out


def volume_stats(scene: Scene, step=None) -> dict:
    """E and coverage over the measurement region's samples (the design's own spacing; the
    same field as the rig's ``coverage_3d``: :func:`optimize.coverage.region_field`)."""
    step, P, fld = region_field(scene.rig, scene.room, step)
    st = e_stats(fld.E, P)
    st["step_m"] = float(step)
    st["coverage"] = coverage_fractions(fld.coverage)
    st["by_height"] = {"step_m": float(step), **height_profile(P, fld.E)}
    if len(scene.rig.cameras) > 2:
        st.update(n_camera_stats(scene.rig, fld, np.ones(len(P), dtype=bool)))
    return st


#: most levels of :func:`height_profile` (more distinct heights are binned)
HEIGHT_LEVELS = 40


def height_profile(P, E_m, levels: int = HEIGHT_LEVELS) -> dict:
    """E and coverage along the height: per level of Z (the samples' own heights, binned
    into ``levels`` equal bins where there are more), the samples, the share with a finite E
    (seen by two cameras) and E's worst and mean there, cm/px (None where no sample is seen).

    ``P`` (n, 3) metres, ``E_m`` (n,) metres per pixel, inf where unseen."""
    P = np.asarray(P, dtype=float)
    E_m = np.asarray(E_m, dtype=float)
    z = P[:, 2]
    zs = np.unique(z)
    if len(zs) <= levels:
        centres, idx = zs, np.searchsorted(zs, z)
    else:
        edges = np.linspace(zs[0], zs[-1], levels + 1)
        centres = 0.5 * (edges[:-1] + edges[1:])
        idx = np.clip(np.searchsorted(edges, z, side="right") - 1, 0, levels - 1)
    m = len(centres)
    fin = np.isfinite(E_m)
    n = np.bincount(idx, minlength=m)
    n_fin = np.bincount(idx[fin], minlength=m)
    total = np.bincount(idx[fin], weights=E_m[fin], minlength=m)
    worst = np.full(m, -np.inf)
    np.maximum.at(worst, idx[fin], E_m[fin])
    seen = n_fin > 0
    return {
        "z_m": centres.tolist(),
        "points": n.tolist(),
        "seen_fraction": (n_fin / np.maximum(n, 1)).tolist(),
        "max_cm_per_px": [float(100 * v) if s else None for v, s in zip(worst, seen, strict=True)],
        "mean_cm_per_px": [
            float(100 * t / c) if s else None for t, c, s in zip(total, n_fin, seen, strict=True)
        ],
    }


# ------------------------------------------------------------------ the spec sheet
def spec_sheet(entry, sensor_mm: float | None = None) -> dict:
    """What to order for one camera: the mirror in mm, the lens, and where to mount it.

    Mirror (camera frame, paper Fig. 3): vertex at ``z = c - a``, rim at ``mirror_z(rim)``;
    depth = vertex minus rim height; the pinhole (lens centre) sits at the outer focus
    ``z = 2c``, so pinhole-to-vertex = ``c + a``. Lens focal length for a sensor ``S`` mm wide
    across the image: the rim fills the image's inscribed circle, ``f = (S/2) / tan tau_max``.
    """
    from scenes.camera import OmniCamera, focal_from_tau

    cam = entry.camera()
    T = entry.cam2world()
    R, O = T[:3, :3], T[:3, 3]
    a = T[:3, 2]
    mount = {
        "viewpoint_m": [float(x) for x in O],
        "axis": [float(x) for x in a],
        "axis_azimuth_deg": math.degrees(math.atan2(a[0], a[1])),
        "axis_elevation_deg": math.degrees(math.asin(float(np.clip(a[2], -1, 1)))),
    }
    if not isinstance(cam, OmniCamera):  # a calibrated camera: no designed mirror to order
        return {
            "name": entry.name,
            "model": "mei",
            **dict.fromkeys(SPEC_KEYS_MIRROR),
            "phi_max_deg": math.degrees(cam.phi_max),
            "omni_view_deg": 2.0 * math.degrees(cam.phi_max),
            "sensor_mm": sensor_mm,
            "lens_focal_mm": None,
            "mirror_vertex_m": None,
            "pinhole_m": None,
            **mount,
        }
    vertex_z = cam.c - cam.a
    return {
        "name": entry.name,
        "model": "hyperbolic",
        "a_mm": 1e3 * cam.a,
        "b_mm": 1e3 * cam.b,
        "c_mm": 1e3 * cam.c,
        "rim_radius_mm": 1e3 * cam.rim_radius,
        "mirror_depth_mm": 1e3 * (vertex_z - cam.rim_z),
        "pinhole_to_vertex_mm": 1e3 * (2.0 * cam.c - vertex_z),
        "eccentricity": cam.eccentricity,
        "phi_max_deg": math.degrees(cam.phi_max),
        "omni_view_deg": 2.0 * math.degrees(cam.phi_max),
        "pinhole_fov_deg": cam.perspective_fov_deg,
        "image_size_px": cam.image_size,
        "focal_px": cam.f,
        "sensor_mm": sensor_mm,
        "lens_focal_mm": None if sensor_mm is None else focal_from_tau(sensor_mm, cam.tau_max),
        "mirror_vertex_m": [float(x) for x in O + R @ np.array([0.0, 0.0, vertex_z])],
        "pinhole_m": [float(x) for x in O + R @ cam.pinhole],
        **mount,
    }


#: spec-sheet entries that only a designed (hyperboloidal) mirror has
SPEC_KEYS_MIRROR = (
    "a_mm",
    "b_mm",
    "c_mm",
    "rim_radius_mm",
    "mirror_depth_mm",
    "pinhole_to_vertex_mm",
    "eccentricity",
    "pinhole_fov_deg",
    "image_size_px",
    "focal_px",
)


# ------------------------------------------------------------------ methods
def compare_methods(room, criteria: bool = False, have: dict | None = None) -> list[dict]:
    """Design the room with bisection, analytic and search (and the covariance criteria):
    positions, eps, the design's criterion, and E_w and coverage over the 3D region."""
    from optimize.coverage import coverage_3d
    from optimize.design import design

    todo = list(METHODS) + ([("search", c) for c in COVARIANCE_CRITERIA] if criteria else [])
    rows = []
    for method, crit in todo:
        row = {"method": method, "criterion": crit}
        try:
            rig = (have or {}).get((method, crit))
            if rig is None:
                rig = design(room, method, crit)
            cov = getattr(rig, "coverage_3d", None) or coverage_3d(rig, room)
        except InputError as err:
            row["error"] = " ".join(str(err).split())
            rows.append(row)
            continue
        row.update(
            {
                "positions_m": [[float(x) for x in c.position] for c in rig.cameras],
                "axes": [[float(x) for x in optical_axis(c)] for c in rig.cameras],
                "eccentricity": [c.eccentricity for c in rig.cameras],
                "criterion_value": rig.criterion.get("value") if rig.criterion else None,
                "criterion_name": rig.criterion.get("name") if rig.criterion else None,
                "criterion_unit": rig.criterion.get("unit") if rig.criterion else None,
                "E_w_3d_m_per_px": cov.get("E_w_seen"),
                "coverage_3d": cov.get("in_both_views"),
                "coverage_step_m": cov.get("step_m"),
            }
        )
        rows.append(row)
    return rows

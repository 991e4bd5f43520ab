"""Design previews: one offline HTML page that shows a rig in its room before anyone drills.

``omnistereo preview ROOM.toml|RIG.json [--room ROOM.toml] --out DIR`` writes ``DIR/`` whole
(through :func:`scenes.outputs.atomic_dir`):

* ``index.html`` — self-contained (styles and plotly's script inline, figures as PNG files
  beside it), opens from ``file://``; its sections (ids in :data:`SECTIONS`):
  plan and elevation to scale, E(P) maps and the coverage map, what each camera sees (Mitsuba
  omni-image and its cylindrical panorama), the spec sheet, an interactive 3D view, and the
  design methods side by side;
* every figure as a PNG (names in ``preview.json["figures"]``);
* ``preview.json`` — the page's numbers: rig, spec sheet per camera (mm), E-map statistics,
  coverage fractions, methods, figure paths.

E is Theorem 2 (:func:`optimize.error_model.point_errors`), with ``dA = 1 px^2``: metres of 3D
error per pixel of detection error, shown in cm/px. With more than two cameras a point's E is
the best pair's. A camera "sees" a point when it is inside its mirror's view (``phi <=
phi_max``) and no obstacle crosses the segment from the viewpoint to the point.
"""

from __future__ import annotations

import html
import io
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from optimize.design import DEFAULT_MEASUREMENT_STEP, rig_arrays
from optimize.error_model import point_errors
from scenes.errors import InputError
from scenes.inputs import MAX_SEED, MAX_SPP  # checked before any work: one bound each
from scenes.outputs import atomic_dir, check_output, json_bytes, write_bytes, write_png
from scenes.rig import Rig

#: page sections, in order: (id, title); the browser test checks every one is there
SECTIONS = (
    ("plan", "Plan and elevation"),
    ("emaps", "E(P) maps"),
    ("coverage", "Coverage"),
    ("views", "What each camera sees"),
    ("spec", "Spec sheet: what to order"),
    ("view3d", "Interactive 3D view"),
    ("methods", "Methods side by side"),
)
#: design methods compared on a room; ``criteria=True`` adds the covariance criteria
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
#: the panorama: width in pixels over 360 deg, and the elevation range it covers
PANORAMA_WIDTH = 1440
PANORAMA_ELEVATION_DEG = 50.0
#: display gamma of the renders on the page (the renderer's PNGs are linear radiance)
DISPLAY_GAMMA = 1.0 / 2.2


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
    props: list = field(init=False)  # obstacles as scenes.world props

    def __post_init__(self):
        lo, hi = region_bounds(self.room.measurement, self.base_dir)
        plo, phi = region_bounds(self.room.placement, self.base_dir)
        P = np.array([c.position for c in self.rig.cameras])
        parts_lo = [lo, plo, P.min(axis=0)]
        parts_hi = [hi, phi, P.max(axis=0)]
        self.props = obstacle_props(self.room)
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
    """The room's obstacles as :mod:`scenes.world` props (drawings, renders, occlusion)."""
    from scenes.room import load_mesh
    from scenes.world import box_prop, mesh_prop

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


# ------------------------------------------------------------------ visibility and E
def visibility(rig: Rig, P, props) -> tuple[np.ndarray, np.ndarray]:
    """Per camera and point: inside the mirror's view, and blocked by an obstacle (a
    :mod:`scenes.world` prop between the viewpoint and the point); (N, n) bool each."""
    from scenes.world import hidden_by_props

    P = np.asarray(P, dtype=float)
    in_view, blocked = [], []
    for e in rig.cameras:
        T = e.cam2world()
        in_view.append(e.camera().in_view((P - T[:3, 3]) @ T[:3, :3]))
        blocked.append(hidden_by_props(T[:3, 3], P, props))
    return np.array(in_view), np.array(blocked)


@dataclass
class ErrorField:
    """E (m/px) and coverage class at points, with obstacles."""

    E: np.ndarray  # (n,) metres per pixel, inf where no pair sees the point
    coverage: np.ndarray  # (n,) int, keys of COVERAGE


def error_field(rig: Rig, P, props) -> ErrorField:
    """E of the best camera pair that sees each point (Theorem 2), and its coverage class."""
    P = np.asarray(P, dtype=float)
    cams = rig_arrays(rig)
    in_view, blocked = visibility(rig, P, props)
    seen = in_view & ~blocked
    E = np.full(len(P), np.inf)
    for i, j in itertools.combinations(range(len(rig.cameras)), 2):
        Eij = point_errors(P, cams.take(i), cams.take(j))
        E = np.minimum(E, np.where(seen[i] & seen[j], Eij, np.inf))
    n_seen = seen.sum(axis=0)
    cov = np.where(n_seen >= 2, 2, np.where(n_seen == 1, 1, 0))
    cov = np.where((n_seen < 2) & (in_view & blocked).any(axis=0), 3, cov)
    return ErrorField(E, cov)


def region_mask(region, P, base_dir=None, plane=None) -> np.ndarray:
    """(n,) True where points lie in the region's boxes or mesh volume; a region given only
    as a point set counts its whole bounding box (the points are drawn on top).

    ``plane = (axis, value)``: every point lies on that plane, and a mesh volume is tested by
    its cross-section there (:func:`inside_section`: exact and much faster than
    ``trimesh.contains``, which casts rays through the whole mesh)."""
    P = np.asarray(P, dtype=float)
    boxes = region.all_boxes()
    if not boxes and region.mesh is None:
        return np.ones(len(P), dtype=bool)
    m = np.zeros(len(P), dtype=bool)
    for b in boxes:
        m |= np.all((P >= b.lo - 1e-9) & (P <= b.hi + 1e-9), axis=1)
    if region.mesh is not None:
        from scenes.room import load_mesh

        mesh = load_mesh(Path(base_dir or ".") / region.mesh)
        m |= mesh.contains(P) if plane is None else inside_section(mesh, *plane, P)
    return m


def inside_section(mesh, axis: int, value: float, P) -> np.ndarray:
    """(n,) True where points of the plane ``P[:, axis] = value`` lie inside the closed mesh:
    the even-odd rule against the segments of the mesh's cross-section (a ray along the
    plane's first in-plane axis crosses the outline an odd number of times). A plane on a
    face of the mesh (e.g. a box's floor) is nudged inside by 1e-9 of the mesh's size."""
    import trimesh

    P = np.asarray(P, dtype=float)
    lo, hi = mesh.bounds
    c = 0.5 * (lo[axis] + hi[axis])
    nudge = 1e-9 * max(float(np.ptp(mesh.bounds, axis=0).max()), 1.0)
    v = value + (nudge if value < c else -nudge if value > c else 0.0)
    normal = np.eye(3)[axis]
    seg = trimesh.intersections.mesh_plane(mesh, normal, normal * v)
    inside = np.zeros(len(P), dtype=bool)
    if len(seg) == 0:
        return inside
    iu, iv = (k for k in range(3) if k != axis)
    au, av = seg[:, 0, iu], seg[:, 0, iv]
    bu, bv = seg[:, 1, iu], seg[:, 1, iv]
    rows = max(1, 4_000_000 // len(seg))
    for s in range(0, len(P), rows):
        x, y = P[s : s + rows, iu, None], P[s : s + rows, iv, None]
        straddle = (av > y) != (bv > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            ux = au + (y - av) / (bv - av) * (bu - au)
        inside[s : s + rows] = (straddle & (ux > x)).sum(axis=1) % 2 == 1
    return inside


def coverage_fractions(cov: np.ndarray) -> dict:
    n = max(1, len(cov))
    return {
        "both": float(np.sum(cov == 2) / n),
        "one": float(np.sum(cov == 1) / n),
        "none": float(np.sum(cov == 0) / n),
        "hidden_by_obstacles": float(np.sum(cov == 3) / n),
    }


def _e_stats(E_m, P) -> dict:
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

    def worst_uv(self):
        w = self.stats.get("worst_point_m")
        return None if w is None else (w[self.axes[0]], w[self.axes[1]])


def _slice(scene: Scene, props, key, title, axes, fixed, lo, hi) -> Slice:
    """E and coverage on the plane ``fixed = (axis, value)`` over the region's bounds;
    ``title`` is formatted with the plane's value. A plane that misses the region (the
    bounding planes of a curved mesh touch it in a point) moves inside, 2 to 20 % of the
    region's extent, until it cuts it."""
    k, value = fixed
    mid = 0.5 * (lo[k] + hi[k])
    for frac in (0.0, 0.02, 0.05, 0.1, 0.2):
        plane = (k, float(value + frac * (hi[k] - lo[k]) * np.sign(mid - value)))
        s = _slice_at(scene, props, key, title.format(plane[1]), axes, plane, lo, hi)
        if s.stats["points"] > 0:
            break
    s.stats["moved_inside_m"] = abs(plane[1] - value)
    return s


def _slice_at(scene: Scene, props, key, title, axes, fixed, lo, hi) -> Slice:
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
    inside = region_mask(scene.room.measurement, P, scene.base_dir, plane=fixed)
    fld = error_field(scene.rig, P, props)
    E_cm = np.where(inside & np.isfinite(fld.E), 100.0 * fld.E, np.nan).reshape(U.shape)
    cov = np.where(inside, fld.coverage, -1).reshape(U.shape)
    stats = _e_stats(np.where(inside, fld.E, np.inf), P)
    stats["points"] = int(inside.sum())
    stats["plane"] = {"axis": "xyz"[fixed[0]], "value_m": float(fixed[1])}
    stats["coverage"] = coverage_fractions(fld.coverage[inside])
    return Slice(key, title, axes, fixed, u, v, E_cm, cov, stats)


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


def e_slices(scene: Scene, props) -> list[Slice]:
    """Horizontal slices at the floor, the cameras' height and the top of the measurement
    region, and its near face."""
    lo, hi = region_bounds(scene.room.measurement, scene.base_dir)
    cz = float(np.mean([c.position[2] for c in scene.rig.cameras]))
    cz = float(np.clip(cz, lo[2], hi[2]))
    out = [
        _slice(
            scene,
            props,
            "floor",
            "floor of the region, Z = {:.2f} m",
            (0, 1),
            (2, float(lo[2])),
            lo,
            hi,
        ),
        _slice(
            scene,
            props,
            "camera_height",
            "camera height, Z = {:.2f} m",
            (0, 1),
            (2, cz),
            lo,
            hi,
        ),
        _slice(
            scene,
            props,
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
            props,
            "near_face",
            f"near face, {'XY'[k]} = " + "{:.2f} m",
            (other, 2),
            (k, val),
            lo,
            hi,
        )
    )
    return out


def volume_stats(scene: Scene, props, step=None) -> dict:
    """E and coverage over the measurement region's samples (the design's own spacing)."""
    step = step or scene.room.measurement.step or DEFAULT_MEASUREMENT_STEP
    P = scene.room.measurement.samples(step, scene.base_dir)
    fld = error_field(scene.rig, P, props)
    st = _e_stats(fld.E, P)
    st["step_m"] = float(step)
    st["coverage"] = coverage_fractions(fld.coverage)
    return st


# ------------------------------------------------------------------ the spec sheet
def spec_sheet(entry, sensor_mm: float | None = None) -> dict:
    """What to order for one camera: the mirror in mm, the lens, and where to mount it.

    Mirror (camera frame, paper Fig. 3): vertex at ``z = c - a``, rim at ``mirror_z(rim)``;
    depth = vertex minus rim height; the pinhole (lens centre) sits at the outer focus
    ``z = 2c``, so pinhole-to-vertex = ``c + a``. Lens focal length for a sensor ``S`` mm wide
    across the image: the rim fills the image's inscribed circle, ``f = (S/2) / tan tau_max``.
    """
    from scenes.camera import OmniCamera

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
        "lens_focal_mm": None if sensor_mm is None else (sensor_mm / 2.0) / math.tan(cam.tau_max),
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
    from optimize.design import coverage_3d, design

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


# ------------------------------------------------------------------ figures (matplotlib)
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path) -> str:
    """PNG of a matplotlib figure, written checked and fsynced; returns the file name."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=fig.dpi, metadata={"Software": None}, bbox_inches="tight")
    _plt().close(fig)
    write_bytes(path, buf.getvalue())
    return Path(path).name


def _nice_length(extent: float) -> float:
    """1, 2 or 5 times a power of ten, about a fifth of ``extent``."""
    raw = max(extent / 5.0, 1e-6)
    p = 10 ** math.floor(math.log10(raw))
    return min((m * p for m in (1, 2, 5, 10)), key=lambda x: abs(x - raw))


def _scale_bar(ax, extent):
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    L = _nice_length(extent)
    label = f"{L:g} m" if L >= 1 else f"{100 * L:g} cm"
    ax.add_artist(
        AnchoredSizeBar(
            ax.transData,
            L,
            label,
            "lower left",
            pad=0.4,
            sep=3,
            frameon=False,
            size_vertical=extent / 250,
            bbox_to_anchor=(1.02, 0.0),
            bbox_transform=ax.transAxes,
            borderpad=0.0,
        )
    )


def _hull2(pts2):
    from scipy.spatial import ConvexHull, QhullError

    pts2 = np.asarray(pts2, dtype=float)
    try:
        return pts2[ConvexHull(pts2).vertices]
    except (QhullError, ValueError):
        return pts2


def cone_points(entry, length: float, n: int = 96) -> np.ndarray:
    """(n, 3) ends of the generatrices of a camera's view cone (phi_max), world metres."""
    R = entry.cam2world()[:3, :3]
    pm = entry.camera().phi_max
    psi = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    d = np.stack([np.sin(pm) * np.cos(psi), np.sin(pm) * np.sin(psi), np.full(n, np.cos(pm))], 1)
    return np.asarray(entry.position) + length * d @ R.T


CAMERA_COLOURS = ("#d62728", "#1f77b4", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2")


def _draw_region(ax, region, base_dir, axes, colour, label, fill_alpha):
    from matplotlib.patches import Polygon, Rectangle

    first = True
    for b in region.all_boxes():
        lo, hi = b.lo[list(axes)], b.hi[list(axes)]
        ax.add_patch(
            Rectangle(
                lo,
                *(np.maximum(hi - lo, 1e-3)),
                facecolor=colour,
                alpha=fill_alpha,
                edgecolor=colour,
                lw=1.5,
                label=label if first else None,
            )
        )
        first = False
    if region.points is not None:
        P = region._points(Path(base_dir or "."))
        ax.scatter(P[:, axes[0]], P[:, axes[1]], s=4, color=colour, label=label if first else None)
        first = False
    if region.mesh is not None:
        from scenes.room import load_mesh

        V = load_mesh(Path(base_dir or ".") / region.mesh).vertices[:, list(axes)]
        ax.add_patch(
            Polygon(
                _hull2(V),
                closed=True,
                facecolor=colour,
                alpha=fill_alpha,
                edgecolor=colour,
                lw=1.5,
                ls="--",
                label=(label + " (mesh outline)") if first else None,
            )
        )


def fig_projection(scene: Scene, props, axes, title, worst=None, path=None) -> str:
    """Plan (axes (0, 1)) or elevation ((0, 2)) of the room to scale, metres."""
    from matplotlib.patches import Polygon

    plt = _plt()
    lo, hi = scene.shell_lo, scene.shell_hi
    w, h = hi[axes[0]] - lo[axes[0]], hi[axes[1]] - lo[axes[1]]
    fig, ax = plt.subplots(figsize=(9.0, max(2.6, 9.0 * h / w * 0.9 + 1.2)), dpi=100)
    ax.add_patch(
        Polygon(
            [
                [lo[axes[0]], lo[axes[1]]],
                [hi[axes[0]], lo[axes[1]]],
                [hi[axes[0]], hi[axes[1]]],
                [lo[axes[0]], hi[axes[1]]],
            ],
            closed=True,
            fill=False,
            edgecolor="0.3",
            lw=2,
            label="room shell",
        )
    )
    _draw_region(
        ax, scene.room.measurement, scene.base_dir, axes, "#2b83ba", "measurement region", 0.18
    )
    _draw_region(
        ax, scene.room.placement, scene.base_dir, axes, "#abdda4", "placement region", 0.45
    )
    for k, mesh in enumerate(props):
        ax.add_patch(
            Polygon(
                _hull2(mesh.vertices[:, list(axes)]),
                closed=True,
                facecolor="0.35",
                alpha=0.7,
                edgecolor="k",
                hatch="//",
                label="obstacle" if k == 0 else None,
            )
        )
    reach = float(np.linalg.norm(hi - lo))
    P = np.array([c.position for c in scene.rig.cameras])
    for k, e in enumerate(scene.rig.cameras):
        col = CAMERA_COLOURS[k % len(CAMERA_COLOURS)]
        O = np.asarray(e.position)
        ends = cone_points(e, reach)
        poly = _hull2(np.vstack([O[None], ends])[:, list(axes)])
        ax.add_patch(
            Polygon(
                poly,
                closed=True,
                facecolor=col,
                alpha=0.05,
                edgecolor=col,
                lw=0.8,
                ls=":",
                label=f"{e.name}: view cone, phi_max {math.degrees(e.camera().phi_max):.1f} deg",
            )
        )
        a = optical_axis(e)[list(axes)]
        ax.annotate(
            "",
            O[list(axes)] + 0.12 * reach * a,
            O[list(axes)],
            arrowprops={"arrowstyle": "->", "color": col, "lw": 2},
        )
        ax.plot(*O[list(axes)], "o", color=col, ms=7, mec="k")
        ax.annotate(
            e.name,
            O[list(axes)],
            textcoords="offset points",
            xytext=(6, -12),
            color=col,
            fontsize=9,
            weight="bold",
        )
    if len(P) >= 2:
        ax.plot(
            P[:2, axes[0]],
            P[:2, axes[1]],
            "-",
            color="k",
            lw=1.2,
            label=f"baseline {np.linalg.norm(P[1] - P[0]):.3f} m",
        )
    if worst is not None:
        ax.plot(
            worst[axes[0]],
            worst[axes[1]],
            "*",
            color="gold",
            ms=16,
            mec="k",
            clip_on=False,
            zorder=6,
            label="worst point of E (3D)",
        )
    ax.set_xlim(lo[axes[0]], hi[axes[0]])
    ax.set_ylim(lo[axes[1]], hi[axes[1]])
    ax.set_aspect("equal")
    ax.set_xlabel(f"{'XYZ'[axes[0]]} (m)")
    ax.set_ylabel(f"{'XYZ'[axes[1]]} (m)")
    ax.set_title(title)
    _scale_bar(ax, max(w, h))
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    fig.tight_layout()
    return save_figure(fig, path)


def _slice_grid(n):
    cols = 2 if n > 1 else 1
    return (n + cols - 1) // cols, cols


def _grid_figsize(slices, cols, panel_w=4.6, extra_h=0.0):
    """Figure size that fits slices drawn to scale (equal aspect) without empty bands."""
    h = []
    for r in range(0, len(slices), cols):
        row = slices[r : r + cols]
        h.append(max(panel_w * np.ptp(s.v) / max(np.ptp(s.u), 1e-9) for s in row) + 0.9)
    return (panel_w * cols + 1.4, float(np.clip(sum(h), 2.5, 14.0)) + 0.6 + extra_h)


def _slice_extent(s: Slice):
    du = (s.u[1] - s.u[0]) / 2 if len(s.u) > 1 else 0.05
    dv = (s.v[1] - s.v[0]) / 2 if len(s.v) > 1 else 0.05
    return (s.u[0] - du, s.u[-1] + du, s.v[0] - dv, s.v[-1] + dv)


def e_scale(slices) -> tuple[float, float]:
    """One colour scale for all slices: 0 to the largest E seen on any, cm/px."""
    mx = [s.stats["max_cm_per_px"] for s in slices if "max_cm_per_px" in s.stats]
    return 0.0, (max(mx) if mx else 1.0)


def fig_emaps(slices, path) -> str:
    plt = _plt()
    rows, cols = _slice_grid(len(slices))
    size = _grid_figsize(slices, cols)
    fig, axs = plt.subplots(rows, cols, figsize=size, dpi=100, squeeze=False)
    vmin, vmax = e_scale(slices)
    im = None
    for ax, s in zip(axs.ravel(), slices, strict=False):
        im = ax.imshow(
            s.E_cm,
            origin="lower",
            extent=_slice_extent(s),
            cmap="viridis",
            vmin=vmin,
            vmax=vmax,
            interpolation="nearest",
        )
        w = s.worst_uv()
        if w is not None:
            ax.plot(*w, "*", color="red", ms=14, mec="w", clip_on=False, zorder=5)
            ax.annotate(
                f"{s.stats['max_cm_per_px']:.2f}",
                w,
                textcoords="offset points",
                xytext=(6, 4),
                color="red",
                fontsize=8,
                weight="bold",
            )
        ax.set_title(s.title, fontsize=10)
        ax.set_xlabel(f"{'XYZ'[s.axes[0]]} (m)")
        ax.set_ylabel(f"{'XYZ'[s.axes[1]]} (m)")
        ax.set_aspect("equal")
    for ax in axs.ravel()[len(slices) :]:
        ax.axis("off")
    fig.suptitle("E(P): cm of 3D error per pixel of detection error (red star: worst point)")
    fig.tight_layout(rect=(0, 0, 0.9, 1))
    cax = fig.add_axes((0.91, 0.12, 0.015, 0.74))
    cb = fig.colorbar(im, cax=cax)
    cb.set_label("E (cm/px)")
    return save_figure(fig, path)


def fig_coverage(slices, path) -> str:
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    plt = _plt()
    rows, cols = _slice_grid(len(slices))
    size = _grid_figsize(slices, cols, extra_h=0.4)
    fig, axs = plt.subplots(rows, cols, figsize=size, dpi=100, squeeze=False)
    cmap = ListedColormap([COVERAGE[k][1] for k in sorted(COVERAGE)])
    for ax, s in zip(axs.ravel(), slices, strict=False):
        c = np.ma.masked_less(s.coverage.astype(float), 0)
        ax.imshow(
            c,
            origin="lower",
            extent=_slice_extent(s),
            cmap=cmap,
            vmin=-0.5,
            vmax=3.5,
            interpolation="nearest",
        )
        f = s.stats["coverage"]
        ax.set_title(f"{s.title}\nboth {100 * f['both']:.1f}%", fontsize=9)
        ax.set_xlabel(f"{'XYZ'[s.axes[0]]} (m)")
        ax.set_ylabel(f"{'XYZ'[s.axes[1]]} (m)")
        ax.set_aspect("equal")
    for ax in axs.ravel()[len(slices) :]:
        ax.axis("off")
    handles = [Patch(color=COVERAGE[k][1], label=COVERAGE[k][0]) for k in sorted(COVERAGE)]
    fig.legend(handles=handles, loc="lower center", ncol=4, frameon=False)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    return save_figure(fig, path)


def fig_methods(scene: Scene, rows, path) -> str:
    """Plan view with every method's cameras, to compare where they mount them."""
    plt = _plt()
    lo, hi = scene.shell_lo, scene.shell_hi
    w, h = hi[0] - lo[0], hi[1] - lo[1]
    fig, ax = plt.subplots(figsize=(9.0, max(2.6, 9.0 * h / w * 0.9 + 1.2)), dpi=100)
    _draw_region(
        ax, scene.room.measurement, scene.base_dir, (0, 1), "#2b83ba", "measurement region", 0.15
    )
    _draw_region(
        ax, scene.room.placement, scene.base_dir, (0, 1), "#abdda4", "placement region", 0.45
    )
    markers = "os^Dvp<>"
    for k, r in enumerate(rows):
        if "positions_m" not in r:
            continue
        P = np.array(r["positions_m"])
        lab = r["method"] if r["criterion"] == "E" else f"{r['method']} ({r['criterion']})"
        ax.plot(P[:, 0], P[:, 1], markers[k % len(markers)], ms=8, mec="k", alpha=0.85, label=lab)
        for p, a in zip(P, r["axes"], strict=True):
            ax.annotate(
                "",
                p[:2] + 0.06 * w * np.asarray(a)[:2],
                p[:2],
                arrowprops={"arrowstyle": "->", "lw": 1},
            )
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.set_title("cameras chosen by each method (plan)")
    _scale_bar(ax, max(w, h))
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    fig.tight_layout()
    return save_figure(fig, path)


# ------------------------------------------------------------------ what each camera sees
def corner_boards(scene: Scene, rows: int = 4, cols: int = 5, square_px: float = 12.0):
    """A board at each corner of the measurement region's bounds (pulled inside by its own
    size), facing the camera nearest to it, world-Z up, with corners ``square_px`` apart in
    that camera (:func:`render.labels.square_for`, the tighter direction), at most
    40 % of the region's smallest side wide: markers of the region, not walls."""
    from types import SimpleNamespace

    from render.labels import square_for
    from scenes.room import Box
    from scenes.targets import Checkerboard

    lo, hi = region_bounds(scene.room.measurement, scene.base_dir)
    cams = scene.rig.cameras
    centre = 0.5 * (lo + hi)
    ext = hi - lo
    # a board spans at most 40 % of the region's smallest side
    cap = 0.4 * float(np.min(ext[ext > 1e-9], initial=1.0)) / (cols + 3)
    boards, seen = [], set()
    for k, corner in enumerate(Box(min=tuple(lo), max=tuple(hi)).corners()):
        key = tuple(np.round(corner, 6))
        if key in seen:
            continue
        seen.add(key)
        # sized for and facing the camera nearest to it: a marker, not a calibration target,
        # so it does not wall off a camera it stands close to
        near = cams[int(np.argmin([np.linalg.norm(corner - np.asarray(e.position)) for e in cams]))]
        facing = np.asarray(near.position, dtype=float) - corner
        facing[2] = 0.0 if np.linalg.norm(facing[:2]) > 1e-9 else facing[2]
        sq = square_for(
            SimpleNamespace(cameras=[near]), corner, square_px, normal=facing, rows=rows, cols=cols
        )
        sq = max(min(sq, cap), 1e-3)
        half = 0.5 * (max(rows, cols) + 3) * sq
        inset = np.minimum(half, 0.5 * (hi - lo))
        c = corner + np.sign(centre - corner) * inset
        n = np.asarray(near.position, dtype=float) - c
        n[2] = 0.0 if np.linalg.norm(n[:2]) > 1e-9 else n[2]
        if np.linalg.norm(n) < 1e-9:
            continue
        boards.append(
            Checkerboard(
                f"corner{k}",
                rows,
                cols,
                sq,
                tuple(float(x) for x in c),
                tuple(float(x) for x in n / np.linalg.norm(n)),
                (0.0, 0.0, 1.0),
            )
        )
    return boards


def room_scene_shapes(scene: Scene, props) -> dict:
    """The room shell with a 1 m grid on every face (self-lit, faces of distinct brightness
    so the room's corners read) and the obstacles, as Mitsuba shapes in world metres."""
    from scenes.mitsuba import WALL
    from scenes.world import FACES, grid, prop_shapes, room_shell

    tex = {}
    for name in FACES:
        g = 1.25 * WALL[name[-2], -1 if name[-1] == "-" else 1]
        tex[name] = grid(background=(g, g, g), line=(0.08, 0.08, 0.08))
    shapes = room_shell(scene.shell_lo, scene.shell_hi, tex, tile_m=1.0, lighting="emitter")
    shapes.update(prop_shapes(props, lighting="emitter"))
    return shapes


def display_8bit(img: np.ndarray) -> np.ndarray:
    """Linear radiance -> 8-bit for the eye (display gamma)."""
    return np.clip(np.rint(255.0 * np.clip(img, 0, 1) ** DISPLAY_GAMMA), 0, 255).astype(np.uint8)


def panorama_maps(entry, width: int = PANORAMA_WIDTH, el_max_deg: float = PANORAMA_ELEVATION_DEG):
    """Remap tables of a cylindrical panorama around world up, through the camera model.

    Column ``i`` is azimuth ``theta`` (about world Z, 0 along +Y, increasing toward +X),
    centred on the camera's axis; row ``j`` is height ``h = tan(elevation)`` on a unit
    cylinder, top row highest. Each pixel's ray is projected by the camera model
    (``camera.project``) into the omni-image.

    Returns
    -------
    map_u, map_v : (H, W) float32 pixel coordinates in the omni-image (-1 outside its view)
    theta_deg, el_deg : (W,), (H,) azimuth and elevation of columns and rows, degrees
    """
    cam = entry.camera()
    T = entry.cam2world()
    R, a = T[:3, :3], T[:3, 2]
    t0 = math.atan2(a[0], a[1])
    theta = t0 + np.linspace(-np.pi, np.pi, width, endpoint=False)
    hmax = math.tan(math.radians(el_max_deg))
    n_rows = max(2, round(width * 2 * hmax / (2 * np.pi)))
    h = np.linspace(hmax, -hmax, n_rows)
    TH, HH = np.meshgrid(theta, h)
    d = np.stack([np.sin(TH), np.cos(TH), HH], -1).reshape(-1, 3)
    uv, ok = cam.project(d @ R)  # world -> camera: R^T d, as rows d @ R
    uv = np.where(ok[:, None], uv, -1.0).astype(np.float32)
    shape = TH.shape
    return (
        uv[:, 0].reshape(shape),
        uv[:, 1].reshape(shape),
        np.degrees(theta),
        np.degrees(np.arctan(h)),
    )


def panorama(img: np.ndarray, entry, width: int = PANORAMA_WIDTH):
    """Cylindrical panorama of an omni-image (cv2.remap through the camera model), cropped
    to the rows and columns the mirror sees; returns (image, azimuth range, elevation range)."""
    import cv2

    mu, mv, th, el = panorama_maps(entry, width)
    pano = cv2.remap(img, mu, mv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    valid = mu >= 0
    cols = np.nonzero(valid.any(axis=0))[0]
    rows = np.nonzero(valid.any(axis=1))[0]
    if len(cols) == 0:
        return pano, (float(th[0]), float(th[-1])), (float(el[0]), float(el[-1]))
    pano = pano[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
    return (
        np.ascontiguousarray(pano),
        (float(th[cols[0]]), float(th[cols[-1]])),
        (float(el[rows[-1]]), float(el[rows[0]])),
    )


def render_views(scene: Scene, props, out: Path, spp: int, seed: int) -> dict:
    """Each camera's omni-image of the room (Mitsuba, analytic sensor) and its panorama."""
    from render.engine import render_camera
    from render.variants import choose_variant

    variant = choose_variant(None, "analytic")
    boards = corner_boards(scene)
    shapes = room_scene_shapes(scene, props)
    views = {}
    for e in scene.rig.cameras:
        r = render_camera(e, boards, mode="analytic", spp=spp, seed=seed, extra_shapes=shapes)
        img8 = display_8bit(r.image)
        write_png(out / f"{e.name}_omni.png", img8)
        pano, az, el = panorama(img8, e)
        write_png(out / f"{e.name}_panorama.png", pano)
        views[e.name] = {
            "omni": f"{e.name}_omni.png",
            "panorama": f"{e.name}_panorama.png",
            "panorama_azimuth_deg": [az[0], az[1]],
            "panorama_elevation_deg": [el[0], el[1]],
            "render_seconds": r.seconds,
        }
    return {
        "variant": variant,
        "spp": spp,
        "seed": seed,
        "boards": [b.to_dict() for b in boards],
        "cameras": views,
    }


# ------------------------------------------------------------------ interactive (plotly)
_BOX_FACES = np.array(
    [
        [0, 1, 3],
        [0, 3, 2],
        [4, 6, 7],
        [4, 7, 5],
        [0, 4, 5],
        [0, 5, 1],
        [2, 3, 7],
        [2, 7, 6],
        [0, 2, 6],
        [0, 6, 4],
        [1, 5, 7],
        [1, 7, 3],
    ]
)


def _mesh3d(V, F, colour, name, opacity, legend=True):
    import plotly.graph_objects as go

    V = np.asarray(V, dtype=float)
    F = np.asarray(F, dtype=int)
    return go.Mesh3d(
        x=V[:, 0],
        y=V[:, 1],
        z=V[:, 2],
        i=F[:, 0],
        j=F[:, 1],
        k=F[:, 2],
        color=colour,
        opacity=opacity,
        name=name,
        showlegend=legend,
        legendgroup=name,
        hoverinfo="name",
        flatshading=True,
    )


def _box_mesh(box, colour, name, opacity, legend=True):
    from scenes.room import Box

    b = box if hasattr(box, "corners") else Box(min=tuple(box[0]), max=tuple(box[1]))
    return _mesh3d(b.corners(), _BOX_FACES, colour, name, opacity, legend)


def _region_traces(region, base_dir, colour, name, opacity) -> list:
    import plotly.graph_objects as go

    out = []
    for k, b in enumerate(region.all_boxes()):
        out.append(_box_mesh(b, colour, name, opacity, legend=k == 0))
    if region.points is not None:
        P = region._points(Path(base_dir or "."))
        out.append(
            go.Scatter3d(
                x=P[:, 0],
                y=P[:, 1],
                z=P[:, 2],
                mode="markers",
                name=name + " (points)",
                marker={"size": 3, "color": colour},
            )
        )
    if region.mesh is not None:
        from scenes.room import load_mesh

        m = load_mesh(Path(base_dir or ".") / region.mesh)
        out.append(_mesh3d(m.vertices, m.faces, colour, name + " (mesh)", opacity))
    return out


def _cone_trace(entry, length, colour):
    ends = cone_points(entry, length, 48)
    V = np.vstack([np.asarray(entry.position)[None], ends])
    n = len(ends)
    F = np.stack([np.zeros(n, int), 1 + np.arange(n), 1 + (np.arange(n) + 1) % n], 1)
    phi = math.degrees(entry.camera().phi_max)
    return _mesh3d(V, F, colour, f"{entry.name} view cone (phi_max {phi:.1f} deg)", 0.08)


def figure_3d(scene: Scene, props, worst=None):
    """The room, regions, obstacles, cameras with axes and view cones, the baseline."""
    import plotly.graph_objects as go

    lo, hi = scene.shell_lo, scene.shell_hi
    from scenes.room import Box

    C = Box(min=tuple(lo), max=tuple(hi)).corners()  # corner i: bits (x, y, z) of i
    edges = [
        (0, 1),
        (2, 3),
        (4, 5),
        (6, 7),
        (0, 2),
        (1, 3),
        (4, 6),
        (5, 7),
        (0, 4),
        (1, 5),
        (2, 6),
        (3, 7),
    ]
    ex, ey, ez = [], [], []
    for i, j in edges:
        for arr, k in ((ex, 0), (ey, 1), (ez, 2)):
            arr += [C[i, k], C[j, k], None]
    traces = [
        go.Scatter3d(
            x=ex,
            y=ey,
            z=ez,
            mode="lines",
            name="room shell",
            line={"color": "#555", "width": 2},
            hoverinfo="skip",
        )
    ]
    traces += _region_traces(
        scene.room.measurement, scene.base_dir, "#2b83ba", "measurement region", 0.15
    )
    traces += _region_traces(
        scene.room.placement, scene.base_dir, "#66bd63", "placement region", 0.5
    )
    for k, p in enumerate(props):
        traces.append(_mesh3d(p.vertices, p.faces, "#8c6d46", "obstacle", 0.85, legend=k == 0))
    reach = 0.15 * float(np.linalg.norm(hi - lo))
    P = np.array([c.position for c in scene.rig.cameras])
    for k, e in enumerate(scene.rig.cameras):
        col = CAMERA_COLOURS[k % len(CAMERA_COLOURS)]
        O, a = np.asarray(e.position), optical_axis(e)
        traces.append(_cone_trace(e, reach, col))
        tip = O + 0.4 * reach * a
        traces.append(
            go.Scatter3d(
                x=[O[0], tip[0]],
                y=[O[1], tip[1]],
                z=[O[2], tip[2]],
                mode="lines+markers+text",
                text=[e.name, ""],
                textposition="top center",
                name=f"{e.name}: position and axis",
                line={"color": col, "width": 6},
                marker={"size": [6, 2], "color": col},
                hovertext=[f"{e.name} at ({O[0]:.3f}, {O[1]:.3f}, {O[2]:.3f}) m", "axis"],
                hoverinfo="text",
            )
        )
    if len(P) >= 2:
        traces.append(
            go.Scatter3d(
                x=P[:2, 0],
                y=P[:2, 1],
                z=P[:2, 2],
                mode="lines",
                line={"color": "black", "width": 4},
                name=f"baseline {np.linalg.norm(P[1] - P[0]):.3f} m",
                hoverinfo="name",
            )
        )
    if worst is not None:
        traces.append(
            go.Scatter3d(
                x=[worst[0]],
                y=[worst[1]],
                z=[worst[2]],
                mode="markers",
                name="worst point of E",
                marker={
                    "size": 7,
                    "color": "gold",
                    "symbol": "diamond",
                    "line": {"color": "black", "width": 1},
                },
            )
        )
    fig = go.Figure(traces)
    fig.update_layout(
        scene={
            "aspectmode": "data",
            "xaxis_title": "X (m)",
            "yaxis_title": "Y (m)",
            "zaxis_title": "Z (m)",
            "camera": {"eye": {"x": -0.6, "y": -1.9, "z": 0.9}},
        },
        margin={"l": 0, "r": 0, "t": 10, "b": 0},
        height=620,
        legend={"x": 0.0, "y": 1.0},
    )
    return fig


def figure_emaps(slices):
    """E slices as heatmaps with hover values (cm/px), one colour scale."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    rows, cols = _slice_grid(len(slices))
    fig = make_subplots(
        rows=rows,
        cols=cols,
        subplot_titles=[s.title for s in slices],
        horizontal_spacing=0.07,
        vertical_spacing=0.12,
    )
    vmin, vmax = e_scale(slices)
    for k, s in enumerate(slices):
        r, c = k // cols + 1, k % cols + 1
        xu, xv = "XYZ"[s.axes[0]], "XYZ"[s.axes[1]]
        fig.add_trace(
            go.Heatmap(
                x=s.u,
                y=s.v,
                z=np.round(s.E_cm, 4),
                coloraxis="coloraxis",
                name=s.key,
                hovertemplate=f"{xu} %{{x:.2f}} m, {xv} %{{y:.2f}} m<br>E %{{z:.3f}} cm/px"
                "<extra></extra>",
            ),
            row=r,
            col=c,
        )
        w = s.worst_uv()
        if w is not None:
            fig.add_trace(
                go.Scatter(
                    x=[w[0]],
                    y=[w[1]],
                    mode="markers",
                    showlegend=False,
                    marker={
                        "symbol": "star",
                        "size": 14,
                        "color": "red",
                        "line": {"color": "white", "width": 1},
                    },
                    hovertemplate=f"worst: {s.stats['max_cm_per_px']:.3f} cm/px<extra></extra>",
                ),
                row=r,
                col=c,
            )
        fig.update_xaxes(title_text=f"{xu} (m)", row=r, col=c)
        fig.update_yaxes(title_text=f"{xv} (m)", row=r, col=c, scaleanchor=f"x{k + 1}")
    fig.update_layout(
        coloraxis={
            "colorscale": "Viridis",
            "cmin": vmin,
            "cmax": vmax,
            "colorbar": {"title": {"text": "E (cm/px)"}},
        },
        height=330 * rows + 60,
        margin={"l": 50, "r": 20, "t": 40, "b": 40},
    )
    return fig


def plotly_div(fig, div_id: str, include_js: bool) -> str:
    """The figure as an HTML fragment; a fixed div id keeps the page's bytes reproducible."""
    return fig.to_html(
        full_html=False,
        include_plotlyjs=include_js,
        div_id=div_id,
        config={"displaylogo": False, "responsive": True},
    )


# ------------------------------------------------------------------ the page
def fmt(x, digits: int = 4) -> str:
    """A number to ``digits`` significant digits (no float noise on the page)."""
    if x is None:
        return "-"
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    x = float(x)
    if not math.isfinite(x):
        return "inf" if x > 0 else ("-inf" if x < 0 else "nan")
    return f"{x:.{digits}g}"


def fmt_vec(v, decimals: int = 3) -> str:
    if v is None:
        return "-"
    return "(" + ", ".join(f"{float(x):.{decimals}f}" for x in v) + ")"


def pct(x) -> str:
    return "-" if x is None else f"{100 * float(x):.1f}%"


_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0;color:#222;
background:#fafafa}
header{background:#1f3b57;color:#fff;padding:14px 24px}
header h1{margin:0 0 4px;font-size:22px} header p{margin:2px 0;font-size:14px}
nav{background:#fff;border-bottom:1px solid #ddd;padding:6px 24px;z-index:9}
nav a{margin-right:16px;color:#1f3b57;text-decoration:none;font-size:14px}
section{padding:8px 24px 18px;border-bottom:1px solid #e4e4e4}
h2{font-size:19px;margin:14px 0 8px}
figure{display:inline-block;margin:6px 12px 6px 0;vertical-align:top}
figure img{max-width:100%;border:1px solid #ccc;background:#fff}
figcaption{font-size:12px;color:#555;max-width:900px}
table{border-collapse:collapse;font-size:13px;margin:6px 0;background:#fff}
th,td{border:1px solid #ccc;padding:3px 8px;text-align:right}
th:first-child,td:first-child{text-align:left}
thead th{background:#eef2f6}
.note{font-size:13px;color:#444;max-width:1000px}
.cam{display:flex;flex-wrap:wrap;gap:12px;align-items:flex-start}
.cam h3{width:100%;margin:8px 0 0}
figure.omni{max-width:360px}.omni img{width:360px}
figure.pano{max-width:760px}.pano img{max-width:760px}
"""


def _e(s) -> str:
    return html.escape(str(s), quote=True)


def _img(src, alt, caption, cls="") -> str:
    c = f' class="{cls}"' if cls else ""
    return (
        f'<figure{c}><img src="{_e(src)}" alt="{_e(alt)}" loading="eager">'
        f"<figcaption>{caption}</figcaption></figure>"
    )


def _table(head, rows) -> str:
    h = "".join(f"<th>{_e(x)}</th>" for x in head)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>"


SPEC_ROWS = (
    ("mirror a (mm)", "a_mm", 5),
    ("mirror b (mm)", "b_mm", 5),
    ("mirror c (mm)", "c_mm", 5),
    ("rim radius (mm)", "rim_radius_mm", 4),
    ("mirror depth, vertex to rim plane (mm)", "mirror_depth_mm", 4),
    ("pinhole (lens centre) to mirror vertex (mm)", "pinhole_to_vertex_mm", 5),
    ("eccentricity eps", "eccentricity", 5),
    ("phi_max (deg)", "phi_max_deg", 4),
    ("omni viewing angle 2 phi_max (deg)", "omni_view_deg", 4),
    ("pinhole FOV 2 tau_max (deg)", "pinhole_fov_deg", 4),
    ("image size (px)", "image_size_px", 4),
    ("focal length (px)", "focal_px", 5),
)


def page_html(data: dict, fragments: dict) -> str:
    """index.html from preview.json's numbers and the plotly fragments."""
    rig, sheets = data["rig"], data["spec_sheet"]
    v3 = data["e_3d"]
    crit = rig.get("criterion") or {}
    nav = "".join(f'<a href="#{sid}">{_e(t)}</a>' for sid, t in SECTIONS)
    head = (
        f"<header><h1>omnistereo design preview: {_e(data['title'])}</h1>"
        f"<p>source <code>{_e(data['source'])}</code>; rig from "
        f"<b>{_e(rig.get('method') or 'a rig file')}</b>"
        + (
            f", {_e(crit.get('name'))} = {fmt(crit.get('value'))} {_e(crit.get('unit', ''))}"
            f" ({_e(crit.get('over', ''))})"
            if crit
            else ""
        )
        + "</p>"
        f"<p>over the measurement region ({v3.get('points', 0)} samples every "
        f"{fmt(v3.get('step_m'))} m): worst E {fmt(v3.get('max_cm_per_px'))} cm/px, "
        f"mean {fmt(v3.get('mean_cm_per_px'))} cm/px; seen by both cameras "
        f"{pct(v3['coverage']['both'])}</p>"
        + (
            "<p><b>No room given:</b> the measurement region is assumed (a box ahead of the "
            "rig); pass <code>--room ROOM.toml</code> for the real one.</p>"
            if data["room_assumed"]
            else ""
        )
        + f"</header><nav>{nav}</nav>"
    )
    figs = data["figures"]
    sec = {}
    sec["plan"] = _img(
        figs["plan"],
        "plan view of the room",
        "Plan (top view, X-Y), to scale. Blue: "
        "measurement region; green: placement region; hatched: obstacles; each camera "
        "with its optical axis (arrow) and the cone of its mirror's view (phi_max, dotted)"
        "; black line: the baseline; gold star: the worst point of E in 3D.",
    ) + _img(
        figs["elevation"],
        "elevation of the room",
        "Elevation (front view, X-Z), to scale, same symbols.",
    )
    srows = [
        [
            _e(s["title"]),
            fmt(s.get("min_cm_per_px")),
            fmt(s.get("mean_cm_per_px")),
            fmt(s.get("max_cm_per_px")),
            fmt_vec(s["worst_point_m"], 2) if "worst_point_m" in s else "-",
            pct(s["coverage"]["both"]),
        ]
        for s in data["e_maps"].values()
    ]
    srows.append(
        [
            "whole region (3D samples)",
            fmt(v3.get("min_cm_per_px")),
            fmt(v3.get("mean_cm_per_px")),
            fmt(v3.get("max_cm_per_px")),
            fmt_vec(v3["worst_point_m"], 2) if "worst_point_m" in v3 else "-",
            pct(v3["coverage"]["both"]),
        ]
    )
    sec["emaps"] = (
        '<p class="note">E(P) of Theorem 2: centimetres of 3D error per pixel of corner-'
        "detection error, for the best camera pair that sees the point past the obstacles. "
        "One colour scale for all slices; blank: outside the region or not seen by two "
        "cameras.</p>"
        + _img(
            figs["emaps"],
            "E maps",
            "Slices at the floor, the cameras' height and the top "
            "of the measurement region, and its face nearest the cameras; red star: each "
            "slice's worst point.",
        )
        + _table(
            [
                "slice",
                "min (cm/px)",
                "mean (cm/px)",
                "max (cm/px)",
                "worst point (m)",
                "seen by both",
            ],
            srows,
        )
        + '<p class="note">Hover for values:</p>'
        + fragments["emaps"]
    )
    crow = [
        [_e(s["title"])]
        + [pct(s["coverage"][k]) for k in ("both", "one", "none", "hidden_by_obstacles")]
        for s in data["e_maps"].values()
    ]
    crow.append(
        ["whole region (3D samples)"]
        + [pct(v3["coverage"][k]) for k in ("both", "one", "none", "hidden_by_obstacles")]
    )
    sec["coverage"] = _img(
        figs["coverage"],
        "coverage map",
        "Which cameras see each point: both (stereo), one, none, or hidden by obstacles.",
    ) + _table(["slice", "both", "one", "none", "hidden by obstacles"], crow)
    if data.get("views"):
        vw = data["views"]
        cams = []
        for name, v in vw["cameras"].items():
            az, el = v["panorama_azimuth_deg"], v["panorama_elevation_deg"]
            cams.append(
                f'<div class="cam"><h3>{_e(name)}</h3>'
                + _img(
                    v["omni"],
                    f"{name} omni-image",
                    f"{_e(name)}: the omni-image "
                    f"(Mitsuba, {vw['spp']} spp, seed {vw['seed']}): walls and floor with a "
                    "1 m grid, obstacles, boards at the measurement region's corners.",
                    "omni",
                )
                + _img(
                    v["panorama"],
                    f"{name} panorama",
                    f"Cylindrical panorama unwrapped "
                    f"through the camera model: azimuth {az[0]:.0f} to {az[1]:.0f} deg "
                    f"(0 = +Y, toward +X), elevation {el[0]:.0f} to {el[1]:.0f} deg.",
                    "pano",
                )
                + "</div>"
            )
        sec["views"] = "".join(cams)
    else:
        sec["views"] = data.get("notes", {}).get(
            "views", '<p class="note">Renders were skipped (<code>--no-render</code>).</p>'
        )
    names = list(sheets)
    rows = [["camera model"] + [_e(sheets[n]["model"]) for n in names]]
    rows += [[_e(lab)] + [fmt(sheets[n][k], d) for n in names] for lab, k, d in SPEC_ROWS]
    sensor = next(iter(sheets.values()))["sensor_mm"] if sheets else None
    rows.append(
        [
            f"lens focal length (mm) for a {fmt(sensor)} mm wide sensor"
            if sensor
            else "lens focal length (mm): give <code>--sensor-mm</code>"
        ]
        + [fmt(sheets[n]["lens_focal_mm"], 4) for n in names]
    )
    rows += [
        ["mount: effective viewpoint (inner focus) (m)"]
        + [fmt_vec(sheets[n]["viewpoint_m"], 4) for n in names],
        ["mirror vertex (m)"] + [fmt_vec(sheets[n]["mirror_vertex_m"], 4) for n in names],
        ["pinhole / lens centre (m)"] + [fmt_vec(sheets[n]["pinhole_m"], 4) for n in names],
        ["optical axis (unit, world)"] + [fmt_vec(sheets[n]["axis"], 4) for n in names],
        ["axis azimuth from +Y toward +X / elevation (deg)"]
        + [
            f"{sheets[n]['axis_azimuth_deg']:.2f} / {sheets[n]['axis_elevation_deg']:.2f}"
            for n in names
        ],
    ]
    sec["spec"] = (
        '<p class="note">Per camera: the hyperboloidal mirror (z-c)^2/a^2 - r^2/b^2 = 1, '
        "c = sqrt(a^2+b^2), eps = c/a, and the pinhole at its outer focus; world metres, Z up. "
        "The mirror's rim is seen at the pinhole's half-angle tau_max and fills the image's "
        "inscribed circle.</p>" + _table(["quantity", *names], rows)
    )
    sec["view3d"] = (
        '<p class="note">Drag to turn, scroll to zoom; click legend entries to hide them.</p>'
        + fragments["view3d"]
    )
    if data.get("methods"):
        mrows = []
        for r in data["methods"]:
            label = r["method"] + ("" if r["criterion"] == "E" else f" ({r['criterion']})")
            if "error" in r:
                mrows.append(
                    [
                        _e(label),
                        f'<span title="{_e(r["error"])}">not possible</span>',
                        "-",
                        "-",
                        "-",
                        "-",
                    ]
                )
                continue
            mrows.append(
                [
                    _e(label),
                    "<br>".join(fmt_vec(p, 3) for p in r["positions_m"]),
                    ", ".join(fmt(e, 5) for e in r["eccentricity"]),
                    f"{_e(r['criterion_name'])} = {fmt(r['criterion_value'])} "
                    f"{_e(r['criterion_unit'] or '')}",
                    fmt(None if r["E_w_3d_m_per_px"] is None else 100 * r["E_w_3d_m_per_px"]),
                    pct(r["coverage_3d"]),
                ]
            )
        step = next((r["coverage_step_m"] for r in data["methods"] if "coverage_step_m" in r), None)
        sec["methods"] = (
            _table(
                [
                    "method",
                    "camera positions (m)",
                    "eps",
                    "design criterion",
                    "E_w over the 3D region (cm/px)",
                    f"3D coverage (both views, every {fmt(step)} m)",
                ],
                mrows,
            )
            + '<p class="note">The regular methods (bisection = Alg. 1, analytic = Alg. 2) '
            "optimize E on the region's near edge at the cameras' height; search (Sec. VI) "
            "samples the whole region. E_w and coverage here are over the 3D region, without "
            "obstacles (the design's own numbers).</p>"
            + _img(figs["methods"], "methods compared", "Where each method mounts the cameras.")
        )
    else:
        sec["methods"] = data.get("notes", {}).get(
            "methods",
            '<p class="note">Methods are compared when the preview is given a room '
            "(<code>omnistereo preview ROOM.toml</code> or <code>--room</code>).</p>",
        )
    body = "".join(
        f'<section id="{sid}"><h2>{_e(title)}</h2>{sec[sid]}</section>' for sid, title in SECTIONS
    )
    foot = (
        '<footer class="note" style="padding:10px 24px">omnistereo preview; numbers in '
        "<code>preview.json</code>.</footer>"
    )
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>omnistereo preview: {_e(data['title'])}</title>"
        f'<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<style>{_CSS}</style></head><body>{head}{body}{foot}</body></html>\n"
    )


# ------------------------------------------------------------------ the whole preview
def check_request(spp: int, seed: int, sensor_mm) -> None:
    if not (isinstance(spp, int) and 1 <= spp <= MAX_SPP):
        raise InputError(f"--spp must be an integer in [1, {MAX_SPP}], got {spp!r}")
    if not (isinstance(seed, int) and 0 <= seed <= MAX_SEED):
        raise InputError(f"--seed must be an integer in [0, 2^32 - 1], got {seed!r}")
    if sensor_mm is not None and not (math.isfinite(sensor_mm) and 0 < sensor_mm <= 1000):
        raise InputError(f"--sensor-mm must be a sensor width in (0, 1000] mm, got {sensor_mm!r}")


def build_into(
    out: Path,
    scene: Scene,
    *,
    sensor_mm: float | None = None,
    criteria: bool = False,
    spp: int = 16,
    seed: int = 0,
    render: bool = True,
    methods: bool = True,
    designed: dict | None = None,
    notes: dict | None = None,
) -> dict:
    """Write the preview's files into the existing directory ``out`` (not atomic: callers
    hand in a temporary directory of :func:`scenes.outputs.atomic_dir`); return its numbers.
    ``notes``: HTML that replaces a skipped section's default note (``views``, ``methods``)."""
    out = Path(out)
    props = scene.props
    slices = e_slices(scene, props)
    vol = volume_stats(scene, props)
    worst = vol.get("worst_point_m")
    figs = {
        "plan": fig_projection(scene, props, (0, 1), "plan (top view)", worst, out / "plan.png"),
        "elevation": fig_projection(
            scene, props, (0, 2), "elevation (front view)", worst, out / "elevation.png"
        ),
        "emaps": fig_emaps(slices, out / "emaps.png"),
        "coverage": fig_coverage(slices, out / "coverage.png"),
    }
    rows = []
    if methods and not scene.room_assumed:
        rows = compare_methods(scene.room, criteria, designed)
        figs["methods"] = fig_methods(scene, rows, out / "methods.png")
    views = render_views(scene, props, out, spp, seed) if render else None
    if views:
        for name, v in views["cameras"].items():
            figs[f"{name}_omni"] = v["omni"]
            figs[f"{name}_panorama"] = v["panorama"]
    rig_d = _without_timings(scene.rig.model_dump(mode="json", exclude_none=True))
    data = {
        "title": Path(scene.source).name,
        "source": scene.source,
        "room_assumed": scene.room_assumed,
        "rig": rig_d,
        "spec_sheet": {e.name: spec_sheet(e, sensor_mm) for e in scene.rig.cameras},
        "e_maps": {s.key: {"title": s.title, **s.stats} for s in slices},
        "e_3d": vol,
        "coverage": {"3d": vol["coverage"], **{s.key: s.stats["coverage"] for s in slices}},
        "shell_m": [scene.shell_lo.tolist(), scene.shell_hi.tolist()],
        "methods": rows,
        "views": views,
        "figures": figs,
        "sections": [sid for sid, _ in SECTIONS],
        "notes": dict(notes or {}),
    }
    if views:  # timings are not part of the reproducible result
        for v in views["cameras"].values():
            v.pop("render_seconds", None)
    fragments = {
        "emaps": plotly_div(figure_emaps(slices), "emaps-plot", include_js=True),
        "view3d": plotly_div(figure_3d(scene, props, worst), "view3d-plot", include_js=False),
    }
    write_bytes(out / "index.html", page_html(data, fragments).encode())
    write_bytes(out / "preview.json", json_bytes(data))
    return data


def _without_timings(d):
    """A result without its wall-clock times (same input, same bytes)."""
    if isinstance(d, dict):
        return {k: _without_timings(v) for k, v in d.items() if "seconds" not in k}
    if isinstance(d, list):
        return [_without_timings(v) for v in d]
    return d


def load_scene(source, room_path=None, method: str = "bisection", criterion: str = "E"):
    """(Scene, {(method, criterion): rig}) from a room TOML (designed here) or a rig JSON."""
    from optimize.design import design
    from scenes.rig import load_rig
    from scenes.room import load_room

    src = Path(source)
    suf = src.suffix.lower()
    if suf not in (".toml", ".json"):
        raise InputError(f"{src}: give a room (.toml) or a rig (.json)")
    if suf == ".toml":
        if room_path is not None:
            raise InputError("--room is for a rig source; the room is the source here")
        room = load_room(src)
        rig = design(room, method, criterion)
        return Scene(rig, room, False, str(src)), {(method, criterion): rig}
    rig = load_rig(src)
    if len(rig.cameras) < 2:
        raise InputError(f"{src}: a preview needs a rig with at least two cameras")
    if room_path is not None:
        return Scene(rig, load_room(room_path), False, str(src)), {}
    return Scene(rig, assumed_room(rig), True, str(src)), {}


def write_preview(scene: Scene, out_dir, designed=None, **kw) -> dict:
    """The whole preview directory, atomically (see :func:`build_into` for ``kw``)."""
    with atomic_dir(out_dir, kind="preview") as tmp:
        return build_into(tmp, scene, designed=designed, **kw)


def preview(
    source,
    out_dir,
    *,
    room_path=None,
    method: str = "bisection",
    sensor_mm: float | None = None,
    criteria: bool = False,
    spp: int = 16,
    seed: int = 0,
    render: bool = True,
) -> dict:
    """``omnistereo preview``: validate, design (for a room), and write ``out_dir`` whole."""
    check_request(spp, seed, sensor_mm)
    check_output(out_dir, kind="preview")
    scene, designed = load_scene(source, room_path, method)
    return write_preview(
        scene,
        out_dir,
        designed,
        sensor_mm=sensor_mm,
        criteria=criteria,
        spp=spp,
        seed=seed,
        render=render,
    )

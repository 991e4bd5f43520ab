"""The room spec (TOML): where 3D data must be measured and where cameras may be mounted.

Format (metres and degrees)::

    [camera]
    perspective_fov_deg = 60     # 2 tau_max of the pinhole, in (0, 180)
    image_size = 600             # square omni-image, pixels
    # eccentricity = 1.6571      # optional: a fixed mirror (hardware mode); omitted -> designed
    # mirror_rim_radius = 0.03   # optional, metres; physical size only matters to renders

    [measurement]                # where 3D data must be measured
    box = { min = [-5.0, 0.0, 0.0], max = [5.0, 2.5, 5.0] }
    # step = 0.1                 # optional sample spacing, metres

    [placement]                  # where cameras may be mounted (a box may be flat)
    box = { min = [-5.0, -0.5, 2.5], max = [5.0, 0.0, 2.5] }

Unknown keys, ``min > max``, a region with no shape, an impossible camera: :class:`InputError`
with a one-line message naming the key.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from scenes.errors import InputError
from scenes.inputs import (  # mem_available: looked up in this module (tests patch it)
    MAX_COORD_M,
    MAX_DATA_BYTES,
    MAX_IMAGE_SIZE,
    MAX_PARTS,
    Eccentricity,
    FovDeg,
    Int,
    Num,
    RimRadius,
    Vec3,
    check_file,
    finite_within,
    mem_available,
    read_text,
    read_toml,
    validate,
)
from scenes.rig import Body

#: documented bounds of regions, checked when a file is read (before any work); the bounds
#: shared by every file (coordinates, image sides, spp, seeds) live in scenes/inputs.py
MAX_SAMPLES = 2_000_000  # samples of one region (grid points of its boxes / mesh bounds)
MIN_STEP_M = 1e-4  # sample spacing, metres
#: bytes of working memory per region sample the search may need (a conservative factor)
BYTES_PER_SAMPLE = 2048


def check_sample_count(n: float, what: str = "region", step: float | None = None) -> None:
    """Refuse a sample count above :data:`MAX_SAMPLES` or what available memory holds, with
    the estimate in the message."""
    avail = mem_available()
    limit = MAX_SAMPLES
    if avail is not None:
        limit = min(limit, avail // (2 * BYTES_PER_SAMPLE))
    if n > limit:
        at = f" at step {step:g} m" if step is not None else ""
        mem = f"; ~{n * BYTES_PER_SAMPLE / 1e9:.3g} GB of working memory" if n < 1e30 else ""
        free = f", {avail / 1e9:.1f} GB available" if avail is not None else ""
        raise InputError(
            f"{what}: about {n:.3g} samples{at} (limit {limit:,}{mem}{free}); "
            "use a larger step or a smaller region"
        )


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


def _finite(v: Vec3) -> Vec3:
    return finite_within(v, MAX_COORD_M, "coordinates", " m")


class Box(_Strict):
    """Axis-aligned box, metres; may be flat or even a segment or a point."""

    min: Vec3
    max: Vec3

    _fin_min = field_validator("min")(_finite)
    _fin_max = field_validator("max")(_finite)

    @model_validator(mode="after")
    def _ordered(self):
        bad = [k for k, (a, b) in enumerate(zip(self.min, self.max, strict=True)) if a > b]
        if bad:
            axis = "xyz"[bad[0]]
            raise ValueError(f"min > max along {axis} ({self.min[bad[0]]} > {self.max[bad[0]]})")
        return self

    @property
    def lo(self) -> np.ndarray:
        return np.asarray(self.min, dtype=float)

    @property
    def hi(self) -> np.ndarray:
        return np.asarray(self.max, dtype=float)

    def corners(self) -> np.ndarray:
        """The 8 corners (with repeats when flat), (8, 3) metres."""
        lo, hi = self.lo, self.hi
        idx = np.array([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)], dtype=bool)
        return np.where(idx, hi, lo)

    def grid_counts(self, step: float) -> list[int]:
        """Samples along x, y, z of :meth:`grid` (checked against :data:`MAX_SAMPLES`)."""
        if not (math.isfinite(step) and step > 0):
            raise InputError(f"sample step must be a finite number > 0, got {step!r}")
        ext = self.hi - self.lo
        n = [max(1, round(e / step) + 1) for e in ext]
        check_sample_count(float(np.prod([float(k) for k in n])), "box", step)
        return n

    def grid(self, step: float) -> np.ndarray:
        """Samples every ``step`` metres (ends included), (n, 3) metres."""
        axes = [
            np.linspace(a, b, k)
            for a, b, k in zip(self.lo, self.hi, self.grid_counts(step), strict=True)
        ]
        g = np.meshgrid(*axes, indexing="ij")
        return np.stack([x.ravel() for x in g], -1)


class Region(_Strict):
    """A region of the room: a box, a union of boxes, a point file or a closed mesh volume.

    Shapes may be combined (their samples are pooled). Files are relative to the room file.
    ``step`` is the spacing of samples in metres; without it a default gives about
    ``default_count`` samples (see :meth:`samples`).
    """

    box: Box | None = None
    boxes: list[Box] | None = Field(default=None, max_length=MAX_PARTS)
    points: str | None = Field(default=None, description="CSV/whitespace file of x y z rows")
    mesh: str | None = Field(default=None, description="closed mesh (STL/OBJ/PLY) volume")
    step: Num | None = Field(default=None, ge=MIN_STEP_M, description="sample spacing, metres")

    @field_validator("step")
    @classmethod
    def _finite_step(cls, v):
        if v is not None and not math.isfinite(v):
            raise ValueError("must be a finite number of metres")
        return v

    @model_validator(mode="after")
    def _not_empty(self):
        if self.box is None and not self.boxes and self.points is None and self.mesh is None:
            raise ValueError(
                "region is empty: give a box = { min = [...], max = [...] }"
                " (or boxes, points, mesh)"
            )
        return self

    def all_boxes(self) -> list[Box]:
        return ([self.box] if self.box is not None else []) + list(self.boxes or [])

    def default_step(self, count: int, base_dir=None) -> float:
        """Spacing that gives about ``count`` grid samples over the region's bounds."""
        lo, hi = self.bounds(base_dir)
        ext = np.asarray(hi) - np.asarray(lo)
        ext = ext[ext > 1e-12]
        if len(ext) == 0:
            return 1.0
        return float((np.prod(ext) / count) ** (1.0 / len(ext)))

    def bounds(self, base_dir=None) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds of all the region's shapes, metres."""
        base = Path(base_dir) if base_dir is not None else Path(".")
        lo = [b.lo for b in self.all_boxes()]
        hi = [b.hi for b in self.all_boxes()]
        if self.points is not None:
            P = self._points(base)
            lo.append(P.min(axis=0))
            hi.append(P.max(axis=0))
        if self.mesh is not None:
            b = load_mesh(base / self.mesh).bounds
            lo.append(b[0])
            hi.append(b[1])
        return np.min(lo, axis=0), np.max(hi, axis=0)

    def _points(self, base: Path) -> np.ndarray:
        path = base / self.points
        text = read_text(path, MAX_DATA_BYTES, "points")
        try:
            P = np.loadtxt(
                io.StringIO(text), delimiter="," if path.suffix == ".csv" else None, ndmin=2
            )
        except (OSError, ValueError) as err:
            raise InputError(f"{path}: cannot read points ({err})") from None
        if P.shape[1] != 3 or not np.all(np.isfinite(P)):
            raise InputError(f"{path}: points must be finite x y z rows")
        if np.abs(P).max() > MAX_COORD_M:
            raise InputError(f"{path}: points must lie within +-{MAX_COORD_M:g} m")
        check_sample_count(len(P), str(path))
        return P

    def samples(self, step: float | None, base_dir=None, default_count: int = 100) -> np.ndarray:
        """Sample points of the region, (n, 3) metres (duplicates removed).

        Boxes: a grid every ``step`` (ends included). Point file: its points as given. Mesh: the
        grid points of its bounding box every ``step`` that lie inside it (trimesh).
        """
        if step is None:
            step = self.step or self.default_step(default_count, base_dir)
        elif not (math.isfinite(step) and step >= MIN_STEP_M):
            raise InputError(f"sample step must be finite and >= {MIN_STEP_M:g} m (got {step})")
        boxes = self.all_boxes()
        if len(boxes) > 1:  # each box is bounded alone; so is their union, before any grid
            n = sum(float(np.prod([float(k) for k in b.grid_counts(step)])) for b in boxes)
            check_sample_count(n, "region", step)
        parts = [b.grid(step) for b in boxes]
        base = Path(base_dir) if base_dir is not None else Path(".")
        if self.points is not None:
            parts.append(self._points(base))
        if self.mesh is not None:
            parts.append(_mesh_samples(base / self.mesh, step))
        P = np.unique(np.round(np.vstack(parts), 9), axis=0)
        if len(P) == 0:
            raise InputError("region has no samples (mesh too small for the step?)")
        return P

    def contains(self, P, base_dir=None, plane=None) -> np.ndarray:
        """(n,) True where points lie in the region's boxes or mesh volume; a region given
        only as a point set counts its whole bounding box (the points are drawn on top).

        ``plane = (axis, value)``: every point lies on that plane, and a mesh volume is tested
        by its cross-section there (exact and much faster than ``trimesh.contains``, which
        casts rays through the whole mesh)."""
        P = np.asarray(P, dtype=float)
        boxes = self.all_boxes()
        if not boxes and self.mesh is None:
            return np.ones(len(P), dtype=bool)
        m = np.zeros(len(P), dtype=bool)
        for b in boxes:
            m |= np.all((P >= b.lo - 1e-9) & (P <= b.hi + 1e-9), axis=1)
        if self.mesh is not None:
            mesh = load_mesh(Path(base_dir or ".") / self.mesh)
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


def load_mesh(path):
    """A trimesh mesh from a file, or :class:`InputError`."""
    import trimesh

    check_file(path, MAX_DATA_BYTES, "mesh")
    try:
        mesh = trimesh.load(str(path), force="mesh")
    except Exception as err:
        raise InputError(f"{path}: cannot read mesh ({err})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise InputError(f"{path}: no triangles")
    return mesh


def _mesh_samples(path, step) -> np.ndarray:
    mesh = load_mesh(path)
    if not mesh.is_watertight:
        raise InputError(f"{path}: a mesh region must be a closed (watertight) volume")
    lo, hi = mesh.bounds
    box = validate(Box, {"min": tuple(map(float, lo)), "max": tuple(map(float, hi))}, str(path))
    g = box.grid(step)
    return g[mesh.contains(g)]


class Obstacle(_Strict):
    """Something that blocks the view: a box or a mesh (file relative to the room file)."""

    box: Box | None = None
    mesh: str | None = None

    @model_validator(mode="after")
    def _one(self):
        if (self.box is None) == (self.mesh is None):
            raise ValueError("an obstacle is a box or a mesh")
        return self


class CameraSpec(_Strict):
    perspective_fov_deg: FovDeg
    image_size: Int = Field(ge=16, le=MAX_IMAGE_SIZE)
    eccentricity: Eccentricity | None = None
    mirror_rim_radius: RimRadius | None = None
    #: the camera hardware in front of each mirror (:class:`scenes.rig.Body`): designed
    #: entries carry it and the coverage leaves out its blind cone; None: not modelled
    body: Body | None = None

    @field_validator("eccentricity", "perspective_fov_deg", "mirror_rim_radius")
    @classmethod
    def _finite_number(cls, v):
        if v is not None and not math.isfinite(v):
            raise ValueError("must be a finite number")
        return v

    @model_validator(mode="after")
    def _fixed_mirror_fits(self):
        # a fixed (hardware) mirror must be a camera at all: refuse it here, not after a search
        if self.eccentricity is not None:
            from scenes.camera import OmniCamera

            try:
                OmniCamera.from_fov(self.eccentricity, self.perspective_fov_deg, self.image_size)
            except InputError as err:
                raise ValueError(str(err)) from None
        return self


class Room(_Strict):
    camera: CameraSpec
    measurement: Region
    placement: Region
    obstacle: list[Obstacle] = Field(default_factory=list, max_length=MAX_PARTS)
    #: folder the room file was read from (relative file names in regions resolve there)
    base_dir: str | None = None

    def walls(self, margin: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
        """Box of the room's walls: the bounds of measurement and placement (every region
        shape, files relative to the room file) grown by ``margin`` metres."""
        m_lo, m_hi = self.measurement.bounds(self.base_dir)
        p_lo, p_hi = self.placement.bounds(self.base_dir)
        return np.minimum(m_lo, p_lo) - margin, np.maximum(m_hi, p_hi) + margin


def parse_room(data: dict, source: str = "room") -> Room:
    """Validate a room spec already parsed from TOML."""
    return validate(Room, data, source)


def load_room(path) -> Room:
    """Read and validate a room TOML file."""
    path = Path(path)
    data = read_toml(path)
    data.setdefault("base_dir", str(path.parent))
    return parse_room(data, str(path))


EXAMPLES = Path(__file__).parent / "examples"

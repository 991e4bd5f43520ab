"""One dataset sample as a pure function: ``make_sample(spec, index) -> {file name: bytes}``.

Sample ``i`` depends only on the resolved spec (which holds the dataset seed) and ``i``: every
random choice comes from ``numpy.random.SeedSequence([seed, i])``, split into independent
streams (rig, room, boards, clutter, lights, render seeds, sensor noise), never from worker
order or time. The files are returned as bytes so a local process pool and Ray tasks run the
same function; the caller writes them (atomically, see :mod:`omnistereo.dataset`).

The spec (TOML, see the README's "Datasets" section) is validated by :func:`parse_spec`:
every number is a value or a ``[lo, hi]`` range sampled per sample (integers inclusive).

Files of a sample (``<cam>`` = camera name):

=========================== ======================================================================
``<cam>.png``               the image (8-bit with ``png8``; ``png16`` writes ``<cam>_16.png``),
                            after the sensor model (vignetting, blur, photon and additive noise,
                            sRGB or linear), model orientation
``<cam>.exr``               float RGB after the sensor model, before quantization (``exr``)
``<cam>_depth.exr``         distance from the effective viewpoint, metres, 0 where no hit
``<cam>_position.exr``      world position of the hit, metres
``<cam>_normal.exr``        world shading normal
``<cam>_instance.png``      16-bit instance id: 0 walls/nothing, boards and props as in
                            ``labels.json``, 65535 where a pixel's samples hit different shapes
``labels.json``             the render contract's labels plus board poses, props, room, lighting,
                            sensor parameters, which cameras see each board whole
``rig.json``                the sample's rig (the rig file format)
``<cam>_opencv.yaml``       OpenCV omnidir FileStorage (K, xi, D, image size, rvec, tvec)
``camchain.yaml``           Kalibr camchain (``omni`` model, ``radtan`` zeros, ``T_cn_cnm1``)
``meta.json``               index, sample seed, spec hash, variant, versions, sha256 of every file
=========================== ======================================================================
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import platform
import struct
import tempfile
from functools import lru_cache, partial
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from scenes import world
from scenes.errors import InputError
from scenes.outputs import encode_png, json_bytes
from scenes.rig import CameraEntry, Rig, parse_rig
from scenes.room import MAX_IMAGE_SIZE, Int, Num, read_toml, validate
from scenes.targets import Checkerboard

#: bumped when the meaning of a spec or the sample layout changes (part of the spec hash)
LAYOUT_VERSION = 1
OUTPUTS = ("png8", "png16", "exr", "depth", "position", "normal", "instance")
AOV_OUTPUTS = {"depth": "depth", "position": "position", "normal": "normal"}
MAX_DATASET_SAMPLES = 10_000_000
MAX_CAMERAS = 16
MAX_BOARDS = 16
MAX_CLUTTER = 64
#: instance id of a pixel whose samples hit different shapes
MIXED_ID = 65535

Range = Num | tuple[Num, Num]
IntRange = Int | tuple[Int, Int]


def _check_range(v, what, lo=None, hi=None):
    a, b = (v, v) if not isinstance(v, tuple) else v
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ValueError(f"{what} must be finite")
    if a > b:
        raise ValueError(f"{what}: range [lo, hi] needs lo <= hi, got [{a}, {b}]")
    if lo is not None and a < lo:
        raise ValueError(f"{what} must be >= {lo}, got {a}")
    if hi is not None and b > hi:
        raise ValueError(f"{what} must be <= {hi}, got {b}")


class _S(BaseModel):
    model_config = ConfigDict(extra="forbid")


class DatasetSection(_S):
    samples: Int = Field(ge=1, le=MAX_DATASET_SAMPLES)
    seed: Int = Field(default=0, ge=0, le=2**32 - 1)
    image_size: Int = Field(default=600, ge=16, le=MAX_IMAGE_SIZE)
    spp: Int = Field(default=16, ge=1, le=4096)
    mode: Literal["analytic", "mesh"] = "analytic"
    outputs: list[Literal[OUTPUTS]] = Field(default_factory=lambda: ["png8"], min_length=1)

    @model_validator(mode="after")
    def _ok(self):
        if not ({"png8", "png16", "exr"} & set(self.outputs)):
            raise ValueError("outputs needs an image: png8, png16 or exr")
        aov = set(self.outputs) - {"png8", "png16", "exr", "instance"}  # instance: own pass
        if aov and self.mode != "analytic":
            raise ValueError(f"outputs {sorted(aov)} need mode = 'analytic'")
        if len(set(self.outputs)) != len(self.outputs):
            raise ValueError("outputs lists a format twice")
        return self


class RigSection(_S):
    file: str | None = None  # a rig JSON, relative to the spec file
    room: str | None = None  # a room TOML designed once (bisection)
    cameras: IntRange = 2
    eccentricity: Range | None = None
    phi_max_deg: Range | None = None
    fov_deg: Range = 60.0
    baseline: Range = (0.3, 1.0)
    height: Range = (1.0, 2.0)
    tilt_deg: Range = 0.0
    axis: Literal["horizontal", "down", "up"] = "horizontal"
    rim_radius: Num = Field(default=0.03, gt=0, le=1.0)

    @model_validator(mode="after")
    def _ok(self):
        if self.file is not None and self.room is not None:
            raise ValueError("give file or room, not both")
        random_keys = self.model_fields_set - {"file", "room"}
        if (self.file or self.room) and random_keys:
            raise ValueError(f"{sorted(random_keys)[0]} applies to random rigs (no file or room)")
        _check_range(self.cameras, "cameras", 2, MAX_CAMERAS)
        if self.eccentricity is not None and self.phi_max_deg is not None:
            raise ValueError("give eccentricity or phi_max_deg, not both")
        if self.eccentricity is not None:
            _check_range(self.eccentricity, "eccentricity", 1.0001, 100.0)
        _check_range(self.fov_deg, "fov_deg", 1.0, 170.0)
        fov = self.fov_deg if isinstance(self.fov_deg, tuple) else (self.fov_deg,) * 2
        if self.phi_max_deg is not None:
            _check_range(self.phi_max_deg, "phi_max_deg", 0.0, 179.0)
            pm = (
                self.phi_max_deg if isinstance(self.phi_max_deg, tuple) else (self.phi_max_deg,) * 2
            )
            if pm[0] <= fov[1] / 2 or pm[1] >= 180 - fov[1] / 2:
                raise ValueError(
                    "phi_max_deg must lie in (fov_deg/2, 180 - fov_deg/2) for every fov_deg"
                )
        _check_range(self.baseline, "baseline", 0.01, 100.0)
        _check_range(self.height, "height", 0.0, 100.0)
        _check_range(self.tilt_deg, "tilt_deg", 0.0, 90.0)
        return self


class BoardsSection(_S):
    count: IntRange = 1
    rows: IntRange = 6
    cols: IntRange = 9
    square: Range = (0.04, 0.08)
    distance: Range = (1.0, 3.0)
    tilt_deg: Range = (0.0, 40.0)
    min_cameras: Int = Field(default=2, ge=1, le=MAX_CAMERAS)
    tries: Int = Field(default=60, ge=1, le=10_000)

    @model_validator(mode="after")
    def _ok(self):
        _check_range(self.count, "boards.count", 0, MAX_BOARDS)
        _check_range(self.rows, "boards.rows", 2, 40)
        _check_range(self.cols, "boards.cols", 2, 40)
        _check_range(self.square, "boards.square", 1e-3, 10.0)
        _check_range(self.distance, "boards.distance", 0.05, 1000.0)
        _check_range(self.tilt_deg, "boards.tilt_deg", 0.0, 80.0)
        return self


class SceneSection(_S):
    size: tuple[Range, Range, Range] = ((4.0, 8.0), (4.0, 8.0), (2.5, 3.5))
    textures: list[Literal[world.TEXTURE_KINDS]] = Field(
        default_factory=lambda: ["checker", "noise", "stripes", "bricks"], min_length=1
    )
    tile_m: Range = (0.5, 2.0)
    wall_brightness: Range = (0.3, 0.7)
    clutter: IntRange = 0
    clutter_size: Range = (0.2, 0.8)
    boards: BoardsSection = Field(default_factory=BoardsSection)

    @model_validator(mode="after")
    def _ok(self):
        for k, r in zip("xyz", self.size, strict=True):
            _check_range(r, f"size {k}", 0.5, 1000.0)
        _check_range(self.tile_m, "tile_m", 0.01, 100.0)
        _check_range(self.wall_brightness, "wall_brightness", 0.0, 10.0)
        _check_range(self.clutter, "clutter", 0, MAX_CLUTTER)
        _check_range(self.clutter_size, "clutter_size", 0.01, 10.0)
        return self


class LightingSection(_S):
    mode: Literal["emitter", "path"] = "emitter"
    lights: IntRange = (1, 3)
    power: Range = (2.0, 5.0)
    max_depth: Int = Field(default=6, ge=1, le=64)

    @model_validator(mode="after")
    def _ok(self):
        _check_range(self.lights, "lights", 0, 16)
        _check_range(self.power, "power", 0.0, 1e6)
        return self


class SensorSection(_S):
    noise_sigma: Range = 0.0  # additive Gaussian, fraction of full scale
    photons: Range | None = None  # full-scale photon count (Poisson noise); None: off
    blur_sigma_px: Range = 0.0
    vignetting: Range = 0.0  # relative loss of brightness at the rim
    encoding: Literal["linear", "srgb"] = "linear"

    @model_validator(mode="after")
    def _ok(self):
        _check_range(self.noise_sigma, "noise_sigma", 0.0, 1.0)
        if self.photons is not None:
            _check_range(self.photons, "photons", 1.0, 1e9)
        _check_range(self.blur_sigma_px, "blur_sigma_px", 0.0, 50.0)
        _check_range(self.vignetting, "vignetting", 0.0, 1.0)
        return self


class Spec(_S):
    dataset: DatasetSection
    rig: RigSection = Field(default_factory=RigSection)
    scene: SceneSection = Field(default_factory=SceneSection)
    lighting: LightingSection = Field(default_factory=LightingSection)
    sensor: SensorSection = Field(default_factory=SensorSection)
    #: filled by :func:`load_spec` for ``rig.file`` / ``rig.room``: the rig every sample uses
    fixed_rig: dict | None = None
    layout_version: Int = LAYOUT_VERSION


# --- spec reading, hashing -----------------------------------------------------------------


def parse_spec(data: dict, source: str = "spec", base_dir=None) -> Spec:
    """Validate a spec dict; resolve ``rig.file`` / ``rig.room`` into ``fixed_rig``."""
    if not isinstance(data, dict) or "dataset" not in data:
        raise InputError(f"{source}: a dataset spec needs a [dataset] table")
    if "fixed_rig" in data or "layout_version" in data:
        raise InputError(f"{source}: unknown key (fixed_rig/layout_version are written, not read)")
    spec = validate(Spec, data, source)
    base = Path(base_dir) if base_dir is not None else Path(".")
    size = spec.dataset.image_size
    rig = None
    if spec.rig.file is not None:
        from scenes.rig import load_rig

        rig = load_rig(base / spec.rig.file)
    elif spec.rig.room is not None:
        from optimize.design import design
        from scenes.room import load_room

        rig = design(load_room(base / spec.rig.room), "bisection")
    if rig is not None:
        d = rig.model_dump(mode="json", exclude_none=True)
        for c in d["cameras"]:  # every sample of a dataset has the dataset's image size
            if "image_size" in c:
                c["image_size"] = size
        spec.fixed_rig = {"cameras": d["cameras"], "method": d.get("method")}
        parse_rig(spec.fixed_rig, source)
    from render.engine import check_render_request

    check_render_request(size, spec.dataset.spp, spec.dataset.seed, spec.dataset.mode)
    return spec


def load_spec(path) -> Spec:
    path = Path(path)
    return parse_spec(read_toml(path), str(path), path.parent)


def spec_dict(spec: Spec) -> dict:
    return spec.model_dump(mode="json")


def spec_hash(spec: Spec | dict) -> str:
    """sha256 of the canonical JSON of the resolved spec (the fixed rig included)."""
    d = spec_dict(spec) if isinstance(spec, Spec) else spec
    return hashlib.sha256(json.dumps(d, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


@lru_cache(maxsize=8)
def _spec_from_json(text: str) -> Spec:
    return Spec.model_validate(json.loads(text))


def versions() -> dict:
    """Versions that can change a sample's bytes (recorded in meta.json and dataset.json)."""
    return dict(_versions())


@lru_cache(maxsize=1)
def _versions() -> dict:
    # once per process: importlib.metadata took 5 ms per sample
    from importlib import metadata

    out = {"python": platform.python_version()}
    for dist in (
        "omnistereo",
        "mitsuba",
        "drjit",
        "numpy",
        "opencv-contrib-python-headless",
        "trimesh",
    ):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = None
    out["layout"] = LAYOUT_VERSION
    return out


# --- sampling helpers ----------------------------------------------------------------------


def _u(rng, r) -> float:
    if isinstance(r, (tuple, list)):
        return float(rng.uniform(r[0], r[1])) if r[1] > r[0] else float(r[0])
    return float(r)


def _i(rng, r) -> int:
    if isinstance(r, (tuple, list)):
        return int(rng.integers(r[0], r[1] + 1))
    return int(r)


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def _perp(a) -> np.ndarray:
    """A unit vector perpendicular to ``a``."""
    t = np.array([1.0, 0, 0]) if abs(a[0]) < 0.9 else np.array([0, 1.0, 0])
    return _unit(np.cross(a, t))


def _tilt(rng, a, max_deg_range) -> np.ndarray:
    """``a`` turned by an angle from ``max_deg_range`` about a random perpendicular axis."""
    ang = math.radians(_u(rng, max_deg_range))
    if ang == 0:
        return _unit(a)
    p = _perp(a)
    q = np.cross(a, p)
    psi = rng.uniform(0, 2 * np.pi)
    w = math.cos(psi) * p + math.sin(psi) * q
    return _unit(math.cos(ang) * a + math.sin(ang) * w)


def room_box(rng, spec: Spec) -> tuple[np.ndarray, np.ndarray]:
    """Room size from the spec's ranges: centred on x = y = 0, floor at z = 0."""
    s = np.array([_u(rng, r) for r in spec.scene.size])
    return np.array([-s[0] / 2, -s[1] / 2, 0.0]), np.array([s[0] / 2, s[1] / 2, s[2]])


def random_rig(rng, spec: Spec, lo, hi) -> tuple[Rig, dict]:
    """N cameras on a horizontal line at one height inside the room (a baseline that does not
    fit is shortened, and said so in the returned notes)."""
    from scenes.camera import eccentricity_for_view

    r = spec.rig
    n = _i(rng, r.cameras)
    margin = 0.3
    h = float(np.clip(_u(rng, r.height), lo[2] + margin, hi[2] - margin))
    base = _u(rng, r.baseline)
    theta = rng.uniform(0, 2 * np.pi)
    u = np.array([math.cos(theta), math.sin(theta), 0.0])
    span = np.abs(u[:2]) * base * (n - 1)
    room = (hi - lo)[:2] - 2 * margin
    fit = min(1.0, *(room[k] / span[k] for k in range(2) if span[k] > 1e-12))
    notes = {}
    if fit < 1.0:
        notes["baseline_shortened_from"] = base
        base *= fit
    half = 0.5 * np.abs(u[:2]) * base * (n - 1)
    c_lo = lo[:2] + margin + half
    c_hi = hi[:2] - margin - half
    c = np.append(rng.uniform(c_lo, np.maximum(c_hi, c_lo)), h)
    if r.axis == "horizontal":
        a0 = np.array([-u[1], u[0], 0.0])
        if np.dot(a0, -c) < 0:  # face the room's middle
            a0 = -a0
    else:
        a0 = np.array([0.0, 0.0, -1.0 if r.axis == "down" else 1.0])
    cams = []
    for k in range(n):
        fov = _u(rng, r.fov_deg)
        if r.eccentricity is not None:
            eps = _u(rng, r.eccentricity)
        else:
            pm = r.phi_max_deg if r.phi_max_deg is not None else (95.0, 110.0)
            pm = float(np.clip(_u(rng, pm), fov / 2 + 1.0, 179.0 - fov / 2))
            eps = float(eccentricity_for_view(math.radians(pm), math.radians(fov / 2)))
        pos = c + (k - (n - 1) / 2) * base * u
        axis = _tilt(rng, a0, r.tilt_deg)
        cams.append(
            CameraEntry(
                name=f"cam{k}",
                position=tuple(float(x) for x in pos),
                axis=tuple(float(x) for x in axis),
                eccentricity=eps,
                perspective_fov_deg=fov,
                image_size=spec.dataset.image_size,
                mirror_rim_radius=r.rim_radius,
            )
        )
    return Rig(method="random", cameras=cams), notes


def fixed_room_box(rng, spec: Spec, rig: Rig):
    """A room of the sampled size around a given rig (grown to hold it with a margin)."""
    P = np.array([c.position for c in rig.cameras])
    lo, hi = room_box(rng, spec)
    mid = P.mean(axis=0)
    shift = np.array([mid[0], mid[1], 0.0])
    lo, hi = lo + shift, hi + shift
    lo = np.minimum(lo, P.min(axis=0) - 0.5)
    hi = np.maximum(hi, P.max(axis=0) + 0.5)
    lo[2] = min(lo[2], 0.0)
    return lo, hi


def board_corners_extent(b: Checkerboard) -> np.ndarray:
    """(4, 3) the board's outer corners (border included), world metres."""
    right, up, _ = b.frame()
    hw, hh = b.board_half_size
    c = np.asarray(b.center, dtype=float)
    return np.array([c + sx * hw * right + sy * hh * up for sx in (-1, 1) for sy in (-1, 1)])


def board_pose(b: Checkerboard) -> list:
    """4x4 board -> world: columns right, up, normal (of the patterned side), centre."""
    right, up, n = b.frame()
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = right, up, n, np.asarray(b.center, dtype=float)
    return T.tolist()


def seen_whole(rig: Rig, boards, props=()) -> dict:
    """``{board: [cameras that see every corner]}`` (boards and props occlude)."""
    vis = visibility(rig, boards, props)
    return {
        b.name: [e.name for e in rig.cameras if bool(np.all(vis[e.name][b.name][1]))]
        for b in boards
    }


def visibility(rig: Rig, boards, props=()) -> dict:
    """``{camera: {board: (uv (n, 2) NaN where unseen, visible (n,) bool)}}`` — the render
    labels' visibility, plus occlusion by props."""
    from render.labels import corner_visibility

    out = {}
    for e in rig.cameras:
        cv = corner_visibility(e, list(boards))
        if props:
            O = np.asarray(e.position, dtype=float)
            for b in boards:
                uv, vis = cv[b.name]
                hid = world.hidden_by_props(O, b.corners_world(), list(props))
                vis = vis & ~hid
                uv = uv.copy()
                uv[~vis] = np.nan
                cv[b.name] = (uv, vis)
        out[e.name] = cv
    return out


def place_boards(rng, spec: Spec, rig: Rig, lo, hi) -> list[Checkerboard]:
    """Boards at random poses in front of the rig, each kept only when ``min_cameras``
    cameras see all its corners (after ``tries`` attempts the best pose found is kept; the
    labels then flag it)."""
    bs = spec.scene.boards
    n = _i(rng, bs.count)
    P = np.array([c.position for c in rig.cameras])
    A = np.array([c.axis for c in rig.cameras])
    mid = P.mean(axis=0)
    axis = A.mean(axis=0)
    axis = _unit(axis) if np.linalg.norm(axis) > 1e-6 else _unit(A[0])
    phi = min(c.camera().phi_max for c in rig.cameras)
    cone = math.degrees(min(max(phi - math.radians(15), math.radians(10)), math.radians(80)))
    boards: list[Checkerboard] = []
    for k in range(n):
        rows, cols = _i(rng, bs.rows), _i(rng, bs.cols)
        if rows % 2 == cols % 2:  # odd x even: no 180-degree ambiguity
            cols += 1
        square = _u(rng, bs.square)
        best, best_n = None, -1
        for _ in range(bs.tries):
            v = _tilt(rng, axis, (0.0, cone))
            d = _u(rng, bs.distance)
            center = mid + d * v
            normal = _tilt(rng, -v, bs.tilt_deg)
            up = (0.0, 0.0, 1.0) if abs(normal[2]) < 0.95 else (0.0, 1.0, 0.0)
            b = Checkerboard(
                f"board{k}",
                rows,
                cols,
                square,
                tuple(map(float, center)),
                tuple(map(float, normal)),
                up,
            )
            ext = board_corners_extent(b)
            if np.any(ext < lo + 0.05) or np.any(ext > hi - 0.05):
                continue
            r_b = math.hypot(*b.board_half_size)
            if any(
                np.linalg.norm(np.asarray(o.center) - center) < r_b + math.hypot(*o.board_half_size)
                for o in boards
            ):
                continue
            if np.min(np.linalg.norm(P - center, axis=1)) < r_b + 0.2:
                continue
            m = len(seen_whole(rig, [*boards, b])[b.name])
            if m > best_n:
                best, best_n = b, m
            if m >= bs.min_cameras:
                break
        if best is not None:
            boards.append(best)
    return boards


# --- sensor model ----------------------------------------------------------------------


def srgb_encode(x: np.ndarray) -> np.ndarray:
    """Linear [0, 1] -> sRGB-encoded [0, 1] (IEC 61966-2-1)."""
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def sensor_params(rng, s: SensorSection) -> dict:
    return {
        "noise_sigma": _u(rng, s.noise_sigma),
        "photons": None if s.photons is None else _u(rng, s.photons),
        "blur_sigma_px": _u(rng, s.blur_sigma_px),
        "vignetting": _u(rng, s.vignetting),
        "encoding": s.encoding,
    }


def apply_sensor(img: np.ndarray, p: dict, rng, inside: np.ndarray) -> np.ndarray:
    """Linear radiance (W, W, 3) -> linear sensor signal in [0, 1]: vignetting, Gaussian blur,
    photon (Poisson) and additive Gaussian noise, in that order; outside the rim stays 0."""
    import cv2

    x = np.array(img, dtype=np.float64)  # a copy: the steps below work in place
    W = x.shape[0]
    if p["vignetting"] > 0:
        x *= (1.0 - p["vignetting"] * _radius2(W))[..., None]
    if p["blur_sigma_px"] > 0:
        x = cv2.GaussianBlur(x, (0, 0), p["blur_sigma_px"], borderType=cv2.BORDER_REPLICATE)
    if p["photons"] is not None:
        x = rng.poisson(np.clip(x, 0, None) * p["photons"]) / p["photons"]
    if p["noise_sigma"] > 0:
        x += rng.normal(0.0, p["noise_sigma"], x.shape)
    np.clip(x, 0.0, 1.0, out=x)
    x[~inside] = 0.0
    return x


@lru_cache(maxsize=4)
def _radius2(W: int) -> np.ndarray:
    """(W, W) squared distance from the image centre in units of the rim radius, clipped to
    [0, 1] (read-only; once per image size)."""
    c = (W - 1) / 2.0
    y, xx = np.mgrid[0:W, 0:W]
    r2 = np.clip(((xx - c) ** 2 + (y - c) ** 2) / (W / 2.0) ** 2, 0, 1)
    r2.flags.writeable = False
    return r2


@lru_cache(maxsize=4)
def _rim(W: int) -> np.ndarray:
    """:func:`render.engine.rim_mask` once per image size (read-only)."""
    from render.engine import rim_mask

    m = rim_mask(W)
    m.flags.writeable = False
    return m


def quantize(x: np.ndarray, encoding: str, bits: int) -> np.ndarray:
    y = srgb_encode(x) if encoding == "srgb" else x
    top = (1 << bits) - 1
    z = y * top
    np.rint(z, out=z)
    np.clip(z, 0, top, out=z)
    return z.astype(np.uint8 if bits == 8 else np.uint16)


# --- camera files ------------------------------------------------------------------------


def camera_files(rig: Rig) -> dict[str, bytes]:
    """Per-camera OpenCV omnidir FileStorage YAML and the rig's Kalibr camchain, written by
    :mod:`scenes.exports` (one writer of each format in the project)."""
    from scenes.exports import kalibr_camchain, opencv_yaml

    out = {
        f"{e.name}_opencv.yaml": opencv_yaml([(e.name, e.camera(), e.cam2world())]).encode()
        for e in rig.cameras
    }
    out["camchain.yaml"] = kalibr_camchain(rig).encode()
    return out


# --- the sample ------------------------------------------------------------------------


_state: dict = {}


def ensure_variant(mode: str) -> str:
    """Choose the Mitsuba variant once per process (the JIT stays warm across samples)."""
    v = _state.get("variant")
    if v is None:
        from render.variants import choose_variant

        v = choose_variant(os.environ.get("OMNISTEREO_VARIANT"), mode)
        _state["variant"] = v
    return v


def _tmpdir() -> Path:
    """This process's scratch directory (prop PLYs in mesh mode), removed at exit."""
    d = _state.get("tmp")
    if d is None or not Path(d).is_dir():
        import atexit
        import shutil

        d = tempfile.mkdtemp(prefix="omnistereo-ds-")
        atexit.register(shutil.rmtree, d, True)
        _state["tmp"] = d
    return Path(d)


def _exr_attr(name: str, kind: str, value: bytes) -> bytes:
    return name.encode() + b"\0" + kind.encode() + b"\0" + struct.pack("<i", len(value)) + value


def exr_bytes(arr: np.ndarray) -> bytes:
    """Uncompressed scanline OpenEXR of a float32 image, ``(H, W)`` (channel ``Y``) or
    ``(H, W, 3)`` (``R``, ``G``, ``B``); NaN written as 0 (as :func:`scenes.outputs.write_exr`).

    Built with numpy in memory (Mitsuba's writer took ~0.1 s per 600 x 600 image, 7 % of a
    sample's render): the same array gives the same bytes; Mitsuba's reader returns the
    array exactly (tested).
    """
    a = np.nan_to_num(np.asarray(arr, dtype=np.float32), nan=0.0)
    if a.ndim == 2:
        a = a[..., None]
        names = ["Y"]
    elif a.ndim == 3 and a.shape[2] == 3:
        names = ["R", "G", "B"]
    else:
        raise ValueError(f"EXR needs (H, W) or (H, W, 3), got {a.shape}")
    H, W, _ = a.shape
    order = sorted(range(len(names)), key=lambda k: names[k])  # channels in name order
    ch = (
        b"".join(names[k].encode() + b"\0" + struct.pack("<iB3xii", 2, 0, 1, 1) for k in order)
        + b"\0"
    )
    box = struct.pack("<iiii", 0, 0, W - 1, H - 1)
    header = (
        struct.pack("<ii", 20000630, 2)
        + _exr_attr("channels", "chlist", ch)
        + _exr_attr("compression", "compression", b"\0")
        + _exr_attr("dataWindow", "box2i", box)
        + _exr_attr("displayWindow", "box2i", box)
        + _exr_attr("lineOrder", "lineOrder", b"\0")
        + _exr_attr("pixelAspectRatio", "float", struct.pack("<f", 1.0))
        + _exr_attr("screenWindowCenter", "v2f", struct.pack("<ff", 0.0, 0.0))
        + _exr_attr("screenWindowWidth", "float", struct.pack("<f", 1.0))
        + b"\0"
    )
    line = 4 * W * len(names)
    rows = np.empty((H, 8 + line), dtype=np.uint8)
    rows[:, :4] = np.arange(H, dtype="<i4").view(np.uint8).reshape(H, 4)
    rows[:, 4:8] = np.frombuffer(struct.pack("<i", line), dtype=np.uint8)
    data = np.ascontiguousarray(a[..., order].transpose(0, 2, 1)).astype("<f4")
    rows[:, 8:] = data.view(np.uint8).reshape(H, line)
    start = len(header) + 8 * H
    offsets = (start + np.arange(H, dtype=np.int64) * (8 + line)).astype("<u8")
    return header + offsets.tobytes() + rows.tobytes()


def _lights_in_frame(lo, hi, state, count, power, frame):
    """The sample's lights as one mesh in the renderer's frame (a ``frame -> shape`` callable
    for :func:`render.engine.render_camera`'s ``extra_shapes``)."""
    return world.lights(lo, hi, np.random.default_rng(state), count, power, frame)["lights"]


def _lit_boards(boards, frame=None) -> dict:
    """Boards as diffuse (lit) shapes for path lighting: the render's board geometry and
    checkerboard texture, as reflectance instead of emitted radiance."""
    from scenes import mitsuba as scn

    out = {}
    for b in boards:
        for name, d in scn.board_shapes(b, frame=frame).items():
            d = dict(d)
            em = d.pop("emitter")
            d["bsdf"] = {"type": "diffuse", "reflectance": em["radiance"]}
            out[name] = d
    return out


def _id_radiance(i: int) -> list:
    return [float(i), float(i) * float(i), 1.0]


def instance_image(entry, boards, props, lo, hi, spec: Spec, seed: int) -> np.ndarray:
    """(W, W) uint16 instance ids from an emitter-only pass in which every shape emits
    ``(id, id^2, 1)``: a pixel is pure where the variance ``E[id^2] - E[id]^2`` of its
    samples is 0; pixels mixing shapes get :data:`MIXED_ID`, the room and nothing 0.
    (Mitsuba's ``shape_index`` AOV averages registry ids: a mixed pixel can look pure.)"""
    from dataclasses import replace

    from render.engine import render_camera
    from scenes import mitsuba as scn

    black = {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.0] * 3}}
    shapes = {}
    for name, d in world.room_shell(lo, hi, {}, lighting="emitter").items():
        d = dict(d)
        d["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": _id_radiance(0)}}
        shapes[name] = d
    for k, b in enumerate(boards):
        for name, d in scn.board_shapes(b).items():
            d = dict(d)
            d["bsdf"] = black
            d["emitter"] = {
                "type": "area",
                "radiance": {"type": "rgb", "value": _id_radiance(k + 1)},
            }
            shapes[name] = d
    ids = [replace(p, colour=tuple(_id_radiance(p.instance_id))) for p in props]
    mode = spec.dataset.mode
    ply = _tmpdir() if mode == "mesh" else None
    shapes.update(world.prop_shapes(ids, "emitter", 1.0, ply_dir=ply))
    r = render_camera(
        entry,
        [],
        mode=mode,
        spp=spec.dataset.spp,
        seed=seed,
        extra_shapes=shapes,
        integrator="emitter",
    )
    m1, m2, hit = (r.image[..., c].astype(np.float64) for c in range(3))
    # moments over the samples that left the viewpoint (the rim cuts some of a pixel's)
    w = np.maximum(hit, 1e-12)
    m1, m2 = m1 / w, m2 / w
    k = np.rint(m1)
    var = m2 - m1 * m1
    pure = (np.abs(var) <= 1e-3 * np.maximum(m2, 1.0)) & (np.abs(m1 - k) < 1e-3)
    out = np.where(pure, k, MIXED_ID)
    out[hit < 1e-6] = 0
    return np.clip(out, 0, MIXED_ID).astype(np.uint16)


def scene_of_sample(spec: Spec, index: int) -> dict:
    """Everything random about sample ``index`` except the render noise: rig, room, textures,
    boards, props, lights (as parameters), sensor parameters and seeds."""
    ss = np.random.SeedSequence([spec.dataset.seed, index])
    s_rig, s_room, s_boards, s_props, s_light, s_render, s_sensor = ss.spawn(7)
    r_room = np.random.default_rng(s_room)
    notes = {}
    if spec.fixed_rig is not None:
        rig = parse_rig(spec.fixed_rig)
        lo, hi = fixed_room_box(r_room, spec, rig)
    else:
        lo, hi = room_box(r_room, spec)
        rig, notes = random_rig(np.random.default_rng(s_rig), spec, lo, hi)
    kinds = list(spec.scene.textures)
    tex_kind = {f: str(r_room.choice(kinds)) for f in world.FACES}
    tex = {f: world.make_texture(k, r_room) for f, k in tex_kind.items()}
    tile = _u(r_room, spec.scene.tile_m)
    bright = _u(r_room, spec.scene.wall_brightness)
    boards = place_boards(np.random.default_rng(s_boards), spec, rig, lo, hi)
    r_props = np.random.default_rng(s_props)
    keep = [(np.asarray(c.position), 0.3) for c in rig.cameras]
    keep += [(np.asarray(b.center), math.hypot(*b.board_half_size) + 0.05) for b in boards]
    props = world.clutter(
        r_props,
        _i(r_props, spec.scene.clutter),
        lo,
        hi,
        spec.scene.clutter_size,
        keep,
        first_id=len(boards) + 1,
    )
    r_light = np.random.default_rng(s_light)
    # count, power, and the state every camera's light generator starts from
    lights = (
        _i(r_light, spec.lighting.lights),
        _u(r_light, spec.lighting.power),
        s_light.spawn(1)[0].generate_state(4),
    )
    n_cam = len(rig.cameras)
    render_seeds = [int(s) for s in s_render.generate_state(n_cam)]
    return {
        "seed_entropy": [int(spec.dataset.seed), int(index)],
        "sample_seed": int(ss.generate_state(1)[0]),
        "rig": rig,
        "notes": notes,
        "room": (lo, hi),
        "textures": tex,
        "texture_kinds": tex_kind,
        "tile_m": tile,
        "wall_brightness": bright,
        "boards": boards,
        "props": props,
        "lights": lights,
        "render_seeds": render_seeds,
        "sensor_seeds": s_sensor.spawn(n_cam),
        "sensor": sensor_params(np.random.default_rng(s_sensor), spec.sensor),
    }


def make_sample(spec: Spec | str, index: int, spec_hash_: str | None = None) -> dict[str, bytes]:
    """Render sample ``index`` of ``spec`` (a :class:`Spec` or its canonical JSON) and return
    its files, ``meta.json`` included. A pure function of (spec, index)."""
    from render.engine import render_camera
    from scenes import mitsuba as scn

    if isinstance(spec, str):
        spec = _spec_from_json(spec)
    h = spec_hash_ or spec_hash(spec)
    mode = spec.dataset.mode
    variant = ensure_variant(mode)
    sc = scene_of_sample(spec, index)
    rig: Rig = sc["rig"]
    boards, props = sc["boards"], sc["props"]
    lo, hi = sc["room"]
    outs = set(spec.dataset.outputs)
    lighting = spec.lighting.mode
    aovs = tuple(AOV_OUTPUTS[o] for o in OUTPUTS if o in AOV_OUTPUTS and o in outs)
    n_l, light_power, light_state = sc["lights"]
    files: dict[str, bytes] = {}
    cams_labels = {}
    for k, e in enumerate(rig.cameras):
        shapes = world.room_shell(
            lo,
            hi,
            sc["textures"],
            tile_m=sc["tile_m"],
            lighting=lighting,
            brightness=sc["wall_brightness"],
        )
        if lighting == "path":
            if n_l > 0:  # the same lights for every camera: a generator from one fixed state
                shapes["lights"] = partial(_lights_in_frame, lo, hi, light_state, n_l, light_power)
            shapes.update(_lit_boards(boards))
        if props:
            if mode == "mesh":
                shapes.update(
                    world.prop_shapes(props, lighting, sc["wall_brightness"], ply_dir=_tmpdir())
                )
            else:
                shapes.update(world.prop_shapes(props, lighting, sc["wall_brightness"]))
        r = render_camera(
            e,
            [] if lighting == "path" else boards,
            mode=mode,
            spp=spec.dataset.spp,
            seed=sc["render_seeds"][k],
            extra_shapes=shapes,
            integrator=lighting,
            max_depth=spec.lighting.max_depth if lighting == "path" else None,
            aovs=aovs,
        )
        inside = _rim(e.camera().image_size)
        sig = apply_sensor(
            r.image, sc["sensor"], np.random.default_rng(sc["sensor_seeds"][k]), inside
        )
        enc = sc["sensor"]["encoding"]
        if "png8" in outs:
            files[f"{e.name}.png"] = encode_png(quantize(sig, enc, 8))
        if "png16" in outs:
            files[f"{e.name}_16.png"] = encode_png(quantize(sig, enc, 16))
        if "exr" in outs:
            files[f"{e.name}.exr"] = exr_bytes(sig.astype(np.float32))
        for o in ("depth", "position", "normal"):
            if o in outs:
                files[f"{e.name}_{o}.exr"] = exr_bytes(getattr(r, o))
        if "instance" in outs:
            inst = instance_image(e, boards, props, lo, hi, spec, sc["render_seeds"][k])
            files[f"{e.name}_instance.png"] = encode_png(inst, rgb=False)
        image = (
            f"{e.name}.png"
            if "png8" in outs
            else f"{e.name}_16.png"
            if "png16" in outs
            else f"{e.name}.exr"
        )
        cam = e.camera()
        cams_labels[e.name] = {
            "image": image,
            "width": cam.image_size,
            "height": cam.image_size,
            "opencv_omnidir": cam.opencv_omnidir(e.cam2world()),
            "rig": e.model_dump(mode="json"),
            "render_seed": sc["render_seeds"][k],
        }
    vis = visibility(rig, boards, props)
    whole = {
        b.name: [e.name for e in rig.cameras if bool(np.all(vis[e.name][b.name][1]))]
        for b in boards
    }
    min_c = spec.scene.boards.min_cameras
    labels = {
        "cameras": cams_labels,
        "targets": [
            {
                **b.to_dict(),
                "corners_world": b.corners_world().tolist(),
                "pose": board_pose(b),
                "instance_id": k + 1,
                "seen_whole_by": whole[b.name],
                "flagged": len(whole[b.name]) < min_c,
            }
            for k, b in enumerate(boards)
        ],
        "observations": {
            cam: {
                bn: [[float(p[0]), float(p[1])] if v else None for p, v in zip(uv, ok, strict=True)]
                for bn, (uv, ok) in per.items()
            }
            for cam, per in vis.items()
        },
        "objects": [p.to_dict() for p in props],
        "room": {
            "min": [float(x) for x in lo],
            "max": [float(x) for x in hi],
            "textures": sc["texture_kinds"],
            "tile_m": sc["tile_m"],
            "wall_brightness": sc["wall_brightness"],
        },
        "lighting": {
            "mode": lighting,
            **({"lights": n_l, "power": light_power} if lighting == "path" else {}),
        },
        "sensor": sc["sensor"],
        "render": {
            "variant": variant,
            "spp": scn.effective_spp(spec.dataset.spp),  # what the sampler really takes
            **(
                {"spp_requested": spec.dataset.spp}
                if scn.effective_spp(spec.dataset.spp) != spec.dataset.spp
                else {}
            ),
            "seed": sc["render_seeds"][0],  # camera 0's; each camera's is in its entry
            "mode": mode,
            "sampler": scn.DEFAULT_SAMPLER,
            "integrator": lighting,
        },
        "instance_ids": {
            "0": "room, lights or nothing",
            str(MIXED_ID): "mixed pixel",
            **{str(k + 1): b.name for k, b in enumerate(boards)},
            **{str(p.instance_id): p.name for p in props},
        },
        **({"notes": sc["notes"]} if sc["notes"] else {}),
    }
    files["labels.json"] = json_bytes(labels)
    files["rig.json"] = rig.to_json().encode()
    files.update(camera_files(rig))
    meta = {
        "index": int(index),
        "sample_seed": sc["sample_seed"],
        "seed_entropy": sc["seed_entropy"],
        "spec_hash": h,
        "variant": variant,
        "versions": versions(),
        "sha256": {n: hashlib.sha256(b).hexdigest() for n, b in sorted(files.items())},
    }
    files["meta.json"] = json_bytes(meta)
    return files

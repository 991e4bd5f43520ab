"""The dataset spec: TOML tables validated once (:func:`parse_spec`), the rig of ``rig.file`` /
``rig.room`` resolved into ``fixed_rig``, the canonical hash, and the wire form workers receive.

Every number is a value or a ``[lo, hi]`` range sampled per sample (integers inclusive); see the
README's "Datasets" section for what each key does.
"""

from __future__ import annotations

import hashlib
import json
import math
import platform
from functools import lru_cache
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from omnistereo.dataset.draw import _i, _u  # noqa: F401  (re-exported)
from omnistereo.dataset.panos import files_of
from omnistereo.dataset.sections import (
    _S,
    IntRange,
    LightingSection,
    Range,
    SensorSection,
    _check_range,
)
from render import world
from scenes import assets
from scenes.errors import InputError
from scenes.inputs import MAX_IMAGE_SIZE, MAX_SEED, MAX_SPP, Int, Num, read_toml, validate
from scenes.rig import Body, parse_rig

LAYOUT_VERSION = 1
#: ``npy`` writes each geometric AOV also as a ``.npy`` (float32, readable with numpy alone)
#: ``jpeg`` writes the 8-bit image as ``<cam>.jpg`` at ``sensor.jpeg_quality``
OUTPUTS = (
    "png8", "png16", "exr", "depth", "position", "normal", "instance", "npy", "jpeg",
    # omnistereo/dataset/panos.py: an equirect panorama of each camera; depth stated both ways
    "equirect", "depth_z", "depth_mm",
)  # fmt: skip
#: outputs that need the depth AOV rendered
DEPTH_FORMS = ("depth_z", "depth_mm")
IMAGE_OUTPUTS = ("png8", "png16", "exr", "jpeg")
AOV_OUTPUTS = {"depth": "depth", "position": "position", "normal": "normal"}
MAX_DATASET_SAMPLES = 10_000_000
MAX_CAMERAS = 16
MAX_BOARDS = 16
MAX_CLUTTER = 64
#: instance id of a pixel whose samples hit different shapes
MIXED_ID = 65535


class DatasetSection(_S):
    samples: Int = Field(ge=1, le=MAX_DATASET_SAMPLES)
    seed: Int = Field(default=0, ge=0, le=MAX_SEED)
    image_size: Int = Field(default=600, ge=16, le=MAX_IMAGE_SIZE)
    spp: Int = Field(default=16, ge=1, le=MAX_SPP)
    mode: Literal["analytic", "mesh"] = "analytic"
    outputs: list[Literal[OUTPUTS]] = Field(default_factory=lambda: ["png8"], min_length=1)
    #: the path tracer's noise taken out by Intel Open Image Denoise (CPU), guided by the
    #: albedo and normal AOVs, before the sensor model, at this OIDN quality
    #: (docs/datasets-optics.md; None: off)
    denoise: Literal["fast", "balanced", "high"] | None = None
    #: with ``equirect``: the panorama's width in pixels (height = width / 2)
    equirect_width: Int = Field(default=1024, ge=16, le=8192, multiple_of=2)

    @model_validator(mode="after")
    def _ok(self):
        if self.denoise and self.mode != "analytic":
            raise ValueError("denoise needs mode = 'analytic' (its albedo and normal guides)")
        if not (set(IMAGE_OUTPUTS) & set(self.outputs)):
            raise ValueError("outputs needs an image: png8, png16, exr or jpeg")
        aov = set(self.outputs) - {*IMAGE_OUTPUTS, "instance", "equirect"}  # instance: own pass
        if aov and self.mode != "analytic":
            raise ValueError(f"outputs {sorted(aov)} need mode = 'analytic'")
        if len(set(self.outputs)) != len(self.outputs):
            raise ValueError("outputs lists a format twice")
        if "npy" in self.outputs and not set(AOV_OUTPUTS) & set(self.outputs):
            raise ValueError("outputs 'npy' writes the AOVs as .npy: add depth, position or normal")
        return self


class RigSection(_S):
    file: str | None = None  # a rig JSON, relative to the spec file
    room: str | None = None  # a room TOML designed once (bisection)
    #: with ``room``: design this many cameras by the search (best-pair E)
    #: instead of the two of Algorithm 1
    design_cameras: Int | None = Field(default=None, ge=2, le=6)
    cameras: IntRange = 2
    eccentricity: Range | None = None
    phi_max_deg: Range | None = None
    fov_deg: Range = 60.0
    baseline: Range = (0.3, 1.0)
    height: Range = (1.0, 2.0)
    tilt_deg: Range = 0.0
    axis: Literal["horizontal", "down", "up"] = "horizontal"
    rim_radius: Num = Field(default=0.03, gt=0, le=1.0)
    #: the camera hardware in front of every mirror (:class:`scenes.rig.Body`, metres),
    #: rendered and left out of the valid mask; with ``file``/``room`` it replaces theirs
    body: Body | None = None

    @model_validator(mode="after")
    def _ok(self):
        if self.file is not None and self.room is not None:
            raise ValueError("give file or room, not both")
        if self.design_cameras is not None and self.room is None:
            raise ValueError("design_cameras applies to rig.room")
        random_keys = self.model_fields_set - {"file", "room", "body", "design_cameras"}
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
    #: ``random``: poses around the rig's middle; ``calibration``: one board of the stated
    #: size, samples alternating between a board seen whole by ``min_cameras`` cameras
    #: (``distance`` from the rig's middle) and a board close to one camera (``near``) at a
    #: pixel drawn over the image annulus ``rim_fraction`` (towards the rim)
    placement: Literal["random", "calibration"] = "random"
    near: Range = (0.6, 1.2)  # calibration: distance of a one-camera board from its camera
    rim_fraction: Range = (0.25, 0.85)  # calibration: image radius / rim radius of its centre
    #: least distance (metres) from every camera's viewpoint to the board (border included)
    clearance: Num = Field(default=0.2, ge=0.0, le=10.0)
    #: least corner spacing in pixels for a camera to count as seeing a board (None: any);
    #: a board that fewer than its cameras see so is flagged (corners closer are unresolvable)
    min_square_px: Num | None = Field(default=None, gt=0.0, le=1000.0)
    #: probability per board of a hand-like occluder over its edge (a prop: labels hide the
    #: corners behind it)
    hands: Num = Field(default=0.0, ge=0.0, le=1.0)
    #: probability per board of a person holding it at its side edges, in front of their
    #: torso (a prop: in the labels' objects and the instance mask; never hides a corner a
    #: camera sees; dropped where no stance fits)
    holder: Num = Field(default=0.0, ge=0.0, le=1.0)
    #: probability per board that no person holds of a tripod stand holding it by its
    #: bottom edge (a prop, as the holder; dropped where it does not fit)
    stand: Num = Field(default=0.0, ge=0.0, le=1.0)

    @model_validator(mode="after")
    def _ok(self):
        if self.placement == "calibration":
            for k in ("count", "rows", "cols", "square"):
                if isinstance(getattr(self, k), tuple):
                    raise ValueError(
                        f"boards.{k}: placement = 'calibration' takes one board for the whole "
                        "dataset (a value, not a range)"
                    )
            if self.count != 1:
                raise ValueError("boards.count: placement = 'calibration' places one board")
            if self.rows % 2 == self.cols % 2:
                raise ValueError(
                    "boards.rows x cols: placement = 'calibration' needs odd x even inner "
                    f"corners (no 180-degree ambiguity), got {self.rows} x {self.cols}"
                )
        _check_range(self.near, "boards.near", 0.05, 1000.0)
        _check_range(self.rim_fraction, "boards.rim_fraction", 0.0, 1.0)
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
    #: ``random``: each face a kind from ``textures``; ``indoor``: the four walls one
    #: realistic kind (painted plaster or concrete), a carpet, concrete or wooden floor, a
    #: plaster ceiling (``textures`` does not apply)
    style: Literal["random", "indoor"] = "random"
    #: pieces of furniture from the asset library per sample (desks with clutter, chairs,
    #: shelves with books, cabinets, doors, whiteboards, pipes / cable trays, lab benches),
    #: placed along the walls without overlaps and hiding no board corner a camera sees
    furniture: IntRange = 0
    furniture_kinds: list[Literal[assets.FURNITURE_KINDS]] = Field(
        default_factory=lambda: list(assets.FURNITURE_KINDS), min_length=1
    )
    #: people standing in the room (arms at their sides), placed as furniture is
    people: IntRange = 0
    boards: BoardsSection = Field(default_factory=BoardsSection)

    @model_validator(mode="after")
    def _ok(self):
        if self.style == "indoor" and "textures" in self.model_fields_set:
            raise ValueError("textures applies to style = 'random' (indoor picks its own)")
        if "furniture_kinds" in self.model_fields_set and self.furniture == 0:
            raise ValueError("furniture_kinds applies with furniture > 0")
        _check_range(self.furniture, "furniture", 0, MAX_CLUTTER)
        _check_range(self.people, "people", 0, 16)
        for k, r in zip("xyz", self.size, strict=True):
            _check_range(r, f"size {k}", 0.5, 1000.0)
        _check_range(self.tile_m, "tile_m", 0.01, 100.0)
        _check_range(self.wall_brightness, "wall_brightness", 0.0, 10.0)
        _check_range(self.clutter, "clutter", 0, MAX_CLUTTER)
        _check_range(self.clutter_size, "clutter_size", 0.01, 10.0)
        return self


class FrameSection(_S):
    """A real camera's frame (:mod:`omnistereo.dataset.frame`): every designed camera rendered
    as the calibrated (Mei) camera of a ``width x height`` sensor whose mirror circle of radius
    ``rim_px`` sits ``offset_px`` (x, y) from the frame's centre (cut by the edges where it
    does not fit), with radial-tangential distortion ``k1, k2, p1, p2``. A fixed rig's cameras
    keep one frame for the whole dataset; a random rig's are drawn per sample. Or a given
    calibrated camera for every camera: ``camera`` (a Mei dict, as ``calibrate`` writes it)
    or ``calibration`` (a ``calibrate`` result JSON, read once into ``camera``)."""

    width: Int | None = Field(default=None, ge=16, le=MAX_IMAGE_SIZE)
    height: Int | None = Field(default=None, ge=16, le=MAX_IMAGE_SIZE)
    rim_px: Range | None = None
    offset_px: tuple[Range, Range] = (0.0, 0.0)
    k1: Range = 0.0
    k2: Range = 0.0
    p1: Range = 0.0
    p2: Range = 0.0
    calibration: str | None = None  # a calibrate result JSON, relative to the spec file
    camera: dict | None = None  # a calibrated camera (Mei): every camera's intrinsics

    @model_validator(mode="after")
    def _ok(self):
        given = self.calibration is not None or self.camera is not None
        geometry = self.model_fields_set & {"width", "height", "rim_px", "offset_px", "k1", "k2",
                                            "p1", "p2"}  # fmt: skip
        if given:
            if geometry:
                raise ValueError(
                    f"frame.{sorted(geometry)[0]} does not apply with a given calibrated camera"
                )
            if self.camera is not None:
                from scenes.rig import MeiSpec

                try:
                    cam = validate(MeiSpec, self.camera, "frame.camera").camera()
                except InputError as err:
                    raise ValueError(str(err)) from None
                self.camera = cam.to_dict()
            return self
        missing = [k for k in ("width", "height", "rim_px") if getattr(self, k) is None]
        if missing:
            raise ValueError(f"frame needs {', '.join(missing)} (or calibration / camera)")
        _check_range(self.rim_px, "frame.rim_px", 4.0, float(MAX_IMAGE_SIZE))
        for k, r, side in (
            ("x", self.offset_px[0], self.width),
            ("y", self.offset_px[1], self.height),
        ):
            _check_range(r, f"frame.offset_px {k}", -side / 2.0, side / 2.0)
        for k in ("k1", "k2"):
            _check_range(getattr(self, k), f"frame.{k}", -1.0, 1.0)
        for k in ("p1", "p2"):
            _check_range(getattr(self, k), f"frame.{k}", -0.05, 0.05)
        return self

    def size(self) -> tuple[int, int]:
        """(width, height) of every camera's image, px."""
        if self.camera is not None:
            return int(self.camera["width"]), int(self.camera["height"])
        return int(self.width), int(self.height)


class Spec(_S):
    dataset: DatasetSection
    rig: RigSection = Field(default_factory=RigSection)
    scene: SceneSection = Field(default_factory=SceneSection)
    lighting: LightingSection = Field(default_factory=LightingSection)
    sensor: SensorSection = Field(default_factory=SensorSection)
    #: a real camera's frame (rectangular, off-centre circle, distortion); None: the designed
    #: square image with the mirror's rim as its inscribed circle
    frame: FrameSection | None = None
    #: filled by :func:`load_spec` for ``rig.file`` / ``rig.room``: the rig every sample uses
    fixed_rig: dict | None = None
    layout_version: Int = LAYOUT_VERSION

    @model_validator(mode="after")
    def _rounds(self):
        if self.dataset.denoise and self.lighting.mode == "emitter":
            raise ValueError(
                "dataset.denoise applies to path-traced lighting (emitter renders are noise-free)"
            )
        if self.lighting.path_noise is not None and self.lighting.max_spp < 2 * self.dataset.spp:
            raise ValueError(
                f"lighting.max_spp ({self.lighting.max_spp}) must be at least twice "
                f"dataset.spp ({self.dataset.spp}): path_noise measures the spread of two "
                "rounds or more"
            )
        return self


# --- spec reading, hashing -----------------------------------------------------------------


#: files every sample holds besides the per-camera ones
SAMPLE_FILES = ("labels.json", "rig.json", "camchain.yaml", "meta.json")


def camera_files(name: str) -> dict[str, str]:
    """Every file name a sample may hold for camera ``name``, by output (the one place the
    names are derived: the writer, the loader and the collision check use it)."""
    return {
        "png8": f"{name}.png",
        "png16": f"{name}_16.png",
        "jpeg": f"{name}.jpg",
        "exr": f"{name}.exr",
        **{o: f"{name}_{o}.exr" for o in AOV_OUTPUTS},
        **{f"npy_{o}": f"{name}_{o}.npy" for o in AOV_OUTPUTS},
        "instance": f"{name}_instance.png",
        "valid": f"{name}_valid.png",
        **files_of(name),
        "opencv": f"{name}_opencv.yaml",
    }


def check_camera_names(names, source: str = "spec") -> None:
    """Refuse camera names whose files would collide (``X`` and ``X_depth`` both write
    ``X_depth.exr``), checked against every file any output writes, ignoring case (a
    case-insensitive file system folds ``A.png`` and ``a.png``)."""
    owner: dict[str, str] = {n.lower(): "the sample" for n in SAMPLE_FILES}
    for cam in names:
        for f in camera_files(cam).values():
            other = owner.setdefault(f.lower(), cam)
            if other != cam:
                raise InputError(
                    f"{source}: camera {cam!r} would write {f}, which {other!r} also writes: "
                    "rename one of the cameras"
                )


def _check_resolved(spec: Spec, source: str) -> None:
    """Checks of the resolved spec (the fixed rig known): run by :func:`parse_spec` and again
    by :func:`spec_from_wire`, so a worker accepts exactly what the command accepted."""
    bs = spec.scene.boards
    if spec.fixed_rig is not None:
        rig = parse_rig(spec.fixed_rig, source)
        n = len(rig.cameras)
        if n < 2:
            raise InputError(f"{source}: the rig has {n} camera; a dataset needs >= 2")
        check_camera_names([c.name for c in rig.cameras], source)
        n_max = n
    else:
        n_max = spec.rig.cameras[1] if isinstance(spec.rig.cameras, tuple) else spec.rig.cameras
    if bs.min_cameras > n_max:
        raise InputError(
            f"{source}: scene.boards.min_cameras = {bs.min_cameras} but the rig has at most "
            f"{n_max} cameras"
        )
    if spec.frame is not None:
        _check_frame(spec, source)
    lights = spec.lighting.lights
    if spec.lighting.visible_lights and spec.lighting.mode == "path":
        raise InputError(f"{source}: lighting.visible_lights is for mode = 'emitter'")
    if spec.lighting.mode == "path" and (lights[0] if isinstance(lights, tuple) else lights) < 1:
        raise InputError(
            f"{source}: lighting.mode = 'path' with lights = 0 renders black images: "
            "lights must be >= 1 (or mode = 'emitter')"
        )


def _ends(r) -> tuple:
    return tuple(r) if isinstance(r, tuple) else (r,)


def _check_frame(spec: Spec, source: str) -> None:
    """``[frame]``: analytic mode (a calibrated camera has no mirror to mesh), no
    ``image_size`` (the frame's size is the image's), and a distortion that keeps the image
    unfolded out to the rim for every camera the spec can make (fixed rigs: each designed
    camera; random rigs: the corners of the mirror ranges)."""
    import itertools

    from omnistereo.dataset.frame import check_distortion, rim_m
    from scenes.camera import OmniCamera, eccentricity_for_view

    fr = spec.frame
    bodies = [spec.rig.body]  # it replaces a fixed rig's own bodies
    if spec.rig.body is None and spec.fixed_rig is not None:
        bodies = [c.body for c in parse_rig(spec.fixed_rig, source).cameras]
    if any(b is not None and b.struts for b in bodies):  # checked before anything is written
        raise InputError(f"{source}: [frame] does not take body.struts (a circle mask cannot)")
    if spec.dataset.mode != "analytic":
        raise InputError(f"{source}: [frame] renders calibrated (Mei) cameras: mode = 'analytic'")
    if "image_size" in spec.dataset.model_fields_set:
        raise InputError(
            f"{source}: dataset.image_size does not apply with [frame] (frame.width x height)"
        )
    if spec.fixed_rig is not None:
        cams = [c.camera() for c in parse_rig(spec.fixed_rig, source).cameras]
        cams = [c for c in cams if isinstance(c, OmniCamera)]
    else:
        r = spec.rig
        cams = []
        for fov in _ends(r.fov_deg):
            if r.eccentricity is not None:
                eps_all = _ends(r.eccentricity)
            else:
                pm = _ends(r.phi_max_deg if r.phi_max_deg is not None else (95.0, 110.0))
                eps_all = [
                    float(eccentricity_for_view(math.radians(min(p, 179.0 - fov / 2)),
                                                math.radians(fov / 2)))
                    for p in pm
                ]  # fmt: skip
            cams += [OmniCamera.from_fov(e, fov, 64) for e in eps_all]
    if fr.camera is not None:
        return  # a calibrated camera: validated as one (MeiSpec)
    for cam, k1, k2 in itertools.product(cams, _ends(fr.k1), _ends(fr.k2)):
        check_distortion(rim_m(cam), k1, k2, f"{source}: [frame]")


def _calibration_camera(path: Path, source: str) -> dict:
    """The calibrated camera of a ``calibrate`` result JSON (its ``camera``), strictly read."""
    from scenes.inputs import read_json_object
    from scenes.rig import MeiSpec

    data = read_json_object(path)
    cam = data.get("camera")
    if not isinstance(cam, dict):
        raise InputError(f"{source}: frame.calibration {path} holds no calibrated 'camera'")
    return validate(MeiSpec, cam, f"{source}: frame.calibration {path}").camera().to_dict()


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
        # the rig-from-room design happens here, in the command layer, and is passed down
        from optimize.design import design
        from scenes.room import load_room

        room = load_room(base / spec.rig.room)
        n = spec.rig.design_cameras
        rig = design(room, "bisection") if n is None else design(room, "search", cameras=n)
    if rig is not None:
        d = rig.model_dump(mode="json", exclude_none=True)
        for c in d["cameras"]:  # every sample of a dataset has the dataset's image size
            if "image_size" in c:
                c["image_size"] = size
            if spec.rig.body is not None:
                c["body"] = spec.rig.body.model_dump(mode="json")
        spec.fixed_rig = {"cameras": d["cameras"], "method": d.get("method")}
    if spec.frame is not None and spec.frame.calibration is not None:
        spec.frame.camera = _calibration_camera(base / spec.frame.calibration, source)
    _check_resolved(spec, source)
    from render.engine import check_render_request

    if spec.frame is not None:
        size = max(spec.frame.size())
    check_render_request(size, spec.dataset.spp, spec.dataset.seed, spec.dataset.mode)
    return spec


def load_spec(path) -> Spec:
    path = Path(path)
    return parse_spec(read_toml(path), str(path), path.parent)


#: keys added after layout 1, left out of :func:`spec_dict` while at their default so that a
#: spec that does not use them keeps its hash (and its samples their bytes)
LATER_KEYS = {
    (): {"frame": None},
    ("dataset",): {"denoise": None, "equirect_width": 1024},
    ("rig",): {"body": None},
    ("scene", "boards"): {
        "placement": "random",
        "near": [0.6, 1.2],
        "rim_fraction": [0.25, 0.85],
        "clearance": 0.2,
        "min_square_px": None,
        "hands": 0.0,
        "holder": 0.0,
        "stand": 0.0,
    },
    ("scene",): {
        "style": "random",
        "furniture": 0,
        "furniture_kinds": list(assets.FURNITURE_KINDS),
        "people": 0,
    },
    ("lighting",): {
        "visible_lights": False,
        "light_size": [0.1, 0.25],
        "windows": 0,
        "path_noise": None,
        "max_spp": 1024,
        "fixture": "flat",
        "outside": "panel",
        "lamps": 0,
        "lamp_power": 0.01,
        "sun_elevation_deg": [15.0, 60.0],
        "turbidity": [2.0, 5.0],
        "sun_scale": 1.0,
        "sky_scale": 1.0,
        "exposure": "none",
        "target": 0.18,
        "metering": "median",
        "ev100": 7.0,
    },
    ("sensor",): {
        "exposure": 1.0,
        "gain_dn": None,
        "read_noise_dn": None,
        "monochrome": False,
        "jpeg_quality": 95,
        "rim_soft_px": None,
        "housing_dn": None,
        "housing_width_px": 0.0,
        "defocus_px": None,
        "gamma": 2.2,
        "mirror_blur_px": None,
        "dust": None,
        "smudges": None,
        "cos4_fov_deg": None,
        "mech_vignetting": None,
        "mech_vignetting_start": 0.7,
        "bloom": None,
        "bloom_radius_px": 4.0,
        "chromatic_px": None,
        "prnu": None,
        "dsnu_dn": None,
        "motion_blur_deg": None,
        "housing_outer_dn": None,
        "housing_grade_px": 120.0,
        "housing_texture": None,
        "housing_reflect": None,
        "holder_dn": None,
        "holder_width_px": 6.0,
    },
}


def spec_dict(spec: Spec) -> dict:
    """The resolved spec with every default filled in (what ``dataset.json`` records and the
    hash covers; not a form the validators accept back: see :func:`spec_wire`); the
    :data:`LATER_KEYS` at their default are left out."""
    d = spec.model_dump(mode="json")
    for path, defaults in LATER_KEYS.items():
        t = d
        for k in path:
            t = t[k]
        for k, v in defaults.items():
            if t.get(k) == v:
                del t[k]
    return d


def spec_hash(spec: Spec | dict) -> str:
    """sha256 of the canonical JSON of the resolved spec (the fixed rig included)."""
    d = spec_dict(spec) if isinstance(spec, Spec) else spec
    return hashlib.sha256(json.dumps(d, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def spec_wire(spec: Spec) -> str:
    """The canonical form workers receive: the keys the user set (defaults left out, so the
    "applies to random rigs" rule sees what it saw in the TOML) plus the resolved rig.
    :func:`spec_from_wire` gives back a spec of the same :func:`spec_hash` (tested for random,
    ``room =`` and ``file =`` rigs)."""
    d = spec.model_dump(mode="json", exclude_unset=True)
    d["fixed_rig"] = spec.fixed_rig
    d["layout_version"] = spec.layout_version
    return json.dumps(d, sort_keys=True, separators=(",", ":"))


@lru_cache(maxsize=8)
def spec_from_wire(text: str) -> Spec:
    """:func:`spec_wire`'s text back as a :class:`Spec`, through the same validation."""
    spec = validate(Spec, json.loads(text), "resolved spec")
    _check_resolved(spec, "resolved spec")
    return spec


def sample_seed(seed: int, index: int) -> int:
    """The recorded seed of sample ``index`` (``SeedSequence([seed, index])``'s first word)."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1)[0])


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

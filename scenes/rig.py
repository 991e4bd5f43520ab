"""A rig: N omni-cameras with world poses, and its JSON file.

Format (written by ``design --out``, read by ``render``, ``evaluate``, ``preview``)::

    {"method": "bisection",
     "criterion": {"name": "E_w", "value": 0.0945, "unit": "m/px", ...},
     "cameras": [{"name": "left", "position": [-3.765, -0.5, 2.5], "axis": [0.163, 0.987, 0.0],
                  "eccentricity": 2.0065, "perspective_fov_deg": 60.0, "image_size": 600,
                  "phi_max_deg": 77.35, "mirror_rim_radius": 0.03}, ...]}

Positions are the cameras' effective viewpoints (inner mirror foci) in world metres; ``axis``
is the optical axis in world (normalized on load); the camera frame follows
:func:`scenes.camera.axis_rotation`. ``phi_max_deg`` is derived from ``eccentricity`` and
``perspective_fov_deg``; when present it must agree (to 0.01 deg). Extra top-level keys
(search statistics, notes) are kept.
"""

from __future__ import annotations

import json
import math
from typing import Annotated, Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    field_validator,
    model_serializer,
    model_validator,
)

from scenes.camera import (
    DEFAULT_RIM_RADIUS,
    AssemblyErrors,
    BuiltCamera,
    MeiCamera,
    OmniCamera,
    built_camera,
    cam2world_from_axis,
    camera_to_world_dirs,
    world_to_camera,
)
from scenes.errors import InputError
from scenes.inputs import (
    MAX_CAMERAS,
    MAX_COORD_M,
    MAX_DISTORTION,
    MAX_FOCAL_PX,
    MAX_IMAGE_SIZE,
    MAX_XI,
    MIN_FOCAL_PX,
    Eccentricity,
    FovDeg,
    Int,
    Num,
    RimRadius,
    Vec3,
    finite,
    finite_within,
    read_json_object,
    validate,
)
from scenes.outputs import validate_name, write_file_atomic

#: fields of a calibrated (Mei) camera entry and of a designed (hyperbolic) one
_MEI_KEYS = ("xi", "fx", "fy", "skew", "cx", "cy", "k1", "k2", "p1", "p2", "width", "height")
_HYP_KEYS = ("eccentricity", "perspective_fov_deg", "image_size")

#: how far apart two cameras must be, metres, to form a baseline
MIN_BASELINE = 1e-6

#: bounds of the assembly errors a rig entry may carry (beyond them it is not one camera)
MAX_PART_MM = 20.0  # pinhole offset, mirror decentre
MAX_MOUNT_MM = 1000.0  # whole-camera mounting offset
MAX_TILT_DEG = 10.0  # every tilt / rotation component
MAX_ECC_REL = 0.5  # |eps_built / eps - 1|
MAX_RIM_REL = 0.5  # |rim_built / rim - 1|

Vec2 = tuple[Num, Num]


class Assembly(BaseModel):
    """How a designed camera was really built (``scenes.camera.AssemblyErrors``): offsets in
    the nominal camera frame, millimetres; tilts as rotation vectors, degrees."""

    model_config = ConfigDict(extra="forbid")

    pinhole_offset_mm: Vec3 = (0.0, 0.0, 0.0)
    camera_tilt_deg: Vec2 = (0.0, 0.0)
    mirror_decentre_mm: Vec2 = (0.0, 0.0)
    mirror_tilt_deg: Vec2 = (0.0, 0.0)
    eccentricity: Num | None = Field(default=None, gt=1)
    rim_radius: Num | None = Field(default=None, gt=0)
    mount_offset_mm: Vec3 = (0.0, 0.0, 0.0)
    mount_rotation_deg: Vec3 = (0.0, 0.0, 0.0)

    @model_validator(mode="after")
    def _bounded(self):
        limits = {
            "pinhole_offset_mm": MAX_PART_MM,
            "camera_tilt_deg": MAX_TILT_DEG,
            "mirror_decentre_mm": MAX_PART_MM,
            "mirror_tilt_deg": MAX_TILT_DEG,
            "mount_offset_mm": MAX_MOUNT_MM,
            "mount_rotation_deg": MAX_TILT_DEG,
        }
        for k, lim in limits.items():
            v = finite(getattr(self, k), k)
            if max(abs(x) for x in v) > lim:
                raise ValueError(f"{k} components must lie within +-{lim:g}")
        for k in ("eccentricity", "rim_radius"):
            finite(getattr(self, k), k)
        return self

    def errors(self) -> AssemblyErrors:
        return AssemblyErrors(**self.model_dump())


#: a calibrated camera's numbers, one bound each (scenes/inputs.py); NaN and inf fail the bounds
Xi = Annotated[Num, Field(ge=0, le=MAX_XI)]
Focal = Annotated[Num, Field(ge=MIN_FOCAL_PX, le=MAX_FOCAL_PX)]
Pixels = Annotated[Num, Field(ge=-MAX_FOCAL_PX, le=MAX_FOCAL_PX)]
Distortion = Annotated[Num, Field(ge=-MAX_DISTORTION, le=MAX_DISTORTION)]
Side = Annotated[Int, Field(ge=2, le=MAX_IMAGE_SIZE)]


class Mask(BaseModel):
    """A calibrated camera's valid pixels (:class:`scenes.camera.ValidMask`), strictly read:
    numbers only, no other keys."""

    model_config = ConfigDict(extra="forbid")

    center: tuple[Pixels, Pixels]
    radius: Annotated[Num, Field(gt=0, le=MAX_FOCAL_PX)]
    dead_radius: Annotated[Num, Field(ge=0, le=MAX_FOCAL_PX)] = 0.0


class Body(BaseModel):
    """The camera body and lens barrel in front of the mirror (metres), on the optical axis:
    a lens barrel of ``lens_diameter`` from the pinhole (the mirror's outer focus, ``2c``
    from the viewpoint) ``lens_length`` away from the mirror, then the body, a cylinder of
    ``diameter`` and ``length``. Defaults: ``length`` 2 x ``diameter``, ``lens_diameter``
    0.6 x, ``lens_length`` 0.5 x. Directions within :meth:`blind_phi` of the axis see the
    hardware instead of the scene (the dark disc in the image centre).

    The mirror holder (off by default: ``struts = 0``): ``struts`` dark rods parallel to the
    axis, evenly spaced in azimuth from the camera frame's +x, of ``strut_diameter``
    (default 0.1 x ``diameter``) with their axes ``holder_radius`` from the optical axis
    (default: the mirror's rim radius plus one strut diameter, so that they clear the
    mirror), running from the mirror rim's plane to the pinhole's (the camera's front):
    what real catadioptric cameras hold their mirror with (a glass tube, being clear, hides
    nothing and is not modelled). Rays that hit a strut see the strut (:meth:`struts_hit`,
    the one rule for the masks, coverage and occlusion)."""

    model_config = ConfigDict(extra="forbid")

    diameter: Annotated[Num, Field(gt=0, le=10.0)]
    length: Annotated[Num, Field(gt=0, le=10.0)] | None = None
    lens_diameter: Annotated[Num, Field(gt=0, le=10.0)] | None = None
    lens_length: Annotated[Num, Field(ge=0, le=10.0)] | None = None
    struts: Annotated[Int, Field(ge=0, le=12)] = 0
    strut_diameter: Annotated[Num, Field(gt=0, le=1.0)] | None = None
    holder_radius: Annotated[Num, Field(gt=0, le=10.0)] | None = None

    @model_validator(mode="after")
    def _defaults(self):
        if self.length is None:
            self.length = 2.0 * self.diameter
        if self.lens_diameter is None:
            self.lens_diameter = min(0.6 * self.diameter, self.diameter)
        if self.lens_length is None:
            self.lens_length = 0.5 * self.diameter
        if self.lens_diameter > self.diameter:
            raise ValueError("body: lens_diameter must not exceed diameter")
        if self.struts and self.strut_diameter is None:
            self.strut_diameter = 0.1 * self.diameter
        if not self.struts and (self.strut_diameter, self.holder_radius) != (None, None):
            raise ValueError("body: strut_diameter and holder_radius need struts >= 1")
        return self

    @model_serializer(mode="wrap")
    def _drop_holder(self, handler):
        data = handler(self)
        if not self.struts:  # no holder: entries stay as they were before the keys
            for k in ("struts", "strut_diameter", "holder_radius"):
                data.pop(k, None)
        return data

    def cylinders(self, c: float) -> list[tuple[float, float, float]]:
        """(radius, z0, z1) of the lens barrel and the body in the camera frame of a mirror
        of focal half-distance ``c`` (z along the axis, the viewpoint at 0)."""
        z0 = 2.0 * c
        z1 = z0 + self.lens_length
        out = [(self.lens_diameter / 2, z0, z1)] if self.lens_length > 0 else []
        return [*out, (self.diameter / 2, z1, z1 + self.length)]

    def blind_phi(self, c: float) -> float:
        """Half-angle (radians) of the cone about the axis, seen from the viewpoint, that the
        hardware hides: the widest front face of :meth:`cylinders`."""
        return max(math.atan2(r, z0) for r, z0, _ in self.cylinders(c))

    def strut_cylinders(self, camera) -> list[tuple[float, float, float, float, float]]:
        """(x, y, radius, z0, z1) of each strut in the camera frame of ``camera`` (a designed
        :class:`scenes.camera.OmniCamera`: its mirror rim places them); ``[]`` without."""
        if not self.struts:
            return []
        if not hasattr(camera, "rim_z"):
            raise ValueError("body.struts: the mirror holder needs a designed camera (its rim)")
        r = self.strut_diameter / 2
        R = self.holder_radius if self.holder_radius is not None else camera.rim_radius + 2 * r
        if R - r <= camera.rim_radius:
            raise ValueError(
                f"body.holder_radius: {R} m puts the struts into the mirror (rim radius "
                f"{camera.rim_radius} m, strut radius {r} m)"
            )
        z0, z1 = camera.rim_z, 2.0 * camera.c
        t = 2 * np.pi * np.arange(self.struts) / self.struts
        return [(float(R * np.cos(a)), float(R * np.sin(a)), r, z0, z1) for a in t]

    def struts_hit(self, d_cam, camera) -> np.ndarray:
        """(n,) True where rays from the viewpoint along camera-frame directions ``d_cam``
        hit a strut (vectorised: rays against each strut's finite cylinder)."""
        d = np.asarray(d_cam, dtype=float).reshape(-1, 3)
        hit = np.zeros(len(d), dtype=bool)
        for x, y, r, z0, z1 in self.strut_cylinders(camera):
            A = d[:, 0] ** 2 + d[:, 1] ** 2
            B = -2.0 * (x * d[:, 0] + y * d[:, 1])
            C = x * x + y * y - r * r  # > 0: the viewpoint is outside every strut
            disc = B * B - 4 * A * C
            with np.errstate(divide="ignore", invalid="ignore"):
                q = np.sqrt(np.maximum(disc, 0.0))
                t0, t1 = (-B - q) / (2 * A), (-B + q) / (2 * A)
                # the t at which the ray is between the strut's end planes
                s0, s1 = z0 / d[:, 2], z1 / d[:, 2]
            lo = np.maximum(np.maximum(t0, np.minimum(s0, s1)), 0.0)
            hi = np.minimum(t1, np.maximum(s0, s1))
            flat = d[:, 2] == 0  # parallel to the end planes: between them (z = 0) or never
            lo = np.where(flat, np.maximum(t0, 0.0) if z0 <= 0 <= z1 else np.inf, lo)
            hi = np.where(flat, t1, hi)
            hit |= (A > 0) & (disc > 0) & (lo < hi)
        return hit


class MeiSpec(BaseModel):
    """A calibrated camera (Mei's unified model, :meth:`scenes.camera.MeiCamera.to_dict`),
    strictly read: the one schema of the ``camera`` of a CALIB.json (rig entries declare the
    same fields with the same types)."""

    model_config = ConfigDict(extra="forbid")

    model: Literal["mei"]
    xi: Xi
    fx: Focal
    fy: Focal
    skew: Pixels = 0.0
    cx: Pixels
    cy: Pixels
    k1: Distortion = 0.0
    k2: Distortion = 0.0
    p1: Distortion = 0.0
    p2: Distortion = 0.0
    width: Side
    height: Side
    mask: Mask | None = None

    def camera(self) -> MeiCamera:
        return MeiCamera.from_dict(self.model_dump())


class CameraEntry(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1)
    position: Vec3
    axis: Vec3 | None = None  # optional when ``rotation`` is given
    eccentricity: Eccentricity | None = None
    perspective_fov_deg: FovDeg | None = None
    image_size: Int | None = Field(default=None, ge=16, le=MAX_IMAGE_SIZE)
    phi_max_deg: Num | None = None
    mirror_rim_radius: RimRadius = DEFAULT_RIM_RADIUS
    # a calibrated camera, Mei's unified model (scenes.camera.MeiCamera): "model": "mei"
    model: Literal["hyperbolic", "mei"] | None = None
    xi: Xi | None = None
    fx: Focal | None = None
    fy: Focal | None = None
    skew: Pixels | None = None
    cx: Pixels | None = None
    cy: Pixels | None = None
    k1: Distortion | None = None
    k2: Distortion | None = None
    p1: Distortion | None = None
    p2: Distortion | None = None
    width: Side | None = None
    height: Side | None = None
    mask: Mask | None = None  # {"center": [u, v], "radius": px, "dead_radius": px}
    # cam2world rotation (rows of the 3x3 matrix; columns x_c, y_c, z_c in world): a calibrated
    # pose; without it the frame follows the axis rule of scenes.camera.axis_rotation
    rotation: tuple[Vec3, Vec3, Vec3] | None = None
    # how the camera was really built (tolerance analysis); absent or all zero: the ideal camera
    assembly: Assembly | None = None
    #: the camera hardware in front of the mirror (:class:`Body`); None: not modelled
    body: Body | None = None

    @field_validator("name")
    @classmethod
    def _safe_name(cls, v):
        try:
            return validate_name(v, "camera name")
        except InputError as err:
            raise ValueError(str(err)) from None

    @field_validator(
        "position",
        "axis",
        "eccentricity",
        "perspective_fov_deg",
        "phi_max_deg",
        "mirror_rim_radius",
    )
    @classmethod
    def _finite(cls, v):
        return finite(v)

    @field_validator("position")
    @classmethod
    def _in_reach(cls, v):
        return finite_within(v, MAX_COORD_M, "position (metres)")

    @field_validator("axis")
    @classmethod
    def _unit(cls, v):
        if v is None:
            return v
        n = math.sqrt(sum(x * x for x in v))
        if n == 0:
            raise ValueError("optical axis must be non-zero")
        return tuple(x / n for x in v)

    @model_validator(mode="after")
    def _consistent(self):
        self._check_model_fields()
        self._check_rotation()
        cam = self.camera()
        self._check_assembly(cam)
        if self.body is not None and self.body.struts:
            self.body.strut_cylinders(cam)  # refused here: into the mirror, or no mirror rim
        phi = math.degrees(cam.phi_max)
        if self.phi_max_deg is None:
            self.phi_max_deg = phi
        elif abs(self.phi_max_deg - phi) > 0.01:
            raise ValueError(
                f"phi_max_deg {self.phi_max_deg} disagrees with eccentricity and "
                f"perspective_fov_deg (which give {phi:.4f})"
            )
        return self

    def _check_model_fields(self):
        if self.model == "mei":
            missing = [
                k
                for k in ("xi", "fx", "fy", "cx", "cy", "width", "height")
                if getattr(self, k) is None
            ]
            extra = [k for k in (*_HYP_KEYS, "body") if getattr(self, k) is not None]
            if missing:
                raise ValueError(f"a mei camera needs {', '.join(missing)}")
        else:
            missing = [k for k in _HYP_KEYS if getattr(self, k) is None]
            extra = [k for k in (*_MEI_KEYS, "mask") if getattr(self, k) is not None]
            if missing:
                raise ValueError(f'field required: {", ".join(missing)} (or "model": "mei")')
        if extra:
            raise ValueError(
                f"{', '.join(extra)} do not belong to a {self.model or 'hyperbolic'} camera"
            )

    def _check_assembly(self, cam):
        if self.assembly is None:
            return
        if self.model == "mei":
            raise ValueError("assembly errors belong to a designed (hyperbolic) camera")
        e = self.assembly.errors()
        if e.is_zero(cam):
            self.assembly = None  # the ideal camera: written back without the key
            return
        if e.eccentricity is not None and abs(e.eccentricity / cam.eccentricity - 1) > MAX_ECC_REL:
            raise ValueError(
                f"assembly eccentricity {e.eccentricity:g} is more than {MAX_ECC_REL:.0%} from "
                f"the ordered {cam.eccentricity:g}"
            )
        if e.rim_radius is not None and abs(e.rim_radius / cam.rim_radius - 1) > MAX_RIM_REL:
            raise ValueError(
                f"assembly rim_radius {e.rim_radius:g} m is more than {MAX_RIM_REL:.0%} from "
                f"the ordered {cam.rim_radius:g} m"
            )
        try:
            BuiltCamera(cam, e)
        except InputError as err:
            raise ValueError(str(err)) from None

    def _check_rotation(self):
        if self.rotation is None:
            if self.axis is None:
                raise ValueError("field required: axis (or rotation)")
            return
        R = np.asarray(self.rotation, dtype=float)
        if (
            not np.all(np.isfinite(R))
            or np.abs(R @ R.T - np.eye(3)).max() > 1e-6
            or (np.linalg.det(R) < 0)
        ):
            raise ValueError("rotation must be a proper rotation matrix (orthonormal, det +1)")
        z = R[:, 2] / np.linalg.norm(R[:, 2])
        if self.axis is None:
            self.axis = tuple(float(x) for x in z)
        elif np.abs(np.asarray(self.axis) - z).max() > 1e-6:
            raise ValueError("axis disagrees with the rotation's third column (z_c)")

    @model_serializer(mode="wrap")
    def _drop_unused(self, handler):
        data = handler(self)
        if self.model == "mei":  # a calibrated camera has no designed mirror
            data.pop("mirror_rim_radius", None)
        if self.assembly is None:  # the ideal camera: no key at all (results stay identical)
            data.pop("assembly", None)
        elif "assembly" in data:
            data["assembly"] = self.assembly.errors().to_dict()  # only what differs from zero
        if self.body is None:  # not modelled: entries stay as they were before the key
            data.pop("body", None)
        return data

    def blind_phi(self) -> float:
        """Half-angle of the cone about the axis hidden by :attr:`body` (0 without one)."""
        if self.body is None:
            return 0.0
        return self.body.blind_phi(self.camera().c)

    def camera(self) -> OmniCamera | MeiCamera:
        """The camera model: :class:`OmniCamera` (designed) or :class:`MeiCamera` (calibrated)."""
        if self.model == "mei":
            d = {k: getattr(self, k) for k in _MEI_KEYS}
            if self.mask is not None:
                d["mask"] = self.mask.model_dump()
            return MeiCamera.from_dict(d)
        return OmniCamera.from_fov(
            self.eccentricity, self.perspective_fov_deg, self.image_size, self.mirror_rim_radius
        )

    def assembly_errors(self) -> AssemblyErrors | None:
        return None if self.assembly is None else self.assembly.errors()

    def built_camera(self) -> OmniCamera | MeiCamera | BuiltCamera:
        """The camera as really built: :class:`BuiltCamera` when the entry carries assembly
        errors, else :meth:`camera` itself (the same object type, so results stay identical)."""
        cam = self.camera()
        if self.assembly is None:
            return cam
        return built_camera(cam, self.assembly_errors())

    def cam2world(self) -> np.ndarray:
        if self.rotation is None:
            return cam2world_from_axis(self.position, self.axis)
        T = np.eye(4)
        T[:3, :3] = np.asarray(self.rotation, dtype=float)
        T[:3, 3] = np.asarray(self.position, dtype=float)
        return T

    # --- the posed camera: world points in, pixels and world rays out (as kornia's
    # PinholeCamera and mrcal's cameramodel carry their pose); every stage goes through these
    def to_camera(self, P_world) -> np.ndarray:
        """World points (n, 3) in this camera's frame (world -> camera: R^T (P - O))."""
        return world_to_camera(self.cam2world(), P_world)

    def _unblind(self, d_cam, camera) -> np.ndarray:
        """(n,) False where camera-frame directions lie in the :attr:`body`'s blind cone."""
        if self.body is None:
            return np.ones(len(d_cam), dtype=bool)
        d = np.asarray(d_cam, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            cphi = d[:, 2] / np.linalg.norm(d, axis=1)
        ok = ~(cphi > math.cos(self.body.blind_phi(camera.c)))
        if self.body.struts:  # the mirror holder's struts (the same rays, one rule)
            ok &= ~self.body.struts_hit(d, camera)
        return ok

    def project(self, P_world, camera=None):
        """(uv (n, 2), ok (n,)) of world points; ``camera``: this entry's model if already
        built (:meth:`camera` builds it anew). With a :attr:`body`, points in its blind cone
        are not ok (NaN)."""
        cam = camera or self.camera()
        P = self.to_camera(P_world)
        uv, ok = cam.project(P)
        if self.body is not None:
            hid = ok & ~self._unblind(P, cam)
            uv[hid] = np.nan
            ok = ok & ~hid
        return uv, ok

    def in_view(self, P_world, camera=None) -> np.ndarray:
        """(n,) True where world points are inside this camera's view (and, with a
        :attr:`body`, outside its blind cone)."""
        cam = camera or self.camera()
        P = self.to_camera(P_world)
        return cam.in_view(P) & self._unblind(P, cam)

    def rays(self, uv, camera=None):
        """(origin (3,), unit world directions (n, 3), ok (n,)) of image points: the
        viewpoint and the viewing rays in world (with a :attr:`body`, rays into its blind
        cone are not ok)."""
        T = self.cam2world()
        cam = camera or self.camera()
        d, ok = cam.unproject(uv)
        if self.body is not None:
            ok = ok & self._unblind(d, cam)
        return T[:3, 3], camera_to_world_dirs(T, d), ok

    @classmethod
    def from_camera(cls, name, camera, cam2world, **extra) -> CameraEntry:
        """Entry of a calibrated camera at a pose (full rotation kept)."""
        T = np.asarray(cam2world, dtype=float)
        fields = camera.to_dict() if isinstance(camera, MeiCamera) else {}
        if isinstance(camera, OmniCamera):
            fields = {
                "eccentricity": camera.eccentricity,
                "perspective_fov_deg": camera.perspective_fov_deg,
                "image_size": camera.image_size,
                "mirror_rim_radius": camera.rim_radius,
            }
        return cls(
            name=name,
            position=tuple(float(x) for x in T[:3, 3]),
            rotation=tuple(tuple(float(x) for x in row) for row in T[:3, :3]),
            **fields,
            **extra,
        )


class Rig(BaseModel):
    model_config = ConfigDict(extra="allow")

    method: str | None = None
    criterion: dict | None = None
    cameras: list[CameraEntry] = Field(min_length=1, max_length=MAX_CAMERAS)

    @model_validator(mode="after")
    def _distinct(self):
        names = [c.name for c in self.cameras]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"camera names must be unique (repeated: {sorted(dup)[0]})")
        P = np.array([c.position for c in self.cameras])
        for i in range(len(P)):
            for j in range(i + 1, len(P)):
                if np.linalg.norm(P[i] - P[j]) < MIN_BASELINE:
                    raise ValueError(f"cameras {names[i]!r} and {names[j]!r} coincide: no baseline")
        return self

    def omni_cameras(self) -> list[OmniCamera]:
        return [c.camera() for c in self.cameras]

    def cam2worlds(self) -> np.ndarray:
        """(N, 4, 4) cam2world transforms."""
        return np.stack([c.cam2world() for c in self.cameras])

    def entry(self, name: str) -> CameraEntry:
        for c in self.cameras:
            if c.name == name:
                return c
        raise InputError(f"rig has no camera named {name!r}")

    def to_json(self) -> str:
        data = self.model_dump(mode="json", exclude_none=True)
        return json.dumps(data, indent=2, allow_nan=False) + "\n"


def parse_rig(data: dict, source: str = "rig") -> Rig:
    return validate(Rig, data, source)


def load_rig(path) -> Rig:
    data = read_json_object(path, "a rig file's JSON object")
    return parse_rig(data, str(path))


def save_rig(rig: Rig, path) -> None:
    """Write atomically: a failed write never leaves half a file behind."""
    write_file_atomic(path, rig.to_json(), kind="rig")

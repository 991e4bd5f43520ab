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
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from scenes.camera import DEFAULT_RIM_RADIUS, OmniCamera, cam2world_from_axis
from scenes.errors import InputError
from scenes.outputs import validate_name, write_file_atomic
from scenes.room import Vec3, validate

#: how far apart two cameras must be, metres, to form a baseline
MIN_BASELINE = 1e-6


class CameraEntry(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1)
    position: Vec3
    axis: Vec3
    eccentricity: float = Field(gt=1)
    perspective_fov_deg: float = Field(gt=0, lt=180)
    image_size: int = Field(ge=16)
    phi_max_deg: float | None = None
    mirror_rim_radius: float = Field(default=DEFAULT_RIM_RADIUS, gt=0)

    @field_validator("name")
    @classmethod
    def _safe_name(cls, v):
        try:
            return validate_name(v, "camera name")
        except InputError as err:
            raise ValueError(str(err)) from None

    @field_validator("position", "axis")
    @classmethod
    def _finite(cls, v):
        if not all(math.isfinite(x) for x in v):
            raise ValueError("must be finite numbers")
        return v

    @field_validator("axis")
    @classmethod
    def _unit(cls, v):
        n = math.sqrt(sum(x * x for x in v))
        if n == 0:
            raise ValueError("optical axis must be non-zero")
        return tuple(x / n for x in v)

    @model_validator(mode="after")
    def _consistent(self):
        cam = self.camera()
        phi = math.degrees(cam.phi_max)
        if self.phi_max_deg is None:
            self.phi_max_deg = phi
        elif abs(self.phi_max_deg - phi) > 0.01:
            raise ValueError(
                f"phi_max_deg {self.phi_max_deg} disagrees with eccentricity and "
                f"perspective_fov_deg (which give {phi:.4f})"
            )
        return self

    def camera(self) -> OmniCamera:
        return OmniCamera.from_fov(
            self.eccentricity, self.perspective_fov_deg, self.image_size, self.mirror_rim_radius
        )

    def cam2world(self) -> np.ndarray:
        return cam2world_from_axis(self.position, self.axis)


class Rig(BaseModel):
    model_config = ConfigDict(extra="allow")

    method: str | None = None
    criterion: dict | None = None
    cameras: list[CameraEntry] = Field(min_length=1)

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
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except OSError as err:
        raise InputError(f"{path}: cannot read ({err.strerror})") from None
    except json.JSONDecodeError as err:
        raise InputError(f"{path}: not valid JSON ({err})") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: a rig file holds a JSON object")
    return parse_rig(data, str(path))


def save_rig(rig: Rig, path) -> None:
    """Write atomically: a failed write never leaves half a file behind."""
    write_file_atomic(path, rig.to_json())

"""Checkerboard targets: geometry, corner coordinates and the targets TOML file.

Board frame: ``n`` is the normal of the patterned side; ``up`` (made orthogonal to ``n``) is
the board's up; ``right = up x n`` is to the right for a viewer facing the pattern. Inner
corner ``(row, col)``, ``row`` counted downward from the top and ``col`` rightward, lies at

    center + (col - (cols-1)/2) * square * right - (row - (rows-1)/2) * square * up

Corners are listed row-major (as OpenCV lists them). The pattern has ``rows+1`` by ``cols+1``
squares; square ``(p, q)`` (``p`` down from the top, ``q`` right from the left) is dark when
``p + q`` is even, so the top-left square is dark. A white border one square wide surrounds
the pattern. Use odd x even corner counts: the pattern then has no 180-degree symmetry.

Targets file (TOML), one table per board::

    [[board]]
    name = "board0"
    rows = 7            # inner corners down
    cols = 10           # inner corners across
    square = 0.1        # metres
    center = [0.0, 1.0, 2.5]
    normal = [0.0, -1.0, 0.0]   # the side with the pattern faces this way
    up = [0.0, 0.0, 1.0]        # optional: direction of the board's up (default world Z)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from scenes.errors import InputError
from scenes.inputs import (
    MAX_BOARDS,
    MAX_COORD_M,
    Int,
    Num,
    Vec3,
    finite,
    finite_within,
    read_toml,
    validate,
)
from scenes.outputs import validate_name

#: width of the white margin around the pattern, in squares
BORDER_SQUARES = 1.0
#: bounds of a targets file: inner corners per side, square size (metres)
MAX_CORNERS = 200
MAX_SQUARE_M = 10.0
MIN_SQUARE_M = 1e-4


@dataclass(frozen=True)
class Checkerboard:
    name: str
    rows: int
    cols: int
    square: float
    center: tuple
    normal: tuple
    up: tuple = (0.0, 0.0, 1.0)

    def __post_init__(self):
        validate_name(self.name, "board name")
        if self.rows < 2 or self.cols < 2:
            raise InputError(f"board {self.name!r}: needs at least 2 x 2 inner corners")
        if not (self.square > 0 and math.isfinite(self.square)):
            raise InputError(f"board {self.name!r}: square must be > 0 metres")
        n = np.asarray(self.normal, dtype=float)
        u = np.asarray(self.up, dtype=float)
        if np.linalg.norm(n) == 0:
            raise InputError(f"board {self.name!r}: normal must be non-zero")
        n = n / np.linalg.norm(n)
        u = u - np.dot(u, n) * n
        if np.linalg.norm(u) < 1e-9:
            raise InputError(f"board {self.name!r}: up must not be parallel to the normal")

    # ---- frame
    def frame(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unit ``right``, ``up``, ``normal`` of the board in world."""
        n = np.asarray(self.normal, dtype=float)
        n = n / np.linalg.norm(n)
        u = np.asarray(self.up, dtype=float)
        u = u - np.dot(u, n) * n
        u /= np.linalg.norm(u)
        return np.cross(u, n), u, n

    @property
    def pattern_half_size(self) -> tuple[float, float]:
        """Half width and half height of the squares' area, metres."""
        return 0.5 * (self.cols + 1) * self.square, 0.5 * (self.rows + 1) * self.square

    @property
    def board_half_size(self) -> tuple[float, float]:
        """Half width and half height including the white border, metres."""
        hw, hh = self.pattern_half_size
        b = BORDER_SQUARES * self.square
        return hw + b, hh + b

    # ---- corners
    def corner_ids(self) -> np.ndarray:
        """(rows*cols, 2) int ``(row, col)``, row-major."""
        r, c = np.meshgrid(np.arange(self.rows), np.arange(self.cols), indexing="ij")
        return np.stack([r.ravel(), c.ravel()], -1)

    def corners_world(self) -> np.ndarray:
        """(rows*cols, 3) float, metres, row-major."""
        right, up, _ = self.frame()
        ids = self.corner_ids()
        x = (ids[:, 1] - (self.cols - 1) / 2.0) * self.square
        y = -(ids[:, 0] - (self.rows - 1) / 2.0) * self.square
        return np.asarray(self.center, dtype=float) + x[:, None] * right + y[:, None] * up

    # ---- extent (pattern and white border)
    def extent_corners(self) -> np.ndarray:
        """(4, 3) the board's outer corners (border included), world metres."""
        right, up, _ = self.frame()
        hw, hh = self.board_half_size
        c = np.asarray(self.center, dtype=float)
        return np.array([c + sx * hw * right + sy * hh * up for sx in (-1, 1) for sy in (-1, 1)])

    def extent_grid(self, n: int) -> np.ndarray:
        """(n*n, 3) points on an ``n`` x ``n`` grid over the board's full extent, world."""
        right, up, _ = self.frame()
        hw, hh = self.board_half_size
        g = np.linspace(-1.0, 1.0, n)
        a, b = np.meshgrid(g, g, indexing="ij")
        P = np.asarray(self.center, float) + (a.ravel() * hw)[:, None] * right
        return P + (b.ravel() * hh)[:, None] * up

    def distance_to(self, P) -> float:
        """The least distance (m) from the points ``P`` (n, 3) to the board's rectangle (its
        white border included)."""
        right, up, n = self.frame()
        X = np.asarray(P, dtype=float).reshape(-1, 3) - np.asarray(self.center, dtype=float)
        hw, hh = self.board_half_size
        dx = np.maximum(np.abs(X @ right) - hw, 0.0)
        dy = np.maximum(np.abs(X @ up) - hh, 0.0)
        return float(np.min(np.sqrt(dx * dx + dy * dy + (X @ n) ** 2)))

    def pose(self) -> np.ndarray:
        """4x4 board -> world: columns right, up, normal (of the patterned side), centre."""
        right, up, n = self.frame()
        T = np.eye(4)
        T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = right, up, n, np.asarray(self.center, float)
        return T

    def covers(self, P, tol: float = 1e-6) -> np.ndarray:
        """(n,) True where points ``P`` lie on the board's extent (within ``tol`` of its
        plane)."""
        right, up, n = self.frame()
        X = np.asarray(P, dtype=float) - np.asarray(self.center, float)
        hw, hh = self.board_half_size
        return (np.abs(X @ n) < tol) & (np.abs(X @ right) <= hw) & (np.abs(X @ up) <= hh)

    def segments_hit(self, origins, P, margin: float = 1e-6) -> np.ndarray:
        """(n,) True where the segment ``origins -> P[i]`` passes through the board's full
        extent (``origins``: (3,) or (n, 3), metres); ``margin``: the relative length at
        both ends of the segment that is not tested."""
        O = np.broadcast_to(np.asarray(origins, dtype=float), np.shape(P))
        d = np.asarray(P, dtype=float) - O
        right, up, n = self.frame()
        c = np.asarray(self.center, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((c - O) @ n) / (d @ n)
        inside_seg = np.isfinite(t) & (t > margin) & (t < 1 - margin)
        X = O + t[:, None] * d - c
        hw, hh = self.board_half_size
        return inside_seg & (np.abs(X @ right) <= hw) & (np.abs(X @ up) <= hh)

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "rows": self.rows,
            "cols": self.cols,
            "square": self.square,
            "center": [float(x) for x in self.center],
            "normal": [float(x) for x in self.normal],
            "up": [float(x) for x in self.up],
        }


class _BoardSpec(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1)
    rows: Int = Field(ge=2, le=MAX_CORNERS)
    cols: Int = Field(ge=2, le=MAX_CORNERS)
    square: Num = Field(ge=MIN_SQUARE_M, le=MAX_SQUARE_M)
    center: Vec3
    normal: Vec3
    up: Vec3 = (0.0, 0.0, 1.0)

    @field_validator("center", "normal", "up")
    @classmethod
    def _finite(cls, v):
        return finite(v)

    @field_validator("center")
    @classmethod
    def _in_reach(cls, v):
        return finite_within(v, MAX_COORD_M, "center (metres)")


class _TargetsFile(BaseModel):
    model_config = ConfigDict(extra="forbid")
    board: list[_BoardSpec] = Field(min_length=1, max_length=MAX_BOARDS)


def parse_targets(data: dict, source: str = "targets") -> list[Checkerboard]:
    spec = validate(_TargetsFile, data, source)
    names = [b.name for b in spec.board]
    if len(set(names)) != len(names):
        raise InputError(f"{source}: board names must be unique")
    return [Checkerboard(**b.model_dump()) for b in spec.board]


def load_targets(path) -> list[Checkerboard]:
    return parse_targets(read_toml(path), str(path))

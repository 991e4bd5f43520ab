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


def ray_hits_boards(origins, targets_pts, boards: list[Checkerboard], skip=None, margin=1e-6):
    """Whether segments ``origins -> targets_pts`` pass through any board (its full extent).

    Parameters
    ----------
    origins : (3,) or (n, 3) float, metres
    targets_pts : (n, 3) float, metres
    boards : boards to test against
    skip : index of a board to ignore (the one the targets lie on), or None
    margin : relative length at both ends of the segment that is not tested

    Returns
    -------
    hit : (n,) bool
    """
    O = np.broadcast_to(np.asarray(origins, dtype=float), np.shape(targets_pts))
    T = np.asarray(targets_pts, dtype=float)
    d = T - O
    hit = np.zeros(len(T), dtype=bool)
    for k, b in enumerate(boards):
        if k == skip:
            continue
        right, up, n = b.frame()
        c = np.asarray(b.center, dtype=float)
        den = d @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = ((c - O) @ n) / den
        inside_seg = np.isfinite(t) & (t > margin) & (t < 1 - margin)
        X = O + t[:, None] * d - c
        hw, hh = b.board_half_size
        inside = (np.abs(X @ right) <= hw) & (np.abs(X @ up) <= hh)
        hit |= inside_seg & inside
    return hit

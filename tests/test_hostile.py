"""Hostile but realistic input, as data: every case is one command line, the files it reads
(made in tmp_path), the exit code, a fragment of the one-line message, and the check that
nothing was written (the --out path does not exist, or holds exactly what it held before).

The CLI runs in-process (``omnistereo.cli.main``); stderr must be exactly one line.
"""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path
from typing import NamedTuple

import pytest

from omnistereo.cli import main
from optimize.tolerance import DEFAULT_SPEC as DEFAULT_TOLERANCES
from scenes.room import EXAMPLES

ROOM_TEXT = (EXAMPLES / "paper-room.toml").read_text()


def _room(old: str = "", new: str = "", extra: str = "") -> str:
    assert old in ROOM_TEXT
    return ROOM_TEXT.replace(old, new) + extra


def _rig(**camera) -> str:
    """A small valid two-camera rig (64 px, so an accidental render is cheap); ``camera``
    overrides keys of the first camera (``_drop`` removes one)."""
    cams = []
    for name, x, ax in (("left", -1.0, 0.5), ("right", 1.0, -0.5)):
        cams.append(
            {
                "name": name,
                "position": [x, -0.5, 1.0],
                "axis": [ax, 1.0, 0.0],
                "eccentricity": 2.0,
                "perspective_fov_deg": 60.0,
                "image_size": 64,
            }
        )
    drop = camera.pop("_drop", None)
    cams[0].update(camera)
    if drop:
        del cams[0][drop]
    return json.dumps({"method": "test", "cameras": cams})


def _targets(**board) -> str:
    b = {
        "name": '"b0"',
        "rows": "7",
        "cols": "10",
        "square": "0.05",
        "center": "[0.0, 1.0, 1.0]",
        "normal": "[0.0, -1.0, 0.0]",
    }
    b.update(board)
    return "[[board]]\n" + "".join(f"{k} = {v}\n" for k, v in b.items())


RIG = _rig()


def _calib(opencv_only: bool = False, **camera) -> str:
    """A valid CALIB.json (as ``omnistereo calibrate`` writes it) of a 64 px camera;
    ``camera`` overrides keys of its ``camera`` (``opencv_only``: only ``opencv_omnidir``,
    whose keys ``o_<key>`` override)."""
    cam = {"model": "mei", "xi": 0.9, "fx": 30.0, "fy": 30.0, "skew": 0.0, "cx": 31.5}
    cam.update(cy=31.5, k1=0.0, k2=0.0, p1=0.0, p2=0.0, width=64, height=64)
    cam["mask"] = {"center": [31.5, 31.5], "radius": 30.0, "dead_radius": 0.0}
    o = {"K": [[30.0, 0.0, 31.5], [0.0, 30.0, 31.5], [0.0, 0.0, 1.0]], "xi": 0.9}
    o.update(D=[0.0, 0.0, 0.0, 0.0], image_size=[64, 64])
    for k, v in camera.items():
        (o if k.startswith("o_") else cam)[k.removeprefix("o_")] = v
    data = {"model": "mei-radtan", "rms_px": 0.1, "size": [64, 64], "opencv_omnidir": o}
    if not opencv_only:
        data["camera"] = cam
    return json.dumps(data)


def _mei_rig(**camera) -> str:
    """The two-camera rig with a calibrated (mei) first camera; ``camera`` overrides its keys."""
    rig = json.loads(RIG)
    c = json.loads(_calib())["camera"]
    c.update(camera)
    rig["cameras"][0] = {"name": "left", "position": [-1.0, -0.5, 1.0], "axis": [0.5, 1, 0], **c}
    return json.dumps(rig)


#: file contents that are not text: made by :func:`_make`
FIFO = ("fifo",)
DIR = ("dir",)
SPARSE = ("sparse", 17 * 2**20)  # over MAX_TEXT_BYTES without using the disk


def _link(target: str) -> tuple:
    return ("symlink", target)


def _export(src: str, fmt: str = "kalibr", out: str = "{t}/o.yaml") -> list[str]:
    return ["export", src, "--format", fmt, "--out", out]


class Case(NamedTuple):
    """One hostile command line and what must come of it."""

    id: str
    argv: list  # the command line; {t} is tmp_path
    files: dict  # {name (may hold a folder): text, bytes, or a node from FIFO, DIR, ...}
    code: int  # the exit status
    frag: str  # a fragment of the one-line message
    out: str  # the path (under tmp_path) that must be as it was
    #: what ``out`` is before the run: "absent" (and after), "file", "dir" (an earlier result
    #: of the same command), "foreign" (a folder of the user's), "hidden" (a folder holding
    #: only .git/ and .env), or another command's result ("evaluate", "tolerance", ...)
    kind: str


CASES = [
    # --- numbers in files: strings and bools are not numbers; bounds; non-finite values
    (
        "fov-string",
        ["design", "{t}/r.toml", "--out", "{t}/o.json"],
        {"r.toml": _room("perspective_fov_deg = 60", 'perspective_fov_deg = "60"')},
        2,
        "valid number",
        "o.json",
        "absent",
    ),
    (
        "size-bool",
        ["design", "{t}/r.toml", "--out", "{t}/o.json"],
        {"r.toml": _room("image_size = 600", "image_size = true")},
        2,
        "valid integer",
        "o.json",
        "absent",
    ),
    (
        "size-float",
        ["design", "{t}/r.toml", "--out", "{t}/o.json"],
        {"r.toml": _room("image_size = 600", "image_size = 600.5")},
        2,
        "image_size",
        "o.json",
        "absent",
    ),
    (
        "size-huge",
        ["design", "{t}/r.toml", "--out", "{t}/o.json"],
        {"r.toml": _room("image_size = 600", "image_size = 20000")},
        2,
        "less than or equal to 8192",
        "o.json",
        "absent",
    ),
    (
        "step-inf",
        ["design", "{t}/r.toml", "--method", "search", "--out", "{t}/o.json"],
        {"r.toml": _room("[placement]", "step = inf\n\n[placement]")},
        2,
        "finite",
        "o.json",
        "absent",
    ),
    (
        "step-tiny",
        ["design", "{t}/r.toml", "--method", "search", "--out", "{t}/o.json"],
        {"r.toml": _room("[placement]", "step = 0.00001\n\n[placement]")},
        2,
        "greater than or equal to 0.0001",
        "o.json",
        "absent",
    ),
    (
        "step-too-many",
        ["design", "{t}/r.toml", "--method", "search", "--out", "{t}/o.json"],
        {"r.toml": _room("[placement]", "step = 0.001\n\n[placement]")},
        2,
        "samples at step 0.001 m",
        "o.json",
        "absent",
    ),
    (
        "box-1e300",
        ["design", "{t}/r.toml", "--out", "{t}/o.json"],
        {"r.toml": _room("max = [5.0, 2.5, 5.0]", "max = [1e300, 2.5, 5.0]")},
        2,
        "within +-10000 m",
        "o.json",
        "absent",
    ),
    (
        "box-nan",
        ["design", "{t}/r.toml", "--out", "{t}/o.json"],
        {"r.toml": _room("max = [5.0, 2.5, 5.0]", "max = [nan, 2.5, 5.0]")},
        2,
        "finite",
        "o.json",
        "absent",
    ),
    (
        "hardware-eps-too-small",
        ["design", "{t}/r.toml", "--method", "search", "--out", "{t}/o.json"],
        {"r.toml": _room("image_size = 600", "image_size = 600\neccentricity = 1.1")},
        2,
        "1/cos(tau_max)",
        "o.json",
        "absent",
    ),
    (
        "points-file-missing",
        ["design", "{t}/r.toml", "--method", "search", "--out", "{t}/o.json"],
        {
            "r.toml": _room(
                "box = { min = [-5.0, 0.0, 0.0], max = [5.0, 2.5, 5.0] }", 'points = "nope.csv"'
            )
        },
        2,
        "cannot read points",
        "o.json",
        "absent",
    ),
    (
        "points-file-fifo",
        ["design", "{t}/r.toml", "--method", "search", "--out", "{t}/o.json"],
        {
            "r.toml": _room(
                "box = { min = [-5.0, 0.0, 0.0], max = [5.0, 2.5, 5.0] }", 'points = "p.csv"'
            ),
            "p.csv": FIFO,
        },
        2,
        "not a regular file",
        "o.json",
        "absent",
    ),
    (
        "points-file-huge",
        ["design", "{t}/r.toml", "--method", "search", "--out", "{t}/o.json"],
        {
            "r.toml": _room(
                "box = { min = [-5.0, 0.0, 0.0], max = [5.0, 2.5, 5.0] }", 'points = "p.csv"'
            ),
            "p.csv": ("sparse", 300 * 2**20),
        },
        2,
        "over the limit of 268,435,456",
        "o.json",
        "absent",
    ),
    (
        "mesh-file-huge",
        ["design", "{t}/r.toml", "--method", "search", "--out", "{t}/o.json"],
        {
            "r.toml": _room(
                "box = { min = [-5.0, 0.0, 0.0], max = [5.0, 2.5, 5.0] }", 'mesh = "m.stl"'
            ),
            "m.stl": ("sparse", 300 * 2**20),
        },
        2,
        "over the limit of 268,435,456",
        "o.json",
        "absent",
    ),
    (
        "mesh-file-dev-zero",
        ["design", "{t}/r.toml", "--method", "search", "--out", "{t}/o.json"],
        {
            "r.toml": _room(
                "box = { min = [-5.0, 0.0, 0.0], max = [5.0, 2.5, 5.0] }", 'mesh = "/dev/zero"'
            ),
        },
        2,
        "not a regular file",
        "o.json",
        "absent",
    ),
    (
        "board-center-1e9",
        ["render", "{t}/rig.json", "--targets", "{t}/t.toml", "--out", "{t}/o"],
        {"rig.json": RIG, "t.toml": _targets(center="[1e9, 1.0, 1.0]")},
        2,
        "within +-10000",
        "o",
        "absent",
    ),
    (
        "region-boxes-union-too-many",  # each box alone is allowed, their union is not
        ["design", "{t}/r.toml", "--method", "search", "--out", "{t}/o.json"],
        {
            "r.toml": _room(
                "box = { min = [-5.0, 0.0, 0.0], max = [5.0, 2.5, 5.0] }",
                "step = 0.015\nboxes = ["
                + ", ".join(
                    f"{{ min = [{x}.0, 0.0, 0.0], max = [{x + 1}.0, 1.0, 1.0] }}" for x in range(10)
                )
                + "]",
            )
        },
        2,
        f"region: about {10 * (round(1 / 0.015) + 1) ** 3:.3g} samples at step 0.015 m",
        "o.json",
        "absent",
    ),
    (
        "room-too-many-obstacles",
        ["design", "{t}/r.toml", "--out", "{t}/o.json"],
        {
            "r.toml": ROOM_TEXT
            + "".join(
                f"\n[[obstacle]]\nbox = {{ min = [0.0, 1.0, {k * 1e-3}], max = [0.1, 1.1, 0.1] }}"
                for k in range(1001)
            )
        },
        2,
        "[obstacle] List should have at most 1000 items",
        "o.json",
        "absent",
    ),
    (
        "rig-too-many-cameras",  # (the pairwise checks would take minutes before)
        _export("{t}/rig.json"),
        {
            "rig.json": json.dumps(
                {
                    "cameras": [
                        {**json.loads(RIG)["cameras"][0], "name": f"c{k}", "position": [k, 0, 1]}
                        for k in range(65)
                    ]
                }
            )
        },
        2,
        "[cameras] List should have at most 64 items",
        "o.yaml",
        "absent",
    ),
    (
        "targets-too-many-boards",
        ["render", "{t}/rig.json", "--targets", "{t}/t.toml", "--out", "{t}/o"],
        {
            "rig.json": RIG,
            "t.toml": "".join(_targets(name=f'"b{k}"') + "\n" for k in range(101)),
        },
        2,
        "[board] List should have at most 100 items",
        "o",
        "absent",
    ),
    (
        "rig-eccentricity-1e300",  # overflowed in the closed forms: exit 1, warnings on stderr
        ["render", "{t}/rig.json", "--out", "{t}/o"],
        {"rig.json": _rig(eccentricity=1e300)},
        2,
        "less than or equal to 1000000",
        "o",
        "absent",
    ),
    (
        "rig-fov-1e-300",  # a focal length of 1e302 px: overflow warnings, a black image
        ["render", "{t}/rig.json", "--out", "{t}/o"],
        {"rig.json": _rig(perspective_fov_deg=1e-300)},
        2,
        "greater than or equal to 1",
        "o",
        "absent",
    ),
    (
        "rig-rim-1e-300",
        ["render", "{t}/rig.json", "--out", "{t}/o"],
        {"rig.json": _rig(mirror_rim_radius=1e-300)},
        2,
        "greater than or equal to 0.0001",
        "o",
        "absent",
    ),
    (
        "room-fov-tiny",
        ["design", "{t}/r.toml", "--out", "{t}/o.json"],
        {"r.toml": _room("perspective_fov_deg = 60", "perspective_fov_deg = 0.5")},
        2,
        "[camera.perspective_fov_deg] Input should be greater than or equal to 1",
        "o.json",
        "absent",
    ),
    (
        "room-eccentricity-huge",
        ["design", "{t}/r.toml", "--out", "{t}/o.json"],
        {"r.toml": _room("image_size = 600", "image_size = 600\neccentricity = 1e300")},
        2,
        "[camera.eccentricity] Input should be less than or equal to 1000000000000",
        "o.json",
        "absent",
    ),
    (
        "room-nested-too-deeply",  # tomllib's RecursionError was an internal error
        ["design", "{t}/r.toml", "--out", "{t}/o.json"],
        {"r.toml": "a = " + "[" * 100000 + "]" * 100000},
        2,
        "not valid TOML (nested too deeply)",
        "o.json",
        "absent",
    ),
    (
        "board-square-1e-300",  # rendered (exit 0) a board of no size
        ["render", "{t}/rig.json", "--targets", "{t}/t.toml", "--out", "{t}/o"],
        {"rig.json": RIG, "t.toml": _targets(square="1e-300")},
        2,
        "[board.0.square] Input should be greater than or equal to 0.0001",
        "o",
        "absent",
    ),
    # --- --out that no write can fix, in every command
    (
        "design-out-is-dir",
        ["design", "{t}/r.toml", "--out", "{t}/o"],
        {"r.toml": ROOM_TEXT},
        2,
        "is a directory",
        "o",
        "dir",
    ),
    (
        "design-out-under-file",
        ["design", "{t}/r.toml", "--out", "{t}/f/o.json"],
        {"r.toml": ROOM_TEXT, "f": "x"},
        2,
        "is not a directory",
        "f",
        "file",
    ),
    (
        "render-out-is-file",
        ["render", "{t}/rig.json", "--out", "{t}/o"],
        {"rig.json": RIG},
        2,
        "not a directory",
        "o",
        "file",
    ),
    (
        "simulate-out-is-file",
        ["simulate", "--table2", "--out", "{t}/o"],
        {},
        2,
        "not a directory",
        "o",
        "file",
    ),
    (
        "evaluate-out-is-file",
        ["evaluate", "{t}/rig.json", "--out", "{t}/o"],
        {"rig.json": RIG},
        2,
        "not a directory",
        "o",
        "file",
    ),
    (
        "calibrate-out-is-dir",
        ["calibrate", "{t}/a.png", "--board", "7x10", "--square", "0.1", "--out", "{t}/o"],
        {"a.png": "not an image"},
        2,
        "is a directory",
        "o",
        "dir",
    ),
    (
        "render-out-holds-its-input",  # never replaced: it holds an input
        ["render", "{t}/rig.json", "--out", "{t}"],
        {"rig.json": RIG},
        2,
        "an input of this command",
        "rig.json",
        "file",
    ),
    (
        "evaluate-out-holds-photos",
        ["evaluate", "{t}/rig.json", "--out", "{t}/photos"],
        {"rig.json": RIG},
        2,
        "is not an omnistereo result",
        "photos",
        "foreign",
    ),
    (
        "simulate-out-holds-photos",
        ["simulate", "--table2", "--out", "{t}/photos"],
        {},
        2,
        "is not an omnistereo result",
        "photos",
        "foreign",
    ),
    # --- names that would become paths
    (
        "cam-name-dotdot",
        ["render", "{t}/rig.json", "--out", "{t}/o"],
        {"rig.json": _rig(name="../../x")},
        2,
        "no path separators",
        "o",
        "absent",
    ),
    (
        "cam-name-abs",
        ["render", "{t}/rig.json", "--out", "{t}/o"],
        {"rig.json": _rig(name="/abs/x")},
        2,
        "no path separators",
        "o",
        "absent",
    ),
    (
        "cam-name-sub",
        ["render", "{t}/rig.json", "--out", "{t}/o"],
        {"rig.json": _rig(name="sub/left")},
        2,
        "no path separators",
        "o",
        "absent",
    ),
    (
        "cam-name-dup",
        ["render", "{t}/rig.json", "--out", "{t}/o"],
        {"rig.json": _rig(name="right")},
        2,
        "unique",
        "o",
        "absent",
    ),
    (
        "board-name-path",
        ["render", "{t}/rig.json", "--targets", "{t}/b.toml", "--out", "{t}/o"],
        {"rig.json": RIG, "b.toml": _targets(name='"../b"')},
        2,
        "no path separators",
        "o",
        "absent",
    ),
    (
        "board-rows-string",
        ["render", "{t}/rig.json", "--targets", "{t}/b.toml", "--out", "{t}/o"],
        {"rig.json": RIG, "b.toml": _targets(rows='"7"')},
        2,
        "valid integer",
        "o",
        "absent",
    ),
    (
        "board-square-bool",
        ["render", "{t}/rig.json", "--targets", "{t}/b.toml", "--out", "{t}/o"],
        {"rig.json": RIG, "b.toml": _targets(square="true")},
        2,
        "valid number",
        "o",
        "absent",
    ),
    (
        "rig-ecc-string",
        ["render", "{t}/rig.json", "--out", "{t}/o"],
        {"rig.json": _rig(eccentricity="2.0")},
        2,
        "valid number",
        "o",
        "absent",
    ),
    (
        "rig-size-huge",
        ["render", "{t}/rig.json", "--out", "{t}/o"],
        {"rig.json": _rig(image_size=100000)},
        2,
        "8192",
        "o",
        "absent",
    ),
    # --- render request bounds (before any work)
    (
        "spp-0",
        ["render", "{t}/rig.json", "--spp", "0", "--out", "{t}/o"],
        {"rig.json": RIG},
        2,
        "--spp",
        "o",
        "absent",
    ),
    (
        "spp-20000",
        ["render", "{t}/rig.json", "--spp", "20000", "--out", "{t}/o"],
        {"rig.json": RIG},
        2,
        "--spp",
        "o",
        "absent",
    ),
    (
        "spp-wavefront",
        ["render", "{t}/rig.json", "--spp", "1000", "--out", "{t}/o"],
        {"rig.json": _rig(image_size=4096)},
        2,
        "2^32",
        "o",
        "absent",
    ),
    (
        "seed-negative",
        ["render", "{t}/rig.json", "--seed", "-1", "--out", "{t}/o"],
        {"rig.json": RIG},
        2,
        "--seed",
        "o",
        "absent",
    ),
    (
        "seed-2^32",
        ["render", "{t}/rig.json", "--seed", "4294967296", "--out", "{t}/o"],
        {"rig.json": RIG},
        2,
        "--seed",
        "o",
        "absent",
    ),
    # --- simulate
    (
        "sim-step-nan",
        ["simulate", "{t}/rig.json", "--room", "{t}/r.toml", "--step", "nan", "--out", "{t}/o"],
        {"rig.json": RIG, "r.toml": ROOM_TEXT},
        2,
        "--step",
        "o",
        "absent",
    ),
    (
        "sim-step-inf",
        ["simulate", "{t}/rig.json", "--room", "{t}/r.toml", "--step", "inf", "--out", "{t}/o"],
        {"rig.json": RIG, "r.toml": ROOM_TEXT},
        2,
        "--step",
        "o",
        "absent",
    ),
    (
        "sim-step-0",
        ["simulate", "{t}/rig.json", "--room", "{t}/r.toml", "--step", "0", "--out", "{t}/o"],
        {"rig.json": RIG, "r.toml": ROOM_TEXT},
        2,
        "--step",
        "o",
        "absent",
    ),
    (
        "sim-step-tiny",
        ["simulate", "{t}/rig.json", "--room", "{t}/r.toml", "--step", "0.001", "--out", "{t}/o"],
        {"rig.json": RIG, "r.toml": ROOM_TEXT},
        2,
        "samples",
        "o",
        "absent",
    ),
    (
        "sim-reps-0",
        ["simulate", "--table2", "--reps", "0", "--out", "{t}/o"],
        {},
        2,
        "--reps",
        "o",
        "absent",
    ),
    (
        "sim-seed-neg",
        ["simulate", "--table1", "--seed", "-5", "--out", "{t}/o"],
        {},
        2,
        "--seed",
        "o",
        "absent",
    ),
    (
        "sim-no-overlap",
        ["simulate", "{t}/rig.json", "--room", "{t}/r.toml", "--out", "{t}/o"],
        {
            "rig.json": RIG,
            "r.toml": _room(
                "min = [-5.0, 0.0, 0.0], max = [5.0, 2.5, 5.0]",
                "min = [-5.0, -9.0, 0.0], max = [5.0, -8.0, 5.0]",
            ),
        },
        2,
        "no point is seen",
        "o",
        "dir",
    ),
    # --- evaluate
    (
        "eval-seed-big",
        ["evaluate", "{t}/rig.json", "--seed", "4294967296", "--out", "{t}/o"],
        {"rig.json": RIG},
        2,
        "--seed",
        "o",
        "absent",
    ),
    (
        "eval-spp-0",
        ["evaluate", "{t}/rig.json", "--spp", "0", "--out", "{t}/o"],
        {"rig.json": RIG},
        2,
        "--spp",
        "o",
        "dir",
    ),
    (
        "eval-room-spp-huge",  # refused before the design, not after it
        ["evaluate", "{t}/r.toml", "--spp", "5000", "--out", "{t}/o"],
        {"r.toml": ROOM_TEXT},
        2,
        "--spp",
        "o",
        "absent",
    ),
    (
        "eval-room-wavefront",
        ["evaluate", "{t}/r.toml", "--spp", "4000", "--out", "{t}/o"],
        {"r.toml": _room("image_size = 600", "image_size = 2000")},
        2,
        "2^32",
        "o",
        "absent",
    ),
    (
        "eval-mesh-mode-spp-0",  # evaluate has --mode (the no-JIT advice names it)
        ["evaluate", "{t}/rig.json", "--mode", "mesh", "--spp", "0", "--out", "{t}/o"],
        {"rig.json": RIG},
        2,
        "--spp",
        "o",
        "absent",
    ),
    (
        "eval-one-camera",
        ["evaluate", "{t}/rig.json", "--out", "{t}/o"],
        {"rig.json": json.dumps({"cameras": json.loads(RIG)["cameras"][:1]})},
        2,
        "at least two cameras",
        "o",
        "dir",
    ),
    # --- issue 18: a result is replaced only by the command that made it; datasets never
    (
        "preview-over-dataset",
        ["preview", "{t}/r.toml", "--no-render", "--out", "{t}/o"],
        {"r.toml": ROOM_TEXT},
        2,
        "is a dataset",
        "o",
        "dataset",
    ),
    (
        "design-preview-over-dataset",
        ["design", "{t}/r.toml", "--preview", "{t}/o"],
        {"r.toml": ROOM_TEXT},
        2,
        "is a dataset",
        "o",
        "dataset",
    ),
    (
        "render-inside-dataset",
        ["render", "{t}/rig.json", "--out", "{t}/o/samples/extra"],
        {"rig.json": RIG},
        2,
        "is inside the dataset",
        "o",
        "dataset",
    ),
    (
        "export-inside-dataset",
        _export("{t}/rig.json", out="{t}/o/cams.yaml"),
        {"rig.json": RIG},
        2,
        "is inside the dataset",
        "o",
        "dataset",
    ),
    (
        "render-over-dataset",
        ["render", "{t}/rig.json", "--out", "{t}/o"],
        {"rig.json": RIG},
        2,
        "is a dataset",
        "o",
        "dataset",
    ),
    (
        "evaluate-over-dataset",
        ["evaluate", "{t}/rig.json", "--out", "{t}/o"],
        {"rig.json": RIG},
        2,
        "is a dataset",
        "o",
        "dataset",
    ),
    (
        "simulate-over-dataset",
        ["simulate", "--table2", "--out", "{t}/o"],
        {},
        2,
        "is a dataset",
        "o",
        "dataset",
    ),
    (
        "render-over-manifest-only",  # a dataset whose dataset.json was never written
        ["render", "{t}/rig.json", "--out", "{t}/o"],
        {"rig.json": RIG},
        2,
        "is a dataset",
        "o",
        "manifest",
    ),
    (
        "render-over-dataset-sample",
        ["render", "{t}/rig.json", "--out", "{t}/o"],
        {"rig.json": RIG},
        2,
        "holds a sample result",
        "o",
        "sample",
    ),
    (
        "render-over-preview",
        ["render", "{t}/rig.json", "--out", "{t}/o"],
        {"rig.json": RIG},
        2,
        "holds a preview result",
        "o",
        "preview",
    ),
    (
        "preview-over-render",
        ["preview", "{t}/rig.json", "--no-render", "--out", "{t}/o"],
        {"rig.json": RIG},
        2,
        "holds a render result",
        "o",
        "render",
    ),
    (
        "simulate-over-evaluate",
        ["simulate", "--table2", "--out", "{t}/o"],
        {},
        2,
        "holds a evaluate result",
        "o",
        "evaluate",
    ),
    (
        "export-over-a-rig",
        _export("{t}/c.json", out="{t}/rig.json"),
        {"c.json": _calib(), "rig.json": RIG},
        2,
        "holds a rig result",
        "rig.json",
        "file",
    ),
    (
        "export-over-a-calibration",
        _export("{t}/rig.json", out="{t}/c.json"),
        {"c.json": _calib(), "rig.json": RIG},
        2,
        "holds a calibration result",
        "c.json",
        "file",
    ),
    (
        "design-over-a-calibration",
        ["design", "{t}/r.toml", "--out", "{t}/c.json"],
        {"c.json": _calib(), "r.toml": ROOM_TEXT},
        2,
        "holds a calibration result (made by omnistereo calibrate)",
        "c.json",
        "file",
    ),
    # --- outputs that are not files or folders; outputs that are inputs
    (
        "export-out-dev-null",
        _export("{t}/c.json", out="/dev/null"),
        {"c.json": _calib()},
        2,
        "is a character device",
        "/dev/null",
        "node",
    ),
    (
        "export-out-fifo",
        _export("{t}/c.json", out="{t}/f"),
        {"c.json": _calib(), "f": FIFO},
        2,
        "is a FIFO",
        "f",
        "node",
    ),
    (
        "export-out-symlink",  # the link would be replaced by a file, its target left stale
        _export("{t}/c.json", out="{t}/l.yaml"),
        {"c.json": _calib(), "t.yaml": "earlier", "l.yaml": _link("t.yaml")},
        2,
        "is a symbolic link",
        "l.yaml",
        "node",
    ),
    (
        "design-out-symlink",
        ["design", "{t}/r.toml", "--out", "{t}/l.json"],
        {"r.toml": ROOM_TEXT, "t.json": "{}", "l.json": _link("t.json")},
        2,
        "is a symbolic link",
        "l.json",
        "node",
    ),
    (
        "render-out-symlink-to-dir",
        ["render", "{t}/rig.json", "--out", "{t}/l"],
        {"rig.json": RIG, "l": _link("o")},
        2,
        "is a symbolic link",
        "o",
        "dir",
    ),
    (
        "design-out-is-its-room",
        ["design", "{t}/r.toml", "--out", "{t}/r.toml"],
        {"r.toml": ROOM_TEXT},
        2,
        "is also an input",
        "r.toml",
        "file",
    ),
    (
        "export-out-is-its-input",
        _export("{t}/c.json", out="{t}/c.json"),
        {"c.json": _calib()},
        2,
        "is also an input",
        "c.json",
        "file",
    ),
    (
        "export-out-is-its-input-by-dotdot",
        _export("{t}/c.json", out="{t}/d/../c.json"),
        {"c.json": _calib(), "d": DIR},
        2,
        "is also an input",
        "c.json",
        "file",
    ),
    (
        "export-out-is-its-input-by-alias",
        _export("{t}/c.json", out="{t}/a/c.json"),
        {"c.json": _calib(), "a": _link(".")},
        2,
        "is also an input",
        "c.json",
        "file",
    ),
    # --- reads with a bound; text that is not UTF-8
    (
        "room-dev-zero",
        ["design", "/dev/zero", "--out", "{t}/o.json"],
        {},
        2,
        "over the limit of 16,777,216",
        "o.json",
        "absent",
    ),
    (
        "room-huge",
        ["design", "{t}/r.toml", "--out", "{t}/o.json"],
        {"r.toml": SPARSE},
        2,
        "over the limit of 16,777,216",
        "o.json",
        "absent",
    ),
    (
        "room-fifo",  # never opened for a blocking read
        ["design", "{t}/r.toml", "--out", "{t}/o.json"],
        {"r.toml": FIFO},
        2,
        "not a regular file",
        "o.json",
        "absent",
    ),
    (
        "room-latin-1",
        ["design", "{t}/r.toml", "--out", "{t}/o.json"],
        {"r.toml": ("# Raum f\u00fcr die Kameras\n" + ROOM_TEXT).encode("latin-1")},
        2,
        "not UTF-8 text (byte 0xfc",
        "o.json",
        "absent",
    ),
    (
        "room-binary",
        ["design", "{t}/r.toml", "--out", "{t}/o.json"],
        {"r.toml": bytes(range(256))},
        2,
        "not UTF-8 text",
        "o.json",
        "absent",
    ),
    (
        "room-nul",
        ["design", "{t}/r.toml", "--out", "{t}/o.json"],
        {"r.toml": b"\x00\x01\x02[camera]"},
        2,
        "not valid TOML",
        "o.json",
        "absent",
    ),
    (
        "dataset-spec-dev-zero",
        ["dataset", "/dev/zero", "--out", "{t}/o", "--no-progress"],
        {},
        2,
        "over the limit",
        "o",
        "absent",
    ),
    (
        "calib-dev-zero",
        _export("/dev/zero"),
        {},
        2,
        "over the limit",
        "o.yaml",
        "absent",
    ),
    (
        "calib-huge",
        _export("{t}/c.json"),
        {"c.json": SPARSE},
        2,
        "over the limit",
        "o.yaml",
        "absent",
    ),
    (
        "rig-latin-1",
        ["render", "{t}/rig.json", "--out", "{t}/o"],
        {"rig.json": RIG.replace('"test"', '"t\u00e9st"').encode("latin-1")},
        2,
        "not UTF-8",
        "o",
        "absent",
    ),
    # --- the CALIB and rig schema that export reads
    (
        "calib-width-nan",
        _export("{t}/c.json"),
        {"c.json": _calib().replace('"width": 64', '"width": NaN')},
        2,
        "NaN is not a number JSON allows",
        "o.yaml",
        "absent",
    ),
    (
        "calib-width-1e309",
        _export("{t}/c.json"),
        {"c.json": _calib().replace('"width": 64', '"width": 1e309')},
        2,
        "[camera.width] Input should be a valid integer",
        "o.yaml",
        "absent",
    ),
    (
        "calib-width-float",
        _export("{t}/c.json"),
        {"c.json": _calib(width=64.5)},
        2,
        "[camera.width]",
        "o.yaml",
        "absent",
    ),
    (
        "calib-mask-string",
        _export("{t}/c.json"),
        {"c.json": _calib(mask="circle")},
        2,
        "[camera.mask]",
        "o.yaml",
        "absent",
    ),
    (
        "calib-mask-unknown-key",
        _export("{t}/c.json"),
        {"c.json": _calib(mask={"center": [31.5, 31.5], "radius": 30.0, "rim": 2.0})},
        2,
        "[camera.mask.rim] unknown key",
        "o.yaml",
        "absent",
    ),
    (
        "calib-mask-radius-string",
        _export("{t}/c.json"),
        {"c.json": _calib(mask={"center": [31.5, 31.5], "radius": "30"})},
        2,
        "[camera.mask.radius]",
        "o.yaml",
        "absent",
    ),
    (
        "calib-unknown-model",
        _export("{t}/c.json"),
        {"c.json": _calib(model="kannala-brandt")},
        2,
        "[camera.model] Input should be 'mei'",
        "o.yaml",
        "absent",
    ),
    (
        "calib-camera-not-object",
        _export("{t}/c.json"),
        {"c.json": json.dumps({**json.loads(_calib()), "camera": [0.9, 30.0]})},
        2,
        "[camera]",
        "o.yaml",
        "absent",
    ),
    (
        "calib-short-D",
        _export("{t}/c.json"),
        {"c.json": _calib(opencv_only=True, o_D=[0.1, 0.0])},
        2,
        "[opencv_omnidir.D.2] missing",
        "o.yaml",
        "absent",
    ),
    (
        "calib-K-not-3x3",
        _export("{t}/c.json"),
        {"c.json": _calib(opencv_only=True, o_K=[[30.0, 0.0, 31.5], [0.0, 30.0, 31.5]])},
        2,
        "[opencv_omnidir.K.2] missing",
        "o.yaml",
        "absent",
    ),
    (
        "calib-opencv-xi-huge",
        _export("{t}/c.json"),
        {"c.json": _calib(opencv_only=True, o_xi=1e300)},
        2,
        "[xi] Input should be less than or equal to 100",
        "o.yaml",
        "absent",
    ),
    (
        "calib-xi-huge",
        _export("{t}/c.json"),
        {"c.json": _calib(xi=1e300)},
        2,
        "[camera.xi] Input should be less than or equal to 100",
        "o.yaml",
        "absent",
    ),
    (
        "calib-k1-huge",
        _export("{t}/c.json"),
        {"c.json": _calib(k1=1e300)},
        2,
        "[camera.k1]",
        "o.yaml",
        "absent",
    ),
    (
        "calib-fx-inf",
        _export("{t}/c.json"),
        {"c.json": _calib().replace('"fx": 30.0', '"fx": 1e309')},
        2,
        "[camera.fx]",
        "o.yaml",
        "absent",
    ),
    (
        "calib-name-newline",  # names enter here too: the name rule refuses control characters
        _export("{t}/c.json"),
        {"c.json": json.dumps({**json.loads(_calib()), "name": "cam\nrostopic: /x"})},
        2,
        "camera name",
        "o.yaml",
        "absent",
    ),
    (
        "calib-no-camera",
        _export("{t}/c.json"),
        {"c.json": json.dumps({"rms_px": 0.1})},
        2,
        "no camera",
        "o.yaml",
        "absent",
    ),
    (
        "rig-position-1e9",
        _export("{t}/rig.json"),
        {"rig.json": _rig(position=[1e9, 0.0, 1.0])},
        2,
        "within +-10000",
        "o.yaml",
        "absent",
    ),
    (
        "rig-mei-mask-string",
        _export("{t}/rig.json"),
        {"rig.json": _mei_rig(mask="circle")},
        2,
        "cameras.0.mask",
        "o.yaml",
        "absent",
    ),
    (
        "rig-mei-width-nan",
        _export("{t}/rig.json"),
        {"rig.json": _mei_rig(width=float("nan"))},
        2,
        "not a number JSON allows",
        "o.yaml",
        "absent",
    ),
    (
        "rig-mei-fx-1e-300",  # was an internal error (ZeroDivisionError) in the render
        ["render", "{t}/rig.json", "--out", "{t}/o"],
        {"rig.json": _mei_rig(fx=1e-300)},
        2,
        "[cameras.0.fx] Input should be greater than or equal to 1",
        "o",
        "absent",
    ),
    (
        "rig-mei-k1-huge",
        _export("{t}/rig.json"),
        {"rig.json": _mei_rig(k1=1e300)},
        2,
        "cameras.0.k1",
        "o.yaml",
        "absent",
    ),
    (
        "rig-camera-not-object",
        _export("{t}/rig.json"),
        {"rig.json": json.dumps({"cameras": ["left", "right"]})},
        2,
        "cameras.0",
        "o.yaml",
        "absent",
    ),
    (
        "rig-unknown-model",
        _export("{t}/rig.json"),
        {"rig.json": _mei_rig(model="kannala")},
        2,
        "cameras.0.model",
        "o.yaml",
        "absent",
    ),
]
CASES = [Case(*c) for c in CASES]

#: a small valid dataset spec; ``extra`` appends tables or keys
_SPEC = """[dataset]
samples = 1
image_size = 64
spp = 4
[rig]
cameras = 2
"""
_CAL = ["--board", "7x10", "--square", "0.05"]
_RIG2 = ["calibrate-rig", "--camera", "l", "{t}/a.png", "--camera", "r"]  # + r's images
_IMGS = {"a.png": b"not decoded", "b.png": b"not decoded either"}
_ROOM = str(EXAMPLES / "paper-room.toml")


def _rig_n(n: int) -> str:
    rig = json.loads(RIG)
    base = rig["cameras"][0]
    rig["cameras"] = [{**base, "name": f"c{k}", "position": [k - 3.0, -0.5, 1.0]} for k in range(n)]
    return json.dumps(rig)


def _rig_names(a: str, b: str) -> str:
    rig = json.loads(RIG)
    rig["cameras"][0]["name"], rig["cameras"][1]["name"] = a, b
    return json.dumps(rig)


# --- an output is never, holds no, and lies inside no input or other command's result; a
# folder is empty only when it holds nothing; every key typed; arguments checked first
CASES += [
    Case(
        "calibrate-out-is-an-image",
        ["calibrate", "{t}/a.png", "{t}/b.png", *_CAL, "--out", "{t}/a.png"],
        _IMGS,
        2,
        "is also an input",
        "a.png",
        "file",
    ),
    Case(
        "calibrate-out-is-a-hard-link-to-an-image",
        ["calibrate", "{t}/a.png", "{t}/b.png", *_CAL, "--out", "{t}/h.png"],
        {**_IMGS, "h.png": ("hardlink", "a.png")},
        2,
        "is also an input",
        "h.png",
        "file",
    ),
    Case(
        "calibrate-rig-out-is-an-image",
        [*_RIG2, "{t}/b.png", *_CAL, "--out", "{t}/b.png"],
        _IMGS,
        2,
        "is also an input",
        "b.png",
        "file",
    ),
    Case(
        "simulate-out-holds-its-room",
        ["simulate", "{t}/rig.json", "--room", "{t}/o/room.toml", "--out", "{t}/o"],
        {"rig.json": RIG, "o/room.toml": ROOM_TEXT},
        2,
        "an input of this command",
        "o",
        "dir",
    ),
    Case(
        "tolerance-out-holds-its-spec",
        ["tolerance", "{t}/rig.json", "--spec", "{t}/o/tol.toml", "--out", "{t}/o"],
        {"rig.json": RIG, "o/tol.toml": DEFAULT_TOLERANCES.read_text()},
        2,
        "an input of this command",
        "o",
        "dir",
    ),
    *(
        Case(
            f"{argv[0]}{'-' + argv[-3].strip('-') if argv[-3].startswith('--') else ''}"
            "-over-only-hidden-files",
            argv,
            files,
            2,
            "is not an omnistereo result",
            "o",
            "hidden",
        )
        for argv, files in (
            (["render", "{t}/rig.json", "--out", "{t}/o"], {"rig.json": RIG}),
            (["simulate", "--table2", "--out", "{t}/o"], {}),
            (["evaluate", "{t}/rig.json", "--out", "{t}/o"], {"rig.json": RIG}),
            (["preview", _ROOM, "--no-render", "--out", "{t}/o"], {}),
            (["tolerance", "{t}/rig.json", "--trials", "0", "--out", "{t}/o"], {"rig.json": RIG}),
            (
                ["calibrate", "{t}/a.png", *_CAL, "--out", "{t}/c.json", "--report", "{t}/o"],
                _IMGS,
            ),
            (
                [*_RIG2, "{t}/b.png", *_CAL, "--out", "{t}/r.json", "--report", "{t}/o"],
                _IMGS,
            ),
            (["design", _ROOM, "--preview", "{t}/o", "--sensor-mm", "5"], {}),
        )
    ),
    *(
        Case(f"{name}-inside-{kind}", argv, files, 2, frag, "o", kind)
        for name, argv, files, kind, frag in (
            (
                "render",
                ["render", "{t}/rig.json", "--out", "{t}/o/render"],
                {"rig.json": RIG},
                "evaluate",
                "a result of omnistereo evaluate",
            ),
            (
                "design",
                ["design", _ROOM, "--out", "{t}/o/rig.json"],
                {},
                "evaluate",
                "a result of omnistereo evaluate",
            ),
            (
                "design",
                ["design", _ROOM, "--out", "{t}/o/rig.json"],
                {},
                "tolerance",
                "a result of omnistereo tolerance",
            ),
            (
                "export",
                _export("{t}/rig.json", out="{t}/o/report.md"),
                {"rig.json": RIG},
                "evaluate",
                "a result of omnistereo evaluate",
            ),
            (
                "calibrate",
                ["calibrate", "{t}/a.png", *_CAL, "--out", "{t}/o/calibration_report.json"],
                _IMGS,
                "calibration-report",
                "a result of omnistereo calibrate --report",
            ),
            (
                "evaluate",
                ["evaluate", "{t}/rig.json", "--out", "{t}/o/render/.."],
                {"rig.json": RIG},
                "evaluate",
                "ends in '..'",
            ),
        )
    ),
    Case(
        "render-names-a-and-a_depth",
        ["render", "{t}/rig.json", "--out", "{t}/o"],
        {"rig.json": _rig_names("left", "left_depth")},
        2,
        "would write left_depth.exr, which 'left' also writes",
        "o",
        "absent",
    ),
    Case(
        "render-names-equal-but-for-case",
        ["render", "{t}/rig.json", "--out", "{t}/o"],
        {"rig.json": _rig_names("left", "LEFT")},
        2,
        "which 'left' also writes",
        "o",
        "absent",
    ),
    *(
        Case(
            f"dataset-{key}-{value.strip(chr(34))}{'-string' if value[0] == chr(34) else ''}",
            ["dataset", "{t}/s.toml", "--out", "{t}/o"],
            {"s.toml": _SPEC + f"[{table}]\n{key} = {value}\n" + extra},
            2,
            f"[{table}.{key}]",
            "o",
            "absent",
        )
        for table, key, value, extra in (
            ("sensor", "monochrome", '"yes"', ""),
            ("sensor", "monochrome", "1", ""),
            ("lighting", "path_noise", '"0.1"', 'mode = "path"\n'),
            ("lighting", "path_noise", "true", 'mode = "path"\n'),
            ("lighting", "visible_lights", "1", ""),
        )
    ),
    Case(
        "dataset-frame-with-struts",
        ["dataset", "{t}/s.toml", "--out", "{t}/o"],
        {
            "s.toml": _SPEC.replace(
                "cameras = 2",
                "cameras = 2\nbody = { diameter = 0.03, struts = 3, strut_diameter = 0.003 }",
            ).replace("image_size = 64\n", "")
            + "[frame]\nwidth = 120\nheight = 90\nrim_px = 44.0\n"
        },
        2,
        "does not take body.struts",
        "o",
        "absent",
    ),
    Case(
        "calibrate-rig-one-image-for-two-cameras",
        [*_RIG2, "{t}/a.png", *_CAL, "--out", "{t}/r.json"],
        _IMGS,
        2,
        "given to camera 'l' and to camera 'r'",
        "r.json",
        "absent",
    ),
    *(
        Case(
            f"calibrate-rig-world-board-{wb}",
            [
                "calibrate-rig",
                "--camera",
                "l",
                "{t}/a.png",
                "--camera",
                "r",
                "{t}/b.png",
                *_CAL,
                "--world-board",
                wb,
                "--out",
                "{t}/r.json",
            ],
            {},
            2,
            "--world-board must be a view index in 0..0",
            "r.json",
            "absent",
        )  # no image exists: the argument is checked first
        for wb in ("99", "-1")
    ),
    Case(
        "placement-9-km-away",
        ["design", "{t}/r.toml", "--out", "{t}/o.json"],
        {
            "r.toml": _room(
                "box = { min = [-5.0, -0.5, 2.5], max = [5.0, 0.0, 2.5] }",
                "box = { min = [-5.0, -9000.5, 2.5], max = [5.0, -9000.0, 2.5] }",
            )
        },
        2,
        "too far from the measurement region",
        "o.json",
        "absent",
    ),
    *(
        Case(
            f"calibrate-image-{what}",
            ["calibrate", path, *_CAL, "--out", "{t}/c.json"],
            files,
            2,
            frag,
            "c.json",
            "absent",
        )
        for what, path, files, frag in (
            ("folder", "{t}/d", {"d": DIR}, "is a directory, not an image file"),
            ("dev-zero", "/dev/zero", {}, "is a character device, not an image file"),
            ("fifo", "{t}/f", {"f": FIFO}, "is a FIFO, not an image file"),
        )
    ),
    Case(
        "calibrate-sparse-images-past-memory",
        ["calibrate", "{t}/a.png", "{t}/b.png", *_CAL, "--out", "{t}/c.json"],
        {"a.png": ("sparse", 2**43), "b.png": ("sparse", 2**43)},
        2,
        "(half the memory available)",
        "c.json",
        "absent",
    ),
    Case(
        "preview-rig-of-7-cameras",
        ["preview", _ROOM, "--rig", "{t}/rig.json", "--no-render", "--out", "{t}/o"],
        {"rig.json": _rig_n(7)},
        2,
        "a rig of 2..6 cameras",
        "o",
        "absent",
    ),
    Case(
        "dataset-verify-with-workers",
        ["dataset", "verify", "{t}/D", "--workers", "2"],
        {},
        2,
        "--workers means nothing there",
        "D",
        "absent",
    ),
    Case(
        "argparse-error-names-the-program-once",
        ["render", "{t}/rig.json", "--out", "{t}/o", "--bogus"],
        {"rig.json": RIG},
        2,
        "error: unrecognized arguments: --bogus",
        "o",
        "absent",
    ),
]


#: the file a command's own result holds (what records its kind, scenes.outputs.SIGNATURES)
OWN_FILE = {"render": "labels.json", "evaluate": "report.json", "preview": "preview.json"}
OWN_FILE["simulate"] = "simulation.json"
OWN_FILE.update(tolerance="tolerance.json", calibration_report="calibration_report.json")
OWN_FILE["calibration-report"] = "calibration_report.json"


def _make(tmp_path: Path, files: dict, out: str, kind: str, command: str = "render"):
    for name, content in files.items():
        f = tmp_path / name
        f.parent.mkdir(parents=True, exist_ok=True)
        if content == FIFO:
            os.mkfifo(f)
        elif content == DIR:
            f.mkdir()
        elif isinstance(content, tuple) and content[0] == "symlink":
            f.symlink_to(content[1])
        elif isinstance(content, tuple) and content[0] == "hardlink":
            os.link(tmp_path / content[1], f)
        elif isinstance(content, tuple) and content[0] == "sparse":
            with open(f, "wb") as fh:
                fh.truncate(content[1])
        elif isinstance(content, bytes):
            f.write_bytes(content)
        else:
            f.write_text(content)
    p = tmp_path / out
    if kind == "dir":  # an earlier result of the same command: may be replaced
        p.mkdir(exist_ok=True)
        (p / OWN_FILE.get(command, "labels.json")).write_text("{}")
        (p / "earlier.txt").write_text("an earlier result")
    elif kind in ("dataset", "manifest"):  # a dataset (or one whose dataset.json is missing)
        (p / "samples" / "0000000").mkdir(parents=True)
        (p / "samples" / "0000000" / "meta.json").write_text('{"index": 0}')
        (p / "manifest.jsonl").write_text('{"index": 0}\n')
        if kind == "dataset":
            (p / "dataset.json").write_text('{"kind": "dataset"}')
    elif kind in ("sample", "preview", "evaluate", "render"):  # another command's result
        p.mkdir()
        (p / "labels.json").write_text("{}")
        if kind == "sample":
            (p / "meta.json").write_text('{"index": 0}')
        else:
            (p / OWN_FILE[kind]).write_text("{}")
    elif kind in ("tolerance", "calibration-report"):  # another command's result
        p.mkdir()
        (p / OWN_FILE[kind]).write_text("{}")
    elif kind == "hidden":  # a folder of the user's holding only hidden entries
        (p / ".git").mkdir(parents=True)
        (p / ".git" / "HEAD").write_text("ref: refs/heads/main\n")
        (p / ".env").write_text("TOKEN=1\n")
    elif kind == "foreign":  # a folder of the user's: no omnistereo result file in it
        p.mkdir()
        (p / "holiday.jpg").write_bytes(b"precious")
    elif kind == "file" and not p.exists():
        p.write_text("an earlier file")
    return _snapshot(p)


def _snapshot(p: Path):
    """What ``p`` is and holds: bytes of a file, {path: bytes} of a folder, the node (and its
    target's snapshot) of a symlink, FIFO or device; None when absent."""
    if p.is_symlink():
        return ("symlink", os.readlink(p), _snapshot(p.resolve()))
    if not p.exists():
        return None
    st = p.stat()
    if stat.S_ISFIFO(st.st_mode) or stat.S_ISCHR(st.st_mode):
        return ("node", st.st_mode, st.st_rdev)
    if p.is_file():
        return p.read_bytes()
    return {str(q.relative_to(p)): q.read_bytes() for q in p.rglob("*") if q.is_file()} | {
        str(q.relative_to(p)): "folder" for q in p.rglob("*") if q.is_dir()
    }


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_hostile_input(tmp_path, capsys, case):
    argv, code, frag, out = case.argv, case.code, case.frag, case.out
    before = _make(tmp_path, case.files, out, case.kind, argv[0])
    listing = sorted(p.name for p in tmp_path.iterdir())
    argv = [a.replace("{t}", str(tmp_path)) for a in argv]
    assert main(argv) == code
    err = capsys.readouterr().err
    assert err.startswith("omnistereo: error:"), err
    assert err.count("\n") == 1, err  # exactly one line
    assert frag in err, err
    assert _snapshot(tmp_path / out) == before  # nothing written (or the earlier result whole)
    assert sorted(p.name for p in tmp_path.iterdir()) == listing  # no temporaries, no locks


def test_second_writer_is_refused_with_the_pid(tmp_path, capsys):
    """Another process writing the same --out: exit 2, one line naming it, nothing touched."""
    out = tmp_path / "o"
    (tmp_path / "rig.json").write_text(RIG)
    code = (
        "import time; from scenes.outputs import output_lock\n"
        f"with output_lock({str(out)!r}):\n"
        "    print('locked', flush=True); time.sleep(60)\n"
    )
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "locked"
        for argv in (
            ["render", str(tmp_path / "rig.json"), "--out", str(out)],
            ["evaluate", str(tmp_path / "rig.json"), "--out", str(out)],
            ["simulate", "--table2", "--out", str(out)],
        ):
            assert main(argv) == 2
            err = capsys.readouterr().err
            assert err.count("\n") == 1 and f"pid {p.pid}" in err, err
            assert not out.exists()
    finally:
        p.kill()
        p.wait()


def test_console_script_hostile_input_has_no_traceback(tmp_path):
    """The same through the real process (the entry point's exit code and stderr)."""
    (tmp_path / "rig.json").write_text(_rig(name="../../x"))
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "omnistereo.cli",
            "render",
            str(tmp_path / "rig.json"),
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "o").exists()
    shutil.rmtree(tmp_path / "o", ignore_errors=True)


# --- issue 18 end to end: a real dataset is never replaced by another command -------------
TINY_DATASET = """
[dataset]
samples = 1
seed = 11
image_size = 64
spp = 4
outputs = ["png8"]
[rig]
cameras = 2
[scene]
clutter = [0, 1]
[scene.boards]
rows = [4, 5]
cols = [5, 6]
square = [0.12, 0.18]
distance = [1.3, 1.8]
"""


@pytest.fixture()
def tiny_dataset(tmp_path):
    """A one-sample 64 px dataset made by the real command."""
    spec = tmp_path / "spec.toml"
    spec.write_text(TINY_DATASET)
    out = tmp_path / "D"
    assert main(["dataset", str(spec), "--out", str(out), "--no-progress"]) == 0
    assert (out / "samples" / "0000000" / "meta.json").is_file()
    return spec, out


def test_preview_over_a_dataset_is_refused_and_the_dataset_stays_whole(tiny_dataset, capsys):
    spec, out = tiny_dataset
    before = _snapshot(out)
    capsys.readouterr()
    room = str(EXAMPLES / "paper-room.toml")
    for argv in (
        ["preview", room, "--out", str(out)],
        ["render", str(out.parent / "rig.json"), "--out", str(out)],
    ):
        (out.parent / "rig.json").write_text(RIG)
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "is a dataset" in err, err
        assert _snapshot(out) == before
    assert sorted(p.name for p in out.parent.iterdir()) == ["D", "rig.json", "spec.toml"]
    # the dataset command's own resume still takes it (and finds it complete)
    assert main(["dataset", str(spec), "--out", str(out), "--no-progress"]) == 0
    assert _snapshot(out) == before


def test_a_second_writer_through_a_symlink_is_refused(tiny_dataset, capsys):
    """The first writer holds the dataset's lock; a second run reaching the same folder
    through a symlink to it, or through a symlinked parent, is refused and changes nothing."""
    spec, out = tiny_dataset
    before = _snapshot(out)
    link = out.parent / "link"
    link.symlink_to(out.name)
    alias = out.parent / "alias"
    alias.symlink_to(".")
    code = (
        "import time; from scenes.outputs import output_lock\n"
        f"with output_lock({str(out)!r}):\n"
        "    print('locked', flush=True); time.sleep(60)\n"
    )
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "locked"
        capsys.readouterr()
        for target, frag in ((link, "is a symbolic link"), (alias / "D", f"pid {p.pid}")):
            assert main(["dataset", str(spec), "--out", str(target), "--no-progress"]) == 2
            err = capsys.readouterr().err
            assert err.count("\n") == 1 and frag in err, err
            assert _snapshot(out) == before
    finally:
        p.kill()
        p.wait()
    assert link.is_symlink() and os.readlink(link) == "D"


# --- the strict-input kernel's bounded reads -------------------------------------------------
def test_reads_are_bounded_utf8_and_never_block(tmp_path):
    from scenes.errors import InputError
    from scenes.inputs import read_bytes, read_json_object, read_text

    f = tmp_path / "f"
    f.write_bytes(b"x" * 100)
    assert read_bytes(f, limit=100) == b"x" * 100  # the limit itself is allowed
    with pytest.raises(InputError, match="over the limit of 99"):
        read_bytes(f, limit=99)
    with pytest.raises(InputError, match="over the limit of 1,000"):
        read_bytes("/dev/zero", limit=1000)  # a device: read up to the limit, then refused
    os.mkfifo(tmp_path / "fifo")  # no writer: a blocking open would hang forever
    with pytest.raises(InputError, match="not a regular file"):
        read_bytes(tmp_path / "fifo")
    with pytest.raises(InputError, match="a directory"):
        read_bytes(tmp_path)
    with pytest.raises(InputError, match="cannot read"):
        read_bytes(tmp_path / "missing")
    f.write_bytes("caf\u00e9".encode("latin-1"))
    with pytest.raises(InputError, match="not UTF-8 text \\(byte 0xe9 at offset 3\\)"):
        read_text(f)
    f.write_bytes("caf\u00e9".encode())
    assert read_text(f) == "caf\u00e9"
    for text, frag in (
        ('{"a": NaN}', "NaN is not a number JSON allows"),
        ('{"a": -Infinity}', "-Infinity is not a number JSON allows"),
        ("[" * 100000 + "]" * 100000, "not valid JSON"),
        ("[1]", "expected a JSON object"),
    ):
        f.write_text(text)
        with pytest.raises(InputError, match=frag):
            read_json_object(f)


def test_one_bound_per_quantity():
    """spp and seed bounds mean one thing wherever they are checked."""
    from render.engine import check_render_request
    from scenes.errors import InputError
    from scenes.inputs import MAX_SEED, MAX_SPP, check_seed, check_spp

    assert MAX_SEED == 2**32 - 1  # seeds are 0 <= seed < 2**32
    assert check_spp(MAX_SPP) == MAX_SPP and check_seed(MAX_SEED) == MAX_SEED
    for bad in (0, MAX_SPP + 1, True, 1.0):
        with pytest.raises(InputError, match=str(MAX_SPP)):
            check_spp(bad)
    for bad in (-1, MAX_SEED + 1, False):
        with pytest.raises(InputError, match="2\\*\\*32"):
            check_seed(bad)
    check_render_request([16], MAX_SPP, MAX_SEED)  # the engine takes exactly the same range
    for spp, seed in ((MAX_SPP + 1, 0), (1, MAX_SEED + 1)):
        with pytest.raises(InputError):
            check_render_request([16], spp, seed)

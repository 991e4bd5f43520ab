"""Hostile but realistic input, as data: every case is one command line, the files it reads
(made in tmp_path), the exit code, a fragment of the one-line message, and the check that
nothing was written (the --out path does not exist, or holds exactly what it held before).

The CLI runs in-process (``omnistereo.cli.main``); stderr must be exactly one line.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from omnistereo.cli import main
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

# (id, argv ({t} = tmp_path), files {name: text}, exit code, message fragment, out, out kind)
# out kind: "absent" (must not exist afterwards) or "file"/"dir"/"foreign" (made before: an
# earlier file, an earlier result, a folder of the user's; must be unchanged)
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
        "render-out-holds-its-input",  # never replaced: not an earlier result
        ["render", "{t}/rig.json", "--out", "{t}"],
        {"rig.json": RIG},
        2,
        "is not an omnistereo result",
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
]


def _make(tmp_path: Path, files: dict, out: str, kind: str) -> bytes | dict | None:
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    p = tmp_path / out
    if kind == "dir":
        p.mkdir(exist_ok=True)
        (p / "labels.json").write_text("{}")  # looks like an earlier result: may be replaced
        (p / "earlier.txt").write_text("an earlier result")
    elif kind == "foreign":  # a folder of the user's: no omnistereo result file in it
        p.mkdir()
        (p / "holiday.jpg").write_bytes(b"precious")
    elif kind == "file" and not p.exists():
        p.write_text("an earlier file")
    return _snapshot(p)


def _snapshot(p: Path):
    if not p.exists():
        return None
    if p.is_file():
        return p.read_bytes()
    return {str(q.relative_to(p)): q.read_bytes() for q in p.rglob("*") if q.is_file()}


@pytest.mark.parametrize(
    "argv,files,code,frag,out,kind", [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_hostile_input(tmp_path, capsys, argv, files, code, frag, out, kind):
    before = _make(tmp_path, files, out, kind)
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

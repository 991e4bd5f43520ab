import json
import subprocess
import sys

import pytest

from omnistereo.cli import main
from scenes.room import EXAMPLES

ROOM = str(EXAMPLES / "paper-room.toml")


def test_design_prints_the_table_and_writes_the_rig(tmp_path, capsys):
    out = tmp_path / "rig.json"
    assert main(["design", ROOM, "--method", "bisection", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    for word in ("left", "right", "2.0065", "E_w", "time"):
        assert word in text
    rig = json.loads(out.read_text())
    assert rig["method"] == "bisection"
    assert rig["criterion"]["name"] == "E_w"
    assert [c["name"] for c in rig["cameras"]] == ["left", "right"]


@pytest.mark.parametrize(
    "argv",
    [
        ["design", "missing.toml"],
        ["design", ROOM, "--method", "simplex"],
        ["design"],
        ["frobnicate"],
        [],
        ["design", ROOM, "--method", "bisection", "--criterion", "trace"],
        ["design", ROOM, "--symmetric"],
        ["render", "missing-rig.json", "--out", "/tmp/omnistereo-never"],
        ["render", "missing-rig.json"],
        ["simulate", "--out", "/tmp/omnistereo-never"],
        ["simulate", "--table1", "--table2", "--out", "/tmp/omnistereo-never"],
        ["simulate", "--table2", "--level", "-1", "--out", "/tmp/omnistereo-never"],
        ["evaluate", "room.txt", "--out", "/tmp/omnistereo-never"],
        ["evaluate", ROOM, "--noise-px", "-2", "--out", "/tmp/omnistereo-never"],
        ["calibrate", "a.png", "--board", "7by10", "--square", "0.1", "--out", "/tmp/x.json"],
        ["calibrate", "missing.png", "--board", "7x10", "--square", "0.1", "--out", "/tmp/x.json"],
        ["calibrate", "a.png", "--board", "7x10", "--square", "-1", "--out", "/tmp/x.json"],
    ],
)
def test_bad_input_is_one_line_exit_2(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("omnistereo: error:")
    assert err.count("\n") == 1


def test_bad_room_file_is_exit_2_and_writes_nothing(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(
        open(ROOM).read().replace("perspective_fov_deg = 60", "perspective_fov_deg = 200")
    )
    out = tmp_path / "rig.json"
    assert main(["design", str(bad), "--out", str(out)]) == 2
    assert not out.exists()
    assert "perspective_fov_deg" in capsys.readouterr().err


def test_console_script_exit_codes_and_no_traceback(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "omnistereo.cli", "design", str(tmp_path / "x.toml")],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and r.stderr.count("\n") == 1
    r = subprocess.run(
        [sys.executable, "-m", "omnistereo.cli", "design", ROOM, "--method", "analytic"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert "2.0194" in r.stdout

import json
import subprocess
import sys

import numpy as np
import pytest

from omnistereo.cli import main
from scenes.errors import InputError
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


def _small_rig(size: int = 320):
    from scenes.rig import parse_rig

    cams = [
        {
            "name": name,
            "position": [x, -0.5, 1.0],
            "axis": [ax, 1.0, 0.0],
            "eccentricity": 2.0,
            "perspective_fov_deg": 60.0,
            "image_size": size,
        }
        for name, x, ax in (("left", -0.6, 0.5), ("right", 0.6, -0.5))
    ]
    return parse_rig({"method": "test", "cameras": cams})


def _boards(*centres):
    from scenes.targets import Checkerboard

    return [
        Checkerboard(n, 5, 6, 0.1, (x, y, 1.0), (0.0, -1.0, 0.0))
        for n, (x, y) in zip("ABCD", centres, strict=False)
    ]


def _numbers(rep):
    drop = ("boards_rendered_alone", "detection_ms_per_board_image", "design_seconds")
    return {k: v for k, v in rep.items() if k not in drop}


@pytest.mark.slow
def test_evaluate_renders_boards_alone_only_when_they_hide_each_other(tmp_path):
    """Issue 9.5: without occlusion the joint image gives exactly the per-board numbers."""
    from omnistereo import pipeline

    rig = _small_rig()
    (tmp_path / "rig.json").write_text(rig.to_json())
    apart = _boards((-0.6, 0.4), (0.6, 0.6))
    assert pipeline.occluded_boards(rig, apart) == []
    kw = {"boards": apart, "spp": 4}
    per = pipeline.evaluate(tmp_path / "rig.json", tmp_path / "per", per_board=True, **kw)
    auto = pipeline.evaluate(tmp_path / "rig.json", tmp_path / "auto", **kw)
    assert sorted(p.name for p in (tmp_path / "per" / "render_alone").iterdir()) == ["A", "B"]
    assert not (tmp_path / "auto" / "render_alone").exists()
    assert per["error_3d_m"]["n"] == 60  # both boards measured: the comparison means something
    assert _numbers(per) == _numbers(auto)
    # B behind A from a camera: B alone is rendered and measured from its own image
    behind = _boards((-0.5, 0.5), (0.5, 0.9))
    assert pipeline.occluded_boards(rig, behind) == ["B"]
    rep = pipeline.evaluate(tmp_path / "rig.json", tmp_path / "occ", boards=behind, spp=4)
    assert rep["boards_rendered_alone"] == ["B"]
    assert (tmp_path / "occ" / "render_alone" / "B" / "labels.json").exists()


def test_coplanar_overlapping_boards_count_as_occluded():
    from omnistereo import pipeline

    rig = _small_rig()
    assert pipeline.occluded_boards(rig, _boards((-0.45, 0.5), (0.45, 0.5))) == ["A", "B"]
    assert pipeline.occluded_boards(rig, _boards((-0.75, 0.5), (0.75, 0.5))) == []


def test_render_room_with_boxes_and_points_regions(tmp_path, monkeypatch, capsys):
    """render --room takes every region shape; a points file is read beside the room file."""
    from scenes.room import load_room

    (tmp_path / "rooms").mkdir()
    (tmp_path / "rooms" / "place.csv").write_text("-0.6,-0.5,1.0\n0.6,-0.5,1.0\n")
    room = tmp_path / "rooms" / "r.toml"
    room.write_text(
        "[camera]\nperspective_fov_deg = 60\nimage_size = 64\n"
        "[measurement]\nboxes = [{ min = [-1.0, 0.0, 0.0], max = [0.0, 2.0, 2.0] },"
        " { min = [0.0, 0.0, 0.0], max = [1.0, 3.0, 2.0] }]\n"
        '[placement]\npoints = "place.csv"\n'
    )
    monkeypatch.chdir(tmp_path)  # not the room's folder
    lo, hi = load_room(room).walls(margin=0.5)
    assert np.allclose(lo, [-1.5, -1.0, -0.5]) and np.allclose(hi, [1.5, 3.5, 2.5])
    (tmp_path / "rig.json").write_text(_small_rig(64).to_json())
    argv = ["render", "rig.json", "--room", str(room), "--spp", "1", "--out", "o"]
    assert main(argv) == 0, capsys.readouterr().err
    assert capsys.readouterr().err == ""  # logs go to stdout
    assert json.loads((tmp_path / "o" / "labels.json").read_text())["cameras"].keys() == {
        "left",
        "right",
    }


def test_warnings_are_one_line_each(monkeypatch, capsys):
    import warnings

    import optimize.design

    def noisy(*a, **k):
        warnings.warn("first line\nsecond line", RuntimeWarning, stacklevel=1)
        raise InputError("the real problem")

    monkeypatch.setattr(optimize.design, "design", noisy)
    assert main(["design", ROOM]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert lines == [
        "omnistereo: warning: first line second line",
        "omnistereo: error: the real problem",
    ]


def test_evaluation_boards_skip_planes_the_cameras_see_edge_on(paper_room):
    from omnistereo.pipeline import MIN_GRAZING_DEG, evaluation_boards, grazing_deg
    from optimize.design import design

    rig = design(paper_room, "bisection")
    boards = evaluation_boards(rig, paper_room)
    assert [b.name for b in boards] == ["Y1", "Y2"]
    assert grazing_deg(rig, (0.0, 0.0, 2.5), (0.0, -1.0, 0.0)) < MIN_GRAZING_DEG
    assert min(grazing_deg(rig, b.center, b.normal) for b in boards) >= MIN_GRAZING_DEG
    assert grazing_deg(rig, (0.0, 5.0, 2.5), (1.0, 0.0, 0.0)) < 45  # rays nearly in the plane


def _help(*argv) -> str:
    from omnistereo.cli import build_parser

    p = build_parser(argv[0] if argv else None)
    sub = next(a for a in p._actions if a.dest == "command")  # argparse keeps them here
    return (sub.choices[argv[0]] if argv else p).format_help()


@pytest.mark.parametrize(
    "command, shown",
    [
        ("design", ["(default: bisection)", "(default: E)"]),
        ("evaluate", ["(default: search)", "(default: 16)", "(default: analytic)"]),
        ("preview", ["(default: bisection)", "(default: 16)"]),
        ("render", ["(default: 8)", "(default: analytic)", "(default: multijitter)"]),
        ("simulate", ["(default: gauss)", "(default: 10)", "(default: the room's)"]),
        ("calibrate", ["(default: auto)"]),
        ("tolerance", ["(default: 0)", "(default: 16)", "(default: the room's)"]),
        ("preview", ["(default: none, no focal length)"]),
    ],
)
def test_help_says_each_commands_defaults(command, shown):
    text = " ".join(_help(command).split())
    for s in shown:
        assert s in text, (command, s)


def test_choices_are_the_packages_constants():
    from calibrate.intrinsics import MODELS
    from omnistereo.cli import build_parser
    from omnistereo.commands.calibrate import MODELS as CLI_MODELS
    from optimize.design import METHODS
    from optimize.general import CRITERIA
    from render.scene import SAMPLERS
    from render.settings import MODES
    from render.variants import ALL_VARIANTS

    assert CLI_MODELS == MODELS
    p = build_parser()
    sub = next(a for a in p._actions if a.dest == "command").choices

    def choices(cmd, opt):
        return tuple(next(a for a in sub[cmd]._actions if opt in a.option_strings).choices)

    assert choices("design", "--method") == METHODS == choices("evaluate", "--method")
    assert choices("preview", "--method") == METHODS
    assert choices("design", "--criterion") == CRITERIA
    assert choices("render", "--sampler") == SAMPLERS
    assert choices("render", "--mode") == MODES == choices("evaluate", "--mode")
    assert choices("render", "--variant") == ALL_VARIANTS
    assert choices("calibrate", "--model") == ("auto", *MODELS)


def test_one_command_imports_only_its_own_module():
    code = (
        "import sys; from omnistereo.cli import build_parser; build_parser('export');"
        "print(sorted(m for m in sys.modules if m.startswith('omnistereo.commands.')))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.strip() == "['omnistereo.commands.export']"


def test_help_states_every_default_one_way_in_plain_text():
    """Every option that has a default says it as "(default: X)", and no other way; no
    reStructuredText reaches --help; the top level says how many cameras design takes."""
    import argparse
    import re

    from omnistereo.cli import build_parser

    p = build_parser()
    sub = next(a for a in p._actions if a.dest == "command").choices
    for name, sp in sub.items():
        text = " ".join(sp.format_help().split())
        for a in sp._actions:
            d = a.default
            if a.option_strings and a.dest != "help" and d not in (None, False, argparse.SUPPRESS):
                assert f"(default: {d})" in text, (name, a.option_strings)
        odd = [m for m in re.findall(r"\(?default[^)]*", text) if not m.startswith("(default: ")]
        assert odd == [], (name, odd)
        assert not re.search(r"``|:(func|mod|class|data):", text), name
    top = " ".join(_help().split())
    assert "2 to 6 omni-cameras" in top and "two-omni-camera" not in top


def test_version_and_a_bare_command(capsys):
    from omnistereo.cli import _version

    with pytest.raises(SystemExit) as e:
        from omnistereo.cli import build_parser

        build_parser("").parse_args(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"omnistereo {_version()}"
    assert main([]) == 2  # the commands on stdout, the hint as the one line on stderr
    out, err = capsys.readouterr()
    assert "calibrate-rig" in out and err.count("\n") == 1 and "give a command" in err
    assert main(["--version"]) == 0

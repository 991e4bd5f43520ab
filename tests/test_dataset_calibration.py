"""The shipped calibration example serves calibration (issue 16 item 2): one board per
dataset, poses out to the rim and shared by both cameras; `calibrate` and `calibrate-rig`
on a few of its samples (small size) recover the true intrinsics and baseline within the
README's stated goals (0.5 %, tests/tolerances.py), `calibrate-rig` reports the rig's own
uncertainty and warns when too few views are shared."""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from omnistereo.cli import main
from omnistereo.dataset.scene import calibration_role, scene_of_sample
from omnistereo.dataset.spec import load_spec, parse_spec
from scenes.errors import InputError
from scenes.rig import load_rig
from tests.calibrate_memo import share_calibrations
from tests.tolerances import TOL

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "scenes" / "examples" / "dataset-calibration.toml"
#: small enough for make test, large enough for every camera to find its boards
SIZE, SAMPLES = 320, 10


def _small_spec(tmp_path) -> Path:
    """The shipped example at SIZE px, its rig file by absolute path."""
    text = EXAMPLE.read_text()
    rig = (EXAMPLE.parent / tomllib.loads(text)["rig"]["file"]).resolve()
    text = re.sub(r"(?m)^image_size = \d+", f"image_size = {SIZE}", text)
    text = re.sub(r'(?m)^file = "[^"]*"', f'file = "{rig}"', text)
    p = tmp_path / "cal.toml"
    p.write_text(text)
    return p


def test_calibration_spec_one_board_and_coverage():
    """One board (the spec's size) in every sample; even samples seen whole by both cameras,
    odd ones by their reference camera; corners reach out towards the rim."""
    spec = load_spec(EXAMPLE)
    bs = spec.scene.boards
    radii = []
    for i in range(6):
        sc = scene_of_sample(spec, i)
        (b,) = sc["boards"]
        assert (b.rows, b.cols, b.square) == (bs.rows, bs.cols, bs.square)
        ref, whole = calibration_role(sc["rig"], i)
        from omnistereo.dataset.scene import visibility

        vis = visibility(sc["rig"], [b])
        seen = [c for c, per in vis.items() if per[b.name][1].all()]
        assert ref in seen and (len(seen) >= bs.min_cameras if whole else True)
        uv = vis[ref][b.name][0]
        W = spec.dataset.image_size
        radii.append(np.hypot(uv[:, 0] - (W - 1) / 2, uv[:, 1] - (W - 1) / 2).max() / (W / 2))
    assert max(radii) > 0.8  # towards the rim


def test_calibration_placement_refuses_ranges():
    base = tomllib.loads(EXAMPLE.read_text())
    base["rig"] = {"cameras": 2}
    for key, val in (("square", [0.05, 0.1]), ("count", 2), ("cols", 9)):
        d = json.loads(json.dumps(base))
        d["scene"]["boards"][key] = val
        with pytest.raises(InputError, match=f"boards.{key}|boards.rows x cols"):
            parse_spec(d, "t")


@pytest.mark.slow
def test_calibrate_and_calibrate_rig_on_the_example(tmp_path, capsys, monkeypatch):
    # calibrate-rig's left camera: the fit the calibrate command made on the same images
    hits = share_calibrations(monkeypatch)
    spec = _small_spec(tmp_path)
    out = tmp_path / "C"
    assert main(["dataset", str(spec), "--out", str(out), "--limit", str(SAMPLES)]) == 0
    samples = sorted((out / "samples").iterdir())
    labels = json.loads((samples[0] / "labels.json").read_text())
    truth = load_rig(samples[0] / "rig.json")
    sq = str(labels["targets"][0]["square"])
    board = f"{labels['targets'][0]['rows']}x{labels['targets'][0]['cols']}"
    # exposure uses the range: the image inside the rim is mid-grey on average
    import cv2

    img = cv2.imread(str(samples[0] / "left.png"), cv2.IMREAD_GRAYSCALE)
    assert 60 < img.mean() < 200 and (img == 255).mean() < 0.01
    left = [str(s / "left.png") for s in samples]
    right = [str(s / "right.png") for s in samples]
    cal = tmp_path / "left.json"
    assert main(["calibrate", *left, "--board", board, "--square", sq, "--out", str(cal)]) == 0
    c = json.loads(cal.read_text())
    true = truth.cameras[0].camera()
    assert abs(c["eccentricity"] / true.eccentricity - 1) < TOL["calib_eps_rel"]
    assert abs(c["f"] / true.f - 1) < TOL["calib_f_rel"]
    assert abs(c["xi"] / true.xi - 1) < TOL["calib_eps_rel"]
    rig_out = tmp_path / "rig.json"
    argv = ["calibrate-rig", "--camera", "left", *left, "--camera", "right", *right]
    argv += ["--board", board, "--square", sq]
    capsys.readouterr()
    assert main([*argv, "--out", str(rig_out)]) == 0
    assert len(hits) == 1  # the rig's left camera: the fit `calibrate` made above
    text = capsys.readouterr().out
    assert "warning" not in text
    got = json.loads(rig_out.read_text())
    P = np.array([e.position for e in truth.cameras])
    b_true = float(np.linalg.norm(P[1] - P[0]))
    fit = load_rig(rig_out)
    b_fit = float(np.linalg.norm(fit.cameras[1].cam2world()[:3, 3]))
    assert abs(b_fit - b_true) < TOL["rig_t_m"]
    std = got["calibration"]["rig_std"]
    sb = std[1]["baseline_m"]
    assert 0 < sb < TOL["rig_t_m"] and abs(b_fit - b_true) < 5 * sb  # the rig's own sigma
    assert f"+- {sb:.4f} m" in text
    for e, s in zip(fit.cameras, std, strict=True):
        assert abs(e.camera().xi / true.xi - 1) < TOL["calib_eps_rel"]
        assert s["intrinsics"]["xi"] > 0
    # five samples: fewer shared views than recommended -> one warning line
    few = ["calibrate-rig", "--camera", "left", *left[:5], "--camera", "right", *right[:5]]
    assert main([*few, "--board", board, "--square", sq, "--out", str(tmp_path / "r5.json")]) == 0
    warn = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("warning")]
    assert len(warn) == 1 and "views have the board found by every camera" in warn[0]

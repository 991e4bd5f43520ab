"""calibration-bench: errors against a known truth, other tools' files read back, the page."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from omnistereo import calbench as cb
from omnistereo.cli import main
from scenes.errors import InputError
from scenes.exports import export_text


def _truth():
    return cb.truth_cameras(small=True)["para"]


@pytest.mark.parametrize("fmt", ["opencv", "kalibr"])
def test_another_tools_file_reads_back_as_the_camera_it_holds(tmp_path, fmt):
    t = _truth()
    p = tmp_path / f"cam.{fmt}.yaml"
    p.write_text(export_text([("para", t, np.eye(4))], fmt))
    got = cb.read_result(p)
    assert cb.model_error(t, got, 0.9)["max_px"] < 1e-9
    bad = tmp_path / "bad.yaml"
    bad.write_text("cam0: {camera_model: pinhole}\n")
    with pytest.raises(InputError, match="Kalibr"):
        cb.read_result(bad)


def test_model_error_measures_a_known_offset():
    t = _truth()
    shifted = dataclasses.replace(t, cx=t.cx + 0.5, mask=None)
    e = cb.model_error(t, shifted, 0.9)
    assert e["mean_px"] == pytest.approx(0.5, abs=1e-9) and e["max_px"] == pytest.approx(0.5)
    band = cb.model_error(t, shifted, 0.9, band=(0.5, 1.0))
    assert band["pixels"] < e["pixels"]
    poses = [(np.eye(3), np.array([0.0, 0.0, 1.0]))]
    assert cb.pose_errors(poses, [(np.zeros(3), np.array([0.0, 0.0, 1.002]))])[
        "translation_mm"
    ] == pytest.approx(2.0)


@pytest.mark.slow
def test_bench_writes_its_page_and_scores_a_perfect_tool_at_zero(tmp_path, capsys):
    t = _truth()
    truth_file = tmp_path / "truth.yaml"
    truth_file.write_text(export_text([("para", t, np.eye(4))], "kalibr"))
    out = tmp_path / "B"
    argv = ["calibration-bench", "--small", "--sets", "para", "--views", "3", "--no-opencv"]
    assert main([*argv, "--result", f"perfect:para={truth_file}", "--out", str(out)]) == 0
    rec = json.loads((out / "calibration_bench.json").read_text())
    res = {r["tool"]: r for r in rec["sets"]["para"]["results"]}
    assert res["perfect"]["model_error"]["max_px"] < 1e-9
    ours = next(r for k, r in res.items() if k.startswith("omnistereo"))
    assert ours["views_used"] >= 3 and ours["band_error"]["mean_px"] < 1.0
    assert ours["pose_error"]["views"] == ours["views_used"]
    assert (out / "index.html").is_file() and (out / "para_error.png").is_file()
    assert len(list((out / "sets" / "para").glob("*.png"))) == 3
    assert "index.html" in capsys.readouterr().out
    # bad requests: one line, exit 2, the earlier result kept
    before = (out / "calibration_bench.json").read_bytes()
    for bad in (
        [*argv, "--result", "x:nope=" + str(truth_file)],
        [*argv, "--result", "garbled"],
        [*argv[:3], "marble"],
        [*argv, "--views", "1"],
    ):
        assert main([*bad, "--out", str(out)]) == 2
        assert capsys.readouterr().err.count("\n") == 1
    assert (out / "calibration_bench.json").read_bytes() == before

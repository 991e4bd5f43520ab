"""``calibrate-rig --report DIR``: the page's numbers are the joint fit's (equal to the rig
JSON's), every section is there, the page loads offline in Chromium with no console errors and
its images loaded; the same input gives the same bytes; a bad --report is refused before any
work (exit 2, one line, nothing written); a failure while writing leaves neither the rig JSON
nor the report.

The rig: two cameras (a parabolic-like and a hyperbolic-like Mei camera, 400 x 300), five
synchronized views rendered by :mod:`calibrate.synth`; the second camera's view 2 is covered
(its board not found), so 4 views are shared and the few-shared-views warning is raised."""

from __future__ import annotations

import hashlib
import json
import math
import re
import shutil

import cv2
import numpy as np
import pytest

from calibrate.synth import render_views, ring_poses
from scenes.camera import MeiCamera, ValidMask
from tests.browser import broken_images, offline_tab
from tests.calibrate_memo import share_calibrations

ROWS, COLS, SQ = 6, 9, 0.06
N_VIEWS, COVERED = 5, 2
#: each camera's figures on the page
PER_CAMERA = (
    "residuals", "field", "radius", "rms", "coverage", "density", "mask", "poses", "uncertainty"
)  # fmt: skip


def _cameras():
    c1 = MeiCamera(
        xi=1.0, fx=105.5, fy=106.1, cx=202.4, cy=153.0, k1=-0.04, k2=0.008, p1=2e-4,
        p2=-3e-4, width=400, height=300, mask=ValidMask((202.9, 152.5), 141.0, 24.0),
    )  # fmt: skip
    c2 = MeiCamera(
        xi=0.85, fx=93.3, fy=93.8, cx=198.4, cy=148.7, k1=-0.05, k2=0.01, p1=-1e-4,
        p2=2e-4, width=400, height=300, mask=ValidMask((198.8, 149.2), 137.0, 22.0),
    )  # fmt: skip
    return c1, c2


def _argv(dirs, out, rep=None):
    argv = ["calibrate-rig", "--camera", "left", *dirs[0], "--camera", "right", *dirs[1]]
    argv += ["--board", f"{ROWS}x{COLS}", "--square", str(SQ), "--model", "mei"]
    argv += ["--out", str(out)]
    return argv + (["--report", str(rep)] if rep is not None else [])


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    """The rig calibrated by the CLI with --report; returns a dict: folder, image paths per
    camera, the RigCalibration the command made, the rig JSON and the report's JSON."""
    import calibrate.stereo as S
    from omnistereo.cli import main

    c1, c2 = _cameras()
    T12 = np.eye(4)  # camera 1 -> camera 2
    T12[:3, :3] = cv2.Rodrigues(np.array([0.02, -0.03, 0.05]))[0]
    T12[:3, 3] = [-0.25, 0.02, 0.01]
    p1 = ring_poses(N_VIEWS, math.radians(55), math.radians(70), 0.8, seed=8)
    p2 = [(T12[:3, :3] @ R, T12[:3, :3] @ t + T12[:3, 3]) for R, t in p1]
    hide = [None] * N_VIEWS
    hide[COVERED] = [(0, 0, 400, 300)]
    sets = [
        render_views(c1, p1, ROWS, COLS, SQ, ss=2, seed=1),
        render_views(c2, p2, ROWS, COLS, SQ, ss=2, seed=2, occluders=hide),
    ]
    d = tmp_path_factory.mktemp("rig_report")
    dirs = []
    for name, ims in zip(("left", "right"), sets, strict=True):
        (d / name).mkdir()
        for k, im in enumerate(ims):
            cv2.imwrite(str(d / name / f"{k:02d}.png"), im)
        dirs.append([str(d / name / f"{k:02d}.png") for k in range(len(ims))])
    made = {}
    original = S.calibrate_rig

    def spy(*a, **kw):
        made["rc"] = original(*a, **kw)
        return made["rc"]

    out, rep = d / "rig.json", d / "report"
    fits: dict = {}  # each camera's own calibrate() fit, for the rerun (calibrate_memo)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(S, "calibrate_rig", spy)
        share_calibrations(mp, fits)
        assert main(_argv(dirs, out, rep)) == 0
    return {
        "fits": fits,
        "dir": d,
        "paths": dirs,
        "rc": made["rc"],
        "rig": json.loads(out.read_text()),
        "rep": json.loads((rep / "rig_calibration_report.json").read_text()),
    }


def _replay(monkeypatch, rc):
    """calibrate-rig without the fit: the command around ``rc`` (the report's writing only)."""
    import calibrate.stereo as S

    monkeypatch.setattr(S, "calibrate_rig", lambda *a, **kw: rc)


def test_report_numbers_are_the_joint_fits(rig):
    from omnistereo.calibration.rig_report import INTRINSICS
    from omnistereo.html import fmt

    rep, cal, rc = rig["rep"], rig["rig"]["calibration"], rig["rc"]
    assert rep["kind"] == "rig-calibration-report"
    assert rep["rms_px"] == cal["rms_px"] == rc.rms_px
    assert rep["shared_views"] == cal["shared_views"] == [0, 1, 3, 4]
    assert rep["views_per_camera"] == [c["views"] for c in cal["cameras"]] == [5, 4]
    assert rep["warnings"] == cal["warnings"] and "only 4 views" in rep["warnings"][0]
    for j, (c, entry, sd) in enumerate(
        zip(rep["cameras"], rig["rig"]["cameras"], cal["rig_std"], strict=True)
    ):
        assert c["name"] == entry["name"]
        for k in INTRINSICS:  # the joint camera and the joint fit's sigma
            assert c["intrinsics"][k]["value"] == entry[k]
            assert c["intrinsics"][k]["std"] == sd["intrinsics"].get(k)
        # the residuals drawn are the joint fit's: over all cameras they give its rms
        assert [v["image"] for v in c["views"]] == [v["image"] for v in rc.calibrations[j].views]
        assert c["residual_sigma_px"] * math.sqrt(2) == pytest.approx(c["rms_px"], rel=1e-9)
    n = [sum(v["corners"] for v in c["views"]) for c in rep["cameras"]]
    ss = sum(c["rms_px"] ** 2 * m for c, m in zip(rep["cameras"], n, strict=True))
    assert math.sqrt(ss / sum(n)) == pytest.approx(rc.rms_px, rel=1e-9)
    # the second camera's pose relative to the first, from the rig JSON's poses
    c2w = [np.eye(4), np.eye(4)]
    for T, e in zip(c2w, rig["rig"]["cameras"], strict=True):
        T[:3, :3], T[:3, 3] = e["rotation"], e["position"]
    T12 = np.linalg.inv(c2w[1]) @ c2w[0]
    pose = rep["cameras"][1]["pose"]
    assert rep["cameras"][0]["pose"] is None
    assert pose["baseline_m"]["std"] == cal["rig_std"][1]["baseline_m"]
    assert pose["translation_m"]["std"] == cal["rig_std"][1]["translation_m"]
    assert pose["rotation_deg"]["std"] == cal["rig_std"][1]["rotation_deg"]
    np.testing.assert_allclose(pose["translation_m"]["value"], T12[:3, 3], atol=1e-12)
    assert pose["baseline_m"]["value"] == pytest.approx(np.linalg.norm(T12[:3, 3]), rel=1e-12)
    rvec = np.degrees(cv2.Rodrigues(T12[:3, :3])[0].ravel())
    np.testing.assert_allclose(pose["rotation_deg"]["value"], rvec, atol=1e-9)
    # views not used, and why
    right = rep["cameras"][1]
    assert [r["image"] for r in right["views_rejected"]] == [rig["paths"][1][COVERED]]
    assert right["views_rejected"][0]["reason"] == "board not found"
    assert [v["view"] for v in right["views"]] == [0, 1, 3, 4]
    assert [v["shared"] for v in rep["cameras"][0]["views"]] == [True, True, False, True, True]
    assert rep["boards"] and [b["view"] for b in rep["boards"]] == rep["shared_views"]
    # the page: every section, the numbers as the JSON holds them, the warning at the top
    html = (rig["dir"] / "report" / "index.html").read_text()
    for sid, title in _sections(rep):
        assert f'<section id="{sid}"><h2>{title}</h2>' in html
    summary = html.split('<section id="summary">')[1].split("</section>")[0]
    assert "<div class='warn'>" in summary and rep["warnings"][0] in summary
    for text in (
        fmt(rep["rms_px"]),
        fmt(pose["baseline_m"]["value"], 6) + " &plusmn; " + fmt(pose["baseline_m"]["std"], 2),
        fmt(rep["cameras"][1]["intrinsics"]["xi"]["value"], 7),
        fmt(right["views"][0]["rms_px"]),
        "board not found",
    ):
        assert text in html, text
    srcs = re.findall(r'<img src="([^"]+)"', html)
    assert sorted(srcs) == sorted(
        ["layout.png"]
        + [f"cam{j}/{f}.png" for j in range(2) for f in PER_CAMERA]
        + [f"cam{j}/views/{i:02d}.png" for j, n in enumerate((5, 4)) for i in range(n)]
    )
    for j, c in enumerate(rep["cameras"]):  # worst first, the rim stated, in the camera's section
        rms = [v["rms_px"] for v in c["views"]]
        assert c["views_worst_first"] == sorted(range(len(rms)), key=lambda k: -rms[k])
        m = rig["rig"]["cameras"][j]["mask"]
        assert c["mask"]["center_px"] == m["center"] and c["mask"]["radius_px"] == m["radius"]
        cam_html = html.split(f'<section id="cam{j}">')[1].split("</section>")[0]
        assert fmt(m["radius"], 5) in cam_html and fmt(m["dead_radius"], 5) in cam_html
        assert c["projection_sigma_px"]["step_px"] < 10
        for v in c["views"]:  # full resolution, the thumbnail linked to it
            src = v["picture"]
            full = cv2.imread(str(rig["dir"] / "report" / src))
            assert full.shape == cv2.imread(v["image"]).shape
            assert f'<a href="{src}" class="full"><figure class="omni"><img src="{src}"' in html
    for src in srcs:
        im = cv2.imread(str(rig["dir"] / "report" / src))
        assert im is not None and im.std() > 5, src  # a picture, not a blank


def _sections(rep):
    from omnistereo.calibration.rig_report import SECTIONS, camera_sections

    return list(SECTIONS) + camera_sections([c["name"] for c in rep["cameras"]])


@pytest.mark.slow
def test_report_in_chromium(rig):
    d = rig["dir"]
    with offline_tab(1200, 900) as (tab, problems):
        tab.goto((d / "report" / "index.html").as_uri(), wait_until="load")
        n_images, bad = broken_images(tab)
        assert n_images == 1 + 2 * len(PER_CAMERA) + 9  # + each camera's used views
        assert not bad, f"images that did not load: {bad}"
        for sid, title in _sections(rig["rep"]):
            text = tab.inner_text(f"section#{sid}")
            assert title in text and len(text) > len(title) + 10, f"section {sid} is empty"
        assert tab.locator("section#summary .warn").is_visible()
        shot = d / "report-shot.png"
        tab.screenshot(path=str(shot), full_page=True)
    assert not problems, problems
    shutil.copyfile(shot, "/tmp/calibrate-rig-report-shot.png")


def _digests(folder):
    return {
        p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def test_same_input_same_bytes(rig, tmp_path, monkeypatch):
    """The whole command again on the same images, the joint fit included (each camera's own
    calibrate() fit is the fixture's: calibrate's determinism is tests/test_calibrate.py's):
    the same rig JSON and the same report, byte for byte (the same fit's report written again
    is then the same too: no separate test)."""
    from omnistereo.cli import main

    hits = share_calibrations(monkeypatch, rig["fits"])
    out, rep = tmp_path / "rig.json", tmp_path / "report"
    assert main(_argv(rig["paths"], out, rep)) == 0
    assert len(hits) == 2  # both cameras' own fits reused: the joint fit ran again
    assert out.read_bytes() == (rig["dir"] / "rig.json").read_bytes()
    first = _digests(rig["dir"] / "report")
    assert len(first) == 3 + 2 * len(PER_CAMERA) + 9 and _digests(rep) == first


def test_failure_while_writing_the_report_leaves_neither(rig, tmp_path, monkeypatch):
    """The rig JSON and its report are committed together: a write that fails in the report
    leaves no rig JSON either, and no temporaries."""
    import omnistereo.calibration.rig_report as R
    from omnistereo.cli import main
    from scenes.outputs import OutputFault

    def broken(*_a):
        raise OutputFault("disk full (simulated)")

    _replay(monkeypatch, rig["rc"])
    monkeypatch.setattr(R, "write_pictures", broken)  # the first write into the report
    out, rep = tmp_path / "rig.json", tmp_path / "report"
    assert main(_argv(rig["paths"], out, rep)) == 1
    assert not out.exists() and not rep.exists()
    assert not list(tmp_path.iterdir())


@pytest.fixture
def noise_views(tmp_path):
    rng = np.random.default_rng(3)
    dirs = []
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        paths = []
        for k in range(3):
            p = tmp_path / name / f"v{k}.png"
            cv2.imwrite(str(p), (rng.random((120, 160)) * 255).astype(np.uint8))
            paths.append(str(p))
        dirs.append(paths)
    return dirs


@pytest.mark.parametrize(
    "case",
    ["foreign-folder", "same-as-out", "out-inside", "a-file", "an-input", "a-calibrate-report"],
)
def test_bad_report_refused_before_any_work(case, noise_views, tmp_path, capfd):
    """Refused with one line and exit 2 before an image is decoded (the images are noise:
    had the calibration run, it would fail with another message); nothing written."""
    from omnistereo.cli import main

    out = tmp_path / "rig.json"
    rep = tmp_path / "rep"
    if case == "foreign-folder":
        rep.mkdir()
        (rep / "photo.jpg").write_bytes(b"mine")
    elif case == "same-as-out":
        rep = out
    elif case == "out-inside":  # the report folder replaced whole would take the rig with it
        out = rep / "rig.json"
    elif case == "a-file":
        rep.write_bytes(b"not a folder")
    elif case == "an-input":
        rep = tmp_path / "b" / "v1.png"
    else:  # calibrate --report's result is not this command's to replace
        rep.mkdir()
        (rep / "calibration_report.json").write_text("{}")
    before = sorted(p.name for p in tmp_path.rglob("*"))
    rc = main(_argv(noise_views, out, rep))
    err = capfd.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "board" not in err
    assert sorted(p.name for p in tmp_path.rglob("*")) == before

"""``calibrate --report DIR`` (issue 17.5): the page's numbers are the fit's, the pictures are
there and load offline in Chromium with no console errors; a bad --report is refused before
any work (exit 2, nothing written); a failure while writing leaves neither result."""

from __future__ import annotations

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


@pytest.fixture(scope="module")
def fits():
    """The module's calibration fits: the tests that calibrate :func:`calibrated`'s images
    again (a failing report, the twin) reuse its fit (tests/calibrate_memo.py)."""
    return {}


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory, fits):
    """A small real-style set (480 x 360, distortion, camera body) calibrated by the CLI with
    --report; returns (folder, argv image paths, CALIB dict, report dict)."""
    from omnistereo.cli import main

    cam = MeiCamera(
        xi=1.0, fx=126.6, fy=127.3, cx=242.9, cy=183.6, k1=-0.04, k2=0.008, p1=2e-4,
        p2=-3e-4, width=480, height=360, mask=ValidMask((243.5, 183.0), 169.0, 29.0),
    )  # fmt: skip
    poses = ring_poses(8, math.radians(55), cam.phi_max - math.radians(20), 0.9, seed=11)
    images = render_views(cam, poses, ROWS, COLS, SQ, ss=2, seed=11)
    d = tmp_path_factory.mktemp("calib_report")
    paths = []
    for k, im in enumerate(images):
        p = d / f"view{k}.png"
        cv2.imwrite(str(p), im)
        paths.append(p)
    out, rep = d / "calib.json", d / "report"
    argv = ["calibrate", *map(str, paths), "--board", f"{ROWS}x{COLS}", "--square", str(SQ)]
    with pytest.MonkeyPatch.context() as mp:
        share_calibrations(mp, fits)
        assert main([*argv, "--out", str(out), "--report", str(rep)]) == 0
    return (
        d,
        paths,
        json.loads(out.read_text()),
        json.loads((rep / "calibration_report.json").read_text()),
    )


def test_report_numbers_are_the_fits(calibrated):
    from omnistereo.calibration.report import SECTIONS

    d, _paths, cal, rep = calibrated
    assert rep["rms_px"] == cal["rms_px"] and rep["model"] == cal["model"]
    assert [v["image"] for v in rep["views"]] == [v["image"] for v in cal["views"]]
    assert [v["rms_px"] for v in rep["views"]] == [v["rms_px"] for v in cal["views"]]
    for k in ("xi", "cx", "cy"):
        assert rep["intrinsics"][k]["std"] == cal["std"][k]
    # the reprojection drawn is the fitted one: its residuals give the fit's rms
    assert rep["residual_sigma_px"] * math.sqrt(2) == pytest.approx(cal["rms_px"], rel=1e-6)
    assert rep["projection_sigma_px"]["median"] > 0
    html = (d / "report" / "index.html").read_text()
    for sid, title in SECTIONS:
        assert f'<section id="{sid}"><h2>{title}</h2>' in html
    srcs = re.findall(r'<img src="([^"]+)"', html)
    figures = ["residuals", "field", "radius", "rms", "coverage", "density", "mask", "poses"]
    views = [f"views/{k:02d}.png" for k in range(len(cal["views"]))]
    assert sorted(srcs) == sorted([f"{f}.png" for f in [*figures, "uncertainty"]] + views)
    for src in srcs:
        im = cv2.imread(str(d / "report" / src))
        assert im is not None and im.std() > 5, src  # a picture, not a blank
    # full resolution: each view's picture is the image's size, its thumbnail links to it
    for src, path in zip(views, _paths, strict=True):
        assert cv2.imread(str(d / "report" / src)).shape == cv2.imread(str(path)).shape
        assert f'<a href="{src}" class="full"><figure class="omni"><img src="{src}"' in html


def _section(html, sid):
    return html.split(f'<section id="{sid}">')[1].split("</section>")[0]


def test_report_views_worst_first_and_traceable(calibrated):
    """The views table is worst first; each view's colour (the table's swatch) is the colour of
    its residual arrows at its own corners in the field picture, and a legend is beside it."""
    d, _paths, cal, rep = calibrated
    rms = [v["rms_px"] for v in cal["views"]]
    assert rep["views_worst_first"] == sorted(range(len(rms)), key=lambda k: -rms[k])
    views = _section((d / "report" / "index.html").read_text(), "views")
    rows = re.findall(r'style="background:(#[0-9a-f]{6})"></span>(\d+)</td><td>([^<]+)</td>', views)
    assert [int(k) for _, k, _ in rows] == rep["views_worst_first"]
    assert [c for c, _, _ in rows] == [rep["view_colours"][k] for k in rep["views_worst_first"]]
    field = cv2.imread(str(d / "report" / "field.png"))
    W = rep["image_size"][0]
    assert field.shape[1] > W  # the legend strip
    colours = rep["view_colours"]
    assert len(set(colours)) == len(colours)
    for k, (v, hexc) in enumerate(zip(cal["views"], colours, strict=True)):
        bgr = np.array([int(hexc[i : i + 2], 16) for i in (5, 3, 1)])
        uv = np.array([c for c in v["corners"] if c is not None])
        px = field[np.rint(uv[:, 1]).astype(int), np.rint(uv[:, 0]).astype(int)].astype(int)
        own = np.all(np.abs(px - bgr) <= 2, axis=1).mean()
        assert own > 0.3, (k, own)  # most of a view's corner dots are its own colour


def test_report_states_the_rim_and_radius_check(calibrated):
    """The found rim and dead disc: the calibration's mask, stated on the page; the radius
    bins are there; the uncertainty map's cells are finer than 10 px."""
    from omnistereo.html import fmt

    d, _paths, cal, rep = calibrated
    m = cal["mask"]
    assert rep["mask"] == {
        "center_px": m["center"], "radius_px": m["radius"], "dead_radius_px": m["dead_radius"]
    }  # fmt: skip
    text = _section((d / "report" / "index.html").read_text(), "mask")
    for x in (*m["center"], m["radius"], m["dead_radius"]):
        assert fmt(x, 5) in text
    rb = rep["radius_bins"]
    assert len(rb["radius_px"]) >= 3 and max(map(abs, rb["radial_mean_px"])) < 0.5
    assert rep["projection_sigma_px"]["step_px"] < 10
    assert 0 < rep["density"]["valid_cells_with_corners"] <= 1


def test_radial_tangential_split():
    """Residuals built purely radial (outward 0.1 px) and purely tangential (ccw 0.2 px) come
    back as such from :func:`radial_tangential`."""
    from omnistereo.calibration.report import radial_tangential

    rng = np.random.default_rng(5)
    c = np.array([320.0, 240.0])
    obs = c + rng.uniform(-200, 200, size=(50, 2))
    u = (obs - c) / np.linalg.norm(obs - c, axis=1)[:, None]
    perp = np.stack([-u[:, 1], u[:, 0]], -1)  # ccw in (u right, v down) is this sign
    r, rad, tan = radial_tangential(obs, 0.1 * u + 0.2 * perp, c)
    np.testing.assert_allclose(r, np.linalg.norm(obs - c, axis=1))
    np.testing.assert_allclose(rad, 0.1, atol=1e-12)
    np.testing.assert_allclose(tan, 0.2, atol=1e-12)


@pytest.mark.slow
def test_report_in_chromium(calibrated):
    from omnistereo.calibration.report import SECTIONS

    d = calibrated[0]
    with offline_tab(1200, 900) as (tab, problems):
        tab.goto((d / "report" / "index.html").as_uri(), wait_until="load")
        n_images, bad = broken_images(tab)
        assert n_images >= 5
        assert not bad, f"images that did not load: {bad}"
        for sid, title in SECTIONS:
            text = tab.inner_text(f"section#{sid}")
            assert title in text and len(text) > len(title) + 10, f"section {sid} is empty"
        shot = d / "report-shot.png"
        tab.screenshot(path=str(shot), full_page=True)
    assert not problems, problems
    shutil.copyfile(shot, "/tmp/calibrate-report-shot.png")


@pytest.fixture
def noise_views(tmp_path):
    rng = np.random.default_rng(3)
    paths = []
    for k in range(3):
        p = tmp_path / f"v{k}.png"
        cv2.imwrite(str(p), (rng.random((120, 160)) * 255).astype(np.uint8))
        paths.append(p)
    return paths


@pytest.mark.parametrize(
    "case", ["foreign-folder", "same-as-out", "a-file", "an-input", "out-inside-report"]
)
def test_bad_report_refused_before_any_work(case, noise_views, tmp_path, capfd):
    """Refused with one line and exit 2 before an image is decoded (the images are noise:
    had the calibration run, it would fail with another message); nothing written."""
    from omnistereo.cli import main

    out = tmp_path / "calib.json"
    rep = tmp_path / "rep"
    if case == "foreign-folder":
        rep.mkdir()
        (rep / "photo.jpg").write_bytes(b"mine")
    elif case == "same-as-out":
        rep = out
    elif case == "a-file":
        rep.write_bytes(b"not a folder")
    elif case == "out-inside-report":  # the report folder is replaced whole: out would go
        out = rep / "calib.json"
    else:
        rep = noise_views[0]
    before = sorted(p.name for p in tmp_path.rglob("*"))
    rc = main(["calibrate", *map(str, noise_views), "--board", "6x8", "--square", "0.042",
               "--out", str(out), "--report", str(rep)])  # fmt: skip
    err = capfd.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert "board was found" not in err
    assert sorted(p.name for p in tmp_path.rglob("*")) == before


def test_failure_while_writing_the_report_leaves_neither(calibrated, fits, tmp_path, monkeypatch):
    """The calibration and its report are committed together (all or nothing): a write that
    fails in the report leaves no CALIB.json either."""
    import omnistereo.calibration.report as R
    from omnistereo.cli import main
    from scenes.outputs import OutputFault

    def broken(*_a):
        raise OutputFault("disk full (simulated)")

    monkeypatch.setattr(R, "write_pictures", broken)  # the first write into the report
    hits = share_calibrations(monkeypatch, fits)
    _d, paths, _cal, _rep = calibrated
    out, rep = tmp_path / "calib.json", tmp_path / "report"
    rc = main(["calibrate", *map(str, paths), "--board", f"{ROWS}x{COLS}", "--square", str(SQ),
               "--out", str(out), "--report", str(rep)])  # fmt: skip
    assert rc == 1 and len(hits) == 1  # the fixture's fit, then the report failed
    assert not out.exists() and not rep.exists()
    assert not list(tmp_path.iterdir())  # no temporaries left either


def test_projection_sigma_is_the_covariance_propagated():
    """:func:`omnistereo.calibration.report.projection_sigma` against Monte Carlo: intrinsics
    drawn from the
    covariance, a fixed ray projected through each draw; the worst-direction 1-sigma of the
    pixels agrees with the map's (2000 seeded draws: ~3 % sampling error)."""
    from types import SimpleNamespace

    from calibrate.fit import PARAMS, intrinsics_of, params_of, project_points
    from omnistereo.calibration.report import projection_sigma

    cam = MeiCamera(
        xi=1.1, fx=300.0, fy=302.0, cx=320.0, cy=240.0, k1=-0.05, k2=0.01, p1=1e-4, p2=-2e-4,
        width=640, height=480, mask=ValidMask((320.0, 240.0), 230.0, 30.0),
    )  # fmt: skip
    model = "mei-radtan"
    rng = np.random.default_rng(21)
    A = rng.normal(size=(9, 9)) * np.array([1e-3, 0.5, 0.5, 0.3, 0.3, 1e-3, 1e-4, 1e-5, 1e-5])
    cov = A.T @ A
    cal = SimpleNamespace(camera=cam, model=model, cov=cov)
    xs, ys, sig = projection_sigma(cal, step_px=80.0)
    intr = {k: getattr(cam, k) for k in ("xi", "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2")}
    p0 = params_of(intr, model)
    draws = rng.multivariate_normal(p0, cov, size=2000)
    grid = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    inside = np.isfinite(sig.ravel())
    _, ok = cam.unproject(grid)
    assert np.array_equal(inside, ok & cam.mask.contains(grid))  # the valid region only
    rays, _ok = cam.unproject(grid[inside])
    uv = np.stack([project_points(rays, intrinsics_of(q, model)) for q in draws])  # (D, n, 2)
    d = uv - uv.mean(axis=0)
    C = np.einsum("dni,dnj->nij", d, d) / (len(draws) - 1)
    mc = np.sqrt(np.linalg.eigvalsh(C)[:, -1])
    assert np.all(np.abs(mc - sig.ravel()[inside]) < 0.1 * mc)
    checked = int(inside.sum())
    assert checked >= 10 and len(PARAMS[model]) == 9


@pytest.mark.slow
def test_digital_twin_lands_on_the_detected_corners(calibrated, fits, tmp_path, monkeypatch):
    """Issue 17.6 on the synthetic set: each used view rendered through the fitted camera at
    its fitted pose (Mitsuba, omni_mei); the render's corners lie on the detected ones within
    the calibration's rms, view by view, and the overlays are written."""
    from omnistereo.cli import main
    from render.variants import available_variants

    if not {"llvm_ad_rgb", "cuda_ad_rgb"} & set(available_variants()):
        pytest.skip("no JIT Mitsuba variant here (the twin renders in analytic mode)")
    hits = share_calibrations(monkeypatch, fits)
    _d, paths, _cal, _rep = calibrated
    out, rep = tmp_path / "calib.json", tmp_path / "report"
    rc = main(["calibrate", *map(str, paths), "--board", f"{ROWS}x{COLS}", "--square", str(SQ),
               "--out", str(out), "--report", str(rep), "--twin"])  # fmt: skip
    assert rc == 0 and len(hits) == 1  # the fixture's fit, its twin rendered here
    data = json.loads((rep / "calibration_report.json").read_text())
    cal = json.loads(out.read_text())
    tw = data["twin"]
    assert tw["holds"] and tw["corners"] >= 0.9 * sum(v["corners"] for v in data["views"])
    for v, w in zip(tw["views"], cal["views"], strict=True):
        assert v["image"] == w["image"] and not v["inverted"]
        assert v["mean_px"] <= max(w["rms_px"], 0.05), v
        assert (rep / v["picture"]).is_file()
    assert '<section id="twin">' in (rep / "index.html").read_text()


def test_twin_needs_report(noise_views, tmp_path, capfd):
    from omnistereo.cli import main

    rc = main(["calibrate", *map(str, noise_views), "--board", "6x8", "--square", "0.042",
               "--out", str(tmp_path / "c.json"), "--twin"])  # fmt: skip
    assert rc == 2 and "--twin needs --report" in capfd.readouterr().err
    assert not (tmp_path / "c.json").exists()


def test_twin_overlay_levels_match_the_photo():
    """The twin overlay's render is mapped to the photo's levels on the board (its dark and
    light squares to the photo's means there): a render that agrees with a low-contrast photo
    comes out at the photo's grey levels (a grey overlay), off the board it is untouched."""
    from omnistereo.calibration.twin import _matched

    rng = np.random.default_rng(2)
    yy, xx = np.mgrid[0:120, 0:160]
    squares = ((yy // 20 + xx // 20) % 2).astype(bool)
    board = (yy > 10) & (yy < 110) & (xx > 10) & (xx < 150)
    photo = np.where(squares, 160, 80) + rng.normal(0, 3, squares.shape)
    photo = np.clip(np.rint(photo), 0, 255).astype(np.uint8)
    render = np.where(board, np.where(squares, 242, 13), 0).astype(np.uint8)
    m = _matched(render, photo, board)
    assert np.abs(m[board & squares].astype(int) - 160).max() <= 1
    assert np.abs(m[board & ~squares].astype(int) - 80).max() <= 1
    assert np.array_equal(m[~board], render[~board])

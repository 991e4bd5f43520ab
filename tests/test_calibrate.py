"""Closing the loop (issue 5): corners in omni-images, triangulation, evaluate."""

import json
import math

import numpy as np
import pytest

from calibrate.corners import find_board, find_board_on_plane, saddle_refine
from calibrate.triangulate import backproject, triangulate_pair, triangulate_views
from render.engine import render_camera, to_png8
from render.labels import corner_visibility
from render.variants import choose_variant
from scenes.rig import parse_rig
from scenes.targets import Checkerboard
from tests.tolerances import TOL

CAM = {"eccentricity": 2.0, "perspective_fov_deg": 60, "image_size": 600}


def rig_of():
    return parse_rig(
        {
            "cameras": [
                dict(CAM, name="left", position=[0, 0, 1], axis=[0, 1, 0]),
                dict(CAM, name="right", position=[1, 0, 1], axis=[0, 1, 0]),
            ]
        }
    )


def board_at(phi_deg, square=0.08, dist=1.5, rows=7, cols=10, tilt_up=(0, 0, 1)):
    p = math.radians(phi_deg)
    d = np.array([math.sin(p), math.cos(p), 0.0])
    return Checkerboard(
        "b", rows, cols, square, tuple(np.array([0, 0, 1.0]) + dist * d), tuple(-d), tilt_up
    )


@pytest.fixture(scope="module")
def variant():
    return choose_variant(None, "analytic")


@pytest.mark.slow
@pytest.mark.parametrize(("phi", "square"), [(20, 0.05), (45, 0.05), (45, 0.08), (60, 0.08)])
def test_corner_detection_accuracy_against_exact_labels(variant, phi, square):
    """Goal of the issue: <= 0.05 px mean, <= 0.2 px max on 600 x 600 renders (64 spp, 8 bit).
    Measured: 0.015-0.026 px mean, <= 0.07 px max (squares 6-11 px)."""
    e = rig_of().cameras[0]
    b = board_at(phi, square)
    img = to_png8(render_camera(e, [b], mode="analytic", spp=64, seed=1).image)
    truth, vis = corner_visibility(e, [b])["b"]
    assert vis.all()
    uv = find_board_on_plane(img, e.camera(), e.cam2world(), b)
    assert uv is not None
    err = np.linalg.norm(uv - truth, axis=1)
    assert err.mean() <= TOL["detect_mean_px"] and err.max() <= TOL["detect_max_px"]
    assert np.abs((uv - truth).mean(axis=0)).max() < TOL["detect_bias_px"]  # no offset


@pytest.mark.slow
def test_ids_follow_the_board_not_the_image(variant):
    """Turn the board upside down: every (row, col) must still land on its own corner."""
    e = rig_of().cameras[0]
    for up in ((0, 0, 1), (0, 0, -1), (1, 0, 0)):
        b = board_at(30, 0.08, tilt_up=up)
        img = to_png8(render_camera(e, [b], mode="analytic", spp=16, seed=2).image)
        truth, _ = corner_visibility(e, [b])["b"]
        for uv in (
            find_board_on_plane(img, e.camera(), e.cam2world(), b),
            find_board(img, e.camera(), b.rows, b.cols, *_dir(b, e), predicted_uv=None),
        ):
            assert uv is not None
            assert np.linalg.norm(uv - truth, axis=1).max() < 0.5, up


def _dir(b, e):
    from calibrate.corners import board_direction

    return board_direction(b, e.cam2world())


@pytest.mark.slow
def test_board_cut_by_the_rim_or_hidden_is_absent_not_mislabelled(variant):
    e = rig_of().cameras[0]
    cam = e.camera()
    phi = math.degrees(cam.phi_max)  # centred on the rim: half the board is outside the view
    b = board_at(phi, 0.08)
    img = to_png8(render_camera(e, [b], mode="analytic", spp=16, seed=2).image)
    assert find_board_on_plane(img, cam, e.cam2world(), b) is None
    blocker = Checkerboard(
        "x",
        3,
        4,
        0.08,
        tuple(np.array([0, 0, 1.0]) + 0.8 * np.array([math.sin(0.52), math.cos(0.52), 0])),
        (-math.sin(0.52), -math.cos(0.52), 0),
        (0, 0, 1),
    )
    b = board_at(30, 0.08)
    img = to_png8(render_camera(e, [b, blocker], mode="analytic", spp=16, seed=2).image)
    assert find_board_on_plane(img, cam, e.cam2world(), b) is None


def test_saddle_refine_finds_a_synthetic_x_corner():
    # an X-corner area-sampled as a camera would (10 x 10 samples per pixel)
    n = 10
    yy, xx = (np.mgrid[0 : 41 * n, 0 : 41 * n] + 0.5) / n - 0.5
    x0, y0 = 20.3, 19.6
    fine = (((xx - x0) * (yy - y0)) > 0).astype(float) * 200 + 20
    img = fine.reshape(41, n, 41, n).mean(axis=(1, 3))
    start = np.array([[20.0, 20.0]])  # 0.5 px off
    p = saddle_refine(img, start, half=4, sigma=1.2)
    # an ideal box-sampled X-corner is the quadratic model's worst case (0.1-0.2 px);
    # on rendered boards the same fit reaches 0.02 px (test above)
    assert np.linalg.norm(p[0] - [x0, y0]) < 0.25


def test_triangulation_flags_and_weighting(rng):
    rig = rig_of()
    e1, e2 = rig.cameras
    P = rng.uniform([-1, 1, 0], [2, 4, 2], (200, 3))
    uv = []
    for e in (e1, e2):
        T = e.cam2world()
        q, ok = e.camera().project((P - T[:3, 3]) @ T[:3, :3])
        uv.append(q)
        keep = ok
        P, uv = P[keep], [u[keep] for u in uv]
    O1, d1, _ok1 = backproject(e1, uv[0])
    O2, d2, _ok2 = backproject(e2, uv[1])
    for method in ("midpoint", "weighted"):
        X, ok = triangulate_pair(O1, d1, O2, d2, method)
        assert ok.all()
        np.testing.assert_allclose(X, P, atol=1e-9)
    # near-parallel rays and points behind a camera are flagged, not returned
    X, ok = triangulate_pair(O1, [[1.0, 0, 0]], O2, [[1.0, 1e-12, 0]])
    assert not ok[0] and np.isnan(X).all()
    X, ok = triangulate_pair(O1, [[0, -1.0, 0]], O2, [[0.3, -1.0, 0]])  # diverging rays
    assert not ok[0]
    # weighted mid-point leans toward the nearer camera
    d1n = P[:1] - O1
    d2n = P[:1] - O2 + np.array([0.0, 0.0, 0.05])
    Xm, _ = triangulate_pair(O1, d1n, O2, d2n, "midpoint")
    Xw, _ = triangulate_pair(O1, d1n, O2, d2n, "weighted")
    near = O1 if np.linalg.norm(P[0] - O1) < np.linalg.norm(P[0] - O2) else O2
    ray_near = d1n if near is O1 else d2n
    dist = lambda X: np.linalg.norm(np.cross(X - near, ray_near)) / np.linalg.norm(ray_near)  # noqa: E731
    assert dist(Xw[0]) <= dist(Xm[0]) + 1e-12
    Xv, okv = triangulate_views(np.stack([O1, O2]), np.stack([d1, d2]))
    assert okv.all()
    np.testing.assert_allclose(Xv, P, atol=1e-9)


@pytest.mark.slow
def test_evaluate_closes_the_loop_on_the_example_room(tmp_path, variant):
    from omnistereo.cli import main
    from scenes.room import EXAMPLES

    out = tmp_path / "e"
    argv = ["evaluate", str(EXAMPLES / "paper-room.toml"), "--out", str(out), "--spp", "8"]
    assert main(argv) == 0
    rep = json.loads((out / "report.json").read_text())
    assert {"detection_px", "error_3d_m", "points", "render"} <= set(rep)
    assert (out / "render" / "labels.json").exists() and (out / "report.md").exists()
    # measured here at 8 spp: detection 0.041 px mean, 0.21 px max (oblique); 3D error 0.30 cm
    # max without added noise (16 spp: 0.037, 0.17 px, 0.22 cm; both 140 points); the Y = 0
    # board is too grazing to detect
    assert rep["detection_px"]["mean"] < 0.1 and rep["detection_px"]["max"] < 0.6
    assert rep["error_3d_m"]["n"] >= 140
    assert rep["error_3d_m"]["max"] < 0.01
    p = rep["points"][0]
    assert {"board", "row", "col", "measured", "truth", "predicted_E"} <= set(p)
    # Table III setting: +-5 px noise, seeded: same seed, same numbers (at 4 spp: the noise is
    # 100 times the detection error; measured 3D error max 22.71 cm at 4 spp, 22.75 at 16)
    for k in (1, 2):
        assert (
            main([*argv[:-2], "--out", str(tmp_path / f"n{k}"), "--noise-px", "5", "--spp", "4"])
            == 0
        )
    a, b = (json.loads((tmp_path / f"n{k}" / "report.json").read_text()) for k in (1, 2))
    assert a["error_3d_m"] == b["error_3d_m"]
    assert 0.05 < a["error_3d_m"]["max"] < 0.5  # paper's Table III: 26.3 cm (its lab)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("eps", "fov", "seed", "size", "spp"),
    [(1.8, 50.0, 3, 600, 32), (2.2, 60.0, 7, 400, 16), (1.4, 70.0, 5, 400, 16)],
)
def test_calibrate_recovers_known_intrinsics(tmp_path, variant, eps, fov, seed, size, spp):
    """12 rendered views around the camera, ``--model auto``; goals: eps and f within 0.5 %,
    centre 0.3 px, the ideal model kept (the distortion terms fit the corner detector's bias
    there: on the 1.4 / 70 deg set they cut the held-out rms by 0.0069 px, the chi-square
    test alone keeps them, and eps then misses by 12 %). Measured: eps 0.003-0.06 %."""
    import cv2

    from omnistereo.cli import main

    rig = parse_rig(
        {
            "cameras": [
                dict(
                    CAM,
                    name="c",
                    position=[0, 0, 0],
                    axis=[0, 0, 1],
                    eccentricity=eps,
                    perspective_fov_deg=fov,
                    image_size=size,
                ),
                dict(
                    CAM,
                    name="d",
                    position=[1, 0, 0],
                    axis=[0, 0, 1],
                    eccentricity=eps,
                    perspective_fov_deg=fov,
                    image_size=size,
                ),
            ]
        }
    )
    e = rig.cameras[0]
    cam, T = e.camera(), e.cam2world()
    rng = np.random.default_rng(seed)
    paths = []
    for k in range(12):
        phi = [0.55, cam.phi_max - 0.45][k % 2]
        az = 2 * np.pi * k / 12 + rng.uniform(-0.1, 0.1)
        d = T[:3, :3] @ np.array([np.sin(phi) * np.cos(az), np.sin(phi) * np.sin(az), np.cos(phi)])
        b = Checkerboard(
            "b",
            7,
            10,
            0.08,
            tuple(d * rng.uniform(0.9, 1.2)),
            tuple(-d + rng.normal(0, 0.2, 3)),
            tuple(rng.normal(0, 1, 3)),
        )
        img = to_png8(render_camera(e, [b], mode="analytic", spp=spp, seed=k).image)
        paths.append(tmp_path / f"v{k}.png")
        cv2.imwrite(str(paths[-1]), img)
    out = tmp_path / "calib.json"
    argv = ["calibrate", *map(str, paths), "--board", "7x10", "--square", "0.08", "--out", str(out)]
    assert main(argv) == 0
    c = json.loads(out.read_text())
    assert abs(c["eccentricity"] - eps) / eps < TOL["calib_eps_rel"]
    assert abs(c["f"] - cam.f) / cam.f < TOL["calib_f_rel"]
    centre = np.array(c["principal_point"]) - cam.principal_point
    assert np.hypot(*centre) < TOL["calib_centre_px"]
    # the 70-deg camera at 400 px images the near-axis boards with 5 px squares: those six
    # are not found (the set is here for the model choice, as are the five it keeps)
    assert len(c["views"]) >= (5 if fov >= 70 else 10) and c["rms_px"] < 0.1
    assert set(c["std"]) >= {"xi", "gamma", "cx", "cy", "eccentricity", "f"}
    assert set(c["opencv_omnidir"]) == {"K", "xi", "D", "image_size"}
    assert c["model"] == "ideal" and c["model_choice"]["chosen"] == "ideal"
    assert c["not_determined"] is None
    left_out = {r["image"] for r in c["views_rejected"]}
    assert [v["image"] for v in c["views"]] == [str(p) for p in paths if str(p) not in left_out]
    assert len(c["views"][0]["corners"]) == 70
    assert c["xi"] == pytest.approx(cam.xi, rel=0.005)

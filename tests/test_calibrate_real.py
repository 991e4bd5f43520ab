"""Calibrating real-style catadioptric cameras (issue 12.2-4, 9.5): rim, calibrate on
rectangular distorted images, the peer comparison with OpenCV, calibrate-rig.

Images come from :mod:`calibrate.synth` (exact inverse mapping through the truth camera), so
the truth is known; corner truth goes through ``cv2.omnidir.projectPoints``.
"""

import json
import math

import cv2
import numpy as np
import pytest

from calibrate.synth import corners_truth, render_views, ring_poses
from scenes.camera import MeiCamera, ValidMask
from tests.tolerances import TOL

ROWS, COLS, SQ = 7, 10, 0.06


def para_camera():
    """640 x 480, mirror circle off-centre, distortion, camera body in the middle."""
    return MeiCamera(
        xi=1.0,
        fx=168.8,
        fy=169.7,
        cx=323.9,
        cy=244.8,
        k1=-0.04,
        k2=0.008,
        p1=2e-4,
        p2=-3e-4,
        width=640,
        height=480,
        mask=ValidMask((324.7, 244.0), 225.0, 39.0),
    )


def hyper_camera():
    return MeiCamera(
        xi=0.82,
        fx=150.0,
        fy=150.6,
        cx=315.8,
        cy=238.1,
        k1=-0.06,
        k2=0.01,
        p1=-1e-4,
        p2=2e-4,
        width=640,
        height=480,
        mask=ValidMask((316.2, 238.4), 219.0, 34.0),
    )


def poses_for(cam, n, seed):
    return ring_poses(n, math.radians(55), cam.phi_max - math.radians(20), 0.9, seed=seed)


#: the view of ``para_set`` whose board is partly hidden (a grey box over two corner rows)
HIDDEN = 2


@pytest.fixture(scope="module")
def para_set():
    cam = para_camera()
    poses = poses_for(cam, 10, 4)
    tc = corners_truth(cam, poses, ROWS, COLS, SQ)[HIDDEN].reshape(ROWS, COLS, 2)
    box = tc[:2, :3].reshape(-1, 2)
    pad = 0.6 * np.linalg.norm(tc[0, 1] - tc[0, 0])
    occ = [None] * len(poses)
    occ[HIDDEN] = [(*(box.min(axis=0) - pad), *(box.max(axis=0) + pad))]
    return cam, poses, render_views(cam, poses, ROWS, COLS, SQ, ss=3, seed=4, occluders=occ)


def test_synthetic_images_put_corners_where_the_model_says(para_set):
    """The renderer's own check: corners from OpenCV's projection equal MeiCamera.project, and
    cornerSubPix started 0.7 px off converges to them on the 8-bit, blurred, noisy image."""
    from calibrate.intrinsics import board_points

    cam, poses, images = para_set
    tc = corners_truth(cam, poses, ROWS, COLS, SQ)
    obj = board_points(ROWS, COLS, SQ)
    R, t = poses[0]
    uv, ok = cam.project(obj @ np.asarray(R).T + t)
    assert ok.all()
    np.testing.assert_allclose(uv, tc[0], atol=TOL["opencv_px"])
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)
    start = (tc[0] + [0.5, -0.5]).reshape(-1, 1, 2).astype(np.float32)
    c = cv2.cornerSubPix(images[0], start, (3, 3), (-1, -1), crit).reshape(-1, 2)
    assert np.linalg.norm(c - tc[0], axis=1).mean() < TOL["synth_corner_px"]


def test_rim_and_dead_disc_found(para_set):
    from calibrate.rim import find_rim

    cam, _, images = para_set
    rim = find_rim(images)
    assert rim.found
    assert math.dist(rim.center, cam.mask.center) < TOL["rim_px"]
    assert abs(rim.radius - cam.mask.radius) < TOL["rim_px"]
    assert abs(rim.dead_radius - cam.mask.dead_radius) < 3 * TOL["rim_px"]
    # given values are taken as given
    r2 = find_rim(images, center=(320.0, 240.0), radius=200.0)
    assert r2.center == (320.0, 240.0) and r2.radius == 200.0


def test_rim_absent_falls_back_to_the_inscribed_circle():
    from calibrate.rim import find_rim

    img = np.zeros((100, 100), np.uint8)
    img[40:60, 30:70] = 200  # a board on black, no mirror disc
    rim = find_rim([img])
    assert not rim.found and rim.radius == 50.0 and rim.center == (49.5, 49.5)


def test_virtual_view_memo_is_the_same_view():
    """Issue 9.5: the cache hands back what a fresh build gives (and read-only maps)."""
    import calibrate.corners as C

    cam = para_camera()
    a = C.virtual_view(cam, (0.3, 0.2, 0.5), 0.7, 120.0)
    b = C.virtual_view(cam, np.array([0.3, 0.2, 0.5]), 0.7, 120.0)
    assert a is b
    fresh = C._build_view(cam, (0.3, 0.2, 0.5), 0.7, 120.0, (0.0, -1.0, 0.0), 1400)
    np.testing.assert_array_equal(a.map_u, fresh.map_u)
    np.testing.assert_array_equal(a.map_v, fresh.map_v)
    assert not a.map_u.flags.writeable
    c = C.virtual_view(cam, (0.3, 0.2, 0.5), 0.7, 121.0)
    assert c is not a


def test_bad_out_costs_nothing(tmp_path, capsys):
    from omnistereo.cli import main

    f = tmp_path / "file"
    f.write_text("x")
    argv = ["calibrate", "never-read.png", "--board", "7x10", "--square", "0.06"]
    assert main([*argv, "--out", str(f / "calib.json")]) == 2
    err = capsys.readouterr().err
    assert "never-read.png" not in err  # refused on --out before any image is read
    assert main([*argv, "--center", "1,x", "--out", str(tmp_path / "c.json")]) == 2
    assert main([*argv, "--model", "fisheye", "--out", str(tmp_path / "c.json")]) == 2
    assert not (tmp_path / "c.json").exists()


@pytest.mark.slow
def test_calibrate_real_style_set_cli(tmp_path, para_set):
    """Rectangular 640 x 480, off-centre, distorted, camera body, one board partly hidden:
    every view used, the projection recovered over the whole mirror, the centre within its
    stated uncertainty. Measured: 10/10 views, RMS 0.02-0.03 px, model error 0.1-0.2 px."""
    from benchmarks.bench_calibrate_peer import projection_error
    from omnistereo.cli import main

    cam, _, images = para_set
    paths = []
    for k, im in enumerate(images):
        p = tmp_path / "imgs" / f"cam_{k}.png"
        p.parent.mkdir(exist_ok=True)
        cv2.imwrite(str(p), im)
        paths.append(str(p))
    out = tmp_path / "calib.json"
    argv = ["calibrate", *paths, "--board", "7x10", "--square", str(SQ), "--out", str(out)]
    assert main(argv) == 0
    c = json.loads(out.read_text())
    assert c["model"] == "mei-radtan" and c["size"] == [640, 480]
    assert len(c["views"]) == len(images) and not c["views_rejected"]
    assert [v["image"] for v in c["views"]] == paths  # as given, not basenames
    assert all(len(v["corners"]) == ROWS * COLS and v["rms_px"] < 0.1 for v in c["views"])
    # the partly hidden board is used with the corners it shows; the others keep all but
    # the few whose squares touch the rim
    hidden = [sum(q is None for q in v["corners"]) for v in c["views"]]
    assert 0 < hidden[HIDDEN] <= ROWS * COLS // 2
    assert max(h for k, h in enumerate(hidden) if k != HIDDEN) <= ROWS * COLS // 10
    assert c["rms_px"] < TOL["calib_real_rms_px"]
    assert set(c["opencv_omnidir"]) == {"K", "xi", "D", "image_size"}
    assert set(c["distortion"]) == {"k1", "k2", "p1", "p2"}
    assert math.dist(c["mask"]["center"], cam.mask.center) < TOL["rim_px"]
    fit = MeiCamera.from_dict(c["camera"])
    p = {k: getattr(fit, k) for k in ("xi", "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2")}
    mean, mx = projection_error(cam, p)
    assert mean < TOL["calib_real_model_px"] and mx < 3 * TOL["calib_real_model_px"]
    for k in ("cx", "cy"):
        assert abs(p[k] - getattr(cam, k)) < 4 * c["std"][k] + 0.05
    # the exports read it (C1's scenes/exports)
    K = np.array(c["opencv_omnidir"]["K"])
    q, _ = cv2.omnidir.projectPoints(
        np.array([[[0.3, 0.1, 0.2]]]),
        np.zeros(3),
        np.zeros(3),
        K,
        c["opencv_omnidir"]["xi"],
        np.array([c["opencv_omnidir"]["D"]]),
    )
    np.testing.assert_allclose(
        q.reshape(2), fit.project(np.array([[0.3, 0.1, 0.2]]))[0][0], atol=TOL["opencv_px"]
    )


@pytest.mark.slow
def test_centre_poorly_determined_is_said(tmp_path):
    """Boards on one side of the mirror only: the fit still closes, and says the centre is
    uncertain (an honest, larger sigma) instead of reporting a precise-looking number."""
    from calibrate.intrinsics import CENTRE_WARN_PX, calibrate

    cam = hyper_camera()
    rng = np.random.default_rng(11)
    from calibrate.synth import look_at_pose

    poses = []
    for k in range(5):
        phi, az = math.radians(60 + 6 * (k % 2)), rng.uniform(-0.25, 0.25)
        d = np.array([math.sin(phi) * math.cos(az), math.sin(phi) * math.sin(az), math.cos(phi)])
        poses.append(look_at_pose(d, 1.2, np.radians(rng.uniform(-10, 10, 2)), 0.0))
    images = render_views(cam, poses, ROWS, COLS, SQ, ss=3, seed=2)
    cal = calibrate(images, ROWS, COLS, SQ, model="mei-radtan")
    assert max(cal.std["cx"], cal.std["cy"]) > CENTRE_WARN_PX
    assert any("principal point poorly determined" in w for w in cal.warnings)


@pytest.mark.slow
def test_peer_opencv_on_the_same_images():
    """The issue's goal, on the small hyperbolic set (one board cut by the rim): every view
    used, RMS no worse than OpenCV's, the projection closer to the truth. (Full-size
    numbers: README.)"""
    from benchmarks.bench_calibrate_peer import compare

    cam = hyper_camera()
    poses = poses_for(cam, 8, 5)
    images = render_views(cam, poses, ROWS, COLS, SQ, ss=3, seed=5)
    r = compare(cam, images, poses)
    ours, ocv = r["omnistereo"], r["opencv"]
    # view 5's board has two corners beyond the rim: used all the same (partial board)
    assert r["fully_visible"] < len(images)
    assert ours["views_used"] == len(images)
    assert ours["views_used"] >= ocv["views_used"]
    if ocv["views_used"]:
        assert ours["rms"] <= ocv["rms"]
        assert ours["proj_mean_px"] < ocv["proj_mean_px"]


@pytest.mark.slow
def test_calibrate_rig_against_truth_and_opencv_stereo(tmp_path, monkeypatch):
    """Two cameras (para + hyperbolic), 8 synchronized boards: the relative pose recovered,
    and no worse than cv2.omnidir.stereoCalibrate on the same corner pairs. Then the CLI
    around the same result writes a loadable rig (world = camera 1) and --world-board.
    Measured: translation 0.3-0.6 mm of 0.3 m, rotation ~1e-4 rad, both tools."""
    import calibrate.stereo as S
    from calibrate.intrinsics import board_points
    from omnistereo.cli import main
    from scenes.rig import load_rig

    c1, c2 = para_camera(), hyper_camera()
    T12 = np.eye(4)  # camera 1 -> camera 2
    T12[:3, :3] = cv2.Rodrigues(np.array([0.02, -0.03, 0.05]))[0]
    T12[:3, 3] = [-0.3, 0.02, 0.01]
    p1 = ring_poses(8, math.radians(60), math.radians(75), 1.0, seed=8)
    p2 = [(T12[:3, :3] @ R, T12[:3, :3] @ t + T12[:3, 3]) for R, t in p1]
    im1 = render_views(c1, p1, ROWS, COLS, SQ, ss=3, seed=1)
    im2 = render_views(c2, p2, ROWS, COLS, SQ, ss=3, seed=2)
    rc = S.calibrate_rig([im1, im2], ["left", "right"], ROWS, COLS, SQ, model="mei-radtan")
    T_fit = rc.relative[1]
    ours_t = np.linalg.norm(T_fit[:3, 3] - T12[:3, 3])
    ours_R = np.linalg.norm(cv2.Rodrigues(T_fit[:3, :3] @ T12[:3, :3].T)[0])
    assert ours_t < TOL["rig_t_m"] and ours_R < TOL["rig_rot_rad"]
    np.testing.assert_allclose(rc.cam2world[0], np.eye(4), atol=1e-12)
    np.testing.assert_allclose(rc.cam2world[1], np.linalg.inv(T_fit), atol=1e-12)
    # --world-board k: the board of view k is the world; camera 1 sees its corners where
    # the board pose says, and the two cameras keep their relative pose
    k = rc.shared_views[0]
    c2w = S.world_frames(rc.relative, rc.boards, k)
    np.testing.assert_allclose(np.linalg.inv(c2w[0]), rc.boards[k], atol=1e-12)
    np.testing.assert_allclose(np.linalg.inv(c2w[1]) @ c2w[0], T_fit, atol=1e-9)
    t1 = p1[k][1]
    assert np.linalg.norm(rc.boards[k][:3, 3] - t1) < 5 * TOL["rig_t_m"]
    # OpenCV's stereo calibration on the same corner pairs
    obj = board_points(ROWS, COLS, SQ).reshape(-1, 1, 3)
    v1 = {v["image"]: v for v in rc.calibrations[0].views}
    v2 = {v["image"]: v for v in rc.calibrations[1].views}
    objs, q1, q2 = [], [], []
    for k in rc.shared_views:
        a, b = v1[f"left/view{k}"]["corners"], v2[f"right/view{k}"]["corners"]
        if any(x is None for x in a + b):
            continue
        objs.append(obj.astype(np.float64))
        q1.append(np.array(a, dtype=np.float64).reshape(-1, 1, 2))
        q2.append(np.array(b, dtype=np.float64).reshape(-1, 1, 2))
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 300, 1e-10)
    res = cv2.omnidir.stereoCalibrate(
        objs, q1, q2, (640, 480), (640, 480), None, None, None, None, None, None,
        cv2.omnidir.CALIB_FIX_SKEW, crit,
    )  # fmt: skip
    rvec, tvec = res[-5], res[-4]
    t_cv = np.linalg.norm(np.asarray(tvec).ravel() - T12[:3, 3])
    R_cv = np.linalg.norm(
        cv2.Rodrigues(cv2.Rodrigues(np.asarray(rvec, dtype=float))[0] @ T12[:3, :3].T)[0]
    )
    print(
        f"rig: omnistereo t {ours_t * 1e3:.2f} mm, R {ours_R:.2e} rad; "
        f"cv2.omnidir.stereoCalibrate t {t_cv * 1e3:.2f} mm, R {R_cv:.2e} rad"
    )
    assert ours_t <= 1.5 * t_cv + 2e-4 and ours_R <= 1.5 * R_cv + 2e-4
    # the command around the same computation: images read, names validated, rig written
    dirs = []
    for name, ims in (("left", im1), ("right", im2)):
        d = tmp_path / name
        d.mkdir()
        for k, im in enumerate(ims):
            cv2.imwrite(str(d / f"{k:02d}.png"), im)
        dirs.append(sorted(str(p) for p in d.iterdir()))
    seen = {}

    def same(sets, names, rows, cols, square, model, world_board, paths):
        seen.update(n=[len(x) for x in sets], names=names, wb=world_board, paths=paths)
        return rc

    monkeypatch.setattr(S, "calibrate_rig", same)
    argv = ["calibrate-rig", "--camera", "left", *dirs[0], "--camera", "right", *dirs[1]]
    argv += ["--board", "7x10", "--square", str(SQ)]
    out = tmp_path / "rig.json"
    assert main([*argv, "--out", str(out)]) == 0
    assert seen["n"] == [8, 8] and seen["names"] == ["left", "right"] and seen["wb"] is None
    assert seen["paths"] == dirs
    rig = load_rig(out)
    e1, e2 = rig.cameras
    assert e1.model == "mei" and e2.model == "mei"
    np.testing.assert_allclose(e1.cam2world(), np.eye(4), atol=1e-9)
    np.testing.assert_allclose(e2.cam2world(), rc.cam2world[1], atol=1e-9)
    assert e2.camera().xi == rc.calibrations[1].camera.xi
    # calibrate-rig -> evaluate, end to end (boards on the default planes in front)
    ev = tmp_path / "eval"
    assert main(["evaluate", str(out), "--out", str(ev), "--spp", "4"]) == 0
    rep = json.loads((ev / "report.json").read_text())
    assert rep["error_3d_m"]["n"] >= 100 and rep["error_3d_m"]["mean"] < 0.01
    dup = [*argv, "--camera", "left", dirs[0][0], "--out", str(tmp_path / "r2.json")]
    assert main(dup) == 2  # two cameras named left
    assert not (tmp_path / "r2.json").exists()


# --------------------------------------------------------------------------- rim, measured
def _disc_image(W, H, c, r, inside, outside, dead=0.0, glint=0.0, seed=0):
    """A mirror disc of radius ``r`` at ``c`` (textured ``inside`` grey +- 30) on a flat
    ``outside`` housing; a dark camera body of radius ``dead`` with a bright lens glint of
    radius ``glint`` in its middle."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:H, 0:W]
    d = np.hypot(xx - c[0], yy - c[1])
    img = np.full((H, W), float(outside))
    tex = inside + 30 * np.sign(np.sin(xx / 7.0 + rng.uniform(0, 6)) * np.sin(yy / 9.0))
    img[d < r] = tex[d < r]
    img[d < dead] = 15.0
    img[d < glint] = 240.0
    img = cv2.GaussianBlur(img, (0, 0), 1.0)
    return np.clip(img + rng.normal(0, 2, img.shape), 0, 255).astype(np.uint8)


def test_dead_disc_edge_not_fooled_by_the_lens_glint():
    """Issue 17: the body's dark disc with a bright reflection in its middle (real cameras);
    the dark level is the darkest point, the edge half-way up the steepest rise."""
    from calibrate.rim import find_rim

    c, r, dead = (331.0, 246.0), 215.0, 48.0
    imgs = [_disc_image(640, 480, c, r, 140, 20, dead=dead, glint=12.0, seed=s) for s in range(3)]
    rim = find_rim(imgs)
    assert rim.found
    assert math.dist(rim.center, c) < TOL["rim_px"] and abs(rim.radius - r) < TOL["rim_px"]
    assert abs(rim.dead_radius - dead) < 3 * TOL["rim_px"]


def test_rim_on_a_bright_housing_cut_by_the_frame():
    """MiniOmni-like: the housing brighter than the mirror, the disc cut at top and bottom."""
    from calibrate.rim import find_rim

    c, r = (371.0, 236.0), 262.0
    imgs = [_disc_image(752, 480, c, r, 90, 200, seed=s) for s in range(3)]
    rim = find_rim(imgs)
    assert rim.found
    assert math.dist(rim.center, c) < TOL["rim_px"] and abs(rim.radius - r) < TOL["rim_px"]
    # overrides are honoured, the dead disc still measured inside the circle given
    r2 = find_rim(imgs, center=(370.0, 235.0), radius=250.0)
    assert r2.center == (370.0, 235.0) and r2.radius == 250.0


# --------------------------------------------------------------------------- real sets
def _real_set(name):
    from benchmarks.bench_calibrate_real import default_root, load_set

    root = default_root()
    s = load_set(root, name)
    if s is None:
        pytest.skip(f"real set {name} not in {root} (../shared/realdata is not shipped)")
    return s


@pytest.mark.slow
@pytest.mark.parametrize("name", ["miniomni", "mei-para"])
def test_real_set_against_opencv_in_the_same_run(name):
    """Issue 17's goals on the real sets, OpenCV's pipeline run here on the same images: at
    least as many views used, rms no worse, and our exported intrinsics fit OpenCV's own
    corners within 1.25x of OpenCV's own optimum. (Time: benchmarks/bench_calibrate_real.)"""
    from benchmarks.bench_calibrate_real import compare

    paths, gray, rows, cols, square = _real_set(name)
    r = compare(gray, rows, cols, square, [str(p) for p in paths])
    ours, ocv = r["omnistereo"], r["opencv"]
    assert ours["used"] >= ocv["used"]
    assert ours["rms"] <= ocv["rms"]
    assert r["ours_on_opencv_corners"] <= 1.25 * r["opencv_on_opencv_corners"]


def test_real_rim_measured_where_opencv_puts_the_centre():
    """mei-para: the mirror circle and the camera body measured on the real images; the
    circle's centre where OpenCV's own calibration puts the principal point (a parabolic
    mirror's axis), the body's disc inside a fifth of it."""
    from benchmarks.bench_calibrate_real import opencv_pipeline
    from calibrate.rim import find_rim

    _paths, gray, rows, cols, square = _real_set("mei-para")
    rim = find_rim(gray)
    K = opencv_pipeline(gray, rows, cols, square)["K"]
    assert rim.found
    assert math.dist(rim.center, (K[0, 2], K[1, 2])) < 2 * TOL["rim_px"]
    assert 0 < rim.dead_radius < 0.2 * rim.radius


@pytest.mark.slow
def test_auto_keeps_distortion_a_square_centred_image_shows():
    """Issue 17: ``auto`` is decided by the residuals, not by the frame: a square image whose
    mirror circle is the inscribed one (what our renders look like) but whose lens distorts
    keeps distortion (its residual without it is worse beyond its noise, and it predicts
    held-out views better). The set holds two repeated images (a public fisheye set does):
    each is used once, listed as not used and warned about; the others calibrate as usual."""
    from calibrate.intrinsics import calibrate

    W = 480
    c = (W - 1) / 2.0
    cam = MeiCamera(
        xi=0.95, fx=150.0, fy=150.0, cx=c, cy=c, k1=-0.08, k2=0.01, p1=0.0, p2=0.0,
        width=W, height=W, mask=ValidMask((c, c), W / 2.0, 0.0),
    )  # fmt: skip
    poses = ring_poses(6, math.radians(55), cam.phi_max - math.radians(22), 0.9, seed=6)
    images = render_views(cam, poses, ROWS, COLS, SQ, ss=2, seed=6)
    names = [f"v{k}" for k in range(6)] + ["again1", "again4"]
    cal = calibrate([*images, images[1].copy(), images[4]], ROWS, COLS, SQ, names=names)
    assert cal.model in ("mei", "mei-radtan")
    assert cal.camera.k1 < 0 and cal.rms_px < TOL["calib_real_rms_px"]
    assert cal.model_choice["chosen"] == cal.model
    assert [v["image"] for v in cal.views] == names[:6]
    dup = {r["image"]: r["reason"] for r in cal.rejected}
    assert dup == {"again1": "the same image as v1", "again4": "the same image as v4"}
    assert sum("used once" in w for w in cal.warnings) == 2


def test_raw_detector_global_pass_first_keeps_opencvs_boards():
    """Issue 17 speed: ``detect_raw`` tries the classic detector's global threshold before
    OpenCV's adaptive pass. On MiniOmni it must find every board the adaptive pass finds, at
    the same corners; each board only it finds must be the grid the SB detector sees there
    (every SB corner next to one of its corners, well within half a square: not a grid
    shifted by a square)."""
    from calibrate.corners import RAW_CLASSIC_FLAGS, _orient, _raw_subpix, detect_raw, raw_grid

    _paths, gray, rows, cols, _square = _real_set("miniomni")
    n_adaptive = n_ours = 0
    for g in gray:
        uv, _grid = detect_raw(g, rows, cols)
        n_ours += uv is not None
        ok, c = cv2.findChessboardCorners(g, (cols, rows), flags=RAW_CLASSIC_FLAGS[-1])
        if ok:
            n_adaptive += 1
            ref = _orient(_raw_subpix(g, c.reshape(rows, cols, 2)), rows, cols, g)
            assert uv is not None
            d = np.linalg.norm(uv - ref, axis=1)
            assert d.mean() <= TOL["detect_bias_px"] and d.max() <= TOL["detect_max_px"]
        elif uv is not None:
            part = raw_grid(g, rows, cols)
            assert part is not None
            spacing = np.min(np.linalg.norm(np.diff(uv.reshape(rows, cols, 2), axis=1), axis=2))
            d = np.linalg.norm(part.reshape(-1, 1, 2) - uv[None], axis=2).min(axis=1)
            assert d.max() < 0.25 * spacing
    # and it finds more: boards against the frame's edge (3 on MiniOmni, measured)
    assert n_ours > n_adaptive

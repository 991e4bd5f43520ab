"""The renderer: geometry against the camera model, both sensor modes, labels, determinism.

Marked slow (they render); sizes are kept small enough for `make test`.
"""

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from render.engine import render_camera, render_rig
from render.labels import corner_visibility, default_boards, observations
from render.variants import choose_variant, llvm_status
from scenes.errors import InputError
from scenes.rig import parse_rig, save_rig
from scenes.targets import Checkerboard, load_targets, parse_targets
from tests.tolerances import TOL

pytestmark = pytest.mark.slow

CAM = {"eccentricity": 2.0, "perspective_fov_deg": 60, "image_size": 600}


def rig_of(size=600):
    c = dict(CAM, image_size=size)
    return parse_rig(
        {
            "cameras": [
                dict(c, name="left", position=[0, 0, 1], axis=[0, 1, 0]),
                dict(c, name="right", position=[1, 0, 1], axis=[0, 1, 0]),
            ]
        }
    )


def board_at(phi_deg, azimuth_deg=0.0, dist=1.0, square=0.05, origin=(0, 0, 1), name="b"):
    """A board facing the left camera, its centre at angle phi from the axis (+Y)."""
    p, a = math.radians(phi_deg), math.radians(azimuth_deg)
    d = np.array([math.sin(p) * math.cos(a), math.cos(p), math.sin(p) * math.sin(a)])
    return Checkerboard(
        name, 7, 10, square, tuple(np.asarray(origin) + dist * d), tuple(-d), (0, 0, 1)
    )


@pytest.fixture(scope="module")
def variant():
    return choose_variant(None, "analytic")


def subpix(img, uv, win=5):
    pts = (uv.astype(np.float32) + np.float32(0.6)).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-5)
    return cv2.cornerSubPix(img.astype(np.float32), pts, (win, win), (-1, -1), crit).reshape(-1, 2)


def test_analytic_aov_positions_lie_on_the_model_rays(variant):
    rig = rig_of(200)
    entry = rig.cameras[0]
    big = Checkerboard("wall", 7, 10, 0.5, (0, 3.0, 1), (0, -1, 0), (0, 0, 1))
    # one sample per pixel: each AOV value is one ray's hit, somewhere inside its pixel
    r = render_camera(entry, [big], mode="analytic", spp=1, seed=3, aov=True)
    cam, T = entry.camera(), entry.cam2world()
    hit = np.isfinite(r.depth)
    # whole footprint on the board and inside the rim: erode the hit mask by one pixel
    hit = cv2.erode(hit.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    yy, xx = np.mgrid[0:200, 0:200]
    hit &= (xx - 99.5) ** 2 + (yy - 99.5) ** 2 < 99**2
    assert hit.sum() > 1000
    P = r.position[hit].astype(float)
    uv, ok = cam.project((P - T[:3, 3]) @ T[:3, :3])
    v, u = np.nonzero(hit)
    err = uv - np.stack([u, v], -1)
    # every hit projects back into its own pixel (box footprint), unbiased and uniformly spread
    assert ok.all()
    assert np.abs(err).max() <= 0.5 + 1e-3
    assert np.abs(err.mean(axis=0)).max() < TOL["aov_bias_px"]
    np.testing.assert_allclose(err.std(axis=0), 1 / math.sqrt(12), atol=TOL["aov_bias_px"])
    # depth is the distance from the effective viewpoint
    np.testing.assert_allclose(r.depth[hit], np.linalg.norm(P - T[:3, 3], axis=1), rtol=1e-4)


def test_corners_appear_where_the_model_projects_them(variant):
    """cornerSubPix seeded 0.6 px off the labels lands on them (analytic mode).

    Centred board (phi = 0): the mean offset measures the pixel-centre convention; an
    off-axis board (phi = 45 deg) adds the detector's own scatter on curved squares.
    Measured at spp 32 (64 gives the same to 0.003 px): mean 0.001 px on axis, 0.009-0.010 px
    at 45 deg, rms 0.08 px, max 0.095 px.
    """
    rig = rig_of()
    e = rig.cameras[0]
    for mode in ("analytic", "mesh"):
        for phi, mean_tol in ((0, TOL["corner_bias_axis_px"]), (45, TOL["corner_bias_px"])):
            b = board_at(phi)
            uv, vis = corner_visibility(e, [b])["b"]
            assert vis.all()
            img = render_camera(e, [b], mode=mode, spp=32, seed=1).image[..., 0]
            d = subpix(img, uv[vis]) - uv[vis]
            assert np.abs(d.mean(axis=0)).max() < mean_tol, (mode, phi)
            assert np.sqrt((d**2).sum(axis=1).mean()) < TOL["corner_rms_px"]
            assert np.abs(d).max() < TOL["corner_max_px"]


def test_mesh_and_analytic_modes_agree(variant):
    """Same board through the mirror mesh and through the analytic sensor.

    Measured: image shift by gradient fit 0.002 px, mean cornerSubPix shift 0.001 px on axis
    and 0.015 px at phi = 45 deg. Before the render frame (see render.scene) Mitsuba's ray
    spawn offset made it 0.024 px at 1 m from the world origin and 0.25 px at 20 m: the test
    puts the camera 20 m out to keep that fixed.
    """
    c = dict(CAM)
    rig = parse_rig(
        {
            "cameras": [
                dict(c, name="left", position=[20, 0, 1], axis=[0, 1, 0]),
                dict(c, name="right", position=[21, 0, 1], axis=[0, 1, 0]),
            ]
        }
    )
    e = rig.cameras[0]
    for phi in (0, 45):
        b = board_at(phi, origin=(20, 0, 1))
        uv, vis = corner_visibility(e, [b])["b"]
        a = render_camera(e, [b], mode="analytic", spp=32, seed=1).image[..., 0]
        m = render_camera(e, [b], mode="mesh", spp=32, seed=1).image[..., 0]
        d = subpix(m, uv[vis]) - subpix(a, uv[vis])
        assert np.abs(d.mean(axis=0)).max() < TOL["mode_corner_px"]
        assert np.median(np.linalg.norm(d, axis=1)) < 0.1
        # the whole image: least-squares shift of mesh against analytic, m - a = -grad(a) . s
        g = np.stack([np.gradient(a, axis=1).ravel(), np.gradient(a, axis=0).ravel()], 1)
        shift = np.linalg.lstsq(g, -(m - a).ravel(), rcond=None)[0]
        assert np.abs(shift).max() < TOL["mode_shift_px"]
        assert np.abs(m - a).mean() < 0.01  # images agree pixel by pixel, up to edge noise


def test_top_left_square_is_dark_and_pattern_side_faces_normal(variant):
    rig = rig_of(300)
    e = rig.cameras[0]
    b = board_at(0, square=0.08)
    cam, T = e.camera(), e.cam2world()
    right, up, _ = b.frame()
    c0 = b.corners_world()[0]  # corner (0, 0): top-left inner corner
    centres = np.array([c0 + 0.5 * b.square * (-right + up), c0 + 0.5 * b.square * (right + up)])
    uv, _ = cam.project((centres - T[:3, 3]) @ T[:3, :3])
    img = render_camera(e, [b], mode="analytic", spp=4, seed=0).image[..., 0]
    vals = [img[round(v), round(u)] for u, v in uv]
    assert vals[0] < 0.2 < 0.8 < vals[1]  # top-left square dark, its right neighbour light
    # seen from behind, the board is dark and its corners are not labelled
    back = Checkerboard("b", 7, 10, 0.08, b.center, tuple(-np.asarray(b.normal)), (0, 0, 1))
    assert not corner_visibility(e, [back])["b"][1].any()


def test_occluded_corners_are_null():
    rig = rig_of()
    far = board_at(0, dist=2.0, square=0.05, name="far")
    near = Checkerboard("near", 3, 4, 0.05, (0.0, 1.0, 1.0), (0, -1, 0), (0, 0, 1))
    obs = observations(rig, [far, near])
    left = obs["left"]
    assert any(p is None for p in left["far"])  # the near board hides part of the far one
    assert all(p is not None for p in left["near"])
    ids = far.corner_ids()
    hidden = [tuple(i) for i, p in zip(ids, left["far"], strict=True) if p is None]
    assert (3, 4) in hidden or (3, 5) in hidden  # the middle of the far board


def test_render_cli_outputs_and_determinism(tmp_path, variant):
    from omnistereo.cli import main

    rig = rig_of(160)
    rp = tmp_path / "rig.json"
    save_rig(rig, rp)
    outs = []
    for k, seed in enumerate((5, 5, 6)):
        d = tmp_path / f"r{k}"
        argv = ["render", str(rp), "--out", str(d), "--spp", "4", "--seed", str(seed), "--aov"]
        assert main(argv) == 0
        outs.append(d)
    assert (outs[0] / "left.png").read_bytes() == (outs[1] / "left.png").read_bytes()
    assert (outs[0] / "right.png").read_bytes() == (outs[1] / "right.png").read_bytes()
    assert (outs[0] / "left.png").read_bytes() != (outs[2] / "left.png").read_bytes()
    labels = json.loads((outs[0] / "labels.json").read_text())
    assert set(labels) == {"cameras", "targets", "observations", "render"}
    assert labels["render"] == {
        "variant": variant,
        "spp": 4,
        "seed": 5,
        "mode": "analytic",
        "sampler": "multijitter",
    }
    cam = labels["cameras"]["left"]
    assert cam["image"] == "left.png" and cam["width"] == 160
    assert {"K", "xi", "D", "rvec", "tvec"} <= set(cam["opencv_omnidir"])
    t = labels["targets"][0]
    assert len(t["corners_world"]) == t["rows"] * t["cols"]
    assert len(labels["observations"]["left"][t["name"]]) == t["rows"] * t["cols"]
    for name in ("left_depth.exr", "left_position.exr"):
        assert (outs[0] / name).stat().st_size > 0
    img = cv2.imread(str(outs[0] / "left.png"), cv2.IMREAD_UNCHANGED)
    assert img.dtype == np.uint8 and img.shape[:2] == (160, 160)


def test_render_the_rig_design_writes_for_the_example_room(tmp_path, variant):
    from omnistereo.cli import main
    from scenes.room import EXAMPLES

    room = EXAMPLES / "paper-room.toml"
    assert main(["design", str(room), "--out", str(tmp_path / "rig.json")]) == 0
    out = tmp_path / "r"
    argv = [
        "render",
        str(tmp_path / "rig.json"),
        "--out",
        str(out),
        "--spp",
        "2",
        "--room",
        str(room),
    ]
    assert main(argv) == 0
    labels = json.loads((out / "labels.json").read_text())
    for cam in ("left", "right"):
        pts = labels["observations"][cam]["board0"]
        assert all(p is not None for p in pts)
        img = cv2.imread(str(out / f"{cam}.png"), cv2.IMREAD_GRAYSCALE)
        u, v = np.array(pts).mean(axis=0)
        assert img[round(v), round(u)] > 0  # the board is where the labels say, walls lit


def test_targets_file(tmp_path):
    p = tmp_path / "t.toml"
    p.write_text(
        '[[board]]\nname = "board0"\nrows = 7\ncols = 10\nsquare = 0.1\n'
        "center = [0.0, 1.0, 2.5]\nnormal = [0.0, -1.0, 0.0]\n"
    )
    (b,) = load_targets(p)
    assert b.up == (0.0, 0.0, 1.0) and b.corners_world().shape == (70, 3)
    C = b.corners_world()
    assert np.allclose(C[1] - C[0], [0.1, 0, 0]) and np.allclose(C[10] - C[0], [0, 0, -0.1])
    with pytest.raises(InputError, match="unknown key"):
        parse_targets(
            {
                "board": [
                    dict(
                        name="b",
                        rows=7,
                        cols=10,
                        square=0.1,
                        center=[0, 1, 0],
                        normal=[0, -1, 0],
                        colour="red",
                    )
                ]
            }
        )
    with pytest.raises(InputError, match="parallel"):
        parse_targets(
            {
                "board": [
                    dict(
                        name="b",
                        rows=7,
                        cols=10,
                        square=0.1,
                        center=[0, 1, 0],
                        normal=[0, 0, 1],
                        up=[0, 0, 2],
                    )
                ]
            }
        )


def test_default_board_is_seen_by_both_cameras():
    rig = rig_of()
    (b,) = default_boards(rig)
    for entry in rig.cameras:
        assert corner_visibility(entry, [b])[b.name][1].all()


def test_bad_render_requests(tmp_path):
    rig = rig_of(64)
    with pytest.raises(InputError, match="AOVs need"):
        render_camera(rig.cameras[0], default_boards(rig), mode="mesh", aov=True)
    with pytest.raises(InputError, match="unknown variant"):
        choose_variant("gpu_magic")
    with pytest.raises(InputError, match="spp"):
        render_rig(rig, default_boards(rig), tmp_path, spp=0)


LLVM15 = next(iter(sorted(Path("/usr/lib").glob("*/libLLVM-15.so*"))), None)


@pytest.mark.skipif(LLVM15 is None, reason="no LLVM 15 library on this machine to force")
def test_old_llvm_falls_back_to_scalar_with_a_warning(tmp_path):
    """With drjit pointed at LLVM 15 the renderer must not abort: mesh mode falls back."""
    rig = rig_of(48)
    rp = tmp_path / "rig.json"
    save_rig(rig, rp)
    env = dict(os.environ, DRJIT_LIBLLVM_PATH=str(LLVM15))
    code = "import sys; from omnistereo.cli import main; sys.exit(main(sys.argv[1:]))"
    base = [sys.executable, "-c", code, "render", str(rp), "--spp", "1"]
    r = subprocess.run(
        [*base, "--out", str(tmp_path / "m"), "--mode", "mesh"],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    assert "falling back to scalar_rgb" in r.stderr
    labels = json.loads((tmp_path / "m" / "labels.json").read_text())
    assert labels["render"]["variant"] == "scalar_rgb"
    r = subprocess.run(
        [*base, "--out", str(tmp_path / "a"), "--mode", "analytic"],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert r.returncode == 2 and "JIT variant" in r.stderr


def test_llvm_status_here():
    """The status agrees with drjit's own LLVM version (make test installs libllvm19, so the
    backend is usable here) and says the version it found."""
    import drjit as dr

    from render.variants import MIN_LLVM

    ok, why = llvm_status()
    version = tuple(dr.detail.llvm_version()) if dr.has_backend(dr.JitBackend.LLVM) else None
    assert ok == (version is not None and version[0] >= MIN_LLVM), why
    if version is not None:
        assert ".".join(map(str, version)) in why


# --- output safety and request bounds -------------------------------------------------------


def test_render_request_bounds():
    from render.engine import MAX_SAMPLES, MAX_SPP, check_render_request

    ok = check_render_request([600, 600], 16, 0, available=2**40)
    assert ok["samples"] == 600 * 600 * 16
    for spp, seed, frag in (
        (0, 0, "--spp must be an integer in [1, "),
        (MAX_SPP + 1, 0, "--spp must be an integer in [1, "),
        (True, 0, "integer"),
        (16, -1, "--seed must be an integer in [0, 2**32)"),
        (16, 2**32, "--seed must be an integer in [0, 2**32)"),
        (16.5, 0, "integer"),
    ):
        with pytest.raises(InputError, match=re.escape(frag)):
            check_render_request(600, spp, seed, available=2**40)
    # Mitsuba's one-pass limit: 600^2 * 11931 > 2^32 (its wavefront error), 11930 fits
    assert 600 * 600 * 11930 <= MAX_SAMPLES < 600 * 600 * 11931
    big = 4096  # MAX_SPP at 2048 px is over the sample limit: refused with the largest spp
    with pytest.raises(InputError, match=rf"--spp <= {MAX_SAMPLES // 2048**2}\b"):
        check_render_request(2048, big, 0, available=2**40)
    with pytest.raises(InputError, match=r"needs about [0-9.]+ GiB"):
        check_render_request(8000, 1, 0, "mesh", available=2**30)
    with pytest.raises(InputError, match="AOVs need"):
        check_render_request(64, 1, 0, "mesh", aovs=("depth",))
    with pytest.raises(InputError, match="unknown AOV"):
        check_render_request(64, 1, 0, aovs=("curvature",))


def _tree(d: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir())}


def test_failed_render_leaves_the_earlier_result_whole(tmp_path, variant, monkeypatch):
    import render.engine as eng

    rig = rig_of(64)
    out = tmp_path / "out"
    eng.render_rig(rig, default_boards(rig), out, spp=1, progress=False)
    before = _tree(out)
    assert set(before) == {"left.png", "right.png", "labels.json"}
    calls = []
    real = eng.render_camera

    def dies_on_second(*a, **kw):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt  # as a Ctrl-C between the two cameras
        return real(*a, **kw)

    monkeypatch.setattr(eng, "render_camera", dies_on_second)
    with pytest.raises(KeyboardInterrupt):
        eng.render_rig(rig, default_boards(rig), out, spp=2, seed=9, progress=False)
    assert _tree(out) == before  # same files, same bytes: nothing of the killed run
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temporaries, no lock
    # a bad request is refused before anything is created
    with pytest.raises(InputError, match="--seed"):
        eng.render_rig(rig, default_boards(rig), tmp_path / "new", seed=-1, progress=False)
    assert not (tmp_path / "new").exists()


def test_render_cli_refuses_unrenderable_requests(tmp_path):
    rp, big = tmp_path / "rig.json", tmp_path / "big.json"
    save_rig(rig_of(600), rp)
    save_rig(rig_of(2048), big)
    code = "import sys; from omnistereo.cli import main; sys.exit(main(sys.argv[1:]))"
    for rig, extra, frag in (
        (rp, ["--spp", "11931"], "--spp must be an integer in [1, 4096]"),
        (rp, ["--spp", "20000"], "--spp must be an integer in [1, 4096]"),
        (big, ["--spp", "4096"], "--spp <= 1024 at this size"),
        (rp, ["--seed", "-1"], "--seed must be"),
        (rp, ["--seed", str(2**32)], "--seed must be"),
    ):
        d = tmp_path / "o"
        r = subprocess.run(
            [sys.executable, "-c", code, "render", str(rig), "--out", str(d), *extra],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert r.returncode == 2, (extra, r.stderr)
        assert frag in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert not d.exists()


# --- hooks for datasets and previews: AOVs, extra shapes, the path integrator --------------


def test_normal_and_shape_index_aovs(variant):
    rig = rig_of(200)
    e = rig.cameras[0]
    near = board_at(-20, dist=1.0, square=0.04, name="near")
    far = board_at(25, dist=1.5, square=0.06, name="far")
    r = render_camera(e, [near, far], spp=4, seed=0, aovs=("normal", "shape_index"))
    assert r.depth is None and r.position is None  # only what was asked for
    names = list(r.shape_names)
    for b in (near, far):
        uv, vis = corner_visibility(e, [near, far])[b.name]
        u, v = np.rint(uv[vis]).astype(int).T
        k = r.shape_index[v, u]
        assert (k >= 0).mean() > 0.9  # corners are inside the pattern, not on its outline
        assert {names[i] for i in k[k >= 0]} == {f"{b.name}_pattern"}
        n = r.normal[v, u][k >= 0]
        np.testing.assert_allclose(n, np.broadcast_to(b.normal, n.shape), atol=1e-4)
    assert (r.shape_index == -1)[~np.isfinite(r.normal[..., 0])].all()


def test_extra_shapes_appear_in_both_modes_where_the_model_puts_them(variant):
    rig = rig_of(160)
    e = rig.cameras[0]
    cam, T = e.camera(), e.cam2world()
    P = np.array([0.4, 2.0, 1.3])
    ball = {
        "type": "sphere",
        "center": P.tolist(),
        "radius": 0.1,
        "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.0] * 3}},
        "emitter": {"type": "area", "radiance": {"type": "rgb", "value": [1.0] * 3}},
    }
    (uv,), _ = cam.project(((P - T[:3, 3]) @ T[:3, :3])[None])

    def ball_in(frame):  # a builder that takes the render frame, like render.world's
        from render.scene import _apply, _transform

        M = np.eye(4) * 0.1
        M[3, 3], M[:3, 3] = 1.0, P
        out = {k: v for k, v in ball.items() if k not in ("center", "radius")}
        return dict(out, to_world=_transform(_apply(frame, M)))

    for mode in ("analytic", "mesh"):
        for shape in (ball, ball_in):
            img = render_camera(e, [], mode=mode, spp=4, extra_shapes={"ball": shape}).image
            v, u = np.nonzero(img[..., 0] > 0.5)
            assert len(u) > 10, mode
            # the blob's centroid is the sphere centre's projection (it images nearly round)
            assert np.hypot(u.mean() - uv[0], v.mean() - uv[1]) < 1.0, mode
    with pytest.raises(InputError, match="collides"):
        render_camera(e, [board_at(0)], extra_shapes={"b_pattern": ball})


def test_path_integrator_lights_diffuse_scenes(variant):
    rig = rig_of(96)
    e = rig.cameras[0]
    b = board_at(0, square=0.08)
    emit = render_camera(e, [b], spp=4, seed=2).image
    path = render_camera(e, [b], spp=4, seed=2, integrator="path").image
    # self-lit boards on black BSDFs: the path tracer sees exactly the emitted radiance
    np.testing.assert_allclose(path, emit, atol=1e-6)
    # a white diffuse wall under a uniform sky of radiance 1 reflects radiance = albedo
    wall = {
        "type": "rectangle",
        "to_world": scn_rect((0.0, 3.0, 1.0), (0, -1, 0), 3.0),
        "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.5] * 3}},
    }
    sky = {"type": "constant", "radiance": {"type": "rgb", "value": [1.0] * 3}}
    img = render_camera(
        e, [], spp=64, seed=1, integrator="path", extra_shapes={"wall": wall, "sky": sky}
    ).image[..., 0]
    centre = img[40:56, 40:56]  # on the axis: the wall
    assert abs(centre.mean() - 0.5) < 0.05
    with pytest.raises(InputError, match="integrator"):
        render_camera(e, [b], integrator="bidir")


def scn_rect(center, normal, half):
    """A Mitsuba transform of a ``2 half`` square centred at ``center`` facing ``normal``."""
    import mitsuba as mi

    n = np.asarray(normal, float)
    up = np.array([0.0, 0.0, 1.0])
    right = np.cross(up, n)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = right * half, up * half, n, center
    return mi.ScalarTransform4f(T.tolist())


def test_sampler_sample_counts_are_mitsubas(variant):
    """effective_spp reproduces how each Mitsuba sampler rounds its sample count up."""
    import mitsuba as mi

    from render.scene import SAMPLERS, effective_spp

    for kind in SAMPLERS:
        for n in (1, 2, 3, 5, 7, 10, 16, 17, 32, 50, 64, 100, 128, 257):
            s = mi.load_dict({"type": kind, "sample_count": n})
            assert effective_spp(n, kind) == s.sample_count(), (kind, n)


def test_rounded_spp_is_recorded_and_deterministic(tmp_path, variant):
    from render.engine import render_rig

    rig = rig_of(48)
    a = render_rig(rig, default_boards(rig), tmp_path / "a", spp=5, seed=3, progress=False)
    assert a["render"]["spp"] == 6 and a["render"]["spp_requested"] == 5
    render_rig(rig, default_boards(rig), tmp_path / "b", spp=5, seed=3, progress=False)
    assert _tree(tmp_path / "a") == _tree(tmp_path / "b")
    for kind in ("independent", "ldsampler"):
        r = render_camera(rig.cameras[0], default_boards(rig), spp=5, seed=1, sampler=kind)
        assert r.spp == (5 if kind == "independent" else 16)


def test_default_board_squares_are_square_px_in_the_worst_camera():
    """Issue 11.5: sized from the labels' corner spacing in the board's tighter direction
    (before: 4-8 px across, 10-14 px down on the paper room's bisection rig)."""
    from optimize.design import design
    from render.labels import corner_spacing
    from scenes.room import EXAMPLES, load_room

    rig = design(load_room(EXAMPLES / "paper-room.toml"), "bisection")
    (b,) = default_boards(rig, square_px=12.0)
    spacing = [corner_spacing(e, b) for e in rig.cameras]
    assert abs(min(spacing) - 12.0) < 0.5  # the mm rounding of the square moves it a little
    for e in rig.cameras:
        assert corner_visibility(e, [b])[b.name][1].all()
    (small,) = default_boards(rig, square_px=6.0)
    assert abs(min(corner_spacing(e, small) for e in rig.cameras) - 6.0) < 0.5


def test_cli_default_spp_is_the_engines():
    from omnistereo.cli import build_parser
    from render.engine import DEFAULT_SPP

    args = build_parser().parse_args(["render", "rig.json", "--out", "o"])
    assert args.spp == DEFAULT_SPP and args.sampler is None


def test_posed_camera_projects_world_points_as_opencv_does(rng):
    """A rig entry is a posed camera: project(P_world) equals cv2.omnidir.projectPoints of
    its export (world -> camera once, in scenes.camera.world_to_camera), and rays() goes back
    through the same points."""
    rig = parse_rig(
        {
            "method": "test",
            "cameras": [
                {
                    "name": "a",
                    "position": [0.3, -0.2, 1.1],
                    "axis": [0.2, 1.0, -0.1],
                    "eccentricity": 1.9,
                    "perspective_fov_deg": 60.0,
                    "image_size": 400,
                },
                {
                    "name": "b",
                    "position": [-0.3, -0.2, 1.1],
                    "axis": [-0.2, 1.0, 0.1],
                    "eccentricity": 1.9,
                    "perspective_fov_deg": 60.0,
                    "image_size": 400,
                },
            ],
        }
    )
    e = rig.cameras[0]
    P = (
        e.position
        + rng.uniform(-1.0, 1.0, (200, 3))
        + 2.0 * np.asarray(e.axis) / np.linalg.norm(e.axis)
    )
    uv, ok = e.project(P)
    assert ok.sum() > 100 and np.array_equal(ok, e.in_view(P) & ok)
    ex = e.camera().opencv_omnidir(e.cam2world())
    ref, _ = cv2.omnidir.projectPoints(
        P[ok].reshape(-1, 1, 3),
        np.asarray(ex["rvec"], float),
        np.asarray(ex["tvec"], float),
        np.asarray(ex["K"], float),
        float(ex["xi"]),
        np.asarray(ex["D"], float).reshape(1, 4),
    )
    np.testing.assert_allclose(uv[ok], ref.reshape(-1, 2), atol=TOL["opencv_px"])
    O, d, okr = e.rays(uv[ok])
    back = (P[ok] - O) / np.linalg.norm(P[ok] - O, axis=1, keepdims=True)
    assert okr.all()
    np.testing.assert_allclose(d, back, atol=1e-9)


def test_render_settings_are_validated_once_when_made():
    from render.settings import RenderSettings

    s = RenderSettings.make(None, spp=np.int64(12), aov=True)
    assert (s.spp, type(s.spp), s.aovs) == (12, int, ("depth", "position"))
    assert RenderSettings.make(s, aovs=("normal",)).aovs == ("normal",)
    assert RenderSettings(mode="mesh", integrator="path").depth == 1 + 6
    for kw, msg in (
        ({"mode": "ray"}, "unknown mode"),
        ({"sampler": "sobol"}, "unknown sampler"),
        ({"aovs": ("curvature",)}, "unknown AOV"),
        ({"mode": "mesh", "aovs": ("depth",)}, "AOVs need --mode analytic"),
        ({"spp": 0}, "--spp must be an integer in [1, "),
        ({"seed": 2**32}, "--seed must be an integer in [0, 2**32)"),
        ({"max_depth": 0}, "max_depth must be >= 1"),
        ({"spp": True}, "--spp must be an integer"),
    ):
        with pytest.raises(InputError, match=re.escape(msg)):
            RenderSettings.make(None, **kw)
    with pytest.raises(TypeError, match="unknown render setting"):
        RenderSettings.make(None, spp_=4)
    with pytest.raises(AttributeError):
        s.spp = 3  # frozen: validated once, then unchanged

"""Datasets on a real camera's frame (issue 16, item 4): designed cameras rendered as the
calibrated (Mei) camera of a rectangular sensor with the mirror circle off-centre and cut by
the frame's edges, with lens distortion (``[frame]``), or as a given calibrated camera
(``frame.camera`` / ``frame.calibration``, a ``calibrate`` result). Small images, spp 4."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from omnistereo.cli import main
from omnistereo.dataset.frame import circle_of, real_frame_entry, rim_m
from omnistereo.dataset.scene import scene_of_sample
from omnistereo.dataset.sensor import rim_valid_radius, srgb_decode, srgb_encode
from omnistereo.dataset.spec import parse_spec, spec_from_wire, spec_hash, spec_wire
from scenes.camera import MeiCamera
from scenes.inputs import read_toml
from scenes.rig import Body, load_rig
from tests.tolerances import TOL

ROOT = Path(__file__).resolve().parents[1]
RIG = ROOT / "scenes" / "examples" / "dataset-calibration-rig.json"

FRAME_SPEC = """
[dataset]
samples = 3
seed = 5
spp = 4
outputs = ["png8", "depth"]
[rig]
file = "{rig}"
body = {{ diameter = 0.03 }}
[frame]
width = 200
height = 150
rim_px = [80.0, 84.0]
offset_px = [[-9.0, 9.0], [-6.0, 6.0]]
k1 = [-0.04, 0.04]
p1 = [-0.001, 0.001]
[scene.boards]
placement = "calibration"
rows = 5
cols = 6
square = 0.1
distance = [1.2, 1.6]
near = [0.8, 1.0]
tilt_deg = [0.0, 30.0]
[sensor]
housing_dn = 20
housing_width_px = 6
rim_soft_px = 3
"""


def _write(tmp_path, text, name="spec.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _frame_spec(tmp_path, extra="", **fmt) -> Path:
    return _write(tmp_path, FRAME_SPEC.format(rig=RIG.as_posix(), **fmt) + extra)


def test_real_frame_camera_is_the_designed_camera():
    """The Mei form sees the designed camera's rays: without distortion its image is the
    designed one scaled about the circle's centre; the rim ray lands ``rim_px`` from the
    centre and the body's blind cone on the dead radius, with distortion too."""
    rng = np.random.default_rng(3)
    e = load_rig(RIG).cameras[0].model_copy(update={"body": Body(diameter=0.03)})
    cam = e.camera()
    W0 = cam.image_size
    p0 = {"rim_px": 230.0, "offset_px": [17.5, -9.25], "k1": 0.0, "k2": 0.0, "p1": 0, "p2": 0}
    m = real_frame_entry(e, 640, 480, p0)
    mc = m.camera()
    assert isinstance(mc, MeiCamera) and mc.size == (640, 480)
    c = ((640 - 1) / 2 + 17.5, (480 - 1) / 2 - 9.25)
    assert mc.mask.center == c and (mc.cx, mc.cy) == c
    P = rng.normal(size=(200, 3)) * [1, 1, 0.3] + [0, 0, 0.5]
    uv0, ok0 = cam.project(P)
    uv1, ok1 = mc.project(P)
    both = ok0 & ok1
    assert both.sum() > 50
    c0 = (W0 - 1) / 2.0
    want = (uv0[both] - c0) * (230.0 / (W0 / 2.0)) + c
    assert np.abs(uv1[both] - want).max() < TOL["roundtrip_px"] * 1e3  # float64 closed forms
    for k1, k2 in ((0.0, 0.0), (-0.05, 0.01), (0.04, -0.005)):
        p = {**p0, "k1": k1, "k2": k2}
        mc = real_frame_entry(e, 640, 480, p).camera()
        t = np.linspace(0, 2 * np.pi, 16, endpoint=False)
        for phi, R in ((cam.phi_max, 230.0), (e.blind_phi(), mc.mask.dead_radius)):
            d = np.stack([np.sin(phi) * np.cos(t), np.sin(phi) * np.sin(t), np.cos(phi) + 0 * t], 1)
            x, y, _ = mc._normalized(d)
            g = 1 + k1 * (x * x + y * y) + k2 * (x * x + y * y) ** 2
            r = np.hypot(mc.fx * x * g, mc.fy * y * g)
            assert np.abs(r - R).max() < 1e-9
    # the blind cone: a real body's disc (0.03 m body: about a tenth of the rim radius)
    assert 0.05 < mc.mask.dead_radius / 230.0 < 0.3
    assert rim_m(cam) > 0


def test_frame_spec_round_trips_and_refuses(tmp_path, capsys):
    spec = parse_spec(read_toml(_frame_spec(tmp_path)), "spec", tmp_path)
    assert spec_hash(spec_from_wire(spec_wire(spec))) == spec_hash(spec)
    bad = {
        "mode = 'mesh'": ("spp = 4\n", 'spp = 4\nmode = "mesh"\n', "mode = 'analytic'"),
        "image_size": ("spp = 4\n", "spp = 4\nimage_size = 64\n", "image_size does not apply"),
        "folding k1": ("k1 = [-0.04, 0.04]", "k1 = [-0.6, 0.04]", "folds the image"),
        "no rim": ("rim_px = [80.0, 84.0]\n", "", "frame needs rim_px"),
        "offset": ("[-6.0, 6.0]]", "[-6.0, 90.0]]", "offset_px y"),
    }
    text = FRAME_SPEC.format(rig=RIG.as_posix())
    for what, (a, b, msg) in bad.items():
        assert a in text, what
        p = _write(tmp_path, text.replace(a, b), f"bad{len(msg)}.toml")
        assert main(["dataset", str(p), "--out", str(tmp_path / "never")]) == 2, what
        err = capsys.readouterr().err.strip()
        assert msg in err and len(err.splitlines()) == 1, (what, err)
        assert not (tmp_path / "never").exists()


def test_random_rig_frames_drawn_per_sample_fixed_rig_frames_per_dataset(tmp_path):
    fixed = parse_spec(read_toml(_frame_spec(tmp_path)), "spec", tmp_path)
    r0, r1 = (scene_of_sample(fixed, i)["rig"] for i in (0, 1))
    assert r0.to_json() == r1.to_json()  # one real rig for the whole set
    assert r0.cameras[0].cx != r0.cameras[1].cx  # each camera its own frame
    text = """
[dataset]
samples = 4
seed = 9
spp = 4
[rig]
cameras = [2, 3]
[frame]
width = 120
height = 90
rim_px = [44.0, 50.0]
offset_px = [[-5.0, 5.0], [-4.0, 4.0]]
k1 = [-0.03, 0.03]
"""
    rnd = parse_spec(read_toml(_write(tmp_path, text, "r.toml")), "spec", tmp_path)
    a, b = (scene_of_sample(rnd, i)["rig"] for i in (0, 1))
    assert a.cameras[0].cx != b.cameras[0].cx
    assert scene_of_sample(rnd, 1)["rig"].to_json() == b.to_json()  # a pure function
    # without [frame] the same spec's rigs are the designed ones, drawn as before
    plain = parse_spec(read_toml(_write(tmp_path, text.split("[frame]")[0], "p.toml")), "spec")
    hw = scene_of_sample(rnd, 1)["hardware"]
    assert hw.to_json() == scene_of_sample(plain, 1)["rig"].to_json()


@pytest.mark.slow
def test_frame_dataset_sample_is_consistent(tmp_path):
    """A rendered sample on a real frame: the image is the frame's size, black outside the
    housing ring, the valid mask is the camera's (mirror circle cut by the frame, body disc
    out, the soft rim's band out), labels lie inside it, and the saved intrinsics put the
    centre where the circle is."""
    out = tmp_path / "D"
    assert main(["dataset", str(_frame_spec(tmp_path)), "--out", str(out), "--limit", "2",
                 "--no-progress"]) == 0  # fmt: skip
    s0, s1 = out / "samples" / "0000000", out / "samples" / "0000001"
    assert (s0 / "rig.json").read_bytes() == (s1 / "rig.json").read_bytes()
    labels = json.loads((s0 / "labels.json").read_text())
    rig = load_rig(s0 / "rig.json")
    seen = 0
    for e in rig.cameras:
        cam = e.camera()
        circ = circle_of(cam)
        lab = labels["cameras"][e.name]
        assert (lab["width"], lab["height"]) == (200, 150)
        K = np.array(lab["opencv_omnidir"]["K"])
        assert (K[0, 2], K[1, 2]) == cam.mask.center
        assert abs(circ.cx - 99.5) > 0.1 and circ.radius > 75  # off-centre, cut top and bottom
        assert lab["hardware"]["body"]["diameter"] == 0.03
        img = cv2.imread(str(s0 / f"{e.name}.png"), cv2.IMREAD_UNCHANGED)
        assert img.shape[:2] == (150, 200)
        valid = cv2.imread(str(s0 / lab["valid"]), cv2.IMREAD_UNCHANGED) == 255
        # the camera's mask less the soft rim's band (the housing blends in by > 10 %)
        rv = rim_valid_radius(labels["sensor"], circ)
        assert rv < circ.radius - 1.0
        assert np.array_equal(valid, cam.valid_mask() & (circ.radius_map() <= rv))
        assert valid[0].any() and valid[-1].any()  # the frame cuts the circle top and bottom
        r = circ.radius_map()
        assert np.all(img[r > circ.radius + 6.5] == 0)  # beyond the housing ring: black
        assert img[valid].mean() > 20
        disc = r < cam.mask.dead_radius - 1.5  # the body's dark disc
        assert disc.sum() > 10 and img[disc].max() <= 5
        fs = cv2.FileStorage(str(s0 / f"{e.name}_opencv.yaml"), cv2.FILE_STORAGE_READ)
        assert int(fs.getNode("image_width").real()) == 200
        fs.release()
        for pts in labels["observations"][e.name].values():
            uv = np.array([p for p in pts if p is not None], dtype=float).reshape(-1, 2)
            seen += len(uv)
            assert cam.mask.contains(uv).all()
            iu, iv = np.rint(uv).astype(int).T
            assert valid[iv, iu].mean() > 0.95
    assert seen > 0
    assert main(["dataset", "verify", str(out)]) == 0


@pytest.mark.slow
def test_frame_dataset_two_workers_byte_identical(tmp_path):
    """A fixed rig on a real frame with 2 workers: the same bytes as 1 worker."""
    from tests.test_dataset import _trees_equal

    spec = _frame_spec(tmp_path)
    a, b = tmp_path / "A", tmp_path / "B"
    for out, w in ((a, "1"), (b, "2")):
        argv = ["dataset", str(spec), "--out", str(out), "--limit", "3", "--workers", w]
        assert main([*argv, "--no-progress"]) == 0
    assert _trees_equal(a, b) == []


@pytest.mark.slow
def test_calibrated_camera_renders_and_corners_reproject(tmp_path):
    """``frame.calibration``: every camera is a ``calibrate`` result's camera (Mei with
    distortion); its rendered board corners, found by cornerSubPix, sit on the model's
    projections (the labels) to < 0.1 px."""
    cam = {
        "model": "mei", "xi": 0.95, "fx": 200.0, "fy": 201.0, "skew": 0.0, "cx": 323.0,
        "cy": 236.5, "k1": -0.08, "k2": 0.01, "p1": 4e-4, "p2": -3e-4, "width": 640,
        "height": 480, "mask": {"center": [321.0, 239.0], "radius": 250.0, "dead_radius": 30.0},
    }  # fmt: skip
    (tmp_path / "calib.json").write_text(json.dumps({"model": "mei", "camera": cam}))
    text = FRAME_SPEC.format(rig=RIG.as_posix())
    head, tail = text.split("[frame]")
    boards = tail[tail.index("[scene.boards]") : tail.index("[sensor]")]
    # 16 spp (4 leave the edges' anti-aliasing noisy: 0.11 px mean at 4 spp, measured)
    head = head.replace("spp = 4", "spp = 16")
    spec = _write(tmp_path, head + '[frame]\ncalibration = "calib.json"\n' + boards)
    parsed = parse_spec(read_toml(spec), "spec", tmp_path)
    assert parsed.frame.camera["k1"] == -0.08  # read once: workers get the camera itself
    assert spec_hash(spec_from_wire(spec_wire(parsed))) == spec_hash(parsed)
    out = tmp_path / "D"
    assert main(["dataset", str(spec), "--out", str(out), "--limit", "1", "--no-progress"]) == 0
    errs = []
    for s in ("0000000",):  # the board for the whole rig: both cameras see it
        d = out / "samples" / s
        labels = json.loads((d / "labels.json").read_text())
        for name, lab in labels["cameras"].items():
            assert lab["rig"]["k1"] == -0.08 and lab["opencv_omnidir"]["D"][0] == -0.08
            assert "hardware" not in lab  # a given calibrated camera has no designed mirror
            g = cv2.imread(str(d / f"{name}.png"), cv2.IMREAD_GRAYSCALE).astype(np.float32)
            for pts in labels["observations"][name].values():
                uv = np.array([p for p in pts if p is not None], dtype=float).reshape(-1, 2)
                if name not in labels["targets"][0]["seen_whole_by"]:
                    continue  # cut by the rim or partly hidden (by the other camera's body)
                init = (uv + 0.6).astype(np.float32).reshape(-1, 1, 2)
                crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-5)
                # a 7 x 7 window: 11 x 11 reaches the next corners of foreshortened boards
                found = cv2.cornerSubPix(g, init, (3, 3), (-1, -1), crit).reshape(-1, 2)
                errs.append(found - uv)
    e = np.concatenate(errs)
    assert len(e) >= 40
    dist = np.linalg.norm(e, axis=1)
    assert dist.mean() < 0.1, dist.mean()  # measured 0.065 (max 0.15) on 2 samples
    assert math.hypot(*e.mean(axis=0)) < TOL["corner_bias_calibrated_px"]


def test_segments_hit_cylinder_against_dense_sampling(rng):
    """The labels' occlusion by the other cameras' bodies: the closed-form segment/cylinder
    test equals a dense walk along each segment (seeded random frame and segments)."""
    from omnistereo.dataset.scene import segments_hit_cylinder

    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    T = np.eye(4)
    T[:3, :3] = Q * np.sign(np.linalg.det(Q))
    T[:3, 3] = [0.3, -0.2, 0.5]
    O = np.array([1.0, 0.5, 0.2])
    P = rng.normal(size=(2000, 3)) * 1.5
    got = segments_hit_cylinder(O, P, T, 0.2, 0.1, 0.6)
    s = np.linspace(0.0, 1.0, 4001)
    X = (O + s[None, :, None] * (P - O)[:, None, :] - T[:3, 3]) @ T[:3, :3]
    inside = (X[..., 0] ** 2 + X[..., 1] ** 2 <= 0.04) & (X[..., 2] >= 0.1) & (X[..., 2] <= 0.6)
    want = inside.any(axis=1)
    assert want.sum() > 20 and (got != want).sum() <= 2  # grazing segments: the walk's step


def test_visible_ceiling_lights_saturate_and_new_keys_keep_old_hashes(tmp_path):
    """``lighting.visible_lights``: emitter-mode samples show the lights as saturating ceiling
    panels (refused with path lighting); a spec without the new keys hashes as before."""
    from omnistereo.dataset.sample import make_sample

    base = """
[dataset]
samples = 2
seed = 4
image_size = 48
spp = 1
[rig]
cameras = 2
axis = "up"
[scene.boards]
count = 0
"""
    plain = parse_spec(read_toml(_write(tmp_path, base, "a.toml")), "spec")
    same = base + "[lighting]\nvisible_lights = false\nlight_size = [0.1, 0.25]\n"
    assert spec_hash(parse_spec(read_toml(_write(tmp_path, same, "b.toml")), "s")) == spec_hash(
        plain
    )
    lit = base + "[lighting]\nvisible_lights = true\nlights = 2\npower = 5.0\n"
    lit += "light_size = [0.1, 0.15]\n"
    spec = parse_spec(read_toml(_write(tmp_path, lit, "c.toml")), "spec")
    files = make_sample(spec, 0)
    labels = json.loads(files["labels.json"])
    assert labels["lighting"]["lights"] == 2 and labels["lighting"]["visible_lights"]
    img = cv2.imdecode(np.frombuffer(files["cam0.png"], np.uint8), cv2.IMREAD_UNCHANGED)
    ref = cv2.imdecode(
        np.frombuffer(make_sample(plain, 0)["cam0.png"], np.uint8), cv2.IMREAD_UNCHANGED
    )
    assert (img == 255).mean() > 0.005 and (ref == 255).mean() == 0
    bad = lit.replace("[lighting]\n", '[lighting]\nmode = "path"\n')
    p = _write(tmp_path, bad, "d.toml")
    assert main(["dataset", str(p), "--out", str(tmp_path / "never")]) == 2


def test_radial_defocus_grows_to_the_rim():
    """``defocus_px``: the blur's sigma is ``blur_sigma_px`` at the circle's centre and grows
    as (r / R)^2 to ``blur_sigma_px + defocus_px`` (measured on the spread of single lit
    pixels, off-centre circle)."""
    from omnistereo.dataset.frame import Circle
    from omnistereo.dataset.sensor import DEFOCUS_LEVELS, apply_sensor, sensor_params
    from omnistereo.dataset.spec import SensorSection

    circ = Circle(240, 200, 110.0, 96.0, 90.0)
    p = sensor_params(None, SensorSection(blur_sigma_px=0.8, defocus_px=2.4))
    img = np.zeros((200, 240, 3))
    spots = []
    for j in (0, 2, DEFOCUS_LEVELS - 2):
        r = circ.radius * math.sqrt(j / (DEFOCUS_LEVELS - 1))
        u, v = round(circ.cx + r), round(circ.cy)
        img[v, u] = 1.0
        spots.append((u, v, math.hypot(u - circ.cx, v - circ.cy) / circ.radius))
    x = apply_sensor(img, p, None, np.ones((200, 240), bool), circ)[..., 0]
    yy = np.mgrid[-12:13, -12:13][0]
    for u, v, rr in spots:
        w = x[v - 12 : v + 13, u - 12 : u + 13]
        sig = math.sqrt((w * yy**2).sum() / w.sum())  # across the radius: one level
        want = 0.8 + 2.4 * rr**2
        assert abs(sig / want - 1) < 0.06, (rr, sig, want)


def test_boards_with_unresolvable_squares_are_flagged(tmp_path):
    """``boards.min_square_px``: each board's least corner spacing per camera is recorded
    and a board is flagged when too few cameras see it whole with squares that large."""
    from omnistereo.dataset.sample import make_sample

    text = """
[dataset]
samples = 1
seed = 11
image_size = 64
spp = 1
[scene.boards]
rows = 4
cols = 5
square = 0.15
distance = [1.3, 1.6]
min_cameras = 1
min_square_px = {px}
"""
    out = {}
    for px in (0.5, 500.0):
        spec = parse_spec(read_toml(_write(tmp_path, text.format(px=px), f"{px}.toml")), "s")
        (t,) = json.loads(make_sample(spec, 0)["labels.json"])["targets"]
        out[px] = t
    seen = {c: v for c, v in out[0.5]["square_px"].items() if v is not None}
    assert seen and all(0.5 < v < 500 for v in seen.values())
    assert not out[0.5]["flagged"] and out[0.5]["seen_whole_by"]
    assert out[500.0]["flagged"] and out[500.0]["seen_whole_by"] == []


def test_hands_over_boards_hide_corners_and_windows_face_the_room(tmp_path, rng):
    """``boards.hands``: a hand-like prop in front of each board's patterned side, over its
    edge; the corners it hides are unseen in the labels' visibility. ``lighting.windows``:
    wall panels inside the room facing into it. Without the keys, the spec hashes as before."""
    from omnistereo.dataset.sample import window_quads
    from omnistereo.dataset.scene import visibility
    from render import world

    text = FRAME_SPEC.format(rig=RIG.as_posix()).replace(
        "tilt_deg = [0.0, 30.0]\n", "tilt_deg = [0.0, 30.0]\nhands = 1.0\n"
    )
    spec = parse_spec(read_toml(_write(tmp_path, text, "h.toml")), "spec", tmp_path)
    plain = parse_spec(read_toml(_frame_spec(tmp_path)), "spec", tmp_path)
    same = FRAME_SPEC.format(rig=RIG.as_posix()) + "\n[lighting]\nwindows = 0\n"
    same = same.replace("tilt_deg = [0.0, 30.0]\n", "tilt_deg = [0.0, 30.0]\nhands = 0.0\n")
    assert spec_hash(parse_spec(read_toml(_write(tmp_path, same, "s.toml")), "s", tmp_path)) == (
        spec_hash(plain)
    )
    hidden = 0
    for i in range(6):
        sc = scene_of_sample(spec, i)
        (b,) = sc["boards"]
        hands = [p for p in sc["props"] if p.kind == "hand"]
        assert len(hands) == 1
        _, _, n = b.frame()
        d = (hands[0].vertices - np.asarray(b.center)) @ n
        assert d.min() > 0.0 and d.max() < 0.2  # in front of the patterned side, close
        vis = visibility(sc["rig"], sc["boards"], sc["props"], sc["hardware"])
        for e in sc["rig"].cameras:
            h = world.hidden_by_props(e.position, b.corners_world(), hands)
            assert not (vis[e.name][b.name][1] & h).any()
            hidden += int(h.sum())
        # the same scene without hands differs only by the hands
        assert sc["boards"][0].center == scene_of_sample(plain, i)["boards"][0].center
    assert hidden > 0
    lo, hi = np.array([-2.0, -3.0, 0.0]), np.array([2.0, 3.0, 2.8])
    V, F = window_quads(lo, hi, rng, 5)
    assert V.shape == (20, 3) and F.shape == (10, 3)
    assert np.all(V >= lo) and np.all(V <= hi)
    mid = (lo + hi) / 2
    for f in F:
        a, b_, c = V[f]
        nrm = np.cross(b_ - a, c - a)
        assert nrm @ (mid - a) > 0  # facing into the room


def test_housing_level_is_the_encoded_images():
    """``housing_dn`` is the 8-bit level of the written image, sRGB encoded or linear."""
    from omnistereo.dataset.frame import Circle
    from omnistereo.dataset.sensor import apply_sensor, quantize, sensor_params
    from omnistereo.dataset.spec import SensorSection

    circ = Circle(80, 60, 40.0, 29.5, 25.0)
    for enc in ("srgb", "linear"):
        s = SensorSection(housing_dn=25.0, housing_width_px=100.0, encoding=enc)
        x = apply_sensor(np.full((60, 80, 3), 0.5), sensor_params(None, s), None,
                         circ.inside(), circ)  # fmt: skip
        img = quantize(x, enc, 8)
        assert np.all(img[circ.radius_map() > circ.radius + 1] == 25), enc


@pytest.mark.slow
def test_real_camera_example_small(tmp_path):
    """The shipped real-camera example at a quarter of its frame: one-channel PNG and JPEG
    of the frame's size, the circle cut top and bottom, a dark disc of 0.14-0.24 of the rim
    radius (as real sets show), the housing at its stated level outside the rim."""
    ex = ROOT / "scenes" / "examples" / "dataset-real-camera.toml"
    text = ex.read_text().replace('file = "dataset-calibration-rig.json"', f'file = "{RIG}"')
    text = text.replace("width = 800", "width = 200").replace("height = 600", "height = 150")
    text = text.replace("rim_px = [300.0, 320.0]", "rim_px = [75.0, 80.0]")
    text = text.replace("[[-25.0, 25.0], [-12.0, 12.0]]", "[[-6.0, 6.0], [-3.0, 3.0]]")
    text = text.replace("spp = 16", "spp = 2").replace("min_square_px = 4.0", "")
    text = text.replace("rim_soft_px = [7.5, 15.0]", "rim_soft_px = [1.9, 3.75]")  # a quarter
    out = tmp_path / "R"
    argv = ["dataset", str(_write(tmp_path, text)), "--out", str(out), "--limit", "1"]
    assert main([*argv, "--no-progress"]) == 0
    d = out / "samples" / "0000000"
    labels = json.loads((d / "labels.json").read_text())
    for e in load_rig(d / "rig.json").cameras:
        m = e.camera().mask
        assert 0.14 <= m.dead_radius / m.radius <= 0.24
        png = cv2.imread(str(d / f"{e.name}.png"), cv2.IMREAD_UNCHANGED)
        jpg = cv2.imread(str(d / f"{e.name}.jpg"), cv2.IMREAD_UNCHANGED)
        assert png.shape == jpg.shape == (150, 200)
        valid = cv2.imread(str(d / f"{e.name}_valid.png"), cv2.IMREAD_UNCHANGED) > 0
        mask = e.camera().valid_mask()
        assert mask[0].any() and mask[-1].any()  # the frame cuts the circle top and bottom
        # the valid pixels: the mask less the soft rim's band
        assert not (valid & ~mask).any() and (mask & ~valid).any()
        circ = circle_of(e.camera())
        ring = circ.radius_map() > circ.radius + 3
        level = labels["sensor"]["housing_dn"]
        # graded towards housing_outer_dn, plus a glass tube's reflection of the scene (at
        # most housing_reflect of full scale, linear): between the stated levels
        own = labels["cameras"][e.name].get("sensor", {})
        lo = min(level, own.get("housing_outer_dn", level), own.get("holder_dn", level))
        hi = max(level, own.get("housing_outer_dn", level), own.get("holder_dn", level))
        hi = 255 * float(srgb_encode(srgb_decode(hi / 255) + own.get("housing_reflect", 0.0)))
        assert lo - 3 < np.median(png[ring]) < hi + 3  # noise and JPEG aside

"""The camera body in front of the mirror (issue 16 item 3): its blind cone (one rule in
:class:`scenes.rig.CameraEntry`), the rendered dark disc and the dataset's valid mask, the
design/preview coverage without the blind points; no body stated: nothing changes."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from omnistereo.cli import main
from optimize.coverage import BOTH, coverage_3d, error_field
from optimize.design import design
from scenes.rig import Body, CameraEntry
from scenes.room import load_room

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "scenes" / "examples"


def _entry(body=None, **kw):
    d = dict(
        name="a",
        position=(0.0, 0.0, 1.0),
        axis=(0.0, 1.0, 0.0),
        eccentricity=1.58,
        perspective_fov_deg=60.0,
        image_size=200,
    )
    d.update(kw)
    return CameraEntry(**d, **({"body": body} if body is not None else {}))


def test_blind_cone_geometry_and_defaults():
    b = Body(diameter=0.02)
    assert (b.length, b.lens_diameter, b.lens_length) == pytest.approx((0.04, 0.012, 0.01))
    e = _entry(b)
    c = e.camera().c
    # the widest front face seen from the viewpoint: lens at 2c, body at 2c + lens_length
    want = max(math.atan2(0.006, 2 * c), math.atan2(0.01, 2 * c + 0.01))
    assert e.blind_phi() == pytest.approx(want, rel=1e-12)
    assert _entry().blind_phi() == 0.0
    # points just inside / outside the cone (camera frame z = axis = world +y)
    rng = np.random.default_rng(5)
    phi = e.blind_phi() + np.array([-1e-3, 1e-3])
    psi = rng.uniform(0, 2 * np.pi, 2)
    d = np.stack([np.sin(phi) * np.cos(psi), np.cos(phi), np.sin(phi) * np.sin(psi)], 1)
    P = np.asarray(e.position) + 3.0 * d
    assert e.in_view(P).tolist() == [False, True]
    uv, ok = e.project(P)
    assert ok.tolist() == [False, True] and np.isnan(uv[0]).all()
    assert _entry().in_view(P).all()  # without a body both are seen
    _, _, ok_r = e.rays(_entry().project(P)[0])
    assert ok_r.tolist() == [False, True]


def test_no_body_leaves_entries_as_they_were():
    e = _entry()
    assert "body" not in e.model_dump(mode="json")
    assert "body" in _entry(Body(diameter=0.02)).model_dump(mode="json")
    with pytest.raises(ValueError, match="lens_diameter"):
        Body(diameter=0.01, lens_diameter=0.02)


def test_coverage_leaves_out_the_blind_cone(tmp_path):
    text = (EXAMPLES / "paper-room.toml").read_text()
    text = text.replace("[camera]\n", "[camera]\nbody = { diameter = 0.02 }\n", 1)
    p = tmp_path / "room.toml"
    p.write_text(text)
    room_b, room = load_room(p), load_room(EXAMPLES / "paper-room.toml")
    rig_b, rig = design(room_b, "bisection"), design(room, "bisection")
    assert all(e.body is not None for e in rig_b.cameras)
    assert all(e.body is None for e in rig.cameras)
    cb, c0 = rig_b.coverage_3d, rig.coverage_3d
    assert cb["in_both_views"] < c0["in_both_views"]
    assert cb == coverage_3d(rig_b, room_b)
    # a point on the first camera's axis, seen by the other: BOTH without the body only
    e0 = rig.cameras[0]
    P = np.asarray(e0.position) + 2.0 * np.asarray(e0.axis)
    assert error_field(rig, P[None]).coverage[0] == BOTH
    assert error_field(rig_b, P[None]).coverage[0] != BOTH


@pytest.mark.slow
def test_dataset_renders_the_body_and_masks_it(tmp_path):
    rig = json.loads((EXAMPLES / "dataset-calibration-rig.json").read_text())
    (tmp_path / "rig.json").write_text(json.dumps(rig))
    spec = tmp_path / "s.toml"
    spec.write_text(
        "[dataset]\nsamples = 1\nseed = 3\nimage_size = 160\nspp = 4\n"
        'outputs = ["png8", "depth"]\n[rig]\nfile = "rig.json"\n'
        'body = { diameter = 0.03 }\n[scene]\ntextures = ["noise"]\n'
        "wall_brightness = 0.6\n[scene.boards]\ncount = 0\n"
    )
    out = tmp_path / "D"
    assert main(["dataset", str(spec), "--out", str(out)]) == 0
    s = out / "samples" / "0000000"
    labels = json.loads((s / "labels.json").read_text())
    for cam in ("left", "right"):
        img = cv2.imread(str(s / f"{cam}.png"), cv2.IMREAD_GRAYSCALE)
        valid = cv2.imread(str(s / f"{cam}_valid.png"), cv2.IMREAD_GRAYSCALE) > 0
        entry = CameraEntry(**labels["cameras"][cam]["rig"])
        assert labels["cameras"][cam]["blind_phi_deg"] == pytest.approx(
            math.degrees(entry.blind_phi())
        )
        W = img.shape[0]
        r = np.hypot(*(np.mgrid[0:W, 0:W] - (W - 1) / 2))
        blind = ~valid & (r < W / 4)
        assert blind.sum() > 20  # the disc is there
        core = cv2.erode(blind.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        assert img[core].max() <= 2  # near-black hardware, no scene behind it
        ring = valid & (r < W / 4) & ~(cv2.dilate(blind.astype(np.uint8), np.ones((5, 5))) > 0)
        assert img[ring].mean() > 20  # the walls around it
    from omnistereo.dataset import Dataset

    got = Dataset(out)[0]["valid"]["right"]
    assert got.dtype == bool and np.array_equal(got, valid)
    # without the body: no mask file, the centre shows the scene
    spec.write_text(spec.read_text().replace("body = { diameter = 0.03 }\n", ""))
    out2 = tmp_path / "D2"
    assert main(["dataset", str(spec), "--out", str(out2)]) == 0
    s2 = out2 / "samples" / "0000000"
    assert not (s2 / "left_valid.png").exists()
    img2 = cv2.imread(str(s2 / "left.png"), cv2.IMREAD_GRAYSCALE)
    assert img2[core].mean() > 20


def _strut_entry(**holder):
    return _entry(Body(diameter=0.02, struts=3, **holder))


def test_struts_geometry_and_defaults():
    e = _strut_entry()
    cam = e.camera()
    b = e.body
    assert b.strut_diameter == pytest.approx(0.002)
    rods = b.strut_cylinders(cam)
    assert len(rods) == 3
    R = np.hypot(rods[0][0], rods[0][1])
    assert R == pytest.approx(cam.rim_radius + 0.002)  # default: clear of the mirror
    assert rods[0][3:] == pytest.approx((cam.rim_z, 2 * cam.c))
    # rays from the viewpoint at the middle of each rod hit; between the rods, and past
    # either end, they do not (independent of the solver: built from the rods' positions)
    rng = np.random.default_rng(11)
    hit, miss = [], []
    for x, y, r, z0, z1 in rods:
        for z in rng.uniform(z0, z1, 4):
            hit.append((x, y, z))
            s = rng.uniform(-0.8, 0.8) * r  # across the rod, inside it
            hit.append((x - s * y / R, y + s * x / R, z))
            s = rng.uniform(1.2, 3.0) * r  # beside it
            miss.append((x - s * y / R, y + s * x / R, z))
        miss += [(x, y, z1 + 0.01), (x, y, z0 - 0.01)]
        a = math.atan2(y, x) + math.pi / 3  # half-way to the next rod
        miss.append((R * math.cos(a), R * math.sin(a), 0.5 * (z0 + z1)))
    assert b.struts_hit(np.array(hit), cam).all()
    assert not b.struts_hit(np.array(miss), cam).any()
    assert not b.struts_hit(-np.array(hit), cam).any()  # behind the viewpoint
    # one rule: a world point behind a rod is out of view, and its pixel has no ray
    d = np.array(hit[:1]) / np.linalg.norm(hit[0])
    P = e.cam2world()[:3, :3] @ (3.0 * d[0]) + np.asarray(e.position)
    assert not e.in_view(P[None])[0]
    assert not e.project(P[None])[1][0]
    uv = _entry(Body(diameter=0.02)).project(P[None])[0]
    assert not e.rays(uv)[2][0]
    # nothing stated: entries and dumps as before (no keys), the cone alone
    assert "struts" not in Body(diameter=0.02).model_dump(mode="json")
    assert e.model_dump(mode="json")["body"]["struts"] == 3
    with pytest.raises(ValueError, match="into the mirror"):
        _strut_entry(holder_radius=cam.rim_radius)
    with pytest.raises(ValueError, match="need struts"):
        Body(diameter=0.02, holder_radius=0.05)


def test_struts_rendered_dark_and_masked(tmp_path):
    rig = json.loads((EXAMPLES / "dataset-calibration-rig.json").read_text())
    (tmp_path / "rig.json").write_text(json.dumps(rig))
    spec = tmp_path / "s.toml"
    spec.write_text(
        "[dataset]\nsamples = 1\nseed = 3\nimage_size = 96\nspp = 2\n"
        'outputs = ["png8"]\n[rig]\nfile = "rig.json"\n'
        "body = { diameter = 0.03, struts = 4, strut_diameter = 0.004 }\n"
        '[scene]\ntextures = ["noise"]\nwall_brightness = 0.6\n[scene.boards]\ncount = 0\n'
    )
    out = tmp_path / "D"
    assert main(["dataset", str(spec), "--out", str(out)]) == 0
    s = out / "samples" / "0000000"
    labels = json.loads((s / "labels.json").read_text())
    entry = CameraEntry(**labels["cameras"]["left"]["rig"])
    assert entry.body.struts == 4
    img = cv2.imread(str(s / "left.png"), cv2.IMREAD_GRAYSCALE)
    valid = cv2.imread(str(s / "left_valid.png"), cv2.IMREAD_GRAYSCALE) > 0
    W = img.shape[0]
    v, u = np.mgrid[0:W, 0:W]
    cam = entry.camera()
    d, ok = cam.unproject(np.stack([u.ravel(), v.ravel()], 1).astype(float))
    rod = (ok & entry.body.struts_hit(d, cam)).reshape(W, W)
    assert rod.sum() > 20  # the struts are in the picture
    assert not (valid & rod).any()  # and out of the mask
    core = cv2.erode(rod.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    assert core.any() and img[core].mean() <= 8  # near-black rods
    ring = valid & ~(cv2.dilate(rod.astype(np.uint8), np.ones((5, 5))) > 0)
    assert img[ring].mean() > 20


def test_struts_refused_where_no_mirror_rim_places_them():
    from omnistereo.dataset.frame import real_frame_entry
    from scenes.errors import InputError

    e = _strut_entry()
    p0 = {"rim_px": 90.0, "offset_px": [0.0, 0.0], "k1": 0.0, "k2": 0.0, "p1": 0, "p2": 0}
    with pytest.raises(InputError, match="struts"):
        real_frame_entry(e, 200, 200, p0)  # a circle mask cannot hold them
    m = real_frame_entry(_entry(Body(diameter=0.02)), 200, 200, p0).model_dump(mode="json")
    m["body"] = {"diameter": 0.02, "struts": 2}  # a calibrated entry has no mirror rim
    with pytest.raises(ValueError, match="body"):
        CameraEntry(**m)


def test_struts_hide_boards_from_the_other_cameras():
    from types import SimpleNamespace

    from omnistereo.dataset.scene import hidden_by_bodies

    e = _strut_entry()
    cam, T = e.camera(), e.cam2world()
    x, y, r, z0, z1 = e.body.strut_cylinders(cam)[1]
    S = T[:3, :3] @ (x, y, 0.5 * (z0 + z1)) + T[:3, 3]  # a rod's middle, world
    axis = T[:3, 2]
    radial = T[:3, :3] @ (x, y, 0.0)
    v = np.cross(axis, radial / np.linalg.norm(radial))  # tangent: clear of the body
    ru = radial / np.linalg.norm(radial)
    O, P = S + 0.5 * v, np.stack([S - 0.5 * v, S - 0.5 * v + 8 * r * ru])  # through, beside
    rig = SimpleNamespace(cameras=[e])
    assert hidden_by_bodies(O, P, rig, "other").tolist() == [True, False]
    assert not hidden_by_bodies(O, P, rig, e.name).any()  # its own struts: by the cone rule
    plain = SimpleNamespace(cameras=[_entry(Body(diameter=0.02))])
    assert not hidden_by_bodies(O, P, plain, "other").any()

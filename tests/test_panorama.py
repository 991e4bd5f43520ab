"""Panoramas, cube maps and rectified pairs from the one camera model; depth conventions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scenes import depth as dp
from scenes import panorama as pano
from scenes.camera import (
    AssemblyErrors,
    BuiltCamera,
    MeiCamera,
    OmniCamera,
    ValidMask,
    cam2world_from_axis,
)
from scenes.errors import InputError
from tests.tolerances import TOL


def _omni():
    return OmniCamera.from_fov(1.85, 60.0, 400)


def _mei():
    """A calibrated camera with distortion and an off-centre frame (a real camera's shape)."""
    return MeiCamera(
        xi=1.1,
        fx=260.0,
        fy=262.0,
        skew=0.0,
        cx=330.0,
        cy=236.0,
        k1=-0.05,
        k2=0.01,
        p1=3e-4,
        p2=-2e-4,
        width=640,
        height=480,
        mask=ValidMask(center=(330.0, 236.0), radius=230.0, dead_radius=30.0),
    )


def _points_in_view(cam, rng, n=400):
    """Scene points (camera frame) seen by ``cam``: unprojections of random valid pixels."""
    W, H = cam.size
    m = cam.valid_mask()
    uv = np.stack([rng.uniform(0, W - 1, 4 * n), rng.uniform(0, H - 1, 4 * n)], -1)
    keep = m[np.rint(uv[:, 1]).astype(int), np.rint(uv[:, 0]).astype(int)]
    out = cam.unproject(uv[keep][:n])
    rays = out[-2]
    return rays * rng.uniform(0.5, 8.0, (len(rays), 1))


@pytest.mark.parametrize("make", [_omni, _mei], ids=["designed", "calibrated"])
def test_equirect_lookup_is_the_models_projection(make):
    cam = make()
    rng = np.random.default_rng(3)
    P = _points_in_view(cam, rng)
    R = pano.axis_up()
    W, H = 720, 360
    ij = pano.dirs_to_equirect(P @ R, W, H)  # the pixel where each point lands (fractional)
    # the panorama's direction at that fractional pixel, back through the lookup
    lon = -math.pi + (ij[:, 0] + 0.5) * 2 * math.pi / W
    lat = -math.pi / 2 + (ij[:, 1] + 0.5) * math.pi / H
    d = np.stack([np.cos(lat) * np.sin(lon), np.sin(lat), np.cos(lat) * np.cos(lon)], -1)
    uv, ok = pano.lookup(cam, d, R)
    want, seen = cam.project(P)
    assert ok.mean() > 0.95 and seen.all()
    assert np.max(np.abs(uv[ok] - want[ok])) < TOL["pano_px"]


@settings(max_examples=50, deadline=None)
@given(st.integers(8, 64).map(lambda k: 2 * k), st.integers(0, 10_000))
def test_equirect_grid_round_trips(W, seed):
    H = W // 2
    rng = np.random.default_rng(seed)
    ij = np.stack([rng.uniform(-0.49, W - 0.51, 20), rng.uniform(0, H - 1, 20)], -1)
    d = pano.equirect_dirs(W, H)
    # pixel centres map to themselves
    back = pano.dirs_to_equirect(d, W, H)
    grid = np.stack(np.meshgrid(np.arange(W), np.arange(H)), -1)
    assert np.max(np.abs(back - grid)) < 1e-9
    lon = -math.pi + (ij[:, 0] + 0.5) * 2 * math.pi / W
    lat = -math.pi / 2 + (ij[:, 1] + 0.5) * math.pi / H
    dd = np.stack([np.cos(lat) * np.sin(lon), np.sin(lat), np.cos(lat) * np.cos(lon)], -1)
    assert np.max(np.abs(pano.dirs_to_equirect(dd, W, H) - ij)) < 1e-9


def test_equirect_convention_is_colmaps():
    pycolmap = pytest.importorskip("pycolmap")
    W, H = 64, 32
    c = pycolmap.Camera(model="EQUIRECTANGULAR", width=W, height=H, params=[W, H])
    rng = np.random.default_rng(5)
    d = rng.normal(size=(200, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    colmap = np.asarray(c.img_from_cam(d)) - 0.5  # COLMAP's pixel centres are at +0.5
    assert np.max(np.abs(colmap - pano.dirs_to_equirect(d, W, H))) < 1e-9


def _scene_value(d):
    """A smooth function of direction: what a scene at infinity looks like."""
    return 0.5 + 0.3 * d[..., 0] + 0.15 * d[..., 1] * d[..., 2] + 0.05 * np.sin(3 * d[..., 2])


@pytest.mark.parametrize("make", [_omni, _mei], ids=["designed", "calibrated"])
def test_panorama_of_an_image_is_the_scene_seen_from_the_viewpoint(make):
    cam = make()
    rays, ok = dp.pixel_rays(cam)
    img = np.where(ok, _scene_value(np.nan_to_num(rays)), 0.0)
    W, H = 360, 180
    uv, good = pano.equirect_map(cam, W, H)
    out = pano.remap(img, uv, good)
    truth = _scene_value(pano.equirect_dirs(W, H) @ pano.axis_up().T)
    inner = pano.remap(ok.astype(float), uv, good) == 1.0  # all four neighbours valid
    assert inner.mean() > 0.3
    # bilinear interpolation of a smooth image: small error; a flip would be O(0.3)
    assert np.max(np.abs(out[inner] - truth[inner])) < 0.01
    cube = pano.cube_maps(cam, 96)
    for name, d in pano.cube_dirs(96).items():
        uvf, okf = cube[name]
        inner = pano.remap(ok.astype(float), uvf, okf) == 1.0
        if inner.any():
            got = pano.remap(img, uvf, okf)
            want = _scene_value(d @ pano.axis_up().T)
            assert np.max(np.abs(got[inner] - want[inner])) < 0.01, name


def test_cube_faces_tile_the_sphere():
    dirs = pano.cube_dirs(32)
    allv = np.concatenate([d.reshape(-1, 3) for d in dirs.values()])
    # each face's pixel directions lie in its own frustum: the face axis is the largest
    for name, fwd, _ in pano.CUBE_FACES:
        d = dirs[name].reshape(-1, 3)
        k = int(np.argmax(np.abs(fwd)))
        assert np.all(np.abs(d[:, k]) >= np.abs(d).max(1) - 1e-12)
        assert np.all(np.sign(d[:, k]) == np.sign(fwd[k]))
    assert len(allv) == 6 * 32 * 32


def test_rectified_pair_shares_columns_and_triangulates():
    cam = _omni()
    T1 = cam2world_from_axis([0.0, 0.0, 1.0], [0.0, 1.0, 0.0])
    T2 = cam2world_from_axis([0.3, 0.1, 1.8], [0.2, 1.0, 0.1])
    R = pano.rectified_pano2world(T1[:3, 3], T2[:3, 3])
    rng = np.random.default_rng(11)
    P = rng.uniform([-3, 1, 0], [3, 5, 3], (300, 3))
    W, H = 1024, 512
    ij, lonlat = [], []
    for T in (T1, T2):
        d = (P - T[:3, 3]) @ R  # world -> rectified panorama frame
        ij.append(pano.dirs_to_equirect(d, W, H))
        lonlat.append(pano.lon_lat(d))
        # and it is where the camera's own panorama (pano2cam = R_c2w^T R) puts it
        d_cam = (P - T[:3, 3]) @ T[:3, :3]
        uv, ok = pano.lookup(cam, d_cam @ (T[:3, :3].T @ R), T[:3, :3].T @ R)
        want, seen = cam.project(d_cam)
        both = ok & seen
        assert np.max(np.abs(uv[both] - want[both])) < TOL["pano_px"]
    assert np.max(np.abs(ij[0][:, 0] - ij[1][:, 0])) < 1e-9  # same column
    B = float(np.linalg.norm(T2[:3, 3] - T1[:3, 3]))
    Q = pano.triangulate_rectified(lonlat[0][0], lonlat[0][1], lonlat[1][1], B)
    back = T1[:3, 3] + Q @ R.T
    assert np.max(np.abs(back - P)) < TOL["rectified_m"]


def test_non_central_camera_states_its_cost():
    nominal = _omni()
    assert pano.non_centrality(nominal)["max_mm"] == 0.0
    built = BuiltCamera(nominal, AssemblyErrors(pinhole_offset_mm=(0.0, 0.0, 2.0)))
    nc = pano.non_centrality(built)
    assert nc["max_mm"] > 0.01
    cost = pano.unwarp_cost_px(built)
    assert cost[0.5]["max_px"] > cost[5.0]["max_px"] > 0  # parallax falls with depth
    ideal = BuiltCamera(nominal, AssemblyErrors())
    assert pano.non_centrality(ideal)["max_mm"] == 0.0


def test_bad_sizes_are_refused():
    with pytest.raises(InputError):
        pano.equirect_dirs(0, 10)
    with pytest.raises(InputError):
        pano.equirect_dirs(100_000, 100_000)
    with pytest.raises(InputError):
        pano.rectified_pano2world([0, 0, 1], [0, 0, 1])


def test_depth_both_ways_and_png16_in_mm():
    cam = OmniCamera.designed(math.radians(110.0), 60.0, 300)  # sees beyond 90 degrees
    rays, ok = dp.pixel_rays(cam)
    rng = np.random.default_rng(2)
    dist = np.where(ok, rng.uniform(0.3, 9.0, ok.shape), 0.0)
    z = dp.z_from_ray_distance(dist, rays)
    phi = np.arccos(np.clip(np.nan_to_num(rays[..., 2]), -1, 1))
    assert np.all(z[ok & (phi > math.radians(91))] < 0)  # behind the image plane: negative
    back = dp.ray_distance_from_z(z, rays)
    fine = ok & (np.abs(np.nan_to_num(rays[..., 2])) > 1e-3)
    assert np.max(np.abs(back[fine] - dist[fine])) < 1e-9
    assert np.all(back[~ok] == 0)
    png = dp.to_png16_mm(dist)
    assert png.dtype == np.uint16 and np.all(png[~ok] == dp.PNG16_INVALID)
    m = dp.from_png16_mm(png)
    assert np.max(np.abs(m[ok] - dist[ok])) <= 0.0005 + 1e-12
    far = dp.to_png16_mm(np.array([70.0, 65.5349, 0.0001]))
    assert far.tolist() == [dp.PNG16_FAR, 65535, 1]
    assert math.isinf(dp.from_png16_mm(far)[0])
    with pytest.raises(InputError):
        dp.to_png16_mm(z)  # negative z-depth cannot be a PNG


def _rig_file(tmp_path):
    from scenes.rig import CameraEntry, Rig

    cam = OmniCamera.from_fov(1.85, 60.0, 200)
    T1 = cam2world_from_axis([0.0, 0.0, 1.0], [0.0, 1.0, 0.0])
    T2 = cam2world_from_axis([0.0, 0.0, 1.6], [0.0, 1.0, 0.0])
    rig = Rig(cameras=[CameraEntry.from_camera(n, cam, T) for n, T in (("a", T1), ("b", T2))])
    p = tmp_path / "rig.json"
    p.write_text(rig.to_json())
    return p, cam


def test_unwarp_command_writes_what_the_maps_give(tmp_path, capsys):
    import cv2

    from omnistereo.cli import main

    rig, cam = _rig_file(tmp_path)
    rays, ok = dp.pixel_rays(cam)
    img = np.where(ok, 255 * _scene_value(np.nan_to_num(rays)), 0).astype(np.uint8)
    cv2.imwrite(str(tmp_path / "a.png"), img)
    cv2.imwrite(str(tmp_path / "b.png"), img)
    out = tmp_path / "pano"
    argv = ["unwarp", str(rig), str(tmp_path / "a.png"), "--width", "64", "--out", str(out)]
    assert main(argv) == 0
    got = cv2.imread(str(out / "a_equirect.png"), cv2.IMREAD_UNCHANGED)
    uv, good = pano.equirect_map(cam, 64, 32)
    assert np.array_equal(got, pano.remap(img, uv, good))
    a, b = str(tmp_path / "a.png"), str(tmp_path / "b.png")
    rect = ["unwarp", str(rig), a, b, "--to", "rectified", "--width", "64"]
    assert main([*rect, "--out", str(tmp_path / "r")]) == 0
    assert (tmp_path / "r" / "b_rectified.png").is_file()
    cube = ["unwarp", str(rig), a, "--to", "cube", "--size", "16"]
    assert main([*cube, "--out", str(tmp_path / "c")]) == 0
    assert len(list((tmp_path / "c").glob("a_*_valid.png"))) == 6
    # bad input: one line, exit 2, nothing written
    capsys.readouterr()
    cv2.imwrite(str(tmp_path / "small.png"), img[:100])
    for bad in (
        ["unwarp", str(rig), str(tmp_path / "small.png"), "--out", str(tmp_path / "x")],
        ["unwarp", str(rig), str(tmp_path / "none.png"), "--out", str(tmp_path / "x")],
        ["unwarp", str(rig), str(tmp_path / "a.png"), "--width", "7", "--out", str(tmp_path / "x")],
        ["unwarp", str(rig), str(tmp_path / "a.png"), "--out", str(tmp_path / "a.png")],
    ):
        assert main(bad) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1, err
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
def test_dataset_panorama_and_depth_outputs_line_up_with_the_labels(tmp_path):
    import json

    import cv2

    from omnistereo.dataset.loader import read_exr
    from omnistereo.dataset.sample import make_sample
    from omnistereo.dataset.spec import load_spec
    from scenes.rig import parse_rig

    spec_path = tmp_path / "s.toml"
    spec_path.write_text(
        "[dataset]\nsamples = 1\nseed = 3\nimage_size = 128\nspp = 4\nequirect_width = 512\n"
        'outputs = ["png8", "depth", "instance", "equirect", "depth_z", "depth_mm"]\n'
        "[rig]\ncameras = 2\n[scene.boards]\nrows = 4\ncols = 5\nsquare = [0.15, 0.2]\n"
        "distance = [1.4, 1.8]\n"
    )
    files = make_sample(load_spec(spec_path), 0)

    def exr(name):
        a = read_exr(files[name])
        return a[..., 0] if a.ndim == 3 else a

    labels = json.loads(files["labels.json"])
    rig = parse_rig(json.loads(files["rig.json"]))
    for e in rig.cameras:
        n = e.name
        depth = exr(f"{n}_depth.exr")
        mm = cv2.imdecode(np.frombuffer(files[f"{n}_depth_mm.png"], np.uint8), -1)
        assert mm.dtype == np.uint16
        hit = depth > 0
        assert np.max(np.abs(dp.from_png16_mm(mm)[hit] - depth[hit])) <= 0.0005 + 1e-6
        z = exr(f"{n}_depth_z.exr")
        rays, _ = dp.pixel_rays(e.camera())
        assert np.allclose(z[hit], depth[hit] * rays[hit][:, 2], atol=1e-5)
        # a labelled corner lands in the panorama where its direction says, at its distance
        lab = labels["cameras"][n]["equirect"]
        W, H = lab["width"], lab["height"]
        pd = exr(f"{n}_equirect_depth.exr")
        T = e.cam2world()
        R = np.asarray(lab["pano2cam"])
        checked = 0
        for t in labels["targets"]:
            obs = labels["observations"][n][t["name"]]
            for P, uv in zip(np.asarray(t["corners_world"]), obs, strict=True):
                if uv is None:
                    continue
                d_cam = (P - T[:3, 3]) @ T[:3, :3]
                i, j = np.rint(pano.dirs_to_equirect(d_cam @ R, W, H)).astype(int)
                if pd[j, i] > 0:
                    assert abs(pd[j, i] - np.linalg.norm(d_cam)) < 0.05
                    checked += 1
        assert checked > 5
        valid = cv2.imdecode(np.frombuffer(files[f"{n}_equirect_valid.png"], np.uint8), -1)
        assert 0.05 < (valid > 0).mean() < 0.95

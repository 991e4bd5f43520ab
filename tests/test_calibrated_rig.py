"""Calibrated (Mei) cameras in rigs: the JSON entry, poses with a full rotation, labels,
back-projection and triangulation through the one model, and the analytic renderer."""

import json
import math

import cv2
import numpy as np
import pytest

from calibrate.triangulate import backproject, triangulate_pair
from render.labels import corner_visibility
from scenes.camera import (
    MeiCamera,
    NumpyOps,
    OmniCamera,
    ValidMask,
    cam2world_from_axis,
    mei_rays_from_pixels,
)
from scenes.errors import InputError
from scenes.rig import CameraEntry, Rig, load_rig, parse_rig
from scenes.targets import Checkerboard
from tests.jitcount import jit_kernels
from tests.tolerances import TOL


def calibrated(**kw):
    args = dict(
        xi=0.97, fx=260.0, fy=262.0, skew=0.3, cx=517.0, cy=379.5, k1=-0.15, k2=0.02,
        p1=5e-4, p2=-3e-4, width=1024, height=768, mask=ValidMask((512.0, 383.0), 370.0, 50.0),
    )  # fmt: skip
    args.update(kw)
    return MeiCamera(**args)


def _roll(axis, angle):
    """cam2world rotation with optical axis ``axis`` rolled by ``angle`` about it (a pose the
    axis rule cannot express)."""
    R = cam2world_from_axis([0, 0, 0], axis)[:3, :3]
    Rz, _ = cv2.Rodrigues(np.array([0.0, 0.0, angle]))
    return R @ Rz


def calibrated_rig(tmp_path=None):
    R0 = _roll([0.15, 1.0, 0.0], 0.2)
    R1 = _roll([-0.15, 1.0, 0.05], -0.1)
    T0, T1 = np.eye(4), np.eye(4)
    T0[:3, :3], T0[:3, 3] = R0, [-0.6, 0.0, 1.2]
    T1[:3, :3], T1[:3, 3] = R1, [0.6, 0.05, 1.25]
    rig = Rig(
        method="calibrated",
        cameras=[
            CameraEntry.from_camera("left", calibrated(), T0),
            CameraEntry.from_camera("right", calibrated(xi=1.08, cx=505.0, k1=-0.2), T1),
        ],
    )
    return rig, (T0, T1)


def test_rig_json_round_trip_keeps_the_calibrated_camera_and_pose(tmp_path):
    rig, (T0, _) = calibrated_rig()
    path = tmp_path / "rig.json"
    path.write_text(rig.to_json())
    data = json.loads(path.read_text())
    left = data["cameras"][0]
    assert left["model"] == "mei" and "mirror_rim_radius" not in left
    assert left["mask"] == {"center": [512.0, 383.0], "radius": 370.0, "dead_radius": 50.0}
    back = load_rig(path)
    assert back.cameras[0].camera() == calibrated()
    np.testing.assert_allclose(back.cameras[0].cam2world(), T0, atol=1e-15)
    np.testing.assert_allclose(back.cameras[0].axis, T0[:3, 2], atol=1e-15)
    assert back.to_json() == rig.to_json()


def test_mixed_rig_and_designed_entries_unchanged():
    designed = {
        "name": "d",
        "position": [0.0, 0.0, 1.0],
        "axis": [0.0, 1.0, 0.0],
        "eccentricity": 2.0,
        "perspective_fov_deg": 60.0,
        "image_size": 600,
    }
    rig, _ = calibrated_rig()
    mixed = parse_rig(
        {"cameras": [designed, rig.cameras[0].model_dump(mode="json", exclude_none=True)]}
    )
    cams = mixed.omni_cameras()
    assert isinstance(cams[0], OmniCamera) and isinstance(cams[1], MeiCamera)
    assert "model" not in json.loads(mixed.to_json())["cameras"][0]


@pytest.mark.parametrize(
    "change, message",
    [
        ({"fx": None}, "needs fx"),
        ({"eccentricity": 2.0}, "do not belong"),
        ({"rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 2]]}, "proper rotation"),
        ({"rotation": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "axis": [0, 1, 0]}, "disagrees"),
        ({"mask": {"center": [0, 0], "radius": 5.0, "dead_radius": 9.0}}, "dead_radius"),
        ({"model": "fisheye"}, "model"),
    ],
)
def test_bad_calibrated_entries_are_one_line_input_errors(change, message):
    rig, _ = calibrated_rig()
    entry = rig.cameras[0].model_dump(mode="json", exclude_none=True)
    entry.update(change)
    entry = {k: v for k, v in entry.items() if v is not None}
    with pytest.raises(InputError, match=message):
        parse_rig({"cameras": [entry]})


def test_labels_backprojection_and_triangulation_on_a_calibrated_rig(rng):
    rig, (T0, T1) = calibrated_rig()
    # a board ahead of both cameras, off their axes (the camera body hides the centre)
    mid = (T0[:3, 3] + T1[:3, 3]) / 2 + 1.5 * (T0[:3, 2] + T1[:3, 2]) / 2
    up = np.array([0.0, 0.0, 1.0])
    mid = mid + 1.2 * up
    n = (T0[:3, 3] + T1[:3, 3]) / 2 - mid
    boards = [Checkerboard("b", 5, 6, 0.08, tuple(mid), tuple(n / np.linalg.norm(n)), (0, 0, 1.0))]
    P = boards[0].corners_world()
    uvs = []
    for entry in rig.cameras:
        uv, vis = corner_visibility(entry, boards)[boards[0].name]
        assert vis.all(), "the board must be seen whole by each calibrated camera"
        # the label is the calibrated model's projection (distortion, skew, off-centre)
        T = entry.cam2world()
        direct, _ = entry.camera().project((P - T[:3, 3]) @ T[:3, :3])
        np.testing.assert_array_equal(uv, direct)
        uvs.append(uv)
    O1, d1, ok1 = backproject(rig.cameras[0], uvs[0])
    O2, d2, ok2 = backproject(rig.cameras[1], uvs[1])
    assert ok1.all() and ok2.all()
    X, ok = triangulate_pair(O1, d1, O2, d2)
    assert ok.all()
    assert np.abs(X - P).max() < 1e-9


def test_mei_rays_formula_runs_on_drjit_arrays_like_numpy(rng):
    """The renderer's unproject is the model's own formula on Dr.Jit arrays (llvm, float64)."""
    dr = pytest.importorskip("drjit")
    from render.variants import llvm_status

    if not llvm_status()[0]:
        pytest.skip(llvm_status()[1])
    from types import SimpleNamespace

    from drjit.llvm import Float64

    cam = calibrated(xi=1.05)
    ops = SimpleNamespace(sqrt=dr.sqrt, select=dr.select)
    u = rng.uniform(-0.5, 1023.5, 5000)
    v = rng.uniform(-0.5, 767.5, 5000)
    args = (cam.xi, cam.fx, cam.fy, cam.skew, cam.cx, cam.cy, *cam.distortion)
    ref = mei_rays_from_pixels(u, v, *args, ops=NumpyOps, iters=20, r2_max=cam.r2_max)
    jit = mei_rays_from_pixels(Float64(u), Float64(v), *args, ops=ops, iters=20, r2_max=cam.r2_max)
    rays, ok = cam.unproject(np.stack([u, v], -1))
    for k in range(3):
        a = np.asarray(jit[k])
        np.testing.assert_allclose(a[ok], rays[ok, k], atol=1e-12)
        np.testing.assert_allclose(a[ok], ref[k][ok], atol=1e-12)


# ---------------------------------------------------------------- rendering calibrated cameras
def _variant():
    from render.variants import choose_variant

    v = choose_variant(None, "analytic")
    if v not in ("llvm_ad_rgb", "cuda_ad_rgb"):
        pytest.skip(f"no JIT variant here ({v}): the analytic sensor needs one")
    import mitsuba as mi

    mi.set_variant(v)
    return v


def _boards_around(entry, dirs, dist=1.2, square_px=14.0, rows=5, cols=6):
    """Boards facing the camera at given (phi, azimuth) in its frame, squares ~square_px."""
    T = entry.cam2world()
    cam = entry.camera()
    out = []
    for k, (phi, az) in enumerate(dirs):
        d = T[:3, :3] @ [math.sin(phi) * math.cos(az), math.sin(phi) * math.sin(az), math.cos(phi)]
        c = T[:3, 3] + dist * d
        # square from the camera's own resolution along that ray (sqrt(px^2/sr) px per rad)
        res = float(cam.resolution_dir((d @ T[:3, :3])[None])[0])
        sq = round(square_px * dist / math.sqrt(res), 4)
        up = (0.0, 0.0, 1.0) if abs(d[2]) < 0.9 else (0.0, 1.0, 0.0)
        out.append(Checkerboard(f"b{k}", rows, cols, sq, tuple(c), tuple(-d), up))
    return out


def _subpix(img, uv, win=5):
    # start 0.6 px off the label so that a corner that stays put is a real result
    pts = (uv.astype(np.float32) + np.float32(0.6)).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-5)
    return cv2.cornerSubPix(img.astype(np.float32), pts, (win, win), (-1, -1), crit).reshape(-1, 2)


def _small_calibrated(**kw):
    args = dict(
        xi=1.0, fx=170.0, fy=171.0, skew=0.2, cx=322.0, cy=236.5, k1=-0.12, k2=0.015,
        p1=4e-4, p2=-3e-4, width=640, height=480, mask=ValidMask((320.0, 240.0), 232.0, 30.0),
    )  # fmt: skip
    args.update(kw)
    return MeiCamera(**args)


@pytest.mark.slow
def test_designed_camera_renders_the_same_through_the_calibrated_sensor():
    from render.engine import render_camera

    _variant()
    designed = OmniCamera.from_fov(2.0, 60.0, 240)
    T = cam2world_from_axis([0.0, 0.0, 1.0], [0.0, 1.0, 0.0])
    e_des = CameraEntry.from_camera("d", designed, T)
    e_mei = CameraEntry.from_camera("m", designed.as_mei(), T)
    boards = _boards_around(e_des, [(0.8, 0.4), (1.2, 2.6)], square_px=10)
    a = render_camera(e_des, boards, spp=4, seed=1).image
    b = render_camera(e_mei, boards, spp=4, seed=1).image
    differ = np.abs(a - b).max(axis=-1) > 1e-3
    # identical up to float32 rounding of the two closed forms at a few edge samples
    assert differ.mean() < TOL["sensor_same_frac"]


@pytest.mark.slow
def test_calibrated_render_is_the_model_image_corners_on_labels():
    from render.engine import render_camera

    _variant()
    cam = _small_calibrated()
    T = cam2world_from_axis([0.0, 0.0, 1.0], [0.1, 1.0, 0.0])
    entry = CameraEntry.from_camera("cal", cam, T)
    boards = _boards_around(entry, [(1.1, 0.3), (1.3, 1.9), (1.55, 3.4), (1.2, 4.9)])
    r = render_camera(entry, boards, spp=16, seed=0)
    assert r.image.shape == (480, 640, 3)
    # black outside the mirror circle and inside the camera body's disc
    valid = cam.valid_mask()
    assert np.all(r.image[~valid] == 0.0)
    v, u = np.mgrid[0:480, 0:640]
    body = (u - 320.0) ** 2 + (v - 240.0) ** 2 < 30.0**2
    assert np.all(r.image[body] == 0.0) and r.image[valid].max() > 0.5
    g = r.image.mean(axis=-1)
    errs = []
    for b in boards:
        uv, vis = corner_visibility(entry, boards)[b.name]
        assert vis.all()
        e = _subpix(g, uv[vis]) - uv[vis]
        # per board: cornerSubPix's own bias on curved, distorted squares (measured <= 0.042)
        assert np.all(np.abs(e.mean(axis=0)) < TOL["corner_bias_calibrated_px"])
        errs.append(e)
    dist = np.linalg.norm(np.concatenate(errs), axis=1)
    assert np.sqrt(np.mean(dist**2)) < TOL["corner_rms_px"]  # measured 0.074
    assert dist.max() < TOL["corner_max_px"]  # measured 0.14


@pytest.mark.slow
def test_render_command_on_a_calibrated_rig(tmp_path, capsys):
    from omnistereo.cli import main

    _variant()
    T0 = cam2world_from_axis([-0.4, 0.0, 1.0], [0.1, 1.0, 0.0])
    T1 = cam2world_from_axis([0.4, 0.0, 1.0], [-0.1, 1.0, 0.0])
    rig = Rig(
        cameras=[
            CameraEntry.from_camera("left", _small_calibrated(), T0),
            CameraEntry.from_camera("right", _small_calibrated(xi=0.9, cx=318.0), T1),
        ]
    )
    path = tmp_path / "rig.json"
    path.write_text(rig.to_json())
    out = tmp_path / "r"
    assert main(["render", str(path), "--out", str(out), "--spp", "4"]) == 0
    labels = json.loads((out / "labels.json").read_text())
    left = labels["cameras"]["left"]
    assert (left["width"], left["height"]) == (640, 480)
    assert left["opencv_omnidir"]["D"] == [-0.12, 0.015, 4e-4, -3e-4]
    img = cv2.imread(str(out / "left.png"))
    assert img.shape == (480, 640, 3)
    assert any(p is not None for p in labels["observations"]["left"]["board0"])
    bad = tmp_path / "m"
    assert main(["render", str(path), "--out", str(bad), "--mode", "mesh"]) == 2
    assert "analytic mode only" in capsys.readouterr().err
    assert not bad.exists()


@pytest.mark.slow
def test_evaluate_runs_end_to_end_on_a_calibrated_rig(tmp_path):
    from omnistereo.cli import main

    _variant()
    big = dict(
        fx=300.0, fy=301.0, cx=512.0, cy=383.0, width=1024, height=768,
        mask=ValidMask((511.5, 383.5), 380.0, 40.0),
    )  # fmt: skip
    T0 = cam2world_from_axis([-1.5, -0.5, 1.5], [0.2, 1.0, 0.0])
    T1 = cam2world_from_axis([1.5, -0.5, 1.5], [-0.2, 1.0, 0.0])
    rig = Rig(
        cameras=[
            CameraEntry.from_camera("left", _small_calibrated(**big), T0),
            CameraEntry.from_camera("right", _small_calibrated(xi=0.9, **big), T1),
        ]
    )
    path = tmp_path / "rig.json"
    path.write_text(rig.to_json())
    out = tmp_path / "ev"
    assert main(["evaluate", str(path), "--out", str(out), "--spp", "4"]) == 0
    rep = json.loads((out / "report.json").read_text())
    # detected in the distorted rectangular renders, triangulated through the calibrated model
    assert rep["error_3d_m"]["n"] > 0
    assert rep["detection_px"]["mean"] < TOL["corner_rms_px"]  # measured 0.062 px at 4 spp
    assert rep["error_3d_m"]["mean"] < TOL["evaluate_calibrated_m"]  # measured 0.8 mm
    # the error model predicted E for the calibrated cameras too (resolution from Jacobians)
    assert rep["predicted_E_m_per_px"]["n"] == rep["error_3d_m"]["n"]
    assert np.isfinite(rep["predicted_E_m_per_px"]["mean"])


def _check_calibrated_kernel_reuse():
    """omni_mei's parameters are opaque: another calibrated camera (same distortion terms in
    use) at another pose launches only kernels compiled for the first."""
    from render.engine import render_camera
    from render.variants import choose_variant

    choose_variant(None, "analytic")

    boards = [Checkerboard("b", 5, 6, 0.1, (0.8, 1.0, 1.6), (-0.6, -0.7, -0.4), (0, 0, 1.0))]

    def run(cam, x):
        e = CameraEntry.from_camera("c", cam, cam2world_from_axis([x, 0.0, 1.0], [x, 1.0, 0.0]))
        return jit_kernels(lambda: render_camera(e, boards, spp=2, seed=0))

    small = dict(width=160, height=120, cx=80.0, cy=60.0, fx=45.0, fy=45.0)
    # two cameras and poses make the reference set (a first render alone once seemed to
    # launch fewer kernels: the loader's pool threads went unrecorded, see tests/jitcount.py)
    first = run(_small_calibrated(**small, mask=ValidMask((80.0, 60.0), 58.0, 8.0)), 0.0)
    first |= run(
        _small_calibrated(**{**small, "fx": 46.0}, xi=0.9, mask=ValidMask((80, 60), 58, 7.0)),
        -0.2,
    )
    assert first
    other = _small_calibrated(
        **{**small, "fx": 47.0, "cx": 81.0},
        xi=0.85,
        k1=-0.1,
        p2=1e-4,
        mask=ValidMask((79.0, 61.0), 57.0, 6.0),
    )
    for cam, x in ((other, 0.3), (_small_calibrated(**small, xi=1.1, k2=0.02), 0.5)):
        again = run(cam, x)
        assert again <= first, (len(first), len(again))


@pytest.mark.slow
def test_new_calibrated_cameras_and_poses_reuse_the_compiled_kernel():
    """Run in a fresh process: after the rest of the suite, Dr.Jit state left by earlier
    tests was seen to add launches to a later render (not a recompile caused by omni_mei)."""
    import subprocess
    import sys

    _variant()
    code = "from tests.test_calibrated_rig import _check_calibrated_kernel_reuse as f; f()"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]

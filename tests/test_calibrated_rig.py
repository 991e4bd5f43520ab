"""Calibrated (Mei) cameras in rigs: the JSON entry, poses with a full rotation, labels,
back-projection and triangulation through the one model, and the analytic renderer."""

import json

import cv2
import numpy as np
import pytest

from calibrate.triangulate import backproject, triangulate_pair
from render.labels import corner_visibility, default_boards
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
    rig, _ = calibrated_rig()
    boards = default_boards(rig)
    P = boards[0].corners_world()
    uvs = []
    for entry in rig.cameras:
        uv, vis = corner_visibility(entry, boards)[boards[0].name]
        assert vis.all(), "the default board must be seen whole by each calibrated camera"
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

"""Exports (scenes/exports.py): OpenCV FileStorage, Kalibr, EUCM, camodocal -- read back and
checked by projecting through OpenCV's omnidir model or the target model's own formula."""

import json

import cv2
import numpy as np
import pytest
import yaml

from omnistereo.cli import main
from scenes.camera import MeiCamera, OmniCamera, ValidMask, cam2world_from_axis
from scenes.errors import InputError
from scenes.exports import (
    calibration_camera,
    camodocal_mei,
    eucm,
    eucm_params,
    eucm_project,
    export_text,
    kalibr_camchain,
    load_cameras,
    opencv_yaml,
)
from scenes.rig import CameraEntry, Rig
from tests.tolerances import TOL


def _read(text):
    return cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)


def _calibrated(skew=0.7, xi=1.05):
    return MeiCamera(
        xi=xi,
        fx=310.0,
        fy=305.0,
        skew=skew,
        cx=515.3,
        cy=381.9,
        k1=-0.21,
        k2=0.04,
        p1=8e-4,
        p2=-6e-4,
        width=1024,
        height=768,
        mask=ValidMask((512.0, 384.0), 375.0, 60.0),
    )


def _rig_cameras():
    designed = OmniCamera.from_fov(2.0, 60.0, 600)
    T0 = cam2world_from_axis([-1.0, -0.5, 2.5], [0.2, 1.0, 0.0])
    T1 = cam2world_from_axis([1.2, -0.4, 2.4], [-0.3, 1.0, 0.1])
    return [("left", designed, T0), ("right", _calibrated(skew=0.0), T1)]


def _world_points(rng, cams, n=4000):
    """World points that every camera of ``cams`` sees (from rays of the first camera)."""
    P = rng.uniform([-4, 1, 0], [4, 6, 4], size=(n, 3))
    keep = np.ones(n, bool)
    for _, cam, T in cams:
        keep &= cam.in_view((P - T[:3, 3]) @ T[:3, :3])
    assert keep.sum() > 100
    return P[keep]


def _ours(cam, T, P):
    uv, ok = cam.project((P - T[:3, 3]) @ T[:3, :3])
    assert ok.all()
    return uv


def _cv_project(P, rvec, tvec, K, xi, D):
    q, _ = cv2.omnidir.projectPoints(
        np.ascontiguousarray(P.reshape(-1, 1, 3)),
        np.asarray(rvec, float).reshape(3, 1),
        np.asarray(tvec, float).reshape(3, 1),
        np.asarray(K, float),
        float(xi),
        np.asarray(D, float).reshape(1, 4),
    )
    return q.reshape(-1, 2)


# ---------------------------------------------------------------- OpenCV FileStorage
@pytest.mark.parametrize("which", ["designed", "calibrated"])
def test_opencv_yaml_reads_back_and_projects_like_the_model(which, rng):
    cam = OmniCamera.from_fov(1.8, 70.0, 500) if which == "designed" else _calibrated()
    T = cam2world_from_axis([0.3, -0.2, 1.5], [0.1, 1.0, -0.2])
    fs = _read(opencv_yaml([("cam", cam, T)]))
    K = fs.getNode("camera_matrix").mat()
    xi = fs.getNode("xi").mat()[0, 0]
    D = fs.getNode("distortion_coefficients").mat()
    assert (int(fs.getNode("image_width").real()), int(fs.getNode("image_height").real())) == (
        cam.width,
        cam.height,
    )
    assert fs.getNode("camera_name").string() == "cam"
    P = _world_points(rng, [("cam", cam, T)])
    q = _cv_project(P, fs.getNode("rvec").mat(), fs.getNode("tvec").mat(), K, xi, D)
    assert np.abs(q - _ours(cam, T, P)).max() < TOL["opencv_px"]


def test_opencv_yaml_two_cameras_suffixes_and_relative_pose(rng):
    cams = _rig_cameras()
    fs = _read(opencv_yaml(cams))
    P = _world_points(rng, cams)
    for i, (_, cam, T) in enumerate(cams, start=1):
        q = _cv_project(
            P,
            fs.getNode(f"rvec_{i}").mat(),
            fs.getNode(f"tvec_{i}").mat(),
            fs.getNode(f"camera_matrix_{i}").mat(),
            fs.getNode(f"xi_{i}").mat()[0, 0],
            fs.getNode(f"distortion_coefficients_{i}").mat(),
        )
        assert np.abs(q - _ours(cam, T, P)).max() < TOL["opencv_px"]
    # rvec/tvec: camera 1 -> camera 2 (stereoCalibrate's convention)
    R, _ = cv2.Rodrigues(fs.getNode("rvec").mat())
    t = fs.getNode("tvec").mat().ravel()
    (_, _, T1), (_, _, T2) = cams
    P1 = (P - T1[:3, 3]) @ T1[:3, :3]
    P2 = (P - T2[:3, 3]) @ T2[:3, :3]
    assert np.abs(P1 @ R.T + t - P2).max() < TOL["mirror_m"] * 100


# ---------------------------------------------------------------- Kalibr
def test_kalibr_camchain_intrinsics_and_chain(rng):
    cams = _rig_cameras()
    text = kalibr_camchain(cams)
    chain = yaml.safe_load(text)
    assert sorted(chain) == ["cam0", "cam1"]
    assert "T_cn_cnm1" not in chain["cam0"]
    P = _world_points(rng, cams)
    for n, (name, cam, T) in enumerate(cams):
        c = chain[f"cam{n}"]
        assert c["camera_model"] == "omni" and c["distortion_model"] == "radtan"
        assert c["resolution"] == [cam.width, cam.height]
        assert c["camera_name"] == name
        xi, fu, fv, pu, pv = c["intrinsics"]
        K = [[fu, 0.0, pu], [0.0, fv, pv], [0.0, 0.0, 1.0]]
        # Kalibr's omni + radtan is OpenCV's omnidir model: project camera-frame points
        Pc = (P - T[:3, 3]) @ T[:3, :3]
        q = _cv_project(Pc, np.zeros(3), np.zeros(3), K, xi, c["distortion_coeffs"])
        assert np.abs(q - _ours(cam, T, P)).max() < TOL["opencv_px"]
    T01 = np.asarray(chain["cam1"]["T_cn_cnm1"])
    (_, _, T0), (_, _, T1) = cams
    P0 = (P - T0[:3, 3]) @ T0[:3, :3]
    P1 = (P - T1[:3, 3]) @ T1[:3, :3]
    assert np.abs(P0 @ T01[:3, :3].T + T01[:3, 3] - P1).max() < TOL["mirror_m"] * 100
    # OpenCV's FileStorage parses the same file
    fs = cv2.FileStorage(
        text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY | cv2.FILE_STORAGE_FORMAT_YAML
    )
    assert fs.getNode("cam1").getNode("T_cn_cnm1").at(2).at(3).real() == T01[2, 3]


def test_kalibr_and_camodocal_refuse_skew():
    cam = _calibrated(skew=1.5)
    with pytest.raises(InputError, match="skew"):
        kalibr_camchain([("c", cam, np.eye(4))])
    with pytest.raises(InputError, match="skew"):
        camodocal_mei(cam)


# ---------------------------------------------------------------- EUCM
def test_eucm_is_exact_for_the_undistorted_camera(rng):
    for cam in (
        OmniCamera.from_fov(2.2, 60.0, 400),
        MeiCamera(xi=0.9, fx=280.0, fy=284.0, cx=640.2, cy=500.7, width=1280, height=1024),
    ):
        p = eucm_params(cam)
        assert p["exact"] and p["beta"] == 1.0
        m = cam.as_mei()
        assert p["alpha"] == pytest.approx(m.xi / (1 + m.xi), rel=1e-15)
        d = rng.normal(size=(5000, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        uv, ok = cam.project(d * rng.uniform(0.5, 20, (5000, 1)))
        P = d[ok]
        q = eucm_project(P, *(p[k] for k in ("fx", "fy", "cx", "cy", "alpha", "beta")))
        assert np.abs(q - uv[ok]).max() < TOL["roundtrip_px"]


def test_eucm_refuses_distortion_unless_fitted_and_states_the_residual():
    cam = _calibrated()
    with pytest.raises(InputError, match="--fit"):
        eucm_params(cam)
    p = eucm_params(cam, fit=True)
    assert not p["exact"]
    # the stated residual is what the fitted model leaves on a fresh set of the camera's pixels
    g = np.stack(np.meshgrid(np.arange(3.0, 1024, 37), np.arange(5.0, 768, 41)), -1).reshape(-1, 2)
    rays, ok = cam.unproject(g)
    q = eucm_project(rays[ok], *(p[k] for k in ("fx", "fy", "cx", "cy", "alpha", "beta")))
    r = np.linalg.norm(q - g[ok], axis=1)
    assert p["fit_rms_px"] > 0
    assert np.sqrt(np.mean(r**2)) == pytest.approx(p["fit_rms_px"], rel=TOL["eucm_residual_rel"])
    assert r.max() <= p["fit_max_px"] * (1 + TOL["eucm_residual_rel"])


def test_eucm_fit_recovers_an_exact_camera():
    # a camera EUCM represents exactly: the fit must find it (residual ~ 0)
    cam = MeiCamera(xi=0.8, fx=250.0, fy=255.0, cx=400.0, cy=300.0, width=800, height=600)
    from scenes.exports import eucm_exact, eucm_fit

    p, _rms, mx = eucm_fit(cam)
    assert mx < TOL["eucm_fit_px"]
    ex = eucm_exact(cam)
    assert all(
        p[k] == pytest.approx(ex[k], rel=TOL["eucm_fit_rel"], abs=TOL["eucm_fit_rel"]) for k in ex
    )


def test_eucm_yaml_reads_back():
    text = eucm(_rig_cameras(), fit=True)
    fs = _read(text)
    n = fs.getNode("left")
    assert n.getNode("model_type").string() == "EUCM"
    assert n.getNode("alpha").real() == pytest.approx(0.8 / 1.8, rel=1e-15)
    assert fs.getNode("right").getNode("fit_rms_px").real() > 0


# ---------------------------------------------------------------- camodocal
def test_camodocal_mei_reads_back_and_projects(rng):
    cam = _calibrated(skew=0.0)
    fs = _read(camodocal_mei(cam, "right"))
    assert fs.getNode("model_type").string() == "MEI"
    pp = fs.getNode("projection_parameters")
    dp = fs.getNode("distortion_parameters")
    K = [
        [pp.getNode("gamma1").real(), 0, pp.getNode("u0").real()],
        [0, pp.getNode("gamma2").real(), pp.getNode("v0").real()],
        [0, 0, 1],
    ]
    D = [dp.getNode(k).real() for k in ("k1", "k2", "p1", "p2")]
    xi = fs.getNode("mirror_parameters").getNode("xi").real()
    P = _world_points(rng, [("c", cam, np.eye(4))])
    q = _cv_project(P, np.zeros(3), np.zeros(3), K, xi, D)
    assert np.abs(q - _ours(cam, np.eye(4), P)).max() < TOL["opencv_px"]
    assert int(fs.getNode("image_width").real()) == 1024


# ---------------------------------------------------------------- inputs and the command
def _rig_json(tmp_path):
    cams = _rig_cameras()
    rig = Rig(cameras=[CameraEntry.from_camera(n, c, T) for n, c, T in cams])
    path = tmp_path / "rig.json"
    path.write_text(rig.to_json())
    return path


def test_export_command_writes_each_format(tmp_path, capsys):
    rig = _rig_json(tmp_path)
    for fmt in ("opencv", "kalibr", "eucm"):
        out = tmp_path / f"out.{fmt}.yaml"
        args = ["export", str(rig), "--format", fmt, "--out", str(out)]
        assert main(args + (["--fit"] if fmt == "eucm" else [])) == 0
        assert out.read_text() == export_text(load_cameras(rig), fmt, fit=True)
    out = tmp_path / "right.yaml"
    assert (
        main(["export", str(rig), "--format", "camodocal", "--camera", "right", "--out", str(out)])
        == 0
    )
    assert _read(out.read_text()).getNode("camera_name").string() == "right"


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--format", "camodocal"], "one camera per file"),
        (["--format", "eucm"], "--fit"),
        (["--format", "opencv", "--camera", "nope"], "no camera named"),
    ],
)
def test_export_bad_requests_exit_2_and_write_nothing(tmp_path, capsys, extra, message):
    rig = _rig_json(tmp_path)
    out = tmp_path / "x.yaml"
    assert main(["export", str(rig), *extra, "--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rig.json"]


def test_calibration_json_is_an_export_source(tmp_path):
    cam = _calibrated()
    o = cam.opencv_omnidir(np.eye(4))
    calib = {"opencv_omnidir": {k: o[k] for k in ("K", "xi", "D", "image_size")}}
    calib["mask"] = cam.mask.to_dict()
    assert calibration_camera(calib) == cam
    # today's CALIB.json: square image_size, no size/mask
    old = {
        "image_size": 600,
        "opencv_omnidir": {
            "K": [[300, 0, 299.5], [0, 300, 299.5], [0, 0, 1]],
            "xi": 0.8,
            "D": [0.0, 0.0, 0.0, 0.0],
        },
    }
    c = calibration_camera(old)
    assert (c.width, c.height, c.fx, c.mask) == (600, 600, 300.0, None)
    path = tmp_path / "CALIB.json"
    path.write_text(json.dumps(calib))
    out = tmp_path / "c.yaml"
    assert main(["export", str(path), "--format", "opencv", "--out", str(out)]) == 0
    assert _read(out.read_text()).getNode("camera_name").string() == "CALIB"
    with pytest.raises(InputError, match="opencv_omnidir"):
        calibration_camera({"xi": 1.0})
    # the calibrate command's full camera entry wins over the OpenCV summary
    assert (
        calibration_camera({"camera": cam.to_dict(), "opencv_omnidir": old["opencv_omnidir"]})
        == cam
    )


# ---------------------------------------------------------------- names the project allows
@pytest.mark.parametrize(
    "names,keys",
    [
        (("left", "right"), ["left", "right"]),  # valid FileStorage keys: the names themselves
        (("cam.1", "cam-2"), ["camera_0", "camera_1"]),  # '.' is no key character
        (("1cam", "camera_0"), ["camera_0", "camera_1"]),  # a digit first; keys never collide
    ],
)
def test_eucm_of_every_name_the_rule_allows_reads_back(names, keys):
    """``cam.1`` and ``1cam`` pass the name rule but are no OpenCV FileStorage keys: the file
    keys every camera by position then, and each map names its camera."""
    (_, cam, T0), (_, _, T1) = _rig_cameras()
    cams = [(names[0], cam, T0), (names[1], cam, T1)]
    fs = _read(eucm(cams))
    for key, name in zip(keys, names, strict=True):
        n = fs.getNode(key)
        assert n.getNode("camera_name").string() == name
        assert n.getNode("alpha").real() == pytest.approx(eucm_params(cam)["alpha"], rel=1e-15)


@pytest.mark.parametrize(
    "name", ["1e3", "true", "On", "null", "2024-01-01", "0x1F", "cam.1", "1cam", "a-b_c.d", "left"]
)
def test_kalibr_names_stay_strings(name):
    """Names that YAML would read as a number, a date, a bool or null are quoted; ordinary
    names stay plain (the bytes of earlier camchains)."""
    (_, cam, T0), (_, _, T1) = _rig_cameras()
    chain = yaml.safe_load(kalibr_camchain([(name, cam, T0), ("x" + name, cam, T1)]))
    assert chain["cam0"]["camera_name"] == name and chain["cam1"]["camera_name"] == "x" + name
    assert chain["cam0"]["rostopic"] == f"/{name}/image_raw"
    if name in ("left", "a-b_c.d"):
        assert f"camera_name: {name}\n" in kalibr_camchain([(name, cam, T0)])


@pytest.mark.parametrize("bad", ["cam\nrostopic: /x", "a\tb", "../x", "", ".hidden", "é"])
def test_export_refuses_names_outside_the_rule(bad):
    """Names enter the writers from rig files (the rig's rule), CALIB files (``name``) and
    Python callers (:func:`scenes.exports.camera_list`): each is checked there."""
    (_, cam, T0), _ = _rig_cameras()
    for fmt in ("opencv", "kalibr", "eucm"):
        with pytest.raises(InputError, match="camera name"):
            export_text([(bad, cam, T0)], fmt)
    calib = {"name": bad, "camera": cam.as_mei().to_dict()}
    with pytest.raises(InputError, match="camera name"):
        calibration_camera(calib)


def test_calibration_reader_and_rig_reader_share_one_schema(tmp_path):
    """A CALIB camera and a rig's mei entry are read by the same field types: what one
    refuses, the other refuses with the same bound."""
    from scenes.inputs import MAX_DISTORTION, MAX_XI
    from scenes.rig import parse_rig

    cam = _calibrated(skew=0.0).to_dict()
    for key, value, bound in (("xi", MAX_XI * 2, MAX_XI), ("k1", -MAX_DISTORTION * 2, None)):
        bad = {**cam, key: value}
        with pytest.raises(InputError, match=rf"\[camera\.{key}\]"):
            calibration_camera({"camera": bad})
        entry = {"name": "a", "position": [0.0, 0.0, 1.0], "axis": [0.0, 1.0, 0.0], **bad}
        other = {**entry, "name": "b", "position": [1.0, 0.0, 1.0], key: cam[key]}
        with pytest.raises(InputError, match=rf"cameras\.0\.{key}"):
            parse_rig({"cameras": [entry, other]})
        if bound is not None:
            with pytest.raises(InputError, match=f"{bound:g}"):
                calibration_camera({"camera": bad})
    # the bounds themselves are accepted
    ok = calibration_camera({"camera": {**cam, "xi": MAX_XI, "k1": MAX_DISTORTION}})
    assert (ok.xi, ok.k1) == (MAX_XI, MAX_DISTORTION)


def test_export_command_of_names_the_rule_allows(tmp_path):
    """``export RIG --format eucm|kalibr|opencv`` with cameras named ``cam.1`` and ``1cam``
    (the issue's cases) writes files OpenCV and YAML read back with the names intact."""
    (_, cam, T0), (_, _, T1) = _rig_cameras()
    rig = Rig(
        cameras=[
            CameraEntry.from_camera("cam.1", cam, T0),
            CameraEntry.from_camera("1cam", cam, T1),
        ]
    )
    (tmp_path / "rig.json").write_text(rig.to_json())
    for fmt in ("eucm", "kalibr", "opencv"):
        out = tmp_path / f"{fmt}.yaml"
        assert main(["export", str(tmp_path / "rig.json"), "--format", fmt, "--out", str(out)]) == 0
        fs = _read(out.read_text())
        if fmt == "eucm":
            names = [fs.getNode(f"camera_{i}").getNode("camera_name").string() for i in (0, 1)]
        elif fmt == "kalibr":
            names = [c["camera_name"] for c in yaml.safe_load(out.read_text()).values()]
        else:
            names = [fs.getNode(f"camera_name_{i}").string() for i in (1, 2)]
        assert names == ["cam.1", "1cam"], fmt


# ---------------------------------------------------------------- COLMAP, ROS
def test_colmap_model_reads_back_in_pycolmap_and_projects_like_the_model(tmp_path, rng):
    pycolmap = pytest.importorskip("pycolmap")
    from scenes.exports import colmap_cameras, colmap_images

    designed = OmniCamera.from_fov(2.0, 60.0, 600)
    calibrated = MeiCamera(
        xi=0.9, fx=300.0, fy=298.0, cx=401.2, cy=298.7, width=800, height=600,
        mask=ValidMask((400.0, 300.0), 290.0, 40.0),
    )  # fmt: skip
    T0 = cam2world_from_axis([-1.0, -0.5, 2.5], [0.2, 1.0, 0.0])
    T1 = cam2world_from_axis([1.2, -0.4, 2.4], [-0.3, 1.0, 0.1])
    cams = [("left", designed, T0), ("right", calibrated, T1)]
    (tmp_path / "cameras.txt").write_text(colmap_cameras(cams))
    (tmp_path / "images.txt").write_text(colmap_images(cams))
    (tmp_path / "points3D.txt").write_text("")
    rec = pycolmap.Reconstruction(str(tmp_path))
    P = _world_points(rng, cams)
    for i, (name, cam, T) in enumerate(cams, start=1):
        img = rec.images[i]
        assert img.name == f"{name}.png" and img.camera_id == i
        P_cam = np.asarray([img.cam_from_world() * p for p in P[:200]])
        assert np.max(np.abs(P_cam - (P[:200] - T[:3, 3]) @ T[:3, :3])) < 1e-9
        front = P_cam[:, 2] > 1e-6  # COLMAP's projection drops z <= 0
        uv = np.asarray(rec.cameras[i].img_from_cam(P_cam[front])) - 0.5
        assert np.max(np.abs(uv - _ours(cam, T, P[:200][front]))) < TOL["opencv_px"]


def test_colmap_states_what_a_fit_costs_and_what_it_cannot_use():
    from scenes.exports import colmap_cameras

    wide = OmniCamera.designed(np.radians(110.0), 60.0, 400)
    text = colmap_cameras([("w", wide, np.eye(4))])
    assert "beyond 90 deg" in text  # an omni camera sees behind z = 0
    with pytest.raises(InputError, match="--fit"):
        colmap_cameras([("c", _calibrated(skew=0.0), np.eye(4))])
    fitted = colmap_cameras([("c", _calibrated(skew=0.0), np.eye(4))], fit=True)
    assert "EUCM fitted, residual rms" in fitted


def test_ros_camera_info_reads_back_and_its_stated_residual_is_true(rng):
    from scenes.exports import export_text, kb_project

    cam = _calibrated(skew=0.0)
    text = export_text([("left", cam, np.eye(4))], "ros")
    info = yaml.safe_load(text)
    assert info["distortion_model"] == "equidistant" and info["camera_name"] == "left"
    K = np.array(info["camera_matrix"]["data"]).reshape(3, 3)
    D = np.array(info["distortion_coefficients"]["data"])
    stated_rms = float(text.split("residual rms ")[1].split(" px")[0])
    # re-measure on other pixels, through OpenCV's own fisheye projection
    W, H = cam.size
    uv = np.stack([rng.uniform(0, W - 1, 6000), rng.uniform(0, H - 1, 6000)], -1)
    rays, ok = cam.unproject(uv)
    keep = ok & (rays[:, 2] > np.cos(np.radians(89.0)))
    pts = np.ascontiguousarray(rays[keep].reshape(-1, 1, 3))
    q, _ = cv2.fisheye.projectPoints(pts, np.zeros(3), np.zeros(3), K, D)
    q = q.reshape(-1, 2)
    ours = kb_project(rays[keep], K[0, 0], K[1, 1], K[0, 2], K[1, 2], *D)
    assert np.max(np.abs(q - ours)) < 1e-6  # the formula is cv::fisheye's
    rms = float(np.sqrt(np.mean(np.sum((q - uv[keep]) ** 2, 1))))
    assert rms == pytest.approx(stated_rms, rel=TOL["eucm_residual_rel"])
    with pytest.raises(InputError, match="one camera per file"):
        export_text(_rig_cameras(), "ros")

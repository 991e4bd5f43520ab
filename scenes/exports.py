r"""Camera files for other tools: OpenCV omnidir, Kalibr camchain, EUCM, camodocal MEI.

Every writer takes cameras of the one model (:mod:`scenes.camera`: the designed
:class:`~scenes.camera.OmniCamera` or a calibrated :class:`~scenes.camera.MeiCamera`) and
returns text; files are written by :func:`write_export` through
:func:`scenes.outputs.write_file_atomic`.

Formats
-------
``opencv``
    OpenCV ``FileStorage`` YAML (written by ``cv2.FileStorage`` itself, so OpenCV reads it
    back): ``camera_matrix`` K, ``xi`` (1x1), ``distortion_coefficients`` D (1x4: k1 k2 p1
    p2), ``image_width``, ``image_height`` and the world->camera ``rvec``, ``tvec`` -- what
    ``cv2.omnidir.projectPoints`` takes. One camera: those keys; N cameras: the keys suffixed
    ``_1`` ... ``_N`` (as OpenCV's omni stereo sample), and for two cameras also ``rvec``,
    ``tvec`` of camera 1 -> camera 2 (``P_2 = R P_1 + t``, ``cv2.omnidir.stereoCalibrate``'s
    convention).
``kalibr``
    Kalibr camchain: per camera ``camera_model: omni``, ``intrinsics: [xi, fu, fv, pu, pv]``,
    ``distortion_model: radtan``, ``distortion_coeffs: [k1, k2, r1, r2]``, ``resolution``;
    ``cam1`` ... carry ``T_cn_cnm1`` (4x4, camera n-1 -> camera n). Kalibr's omni model has no
    skew: a skewed camera is refused. A name YAML would read as a number, date, bool or null
    is double-quoted.
``eucm``
    One map per camera (``model_type: EUCM``, ``camera_name``), keyed by the camera's name
    when every name is an OpenCV FileStorage key, else ``camera_0`` ... (:func:`eucm_keys`).
    The enhanced unified camera model (Khomutenko et al. 2016):
    :math:`u = f_x x / (\alpha d + (1-\alpha) z) + c_x`, :math:`d = \sqrt{\beta(x^2+y^2)+z^2}`.
    Mei without distortion or skew is EUCM exactly with :math:`\alpha = \xi/(1+\xi)`,
    :math:`f = \gamma/(1+\xi)`, :math:`\beta = 1`. With distortion or skew there is no exact
    conversion: refused, or with ``fit=True`` fitted by least squares over the camera's valid
    pixels and written with the fit's residual (``fit_rms_px``, ``fit_max_px``).
``colmap``
    COLMAP's ``cameras.txt`` (``CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]``, ids 1..N in the
    rig's order): the ``EUCM`` model (``fx fy cx cy alpha beta``), exact for an undistorted,
    unskewed camera, else fitted (``--fit``) with its residual in the header comments.
    COLMAP puts pixel centres at +0.5, so ``cx, cy`` are ours + 0.5. COLMAP's own projection
    code drops points with ``z <= 0`` (beyond 90 degrees from the axis, which an omni camera
    sees): the file holds the model; the header states the valid pixels COLMAP cannot use.
``colmap-images``
    COLMAP's ``images.txt`` for the rig: one image per camera (``IMAGE_ID QW QX QY QZ TX TY TZ
    CAMERA_ID NAME`` world->camera, then an empty 2-D point line), named ``<camera>.png``.
``ros``
    ROS ``sensor_msgs/CameraInfo`` YAML (camera_calibration_parsers' layout) of one camera.
    ROS knows no omni model: the nearest it knows is ``equidistant`` (Kannala-Brandt, what
    ``cv::fisheye`` computes, which holds only rays less than 90 degrees off the axis), fitted
    by least squares over the camera's valid pixels whose rays are within ``ros_theta_max``
    (89 deg) of the axis; the header states the fit's rms and max residual (px) and the share
    of valid pixels it covers.
``camodocal``
    camodocal's ``MEI`` YAML (``model_type: MEI``, ``mirror_parameters/xi``,
    ``distortion_parameters/k1 k2 p1 p2``, ``projection_parameters/gamma1 gamma2 u0 v0``),
    one camera per file; no skew.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, field_validator

from scenes.camera import MeiCamera, OmniCamera
from scenes.errors import InputError
from scenes.inputs import Num, Vec3, read_json_object, validate
from scenes.outputs import NAME_RE, check_output, validate_name, write_file_atomic
from scenes.rig import Mask, MeiSpec, Side, parse_rig

FORMATS = ("opencv", "kalibr", "eucm", "camodocal", "colmap", "colmap-images", "ros")

#: relative skew (|skew| / fx) below which a camera counts as unskewed
_SKEW_TOL = 1e-12


# --------------------------------------------------------------------------- inputs
def as_mei(camera) -> MeiCamera:
    """Either camera kind as Mei's parameters (the designed one is the special case)."""
    if isinstance(camera, (OmniCamera, MeiCamera)):
        return camera.as_mei()
    raise TypeError(f"not a camera of scenes.camera: {type(camera).__name__}")


def camera_list(cameras) -> list[tuple[str, MeiCamera, np.ndarray]]:
    """Normalize the writers' input to ``[(name, MeiCamera, cam2world (4, 4)), ...]``.

    Accepts a :class:`scenes.rig.Rig`, one camera, or a list of ``(name, camera, cam2world)``.
    """
    if hasattr(cameras, "cameras") and hasattr(cameras, "cam2worlds"):  # a Rig
        return [(e.name, as_mei(e.camera()), e.cam2world()) for e in cameras.cameras]
    if isinstance(cameras, (OmniCamera, MeiCamera)):
        return [("cam0", as_mei(cameras), np.eye(4))]
    out = [
        (validate_name(n, "camera name"), as_mei(c), np.asarray(T, dtype=float))
        for n, c, T in cameras
    ]
    if not out:
        raise InputError("no camera to export")
    return out


def calibration_camera(data: dict, source: str = "calibration") -> MeiCamera:
    """The camera of a ``CALIB.json`` (from ``omnistereo calibrate``), strictly read.

    Reads ``camera`` (:meth:`MeiCamera.to_dict`, schema :class:`scenes.rig.MeiSpec`) when
    present, else ``opencv_omnidir`` {K, xi, D, image_size} with the size from ``size``
    ([W, H]), ``opencv_omnidir.image_size`` or ``image_size`` (a side or [W, H]), and ``mask``.
    Every number goes through the rig reader's bounds; a camera that is not an object, an
    unknown model, a short D, a string or unknown-keyed mask: one-line :class:`InputError`.
    """
    calib = validate(_Calibration, data, source)
    if calib.camera is not None:
        return calib.camera.camera()
    o = calib.opencv_omnidir
    if o is None:
        raise InputError(f"{source}: no camera and no opencv_omnidir {{K, xi, D}}")
    size = calib.size or o.image_size or calib.image_size
    if size is None:
        raise InputError(f"{source}: no image size in the calibration")
    W, H = (size, size) if isinstance(size, int) else size
    (fx, skew, cx), (z0, fy, cy), last = o.K
    if (z0, *last) != (0.0, 0.0, 0.0, 1.0):
        raise InputError(f"{source}: [opencv_omnidir.K] must be [[fx,s,cx],[0,fy,cy],[0,0,1]]")
    k = dict(zip(("k1", "k2", "p1", "p2"), o.D, strict=True))
    mei = {"model": "mei", "xi": o.xi, "fx": fx, "fy": fy, "skew": skew, "cx": cx, "cy": cy}
    mei.update(k, width=W, height=H)
    if calib.mask is not None:
        mei["mask"] = calib.mask.model_dump()
    return validate(MeiSpec, mei, f"{source}: opencv_omnidir").camera()


class _OpencvOmnidir(BaseModel):
    model_config = ConfigDict(extra="forbid")

    K: tuple[Vec3, Vec3, Vec3]
    xi: Num
    D: tuple[Num, Num, Num, Num] = (0.0, 0.0, 0.0, 0.0)
    image_size: Side | tuple[Side, Side] | None = None


class _Calibration(BaseModel):
    """What export reads of a CALIB.json (statistics such as rms or views are ignored)."""

    model_config = ConfigDict(extra="ignore")

    name: str | None = None
    camera: MeiSpec | None = None
    opencv_omnidir: _OpencvOmnidir | None = None
    size: tuple[Side, Side] | None = None
    image_size: Side | tuple[Side, Side] | None = None
    mask: Mask | None = None

    @field_validator("name")
    @classmethod
    def _safe_name(cls, v):
        try:
            return None if v is None else validate_name(v, "camera name")
        except InputError as err:
            raise ValueError(str(err)) from None


def load_cameras(path) -> list[tuple[str, MeiCamera, np.ndarray]]:
    """Cameras of a rig JSON (``cameras`` key) or of a CALIB.json (one camera, identity pose,
    named by its ``name`` (the name rule applies) or else after the file when its stem obeys
    the rule, else ``cam0``)."""
    path = Path(path)
    data = read_json_object(path, "a rig or calibration JSON object")
    if "cameras" in data:
        return camera_list(parse_rig(data, str(path)))
    cam = calibration_camera(data, str(path))
    name = data.get("name") or (path.stem if NAME_RE.fullmatch(path.stem) else "cam0")
    return [(name, cam, np.eye(4))]


def _w2c(T):
    T = np.asarray(T, dtype=float)
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def _no_skew(cam: MeiCamera, fmt: str, name: str):
    if abs(cam.skew) > _SKEW_TOL * cam.fx:
        raise InputError(f"{fmt} has no skew parameter: camera {name!r} has skew {cam.skew:g}")


# --------------------------------------------------------------------------- OpenCV
def _fs_text(fs) -> str:
    """The FileStorage's text with the ``%YAML:1.0`` header OpenCV 2-4 (and camodocal) write;
    OpenCV 5 writes ``%YAML 1.2`` but reads both."""
    text = fs.releaseAndGetString()
    head, sep, rest = text.partition("\n")
    return ("%YAML:1.0" + sep + rest) if head.startswith("%YAML") else text


def _fs_writer():
    import cv2

    return cv2.FileStorage(
        "camera.yaml",
        cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY | cv2.FILE_STORAGE_FORMAT_YAML,
    )


def opencv_yaml(cameras) -> str:
    """OpenCV FileStorage YAML of one or more cameras (see the module docstring)."""
    import cv2

    cams = camera_list(cameras)
    fs = _fs_writer()
    for i, (name, cam, T) in enumerate(cams, start=1):
        sfx = "" if len(cams) == 1 else f"_{i}"
        o = cam.opencv_omnidir(T)
        fs.write("camera_name" + sfx, name)
        fs.write("image_width" + sfx, cam.width)
        fs.write("image_height" + sfx, cam.height)
        fs.write("camera_matrix" + sfx, np.asarray(o["K"], dtype=np.float64))
        fs.write("xi" + sfx, np.array([[o["xi"]]], dtype=np.float64))
        fs.write("distortion_coefficients" + sfx, np.asarray([o["D"]], dtype=np.float64))
        fs.write("rvec" + sfx, np.asarray(o["rvec"], dtype=np.float64).reshape(3, 1))
        fs.write("tvec" + sfx, np.asarray(o["tvec"], dtype=np.float64).reshape(3, 1))
    if len(cams) == 2:
        T12 = _w2c(cams[1][2]) @ cams[0][2]  # camera 1 -> camera 2
        rvec, _ = cv2.Rodrigues(T12[:3, :3])
        fs.write("rvec", rvec.reshape(3, 1))
        fs.write("tvec", T12[:3, 3].reshape(3, 1))
    return _fs_text(fs)


# --------------------------------------------------------------------------- Kalibr
def _num(x: float) -> str:
    return repr(float(x))


def _seq(xs) -> str:
    return "[" + ", ".join(_num(x) for x in xs) + "]"


#: plain YAML scalars a name-rule name could spell that YAML (1.1, as Kalibr's PyYAML reads
#: it) takes for a bool or null; names starting with a digit could be numbers or dates
_YAML_WORDS = {"y", "n", "yes", "no", "true", "false", "on", "off", "null"}


def _yaml_name(name: str) -> str:
    """``name`` as a YAML scalar that reads back as that string: plain when it starts with a
    letter or ``_`` and is no YAML word (the bytes every ordinary name had before), else
    double-quoted (JSON's string syntax is YAML's): ``1e3``, ``2024-01-01``, ``true``, ``null``
    stay names. The name rule's characters cannot break the document's structure."""
    if re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.-]*", name) and name.lower() not in _YAML_WORDS:
        return name
    return json.dumps(name)


def kalibr_camchain(cameras, rostopic: str = "/{name}/image_raw") -> str:
    """Kalibr camchain YAML (``camera_model: omni``, ``distortion_model: radtan``)."""
    cams = camera_list(cameras)
    lines = []
    for n, (name, cam, T) in enumerate(cams):
        _no_skew(cam, "kalibr's omni model", name)
        lines.append(f"cam{n}:")
        if n > 0:
            T_cn_cnm1 = _w2c(T) @ cams[n - 1][2]
            lines.append("  T_cn_cnm1:")
            # items indented under the key: valid YAML that cv2.FileStorage parses too
            lines += [f"    - {_seq(row)}" for row in T_cn_cnm1]
        lines += [
            "  camera_model: omni",
            f"  intrinsics: {_seq([cam.xi, cam.fx, cam.fy, cam.cx, cam.cy])}",
            "  distortion_model: radtan",
            f"  distortion_coeffs: {_seq(cam.distortion)}",
            f"  resolution: [{cam.width}, {cam.height}]",
            f"  rostopic: {rostopic.format(name=name)}",  # '/' first: always a plain string
            f"  camera_name: {_yaml_name(name)}",
        ]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- EUCM
def eucm_project(P_cam, fx, fy, cx, cy, alpha, beta):
    r"""The enhanced unified model's projection (no validity check).

    .. math:: d = \sqrt{\beta(x^2+y^2)+z^2},\quad
              u = f_x\,\frac{x}{\alpha d + (1-\alpha) z} + c_x,\quad
              v = f_y\,\frac{y}{\alpha d + (1-\alpha) z} + c_y

    Parameters
    ----------
    P_cam : (n, 3) float
    fx, fy, cx, cy : float, pixels; alpha in [0, 1]; beta > 0

    Returns
    -------
    uv : (n, 2) float, pixels
    """
    P = np.asarray(P_cam, dtype=float)
    d = np.sqrt(beta * (P[..., 0] ** 2 + P[..., 1] ** 2) + P[..., 2] ** 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        w = alpha * d + (1.0 - alpha) * P[..., 2]
        return np.stack([fx * P[..., 0] / w + cx, fy * P[..., 1] / w + cy], -1)


def eucm_exact(cam: MeiCamera) -> dict:
    """EUCM parameters of an undistorted, unskewed Mei camera (exact)."""
    s = 1.0 + cam.xi
    return {
        "fx": cam.fx / s,
        "fy": cam.fy / s,
        "cx": cam.cx,
        "cy": cam.cy,
        "alpha": cam.xi / s,
        "beta": 1.0,
    }


def _fit_pixels(cam: MeiCamera, n: int = 80):
    """Valid pixels on a grid of about n x n and their rays (the fit's data)."""
    step = max(1, math.ceil(max(cam.width, cam.height) / n))
    v, u = np.mgrid[0 : cam.height : step, 0 : cam.width : step].astype(float)
    uv = np.stack([u.ravel(), v.ravel()], -1)
    rays, ok = cam.unproject(uv)
    return uv[ok], rays[ok]


def eucm_fit(cam: MeiCamera) -> tuple[dict, float, float]:
    """Least-squares EUCM (fx, fy, cx, cy, alpha, beta) reproducing ``cam`` over its valid pixels.

    Returns the parameters and the reprojection residual (rms, max) in pixels over those
    pixels -- the honest size of what the conversion loses.
    """
    from scipy.optimize import least_squares

    uv, rays = _fit_pixels(cam)
    if len(uv) < 10:
        raise InputError("eucm fit: the camera has too few valid pixels")
    p0 = eucm_exact(cam)
    x0 = np.array([p0[k] for k in ("fx", "fy", "cx", "cy", "alpha", "beta")])

    def res(x):
        return (eucm_project(rays, *x) - uv).ravel()

    sol = least_squares(
        res, x0, bounds=([1e-9, 1e-9, -np.inf, -np.inf, 0.0, 1e-9], [np.inf] * 4 + [1.0, np.inf])
    )
    r = np.linalg.norm(sol.fun.reshape(-1, 2), axis=1)
    params = dict(zip(("fx", "fy", "cx", "cy", "alpha", "beta"), map(float, sol.x), strict=True))
    return params, float(np.sqrt(np.mean(r**2))), float(r.max())


def eucm_params(camera, fit: bool = False, name: str = "camera") -> dict:
    """EUCM of one camera: exact when it has no distortion and no skew; otherwise refused
    (InputError) unless ``fit``, then fitted with ``fit_rms_px``/``fit_max_px`` added."""
    cam = as_mei(camera)
    exact = not cam.has_distortion and abs(cam.skew) <= _SKEW_TOL * cam.fx
    if exact:
        p, rms, mx = eucm_exact(cam), 0.0, 0.0
    elif not fit:
        raise InputError(
            f"camera {name!r} has distortion or skew: EUCM cannot represent it exactly "
            "(export with --fit to fit EUCM and report the residual)"
        )
    else:
        p, rms, mx = eucm_fit(cam)
    out = {**p, "width": cam.width, "height": cam.height, "exact": exact}
    if not exact:
        out["fit_rms_px"], out["fit_max_px"] = rms, mx
    return out


#: what OpenCV's FileStorage accepts as a key (persistence_yml.cpp): a letter or ``_`` first,
#: then letters, digits, ``_`` and ``-``; the project's names also allow ``.`` and a digit first
_FS_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_-]*")


def eucm_keys(names) -> list[str]:
    """The FileStorage keys of the EUCM file's cameras: the names themselves when every one is
    a valid key, else ``camera_0`` ... ``camera_<N-1>`` for all of them (so the keys never
    collide with another camera's name); each map also holds its ``camera_name``."""
    names = list(names)
    if all(_FS_KEY.fullmatch(n) for n in names):
        return names
    return [f"camera_{i}" for i in range(len(names))]


def eucm(cameras, fit: bool = False) -> str:
    """EUCM YAML: a mapping key -> {model_type, camera_name, fx, fy, cx, cy, alpha, beta, width,
    height, exact, [fit_rms_px, fit_max_px]} (OpenCV FileStorage YAML, so OpenCV reads it back);
    keys by :func:`eucm_keys`."""
    fs = _fs_writer()
    import cv2

    cams = camera_list(cameras)
    for key, (name, cam, _) in zip(eucm_keys(c[0] for c in cams), cams, strict=True):
        p = eucm_params(cam, fit, name)
        fs.startWriteStruct(key, cv2.FileNode_MAP)
        fs.write("model_type", "EUCM")
        fs.write("camera_name", name)
        for k, v in p.items():
            fs.write(k, int(v) if isinstance(v, bool) else v)
        fs.endWriteStruct()
    return _fs_text(fs)


# --------------------------------------------------------------------------- camodocal
def camodocal_mei(camera, name: str = "camera") -> str:
    """camodocal ``MEI`` camera YAML of one camera (written by cv2.FileStorage as camodocal
    itself writes it)."""
    import cv2

    cam = as_mei(camera)
    _no_skew(cam, "camodocal's MEI model", name)
    fs = _fs_writer()
    fs.write("model_type", "MEI")
    fs.write("camera_name", name)
    fs.write("image_width", cam.width)
    fs.write("image_height", cam.height)
    groups = {
        "mirror_parameters": {"xi": cam.xi},
        "distortion_parameters": dict(zip(("k1", "k2", "p1", "p2"), cam.distortion, strict=True)),
        "projection_parameters": {"gamma1": cam.fx, "gamma2": cam.fy, "u0": cam.cx, "v0": cam.cy},
    }
    for group, values in groups.items():
        fs.startWriteStruct(group, cv2.FileNode_MAP)
        for k, v in values.items():
            fs.write(k, float(v))
        fs.endWriteStruct()
    return _fs_text(fs)


# --------------------------------------------------------------------------- COLMAP
def _colmap_eucm(cam: MeiCamera, fit: bool, name: str):
    """COLMAP EUCM params (its +0.5 pixel centres) and the header lines of one camera."""
    p = eucm_params(cam, fit, name)
    params = [p["fx"], p["fy"], p["cx"] + 0.5, p["cy"] + 0.5, p["alpha"], p["beta"]]
    notes = []
    if not p["exact"]:
        notes.append(
            f"# {name}: EUCM fitted, residual rms {p['fit_rms_px']:.4f} px, "
            f"max {p['fit_max_px']:.4f} px over the valid pixels"
        )
    _, rays = _fit_pixels(cam)
    behind = float(np.mean(rays[:, 2] <= 0.0)) if len(rays) else 0.0
    if behind > 0:
        notes.append(
            f"# {name}: {100 * behind:.1f} % of the valid pixels see rays beyond 90 deg "
            "(z <= 0), which COLMAP's projection code does not use"
        )
    return params, notes


def colmap_cameras(cameras, fit: bool = False) -> str:
    """COLMAP ``cameras.txt`` of the cameras (module docstring)."""
    cams = camera_list(cameras)
    lines, notes = [], []
    for i, (name, cam, _) in enumerate(cams, start=1):
        params, n = _colmap_eucm(cam, fit, name)
        notes += n
        lines.append(f"{i} EUCM {cam.width} {cam.height} " + " ".join(_num(x) for x in params))
    head = [
        "# Camera list with one line of data per camera:",
        "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]",
        f"# Number of cameras: {len(cams)}",
        "# written by omnistereo: " + ", ".join(f"{i}={c[0]}" for i, c in enumerate(cams, 1)),
    ]
    return "\n".join(head + notes + lines) + "\n"


def _quat_wxyz(R) -> np.ndarray:
    """Unit quaternion (w, x, y, z), w >= 0, of a rotation matrix."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(np.asarray(R, dtype=float)).as_quat()
    q = np.array([w, x, y, z])
    return -q if q[0] < 0 else q


def colmap_images(cameras) -> str:
    """COLMAP ``images.txt``: the rig's cameras as posed images (world -> camera)."""
    cams = camera_list(cameras)
    lines = [
        "# Image list with two lines of data per image:",
        "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME",
        "#   POINTS2D[] as (X, Y, POINT3D_ID)",
        f"# Number of images: {len(cams)}, mean observations per image: 0",
    ]
    for i, (name, _, T) in enumerate(cams, start=1):
        W = _w2c(T)
        q = _quat_wxyz(W[:3, :3])
        vals = " ".join(_num(x) for x in (*q, *W[:3, 3]))
        lines += [f"{i} {vals} {i} {name}.png", ""]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- ROS
#: the largest angle from the axis the ROS (equidistant) fit uses, degrees
ROS_THETA_MAX_DEG = 89.0


def kb_project(P_cam, fx, fy, cx, cy, k1, k2, k3, k4):
    """Kannala-Brandt (``equidistant``, cv::fisheye) projection of camera-frame points
    (n, 3): ``theta_d = theta (1 + k1 theta^2 + ... + k4 theta^8)``, ``u = fx theta_d x / rho
    + cx``; valid for ``z > 0`` as cv::fisheye computes it."""
    P = np.asarray(P_cam, dtype=float)
    rho = np.hypot(P[:, 0], P[:, 1])
    th = np.arctan2(rho, P[:, 2])
    t2 = th * th
    td = th * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(rho > 0, td / rho, 1.0 / np.maximum(P[:, 2], 1e-300))
    return np.stack([fx * s * P[:, 0] + cx, fy * s * P[:, 1] + cy], -1)


def ros_fit(camera) -> dict:
    """Least-squares equidistant model of ``camera`` over its valid pixels within
    :data:`ROS_THETA_MAX_DEG` of the axis: ``K`` parameters, ``D`` (k1..k4), ``rms_px``,
    ``max_px`` and ``coverage`` (share of the valid pixels the model holds)."""
    from scipy.optimize import least_squares

    cam = as_mei(camera)
    uv, rays = _fit_pixels(cam, n=120)
    keep = rays[:, 2] > math.cos(math.radians(ROS_THETA_MAX_DEG))
    if keep.sum() < 20:
        raise InputError("ros: the camera sees too few rays within 89 deg of its axis")
    coverage = float(keep.mean())
    uv, rays = uv[keep], rays[keep]
    s = 1.0 + cam.xi
    x0 = np.array([cam.fx / s, cam.fy / s, cam.cx, cam.cy, 0.0, 0.0, 0.0, 0.0])

    def res(x):
        return (kb_project(rays, *x) - uv).ravel()

    sol = least_squares(res, x0, x_scale="jac")
    r = np.linalg.norm(sol.fun.reshape(-1, 2), axis=1)
    fx, fy, cx, cy, *D = (float(v) for v in sol.x)
    return {
        "fx": fx,
        "fy": fy,
        "cx": cx,
        "cy": cy,
        "D": D,
        "rms_px": float(np.sqrt(np.mean(r**2))),
        "max_px": float(r.max()),
        "coverage": coverage,
    }


def ros_camera_info(camera, name: str = "camera") -> str:
    """ROS CameraInfo YAML (camera_calibration_parsers' layout) of one camera (module
    docstring), the fit's residual in its header."""
    cam = as_mei(camera)
    f = ros_fit(cam)
    K = [f["fx"], 0.0, f["cx"], 0.0, f["fy"], f["cy"], 0.0, 0.0, 1.0]
    P = [f["fx"], 0.0, f["cx"], 0.0, 0.0, f["fy"], f["cy"], 0.0, 0.0, 0.0, 1.0, 0.0]
    head = [
        f"# ROS CameraInfo of {name!s} written by omnistereo: the omni camera refitted as ROS's",
        f"# 'equidistant' model over {100 * f['coverage']:.1f} % of its valid pixels (rays within",
        f"# {ROS_THETA_MAX_DEG:g} deg of the axis); residual rms {f['rms_px']:.4f} px, "
        f"max {f['max_px']:.4f} px.",
    ]
    body = [
        f"image_width: {cam.width}",
        f"image_height: {cam.height}",
        f"camera_name: {_yaml_name(name)}",
        f"camera_matrix:\n  rows: 3\n  cols: 3\n  data: {_seq(K)}",
        "distortion_model: equidistant",
        f"distortion_coefficients:\n  rows: 1\n  cols: 4\n  data: {_seq(f['D'])}",
        f"rectification_matrix:\n  rows: 3\n  cols: 3\n  data: {_seq(np.eye(3).ravel())}",
        f"projection_matrix:\n  rows: 3\n  cols: 4\n  data: {_seq(P)}",
    ]
    return "\n".join(head + body) + "\n"


# --------------------------------------------------------------------------- the command
def export_text(cameras, fmt: str, camera: str | None = None, fit: bool = False) -> str:
    """Text of ``cameras`` in ``fmt`` (one of :data:`FORMATS`); ``camera`` picks one by name
    (camodocal holds one camera per file: needed when there are several)."""
    cams = camera_list(cameras)
    if fmt not in FORMATS:
        raise InputError(f"unknown export format {fmt!r} (one of {', '.join(FORMATS)})")
    if camera is not None:
        cams = [c for c in cams if c[0] == camera]
        if not cams:
            raise InputError(f"no camera named {camera!r}")
    if fmt == "opencv":
        return opencv_yaml(cams)
    if fmt == "kalibr":
        return kalibr_camchain(cams)
    if fmt == "eucm":
        return eucm(cams, fit)
    if fmt == "colmap":
        return colmap_cameras(cams, fit)
    if fmt == "colmap-images":
        return colmap_images(cams)
    if len(cams) > 1:
        raise InputError(
            f"{fmt} holds one camera per file: pick one with --camera "
            f"({', '.join(c[0] for c in cams)})"
        )
    if fmt == "ros":
        return ros_camera_info(cams[0][1], cams[0][0])
    return camodocal_mei(cams[0][1], cams[0][0])


def write_export(source, fmt: str, out, camera: str | None = None, fit: bool = False) -> str:
    """``omnistereo export``: read a rig or calibration JSON, write ``out`` atomically.

    Everything is computed before anything is written, so bad input leaves no file; ``out``
    naming ``source`` (or a device, FIFO, symlink) is refused."""
    check_output(out, want_dir=False, kind="export", inputs=(source,))
    text = export_text(load_cameras(source), fmt, camera, fit)
    write_file_atomic(out, text, kind="export")
    return text

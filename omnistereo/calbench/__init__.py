"""A benchmark for any calibrator: known-truth calibration sets, OpenCV's omnidir and
omnistereo run on them, other tools' results read back, every error measured against the
truth (``omnistereo calibration-bench``).

Sets
----
``synth`` sets (default: ``para`` and ``hyperbolic``): a Mei camera with distortion, an
off-centre mirror circle in a rectangular frame, the camera body's disc; board images made
by exact inverse mapping through the truth camera (:mod:`calibrate.synth`), half the boards
at 55 degrees from the axis, half 20 degrees inside the rim. A ``dataset`` set: the images of
one camera of a dataset made by ``omnistereo dataset`` (e.g. a real-camera-look or a
misassembled rig), its truth the sample's own camera entry (assembly errors included: then
the truth is non-central and no central model can be exact).

Errors against the truth
------------------------
``model error``: over a grid of the truth's valid pixels, each pixel's truth ray is followed
to the boards' median distance and projected through the fitted model; the distance to the
pixel is the error (mean, 95th percentile, max of the pixels the fit sees, and the share it
does not see at all), over the whole mirror and inside the band of viewing angles the boards
covered (outside it a fit extrapolates). ``xi`` (and the focal
length, centre) error; board poses (synth sets): each used view's rotation (degrees) and
translation (mm) error, median over views.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scenes.camera import MeiCamera, ValidMask
from scenes.errors import InputError

ROWS, COLS, SQUARE = 7, 10, 0.06
KEYS = ("xi", "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2")
SYNTH = ("para", "hyperbolic")
KIND = "calibration-bench"


def truth_cameras(small: bool = False) -> dict[str, MeiCamera]:
    """The synth sets' cameras (1024 x 768; 640 x 480 with ``small``)."""
    s = 0.625 if small else 1.0
    W, H = (640, 480) if small else (1024, 768)
    para = MeiCamera(
        xi=1.0, fx=270.0 * s, fy=271.5 * s, cx=518.3 * s, cy=391.6 * s,
        k1=-0.04, k2=0.008, p1=2e-4, p2=-3e-4, width=W, height=H,
        mask=ValidMask((519.5 * s, 390.4 * s), 360.0 * s, 62.0 * s),
    )  # fmt: skip
    hyper = MeiCamera(
        xi=0.82, fx=240.0 * s, fy=241.0 * s, cx=505.2 * s, cy=380.9 * s,
        k1=-0.06, k2=0.01, p1=-1e-4, p2=2e-4, width=W, height=H,
        mask=ValidMask((506.0 * s, 381.5 * s), 350.0 * s, 55.0 * s),
    )  # fmt: skip
    return {"para": para, "hyperbolic": hyper}


def synth_set(truth: MeiCamera, n: int = 12, seed: int = 4, ss: int = 3, rim_deg: float = 20.0):
    """Board images and their (R, t) board -> camera poses."""
    from calibrate.synth import render_views, ring_poses

    poses = ring_poses(n, math.radians(55), truth.phi_max - math.radians(rim_deg), 0.9, seed=seed)
    return render_views(truth, poses, ROWS, COLS, SQUARE, ss=ss, seed=seed), poses


@dataclass
class BenchSet:
    """One calibration set with its truth."""

    name: str
    images: list
    truth: object  # a camera of scenes.camera (central or built)
    rows: int
    cols: int
    square: float
    distance: float  # the boards' median distance, metres
    poses: list | None = None  # (R, t) board -> camera per image, when known
    names: list | None = None


def make_synth(name: str, views: int, seed: int, small: bool) -> BenchSet:
    truth = truth_cameras(small)[name]
    images, poses = synth_set(truth, views, seed)
    d = float(np.median([np.linalg.norm(t) for _, t in poses]))
    names = [f"{name}_{k:02d}.png" for k in range(len(images))]
    return BenchSet(name, images, truth, ROWS, COLS, SQUARE, d, poses, names)


def dataset_set(path, camera: str) -> BenchSet:
    """The images of ``camera`` in a finished dataset and its truth (the first sample's rig
    entry: a dataset's rig file is the same in every sample)."""
    import json
    from pathlib import Path

    import cv2

    from scenes.rig import parse_rig

    root = Path(path) / "samples"
    dirs = sorted(p for p in root.iterdir() if p.is_dir()) if root.is_dir() else []
    if not dirs:
        raise InputError(f"{path}: no dataset samples")
    labels = json.loads((dirs[0] / "labels.json").read_bytes())
    if camera not in labels["cameras"]:
        raise InputError(f"{path}: no camera {camera!r} ({', '.join(labels['cameras'])})")
    rig = parse_rig(json.loads((dirs[0] / "rig.json").read_bytes()), str(dirs[0] / "rig.json"))
    entry = next(e for e in rig.cameras if e.name == camera)
    t = labels["targets"][0]
    images, names, dists = [], [], []
    for d in dirs:
        lab = json.loads((d / "labels.json").read_bytes())
        im = cv2.imread(str(d / lab["cameras"][camera]["image"]), cv2.IMREAD_GRAYSCALE)
        if im is None:
            raise InputError(f"{d}: unreadable image of {camera!r}")
        images.append(im)
        names.append(f"{d.name}/{camera}")
        C = entry.cam2world()[:3, 3]
        P = np.asarray(lab["targets"][0]["corners_world"], dtype=float)
        dists.append(float(np.linalg.norm(P.mean(0) - C)))
    return BenchSet(
        f"{Path(path).name}:{camera}",
        images,
        entry.built_camera(),
        int(t["rows"]),
        int(t["cols"]),
        float(t["square"]),
        float(np.median(dists)),
        None,
        names,
    )


# --------------------------------------------------------------------------- errors
def _grid(truth, step: int):
    W, H = truth.size
    v, u = np.mgrid[0:H:step, 0:W:step].astype(float)
    uv = np.stack([u.ravel(), v.ravel()], -1)
    out = truth.unproject(uv)
    if len(out) == 3:  # a built (non-central) camera: origins on the mirror
        o, d, ok = out
    else:
        d, ok = out
        o = np.zeros_like(d)
    return uv[ok], o[ok], d[ok]


def model_error(truth, fitted: MeiCamera, distance: float, band=None, step: int = 8) -> dict:
    """The fitted model's pixel error against the truth (module docstring): mean, p95, max
    over the valid pixels, ``band`` (lo, hi) radians of viewing angle limiting them."""
    uv, o, d = _grid(truth, step)
    if band is not None:
        phi = np.arccos(np.clip(d[:, 2], -1.0, 1.0))
        keep = (phi >= band[0]) & (phi <= band[1])
        uv, o, d = uv[keep], o[keep], d[keep]
    q, ok = fitted.project(o + distance * d)
    e = np.where(ok, np.linalg.norm(np.nan_to_num(q) - uv, axis=1), np.inf)
    fin = e[np.isfinite(e)]
    return {
        "mean_px": float(np.mean(fin)) if len(fin) else None,
        "p95_px": float(np.percentile(fin, 95)) if len(fin) else None,
        "max_px": float(np.max(fin)) if len(fin) else None,
        # truth pixels the fitted model does not see at all (beyond its own view or rim)
        "unseen": float(np.mean(~np.isfinite(e))) if len(e) else 1.0,
        "pixels": len(e),
    }


def error_map(truth, fitted: MeiCamera, distance: float, step: int = 4) -> np.ndarray:
    """(H/step, W/step) model error in px over the truth's valid pixels (NaN elsewhere)."""
    W, H = truth.size
    v, u = np.mgrid[0:H:step, 0:W:step].astype(float)
    uv = np.stack([u.ravel(), v.ravel()], -1)
    out = truth.unproject(uv)
    o, d, ok = out if len(out) == 3 else (np.zeros((len(uv), 3)), *out)
    q, seen = fitted.project(np.nan_to_num(o) + distance * np.nan_to_num(d))
    e = np.linalg.norm(np.nan_to_num(q) - uv, axis=1)
    e = np.where(ok & seen, e, np.nan)
    return e.reshape(u.shape)


def pose_errors(truth_poses, fitted_poses) -> dict:
    """Median rotation (deg) and translation (mm) errors of (rvec, tvec) pairs against
    (R, t) truths, view by view (None entries skipped)."""
    import cv2

    rot, tra = [], []
    for (R, t), p in zip(truth_poses, fitted_poses, strict=True):
        if p is None:
            continue
        Rf = cv2.Rodrigues(np.asarray(p[0], dtype=float).reshape(3, 1))[0]
        dR = Rf @ np.asarray(R).T
        rot.append(math.degrees(math.acos(np.clip((np.trace(dR) - 1) / 2, -1.0, 1.0))))
        tra.append(1e3 * float(np.linalg.norm(np.ravel(p[1]) - np.asarray(t))))
    if not rot:
        return {"rotation_deg": None, "translation_mm": None, "views": 0}
    return {
        "rotation_deg": float(np.median(rot)),
        "translation_mm": float(np.median(tra)),
        "views": len(rot),
    }


def band_of(s: BenchSet) -> tuple[float, float] | None:
    """The viewing angles (radians) the set's board corners cover, when the poses are
    known."""
    if s.poses is None:
        return None
    from calibrate.intrinsics import board_points

    obj = board_points(s.rows, s.cols, s.square)
    P = np.concatenate([obj @ np.asarray(R).T + np.asarray(t) for R, t in s.poses])
    phi = np.arccos(np.clip(P[:, 2] / np.linalg.norm(P, axis=1), -1.0, 1.0))
    return float(phi.min()), float(phi.max())


# --------------------------------------------------------------------------- other tools
def read_result(path) -> MeiCamera:
    """A Mei camera from another tool's file: OpenCV omnidir FileStorage YAML (``camera_matrix``,
    ``xi``, ``distortion_coefficients``, ``image_width``, ``image_height``; the first camera
    of a suffixed file) or a Kalibr camchain (``cam0``: ``camera_model: omni``,
    ``intrinsics: [xi, fu, fv, pu, pv]``, ``distortion_coeffs``, ``resolution``)."""
    from pathlib import Path

    import yaml

    p = Path(path)
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(f"{p}: cannot read ({err})") from None
    if "camera_matrix" in text:
        import cv2

        fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)
        sfx = "" if not fs.getNode("camera_matrix").empty() else "_1"
        K = fs.getNode("camera_matrix" + sfx).mat()
        xi = fs.getNode("xi" + sfx).mat()
        D = fs.getNode("distortion_coefficients" + sfx).mat()
        W, H = fs.getNode("image_width" + sfx).real(), fs.getNode("image_height" + sfx).real()
        if K is None or xi is None or D is None:
            raise InputError(f"{p}: not an OpenCV omnidir camera file")
        D = np.asarray(D, dtype=float).ravel()
        return MeiCamera(
            xi=float(np.ravel(xi)[0]), fx=float(K[0, 0]), fy=float(K[1, 1]),
            skew=float(K[0, 1]), cx=float(K[0, 2]), cy=float(K[1, 2]),
            k1=float(D[0]), k2=float(D[1]), p1=float(D[2]), p2=float(D[3]),
            width=int(W), height=int(H),
        )  # fmt: skip
    try:
        y = yaml.safe_load(text.replace("%YAML:1.0", "", 1))
        c = y["cam0"]
        if c.get("camera_model") != "omni":
            raise KeyError("camera_model")
        xi, fu, fv, pu, pv = (float(x) for x in c["intrinsics"])
        k1, k2, r1, r2 = (float(x) for x in c.get("distortion_coeffs", [0, 0, 0, 0]))
        W, H = (int(x) for x in c["resolution"])
    except (yaml.YAMLError, KeyError, TypeError, ValueError):
        raise InputError(
            f"{p}: neither an OpenCV omnidir file nor a Kalibr omni camchain"
        ) from None
    return MeiCamera(
        xi=xi, fx=fu, fy=fv, cx=pu, cy=pv, k1=k1, k2=k2, p1=r1, p2=r2, width=W, height=H
    )


# --------------------------------------------------------------------------- the tools
def run_opencv(s: BenchSet) -> dict:
    from calibrate.peer import calibrate_omnidir

    r = calibrate_omnidir(
        s.images, s.rows, s.cols, s.square, window=None, subpix=(100, 1e-4), stop=(300, 1e-10)
    )
    out = {"tool": "OpenCV omnidir", "views_used": r["used"], "rms_px": r["rms"]}
    if r.get("params"):
        p = r["params"]
        H, W = s.images[0].shape[:2]
        out["camera"] = MeiCamera(**p, width=W, height=H)
        if s.poses is not None:
            # OpenCV's board origin is its first corner; ours (the truth's) the board's centre
            import cv2

            c = np.array([(s.cols - 1) / 2 * s.square, (s.rows - 1) / 2 * s.square, 0.0])
            out["poses"] = [
                None
                if (q := r["poses"].get(k)) is None
                else (q[0], q[1] + cv2.Rodrigues(np.asarray(q[0], dtype=float))[0] @ c)
                for k in range(len(s.images))
            ]
    if "error" in r:
        out["error"] = r["error"]
    return out


def run_omnistereo(s: BenchSet, model: str = "mei-radtan") -> dict:
    from calibrate.intrinsics import calibrate

    cal = calibrate(s.images, s.rows, s.cols, s.square, model=model, names=s.names)
    used = {v["image"]: k for k, v in enumerate(cal.views)}
    poses = None
    if s.poses is not None and s.names is not None and len(cal.poses) == len(cal.views):
        poses = [cal.poses[used[n]] if n in used else None for n in s.names]
    return {
        "tool": f"omnistereo ({cal.model})",
        "views_used": len(cal.views),
        "rms_px": cal.rms_px,
        "camera": cal.camera,
        "poses": poses,
    }


def score(s: BenchSet, r: dict) -> dict:
    """The errors of one tool's result on one set (module docstring)."""
    cam = r.get("camera")
    out = {k: v for k, v in r.items() if k not in ("camera", "poses")}
    if cam is None:
        return out
    if tuple(cam.size) != tuple(s.truth.size):
        raise InputError(f"{r['tool']}: its camera is {cam.size}, the set's images {s.truth.size}")
    out["params"] = {k: float(getattr(cam, k)) for k in KEYS}
    if isinstance(s.truth, MeiCamera):
        out["errors"] = {k: out["params"][k] - float(getattr(s.truth, k)) for k in KEYS}
    out["model_error"] = model_error(s.truth, cam, s.distance)
    band = band_of(s)
    if band is not None:
        out["band_error"] = model_error(s.truth, cam, s.distance, band)
    if r.get("poses") is not None:
        out["pose_error"] = pose_errors(s.poses, r["poses"])
    return out

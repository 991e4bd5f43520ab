"""Peer comparison: OpenCV's omnidir calibration against omnistereo's, on the same images.

Image sets with known truth, made here (:mod:`calibrate.synth`, exact inverse mapping through
:class:`scenes.camera.MeiCamera`): rectangular frames, the mirror circle off-centre, radial
and tangential distortion, the camera body's dark disc in the middle, a dark frame outside
the mirror, Gaussian blur (0.6 px), noise (2 grey levels), 8-bit. One paracatadioptric set
(xi = 1) and one hyperbolic (xi = 0.82); boards all around the mirror, every other one near
the rim where it is strongly curved.

* OpenCV: ``findChessboardCorners`` + ``cornerSubPix`` on the omni-image (the classic
  detector, more accurate than the SB one on curved boards) and ``cv2.omnidir.calibrate``
  (Mei + radtan, skew fixed like ours).
* omnistereo: ``calibrate.intrinsics.calibrate(model="mei-radtan")`` (rim, virtual views,
  plane re-detection).

Reported per set and tool: views used, RMS reprojection error, each parameter's error, and
the fitted model's projection error against the truth over the whole mirror (pixels, mean
and max over a grid of the truth's valid pixels) -- the number that matters, since xi, the
focal length and k1 trade against each other. Also the calibrate memo: the same
calibration with the virtual-view cache and the fast check off, then on, as a ratio.

Run: ``.venv/bin/python benchmarks/bench_calibrate_peer.py [--small]``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from calibrate.intrinsics import calibrate
from calibrate.peer import calibrate_omnidir
from calibrate.synth import corners_truth, render_views, ring_poses
from scenes.camera import MeiCamera, ValidMask

ROWS, COLS, SQUARE = 7, 10, 0.06
KEYS = ("xi", "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2")


def truth_cameras(small=False):
    """The two calibrated-style cameras (1024 x 768; 640 x 480 with ``small``)."""
    s = 0.625 if small else 1.0
    W, H = (640, 480) if small else (1024, 768)
    para = MeiCamera(
        xi=1.0,
        fx=270.0 * s,
        fy=271.5 * s,
        cx=518.3 * s,
        cy=391.6 * s,
        k1=-0.04,
        k2=0.008,
        p1=2e-4,
        p2=-3e-4,
        width=W,
        height=H,
        mask=ValidMask((519.5 * s, 390.4 * s), 360.0 * s, 62.0 * s),
    )
    hyper = MeiCamera(
        xi=0.82,
        fx=240.0 * s,
        fy=241.0 * s,
        cx=505.2 * s,
        cy=380.9 * s,
        k1=-0.06,
        k2=0.01,
        p1=-1e-4,
        p2=2e-4,
        width=W,
        height=H,
        mask=ValidMask((506.0 * s, 381.5 * s), 350.0 * s, 55.0 * s),
    )
    return {"para": para, "hyperbolic": hyper}


def make_set(truth: MeiCamera, n=12, seed=4, ss=3, rim_deg=20.0):
    """Board images and their poses: half at 55 deg from the axis, half ``rim_deg`` inside
    the rim (at 18 deg some boards are cut by it)."""
    poses = ring_poses(n, math.radians(55), truth.phi_max - math.radians(rim_deg), 0.9, seed=seed)
    return render_views(truth, poses, ROWS, COLS, SQUARE, ss=ss, seed=seed), poses


def opencv_calibrate(images, rows=ROWS, cols=COLS, square=SQUARE):
    """OpenCV's pipeline (:mod:`calibrate.peer`): the subpixel window a third of
    the corner spacing, 100 iterations to 1e-4; the calibration 300 iterations to 1e-10.

    Returns dict(found, views_used, rms, K, xi, D, params) or views_used 0 when it cannot
    run."""
    out = calibrate_omnidir(
        images, rows, cols, square, window=None, subpix=(100, 1e-4), stop=(300, 1e-10)
    )
    out["views_used"] = out.pop("used")
    return out


def projection_error(truth: MeiCamera, p: dict, step=8, band=None):
    """Mean and max pixel distance between the truth's and a fit's projections of the rays
    of a grid of the truth's valid pixels (through ``cv2.omnidir.projectPoints``); ``band``
    (lo, hi) radians keeps the rays whose angle from the axis lies in it (the boards' band:
    outside it a fit extrapolates)."""
    v, u = np.mgrid[0 : truth.height : step, 0 : truth.width : step].astype(float)
    uv = np.stack([u.ravel(), v.ravel()], -1)
    rays, ok = truth.unproject(uv)
    if band is not None:
        phi = np.arccos(np.clip(np.where(ok, rays[:, 2], 1.0), -1.0, 1.0))
        ok &= (phi >= band[0]) & (phi <= band[1])
    rays, uv = rays[ok], uv[ok]
    K = np.array([[p["fx"], 0.0, p["cx"]], [0.0, p["fy"], p["cy"]], [0.0, 0.0, 1.0]])
    D = np.array([[p["k1"], p["k2"], p["p1"], p["p2"]]])
    q, _ = cv2.omnidir.projectPoints(
        rays.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, p["xi"], D
    )
    e = np.linalg.norm(q.reshape(-1, 2) - uv, axis=1)
    e = np.where(np.isfinite(e), e, np.inf)
    return float(np.mean(e)), float(np.max(e))


def omnistereo_calibrate(images):
    cal = calibrate(images, ROWS, COLS, SQUARE, model="mei-radtan")
    c = cal.camera
    return {
        "views_used": len(cal.views),
        "rms": cal.rms_px,
        "params": {k: getattr(c, k) for k in KEYS},
        "std": cal.std,
        "warnings": cal.warnings,
    }


def compare(truth: MeiCamera, images, poses):
    """Both tools on one image set: a dict per tool."""
    tc = corners_truth(truth, poses, ROWS, COLS, SQUARE)
    rows = {"views": len(images), "fully_visible": int(np.isfinite(tc[..., 0]).all(axis=1).sum())}
    t = time.perf_counter()
    ocv = opencv_calibrate(images)
    ocv["seconds"] = time.perf_counter() - t
    t = time.perf_counter()
    ours = omnistereo_calibrate(images)
    ours["seconds"] = time.perf_counter() - t
    rays, ok = truth.unproject(tc.reshape(-1, 2))
    phi = np.arccos(np.clip(rays[ok, 2], -1.0, 1.0))
    band = (float(phi.min()), float(phi.max()))
    rows["band_deg"] = [math.degrees(b) for b in band]
    for r in (ocv, ours):
        if r.get("params"):
            r["errors"] = {k: r["params"][k] - getattr(truth, k) for k in KEYS}
            r["proj_mean_px"], r["proj_max_px"] = projection_error(truth, r["params"])
            r["band_mean_px"], r["band_max_px"] = projection_error(truth, r["params"], band=band)
    rows["opencv"], rows["omnistereo"] = ocv, ours
    return rows


def memo_ratio(images):
    """The same calibration with the view cache and the fast check disabled, then enabled."""
    import calibrate.corners as C

    cached, detect = C.virtual_view, C.detect_in_view

    def uncached(cam, direction, half_fov, px_per_rad, up=(0.0, -1.0, 0.0), max_size=1400):
        return C._build_view(
            cam, tuple(np.asarray(direction, float)), half_fov, px_per_rad, tuple(up), max_size
        )

    def slow_detect(v, rows, cols, saddle=False, fast=False):
        return detect(v, rows, cols, saddle, False)

    C.virtual_view, C.detect_in_view = uncached, slow_detect
    try:
        t = time.perf_counter()
        a = calibrate(images, ROWS, COLS, SQUARE, model="mei-radtan")
        before = time.perf_counter() - t
    finally:
        C.virtual_view, C.detect_in_view = cached, detect
    C._cached_view.cache_clear()
    t = time.perf_counter()
    b = calibrate(images, ROWS, COLS, SQUARE, model="mei-radtan")
    after = time.perf_counter() - t
    same = a.to_dict() == b.to_dict()
    return before, after, same


def _fmt(r, truth):
    if not r.get("params"):
        return f"views used {r['views_used']} (board found in {r.get('found', '?')})"
    e = r["errors"]
    return (
        f"views {r['views_used']:2d}  rms {r['rms']:.3f} px  model error "
        f"{r['band_mean_px']:.3f} / {r['band_max_px']:.3f} px in the boards' band, "
        f"{r['proj_mean_px']:.3f} / {r['proj_max_px']:.3f} over the mirror (mean / max)\n"
        "               "
        f"dxi {e['xi']:+.4f}  dfx {e['fx']:+.2f}  dfy {e['fy']:+.2f}  "
        f"dc ({e['cx']:+.2f}, {e['cy']:+.2f}) px  dk1 {e['k1']:+.4f}  {r['seconds']:.1f} s"
        + (
            f"\n               1-sigma: xi {r['std']['xi']:.4f}  fx {r['std']['fx']:.2f}  "
            f"c ({r['std']['cx']:.2f}, {r['std']['cy']:.2f}) px  k1 {r['std']['k1']:.4f}"
            if "std" in r
            else ""
        )
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--small", action="store_true", help="640 x 480 sets (quick)")
    ap.add_argument("--views", type=int, default=12)
    ap.add_argument("--memo", action="store_true", help="also time the calibrate memo")
    ap.add_argument("--rim-deg", type=float, default=20.0, help="near-rim boards this far in")
    a = ap.parse_args(argv)
    for name, truth in truth_cameras(a.small).items():
        images, poses = make_set(truth, a.views, rim_deg=a.rim_deg)
        r = compare(truth, images, poses)
        lo, hi = r["band_deg"]
        print(
            f"{name} {truth.width}x{truth.height}: {r['views']} views "
            f"({r['fully_visible']} with every corner inside the mirror), boards at "
            f"{lo:.0f}-{hi:.0f} deg from the axis"
        )
        print(f"  OpenCV     : {_fmt(r['opencv'], truth)}")
        print(f"  omnistereo : {_fmt(r['omnistereo'], truth)}")
        if a.memo and name == "para":
            before, after, same = memo_ratio(images)
            print(
                f"  calibrate memo: {before:.1f} s -> {after:.1f} s = {before / after:.2f}x "
                f"({'identical' if same else 'DIFFERENT'} result)"
            )


if __name__ == "__main__":
    main()

"""Real cameras: OpenCV's omnidir pipeline and omnistereo's ``calibrate``, side by side.

On each set in ``../shared/realdata`` (skipped cleanly when absent), in the same process on
the same decoded images:

* OpenCV: classic ``findChessboardCorners`` (adaptive threshold + normalize) on the raw
  images, ``cornerSubPix`` 5 x 5, ``cv2.omnidir.calibrate`` (Mei + radtan, skew fixed);
* omnistereo: :func:`calibrate.intrinsics.calibrate` (``--model auto``).

Printed per set and tool: boards found / views used, rms, xi, centre, time; then the time
ratio and the rms of *our exported intrinsics on OpenCV's own corners* (poses refitted)
against OpenCV's own optimum there. The goals (issue 17): time ratio <= 2, views used >=
OpenCV's, rms <= OpenCV's, the ratio on OpenCV's corners <= 1.25.

Run: ``.venv/bin/python benchmarks/bench_calibrate_real.py [--root DIR] [--repeat N]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from calibrate.intrinsics import _pose_rms, _poses, board_points, calibrate
from calibrate.peer import calibrate_omnidir


def default_root() -> Path:
    """``$OMNISTEREO_REALDATA``, else the first ``shared/realdata`` beside the checkout or
    one level up (a worktree under ``wt/``)."""
    env = os.environ.get("OMNISTEREO_REALDATA")
    if env:
        return Path(env)
    repo = Path(__file__).resolve().parents[1]
    for up in (repo.parent, repo.parent.parent):
        if (up / "shared" / "realdata").is_dir():
            return up / "shared" / "realdata"
    return repo.parent / "shared" / "realdata"


#: set -> (glob, rows, cols, square m), as the set's README gives them
SETS = {
    "mei-para": ("*.png", 6, 8, 0.042),
    "miniomni": ("*.jpg", 7, 11, 0.030),
}


def load_set(root: Path, name: str):
    """(paths, grey images, rows, cols, square) of one set, or None when it is absent."""
    pat, rows, cols, square = SETS[name]
    paths = sorted((root / name).glob(pat)) if (root / name).is_dir() else []
    if not paths:
        return None
    return paths, [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in paths], rows, cols, square


def opencv_pipeline(gray, rows, cols, square):
    """OpenCV's own (:mod:`calibrate.peer`): classic detector on the raw images,
    cornerSubPix 5 x 5 (30 iterations to 0.1), cv2.omnidir.calibrate (200 iterations to
    1e-8). Returns a dict (found, used, rms, K, xi, D, params, corners used)."""
    out = calibrate_omnidir(gray, rows, cols, square, window=5, subpix=(30, 0.1), stop=(200, 1e-8))
    if not out["used"]:
        why = out.get("error") or f"{out['found']} boards found"
        raise RuntimeError(f"OpenCV's calibration did not run: {why}")
    return out


def rms_on_corners(intr, corners, rows, cols, square, size):
    """rms (px) of intrinsics ``intr`` on given corners, each view's pose refitted."""
    obj = board_points(rows, cols, square)
    sq, n = 0.0, 0
    for uv, q in zip(corners, _poses(intr, size, corners, obj), strict=True):
        if q is None:
            return float("inf")
        r = _pose_rms(intr, uv, obj, q)
        sq += r * r * len(uv)
        n += len(uv)
    return float(np.sqrt(sq / max(1, n)))


def compare(gray, rows, cols, square, names=None, repeat=1):
    """Both pipelines on one set (best of ``repeat`` times each); a dict of the numbers."""
    t_cv, t_us, c_cv, c_us = [], [], [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        ocv = opencv_pipeline(gray, rows, cols, square)
        t1, c1 = time.perf_counter(), time.process_time()
        cal = calibrate(gray, rows, cols, square, names=names)
        t2, c2 = time.perf_counter(), time.process_time()
        t_cv.append(t1 - t0)
        t_us.append(t2 - t1)
        c_cv.append(c1 - c0)
        c_us.append(c2 - c1)
    c = cal.camera
    ours = {k: getattr(c, k) for k in ("xi", "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2")}
    size = gray[0].shape[::-1]
    on_cv = rms_on_corners(ours, ocv["corners"], rows, cols, square, size)
    cv_on_cv = rms_on_corners(ocv["params"], ocv["corners"], rows, cols, square, size)
    return {
        "opencv": dict(ocv, time=min(t_cv), cpu=min(c_cv)),
        "omnistereo": {
            "found": len(cal.views) + sum(r["rms_px"] is not None for r in cal.rejected),
            "used": len(cal.views),
            "rms": cal.rms_px,
            "xi": c.xi,
            "centre": (c.cx, c.cy),
            "model": cal.model,
            "time": min(t_us),
            "cpu": min(c_us),
        },
        "time_ratio": min(t_us) / min(t_cv),
        "cpu_ratio": min(c_us) / min(c_cv),
        "ours_on_opencv_corners": on_cv,
        "opencv_on_opencv_corners": cv_on_cv,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=default_root(), help="folder of the real sets")
    ap.add_argument("--repeat", type=int, default=1, help="best of N timings")
    ap.add_argument("--sets", nargs="*", default=list(SETS), choices=list(SETS))
    args = ap.parse_args(argv)
    for name in args.sets:
        s = load_set(args.root, name)
        if s is None:
            print(f"{name}: not in {args.root} (skipped)")
            continue
        paths, gray, rows, cols, square = s
        r = compare(gray, rows, cols, square, [str(p) for p in paths], args.repeat)
        o, u = r["opencv"], r["omnistereo"]
        K = o["K"]
        print(f"{name}: {len(gray)} images {gray[0].shape[1]}x{gray[0].shape[0]}, {rows}x{cols}")
        print(
            f"  OpenCV    : found {o['found']:2d} used {o['used']:2d}  rms {o['rms']:.4f} px  "
            f"xi {o['xi']:.4f}  centre ({K[0, 2]:.1f}, {K[1, 2]:.1f})  {o['time']:.2f} s "
            f"(cpu {o['cpu']:.2f} s)"
        )
        print(
            f"  omnistereo: found {u['found']:2d} used {u['used']:2d}  rms {u['rms']:.4f} px  "
            f"xi {u['xi']:.4f}  centre ({u['centre'][0]:.1f}, {u['centre'][1]:.1f})  "
            f"{u['time']:.2f} s (cpu {u['cpu']:.2f} s)  model {u['model']}"
        )
        print(
            f"  time ratio {r['time_ratio']:.2f} (cpu {r['cpu_ratio']:.2f}, {os.cpu_count()} "
            f"cores, load {os.getloadavg()[0]:.1f}); on OpenCV's corners: ours "
            f"{r['ours_on_opencv_corners']:.4f} px vs OpenCV's optimum "
            f"{r['opencv_on_opencv_corners']:.4f} px "
            f"({r['ours_on_opencv_corners'] / r['opencv_on_opencv_corners']:.3f}x)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

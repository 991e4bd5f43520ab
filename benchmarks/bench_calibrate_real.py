"""Real cameras: OpenCV's omnidir pipeline and omnistereo's ``calibrate``, side by side.

On each set in ``../shared/realdata`` (skipped cleanly when absent), and on any folder given
with ``--extra`` (e.g. small render sets), each tool **as a user runs it, as a process** on the
same image files:

* OpenCV: ``python calibrate/peer.py`` -- classic ``findChessboardCorners``
  (adaptive threshold + normalize) on the raw images, ``cornerSubPix`` 5 x 5,
  ``cv2.omnidir.calibrate`` (Mei + radtan, skew fixed); imports OpenCV and numpy only;
* omnistereo: ``python -m omnistereo.cli calibrate IMAGES --board .. --square .. --out ..``
  (``--model auto``), start-up and imports included.

Printed per set and tool: views used, rms, wall and CPU time (user + system of the process,
best of ``--repeat``); then the CPU-time ratio (ours / OpenCV's) against the goal (<= 2, and
<= 1 where the set has >= 15 images), and the rms of *our exported intrinsics on OpenCV's own
corners* (poses refitted) against OpenCV's own optimum there (goal <= 1.25).

:func:`compare` runs both pipelines in one process (the test suite's check of the goals on
the views and the rms).

Run: ``.venv/bin/python benchmarks/bench_calibrate_real.py [--root DIR] [--repeat N]
[--extra DIR ROWSxCOLS SQUARE ...]``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from calibrate.intrinsics import _pose_rms, _poses, board_points, calibrate
from calibrate.peer import calibrate_omnidir, intrinsics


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


REPO = Path(__file__).resolve().parents[1]


def run_process(cmd) -> tuple[float, float]:
    """(wall s, CPU s: user + system) of one process run to completion (stdout discarded)."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    env = dict(os.environ, PYTHONPATH=str(REPO))
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, cwd=REPO, env=env)
    t1 = time.perf_counter()
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return t1 - t0, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def compare_processes(paths, rows, cols, square, repeat=1) -> dict:
    """Both tools as processes on the same files (best of ``repeat``, runs interleaved); the
    numbers of their outputs."""
    paths = [str(p) for p in paths]
    board = ["--board", f"{rows}x{cols}", "--square", str(square)]
    with tempfile.TemporaryDirectory() as tmp:
        ours_out, cv_out = Path(tmp) / "calib.json", Path(tmp) / "opencv.json"
        ours_cmd = [sys.executable, "-m", "omnistereo.cli", "calibrate", *paths, *board]
        cv_cmd = [sys.executable, str(REPO / "calibrate" / "peer.py"), *paths]
        t_us, t_cv = [], []
        for _ in range(repeat):
            t_cv.append(run_process([*cv_cmd, *board, "--out", str(cv_out)]))
            ours_out.unlink(missing_ok=True)
            t_us.append(run_process([*ours_cmd, "--out", str(ours_out)]))
        ours, ocv = json.loads(ours_out.read_text()), json.loads(cv_out.read_text())
    cpu_us, cpu_cv = min(c for _, c in t_us), min(c for _, c in t_cv)
    out = {
        "n": len(paths),
        "opencv": dict(ocv, wall=min(w for w, _ in t_cv), cpu=cpu_cv),
        "omnistereo": {
            "used": len(ours["views"]),
            "rms": ours["rms_px"],
            "model": ours["model"],
            "not_determined": (ours.get("not_determined") or {}).get("params", []),
            "wall": min(w for w, _ in t_us),
            "cpu": cpu_us,
            "camera": ours["camera"],
        },
        "cpu_ratio": cpu_us / cpu_cv,
        "goal": 1.0 if len(paths) >= 15 else 2.0,
    }
    if ocv["used"]:
        size = tuple(ours["size"])
        corners = [np.asarray(c, dtype=float) for c in ocv["corners"]]
        mine = {
            k: ours["camera"][k] for k in ("xi", "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2")
        }
        theirs = intrinsics(np.asarray(ocv["K"]), ocv["xi"], np.asarray(ocv["D"]))
        out["ours_on_opencv_corners"] = rms_on_corners(mine, corners, rows, cols, square, size)
        out["opencv_on_opencv_corners"] = rms_on_corners(theirs, corners, rows, cols, square, size)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=default_root(), help="folder of the real sets")
    ap.add_argument("--repeat", type=int, default=1, help="best of N timings")
    ap.add_argument("--sets", nargs="*", default=list(SETS), choices=list(SETS))
    ap.add_argument(
        "--extra",
        nargs=3,
        action="append",
        default=[],
        metavar=("DIR", "ROWSxCOLS", "SQUARE"),
        help="also a folder of *.png/*.jpg images of a ROWSxCOLS board (e.g. renders)",
    )
    args = ap.parse_args(argv)
    todo = []
    for name in args.sets:
        s = load_set(args.root, name)
        if s is None:
            print(f"{name}: not in {args.root} (skipped)")
            continue
        todo.append((name, s[0], *s[2:]))
    for d, board, square in args.extra:
        rows, cols = (int(v) for v in board.lower().split("x"))
        paths = sorted(p for p in Path(d).iterdir() if p.suffix.lower() in (".png", ".jpg"))
        todo.append((d, paths, rows, cols, float(square)))
    for name, paths, rows, cols, square in todo:
        r = compare_processes(paths, rows, cols, square, args.repeat)
        o, u = r["opencv"], r["omnistereo"]
        print(f"{name}: {r['n']} images, {rows}x{cols}")
        print(
            f"  OpenCV    : found {o['found']:2d} used {o['used']:2d}  rms {o['rms'] or 0:.4f} px"
            f"  {o['wall']:.2f} s wall, {o['cpu']:.2f} s CPU (process)"
        )
        nd = f", not determined: {', '.join(u['not_determined'])}" if u["not_determined"] else ""
        print(
            f"  omnistereo: used {u['used']:2d}          rms {u['rms']:.4f} px"
            f"  {u['wall']:.2f} s wall, {u['cpu']:.2f} s CPU (process), model {u['model']}{nd}"
        )
        line = (
            f"  CPU time ratio {r['cpu_ratio']:.2f} (goal <= {r['goal']:g}: "
            f"{'met' if r['cpu_ratio'] <= r['goal'] else 'NOT met'}; {os.cpu_count()} cores, "
            f"load {os.getloadavg()[0]:.1f})"
        )
        if "ours_on_opencv_corners" in r:
            a, b = r["ours_on_opencv_corners"], r["opencv_on_opencv_corners"]
            line += f"; on OpenCV's corners ours {a:.4f} px vs its optimum {b:.4f} ({a / b:.3f}x)"
        print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""OpenCV's own omnidirectional calibration pipeline, the peer ``omnistereo
calibration-bench`` and the calibration benchmarks run beside omnistereo's
(``bench_calibrate_peer.py`` on synthetic sets with known truth, ``bench_calibrate_real.py``
on the real sets): the classic ``findChessboardCorners``
(adaptive threshold + normalize) on the raw omni-image, ``cornerSubPix``, and
``cv2.omnidir.calibrate`` (Mei + radtan, skew fixed like ours). One body, so the two
benchmarks compare against the same peer; each states its window and stopping criteria.

Run as a script it is the peer *process* ``bench_calibrate_real.py`` times against
``omnistereo calibrate``, as a user of OpenCV would run it (imports OpenCV and numpy only):
``python calibrate/peer.py --board 6x8 --square 0.042 --out R.json IMAGES...``.
"""

from __future__ import annotations

import cv2
import numpy as np

#: classic detector flags (more accurate than the SB detector on curved boards)
DETECT_FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH + cv2.CALIB_CB_NORMALIZE_IMAGE
#: OpenCV's (count, eps) stopping pairs as its TermCriteria
EPS_COUNT = cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER
COUNT_EPS = cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS


def object_points(rows: int, cols: int, square: float) -> np.ndarray:
    """The board's corners as OpenCV's samples write them (origin at the first corner, row
    major, z = 0), (rows*cols, 3). omnistereo centres its board; the calibration is the same
    either way (measured on both real sets: rms and xi agree to 1e-13)."""
    obj = np.zeros((rows * cols, 3))
    obj[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square
    return obj


def subpix_window(corners, rows: int, cols: int) -> int:
    """The window a careful user picks: about a third of the smallest corner spacing,
    2 to 5 px (half-size, as ``cornerSubPix`` takes it)."""
    sp = np.linalg.norm(np.diff(corners.reshape(rows, cols, 2), axis=1), axis=2).min()
    return int(max(2, min(5, round(0.3 * sp))))


def detect(images, rows, cols, square, window=None, subpix=(30, 0.1)):
    """Board corners found by the classic detector and refined: (object points, image
    points), lists of (n, 1, 3) / (n, 1, 2) float64 arrays, one per image where the board was
    found. ``window``: cornerSubPix half-size in px (None: :func:`subpix_window`);
    ``subpix``: its (iterations, eps)."""
    objs, imgs, _ = _detect(images, rows, cols, square, window, subpix)
    return objs, imgs


def _detect(images, rows, cols, square, window, subpix):
    """:func:`detect` and the index of the image each detection came from."""
    obj = object_points(rows, cols, square).reshape(-1, 1, 3)
    crit = (EPS_COUNT, *subpix)
    objs, imgs, which = [], [], []
    for k, g in enumerate(images):
        ok, c = cv2.findChessboardCorners(g, (cols, rows), flags=DETECT_FLAGS)
        if not ok:
            continue
        w = subpix_window(c, rows, cols) if window is None else window
        c = cv2.cornerSubPix(g, c, (w, w), (-1, -1), crit)
        objs.append(obj)
        imgs.append(c.reshape(-1, 1, 2).astype(np.float64))
        which.append(k)
    return objs, imgs, which


def calibrate_omnidir(
    images, rows, cols, square, *, window=None, subpix=(30, 0.1), stop=(200, 1e-8), min_views=3
):
    """The whole pipeline on grey images: a dict with ``found`` (boards detected), ``used``
    (views ``cv2.omnidir.calibrate`` kept), ``rms`` (px), ``K``, ``xi``, ``D``, ``corners``
    (the used views' (n, 2) corners), ``params`` (:func:`intrinsics`) and ``poses`` (image
    index -> (rvec, tvec) of each used view, board frame of :func:`object_points`); ``used``
    0 and no model when fewer than ``min_views`` boards were found or OpenCV gave up (its
    message in ``error``). ``stop``: the calibration's (iterations, eps)."""
    objs, imgs, which = _detect(images, rows, cols, square, window, subpix)
    out = {"found": len(imgs), "used": 0, "rms": None}
    if len(imgs) < min_views:
        return out
    H, W = images[0].shape[:2]
    try:
        rms, K, xi, D, rvecs, tvecs, idx = cv2.omnidir.calibrate(
            objs, imgs, (W, H), None, None, None, cv2.omnidir.CALIB_FIX_SKEW, (COUNT_EPS, *stop)
        )
    except cv2.error as err:
        out["error"] = str(err).strip().splitlines()[-1]
        return out
    used = np.asarray(idx).ravel().astype(int)
    K, D, xi = np.asarray(K), np.asarray(D).ravel(), float(np.asarray(xi).ravel()[0])
    out.update(
        used=len(used),
        rms=float(rms),
        K=K,
        xi=xi,
        D=D,
        corners=[imgs[k].reshape(-1, 2) for k in used],
        params=intrinsics(K, xi, D),
        poses={
            which[k]: (np.asarray(rvecs[j]).ravel(), np.asarray(tvecs[j]).ravel())
            for j, k in enumerate(used)
        },
    )
    return out


def intrinsics(K, xi, D) -> dict:
    """OpenCV's (K, xi, D) as omnistereo's Mei parameter names."""
    return {
        "xi": float(xi),
        "fx": float(K[0, 0]),
        "fy": float(K[1, 1]),
        "cx": float(K[0, 2]),
        "cy": float(K[1, 2]),
        **dict(zip(("k1", "k2", "p1", "p2"), (float(x) for x in D), strict=True)),
    }


def main(argv=None) -> int:
    """The peer process: read the images (grey), the whole pipeline, a JSON of the result
    (used, rms, K, xi, D, the used views' corners)."""
    import argparse
    import json

    ap = argparse.ArgumentParser(description="OpenCV's omnidir calibration pipeline")
    ap.add_argument("images", nargs="+")
    ap.add_argument("--board", required=True, help="inner corners ROWSxCOLS")
    ap.add_argument("--square", type=float, required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    rows, cols = (int(v) for v in args.board.lower().split("x"))
    gray = [cv2.imread(p, cv2.IMREAD_GRAYSCALE) for p in args.images]
    r = calibrate_omnidir(gray, rows, cols, args.square, window=5, subpix=(30, 0.1))
    out = {"found": r["found"], "used": r["used"], "rms": r["rms"]}
    if r["used"]:
        out.update(
            K=r["K"].tolist(),
            xi=r["xi"],
            D=r["D"].tolist(),
            corners=[c.tolist() for c in r["corners"]],
        )
    with open(args.out, "w") as f:
        json.dump(out, f)
    print(f"{r['used']} views used, rms {r['rms']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Corner accuracy against the renderer's exact labels: per pixel sampler and spp, then
the detectors' time per omni-image.

1. **Samplers** (chooses ``render.scene.DEFAULT_SAMPLER``): a 600 x 600 analytic render
   of two boards facing the camera (phi = -30 and +30 deg, 1 m, 5 cm squares, 140 corners),
   for each Mitsuba sampler and spp, three seeds; cornerSubPix seeded 0.6 px off each label.
   ``mean`` = mean |detected - label| (px), ``bias`` = |mean of detected - label|, ``noise``
   = mean |detected - detected on a converged image| (1024 spp): what sampling adds to the
   detector's own error on curved squares (the floor that ``mean`` approaches).
2. **Detectors**: the example room's board (600 x 600, 16 and 64 spp), the board-plane
   detector (with a pose prior) and the prior-free scan, with OpenCV's cornerSubPix only
   and with the saddle-point refinement. Times are best-of-3 in this run.

    python benchmarks/bench_corners.py [--samplers-only | --detectors-only] [--spp 4,8,16,64]
"""

from __future__ import annotations

import argparse
import math
import time

import cv2
import numpy as np

from calibrate.corners import find_board_anywhere, find_board_on_plane
from optimize.design import design
from render.engine import render_camera, to_png8
from render.labels import corner_visibility, default_boards
from render.scene import DEFAULT_SAMPLER, SAMPLERS
from render.variants import choose_variant
from scenes.rig import parse_rig
from scenes.room import EXAMPLES, load_room
from scenes.targets import Checkerboard


def best_of(fn, k=3):
    best, out = np.inf, None
    for _ in range(k):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def subpix(img, uv, win=5):
    pts = (uv.astype(np.float32) + np.float32(0.6)).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-5)
    return cv2.cornerSubPix(img.astype(np.float32), pts, (win, win), (-1, -1), crit).reshape(-1, 2)


def two_boards(size=600):
    """One camera at (0, 0, 1) looking along +Y, two boards facing it at phi = -30, +30 deg."""
    rig = parse_rig(
        {
            "cameras": [
                {
                    "name": "cam",
                    "position": [0, 0, 1],
                    "axis": [0, 1, 0],
                    "eccentricity": 2.0,
                    "perspective_fov_deg": 60,
                    "image_size": size,
                }
            ]
        }
    )
    boards = []
    for name, phi in (("a", -30.0), ("b", 30.0)):
        p = math.radians(phi)
        d = np.array([math.sin(p), math.cos(p), 0.0])
        c = tuple(np.array([0, 0, 1.0]) + d)
        boards.append(Checkerboard(name, 7, 10, 0.05, c, tuple(-d), (0, 0, 1)))
    return rig.cameras[0], boards


def sampler_table(spps, seeds=3):
    """Corner mean/bias/noise per sampler and spp; returns {(sampler, spp): (mean, ...)}."""
    e, boards = two_boards()
    vis = corner_visibility(e, boards)
    truth = np.vstack([vis[b.name][0][vis[b.name][1]] for b in boards])

    def detect(kind, spp, seed):
        r = render_camera(e, boards, spp=spp, seed=seed, sampler=kind)
        return subpix(to_png8(r.image)[..., 0], truth), r.spp, r.seconds

    ref = np.mean([detect("multijitter", 1024, s)[0] for s in range(2)], axis=0)
    print(
        f"{len(truth)} corners; floor (1024 spp vs labels): "
        f"{np.linalg.norm(ref - truth, axis=1).mean():.4f} px"
    )
    print(f"{'sampler':<12} {'spp':>9} {'mean px':>8} {'bias px':>8} {'noise px':>9} {'s/img':>6}")
    res = {}
    for kind in SAMPLERS:
        for spp in spps:
            runs = [detect(kind, spp, s) for s in range(seeds)]
            D = np.stack([uv for uv, _, _ in runs]) - truth
            mean = float(np.linalg.norm(D, axis=2).mean())
            bias = float(np.linalg.norm(D.mean(axis=(0, 1))))
            noise = float(np.linalg.norm(D + truth - ref, axis=2).mean())
            took = runs[0][1]
            sec = float(np.median([t for _, _, t in runs]))
            res[kind, spp] = (mean, bias, noise, took, sec)
            label = f"{spp}" if took == spp else f"{spp}->{took}"
            print(f"{kind:<12} {label:>9} {mean:8.4f} {bias:8.4f} {noise:9.4f} {sec:6.2f}")
    return res


def summarize(res, spps):
    base = "independent"
    print(f"default sampler: {DEFAULT_SAMPLER}")
    for spp in spps:
        if (base, spp) not in res or (DEFAULT_SAMPLER, spp) not in res:
            continue
        n_b, n_d = res[base, spp][2], res[DEFAULT_SAMPLER, spp][2]
        # the independent spp whose noise the default sampler matches (noise ~ spp^-1/2)
        equiv = spp * (n_b / n_d) ** 2
        print(
            f"  {spp:>4} spp: sampling noise {n_d:.4f} px vs independent {n_b:.4f} px "
            f"({n_b / n_d:.2f}x less; like independent at ~{equiv:.0f} spp)"
        )


def detectors():
    rig = design(load_room(EXAMPLES / "paper-room.toml"), "search")
    (b,) = default_boards(rig)
    print(f"{'camera':<6} {'spp':>4} {'method':<26} {'ms/img':>8} {'mean px':>8} {'max px':>8}")
    for e in rig.cameras:
        truth, _ = corner_visibility(e, [b])[b.name]
        cam, T = e.camera(), e.cam2world()
        for spp in (16, 64):
            img = to_png8(render_camera(e, [b], spp=spp, seed=1).image)
            runs = {
                "plane + saddle": (find_board_on_plane, (img, cam, T, b), {}),
                "plane, cornerSubPix only": (
                    find_board_on_plane,
                    (img, cam, T, b),
                    {"saddle": False},
                ),
                "scan (no prior)": (find_board_anywhere, (img, cam, b.rows, b.cols), {}),
            }
            for name, (fn, a, kw) in runs.items():
                t, uv = best_of(lambda fn=fn, a=a, kw=kw: fn(*a, **kw))
                if uv is None:
                    print(f"{e.name:<6} {spp:>4} {name:<26} {1e3 * t:8.1f}   not found")
                    continue
                err = np.linalg.norm(uv - truth, axis=1)
                if err.mean() > 2:  # the scan does not know the board's 180-degree turn
                    err = np.linalg.norm(uv[::-1] - truth, axis=1)
                print(
                    f"{e.name:<6} {spp:>4} {name:<26} {1e3 * t:8.1f} {err.mean():8.4f} "
                    f"{err.max():8.4f}"
                )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samplers-only", action="store_true")
    ap.add_argument("--detectors-only", action="store_true")
    ap.add_argument("--spp", default="4,8,16,64", help="comma-separated spp values")
    args = ap.parse_args()
    choose_variant(None, "analytic")
    if not args.detectors_only:
        spps = [int(x) for x in args.spp.split(",")]
        summarize(sampler_table(spps), spps)
    if not args.samplers_only:
        detectors()


if __name__ == "__main__":
    main()

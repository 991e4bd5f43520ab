"""Corner detection: time per omni-image and accuracy against the renderer's exact labels.

Renders the example room's board (600 x 600, 16 and 64 spp) and times the board-plane
detector (with a pose prior) and the prior-free scan, both with OpenCV's cornerSubPix only
and with the saddle-point refinement. Times are best-of-3 in this run.

    python benchmarks/bench_corners.py
"""

from __future__ import annotations

import time

import numpy as np

from calibrate.corners import find_board_anywhere, find_board_on_plane
from optimize.design import design
from render.engine import render_camera, to_png8
from render.labels import corner_visibility, default_boards
from render.variants import choose_variant
from scenes.room import EXAMPLES, load_room


def best_of(fn, k=3):
    best, out = np.inf, None
    for _ in range(k):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def main():
    choose_variant(None, "analytic")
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


if __name__ == "__main__":
    main()

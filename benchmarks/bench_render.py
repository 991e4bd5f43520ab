"""Render throughput: 600x600 omni-images at 16 and 64 spp, both modes, each usable variant.

For each (variant, mode, spp): the first frame (scene load + JIT compile + render) and the
sustained rate (the same loaded scene re-rendered with new seeds, as a dataset run does), and
the process's peak resident memory. Times are measured in this run on this machine.

    python benchmarks/bench_render.py [--size 600] [--frames 5]
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path

import numpy as np


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=600)
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--scalar", action="store_true", help="also time scalar_rgb (mesh mode)")
    args = ap.parse_args()

    import mitsuba as mi

    from render.labels import default_boards
    from render.omni_sensor import register
    from render.variants import available_variants
    from scenes import mitsuba as scn
    from scenes.rig import parse_rig

    rig = parse_rig(
        {
            "cameras": [
                {
                    "name": n,
                    "position": [x, -0.5, 2.5],
                    "axis": [-x / 20, 1, 0],
                    "eccentricity": 2.0065,
                    "perspective_fov_deg": 60,
                    "image_size": args.size,
                }
                for n, x in (("left", -3.765), ("right", 3.765))
            ]
        }
    )
    boards = default_boards(rig)
    entry = rig.cameras[0]
    cam, T = entry.camera(), entry.cam2world()
    variants = [v for v in available_variants() if v != "scalar_rgb" or args.scalar]
    print(f"{'variant':<12} {'mode':<9} {'spp':>4} {'first [s]':>10} {'sustained [img/s]':>18}")
    rows = []
    for variant in variants:
        mi.set_variant(variant)
        for mode in ("analytic", "mesh"):
            if mode == "analytic" and variant == "scalar_rgb":
                continue
            for spp in (16, 64):
                shapes = {}
                for b in boards:
                    shapes.update(scn.board_shapes(b))
                with tempfile.TemporaryDirectory() as tmp:
                    if mode == "mesh":
                        ply = scn.write_mirror_ply(cam, Path(tmp) / "m.ply")
                        shapes["mirror"] = scn.mirror_shape(T, ply)
                        sensor, depth = scn.pinhole_sensor(cam, T, spp, 0), 2
                    else:
                        register()
                        sensor, depth = scn.analytic_sensor(cam, T, spp, 0), 1
                    t0 = time.perf_counter()
                    scene = mi.load_dict(scn.scene_dict(sensor, shapes, depth))
                    np.array(mi.render(scene, spp=spp, seed=0))
                    first = time.perf_counter() - t0
                    t0 = time.perf_counter()
                    for k in range(args.frames):
                        np.array(mi.render(scene, spp=spp, seed=k + 1))
                    rate = args.frames / (time.perf_counter() - t0)
                rows.append((variant, mode, spp, first, rate))
                print(f"{variant:<12} {mode:<9} {spp:>4} {first:>10.2f} {rate:>18.2f}")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak resident memory: {peak:.0f} MiB")
    if rows:
        a16 = [r for r in rows if r[1] == "analytic" and r[2] == 16]
        m16 = [r for r in rows if r[1] == "mesh" and r[2] == 16 and r[0] == rows[0][0]]
        if a16 and m16:
            print(
                f"analytic / mesh sustained speed at 16 spp ({rows[0][0]}): "
                f"{a16[0][4] / m16[0][4]:.2f}x"
            )


if __name__ == "__main__":
    main()

"""Render throughput of exactly what ``omnistereo render`` does, per mode, cold and warm.

* **cold**: the whole ``omnistereo render RIG --out DIR`` process (imports, variant check,
  scene build, JIT compile, both cameras, PNG + labels written atomically), best of
  ``--cold`` runs;
* **first**: the first :func:`render.engine.render_camera` call in a process that has
  imported everything (scene build + kernel compile + render);
* **warm, same pose** / **warm, new pose**: further ``render_camera`` calls (scene dict,
  ``mi.load_dict``, render, read-back: what ``render`` does per camera, mesh mode in its
  camera-centred frame) with new seeds, for the same camera or a new random pose each time
  (a dataset of random rigs: with opaque sensor parameters the kernel is reused);
* **re-render**: ``mi.render`` of an already loaded scene (the floor under the rest).

Ratios are printed against numbers measured in this run on this machine.

    python benchmarks/bench_render.py [--size 600] [--spp N] [--frames 5] [--cold 2] [--scalar]
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def paper_rig(size: int, x: float = 3.765, yaw: float = 0.0):
    from scenes.rig import parse_rig

    return parse_rig(
        {
            "cameras": [
                {
                    "name": n,
                    "position": [s * x, -0.5, 2.5],
                    "axis": [np.sin(s * yaw) - s * x / 20, np.cos(yaw), 0.0],
                    "eccentricity": 2.0065,
                    "perspective_fov_deg": 60,
                    "image_size": size,
                }
                for n, s in (("left", -1), ("right", 1))
            ]
        }
    )


def cold_runs(mode: str, size: int, spp: int, runs: int) -> float:
    from scenes.rig import save_rig

    best = np.inf
    with tempfile.TemporaryDirectory() as tmp:
        rp = Path(tmp) / "rig.json"
        save_rig(paper_rig(size), rp)
        code = "import sys; from omnistereo.cli import main; sys.exit(main(sys.argv[1:]))"
        cmd = [sys.executable, "-c", code]
        for k in range(runs):
            argv = ["render", str(rp), "--out", str(Path(tmp) / f"o{k}"), "--spp", str(spp)]
            t0 = time.perf_counter()
            subprocess.run(
                [*cmd, *argv, "--mode", mode],
                check=True,
                capture_output=True,
                cwd=ROOT,
                env=dict(os.environ, PYTHONPATH=str(ROOT)),
            )
            best = min(best, time.perf_counter() - t0)
    return best


def mirror_setup(cam) -> tuple[float, float, float]:
    """Seconds to get the mirror into Mitsuba: trimesh + PLY file + ``ply`` loader (how it
    was done before), numpy buffers straight into ``mi.Mesh``, and a cache hit."""
    import mitsuba as mi

    from render import scene as scn

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        ply = scn.write_mirror_ply(cam, Path(tmp) / "m.ply")
        mi.load_dict({"type": "ply", "filename": str(ply), "face_normals": False})
        old = time.perf_counter() - t0
    scn._cached_mirror.cache_clear()
    t0 = time.perf_counter()
    scn.mirror_mesh(cam, 1.0, 1.0 / cam.rim_radius)
    new = time.perf_counter() - t0
    t0 = time.perf_counter()
    scn.mirror_mesh(cam, 1.0, 1.0 / cam.rim_radius)
    hit = time.perf_counter() - t0
    return old, new, hit


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=600)
    ap.add_argument("--spp", type=int, default=None, help="default: the render command's")
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--cold", type=int, default=2, help="whole-process runs per mode")
    ap.add_argument("--scalar", action="store_true", help="also time mesh mode in scalar_rgb")
    args = ap.parse_args()

    import mitsuba as mi

    from omnistereo.cli import build_parser
    from render.engine import camera_scene_dict, render_camera
    from render.labels import default_boards
    from render.variants import choose_variant

    spp = args.spp or build_parser().parse_args(["render", "r", "--out", "o"]).spp
    variant = choose_variant(None, "analytic")
    rig = paper_rig(args.size)
    boards = default_boards(rig)
    entry = rig.cameras[0]
    rng = np.random.default_rng(0)
    print(f"{variant}, {args.size} x {args.size} px, {spp} spp, {args.frames} frames")
    hdr = (
        f"{'mode':<9} {'cold [s]':>9} {'first [s]':>10} {'warm [s]':>9} "
        f"{'new pose [s]':>13} {'re-render [s]':>14}"
    )
    print(hdr)
    res = {}
    for mode in ("analytic", "mesh"):
        cold = cold_runs(mode, args.size, spp, args.cold) if args.cold else float("nan")
        t0 = time.perf_counter()
        render_camera(entry, boards, mode=mode, spp=spp, seed=0)
        first = time.perf_counter() - t0
        t0 = time.perf_counter()
        for k in range(args.frames):
            render_camera(entry, boards, mode=mode, spp=spp, seed=k + 1)
        warm = (time.perf_counter() - t0) / args.frames
        t0 = time.perf_counter()
        for k in range(args.frames):
            r = paper_rig(args.size, x=rng.uniform(2, 5), yaw=rng.uniform(-0.2, 0.2))
            render_camera(r.cameras[0], boards, mode=mode, spp=spp, seed=k + 1)
        new_pose = (time.perf_counter() - t0) / args.frames
        scene = mi.load_dict(camera_scene_dict(entry, boards, mode=mode, spp=spp))
        np.array(mi.render(scene, spp=spp, seed=0))
        t0 = time.perf_counter()
        for k in range(args.frames):
            np.array(mi.render(scene, spp=spp, seed=k + 1))
        rerender = (time.perf_counter() - t0) / args.frames
        res[mode] = (cold, first, warm, new_pose, rerender)
        print(f"{mode:<9} {cold:9.2f} {first:10.2f} {warm:9.3f} {new_pose:13.3f} {rerender:14.3f}")
    old, new, hit = mirror_setup(entry.camera())
    print(
        f"mirror mesh setup: trimesh + PLY {old:.3f} s, numpy -> mi.Mesh {new:.3f} s "
        f"({old / new:.0f}x faster), cached {1e3 * hit:.2f} ms"
    )
    if args.scalar:
        mi.set_variant("scalar_rgb")
        t0 = time.perf_counter()
        render_camera(entry, boards, mode="mesh", spp=spp, seed=0)
        sc = time.perf_counter() - t0
        print(f"scalar_rgb mesh: {sc:.2f} s per image ({sc / res['mesh'][2]:.1f}x {variant})")
        mi.set_variant(variant)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak resident memory: {peak:.0f} MiB")
    a, m = res["analytic"], res["mesh"]
    print(f"images/s warm: analytic {1 / a[2]:.2f}, mesh {1 / m[2]:.2f}")
    print(f"mesh / analytic time, warm: {m[2] / a[2]:.2f}x; cold process: {m[0] / a[0]:.2f}x")
    for mode, (_cold, first, warm, new_pose, rerender) in res.items():
        print(
            f"{mode}: new pose / same pose {new_pose / warm:.2f}x, "
            f"render_camera / re-render {warm / rerender:.2f}x, first / warm {first / warm:.1f}x"
        )


if __name__ == "__main__":
    main()

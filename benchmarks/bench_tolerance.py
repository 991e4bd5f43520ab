"""Tolerance analysis timings, as ratios measured in one run on this machine.

* **sensor**: warm ``render_camera`` per frame of the misassembled camera (the issue's: pinhole
  2 mm off the focus across the axis, 1 deg tilt) through the exact non-central sensor
  (``render.noncentral_sensor``), through mesh mode (pinhole + mirror mesh), against the
  ideal camera's analytic sensor; and new assembly errors each frame (opaque parameters: the
  kernel is reused);
* **forward model**: ``BuiltCamera.project`` (the Newton reflection-point solve) against
  ``OmniCamera.project`` (closed form), per point;
* **budget**: the first-order budget of the paper room's designed rig (16 tolerances x 2
  cameras, two triangulations each) at the command's default step, the Monte Carlo per
  trial, and the report's curves (3D error against each tolerance) and figures.

    python benchmarks/bench_tolerance.py [--size 600] [--spp 16] [--frames 5] [--step 0.25]
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def rig(size: int, assembly=None):
    from scenes.rig import parse_rig

    cams = [
        {"name": n, "position": [s * 3.765, -0.5, 2.5], "axis": [-s * 0.163, 0.987, 0.0],
         "eccentricity": 2.0065, "perspective_fov_deg": 60.0, "image_size": size}
        for n, s in (("left", -1), ("right", 1))
    ]  # fmt: skip
    if assembly is not None:
        cams[0]["assembly"] = assembly
    return parse_rig({"cameras": cams})


def interleaved(cases: dict, boards, spp: int, frames: int) -> dict:
    """Median seconds per frame of each case, the cases' frames interleaved (a shared machine's
    load then weighs on all of them alike). ``cases``: name -> (mode, [entry per frame])."""
    from render.engine import render_camera

    for mode, entries in cases.values():
        render_camera(entries[0], boards, mode=mode, spp=spp, seed=0)  # compile
    times: dict = {k: [] for k in cases}
    for k in range(frames):
        for name, (mode, entries) in cases.items():
            t0 = time.perf_counter()
            render_camera(entries[k % len(entries)], boards, mode=mode, spp=spp, seed=k + 1)
            times[name].append(time.perf_counter() - t0)
    return {k: float(np.median(v)) for k, v in times.items()}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=600)
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--step", type=float, default=0.25)
    args = ap.parse_args()

    import mitsuba as mi

    from render.labels import default_boards
    from render.variants import choose_variant

    variant = choose_variant(None, "analytic")
    mi.set_variant(variant)
    bad = {"pinhole_offset_mm": [2.0, 0.0, 0.0], "camera_tilt_deg": [1.0, 0.0]}
    ideal, built = rig(args.size), rig(args.size, bad)
    boards = default_boards(ideal)
    rng = np.random.default_rng(0)
    others = [
        rig(args.size, {"pinhole_offset_mm": rng.uniform(-2, 2, 3).tolist(),
                        "mirror_tilt_deg": rng.uniform(-1, 1, 2).tolist()}).cameras[0]
        for _ in range(args.frames)
    ]  # fmt: skip
    print(f"{variant}, {args.size} x {args.size} px, {args.spp} spp, {args.frames} frames")
    t = interleaved(
        {
            "ideal": ("analytic", [ideal.cameras[0]]),
            "built": ("analytic", [built.cameras[0]]),
            "new": ("analytic", others),
            "mesh": ("mesh", [built.cameras[0]]),
        },
        boards,
        args.spp,
        args.frames,
    )
    t_a, t_n, t_new, t_m = t["ideal"], t["built"], t["new"], t["mesh"]
    print("median s/frame, interleaved; ratio to the ideal camera's analytic sensor")
    print(f"analytic sensor, ideal camera      {t_a:8.3f} s/frame  1.00")
    print(f"non-central sensor, built camera   {t_n:8.3f} s/frame  {t_n / t_a:.2f}")
    print(f"  ... new assembly errors per frame {t_new:8.3f} s/frame  {t_new / t_a:.2f}")
    print(f"mesh mode, built camera            {t_m:8.3f} s/frame  {t_m / t_a:.2f}")

    from scenes.camera import AssemblyErrors, BuiltCamera, OmniCamera

    cam = OmniCamera.from_fov(2.0065, 60.0, args.size)
    b = BuiltCamera(cam, AssemblyErrors(**{k: tuple(v) for k, v in bad.items()}))
    o, r, ok = b.unproject(rng.uniform(0, args.size - 1, (200_000, 2)))
    P = o[ok] + rng.uniform(0.5, 10, ok.sum())[:, None] * r[ok]
    t0 = time.perf_counter()
    cam.project(P)
    tc = time.perf_counter() - t0
    t0 = time.perf_counter()
    b.project(P)
    tb = time.perf_counter() - t0
    n = len(P)
    print(f"OmniCamera.project   {1e9 * tc / n:8.1f} ns/point  1.00")
    print(f"BuiltCamera.project  {1e9 * tb / n:8.1f} ns/point  {tb / tc:.1f}")

    budget(args.step)


def budget(step: float) -> None:
    """The first-order budget, the Monte Carlo and the report's parts (curves, figures) of
    the paper room's designed rig, timed in one run."""
    import tempfile
    from pathlib import Path

    from omnistereo.tolerance import page as tp
    from optimize import tolerance as tl
    from optimize.design import design
    from scenes.room import EXAMPLES, load_room

    room = load_room(EXAMPLES / "paper-room.toml")
    r = design(room, "bisection")
    Pm = room.measurement.samples(step)
    spec = tl.load_spec(EXAMPLES / "tolerances.toml")
    st = tl.Study(r, Pm)
    t0 = time.perf_counter()
    fo = tl.first_order(r, Pm, spec, 0.01, study=st)
    t_fo = time.perf_counter() - t0
    t0 = time.perf_counter()
    mc = tl.monte_carlo(r, Pm, spec, 10, 0, study=st)
    t_mc = (time.perf_counter() - t0) / 10
    print(
        f"first-order budget, paper room, step {step} m ({fo['points']} points): "
        f"{t_fo:.2f} s; Monte Carlo {t_mc:.3f} s/trial (forward model) "
        f"= {t_mc / t_fo:.2f} of the budget"
    )
    t0 = time.perf_counter()
    curves = tl.curves(st, spec, tl.per_key(fo), 0)
    t_cu = time.perf_counter() - t0
    rep = {"first_order": fo, "monte_carlo": mc, "curves": curves, "region": {"step_m": step}}
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        tp.write_figures(rep, st, spec, Path(d))
        t_fig = time.perf_counter() - t0
    print(
        f"report.html: curves {t_cu:.2f} s = {t_cu / t_fo:.2f} of the budget; error maps and "
        f"curves figures {t_fig:.2f} s = {t_fig / t_fo:.2f} of the budget"
    )


if __name__ == "__main__":
    main()

"""Time of ``omnistereo preview`` on the paper room (goal: <= 15 s on the 2-core machine).

* **cold**: the whole ``omnistereo preview scenes/examples/paper-room.toml --out DIR`` process
  (imports, the bisection design, E maps, coverage, the methods compared, two Mitsuba renders
  and panoramas, figures, plotly page, atomic directory), best of ``--runs``;
* **no renders**: the same with ``--no-render`` (what the Mitsuba part costs);
* **stages**: one in-process run, stage by stage (after the imports), so the share of each
  is visible; printed as fractions of the in-process total.

Ratios are against numbers measured in this run on this machine; the goal is a wall time.

    python benchmarks/bench_preview.py [--runs 2] [--spp 16]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ROOM = ROOT / "scenes" / "examples" / "paper-room.toml"
GOAL_S = 15.0


def cold(extra: list[str], runs: int) -> float:
    exe = Path(sys.executable).parent / "omnistereo"
    best = float("inf")
    for _ in range(runs):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            subprocess.run(
                [str(exe), "preview", str(ROOM), "--out", f"{tmp}/P", *extra],
                check=True,
                capture_output=True,
            )
            best = min(best, time.perf_counter() - t0)
    return best


def stages(spp: int) -> dict:
    from omnistereo import preview as pv

    T = {}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        t = time.perf_counter()
        scene, designed = pv.load_scene(ROOM)
        T["design (bisection)"] = time.perf_counter() - t
        t = time.perf_counter()
        slices = pv.e_slices(scene)
        vol = pv.volume_stats(scene)
        T["E maps + coverage (numbers)"] = time.perf_counter() - t
        t = time.perf_counter()
        pv.fig_plan(scene, scene.props, None, out / "plan.png")
        pv.fig_elevation(scene, scene.props, vol["by_height"], None, out / "elev.png")
        pv.fig_emaps(slices, out / "emaps.png")
        pv.fig_coverage(slices, out / "coverage.png")
        T["matplotlib figures"] = time.perf_counter() - t
        t = time.perf_counter()
        rows = pv.compare_methods(scene.room, False, designed)
        pv.fig_methods(scene, rows, out / "methods.png")
        T["methods (analytic, search) + figure"] = time.perf_counter() - t
        t = time.perf_counter()
        pv.render_views(scene, scene.props, out, spp, 0)
        T["renders + panoramas"] = time.perf_counter() - t
        t = time.perf_counter()
        pv.plotly_div(pv.figure_emaps(slices), "a", True)
        pv.plotly_div(pv.figure_3d(scene, scene.props, vol.get("worst_point_m")), "b", False)
        T["plotly fragments"] = time.perf_counter() - t
    return T


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--spp", type=int, default=16)
    a = ap.parse_args()
    full = cold(["--spp", str(a.spp)], a.runs)
    bare = cold(["--no-render"], a.runs)
    print(f"preview of the paper room, whole process (best of {a.runs}):")
    print(f"  with renders    {full:6.2f} s   ({full / GOAL_S:.2f} of the {GOAL_S:g} s goal)")
    print(f"  --no-render     {bare:6.2f} s   ({bare / full:.2f} of the full run)")
    T = stages(a.spp)
    tot = sum(T.values())
    print(f"in-process stages (after imports), total {tot:.2f} s:")
    for k, v in T.items():
        print(f"  {k:38s} {v:6.2f} s  {v / tot:5.2f}")


if __name__ == "__main__":
    main()

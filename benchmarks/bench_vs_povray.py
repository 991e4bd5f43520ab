"""omnistereo against POV-Ray's exact quadric mirror: time and corner accuracy, same scene.

POV-Ray (Debian's ``povray``) ray-traces the hyperboloid as an exact ``quadric`` (clipped
to the rim) seen by the pinhole at the outer focus: an independent renderer of the same
physical camera. Scene ``two-boards`` (default): one 600 x 600 camera and two boards facing
it at phi = -30 / +30 deg (bench_corners' low-floor scene, 140 corners); ``paper``: the paper
room's rig (two cameras) and its default board. Boards are self-lit (POV-Ray ``emission``;
no lights), output linear (gamma 1). For each renderer and sample count:

* **process** (best of ``REPEAT``): wall time of the whole job that writes every camera's
  image: one ``povray`` process per camera (parse + trace + PNG), or one
  ``omnistereo render`` process (all cameras, labels);
* **per frame**: POV-Ray's own trace time per image (best of ``REPEAT``); ours, the median
  warm ``render_camera`` call;
* **corner error**: cornerSubPix seeded 0.6 px off each label, mean |detected - label| over
  every camera's corners (px) - the same measurement as ``bench_corners.py``.

POV-Ray samples with its non-adaptive supersampling (``+AM1 +A0.0 +R n``: n x n jittered
sub-samples, i.e. n^2 spp). Runs only when ``povray`` is on PATH; installs nothing.

    python benchmarks/bench_vs_povray.py [--size 600] [--spp 4,9,16] [--scene two-boards|paper]
"""

from __future__ import annotations

import argparse
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: each process is timed this many times, the best kept (the machine is shared)
REPEAT = 2
sys.path.insert(0, str(ROOT))

from benchmarks.bench_corners import subpix  # noqa: E402
from benchmarks.bench_render import paper_rig  # noqa: E402


def pov_vec(v) -> str:
    return "<" + ", ".join(f"{float(x):.12g}" for x in v) + ">"


def pov_scene(entry, boards, dark: float, light: float) -> str:
    """POV-Ray scene of one camera, in its camera frame scaled so the rim radius is 1."""
    cam = entry.camera()
    T = entry.cam2world()
    R, O = T[:3, :3], T[:3, 3]
    s = 1.0 / cam.rim_radius
    a, b, c = cam.a * s, cam.b * s, cam.c * s
    t = math.tan(cam.tau_max)
    # (z - c)^2 / a^2 - (x^2 + y^2) / b^2 - 1 = 0, the sheet nearer the viewpoint (z < c)
    A, B, C = -1 / b**2, -1 / b**2, 1 / a**2
    I_, J = -2 * c / a**2, c**2 / a**2 - 1
    z_rim = (
        float(cam.mirror_point(np.array([[math.sin(cam.phi_max), 0, math.cos(cam.phi_max)]]))[0, 2])
        * s
    )
    out = [
        "global_settings { assumed_gamma 1.0 max_trace_level 4 ambient_light 0 }",
        "background { color rgb 0 }",
        # the pinhole at the outer focus looking at the mirror; image right = +x_c, down = +y_c
        f"camera {{ perspective location {pov_vec([0, 0, 2 * c])} direction <0, 0, -1> "
        f"right <{2 * t:.15g}, 0, 0> up <0, {-2 * t:.15g}, 0> }}",
        f"quadric {{ <{A:.15g}, {B:.15g}, {C:.15g}>, <0, 0, 0>, <0, 0, {I_:.15g}>, {J:.15g}",
        f"  clipped_by {{ cylinder {{ <0, 0, {z_rim - 1.0:.12g}>, <0, 0, {c:.12g}>, 1.0001 }} }}",
        "  texture { pigment { color rgb 0 } finish { reflection { 1.0 } ambient 0 diffuse 0 "
        "specular 0 } } }",
    ]
    for bd in boards:
        right, up, n = bd.frame()
        center = (np.asarray(bd.center, dtype=float) - O) @ R * s
        rc, uc, nc = right @ R, up @ R, n @ R
        hw, hh = bd.pattern_half_size
        bw, bh = bd.board_half_size
        sq = bd.square
        # POV-Ray's checker has unit cells: cell edges must fall on the inner corners
        ox = ((bd.cols - 1) / 2.0) % 1.0
        oy = ((bd.rows - 1) / 2.0) % 1.0
        M = ", ".join(f"{float(x):.12g}" for x in np.concatenate([rc * s, uc * s, nc * s, center]))

        def poly(hx, hy, z):
            return (
                f"polygon {{ 5, <{-hx}, {-hy}, {z}>, <{hx}, {-hy}, {z}>, <{hx}, {hy}, {z}>, "
                f"<{-hx}, {hy}, {z}>, <{-hx}, {-hy}, {z}>"
            )

        glow = "finish { emission 1 ambient 0 diffuse 0 specular 0 }"
        out.append(
            f"union {{ {poly(hw, hh, 0)} texture {{ pigment {{ checker color rgb {dark} "
            f"color rgb {light} translate <{ox}, {oy}, 0.5> scale {sq} }} {glow} }} }}"
            f" {poly(bw, bh, -1e-3 * sq)} texture {{ pigment {{ color rgb {light} }} {glow} }} }}"
            f" matrix <{M}> }}"
        )
    return "\n".join(out) + "\n"


def run_povray(scene: str, size: int, aa: int, tmp: Path, name: str):
    src = tmp / f"{name}.pov"
    png = tmp / f"{name}.png"
    src.write_text(scene)
    args = [
        "povray",
        f"+I{src}",
        f"+O{png}",
        f"+W{size}",
        f"+H{size}",
        "-D",
        "+FN8",
        "File_Gamma=1.0",
        "Display_Gamma=1.0",
        "-V",
    ]
    args += ["+A0.0", "+AM1", f"+R{aa}", "+J0.5"] if aa > 1 else ["-A"]
    wall = trace = np.inf
    for _ in range(REPEAT):
        t0 = time.perf_counter()
        r = subprocess.run(args, capture_output=True, text=True, cwd=tmp)
        w = time.perf_counter() - t0
        if r.returncode != 0:
            raise RuntimeError(r.stderr[-2000:])
        m = re.search(r"Trace Time:.*?\(([\d.]+) seconds\)", r.stderr + r.stdout)
        wall, trace = min(wall, w), min(trace, float(m.group(1)) if m else w)
    img = cv2.imread(str(png), cv2.IMREAD_GRAYSCALE)
    return img, wall, trace


def corner_error(img, truths) -> float:
    errs = [np.linalg.norm(subpix(img, t) - t, axis=1) for t in truths]
    return float(np.concatenate(errs).mean())


def targets_toml(boards) -> str:
    out = []
    for b in boards:
        out.append(
            f'[[board]]\nname = "{b.name}"\nrows = {b.rows}\ncols = {b.cols}\n'
            f"square = {b.square!r}\ncenter = {list(map(float, b.center))}\n"
            f"normal = {list(map(float, b.normal))}\nup = {list(map(float, b.up))}\n"
        )
    return "\n".join(out)


def scene(name: str, size: int):
    """(rig, boards): ``two-boards`` (one camera, two boards facing it at +-30 deg, the
    low-floor scene of bench_corners) or ``paper`` (the paper room's rig, its default board)."""
    from render.labels import default_boards
    from scenes.rig import parse_rig

    if name == "paper":
        rig = paper_rig(size)
        return rig, default_boards(rig)
    from benchmarks.bench_corners import two_boards

    e, boards = two_boards(size)
    return parse_rig({"cameras": [e.model_dump(mode="json")]}), boards


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=600)
    ap.add_argument("--spp", default="4,9,16", help="sample counts (POV-Ray: squares)")
    ap.add_argument("--scene", choices=["two-boards", "paper"], default="two-boards")
    args = ap.parse_args()
    if shutil.which("povray") is None:
        print("povray is not on PATH (Debian: apt-get install povray): nothing to compare")
        return
    from render import scene as scn
    from render.engine import render_camera, rim_mask
    from render.labels import corner_visibility
    from render.variants import choose_variant
    from scenes.rig import save_rig

    variant = choose_variant(None, "analytic")
    rig, boards = scene(args.scene, args.size)
    truths = {}
    for e in rig.cameras:
        vis = corner_visibility(e, boards)
        truths[e.name] = np.vstack([uv[v] for uv, v in vis.values()])
    inside = rim_mask(args.size)
    spps = [int(x) for x in args.spp.split(",")]
    n = len(rig.cameras)
    print(
        f"{variant}; POV-Ray {povray_version()}; scene {args.scene}: {n} camera(s), "
        f"{args.size} x {args.size} px, {sum(len(t) for t in truths.values())} corners"
    )
    print(
        f"{'renderer':<20} {'spp':>4} {'process [s]':>12} {'per frame [s]':>14} {'corner px':>10}"
    )
    rows = {}
    code = "import sys; from omnistereo.cli import main; sys.exit(main(sys.argv[1:]))"
    with tempfile.TemporaryDirectory() as tmpd:
        tmp = Path(tmpd)
        rp, tp = tmp / "rig.json", tmp / "targets.toml"
        save_rig(rig, rp)
        tp.write_text(targets_toml(boards))
        for spp in spps:
            aa = max(1, round(math.sqrt(spp)))
            wall = trace = 0.0
            err = []
            for e in rig.cameras:
                img, w, t = run_povray(
                    pov_scene(e, boards, scn.DARK, scn.LIGHT), args.size, aa, tmp, e.name
                )
                img = np.where(inside, img, 0).astype(np.uint8)
                wall, trace = wall + w, trace + t
                err.append(corner_error(img, [truths[e.name]]))
            rows["POV-Ray", aa * aa] = (wall, trace / n, float(np.mean(err)))
        for mode in ("analytic", "mesh"):
            render_camera(rig.cameras[0], boards, mode=mode, spp=1, seed=0)  # warm the JIT
            for spp in spps:
                out = tmp / f"o-{mode}-{spp}"
                argv = ["render", str(rp), "--out", str(out), "--spp", str(spp), "--mode", mode]
                wall = np.inf
                for _ in range(REPEAT):
                    t0 = time.perf_counter()
                    subprocess.run(
                        [sys.executable, "-c", code, *argv, "--targets", str(tp)],
                        check=True,
                        capture_output=True,
                        env=dict(os.environ, PYTHONPATH=str(ROOT)),
                    )
                    wall = min(wall, time.perf_counter() - t0)
                err = [
                    corner_error(
                        cv2.imread(str(out / f"{e.name}.png"), cv2.IMREAD_GRAYSCALE),
                        [truths[e.name]],
                    )
                    for e in rig.cameras
                ]
                per = np.median(
                    [
                        render_camera(e, boards, mode=mode, spp=spp, seed=k).seconds
                        for k, e in enumerate(rig.cameras * 2)
                    ]
                )
                rows[mode, spp] = (wall, float(per), float(np.mean(err)))
    for (who, spp), (wall, per, err) in sorted(rows.items(), key=lambda kv: kv[0][0] != "POV-Ray"):
        label = who if who == "POV-Ray" else f"omnistereo {who}"
        print(f"{label:<20} {spp:>4} {wall:12.2f} {per:14.3f} {err:10.4f}")
    pov = {k[1]: v for k, v in rows.items() if k[0] == "POV-Ray"}
    best = max(pov)
    pw, pp, pe = pov[best]
    print(f"against POV-Ray at {best} spp (corner error {pe:.4f} px), time ratios:")
    for mode in ("analytic", "mesh"):
        same = rows.get((mode, best))
        if same is not None:
            print(
                f"  {mode:<8} at {best} spp: process {same[0] / pw:.2f}x, per frame "
                f"{same[1] / pp:.2f}x, corner error {same[2] / pe:.2f}x"
            )
        ok = [(spp, v) for (m, spp), v in rows.items() if m == mode and v[2] <= pe]
        if ok:
            spp, (w, f, e) = min(ok)
            print(
                f"  {mode:<8} equal or better accuracy from {spp} spp ({e:.4f} px): "
                f"process {w / pw:.2f}x, per frame {f / pp:.2f}x"
            )
        else:
            print(f"  {mode:<8} never reaches POV-Ray's accuracy at these spp")


def povray_version() -> str:
    r = subprocess.run(["povray", "--version"], capture_output=True, text=True)
    m = re.search(r"POV-Ray (\S+)", r.stdout + r.stderr)
    return m.group(1) if m else "?"


if __name__ == "__main__":
    main()

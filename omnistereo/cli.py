"""The ``omnistereo`` command line: thin commands that parse, validate and call one function.

Exit status: 0 success, 2 bad input (one line on stderr, no traceback), 1 internal error.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import logging
import math
import os
import sys
import warnings
from pathlib import Path

from rich.console import Console
from rich.table import Table

from scenes.errors import InputError
from scenes.outputs import OutputFault, check_output, os_error, write_json_atomic

#: modules that add commands: each has ``add_parsers(subparsers)`` (keeps this file thin)
PLUGINS = ("omnistereo.dataset_cli", "omnistereo.preview_cli", "omnistereo.camera_cli")

# wide enough for the rig table when piped (rich falls back to 80 columns)
out = Console(width=None if sys.stdout.isatty() else 120)


class _Parser(argparse.ArgumentParser):
    """argparse that reports bad usage as one line (exit 2) instead of usage + message."""

    def error(self, message):
        raise InputError(f"{self.prog}: {message}")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="omnistereo",
        description="Design, render and measure two-omni-camera stereo rigs (Shih & Tsai).",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    d = sub.add_parser("design", help="optimize camera poses and mirrors for a room")
    d.add_argument("room", type=Path, help="room spec (TOML)")
    d.add_argument("--method", choices=["bisection", "analytic", "search"], default="bisection")
    d.add_argument(
        "--criterion",
        choices=["E", "det", "trace", "maxeig", "maxdiag"],
        default="E",
        help="search criterion: E (Theorem 2) or a covariance measure",
    )
    d.add_argument(
        "--symmetric",
        action="store_true",
        help="search: only pairs mirrored about the measurement region's middle",
    )
    d.add_argument("--no-prune", action="store_true", help="search: evaluate every pair fully")
    d.add_argument("--out", type=Path, help="write the rig JSON here")
    d.add_argument("--preview", type=Path, help="also write the design's preview page (DIR)")
    d.add_argument("--sensor-mm", type=float, help="with --preview: sensor width for the lens")
    d.set_defaults(func=cmd_design)

    r = sub.add_parser("render", help="render a rig's omni-images with exact corner labels")
    r.add_argument("rig", type=Path, help="rig JSON (from design --out)")
    r.add_argument("--out", type=Path, required=True, help="output directory")
    r.add_argument("--targets", type=Path, help="boards (TOML); default: one board both see")
    r.add_argument(
        "--spp",
        type=int,
        default=8,
        help="samples per pixel (1..4096; default 8: multijitter's corner noise there equals "
        "independent sampling's at 64, see benchmarks/bench_corners.py)",
    )
    r.add_argument(
        "--sampler",
        choices=["independent", "multijitter", "stratified", "ldsampler", "orthogonal"],
        help="pixel sampler (default multijitter; some round --spp up, labels say to what)",
    )
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--mode", choices=["analytic", "mesh"], default="analytic")
    r.add_argument("--variant", choices=["cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb"])
    r.add_argument("--exr", action="store_true", help="also write float RGB EXR")
    r.add_argument("--aov", action="store_true", help="also write depth/position EXR")
    r.add_argument("--room", type=Path, help="room TOML: add its walls around the scene")
    r.set_defaults(func=cmd_render)

    m = sub.add_parser("simulate", help="Monte Carlo check of the error model (Tables I, II)")
    m.add_argument("rig", type=Path, nargs="?", help="rig JSON (with --room for the points)")
    m.add_argument("--room", type=Path, help="room TOML: its measurement samples are the points")
    m.add_argument("--step", type=float, help="measurement sample spacing, metres")
    m.add_argument("--table1", action="store_true", help="the paper's Table I (paper room)")
    m.add_argument("--table2", action="store_true", help="the paper's Table II and Fig. 17")
    m.add_argument("--noise", choices=["gauss", "uniform"], default="gauss")
    m.add_argument("--level", type=float, default=1.0, help="sigma or half-range, pixels")
    m.add_argument("--reps", type=int, default=10)
    m.add_argument("--seed", type=int, default=0)
    m.add_argument("--out", type=Path, required=True, help="output directory")
    m.set_defaults(func=cmd_simulate)

    v = sub.add_parser("evaluate", help="close the loop: design, render, detect, triangulate")
    v.add_argument("source", type=Path, help="room TOML (designs first) or rig JSON")
    v.add_argument("--out", type=Path, required=True, help="output directory")
    v.add_argument(
        "--noise-px",
        type=float,
        default=0.0,
        help="uniform noise added to detected corners (+- px; Table III: 5)",
    )
    v.add_argument("--boards", type=Path, help="targets TOML (default: planes Y = 0, 1, 2)")
    v.add_argument("--method", choices=["bisection", "analytic", "search"], default="search")
    v.add_argument("--spp", type=int, default=16)
    v.add_argument("--seed", type=int, default=0)
    v.add_argument(
        "--mode",
        choices=["analytic", "mesh"],
        default="analytic",
        help="render mode (mesh: a mirror mesh, runs without a JIT variant)",
    )
    v.add_argument(
        "--compare-criteria",
        action="store_true",
        help="Table III: the loop for the rigs of E, DET, TR, MAXEIG, MAXDIAG",
    )
    v.set_defaults(func=cmd_evaluate)

    c = sub.add_parser("calibrate", help="intrinsics of an omni-camera from checkerboard images")
    c.add_argument("images", type=Path, nargs="+", help="omni-images of one board (>= 10)")
    c.add_argument("--board", required=True, help="inner corners ROWSxCOLS, e.g. 7x10")
    c.add_argument("--square", type=float, required=True, help="square size, metres")
    c.add_argument("--radial", action="store_true", help="same as --model mei")
    c.add_argument(
        "--model",
        choices=["auto", "ideal", "mei", "mei-radtan"],
        default="auto",
        help="ideal: xi, gamma, centre; mei: + fx != fy, k1, k2; mei-radtan: + p1, p2 "
        "(auto: ideal for square renders whose rim is the inscribed circle, else mei-radtan)",
    )
    c.add_argument("--center", help="mirror circle centre X,Y in pixels (default: found)")
    c.add_argument("--radius", type=float, help="mirror circle radius, pixels (default: found)")
    c.add_argument("--out", type=Path, required=True, help="CALIB.json")
    c.set_defaults(func=cmd_calibrate)
    for mod in PLUGINS:
        if importlib.util.find_spec(mod) is not None:
            importlib.import_module(mod).add_parsers(sub)
    return p


def cmd_design(args) -> int:
    from optimize.design import design
    from scenes.rig import save_rig
    from scenes.room import load_room

    if args.out is not None:
        check_output(args.out, want_dir=False)
    if args.preview is not None:
        from omnistereo.preview_cli import check_design_preview

        check_design_preview(args)
    kw = {}
    if args.method == "search":
        kw = {"prune": not args.no_prune, "symmetric": args.symmetric}
    elif args.symmetric or args.no_prune:
        raise InputError("--symmetric and --no-prune apply to --method search")
    room = load_room(args.room)
    rig = design(room, args.method, args.criterion, **kw)
    print_rig(rig, title=f"{args.room.name}: {args.method}")
    if args.out is not None:
        save_rig(rig, args.out)
        out.print(f"rig written to {args.out}")
    if args.preview is not None:
        from omnistereo.preview_cli import design_preview

        design_preview(args, rig, room)
    return 0


def cmd_render(args) -> int:
    from render.engine import render_rig
    from render.labels import default_boards
    from scenes.rig import load_rig
    from scenes.room import load_room
    from scenes.targets import load_targets

    _log_to_stdout(logging.INFO)
    check_output(args.out)
    check_seed(args.seed)
    rig = load_rig(args.rig)
    boards = load_targets(args.targets) if args.targets else default_boards(rig)
    walls = load_room(args.room).walls() if args.room is not None else None
    labels = render_rig(
        rig,
        boards,
        args.out,
        mode=args.mode,
        spp=args.spp,
        seed=args.seed,
        variant=args.variant,
        exr=args.exr,
        aov=args.aov,
        walls=walls,
        sampler=args.sampler,
    )
    seen = {
        cam: sum(p is not None for pts in per.values() for p in pts)
        for cam, per in labels["observations"].items()
    }
    total = sum(len(b["corners_world"]) for b in labels["targets"])
    for cam, t in labels["_timings"].items():
        out.print(f"{cam}: {seen[cam]}/{total} corners in view, {t:.2f} s")
    out.print(f"variant {labels['render']['variant']}, mode {args.mode}; wrote {args.out}")
    return 0


def cmd_simulate(args) -> int:
    from optimize import simulate as sim

    modes = sum([args.rig is not None, args.table1, args.table2])
    if modes != 1:
        raise InputError("give one of: RIG.json --room ROOM.toml, --table1, --table2")
    if args.level <= 0 or not math.isfinite(args.level):
        raise InputError("--level must be a positive number of pixels")
    if not 1 <= args.reps <= MAX_REPS:
        raise InputError(f"--reps must be 1..{MAX_REPS}, got {args.reps}")
    if args.step is not None and not (math.isfinite(args.step) and args.step > 0):
        raise InputError(f"--step must be a finite number of metres > 0, got {args.step}")
    check_seed(args.seed)
    check_output(args.out)
    if args.table2:
        res = sim.table2(args.out, reps=args.reps, seed=args.seed)
        t = Table(title="Table II: PSNR against the simulated error map (uniform +-1 px)")
        for col in (
            "method",
            "PSNR (dB)",
            "PSNR length units (dB)",
            "paper (dB)",
            "time (ms)",
            "paper (ms)",
        ):
            t.add_column(col, justify="right")
        paper, pt = res["setup"]["paper_psnr_db"], res["setup"]["paper_time_ms"]
        for name, v in res["methods"].items():
            lu = v.get("psnr_db_length_units")
            t.add_row(
                name,
                f"{v['psnr_db']:.2f}",
                "" if lu is None else f"{lu:.2f}",
                f"{paper[name]:.2f}",
                f"{v['time_ms']:.1f}",
                f"{pt[name]:.2f}",
            )
        out.print(t)
        tr = res["methods"]["TR"]
        out.print(
            f"TR by finite differences (h = 1e-10 px): {tr['time_ms_finite_differences']:.1f}"
            f" ms, PSNR {tr['psnr_db_finite_differences']:.2f} dB"
        )
        out.print(f"wrote {args.out / 'table2.json'} and {args.out / 'fig17.png'}")
        return 0
    if args.table1:
        res = sim.table1(args.out, seed=args.seed)
        t = Table(title="Table I: 3D errors (cm), Gaussian sigma = 1 px, ~10,000 points")
        for col in (
            "rig",
            "x (m)",
            "eps",
            "sim min",
            "sim max",
            "sim std",
            "E min",
            "E max",
            "E std",
        ):
            t.add_column(col, justify="right")
        for name, v in res["rigs"].items():
            sm, es = v["simulated_m"], v["estimated"]
            t.add_row(
                name,
                f"+-{abs(v['positions'][0][0]):.3f}",
                f"{v['eccentricity'][0]:.4f}",
                *(f"{100 * sm[k]:.3f}" for k in ("min", "max", "std")),
                *(f"{100 * es[k]:.3f}" for k in ("min", "max", "std")),
            )
        out.print(t)
        out.print(f"wrote {args.out / 'table1.json'}")
        return 0
    from scenes.rig import load_rig
    from scenes.room import load_room

    if args.room is None:
        raise InputError("simulate RIG.json needs --room ROOM.toml for the measurement points")
    rig = load_rig(args.rig)
    room = load_room(args.room)
    P = room.measurement.samples(args.step, room.base_dir, 1000)
    res = sim.simulate_rig(rig, P, args.out, args.noise, args.level, args.reps, args.seed)
    s = res["simulated_m"]
    out.print(
        f"{res['points_seen']}/{res['points']} points seen by both cameras; simulated 3D error "
        f"(mean over {args.reps} draws): min {100 * s['min']:.3f} cm, mean {100 * s['mean']:.3f}"
        f" cm, max {100 * s['max']:.3f} cm; corr(E, simulated) = "
        f"{res['correlation_E_vs_simulated']:.3f}"
    )
    out.print(f"wrote {args.out / 'simulation.json'} and points.csv")
    return 0


def cmd_evaluate(args) -> int:
    from omnistereo import pipeline
    from scenes.targets import load_targets

    if args.noise_px < 0 or not math.isfinite(args.noise_px):
        raise InputError("--noise-px must be >= 0")
    check_seed(args.seed)
    if args.spp < 1:
        raise InputError(f"--spp must be >= 1, got {args.spp}")
    check_output(args.out)
    if args.compare_criteria:
        if args.source.suffix.lower() != ".toml":
            raise InputError("--compare-criteria needs a room (.toml)")
        rows = pipeline.compare_criteria(
            args.source, args.out, args.noise_px, args.spp, args.seed, mode=args.mode
        )
        t = Table(title="Table III analogue (symmetric pairs)")
        for col in ("criterion", "cameras (m)", "max 3D error (cm)", "design (s)"):
            t.add_column(col, justify="right")
        for crit, r in rows.items():
            mx = r["max_3d_error_m"]
            t.add_row(
                crit,
                "(" + ", ".join(f"{x:+.2f}" for x in r["positions"][1]) + ")",
                "-" if mx is None else f"{100 * mx:.3f}",
                f"{r['design_seconds']:.2f}",
            )
        out.print(t)
        out.print(f"wrote {args.out / 'table3.json'}")
        return 0
    boards = load_targets(args.boards) if args.boards else None
    rep = pipeline.evaluate(
        args.source,
        args.out,
        args.noise_px,
        boards,
        args.spp,
        args.seed,
        args.method,
        mode=args.mode,
    )
    d, e = rep["detection_px"], rep["error_3d_m"]
    t = Table(title=f"evaluate {args.source.name}: noise +-{args.noise_px} px")
    for col in ("board", "detected", "detection mean/max (px)", "3D mean/max (cm)"):
        t.add_column(col, justify="right")
    for name, b in rep["boards"].items():
        dd, ee = b["detection_px"], b.get("error_3d_m", {})
        t.add_row(
            name,
            ", ".join(k for k, v in b["detected"].items() if v) or "none",
            f"{dd['mean']:.4f} / {dd['max']:.4f}" if dd.get("n") else "-",
            f"{100 * ee['mean']:.3f} / {100 * ee['max']:.3f}" if ee.get("n") else "-",
        )
    out.print(t)
    if e.get("n"):
        out.print(
            f"{e['n']} corners triangulated: 3D error min {100 * e['min']:.3f}, mean "
            f"{100 * e['mean']:.3f}, max {100 * e['max']:.3f}, std {100 * e['std']:.3f} cm; "
            f"detection {d.get('mean', float('nan')):.4f} px mean, {d.get('max', 0):.4f} px max;"
            f" corr(E, error) = {pipeline.fmt(rep['correlation_predicted_measured'])}"
        )
    out.print(f"report: {args.out / 'report.html'} (and report.md, report.json, preview/)")
    return 0


def cmd_calibrate(args) -> int:
    from calibrate.images import check_board, read_images
    from calibrate.intrinsics import calibrate

    rows, cols = _parse_board(args.board, args.square)
    check_board(rows, cols, args.square)
    center = _parse_center(args.center)
    if args.radius is not None and not (math.isfinite(args.radius) and args.radius > 0):
        raise InputError(f"--radius must be > 0 pixels, got {args.radius!r}")
    check_output(args.out, want_dir=False)  # a bad --out costs nothing
    images = read_images(args.images)
    cal = calibrate(
        images,
        rows,
        cols,
        args.square,
        model=args.model,
        names=[str(p) for p in args.images],
        center=center,
        radius=args.radius,
        radial=args.radial,
    )
    write_json_atomic(args.out, cal.to_dict())
    s = cal.std
    c = cal.camera
    out.print(
        f"{len(cal.views)} views used ({len(cal.rejected)} not used), model {cal.model}: "
        f"xi = {c.xi:.5f} +- {s['xi']:.5f}, fx = {c.fx:.3f} +- {s['fx']:.3f} px, "
        f"fy = {c.fy:.3f} +- {s['fy']:.3f} px, centre ({c.cx:.3f}, {c.cy:.3f}) +- "
        f"({s['cx']:.3f}, {s['cy']:.3f}) px; RMS reprojection {cal.rms_px:.4f} px"
    )
    if cal.eccentricity is not None:
        out.print(f"eps = {cal.eccentricity:.5f} +- {s['eccentricity']:.5f}, f = {cal.f:.3f} px")
    for r in cal.rejected:
        out.print(f"not used: {r['image']}: {r['reason']}")
    for w in cal.warnings:
        out.print(f"warning: {w}")
    out.print(f"wrote {args.out}")
    return 0


def _parse_board(board: str, square: float):
    """``ROWSxCOLS`` inner corners and a square size > 0 (metres), validated."""
    try:
        rows, cols = (int(x) for x in board.lower().split("x"))
    except ValueError:
        raise InputError(f"--board must be ROWSxCOLS, got {board!r}") from None
    if rows < 2 or cols < 2 or not (square > 0 and math.isfinite(square)):
        raise InputError("--board needs >= 2x2 inner corners and --square > 0")
    return rows, cols


def _parse_center(text):
    if text is None:
        return None
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"--center must be X,Y pixels, got {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise InputError(f"--center must be finite, got {text!r}")
    return (x, y)


def print_rig(rig, title: str = "") -> None:
    t = Table(title=title)
    for col in ("camera", "position (m)", "axis", "eps", "phi_max (deg)", "2tau (deg)", "px"):
        t.add_column(col, justify="right")
    for c in rig.cameras:
        t.add_row(
            c.name,
            "(" + ", ".join(f"{x:+.3f}" for x in c.position) + ")",
            "(" + ", ".join(f"{x:+.3f}" for x in c.axis) + ")",
            f"{c.eccentricity:.4f}",
            f"{c.phi_max_deg:.2f}",
            f"{c.perspective_fov_deg:.1f}",
            str(c.image_size),
        )
    out.print(t)
    crit = rig.criterion or {}
    extra = rig.model_extra or {}
    if crit:
        out.print(
            f"{crit['name']} = {crit['value']:.5f} {crit.get('unit', '')}"
            f" over {crit.get('over', 'the measurement points')}"
            + (
                f" (normalized {crit['normalized_value']:.5f})"
                if "normalized_value" in crit
                else ""
            )
        )
    if "regular" in extra:
        r = extra["regular"]
        out.print(
            f"normalized: D_x = {r['D_x']:.4f}, D_y = {r['D_y']:.4f} (xi_y = {r['xi_y']:.4f}),"
            f" unit = {r['unit_m']:.3f} m"
        )
        for note in r.get("notes", []):
            out.print(f"note: {note}")
    if "coverage_3d" in extra:
        cv = extra["coverage_3d"]
        ew = cv["E_w_seen"]
        out.print(
            f"whole measurement box ({cv['samples']} samples every {cv['step_m']} m): "
            f"{100 * cv['in_both_views']:.1f}% in both views"
            + (f", E_w there = {ew:.5f} m/px" if ew is not None and math.isfinite(ew) else "")
        )
    if "search" in extra:
        st = extra["search"]
        out.print(
            f"search: {st['measurement_samples']} measurement x {st['placement_samples']} "
            f"placement samples ({st['placements_feasible']} feasible), {st['pairs']} pairs: "
            f"{st['pruned_by_bound']} cut by the G bound, {st['pruned_early']} stopped early, "
            f"{st['point_evaluations']} point evaluations"
        )
    if "seconds" in extra:
        out.print(f"time: {1e3 * extra['seconds']:.2f} ms")


#: bounds of command-line numbers (the render request has its own, in render.engine)
MAX_REPS = 100_000
MAX_SEED = 2**32


def check_seed(seed: int) -> None:
    """Seeds are 0 <= seed < 2**32 (what Mitsuba's samplers and numpy both take)."""
    if not 0 <= seed < MAX_SEED:
        raise InputError(f"--seed must be 0 <= seed < 2**32, got {seed}")


class _StdoutLog(logging.Handler):
    """Progress logs go to stdout (looked up at each record, so capture works): stderr is
    kept for the one-line error."""

    def emit(self, record):
        print(self.format(record), file=sys.stdout)


def _log_to_stdout(level) -> None:
    root = logging.getLogger("omnistereo")
    if not any(isinstance(h, _StdoutLog) for h in root.handlers):
        h = _StdoutLog()
        h.setFormatter(logging.Formatter("%(name)s: %(message)s"))
        root.addHandler(h)
        root.propagate = False
    root.setLevel(level)


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    """Python warnings as one line each on stderr (no source line, no file name)."""
    print(f"omnistereo: warning: {_one_line(message)}", file=sys.stderr)


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split())


def _terminate(signum, frame):
    raise KeyboardInterrupt  # SIGTERM cleans up like Ctrl-C: temporaries removed, exit 1


def main(argv: list[str] | None = None) -> int:
    """Entry point: run one command, map errors to exit codes and one-line messages."""
    import signal

    try:
        prev = signal.signal(signal.SIGTERM, _terminate)
    except ValueError:  # not the main thread: leave signals alone
        prev = None
    try:
        return _main(argv)
    finally:
        if prev is not None:
            signal.signal(signal.SIGTERM, prev)


def _main(argv):
    warnings.showwarning = _one_line_warning
    try:
        args = build_parser().parse_args(argv)
        return int(args.func(args) or 0)
    except InputError as err:
        print(f"omnistereo: error: {_one_line(err)}", file=sys.stderr)
        return 2
    except OutputFault as err:
        print(f"omnistereo: error: {_one_line(err)}", file=sys.stderr)
        return 1
    except OSError as err:
        mapped = os_error(err)
        print(f"omnistereo: error: {_one_line(mapped)}", file=sys.stderr)
        return 2 if isinstance(mapped, InputError) else 1
    except KeyboardInterrupt:
        print("omnistereo: interrupted", file=sys.stderr)
        return 1
    except Exception as err:
        if _interrupted(err):  # Ctrl-C inside an extension module's import or call
            print("omnistereo: interrupted", file=sys.stderr)
            return 1
        if os.environ.get("OMNISTEREO_TRACEBACK"):
            raise
        print(
            f"omnistereo: internal error: {type(err).__name__}: {_one_line(err)}"
            " (set OMNISTEREO_TRACEBACK=1 for the traceback)",
            file=sys.stderr,
        )
        return 1


def _interrupted(err: BaseException) -> bool:
    seen = set()
    while err is not None and id(err) not in seen:
        if isinstance(err, KeyboardInterrupt):
            return True
        seen.add(id(err))
        err = err.__cause__ or err.__context__
    return False


if __name__ == "__main__":
    sys.exit(main())

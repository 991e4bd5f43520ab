"""``omnistereo simulate``: Monte Carlo check of the error model (a rig, Table I, Table II)."""

from __future__ import annotations

import math
from pathlib import Path

from omnistereo.commands import MAX_REPS, add, check_seed
from omnistereo.console import out
from scenes.errors import InputError


def add_parser(sub) -> None:
    m = add(sub, "simulate")
    m.add_argument("rig", type=Path, nargs="?", help="rig JSON (with --room for the points)")
    m.add_argument("--room", type=Path, help="room TOML: its measurement samples are the points")
    m.add_argument(
        "--step", type=float, help="measurement sample spacing, metres (default: the room's)"
    )
    m.add_argument("--table1", action="store_true", help="the paper's Table I (paper room)")
    m.add_argument("--table2", action="store_true", help="the paper's Table II and Fig. 17")
    m.add_argument("--noise", choices=("gauss", "uniform"), default="gauss", help="pixel noise")
    m.add_argument("--level", type=float, default=1.0, help="sigma or half-range, pixels")
    m.add_argument("--reps", type=int, default=10, help=f"draws per point (1..{MAX_REPS})")
    m.add_argument("--seed", type=int, default=0, help="random seed (0..2**32-1)")
    m.add_argument("--out", type=Path, required=True, help="output directory")
    m.set_defaults(func=run)


def run(args) -> int:
    from rich.table import Table

    from optimize import simulate as sim
    from scenes.outputs import check_output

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
    check_output(args.out, kind="simulate")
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

"""``omnistereo tolerance RIG|ROOM --out DIR [--spec TOL.toml] [--budget-cm X] [--trials N]
[--seed S]``: how precisely the rig must be built (:mod:`optimize.tolerance`).

Writes ``DIR/tolerance.json`` (the budget table, the nominal E, the Monte Carlo check, the
error-vs-tolerance curves), ``DIR/report.md``, ``DIR/report.html`` with its figures
(:mod:`omnistereo.tolerance.page`) and ``DIR/rig.json`` as one atomic directory; same inputs
and seed, same bytes (timings go to the console only).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

from omnistereo.tolerance.study import study, summary
from optimize.tolerance import DEFAULT_BUDGET_CM, DEFAULT_SPEC
from scenes.errors import InputError

#: default budget: the 3D error the assembly may add, centimetres
#: default Monte Carlo trials (forward model, no rendering)
DEFAULT_TRIALS = 50
#: largest budget accepted, centimetres (beyond it the first-order table means nothing)
MAX_BUDGET_CM = 1000.0
#: largest budget as a fraction of E_w x 1 px
MAX_BUDGET_EW = 100.0
#: most rendered trials of one study
MAX_RENDER_TRIALS = 1000


def add_parser(sub) -> None:
    from omnistereo.commands import add

    t = add(
        sub,
        "tolerance",
        description="omnistereo tolerance RIG|ROOM --out DIR [--spec TOL.toml] [--budget-cm X] "
        "[--trials N] [--seed S]: how precisely the rig must be built (assembly-error budget, "
        "Monte Carlo check). Writes DIR/report.html (the page), tolerance.json, report.md and "
        "rig.json.",
    )
    t.add_argument("source", type=Path, help="a room (.toml: designed first) or a rig (.json)")
    t.add_argument("--out", type=Path, required=True, help="output directory")
    t.add_argument("--spec", type=Path, help=f"tolerances (TOML) (default: {DEFAULT_SPEC.name})")
    g = t.add_mutually_exclusive_group()
    g.add_argument(
        "--budget-cm",
        type=float,
        help=f"3-D error the assembly may add, cm of 3-D error (not design's cm/px) "
        f"(default: {DEFAULT_BUDGET_CM:g})",
    )
    g.add_argument(
        "--budget-ew",
        type=float,
        help="the budget as a fraction of the rig's nominal E_w times 1 px (0.1: the assembly "
        "may add 10 %% of the worst error a 1-px detection error gives)",
    )
    t.add_argument(
        "--trials",
        type=int,
        default=DEFAULT_TRIALS,
        help="Monte Carlo rigs drawn from the spec (0: none)",
    )
    t.add_argument("--seed", type=int, default=0, help="random seed (0..2**32-1)")
    t.add_argument(
        "--calibrated",
        action="store_true",
        help="Monte Carlo also after an ideal calibration of each built camera (central Mei "
        "model + pose fitted to its pixels: what calibration absorbs)",
    )
    t.add_argument(
        "--render-trials",
        type=int,
        default=0,
        help="also render this many drawn rigs (+ the ideal one), detect the corners and "
        "triangulate them with the nominal model",
    )
    t.add_argument(
        "--calibrate-renders",
        type=int,
        default=0,
        help="also calibrate this many drawn rigs (+ the ideal one) from renders of each built "
        "camera's calibration views, and triangulate through the calibrated models",
    )
    t.add_argument("--spp", type=int, default=16, help="samples per pixel of those renders")
    t.add_argument("--room", type=Path, help="with a rig: the room whose measurement region to use")
    t.add_argument(
        "--step", type=float, help="sample spacing of the region, metres (default: the room's)"
    )
    t.set_defaults(func=run)


def run(args) -> int:
    from render.settings import check_seed, check_spp
    from scenes.outputs import check_output

    b = DEFAULT_BUDGET_CM if args.budget_cm is None else args.budget_cm
    if not (math.isfinite(b) and 0 < b <= MAX_BUDGET_CM):
        raise InputError(f"--budget-cm must lie in (0, {MAX_BUDGET_CM:g}], got {b}")
    ew = args.budget_ew
    if ew is not None and not (math.isfinite(ew) and 0 < ew <= MAX_BUDGET_EW):
        raise InputError(f"--budget-ew must lie in (0, {MAX_BUDGET_EW:g}], got {ew}")
    check_seed(args.seed)  # the one seed range of every command
    from optimize.tolerance import MAX_TRIALS, load_spec

    if not 0 <= args.trials <= MAX_TRIALS:
        raise InputError(f"--trials must lie in [0, {MAX_TRIALS}], got {args.trials}")
    if not 0 <= args.render_trials <= MAX_RENDER_TRIALS:
        raise InputError(
            f"--render-trials must lie in [0, {MAX_RENDER_TRIALS}], got {args.render_trials}"
        )
    if not 0 <= args.calibrate_renders <= MAX_RENDER_TRIALS:
        raise InputError(
            f"--calibrate-renders must lie in [0, {MAX_RENDER_TRIALS}], got "
            f"{args.calibrate_renders}"
        )
    check_spp(args.spp)  # the one spp range of every render
    if args.step is not None and not (math.isfinite(args.step) and args.step >= 1e-3):
        raise InputError(f"--step must be a finite number >= 0.001 m, got {args.step}")
    suffix = args.source.suffix.lower()
    if suffix not in (".toml", ".json"):
        raise InputError(f"{args.source}: give a room (.toml) or a rig (.json)")
    if args.room is not None and suffix == ".toml":
        raise InputError("--room goes with a rig (.json); a room gives its own region")
    spec = load_spec(args.spec or DEFAULT_SPEC)
    out = check_output(args.out, kind="tolerance")
    t0 = time.perf_counter()
    rep = study(
        args.source,
        out,
        spec,
        b / 100.0,
        args.trials,
        args.seed,
        args.room,
        args.step,
        render_trials=args.render_trials,
        spp=args.spp,
        calibrated=args.calibrated,
        budget_ew=ew,
        calibrate_renders=args.calibrate_renders,
    )
    print(summary(rep))
    print(
        f"wrote {out / 'report.html'} (and tolerance.json, report.md, rig.json) in "
        f"{time.perf_counter() - t0:.1f} s"
    )
    return 0

"""``omnistereo evaluate SOURCE``: design (the general search by default) -> render -> detect
-> triangulate -> report."""

from __future__ import annotations

import math
from pathlib import Path

from omnistereo.commands import add, add_method, add_mode, check_seed
from omnistereo.console import out
from scenes.errors import InputError


def add_parser(sub) -> None:
    from render.settings import MAX_SPP

    v = add(sub, "evaluate")
    v.add_argument("source", type=Path, help="room TOML (designs first) or rig JSON")
    v.add_argument("--out", type=Path, required=True, help="output directory")
    v.add_argument(
        "--noise-px",
        type=float,
        default=0.0,
        help="uniform noise added to detected corners (+- px; Table III: 5)",
    )
    v.add_argument("--boards", type=Path, help="targets TOML (default: planes Y = 0, 1, 2)")
    add_method(v, "search")
    v.add_argument("--spp", type=int, default=16, help=f"samples per pixel (1..{MAX_SPP})")
    v.add_argument("--seed", type=int, default=0, help="sampler seed (0..2**32-1)")
    add_mode(v)
    v.add_argument(
        "--compare-criteria",
        action="store_true",
        help="Table III: the loop for the rigs of E, DET, TR, MAXEIG, MAXDIAG",
    )
    v.set_defaults(func=run)


def run(args) -> int:
    from omnistereo import pipeline
    from omnistereo.report import boards_table, criteria_table
    from render.settings import check_spp
    from scenes.outputs import check_output
    from scenes.targets import load_targets

    if args.noise_px < 0 or not math.isfinite(args.noise_px):
        raise InputError("--noise-px must be >= 0")
    check_seed(args.seed)
    check_spp(args.spp)
    check_output(args.out, kind="evaluate")
    if args.compare_criteria:
        if args.source.suffix.lower() != ".toml":
            raise InputError("--compare-criteria needs a room (.toml)")
        rows = pipeline.compare_criteria(
            args.source, args.out, args.noise_px, args.spp, args.seed, mode=args.mode
        )
        out.print(criteria_table(rows))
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
    out.print(boards_table(rep, f"evaluate {args.source.name}: noise +-{args.noise_px} px"))
    d, e = rep["detection_px"], rep["error_3d_m"]
    if e.get("n"):
        out.print(
            f"{e['n']} corners triangulated: 3D error min {100 * e['min']:.3f}, mean "
            f"{100 * e['mean']:.3f}, max {100 * e['max']:.3f}, std {100 * e['std']:.3f} cm; "
            f"detection {d.get('mean', float('nan')):.4f} px mean, {d.get('max', 0):.4f} px max;"
            f" corr(E, error) = {pipeline.fmt(rep['correlation_predicted_measured'])}"
        )
    if e.get("n"):
        out.print(f"agreement of predicted E with measured error: {pipeline.agreement_line(rep)}")
    av = rep.get("error_3d_all_views_m", {})
    if av.get("n"):
        pairs = ", ".join(f"{k} {v}" for k, v in sorted(rep["best_pair_counts"].items()))
        out.print(
            f"{len(rep['cameras'])} cameras: above, each corner by its best pair ({pairs}); "
            f"all views (weighted): mean {100 * av['mean']:.3f}, max {100 * av['max']:.3f} cm"
        )
    out.print(f"report: {args.out / 'report.html'} (and report.md, report.json, preview/)")
    return 0

"""``omnistereo design ROOM``: the rig of a room (Algorithm 1 by default)."""

from __future__ import annotations

import argparse
from pathlib import Path

from omnistereo.commands import add, add_method
from omnistereo.console import out
from scenes.errors import InputError


def add_parser(sub) -> None:
    from optimize.general import CRITERIA
    from optimize.mirrors import MirrorLimits
    from optimize.multi import FUSIONS, MAX_DESIGN_CAMERAS

    d = add(sub, "design")
    d.add_argument("room", type=Path, help="room spec (TOML)")
    add_method(d, "bisection")
    d.add_argument(
        "--criterion",
        choices=CRITERIA,
        default="E",
        help="search criterion: E (Theorem 2) or a covariance measure",
    )
    d.add_argument(
        "--symmetric",
        action="store_true",
        help="search: only rigs mirrored about the measurement region's middle (N cameras: "
        "N//2 mirrored pairs, and one camera on the plane for odd N)",
    )
    d.add_argument("--no-prune", action="store_true", help="search: evaluate every pair fully")
    d.add_argument(
        "--cameras",
        default="2",
        help=f"search: how many cameras, 2..{MAX_DESIGN_CAMERAS}, or 'auto' (the fewest that "
        "meet --budget-cm)",
    )
    d.add_argument(
        "--fusion",
        choices=FUSIONS,
        default="best-pair",
        help="search with N cameras: a point's error is its best pair's E, or the all-views "
        "error (inverse-variance weighted least squares, or the best pair where lower)",
    )
    d.add_argument(
        "--budget-cm-per-px",
        "--budget-cm",
        dest="budget_cm",
        metavar="CM_PER_PX",
        type=float,
        help="with --cameras auto: the worst E_w allowed, cm of 3-D error per pixel of "
        "detection error (cm/px; not tolerance's --budget-cm, cm of 3-D error); --budget-cm "
        "is its former name, still accepted",
    )
    d.add_argument(
        "--refine",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="search: add the worst points of the 0.25 m grid to the samples until E_w holds "
        "on the whole region (default: on for --cameras > 2 and auto, off for 2)",
    )
    d.add_argument(
        "--mirrors",
        type=Path,
        metavar="CATALOG.toml",
        help="pick every camera's mirror from this catalogue ([[mirror]]: name, eccentricity, "
        "rim_radius, c, price); the report gives E_w free against from the catalogue",
    )
    lim = MirrorLimits()  # the help states the limits the code applies
    for flag, what, lo, hi, scale in (
        ("--eps-range", "manufacturable eccentricity", lim.eps_min, lim.eps_max, 1.0),
        ("--rim-range-mm", "manufacturable mirror rim radius, mm", lim.rim_min, lim.rim_max, 1e3),
        ("--two-c-range-mm", "pinhole distance from the mirror's focus 2c, mm", lim.two_c_min,
         lim.two_c_max, 1e3),
    ):  # fmt: skip
        d.add_argument(
            flag,
            type=float,
            nargs=2,
            metavar=("MIN", "MAX"),
            help=f"{what} (default: {lo * scale:g} {hi * scale:g})",
        )
    d.add_argument("--out", type=Path, help="write the rig JSON here")
    d.add_argument("--preview", type=Path, help="also write the design's preview page (DIR)")
    d.add_argument(
        "--sensor-mm",
        type=float,
        help="with --preview: the sensor's short side, mm, for the lens (default: none)",
    )
    d.set_defaults(func=run)


def cameras_request(args) -> tuple[int, float | None]:
    """(cameras, budget in m/px or None) from ``--cameras`` and ``--budget-cm``; exit 2 on
    anything else than 2..6 or 'auto' with a positive budget."""
    import math

    from optimize.multi import MAX_DESIGN_CAMERAS

    if args.cameras == "auto":
        b = args.budget_cm
        if b is None or not math.isfinite(b) or b <= 0:
            raise InputError("--cameras auto needs --budget-cm > 0 (the worst error, cm/px)")
        if args.method != "search":
            raise InputError("--cameras auto needs --method search")
        return 0, b / 100.0
    if args.budget_cm is not None:
        raise InputError("--budget-cm applies to --cameras auto")
    try:
        n = int(args.cameras)
    except ValueError:
        n = -1
    if not 2 <= n <= MAX_DESIGN_CAMERAS:
        raise InputError(f"--cameras must be 2..{MAX_DESIGN_CAMERAS} or auto (got {args.cameras})")
    return n, None


def mirror_request(args):
    """The :class:`optimize.mirrors.MirrorSpec` of ``--mirrors`` and the ranges."""
    from optimize.mirrors import MirrorLimits, MirrorSpec, load_catalogue

    lim = MirrorLimits()
    kw = {}
    if args.eps_range:
        kw.update(eps_min=args.eps_range[0], eps_max=args.eps_range[1])
    if args.rim_range_mm:
        kw.update(rim_min=args.rim_range_mm[0] / 1e3, rim_max=args.rim_range_mm[1] / 1e3)
    if args.two_c_range_mm:
        kw.update(two_c_min=args.two_c_range_mm[0] / 1e3, two_c_max=args.two_c_range_mm[1] / 1e3)
    if kw:
        lim = MirrorLimits(**{**lim.__dict__, **kw})
    cat = None if args.mirrors is None else tuple(load_catalogue(args.mirrors))
    return MirrorSpec(lim, cat)


def run(args) -> int:
    from omnistereo.commands.preview import check_design_preview, design_preview
    from omnistereo.console import print_rig
    from optimize.coverage import coverage_3d
    from optimize.design import design
    from scenes.outputs import all_or_nothing, check_output
    from scenes.rig import save_rig
    from scenes.room import load_room

    if args.out is not None:
        check_output(args.out, want_dir=False, kind="rig", inputs=(args.room,))
    if args.preview is not None:
        check_design_preview(args)
    n, budget = cameras_request(args)
    mirrors = mirror_request(args)
    kw = {"mirrors": mirrors}
    if args.method == "search":
        kw.update(prune=not args.no_prune, symmetric=args.symmetric)
        if n != 2 or args.fusion != "best-pair":
            kw.update(cameras=n, fusion=args.fusion)
        if args.refine is not None:
            kw["refine"] = args.refine
    elif args.symmetric or args.no_prune or args.refine is not None:
        raise InputError("--symmetric, --no-prune and --refine apply to --method search")
    elif n != 2 or args.fusion != "best-pair":
        raise InputError("--cameras and --fusion need --method search")
    room = load_room(args.room)
    if budget is not None:
        from optimize.design import design_auto

        rig = design_auto(
            room, budget, args.fusion, refine=args.refine is not False, mirrors=mirrors
        )
        rig.coverage_3d = coverage_3d(rig, room)
    else:
        rig = design(room, args.method, args.criterion, **kw)
    print_rig(rig, title=f"{args.room.name}: {args.method}")
    crit = rig.criterion or {}
    if "free_value" in crit:
        price = f", price {crit['price']:g}" if crit.get("price") is not None else ""
        names = ", ".join(crit.get("mirrors", ()))
        out.print(
            f"catalogue mirrors ({names}{price}): E_w {100 * crit['value']:.3f} cm/px against "
            f"{100 * crit['free_value']:.3f} free (+{100 * crit['catalogue_cost_rel']:.1f}%)"
        )
    with all_or_nothing():  # the rig and its preview: both written or neither
        if args.out is not None:
            save_rig(rig, args.out)
        if args.preview is not None:
            design_preview(args, rig, room)
    if args.out is not None:
        out.print(f"rig written to {args.out}")
    return 0

"""``omnistereo design ROOM``: the rig of a room (Algorithm 1 by default)."""

from __future__ import annotations

from pathlib import Path

from omnistereo.commands import add, add_method
from omnistereo.console import out
from scenes.errors import InputError


def add_parser(sub) -> None:
    from optimize.general import CRITERIA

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
        help="search: only pairs mirrored about the measurement region's middle",
    )
    d.add_argument("--no-prune", action="store_true", help="search: evaluate every pair fully")
    d.add_argument("--out", type=Path, help="write the rig JSON here")
    d.add_argument("--preview", type=Path, help="also write the design's preview page (DIR)")
    d.add_argument(
        "--sensor-mm", type=float, help="with --preview: the sensor's short side, mm (for the lens)"
    )
    d.set_defaults(func=run)


def run(args) -> int:
    from omnistereo.commands.preview import check_design_preview, design_preview
    from omnistereo.console import print_rig
    from optimize.design import design
    from scenes.outputs import all_or_nothing, check_output
    from scenes.rig import save_rig
    from scenes.room import load_room

    if args.out is not None:
        check_output(args.out, want_dir=False, kind="rig", inputs=(args.room,))
    if args.preview is not None:
        check_design_preview(args)
    kw = {}
    if args.method == "search":
        kw = {"prune": not args.no_prune, "symmetric": args.symmetric}
    elif args.symmetric or args.no_prune:
        raise InputError("--symmetric and --no-prune apply to --method search")
    room = load_room(args.room)
    rig = design(room, args.method, args.criterion, **kw)
    print_rig(rig, title=f"{args.room.name}: {args.method}")
    with all_or_nothing():  # the rig and its preview: both written or neither
        if args.out is not None:
            save_rig(rig, args.out)
        if args.preview is not None:
            design_preview(args, rig, room)
    if args.out is not None:
        out.print(f"rig written to {args.out}")
    return 0

"""``omnistereo render RIG``: every camera's omni-image and exact corner labels."""

from __future__ import annotations

from pathlib import Path

from omnistereo.commands import add, add_mode
from omnistereo.console import log_to_stdout, out
from scenes.errors import InputError


def add_parser(sub) -> None:

    from render.settings import DEFAULT_SAMPLER, DEFAULT_SPP, MAX_SPP, SAMPLERS
    from render.variants import ALL_VARIANTS

    r = add(sub, "render")
    r.add_argument("rig", type=Path, help="rig JSON (from design --out)")
    r.add_argument("--out", type=Path, required=True, help="output directory")
    r.add_argument(
        "--targets", type=Path, help="boards (TOML) (default: one board both cameras see)"
    )
    r.add_argument(
        "--spp",
        type=int,
        default=DEFAULT_SPP,
        help=f"samples per pixel, 1..{MAX_SPP} (at {DEFAULT_SPP}, multijitter's corner noise "
        "equals independent sampling's at 64: benchmarks/bench_corners.py)",
    )
    r.add_argument(
        "--sampler",
        choices=SAMPLERS,
        help=f"pixel sampler; some round --spp up, labels say to what (default: {DEFAULT_SAMPLER})",
    )
    r.add_argument("--seed", type=int, default=0, help="sampler seed (0..2**32-1)")
    add_mode(r)
    r.add_argument(
        "--variant", choices=ALL_VARIANTS, help="Mitsuba variant (default: the fastest here)"
    )
    r.add_argument("--exr", action="store_true", help="also write float RGB EXR")
    r.add_argument("--aov", action="store_true", help="also write depth/position EXR")
    r.add_argument("--room", type=Path, help="room TOML: add its walls around the scene")
    r.set_defaults(func=run)


def check_camera_files(names, source: str) -> None:
    """Refuse camera names whose files could collide in the render folder (``a`` and
    ``a_depth`` both write ``a_depth.exr``; ``A`` and ``a`` on a case-insensitive file
    system), against every file any option writes, ignoring case: the rule ``dataset``
    applies to its samples."""
    from render.settings import AOV_TYPES

    owner = {"labels.json": "the render"}
    for cam in names:
        files = [f"{cam}.png", f"{cam}.exr"]
        files += [f"{cam}_{a}.png" if a == "shape_index" else f"{cam}_{a}.exr" for a in AOV_TYPES]
        for f in files:
            other = owner.setdefault(f.lower(), cam)
            if other != cam:
                raise InputError(
                    f"{source}: camera {cam!r} would write {f}, which {other!r} also writes: "
                    "rename one of the cameras"
                )


def run(args) -> int:
    from render.engine import render_rig
    from render.labels import default_boards
    from render.settings import check_seed
    from scenes.outputs import check_output
    from scenes.rig import load_rig
    from scenes.room import load_room
    from scenes.targets import load_targets

    log_to_stdout()
    check_output(args.out, kind="render")
    check_seed(args.seed)
    rig = load_rig(args.rig)
    check_camera_files([c.name for c in rig.cameras], str(args.rig))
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

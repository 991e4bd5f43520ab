"""``omnistereo preview SOURCE``: the design preview page (see :mod:`omnistereo.preview`);
also ``design --preview DIR``."""

from __future__ import annotations

import time
from pathlib import Path

from omnistereo.commands import add, add_method
from omnistereo.console import out


def add_preview_options(p) -> None:
    """Options shared by ``preview`` and ``design --preview``."""
    from render.settings import MAX_SPP

    p.add_argument(
        "--sensor-mm",
        type=float,
        help="the sensor's short side, mm (the rim circle must fit it): the spec sheet then "
        "gives the lens focal length (default: none, no focal length)",
    )
    p.add_argument(
        "--criteria",
        action="store_true",
        help="methods side by side: also the covariance criteria (det, trace, maxeig, maxdiag)",
    )
    p.add_argument(
        "--spp", type=int, default=16, help=f"samples per pixel of the renders (1..{MAX_SPP})"
    )
    p.add_argument("--seed", type=int, default=0, help="sampler seed of the renders")
    p.add_argument("--no-render", action="store_true", help="skip the Mitsuba renders")


def add_parser(sub) -> None:

    p = add(sub, "preview")
    p.add_argument("source", type=Path, help="room TOML (designs first) or rig JSON")
    p.add_argument("--room", type=Path, help="room TOML for a rig source")
    p.add_argument(
        "--rig",
        type=Path,
        help="rig JSON (2..6 cameras) for a room source: that rig in the room, not designed",
    )
    p.add_argument("--out", type=Path, required=True, help="output directory (index.html)")
    add_method(p, "bisection")
    add_preview_options(p)
    p.set_defaults(func=run)


def report(data: dict, out_dir: Path, seconds: float) -> None:
    v = data["e_3d"]
    both = v["coverage"]["both"]
    from omnistereo.preview.page import stereo_words

    stereo = stereo_words(len(data["rig"]["cameras"]))
    worst = v.get("max_cm_per_px")
    out.print(
        f"preview: E over the region {'-' if worst is None else f'{worst:.3g}'} cm/px worst, "
        f"{100 * both:.1f}% seen by {stereo}; {len(data['figures'])} figures, "
        f"{seconds:.1f} s"
    )
    if data.get("room_assumed"):
        out.print(
            "room assumed (a rig without --room): a box ahead of the rig is the measurement "
            "region, the cameras' bounding box the placement region"
        )
    out.print(f"open {Path(out_dir).resolve() / 'index.html'}")


def run(args) -> int:
    from omnistereo.preview import preview

    t0 = time.perf_counter()
    data = preview(
        args.source,
        args.out,
        room_path=args.room,
        rig_path=args.rig,
        method=args.method,
        sensor_mm=args.sensor_mm,
        criteria=args.criteria,
        spp=args.spp,
        seed=args.seed,
        render=not args.no_render,
    )
    report(data, args.out, time.perf_counter() - t0)
    return 0


def check_design_preview(args) -> None:
    """``design --preview DIR``: validate before the design runs."""
    from omnistereo.preview import check_request
    from scenes.outputs import check_output

    check_request(16, 0, args.sensor_mm)
    check_output(args.preview, kind="preview")


def design_preview(args, rig, room) -> None:
    """``design --preview DIR``: the preview of the rig just designed (its room given)."""
    from omnistereo.preview import Scene, write_preview

    t0 = time.perf_counter()
    scene = Scene(rig, room, False, str(args.room))
    data = write_preview(
        scene, args.preview, {(args.method, args.criterion): rig}, sensor_mm=args.sensor_mm
    )
    report(data, args.preview, time.perf_counter() - t0)

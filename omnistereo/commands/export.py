"""``omnistereo export SOURCE --format F``: camera files for OpenCV, Kalibr, EUCM, camodocal."""

from __future__ import annotations

from pathlib import Path

from omnistereo.commands import add


def add_parser(sub) -> None:
    from scenes.exports import FORMATS

    x = add(sub, "export")
    x.add_argument("source", type=Path, help="rig JSON or CALIB.json")
    x.add_argument("--format", required=True, choices=FORMATS, dest="fmt", help="file format")
    x.add_argument("--out", type=Path, required=True, help="output file")
    x.add_argument("--camera", help="only this camera (camodocal holds one per file)")
    x.add_argument(
        "--fit",
        action="store_true",
        help="eucm: fit a distorted/skewed camera and report the residual instead of refusing",
    )
    x.set_defaults(func=run)


def run(args) -> int:
    from scenes.exports import write_export
    from scenes.outputs import check_output

    check_output(args.out, want_dir=False, kind="export", inputs=(args.source,))
    write_export(args.source, args.fmt, args.out, camera=args.camera, fit=args.fit)
    print(f"wrote {args.out} ({args.fmt})")
    return 0

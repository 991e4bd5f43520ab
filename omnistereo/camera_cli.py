"""Camera commands: ``export`` (camera files for other tools). Thin: parse, validate, call."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def add_parsers(sub) -> None:
    from scenes.exports import FORMATS

    x = sub.add_parser(
        "export", help="write a rig's or calibration's cameras for OpenCV, Kalibr, EUCM, camodocal"
    )
    x.add_argument("source", type=Path, help="rig JSON or CALIB.json")
    x.add_argument("--format", required=True, choices=FORMATS, dest="fmt")
    x.add_argument("--out", type=Path, required=True, help="output file")
    x.add_argument("--camera", help="only this camera (camodocal holds one per file)")
    x.add_argument(
        "--fit",
        action="store_true",
        help="eucm: fit a distorted/skewed camera and report the residual instead of refusing",
    )
    x.set_defaults(func=cmd_export)
    add_calibrate_rig(sub)


def cmd_export(args) -> int:
    from scenes.exports import write_export
    from scenes.outputs import check_output

    check_output(args.out, want_dir=False)
    write_export(args.source, args.fmt, args.out, camera=args.camera, fit=args.fit)
    print(f"wrote {args.out} ({args.fmt})")
    return 0


# ---- calibrate-rig (helper C2's: calibrate/stereo.py does the work)
def add_calibrate_rig(sub) -> None:
    r = sub.add_parser(
        "calibrate-rig", help="calibrate cameras and their poses from synchronized board views"
    )
    r.add_argument(
        "--camera",
        nargs="+",
        action="append",
        required=True,
        metavar=("NAME", "IMAGE"),
        help="a camera's name then its images, view k of every camera at one instant",
    )
    r.add_argument("--board", required=True, help="inner corners ROWSxCOLS, e.g. 7x10")
    r.add_argument("--square", type=float, required=True, help="square size, metres")
    r.add_argument("--model", choices=["auto", "ideal", "mei", "mei-radtan"], default="auto")
    r.add_argument(
        "--world-board",
        type=int,
        help="view index whose board frame is the world (default: the first camera's frame)",
    )
    r.add_argument("--out", type=Path, required=True, help="rig JSON")
    r.set_defaults(func=cmd_calibrate_rig)


def cmd_calibrate_rig(args) -> int:
    import cv2

    from calibrate.stereo import calibrate_rig
    from omnistereo.cli import _parse_board
    from scenes.errors import InputError
    from scenes.outputs import check_output, validate_name
    from scenes.rig import save_rig

    rows, cols = _parse_board(args.board, args.square)
    check_output(args.out, want_dir=False)
    names, sets, paths = [], [], []
    for cam in args.camera:
        if len(cam) < 2:
            raise InputError("--camera needs a name and at least one image")
        names.append(validate_name(cam[0], "camera name"))
        imgs = []
        for p in cam[1:]:
            img = cv2.imread(p, cv2.IMREAD_GRAYSCALE)
            if img is None:
                raise InputError(f"{p}: cannot read image")
            imgs.append(img)
        sets.append(imgs)
        paths.append(list(cam[1:]))
    if len(set(names)) != len(names):
        raise InputError("--camera names must be distinct")
    rc = calibrate_rig(sets, names, rows, cols, args.square, args.model, args.world_board, paths)
    save_rig(rc.rig(args.world_board), args.out)
    for n, c in zip(rc.names, rc.calibrations, strict=True):
        print(f"{n}: {len(c.views)} views, RMS {c.rms_px:.4f} px, xi {c.xi:.4f}")
    b = np.linalg.norm(rc.relative[1][:3, 3])
    print(
        f"{len(rc.shared_views)} shared views, joint RMS {rc.rms_px:.4f} px, "
        f"baseline {rc.names[0]}-{rc.names[1]} {b:.4f} m"
    )
    print(f"wrote {args.out}")
    return 0

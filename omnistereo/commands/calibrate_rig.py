"""``omnistereo calibrate-rig``: cameras and their poses from synchronized board views
(:mod:`calibrate.stereo` does the work)."""

from __future__ import annotations

from pathlib import Path

from omnistereo.commands import add, check_image_files, check_report_place, parse_board
from omnistereo.commands.calibrate import MODELS
from scenes.errors import InputError


def add_parser(sub) -> None:
    r = add(sub, "calibrate-rig")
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
    r.add_argument(
        "--model", choices=("auto", *MODELS), default="auto", help="as calibrate's --model"
    )
    r.add_argument(
        "--world-board",
        type=int,
        help="view index whose board frame is the world (default: the first camera's frame)",
    )
    r.add_argument("--out", type=Path, required=True, help="rig JSON")
    r.add_argument(
        "--report",
        type=Path,
        help="also write an HTML report (DIR): the rig's uncertainty (intrinsics, baselines, "
        "rotations +- 1 sigma), the cameras and boards in plan and 3-D, per camera the "
        "per-view residuals, their distribution, coverage, the views not used and why",
    )
    r.set_defaults(func=run)


def _check_own_views(names, paths) -> None:
    """Each camera's images are its own: one file given to two cameras is refused."""
    import os

    seen = {}
    for name, ps in zip(names, paths, strict=True):
        for p in ps:
            st = os.stat(p)
            other = seen.setdefault((st.st_dev, st.st_ino), (name, p))
            if other[0] != name:
                also = "" if str(other[1]) == str(p) else f" (as {other[1]})"
                raise InputError(
                    f"{p}: given to camera {other[0]!r}{also} and to camera {name!r}: each "
                    "camera needs its own views"
                )


def _check_own_images(names, paths, sets) -> None:
    """The same, for byte-identical copies (two cameras at one place: no baseline)."""
    import hashlib

    seen = {}
    for name, ps, ims in zip(names, paths, sets, strict=True):
        for p, im in zip(ps, ims, strict=True):
            other = seen.setdefault(hashlib.sha256(im.tobytes()).digest(), (name, p))
            if other[0] != name:
                raise InputError(
                    f"{p}: camera {name!r}'s image is the same as {other[1]} of camera "
                    f"{other[0]!r}: each camera needs its own views"
                )


def run(args) -> int:
    import numpy as np

    from calibrate.images import check_board, read_images
    from calibrate.stereo import calibrate_rig
    from scenes.outputs import all_or_nothing, check_output, validate_name
    from scenes.rig import save_rig

    rows, cols = parse_board(args.board, args.square)
    check_board(rows, cols, args.square)
    names, paths = [], []
    for cam in args.camera:
        if len(cam) < 2:
            raise InputError("--camera needs a name and at least one image")
        names.append(validate_name(cam[0], "camera name"))
        paths.append(list(cam[1:]))
    if len(set(names)) != len(names):
        raise InputError("--camera names must be distinct")
    images = [p for ps in paths for p in ps]
    if args.world_board is not None and not 0 <= args.world_board < len(paths[0]):
        raise InputError(
            f"--world-board must be a view index in 0..{len(paths[0]) - 1}, got {args.world_board}"
        )
    check_image_files(images)
    _check_own_views(names, paths)
    # a bad --out costs nothing; never one of the images
    check_output(args.out, want_dir=False, kind="rig", inputs=images)
    if args.report is not None:
        check_report_place(args.report, args.out, "the rig JSON")
        check_output(args.report, kind="rig-calibration-report", inputs=images)
    sets = [read_images(p) for p in paths]
    _check_own_images(names, paths, sets)
    rc = calibrate_rig(sets, names, rows, cols, args.square, args.model, args.world_board, paths)
    from pydantic import ValidationError

    from scenes.inputs import one_line

    try:
        rig = rc.rig(args.world_board)
    except ValidationError as err:  # e.g. two cameras found at one place: one line, exit 2
        raise InputError(one_line(err, "calibrate-rig: the calibrated rig")) from None
    with all_or_nothing():  # the rig and its report: both written or neither
        save_rig(rig, args.out)
        if args.report is not None:
            from calibrate.corners import _gray
            from omnistereo.calibration.rig_report import write_report

            gray = [[_gray(im) for im in s] for s in sets]
            write_report(args.report, rc, gray, paths, rows, cols, args.square, args.world_board)
    for n, c, s in zip(rc.names, rc.calibrations, rc.std, strict=True):
        si = s["intrinsics"]
        print(
            f"{n}: {len(c.views)} views, RMS {c.rms_px:.4f} px, xi {c.camera.xi:.5f} +- "
            f"{si['xi']:.5f}, fx {c.camera.fx:.3f} +- {si['fx']:.3f} px (joint fit)"
        )
    b = np.linalg.norm(rc.relative[1][:3, 3])
    print(
        f"{len(rc.shared_views)} shared views, joint RMS {rc.rms_px:.4f} px, "
        f"baseline {rc.names[0]}-{rc.names[1]} {b:.4f} +- {rc.std[1]['baseline_m']:.4f} m"
    )
    for w in rc.warnings:
        print(f"warning: {w}")
    page = f" and the report {args.report / 'index.html'}" if args.report else ""
    print(f"wrote {args.out}{page}")
    return 0

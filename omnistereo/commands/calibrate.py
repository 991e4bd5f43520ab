"""``omnistereo calibrate IMAGES``: an omni-camera's intrinsics from checkerboard images."""

from __future__ import annotations

import math
from pathlib import Path

from omnistereo.commands import add, check_image_files, check_report_place, parse_board
from omnistereo.console import out
from scenes.errors import InputError

#: calibration models besides the automatic choice (calibrate.intrinsics.MODELS, stated
#: here so that building the parser does not import OpenCV; tests/test_cli.py holds them equal)
MODELS = ("ideal", "mei", "mei-radtan")


def add_parser(sub) -> None:
    c = add(sub, "calibrate")
    c.add_argument("images", type=Path, nargs="+", help="omni-images of one board (>= 10)")
    c.add_argument("--board", required=True, help="inner corners ROWSxCOLS, e.g. 7x10")
    c.add_argument("--square", type=float, required=True, help="square size, metres")
    c.add_argument("--radial", action="store_true", help="same as --model mei")
    c.add_argument(
        "--model",
        choices=("auto", *MODELS),
        default="auto",
        help="ideal: xi, gamma, centre; mei: + fx != fy, k1, k2; mei-radtan: + p1, p2; auto: "
        "every model fitted, each from the simpler one's optimum, the simplest kept unless a "
        "richer one fits better beyond chance (chi-square p = 1e-3) and predicts held-out "
        "views better by > 0.01 px (docs/calibrate.md)",
    )
    c.add_argument("--center", help="mirror circle centre X,Y in pixels (default: found)")
    c.add_argument("--radius", type=float, help="mirror circle radius, pixels (default: found)")
    c.add_argument("--out", type=Path, required=True, help="CALIB.json")
    c.add_argument(
        "--report",
        type=Path,
        help="also write an HTML report (DIR): per-view residuals on the images, their "
        "distribution, coverage, projection uncertainty, the views not used and why",
    )
    c.add_argument(
        "--twin",
        action="store_true",
        help="with --report: the digital-twin check (each view rendered through the fitted "
        "camera at its fitted pose with Mitsuba, corners compared with the real ones)",
    )
    c.set_defaults(func=run)


def parse_center(text):
    if text is None:
        return None
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise InputError(f"--center must be X,Y pixels, got {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise InputError(f"--center must be finite, got {text!r}")
    return (x, y)


def run(args) -> int:
    from calibrate.images import check_board, read_images
    from calibrate.intrinsics import calibrate
    from scenes.outputs import all_or_nothing, check_output, write_json_atomic

    rows, cols = parse_board(args.board, args.square)
    check_board(rows, cols, args.square)
    center = parse_center(args.center)
    if args.radius is not None and not (math.isfinite(args.radius) and args.radius > 0):
        raise InputError(f"--radius must be > 0 pixels, got {args.radius!r}")
    check_output(args.out, want_dir=False, kind="calibration")  # a bad --out costs nothing
    if args.twin and args.report is None:
        raise InputError("--twin needs --report DIR (the twin check is a section of the report)")
    if args.report is not None:
        check_report_place(args.report, args.out, "the calibration")
        check_output(args.report, kind="calibration-report", inputs=args.images)
    check_image_files(args.images)
    images = read_images(args.images)
    cal = calibrate(
        images,
        rows,
        cols,
        args.square,
        model=args.model,
        names=[str(p) for p in args.images],
        center=center,
        radius=args.radius,
        radial=args.radial,
    )
    with all_or_nothing():  # the calibration and its report: both written or neither
        write_json_atomic(args.out, cal.to_dict(), kind="calibration")
        if args.report is not None:
            from calibrate.corners import _gray
            from omnistereo.calibration.report import write_report

            names = [str(p) for p in args.images]
            gray = [_gray(im) for im in images]
            write_report(args.report, cal, gray, names, rows, cols, args.square, args.twin)
    for line in summary(cal):
        out.print(line)
    page = f" and the report {args.report / 'index.html'}" if args.report else ""
    out.print(f"wrote {args.out}{page}")
    return 0


def summary(cal) -> list:
    """The console lines of a calibration: values with their 1 sigma, NOT DETERMINED where
    the images do not determine a parameter (never a number with a sigma there), auto's
    comparison of the models, the views not used and the warnings."""
    lines: list = []
    s = cal.std
    c = cal.camera
    nd = cal.not_determined

    def pm(name, value, digits, unit=""):
        if name in nd:
            return f"{name} = NOT DETERMINED ({value:.{digits}f} in the camera)"
        return f"{name} = {value:.{digits}f} +- {s[name]:.{digits}f}{unit}"

    lines.append(
        f"{len(cal.views)} views used ({len(cal.rejected)} not used), model {cal.model}: "
        f"{pm('xi', c.xi, 5)}, {pm('fx', c.fx, 3, ' px')}, {pm('fy', c.fy, 3, ' px')}, "
        f"centre ({c.cx:.3f}, {c.cy:.3f}) +- ({s['cx']:.3f}, {s['cy']:.3f}) px; "
        f"RMS reprojection {cal.rms_px:.4f} px"
    )
    if cal.eccentricity is not None:
        if nd:
            lines.append("eps, f = NOT DETERMINED (they follow xi)")
        else:
            lines.append(
                f"eps = {cal.eccentricity:.5f} +- {s['eccentricity']:.5f}, f = {cal.f:.3f} px"
            )
    mc = cal.model_choice
    if mc is not None:
        lines.append(
            "model auto: "
            + ", ".join(
                f"{m} rms {v['rms_px']:.4f} px (held-out {v['held_out_rms_px']:.4f})"
                for m, v in mc["models"].items()
            )
            + f" -> {mc['chosen']}"
        )
    for r in cal.rejected:
        lines.append(f"not used: {r['image']}: {r['reason']}")
    for w in cal.warnings:
        lines.append(f"warning: {w}")
    return lines

"""One module per command (parser + run, as OpenSfM's ``commands/`` do).

Each module has ``add_parser(sub)`` (adds its sub-command, ``set_defaults(func=run)``) and
``run(args) -> int``. :mod:`omnistereo.cli` keeps ``main``, the exit codes and the signals;
it imports a command's module only when that command runs (``--help`` of the top level
lists them all from :data:`COMMANDS` without importing any).
"""

from __future__ import annotations

import argparse
import math

from scenes.errors import InputError

#: command -> (module, one-line help)
COMMANDS = {
    "design": ("omnistereo.commands.design", "optimize camera poses and mirrors for a room"),
    "render": (
        "omnistereo.commands.render",
        "render a rig's omni-images with exact corner labels",
    ),
    "simulate": (
        "omnistereo.commands.simulate",
        "Monte Carlo check of the error model (Tables I, II)",
    ),
    "evaluate": (
        "omnistereo.commands.evaluate",
        "close the loop: design, render, detect, triangulate",
    ),
    "calibrate": (
        "omnistereo.commands.calibrate",
        "intrinsics of an omni-camera from checkerboard images",
    ),
    "calibrate-rig": (
        "omnistereo.commands.calibrate_rig",
        "calibrate cameras and their poses from synchronized board views",
    ),
    "calibration-bench": (
        "omnistereo.commands.calibration_bench",
        "known-truth calibration sets: OpenCV, omnistereo and any tool against the truth",
    ),
    "export": (
        "omnistereo.commands.export",
        "write cameras for OpenCV, Kalibr, EUCM, camodocal, COLMAP, ROS",
    ),
    "unwarp": (
        "omnistereo.commands.unwarp",
        "exact equirect panoramas, cube maps or rectified pairs of omni-images",
    ),
    "dataset": (
        "omnistereo.commands.dataset",
        "make (or resume) a seeded dataset of renders with exact labels; 'verify DIR'",
    ),
    "preview": (
        "omnistereo.commands.preview",
        "one offline HTML page that shows a design in its room",
    ),
    "tolerance": (
        "omnistereo.commands.tolerance",
        "how precisely a rig must be built: assembly-error budget, Monte Carlo",
    ),
}

#: bounds of command-line numbers that are not render settings (those: render.settings)
MAX_REPS = 100_000


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """``--help`` shows each option's default (when it has one worth saying)."""

    def _get_help_string(self, action):
        h = action.help or ""
        if "%(default)" in h or "default" in h.lower():
            return h
        d = action.default
        if d is None or d is False or d is argparse.SUPPRESS or action.option_strings == []:
            return h
        return f"{h} (default: %(default)s)" if h else "(default: %(default)s)"


def add(sub, name: str, **kw) -> argparse.ArgumentParser:
    """The sub-parser of command ``name`` (its help from :data:`COMMANDS`)."""
    return sub.add_parser(name, help=COMMANDS[name][1], formatter_class=HelpFormatter, **kw)


#: what each design method is, for the commands' --help
METHOD_HELP = "bisection: Algorithm 1; analytic: Algorithm 2; search: Sec. VI over any region"


def add_method(p, default: str) -> None:
    """The ``--method`` option of a command that designs (design, evaluate, preview): each
    command says its own default (design and preview bisection, evaluate search)."""
    from optimize.design import METHODS

    p.add_argument(
        "--method", choices=METHODS, default=default, help=f"design method ({METHOD_HELP})"
    )


def add_mode(p) -> None:
    """The ``--mode`` option of a command that renders (render, evaluate)."""
    from render.settings import MODES

    p.add_argument(
        "--mode",
        choices=MODES,
        default="analytic",
        help="analytic: the camera model as the sensor; mesh: a pinhole looking at a mirror "
        "mesh (runs without a JIT variant)",
    )


def parse_board(board: str, square: float):
    """``ROWSxCOLS`` inner corners and a square size > 0 (metres), validated."""
    try:
        rows, cols = (int(x) for x in board.lower().split("x"))
    except ValueError:
        raise InputError(f"--board must be ROWSxCOLS, got {board!r}") from None
    if rows < 2 or cols < 2 or not (square > 0 and math.isfinite(square)):
        raise InputError("--board needs >= 2x2 inner corners and --square > 0")
    return rows, cols


def check_seed(seed: int) -> None:
    """A seed in the one range every stage takes (:data:`render.settings.MAX_SEED`)."""
    from render.settings import check_seed as _check

    _check(seed)


def check_report_place(report, out, what: str) -> None:
    """``--report DIR`` beside ``--out FILE``: not the same path, and ``out`` not inside the
    report folder (which is replaced whole). ``what``: the --out file's name in the message."""
    from scenes.outputs import real_path

    if real_path(report) == real_path(out):
        raise InputError(f"--report {report} is the --out file")
    if real_path(out).is_relative_to(real_path(report)):
        raise InputError(
            f"--out {out} is inside --report {report} (the report folder is replaced whole): "
            f"give {what} another place"
        )


def check_image_files(paths) -> None:
    """Before any image is read: each path is a regular file (a folder, a device or a FIFO is
    named for what it is), and all of them together fit the memory they are read into
    (``read_images`` holds every file's bytes before decoding: sparse files whose sizes add up
    past the memory were a MemoryError)."""
    import os
    import stat

    from scenes.inputs import mem_available

    total = 0
    for p in paths:
        try:
            st = os.stat(p)
        except FileNotFoundError:
            raise InputError(f"{p}: no such image file") from None
        except OSError as err:
            raise InputError(f"{p}: cannot read image ({err.strerror})") from None
        for test, what in (
            (stat.S_ISDIR, "a directory"),
            (stat.S_ISCHR, "a character device"),
            (stat.S_ISBLK, "a block device"),
            (stat.S_ISFIFO, "a FIFO"),
            (stat.S_ISSOCK, "a socket"),
        ):
            if test(st.st_mode):
                raise InputError(f"{p}: is {what}, not an image file")
        total += st.st_size
    avail = mem_available()
    if avail is not None and total > avail // 2:
        raise InputError(
            f"the images are {total:,} bytes together, over the limit of {avail // 2:,} "
            "(half the memory available)"
        )

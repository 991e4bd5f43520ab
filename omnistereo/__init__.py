"""omnistereo: command line and pipeline.

In a process started as the command (the console script, ``python -m omnistereo.cli``),
SIGINT and SIGTERM are noted from this package's first statement on, before the command
line's module is even compiled; :func:`omnistereo.cli.main` then says "interrupted" at once.
A program that imports the package (a test, a notebook) keeps its own handlers.
"""

import _signal  # not ``signal``: it builds its enums first (~10 ms of the earliest window)
import sys

#: signals that arrived before :func:`omnistereo.cli.main` installed its handler
_EARLY: list[int] = []


def _started_as_command(argv) -> bool:
    """Whether this process is the ``omnistereo`` command (the console script or ``python -m
    omnistereo.cli``), not a program that imports the package."""
    args = list(argv[1:])
    for i, a in enumerate(args):
        if a == "-m":
            return args[i + 1 : i + 2] == ["omnistereo.cli"]
        if a == "-c":
            return False
        if not a.startswith("-"):
            return a.rsplit("/", 1)[-1] == "omnistereo"
    return False


if _started_as_command(getattr(sys, "orig_argv", sys.argv)):
    for _sig in (_signal.SIGINT, _signal.SIGTERM):
        _signal.signal(_sig, lambda signum, frame: _EARLY.append(signum))

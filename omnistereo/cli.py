"""The ``omnistereo`` command line: ``main``, the exit codes and the signals.

Each command is a module of :mod:`omnistereo.commands` (parser + run). Exit status: 0 success,
2 bad input (one line on stderr, no traceback), 1 the machine's fault, an internal error or an
interruption (one line).

Signals: in a process started as the command, SIGINT and SIGTERM are noted from the
package's first statement (:mod:`omnistereo`; main then says "interrupted" at once) and
handled from main's first instruction; this module imports only the standard library at its
top, every other import runs inside main's handler, so a Ctrl-C during the imports is
"omnistereo: interrupted" too. Once a signal has arrived, any error that follows (an
extension module turning the KeyboardInterrupt into a RuntimeError, a library that swallowed
it) is reported as the interruption, one that landed where Python cannot raise it (a weakref
callback during garbage collection) is delivered again, and one that arrives while Mitsuba's
or Dr.Jit's native modules initialise (where an exception aborts the process) is delivered
when that import has finished. A process started as the command then ends with ``os._exit``
after flushing: the temporaries and the lock are gone by then (removed while the stack
unwound), and no native thread pool can abort the interpreter's shutdown ("GIL is released",
exit -6); a process that finished ignores SIGINT/SIGTERM during the interpreter's teardown,
so its exit status is the command's. What remains of the earliest window (the interpreter's
own start-up) is in docs/robustness.md.
"""

from __future__ import annotations

import os
import signal
import sys

# signals that arrived before main() installed its handler, noted from the package's first
# statement on in a process started as the command (see omnistereo/__init__.py)
from omnistereo import _EARLY

#: signals received while a command ran (the handler records them, then interrupts)
_SIGNALS: list[int] = []
#: interrupts to deliver again (timers started by the unraisable hook)
_PENDING: list = []
#: the interruption's line, once said
_SAID: list[str] = []


class _Interrupted(Exception):
    """A command that returned although a signal arrived (a library swallowed it)."""


#: native packages whose module initialisation runs Python code that must not be interrupted
#: (a KeyboardInterrupt inside nanobind's module init aborts the process: exit -6 or -11)
_FRAGILE_IMPORTS = ("drjit", "mitsuba")


def _in_fragile_import(frame) -> bool:
    while frame is not None:
        if frame.f_code.co_name == "_find_and_load":
            name = str(frame.f_locals.get("name", ""))
            if name.split(".")[0] in _FRAGILE_IMPORTS:
                return True
        frame = frame.f_back
    return False


def _redeliver(delay: float) -> None:
    """The SIGINT handler again, in the main thread, after ``delay`` seconds."""
    import _thread
    import threading

    t = threading.Timer(delay, _thread.interrupt_main)
    t.daemon = True
    _PENDING.append(t)
    t.start()


#: True while the unraisable hook runs: an interrupt raised in there is lost again
_IN_HOOK: list[bool] = [False]


def _on_signal(signum, frame):
    _SIGNALS.append(signum)
    if _IN_HOOK[0] or _in_fragile_import(frame):  # deferred until it has returned/finished
        _redeliver(0.05)
        return
    raise KeyboardInterrupt  # SIGTERM cleans up like Ctrl-C: temporaries removed, exit 1


def _unraisable(hook):
    """``sys.unraisablehook`` that re-delivers an interrupt which landed where Python cannot
    raise it (a weakref callback or ``__del__`` during garbage collection: Python prints
    "Exception ignored in ..." and goes on); other unraisable errors go to ``hook``."""

    def on_unraisable(u):
        if _SIGNALS and isinstance(u.exc_value, KeyboardInterrupt):
            # once this hook has returned (raised in here it would be ignored again): the
            # handler for SIGINT runs in the main thread at its next bytecode; should the
            # timer fire before the hook returns (Timer.start waits for its thread: seen in 5
            # of 40 runs under load), the handler defers it again (_IN_HOOK)
            _IN_HOOK[0] = True
            try:
                _redeliver(0.001)
            finally:
                _IN_HOOK[0] = False
            return
        hook(u)

    return on_unraisable


def _version() -> str:
    """The installed package's version (pyproject.toml's), or "unknown" when not installed."""
    from importlib import metadata

    try:
        return metadata.version("omnistereo")
    except metadata.PackageNotFoundError:
        return "unknown"


def build_parser(command: str | None = None):
    """The argument parser: every command's (``command`` None), or only ``command``'s in full
    and the others by name (so one command imports only its own module; ``""``: none)."""
    import argparse
    import importlib

    from omnistereo.commands import COMMANDS
    from scenes.errors import InputError

    class _Parser(argparse.ArgumentParser):
        """argparse that reports bad usage as one line (exit 2) instead of usage + message."""

        def error(self, message):
            # "omnistereo: error: render: ..." (the program's name once)
            where = self.prog.removeprefix("omnistereo").strip()
            raise InputError(f"{where}: {message}" if where else message)

    p = _Parser(
        prog="omnistereo",
        description="Design, render and measure stereo rigs of 2 to 6 omni-cameras (Shih & "
        "Tsai), and calibrate real ones.",
        epilog="Run 'omnistereo COMMAND --help' for a command's options.",
    )
    p.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name, (module, help_) in COMMANDS.items():
        if command is not None and name != command:
            sub.add_parser(name, help=help_)
            continue
        m = importlib.import_module(module)
        m.add_parser(sub)
    return p


def main(argv: list[str] | None = None, *, exit_process: bool | None = None) -> int:
    """Entry point: run one command, map errors to exit codes and one-line messages.

    ``exit_process`` (default: when ``argv`` is None, i.e. the process is the command) ends
    an interrupted process with ``os._exit`` once everything is flushed and cleaned."""
    if exit_process is None:
        exit_process = argv is None
    prev = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            prev[sig] = signal.signal(sig, _on_signal)
    except ValueError:  # not the main thread: leave signals alone
        pass
    _SIGNALS.clear()
    _SAID.clear()
    if prev:  # a signal before main (the early handler noted it): interrupted, nothing done
        _SIGNALS.extend(_EARLY)
        _EARLY.clear()
    hook = sys.unraisablehook
    if prev:
        sys.unraisablehook = _unraisable(hook)
    code = 1
    try:
        code = _say("interrupted") if _SIGNALS else _main(argv)
    except BaseException:  # a signal while the handler itself ran (still interrupted)
        if not _SIGNALS:
            raise
        code = 1 if _SAID else _say("interrupted")
    finally:
        while _PENDING:  # not delivered by now: the exit status says "interrupted" anyway
            _PENDING.pop().cancel()
        sys.unraisablehook = hook
        for sig, h in prev.items():
            # a process that is the command has finished its work (the result committed or
            # cleaned away): a signal during the interpreter's teardown must not change the
            # exit status it reports (a default SIGTERM there ended the process as -15)
            signal.signal(sig, signal.SIG_IGN if exit_process else h)
    if _SIGNALS and exit_process:
        try:
            _release_semaphores()
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)
    return code


def _release_semaphores() -> None:
    """Before ``os._exit``: the named semaphores of a worker pool (multiprocessing's queues and
    locks) are unlinked and unregistered from the resource tracker, as the interpreter's exit
    would have done (without it the tracker printed "leaked semaphore objects" warnings after
    "interrupted"). Only multiprocessing's finalizers of priority >= 0 run (its semaphores'
    cleanup, queues closed): none of them waits for a thread or a process."""
    util = sys.modules.get("multiprocessing.util")
    if util is None:
        return
    try:
        util._run_finalizers(0)
    except Exception:  # the exit status says what happened; nothing here may mask it
        pass


def _say(message: str) -> int:
    """The one line of an interruption (once, however many signals arrive)."""
    if not _SAID:
        _SAID.append(message)
        print(f"omnistereo: {message}", file=sys.stderr)
    return 1


def _main(argv) -> int:
    try:
        import warnings

        from omnistereo.commands import COMMANDS
        from omnistereo.console import one_line_warning

        warnings.showwarning = one_line_warning
        args_in = sys.argv[1:] if argv is None else list(argv)
        if not args_in:  # a bare "omnistereo": the commands and where to start
            build_parser("").print_help()
            print(
                "omnistereo: error: give a command, e.g. 'omnistereo design ROOM.toml --out "
                "rig.json' ('omnistereo COMMAND --help' for its options)",
                file=sys.stderr,
            )
            return 2
        first = next((a for a in args_in if not a.startswith("-")), None)
        # only the command that runs is built in full ("": none, for the top-level --help)
        parser = build_parser(first if first in COMMANDS else "")
        args = parser.parse_args(args_in)
        from scenes.outputs import command_inputs

        with command_inputs(_input_paths(args)):
            code = int(args.func(args) or 0)
        if _SIGNALS:  # the signal was swallowed by a library; the result is whole but late
            raise _Interrupted
        return code
    except KeyboardInterrupt:
        return _say("interrupted")
    except BaseException as err:
        if _SIGNALS or _interrupted(err) or isinstance(err, _Interrupted):
            return _say("interrupted")  # e.g. Ctrl-C inside an extension module's call
        if isinstance(err, SystemExit):  # --help
            return err.code if isinstance(err.code, int) else 0
        if not isinstance(err, Exception):
            raise
        InputError, OutputFault, os_error, one_line = _errors()
        if isinstance(err, InputError):
            print(f"omnistereo: error: {one_line(err)}", file=sys.stderr)
            return 2
        if isinstance(err, OutputFault):
            print(f"omnistereo: error: {one_line(err)}", file=sys.stderr)
            return 1
        if isinstance(err, OSError):
            mapped = os_error(err)
            print(f"omnistereo: error: {one_line(mapped)}", file=sys.stderr)
            return 2 if isinstance(mapped, InputError) else 1
        if os.environ.get("OMNISTEREO_TRACEBACK"):
            raise
        print(
            f"omnistereo: internal error: {type(err).__name__}: {one_line(err)}"
            " (set OMNISTEREO_TRACEBACK=1 for the traceback)",
            file=sys.stderr,
        )
        return 1


#: the arguments that name what a command writes; every other path argument is an input
OUTPUT_ARGS = ("out", "report", "preview")


def _input_paths(args) -> list:
    """The paths a command reads: its Path arguments (one or a list) but its outputs."""
    from pathlib import Path

    found = []
    for name, v in vars(args).items():
        if name in OUTPUT_ARGS:
            continue
        for x in v if isinstance(v, list) else [v]:
            if isinstance(x, Path):
                found.append(x)
    return found


def _errors():
    from omnistereo.console import one_line
    from scenes.errors import InputError
    from scenes.outputs import OutputFault, os_error

    return InputError, OutputFault, os_error, one_line


def _interrupted(err: BaseException) -> bool:
    """A KeyboardInterrupt in the exception's chain, or in the text of an extension's error
    (nanobind turns one raised inside a Python callback into a RuntimeError)."""
    seen = set()
    while err is not None and id(err) not in seen:
        if isinstance(err, KeyboardInterrupt):
            return True
        if isinstance(err, RuntimeError) and "KeyboardInterrupt" in str(err):
            return True
        seen.add(id(err))
        err = err.__cause__ or err.__context__
    return False


if __name__ == "__main__":
    sys.exit(main())

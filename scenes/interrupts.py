"""Signals held back across native code that cannot take a Python exception.

A Ctrl-C (or SIGTERM, which the CLI turns into the same KeyboardInterrupt) raised while an
extension module runs Python code from C++ — Mitsuba's and Dr.Jit's imports, a variant's
set-up, a Python plugin's constructor inside ``load_dict`` — is thrown through nanobind as
``nanobind::python_error`` where nothing catches it, and the process aborts (exit -6,
measured: ``import mitsuba`` interrupted at 0.4 s under load). Inside :func:`deferred` the
signal is only noted; when the block ends it is delivered to the handler that was in place,
so the command still stops at once after it, with the usual "interrupted" and exit 1.
trimesh's ``except BaseException`` around its own imports would swallow the interrupt the
same way: its import goes through here too.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from collections.abc import Iterator

SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Note SIGINT/SIGTERM during the block; re-deliver them (once each) after it. Nested
    blocks and threads other than the main one leave the handlers alone."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got: list[int] = []
    old = {}
    try:
        for s in SIGNALS:
            h = signal.getsignal(s)
            if getattr(h, "_omnistereo_deferred", False):  # nested: the outer block delivers
                old = {}
                break
            old[s] = h
        if old:

            def note(signum, frame):
                got.append(signum)

            note._omnistereo_deferred = True
            for s in old:
                signal.signal(s, note)
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        for s in dict.fromkeys(got):
            h = old.get(s)
            if callable(h):
                h(s, None)
            elif h == signal.SIG_DFL:
                signal.raise_signal(s)


@contextlib.contextmanager
def sigint_held() -> Iterator[None]:
    """SIGINT blocked in this thread during the block (delivered when it ends): a pool worker
    spawned meanwhile starts with SIGINT blocked (the mask is inherited), so a Ctrl-C sent
    to the whole process group while it imports is not a traceback of its own (from its
    initializer on it ignores SIGINT; this process stops it)."""
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


#: the warning filter passed to multiprocessing's helper processes (see below)
_TRACKER_QUIET = "ignore:resource_tracker:UserWarning"


def quiet_resource_tracker() -> None:
    """multiprocessing's resource tracker (one helper process, started with the pool's first
    semaphore) removes every semaphore an interrupted run could not (a Ctrl-C that lands
    inside a semaphore's own clean-up, between its unlink and its unregistering) and warns
    of each on stderr after "interrupted" (seen in 1 of 10 runs). The removal is all that
    matters: its "resource_tracker: ..." warnings are filtered out by the ``-W`` option its
    interpreter is given (``sys.warnoptions`` are passed on to the processes multiprocessing
    starts; this process's own filters are not changed)."""
    if _TRACKER_QUIET not in sys.warnoptions:
        sys.warnoptions.append(_TRACKER_QUIET)

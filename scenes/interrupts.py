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

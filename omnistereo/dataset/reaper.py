"""A watcher that ends what a local Ray leaves behind when this process dies (Linux).

A SIGKILLed driver takes Ray's raylet and GCS with it, but the raylet's ``DashboardAgent``
and ``RuntimeEnvAgent`` wait forever on the dead GCS. :func:`start` runs a small separate
process that records this process's descendants (pid and start time, from ``/proc``) every
half second and, when this process's pipe to it closes (exit, kill), SIGKILLs those still
alive with the same start time (never a recycled pid). Nothing happens where ``/proc`` is
missing.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

_CODE = r"""
import os, select, signal, sys
from pathlib import Path

def table():
    out = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                f = (d / "stat").read_text().rsplit(")", 1)[1].split()
                out[int(d.name)] = (int(f[1]), f[19])  # ppid, start time
            except (OSError, IndexError, ValueError):
                pass
    return out

root, me, seen = int(sys.argv[1]), os.getpid(), {}
first = set(table())  # what ran before: never touched
while True:
    t = table()
    kids = {root}
    grew = True
    while grew:
        grew = False
        for pid, (ppid, _) in t.items():
            if ppid in kids and pid not in kids and pid != me:
                kids.add(pid)
                grew = True
    for pid in kids - {root} - set(seen):
        try:  # Ray's processes only (never another child of a long-lived host process)
            cmd = (Path("/proc") / str(pid) / "cmdline").read_bytes()
        except OSError:
            continue
        if pid not in first and (b"ray" in cmd):
            seen[pid] = t[pid][1]
    r, _, _ = select.select([sys.stdin], [], [], 0.5)
    if r and not os.read(sys.stdin.fileno(), 1):
        break
t = table()
for pid, start in seen.items():
    if pid in t and t[pid][1] == start:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
"""


def start() -> subprocess.Popen | None:
    """Start the watcher of this process (None where there is no ``/proc``)."""
    import os

    if not Path("/proc/self/stat").exists():
        return None
    return subprocess.Popen(
        [sys.executable, "-c", _CODE, str(os.getpid())],
        stdin=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # a Ctrl-C to the terminal's group does not stop it
        close_fds=True,
    )


def stop(p: subprocess.Popen | None) -> None:
    """Close the pipe: the watcher ends what is left of this process's children, then exits."""
    if p is None:
        return
    import contextlib

    with contextlib.suppress(OSError):
        p.stdin.close()
    with contextlib.suppress(subprocess.TimeoutExpired):
        p.wait(10)

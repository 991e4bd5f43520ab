"""A watcher that ends what a local Ray leaves behind when this process dies (Linux).

A SIGKILLed driver takes Ray's raylet and GCS with it, but the raylet's ``DashboardAgent``
and ``RuntimeEnvAgent`` wait forever on the dead GCS. :func:`start` runs a small separate
process that records this process's descendants (pid and start time, from ``/proc``) every
half second and, when this process's pipe to it closes (exit, kill), SIGKILLs those still
alive with the same start time (never a recycled pid), with the processes that carry the
session's marks (its directory, named after this process's pid, or its node id) or descend
from a recorded one, started after the watcher (Ray's idle workers a dying raylet started).
Nothing happens where ``/proc`` is missing.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

_CODE = r"""
import os, re, select, signal, sys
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

def cmdline(pid):
    try:
        return (Path("/proc") / str(pid) / "cmdline").read_bytes()
    except OSError:
        return b""

root, me, seen, marks = int(sys.argv[1]), os.getpid(), {}, set()
# the session's marks: its directory (named after the driver's pid) and its node id
MARK = re.compile(rb"session_[0-9_-]+_%d\b|node.id=[0-9a-f]{16,}" % root)
first = set(table())  # what ran before: never touched
sys.stdout.write("ready\n")  # the driver starts Ray only after this first scan
sys.stdout.flush()
while True:
    t = table()
    kids, grew = {root}, True
    while grew:
        grew = False
        for pid, (ppid, _) in t.items():
            if ppid in kids and pid not in kids and pid != me:
                kids.add(pid)
                grew = True
    for pid in kids - {root} - set(seen) - first:
        cmd = cmdline(pid)
        if b"ray" in cmd:  # Ray's processes only (never another child of a host process)
            seen[pid] = t[pid][1]
            marks.update(MARK.findall(cmd))
    r, _, _ = select.select([sys.stdin], [], [], 0.5)
    if r and not os.read(sys.stdin.fileno(), 1):
        break
for _ in range(5):  # a few rounds: processes a dying raylet started late are caught too
    t = table()
    grew = True
    while grew:
        grew = False
        for pid, (ppid, start) in t.items():
            if pid in seen or pid in first or pid == me:
                continue
            if ppid in seen or (marks and any(m in cmdline(pid) for m in marks)):
                seen[pid] = start
                grew = True
    for pid, start in seen.items():
        if pid in t and t[pid][1] == start:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
    select.select([], [], [], 0.2)
"""


def start() -> subprocess.Popen | None:
    """Start the watcher of this process (None where there is no ``/proc``)."""
    import os

    if not Path("/proc/self/stat").exists():
        return None
    p = subprocess.Popen(
        [sys.executable, "-c", _CODE, str(os.getpid())],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # a Ctrl-C to the terminal's group does not stop it
        close_fds=True,
    )
    p.stdout.readline()  # its first scan is done: whatever starts from now on is watched
    p.stdout.close()
    return p


def stop(p: subprocess.Popen | None) -> None:
    """Close the pipe: the watcher ends what is left of this process's children, then exits."""
    if p is None:
        return
    import contextlib

    with contextlib.suppress(OSError):
        p.stdin.close()
    with contextlib.suppress(subprocess.TimeoutExpired):
        p.wait(10)

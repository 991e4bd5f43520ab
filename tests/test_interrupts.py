"""Signals: scenes.interrupts.deferred (a signal inside the block is held back, then delivered
once); the command's earliest moment (a signal as soon as the package has noted it, SIGINT and
SIGTERM); Ray's handlers never replacing the command's; the resource tracker's warnings."""

import os
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

import pytest

from scenes.interrupts import deferred, quiet_resource_tracker

ROOT = Path(__file__).resolve().parents[1]


def test_sigint_inside_is_delivered_after_the_block():
    reached = []
    with pytest.raises(KeyboardInterrupt):
        with deferred():
            os.kill(os.getpid(), signal.SIGINT)
            os.kill(os.getpid(), signal.SIGINT)
            reached.append("end of block")  # not interrupted inside
    assert reached == ["end of block"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_nested_blocks_deliver_once_at_the_outer_end():
    calls = []
    old = signal.signal(signal.SIGTERM, lambda s, f: calls.append(s))
    try:
        with deferred():
            with deferred():
                os.kill(os.getpid(), signal.SIGTERM)
            assert calls == []  # the inner end does not deliver
        assert calls == [signal.SIGTERM]
    finally:
        signal.signal(signal.SIGTERM, old)


def test_no_signal_no_effect():
    with deferred():
        x = 1
    assert x == 1 and signal.getsignal(signal.SIGINT) is signal.default_int_handler


def _caught(pid: int) -> int:
    """The caught-signal mask of process ``pid`` (/proc/PID/status, SigCgt)."""
    try:
        for line in (Path("/proc") / str(pid) / "status").read_text().splitlines():
            if line.startswith("SigCgt:"):
                return int(line.split()[1], 16)
    except OSError:
        pass
    return 0


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_at_the_commands_first_moment_is_interrupted(tmp_path, sig):
    """The moment the package has noted SIGTERM (its first statement, before cli.py is even
    compiled; Python itself catches only SIGINT before that): "interrupted", exit 1, nothing
    else on stderr, nothing written. What comes before is the interpreter's own start-up
    (docs/robustness.md)."""
    rig = tmp_path / "rig.json"  # never read (nor needed): the command stops first
    out = tmp_path / "o"
    p = subprocess.Popen(
        [sys.executable, "-m", "omnistereo.cli", "render", str(rig), "--out", str(out)],
        cwd=ROOT,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    t_end = time.monotonic() + 30
    while not _caught(p.pid) & (1 << (signal.SIGTERM - 1)) and p.poll() is None:
        assert time.monotonic() < t_end
        time.sleep(0.0002)
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert (p.returncode, err) == (1, "omnistereo: interrupted\n")
    assert sorted(os.listdir(tmp_path)) == []


_EARLY = """
import os, signal, sys
sys.path.insert(0, {root!r})
sys.orig_argv = [sys.executable, "-m", "omnistereo.cli"]  # as the command starts
import omnistereo
assert "omnistereo.cli" not in sys.modules
os.kill(os.getpid(), signal.SIGINT)  # before the command line's module is compiled: noted
from omnistereo.cli import main
sys.exit(main(["render", "missing.json", "--out", "o"], exit_process=True))
"""


def test_a_signal_before_the_cli_module_is_noted_by_the_package(tmp_path):
    r = subprocess.run(
        [sys.executable, "-c", _EARLY.format(root=str(ROOT))],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert (r.returncode, r.stderr) == (1, "omnistereo: interrupted\n")
    assert os.listdir(tmp_path) == []


def test_started_as_command():
    from omnistereo import _started_as_command

    py = sys.executable
    assert _started_as_command([py, "-m", "omnistereo.cli", "render"])
    assert _started_as_command([py, "-B", "-m", "omnistereo.cli"])
    assert _started_as_command([py, "/venv/bin/omnistereo", "design", "r.toml"])
    assert not _started_as_command([py, "-m", "pytest", "tests"])
    assert not _started_as_command([py, "-c", "import omnistereo"])
    assert not _started_as_command([py, "/venv/bin/pytest", "-m", "omnistereo.cli"])


def test_ray_init_never_replaces_the_commands_handlers():
    """What ``ray.init`` does to a driver's SIGTERM (a Python handler calling sys.exit(15),
    then the core worker's native one), faked: the command's handler is in place after."""
    from omnistereo.dataset.runner import _own_signals

    utils = types.SimpleNamespace(set_sigterm_handler=lambda h: signal.signal(signal.SIGTERM, h))
    ray = types.SimpleNamespace(_private=types.SimpleNamespace(utils=utils))
    setter = utils.set_sigterm_handler

    def mine(signum, frame):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, mine)
    try:
        with pytest.raises(KeyboardInterrupt):
            with _own_signals(ray):
                ray._private.utils.set_sigterm_handler(lambda s, f: sys.exit(s))
                os.kill(os.getpid(), signal.SIGTERM)  # during the init: held
                signal.signal(signal.SIGTERM, signal.SIG_DFL)  # the native handler's place
        assert signal.getsignal(signal.SIGTERM) is mine and utils.set_sigterm_handler is setter
    finally:
        signal.signal(signal.SIGTERM, old)


_LEAK = """
import os, sys
sys.path.insert(0, {root!r})
if sys.argv[1] == "quiet":
    from scenes.interrupts import quiet_resource_tracker
    quiet_resource_tracker()
import multiprocessing as mp
from _multiprocessing import sem_unlink
lock = mp.get_context("spawn").Lock()  # registered with the resource tracker
sem_unlink(lock._semlock.name)  # what a Ctrl-C in its own clean-up leaves: unlinked, registered
os._exit(1)  # as an interrupted command ends
"""


def test_the_resource_trackers_warnings_are_filtered():
    """A semaphore left registered (the 1-in-10 race of a Ctrl-C'd 2-worker run): the tracker
    warns of it on stderr, unless quietened as the dataset pool is; it is removed either way."""
    code = _LEAK.format(root=str(ROOT))
    runs = [
        subprocess.Popen([sys.executable, "-c", code, mode], stderr=subprocess.PIPE, text=True)
        for mode in ("loud", "quiet")
    ]
    loud, quiet = (
        types.SimpleNamespace(stderr=r.communicate()[1], returncode=r.returncode) for r in runs
    )
    assert "leaked semaphore" in loud.stderr  # the test sees the warning when it is there
    assert (quiet.returncode, quiet.stderr) == (1, "")
    quiet_resource_tracker()  # idempotent, and this process's own filters are untouched
    assert sys.warnoptions.count("ignore:resource_tracker:UserWarning") == 1

"""Faults while writing: processes killed mid-run (SIGINT, SIGKILL at several moments) and a
full disk. The promise (scenes/outputs.py): the --out path holds the earlier result whole or
the new one whole, never a mix; labels/report always describe the images beside them;
interrupted runs leave only dot-named temporaries, which the next run removes.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ROOM = ROOT / "scenes" / "examples" / "paper-room.toml"

#: seconds after the start at which a run is killed (import, render, write phases; on this
#: 2-core machine a render here takes ~1.2-2.5 s, an evaluate ~6 s, longer under load). Once
#: a run has ended on its own before its kill time, the later times cannot interrupt a run
#: either: the loop stops there and that run, a complete one after the killed ones, is the
#: test's last run (its result and the temporaries it removed are checked as the final run's)
RENDER_KILL_AFTER = (0.5, 1.5, 2.0, 2.5, 3.0, 4.0)
EVALUATE_KILL_AFTER = (1.0, 4.0, 7.0)


def _rig_json(size: int) -> str:
    cams = [
        {
            "name": name,
            "position": [x, -0.5, 1.0],
            "axis": [ax, 1.0, 0.0],
            "eccentricity": 2.0,
            "perspective_fov_deg": 60.0,
            "image_size": size,
        }
        for name, x, ax in (("left", -0.6, 0.5), ("right", 0.6, -0.5))
    ]
    return json.dumps({"method": "test", "cameras": cams})


def _cli(*argv, check: bool = True) -> subprocess.CompletedProcess:
    r = subprocess.run(
        [sys.executable, "-m", "omnistereo.cli", *map(str, argv)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    if check:
        assert r.returncode == 0, r.stderr
    return r


def _tree(d: Path) -> dict:
    """{relative path: sha256} of every file under ``d``."""
    return {
        str(p.relative_to(d)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(d.rglob("*"))
        if p.is_file()
    }


def _no_visible_temporaries(parent: Path, allowed: set[str]) -> None:
    extra = [p.name for p in parent.iterdir() if p.name not in allowed]
    assert all(n.startswith(".") for n in extra), extra


def _kill_run(argv, after: float, sig: int) -> bool:
    """Run the CLI, send ``sig`` after ``after`` seconds; True if it was sent (False: the run
    had ended on its own, exit 0)."""
    p = subprocess.Popen(
        [sys.executable, "-m", "omnistereo.cli", *map(str, argv)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    killed = False
    try:
        p.wait(timeout=after)
    except subprocess.TimeoutExpired:
        p.send_signal(sig)
        killed = True
    _, err = p.communicate(timeout=120)
    if not killed:
        assert (p.returncode, err) == (0, ""), (p.returncode, err)
    if sig in (signal.SIGINT, signal.SIGTERM):
        # a signal Python sees: exit 0 (it came after the work) or 1 with our one line; never
        # a traceback, an abort (-6: a native thread pool at interpreter exit) or a silent
        # default-disposition death (-2/-15) during the teardown
        assert (p.returncode, err) in ((0, ""), (1, "omnistereo: interrupted\n")), (
            p.returncode,
            err,
        )
    return killed


@pytest.fixture(scope="module")
def render_refs(tmp_path_factory):
    """Two complete renders of one rig, seeds 0 and 1 (same seed -> same bytes)."""
    d = tmp_path_factory.mktemp("render_refs")
    (d / "rig.json").write_text(_rig_json(400))
    for seed in (0, 1):
        _cli("render", d / "rig.json", "--spp", "32", "--seed", seed, "--out", d / f"s{seed}")
    return d


@pytest.mark.slow
@pytest.mark.parametrize(
    "sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL], ids=["SIGINT", "SIGTERM", "SIGKILL"]
)
def test_killed_render_leaves_the_earlier_or_the_new_result_whole(render_refs, tmp_path, sig):
    old, new = _tree(render_refs / "s0"), _tree(render_refs / "s1")
    assert old != new and "labels.json" in old
    out = tmp_path / "o"
    outcomes = []
    for after in RENDER_KILL_AFTER:
        shutil.rmtree(out, ignore_errors=True)
        shutil.copytree(render_refs / "s0", out)
        argv = ["render", render_refs / "rig.json", "--spp", "32", "--seed", "1", "--out", out]
        killed = _kill_run(argv, after, sig)
        now = _tree(out)
        assert now in (old, new), f"killed after {after} s: a mixed directory"
        outcomes.append("old" if now == old else "new")
        labels = json.loads((out / "labels.json").read_text())
        assert labels["render"]["seed"] == (0 if now == old else 1)
        _no_visible_temporaries(tmp_path, {"o"})
        if not killed:  # ended before `after`: so would every later run (see RENDER_KILL_AFTER)
            break
    print(f"render killed by {signal.Signals(sig).name} at {RENDER_KILL_AFTER} s: {outcomes}")
    assert outcomes[0] == "old"  # killed while starting: the test did interrupt a run
    if killed:
        if sig != signal.SIGKILL:  # a signal Python sees: the run cleaned up after itself
            assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]
        # the next complete run removes what the killed ones left
        _cli("render", render_refs / "rig.json", "--spp", "32", "--seed", "1", "--out", out)
    # else the last run above was that complete run
    assert _tree(out) == new
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]


@pytest.fixture(scope="module")
def evaluate_refs(tmp_path_factory):
    d = tmp_path_factory.mktemp("evaluate_refs")
    (d / "rig.json").write_text(_rig_json(320))
    for seed in (0, 1):
        _cli("evaluate", d / "rig.json", "--spp", "8", "--seed", seed, "--out", d / f"s{seed}")
    return d


def _evaluate_whole(out: Path, ref: Path, seed: int) -> bool:
    """``out`` is one complete evaluate result of ``seed``: the same files as the reference,
    the same render bytes, and a report that names that seed and those images."""
    if sorted(_tree(out)) != sorted(_tree(ref)):
        return False
    if _tree(out / "render") != _tree(ref / "render"):
        return False
    rep = json.loads((out / "report.json").read_text())
    labels = json.loads((out / "render" / "labels.json").read_text())
    return rep["seed"] == seed and labels["render"]["seed"] == seed


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["SIGINT", "SIGKILL"])
def test_killed_evaluate_leaves_the_earlier_or_the_new_result_whole(evaluate_refs, tmp_path, sig):
    out = tmp_path / "o"
    outcomes = []
    for after in EVALUATE_KILL_AFTER:
        shutil.rmtree(out, ignore_errors=True)
        shutil.copytree(evaluate_refs / "s0", out)
        before = _tree(out)
        argv = ["evaluate", evaluate_refs / "rig.json", "--spp", "8", "--seed", "1", "--out", out]
        killed = _kill_run(argv, after, sig)
        untouched = _tree(out) == before
        assert untouched or _evaluate_whole(out, evaluate_refs / "s1", 1), f"after {after} s"
        outcomes.append("old" if untouched else "new")
        _no_visible_temporaries(tmp_path, {"o"})
        if not killed:  # ended before `after`: the complete run after the killed ones
            break
    print(f"evaluate killed by {sig.name} at {EVALUATE_KILL_AFTER} s: {outcomes}")
    assert outcomes[0] == "old"
    if killed:  # else the last run above was the complete one
        _cli("evaluate", evaluate_refs / "rig.json", "--spp", "8", "--seed", "1", "--out", out)
    assert _evaluate_whole(out, evaluate_refs / "s1", 1)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]


# --- full disk ---------------------------------------------------------------------------------


@pytest.fixture
def small_disk(tmp_path):
    """A 1 MiB tmpfs (needs root and a kernel that lets us mount); unmounted afterwards."""
    if os.geteuid() != 0:
        pytest.skip("the full-disk test mounts a tmpfs: needs root")
    disk = tmp_path / "disk"
    disk.mkdir()
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=1m", "none", str(disk)], capture_output=True
    )
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({r.stderr.decode().strip()})")
    try:
        yield disk
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)


def _fill(disk: Path, leave: int) -> None:
    """Fill the disk up to ``leave`` bytes free."""
    st = os.statvfs(disk)
    free = st.f_bavail * st.f_frsize
    with open(disk / "filler", "wb") as f:
        f.write(b"\0" * max(0, free - leave))


@pytest.mark.slow
@pytest.mark.parametrize("command", ["render", "simulate", "design"])
def test_full_disk_is_one_line_exit_1_and_the_earlier_result_stays(small_disk, tmp_path, command):
    (tmp_path / "rig.json").write_text(_rig_json(64))
    out = small_disk / "o"
    if command == "render":
        argv = ["render", tmp_path / "rig.json", "--spp", "4", "--out", out]
    elif command == "simulate":
        argv = ["simulate", tmp_path / "rig.json", "--room", ROOM, "--step", "0.5", "--out", out]
    else:  # one file, not a directory
        argv = ["design", ROOM, "--method", "analytic", "--out", out]
    _cli(*argv)  # the earlier result, on a disk with room to spare
    before = _tree(out) if out.is_dir() else out.read_bytes()
    assert before
    _fill(small_disk, leave=2048)
    r = _cli(*argv, check=False)
    assert r.returncode == 1, r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
    assert "No space left" in r.stderr or "write failed" in r.stderr, r.stderr
    assert (_tree(out) if out.is_dir() else out.read_bytes()) == before  # the earlier result
    assert sorted(p.name for p in small_disk.iterdir()) == ["filler", "o"]  # nothing half-written


@pytest.mark.parametrize(
    "argv",
    [
        ["design", ROOM, "--method", "analytic", "--out", "{d}/rig.json"],
        ["render", "{t}/rig.json", "--spp", "1", "--out", "{d}/o"],
        ["simulate", "{t}/rig.json", "--room", ROOM, "--step", "0.5", "--out", "{d}/o"],
        ["evaluate", "{t}/rig.json", "--spp", "1", "--out", "{d}/o"],
    ],
    ids=["design", "render", "simulate", "evaluate"],
)
def test_read_only_out_is_exit_2_before_any_work(tmp_path, capsys, argv):
    """A read-only file system under --out (a tmpfs mounted ro; needs root)."""
    from omnistereo.cli import main

    if os.geteuid() != 0:
        pytest.skip("mounting a read-only tmpfs needs root")
    ro = tmp_path / "ro"
    ro.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=64k", "none", str(ro)])
    if r.returncode != 0:
        pytest.skip("cannot mount a tmpfs here")
    try:
        (tmp_path / "rig.json").write_text(_rig_json(64))
        args = [str(a).replace("{d}", str(ro)).replace("{t}", str(tmp_path)) for a in argv]
        assert main(args) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "cannot write" in err, err
        assert list(ro.iterdir()) == []
    finally:
        subprocess.run(["umount", "-l", str(ro)], check=False)


# --- signals: honoured from main's first instruction, always one line, never an abort ------

_RENDER_ARGV = ["render", "rig.json", "--spp", "1", "--out", "o"]
_INTERRUPT_AT_IMPORT = """
import importlib.abc, os, signal, sys
target = sys.argv.pop(1)
class Hook(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target_=None):
        if name == target:
            sys.meta_path.remove(self)
            os.kill(os.getpid(), signal.SIGINT)
        return None
sys.meta_path.insert(0, Hook())
from omnistereo.cli import main
sys.exit(main())
"""


@pytest.mark.parametrize(
    "module", ["scenes.outputs", "omnistereo.commands.render", "numpy", "drjit._drjit_ext"]
)
def test_sigint_during_the_imports_is_one_line(tmp_path, module):
    """A Ctrl-C while the command's modules load (they load inside main's handler), also
    while Dr.Jit's native module loads (the handler defers it until that import has finished:
    raised inside nanobind's module init it aborted the process, exit -6 or -11, about one
    run in 20 killed at 0.6 s; this row checks the deferred path still ends in one line)."""
    (tmp_path / "rig.json").write_text(_rig_json(32))
    r = subprocess.run(
        [sys.executable, "-c", _INTERRUPT_AT_IMPORT, module, *_RENDER_ARGV],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        timeout=120,
    )
    assert (r.returncode, r.stderr) == (1, "omnistereo: interrupted\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rig.json"]


class _InterruptedFinalizer:
    def __del__(self):  # Python cannot raise out of here: "Exception ignored in ..."
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(100):
            pass


def _fake_export(behaviour):
    def run(args):
        if behaviour == "finalizer":
            _InterruptedFinalizer()  # collected at once, the interrupt lands in __del__
            t = time.monotonic()
            while time.monotonic() - t < 5.0:  # re-delivered: it interrupts here
                pass
            return 0  # lost: main would still say "interrupted", but this test fails below
        try:
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(100):  # the handler runs at the next bytecode
                pass
        except KeyboardInterrupt:
            if behaviour == "swallow":  # a library's `except BaseException` (trimesh imports)
                return 0
            # what nanobind makes of a KeyboardInterrupt inside a plugin's constructor
            raise RuntimeError("[parser.cpp] while loading a plugin: KeyboardInterrupt") from None
        raise AssertionError("the signal did not interrupt")

    return run


@pytest.mark.parametrize("behaviour", ["swallow", "runtime_error", "finalizer"])
def test_an_interrupt_a_library_hides_is_still_interrupted(monkeypatch, capsys, behaviour):
    from omnistereo.cli import main
    from omnistereo.commands import export

    monkeypatch.setattr(export, "run", _fake_export(behaviour))
    t = time.monotonic()
    code = main(["export", "rig.json", "--format", "opencv", "--out", "x.yaml"])
    assert time.monotonic() - t < 4.0  # interrupted, not run to its end
    assert code == 1
    assert capsys.readouterr().err == "omnistereo: interrupted\n"
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored

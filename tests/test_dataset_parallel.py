"""Datasets in parallel (issue 16 item 1, issue 18's dead worker): fixed rigs (``room =`` and
``file =``) with 2 local workers and with Ray byte-identical to one worker; the spec's wire
form round-trips through the same validation for every rig source; a worker that cannot
start is one line within seconds; a SIGKILLed pool worker is survived (its samples redone).
Tiny sizes (64 px, 4 spp, 3 samples)."""

from __future__ import annotations

import contextlib
import filecmp
import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from omnistereo import dataset as ds
from omnistereo.dataset.spec import load_spec, spec_dict, spec_from_wire, spec_hash, spec_wire

ROOT = Path(__file__).resolve().parents[1]
ROOM = ROOT / "scenes" / "examples" / "paper-room.toml"

BASE = """
[dataset]
samples = {samples}
seed = 5
image_size = 64
spp = 4
outputs = ["png8", "depth"]
[rig]
{rig}
[scene]
clutter = 1
[scene.boards]
rows = 4
cols = 5
square = 0.15
distance = [1.5, 2.5]
"""


def _write(tmp: Path, rig: str, samples: int = 3, name: str = "spec.toml") -> Path:
    p = tmp / name
    p.write_text(BASE.format(samples=samples, rig=rig))
    return p


def _rig_file(tmp: Path) -> Path:
    """A rig JSON made from the room's design (what a user saves from ``design --out``)."""
    spec = load_spec(_write(tmp, f'room = "{ROOM}"', name="room.toml"))
    p = tmp / "rig.json"
    p.write_text(json.dumps(spec.fixed_rig))
    return p


def _small_example(tmp: Path) -> Path:
    """The lit, furnished stereo example as shipped, at a test's size (32 px, 1 sample, at
    most 8 spp in rounds of 2): the path tracer, the lights, the furniture, the optics and
    the denoiser all run, so their bytes are checked across workers and Ray."""
    text = (ROOT / "scenes" / "examples" / "dataset-stereo.toml").read_text()
    for old, new in (
        ("samples = 1000", "samples = 1"),
        ("image_size = 512", "image_size = 32"),
        ("\nspp = 8\n", "\nspp = 2\n"),
        ("max_spp = 32", "max_spp = 8"),
        ('# denoise = "fast"', 'denoise = "fast"'),  # its bytes across workers too
    ):
        assert old in text, old
        text = text.replace(old, new, 1)
    p = tmp / "example.toml"
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def specs(tmp_path_factory):
    d = tmp_path_factory.mktemp("specs")
    return {
        "random": _write(d, "cameras = [2, 3]\naxis = 'horizontal'", name="random.toml"),
        "room": _write(d, f'room = "{ROOM}"', name="room.toml"),
        "file": _write(d, f'file = "{_rig_file(d)}"', name="file.toml"),
        "example": _small_example(d),
    }


@pytest.fixture(scope="module")
def one_worker(specs, tmp_path_factory):
    """One-worker reference runs of the room and file specs."""
    d = tmp_path_factory.mktemp("ref")
    out = {}
    for k in ("room", "file", "example"):
        out[k] = d / k
        ds.generate(specs[k], out[k], workers=1, progress=False)
    return out


def _trees_equal(a: Path, b: Path) -> list[str]:
    fa = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    fb = sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    if fa != fb:
        return [str(x) for x in sorted(set(fa) ^ set(fb))]
    return [str(r) for r in fa if not filecmp.cmp(a / r, b / r, shallow=False)]


@pytest.mark.parametrize("source", ["random", "room", "file"])
def test_wire_form_round_trips_through_the_same_validation(specs, source):
    spec = load_spec(specs[source])
    back = spec_from_wire(spec_wire(spec))
    assert spec_dict(back) == spec_dict(spec)
    assert spec_hash(back) == spec_hash(spec)
    assert (back.fixed_rig is None) == (source == "random")
    # the full dump (defaults filled in) is what the old workers re-validated: for a fixed rig
    # it is refused ("axis applies to random rigs"), which is why workers get the wire form
    if source != "random":
        with pytest.raises(ValueError, match="applies to random rigs"):
            spec_from_wire(json.dumps(spec_dict(spec)))


@pytest.mark.slow
@pytest.mark.parametrize("source", ["room", "file", "example"])
def test_fixed_rig_two_workers_byte_identical(specs, one_worker, tmp_path, source):
    out = tmp_path / "W2"
    s = ds.generate(specs[source], out, workers=2, progress=False)
    assert s["made"] == (1 if source == "example" else 3)
    assert _trees_equal(out, one_worker[source]) == []
    assert ds.verify(out) == []


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="Ray extra not installed")
def test_fixed_rigs_with_ray_byte_identical(specs, one_worker, tmp_path):
    import ray

    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:  # one local Ray for both specs (it takes seconds to start)
        for source in ("room", "file", "example"):
            out = tmp_path / source
            s = ds.generate(specs[source], out, workers=2, engine="ray", progress=False)
            assert s["made"] == (1 if source == "example" else 3)
            assert _trees_equal(out, one_worker[source]) == [], source
    finally:
        ray.shutdown()


def _cli(args, env=None, **kw):
    e = dict(os.environ, PYTHONPATH=str(ROOT), **(env or {}))
    return subprocess.Popen(
        [sys.executable, "-m", "omnistereo.cli", "dataset", *map(str, args)],
        cwd=ROOT,
        env=e,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        **kw,
    )


def test_a_worker_that_cannot_start_is_one_line_within_seconds(specs, tmp_path):
    # a variant that cannot run: every worker's start-up fails (the main process picks no
    # variant with 2 workers); before, the pool respawned workers forever
    p = _cli(
        [specs["room"], "--out", tmp_path / "X", "--workers", "2", "--no-progress"],
        env={"OMNISTEREO_VARIANT": "no_such_variant"},
    )
    try:
        _, err = p.communicate(timeout=90)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        p.communicate()
        pytest.fail("the run hung on workers that cannot start")
    assert p.returncode == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "could not start" in lines[0], err


def _pool_workers(pid: int) -> list[int]:
    """The spawned pool workers of process ``pid`` (not its resource tracker)."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            cmd = (d / "cmdline").read_bytes()
        except (OSError, IndexError, ValueError):
            continue
        if ppid == pid and b"spawn_main" in cmd:
            out.append(int(d.name))
    return out


@pytest.mark.slow
def test_a_sigkilled_pool_worker_is_survived_byte_identical(specs, one_worker, tmp_path):
    out = tmp_path / "K"
    # first the whole command SIGKILLed after its first sample (kill + resume on a fixed rig)
    p = _cli([specs["file"], "--out", out, "--workers", "2", "--no-progress"])
    t_end = time.monotonic() + 120
    while p.poll() is None and time.monotonic() < t_end:
        if (out / "samples" / "0000000").is_dir():
            break
        time.sleep(0.02)
    os.killpg(p.pid, signal.SIGKILL)
    p.communicate()
    # then the resumed run loses one pool worker (what the OOM killer does)
    p = _cli([specs["file"], "--out", out, "--workers", "2", "--no-progress"])
    killed = None
    t_end = time.monotonic() + 120
    try:
        while p.poll() is None and time.monotonic() < t_end and killed is None:
            w = _pool_workers(p.pid)
            # a worker started: kill it (what the OOM killer does). The pool spawns workers on
            # demand, so with one sample left after the first kill there is only one to see
            # (waiting for two made the test fail "nothing was tested" on a quiet machine)
            # killed at once: with a warm kernel cache a 64 px sample takes well under the
            # 0.3 s this once waited, and a worker that has finished cannot be killed
            if w:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(w[0], signal.SIGKILL)
                    killed = w[0]
            time.sleep(0.01)
        _, err = p.communicate(timeout=180)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        p.communicate()
        pytest.fail("the run hung after a worker was killed")
    assert killed is not None, "no pool worker seen: nothing was tested"
    assert p.returncode == 0, err
    assert _trees_equal(out, one_worker["file"]) == []
    assert ds.verify(out) == []


def _descendants(pid: int) -> dict[int, str]:
    """{pid: start time} of every descendant of ``pid`` now."""
    t = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                f = (d / "stat").read_text().rsplit(")", 1)[1].split()
                t[int(d.name)] = (int(f[1]), f[19])
            except (OSError, IndexError, ValueError):
                pass
    kids, grew = {pid}, True
    while grew:
        grew = False
        for p, (pp, _) in t.items():
            if pp in kids and p not in kids:
                kids.add(p)
                grew = True
    return {p: t[p][1] for p in kids - {pid}}


def _alive(procs: dict[int, str]) -> list[int]:
    out = []
    for p, start in procs.items():
        try:
            f = (Path("/proc") / str(p) / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if f[19] == start and f[0] != "Z":
            out.append(p)
    return out


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="Ray extra not installed")
def test_a_sigkilled_ray_driver_leaves_no_ray_process(specs, tmp_path):
    p = _cli([specs["file"], "--out", tmp_path / "R", "--workers", "2", "--engine", "ray"])
    seen: dict[int, str] = {}
    t_end = time.monotonic() + 90
    while p.poll() is None and time.monotonic() < t_end:
        seen.update(_descendants(p.pid))
        if any(b"RuntimeEnvAgent" in _cmd(q) for q in seen) and len(seen) > 6:
            break
        time.sleep(0.2)
    assert p.poll() is None, "the run ended before the kill: nothing was tested"
    time.sleep(1.0)
    seen.update(_descendants(p.pid))
    p.kill()  # the driver only (its pool of Ray processes is left to the watcher)
    p.communicate()
    t_end = time.monotonic() + 25
    while _alive(seen) and time.monotonic() < t_end:
        time.sleep(0.2)
    left = {q: _cmd(q).replace(b"\x00", b" ")[-90:] for q in _alive(seen)}
    for q in left:  # do not leave them to the rest of the suite
        with contextlib.suppress(OSError):
            os.kill(q, signal.SIGKILL)
    assert left == {}


def _cmd(pid: int) -> bytes:
    try:
        return (Path("/proc") / str(pid) / "cmdline").read_bytes()
    except OSError:
        return b""


@pytest.mark.slow
def test_workers_that_keep_dying_fail_the_run_in_one_line(specs, tmp_path, monkeypatch):
    import threading

    from omnistereo.dataset import runner

    monkeypatch.setattr(runner, "POOL_RESTARTS", 0)  # read by this process, not the workers
    stop = threading.Event()
    killed = []

    def killer():
        while not stop.is_set() and not killed:
            w = _pool_workers(os.getpid())
            if len(w) == 2:
                time.sleep(0.5)
                os.kill(w[0], signal.SIGKILL)
                killed.append(w[0])
            time.sleep(0.05)

    th = threading.Thread(target=killer, daemon=True)
    th.start()
    out = tmp_path / "F"
    try:
        with pytest.raises(runner.WorkerFailed, match="died 1 times") as ei:
            ds.generate(specs["file"], out, workers=2, progress=False)
    finally:
        stop.set()
        th.join(5)
    assert killed and "\n" not in str(ei.value)
    assert _pool_workers(os.getpid()) == []  # the pool is gone, nothing left running
    s = ds.generate(specs["file"], out, workers=1, progress=False)  # and it resumes
    assert s["skipped"] + s["made"] == 3 and ds.verify(out) == []

"""``generate``: spec -> sample directories, resumable, on a local process pool or Ray.

Crash safety: the whole ``DIR`` is locked once (:func:`scenes.outputs.output_lock`);
``dataset.json`` (kind ``"dataset"``, the resolved spec, its hash, the target) is written
first, so every folder this tool starts is recognisably its own; each sample is built in a
temporary directory beside its final one and renamed into place when complete
(:func:`scenes.outputs.atomic_dir` with ``lock=False``); the manifest line follows the rename.
Samples are written in index order (results that finish early wait), so the manifest of a
resumed run equals an uninterrupted run's.

Resume: the writer's temporaries are deleted; complete samples whose files match
``meta.json``'s hashes are kept, the rest redone; the target never shrinks (``--limit 4`` then
``--limit 2`` keeps four samples); a folder holding anything that is not the dataset's (a stray
file or folder) is refused, never cleaned; a folder made from another spec is refused unless it
holds no finished sample (a spec error at sample 0, a kill before the first sample): then it is
restarted with the new spec.

Engines: ``local`` (default) is a pool of spawned processes, one Mitsuba per worker, the
variant chosen once per worker, the JIT warm across samples (one worker renders in this
process). A worker that cannot start fails the run at once (:class:`WorkerFailed`, one line);
a worker that dies (SIGKILL, the OOM killer) breaks the pool: the pool is restarted and the
lost samples redone, :data:`POOL_RESTARTS` times, then the run fails in one line. Workers die
with this process (``PR_SET_PDEATHSIG``) and ignore Ctrl-C (this process stops them).
``ray`` runs the same :func:`omnistereo.dataset.sample.make_sample` as Ray tasks (retried on
worker failure) on a local Ray or an existing cluster (``ray_address``). Workers receive the
spec's wire form (:func:`omnistereo.dataset.spec.spec_wire`), which passes the same validation.
"""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
import time
from collections.abc import Iterator
from pathlib import Path

from omnistereo.dataset.sample import ensure_variant, make_sample
from omnistereo.dataset.spec import (
    Spec,
    load_spec,
    spec_dict,
    spec_from_wire,
    spec_hash,
    spec_wire,
    versions,
)
from omnistereo.dataset.verify import (
    INFO,
    KIND,
    MANIFEST,
    SAMPLES,
    check_sample,
    is_temporary,
    manifest_line,
    read_info,
    sample_name,
    strays,
)
from scenes.errors import InputError
from scenes.interrupts import quiet_resource_tracker, sigint_held
from scenes.outputs import atomic_dir, atomic_file, check_output, checked, json_bytes, write_bytes

ENGINES = ("local", "ray")
#: Ray task retries when a worker dies
RAY_RETRIES = 3
#: local pool restarts after a worker died, before the run fails
POOL_RESTARTS = 3


class WorkerFailed(RuntimeError):
    """A worker could not start or kept dying: the run stops (one line, exit 1)."""


def import_trimesh() -> None:
    """Import trimesh with SIGINT/SIGTERM held back meanwhile (:func:`scenes.interrupts.deferred`):
    its ``except BaseException`` around its own imports would swallow the KeyboardInterrupt of
    a Ctrl-C that arrives during the import."""
    from scenes.interrupts import deferred

    with deferred():
        import trimesh  # noqa: F401


def needs_trimesh(spec: Spec) -> bool:
    """Whether samples of ``spec`` can hold clutter (the only use of trimesh in a sample)."""
    c = spec.scene.clutter
    return (c[1] if isinstance(c, tuple) else c) > 0


def _append(path: Path, data: bytes) -> None:
    with checked(path):
        with open(path, "ab") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())


# --- engines -------------------------------------------------------------------------


_worker: dict = {}


def _die_with_parent() -> None:
    """Linux: this process gets SIGKILL when its parent dies (no orphaned worker writing
    BrokenPipeError tracebacks into a dead terminal)."""
    import ctypes
    import signal

    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG


def _init_worker(wire: str, h: str, threads: int, parent: int) -> None:
    """Pool initializer: one Mitsuba per worker, variant chosen once, drjit's threads shared.
    A failure is kept and raised by every task (a failing initializer makes
    ``multiprocessing`` respawn workers forever)."""
    import signal

    _die_with_parent()
    if os.getppid() != parent:  # the parent died before the death signal was armed
        os._exit(1)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops the pool on Ctrl-C
    try:
        import drjit as dr

        dr.set_thread_count(max(1, threads))
        spec = spec_from_wire(wire)
        ensure_variant(spec.dataset.mode)
        if needs_trimesh(spec):
            import_trimesh()
        _worker.update(spec=spec, hash=h)
    except BaseException as err:
        _worker["error"] = f"{type(err).__name__}: {' '.join(str(err).split())}"


def _pool_task(index: int) -> tuple[int, dict]:
    if "error" in _worker:
        raise WorkerFailed(f"a dataset worker could not start ({_worker['error']})")
    return index, make_sample(_worker["spec"], index, _worker["hash"])


def _stop(pool) -> None:
    """Stop a pool now: cancel what waits, end the workers (their samples are redone)."""
    procs = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        with contextlib.suppress(Exception):
            p.terminate()
    for p in procs:
        with contextlib.suppress(Exception):
            p.join(5)
    # its manager thread closes the queues and drops their semaphores: let it finish, so
    # that no semaphore is half cleaned (unlinked, not yet unregistered) when an interrupted
    # command ends with os._exit (the resource tracker then warned of "leaked semaphores")
    thread = getattr(pool, "_executor_manager_thread", None)
    if thread is not None:
        with contextlib.suppress(Exception):
            thread.join(5)


def _local(spec: Spec, h: str, indices: list[int], workers: int) -> Iterator[tuple[int, dict]]:
    if workers <= 1:
        ensure_variant(spec.dataset.mode)
        for i in indices:
            yield i, make_sample(spec, i, h)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    wire = spec_wire(spec)
    threads = max(1, (os.cpu_count() or 1) // workers)
    quiet_resource_tracker()
    ctx = mp.get_context("spawn")  # a fresh Mitsuba per worker (no forked JIT state)
    window = max(2, 2 * workers)
    pos, deaths = 0, 0
    while pos < len(indices):
        pool = ProcessPoolExecutor(
            workers,
            mp_context=ctx,
            initializer=_init_worker,
            initargs=(wire, h, threads, os.getpid()),
        )
        try:
            futs: dict[int, object] = {}
            nxt = pos
            broken = False
            while pos < len(indices):
                while nxt < len(indices) and len(futs) < window:
                    with sigint_held():  # a worker starts here: it must never see a Ctrl-C
                        futs[indices[nxt]] = pool.submit(_pool_task, indices[nxt])
                    nxt += 1
                i = indices[pos]
                try:
                    res = futs.pop(i).result()
                except BrokenProcessPool:
                    broken = True
                    break
                pos += 1
                yield res
            if broken:
                deaths += 1
                if deaths > POOL_RESTARTS:
                    raise WorkerFailed(
                        f"dataset workers died {deaths} times (killed, or out of memory?) "
                        f"at sample {sample_name(indices[pos])}: giving up"
                    )
        finally:
            _stop(pool)


#: seconds to wait for an existing Ray cluster's port before giving up
RAY_CONNECT_TIMEOUT_S = 5.0


def ray_preflight(address: str | None) -> None:
    """Before anything is written: Ray is installed and ``address`` (``HOST:PORT`` or
    ``ray://HOST:PORT``; ``auto`` is left to Ray) answers on its port. (``ray.init`` keeps
    retrying an unreachable address for minutes.)"""
    import importlib.util
    import socket

    if importlib.util.find_spec("ray") is None:
        raise InputError("--engine ray needs Ray: pip install -e '.[ray]' (or use --engine local)")
    if address is None or address == "auto":
        return
    hostport = address.split("://", 1)[-1]
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise InputError(f"--ray-address must be HOST:PORT (or ray://HOST:PORT), got {address!r}")
    try:
        socket.create_connection((host, int(port)), timeout=RAY_CONNECT_TIMEOUT_S).close()
    except OSError as err:
        raise InputError(f"cannot reach Ray at {address} ({err.strerror or err})") from None


def _ray_get(ray, ref, index: int):
    """``ray.get`` with a task's own exception re-raised as itself (an InputError stays one)
    and a lost worker as one :class:`WorkerFailed` line."""
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as err:
        cause = getattr(err, "cause", None)
        if isinstance(cause, Exception):
            raise cause from None
        raise WorkerFailed(
            f"sample {sample_name(index)} failed in Ray ({type(err).__name__})"
        ) from None
    except ray.exceptions.RayError as err:
        raise WorkerFailed(
            f"sample {sample_name(index)}: a Ray worker died {RAY_RETRIES + 1} times "
            f"({type(err).__name__}): giving up"
        ) from None


@contextlib.contextmanager
def _own_signals(ray):
    """Keep this process's SIGINT/SIGTERM handlers across ``ray.init``: Ray installs a Python
    SIGTERM handler that calls ``sys.exit(15)`` (the run ended as exit 15, the command's
    "interrupted" lost) and its core worker a native one (a 7-line "SIGTERM received ... PC: @"
    dump, then -15). Ray's Python handler is not installed at all; a signal during the
    block is held (:func:`scenes.interrupts.deferred`) and delivered after it, once the
    handlers in place before are installed again (which also replaces the native one)."""
    from scenes.interrupts import deferred

    utils = getattr(getattr(ray, "_private", None), "utils", None)
    setter = getattr(utils, "set_sigterm_handler", None)
    if setter is not None:
        utils.set_sigterm_handler = lambda handler: None
    try:
        with deferred():
            yield
    finally:
        if setter is not None:
            utils.set_sigterm_handler = setter


def _ray(spec: Spec, h: str, indices: list[int], workers: int, address: str | None):
    import ray

    wire = spec_wire(spec)
    started = False
    if not ray.is_initialized():
        # "local": a new local Ray of --workers CPUs, never one a "ray start" left running
        # (on loopback: a local Ray talks to nothing beyond this machine)
        kw = (
            {"address": address}
            if address
            else {"address": "local", "num_cpus": max(1, workers), "_node_ip_address": "127.0.0.1"}
        )
        import omnistereo.dataset.reaper as reaper

        watcher = None if address else reaper.start()  # a local Ray: its agents die with us
        try:
            with _own_signals(ray):
                # WARNING: no "Started a local Ray instance" line on stderr (stderr is for errors)
                ray.init(
                    include_dashboard=False,
                    log_to_driver=False,
                    logging_level=logging.WARNING,
                    **kw,
                )
        except Exception as err:  # a bad address, no cluster there
            reaper.stop(watcher)
            raise InputError(f"cannot start or reach Ray ({str(err).splitlines()[0]})") from None
        started = True
    try:
        task = ray.remote(num_cpus=1, max_retries=RAY_RETRIES)(_ray_task)
        window = max(2, 2 * workers)
        pending: dict[int, object] = {}
        it = iter(indices)
        for i in it:
            pending[i] = task.remote(wire, h, i)
            if len(pending) >= window:
                break
        for i in indices:
            files = _ray_get(ray, pending.pop(i), i)
            for j in it:
                pending[j] = task.remote(wire, h, j)
                break
            yield i, files
    finally:
        if started:
            ray.shutdown()
            reaper.stop(watcher)


def _ray_task(wire: str, h: str, index: int) -> dict:
    """One sample in a Ray worker (the worker process keeps its Mitsuba variant and JIT)."""
    return make_sample(spec_from_wire(wire), index, h)


# --- generate -----------------------------------------------------------------------------


def _clean_temporaries(out: Path) -> int:
    """Delete the writer's own named temporaries (top level and in ``samples/``)."""
    n = 0
    places = [(out, True)]
    if (out / SAMPLES).is_dir() and not (out / SAMPLES).is_symlink():
        places.append((out / SAMPLES, False))
    for where, top in places:
        for p in where.iterdir():
            if not is_temporary(p.name, top):
                continue
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p, ignore_errors=True)
            else:
                with contextlib.suppress(OSError):
                    p.unlink()
            n += 1
    return n


def _holds_nothing(out: Path) -> bool:
    """True when ``out`` holds no finished sample: only an empty manifest, a ``samples/``
    with at most the writer's temporaries, ``dataset.json`` and temporaries (what a run that
    failed or was killed before its first sample leaves)."""
    for p in out.iterdir():
        if p.name == INFO or is_temporary(p.name, top=True):
            continue
        if p.name == MANIFEST and p.is_file() and not p.is_symlink() and p.stat().st_size == 0:
            continue
        if p.name == SAMPLES and p.is_dir() and not p.is_symlink():
            if all(is_temporary(q.name, top=False) for q in p.iterdir()):
                continue
        return False
    return True


def _existing(out: Path, h: str, overwrite: bool = False) -> dict | None:
    """The dataset already in ``out`` that this run resumes (None: start afresh); refuse a
    folder that is not this tool's or holds samples of another spec (``overwrite``: a dataset
    of another spec, and nothing else in the folder, is deleted to start afresh)."""
    if not out.is_dir():
        return None
    info = read_info(out)  # InputError when dataset.json is not ours
    if info is None:
        if _holds_nothing(out):
            return None
        raise InputError(f"{out}: exists, is not empty and holds no {INFO}: choose another --out")
    if info.get("spec_hash") != h:
        if _holds_nothing(out):  # the earlier run made nothing: restart with this spec
            return None
        if overwrite:
            bad = strays(out)
            if bad:
                raise InputError(
                    f"{out}: {bad[0]}; --overwrite deletes only a dataset (nothing was changed)"
                )
            if (out / SAMPLES).is_dir():
                shutil.rmtree(out / SAMPLES)
            with contextlib.suppress(FileNotFoundError):
                (out / MANIFEST).unlink()
            return None
        raise InputError(
            f"{out}: made from a different spec (hash {str(info.get('spec_hash'))[:12]}, this "
            f"spec {h[:12]}): choose another --out, or --overwrite to replace it"
        )
    bad = strays(out)
    if bad:
        raise InputError(f"{out}: {bad[0]}; move it away, then run again (nothing was changed)")
    return info


def generate(
    spec_path,
    out,
    *,
    workers: int = 1,
    engine: str = "local",
    ray_address: str | None = None,
    limit: int | None = None,
    progress: bool = True,
    spec: Spec | None = None,
    overwrite: bool = False,
) -> dict:
    """Make (or resume) the dataset of ``spec_path`` in ``out``; return the summary
    (``overwrite``: replace a dataset of another spec there instead of refusing)."""
    from scenes.outputs import output_lock

    if engine not in ENGINES:
        raise InputError(f"unknown engine {engine!r} (local or ray)")
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= 256:
        raise InputError(f"--workers must be in 1..256, got {workers!r}")
    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, int) or limit < 1):
        raise InputError(f"--limit must be a positive integer, got {limit!r}")
    if ray_address is not None and engine != "ray":
        raise InputError("--ray-address needs --engine ray")
    spec = spec if spec is not None else load_spec(spec_path)
    if engine == "ray":
        ray_preflight(ray_address)
    if needs_trimesh(spec):  # before the first sample: a Ctrl-C during it is not swallowed
        import_trimesh()
    h = spec_hash(spec)
    asked = spec.dataset.samples if limit is None else min(limit, spec.dataset.samples)
    out = check_output(out, want_dir=True, kind="dataset", inputs=(spec_path,))
    t0 = time.perf_counter()
    with checked(out):  # the folder first, so that its identity is locked too
        out.mkdir(parents=True, exist_ok=True)
    with output_lock(out):
        info = _existing(out, h, overwrite)
        cleaned = _clean_temporaries(out) if out.is_dir() else 0
        # a smaller --limit never shrinks the dataset: the target is the largest asked for
        recorded = info.get("target") if info else 0
        if isinstance(recorded, bool) or not isinstance(recorded, int):
            recorded = 0  # an edited target: samples above what is asked then count as strays
        target = max(asked, min(recorded, spec.dataset.samples))
        new_info = {
            "kind": KIND,
            "spec": spec_dict(spec),
            "spec_hash": h,
            "samples": spec.dataset.samples,
            "target": target,
            "versions": versions(),
        }
        with atomic_file(out / INFO, lock=False) as tmp:  # first: the folder is ours from now
            write_bytes(tmp, json_bytes(new_info))
        samples = out / SAMPLES
        with checked(samples):
            samples.mkdir(exist_ok=True)
        done, redo, todo = [], [], []
        for i in range(target):
            d = samples / sample_name(i)
            if d.exists() or d.is_symlink():
                if not check_sample(d, i, h, spec.dataset.seed):
                    done.append(i)
                    continue
                if d.is_symlink():
                    d.unlink()
                else:
                    shutil.rmtree(d)
                redo.append(i)
            todo.append(i)
        # the manifest: rebuilt from the complete samples (a kill may have cut its last line
        # or come between a rename and its line), then appended in index order
        lines = b"".join(
            manifest_line(i, (samples / sample_name(i) / "meta.json").read_bytes()) for i in done
        )
        man = out / MANIFEST
        if man.is_symlink() or not man.is_file() or man.read_bytes() != lines:
            with atomic_file(man, lock=False) as tmp:
                write_bytes(tmp, lines)
        if engine == "ray":
            stream = _ray(spec, h, todo, workers, ray_address)
        else:
            stream = _local(spec, h, todo, workers)
        made = 0
        t_start = time.perf_counter()
        try:
            with _progress(progress, len(todo), len(done)) as advance:
                for i, files in stream:
                    with atomic_dir(samples / sample_name(i), lock=False) as tmp:
                        for name, data in files.items():
                            write_bytes(tmp / name, data)
                    _append(man, manifest_line(i, files["meta.json"]))
                    made += 1
                    advance()
        finally:
            stream.close()  # stop the workers now (Ctrl-C, a failed sample)
        seconds = time.perf_counter() - t_start
        if made and done and min(todo) < max(done):
            # redone or missing samples were appended after later ones: sort, whole
            import json

            recs = man.read_bytes().splitlines(keepends=True)
            recs.sort(key=lambda line: json.loads(line)["index"])
            with atomic_file(man, lock=False) as tmp:
                write_bytes(tmp, b"".join(recs))
    return {
        "out": str(out),
        "manifest": str(man),
        "target": target,
        "made": made,
        "skipped": len(done),
        "redone": len(redo),
        "temporaries_removed": cleaned,
        "seconds": seconds,
        "seconds_total": time.perf_counter() - t0,
        "samples_per_s": made / seconds if seconds > 0 and made else 0.0,
        "engine": engine,
        "workers": workers,
        "spec_hash": h,
    }


@contextlib.contextmanager
def _progress(enabled: bool, total: int, skipped: int):
    if not enabled or total == 0:
        yield lambda: None
        return
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    class _Rate(TextColumn):
        def render(self, task):
            speed = task.finished_speed or task.speed
            return super().render(task) if speed is None else f"{speed:.2f} samples/s"

    cols = (
        TextColumn("[bold]dataset"),
        BarColumn(),
        MofNCompleteColumn(),
        _Rate("- samples/s"),
        TextColumn("ETA"),
        TimeRemainingColumn(),
        TimeElapsedColumn(),
    )
    with Progress(*cols, transient=False) as prog:
        task = prog.add_task("dataset", total=total)
        yield lambda: prog.advance(task)

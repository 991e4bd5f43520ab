"""Datasets: ``generate`` (spec -> sample directories, resumable, local or Ray), ``verify``
and the loader :class:`Dataset` (numpy arrays and metadata; no deep-learning dependency).

Layout::

    DIR/dataset.json          spec (resolved), spec hash, counts, versions
    DIR/manifest.jsonl        one line per finished sample, appended + fsynced after its rename
    DIR/samples/0000000/      <camera>.png, AOVs, labels.json, rig.json, camera files, meta.json

Crash safety: the whole ``DIR`` is locked once (:func:`scenes.outputs.output_lock`); each
sample is built in a temporary directory beside its final one and renamed into place when
complete (:func:`scenes.outputs.atomic_dir` with ``lock=False``); the manifest line follows the
rename. Samples are written in index order (results that finish early wait), so the manifest
of a resumed run equals an uninterrupted run's. Resume: temporaries are deleted, complete
samples whose files match ``meta.json``'s hashes are skipped, the rest redone; a ``DIR`` made
from another spec is refused.

Engines: ``local`` (default) is a process pool, one Mitsuba per worker, the variant chosen
once per worker, the JIT warm across samples (one worker renders in this process); ``ray``
runs the same :func:`render.dataset.make_sample` as Ray tasks (retried on worker failure) on a
local Ray or an existing cluster (``ray_address``).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from render.dataset import Spec, load_spec, make_sample, spec_dict, spec_hash, versions
from scenes.errors import InputError
from scenes.outputs import (
    atomic_dir,
    atomic_file,
    check_output,
    checked,
    json_bytes,
    output_lock,
    write_bytes,
)

ENGINES = ("local", "ray")
MANIFEST = "manifest.jsonl"
INFO = "dataset.json"
#: Ray task retries when a worker dies
RAY_RETRIES = 3


def sample_name(index: int) -> str:
    return f"{int(index):07d}"


# --- checking samples ----------------------------------------------------------------


def check_sample(d: Path, index: int, h: str | None = None) -> list[str]:
    """Problems of one sample directory (empty list: complete and every hash matches)."""
    if not d.is_dir():
        return [f"{d.name}: missing"]
    try:
        meta = json.loads((d / "meta.json").read_bytes())
    except (OSError, ValueError) as err:
        return [f"{d.name}/meta.json: unreadable ({type(err).__name__})"]
    bad = []
    if meta.get("index") != index:
        bad.append(f"{d.name}/meta.json: index {meta.get('index')!r}, expected {index}")
    if h is not None and meta.get("spec_hash") != h:
        bad.append(f"{d.name}: made from another spec")
    want = meta.get("sha256") or {}
    have = {p.name for p in d.iterdir()} - {"meta.json"}
    for name in sorted(set(want) - have):
        bad.append(f"{d.name}/{name}: missing")
    for name in sorted(have - set(want)):
        bad.append(f"{d.name}/{name}: not in meta.json")
    for name in sorted(set(want) & have):
        try:
            got = hashlib.sha256((d / name).read_bytes()).hexdigest()
        except OSError:
            got = None
        if got != want[name]:
            bad.append(f"{d.name}/{name}: sha256 mismatch")
    return bad


def _manifest_line(index: int, meta_bytes: bytes) -> bytes:
    meta = json.loads(meta_bytes)
    line = {
        "index": int(index),
        "dir": f"samples/{sample_name(index)}",
        "sample_seed": meta["sample_seed"],
        "meta_sha256": hashlib.sha256(meta_bytes).hexdigest(),
        "files": len(meta["sha256"]) + 1,
    }
    return (json.dumps(line, sort_keys=True) + "\n").encode()


def _append(path: Path, data: bytes) -> None:
    with checked(path):
        with open(path, "ab") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())


# --- engines -------------------------------------------------------------------------


_worker: dict = {}


def _init_worker(spec_json: str, h: str, threads: int) -> None:
    """Pool initializer: one Mitsuba per worker, variant chosen once, drjit's threads shared."""
    import drjit as dr

    from render.dataset import _spec_from_json, ensure_variant

    dr.set_thread_count(max(1, threads))
    spec = _spec_from_json(spec_json)
    ensure_variant(spec.dataset.mode)
    _worker.update(spec=spec, hash=h)


def _pool_task(index: int) -> tuple[int, dict]:
    return index, make_sample(_worker["spec"], index, _worker["hash"])


def _local(spec: Spec, h: str, indices: list[int], workers: int) -> Iterator[tuple[int, dict]]:
    if workers <= 1:
        from render.dataset import ensure_variant

        ensure_variant(spec.dataset.mode)
        for i in indices:
            yield i, make_sample(spec, i, h)
        return
    import multiprocessing as mp

    text = json.dumps(spec_dict(spec), sort_keys=True)
    threads = max(1, (os.cpu_count() or 1) // workers)
    ctx = mp.get_context("spawn")  # a fresh Mitsuba per worker (no forked JIT state)
    with ctx.Pool(workers, initializer=_init_worker, initargs=(text, h, threads)) as pool:
        yield from pool.imap(_pool_task, indices, chunksize=1)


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


def _ray(spec: Spec, h: str, indices: list[int], workers: int, address: str | None):
    import ray

    text = json.dumps(spec_dict(spec), sort_keys=True)
    started = False
    if not ray.is_initialized():
        # "local": a new local Ray of --workers CPUs, never one a "ray start" left running
        # (on loopback: a local Ray talks to nothing beyond this machine)
        kw = (
            {"address": address}
            if address
            else {"address": "local", "num_cpus": max(1, workers), "_node_ip_address": "127.0.0.1"}
        )
        try:
            ray.init(include_dashboard=False, log_to_driver=False, **kw)
        except Exception as err:  # a bad address, no cluster there
            raise InputError(f"cannot start or reach Ray ({str(err).splitlines()[0]})") from None
        started = True
    try:
        task = ray.remote(num_cpus=1, max_retries=RAY_RETRIES)(_ray_task)
        window = max(2, 2 * workers)
        pending: dict[int, object] = {}
        it = iter(indices)
        order = list(indices)
        nxt = 0
        for i in it:
            pending[i] = task.remote(text, h, i)
            if len(pending) >= window:
                break
        while nxt < len(order):
            i = order[nxt]
            files = ray.get(pending.pop(i))
            nxt += 1
            for j in it:
                pending[j] = task.remote(text, h, j)
                break
            yield i, files
    finally:
        if started:
            ray.shutdown()


def _ray_task(spec_json: str, h: str, index: int) -> dict:
    """One sample in a Ray worker (the worker process keeps its Mitsuba variant and JIT)."""
    from render.dataset import _spec_from_json

    return make_sample(_spec_from_json(spec_json), index, h)


# --- generate -----------------------------------------------------------------------------


def _read_info(out: Path) -> dict | None:
    p = out / INFO
    if not p.exists():
        return None
    try:
        return json.loads(p.read_bytes())
    except (OSError, ValueError):
        raise InputError(f"{p}: unreadable; not a dataset directory this tool made") from None


def _clean_temporaries(samples: Path) -> int:
    n = 0
    for p in samples.glob(".*"):
        if ".tmp-" in p.name or ".old-" in p.name or p.name.endswith(".lock"):
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p, ignore_errors=True)
            else:
                with contextlib.suppress(OSError):
                    p.unlink()
            n += 1
    return n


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
) -> dict:
    """Make (or resume) the dataset of ``spec_path`` in ``out``; return the summary."""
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
    h = spec_hash(spec)
    target = spec.dataset.samples if limit is None else min(limit, spec.dataset.samples)
    out = check_output(out, want_dir=True, kind="dataset")
    t0 = time.perf_counter()
    with output_lock(out):
        info = _read_info(out) if out.is_dir() else None
        if info is None and out.is_dir() and any(out.iterdir()):
            raise InputError(
                f"{out}: exists, is not empty and holds no {INFO}: choose another --out"
            )
        if info is not None and info.get("spec_hash") != h:
            raise InputError(
                f"{out}: made from a different spec (hash {str(info.get('spec_hash'))[:12]}, this "
                f"spec {h[:12]}): choose another --out"
            )
        samples = out / "samples"
        with checked(samples):
            samples.mkdir(parents=True, exist_ok=True)
        new_info = {
            "spec": spec_dict(spec),
            "spec_hash": h,
            "samples": spec.dataset.samples,
            "target": max(target, int(info.get("target", 0)) if info else 0),
            "versions": versions(),
        }
        with atomic_file(out / INFO, lock=False) as tmp:
            write_bytes(tmp, json_bytes(new_info))
        cleaned = _clean_temporaries(samples)
        done, redo, todo = [], [], []
        for i in range(target):
            d = samples / sample_name(i)
            if d.exists():
                if not check_sample(d, i, h):
                    done.append(i)
                    continue
                shutil.rmtree(d, ignore_errors=True)
                redo.append(i)
            todo.append(i)
        # the manifest: rebuilt from the complete samples (a kill may have cut its last line
        # or come between a rename and its line), then appended in index order
        lines = b"".join(
            _manifest_line(i, (samples / sample_name(i) / "meta.json").read_bytes())
            for i in sorted(done)
        )
        man = out / MANIFEST
        if not man.exists() or man.read_bytes() != lines:
            with atomic_file(man, lock=False) as tmp:
                write_bytes(tmp, lines)
        if engine == "ray":
            stream = _ray(spec, h, todo, workers, ray_address)
        else:
            stream = _local(spec, h, todo, workers)
        made = 0
        t_start = time.perf_counter()
        with _progress(progress, len(todo), len(done)) as advance:
            for i, files in stream:
                with atomic_dir(samples / sample_name(i), lock=False) as tmp:
                    for name, data in files.items():
                        write_bytes(tmp / name, data)
                _append(man, _manifest_line(i, files["meta.json"]))
                made += 1
                advance()
        seconds = time.perf_counter() - t_start
        if redo and made:  # redone samples were appended after later ones: sort, whole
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


# --- verify -------------------------------------------------------------------------------


def verify(out) -> list[str]:
    """Every problem of a dataset directory (empty list: complete and intact)."""
    out = Path(out)
    info = _read_info(out) if out.is_dir() else None
    if info is None:
        return [f"{out}: no {INFO} (not a dataset directory)"]
    h = info.get("spec_hash")
    target = int(info.get("target", info.get("samples", 0)))
    samples = out / "samples"
    bad = []
    for i in range(target):
        bad += check_sample(samples / sample_name(i), i, h)
    man = out / MANIFEST
    try:
        text = man.read_bytes().decode()
    except (OSError, UnicodeDecodeError):
        return [*bad, f"{MANIFEST}: unreadable"]
    seen = {}
    for n, line in enumerate(text.splitlines(), 1):
        try:
            rec = json.loads(line)
            seen[int(rec["index"])] = rec
        except (ValueError, KeyError, TypeError):
            bad.append(f"{MANIFEST}: line {n} is not a manifest record")
    for i in range(target):
        rec = seen.get(i)
        if rec is None:
            bad.append(f"{MANIFEST}: no line for sample {sample_name(i)}")
            continue
        m = samples / sample_name(i) / "meta.json"
        if m.exists() and hashlib.sha256(m.read_bytes()).hexdigest() != rec.get("meta_sha256"):
            bad.append(f"{MANIFEST}: sample {sample_name(i)} does not match its line")
    extra = sorted(p.name for p in samples.iterdir()) if samples.is_dir() else []
    for name in extra:
        if not (name.isdigit() and len(name) == 7 and int(name) < target):
            bad.append(f"samples/{name}: not a sample of this dataset")
    return bad


# --- loader -------------------------------------------------------------------------------


def _read_image(path: Path) -> np.ndarray:
    if path.suffix == ".exr":
        import mitsuba as mi

        if mi.variant() is None:
            mi.set_variant("scalar_rgb")
        return np.array(mi.Bitmap(str(path)), dtype=np.float32)
    import cv2

    a = cv2.imdecode(np.fromfile(str(path), np.uint8), cv2.IMREAD_UNCHANGED)
    if a is None:
        raise InputError(f"{path}: not a readable image")
    if a.ndim == 3 and a.shape[2] == 3:
        a = cv2.cvtColor(a, cv2.COLOR_BGR2RGB)
    return a


class Dataset:
    """A dataset directory as a sequence of samples.

    ``Dataset(DIR)[i]`` is a dict: ``index``, ``labels`` (labels.json), ``meta``, ``rig``
    (rig.json as a dict), ``cameras`` (names), and per camera ``images[cam]`` ((W, W, 3)
    uint8/uint16 RGB or float32 EXR), ``depth[cam]`` ((W, W) float32 metres, NaN where
    nothing was hit), ``position[cam]``, ``normal[cam]`` ((W, W, 3) float32),
    ``instance[cam]`` ((W, W) uint16), each present when the dataset wrote it. ``uv`` holds
    the observations as arrays: ``uv[cam][board]`` (n, 2) float64 with NaN where unseen.
    Only complete samples listed in the manifest are indexed (``verify=True`` also checks
    every hash when opening).
    """

    def __init__(self, root, verify: bool = False):
        self.root = Path(root)
        info = _read_info(self.root) if self.root.is_dir() else None
        if info is None:
            raise InputError(f"{self.root}: not a dataset directory (no {INFO})")
        self.info = info
        if verify:
            bad = globals()["verify"](self.root)
            if bad:
                raise InputError(f"{self.root}: {len(bad)} problems, first: {bad[0]}")
        idx = set()
        man = self.root / MANIFEST
        if man.exists():
            for line in man.read_text().splitlines():
                with contextlib.suppress(ValueError, KeyError, TypeError):
                    idx.add(int(json.loads(line)["index"]))
        self.indices = sorted(i for i in idx if (self.root / "samples" / sample_name(i)).is_dir())

    def __len__(self) -> int:
        return len(self.indices)

    def __iter__(self):
        for k in range(len(self)):
            yield self[k]

    def sample_dir(self, k: int) -> Path:
        return self.root / "samples" / sample_name(self.indices[k])

    def __getitem__(self, k: int) -> dict:
        if not -len(self) <= k < len(self):
            raise IndexError(k)
        d = self.sample_dir(k % len(self))
        labels = json.loads((d / "labels.json").read_text())
        meta = json.loads((d / "meta.json").read_text())
        cams = list(labels["cameras"])
        out = {
            "index": meta["index"],
            "labels": labels,
            "meta": meta,
            "rig": json.loads((d / "rig.json").read_text()),
            "cameras": cams,
            "images": {},
        }
        for cam in cams:
            out["images"][cam] = _read_image(d / labels["cameras"][cam]["image"])
            for key in ("depth", "position", "normal"):
                p = d / f"{cam}_{key}.exr"
                if p.exists():
                    a = _read_image(p)
                    a = a[..., 0] if key == "depth" and a.ndim == 3 else a
                    if key == "depth":
                        a = np.where(a > 0, a, np.nan).astype(np.float32)
                    out.setdefault(key, {})[cam] = a
            p = d / f"{cam}_instance.png"
            if p.exists():
                out.setdefault("instance", {})[cam] = _read_image(p)
        out["uv"] = {
            cam: {
                b: np.array([[np.nan, np.nan] if q is None else q for q in pts], dtype=float)
                for b, pts in per.items()
            }
            for cam, per in labels["observations"].items()
        }
        return out

"""The dataset folder's layout and :func:`verify`: everything a dataset claims, checked.

Layout::

    DIR/dataset.json          "kind": "dataset", spec (resolved), spec hash, target, versions
    DIR/manifest.jsonl        one line per finished sample, in index order
    DIR/samples/0000000/      the sample's files and meta.json (sha256 of every other file)

What :func:`verify` checks: ``dataset.json`` is the tool's (kind, spec, a spec hash that is the
hash of the recorded spec, a target within the spec's samples); every sample ``0 .. target-1``
is a real directory of regular files (no symlinks) whose ``meta.json`` names its index, the
seed of that index and the spec hash, and lists every other file with its sha256; the manifest
holds exactly one line per sample, in index order, each equal to the line the writer derives
from that sample's ``meta.json`` (index, dir, seed, file count, meta hash); anything else in
``DIR`` or ``samples/`` is reported as stray (never deleted). Only the writer's own named
temporaries (``.NAME.tmp-PID-HEX`` / ``.NAME.old-PID-HEX`` of the atomic writers) are ignored.
"""

from __future__ import annotations

import hashlib
import json
import re
import stat
from pathlib import Path

from scenes.errors import InputError

MANIFEST = "manifest.jsonl"
INFO = "dataset.json"
SAMPLES = "samples"
#: the result kind recorded in dataset.json (scenes.outputs' replace rule reads it)
KIND = "dataset"
_TEMP = re.compile(r"^\.(?P<name>.+)\.(tmp|old)-\d+-[0-9a-f]{8}$")


def sample_name(index: int) -> str:
    return f"{int(index):07d}"


def is_temporary(name: str, top: bool) -> bool:
    """A temporary of the dataset writer: ``.dataset.json`` / ``.manifest.jsonl`` ones at the
    top, ``.0000123`` ones in ``samples/``."""
    m = _TEMP.match(name)
    if m is None:
        return False
    n = m.group("name")
    return n in (INFO, MANIFEST) if top else (len(n) == 7 and n.isdigit())


def read_info(out: Path) -> dict | None:
    """``dataset.json`` as a dict; None when there is none; InputError when it is not ours."""
    p = out / INFO
    if not p.exists() and not p.is_symlink():
        return None
    try:
        if not stat.S_ISREG(p.lstat().st_mode):
            raise ValueError
        info = json.loads(p.read_bytes())
    except (OSError, ValueError):
        raise InputError(f"{p}: unreadable; not a dataset directory this tool made") from None
    if not isinstance(info, dict) or info.get("kind", KIND) != KIND or "spec_hash" not in info:
        raise InputError(f"{p}: not a dataset directory this tool made")
    return info


def manifest_line(index: int, meta_bytes: bytes) -> bytes:
    """The manifest line of sample ``index`` from its ``meta.json`` bytes."""
    meta = json.loads(meta_bytes)
    line = {
        "index": int(index),
        "dir": f"{SAMPLES}/{sample_name(index)}",
        "sample_seed": meta["sample_seed"],
        "meta_sha256": hashlib.sha256(meta_bytes).hexdigest(),
        "files": len(meta["sha256"]) + 1,
    }
    return (json.dumps(line, sort_keys=True) + "\n").encode()


def _regular(p: Path) -> bool:
    try:
        return stat.S_ISREG(p.lstat().st_mode)
    except OSError:
        return False


def check_sample(d: Path, index: int, h: str | None = None, seed: int | None = None) -> list[str]:
    """Problems of one sample directory (empty list: complete and every hash matches)."""
    if d.is_symlink() or not d.is_dir():
        return [f"{d.name}: {'a symlink' if d.is_symlink() else 'missing'}"]
    m = d / "meta.json"
    try:
        if not _regular(m):
            raise ValueError
        meta = json.loads(m.read_bytes())
        want = meta["sha256"]
        if not isinstance(want, dict):
            raise ValueError
    except (OSError, ValueError, KeyError, TypeError):
        return [f"{d.name}/meta.json: unreadable or not a sample's meta"]
    bad = []
    if meta.get("index") != index:
        bad.append(f"{d.name}/meta.json: index {meta.get('index')!r}, expected {index}")
    if h is not None and meta.get("spec_hash") != h:
        bad.append(f"{d.name}: made from another spec")
    if seed is not None:
        from omnistereo.dataset.spec import sample_seed

        if meta.get("sample_seed") != sample_seed(seed, index):
            bad.append(f"{d.name}/meta.json: sample_seed is not the seed of sample {index}")
    have = {p.name for p in d.iterdir()} - {"meta.json"}
    for name in sorted(set(want) - have):
        bad.append(f"{d.name}/{name}: missing")
    for name in sorted(have - set(want)):
        bad.append(f"{d.name}/{name}: not in meta.json")
    for name in sorted(set(want) & have):
        p = d / name
        if not _regular(p):
            bad.append(f"{d.name}/{name}: not a regular file (symlink or special)")
            continue
        try:
            got = hashlib.sha256(p.read_bytes()).hexdigest()
        except OSError:
            got = None
        if got != want[name]:
            bad.append(f"{d.name}/{name}: sha256 mismatch")
    return bad


def info_problems(info: dict) -> tuple[list[str], int, str | None, int | None]:
    """Problems of ``dataset.json`` and, when it is sound, (target, spec hash, seed)."""
    from omnistereo.dataset.spec import spec_hash

    spec, h = info.get("spec"), info.get("spec_hash")
    if not isinstance(spec, dict) or not isinstance(h, str):
        return [f"{INFO}: no recorded spec"], 0, None, None
    if spec_hash(spec) != h:
        return [f"{INFO}: the recorded spec does not match its spec_hash (edited)"], 0, None, None
    try:
        samples = int(spec["dataset"]["samples"])
        seed = int(spec["dataset"]["seed"])
        target = info["target"]
        if isinstance(target, bool) or not isinstance(target, int) or not 0 <= target <= samples:
            raise ValueError
    except (KeyError, TypeError, ValueError):
        return [f"{INFO}: target or spec.dataset is not valid"], 0, None, None
    return [], target, h, seed


def verify(out) -> list[str]:
    """Every problem of a dataset directory (empty list: complete and intact). A directory
    with no ``dataset.json`` is not a dataset: InputError (exit 2), not a problem list."""
    out = Path(out)
    if not out.is_dir():
        raise InputError(f"{out}: not a directory (dataset verify DIR)")
    try:
        info = read_info(out)
    except InputError as err:  # a dataset.json that is not one: corrupt (exit 1)
        if (out / SAMPLES).is_dir() or (out / MANIFEST).exists():
            return [str(err)]
        raise
    if info is None:
        raise InputError(f"{out}: no {INFO} (not a dataset directory)")
    bad, target, h, seed = info_problems(info)
    if bad:
        return bad
    samples = out / SAMPLES
    lines = []
    for i in range(target):
        d = samples / sample_name(i)
        problems = check_sample(d, i, h, seed)
        bad += problems
        if not problems:
            lines.append(manifest_line(i, (d / "meta.json").read_bytes()))
        else:
            lines.append(None)
    bad += _manifest_problems(out / MANIFEST, lines)
    bad += strays(out)
    return bad


def _manifest_problems(man: Path, want: list[bytes | None]) -> list[str]:
    if not _regular(man):
        return [f"{MANIFEST}: missing or not a regular file"]
    try:
        have = man.read_bytes().decode().splitlines(keepends=True)
    except (OSError, UnicodeDecodeError):
        return [f"{MANIFEST}: unreadable"]
    bad = []
    for n, line in enumerate(have[: len(want)]):
        if want[n] is not None and line.encode() != want[n]:
            bad.append(f"{MANIFEST}: line {n + 1} is not the line of sample {sample_name(n)}")
    for n in range(len(have), len(want)):
        bad.append(f"{MANIFEST}: no line for sample {sample_name(n)}")
    for n in range(len(want), len(have)):
        bad.append(f"{MANIFEST}: line {n + 1} is extra (the dataset holds {len(want)} samples)")
    return bad


def strays(out: Path) -> list[str]:
    """Entries of ``out`` and ``samples/`` that are not the dataset's (nor the writer's named
    temporaries); reported, never deleted."""
    import contextlib

    bad = []
    for p in sorted(out.iterdir()):
        if p.name in (INFO, MANIFEST) and _regular(p):
            continue
        if p.name == SAMPLES and p.is_dir() and not p.is_symlink():
            continue
        if not is_temporary(p.name, top=True):
            bad.append(f"{p.name}: stray (not part of the dataset)")
    samples = out / SAMPLES
    if samples.is_dir() and not samples.is_symlink():
        target = 0
        with contextlib.suppress(InputError, TypeError, ValueError):
            target = int((read_info(out) or {}).get("target", 0))
        for p in sorted(samples.iterdir()):
            n = p.name
            if len(n) == 7 and n.isdigit() and int(n) < target:
                continue
            if not is_temporary(n, top=False):
                bad.append(f"{SAMPLES}/{n}: stray (not a sample of this dataset)")
    return bad

"""Training shards of a finished dataset: WebDataset tar files a training job streams without
omnistereo's loader (:func:`export_webdataset`).

Layout of ``OUT`` (written whole and atomically)::

    OUT/shard-000000.tar ...   POSIX tar, one member per sample file, named
                               ``<7-digit index>.<file name>`` (``0000003.left.png``,
                               ``0000003.labels.json``): WebDataset's key is the index, the
                               extension the sample's own file name
    OUT/shards.json            "kind": "shards", the source dataset's spec hash, per shard its
                               file, sample indices, byte size and sha256

Samples go in index order, ``samples_per_shard`` to a shard (a shard is also closed before it
would pass ``max_shard_bytes``). The dataset is verified whole (``dataset verify``'s
checks) before anything is packed, and the tar members carry no time, owner or mode of this
machine, so the same dataset gives the same shard bytes. Hugging Face ``datasets`` reads
these shards with its ``webdataset`` builder (``load_dataset("webdataset", data_files=...)``).
"""

from __future__ import annotations

import hashlib
import io
import json
import tarfile
from pathlib import Path

from omnistereo.dataset.verify import INFO, SAMPLES, read_info, sample_name, verify
from scenes.errors import InputError

KIND = "shards"
INDEX = "shards.json"
MAX_SAMPLES_PER_SHARD = 1_000_000


def _member(name: str, data: bytes) -> tuple[tarfile.TarInfo, io.BytesIO]:
    ti = tarfile.TarInfo(name)
    ti.size = len(data)
    ti.mtime = 0
    ti.mode = 0o644
    ti.uid = ti.gid = 0
    ti.uname = ti.gname = ""
    return ti, io.BytesIO(data)


def _tar_bytes(members: list[tuple[str, bytes]]) -> bytes:
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w", format=tarfile.USTAR_FORMAT) as tar:
        for name, data in members:
            tar.addfile(*_member(name, data))
    return buf.getvalue()


def _sample_members(d: Path, index: int) -> list[tuple[str, bytes]]:
    key = sample_name(index)
    return [(f"{key}.{p.name}", p.read_bytes()) for p in sorted(d.iterdir())]


def plan_shards(sizes: list[int], samples_per_shard: int, max_shard_bytes: int) -> list[list[int]]:
    """Indices per shard: in order, at most ``samples_per_shard`` each, a shard closed before
    it would pass ``max_shard_bytes`` (a sample larger than that gets a shard of its own)."""
    shards: list[list[int]] = []
    cur: list[int] = []
    nbytes = 0
    for i, s in enumerate(sizes):
        if cur and (len(cur) >= samples_per_shard or nbytes + s > max_shard_bytes):
            shards.append(cur)
            cur, nbytes = [], 0
        cur.append(i)
        nbytes += s
    if cur:
        shards.append(cur)
    return shards


def export_webdataset(
    dataset, out, samples_per_shard: int = 1000, max_shard_bytes: int = 1 << 30
) -> dict:
    """Pack the finished dataset at ``dataset`` into WebDataset shards at ``out``.

    Refused (InputError) when ``dataset`` is not a dataset, is unfinished, or a sample does not
    verify; ``out`` is replaced only by an earlier shards folder (scenes.outputs' rules)."""
    from scenes.outputs import atomic_dir, check_output, write_bytes, write_json

    if isinstance(samples_per_shard, bool) or not 1 <= samples_per_shard <= MAX_SAMPLES_PER_SHARD:
        raise InputError(f"samples per shard must be in [1, {MAX_SAMPLES_PER_SHARD}]")
    if isinstance(max_shard_bytes, bool) or max_shard_bytes < 1:
        raise InputError("the shard size limit must be a positive number of bytes")
    src = Path(dataset)
    info = read_info(src)
    if info is None:
        raise InputError(f"{src}: not a dataset (no {INFO})")
    check_output(out, kind=KIND, inputs=(src,))
    problems = verify(src)
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise InputError(f"{src}: does not verify: {problems[0]}{more}")
    target, h = int(info["target"]), info["spec_hash"]
    dirs = [src / SAMPLES / sample_name(i) for i in range(target)]
    sizes = [sum(p.stat().st_size for p in d.iterdir()) for d in dirs]
    plan = plan_shards(sizes, samples_per_shard, max_shard_bytes)
    index = {"kind": KIND, "format": "webdataset", "spec_hash": h, "samples": target, "shards": []}
    with atomic_dir(out, kind=KIND) as tmp:
        for k, idx in enumerate(plan):
            members = [m for i in idx for m in _sample_members(dirs[i], i)]
            data = _tar_bytes(members)
            name = f"shard-{k:06d}.tar"
            write_bytes(tmp / name, data)
            index["shards"].append(
                {
                    "file": name,
                    "samples": [idx[0], idx[-1]],
                    "bytes": len(data),
                    "sha256": hashlib.sha256(data).hexdigest(),
                }
            )
        write_json(tmp / INDEX, index)
    return index


def shard_urls(out) -> list[str]:
    """Paths of the shards of ``out`` (from its ``shards.json``), for ``webdataset.WebDataset``."""
    p = Path(out)
    try:
        index = json.loads((p / INDEX).read_bytes())
    except (OSError, ValueError) as err:
        raise InputError(f"{p}: not a shards folder ({err})") from None
    return [str(p / s["file"]) for s in index["shards"]]

"""The loader: a dataset directory as a sequence of samples (numpy arrays and metadata; numpy
and OpenCV only: no Mitsuba, no deep-learning dependency). Every problem it meets is one
:class:`DatasetError` naming the sample and the file."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from omnistereo.dataset.spec import AOV_OUTPUTS, MIXED_ID, camera_files
from omnistereo.dataset.verify import INFO, MANIFEST, SAMPLES, read_info, sample_name
from scenes.errors import InputError


class DatasetError(InputError):
    """A dataset directory (or one of its samples) that cannot be read as written: the message
    names the sample and the file. The only error type the loader raises (an
    :class:`~scenes.errors.InputError`: the CLI reports it in one line, exit 2)."""


def read_exr(data: bytes) -> np.ndarray:
    """An uncompressed scanline OpenEXR (what :func:`omnistereo.dataset.sample.exr_bytes`
    writes: FLOAT or HALF channels) as float32 ``(H, W)`` (one channel) or ``(H, W, C)`` with
    ``R``, ``G``, ``B`` first, with numpy alone; ValueError for anything else (a compressed
    or tiled file, a truncated one)."""
    import struct

    mv = memoryview(data)
    if len(data) < 8 or struct.unpack_from("<ii", data, 0) != (20000630, 2):
        raise ValueError("not a scanline OpenEXR file")
    pos, attrs = 8, {}
    while True:
        end = data.index(b"\0", pos)
        name = data[pos:end].decode("latin-1")
        pos = end + 1
        if not name:
            break
        end = data.index(b"\0", pos)
        (size,) = struct.unpack_from("<i", data, end + 1)
        attrs[name] = bytes(mv[end + 5 : end + 5 + size])
        pos = end + 5 + size
    if attrs.get("compression") != b"\0":
        raise ValueError("a compressed OpenEXR (only uncompressed files are read with numpy)")
    chans, q, ch = [], 0, attrs["channels"]
    while ch[q] != 0:
        end = ch.index(b"\0", q)
        (kind,) = struct.unpack_from("<i", ch, end + 1)
        if kind not in (1, 2):
            raise ValueError("an OpenEXR channel that is not HALF or FLOAT")
        chans.append((ch[q:end].decode("latin-1"), "<f2" if kind == 1 else "<f4"))
        q = end + 17
    x0, y0, x1, y1 = struct.unpack("<iiii", attrs["dataWindow"])
    W, H = x1 - x0 + 1, y1 - y0 + 1
    if W < 1 or H < 1:
        raise ValueError("an empty OpenEXR data window")
    offsets = np.frombuffer(data, dtype="<u8", count=H, offset=pos)
    row = [(n, np.dtype(dt)) for n, dt in chans]
    line = sum(dt.itemsize * W for _, dt in row)
    out = np.empty((H, W, len(row)), dtype=np.float32)
    for y, off in enumerate(offsets.tolist()):
        if off + 8 + line > len(data):
            raise ValueError(f"truncated OpenEXR (scanline {y})")
        yy, size = struct.unpack_from("<ii", data, off)
        if size != line or not 0 <= yy - y0 < H:
            raise ValueError(f"an OpenEXR scanline {y} that is not uncompressed")
        q = off + 8
        for k, (_, dt) in enumerate(row):
            out[yy - y0, :, k] = np.frombuffer(data, dtype=dt, count=W, offset=q)
            q += dt.itemsize * W
    names = [n for n, _ in row]
    order = sorted(range(len(names)), key=lambda k: ("RGB".find(names[k]) % 4, names[k]))
    out = out[..., order]
    return out[..., 0] if out.shape[2] == 1 else out


def _read_image(path: Path) -> np.ndarray:
    if path.suffix == ".exr":
        return read_exr(path.read_bytes())
    import cv2

    a = cv2.imdecode(np.fromfile(str(path), np.uint8), cv2.IMREAD_UNCHANGED)
    if a is None:
        raise ValueError("not a readable image")
    if a.ndim == 3 and a.shape[2] == 3:
        a = cv2.cvtColor(a, cv2.COLOR_BGR2RGB)
    return a


def _read(d: Path, name: str, how):
    """``how(path)`` with every failure as a DatasetError naming the sample and the file."""
    p = d / name
    try:
        if p.is_symlink() or not p.is_file():
            raise FileNotFoundError("missing or not a regular file")
        return how(p)
    except DatasetError:
        raise
    except Exception as err:  # a reader's own error type (OSError, ValueError, RuntimeError)
        why = " ".join(str(err).split())[:200] or type(err).__name__
        raise DatasetError(f"{d.parent.parent}: sample {d.name}, {name}: {why}") from None


def _json(p: Path):
    return json.loads(p.read_bytes().decode())


class Dataset:
    """A dataset directory as a sequence of samples.

    ``Dataset(DIR)[i]`` is a dict: ``index``, ``labels`` (labels.json), ``meta``, ``rig``
    (rig.json as a dict), ``cameras`` (names), and per camera ``images[cam]`` ((H, W, 3)
    uint8/uint16 RGB or float32 EXR; (H, W) monochrome; H = W but on a ``[frame]``),
    ``depth[cam]`` ((H, W) float32 metres, NaN where nothing was hit), ``position[cam]``,
    ``normal[cam]`` ((H, W, 3) float32), ``instance[cam]`` ((H, W) uint16) and
    ``mixed[cam]`` ((H, W) bool: pixels whose samples hit different shapes, where depth,
    position and normal blend two surfaces) and ``valid[cam]`` ((H, W) bool, with a camera
    body or a calibrated camera: inside the rim and off its dark disc),
    each present when the dataset wrote it. EXRs are read with numpy (:func:`read_exr`), no
    Mitsuba. ``uv`` holds the observations as arrays: ``uv[cam][board]`` (n, 2) float64 with
    NaN where unseen.
    The samples are the manifest's lines (which must be in index order, one per sample);
    each sample's ``meta.json`` must be the one its line names (a swapped or replaced sample
    is refused). ``verify=True`` also checks every hash when opening. Every problem raises
    :class:`DatasetError` with the sample and file named.
    """

    def __init__(self, root, verify: bool = False):
        self.root = Path(root)
        try:
            info = read_info(self.root) if self.root.is_dir() else None
        except InputError as err:
            raise DatasetError(str(err)) from None
        if info is None:
            raise DatasetError(f"{self.root}: not a dataset directory (no {INFO})")
        self.info = info
        if verify:
            from omnistereo.dataset.verify import verify as _verify

            bad = _verify(self.root)
            if bad:
                raise DatasetError(f"{self.root}: {len(bad)} problems, first: {bad[0]}")
        self._lines = self._read_manifest()
        self.indices = [rec["index"] for rec in self._lines]

    def _read_manifest(self) -> list[dict]:
        man = self.root / MANIFEST
        if not man.exists():
            return []
        try:
            text = man.read_bytes().decode()
        except (OSError, UnicodeDecodeError) as err:
            raise DatasetError(f"{self.root}: {MANIFEST}: unreadable ({err})") from None
        recs = []
        for n, line in enumerate(text.splitlines(), 1):
            try:
                rec = json.loads(line)
                i = rec["index"]
                ok = (
                    isinstance(i, int)
                    and not isinstance(i, bool)
                    and i == len(recs)
                    and rec.get("dir") == f"{SAMPLES}/{sample_name(i)}"
                    and isinstance(rec.get("meta_sha256"), str)
                )
            except (ValueError, KeyError, TypeError):
                ok = False
            if not ok:
                raise DatasetError(
                    f"{self.root}: {MANIFEST}: line {n} is not the line of sample "
                    f"{sample_name(len(recs))} (damaged, reordered or edited)"
                )
            recs.append(rec)
        return recs

    def __len__(self) -> int:
        return len(self.indices)

    def __iter__(self):
        for k in range(len(self)):
            yield self[k]

    def sample_dir(self, k: int) -> Path:
        return self.root / SAMPLES / sample_name(self.indices[k])

    def __getitem__(self, k: int) -> dict:
        if not -len(self) <= k < len(self):
            raise IndexError(k)
        k %= len(self)
        d = self.sample_dir(k)
        rec = self._lines[k]
        meta_bytes = _read(d, "meta.json", lambda p: p.read_bytes())
        if hashlib.sha256(meta_bytes).hexdigest() != rec["meta_sha256"]:
            raise DatasetError(
                f"{self.root}: sample {d.name}, meta.json: not the sample its manifest line "
                "names (swapped, replaced or edited)"
            )
        meta = _read(d, "meta.json", _json)
        labels = _read(d, "labels.json", _json)
        try:
            cams = list(labels["cameras"])
            images = {c: labels["cameras"][c]["image"] for c in cams}
            observations = labels["observations"]
        except (KeyError, TypeError):
            raise DatasetError(
                f"{self.root}: sample {d.name}, labels.json: not a sample's labels"
            ) from None
        have = set(meta.get("sha256") or {})
        out = {
            "index": meta.get("index"),
            "labels": labels,
            "meta": meta,
            "rig": _read(d, "rig.json", _json),
            "cameras": cams,
            "images": {},
        }
        for cam in cams:
            out["images"][cam] = _read(d, images[cam], _read_image)
            fn = camera_files(cam)
            for key in AOV_OUTPUTS:
                npy = fn[f"npy_{key}"]
                if npy in have:  # the same values as the EXR, faster to read
                    a = _read(d, npy, lambda p: np.load(p, allow_pickle=False))
                elif fn[key] in have:
                    a = _read(d, fn[key], _read_image)
                else:
                    continue
                a = a[..., 0] if key == "depth" and a.ndim == 3 else a
                if key == "depth":
                    a = np.where(a > 0, a, np.nan).astype(np.float32)
                out.setdefault(key, {})[cam] = a
            if fn["instance"] in have:
                inst = _read(d, fn["instance"], _read_image)
                out.setdefault("instance", {})[cam] = inst
                # pixels whose samples hit different shapes: their depth/position/normal are
                # blends of two surfaces ("flying pixels")
                out.setdefault("mixed", {})[cam] = inst == MIXED_ID
            if fn["valid"] in have:  # with a camera body: False on its dark disc
                out.setdefault("valid", {})[cam] = _read(d, fn["valid"], _read_image) > 0
        try:
            out["uv"] = {
                cam: {
                    b: np.array([[np.nan, np.nan] if q is None else q for q in pts], dtype=float)
                    for b, pts in per.items()
                }
                for cam, per in observations.items()
            }
        except (AttributeError, TypeError, ValueError):
            raise DatasetError(
                f"{self.root}: sample {d.name}, labels.json: observations are not uv lists"
            ) from None
        return out


#: per-camera arrays :func:`collate` stacks (when every sample of the batch has them)
_STACKED = ("images", "depth", "position", "normal", "instance", "mixed", "valid")


def collate(batch: list[dict]) -> dict:
    """Samples of :class:`Dataset` as one batch, for rigs of different camera counts:
    ``images`` etc. as numpy arrays ``(B, C, ...)`` with ``C`` the batch's largest camera
    count, padded with zeros (NaN for depth/position/normal, False for mixed) where a sample has
    fewer cameras; ``camera_mask`` ``(B, C)`` bool says which are real; ``cameras``, ``index``,
    ``labels``, ``meta``, ``rig`` and ``uv`` stay per-sample lists (ragged). Use it as a
    PyTorch ``DataLoader``'s ``collate_fn`` and ``torch.from_numpy`` the arrays; it needs
    numpy only. Images of different sizes in one batch raise :class:`DatasetError`."""
    if not batch:
        raise DatasetError("collate: an empty batch")
    C = max(len(s["cameras"]) for s in batch)
    out: dict = {
        "camera_mask": np.array(
            [[k < len(s["cameras"]) for k in range(C)] for s in batch], dtype=bool
        ),
        **{k: [s[k] for s in batch] for k in ("index", "cameras", "labels", "meta", "rig", "uv")},
    }
    for key in _STACKED:
        if not all(key in s for s in batch):
            continue
        first = next(iter(batch[0][key].values()))
        shapes = {a.shape for s in batch for a in s[key].values()}
        if len(shapes) != 1:
            raise DatasetError(f"collate: {key} of different shapes in one batch: {sorted(shapes)}")
        fill = np.nan if first.dtype.kind == "f" else 0
        arr = np.full((len(batch), C, *first.shape), fill, dtype=first.dtype)
        for b, s in enumerate(batch):
            for k, cam in enumerate(s["cameras"]):
                arr[b, k] = s[key][cam]
        out[key] = arr
    return out

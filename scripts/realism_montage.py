"""A montage of real catadioptric images beside rendered dataset samples, for the docs.

One row per set: first every real set under ``--root`` (one folder per camera, default
``../shared/realdata``), then each rendered dataset folder (``--renders``, repeatable),
``--per-set`` images each (views or samples spread evenly over the set; a rendered sample's
first camera, or ``--camera``), each scaled to fit a ``--tile`` px wide tile (aspect kept,
letterboxed), the set's name in a bar above it. Images are shown as they are
(colour renders in colour). Written as a JPEG whose quality is lowered from ``--quality``
until the file is at most ``--max-kb`` KB.

    .venv/bin/python scripts/realism_montage.py --renders R --renders D \\
        --out docs/img/realism-montage.jpg
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from _realism_gap import REAL_SUFFIXES, natural_key  # noqa: E402
from bench_calibrate_real import default_root  # noqa: E402

#: the letterbox colour (BGR)
PAD = (40, 40, 40)


def spread(items: list, k: int) -> list:
    """``k`` items spread evenly over ``items`` (all of them where it holds fewer)."""
    if len(items) <= k:
        return list(items)
    return [items[k_] for k_ in np.rint(np.linspace(0, len(items) - 1, k)).astype(int)]


def read_bgr(path: Path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise SystemExit(f"cannot read {path}")
    return img


def real_rows(root: Path, k: int) -> list[tuple[str, list[np.ndarray]]]:
    rows = []
    for d in sorted(p for p in Path(root).iterdir() if p.is_dir()) if root.is_dir() else []:
        paths = sorted(
            (p for p in d.iterdir() if p.suffix.lower() in REAL_SUFFIXES), key=natural_key
        )
        if paths:
            imgs = [read_bgr(p) for p in spread(paths, k)]
            h, w = imgs[0].shape[:2]
            rows.append((f"real: {d.name} ({len(paths)} views, {w}x{h})", imgs))
    return rows


def rendered_row(folder: Path, k: int, camera: str | None) -> tuple[str, list[np.ndarray]]:
    samples = sorted(p for p in (folder / "samples").glob("*") if (p / "labels.json").is_file())
    imgs = []
    for d in spread(samples, k):
        cams = json.loads((d / "labels.json").read_text())["cameras"]
        name = camera if camera in cams else next(iter(cams))
        imgs.append(read_bgr(d / cams[name]["image"]))
    h, w = imgs[0].shape[:2] if imgs else (0, 0)
    return (
        f"rendered: {folder.name} ({len(samples)} samples, {w}x{h}; camera shown: the first)",
        imgs,
    )


def tile(img: np.ndarray, w: int, h: int) -> np.ndarray:
    s = min(w / img.shape[1], h / img.shape[0])
    small = cv2.resize(img, (max(1, round(img.shape[1] * s)), max(1, round(img.shape[0] * s))),
                       interpolation=cv2.INTER_AREA)  # fmt: skip
    out = np.full((h, w, 3), PAD, np.uint8)
    y, x = (h - small.shape[0]) // 2, (w - small.shape[1]) // 2
    out[y : y + small.shape[0], x : x + small.shape[1]] = small
    return out


#: the height of the label bar above each row, px
BAR = 22


def bar(width: int, text: str) -> np.ndarray:
    """A dark strip ``width`` px wide holding ``text``."""
    out = np.full((BAR, width, 3), (15, 15, 15), np.uint8)
    cv2.putText(out, text, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1,
                cv2.LINE_AA)  # fmt: skip
    return out


def montage(rows, k: int, w: int) -> np.ndarray:
    h = round(w * 3 / 4)
    lines = []
    for name, imgs in rows:
        tiles = [tile(g, w, h) for g in imgs] + [np.full((h, w, 3), PAD, np.uint8)] * (
            k - len(imgs)
        )
        lines.append(bar(w * k, name))
        lines.append(np.concatenate(tiles, axis=1))
    return np.concatenate(lines, axis=0)


def encode(img: np.ndarray, quality: int, max_kb: int) -> tuple[bytes, int]:
    for q in range(quality, 19, -5):
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, q])
        if ok and len(buf) <= max_kb * 1024:
            return buf.tobytes(), q
    raise SystemExit(f"the montage does not fit {max_kb} KB even at quality 20: smaller --tile")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--renders", action="append", type=Path, default=[])
    ap.add_argument("--root", type=Path, default=default_root())
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "img" / "realism-montage.jpg")
    ap.add_argument("--per-set", type=int, default=4)
    ap.add_argument("--tile", type=int, default=320, help="tile width, px (height 3/4 of it)")
    ap.add_argument("--camera", help="a rendered sample's camera to show (default its first)")
    ap.add_argument("--quality", type=int, default=85)
    ap.add_argument("--max-kb", type=int, default=300)
    a = ap.parse_args(argv)
    rows = real_rows(a.root, a.per_set)
    for d in a.renders:
        if not (d / "samples").is_dir():
            print(f"error: {d} is not a dataset folder (no samples/)", file=sys.stderr)
            return 2
        rows.append(rendered_row(d, a.per_set, a.camera))
    rows = [r for r in rows if r[1]]
    if not rows:
        print("error: no images (no real sets and no --renders)", file=sys.stderr)
        return 2
    data, q = encode(montage(rows, a.per_set, a.tile), a.quality, a.max_kb)
    from scenes.outputs import write_bytes

    a.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = a.out.with_name(a.out.name + ".tmp")
    write_bytes(tmp, data)
    tmp.replace(a.out)
    print(f"{a.out}: {len(rows)} rows x {a.per_set}, {len(data) / 1024:.0f} KB (JPEG quality {q})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

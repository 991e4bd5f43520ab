"""The calibrate command's inputs, checked before any heavy work.

* the board: at least 2 x 2 and at most :data:`MAX_BOARD_SIDE` inner corners a side; the
  square between :data:`SQUARE_RANGE` metres;
* every image: a readable regular file of at most :data:`MAX_FILE_BYTES`, its size read from
  its PNG / JPEG / BMP header *before* decoding (at least :data:`MIN_SIDE` and at most
  :data:`MAX_PIXELS` pixels; all images together at most :data:`MAX_TOTAL_PIXELS`), a
  PNG that ends in its IEND chunk and a JPEG that ends in its EOI marker (truncated files are
  refused, not half decoded); one file given twice is refused; two files of the same bytes
  are read (the calibration uses such a repeated view once and says so);
* decoding with OpenCV's and libpng's own stderr messages silenced, so a bad image is
  answered with our one line only.

Every refusal is an :class:`scenes.errors.InputError` naming the file and the limit.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import os
import struct
import sys
from pathlib import Path

import numpy as np

from scenes.errors import InputError

MAX_BOARD_SIDE = 200  # inner corners per side
SQUARE_RANGE = (1e-4, 10.0)  # metres: a 0.1 mm micro-target to a 10 m wall
MIN_SIDE = 32  # pixels
MAX_PIXELS = 100_000_000  # per image (10000 x 10000)
MAX_TOTAL_PIXELS = 2_000_000_000  # all images together (2 GB of grey levels)
MAX_FILE_BYTES = 512 * 1024 * 1024


def check_board(rows: int, cols: int, square: float) -> None:
    """The board's inner corners and square size within their documented ranges."""
    if not (2 <= rows <= MAX_BOARD_SIDE and 2 <= cols <= MAX_BOARD_SIDE):
        raise InputError(
            f"--board must have 2 to {MAX_BOARD_SIDE} inner corners a side, got {rows}x{cols}"
        )
    lo, hi = SQUARE_RANGE
    if not (math.isfinite(square) and lo <= square <= hi):
        raise InputError(f"--square must be {lo:g} to {hi:g} metres, got {square!r}")


def image_size(data: bytes, name) -> tuple[int, int]:
    """(width, height) from a PNG, JPEG or BMP header, without decoding; InputError for
    another or a broken format, or a PNG / JPEG cut short."""
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        if len(data) < 24 or data[12:16] != b"IHDR":
            raise InputError(f"{name}: not a valid PNG image")
        if b"IEND" not in data[-64:]:
            raise InputError(f"{name}: PNG image is truncated (no IEND chunk)")
        w, h = struct.unpack(">II", data[16:24])
        return int(w), int(h)
    if data[:2] == b"\xff\xd8":
        if b"\xff\xd9" not in data[-4096:]:
            raise InputError(f"{name}: JPEG image is truncated (no end marker)")
        return _jpeg_size(data, name)
    if data[:2] == b"BM" and len(data) >= 26:
        w, h = struct.unpack("<ii", data[18:26])
        return abs(int(w)), abs(int(h))
    raise InputError(f"{name}: not a PNG, JPEG or BMP image")


def _jpeg_size(data: bytes, name) -> tuple[int, int]:
    """The frame size from a JPEG's first SOF marker."""
    k = 2
    n = len(data)
    while k + 4 <= n:
        if data[k] != 0xFF:
            k += 1
            continue
        marker = data[k + 1]
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7 or marker == 0xFF:
            k += 1 if marker == 0xFF else 2
            continue
        (length,) = struct.unpack(">H", data[k + 2 : k + 4])
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            if k + 9 > n:
                break
            h, w = struct.unpack(">HH", data[k + 5 : k + 9])
            return int(w), int(h)
        k += 2 + length
    raise InputError(f"{name}: not a valid JPEG image (no frame header)")


@contextlib.contextmanager
def _quiet_stderr():
    """File descriptor 2 to /dev/null for the duration (libpng and libjpeg print their own
    warnings there, below Python)."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except OSError:  # no stderr to silence
        yield
        return
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def read_images(paths) -> list[np.ndarray]:
    """The grey images at ``paths``, every check above passed first (headers of all of them
    before any is decoded)."""
    import cv2

    datas, total, seen = [], 0, {}
    for p in paths:
        p = Path(p)
        try:
            if not p.is_file():
                raise InputError(f"{p}: no such image file")
            nbytes = p.stat().st_size
            if nbytes > MAX_FILE_BYTES:
                raise InputError(f"{p}: image file larger than {MAX_FILE_BYTES >> 20} MiB")
            with open(p, "rb") as f:
                data = f.read(MAX_FILE_BYTES + 1)
        except OSError as err:
            raise InputError(f"{p}: cannot read image ({err.strerror or err})") from None
        w, h = image_size(data, p)
        if min(w, h) < MIN_SIDE:
            raise InputError(f"{p}: image is {w}x{h}, at least {MIN_SIDE} px a side needed")
        if w * h > MAX_PIXELS:
            raise InputError(f"{p}: image is {w}x{h}, more than {MAX_PIXELS:,} pixels")
        total += w * h
        if total > MAX_TOTAL_PIXELS:
            raise InputError(f"the images hold more than {MAX_TOTAL_PIXELS:,} pixels together")
        if p.resolve() in seen:
            raise InputError(f"{p}: given twice (each view counts once)")
        seen[p.resolve()] = True
        datas.append((p, data))
    out = []
    decoded: dict = {}  # bytes -> image: a repeated image is decoded once
    for p, data in datas:
        digest = hashlib.sha256(data).digest()
        if digest in decoded:
            out.append(decoded[digest])
            continue
        with _quiet_stderr():
            img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise InputError(f"{p}: cannot decode image")
        decoded[digest] = img
        out.append(img)
    return out

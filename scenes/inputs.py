"""Strict input, once for every stage: numbers that are numbers, one bound per quantity,
size-bounded reads, one-line errors.

Every file the project reads (room and dataset specs, targets, rig and calibration JSON) goes
through :func:`read_text`, :func:`read_toml` or :func:`read_json_object`:

* only a regular file or a character device is read (a FIFO, socket or directory is refused
  before it can block), never more than the stated limit (``/dev/zero`` or a 10 GB file is
  refused with the limit in the message, not read until the process is killed);
* the bytes must be UTF-8 (a binary or Latin-1 file is refused with the offset of the first
  bad byte);
* a parse error is one line naming the file.

Models are validated with :func:`validate` (pydantic errors turned into one line). ``Num`` and
``Int`` are strict: ``"60"`` and ``true`` are refused, not coerced.

Bounds (each quantity has one bound with one meaning; every reader checks against it):

========================  =================================================================
``MAX_COORD_M``           ``|coordinate|`` of any point of a room, rig or target, metres
``MAX_IMAGE_SIZE``        an image side (omni-image, calibrated camera), pixels, inclusive
``MAX_SPP``               samples per pixel, inclusive (``1 <= spp <= MAX_SPP``)
``MAX_SEED``              largest seed, inclusive: seeds are ``0 <= seed < 2**32``
``MAX_XI``                Mei's xi, inclusive (``0 <= xi <= MAX_XI``)
``MAX_FOCAL_PX``          fx, fy, ``|skew|``, ``|cx|``, ``|cy|``, pixels
``MIN_FOCAL_PX``          fx, fy, pixels
``MAX_DISTORTION``        ``|k1|, |k2|, |p1|, |p2|``
``MAX_TEXT_BYTES``        a spec, rig, targets or calibration file, bytes
``MAX_DATA_BYTES``        a region's points or mesh file, bytes
``MAX_CAMERAS``           cameras of one rig file
``MIN_FOV_DEG``           a pinhole's full FOV, degrees (``MIN_FOV_DEG <= fov < 180``)
``MAX_ECCENTRICITY``      a designed mirror's eccentricity (``1 < e <= MAX_ECCENTRICITY``)
``MIN_RIM_M, MAX_RIM_M``  a mirror's rim radius, metres
``MAX_BOARDS``            boards of one targets file
``MAX_PARTS``             boxes of one region; obstacles of one room
========================  =================================================================
"""

from __future__ import annotations

import json
import math
import os
import stat
import tomllib
from pathlib import Path
from typing import Annotated

from pydantic import Field, Strict, ValidationError

from scenes.errors import InputError

#: numbers in room, rig, targets and dataset files: ``"60"`` and ``true`` are refused
Num = Annotated[float, Strict()]
Int = Annotated[int, Strict()]
#: ``"yes"``, ``1`` and ``0`` are refused, not coerced: only ``true`` and ``false``
Bool = Annotated[bool, Strict()]
Vec3 = tuple[Num, Num, Num]

MAX_COORD_M = 1e4
MAX_IMAGE_SIZE = 8192
MAX_SPP = 4096  # beyond it corner accuracy no longer improves measurably
MAX_SEED = 2**32 - 1  # Mitsuba's samplers and numpy both take a uint32
MAX_XI = 100.0
MAX_FOCAL_PX = 1e6
MIN_FOCAL_PX = 1.0  # under one pixel a whole hemisphere images into a pixel (1e-300: 1/0)
MAX_DISTORTION = 100.0
MAX_TEXT_BYTES = 16 * 2**20
MAX_DATA_BYTES = 256 * 2**20
MAX_CAMERAS = 64
MIN_FOV_DEG = 1.0
MAX_ECCENTRICITY = 1e12  # the regular methods reach 1.5e10 where phi_max nears tau_max (a far
# placement, tests/test_regular.py); 1e12 keeps eps**2 far from overflow
MIN_RIM_M, MAX_RIM_M = 1e-4, 10.0
MAX_BOARDS = 100
MAX_PARTS = 1000


#: the designed camera's numbers, one bound each, shared by room and rig files (NaN and inf
#: fail the bounds; past them the closed forms overflow)
FovDeg = Annotated[Num, Field(ge=MIN_FOV_DEG, lt=180)]
Eccentricity = Annotated[Num, Field(gt=1, le=MAX_ECCENTRICITY)]
RimRadius = Annotated[Num, Field(ge=MIN_RIM_M, le=MAX_RIM_M)]


def check_spp(spp, what: str = "--spp") -> int:
    """``spp`` if it is an integer in ``[1, MAX_SPP]``, else a one-line InputError."""
    if isinstance(spp, bool) or not isinstance(spp, int) or not 1 <= spp <= MAX_SPP:
        raise InputError(f"{what} must be an integer in [1, {MAX_SPP}], got {spp!r}")
    return spp


def check_seed(seed, what: str = "--seed") -> int:
    """``seed`` if it is an integer in ``[0, 2**32)`` (what Mitsuba and numpy both take)."""
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise InputError(f"{what} must be an integer in [0, 2**32), got {seed!r}")
    return seed


def finite(v, what: str = ""):
    """Raise ValueError (inside a pydantic validator: one line) unless every number of ``v``
    (a number or a sequence; None passes) is finite; return ``v``. The one finiteness rule of
    the strict readers (rig, targets, room)."""
    if v is None:
        return v
    seq = isinstance(v, (list, tuple))
    if not all(math.isfinite(x) for x in (v if seq else (v,))):
        msg = "must be finite numbers" if seq else "must be a finite number"
        raise ValueError(f"{what} {msg}" if what else msg)
    return v


def finite_within(v, bound: float, what: str = "value", unit: str = ""):
    """Raise ValueError (inside a pydantic validator: one line) unless every number of ``v``
    (a number or a sequence) is finite (:func:`finite`) and ``|x| <= bound`` (``unit``: how
    the message writes the bound's unit, e.g. ``" m"``)."""
    finite(v, what)
    if any(abs(x) > bound for x in (v if isinstance(v, (list, tuple)) else (v,))):
        raise ValueError(f"{what} must lie within +-{bound:g}{unit}")
    return v


def mem_available() -> int | None:
    """``MemAvailable`` from /proc/meminfo in bytes, or None where it cannot be read."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


# --- size-bounded reads --------------------------------------------------------------------


def read_bytes(path, limit: int = MAX_TEXT_BYTES, what: str = "file") -> bytes:
    """At most ``limit`` bytes of ``path``, or a one-line InputError naming the file and the
    limit. FIFOs, sockets and directories are refused without blocking; a character device
    (``/dev/zero``) is read only up to the limit."""
    path = Path(path)
    what_ = "" if what == "file" else f" {what}"
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY)
    except OSError as err:
        raise InputError(f"{path}: cannot read{what_} ({err.strerror})") from None
    try:
        st = os.fstat(fd)
        if not (stat.S_ISREG(st.st_mode) or stat.S_ISCHR(st.st_mode)):
            kind = "a directory" if stat.S_ISDIR(st.st_mode) else "not a regular file"
            raise InputError(f"{path}: cannot read {what} ({kind})")
        if st.st_size > limit:
            raise InputError(
                f"{path}: {what} of {st.st_size:,} bytes is over the limit of {limit:,}"
            )
        os.set_blocking(fd, True)
        chunks, n = [], 0
        while n <= limit:
            b = os.read(fd, min(1 << 20, limit + 1 - n))
            if not b:
                break
            chunks.append(b)
            n += len(b)
    except OSError as err:
        raise InputError(f"{path}: cannot read{what_} ({err.strerror})") from None
    finally:
        os.close(fd)
    if n > limit:
        raise InputError(f"{path}: {what} is over the limit of {limit:,} bytes")
    return b"".join(chunks)


def check_file(path, limit: int = MAX_DATA_BYTES, what: str = "file") -> Path:
    """``path`` if it is a regular file of at most ``limit`` bytes (for readers that open the
    file themselves, such as trimesh), else a one-line InputError."""
    path = Path(path)
    try:
        st = os.stat(path)
    except OSError as err:
        raise InputError(f"{path}: cannot read {what} ({err.strerror})") from None
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"{path}: cannot read {what} (not a regular file)")
    if st.st_size > limit:
        raise InputError(f"{path}: {what} of {st.st_size:,} bytes is over the limit of {limit:,}")
    return path


def read_text(path, limit: int = MAX_TEXT_BYTES, what: str = "file") -> str:
    """:func:`read_bytes` decoded as UTF-8 (a binary or Latin-1 file: one-line InputError)."""
    data = read_bytes(path, limit, what)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise InputError(
            f"{path}: {what} is not UTF-8 text (byte 0x{data[err.start]:02x} at offset {err.start})"
        ) from None


def read_toml(path, what: str = "TOML file") -> dict:
    """Parse a TOML file (bounded, UTF-8), or a one-line InputError naming it."""
    path = Path(path)
    text = read_text(path, what=what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"{path}: not valid TOML ({str(err).splitlines()[0]})") from None
    except RecursionError:  # tomllib recurses per nesting level
        raise InputError(f"{path}: not valid TOML (nested too deeply)") from None


def _no_constant(name: str):
    raise ValueError(f"{name} is not a number JSON allows")


def read_json_object(path, what: str = "a JSON object") -> dict:
    """Parse a JSON file (bounded, UTF-8) holding one object, or a one-line InputError.
    ``NaN``/``Infinity`` literals are refused (Python's json accepts them); a number that
    overflows (``1e309``) is read as inf and refused by the schema's finite checks."""
    path = Path(path)
    text = read_text(path, what="JSON file")
    try:
        data = json.loads(text, parse_constant=_no_constant)
    except (json.JSONDecodeError, ValueError, RecursionError) as err:
        msg = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise InputError(f"{path}: not valid JSON ({msg})") from None
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected {what}")
    return data


# --- pydantic errors as one line -----------------------------------------------------------


def one_line(err: ValidationError, source: str) -> str:
    """The first of pydantic's errors as ``SOURCE: [loc] message (+N more)``."""
    # a misspelt key also makes its intended key "missing": name the misspelling first
    errors = sorted(err.errors(), key=lambda e: e["type"] != "extra_forbidden")
    e = errors[0]
    loc = ".".join(str(p) for p in e["loc"] if not str(p).startswith("function-after"))
    msg = e["msg"].removeprefix("Value error, ")
    if e["type"] == "extra_forbidden":
        msg = "unknown key"
    elif e["type"] == "missing":
        msg = "missing"
    where = f"[{loc}]" if loc else ""
    more = f" (+{len(err.errors()) - 1} more)" if len(err.errors()) > 1 else ""
    return " ".join(f"{source}: {where} {msg}{more}".replace("  ", " ").split("\n"))


def validate(model, data, source: str):
    """``model.model_validate(data)`` with pydantic's errors as one-line InputErrors."""
    try:
        return model.model_validate(data)
    except ValidationError as err:
        raise InputError(one_line(err, source)) from None

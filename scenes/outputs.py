"""Output safety, once for every stage: atomic files and directories, checked writes, one
writer per destination, one rule for names that become file names.

The promise every command keeps through these helpers:

* a result (file or directory) is built beside its destination under a temporary name
  (``.NAME.tmp-PID-TOKEN``), fsynced, and renamed into place only when complete; an earlier
  result at that path stays whole until then and is replaced whole (``renameat2`` with
  ``RENAME_EXCHANGE`` where the kernel has it);
* a second writer to the same destination is refused (:class:`OutputBusy`, exit 2, naming
  the other process); the lock is ``.NAME.lock`` beside the destination's real path (its
  folder resolved, so a symlinked folder or ``..`` reaches the same lock), removed on release,
  and an existing folder is also locked by its identity (device and inode: ``flock`` on the
  folder itself), so a bind-mount alias of it reaches the same lock;
* a result is replaced only by the command that made it: a directory result's kind is
  recorded by the file only that command writes in it (:data:`SIGNATURES`) and
  :func:`check_kind` refuses another kind; a dataset is replaced by the dataset command only;
* an output that is a symlink, device, FIFO or socket, that is, holds or lies inside one of
  the command's inputs (:func:`command_inputs`), or that lies inside another command's
  result, is refused (a rename would replace the node by a regular file; a result would
  claim files it does not list);
* a folder is empty only when it holds nothing at all: one holding only ``.git`` or
  ``.env`` is the user's, and a result holding a hidden entry is refused too;
* :func:`all_or_nothing` commits several results together, or none;
* interrupted runs leave only dot-named temporaries, which the next writer of that
  destination deletes (it holds the lock, so nobody else can be using them);
* every write is checked: ``cv2.imencode`` returning False, ENOSPC, EIO... become
  :class:`OutputFault` (the machine's fault, exit 1); a path the user can fix (a file where a
  directory is wanted, no permission, a read-only file system) becomes :class:`InputError`
  (exit 2). Either way, one line on stderr and nothing half-written left at the destination.
"""

from __future__ import annotations

import contextlib
import contextvars
import ctypes
import errno
import fcntl
import json
import os
import re
import secrets
import shutil
import stat
import struct
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from scenes.errors import InputError

#: names that become file names (cameras, boards): no separators, no leading dot
NAME_RE = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}")

#: errno values that are the machine's fault rather than the user's path
_FAULTS = {errno.ENOSPC, errno.EDQUOT, errno.EIO, errno.ENOMEM, errno.EFBIG}


class OutputFault(RuntimeError):
    """A write failed for a reason the user did not cause (disk full, I/O error): exit 1."""


class OutputBusy(InputError):
    """Another process is writing the same destination: exit 2."""


def validate_name(name, what: str = "name") -> str:
    """Return ``name`` if it is a safe file-name stem: 1-64 of ``[A-Za-z0-9_.-]``, not
    starting with ``.`` or ``-`` (so never ``..``, never a hidden temporary)."""
    if not isinstance(name, str) or not NAME_RE.fullmatch(name):
        raise InputError(
            f"{what} {name!r} must be 1-64 characters of A-Z a-z 0-9 _ . - "
            "(no path separators; not starting with '.' or '-')"
        )
    return name


def os_error(err: OSError, path=None) -> Exception:
    """The exception the CLI reports for ``err``: :class:`OutputFault` or :class:`InputError`."""
    where = path if path is not None else (err.filename or "output")
    what = err.strerror or str(err)
    if err.errno in _FAULTS:
        return OutputFault(f"{where}: write failed ({what})")
    return InputError(f"{where}: cannot write ({what})")


@contextlib.contextmanager
def checked(path=None) -> Iterator[None]:
    """Turn an OSError raised inside into :func:`os_error`'s exception."""
    try:
        yield
    except OSError as err:
        raise os_error(err, path) from None


# --- low-level checked writes (inside an atomic directory, or via atomic_file) ----------------


def _fsync_path(path: Path, directory: bool = False) -> None:
    fd = os.open(path, os.O_RDONLY | (os.O_DIRECTORY if directory else 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path``; any failure raises (see :func:`checked`).

    Meant for paths inside :func:`atomic_dir` / :func:`atomic_file`: their commit fsyncs every
    file before the rename, so a second fsync here would only double the cost."""
    path = Path(path)
    with checked(path):
        with open(path, "wb") as f:
            f.write(data)


def json_bytes(obj) -> bytes:
    """The project's JSON style: indent 1, no NaN/inf (a NaN in a result is a bug)."""
    return (json.dumps(obj, indent=1, allow_nan=False) + "\n").encode()


def write_json(path, obj) -> None:
    write_bytes(path, json_bytes(obj))


def encode_png(img: np.ndarray, rgb: bool = True) -> bytes:
    """PNG bytes of an 8- or 16-bit image ((H, W) or (H, W, 3) RGB); checked."""
    import cv2

    a = np.ascontiguousarray(img)
    if a.dtype not in (np.uint8, np.uint16):
        raise TypeError(f"PNG needs uint8 or uint16, got {a.dtype}")
    if rgb and a.ndim == 3 and a.shape[2] == 3:
        a = cv2.cvtColor(a, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".png", a)
    if not ok:
        raise OutputFault(f"PNG encoding failed for an image of shape {img.shape}")
    return buf.tobytes()


def write_png(path, img: np.ndarray, rgb: bool = True) -> None:
    write_bytes(path, encode_png(img, rgb))


def write_figure(path, fig, **savefig_kw) -> None:
    """A matplotlib figure as PNG (``savefig`` into memory, then a checked, fsynced write)."""
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", **savefig_kw)
    write_bytes(path, buf.getvalue())


def write_text(path, text: str) -> None:
    write_bytes(path, text.encode())


def _exr_attr(name: str, kind: str, value: bytes) -> bytes:
    return name.encode() + b"\0" + kind.encode() + b"\0" + struct.pack("<i", len(value)) + value


def exr_bytes(arr: np.ndarray) -> bytes:
    """Uncompressed scanline OpenEXR of a float32 image, ``(H, W)`` or ``(H, W, 1)``
    (channel ``Y``) or ``(H, W, 3)`` (``R``, ``G``, ``B``); NaN written as 0. The one EXR
    encoder (render directories and datasets): built with numpy in memory, no renderer
    needed (Mitsuba's writer took ~0.1 s per 600 x 600 image); the same array gives the same
    bytes; Mitsuba's reader and :func:`omnistereo.dataset.loader.read_exr` return the array
    exactly (tested).
    """
    a = np.nan_to_num(np.asarray(arr, dtype=np.float32), nan=0.0)
    if a.ndim == 2 or (a.ndim == 3 and a.shape[2] == 1):
        a = a.reshape(a.shape[0], a.shape[1], 1)
        names = ["Y"]
    elif a.ndim == 3 and a.shape[2] == 3:
        names = ["R", "G", "B"]
    else:
        raise ValueError(f"EXR needs (H, W) or (H, W, 3), got {a.shape}")
    H, W, _ = a.shape
    order = sorted(range(len(names)), key=lambda k: names[k])  # channels in name order
    ch = (
        b"".join(names[k].encode() + b"\0" + struct.pack("<iB3xii", 2, 0, 1, 1) for k in order)
        + b"\0"
    )
    box = struct.pack("<iiii", 0, 0, W - 1, H - 1)
    header = (
        struct.pack("<ii", 20000630, 2)
        + _exr_attr("channels", "chlist", ch)
        + _exr_attr("compression", "compression", b"\0")
        + _exr_attr("dataWindow", "box2i", box)
        + _exr_attr("displayWindow", "box2i", box)
        + _exr_attr("lineOrder", "lineOrder", b"\0")
        + _exr_attr("pixelAspectRatio", "float", struct.pack("<f", 1.0))
        + _exr_attr("screenWindowCenter", "v2f", struct.pack("<ff", 0.0, 0.0))
        + _exr_attr("screenWindowWidth", "float", struct.pack("<f", 1.0))
        + b"\0"
    )
    line = 4 * W * len(names)
    rows = np.empty((H, 8 + line), dtype=np.uint8)
    rows[:, :4] = np.arange(H, dtype="<i4").view(np.uint8).reshape(H, 4)
    rows[:, 4:8] = np.frombuffer(struct.pack("<i", line), dtype=np.uint8)
    data = np.ascontiguousarray(a[..., order].transpose(0, 2, 1)).astype("<f4")
    rows[:, 8:] = data.view(np.uint8).reshape(H, line)
    start = len(header) + 8 * H
    offsets = (start + np.arange(H, dtype=np.int64) * (8 + line)).astype("<u8")
    return header + offsets.tobytes() + rows.tobytes()


def write_exr(path, arr: np.ndarray) -> None:
    """Float32 OpenEXR (:func:`exr_bytes`: uncompressed, NaN written as 0); checked."""
    write_bytes(path, exr_bytes(arr))


# --- one writer per destination ---------------------------------------------------------------


def real_path(dest) -> Path:
    """``dest`` with its folder resolved (symlinks, ``..``): the one name every writer of that
    destination agrees on, however it was reached. ``dest`` itself is never a symlink (refused
    by :func:`check_output`)."""
    dest = Path(dest)
    return Path(os.path.realpath(dest.parent)) / dest.name


def _lock_path(dest: Path) -> Path:
    real = real_path(dest)
    return real.parent / f".{real.name}.lock"


@contextlib.contextmanager
def output_lock(dest) -> Iterator[None]:
    """Hold the exclusive lock of ``dest`` (``.NAME.lock`` beside it); refuse if held."""
    dest = Path(dest)
    with checked(dest.parent):
        dest.parent.mkdir(parents=True, exist_ok=True)
    lp = _lock_path(dest)
    while True:
        with checked(lp):
            # O_NOFOLLOW: a symlink planted at the lock path never truncates its target
            fd = os.open(lp, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            try:
                other = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            finally:
                os.close(fd)
            raise OutputBusy(
                f"{dest}: another omnistereo process (pid {other}) is writing it; "
                "wait for it or choose another --out"
            ) from None
        # the holder before us may have unlinked the file we opened: lock the live one
        try:
            a, b = os.fstat(fd), os.stat(lp)
            same = (a.st_dev, a.st_ino) == (b.st_dev, b.st_ino)
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    dfd = None
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        dfd = _identity_lock(dest)
        yield
    finally:
        with contextlib.suppress(OSError):
            os.unlink(lp)
        os.close(fd)
        if dfd is not None:
            os.close(dfd)


def _identity_lock(dest: Path) -> int | None:
    """An existing folder at ``dest`` is locked by its identity too (``flock`` on the folder
    itself: its device and inode, whatever path reached it), so a second writer through a
    bind mount or another alias of the folder is refused; return the folder's fd (None: no
    folder there yet)."""
    try:
        dfd = os.open(dest, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
    except OSError:
        return None
    try:
        fcntl.flock(dfd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(dfd)
        raise OutputBusy(
            f"{dest}: another omnistereo process is writing this folder (reached by another "
            "path: a bind mount or an alias); wait for it or choose another --out"
        ) from None
    except OSError:  # a file system without flock: the path lock alone
        os.close(dfd)
        return None
    return dfd


#: the writer's own temporaries (:func:`_temp_name`) and locks (:func:`_lock_path`)
_TEMP_RE = re.compile(r"\..+\.(tmp|old)-\d+-[0-9a-f]{8}|\..+\.lock")


def _temp_name(dest: Path, kind: str) -> Path:
    return dest.parent / f".{dest.name}.{kind}-{os.getpid()}-{secrets.token_hex(4)}"


def remove_stale(dest) -> list[Path]:
    """Delete the temporaries an interrupted writer of ``dest`` left (call with the lock held)."""
    dest = Path(dest)
    gone = []
    for kind in ("tmp", "old"):
        for p in dest.parent.glob(f".{glob_escape(dest.name)}.{kind}-*"):
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p, ignore_errors=True)
            else:
                with contextlib.suppress(OSError):
                    p.unlink()
            gone.append(p)
    return gone


def glob_escape(s: str) -> str:
    return re.sub(r"([\[\]*?])", r"[\1]", s)


#: the commands whose results are directories, by the kind recorded in the result
KINDS = {
    "render": "omnistereo render",
    "evaluate": "omnistereo evaluate",
    "simulate": "omnistereo simulate",
    "preview": "omnistereo preview",
    "dataset": "omnistereo dataset",
    "sample": "omnistereo dataset (one sample)",
    # files
    "rig": "omnistereo design or calibrate-rig",
    "calibration": "omnistereo calibrate",
    "export": "omnistereo export",
    "tolerance": "omnistereo tolerance",
    "calibration-report": "omnistereo calibrate --report",
    "rig-calibration-report": "omnistereo calibrate-rig --report",
    "unwarp": "omnistereo unwarp",
    "shards": "omnistereo dataset export",
    "calibration-bench": "omnistereo calibration-bench",
}
#: the kind of a result is recorded by the file only that command writes at its top: the
#: first of its files in this list (no marker file is added, so every result keeps exactly
#: the files its contract lists)
SIGNATURES = (
    ("dataset.json", "dataset"),
    ("manifest.jsonl", "dataset"),
    ("meta.json", "sample"),
    ("report.json", "evaluate"),
    ("table3.json", "evaluate"),
    ("preview.json", "preview"),
    ("simulation.json", "simulate"),
    ("table1.json", "simulate"),
    ("table2.json", "simulate"),
    ("tolerance.json", "tolerance"),
    ("labels.json", "render"),
    ("unwarp.json", "unwarp"),
    ("shards.json", "shards"),
    ("calibration_bench.json", "calibration-bench"),
    ("calibration_report.json", "calibration-report"),
    ("rig_calibration_report.json", "rig-calibration-report"),
)
#: files by which an existing directory is recognised as an earlier omnistereo result: only
#: such a directory (or an empty one) is replaced whole; any other is refused, so
#: ``--out ~/Pictures`` never deletes photos
RESULT_FILES = frozenset(name for name, _ in SIGNATURES)


def result_kind(dest) -> str | None:
    """The kind of the result at ``dest`` (a key of :data:`KINDS`) by its files
    (:data:`SIGNATURES`: a folder holding ``dataset.json`` or ``manifest.jsonl`` is always a
    dataset), or None (not a result, or empty)."""
    if os.path.isfile(dest):
        return _file_kind(Path(dest))
    try:
        names = {e.name for e in os.scandir(dest)}
    except OSError:
        return None
    return next((kind for name, kind in SIGNATURES if name in names), None)


def _file_kind(path: Path) -> str | None:
    """``rig`` (a JSON object with ``cameras``), ``calibration`` (one with
    ``opencv_omnidir``), or None: any other file (an export, an earlier file of the user's,
    something unreadable) is recognised by no command."""
    from scenes.inputs import read_bytes

    try:
        data = json.loads(read_bytes(path, what="result"))
    except (InputError, ValueError, RecursionError):
        return None
    if not isinstance(data, dict):
        return None
    if "cameras" in data:
        return "rig"
    if "opencv_omnidir" in data:
        return "calibration"
    return None


def check_kind(dest, kind: str | None) -> None:
    """Refuse to replace a result that another command made: a dataset is replaced by the
    dataset command only (``kind="dataset"``: its own resume or ``--overwrite``), whatever
    ``kind`` says; a result of a known kind (a folder, a rig or calibration JSON) only by a
    writer of that kind. ``kind=None`` (a writer that does not say) may replace any result but
    a dataset."""
    if kind is not None and kind not in KINDS:
        raise ValueError(f"unknown result kind {kind!r}")
    if kind is None and not os.path.isdir(dest):
        return  # a file is never a dataset: nothing to read
    found = result_kind(dest)
    if found is None or found == kind:
        return
    if found == "dataset":
        raise InputError(
            f"{dest}: is a dataset (made by omnistereo dataset); only the dataset command "
            "resumes or overwrites it: give another --out"
        )
    if kind is not None:
        raise InputError(
            f"{dest}: holds a {found} result (made by {KINDS[found]}); only that command "
            "replaces it: give another --out"
        )


def _replaceable(dest: Path) -> None:
    """Refuse to replace a directory that is not an earlier result, or that holds the working
    directory (``--out .``, ``--out ..``, ``--out ~`` from inside it)."""
    real = dest.resolve()
    here = Path.cwd().resolve()
    if real == Path(real.anchor) or real == Path.home().resolve() or here.is_relative_to(real):
        raise InputError(
            f"{dest}: is the working directory, one above it, the home folder or the root; "
            "give a new or empty folder for --out"
        )
    with checked(dest):  # a writer's own temporaries aside (an interrupted run's leftovers)
        names = [e.name for e in os.scandir(dest) if not _TEMP_RE.fullmatch(e.name)]
    if names and not RESULT_FILES.intersection(names):
        raise InputError(
            f"{dest}: exists, is not empty and is not an omnistereo result "
            f"({len(names)} entries, e.g. {sorted(names)[0]!r}); give a new or empty folder"
        )
    # hidden entries (.git, .env) are never part of a result: a folder holding one, beside a
    # result's files, holds something of the user's (the writer's own temporaries aside)
    hidden = sorted(n for n in names if n.startswith("."))
    if hidden:
        raise InputError(
            f"{dest}: holds {hidden[0]!r}, which no omnistereo result holds; "
            "give a new or empty folder"
        )


def _node(dest: Path) -> str | None:
    """What ``dest`` is when it is no file or folder a result may replace, else None."""
    try:
        mode = os.lstat(dest).st_mode
    except (FileNotFoundError, NotADirectoryError):
        return None
    except OSError as err:
        raise InputError(f"{dest}: cannot check ({err.strerror})") from None
    for test, what in (
        (stat.S_ISLNK, "a symbolic link (give the real path)"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return what
    return None


#: the files and folders the running command reads (set by the CLI from its arguments,
#: :func:`command_inputs`): no output of it may be, hold or lie inside one of them
_INPUTS: contextvars.ContextVar[tuple] = contextvars.ContextVar("omnistereo_inputs", default=())


@contextlib.contextmanager
def command_inputs(paths) -> Iterator[None]:
    """Within the block, every output (:func:`check_output`, :func:`atomic_dir`,
    :func:`atomic_file`) is checked against ``paths`` too, as against its own ``inputs``."""
    token = _INPUTS.set(tuple(Path(p) for p in paths if p is not None))
    try:
        yield
    finally:
        _INPUTS.reset(token)


def _check_inputs(dest: Path, inputs) -> None:
    """Refuse an output that is one of ``inputs`` (hard links and symlinks included), a folder
    that holds one (it is replaced whole), or a path inside an input folder."""
    real = Path(os.path.realpath(dest))
    for src in inputs:
        if src is None:
            continue
        src = Path(src)
        if _same(dest, src):
            raise InputError(f"{dest}: is also an input of this command; give another --out")
        rsrc = Path(os.path.realpath(src))
        if rsrc.is_relative_to(real):
            raise InputError(
                f"{dest}: holds {src}, an input of this command (the output replaces the "
                "folder whole); give another --out"
            )
        if os.path.isdir(rsrc) and real.is_relative_to(rsrc):
            raise InputError(
                f"{dest}: is inside {src}, an input of this command; give another --out"
            )


def _check_dest(dest: Path, want_dir: bool, kind: str | None = None, inputs=()) -> None:
    """Refuse what no write can fix, without touching the file system."""
    if dest.name == ".." and len(dest.parts) > 1:
        raise InputError(f"{dest}: ends in '..'; name the folder itself for --out")
    node = _node(dest)
    if node is not None:
        raise InputError(f"{dest}: is {node}; an output must be a new path, a file or a folder")
    _check_inputs(dest, (*inputs, *_INPUTS.get()))
    if dest.exists():
        if want_dir and not dest.is_dir():
            raise InputError(f"{dest}: exists and is not a directory")
        if not want_dir and dest.is_dir():
            raise InputError(f"{dest}: is a directory, a file is wanted")
        if want_dir:
            _replaceable(dest)
        check_kind(dest, kind)
    if kind is not None:
        _outside_results(dest)
    for parent in [dest.parent, *dest.parent.parents]:
        if parent.exists():
            if not parent.is_dir():
                raise InputError(f"{dest}: {parent} is not a directory")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise InputError(f"{dest}: cannot write in {parent} (no permission or read-only)")
            break


def _outside_results(dest: Path) -> None:
    """Refuse a path inside another command's result (a folder whose top holds one of the
    :data:`SIGNATURES` files): that result would keep claiming to be whole with a file it
    does not list, or lose one it does (``render --out EVAL/render``, ``design --out
    EVAL/rig.json``); inside a dataset only the dataset command writes. The writers' own
    temporaries (a result being built) and the home folder and root (never results) are
    not looked into."""
    home = Path.home().resolve()
    for up in real_path(dest).parents:
        if up == home or up == Path(up.anchor):
            continue
        if _TEMP_RE.fullmatch(up.name):
            break  # inside a result being built: that writer's own business
        found = next((k for name, k in SIGNATURES if os.path.lexists(up / name)), None)
        if found == "dataset":
            raise InputError(
                f"{dest}: is inside the dataset {up} (only omnistereo dataset writes there); "
                "give another --out"
            )
        if found is not None:
            raise InputError(
                f"{dest}: is inside {up}, a result of {KINDS[found]} (it would no longer "
                "be whole); give another --out"
            )


def _same(a: Path, b: Path) -> bool:
    """Whether two paths name one file (hard links, symlinks, ``..`` included)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.realpath(a) == os.path.realpath(b)


def _prepare_parent(dest: Path, want_dir: bool, kind: str | None = None) -> None:
    _check_dest(dest, want_dir, kind)
    with checked(dest.parent):
        dest.parent.mkdir(parents=True, exist_ok=True)
    if not os.access(dest.parent, os.W_OK | os.X_OK):
        raise InputError(f"{dest}: cannot write in {dest.parent} (no permission or read-only)")


def check_output(dest, want_dir: bool = True, *, kind: str | None = None, inputs=()) -> Path:
    """Validate an output path before any work (so a bad --out costs nothing); creates
    nothing (missing parent folders are made when the result is written).

    Refused (:class:`InputError`): a symlink, device, FIFO or socket at ``dest``; ``dest``
    naming one of ``inputs`` (the command's own source files); a folder that is not an earlier
    result, or a result :func:`check_kind` keeps from a writer of ``kind``."""
    dest = Path(dest)
    _check_dest(dest, want_dir, kind, inputs)
    return dest


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100
_libc = None


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two paths (Linux renameat2); False where not supported."""
    global _libc
    try:
        if _libc is None:
            _libc = ctypes.CDLL(None, use_errno=True)
        fn = _libc.renameat2
    except (OSError, AttributeError):
        return False
    r = fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if r == 0:
        return True
    e = ctypes.get_errno()
    if e in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP):
        return False
    raise OSError(e, os.strerror(e), str(b))


def _fsync_tree(root: Path) -> None:
    for dirpath, _dirs, files in os.walk(root):
        for f in files:
            _fsync_path(Path(dirpath) / f)
        _fsync_path(Path(dirpath), directory=True)


def _commit(tmp: Path, dest: Path, is_dir: bool) -> None:
    """Rename the complete (fsynced) ``tmp`` onto ``dest``."""
    if dest.exists() and is_dir:
        if not _exchange(tmp, dest):
            old = _temp_name(dest, "old")
            os.rename(dest, old)
            os.rename(tmp, dest)
            tmp = old
        shutil.rmtree(tmp, ignore_errors=True)  # tmp now holds the previous result
    else:
        os.replace(tmp, dest)
    _fsync_path(dest.parent, directory=True)


#: the results completed inside :func:`all_or_nothing`, waiting for its end to be committed
_PENDING: contextvars.ContextVar[list | None] = contextvars.ContextVar(
    "omnistereo_pending", default=None
)


class _Staged:
    """One result being built: its temporary, its lock, its kind; committed or discarded."""

    def __init__(self, dest: Path, is_dir: bool, lock: bool, kind: str | None):
        self.dest, self.is_dir, self.kind = dest, is_dir, kind
        self.locks = contextlib.ExitStack()
        if lock:
            self.locks.enter_context(output_lock(dest))
        try:
            remove_stale(dest)
            self.tmp = _temp_name(dest, "tmp")
            if is_dir:
                with checked(self.tmp):
                    self.tmp.mkdir()
        except BaseException:
            self.locks.close()
            raise

    def discard(self) -> None:
        if self.is_dir:
            shutil.rmtree(self.tmp, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                self.tmp.unlink()
        self.locks.close()

    def finish(self) -> None:
        """The body is done: fsync; commit now or at the end of the enclosing
        :func:`all_or_nothing`."""
        try:
            with checked(self.dest):
                if self.is_dir:
                    _fsync_tree(self.tmp)
                else:
                    if not self.tmp.exists():
                        raise OutputFault(f"{self.dest}: nothing was written")
                    _fsync_path(self.tmp)
        except BaseException:
            self.discard()
            raise
        pending = _PENDING.get()
        if pending is None:
            self.commit()
        else:
            pending.append(self)

    def commit(self) -> None:
        try:
            with checked(self.dest):
                if self.dest.exists():
                    check_kind(self.dest, self.kind)  # again, under the lock
                _commit(self.tmp, self.dest, self.is_dir)
        except BaseException:
            self.discard()
            raise
        self.locks.close()


@contextlib.contextmanager
def all_or_nothing() -> Iterator[None]:
    """Results completed inside (:func:`atomic_file`, :func:`atomic_dir`) are renamed into
    place only when the block ends without an exception, one after the other; on an exception
    none is (their temporaries removed, earlier results untouched). Their locks are held
    until then. Used where one command writes two results (``design --out R --preview P``).
    Nested blocks join the outermost."""
    if _PENDING.get() is not None:
        yield
        return
    pending: list[_Staged] = []
    token = _PENDING.set(pending)
    try:
        yield
    except BaseException:
        for st in pending:
            st.discard()
        raise
    finally:
        _PENDING.reset(token)
    for k, st in enumerate(pending):
        try:
            st.commit()  # renames only: all the writing (and fsync) is done
        except BaseException:
            for rest in pending[k + 1 :]:
                rest.discard()
            raise


@contextlib.contextmanager
def _atomic(dest, is_dir: bool, lock: bool, kind: str | None) -> Iterator[Path]:
    """The body of :func:`atomic_dir` and :func:`atomic_file`: stage, then commit or discard."""
    dest = Path(dest)
    _prepare_parent(dest, want_dir=is_dir, kind=kind)
    st = _Staged(dest, is_dir, lock, kind)
    try:
        yield st.tmp
    except BaseException:
        st.discard()
        raise
    st.finish()


def atomic_dir(dest, *, lock: bool = True, kind: str | None = None):
    """Yield a fresh temporary directory beside ``dest``; on success it replaces ``dest``
    whole, on any exception (KeyboardInterrupt included) it is deleted and ``dest`` is as it
    was. ``lock=False`` when the caller already holds :func:`output_lock` of ``dest``.

    ``kind`` (a key of :data:`KINDS`: the writer's command) is checked against the result it
    would replace (:func:`check_kind`), before and again, under the lock, at the commit."""
    return _atomic(dest, True, lock, kind)


def atomic_file(dest, *, lock: bool = True, kind: str | None = None):
    """Yield a temporary path beside ``dest`` to write; on success it is fsynced and renamed
    onto ``dest``; on failure it is removed and ``dest`` is untouched. ``kind`` (``rig``,
    ``calibration``, ``export``) is checked against the file it would replace, as
    :func:`atomic_dir` does."""
    return _atomic(dest, False, lock, kind)


def write_file_atomic(dest, data: bytes | str, kind: str | None = None) -> None:
    """Write one whole file atomically (locked, checked, fsynced)."""
    if isinstance(data, str):
        data = data.encode()
    with atomic_file(dest, kind=kind) as tmp:
        write_bytes(tmp, data)


def write_json_atomic(dest, obj, kind: str | None = None) -> None:
    write_file_atomic(dest, json_bytes(obj), kind)

"""scenes/outputs.py: atomic files and directories, one writer per destination, checked writes."""

import errno
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from scenes.errors import InputError
from scenes.outputs import (
    OutputBusy,
    OutputFault,
    atomic_dir,
    atomic_file,
    check_output,
    encode_png,
    os_error,
    output_lock,
    remove_stale,
    validate_name,
    write_figure,
    write_json,
    write_json_atomic,
    write_png,
)


def _tree(d):
    """{relative path: bytes} of every file under ``d``."""
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def _siblings(d):
    return sorted(p.name for p in d.parent.iterdir() if p.name != d.name)


def test_atomic_dir_replaces_whole_and_failure_keeps_the_old(tmp_path):
    dest = tmp_path / "out"
    with atomic_dir(dest) as tmp:
        (tmp / "labels.json").write_text("one")
        (tmp / "b.txt").write_text("one")
        assert not dest.exists()  # nothing at the destination before the commit
    assert _tree(dest) == {"labels.json": b"one", "b.txt": b"one"}
    with pytest.raises(RuntimeError), atomic_dir(dest) as tmp:
        (tmp / "labels.json").write_text("two")
        raise RuntimeError("boom")
    assert _tree(dest) == {"labels.json": b"one", "b.txt": b"one"}
    with pytest.raises(KeyboardInterrupt), atomic_dir(dest) as tmp:
        (tmp / "labels.json").write_text("two")
        raise KeyboardInterrupt
    assert _tree(dest) == {"labels.json": b"one", "b.txt": b"one"}
    assert _siblings(dest) == []  # no temporaries, no lock left
    with atomic_dir(dest) as tmp:
        (tmp / "report.json").write_text("three")
    assert _tree(dest) == {"report.json": b"three"}  # never a mix of two runs


def test_atomic_file_and_json(tmp_path):
    dest = tmp_path / "sub" / "r.json"
    write_json_atomic(dest, {"x": 1})
    assert dest.read_text().strip().replace(" ", "").replace("\n", "") == '{"x":1}'
    with pytest.raises(ValueError), atomic_file(dest) as tmp:
        tmp.write_text("half")
        raise ValueError
    assert '"x"' in dest.read_text()
    with pytest.raises(ValueError):  # NaN in a result is refused, the old file stays
        write_json_atomic(dest, {"x": float("nan")})
    assert '"x"' in dest.read_text()
    with pytest.raises(OutputFault), atomic_file(dest):
        pass  # nothing written -> refused, not an empty file
    assert _siblings(dest) == []


def test_stale_temporaries_are_removed_by_the_next_writer(tmp_path):
    dest = tmp_path / "out"
    stale = [tmp_path / ".out.tmp-123-abcd", tmp_path / ".out.old-9-ffff"]
    stale[0].mkdir()
    (stale[0] / "left.png").write_bytes(b"x")
    stale[1].write_text("y")
    keep = tmp_path / ".other.tmp-1-aaaa"
    keep.write_text("not ours")
    with atomic_dir(dest) as tmp:
        (tmp / "labels.json").write_text("1")
    assert not any(p.exists() for p in stale) and keep.exists()
    assert remove_stale(dest) == []


def test_check_output_creates_nothing_and_refuses_what_no_write_fixes(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    d = tmp_path / "dir"
    d.mkdir()
    assert check_output(tmp_path / "a" / "b" / "c") == tmp_path / "a" / "b" / "c"
    assert not (tmp_path / "a").exists()
    for dest, want_dir, frag in (
        (f, True, "not a directory"),
        (d, False, "is a directory"),
        (f / "x", True, "is not a directory"),
        (f / "x" / "y.json", False, "is not a directory"),
    ):
        with pytest.raises(InputError, match=frag):
            check_output(dest, want_dir)


def test_second_writer_is_refused_naming_the_other_process(tmp_path):
    dest = tmp_path / "out"
    code = (
        "import sys, time; from scenes.outputs import output_lock\n"
        f"with output_lock({str(dest)!r}):\n"
        "    print('locked', flush=True); time.sleep(30)\n"
    )
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "locked"
        with pytest.raises(OutputBusy, match=f"pid {p.pid}"):
            with atomic_dir(dest):
                pass
        assert not dest.exists()
    finally:
        p.kill()
        p.wait()
    # the holder died: the lock goes with it (flock), the next writer proceeds
    with atomic_dir(dest) as tmp:
        (tmp / "labels.json").write_text("1")
    assert _tree(dest) == {"labels.json": b"1"}


def test_lock_released_and_reacquired_in_one_process(tmp_path):
    dest = tmp_path / "out"
    for _ in range(3):
        t = time.perf_counter()
        with output_lock(dest):
            assert (tmp_path / ".out.lock").read_text().strip() == str(os.getpid())
        assert time.perf_counter() - t < 5
    assert not (tmp_path / ".out.lock").exists()


@pytest.mark.parametrize(
    "name,ok",
    [
        ("left", True),
        ("cam_0.v2-b", True),
        ("../x", False),
        ("/abs/x", False),
        ("sub/left", False),
        ("..", False),
        (".hidden", False),
        ("-rf", False),
        ("", False),
        ("a" * 65, False),
        ("caf\u00e9", False),
        (3, False),
    ],
)
def test_validate_name(name, ok):
    if ok:
        assert validate_name(name) == name
    else:
        with pytest.raises(InputError, match="no path separators"):
            validate_name(name)


def test_os_errors_map_to_fault_or_input():
    assert isinstance(os_error(OSError(errno.ENOSPC, "No space left on device")), OutputFault)
    assert isinstance(os_error(OSError(errno.EIO, "I/O error")), OutputFault)
    assert isinstance(os_error(OSError(errno.EACCES, "Permission denied")), InputError)
    assert isinstance(os_error(OSError(errno.EROFS, "Read-only file system")), InputError)


def test_checked_png_json_and_figure_writes(tmp_path, rng):
    import cv2

    img = rng.integers(0, 256, (20, 30, 3), dtype=np.uint8)
    write_png(tmp_path / "a.png", img)
    back = cv2.cvtColor(cv2.imread(str(tmp_path / "a.png")), cv2.COLOR_BGR2RGB)
    assert np.array_equal(back, img)
    with pytest.raises(TypeError):
        encode_png(img.astype(np.float32))
    with pytest.raises(InputError, match="cannot write"):
        write_json(tmp_path / "missing-dir" / "x.json", {"a": 1})  # ENOENT is the user's path
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([0, 1], [1, 0])
    write_figure(tmp_path / "f.png", fig, dpi=40)
    plt.close(fig)
    assert cv2.imread(str(tmp_path / "f.png")) is not None


def test_a_folder_that_is_not_an_earlier_result_is_never_replaced(tmp_path, monkeypatch):
    photos = tmp_path / "Pictures"
    photos.mkdir()
    (photos / "holiday.jpg").write_bytes(b"precious")
    for call in (lambda: check_output(photos), lambda: atomic_dir(photos).__enter__()):
        with pytest.raises(InputError, match="is not an omnistereo result"):
            call()
    assert _tree(photos) == {"holiday.jpg": b"precious"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["Pictures"]
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / ".hidden").write_text("dot files do not count")
    assert check_output(empty) == empty
    monkeypatch.chdir(photos)
    for dest in (".", "..", str(tmp_path)):  # the working directory or one above it
        with pytest.raises(InputError, match="working directory"):
            check_output(dest)
    assert _tree(photos) == {"holiday.jpg": b"precious"}

"""scenes/outputs.py: atomic files and directories, one writer per destination, checked writes."""

import errno
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from scenes.errors import InputError
from scenes.outputs import (
    OutputBusy,
    OutputFault,
    all_or_nothing,
    atomic_dir,
    atomic_file,
    check_kind,
    check_output,
    encode_png,
    os_error,
    output_lock,
    real_path,
    remove_stale,
    result_kind,
    validate_name,
    write_figure,
    write_json,
    write_json_atomic,
    write_png,
)

ROOT = Path(__file__).resolve().parents[1]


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
    assert check_output(empty) == empty  # empty: holds nothing at all
    (empty / ".git").mkdir()  # hidden files count: a folder of only .git is not empty
    with pytest.raises(InputError, match="is not an omnistereo result"):
        check_output(empty)
    (empty / "labels.json").write_text("{}")  # nor is a result holding one replaced
    with pytest.raises(InputError, match=r"'\.git', which no omnistereo result holds"):
        check_output(empty)
    monkeypatch.chdir(photos)
    for dest in (".", "..", str(tmp_path)):  # the working directory or one above it
        with pytest.raises(InputError, match="working directory"):
            check_output(dest)
    assert _tree(photos) == {"holiday.jpg": b"precious"}


# --- issue 18: result kinds, real-path locks, outputs that are no file, all or nothing ------
def _result(d, kind_file=None):
    d.mkdir(parents=True)
    if kind_file:
        (d / kind_file).write_text("{}")
    (d / "earlier.txt").write_text("earlier")
    return _tree(d)


#: the file each writer's own results hold (what records their kind)
OWN = {"render": "labels.json", "preview": "preview.json", "evaluate": "report.json"}
OWN.update(simulate="table2.json", dataset="dataset.json")

# (the file that records the kind of what is at dest, the writer's kind, refused with);
# None: replaced
KIND_CASES = [
    ("dataset.json", None, "is a dataset"),
    ("dataset.json", "render", "is a dataset"),
    ("manifest.jsonl", "preview", "is a dataset"),  # a dataset whose dataset.json is missing
    ("dataset.json", "dataset", None),
    ("meta.json", "render", "holds a sample result"),
    ("labels.json", "render", None),
    ("labels.json", "preview", "holds a render result"),
    ("labels.json", None, None),  # a writer that does not say: any result but datasets
    ("preview.json", "render", "holds a preview result"),
    ("preview.json", "preview", None),
    ("report.json", "simulate", "holds a evaluate result"),
    ("table3.json", "evaluate", None),
    ("simulation.json", "simulate", None),
    ("table1.json", "render", "holds a simulate result"),
    (None, "render", "not an omnistereo result"),
]


@pytest.mark.parametrize("existing,kind,refused", KIND_CASES)
def test_a_result_is_replaced_only_by_its_own_kind(tmp_path, existing, kind, refused):
    dest = tmp_path / "out"
    before = _result(dest, existing)
    if refused:
        for call in (
            lambda: check_output(dest, kind=kind),
            lambda: atomic_dir(dest, kind=kind).__enter__(),
        ):
            with pytest.raises(InputError, match=refused):
                call()
        assert _tree(dest) == before and _siblings(dest) == []
        return
    assert check_output(dest, kind=kind) == dest
    new = OWN.get(kind, "labels.json")
    with atomic_dir(dest, kind=kind) as tmp:
        (tmp / new).write_text("new")
    assert _tree(dest) == {new: b"new"}  # whole: nothing of the earlier result, no marker
    assert result_kind(dest) == (kind or "render")
    assert _siblings(dest) == []


def test_the_kind_is_checked_again_under_the_lock_at_the_commit(tmp_path):
    """A dataset that appears while a render is being built is not replaced by it."""
    dest = tmp_path / "out"
    with pytest.raises(InputError, match="is a dataset"):
        with atomic_dir(dest, kind="render") as tmp:
            (tmp / "labels.json").write_text("{}")
            dest.mkdir()
            (dest / "dataset.json").write_text("{}")
    assert _tree(dest) == {"dataset.json": b"{}"} and _siblings(dest) == []
    with pytest.raises(ValueError, match="unknown result kind"):
        check_kind(dest, "photos")


@pytest.mark.parametrize("want_dir", [True, False])
def test_outputs_that_are_no_file_or_folder_are_refused(tmp_path, want_dir):
    import socket

    (tmp_path / "target").mkdir() if want_dir else (tmp_path / "target").write_text("t")
    (tmp_path / "link").symlink_to("target")
    (tmp_path / "dangling").symlink_to("nowhere")
    os.mkfifo(tmp_path / "fifo")
    s = socket.socket(socket.AF_UNIX)
    s.bind(str(tmp_path / "sock"))
    try:
        for name, frag in (
            ("link", "symbolic link"),
            ("dangling", "symbolic link"),
            ("fifo", "a FIFO"),
            ("sock", "a socket"),
            ("/dev/null", "character device"),
        ):
            dest = tmp_path / name
            with pytest.raises(InputError, match=frag):
                check_output(dest, want_dir)
            writer = atomic_dir if want_dir else atomic_file
            with pytest.raises(InputError, match=frag):
                writer(dest).__enter__()
    finally:
        s.close()
    assert os.readlink(tmp_path / "link") == "target"
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "dangling",
        "fifo",
        "link",
        "sock",
        "target",
    ]


def test_an_output_that_is_an_input_is_refused(tmp_path):
    src = tmp_path / "calib.json"
    src.write_text("{}")
    (tmp_path / "d").mkdir()
    os.link(src, tmp_path / "hard.json")
    for dest in (src, tmp_path / "d" / ".." / "calib.json", tmp_path / "hard.json"):
        with pytest.raises(InputError, match="is also an input"):
            check_output(dest, want_dir=False, inputs=(src,))
    assert check_output(tmp_path / "other.json", want_dir=False, inputs=(src,))


def test_the_lock_is_taken_on_the_real_path(tmp_path):
    """Through a symlinked folder or ``..`` the same destination has the same lock."""
    real = tmp_path / "real"
    real.mkdir()
    (tmp_path / "alias").symlink_to("real")
    (real / "sub").mkdir()
    dest = real / "out"
    code = (
        "import time; from scenes.outputs import output_lock\n"
        f"with output_lock({str(dest)!r}):\n"
        "    print('locked', flush=True); time.sleep(30)\n"
    )
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "locked"
        for other in (tmp_path / "alias" / "out", real / "sub" / ".." / "out"):
            assert real_path(other) == real_path(dest)
            with pytest.raises(OutputBusy, match=f"pid {p.pid}"):
                with atomic_dir(other):
                    pass
        assert not dest.exists()
    finally:
        p.kill()
        p.wait()


def test_all_or_nothing_commits_both_results_or_neither(tmp_path):
    rig, prev = tmp_path / "rig.json", tmp_path / "P"
    rig.write_text("earlier rig")
    # the second result fails (a full disk): the first, already complete, is not committed
    with pytest.raises(OutputFault), all_or_nothing():
        write_json_atomic(rig, {"new": 1})
        assert rig.read_text() == "earlier rig"  # complete, fsynced, not yet in place
        assert (tmp_path / ".rig.json.lock").exists()  # its lock held until the end
        with atomic_dir(prev, kind="preview") as tmp:
            raise os_error(OSError(errno.ENOSPC, "No space left on device"), tmp)
    assert rig.read_text() == "earlier rig" and not prev.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rig.json"]
    # an interrupt after both were complete: neither
    with pytest.raises(KeyboardInterrupt), all_or_nothing():
        write_json_atomic(rig, {"new": 2})
        with atomic_dir(prev, kind="preview") as tmp:
            (tmp / "preview.json").write_text("{}")
        raise KeyboardInterrupt
    assert rig.read_text() == "earlier rig" and not prev.exists()
    # success: both, and nested blocks join the outer one
    with all_or_nothing():
        write_json_atomic(rig, {"new": 3})
        with all_or_nothing(), atomic_dir(prev, kind="preview") as tmp:
            (tmp / "preview.json").write_text("{}")
        assert not prev.exists()
    assert json.loads(rig.read_text()) == {"new": 3} and (prev / "preview.json").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["P", "rig.json"]


def test_design_with_preview_on_a_full_disk_writes_neither(tmp_path, monkeypatch, capsys):
    """``design --out rig.json --preview P``: the preview fails writing (ENOSPC): exit 1,
    and rig.json is not written either."""
    import importlib

    from omnistereo.cli import main
    from scenes.room import EXAMPLES

    # design imports design_preview from the preview command's module when it runs
    pc = importlib.import_module("omnistereo.commands.preview")

    def full_disk(args, rig, room):
        with atomic_dir(args.preview, kind="preview") as tmp:
            (tmp / "preview.json").write_text("{}")
            raise os_error(OSError(errno.ENOSPC, "No space left on device"), tmp / "plan.png")

    monkeypatch.setattr(pc, "design_preview", full_disk)
    rig, prev = tmp_path / "rig.json", tmp_path / "P"
    room = str(EXAMPLES / "paper-room.toml")
    assert main(["design", room, "--out", str(rig), "--preview", str(prev)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "No space left" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == []

    def fine(args, rig, room):
        with atomic_dir(args.preview, kind="preview") as tmp:
            (tmp / "preview.json").write_text("{}")

    monkeypatch.setattr(pc, "design_preview", fine)
    assert main(["design", room, "--out", str(rig), "--preview", str(prev)]) == 0
    assert json.loads(rig.read_text())["cameras"] and result_kind(prev) == "preview"


@pytest.mark.parametrize(
    "content,kind,refused",
    [
        ('{"cameras": []}', "rig", None),
        ('{"cameras": []}', "export", "holds a rig result"),
        ('{"cameras": []}', "calibration", "holds a rig result"),
        ('{"opencv_omnidir": {}}', "calibration", None),
        ('{"opencv_omnidir": {}}', "rig", "holds a calibration result"),
        ('{"opencv_omnidir": {}}', None, None),  # a writer that does not say
        ("%YAML:1.0\ncamera_name: c\n", "export", None),  # an earlier export
        ("%YAML:1.0\ncamera_name: c\n", "rig", None),  # no command's JSON: any may replace it
        ("[1, 2]", "export", None),
    ],
)
def test_a_file_result_is_replaced_only_by_its_own_kind(tmp_path, content, kind, refused):
    dest = tmp_path / "f"
    dest.write_text(content)
    if refused:
        with pytest.raises(InputError, match=refused):
            check_output(dest, want_dir=False, kind=kind)
        with pytest.raises(InputError, match=refused):
            write_json_atomic(dest, {"new": 1}, kind=kind)
        assert dest.read_text() == content and _siblings(dest) == []
        return
    write_json_atomic(dest, {"new": 1}, kind=kind)
    assert json.loads(dest.read_text()) == {"new": 1} and _siblings(dest) == []


def test_a_symlink_at_the_lock_path_is_never_followed(tmp_path):
    """A lock path that is a symlink (planted, or left by something else) is refused; its
    target is not truncated."""
    precious = tmp_path / "precious.txt"
    precious.write_text("keep me")
    (tmp_path / ".out.lock").symlink_to(precious)
    with pytest.raises(InputError, match="cannot write"):
        with atomic_dir(tmp_path / "out"):
            pass
    assert precious.read_text() == "keep me" and not (tmp_path / "out").exists()


def test_write_exr_is_the_one_encoder_read_back_exactly(tmp_path):
    """Render directories and datasets share scenes.outputs.exr_bytes: what write_exr puts on
    disk is exr_bytes' output, and the numpy loader and Mitsuba both read the array back."""
    import mitsuba as mi

    from omnistereo.dataset.loader import read_exr
    from scenes.outputs import exr_bytes, write_exr

    if mi.variant() is None:
        mi.set_variant("scalar_rgb")
    rng = np.random.default_rng(20261216)
    for shape in [(5, 7), (4, 6, 1), (3, 8, 3)]:
        a = rng.normal(size=shape).astype(np.float32)
        a.flat[0] = np.nan  # written as 0
        p = tmp_path / f"x{len(shape)}{shape[-1]}.exr"
        write_exr(p, a)
        assert p.read_bytes() == exr_bytes(a)
        want = (
            np.nan_to_num(a, nan=0.0)
            .reshape(shape[0], shape[1], -1)
            .squeeze(-1 if a.ndim == 2 or shape[-1] == 1 else ())
        )
        got = read_exr(p.read_bytes())
        assert np.array_equal(got.reshape(want.shape), want)
        assert np.array_equal(np.array(mi.Bitmap(str(p))).reshape(want.shape), want)


# --- one writer per folder, however it is reached (the lock is keyed on its identity) ------
_HOLD = (
    "import sys, time; from scenes.outputs import output_lock\n"
    "with output_lock(sys.argv[1]):\n"
    "    print('locked', flush=True); time.sleep(30)\n"
)


def _holder(path):
    p = subprocess.Popen(
        [sys.executable, "-c", _HOLD, str(path)], stdout=subprocess.PIPE, text=True, cwd=ROOT
    )
    assert p.stdout.readline().strip() == "locked"
    return p


def test_a_second_writer_through_a_bind_mount_is_refused(tmp_path):
    """A bind mount of the folder is another path to the same folder (same device and inode):
    the path lock (.NAME.lock beside it) differs, the folder's own lock does not."""
    real = tmp_path / "D"
    real.mkdir()
    (real / "dataset.json").write_text("{}")
    alias = tmp_path / "mnt" / "X"
    alias.mkdir(parents=True)
    r = subprocess.run(["mount", "--bind", str(real), str(alias)], capture_output=True)
    if r.returncode != 0:
        pytest.skip(f"cannot bind-mount here ({r.stderr.decode().strip()})")
    try:
        assert os.path.samefile(real, alias) and real.resolve() != alias.resolve()
        p = _holder(real)
        try:
            with pytest.raises(OutputBusy, match="reached by another path"):
                with output_lock(alias):
                    pass
        finally:
            p.kill()
            p.wait()
        with output_lock(alias):  # free again once the first writer is gone
            pass
    finally:
        subprocess.run(["umount", "-l", str(alias)], check=False)
    assert sorted(os.listdir(real)) == ["dataset.json"]  # the lock left nothing in it

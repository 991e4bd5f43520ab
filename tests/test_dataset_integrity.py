"""Dataset integrity (issue 18's dataset items): colliding file names refused when the spec is
read; folders a failed or killed first run left restarted cleanly; ``dataset verify`` finding
every listed corruption (and ignoring only the writer's named temporaries); resume repairing
or refusing each case and ending byte-identical to a clean run whatever the ``--limit``
sequence; the loader's one error type; specs that would give empty or black samples refused or
flagged; Ctrl-C during the trimesh import honoured. Tiny sizes (64 px, 4 spp)."""

from __future__ import annotations

import filecmp
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from omnistereo import dataset as ds
from omnistereo.cli import main
from omnistereo.dataset.spec import load_spec

ROOT = Path(__file__).resolve().parents[1]
ROOM = ROOT / "scenes" / "examples" / "paper-room.toml"

TINY = """
[dataset]
samples = 6
seed = 3
image_size = 64
spp = 4
outputs = ["png8", "depth"]
[rig]
cameras = 2
[scene]
clutter = 1
clutter_size = 0.3
[scene.boards]
rows = 4
cols = 5
square = 0.15
distance = [1.3, 1.8]
"""


def _trees_equal(a: Path, b: Path) -> list[str]:
    fa = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file() or p.is_symlink())
    fb = sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file() or p.is_symlink())
    if fa != fb:
        return [str(x) for x in sorted(set(fa) ^ set(fb))]
    return [str(r) for r in fa if not filecmp.cmp(a / r, b / r, shallow=False)]


@pytest.fixture(scope="module")
def ref(tmp_path_factory):
    """A clean run of 4 of the 6 samples (clutter_size a scalar: valid)."""
    d = tmp_path_factory.mktemp("ref")
    spec = d / "spec.toml"
    spec.write_text(TINY)
    out = d / "D"
    ds.generate(spec, out, limit=4, progress=False)
    return spec, out


@pytest.fixture
def copy(ref, tmp_path):
    spec, out = ref
    c = tmp_path / "C"
    shutil.copytree(out, c, symlinks=True)
    return spec, out, c


def _run(spec, out, *extra) -> tuple[int, str, str]:
    import io
    from contextlib import redirect_stderr, redirect_stdout

    o, e = io.StringIO(), io.StringIO()
    with redirect_stdout(o), redirect_stderr(e):
        rc = main(["dataset", str(spec), "--out", str(out), "--no-progress", *map(str, extra)])
    return rc, o.getvalue(), e.getvalue()


def _verify(out) -> tuple[int, str, str]:
    import io
    from contextlib import redirect_stderr, redirect_stdout

    o, e = io.StringIO(), io.StringIO()
    with redirect_stdout(o), redirect_stderr(e):
        rc = main(["dataset", "verify", str(out)])
    return rc, o.getvalue(), e.getvalue()


# --- spec and rig checks -----------------------------------------------------------------


def _rig_json(tmp: Path, names) -> Path:
    base = load_spec(_spec_text(tmp, f'[rig]\nroom = "{ROOM}"\n', "room.toml")).fixed_rig
    cams = []
    for k, n in enumerate(names):
        c = dict(base["cameras"][k % len(base["cameras"])], name=n)
        cams.append(c)
    p = tmp / "rig.json"
    p.write_text(json.dumps({"cameras": cams}))
    return p


def _spec_text(tmp: Path, tail: str, name: str = "spec.toml", head: str = "") -> Path:
    p = tmp / name
    p.write_text(
        "[dataset]\nsamples = 2\nimage_size = 64\nspp = 4\n"
        'outputs = ["png8", "depth"]\n' + head + tail
    )
    return p


@pytest.mark.parametrize(
    "names,fragment",
    [
        (["X", "X_depth"], "X_depth.exr"),
        (["X", "X_16"], "X_16.png"),
        (["X", "X_position"], "X_position.exr"),
        (["X", "X_normal"], "X_normal.exr"),
        (["X", "X_instance"], "X_instance.png"),
        (["cam", "CAM"], "cam.png"),
    ],
)
def test_colliding_camera_file_names_refused(tmp_path, capsys, names, fragment):
    spec = _spec_text(tmp_path, f'[rig]\nfile = "{_rig_json(tmp_path, names)}"\n')
    out = tmp_path / "D"
    rc = main(["dataset", str(spec), "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1, err
    assert fragment.lower() in err.lower() and "rename" in err, err
    assert not out.exists()


def test_specs_that_give_empty_or_black_samples_refused(tmp_path, capsys):
    cases = [
        ("[rig]\ncameras = 2\n[scene.boards]\nmin_cameras = 3\n", "min_cameras"),
        (f'[rig]\nroom = "{ROOM}"\n[scene.boards]\nmin_cameras = 3\n', "min_cameras"),
        ('[rig]\ncameras = 2\n[lighting]\nmode = "path"\nlights = 0\n', "black"),
        ('[rig]\ncameras = 2\n[lighting]\nmode = "path"\nlights = [0, 2]\n', "black"),
        (f'[rig]\nfile = "{_rig_json(tmp_path, ["solo"])}"\n', "needs >= 2"),
    ]
    for tail, fragment in cases:
        spec = _spec_text(tmp_path, tail)
        out = tmp_path / "D"
        rc = main(["dataset", str(spec), "--out", str(out), "--no-progress"])
        err = capsys.readouterr().err.strip()
        assert rc == 2 and len(err.splitlines()) == 1 and fragment in err, (tail, err)
        assert not out.exists()
    # valid: min_cameras 3 when some samples have 3 cameras (flagged in those with 2)
    load_spec(_spec_text(tmp_path, "[rig]\ncameras = [2, 3]\n[scene.boards]\nmin_cameras = 3\n"))


def test_a_board_that_fits_nowhere_is_flagged_in_the_labels(tmp_path):
    from omnistereo.dataset.scene import scene_of_sample

    spec = load_spec(
        _spec_text(
            tmp_path,
            "[rig]\ncameras = 2\n[scene]\nsize = [5.0, 5.0, 3.0]\n"
            "[scene.boards]\ncount = 2\ndistance = 40.0\ntries = 5\n",
        )
    )
    sc = scene_of_sample(spec, 0)
    assert sc["boards"] == [] and sc["notes"]["boards_not_placed"] == 2


# --- restarting what the tool itself left -------------------------------------------------


def test_folders_a_failed_first_run_left_are_restarted(ref, tmp_path):
    spec, clean = ref
    other = tmp_path / "other.toml"
    other.write_text(TINY.replace("seed = 3", "seed = 4"))
    h_other = load_spec(other)
    from omnistereo.dataset.spec import spec_dict, spec_hash

    states = {
        # a run of another spec that failed at sample 0: dataset.json, empty samples/, manifest
        "failed first sample": {
            "dataset.json": json.dumps(
                {
                    "kind": "dataset",
                    "spec": spec_dict(h_other),
                    "spec_hash": spec_hash(h_other),
                    "target": 4,
                }
            ),
            "manifest.jsonl": "",
            "samples/": None,
            "samples/.0000000.tmp-9-deadbeef/": None,
        },
        # killed while dataset.json (written first) was being written
        "only a temporary": {".dataset.json.tmp-12-0123abcd": "{"},
    }
    for label, files in states.items():
        out = tmp_path / label.replace(" ", "_")
        out.mkdir()
        for name, text in files.items():
            p = out / name
            if text is None:
                p.mkdir(parents=True, exist_ok=True)
            else:
                p.write_text(text)
        rc, _, err = _run(spec, out, "--limit", 4)
        assert rc == 0, (label, err)
        assert _trees_equal(out, clean) == [], label


# --- verify and resume against each corruption ---------------------------------------------


def _edit_manifest(c: Path, fn) -> None:
    m = c / "manifest.jsonl"
    lines = m.read_text().splitlines(keepends=True)
    m.write_text("".join(fn(lines)))


def _set(line: str, key, value) -> str:
    rec = json.loads(line)
    rec[key] = value
    return json.dumps(rec, sort_keys=True) + "\n"


CORRUPTIONS = {
    "manifest seed": lambda c: _edit_manifest(c, lambda L: [_set(L[0], "sample_seed", 1), *L[1:]]),
    "manifest dir": lambda c: _edit_manifest(
        c, lambda L: [L[0], _set(L[1], "dir", "samples/0000000"), *L[2:]]
    ),
    "manifest files": lambda c: _edit_manifest(
        c, lambda L: [*L[:2], _set(L[2], "files", 99), L[3]]
    ),
    "manifest duplicated line": lambda c: _edit_manifest(c, lambda L: [L[0], L[0], *L[1:]]),
    "manifest reordered": lambda c: _edit_manifest(c, lambda L: [L[1], L[0], *L[2:]]),
    "manifest extra line": lambda c: _edit_manifest(c, lambda L: [*L, L[-1]]),
    "manifest line missing": lambda c: _edit_manifest(c, lambda L: L[:-1]),
    "deleted sample": lambda c: shutil.rmtree(c / "samples" / "0000002"),
    "changed png": lambda c: (c / "samples/0000001/cam0.png").write_bytes(b"\x89PNG junk"),
    "symlinked png": lambda c: _symlink_png(c),
    "swapped samples": lambda c: _swap(c),
}


def _symlink_png(c: Path) -> None:
    p = c / "samples/0000001/cam1.png"
    keep = c.parent / "kept.png"
    shutil.copy(p, keep)  # the same bytes: only the link is wrong
    p.unlink()
    p.symlink_to(keep)


def _swap(c: Path) -> None:
    s = c / "samples"
    (s / "0000001").rename(s / "tmpswap")
    (s / "0000002").rename(s / "0000001")
    (s / "tmpswap").rename(s / "0000002")


@pytest.mark.parametrize("label", list(CORRUPTIONS))
def test_verify_finds_each_corruption_and_resume_repairs_it(copy, label):
    spec, clean, c = copy
    CORRUPTIONS[label](c)
    rc, out, err = _verify(c)
    assert rc == 1 and out.strip(), (label, out, err)
    rc, out, err = _run(spec, c, "--limit", 4)
    assert rc == 0, (label, err)
    assert _verify(c)[0] == 0, label
    assert _trees_equal(c, clean) == [], label


def test_edited_or_garbage_dataset_json_is_corrupt_not_bad_input(copy):
    _, _, c = copy
    info = json.loads((c / "dataset.json").read_bytes())
    info["spec"]["dataset"]["seed"] = 99
    (c / "dataset.json").write_text(json.dumps(info))
    rc, out, _ = _verify(c)
    assert rc == 1 and "spec_hash" in out
    (c / "dataset.json").write_bytes(b"\x00\xff garbage")
    rc, out, _ = _verify(c)
    assert rc == 1 and "dataset.json" in out


def test_verify_reports_strays_ignores_writer_temporaries_and_refuses_non_datasets(copy, tmp_path):
    spec, _, c = copy
    (c / ".manifest.jsonl.tmp-41-0123abcd").write_text("half")
    (c / "samples" / ".0000003.tmp-41-89abcdef").mkdir()
    (c / "samples" / ".0000003.old-41-89abcdef").mkdir()
    assert _verify(c)[0] == 0
    (c / "notes.txt").write_text("mine")
    (c / "samples" / "extra").mkdir()
    (c / "samples" / "0000009").mkdir()
    rc, out, _ = _verify(c)
    assert rc == 1
    assert "notes.txt: stray" in out and "samples/extra: stray" in out
    assert "samples/0000009: stray" in out
    # resume refuses (exit 2, one line) and deletes nothing of the user's
    rc, _, err = _run(spec, c, "--limit", 4)
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "stray" in err
    assert (c / "notes.txt").read_text() == "mine" and (c / "samples" / "extra").is_dir()
    # not a dataset at all: bad input, exit 2
    plain = tmp_path / "plain"
    plain.mkdir()
    rc, _, err = _verify(plain)
    assert rc == 2 and "not a dataset" in err
    assert _verify(tmp_path / "missing")[0] == 2


def test_limit_sequences_end_byte_identical_to_a_clean_run(ref, tmp_path):
    spec, clean = ref
    out = tmp_path / "L"
    for limit, made in ((2, 2), (4, 2), (2, 0), (1, 0)):
        rc, text, err = _run(spec, out, "--limit", limit)
        assert rc == 0, err
        assert f"{made} made" in text
        assert _verify(out)[0] == 0, limit
        if made == 0:
            assert "samples/s" not in text  # no "0.00 samples/s" for a run that made nothing
    assert _trees_equal(out, clean) == []
    assert json.loads((out / "dataset.json").read_bytes())["kind"] == "dataset"


# --- the loader's one error type -----------------------------------------------------------


LOADER_CASES = {
    "binary manifest": lambda c: (c / "manifest.jsonl").write_bytes(b"\xff\xfe\x00binary"),
    "missing labels.json": lambda c: (c / "samples/0000001/labels.json").unlink(),
    "truncated depth": lambda c: _truncate(c / "samples/0000001/cam0_depth.exr"),
    "swapped samples": lambda c: _swap(c),
}


def _truncate(p: Path) -> None:
    p.write_bytes(p.read_bytes()[:300])


@pytest.mark.parametrize("label", list(LOADER_CASES))
def test_loader_raises_one_error_type_naming_sample_and_file(copy, label):
    _, _, c = copy
    LOADER_CASES[label](c)
    with pytest.raises(ds.DatasetError) as ei:
        data = ds.Dataset(c)
        for k in range(len(data)):
            data[k]
    msg = str(ei.value)
    assert "\n" not in msg
    if label == "binary manifest":
        assert "manifest.jsonl" in msg
    else:
        assert "sample 000000" in msg, msg
        assert ("meta.json" if label == "swapped samples" else label.split()[-1]) in msg, msg
    assert isinstance(ei.value, ValueError)  # an InputError: the CLI's exit 2


def test_loader_reads_the_clean_copy(copy):
    _, _, c = copy
    data = ds.Dataset(c, verify=True)
    assert data.indices == [0, 1, 2, 3]
    s = data[3]
    assert s["index"] == 3 and np.isnan(s["depth"]["cam0"][0, 0])


# --- signals -----------------------------------------------------------------------------


SIGINT_DURING_IMPORT = """
import os, signal, sys, threading, time
from omnistereo.dataset.runner import import_trimesh
assert "trimesh" not in sys.modules
threading.Timer(0.05, os.kill, (os.getpid(), signal.SIGINT)).start()
t0 = time.perf_counter()
try:
    {call}
    time.sleep(0.5)
    print("swallowed")
except KeyboardInterrupt:
    print("interrupted", time.perf_counter() - t0)
"""


def test_ctrl_c_during_the_trimesh_import_is_honoured():
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    got = {}
    for call in ("import_trimesh()", "import trimesh"):
        r = subprocess.run(
            [sys.executable, "-c", SIGINT_DURING_IMPORT.format(call=call)],
            env=env,
            capture_output=True,
            text=True,
            timeout=60,
        )
        got[call] = r.stdout.split()
    assert got["import_trimesh()"][0] == "interrupted"
    # the plain import is what swallowed it (the test can tell the two apart); on a machine
    # where trimesh imports in under 50 ms the signal comes after the import and both pass
    if got["import trimesh"][0] == "interrupted":
        pytest.skip("trimesh imported before the signal: the swallowing case was not reached")


# --- house order -------------------------------------------------------------------------


def test_render_holds_no_dataset_code_and_imports_no_optimize():
    import ast

    for p in sorted((ROOT / "render").glob("*.py")):
        assert "dataset" not in p.name, p
        for node in ast.walk(ast.parse(p.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for n in names:
                assert not n.startswith(("optimize", "omnistereo")), (p.name, n)
    for p in sorted((ROOT / "omnistereo" / "dataset").glob("*.py")):
        assert len(p.read_text().splitlines()) <= 800, p


def test_command_engines_are_the_runners():
    from omnistereo.commands import dataset as cmd
    from omnistereo.dataset.runner import ENGINES

    assert cmd.ENGINES == ENGINES


@pytest.mark.slow
@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_signal_in_the_first_sample_is_interrupted_exit_1(tmp_path, sig):
    import signal
    import time

    spec = tmp_path / "spec.toml"
    spec.write_text(TINY.replace("clutter = 1", "clutter = 2"))
    out = tmp_path / "D"
    p = subprocess.Popen(
        [sys.executable, "-m", "omnistereo.cli", "dataset", str(spec), "--out", str(out)],
        cwd=ROOT,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    t_end = time.monotonic() + 60
    while not (out / "dataset.json").exists() and p.poll() is None and time.monotonic() < t_end:
        time.sleep(0.01)
    assert p.poll() is None, "the run ended before the signal"
    p.send_signal(getattr(signal, sig))  # during sample 0 (dataset.json is written first)
    _, err = p.communicate(timeout=60)
    assert p.returncode != 0, "the signal was swallowed: the run finished"
    if "Fatal Python error" in err:  # issue 18's abort at interpreter shutdown (not the dataset's)
        pytest.xfail(f"interpreter abort after the interrupt: {err.strip().splitlines()[-1]}")
    assert p.returncode == 1 and err.strip().splitlines() == ["omnistereo: interrupted"], err
    assert not list((out / "samples").glob("[0-9]*"))  # nothing half-made left as a sample


# --- reading without Mitsuba ---------------------------------------------------------------


def test_exrs_read_with_numpy_alone_equal_mitsubas_reading(tmp_path):
    import mitsuba as mi

    from omnistereo.dataset.loader import read_exr
    from omnistereo.dataset.sample import exr_bytes

    if mi.variant() is None:
        mi.set_variant("scalar_rgb")
    rng = np.random.default_rng(20261216)
    for shape in [(7, 5), (6, 9, 3)]:
        a = rng.normal(size=shape).astype(np.float32)
        a[0, 0] = np.nan
        data = exr_bytes(a)
        back = read_exr(data)
        assert np.array_equal(back, np.nan_to_num(a, nan=0.0)), shape
        p = tmp_path / "a.exr"
        p.write_bytes(data)
        assert np.array_equal(np.array(mi.Bitmap(str(p)), dtype=np.float32).reshape(shape), back)
        with pytest.raises(ValueError):
            read_exr(data[: len(data) // 2])


def test_the_loader_needs_no_mitsuba(ref):
    _, out = ref
    code = (
        "import sys; from omnistereo.dataset import Dataset; s = Dataset(sys.argv[1])[1]; "
        "assert s['depth']['cam0'].ndim == 2; print('mitsuba' in sys.modules)"
    )
    r = subprocess.run(
        [sys.executable, "-c", code, str(out)],
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "False"


def test_collate_pads_rigs_of_different_camera_counts(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(
        TINY.replace("cameras = 2", "cameras = [2, 3]").replace(
            'outputs = ["png8", "depth"]', 'outputs = ["png8", "depth", "instance"]'
        )
    )
    out = tmp_path / "D"
    ds.generate(spec, out, limit=4, progress=False)
    data = ds.Dataset(out)
    batch = [data[k] for k in range(len(data))]
    counts = [len(s["cameras"]) for s in batch]
    assert len(set(counts)) == 2, f"all samples had {counts[0]} cameras: padding not tested"
    b = ds.collate(batch)
    C = max(counts)
    W = batch[0]["labels"]["cameras"]["cam0"]["width"]
    assert b["images"].shape == (4, C, W, W, 3) and b["depth"].shape == (4, C, W, W)
    assert b["camera_mask"].tolist() == [[k < n for k in range(C)] for n in counts]
    for i, s in enumerate(batch):
        for k, cam in enumerate(s["cameras"]):
            assert np.array_equal(b["images"][i, k], s["images"][cam])
            assert np.array_equal(b["mixed"][i, k], s["instance"][cam] == 65535)
        for k in range(len(s["cameras"]), C):
            assert np.isnan(b["depth"][i, k]).all() and not b["images"][i, k].any()
    assert all(u is s["uv"] for u, s in zip(b["uv"], batch, strict=True))  # ragged: as is
    with pytest.raises(ds.DatasetError):
        ds.collate([])


def test_npy_aovs_equal_the_exrs_and_load_with_numpy(tmp_path):
    from omnistereo.dataset.loader import read_exr

    spec = tmp_path / "spec.toml"
    spec.write_text(
        TINY.replace('outputs = ["png8", "depth"]', 'outputs = ["png8", "depth", "normal", "npy"]')
    )
    out = tmp_path / "D"
    ds.generate(spec, out, limit=1, progress=False)
    d = out / "samples" / "0000000"
    for cam in ("cam0", "cam1"):
        for aov in ("depth", "normal"):
            a = np.load(d / f"{cam}_{aov}.npy", allow_pickle=False)
            assert a.dtype == np.float32
            assert np.array_equal(a, read_exr((d / f"{cam}_{aov}.exr").read_bytes()))
    s = ds.Dataset(out, verify=True)[0]
    assert np.array_equal(s["normal"]["cam0"], np.load(d / "cam0_normal.npy"))
    # npy without an AOV to write is refused when the spec is read
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY.replace('outputs = ["png8", "depth"]', 'outputs = ["png8", "npy"]'))
    with pytest.raises(ValueError, match="npy"):
        load_spec(bad)


def test_overwrite_replaces_only_a_dataset_of_another_spec(ref, tmp_path):
    spec, clean = ref
    other = tmp_path / "other.toml"
    other.write_text(TINY.replace("seed = 3", "seed = 8"))
    out = tmp_path / "O"
    assert _run(other, out, "--limit", 2)[0] == 0
    rc, _, err = _run(spec, out, "--limit", 4)
    assert rc == 2 and "--overwrite" in err  # refused without it, left as it was
    assert _verify(out)[0] == 0
    (out / "keep.txt").write_text("mine")
    rc, _, err = _run(spec, out, "--limit", 4, "--overwrite")
    assert rc == 2 and "stray" in err and (out / "keep.txt").exists()
    (out / "keep.txt").unlink()
    assert _run(spec, out, "--limit", 4, "--overwrite")[0] == 0
    assert _trees_equal(out, clean) == []

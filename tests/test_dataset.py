"""Datasets (issue 10): spec validation, determinism (1 vs 2 workers, local vs Ray, resumed
after SIGKILL), atomic samples, resume, verify, labels against the rendered AOVs, loader,
procedural textures. Sizes are tiny (64 px, 4 spp) so the whole file stays well under 90 s
on an idle 2-core machine."""

from __future__ import annotations

import filecmp
import importlib.util
import json
import math
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from omnistereo import dataset as ds
from omnistereo.cli import main
from omnistereo.dataset import runner
from omnistereo.dataset.sample import make_sample
from omnistereo.dataset.spec import MIXED_ID, parse_spec, spec_hash
from render import world
from tests.tolerances import TOL

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "scenes" / "examples"

TINY = """
[dataset]
samples = {samples}
seed = 11
image_size = 64
spp = 4
outputs = ["png8", "depth", "instance"]
[rig]
cameras = 2
[scene]
clutter = [1, 2]
[scene.boards]
rows = [4, 5]
cols = [5, 6]
square = [0.12, 0.18]
distance = [1.3, 1.8]
"""


def _spec(tmp_path, samples=4, extra="") -> Path:
    p = tmp_path / "spec.toml"
    p.write_text(TINY.format(samples=samples) + extra)
    return p


def _trees_equal(a: Path, b: Path) -> list[str]:
    """Relative paths that differ between two dataset directories (files and bytes)."""
    fa = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    fb = sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    if fa != fb:
        return [str(x) for x in sorted(set(fa) ^ set(fb))]
    return [str(r) for r in fa if not filecmp.cmp(a / r, b / r, shallow=False)]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted one-worker run of the tiny spec (6 samples)."""
    d = tmp_path_factory.mktemp("ref")
    spec = _spec(d, samples=6)
    out = d / "D"
    summary = ds.generate(spec, out, workers=1, progress=False)
    return spec, out, summary


# --- textures and world ------------------------------------------------------------------


def test_textures_seeded_tileable_in_range():
    for kind in world.TEXTURE_KINDS:
        a = world.make_texture(kind, np.random.default_rng(3), size=64)
        b = world.make_texture(kind, np.random.default_rng(3), size=64)
        assert a.shape == (64, 64, 3) and a.dtype == np.float32
        assert np.array_equal(a, b), kind
        assert a.min() >= 0.0 and a.max() <= 1.0
        assert np.ptp(a) > 0.1, f"{kind} has no contrast"
    # the 1 m grid: lines on the tile border, so repeated tiles draw one line per metre
    g = world.grid(64)
    assert np.all(g[0] == g[0, 0]) and g[0, 0, 0] < g[32, 32, 0]
    # noise tiles: the wrap-around step is no larger than the steps inside
    n = world.noise(np.random.default_rng(0), 128)[..., 0]
    inner = np.abs(np.diff(n, axis=1)).max()
    assert np.abs(n[:, 0] - n[:, -1]).max() <= inner + 1e-6


def test_clutter_keeps_out_and_occludes():
    rng = np.random.default_rng(5)
    lo, hi = np.array([-2.0, -2, 0]), np.array([2.0, 2, 2.5])
    keep = [(np.array([0.0, 0, 1.2]), 0.5)]
    props = world.clutter(rng, 6, lo, hi, (0.3, 0.5), keep)
    assert props, "no prop placed"
    for p in props:
        assert np.all(p.vertices >= lo - 1e-9) and np.all(p.vertices <= hi + 1e-9)
        r = np.linalg.norm(p.vertices - p.pose[:3, 3], axis=1).max()
        assert np.linalg.norm(p.pose[:3, 3] - keep[0][0]) > r + keep[0][1]
    # a point behind a prop (seen from the keep-out centre) is hidden, one in front is not
    p = props[0]
    c = p.pose[:3, 3]
    o = keep[0][0]
    behind = c + 3.0 * (c - o) / np.linalg.norm(c - o)
    front = o + 0.1 * (c - o) / np.linalg.norm(c - o)
    assert world.hidden_by_props(o, np.array([behind, front]), [p]).tolist() == [True, False]


def test_exr_writer_round_trips_through_mitsuba(tmp_path, rng):
    import mitsuba as mi

    from omnistereo.dataset.sample import exr_bytes

    if mi.variant() is None:
        mi.set_variant("scalar_rgb")
    for shape in [(37, 53), (20, 31, 3)]:
        a = rng.random(shape).astype(np.float32)
        a.flat[3] = np.nan
        p = tmp_path / "a.exr"
        p.write_bytes(exr_bytes(a))
        assert exr_bytes(a) == p.read_bytes()
        back = np.array(mi.Bitmap(str(p)), dtype=np.float32).reshape(shape)
        assert np.array_equal(back, np.nan_to_num(a, nan=0.0))


# --- spec validation ---------------------------------------------------------------------

BAD_SPECS = [
    ("no dataset table", "[rig]\ncameras = 2\n", "needs a [dataset] table"),
    ("zero samples", "[dataset]\nsamples = 0\n", "samples"),
    ("unknown key", "[dataset]\nsamples = 2\ncolour = 1\n", "colour"),
    ("string number", '[dataset]\nsamples = "2"\n', "samples"),
    ("bool number", "[dataset]\nsamples = true\n", "samples"),
    ("unknown output", '[dataset]\nsamples = 2\noutputs = ["tiff"]\n', "outputs"),
    (
        "aov in mesh mode",
        '[dataset]\nsamples = 2\nmode = "mesh"\noutputs = ["png8", "depth"]\n',
        "need mode = 'analytic'",
    ),
    ("range reversed", "[dataset]\nsamples = 2\n[rig]\nbaseline = [2.0, 1.0]\n", "lo <= hi"),
    ("one camera", "[dataset]\nsamples = 2\n[rig]\ncameras = 1\n", "cameras"),
    (
        "file and random keys",
        '[dataset]\nsamples = 2\n[rig]\nfile = "r.json"\ncameras = 3\n',
        "random rigs",
    ),
    ("missing rig file", '[dataset]\nsamples = 2\n[rig]\nfile = "nope.json"\n', "nope.json"),
    ("seed too large", "[dataset]\nsamples = 2\nseed = 4294967296\n", "seed"),
    ("huge image", "[dataset]\nsamples = 2\nimage_size = 100000\n", "image_size"),
    ("bad texture", '[dataset]\nsamples = 2\n[scene]\ntextures = ["marble"]\n', "textures"),
    ("bad lighting", '[dataset]\nsamples = 2\n[lighting]\nmode = "sun"\n', "mode"),
    ("not toml", "[dataset\n", "spec.toml"),
    (
        "path_noise with emitter lighting",
        "[dataset]\nsamples = 2\n[lighting]\npath_noise = 0.05\n",
        "path_noise applies to mode = 'path'",
    ),
    (
        "max_spp under two rounds",
        '[dataset]\nsamples = 2\nspp = 16\n[lighting]\nmode = "path"\npath_noise = 0.05\n'
        "max_spp = 24\n",
        "at least twice",
    ),
    (
        "max_spp without path_noise",
        '[dataset]\nsamples = 2\n[lighting]\nmode = "path"\nmax_spp = 64\n',
        "max_spp applies with path_noise",
    ),
    (
        "path_noise zero",
        '[dataset]\nsamples = 2\n[lighting]\nmode = "path"\npath_noise = 0\n',
        "path_noise",
    ),
]


@pytest.mark.parametrize("label,text,fragment", BAD_SPECS, ids=[c[0] for c in BAD_SPECS])
def test_bad_spec_one_line_exit_2_nothing_written(tmp_path, capsys, label, text, fragment):
    spec = tmp_path / "spec.toml"
    spec.write_text(text)
    out = tmp_path / "D"
    rc = main(["dataset", str(spec), "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert rc == 2, label
    assert len(err.splitlines()) == 1 and fragment in err, err
    assert not out.exists()


def test_bad_cli_use(tmp_path, capsys, reference):
    spec, out, _ = reference
    cases = [
        (["dataset", str(spec)], "--out"),
        (["dataset", str(spec), "--out", str(tmp_path / "x"), "--workers", "0"], "--workers"),
        (["dataset", str(spec), "--out", str(tmp_path / "x"), "--limit", "0"], "--limit"),
        (["dataset", str(spec), "--out", str(tmp_path / "x"), "--ray-address", "a"], "ray"),
        (["dataset", "verify"], "dataset directory"),
        (
            [
                "dataset",
                str(spec),
                "--out",
                str(tmp_path / "x"),
                "--engine",
                "ray",
                "--ray-address",
                "127.0.0.1:9",
            ],
            "cannot reach Ray" if importlib.util.find_spec("ray") else "needs Ray",
        ),
        (
            [
                "dataset",
                str(spec),
                "--out",
                str(tmp_path / "x"),
                "--engine",
                "ray",
                "--ray-address",
                "nohost",
            ],
            "HOST:PORT" if importlib.util.find_spec("ray") else "needs Ray",
        ),
    ]
    for argv, fragment in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and fragment in err, err
    assert not (tmp_path / "x").exists()
    # a DIR made from another spec is refused and left as it was
    other = _spec(tmp_path, samples=6, extra="[sensor]\nnoise_sigma = 0.01\n")
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert main(["dataset", str(other), "--out", str(out), "--no-progress"]) == 2
    assert "different spec" in capsys.readouterr().err
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before
    # a non-empty directory that is not a dataset is refused
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "file.txt").write_text("x")
    assert main(["dataset", str(spec), "--out", str(junk), "--no-progress"]) == 2
    assert "not empty" in capsys.readouterr().err


# --- determinism, layout, labels ----------------------------------------------------------


def test_sample_is_a_pure_function_of_spec_seed_index(reference):
    spec_path, out, _ = reference
    spec = parse_spec(tomllib.loads(spec_path.read_text()), "spec", spec_path.parent)
    a = make_sample(spec, 2)
    make_sample(spec, 0)  # another sample in between: no state carries over
    b = make_sample(spec, 2)
    assert a == b
    on_disk = {p.name: p.read_bytes() for p in (out / "samples" / "0000002").iterdir()}
    assert on_disk == a
    c = make_sample(spec, 3)
    assert c["cam0.png"] != a["cam0.png"]
    # the seed changes every sample
    spec2 = parse_spec(
        tomllib.loads(spec_path.read_text().replace("seed = 11", "seed = 12")),
        "spec",
    )
    assert spec_hash(spec2) != spec_hash(spec)
    assert make_sample(spec2, 2)["cam0.png"] != a["cam0.png"]


def test_layout_and_verify(reference, tmp_path, capsys):
    _, out, summary = reference
    assert summary["made"] == 6 and summary["skipped"] == 0
    info = json.loads((out / "dataset.json").read_text())
    assert info["spec_hash"] == summary["spec_hash"] and info["target"] == 6
    lines = (out / "manifest.jsonl").read_text().splitlines()
    assert [json.loads(x)["index"] for x in lines] == list(range(6))
    d = out / "samples" / "0000000"
    names = {p.name for p in d.iterdir()}
    for want in (
        "cam0.png",
        "cam1.png",
        "cam0_depth.exr",
        "cam0_instance.png",
        "labels.json",
        "rig.json",
        "cam0_opencv.yaml",
        "camchain.yaml",
        "meta.json",
    ):
        assert want in names
    meta = json.loads((d / "meta.json").read_text())
    assert meta["index"] == 0 and meta["spec_hash"] == info["spec_hash"]
    assert set(meta["sha256"]) == names - {"meta.json"}
    assert not list((out / "samples").glob(".*")), "temporaries left behind"
    assert main(["dataset", "verify", str(out)]) == 0
    capsys.readouterr()


def test_verify_lists_missing_and_corrupt_then_resume_repairs(reference, tmp_path, capsys):
    spec, ref, _ = reference
    import shutil

    out = tmp_path / "D"
    shutil.copytree(ref, out)
    (out / "samples" / "0000001" / "cam1.png").write_bytes(b"not a png")
    shutil.rmtree(out / "samples" / "0000004")
    (out / "samples" / ".0000005.tmp-1-deadbeef").mkdir()  # a killed writer's temporary
    assert main(["dataset", "verify", str(out)]) == 1
    listed = capsys.readouterr().out
    assert "0000001/cam1.png: sha256 mismatch" in listed and "0000004: missing" in listed
    s = ds.generate(spec, out, progress=False)
    assert (s["made"], s["skipped"], s["redone"]) == (2, 4, 1)
    assert s["temporaries_removed"] == 1
    assert _trees_equal(out, ref) == []
    assert ds.verify(out) == []


def test_extend_with_a_larger_limit_and_second_writer_refused(reference, tmp_path):
    from scenes.outputs import OutputBusy, output_lock

    spec, ref, _ = reference
    out = tmp_path / "L"
    s = ds.generate(spec, out, limit=2, progress=False)
    assert s["made"] == 2 and json.loads((out / "dataset.json").read_text())["target"] == 2
    (out / "samples" / "0000001" / "extra.txt").write_text("x")  # not in meta.json
    assert any("extra.txt: not in meta.json" in x for x in ds.verify(out))
    with output_lock(out), pytest.raises(OutputBusy):
        ds.generate(spec, out, progress=False)
    s = ds.generate(spec, out, progress=False)  # the whole spec now: 4 new, 1 redone
    assert (s["made"], s["skipped"], s["redone"]) == (5, 1, 1)
    assert _trees_equal(out, ref) == []


def test_fixed_rig_file_takes_the_dataset_image_size(tmp_path):
    from optimize.design import design
    from scenes.rig import save_rig
    from scenes.room import load_room

    save_rig(design(load_room(EXAMPLES / "paper-room.toml")), tmp_path / "rig.json")
    text = TINY.format(samples=2).replace("[rig]\ncameras = 2\n", '[rig]\nfile = "rig.json"\n')
    (tmp_path / "s.toml").write_text(text)
    from omnistereo.dataset.spec import load_spec

    spec = load_spec(tmp_path / "s.toml")
    assert [c["image_size"] for c in spec.fixed_rig["cameras"]] == [64, 64]
    files = make_sample(spec, 0)
    assert json.loads(files["rig.json"])["cameras"][0]["name"] == "left"


def test_labels_agree_with_rendered_aovs(reference):
    """Every corner the labels call visible lies on its board in the instance image, at the
    depth the depth AOV reports (the labels and the renders describe the same scene). Boards
    are large here (squares of about 2 px) so corner pixels do not mix with the background."""
    _, out, _ = reference
    data = ds.Dataset(out)
    assert len(data) == 6
    checked = 0
    for s in data:
        L = s["labels"]
        ids = {t["name"]: t["instance_id"] for t in L["targets"]}
        for t in L["targets"]:
            assert t["flagged"] == (len(t["seen_whole_by"]) < 2)
            for cam in t["seen_whole_by"]:
                assert all(q is not None for q in L["observations"][cam][t["name"]])
        for cam in s["cameras"]:
            inst, dep = s["instance"][cam], s["depth"][cam]
            O = np.asarray(L["cameras"][cam]["rig"]["position"])
            for t in L["targets"]:
                uv = s["uv"][cam][t["name"]]
                ok = np.all(np.isfinite(uv), axis=1)
                P = np.asarray(t["corners_world"])[ok]
                px = np.rint(uv[ok]).astype(int)
                got = inst[px[:, 1], px[:, 0]]
                # at 64 px a pixel may span the board's edge (mixed); a pure one is the board
                pure = got != MIXED_ID
                assert np.all(got[pure] == ids[t["name"]]), (cam, t["name"], got)
                assert pure.mean() >= 0.9, (cam, t["name"], got)
                r = np.linalg.norm(P - O, axis=1)
                dd = dep[px[:, 1], px[:, 0]]
                rel = np.abs(dd - r) / r
                assert np.nanmedian(rel) < TOL["dataset_depth_rel"], (cam, t["name"])
                checked += int(ok.sum())
        assert s["images"]["cam0"].dtype == np.uint8 and s["images"]["cam0"].ndim == 3
    assert checked > 50, "too few visible corners to test anything"


def test_path_lighting_same_lights_for_every_camera(tmp_path, monkeypatch):
    """Every camera of a sample sees the same lights (one scene per sample, not per camera)."""
    spec = parse_spec(
        tomllib.loads(
            TINY.format(samples=1).replace("spp = 4", "spp = 1")
            + '[lighting]\nmode = "path"\nlights = [2, 3]\n'
        ),
        "spec",
    )
    seen = []
    orig = world.light_prop

    def spy(*a, **k):
        p = orig(*a, **k)
        seen.append(p.vertices.tobytes())
        return p

    monkeypatch.setattr(world, "light_prop", spy)
    files = make_sample(spec, 0)
    assert len(seen) == 2 and seen[0] == seen[1]
    # path-traced noise is a function of the seed too (several emitters broke this, measured)
    assert all(make_sample(spec, 0) == files for _ in range(2))
    L = json.loads(files["labels.json"])
    assert L["lighting"]["mode"] == "path" and len(seen[0]) == 4 * 3 * 8 * L["lighting"]["lights"]


def test_camera_files_read_back(reference):
    import cv2

    _, out, _ = reference
    d = out / "samples" / "0000000"
    L = json.loads((d / "labels.json").read_text())
    fs = cv2.FileStorage(str(d / "cam0_opencv.yaml"), cv2.FILE_STORAGE_READ)
    K = fs.getNode("camera_matrix").mat()
    fs.release()
    assert np.allclose(K, L["cameras"]["cam0"]["opencv_omnidir"]["K"])
    chain = (d / "camchain.yaml").read_text()
    assert "camera_model: omni" in chain and "T_cn_cnm1" in chain


# --- engines and crash safety ---------------------------------------------------------------


@pytest.mark.slow
def test_two_workers_byte_identical(reference, tmp_path):
    spec, ref, _ = reference
    out = tmp_path / "D2"
    s = ds.generate(spec, out, workers=2, progress=False)
    assert s["made"] == 6
    assert _trees_equal(out, ref) == []


def _crash_once_task(spec_json, h, index):
    """A Ray task whose worker dies (os._exit) the first time it renders sample 1."""
    marker = Path(os.environ["OMNISTEREO_TEST_CRASH_DIR"]) / "crashed"
    if index == 1 and not marker.exists():
        marker.write_text(str(os.getpid()))
        os._exit(1)
    return runner._ray_task(spec_json, h, index)


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="Ray extra not installed")
def test_ray_engine_byte_identical_and_retries_a_dead_worker(reference, tmp_path, monkeypatch):
    spec, ref, _ = reference
    out = tmp_path / "R"
    monkeypatch.setenv("OMNISTEREO_TEST_CRASH_DIR", str(tmp_path))
    monkeypatch.setattr(runner, "_ray_task", _crash_once_task)
    s = ds.generate(spec, out, workers=2, engine="ray", limit=3, progress=False)
    assert s["made"] == 3
    assert (tmp_path / "crashed").exists(), "the worker never died: retries were not tested"
    for i in range(3):
        n = f"samples/{i:07d}"
        assert _trees_equal(out / n, ref / n) == []
    assert ds.verify(out) == []


@pytest.mark.slow
def test_sigkill_three_times_then_resume_is_byte_identical(reference, tmp_path):
    spec, ref, _ = reference
    out = tmp_path / "K"
    rng = np.random.default_rng(20261215)
    cmd = [
        sys.executable,
        "-m",
        "omnistereo.cli",
        "dataset",
        str(spec),
        "--out",
        str(out),
        "--no-progress",
        "--workers",
        "2",
    ]
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    kills = 0
    # three random moments: after a random number of finished samples (0: during start-up)
    # plus a random fraction of a second, so the kills land wherever the work is
    for target in sorted(rng.choice(6, size=3, replace=False)):
        p = subprocess.Popen(
            cmd,
            cwd=ROOT,
            env=env,
            start_new_session=True,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        t_end = time.monotonic() + 120
        while p.poll() is None and time.monotonic() < t_end:
            done = len(list((out / "samples").glob("[0-9]" * 7))) if out.exists() else 0
            if done >= target:
                break
            time.sleep(0.02)
        time.sleep(float(rng.uniform(0.0, 0.5)))
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)  # the CLI and its pool workers
            kills += 1
        p.wait()
    s = ds.generate(spec, out, progress=False)
    assert s["skipped"] + s["made"] == 6
    assert _trees_equal(out, ref) == []
    assert ds.verify(out) == []
    assert kills >= 2, "the runs finished before their kills: too little was tested"


def test_loader_indexing(reference):
    _, out, _ = reference
    data = ds.Dataset(out, verify=True)
    s = data[-1]
    assert s["index"] == 5 and set(s["images"]) == {"cam0", "cam1"}
    W = s["labels"]["cameras"]["cam0"]["width"]
    assert s["depth"]["cam0"].shape == (W, W) and s["instance"]["cam0"].dtype == np.uint16
    assert np.isnan(s["depth"]["cam0"][0, 0])  # outside the rim
    with pytest.raises(IndexError):
        data[6]


def test_example_specs_validate():
    from omnistereo.dataset.spec import load_spec

    for name in ("dataset-stereo.toml", "dataset-calibration.toml", "dataset-real-camera.toml"):
        spec = load_spec(EXAMPLES / name)
        assert spec.dataset.samples >= 100
    assert load_spec(EXAMPLES / "dataset-calibration.toml").fixed_rig is not None


def test_board_gap_is_the_distance_to_the_board_rectangle():
    """The placements' camera clearance: the distance to the board itself (border included),
    not to its circumscribed sphere, so near calibration views at real distances are allowed."""
    from omnistereo.dataset.scene import board_gap
    from scenes.targets import Checkerboard

    b = Checkerboard("b", 5, 6, 0.1, (1.0, 2.0, 1.5), (0.0, -1.0, 0.0), (0.0, 0.0, 1.0))
    right, up, n = b.frame()
    hw, hh = b.board_half_size
    c = np.array(b.center)
    assert board_gap(b, [c + 0.15 * n]) == pytest.approx(0.15)  # in front: the plane
    assert board_gap(b, [c + 0.15 * n + 0.9 * hw * right]) == pytest.approx(0.15)
    assert board_gap(b, [c + (hw + 0.3) * right]) == pytest.approx(0.3)  # beside the edge
    corner = c + hw * right + hh * up
    assert board_gap(b, [corner + 0.3 * right + 0.4 * n]) == pytest.approx(0.5)
    # the nearest of several points; inside the sphere but 0.15 m from the board
    assert math.hypot(hw, hh) > 0.15
    far = c + 5.0 * n
    assert board_gap(b, [far, c - 0.15 * n]) == pytest.approx(0.15)

"""Path-traced samples at a stated noise level (issue 16 item 5): ``[lighting] path_noise``
adds rounds of ``spp`` samples until the rounds' spread says the pixel's relative standard
error is at most the target (median over the lit pixels), or ``max_spp`` is reached. Checked
against a 16x-longer reference render of the same scene, not only against its own estimate."""

from __future__ import annotations

import json

import numpy as np
import pytest

from omnistereo.cli import main
from omnistereo.dataset.loader import read_exr
from omnistereo.dataset.sample import mc_noise, noise_rounds
from tests.tolerances import TOL

SPEC = """
[dataset]
samples = 1
seed = 5
image_size = 48
spp = {spp}
outputs = ["exr"]
[rig]
cameras = 2
[scene]
size = [[4.0, 5.0], [4.0, 5.0], [2.5, 3.0]]
[scene.boards]
rows = 4
cols = 5
square = 0.12
distance = [1.3, 1.8]
[lighting]
mode = "path"
lights = 2
power = [3.0, 4.0]
max_depth = 3
{extra}
"""


def test_mc_noise_is_the_relative_standard_error_of_the_mean():
    rng = np.random.default_rng(0)
    m = rng.uniform(0.2, 0.8, (40, 40, 1)) * np.ones(3)
    for n, rel in [(2, 0.1), (6, 0.1), (12, 0.03)]:
        images = [m * (1 + rel * rng.standard_normal((40, 40, 1))) for _ in range(n)]
        # each round's relative sigma is rel: the mean of n has rel / sqrt(n)
        assert mc_noise(images) == pytest.approx(rel / np.sqrt(n), rel=0.2)
    assert mc_noise([m]) == float("inf") and mc_noise([0 * m, 0 * m]) == float("inf")


def test_rounds_stop_at_the_target_or_the_cap():
    """``noise_rounds`` is fed one round at a time; its running estimate is mc_noise's."""
    flat = np.full((8, 8, 3), 0.5)
    more = noise_rounds(0.05, max_spp=64, spp=8)
    assert more(flat)  # one round: always a second (no spread yet)
    assert not more(flat)  # no spread: below any target
    noisy = [
        flat * (1 + 0.5 * np.random.default_rng(k).standard_normal((8, 8, 1))) for k in range(8)
    ]
    more = noise_rounds(0.05, max_spp=64, spp=8)
    said = [more(im) for im in noisy]
    assert said == [True] * 7 + [False]  # far above the target; a ninth would pass max_spp
    assert more.got["rounds"] == 8 and more.got["spp"] == 64
    assert more.got["noise"] == pytest.approx(mc_noise(noisy), rel=1e-12)
    assert mc_noise(noisy) > 0.05


@pytest.mark.slow
def test_path_noise_is_what_a_longer_render_measures(tmp_path):
    """The stated noise holds against the truth: the same scene at 16 x the spp is the
    reference; the median relative error of the noise-targeted image is that of a normal
    error of the estimated relative sigma (0.674 sigma), within the tolerance."""
    target = 0.08
    outs = {}
    for name, spp, extra in [
        ("P", 4, f"path_noise = {target}\nmax_spp = 256"),
        ("R", 1024, ""),
    ]:
        p = tmp_path / f"{name}.toml"
        p.write_text(SPEC.format(spp=spp, extra=extra))
        outs[name] = tmp_path / name
        assert main(["dataset", str(p), "--out", str(outs[name]), "--no-progress"]) == 0
    s = "samples/0000000"
    labels = json.loads((outs["P"] / s / "labels.json").read_text())
    got = labels["render"]["path_noise"]
    assert set(got) == {"cam0", "cam1"}
    for cam, g in got.items():
        assert g["noise"] <= target and g["rounds"] >= 2 and g["spp"] == 4 * g["rounds"]
        p = read_exr((outs["P"] / s / f"{cam}.exr").read_bytes()).astype(np.float64)
        r = read_exr((outs["R"] / s / f"{cam}.exr").read_bytes()).astype(np.float64)
        ref = r.mean(axis=-1)
        lit = ref > 1e-3
        err = np.median(np.abs(p.mean(axis=-1)[lit] - ref[lit]) / ref[lit])
        # the reference's own noise: sqrt(spp_P / 1024) of P's, added in quadrature
        want = 0.674 * g["noise"] * np.sqrt(1 + g["spp"] / 1024)
        assert err == pytest.approx(want, rel=TOL["path_noise_rel"]), (cam, err, want, g)
    # same seed, same bytes
    again = tmp_path / "P2"
    p = tmp_path / "P.toml"
    assert main(["dataset", str(p), "--out", str(again), "--no-progress"]) == 0
    for f in (outs["P"] / s).iterdir():
        if f.name != "meta.json":
            assert (again / s / f.name).read_bytes() == f.read_bytes(), f.name

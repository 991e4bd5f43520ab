"""The models ``benchmarks/bench_realism.py`` sets a real camera's sensor with (issue 16,
item 7): the noise it asks the sensor for is the noise the sensor gives, the rim ramp it
asks for measures the rim width it wanted, and its corner-rate interval is Wilson's. Numpy
only, small images."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from omnistereo.dataset.frame import Circle
from omnistereo.dataset.sensor import apply_sensor, quantize, srgb_decode, srgb_encode
from tests.tolerances import TOL

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture
def bench(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCH))
    import bench_realism

    return bench_realism


def _params(gain, read, **kw):
    p = {"noise_sigma": read / 255.0, "photons": 255.0 / gain, "blur_sigma_px": 0.0}
    p.update(vignetting=0.0, encoding="srgb", gain_dn=gain, read_noise_dn=read, **kw)
    return p


@pytest.mark.parametrize("sigma, mean", [(1.1, 110.0), (1.5, 115.0), (0.8, 60.0)])
def test_sensor_noise_gives_the_noise_asked_for(bench, sigma, mean):
    gain, read = bench.sensor_noise([mean], [sigma])
    W = 256
    img = np.full((W, W), srgb_decode(mean / 255.0))
    inside = np.ones((W, W), dtype=bool)
    circle = Circle(W, W, (W - 1) / 2, (W - 1) / 2, 4.0 * W)  # the whole frame inside
    x = apply_sensor(img, _params(gain, read), np.random.default_rng(7), inside, circle)
    dn = quantize(x, "srgb", 8).astype(np.float64)
    got = dn.std()  # the 8-bit rounding's own included: a real set's figure holds it
    assert abs(dn.mean() - mean) < 0.5
    assert got == pytest.approx(sigma, rel=TOL["realism_noise_rel"])


def test_sensor_noise_fits_a_noise_curve(bench):
    """The (gain, read) fitted to the noise a known sensor gives at several levels are that
    sensor's, and the noise they give at each level is the noise measured there."""
    gain0, read0 = 0.03, 0.5
    levels = [40.0, 90.0, 150.0, 200.0]
    W = 128
    circle = Circle(W, W, (W - 1) / 2, (W - 1) / 2, 4.0 * W)
    inside = np.ones((W, W), dtype=bool)
    rng = np.random.default_rng(5)

    def sigmas(gain, read):
        out = []
        for v in levels:
            img = np.full((W, W), srgb_decode(v / 255.0))
            x = apply_sensor(img, _params(gain, read), rng, inside, circle)
            out.append(quantize(x, "srgb", 8).astype(np.float64).std())
        return np.array(out)

    got = sigmas(gain0, read0)
    gain, read = bench.sensor_noise(levels, got)
    again = sigmas(gain, read)
    np.testing.assert_allclose(again, got, rtol=TOL["realism_noise_rel"])
    assert gain == pytest.approx(gain0, rel=0.2)  # the split itself, looser: two unknowns


def test_matched_noise_compares_one_level_distribution(bench):
    """One sensor, two sets whose flat areas lie at different levels: the noise over all
    flat pixels differs (the sRGB curve's slope), the noise over the levels both hold does
    not."""
    gain, read = bench.sensor_noise([115.0], [1.4])
    W = 192
    circle = Circle(W, W, (W - 1) / 2, (W - 1) / 2, 4.0 * W)
    inside = np.ones((W, W), dtype=bool)
    rng = np.random.default_rng(11)

    def views(levels):  # flat patches side by side, one level each
        lin = np.array([srgb_decode(v / 255.0) for v in levels])
        img = np.tile(np.repeat(lin, W // len(levels)), (W, 1))
        return [
            quantize(apply_sensor(img, _params(gain, read), rng, inside, circle), "srgb", 8)
            for _ in range(3)
        ]

    dark = views([60.0, 105.0, 105.0, 150.0])
    bright = views([105.0, 150.0, 150.0, 150.0])
    ann = np.ones((W, W), dtype=bool)
    bd = [bench.noise_bins(g, ann) for g in dark]
    bb = [bench.noise_bins(g, ann) for g in bright]
    all_d = np.median([bench.noise_dn(b) for b in bd])
    all_b = np.median([bench.noise_dn(b) for b in bb])
    assert all_d > all_b * (1 + 5 * TOL["realism_noise_rel"])
    md, mb, w = bench.matched_noise(bd, bb)
    assert w[bench.LEVEL_BINS[:-1] <= 60.0].sum() == 0  # 60 DN: one set only
    assert np.median(md) == pytest.approx(np.median(mb), rel=TOL["realism_noise_rel"])


@pytest.mark.parametrize("want", [6.0, 14.5])
def test_ramp_width_measures_the_rim_width_asked_for(bench, want):
    from calibrate.rim import Rim

    blur = float(np.mean(bench.BLUR_SIGMA))
    W, R = 240, 90.0
    c = (W - 1) / 2
    circle = Circle(W, W, c, c, R)
    inside = circle.inside()
    img = np.where(inside, 0.3, 0.0)
    inside_dn = 255.0 * float(srgb_encode(np.array(0.3)))
    soft = bench.ramp_width(want, inside_dn, 20.0)
    p = _params(1e-9, 1e-9, rim_soft_px=soft, housing_dn=20.0)
    p.update(blur_sigma_px=blur, housing_width_px=1000.0, noise_sigma=0.0, photons=None)
    x = apply_sensor(img, p, np.random.default_rng(0), inside, circle)
    dn = quantize(x, "srgb", 8).astype(np.float64)
    got = bench.rim_width(dn, Rim((c, c), R, 0.0, True))
    assert got == pytest.approx(want, abs=TOL["realism_rim_px"])
    # the blur's share taken off, the encoding's stretch of the dark side too
    assert soft < math.sqrt(want**2 - (2.563 * blur) ** 2)
    assert bench.rim_levels(dn, Rim((c, c), R, 0.0, True)) == pytest.approx(
        (inside_dn, 20.0), abs=0.5
    )


def test_wilson_interval_is_the_score_interval(bench):
    z = 1.96
    for k, n in [(10, 15), (5, 8), (10, 10), (0, 6)]:
        lo, hi = bench.wilson(k, n)
        assert 0.0 <= lo <= 100 * k / n <= hi <= 100.0
        for q in (lo / 100, hi / 100):  # each end solves |k/n - q| = z sqrt(q (1 - q) / n)
            assert (k / n - q) ** 2 == pytest.approx(z * z * q * (1 - q) / n, abs=1e-12)


def test_corner_rates_agree_is_fishers_exact_test(bench):
    """Two boards-found rates from few views: consistent unless the exact test says not."""
    from scipy.stats import fisher_exact

    assert bench.corner_rates_agree(10, 15, 5, 8)  # 67 % of 15 and 62 % of 8
    assert bench.corner_rates_agree(10, 15, 3, 8)  # 38 % of 8: p = 0.22
    assert not bench.corner_rates_agree(15, 15, 1, 8)  # all against one in eight
    p = fisher_exact([[10, 5], [0, 8]])[1]
    assert (p >= bench.FISHER_P) == bench.corner_rates_agree(10, 15, 0, 8)

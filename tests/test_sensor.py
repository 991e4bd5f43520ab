"""The dataset's sensor model as a camera's data sheet (issue 16 item 5): Poisson-Gaussian
noise from a gain (DN per electron) and a read noise (DN), monochrome sensors, JPEG output;
specs without these keys keep their parameters."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from omnistereo.cli import main
from omnistereo.dataset import Dataset
from omnistereo.dataset.frame import Circle
from omnistereo.dataset.sensor import (
    EDGE_10_90,
    LUMA,
    apply_sensor,
    quantize,
    rim_valid_radius,
    sensor_params,
)
from omnistereo.dataset.spec import SensorSection, parse_spec
from scenes.errors import InputError


def test_poisson_gaussian_noise_in_dn():
    """Flat grey: the DN variance is gain * signal + read^2 (shot plus read noise)."""
    W = 256
    s = SensorSection(gain_dn=0.5, read_noise_dn=1.5, monochrome=True)
    p = sensor_params(np.random.default_rng(0), s)
    assert p["photons"] == pytest.approx(255 / 0.5) and p["noise_sigma"] == pytest.approx(1.5 / 255)
    rgb = (0.2, 0.5, 0.8)
    img = np.broadcast_to(np.array(rgb), (W, W, 3))
    x = apply_sensor(img, p, np.random.default_rng(1), np.ones((W, W), bool))
    assert x.shape == (W, W)  # monochrome: one channel
    level = float(np.dot(LUMA, rgb))
    dn = 255.0 * x
    assert dn.mean() == pytest.approx(255 * level, rel=5e-3)
    want = np.sqrt(0.5 * 255 * level + 1.5**2)
    assert dn.std() == pytest.approx(want, rel=0.03)  # 65536 samples: ~0.3 % of sigma
    # without the new keys: the parameters are as before (no extra key, same draws)
    q = sensor_params(np.random.default_rng(0), SensorSection(noise_sigma=(0.0, 0.01)))
    assert set(q) == {"noise_sigma", "photons", "blur_sigma_px", "vignetting", "encoding"}


def test_sensor_keys_refused_together():
    for sensor in ({"gain_dn": 1.0, "photons": 100.0}, {"read_noise_dn": 1.0, "noise_sigma": 0.01}):
        with pytest.raises(InputError, match="not both"):
            parse_spec({"dataset": {"samples": 1}, "sensor": sensor}, "t")


@pytest.mark.slow
def test_monochrome_jpeg_dataset(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(
        '[dataset]\nsamples = 1\nimage_size = 96\nspp = 2\noutputs = ["jpeg", "png8"]\n'
        "[sensor]\ngain_dn = 0.4\nread_noise_dn = 1.0\nmonochrome = true\njpeg_quality = 80\n"
    )
    out = tmp_path / "D"
    assert main(["dataset", str(spec), "--out", str(out)]) == 0
    s = out / "samples" / "0000000"
    jpg = cv2.imread(str(s / "cam0.jpg"), cv2.IMREAD_UNCHANGED)
    png = cv2.imread(str(s / "cam0.png"), cv2.IMREAD_UNCHANGED)
    assert jpg.ndim == 2 and png.ndim == 2 and jpg.shape == (96, 96)
    # the same picture, JPEG-coded: the same mean, differences of the order of the noise
    assert abs(float(jpg.mean()) - float(png.mean())) < 1.0
    assert np.abs(jpg.astype(int) - png).mean() < 8
    labels = json.loads((s / "labels.json").read_text())
    assert labels["sensor"]["gain_dn"] == 0.4 and labels["sensor"]["monochrome"] is True
    assert labels["cameras"]["cam0"]["image"] == "cam0.png"
    assert Dataset(out)[0]["images"]["cam0"].shape == (96, 96)


def test_soft_rim_is_a_defocused_step_centred_on_the_rim():
    """A flat scene inside the rim circle and the housing ring outside it, blurred across the
    rim: the linear signal's 10-90 % width is the stated one, its half-way point is the rim
    circle (where find_rim and a calibration's mask put it), the ring holds the housing level
    and is black beyond; far inside, the scene is untouched. The valid radius is where the
    scene's weight is 90 %."""
    W, R, hw = 320, 100.0, 40.0
    c = (W - 1) / 2
    circle = Circle(W, W, c, c, R)
    s = SensorSection(rim_soft_px=12.0, housing_dn=25.0, housing_width_px=hw)
    p = sensor_params(np.random.default_rng(0), s)
    x = apply_sensor(np.full((W, W, 3), 0.6), p, np.random.default_rng(1), circle.inside(), circle)
    r = circle.radius_map().ravel()
    v = x[..., 0].ravel()
    lo, hi = 25 / 255, 0.6
    frac = (v - lo) / (hi - lo)
    sig = 12.0 / EDGE_10_90
    band = np.abs(r - R) < 3 * sig
    # the scene's weight against the radius, fitted as a line through the 10-90 % part
    mid = band & (frac > 0.1) & (frac < 0.9)
    slope, icpt = np.polyfit(r[mid], frac[mid], 1)
    half = (0.5 - icpt) / slope
    assert half == pytest.approx(R, abs=0.5)
    r90 = r[band][np.argmin(np.abs(frac[band] - 0.9))]
    r10 = r[band][np.argmin(np.abs(frac[band] - 0.1))]
    assert r10 - r90 == pytest.approx(12.0, abs=1.0)
    ring = (r > R + 4 * sig) & (r < R + hw - 4 * sig)
    assert np.allclose(v[ring], lo, atol=1e-4)  # the Gaussian tail beyond 4 sigma: 3e-5
    assert np.all(v[r > R + hw + 4 * sig + 1] == 0)
    assert np.allclose(v[r < R - 5 * sig - 1], hi)
    # the valid radius: 90 % scene (the 10-90 % band's inner end)
    rv = rim_valid_radius(p, circle)
    near = np.abs(r - rv) < 0.5
    assert np.median(frac[near]) == pytest.approx(0.9, abs=0.02)
    # not stated: the hard 1 px edge on black, as before
    inside = np.hypot(*(np.mgrid[0:W, 0:W] - (W - 1) / 2)) <= W / 2
    y = apply_sensor(np.full((W, W, 3), 0.6), sensor_params(None, SensorSection()), None, inside)
    assert np.all(y[inside] == 0.6) and np.all(y[~inside] == 0)
    assert rim_valid_radius(sensor_params(None, SensorSection()), circle) == R


def test_gamma_tone_curve_round_trips_and_draws_last():
    """``encoding = "gamma"``: the written value is signal^(1/gamma); decode inverts it;
    the housing level is stated in that encoding; specs without it keep their draws."""
    from omnistereo.dataset.sensor import decode, encode

    x = np.linspace(0.0, 1.0, 101)
    for g in (1.0, 1.25, 2.4):
        y = encode(x, "gamma", g)
        assert np.allclose(y, x ** (1 / g))
        assert all(
            decode(float(v), "gamma", g) == pytest.approx(u, abs=1e-12)
            for u, v in zip(x, y, strict=True)
        )
    assert decode(0.5, "srgb") == pytest.approx(0.2140, abs=1e-4)
    s = SensorSection(encoding="gamma", gamma=(1.1, 1.3), housing_dn=40.0, housing_width_px=5.0)
    p = sensor_params(np.random.default_rng(0), s)
    q = sensor_params(
        np.random.default_rng(0), SensorSection(housing_dn=40.0, housing_width_px=5.0)
    )
    assert 1.1 <= p["gamma"] <= 1.3 and "gamma" not in q
    assert {k: v for k, v in p.items() if k not in ("gamma", "encoding")} == {
        k: v for k, v in q.items() if k != "encoding"
    }
    W = 64
    c = (W - 1) / 2
    circle = Circle(W, W, c, c, 20.0)
    img = apply_sensor(
        np.full((W, W, 3), 0.5), p, np.random.default_rng(1), circle.inside(), circle
    )
    ring = (circle.radius_map() > 21.0) & (circle.radius_map() < 24.0)
    assert np.allclose(quantize(img, "gamma", 8, p["gamma"])[ring], 40)
    with pytest.raises(ValueError, match="applies to encoding"):
        SensorSection(gamma=1.5)


def test_fit_tone_recovers_a_power_law_sensor():
    """bench_realism's tone-curve fit: the noise-vs-level curve of a gamma 1.25 sensor
    (its own model) is fitted back to gamma 1.25 and its gain and read noise."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import bench_realism as bench

    levels = np.arange(24.0, 200.0, 16.0)
    sig = bench.model_noise(levels, 0.02, 0.4, "gamma", 1.25)
    got = bench.fit_tone(levels, sig, np.ones_like(levels))
    assert got["encoding"] == "gamma" and got["gamma"] == pytest.approx(1.25)
    assert got["gain"] == pytest.approx(0.02, rel=1e-3) and got["read"] == pytest.approx(
        0.4, rel=1e-2
    )
    srgb = bench.model_noise(levels, 0.02, 0.4, "srgb")
    assert bench.fit_tone(levels, srgb, np.ones_like(levels))["encoding"] == "srgb"

"""The image statistics and the real-vs-rendered classifier of ``bench_realism --gap``
(``benchmarks/_realism_gap.py``), on synthetic images whose statistics are known."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from tests.tolerances import TOL

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import _realism_gap as G


def _power_law(n: int, beta: float, rng) -> np.ndarray:
    """(n, n) uint8 noise whose power falls as f^-beta (random phases)."""
    f = np.hypot(np.fft.fftfreq(n)[:, None], np.fft.fftfreq(n)[None, :])
    f[0, 0] = 1.0
    x = np.real(np.fft.ifft2(f ** (-beta / 2) * np.exp(2j * np.pi * rng.random((n, n)))))
    x = (x - x.mean()) / x.std()
    return np.clip(np.rint(128 + 25 * x), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("beta", [1.0, 2.0])
def test_power_spectrum_slope_of_power_law_noise(beta):
    rng = np.random.default_rng(1)
    got = G.power_spectrum_slope(_power_law(256, beta, rng))
    assert got == pytest.approx(-beta, abs=TOL["gap_ps_slope"])


def test_statistics_of_known_images():
    rng = np.random.default_rng(2)
    g = np.clip(np.rint(128 + 10 * rng.standard_normal((256, 256))), 0, 255).astype(np.uint8)
    assert np.median(G.block_std(g)) == pytest.approx(10.0, rel=TOL["gap_block_std_rel"])
    # the mask: blocks wholly inside it only (the flat half measures 0)
    h = g.copy()
    h[:, 128:] = 90
    mask = np.zeros(h.shape, bool)
    mask[:, 128:] = True
    assert np.all(G.block_std(h, mask) == 0.0)
    assert len(G.block_std(h, mask)) == (256 // 16) * (128 // 16)
    # every level once per row: 8 bits; the saturated and dark fractions by construction
    ramp = np.tile(np.arange(256, dtype=np.uint8), (64, 1))
    f = dict(zip(G.FEATURES, G.features(ramp, sift=False), strict=True))
    assert f["entropy_bits"] == pytest.approx(8.0, abs=1e-12)
    assert f["saturated_frac"] == pytest.approx(2 / 256, abs=1e-12)  # 254 and 255
    assert f["dark_frac"] == pytest.approx(3 / 256, abs=1e-12)  # 0, 1, 2
    assert f["mean_dn"] == pytest.approx(127.5, abs=1e-12)
    # a flat frame: no keypoints, no edges, all of LBP's "all neighbours >= centre" code
    flat = dict(zip(G.FEATURES, G.features(np.full((96, 96), 77, np.uint8)), strict=True))
    assert flat["orb_per_1e5"] == 0 and flat["sift_per_1e5"] == 0 and flat["edge_density"] == 0
    assert flat["entropy_bits"] == 0 and flat["lbp_u8"] == 1.0
    # a rising ramp: the five neighbours on and right of the centre column set (uniform, 5)
    assert G.lbp_histogram(ramp)[5] == 1.0


def test_match_rate_is_one_on_itself_and_low_between_unrelated_textures():
    import cv2

    rng = np.random.default_rng(3)
    a, b = (cv2.GaussianBlur(rng.integers(0, 256, (200, 200), dtype=np.uint8), (0, 0), 1.0)
            for _ in range(2))  # fmt: skip
    assert G.match_rate(a, a)[0] == 1.0
    assert G.match_rate(a, b)[0] < 0.1


def test_classifier_tells_apart_only_what_differs():
    rng = np.random.default_rng(4)
    n = 40
    X1, X0 = rng.normal(0, 1, (n, 4)), rng.normal(0, 1, (n, 4))
    g1 = np.array([f"p{i}" for i in range(n)])
    g0 = np.array([f"n{i}" for i in range(n)])
    # one distribution: chance (the balanced accuracy's spread at n = 40 is about 0.06)
    same = G.one_against(X1, g1, {"a": (X0, g0)}, "kfold")
    assert abs(same["ba"] - 0.5) < 0.2 and same["n"] == (n, n)
    h = n // 2
    far = G.one_against(X1 + 4.0, g1, {"a": (X0[:h], g0[:h]), "b": (X0[h:], g0[h:])},
                        "leave-set-out")  # fmt: skip
    assert far["ba"] == 1.0 and far["folds"] == 2
    # one negative set cannot be held out and still trained on
    assert G.one_against(X1, g1, {"a": (X0, g0)}, "leave-set-out") is None
    # the interval holds the estimate; the single-statistic AUC of a shift is near 1
    lo, hi = G.bootstrap_interval([1, 1, 0, 0, 1, 0], [1, 0, 0, 0, 1, 1], list("abcdef"))
    assert lo <= G.balanced_accuracy(np.array([1, 1, 0, 0, 1, 0]),
                                     np.array([1, 0, 0, 0, 1, 1])) <= hi  # fmt: skip
    assert np.all(G.auc(X1 + 4.0, X0) > 0.95) and np.all(G.auc(X0, X0) == 0.5)

"""Measured realism: real catadioptric images against renders of the same
camera.

For each set in ``../shared/realdata`` (skipped cleanly when absent): calibrate the set with
``calibrate`` (:func:`calibrate.intrinsics.calibrate`) and render a small dataset of what
*that* camera would see (``[frame] calibration = ...`` on the calibration rig's poses):

* the board: the set's own (rows, cols, square; one row more where the placement needs odd
  x even), placed over the real captures' own ranges of distance, image radius of its centre
  and tilt, read from the calibration's board poses (:func:`real_poses`); a real set is one
  camera's deliberate captures, so each sample counts its reference camera's view only
  (:func:`omnistereo.dataset.scene.calibration_role`), not the other camera's incidental one;
* the sensor: ``scenes/examples/dataset-real-camera.toml``'s model with its read noise and
  gain fitted to the set's flat-area noise per level (:func:`real_noise_curve`,
  :func:`sensor_noise`), its soft rim to the set's measured rim
  width (:func:`ramp_width`), its housing to the set's housing level (:func:`housing_level`),
  the exposure set as a user sets a camera's: rendered at 0.65, then corrected once so that
  the mean level inside the annulus is the real set's (the random rooms are darker or
  brighter than the real room); the calibration's mask circle as calibrate wrote it (the
  rim's half-way point, where the sensor centres its soft rim).

Then it prints, real against rendered, measured by one code path on both:

* mean level inside the mirror annulus (DN of 255),
* flat-area noise (DN): Immerkaer's estimator on pixels of low gradient inside the annulus
  less the rim's 10-90 % width (the edge profile's shoulders are not flat),
  over the level bins both the real and the rendered flat areas hold, weighted by the real
  set's counts there (:func:`matched_noise`: the sensor's noise depends on the level),
* saturation (% of the frame at >= 254 DN),
* rim 10-90 % width (px): the mean radial profile across the rim, where the frame holds it,
* dark-disc fraction: the dead radius over the rim radius (:func:`calibrate.rim.find_rim`),
* corner-detection rate: OpenCV's classic ``findChessboardCorners`` (adaptive threshold +
  normalize) on the raw images,

each against two ranges: *this set*'s own (:func:`real_range`: per-view figures their
min..max over the views, the set-level figures their min..max over random halves of the
set), and *real cameras*' (this set's widened to the issue's four real sets where the issue
states a range: noise 0.6-2.0 DN, saturation 0-2 %, rim 7.5-20 px, disc 0.14-0.24). The
corner rate is judged by Fisher's exact test of the two rates (:func:`corner_rates_agree`:
both come from few views; the printed range is the real rate's Wilson 95 % interval).
The pass line is the second; the count of figures within the first is printed beside it.
Independent outcomes: saturation, disc fraction, corner rate; noise, rim width, housing and
(through the exposure) the mean level are set from the real set, so their rows check that
the sensor model renders what it is told.

Run: ``.venv/bin/python benchmarks/bench_realism.py [--root DIR] [--samples N] [--spp S]
[--seed S --seeds K]``.

``--gap`` measures instead the *domain gap* between rendered datasets (``--renders DIR``,
repeatable; by default the first ``--gap-samples`` samples of
``scenes/examples/dataset-real-camera.toml`` and ``dataset-stereo.toml``, rendered once into
``--gap-cache`` and resumed from there) and every real set under ``--root`` (one folder per
camera), on standard image statistics inside the mirror (:mod:`_realism_gap`; ``--region
frame``: the whole frame):

* each statistic's median per real and per rendered set, and how many have the rendered
  median inside the real images' range (min..max over every real image; a real set's
  against the other real sets' images);
* a classifier (standardized features, logistic regression) trained to tell rendered from
  real, its balanced accuracy out of fold with a bootstrap 95 % interval, two ways:
  one real set held out per fold (with a share of the renders), and a stratified group
  5-fold (a rendered sample's cameras stay in one fold); beside it each real set told from
  the other real sets the same two ways (leave-set-out needs three real sets or more);
* ORB keypoint density and match rate: between a rendered sample's cameras (a rig's), and
  between consecutive views (a real set; a rendered dataset's first camera for comparison).

``docs/realism.md`` says what each figure means and what was measured.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_calibrate_real import SETS, default_root, load_set

from calibrate.intrinsics import calibrate
from calibrate.rim import find_rim
from omnistereo.dataset.scene import calibration_role
from scenes.rig import load_rig

ROOT = Path(__file__).resolve().parents[1]
RIG = ROOT / "scenes" / "examples" / "dataset-calibration-rig.json"

SPEC = """
[dataset]
samples = {n}
seed = {seed}
spp = {spp}
outputs = ["png8"]
[rig]
file = "{rig}"
[frame]
calibration = "{calib}"
[scene]
size = [[5.0, 7.0], [5.0, 7.0], [3.0, 3.5]]
textures = ["noise", "grid", "bricks"]
wall_brightness = [0.3, 0.55]
[scene.boards]
placement = "calibration"
rows = {rows}
cols = {cols}
square = {square}
distance = [{d0:.4f}, {d1:.4f}]
near = [{d0:.4f}, {d1:.4f}]
min_cameras = 1
rim_fraction = [{f0:.4f}, {f1:.4f}]
clearance = 0.05
tilt_deg = [{t0:.2f}, {t1:.2f}]
[lighting]
mode = "emitter"
visible_lights = true
lights = [1, 3]
power = [3.0, 6.0]
light_size = [0.03, 0.06]
[sensor]
exposure = {exposure:.5f}
monochrome = true
gain_dn = {gain:.5f}
read_noise_dn = {read:.4f}
blur_sigma_px = [{b0}, {b1}]
vignetting = [0.0, 0.2]
rim_soft_px = {soft:.3f}
housing_dn = {housing:.3f}
housing_width_px = 1000.0  # the housing fills the frame outside the mirror
encoding = "{enc}"
{gamma_line}
"""


#: real ranges measured on four real catadioptric sets (as the dataset-realism issue states
#: them); the mean level and the corner rate have none there: only the sets measured here
#: bound them
ISSUE_RANGE = {
    "noise_dn": (0.6, 2.0),
    "saturated_pct": (0.0, 2.0),
    "rim_10_90_px": (7.5, 20.0),
    "disc_fraction": (0.14, 0.24),
}


#: level bins (DN) over which the flat-area noise is matched between two sets (:func:`noise_dn`)
LEVEL_BINS = np.arange(0.0, 257.0, 16.0)


def flat_pixels(img, annulus):
    """(flat mask, smoothed image): pixels inside ``annulus`` (eroded 7 x 7) whose gradient
    is in its lowest 30 %, and the image smoothed by the gradient's Gaussian (sigma 1.5)."""
    g = img.astype(np.float64)
    sm = cv2.GaussianBlur(g, (0, 0), 1.5)
    grad = np.hypot(cv2.Sobel(sm, cv2.CV_64F, 1, 0), cv2.Sobel(sm, cv2.CV_64F, 0, 1))
    inner = cv2.erode(annulus.astype(np.uint8), np.ones((7, 7), np.uint8)) > 0
    return inner & (grad < np.percentile(grad[inner], 30)), sm


#: Immerkaer's 3 x 3 Laplacian difference and its scale to sigma
IMMERKAER = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], dtype=np.float64)
IMMERKAER_C = math.sqrt(math.pi / 2) / 6.0


def noise_bins(img, annulus) -> np.ndarray:
    """(2, bins) count and sum of Immerkaer's |residual| of the flat pixels
    (:func:`flat_pixels`) in each level bin (:data:`LEVEL_BINS`)."""
    flat, sm = flat_pixels(img, annulus)
    r = np.abs(cv2.filter2D(img.astype(np.float64), -1, IMMERKAER, borderType=cv2.BORDER_REPLICATE))
    b = np.clip(np.digitize(sm[flat], LEVEL_BINS) - 1, 0, len(LEVEL_BINS) - 2)
    m = len(LEVEL_BINS) - 1
    return np.stack([np.bincount(b, minlength=m), np.bincount(b, weights=r[flat], minlength=m)])


def noise_dn(bins: np.ndarray, weights: np.ndarray | None = None) -> float:
    """Immerkaer's sigma (DN) from :func:`noise_bins`: over all flat pixels (``weights``
    None), or the mean of each level bin's sigma weighted by ``weights`` (bins holding
    under 50 pixels dropped and the weights renormalized; NaN where those hold under half
    the weight). A sensor's noise depends on the level (photon noise, the sRGB curve's
    slope), so two sets whose flat areas lie at different levels are compared over one
    level distribution (:func:`matched_noise`)."""
    n, s = bins
    if weights is None:
        return float(IMMERKAER_C * s.sum() / n.sum())
    ok = (n >= 50) & (weights > 0)
    if weights[ok].sum() < 0.5 * weights.sum():
        return float("nan")
    return float(IMMERKAER_C * np.sum(weights[ok] * s[ok] / n[ok]) / weights[ok].sum())


#: least pooled flat pixels a level bin needs in both sets to be compared in
MATCH_MIN = 500


def matched_noise(real_bins, rend_bins) -> tuple[list, list, np.ndarray]:
    """Per-view noise of the real and the rendered views over the level bins both sets hold
    (:data:`MATCH_MIN` pooled flat pixels each), weighted by the real set's count there:
    the same levels measured on both; returns (real per view, rendered per view, weights)."""
    rn = np.sum([b[0] for b in real_bins], axis=0)
    dn = np.sum([b[0] for b in rend_bins], axis=0)
    w = np.where((rn >= MATCH_MIN) & (dn >= MATCH_MIN), rn, 0.0)
    if not w.any():
        nan = [float("nan")]
        return nan * len(real_bins), nan * len(rend_bins), w
    return [noise_dn(b, w) for b in real_bins], [noise_dn(b, w) for b in rend_bins], w


def rim_profile(mean_img, rim):
    """(offsets px, mean radial profile DN) across the rim (-30..30 px from the rim circle,
    outward positive), over the azimuths at which the frame holds it; None where it holds
    under 20."""
    H, W = mean_img.shape
    (cx, cy), R = rim.center, rim.radius
    t = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    s = np.arange(-30.0, 30.25, 0.25)
    x = cx + (R + s[None, :]) * np.cos(t)[:, None]
    y = cy + (R + s[None, :]) * np.sin(t)[:, None]
    ok = ((x >= 0) & (x <= W - 1) & (y >= 0) & (y <= H - 1)).all(axis=1)
    if ok.sum() < 20:
        return None
    prof = cv2.remap(
        mean_img.astype(np.float32),
        x[ok].astype(np.float32),
        y[ok].astype(np.float32),
        cv2.INTER_LINEAR,
    ).mean(axis=0)
    return s, prof


def edge_width(s, prof) -> float:
    """10-90 % width (px) of a profile ``prof`` over offsets ``s`` between its level 20 px
    inside (``s <= -20``) and 20 px outside (a bright housing: the sign flips)."""
    hi, lo = prof[s <= -20].mean(), prof[s >= 20].mean()
    f = (prof - lo) / (hi - lo)  # 1 inside, 0 outside
    above90 = s[f >= 0.9]
    below10 = s[f <= 0.1]
    if not len(above90) or not len(below10):
        return float("nan")
    return float(below10.min() - above90.max()) if below10.min() > above90.max() else 0.0


def rim_width(mean_img, rim) -> float:
    """10-90 % width (px) of the mean radial profile across the rim (:func:`rim_profile`)."""
    got = rim_profile(mean_img, rim)
    return float("nan") if got is None else edge_width(*got)


def rim_levels(mean_img, rim) -> tuple[float, float]:
    """(inside, outside) levels (DN) of the mean radial profile 20-30 px either side of the
    rim (:func:`rim_profile`; NaN where the frame holds too little of it)."""
    got = rim_profile(mean_img, rim)
    if got is None:
        return float("nan"), float("nan")
    s, prof = got
    return float(prof[s <= -20].mean()), float(prof[s >= 20].mean())


def measure(grays, rows, cols, rim=None) -> dict:
    """The figures of a set of images, plus ``"per_view"``: each per-view figure's values
    (mean level, noise over all flat pixels, saturation; the corner rate is one found/not
    per view), ``"noise_bins"``: each view's :func:`noise_bins`, and ``"level_hist"``: the
    flat pixels' level distribution over the set (:data:`LEVEL_BINS`, sums to 1)."""
    rim = find_rim(grays) if rim is None else rim
    H, W = grays[0].shape
    y, x = np.mgrid[0:H, 0:W]
    r = np.hypot(x - rim.center[0], y - rim.center[1])
    ann = (r < rim.radius - 3) & (r > rim.dead_radius + 3)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH + cv2.CALIB_CB_NORMALIZE_IMAGE
    found = [cv2.findChessboardCorners(g, (cols, rows), flags=flags)[0] for g in grays]
    mean = np.mean([g.astype(np.float64) for g in grays], axis=0)
    rim_w = rim_width(mean, rim)
    # the noise away from the rim's edge profile too (its shoulders are not flat areas)
    flat_ann = ann & (r < rim.radius - 3 - (rim_w if np.isfinite(rim_w) else 0.0))
    bins = [noise_bins(g, flat_ann) for g in grays]
    per = {
        "mean_dn": [float(g[ann].mean()) for g in grays],
        "noise_dn": [noise_dn(b) for b in bins],
        "saturated_pct": [float(100 * (g >= 254).mean()) for g in grays],
    }
    return {
        "mean_dn": float(np.mean(per["mean_dn"])),
        "noise_dn": float(np.nanmedian(per["noise_dn"])),
        "noise_bins": bins,
        "level_hist": np.sum([b[0] for b in bins], axis=0) / np.sum([b[0] for b in bins]),
        "saturated_pct": float(np.mean(per["saturated_pct"])),
        "rim_10_90_px": rim_w,
        "rim_levels": rim_levels(mean, rim),
        "disc_fraction": float(rim.dead_radius / rim.radius),
        "corners_found_pct": float(100 * np.mean(found)),
        "found": int(np.sum(found)),
        "per_view": per,
    }


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson's 95 % interval (percent) of a rate of ``k`` in ``n``."""
    p = k / n
    m = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    c = p + z * z / (2 * n)
    return (100 * (c - m) / (1 + z * z / n), 100 * (c + m) / (1 + z * z / n))


#: the least two-sided p of Fisher's exact test at which two corner-detection rates agree
FISHER_P = 0.05


def corner_rates_agree(k_real: int, n_real: int, k_rend: int, n_rend: int) -> bool:
    """Whether the real and the rendered boards-found rates are consistent (Fisher's exact
    test, two-sided p >= :data:`FISHER_P`): both are rates from few views, so the rendered
    one is not compared as if exact against the real one's interval."""
    from scipy.stats import fisher_exact

    table = [[k_real, n_real - k_real], [k_rend, n_rend - k_rend]]
    return bool(fisher_exact(table)[1] >= FISHER_P)


#: random halves of a real set over which the set-level figures' repeatability is measured
HALVES = 8


def real_range(grays, figures: dict, seed: int = 0) -> dict:
    """Each figure's range on one real set, from that set alone: per-view figures (mean
    level, noise, saturation) their min..max over the views; the corner rate Wilson's 95 %
    interval of found / views (the set's own sampling error); the set-level figures (rim
    width, dark-disc fraction: :func:`calibrate.rim.find_rim` on the set) their min..max
    over ``HALVES`` random halves of the set (the measurement's repeatability), with the
    whole set's value. A half on which find_rim finds no rim (MiniOmni: every half of 8 of
    15 views; its bright housing needs 10-14) is redrawn one view larger until it does; a
    subset that finds none measures nothing (its stand-in circle is not the rim)."""
    out = {k: (float(np.nanmin(v)), float(np.nanmax(v))) for k, v in figures["per_view"].items()}
    out["corners_found_pct"] = wilson(figures["found"], len(grays))
    rng = np.random.default_rng(seed)
    rim_w, disc = [figures["rim_10_90_px"]], [figures["disc_fraction"]]
    for _ in range(HALVES):
        for size in range((len(grays) + 1) // 2, len(grays)):  # the least that finds a rim
            half = [grays[i] for i in rng.choice(len(grays), size, replace=False)]
            rim = find_rim(half)
            if rim.found:
                break
        if not rim.found:  # no subset found the rim: nothing measured (no stand-in circle)
            continue
        if rim.dead_radius > 0:
            disc.append(rim.dead_radius / rim.radius)
        w = rim_width(np.mean([g.astype(np.float64) for g in half], axis=0), rim)
        if np.isfinite(w):
            rim_w.append(w)
    out["rim_10_90_px"] = (min(rim_w), max(rim_w))
    out["disc_fraction"] = (min(disc), max(disc))
    return out


def real_poses(cal, rows, cols, square) -> dict:
    """What the real captures did, from the calibration's own board poses: the board
    centre's distance from the viewpoint (m), the image radius of its centre over the rim
    radius, and the board's tilt from facing the camera (degrees), each (min, max) over the
    calibrated views."""
    cam = cal.camera
    dist, frac, tilt = [], [], []
    for p in np.asarray(cal.poses, dtype=float).reshape(-1, 6):
        R = cv2.Rodrigues(p[:3])[0]
        c = p[3:]  # the board's centre: calibrate's board frame is centred on it
        uv, _ok = cam.project(c[None])
        dist.append(np.linalg.norm(c))
        frac.append(np.hypot(uv[0, 0] - cal.rim.center[0], uv[0, 1] - cal.rim.center[1]))
        tilt.append(np.degrees(np.arccos(abs(R[:, 2] @ c) / np.linalg.norm(c))))
    frac = np.asarray(frac) / cal.rim.radius
    return {k: (float(np.min(v)), float(np.max(v))) for k, v in
            (("distance", dist), ("rim_fraction", frac), ("tilt_deg", tilt))}  # fmt: skip


#: the exposure of the renders under sRGB (other tone curves: the exposure that keeps the
#: real set's mean level where this one puts it)
EXPOSURE = 0.65

#: the sensor's noise split (``scenes/examples/dataset-real-camera.toml``'s middle): read
#: noise (DN) and gain (DN per electron), scaled together to a real set's noise
READ_DN, GAIN_DN = 0.8, 0.015


def _tone_terms(levels, encoding="srgb", gamma=None):
    """Each 8-bit level's (slope of the encoding in DN per linear DN, linear level in
    [0, 1]) under ``encoding`` (:func:`omnistereo.dataset.sensor.encode`): the sensor's
    noise at that level in DN is slope x sigma of the linear signal."""
    from omnistereo.dataset.sensor import decode, encode

    lin = np.array([decode(v / 255.0, encoding, gamma) for v in np.atleast_1d(levels)])
    h = 1e-6
    lo = np.maximum(lin - h, 0.0)
    return (encode(lin + h, encoding, gamma) - encode(lo, encoding, gamma)) / (lin + h - lo), lin


def sensor_noise(levels, sigmas, weights=None, encoding="srgb", gamma=None):
    """(gain_dn, read_noise_dn) of the Poisson-Gaussian sensor, encoded by ``encoding``
    (sRGB by default) and quantized to 8 bits, whose noise best fits the noise ``sigmas``
    (DN) measured at the 8-bit levels ``levels`` (DN; ``weights``: each level's weight,
    e.g. its pixel count; None equal): the variance at a level is slope^2 (read^2 + gain
    255 lin) + 1/12 (the quantization's, which a real figure holds), linear in (read^2,
    gain), fitted by weighted non-negative least squares. One level fixes only the scale:
    there the split of :data:`READ_DN` and :data:`GAIN_DN` is kept, scaled by one factor
    (read x k, gain x k^2)."""
    from scipy.optimize import nnls

    slope, lin = _tone_terms(levels, encoding, gamma)
    v = np.maximum(np.asarray(sigmas, dtype=np.float64) ** 2 - 1.0 / 12.0, 0.0)
    w = np.ones_like(v) if weights is None else np.asarray(weights, dtype=np.float64)
    if len(v) == 1:
        k2 = v[0] / (slope[0] ** 2 * (READ_DN**2 + GAIN_DN * 255.0 * lin[0]))
        return GAIN_DN * k2, READ_DN * math.sqrt(k2)
    a = np.stack([slope**2, slope**2 * 255.0 * lin], axis=1) * np.sqrt(w)[:, None]
    (read2, gain), _res = nnls(a, v * np.sqrt(w))
    return max(float(gain), 1e-6), math.sqrt(read2)


def model_noise(levels, gain, read, encoding="srgb", gamma=None) -> np.ndarray:
    """The sensor's noise (DN) at 8-bit ``levels`` (:func:`sensor_noise`'s model)."""
    slope, lin = _tone_terms(levels, encoding, gamma)
    return np.sqrt(slope**2 * (read**2 + gain * 255.0 * lin) + 1.0 / 12.0)


#: the tone curves :func:`fit_tone` tries besides sRGB: power laws of these exponents
GAMMAS = np.round(np.arange(1.0, 3.0001, 0.05), 2)


def fit_tone(levels, sigmas, weights, candidates=None) -> dict:
    """The tone curve (sRGB, or a power law of :data:`GAMMAS`) and its Poisson-Gaussian
    noise (:func:`sensor_noise`) that fit a real set's noise-vs-level curve best: the least
    weighted rms relative misfit of :func:`model_noise`. Real cameras' curves are not
    always sRGB (a rising noise curve needs a near-linear one). ``candidates``: the
    (encoding, gamma) pairs to try (default sRGB and the power laws)."""
    best = None
    if candidates is None:
        candidates = [("srgb", None), *(("gamma", float(x)) for x in GAMMAS)]
    for enc, g in candidates:
        gain, read = sensor_noise(levels, sigmas, weights, enc, g)
        rel = model_noise(levels, gain, read, enc, g) / np.asarray(sigmas) - 1.0
        w = np.asarray(weights, dtype=np.float64)
        mis = float(np.sqrt(np.sum(w * rel**2) / np.sum(w)))
        if best is None or mis < best["misfit"]:
            best = {"encoding": enc, "gamma": g, "gain": gain, "read": read, "misfit": mis}
    return best


#: levels (DN) at and above which the noise is clipped by the 255 ceiling (not fitted)
CLIP_DN = 240.0


def real_noise_curve(bins) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(levels DN, sigma DN, pixel count) of a set's flat pixels per level bin holding
    :data:`MATCH_MIN` of them below :data:`CLIP_DN`, pooled over the views
    (:func:`noise_bins`)."""
    n = np.sum([b[0] for b in bins], axis=0)
    s = np.sum([b[1] for b in bins], axis=0)
    mid = 0.5 * (LEVEL_BINS[1:] + LEVEL_BINS[:-1])
    ok = (n >= MATCH_MIN) & (mid < CLIP_DN)
    return mid[ok], IMMERKAER_C * s[ok] / n[ok], n[ok]


#: the spec's blur (``blur_sigma_px``, px): its middle widens the rim's ramp
BLUR_SIGMA = (0.4, 0.9)


def ramp_width(rim_10_90: float, inside_dn: float, outside_dn: float, encoding="srgb", gamma=None):
    """``rim_soft_px`` (the soft rim's own 10-90 % width in the linear signal: a Gaussian
    edge) whose edge between the linear levels of ``inside_dn`` and ``outside_dn`` (8-bit
    sRGB), blurred by the middle of :data:`BLUR_SIGMA` (two Gaussians' sigmas add in
    quadrature) and sRGB-encoded as the sensor writes it, measures ``rim_10_90`` px in DN
    (:func:`edge_width`; the encoding stretches the dark side); 0 where the blur alone is
    as wide."""
    from scipy.optimize import brentq
    from scipy.special import erfc

    from omnistereo.dataset.sensor import EDGE_10_90, decode, encode

    li, lo = decode(inside_dn / 255.0, encoding, gamma), decode(outside_dn / 255.0, encoding, gamma)
    s = np.arange(-30.0, 30.25, 0.25)
    blur = float(np.mean(BLUR_SIGMA))

    def width(soft):
        sig = math.hypot(soft / EDGE_10_90, blur)
        lin = lo + (li - lo) * 0.5 * erfc(s / (sig * math.sqrt(2.0)))
        return edge_width(s, 255.0 * encode(lin, encoding, gamma)) - rim_10_90

    if width(0.0) >= 0.0:
        return 0.0
    return float(brentq(width, 0.0, 40.0, xtol=1e-3))


def housing_level(grays, rim) -> float:
    """The housing's level (DN): the median of the set's mean image 20-60 px outside the
    rim, where the frame holds it (NaN where it holds none)."""
    m = np.mean([g.astype(np.float64) for g in grays], axis=0)
    y, x = np.mgrid[0 : m.shape[0], 0 : m.shape[1]]
    r = np.hypot(x - rim.center[0], y - rim.center[1])
    ring = (r > rim.radius + 20) & (r < rim.radius + 60)
    return float(np.median(m[ring])) if ring.any() else float("nan")


def render_like(
    name, grays, rows, cols, square, n, spp, tmp: Path, real: dict, seed=3, cal=None,
    fit_exposure=True,
):  # fmt: skip
    """Calibrate the real set, then render ``n`` samples of its board with that calibration
    for each camera of the rig, each sample's board placed for its reference camera
    (:func:`omnistereo.dataset.scene.calibration_role`) over the real captures' own ranges
    of distance, image radius and tilt (:func:`real_poses`). A real set is one camera's
    deliberate captures: only the reference camera's view is its counterpart (the other
    camera's view of the same board is incidental, often a few px a square)."""
    from omnistereo.cli import main
    from omnistereo.dataset.sensor import decode

    cal = calibrate(grays, rows, cols, square) if cal is None else cal
    # sRGB: rendering with the tone curve that fits the real noise curve best (fit_tone,
    # printed) matched worse over seeds 3-7 (39 of 60 figures against 45, 2026-12-23)
    enc, gam = "srgb", None
    soft = ramp_width(real["rim_10_90_px"], *real["rim_levels"], enc, gam)
    # the calibration as calibrate wrote it: its mask circle is the rim's half-way point
    # (find_rim), where the sensor's soft rim (a defocused step) is centred
    (tmp / "calib.json").write_text(json.dumps(cal.to_dict()))
    got = real_poses(cal, rows, cols, square)
    gain, read = sensor_noise(*real_noise_curve(real["noise_bins"]), enc, gam)
    # the exposure that keeps the real mean level where sRGB at EXPOSURE puts it
    m = real["mean_dn"] / 255.0
    exposure = EXPOSURE * decode(m, enc, gam) / decode(m, "srgb")
    if rows % 2 == cols % 2:  # calibration placement wants odd x even: one more row
        rows += 1
    (d0, d1), (f0, f1), (t0, t1) = got["distance"], got["rim_fraction"], got["tilt_deg"]
    rig = load_rig(RIG)

    def render(exposure, tag):
        text = SPEC.format(
            n=n, seed=seed, spp=spp, rig=RIG.as_posix(), calib="calib.json", rows=rows,
            cols=cols, square=square, d0=d0, d1=d1, f0=f0, f1=f1, t0=t0, t1=t1,
            soft=soft, housing=housing_level(grays, cal.rim), exposure=exposure, enc=enc,
            gamma_line="" if gam is None else f"gamma = {gam}",
            gain=gain, read=read, b0=BLUR_SIGMA[0], b1=BLUR_SIGMA[1],
        )  # fmt: skip
        spec = tmp / f"{name}-{seed}-{tag}.toml"
        spec.write_text(text)
        out = tmp / f"{name}-{seed}-{tag}"
        if main(["dataset", str(spec), "--out", str(out), "--no-progress"]) != 0:
            raise SystemExit(f"{name}: the dataset failed")
        views = []  # the reference camera's image of each sample whose board it sees whole
        for i, d in enumerate(sorted(out.glob("samples/*"))):
            labels = json.loads((d / "labels.json").read_text())
            ref = calibration_role(rig, i)[0]
            if labels["targets"] and ref in labels["targets"][0]["seen_whole_by"]:
                views.append(cv2.imread(str(d / f"{ref}.png"), cv2.IMREAD_GRAYSCALE))
        return views

    views = render(exposure, "a")
    if fit_exposure and views:
        # the exposure a user sets on the camera: the rendered mean level inside the annulus
        # (the calibration's rim and dead disc) brought to the real set's, one correction
        # in linear light (the random rooms' brightness differs from the real room's)
        (cx, cy), R, R0 = cal.rim.center, cal.rim.radius, cal.rim.dead_radius
        y, x = np.mgrid[0 : views[0].shape[0], 0 : views[0].shape[1]]
        r = np.hypot(x - cx, y - cy)
        ann = (r < R - 3) & (r > R0 + 3)
        got_dn = float(np.mean([v[ann].mean() for v in views]))
        exposure *= decode(m, enc, gam) / decode(got_dn / 255.0, enc, gam)
        views = render(exposure, "b")
    print(
        f"  {name}: exposure {exposure:.4f}"
        + (" (fitted to the real mean level)" if fit_exposure else "")
    )
    return cal, views, rows


KEYS = ("mean_dn", "noise_dn", "saturated_pct", "rim_10_90_px", "disc_fraction",
        "corners_found_pct")  # fmt: skip


def compare(name, grays, rows, cols, square, real, rng_real, cal, samples, spp, seed, tmp, save):
    """One rendered set against the real one: prints the table, returns {figure: (in this
    set's range, in the real cameras' range)}."""
    cal, rendered, rrows = render_like(
        name, grays, rows, cols, square, samples, spp, tmp, real, seed=seed, cal=cal
    )
    rend = measure(rendered, rrows, cols)
    # the noise over the levels both sets' flat areas hold (:func:`matched_noise`)
    real_v, rend_v, _w = matched_noise(real["noise_bins"], rend["noise_bins"])
    all_real, all_rend = real["noise_dn"], rend["noise_dn"]
    real = {**real, "noise_dn": float(np.nanmedian(real_v))}
    rend["noise_dn"] = float(np.nanmedian(rend_v))
    rng_real = {**rng_real, "noise_dn": (float(np.nanmin(real_v)), float(np.nanmax(real_v)))}
    if save:
        save.mkdir(parents=True, exist_ok=True)
        for k, g in enumerate(rendered[:2]):
            cv2.imwrite(str(save / f"{name}-{seed}-{k}.png"), g)
    c = cal.camera
    print(
        f"\n{name}, seed {seed}: {len(grays)} real views {grays[0].shape[::-1]}, calibrated xi "
        f"{c.xi:.3f}, rms {cal.rms_px:.3f} px; {len(rendered)} rendered views "
        f"(boards found: real {real['found']}/{len(grays)}, rendered "
        f"{rend['found']}/{len(rendered)})"
    )
    tone = fit_tone(*real_noise_curve(real["noise_bins"]))
    srgb = fit_tone(*real_noise_curve(real["noise_bins"]), candidates=[("srgb", None)])
    print(
        f"  the real noise-vs-level curve's best tone curve: {tone['encoding']} "
        f"{tone['gamma'] or ''} (rms misfit {tone['misfit']:.3f}; sRGB's, rendered: "
        f"{srgb['misfit']:.3f})"
    )
    lv = LEVEL_BINS[:-1][_w > 0]
    print(
        f"  noise over all flat pixels (unmatched levels): real {all_real:.4f}, rendered "
        f"{all_rend:.4f} DN; matched over levels {lv.min() if len(lv) else 0:.0f}-"
        f"{lv.max() + 16 if len(lv) else 0:.0f} DN holding "
        f"{100 * _w.sum() / sum(b[0].sum() for b in real['noise_bins']):.0f} % of the "
        "real flat pixels"
    )
    print(f"  {'figure':<20}{'real':>10}{'rendered':>10}   {'this set':<24}{'in':<7}"
          f"{'real cameras':<24}in")  # fmt: skip
    out = {}
    for k in KEYS:
        lo, hi = rng_real[k]
        wide = ISSUE_RANGE.get(k, (lo, hi))
        wlo, whi = min(lo, wide[0]), max(hi, wide[1])
        own, ok = lo <= rend[k] <= hi, wlo <= rend[k] <= whi
        if k == "corners_found_pct":  # two rates, each from few views: Fisher's exact test
            own = ok = corner_rates_agree(real["found"], len(grays), rend["found"], len(rendered))
        out[k] = (own, ok)
        print(
            f"  {k:<20}{real[k]:>10.4f}{rend[k]:>10.4f}   [{lo:9.4f}, {hi:9.4f}]  "
            f"{own!s:<7}[{wlo:9.4f}, {whi:9.4f}]  {ok}"
        )
    return out


EXAMPLES = ("dataset-real-camera.toml", "dataset-stereo.toml")


def example_renders(n: int, cache: Path) -> dict[str, Path]:
    """The first ``n`` samples of each of :data:`EXAMPLES`, generated into ``cache`` (one
    folder per spec hash: a changed example renders anew, an unchanged one resumes)."""
    from omnistereo.dataset import generate
    from omnistereo.dataset.spec import load_spec, spec_hash

    out = {}
    for name in EXAMPLES:
        path = ROOT / "scenes" / "examples" / name
        spec = load_spec(path)
        d = cache / f"{path.stem}-{spec_hash(spec)[:12]}"
        t = time.perf_counter()
        got = generate(path, d, limit=n, progress=False, spec=spec)
        print(
            f"  {path.stem}: {got['made']} sample(s) rendered, {got['skipped']} cached "
            f"({time.perf_counter() - t:.0f} s) in {d}"
        )
        out[path.stem.removeprefix("dataset-")] = d
    return out


def _fmt(v: float) -> str:
    return f"{v:10.4g}" if np.isfinite(v) else f"{'nan':>10}"


def _ba(r) -> str:
    if r is None:
        return f"{'n/a':>22}"
    return f"{r['ba']:5.2f} [{r['ci'][0]:.2f}, {r['ci'][1]:.2f}] n={r['n'][1]}/{r['n'][0]}"


def gap(a) -> int:
    """The domain-gap figures (``--gap``): see the module's docstring."""
    import warnings

    import _realism_gap as G

    warnings.filterwarnings("ignore", message="All-NaN slice")  # SIFT off: a NaN column
    t0 = time.perf_counter()
    real = G.load_real_sets(a.root, a.region)
    if not real:
        print(f"no real sets under {a.root}: nothing to measure against (skipped)")
        return 0
    if a.renders:
        dirs = {Path(d).name: Path(d) for d in a.renders}
    else:
        print(f"rendering the examples' first {a.gap_samples} samples (cached):")
        dirs = example_renders(a.gap_samples, a.gap_cache)
    rendered = {k: G.load_rendered(d, a.gap_samples if not a.renders else None, a.region)
                for k, d in dirs.items()}  # fmt: skip
    rendered = {k: v for k, v in rendered.items() if v}
    if not rendered:
        print("no rendered samples found")
        return 2
    sift = not a.no_sift
    # features: real {set: (X, groups)}, rendered {set: (X, groups)} (groups: image / sample)
    RX, DX = {}, {}
    for name, s in real.items():
        X = G.feature_matrix(s["images"], s["masks"], sift)
        RX[name] = (X, np.array([f"real:{name}:{i}" for i in range(len(X))]))
    for name, samples in rendered.items():
        ims = [g for s in samples for g in s["cameras"].values()]
        ms = [m for s in samples for m in s["masks"].values()]
        grp = [f"rend:{name}:{s['sample']}" for s in samples for _ in s["cameras"]]
        DX[name] = (G.feature_matrix(ims, ms, sift), np.array(grp))
    t_feat = time.perf_counter() - t0

    where = "inside the mirror" if a.region == "mirror" else "whole frame"
    print(f"\ndomain gap, region: {a.region} ({where})")
    for name, s in real.items():
        shp = s["images"][0].shape[::-1]
        rim = {True: "rim found", False: "no rim: whole frame", None: ""}[s["rim_found"]]
        print(f"  real {name}: {len(s['images'])} views {shp[0]}x{shp[1]} {rim}")
    for name, samples in rendered.items():
        cams = {c: g.shape[::-1] for s in samples for c, g in s["cameras"].items()}
        sizes = ", ".join(f"{c} {w}x{h}" for c, (w, h) in cams.items())
        print(f"  rendered {name}: {len(samples)} samples, {len(DX[name][0])} images ({sizes})")

    # the statistics table: medians per set, the real images' range, rendered in range
    allreal = np.concatenate([v[0] for v in RX.values()])
    lo, hi = np.nanmin(allreal, axis=0), np.nanmax(allreal, axis=0)
    cols = [*RX, *DX]
    meds = {k: np.nanmedian((RX | DX)[k][0], axis=0) for k in cols}
    print(f"\n  {'statistic (median)':<18}" + "".join(f"{k[:10]:>11}" for k in cols)
          + f"{'real min':>11}{'real max':>11}")  # fmt: skip
    for i, f in enumerate(G.FEATURES):
        row = "".join(
            f" {_fmt(meds[k][i])}"
            + (
                "*"
                if k in DX and np.isfinite(meds[k][i]) and not lo[i] <= meds[k][i] <= hi[i]
                else " "
            )
            for k in cols
        )
        print(f"  {f:<18}{row[:-1]} {_fmt(lo[i])} {_fmt(hi[i])}")
    print("  (* a rendered median outside the real images' range)")
    n_f = len(G.FEATURES)
    print(f"\n  statistics with the median inside the real range (of {n_f}):")
    for k in DX:
        print(f"    rendered {k:<22}{int(G.in_range_count(meds[k], allreal).sum()):>3} "
              "(range: every real image)")  # fmt: skip
    for k in RX:
        others = [v[0] for n, v in RX.items() if n != k]
        if others:
            got = int(G.in_range_count(meds[k], np.concatenate(others)).sum())
            print(f"    real {k:<26}{got:>3} (range: the other real sets' images)")

    # like for like: each set's medians against one real set's images at a time
    print(f"  {'median inside the range of':<32}" + "".join(f"{k[:12]:>13}" for k in RX))
    for k in cols:
        cells = "".join(
            f"{'-' if k == r else int(G.in_range_count(meds[k], RX[r][0]).sum()):>13}" for r in RX
        )
        print(f"    {('real ' if k in RX else 'rendered ') + k:<30}{cells}")
    # single statistics: how far apart the two distributions are, each statistic alone
    print("\n  each statistic alone (Mann-Whitney AUC): median |AUC - 0.5| x 2 (0: one"
          " distribution, 1: none overlap) and statistics with no overlap")  # fmt: skip
    pairs = [(f"rendered {k} vs real", DX[k][0], allreal) for k in DX]
    pairs += [(f"real {k} vs real {r}", RX[k][0], RX[r][0]) for k in RX for r in RX if k < r]
    pairs += [(f"rendered {k} vs real {r}", DX[k][0], RX[r][0]) for k in DX for r in RX]
    for label, P, N in pairs:
        d = 2 * np.abs(G.auc(P, N) - 0.5)
        print(f"    {label:<40}{np.nanmedian(d):6.2f}   no overlap: {int(np.sum(d >= 1.0)):>2}"
              f" of {int(np.sum(np.isfinite(d)))}")  # fmt: skip

    # the classifier
    print("\n  classifier: balanced accuracy [bootstrap 95 %] n=positive/negative images "
          "(0.5: indistinguishable, 1.0: always told apart)")  # fmt: skip
    print(f"  {'told from':<34}{'one real set held out':>36}{'group 5-fold':>36}")
    Xall = np.concatenate([v[0] for v in DX.values()])
    gall = np.concatenate([v[1] for v in DX.values()])
    rows = [("rendered (all) vs real", Xall, gall, RX)]
    rows += [(f"rendered {k} vs real", *DX[k], RX) for k in DX] if len(DX) > 1 else []
    rows += [(f"real {k} vs other real", *RX[k], {n: v for n, v in RX.items() if n != k})
             for k in RX if len(RX) > 1]  # fmt: skip
    figs = {}
    for label, X, g, neg in rows:
        lso = G.one_against(X, g, neg, "leave-set-out", a.seed)
        kf = G.one_against(X, g, neg, "kfold", a.seed)
        figs[label] = (lso, kf)
        print(f"  {label:<34}{_ba(lso):>36}{_ba(kf):>36}")
    if len(RX) < 3:
        print(f"  ({len(RX)} real sets: a real set against the others held out one per fold "
              "needs 3 or more; the group 5-fold is the like-for-like figure)")  # fmt: skip

    # keypoints and matching
    print("\n  ORB keypoints per 1e5 px (median) and match rate (good ratio-test matches /"
          " keypoints of the image with fewer; median [min, max])")  # fmt: skip
    io = G.FEATURES.index("orb_per_1e5")

    def mr(v):
        if not v:
            return "n/a"
        return f"{np.median(v):.3f} [{min(v):.3f}, {max(v):.3f}] over {len(v)} pairs"

    for k, s in real.items():
        rates = G.consecutive_match_rates(s["images"], s["masks"])
        print(f"    real {k:<22} density {meds[k][io]:7.0f}  consecutive views: {mr(rates)}")
    for k, samples in rendered.items():
        rig = G.rig_match_rates(samples)
        first = next(iter(samples[0]["cameras"]))
        seq = [s for s in samples if first in s["cameras"]]
        cons = G.consecutive_match_rates(
            [s["cameras"][first] for s in seq], [s["masks"][first] for s in seq]
        )
        print(f"    rendered {k:<18} density {meds[k][io]:7.0f}  between a sample's cameras: "
              f"{mr(rig)}; consecutive samples ({first}): {mr(cons)}")  # fmt: skip
    print(f"\n  features {t_feat:.1f} s, all {time.perf_counter() - t0:.1f} s")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=default_root())
    ap.add_argument(
        "--gap", action="store_true", help="the domain-gap figures instead (docs/realism.md)"
    )
    ap.add_argument(
        "--renders",
        action="append",
        type=Path,
        help="--gap: a rendered dataset folder (repeatable; default: the examples)",
    )
    ap.add_argument(
        "--gap-samples",
        type=int,
        default=4,
        help="--gap: samples of each example rendered (or read, with --renders: all)",
    )
    ap.add_argument(
        "--gap-cache", type=Path, default=Path(tempfile.gettempdir()) / "omnistereo-realism-gap"
    )
    ap.add_argument("--region", choices=("mirror", "frame"), default="mirror")
    ap.add_argument("--no-sift", action="store_true", help="--gap: skip SIFT (the slowest)")
    ap.add_argument("--samples", type=int, default=8)
    ap.add_argument("--spp", type=int, default=8)
    ap.add_argument("--seed", type=int, default=3, help="the rendered dataset's seed (first)")
    ap.add_argument("--seeds", type=int, default=1, help="render this many seeds from --seed")
    ap.add_argument("--save", type=Path, help="also write the rendered images' first two here")
    a = ap.parse_args()
    if a.gap:
        return gap(a)
    tally = {}  # (set, figure) -> [(own, real cameras)] over the seeds
    with tempfile.TemporaryDirectory() as d:
        for name in SETS:
            got = load_set(a.root, name)
            if got is None:
                print(f"{name}: not found under {a.root} (skipped)")
                continue
            _paths, grays, rows, cols, square = got
            real = measure(grays, rows, cols)
            rng_real = real_range(grays, real)
            cal = calibrate(grays, rows, cols, square)
            for seed in range(a.seed, a.seed + a.seeds):
                res = compare(name, grays, rows, cols, square, real, rng_real, cal,
                              a.samples, a.spp, seed, Path(d), a.save)  # fmt: skip
                for k, v in res.items():
                    tally.setdefault((name, k), []).append(v)
    if tally:
        runs = len(next(iter(tally.values())))
        own = sum(v[0] for vs in tally.values() for v in vs)
        wide = sum(v[1] for vs in tally.values() for v in vs)
        n = sum(len(vs) for vs in tally.values())
        print(f"\nover {runs} seed(s) from {a.seed}: figures within their own set's range "
              f"{own} of {n}, within the real cameras' range {wide} of {n}")  # fmt: skip
        if runs > 1:
            for (name, k), vs in tally.items():
                print(f"  {name:<10}{k:<20} own {sum(v[0] for v in vs)}/{runs}, "
                      f"real cameras {sum(v[1] for v in vs)}/{runs}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

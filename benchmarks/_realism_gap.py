"""The domain gap between rendered and real images, measured on standard image statistics.

Shared by ``benchmarks/bench_realism.py --gap`` and ``scripts/realism_montage.py``:

* :func:`load_real_sets` / :func:`load_rendered` read the images (8-bit grey: a colour render
  is converted with OpenCV's luma, as a monochrome camera would see it) of real sets (one
  folder per camera under a root) and of rendered dataset folders (every camera's primary
  image of every sample, as ``labels.json`` names it);
* :func:`features` gives each image's statistics (:data:`FEATURES`), all on the whole frame
  at its native size, vectorized (numpy / OpenCV);
* :func:`gap_classifier` trains a classifier (scikit-learn: standardized features, L2
  logistic regression, balanced class weights) to tell one class from another, scored by the
  balanced accuracy of out-of-fold predictions with a bootstrap 95 % interval;
* :func:`match_rate` is the ORB match rate between two images (Lowe's ratio test).

Keypoint densities are per 1e5 px of the frame; levels are 8-bit DN.
"""

from __future__ import annotations

import itertools
import json
import math
import re
import warnings
from pathlib import Path

import cv2
import numpy as np

#: the image suffixes a real set's folder is read for
REAL_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".pgm")

#: ORB: as many keypoints as FAST finds (the density is the figure, no cap), 8 pyramid levels
ORB_FEATURES = 200_000
#: SIFT is slow on large frames: keypoints are counted on frames scaled to at most this many px
SIFT_MAX_PX = 800 * 600
#: local contrast: the std of non-overlapping blocks of this size (px)
BLOCK = 16
#: Canny thresholds (DN) of the edge density
CANNY = (50, 150)
#: the power spectrum's slope is fitted over these spatial frequencies (cycles / px)
PS_BAND = (1.0 / 32.0, 1.0 / 4.0)

#: the scalar statistics, in order, and what each is (the ten LBP bins follow them)
SCALARS = {
    "mean_dn": "mean level (DN)",
    "std_dn": "standard deviation of the level (DN)",
    "ps_slope": "power-spectrum slope (64 px tiles, 1/32-1/4 cycles/px)",
    "grad_mean": "mean gradient magnitude (Sobel, DN/px)",
    "grad_p99": "99th percentile of the gradient magnitude (DN/px)",
    "grad_kurtosis": "kurtosis of the horizontal derivative (heavy tails: sparse edges)",
    "grad_flat": "fraction of pixels with gradient magnitude under 2 DN/px",
    "contrast16_med": "local contrast: median std of 16 px blocks (DN)",
    "contrast16_p90": "local contrast: 90th percentile std of 16 px blocks (DN)",
    "entropy_bits": "entropy of the 8-bit histogram (bits)",
    "saturated_frac": "fraction of pixels at >= 254 DN",
    "dark_frac": "fraction of pixels at <= 2 DN",
    "edge_density": "fraction of Canny (50, 150) edge pixels",
    "orb_per_1e5": "ORB (FAST) keypoints per 1e5 px",
    "sift_per_1e5": "SIFT keypoints per 1e5 px (frame scaled to <= 0.48 MP)",
    "noise_dn": "Immerkaer's noise estimate over the frame (DN)",
    "laplacian_var": "log10 variance of the Laplacian (sharpness)",
}
#: uniform LBP (8 neighbours, radius 1): codes with 0..8 bits set, then the non-uniform ones
LBP_BINS = [f"lbp_u{k}" for k in range(9)] + ["lbp_nonuniform"]
FEATURES = [*SCALARS, *LBP_BINS]


# --- reading -------------------------------------------------------------------------------


def natural_key(path: Path):
    """Sort key that orders ``img2`` before ``img10``."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", path.name)]


def to_gray(img: np.ndarray) -> np.ndarray:
    """8-bit grey of an 8/16-bit grey, BGR or BGRA image."""
    if img.dtype == np.uint16:
        img = (img / 257.0 + 0.5).astype(np.uint8)
    if img.ndim == 3:
        code = cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY
        img = cv2.cvtColor(img, code)
    return np.ascontiguousarray(img)


def read_gray(path: Path) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError(f"cannot read image {path}")
    return to_gray(img)


#: px taken off the mirror region's edges (the rim's and the dead disc's edge profiles)
MARGIN = 3


def rim_mask(rim, shape, margin: int = MARGIN) -> np.ndarray:
    """(H, W) bool: the annulus between a :class:`calibrate.rim.Rim`'s dead disc and its
    circle, ``margin`` px in from both."""
    H, W = shape
    y, x = np.mgrid[0:H, 0:W]
    r = np.hypot(x - rim.center[0], y - rim.center[1])
    return (r < rim.radius - margin) & (r > rim.dead_radius + margin)


def load_real_sets(root: Path, region: str = "mirror") -> dict[str, dict]:
    """{set name: {"paths", "images" (grey), "masks", "rim_found"}} of every sub-folder of
    ``root`` holding images (:data:`REAL_SUFFIXES`), views in natural order; {} when
    ``root`` is absent. ``region`` "mirror": each set's mask is the annulus of the rim
    :func:`calibrate.rim.find_rim` measures on the set (:func:`rim_mask`; the whole frame
    where it finds none, ``rim_found`` False); "frame": no mask."""
    out = {}
    if not Path(root).is_dir():
        return out
    for d in sorted(p for p in Path(root).iterdir() if p.is_dir()):
        paths = sorted(
            (p for p in d.iterdir() if p.suffix.lower() in REAL_SUFFIXES), key=natural_key
        )
        if not paths:
            continue
        imgs = [read_gray(p) for p in paths]
        masks, found = [None] * len(imgs), None
        if region == "mirror" and len({g.shape for g in imgs}) == 1:
            from calibrate.rim import find_rim

            rim = find_rim(imgs)
            found = bool(rim.found)
            if found:
                masks = [rim_mask(rim, imgs[0].shape)] * len(imgs)
        out[d.name] = {"paths": paths, "images": imgs, "masks": masks, "rim_found": found}
    return out


def _render_mask(d: Path, cam: str, label: dict, labels: dict, shape) -> np.ndarray:
    """The valid pixels of one rendered camera, ``MARGIN`` px in: its ``<cam>_valid.png``
    where the dataset wrote one, else the rim and body rule of
    :func:`omnistereo.dataset.sample.valid_mask` on the sample's ``rig.json``."""
    if "valid" in label and (d / label["valid"]).is_file():
        m = cv2.imread(str(d / label["valid"]), cv2.IMREAD_GRAYSCALE) > 0
    else:
        from omnistereo.dataset.sample import valid_mask
        from scenes.rig import load_rig

        entry = next(e for e in load_rig(d / "rig.json").cameras if e.name == cam)
        m = valid_mask(entry, labels.get("sensor"))
    if m.shape != shape:
        raise ValueError(f"{d}: {cam}'s valid mask is {m.shape}, its image {shape}")
    k = np.ones((2 * MARGIN + 1, 2 * MARGIN + 1), np.uint8)
    return cv2.erode(m.astype(np.uint8), k) > 0


def load_rendered(folder: Path, limit: int | None = None, region: str = "mirror") -> list[dict]:
    """A rendered dataset's samples in index order (at most ``limit``): each
    ``{"sample": name, "cameras": {camera: grey image}, "masks": {camera: bool or None}}``,
    the image each camera's label names (``labels.json``: png8 first, then png16, jpeg as
    the dataset wrote them; an EXR-only camera is skipped). ``region`` "mirror": each mask
    the camera's valid pixels (:func:`_render_mask`); "frame": None."""
    samples = sorted(p for p in (Path(folder) / "samples").glob("*") if p.is_dir())
    out = []
    for d in samples[:limit]:
        lab = d / "labels.json"
        if not lab.is_file():
            continue
        labels = json.loads(lab.read_text())
        imgs, masks = {}, {}
        for name, c in labels["cameras"].items():
            p = d / c["image"]
            if p.suffix == ".exr":  # a float image: not 8-bit DN, skipped
                continue
            imgs[name] = read_gray(p)
            masks[name] = (
                _render_mask(d, name, c, labels, imgs[name].shape) if region == "mirror" else None
            )
        if imgs:
            out.append({"sample": d.name, "cameras": imgs, "masks": masks})
    return out


# --- statistics ----------------------------------------------------------------------------


#: the power spectrum is averaged over TILE x TILE tiles inside the region (Welch's method)
TILE = 64


def tiles(g: np.ndarray, mask: np.ndarray | None, size: int) -> np.ndarray:
    """(n, size, size) float64 non-overlapping tiles of ``g`` lying wholly inside ``mask``."""
    H, W = (s - s % size for s in g.shape)
    t = g[:H, :W].astype(np.float64).reshape(H // size, size, W // size, size).swapaxes(1, 2)
    t = t.reshape(-1, size, size)
    if mask is None:
        return t
    m = mask[:H, :W].reshape(H // size, size, W // size, size).swapaxes(1, 2)
    return t[m.reshape(-1, size * size).all(axis=1)]


def power_spectrum_slope(g: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Slope of log radially averaged power against log spatial frequency over
    :data:`PS_BAND` (natural images: about -2), averaged over the mean-removed,
    Hann-windowed :data:`TILE` px tiles inside ``mask`` (NaN where none lies inside)."""
    t = tiles(g, mask, TILE)
    if not len(t):
        return float("nan")
    t = t - t.mean(axis=(1, 2), keepdims=True)
    w = np.outer(np.hanning(TILE), np.hanning(TILE))
    p = (np.abs(np.fft.rfft2(t * w)) ** 2).mean(axis=0)
    f = np.hypot(np.fft.fftfreq(TILE)[:, None], np.fft.rfftfreq(TILE)[None, :])
    edges = np.geomspace(PS_BAND[0], PS_BAND[1], 9)
    b = np.digitize(f.ravel(), edges) - 1
    ok = (b >= 0) & (b < len(edges) - 1)
    n = np.bincount(b[ok], minlength=len(edges) - 1)
    s = np.bincount(b[ok], weights=p.ravel()[ok], minlength=len(edges) - 1)
    keep = (n > 0) & (s > 0)
    if keep.sum() < 3:
        return float("nan")
    mid = np.sqrt(edges[1:] * edges[:-1])[keep]
    return float(np.polyfit(np.log(mid), np.log(s[keep] / n[keep]), 1)[0])


def block_std(g: np.ndarray, mask: np.ndarray | None = None, block: int = BLOCK) -> np.ndarray:
    """Std (DN) of each non-overlapping ``block`` x ``block`` block wholly inside ``mask``."""
    return tiles(g, mask, block).std(axis=(1, 2))


def _uniform_table() -> np.ndarray:
    """256 -> uniform-LBP bin: the count of set bits of a code with <= 2 0/1 transitions
    around the circle, 9 for the others."""
    codes = np.arange(256)
    bits = (codes[:, None] >> np.arange(8)) & 1
    trans = np.sum(bits != np.roll(bits, 1, axis=1), axis=1)
    return np.where(trans <= 2, bits.sum(axis=1), 9)


_UNIFORM = _uniform_table()


def lbp_histogram(g: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """(10,) uniform LBP histogram (8 neighbours at radius 1, ``neighbour >= centre``) over
    the interior pixels inside ``mask``, summing to 1."""
    c = g[1:-1, 1:-1].astype(np.int16)
    H, W = g.shape
    code = np.zeros(c.shape, dtype=np.uint8)
    offs = ((-1, -1), (-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1))
    for k, (dy, dx) in enumerate(offs):
        nb = g[1 + dy : H - 1 + dy, 1 + dx : W - 1 + dx].astype(np.int16)
        code |= (nb >= c).astype(np.uint8) << k
    code = code if mask is None else code[mask[1:-1, 1:-1]]
    h = np.bincount(_UNIFORM[code.ravel()], minlength=10).astype(np.float64)
    return h / max(h.sum(), 1.0)


#: Immerkaer's 3 x 3 Laplacian difference and its scale to sigma
_IMMERKAER = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], dtype=np.float64)
_IMMERKAER_C = math.sqrt(math.pi / 2) / 6.0

_orb = None
_sift = None


def orb_keypoints(g: np.ndarray, mask: np.ndarray | None = None):
    """ORB keypoints and descriptors of a grey frame inside ``mask`` (:data:`ORB_FEATURES`)."""
    global _orb
    if _orb is None:
        _orb = cv2.ORB_create(nfeatures=ORB_FEATURES)
    m = None if mask is None else mask.astype(np.uint8) * 255
    return _orb.detectAndCompute(g, m)


def sift_density(g: np.ndarray, mask: np.ndarray | None = None) -> float:
    """SIFT keypoints per 1e5 px of ``mask``, on the frame scaled to at most
    :data:`SIFT_MAX_PX`."""
    global _sift
    if _sift is None:
        _sift = cv2.SIFT_create()
    m = np.ones(g.shape, bool) if mask is None else mask
    s = min(1.0, math.sqrt(SIFT_MAX_PX / g.size))
    if s < 1.0:
        g = cv2.resize(g, None, fx=s, fy=s, interpolation=cv2.INTER_AREA)
        m = cv2.resize(m.astype(np.uint8), g.shape[::-1], interpolation=cv2.INTER_NEAREST) > 0
    kp = _sift.detect(g, m.astype(np.uint8) * 255)
    return 1e5 * len(kp) / max(int(m.sum()), 1)


def features(g: np.ndarray, mask: np.ndarray | None = None, sift: bool = True) -> np.ndarray:
    """(len(FEATURES),) statistics of one 8-bit grey frame over ``mask`` (bool, the frame's
    shape; None: the whole frame). Filters run on the whole frame and are read inside the
    mask (erode it by a few px to keep its own edge out). SIFT is NaN when ``sift`` is
    False."""
    m = np.ones(g.shape, bool) if mask is None else np.asarray(mask, bool)
    if not m.any():
        raise ValueError("features: the mask selects no pixel")
    x = g.astype(np.float64)
    gx = cv2.Sobel(x, cv2.CV_64F, 1, 0, ksize=3) / 8.0  # DN per px
    gy = cv2.Sobel(x, cv2.CV_64F, 0, 1, ksize=3) / 8.0
    mag = np.hypot(gx, gy)[m]
    d = gx[m]
    kurt = float(np.mean((d - d.mean()) ** 4) / max(d.var() ** 2, 1e-12))
    bs = block_std(g, mask)
    v = g[m]
    hist = np.bincount(v, minlength=256) / v.size
    nz = hist[hist > 0]
    kp, _ = orb_keypoints(g, mask)
    res = cv2.filter2D(x, -1, _IMMERKAER, borderType=cv2.BORDER_REPLICATE)[m]
    lap = cv2.Laplacian(x, cv2.CV_64F)[m]
    vals = [
        v.mean(),
        v.std(),
        power_spectrum_slope(g, mask),
        mag.mean(),
        np.percentile(mag, 99),
        kurt,
        np.mean(mag < 2.0),
        np.median(bs) if len(bs) else np.nan,
        np.percentile(bs, 90) if len(bs) else np.nan,
        float(-np.sum(nz * np.log2(nz))),
        np.mean(v >= 254),
        np.mean(v <= 2),
        np.mean(cv2.Canny(g, *CANNY)[m] > 0),
        1e5 * len(kp) / v.size,
        sift_density(g, mask) if sift else np.nan,
        _IMMERKAER_C * np.mean(np.abs(res)),
        math.log10(max(lap.var(), 1e-12)),
    ]
    return np.concatenate([np.asarray(vals, dtype=np.float64), lbp_histogram(g, mask)])


def feature_matrix(images, masks=None, sift: bool = True) -> np.ndarray:
    """(n, len(FEATURES)) of :func:`features` per image (``masks``: one per image, or None)."""
    masks = [None] * len(images) if masks is None else masks
    rows = [features(g, m, sift) for g, m in zip(images, masks, strict=True)]
    return np.stack(rows) if rows else np.zeros((0, len(FEATURES)))


# --- matching ------------------------------------------------------------------------------

#: Lowe's ratio for a good ORB match
RATIO = 0.8


def match_rate(a, b, mask_a=None, mask_b=None) -> tuple[float, int, int]:
    """(good matches / keypoints of the image with fewer, keypoints of a, of b): ORB
    keypoints matched brute force (Hamming, 2 nearest) and kept by Lowe's :data:`RATIO`
    test; nothing geometric (two omni views are not related by one homography)."""
    ka, da = orb_keypoints(a, mask_a)
    kb, db = orb_keypoints(b, mask_b)
    if da is None or db is None or len(ka) < 2 or len(kb) < 2:
        return 0.0, len(ka), len(kb)
    m = cv2.BFMatcher(cv2.NORM_HAMMING).knnMatch(da, db, k=2)
    good = sum(1 for p in m if len(p) == 2 and p[0].distance < RATIO * p[1].distance)
    return good / min(len(ka), len(kb)), len(ka), len(kb)


# --- the classifier ------------------------------------------------------------------------

#: bootstrap resamples of the balanced accuracy's interval
BOOT = 2000


def balanced_accuracy(y: np.ndarray, pred: np.ndarray) -> float:
    """Mean of the two classes' recalls (0.5: chance, whatever the class sizes)."""
    return float(0.5 * (np.mean(pred[y == 1] == 1) + np.mean(pred[y == 0] == 0)))


def bootstrap_interval(y, pred, groups, seed: int = 0, n: int = BOOT) -> tuple[float, float]:
    """95 % percentile interval of the balanced accuracy over ``n`` resamples of the groups
    (images, or samples whose cameras share a scene) with replacement within each class,
    vectorized."""
    y, pred, groups = np.asarray(y), np.asarray(pred), np.asarray(groups)
    rng = np.random.default_rng(seed)
    recalls = []
    for c in (0, 1):
        g = np.unique(groups[y == c])
        hit = np.array([np.sum(pred[(groups == k) & (y == c)] == c) for k in g], dtype=float)
        cnt = np.array([np.sum((groups == k) & (y == c)) for k in g], dtype=float)
        idx = rng.integers(0, len(g), size=(n, len(g)))
        recalls.append(hit[idx].sum(axis=1) / cnt[idx].sum(axis=1))
    ba = 0.5 * (recalls[0] + recalls[1])
    return float(np.percentile(ba, 2.5)), float(np.percentile(ba, 97.5))


def _model():
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    return make_pipeline(
        StandardScaler(), LogisticRegression(C=1.0, class_weight="balanced", max_iter=2000)
    )


def _clean(X: np.ndarray) -> np.ndarray:
    """Features with every NaN column dropped and the other NaNs set to the column median."""
    X = np.asarray(X, dtype=np.float64)
    keep = ~np.all(np.isnan(X), axis=0)
    X = X[:, keep]
    med = np.nanmedian(X, axis=0)
    return np.where(np.isnan(X), med[None, :], X)


def gap_classifier(X, y, groups, folds, seed: int = 0) -> dict:
    """Balanced accuracy of telling class 1 from class 0, out of fold.

    ``folds``: a list of test-group sets (each fold trains on every other group), or an int
    k for a stratified group k-fold (scikit-learn's ``StratifiedGroupKFold``, shuffled by
    ``seed``). Returns {"ba", "ci" (bootstrap over groups), "n" (per class), "folds"}."""
    from sklearn.model_selection import StratifiedGroupKFold

    X, y, groups = _clean(X), np.asarray(y), np.asarray(groups)
    pred = np.full(len(y), -1)
    if isinstance(folds, int):
        k = min(folds, *(len(np.unique(groups[y == c])) for c in (0, 1)))
        if k < 2:
            raise ValueError("a k-fold needs two groups (images or samples) of each class")
        split = StratifiedGroupKFold(k, shuffle=True, random_state=seed).split(X, y, groups)
        tests = [te for _tr, te in split]
    else:
        tests = [np.flatnonzero(np.isin(groups, list(f))) for f in folds]
    for te in tests:
        tr = np.setdiff1d(np.arange(len(y)), te)
        if len(np.unique(y[tr])) < 2:
            raise ValueError("a fold's training data holds one class only")
        pred[te] = _model().fit(X[tr], y[tr]).predict(X[te])
    done = pred >= 0
    y, pred, groups = y[done], pred[done], groups[done]
    return {
        "ba": balanced_accuracy(y, pred),
        "ci": bootstrap_interval(y, pred, groups, seed),
        "n": (int(np.sum(y == 0)), int(np.sum(y == 1))),
        "folds": len(tests),
    }


# --- the figures ---------------------------------------------------------------------------


def split_round_robin(items, k: int) -> list[list]:
    """``items`` dealt into ``k`` groups in turn (sample 0 to group 0, 1 to 1, ...)."""
    return [list(items[i::k]) for i in range(k)]


def one_against(X_pos, g_pos, sets_neg: dict, folds: str, seed: int = 0) -> dict | None:
    """Balanced accuracy of a classifier telling the positive images (``X_pos``, their
    groups ``g_pos``) from the sets ``sets_neg`` ({name: (X, groups)}), out of fold.

    ``folds`` "leave-set-out": one negative set held out per fold, with a round-robin share
    of the positive groups (each fold trains on the other negative sets: needs >= 2 of
    them; None otherwise); "kfold": a stratified group 5-fold over all of them (None where
    a class holds under two groups)."""
    Xn = np.concatenate([v[0] for v in sets_neg.values()])
    gn = np.concatenate([v[1] for v in sets_neg.values()])
    X = np.concatenate([X_pos, Xn])
    y = np.concatenate([np.ones(len(X_pos), int), np.zeros(len(Xn), int)])
    groups = np.concatenate([g_pos, gn])
    if folds == "kfold":
        if min(len(set(g_pos)), len(set(gn))) < 2:
            return None
        return gap_classifier(X, y, groups, 5, seed)
    if len(sets_neg) < 2:
        return None
    share = split_round_robin(list(dict.fromkeys(g_pos)), len(sets_neg))
    fold_groups = [set(v[1]) | set(s) for v, s in zip(sets_neg.values(), share, strict=True)]
    return gap_classifier(X, y, groups, fold_groups, seed)


def in_range_count(med: np.ndarray, X_ref: np.ndarray) -> np.ndarray:
    """Per feature: whether ``med`` lies within min..max of the reference images ``X_ref``
    (NaN features: False)."""
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # an all-NaN column (no SIFT)
        lo, hi = np.nanmin(X_ref, axis=0), np.nanmax(X_ref, axis=0)
    return (med >= lo) & (med <= hi)


def consecutive_match_rates(images, masks) -> list[float]:
    """ORB match rate (:func:`match_rate`) between each view and the next."""
    return [
        match_rate(images[i], images[i + 1], masks[i], masks[i + 1])[0]
        for i in range(len(images) - 1)
    ]


def rig_match_rates(samples) -> list[float]:
    """ORB match rate between consecutive cameras of each rendered sample (cam0-cam1,
    cam1-cam2, ...)."""
    out = []
    for s in samples:
        names = list(s["cameras"])
        for a, b in itertools.pairwise(names):
            out.append(
                match_rate(s["cameras"][a], s["cameras"][b], s["masks"][a], s["masks"][b])[0]
            )
    return out


def auc(pos: np.ndarray, neg: np.ndarray) -> np.ndarray:
    """Per feature: the Mann-Whitney AUC of ``pos`` against ``neg`` (rows images; ties
    count a half; NaN where a side holds no finite value): the chance a positive image's
    value exceeds a negative's. 0.5: one distribution, 0 or 1: no overlap at all."""
    out = np.full(pos.shape[1], np.nan)
    for j in range(pos.shape[1]):
        a, b = pos[:, j], neg[:, j]
        a, b = a[np.isfinite(a)], b[np.isfinite(b)]
        if len(a) and len(b):
            d = a[:, None] - b[None, :]
            out[j] = np.mean(d > 0) + 0.5 * np.mean(d == 0)
    return out

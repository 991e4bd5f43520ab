"""The mirror's rim and the camera body's dead disc, found in catadioptric images.

A catadioptric image is the mirror's disc inside a rectangular frame: outside the rim the
frame shows the (dark) housing, in the middle the mirror reflects the camera body. The rim
is the same circle in every image of a set, so it is found on the set's mean image, where
the boards average out:

1. Otsu's threshold of the blurred mean image; the largest bright region's outer contour,
   without the points where the image border clips it, gives a first circle (algebraic
   least squares);
2. along 360 radial lines the strongest drop of the smoothed profile near that circle gives
   an edge point each; a second least-squares circle through them, with points more than
   3 MADs away dropped, is the rim;
3. the dead disc: the radial profile's first rise above half-way between its dark centre
   and the mirror's median brightness (0 when the centre is not dark).

This is an initial value (to a pixel or so): the calibration fits the principal point
itself. ``--center X,Y --radius R`` override it when a frame defeats it.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from scenes.errors import InputError


@dataclass(frozen=True)
class Rim:
    center: tuple[float, float]  # pixels
    radius: float  # pixels
    dead_radius: float = 0.0  # pixels; 0 = no dark centre found
    found: bool = True  # False: no rim in the images, the frame's inscribed circle assumed

    def to_dict(self) -> dict:
        return {
            "center": [float(self.center[0]), float(self.center[1])],
            "radius": float(self.radius),
            "dead_radius": float(self.dead_radius),
        }


def fit_circle(pts):
    """Algebraic (Kasa) least-squares circle through points (n, 2): (cx, cy, r)."""
    p = np.asarray(pts, dtype=float)
    A = np.stack([2 * p[:, 0], 2 * p[:, 1], np.ones(len(p))], -1)
    b = np.sum(p**2, axis=1)
    (cx, cy, c), *_ = np.linalg.lstsq(A, b, rcond=None)
    return float(cx), float(cy), float(np.sqrt(max(c + cx * cx + cy * cy, 0.0)))


def _radial_samples(img, cx, cy, radii, n_ang=360):
    t = np.linspace(0, 2 * np.pi, n_ang, endpoint=False)
    mu = (cx + radii[None, :] * np.cos(t)[:, None]).astype(np.float32)
    mv = (cy + radii[None, :] * np.sin(t)[:, None]).astype(np.float32)
    vals = cv2.remap(img, mu, mv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=-1)
    inside = (mu >= 0) & (mu <= img.shape[1] - 1) & (mv >= 0) & (mv <= img.shape[0] - 1)
    return t, vals, inside


def find_rim(grays, center=None, radius=None) -> Rim:
    """The mirror circle (and dead disc) of a set of images of one camera.

    Parameters
    ----------
    grays : list of (H, W) uint8 images, all one size
    center : optional (2,) pixels, radius : optional pixels -- overrides, taken as given
        (the dead disc is still measured inside the circle they give)

    Returns a :class:`Rim`; ``found`` False when no rim could be measured (the frame's
    inscribed circle, or the overrides, stand in).
    """
    m = np.mean([np.asarray(g, dtype=np.float32) for g in grays], axis=0).astype(np.float32)
    H, W = m.shape
    sm = cv2.GaussianBlur(m, (0, 0), 2.0)
    cx, cy, r = (W - 1) / 2.0, (H - 1) / 2.0, min(W, H) / 2.0
    found = center is not None and radius is not None
    if not found:
        best = _measure(sm, center, radius, soft=cv2.GaussianBlur(m, (0, 0), SOFT_SIGMA))
        if best is not None:
            cx, cy, r = best
            found = True
    if center is not None:
        cx, cy = float(center[0]), float(center[1])
    if radius is not None:
        r = float(radius)
    dead = _dead_radius(sm, cx, cy, r) if found else 0.0
    return Rim((float(cx), float(cy)), float(r), dead, found)


#: the second, coarser smoothing the rim is also refined on (px): a soft rim (MiniOmni's glass
#: tube, a 25 px ramp) shows its edge there, the boards' reflections inside blur away
SOFT_SIGMA = 6.0


def _measure(sm, center=None, radius=None, soft=None):
    """The best-supported circle among the coarse candidates (Hough on the mean image, the
    largest bright region), each refined on radial edges of either polarity (a dark or a
    bright housing) on the mean image smoothed twice (``sm``, and ``soft`` for soft rims);
    None when none reaches :data:`MIN_SUPPORT`."""
    cands = _hough(sm)
    try:
        cands.append(_coarse(sm))
    except InputError:
        pass
    if center is not None or radius is not None:  # one override: the other is measured
        H, W = sm.shape
        c0 = center if center is not None else ((W - 1) / 2.0, (H - 1) / 2.0)
        cands = [(c0, radius if radius is not None else r) for _, r in cands] or [
            (c0, min(W, H) / 2.0)
        ]
    for img in (sm,) if soft is None else (sm, soft):  # the coarser only where needed
        best = None
        for (x, y), r0 in cands:
            for sign in (1.0, -1.0):
                cx, cy, r, support = _refine(img, x, y, r0, sign=sign)
                if best is None or support > best[3]:
                    best = (cx, cy, r, support)
        if best is not None and best[3] >= MIN_SUPPORT:
            return best[:3]
    return None


def _hough(sm, n=4):
    """Up to ``n`` circle candidates ((cx, cy), r) from OpenCV's Hough transform of the mean
    image (downsampled to about 320 px)."""
    H, W = sm.shape
    s = max(1, round(max(H, W) / 320))
    small = cv2.resize(sm, (W // s, H // s), interpolation=cv2.INTER_AREA)
    # smoothed at the small scale: few edge pixels, a quick accumulation
    u8 = np.clip(cv2.GaussianBlur(small, (0, 0), 1.5), 0, 255).astype(np.uint8)
    c = cv2.HoughCircles(
        u8,
        cv2.HOUGH_GRADIENT,
        1,
        minDist=5,
        param1=60,
        param2=20,
        minRadius=int(0.25 * min(H, W) / s),
        maxRadius=int(0.75 * max(H, W) / s),
    )
    if c is None:
        return []
    return [((float(x) * s, float(y) * s), float(r) * s) for x, y, r in c[0][:n]]


def _coarse(sm):
    H, W = sm.shape
    u8 = np.clip(sm, 0, 255).astype(np.uint8)
    _, bw = cv2.threshold(u8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    bw = cv2.morphologyEx(bw, cv2.MORPH_CLOSE, np.ones((9, 9), np.uint8))
    contours, _ = cv2.findContours(bw, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        raise InputError("no mirror disc found in the images: give --center X,Y and --radius R")
    c = max(contours, key=cv2.contourArea).reshape(-1, 2).astype(float)
    away = (c[:, 0] > 2) & (c[:, 0] < W - 3) & (c[:, 1] > 2) & (c[:, 1] < H - 3)
    if away.sum() < 20 or cv2.contourArea(c.astype(np.float32)) < 0.05 * H * W:
        raise InputError("no mirror disc found in the images: give --center X,Y and --radius R")
    cx, cy, r = fit_circle(c[away])
    return (cx, cy), r


#: the rim counts as found when this fraction of the radial lines that cross it inside the
#: frame shows its edge within 1.5 px (boards seen in the mirror break some lines)
MIN_SUPPORT = 0.4


def _refine(sm, cx, cy, r, iters=3, sign=1.0):
    """Edge points along radial lines near the circle, refitted; returns (cx, cy, r, support).
    ``sign`` 1: bright mirror inside a dark housing; -1: a bright housing round the mirror."""
    support = 0.0
    for _ in range(iters):
        radii = np.linspace(0.85 * r, 1.15 * r, 121)
        t, vals, inside = _radial_samples(sm, cx, cy, radii)
        # the drop across +-1 % of the radius: sharp rims and soft (a glass tube's) alike
        w = 4
        drop = sign * (vals[:, : -2 * w] - vals[:, 2 * w :])
        ok_line = inside[:, : -2 * w] & inside[:, 2 * w :]
        drop[~ok_line] = -np.inf
        drop[~inside[:, len(radii) // 2]] = -np.inf  # the circle beyond the frame: no edge
        k = np.argmax(drop, axis=1)
        best = drop[np.arange(len(t)), k]
        good = np.isfinite(best) & (best > 5.0)
        if good.sum() < 30:
            return cx, cy, r, 0.0
        rr = radii[k + w]
        pts = np.stack([cx + rr * np.cos(t), cy + rr * np.sin(t)], -1)[good]
        ncx, ncy, nr = fit_circle(pts)
        d = np.abs(np.hypot(pts[:, 0] - ncx, pts[:, 1] - ncy) - nr)
        mad = np.median(d) + 1e-6
        keep = d < 3.0 * 1.4826 * mad + 0.5
        cx, cy, r = fit_circle(pts[keep])
        # support over the lines whose circle point lies inside the frame
        _, _, on = _radial_samples(sm, cx, cy, np.array([r]))
        d = np.abs(np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) - r)
        support = float(np.sum(d < max(1.5, 0.006 * r))) / max(1, int(on.sum()))
        if not (np.isfinite(r) and r > 0.1 * min(sm.shape)):
            return cx, cy, r, 0.0
    return cx, cy, r, support


def _dead_radius(sm, cx, cy, r):
    """The camera body's disc: the radial profile's darkest point inside half the rim, then
    its steepest rise beyond it, the edge where the profile crosses half-way from that dark
    level to the level the rise reaches (0 when the centre is not dark: no body seen). The
    innermost samples are not the dark level: on real cameras they are often the lens's
    bright reflection."""
    radii = np.linspace(0.0, 0.6 * r, 241)
    _, vals, inside = _radial_samples(sm, cx, cy, radii)
    vals = np.where(inside, vals, np.nan)
    with np.errstate(all="ignore"):
        prof = np.nanmedian(vals, axis=0)
    ring = np.nanmedian(_radial_samples(sm, cx, cy, np.linspace(0.6 * r, 0.9 * r, 30))[1])
    if not np.all(np.isfinite(prof)) or not np.isfinite(ring):
        return 0.0
    k0 = int(np.argmin(prof[: len(radii) * 5 // 6]))  # within 0.5 r
    dark = float(prof[k0])
    if dark > 0.6 * ring:
        return 0.0
    rise = np.diff(prof[k0:])
    k1 = k0 + int(np.argmax(rise))  # steepest rise
    top = float(np.max(prof[k1 : k1 + 1 + len(radii) // 12]))  # the level it reaches
    half = 0.5 * (dark + top)
    above = k0 + np.nonzero(prof[k0:] > half)[0]
    if not len(above):
        return 0.0
    k = int(above[0])  # interpolate the crossing between samples k - 1 and k
    a, b = prof[k - 1], prof[k]
    return float(radii[k - 1] + (half - a) / max(b - a, 1e-9) * (radii[k] - radii[k - 1]))

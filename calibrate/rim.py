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
    center : optional (2,) pixels, radius : optional pixels — taken as given when set

    Raises
    ------
    InputError when no bright disc is found (give ``--center`` and ``--radius``)
    """
    m = np.mean([np.asarray(g, dtype=np.float32) for g in grays], axis=0).astype(np.float32)
    H, W = m.shape
    sm = cv2.GaussianBlur(m, (0, 0), 2.0)
    found = True
    if center is None or radius is None:
        try:
            c0, r0 = _coarse(sm)
            c0 = c0 if center is None else center
            r0 = r0 if radius is None else radius
            cx, cy, r, support = _refine(sm, c0[0], c0[1], r0)
        except InputError:
            support = 0.0
        if support < MIN_SUPPORT:
            # no rim to see (a dark scene around the boards, as our own renders): the
            # designed camera's convention, the frame's inscribed circle
            found = False
            cx, cy, r = (W - 1) / 2.0, (H - 1) / 2.0, min(W, H) / 2.0
        if center is not None:
            cx, cy = center
        if radius is not None:
            r = float(radius)
    else:
        cx, cy, r = float(center[0]), float(center[1]), float(radius)
    dead = _dead_radius(sm, cx, cy, r) if found else 0.0
    return Rim((float(cx), float(cy)), float(r), dead, found)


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


#: the rim counts as found when this fraction of radial lines shows its edge within 1.5 px
MIN_SUPPORT = 0.6


def _refine(sm, cx, cy, r, iters=2):
    """Edge points along radial lines near the circle, refitted; returns (cx, cy, r, support)."""
    support = 0.0
    for _ in range(iters):
        radii = np.linspace(0.85 * r, 1.15 * r, 121)
        t, vals, inside = _radial_samples(sm, cx, cy, radii)
        drop = vals[:, :-2] - vals[:, 2:]  # bright inside -> dark outside
        ok_line = inside[:, :-2] & inside[:, 2:]
        drop[~ok_line] = -np.inf
        k = np.argmax(drop, axis=1)
        good = np.isfinite(drop[np.arange(len(t)), k]) & (drop[np.arange(len(t)), k] > 5.0)
        if good.sum() < 30:
            break
        rr = radii[k + 1]
        pts = np.stack([cx + rr * np.cos(t), cy + rr * np.sin(t)], -1)[good]
        ncx, ncy, nr = fit_circle(pts)
        d = np.abs(np.hypot(pts[:, 0] - ncx, pts[:, 1] - ncy) - nr)
        mad = np.median(d) + 1e-6
        keep = d < 3.0 * 1.4826 * mad + 0.5
        cx, cy, r = fit_circle(pts[keep])
        d = np.abs(np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) - r)
        support = float(np.sum(d < 1.5)) / len(t)
    return cx, cy, r, support


def _dead_radius(sm, cx, cy, r):
    radii = np.linspace(0.0, 0.6 * r, 241)
    _, vals, inside = _radial_samples(sm, cx, cy, radii)
    vals = np.where(inside, vals, np.nan)
    prof = np.nanmedian(vals, axis=0)
    ring = np.nanmedian(_radial_samples(sm, cx, cy, np.linspace(0.6 * r, 0.9 * r, 30))[1])
    dark = float(np.nanmedian(prof[:5]))
    if not np.isfinite(dark) or dark > 0.6 * ring:
        return 0.0
    half = 0.5 * (dark + ring)
    above = np.nonzero(prof > half)[0]
    return float(radii[above[0]]) if len(above) else 0.0

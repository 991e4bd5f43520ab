r"""Back-projection and triangulation of matched omni-image points.

Rays come from :meth:`scenes.camera.OmniCamera.unproject` (the one camera model); the
mid-point itself is :func:`scenes.triangulation.midpoint` (Hartley & Sturm). Also the
inverse-depth weighted mid-point of Lee & Civera (2019): with the closest points
``X_i = O_i + t_i d_i`` on the two rays,

.. math:: P = \frac{t_2 X_1 + t_1 X_2}{t_1 + t_2}

which leans toward the nearer camera, whose angular error moves its point less. Both are
vectorized; more than two views use the least-squares mid-point. Near-parallel rays and
points behind a camera are flagged (``ok`` False, NaN), never returned as a far-away guess.
"""

from __future__ import annotations

import numpy as np

from scenes.rig import CameraEntry
from scenes.triangulation import MIN_SIN, midpoint, midpoint_many

METHODS = ("midpoint", "weighted")


def backproject(entry: CameraEntry, uv):
    """World rays of image points: origins (3,), unit directions (n, 3), ok (n,)."""
    return entry.rays(np.asarray(uv, dtype=float))


def triangulate_pair(O1, d1, O2, d2, method: str = "midpoint", min_sin: float = MIN_SIN):
    """Triangulate matched rays of two cameras.

    Returns
    -------
    P : (n, 3) metres (NaN where not ok)
    ok : (n,) bool
    """
    if method not in METHODS:
        raise ValueError(f"unknown triangulation {method!r} ({', '.join(METHODS)})")
    P, ok, _ = midpoint(O1, d1, O2, d2, min_sin)
    if method == "weighted" and ok.any():
        O1, d1, O2, d2 = (
            np.broadcast_to(np.asarray(x, dtype=float), P.shape) for x in (O1, d1, O2, d2)
        )
        u1 = d1 / np.linalg.norm(d1, axis=-1, keepdims=True)
        u2 = d2 / np.linalg.norm(d2, axis=-1, keepdims=True)
        # closest points of the two lines (t along unit directions)
        w = O1 - O2
        b = np.einsum("...k,...k->...", u1, u2)
        p, q = np.einsum("...k,...k->...", u1, w), np.einsum("...k,...k->...", u2, w)
        with np.errstate(invalid="ignore", divide="ignore"):
            den = 1.0 - b * b
            t1 = (b * q - p) / den
            t2 = (q - b * p) / den
            X1 = O1 + t1[..., None] * u1
            X2 = O2 + t2[..., None] * u2
            P = (t2[..., None] * X1 + t1[..., None] * X2) / (t1 + t2)[..., None]
        P = np.where(ok[..., None], P, np.nan)
    return P, ok


def triangulate_views(origins, dirs, mask=None):
    """N >= 2 views: least-squares mid-point, flagged where ill-conditioned or behind a camera.

    origins (N, 3) or (N, n, 3), dirs (N, n, 3), mask (N, n) bool (the rays taking part;
    None: all) -> P (n, 3), ok (n,)
    """
    O = np.asarray(origins, dtype=float)
    D = np.asarray(dirs, dtype=float)
    Ob = np.broadcast_to(O[:, None, :] if O.ndim == 2 else O, D.shape)
    P, ok = midpoint_many(Ob, D, mask)
    with np.errstate(invalid="ignore"):
        front = np.einsum("nmk,nmk->nm", P[None] - Ob, D) > 0
        ahead = (front | (False if mask is None else ~np.asarray(mask, bool))).all(axis=0)
    ok &= ahead
    return np.where(ok[:, None], P, np.nan), ok

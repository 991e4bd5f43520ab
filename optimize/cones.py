r"""Smallest viewing cone with a given apex containing a point set (Sec. VI.B), exact.

A cone with apex ``O`` contains a set iff it contains its convex hull (cones are convex), so
only hull vertices matter. On the unit sphere of directions from ``O`` the problem is the
smallest enclosing spherical cap, fixed by two points (a diameter) or three (a circumcircle).
Solved for many apexes at once by an active-set iteration: the cap of at most four points
is found by checking all their pairs and triples; the most violated point is swapped in with
the cap's support until nothing is outside. The cap radius grows at every swap, so it ends.
"""

from __future__ import annotations

import itertools

import numpy as np

_TOL = 1e-12


def _caps_of_subsets(U):
    """Smallest cap of each row's (s <= 4) directions by brute force over pairs/triples.

    U : (k, s, 3) unit. Returns axis (k, 3), cos_half (k,), support (k, 3) indices into s
    (-1 padded).
    """
    k, s, _ = U.shape
    axes, coss, sups = [], [], []
    for a, b in itertools.combinations(range(s), 2):
        ax = U[:, a] + U[:, b]
        n = np.linalg.norm(ax, axis=1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            ax = ax / n
        axes.append(ax)
        coss.append(np.einsum("kj,kj->k", ax, U[:, a]))
        sups.append((a, b, -1))
    for a, b, c in itertools.combinations(range(s), 3):
        ax = np.cross(U[:, b] - U[:, a], U[:, c] - U[:, a])
        n = np.linalg.norm(ax, axis=1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            ax = ax / n
        sign = np.sign(np.einsum("kj,kj->k", ax, U[:, a]))
        ax = ax * np.where(sign == 0, 1.0, sign)[:, None]
        axes.append(ax)
        coss.append(np.einsum("kj,kj->k", ax, U[:, a]))
        sups.append((a, b, c))
    A = np.stack(axes, 1)  # (k, m, 3)
    C = np.stack(coss, 1)  # (k, m)
    inside = np.einsum("kmj,ksj->kms", A, U) >= C[..., None] - 1e-9
    valid = np.isfinite(C) & inside.all(axis=2) & (C > -1 + 1e-12)
    score = np.where(valid, C, -np.inf)  # larger cos = smaller cap
    best = np.argmax(score, axis=1)
    rows = np.arange(k)
    sup = np.array(sups)[best]
    return A[rows, best], np.where(np.isfinite(score[rows, best]), C[rows, best], np.nan), sup


def smallest_cones(apex, points, max_iter: int = 100):
    """Axis and half-angle of the smallest cone at each apex containing all points.

    Parameters
    ----------
    apex : (k, 3) float, metres
    points : (h, 3) float, metres (hull vertices suffice)

    Returns
    -------
    axis : (k, 3) unit
    half_angle : (k,) radians; NaN where no cone under 180 deg exists (apex in the hull)
    """
    apex = np.atleast_2d(np.asarray(apex, dtype=float))
    P = np.asarray(points, dtype=float)
    V = P[None, :, :] - apex[:, None, :]
    r = np.linalg.norm(V, axis=2)
    with np.errstate(invalid="ignore", divide="ignore"):
        U = V / r[..., None]
    k, h, _ = U.shape
    bad = (r <= 0).any(axis=1)
    U = np.where(bad[:, None, None], np.array([0.0, 0.0, 1.0]), U)
    if h == 1:
        return U[:, 0], np.where(bad, np.nan, 0.0)
    # initial active set: point 0, the one farthest from it, and two more spread out
    rows = np.arange(k)
    i0 = np.zeros(k, int)
    i1 = np.argmin(np.einsum("khj,kj->kh", U, U[rows, i0]), axis=1)
    mid = U[rows, i0] + U[rows, i1]
    i2 = np.argmin(np.einsum("khj,kj->kh", U, mid), axis=1)
    S = np.stack([i0, i1, i2, i2], 1)
    axis = np.zeros((k, 3))
    cosh = np.full(k, np.nan)
    todo = np.ones(k, bool)
    for _ in range(max_iter):
        idx = np.nonzero(todo)[0]
        if len(idx) == 0:
            break
        Us = U[idx[:, None], S[idx]]
        ax, c, sup = _caps_of_subsets(Us)
        axis[idx], cosh[idx] = ax, c
        dots = np.einsum("khj,kj->kh", U[idx], ax)
        worst = np.argmin(dots, axis=1)
        viol = dots[np.arange(len(idx)), worst] < c - _TOL
        viol &= np.isfinite(c)
        done = idx[~viol]
        todo[done] = False
        vi = idx[viol]
        if len(vi) == 0:
            break
        # new active set: support of the current cap plus the violator
        sup_v = sup[viol]
        old = S[vi]
        new = np.where(sup_v >= 0, np.take_along_axis(old, np.maximum(sup_v, 0), 1), -1)
        new = np.where(new < 0, worst[viol][:, None], new)
        S[vi] = np.concatenate([new, worst[viol][:, None]], axis=1)
    half = np.arccos(np.clip(cosh, -1.0, 1.0))
    half = np.where(bad | ~np.isfinite(cosh), np.nan, half)
    return axis, half


def hull_vertices(points) -> np.ndarray:
    """Vertices of the convex hull of a point set (all points when it is flat or tiny)."""
    P = np.asarray(points, dtype=float)
    if len(P) <= 8:
        return P
    from scipy.spatial import ConvexHull, QhullError

    try:
        return P[ConvexHull(P).vertices]
    except (QhullError, ValueError):
        # flat or degenerate: the hull in the plane/line is still exact via its extreme points
        c = P.mean(axis=0)
        _, _, Vt = np.linalg.svd(P - c, full_matrices=False)
        rank = int(np.sum(np.linalg.svd(P - c, compute_uv=False) > 1e-9))
        if rank == 2:
            Q = (P - c) @ Vt[:2].T
            return P[ConvexHull(Q).vertices]
        t = (P - c) @ Vt[0]
        return P[[int(np.argmin(t)), int(np.argmax(t))]]

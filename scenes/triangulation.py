r"""Mid-point triangulation of viewing rays (Hartley & Sturm), vectorized, with its Jacobian.

Shared by the Monte Carlo simulation and the covariance baselines (:mod:`optimize`) and by the
measurement loop (:mod:`calibrate`). For rays ``O1 + t1 d1`` and ``O2 + t2 d2``:

.. math::
    w = O_1 - O_2,\ a = d_1\cdot d_1,\ b = d_1\cdot d_2,\ c = d_2\cdot d_2,\
    p = d_1\cdot w,\ q = d_2\cdot w,\ \Delta = ac - b^2

    t_1 = \frac{bq - cp}{\Delta},\quad t_2 = \frac{aq - bp}{\Delta},\quad
    P = \tfrac12\,(O_1 + t_1 d_1 + O_2 + t_2 d_2)

Near-parallel rays (``sin`` of the angle between them below ``min_sin``) and points behind a
camera (``t <= 0``) are flagged; their ``P`` is NaN, never a far-away guess.
"""

from __future__ import annotations

import numpy as np

#: rays closer to parallel than this (sine of their angle) do not triangulate
MIN_SIN = 1e-9


def _dot(x, y):
    return np.einsum("...k,...k->...", x, y)


def midpoint(O1, d1, O2, d2, min_sin: float = MIN_SIN):
    """Mid-point of the shortest segment between two rays.

    Parameters
    ----------
    O1, O2 : (..., 3) float, ray origins (camera viewpoints), metres
    d1, d2 : (..., 3) float, ray directions (any length)

    Returns
    -------
    P : (..., 3) float, metres; NaN where not ``ok``
    ok : (...) bool, False for near-parallel rays or a point behind either camera
    gap : (...) float, length of the shortest segment (metres; NaN where not ``ok``)
    """
    O1, d1, O2, d2 = (np.asarray(x, dtype=float) for x in (O1, d1, O2, d2))
    w = O1 - O2
    a, b, c = _dot(d1, d1), _dot(d1, d2), _dot(d2, d2)
    p, q = _dot(d1, w), _dot(d2, w)
    den = a * c - b * b
    with np.errstate(divide="ignore", invalid="ignore"):
        sin2 = den / (a * c)
        ok = np.isfinite(sin2) & (sin2 > min_sin * min_sin)
        den_s = np.where(ok, den, 1.0)
        t1 = (b * q - c * p) / den_s
        t2 = (a * q - b * p) / den_s
    ok &= (t1 > 0) & (t2 > 0)
    X1 = O1 + t1[..., None] * d1
    X2 = O2 + t2[..., None] * d2
    P = 0.5 * (X1 + X2)
    gap = np.linalg.norm(X1 - X2, axis=-1)
    P = np.where(ok[..., None], P, np.nan)
    gap = np.where(ok, gap, np.nan)
    return P, ok, gap


def midpoint_jacobian(O1, d1, O2, d2):
    """dP/dd1 and dP/dd2 of :func:`midpoint`, each (..., 3, 3) (analytic).

    Derivatives with respect to the direction vectors as free 3-vectors; composed with a
    tangent-plane ray Jacobian (``d(ray)/d(u, v)``) they give ``dP/d(u, v)``.
    """
    O1, d1, O2, d2 = (np.asarray(x, dtype=float) for x in (O1, d1, O2, d2))
    w = O1 - O2
    a, b, c = _dot(d1, d1), _dot(d1, d2), _dot(d2, d2)
    p, q = _dot(d1, w), _dot(d2, w)
    den = a * c - b * b
    n1 = b * q - c * p
    n2 = a * q - b * p
    t1, t2 = n1 / den, n2 / den
    e = lambda x: x[..., None, :]  # noqa: E731  (row vector)
    s = lambda x: x[..., None, None]  # noqa: E731
    # gradients (row vectors, (..., 1, 3)) of the scalars with respect to d1 and d2
    da1, db1, dp1 = 2 * e(d1), e(d2), e(w)
    db2, dc2, dq2 = e(d1), 2 * e(d2), e(w)
    dden1 = s(c) * da1 - 2 * s(b) * db1
    dden2 = s(a) * dc2 - 2 * s(b) * db2
    dn1_1 = s(q) * db1 - s(c) * dp1
    dn1_2 = s(q) * db2 + s(b) * dq2 - s(p) * dc2
    dn2_1 = s(q) * da1 - s(p) * db1 - s(b) * dp1
    dn2_2 = s(a) * dq2 - s(p) * db2
    dt1_1 = (dn1_1 - s(t1) * dden1) / s(den)
    dt1_2 = (dn1_2 - s(t1) * dden2) / s(den)
    dt2_1 = (dn2_1 - s(t2) * dden1) / s(den)
    dt2_2 = (dn2_2 - s(t2) * dden2) / s(den)
    eye = np.eye(3)
    col = lambda x: x[..., :, None]  # noqa: E731
    J1 = 0.5 * (col(d1) * dt1_1 + s(t1) * eye + col(d2) * dt2_1)
    J2 = 0.5 * (col(d1) * dt1_2 + col(d2) * dt2_2 + s(t2) * eye)
    return J1, J2


def midpoint_many(origins, dirs, mask=None, weights=None):
    """Least-squares point closest to N >= 2 rays (the N-view mid-point), each ray's squared
    distance weighted by ``weights`` (N, ...) when given (e.g. inverse variances).

    Parameters
    ----------
    origins : (N, ..., 3) float
    dirs : (N, ..., 3) float (normalized inside)
    mask : (N, ...) bool or None: the rays taking part (None: all); fewer than two: not ok

    Returns
    -------
    P : (..., 3) float; NaN where the rays are all parallel
    ok : (...) bool
    """
    O = np.asarray(origins, dtype=float)
    d = np.asarray(dirs, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):  # masked-out rays may be zero
        d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    eye = np.eye(3)
    M = eye - d[..., :, None] * d[..., None, :]  # projectors orthogonal to each ray
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        M = np.where(mask[..., None, None], np.nan_to_num(M), 0.0)
        O = np.where(mask[..., None], O, 0.0)
    if weights is not None:
        M = M * np.asarray(weights, dtype=float)[..., None, None]
    A = M.sum(axis=0)
    rhs = np.einsum("n...ij,n...j->...i", M, O)
    with np.errstate(invalid="ignore"):
        cond = np.linalg.cond(A)
    ok = np.isfinite(cond) & (cond < 1.0 / MIN_SIN)
    if mask is not None:
        ok &= mask.sum(axis=0) >= 2
    A_safe = np.where(ok[..., None, None], A, eye)
    P = np.linalg.solve(A_safe, rhs[..., None])[..., 0]
    return np.where(ok[..., None], P, np.nan), ok

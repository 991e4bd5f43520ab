r"""More than two cameras: E of a point seen by N cameras, and the N-camera search.

Two definitions of a point's error when ``N >= 2`` cameras see it (``dA = 1 px^2``: metres of
3D error per pixel of detection error, as :mod:`optimize.error_model`):

**best pair** (``best-pair``, the default): the point is measured by the pair of cameras that
sees it with the smallest E of Theorem 2,

.. math:: E_{bp}(P) = \min_{i<j,\ i,j \text{ see } P} E_{ij}(P)

so with two cameras it is the paper's E, bit for bit.

**all views** (``all-views``): every camera that sees the point, fused by inverse-variance
weights, or the best pair where that is better. Under the same digitization model as
Theorem 2 camera ``i``'s ray turns by up to ``1 / sqrt(R_i)`` radians (one pixel), in any
direction, which moves it by ``G_i = |O_i P| / sqrt(R_i)`` at the point: its variance there
is ``G_i^2`` per px^2 (isotropic about the ray). The weighted least-squares point
(:func:`scenes.triangulation.midpoint_many` with ``weights``) minimizes
``sum_i w_i |Q_i (P - O_i)|^2`` with ``w_i = 1 / G_i^2`` and ``Q_i = I - d_i d_i^T``. With
``A = sum_i w_i Q_i``, a turn ``delta_i`` (normal to ``d_i``) moves it by
``dP = A^{-1} sum_i w_i |O_i P| Q_i delta_i``; its worst length is

.. math:: E_{wls}(P) = \max_{|u| = 1} \sum_i G_i\, |w_i Q_i A^{-1} u|

The maximum of this convex function over the sphere is found by the monotone fixed-point
ascent ``u <- sum_i G_i M_i^T (M_i u) / |M_i u|``, ``M_i = w_i Q_i A^{-1}`` (each step cannot
decrease it) from the three principal directions of ``A`` and the best directions of a
lattice (``f(u) = f(-u)``); the tests check it against dense sampling of the sphere and
against Monte Carlo perturbations of the rays. For two cameras it is Theorem 2's E (the
weights do not move the point of two rays in their plane).

A worst case adds every ray's full pixel, so no fixed linear fusion of three or more rays
beats the best pair everywhere (three equal rays at 0, 45 and 90 degrees in a plane: 1.50
against the orthogonal pair's sqrt 2); measured on the shipped rooms' 3-camera rigs, the
weighted point alone is worse than the best pair at 83-100 % of the samples (and better than
the unweighted one). The fusion therefore takes, point by point, the weighted point or the
best pair, whichever has the lower E, choosing at its own estimate (:func:`fuse_rays`, what
``evaluate`` and ``simulate`` run):

.. math:: E_{av}(P) = \min(E_{wls}(P), E_{bp}(P)) \le E_{bp}(P)

The search (``design --cameras N``) picks ``N`` of the feasible placements of
:func:`optimize.general.candidates` (each sees the whole measurement region past the
obstacles) minimizing the worst fused error over the measurement samples ``M``:

* ``N = 2``: :func:`optimize.general.search_pairs`, exactly today's search;
* greedy + local refinement (all fusions, any ``N``): start from the best pair, add the camera
  that lowers the worst error most, then swap single cameras for any other placement while
  that lowers it (each round the best swap; ties to the lowest member and placement); for
  ``N >= 4`` also the coarse-to-fine start (:func:`coarse_start`: the best of every N-set of
  a spread-out subset, refined by swaps);
* exact for ``N = 3`` with best-pair fusion (:func:`exact_triple`): with the refinement's
  value ``U`` as incumbent, a triple can beat it only if every point is covered by one of its
  three pairs with ``E_ij < U``; per-pair coverage bitsets test all ``C(k, 3)`` triples
  (vectorized), and only the triples that pass are evaluated. The answer is the exact minimum
  over the same candidates; ``stats["pruning_ratio"]`` is the fraction never evaluated;
* among sets of exactly equal value one swap away, the one whose closest two cameras are
  farthest apart (:func:`prefer_spread`; the worst point is often fixed by one pair).
"""

from __future__ import annotations

import itertools
import math
import time

import numpy as np

from optimize import kernels
from optimize.error_model import CameraArrays, point_errors, ray_terms
from scenes.errors import InputError
from scenes.triangulation import MIN_SIN

FUSIONS = ("best-pair", "all-views")
#: cameras a designed rig may have
MAX_DESIGN_CAMERAS = 6
#: fixed-point ascent steps of E_av (converges in a few; the tests check the maximum)
ASCENT_STEPS = 40
#: hemisphere directions tried before the ascent
LATTICE = 64
#: the best lattice directions the ascent starts from (besides the axes of A)
LATTICE_STARTS = 3
#: spread-out placements the greedy search also starts from (besides the best pair)
STARTS = 12
#: the coarse start enumerates at most this many sets (a spread-out subset of the placements),
#: and keeps those within this factor of the greedy's value (they are then refined)
COARSE_SETS, COARSE_SLACK = 150_000, 1.5
#: placements the greedy search grows sets from (a spread-out subset beyond; swaps then
#: range over every placement)
MAX_POOL = 1500
#: the exact triple search holds a (k, k, words) bitset: above this many bytes, heuristic only
EXACT_BYTES = 600e6
#: elements per temporary array when evaluating many camera sets at once
CHUNK = 2_000_000


# ------------------------------------------------------------------ E for N cameras
def pairs_of(n: int) -> np.ndarray:
    """(n (n - 1) / 2, 2) camera index pairs ``i < j`` in lexicographic order."""
    return np.array(list(itertools.combinations(range(n), 2)), dtype=int).reshape(-1, 2)


def pair_errors(P, cams: CameraArrays, seen=None, dA: float = 1.0):
    """E of Theorem 2 of every camera pair at every point, ``inf`` where either camera does
    not see the point (``seen``: (N, n) bool, e.g. past obstacles; None: the views only).

    Returns ``(E (npairs, n), pairs (npairs, 2))``.
    """
    P = np.asarray(P, dtype=float)
    n_cam = len(np.atleast_1d(cams.eps))
    pairs = pairs_of(n_cam)
    E = np.full((len(pairs), len(P)), np.inf)
    for k, (i, j) in enumerate(pairs):
        Eij = point_errors(P, cams.take(i), cams.take(j), dA)
        E[k] = Eij if seen is None else np.where(seen[i] & seen[j], Eij, np.inf)
    return E, pairs


def best_pair_errors(P, cams: CameraArrays, seen=None, dA: float = 1.0):
    """Best-pair E at every point: ``(E (n,), winner (n,), pairs)``; ``winner`` indexes
    ``pairs`` (the first pair attaining the minimum), -1 where no pair sees the point."""
    E, pairs = pair_errors(P, cams, seen, dA)
    win = np.argmin(E, axis=0)
    best = E[win, np.arange(E.shape[1])]
    return best, np.where(np.isfinite(best), win, -1), pairs


def _apply(Mi, u):
    """(N, ..., 3): each camera's ``Q_i A^-1 u``."""
    return np.einsum("n...ij,...j->n...i", Mi, u)


def _hemisphere(n: int) -> np.ndarray:
    """(n, 3) unit vectors spread over the half sphere z >= 0 (a Fibonacci lattice)."""
    k = np.arange(n) + 0.5
    z = 1.0 - k / n
    phi = k * math.pi * (3.0 - math.sqrt(5.0))
    rho = np.sqrt(1.0 - z * z)
    return np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)


def all_views_from_rays(D, G, seen, weighted: bool = True):
    """E of the (weighted) least-squares point of the rays alone: ``D`` (N, ..., 3) unit rays
    camera -> point, ``G`` (N, ...) = |OP| / sqrt(R), ``seen`` (N, ...) bool; ``weighted``:
    inverse-variance weights (:func:`ray_weights`), else every ray alike (the unweighted
    N-view mid-point). Returns (...) float, ``inf`` where fewer than two cameras see the
    point or their rays are (near) parallel (``A``'s condition number at or above
    ``1 / MIN_SIN``, the rule of :func:`scenes.triangulation.midpoint_many`).

    The compiled kernel (``_jit.all_views``) when available, else
    :func:`all_views_from_rays_numpy` (the reference it is tested against)."""
    D = np.asarray(D, dtype=float)
    lead = D.shape[1:-1]
    n = math.prod(lead)
    kernel = kernels.get("all_views", numpy_seconds=2e-5 * n * D.shape[0])
    if kernel is None:
        return all_views_from_rays_numpy(D, G, seen, weighted)
    out = np.empty(n)
    N = D.shape[0]
    kernel(
        np.ascontiguousarray(D.reshape(N, n, 3)),
        np.ascontiguousarray(np.asarray(G, dtype=float).reshape(N, n)),
        np.ascontiguousarray(np.broadcast_to(seen, (N, *lead)).reshape(N, n)),
        _hemisphere(LATTICE),
        ASCENT_STEPS,
        LATTICE_STARTS,
        1.0 / MIN_SIN,
        bool(weighted),
        out,
    )
    return out.reshape(lead)


def best_pair_from_rays(D, G, seen):
    """Best-pair E (Theorem 2, :func:`optimize.general._pair_e`) from the same rays as
    :func:`all_views_from_rays`: (...) float."""
    from optimize.general import _pair_e

    D = np.asarray(D, dtype=float)
    G = np.where(np.asarray(seen, dtype=bool), np.asarray(G, dtype=float), np.inf)
    best = np.full(D.shape[1:-1], np.inf)
    for i, j in pairs_of(D.shape[0]):
        c = np.einsum("...k,...k->...", D[i], D[j])
        best = np.minimum(best, _pair_e(G[i], G[j], c))
    return best


def ray_weights(G, seen) -> np.ndarray:
    """(N, ...) inverse-variance weights of the rays, ``1 / G_i^2`` relative to the best ray
    seen (1 for it; 0 for rays not seen): ``G_i = |O_i P| / sqrt(R_i)`` is how far one pixel
    of detection error moves ray ``i`` at the point, in any direction, so its variance there
    is ``G_i^2`` per px^2 (the error model's per-ray covariance, isotropic about the ray)."""
    G = np.asarray(G, dtype=float)
    seen = np.asarray(seen, dtype=bool) & np.isfinite(G) & (G > 0)
    g = np.where(seen, G, np.inf)
    gmin = g.min(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        w = np.where(seen, (gmin / np.where(seen, g, 1.0)) ** 2, 0.0)
    return np.nan_to_num(w, nan=0.0)


def all_views_from_rays_numpy(D, G, seen, weighted: bool = True):
    """:func:`all_views_from_rays` in numpy (the reference, and the fallback)."""
    D = np.asarray(D, dtype=float)
    seen = np.asarray(seen, dtype=bool)
    g = np.where(seen, np.nan_to_num(G, posinf=0.0), 0.0)
    eye = np.eye(3)
    wt = ray_weights(g, seen) if weighted else seen.astype(float)
    Q = np.where(seen[..., None, None], eye - D[..., :, None] * D[..., None, :], 0.0)
    Q = Q * wt[..., None, None]
    A = Q.sum(axis=0)
    w, V = np.linalg.eigh(A)
    with np.errstate(invalid="ignore", divide="ignore"):
        ok = (seen.sum(axis=0) >= 2) & (w[..., 0] > 0) & (w[..., 2] / w[..., 0] < 1.0 / MIN_SIN)
    w = np.where(ok[..., None], w, 1.0)
    Ainv = (V / w[..., None, :]) @ np.swapaxes(V, -1, -2)
    Mi = Q @ Ainv  # (N, ..., 3, 3): u -> Q_i A^-1 u

    def f(u):
        return np.einsum("n...,n...->...", g, np.linalg.norm(_apply(Mi, u), axis=-1))

    # starts: the principal directions of A and the best few of a hemisphere lattice
    # (the ascent finds a local maximum; the lattice starts catch the ones the axes miss)
    lattice = _hemisphere(LATTICE)
    vals = np.stack([f(np.broadcast_to(d, (*ok.shape, 3))) for d in lattice])
    top = np.argsort(-vals, axis=0, kind="stable")[:LATTICE_STARTS]
    starts = [V[..., :, s] for s in range(3)] + [lattice[t] for t in top]
    best = vals.max(axis=0)
    for u in starts:
        for _ in range(ASCENT_STEPS):
            x = _apply(Mi, u)
            nx = np.linalg.norm(x, axis=-1)
            with np.errstate(invalid="ignore", divide="ignore"):
                wx = np.where(nx > 0, g / nx, 0.0)
            v = np.einsum("n...ji,n...j->...i", Mi, wx[..., None] * x)
            nv = np.linalg.norm(v, axis=-1, keepdims=True)
            u = np.where(nv > 0, v / np.where(nv > 0, nv, 1.0), u)
        best = np.maximum(best, f(u))
    return np.where(ok, best, np.inf)


def view_rays(P, cams: CameraArrays, seen=None):
    """The rays of every camera to the points: ``(D (N, n, 3), G (N, n), seen (N, n))``
    (``seen`` combined with each camera's view)."""
    P = np.asarray(P, dtype=float)
    (dx, dy, dz), G, ok = ray_terms(P[:, 0], P[:, 1], P[:, 2], cams)
    seen = ok if seen is None else (ok & np.asarray(seen, dtype=bool))
    D = np.nan_to_num(np.stack([dx, dy, dz], axis=-1), nan=0.0)
    return D, G, seen


def all_view_errors(P, cams: CameraArrays, seen=None, dA: float = 1.0, parts: bool = False):
    """All-views E at every point: ``(E (n,), seen (N, n))`` (``seen`` combined with each
    camera's view). ``parts``: also a dict of the weighted least-squares point's E
    (``"weighted"``), the best pair's (``"best_pair"``) and where the pair is taken
    (``"use_pair"``: its E is lower)."""
    E_bp = best_pair_errors(P, cams, seen, dA)[0]  # best-pair fusion's values exactly
    D, G, seen = view_rays(P, cams, seen)
    E_w = math.sqrt(dA) * all_views_from_rays(D, G, seen)
    E = np.minimum(E_w, E_bp)
    if parts:
        return E, seen, {"weighted": E_w, "best_pair": E_bp, "use_pair": E_bp < E_w}
    return E, seen


def fuse_rays(cams: CameraArrays, O, dirs, good):
    """The all-views fusion's estimate from measured rays (what ``evaluate`` and
    ``simulate`` run): the least-squares point, then the inverse-variance weighted one
    (weights :func:`ray_weights` at the first estimate), then, where the best pair's E at
    that estimate is below the weighted point's E, the mid-point of that pair instead.

    Parameters
    ----------
    cams : CameraArrays, leading shape (N,)
    O : (N, n, 3) float, ray origins, metres
    dirs : (N, n, 3) float, ray directions (world)
    good : (N, n) bool, the rays taking part

    Returns
    -------
    P : (n, 3) float, metres (NaN where not ok)
    ok : (n,) bool
    pair : (n,) int, the index into :func:`pairs_of` of the pair used, -1 where the weighted
        point is
    """
    from optimize.general import _pair_e
    from scenes.triangulation import midpoint, midpoint_many

    O = np.asarray(O, dtype=float)
    dirs = np.asarray(dirs, dtype=float)
    good = np.asarray(good, dtype=bool)
    # a measured ray was seen: no view test at the estimate (a point on the rim of a view,
    # as the corners of a designed region are, falls outside it for half the estimates)
    cams = unbounded_views(cams)
    P0, ok0 = midpoint_many(O, dirs, good)
    at = np.where(ok0[:, None], P0, 0.0)
    D, G, seen = view_rays(at, cams, good)
    P, ok = midpoint_many(O, dirs, good, ray_weights(G, seen))
    ok &= ok0
    at = np.where(ok[:, None], P, at)
    D, G, seen = view_rays(at, cams, good)
    E_w = all_views_from_rays(D, G, seen)
    pairs = pairs_of(len(O))
    G_in = np.where(seen, G, np.inf)
    E_p = np.stack([_pair_e(G_in[i], G_in[j], np.einsum("nk,nk->n", D[i], D[j])) for i, j in pairs])
    win = np.argmin(E_p, axis=0)
    use = (E_p[win, np.arange(len(win))] < E_w) & ok
    pair = np.where(use, win, -1)
    P = np.where(ok[:, None], P, np.nan)
    for w, (i, j) in enumerate(pairs):
        sel = pair == w
        if sel.any():
            Xi, oki, _ = midpoint(O[i][sel], dirs[i][sel], O[j][sel], dirs[j][sel])
            P[sel] = Xi
            ok[sel] = oki & good[i][sel] & good[j][sel]
    return np.where(ok[:, None], P, np.nan), ok, pair


def unbounded_views(cams: CameraArrays) -> CameraArrays:
    """``cams`` with the designed cameras' views widened to every ray their mirror images
    (``phi < pi``), for weighing rays that were measured (calibrated models keep theirs)."""
    import dataclasses

    if cams.models is not None:
        return cams
    wide = np.full(np.shape(cams.phi_max), math.pi - 1e-9)
    return dataclasses.replace(cams, phi_max=wide)


def fused_errors(P, cams: CameraArrays, fusion: str = "best-pair", seen=None, dA: float = 1.0):
    """E (n,) of the points under ``fusion`` (one of :data:`FUSIONS`)."""
    if fusion == "best-pair":
        return best_pair_errors(P, cams, seen, dA)[0]
    if fusion == "all-views":
        return all_view_errors(P, cams, seen, dA)[0]
    raise InputError(f"unknown fusion {fusion!r}; choose one of {', '.join(FUSIONS)}")


# ------------------------------------------------------------------ the N-camera search
class SetObjective:
    """The worst fused E over ``M`` of many camera sets at once, from per-placement rays.

    ``ev``: :class:`optimize.general._EvalE` of the candidates (rays ``D``, ``G``); sets are
    (s, N) int arrays of placement indices (a set holding one placement twice is ``inf``).
    :meth:`best` finds the minimum with early stopping: every set is evaluated on the points
    worst for the incumbent first and dropped as soon as its partial maximum (a lower bound
    of its value) reaches the incumbent's value, so it never drops the winner.
    """

    def __init__(self, ev, fusion: str, site=None):
        if fusion not in FUSIONS:
            raise InputError(f"unknown fusion {fusion!r}; choose one of {', '.join(FUSIONS)}")
        self.ev = ev
        # (k,) placement of each candidate (catalogue mirrors share one): a set holding one
        # placement twice is two cameras in one spot
        self.site = None if site is None else np.asarray(site, dtype=int)
        self.fusion = fusion
        self.m = ev.G.shape[1]
        self.order = np.arange(self.m)
        self.point_evaluations = 0

    def point_values(self, sets, cols=None) -> np.ndarray:
        """(s, len(cols)) fused E of each set at each point (all points by default)."""
        sets = np.asarray(sets, dtype=int)
        cols = np.arange(self.m) if cols is None else np.asarray(cols, dtype=int)
        self.point_evaluations += len(sets) * len(cols)
        E = np.full((len(sets), len(cols)), np.inf)
        for a, b in pairs_of(sets.shape[1]):
            E = np.minimum(E, self.ev(sets[:, a], sets[:, b], cols))
        if self.fusion == "best-pair":
            return E
        D = np.moveaxis(self.ev.D[sets][:, :, cols], 1, 0)  # (N, s, m, 3)
        G = np.moveaxis(self.ev.G[sets][:, :, cols], 1, 0)
        # the same pair values as best-pair fusion, bit for bit: never above them
        return np.minimum(E, all_views_from_rays(D, G, np.isfinite(G)))

    def _max(self, sets, cols) -> np.ndarray:
        per = len(cols) * sets.shape[1] * (9 if self.fusion == "all-views" else 1)
        step = max(1, CHUNK // max(1, per))
        parts = [
            self.point_values(sets[s : s + step], cols).max(axis=1)
            for s in range(0, len(sets), step)
        ]
        return np.concatenate(parts)

    def __call__(self, sets) -> np.ndarray:
        """(s,) worst fused E of each set (every point); ``inf`` with a repeated placement."""
        sets = np.asarray(sets, dtype=int)
        out = self._max(sets, np.arange(self.m))
        out[self.repeats(sets)] = np.inf
        return out

    def repeats(self, sets) -> np.ndarray:
        """(s,) True where a set holds one placement twice."""
        sets = np.asarray(sets, dtype=int)
        return _repeats(sets if self.site is None else self.site[sets])

    def best(self, sets, bound: float = np.inf):
        """(index, value) of the set of smallest value below ``bound`` (the first on ties),
        or (-1, bound) if none is below it."""
        sets = np.asarray(sets, dtype=int)
        alive = np.nonzero(~self.repeats(sets))[0]
        if not len(alive):
            return -1, bound
        partial = np.zeros(len(sets))
        found = -1
        if not np.isfinite(bound):  # the first set's value is the first bound
            found, bound = int(alive[0]), float(self._max(sets[alive[:1]], self.order)[0])
            alive = alive[1:] if np.isfinite(bound) else alive
            found = found if np.isfinite(bound) else -1
        o = self.order
        for cols in (o[:1], o[1:8], o[8:32], o[32:]):
            if not len(cols) or not len(alive):
                continue
            partial[alive] = np.maximum(partial[alive], self._max(sets[alive], cols))
            alive = alive[partial[alive] < bound]
        if not len(alive):
            return found, bound
        i = int(alive[np.argmin(partial[alive])])
        # worst points of the new incumbent first: near-optimal sets share them
        self.order = np.argsort(-self.point_values(sets[i : i + 1])[0], kind="stable")
        return i, float(partial[i])


def sites(cand):
    """(k,) placement index of each candidate (None when every candidate is its own)."""
    if getattr(cand, "mirror", None) is None:
        return None
    return np.unique(cand.position, axis=0, return_inverse=True)[1].ravel()


def _repeats(sets) -> np.ndarray:
    srt = np.sort(np.asarray(sets), axis=1)
    return (np.diff(srt, axis=1) == 0).any(axis=1)


def refine(obj: SetObjective, S: np.ndarray, pool, max_rounds: int = 100):
    """Single-camera swaps while they lower the worst error: each round tries every member
    against every placement of ``pool`` and takes the best swap (ties: the lowest member,
    then the first placement). Returns (set, value, rounds)."""
    pool = np.asarray(pool, dtype=int)
    S = np.array(S, dtype=int)
    value = float(obj(S[None])[0])
    obj.order = np.argsort(-obj.point_values(S[None])[0], kind="stable")
    rounds = 0
    while rounds < max_rounds:
        rounds += 1
        best = (value, -1, -1)
        for p in range(len(S)):
            trial = np.repeat(S[None], len(pool), axis=0)
            trial[:, p] = pool
            c, v = obj.best(trial, best[0])
            if c >= 0:
                best = (v, p, int(pool[c]))
        if best[1] < 0:
            break
        value, S[best[1]] = best[0], best[2]
    return S, value, rounds


#: sets within this relative margin of the best value are equals (the spread tie-break;
#: 0: exactly equal, as when one pair fixes the worst point of both)
TIE_REL = 0.0


def _min_gap(P, sets) -> np.ndarray:
    """(s,) smallest distance between two cameras of each set."""
    X = P[np.asarray(sets, dtype=int)]  # (s, N, 3)
    d = np.linalg.norm(X[:, :, None] - X[:, None, :], axis=-1)
    d[:, np.arange(X.shape[1]), np.arange(X.shape[1])] = np.inf
    return d.min(axis=(1, 2))


def prefer_spread(obj: SetObjective, P, S, value: float, pool, max_rounds: int = 20):
    """Among the sets of equal worst error (within :data:`TIE_REL`) one single swap away,
    move to the one whose closest two cameras are farthest apart, while that grows: the
    worst point is often fixed by one pair, and the other cameras are then free; a camera
    beside another adds nothing elsewhere. Returns (set, value, swaps)."""
    pool = np.asarray(pool, dtype=int)
    S = np.array(S, dtype=int)
    bound = value * (1 + TIE_REL)
    swaps = 0
    for _ in range(max_rounds):
        gap = _min_gap(P, S[None])[0]
        best = (gap, None)
        for p in range(len(S)):
            trial = np.repeat(S[None], len(pool), axis=0)
            trial[:, p] = pool
            g = _min_gap(P, trial)
            cand = np.nonzero((g > best[0] * (1 + 1e-12)) & ~obj.repeats(trial))[0]
            if not len(cand):
                continue
            # the cheap test first: the worst points of the incumbent
            o = obj.order
            keep = cand[obj._max(trial[cand], o[:8]) <= bound]
            if not len(keep):
                continue
            v = obj._max(trial[keep], np.arange(obj.m))
            keep = keep[v <= bound]
            if len(keep):
                i = keep[np.argmax(g[keep])]
                best = (g[i], trial[i].copy())
        if best[1] is None:
            break
        S, swaps = best[1], swaps + 1
    return S, float(obj(S[None])[0]), swaps


def greedy(obj: SetObjective, start, n: int, pool):
    """Grow ``start`` to ``n`` cameras, each time adding the placement of ``pool`` that
    lowers the worst error most, refining by swaps after each addition. Returns (set, value,
    rounds)."""
    pool = np.asarray(pool, dtype=int)
    S = np.array(start, dtype=int)
    value, rounds = float(obj(S[None])[0]), 0
    if len(S) >= n:
        S, value, rounds = refine(obj, S, pool)
    while len(S) < n:
        trial = np.concatenate([np.repeat(S[None], len(pool), axis=0), pool[:, None]], axis=1)
        c, _ = obj.best(trial)
        if c < 0:
            raise InputError(f"no placement can join the {len(S)} cameras")
        S, value, r = refine(obj, trial[c], pool)
        rounds += r
    return S, value, rounds


def spread(P, count: int) -> np.ndarray:
    """Indices of ``count`` points of ``P`` spread out by farthest-point sampling from the
    first (deterministic)."""
    P = np.asarray(P, dtype=float)
    pick = [0]
    d = np.linalg.norm(P - P[0], axis=1)
    while len(pick) < min(count, len(P)):
        i = int(np.argmax(d))
        pick.append(i)
        d = np.minimum(d, np.linalg.norm(P - P[i], axis=1))
    return np.array(pick, dtype=int)


def multistart(obj: SetObjective, P, start, n: int, pool, starts: int):
    """:func:`greedy` over ``pool`` from the best pair and from the best pair of each of
    ``starts`` spread-out placements of ``pool``; the best result (ties: the earliest
    start). Returns (set, value, rounds)."""
    pool = np.asarray(pool, dtype=int)
    seeds = [np.asarray(start, dtype=int)]
    for c in pool[spread(P[pool], starts)]:
        trial = np.stack([np.full(len(pool), c), pool], axis=1)
        j, _ = obj.best(trial)
        if j >= 0:
            seeds.append(trial[j])
    best, rounds = (None, np.inf), 0
    for s in seeds:
        S, v, r = greedy(obj, s, n, pool)
        rounds += r
        if v < best[1]:
            best = (S, v)
    if n >= 4:  # the coarse-to-fine start: every n-set of a spread-out subset, then swaps
        S, v, r = coarse_start(obj, P, n, pool, best[1])
        rounds += r
        if S is not None and v < best[1]:
            best = (S, v)
    return best[0], best[1], rounds


def coarse_size(n: int, limit: int = COARSE_SETS) -> int:
    """The largest subset size s with C(s, n) <= ``limit``."""
    s = n
    while math.comb(s + 1, n) <= limit:
        s += 1
    return s


def coarse_start(obj: SetObjective, P, n: int, pool, bound: float):
    """The best of every ``n``-set of a spread-out subset of ``pool`` (those below ``bound``
    only: the incumbent prunes, exactly), refined by swaps over the whole pool. Single swaps
    from a greedy set cannot move several cameras at once (measured on the corridor, N = 4:
    the greedy sets stayed 50 % above the exhaustive optimum); a coarse global answer can.
    Returns (set or None, value, rounds)."""
    pool = np.asarray(pool, dtype=int)
    sub = pool[spread(P[pool], coarse_size(n))]
    sub = np.sort(sub)
    combos = np.array(list(itertools.combinations(range(len(sub)), n)), dtype=int)
    i, _ = obj.best(sub[combos], bound * COARSE_SLACK)
    if i < 0:
        return None, np.inf, 0
    return refine(obj, sub[combos[i]], pool)


def _pair_bits(ev, U: float, k: int, compiled: bool = True):
    """(k, k, words) uint64: bit m of [a, b] set where E_ab(M_m) < U (symmetric, diagonal
    empty), and the full word mask."""
    m = ev.G.shape[1]
    words = (m + 63) // 64
    full = np.packbits(np.ones(m, dtype=bool), bitorder="little")
    full = np.concatenate([full, np.zeros(words * 8 - len(full), np.uint8)]).view(np.uint64)
    kern = kernels.get("cover_bits") if compiled else None
    if kern is not None:
        bits = np.zeros((k, k, words), dtype=np.uint64)
        kern(ev.G, ev.Dx, ev.Dy, ev.Dz, float(U), bits)
        return bits, full
    bits = np.zeros((k, k, words * 8), dtype=np.uint8)
    cols = np.arange(m)
    I, J = np.triu_indices(k, 1)
    step = max(1, CHUNK // m)
    for s in range(0, len(I), step):
        i, j = I[s : s + step], J[s : s + step]
        packed = np.packbits(ev(i, j, cols) < U, axis=1, bitorder="little")
        bits[i, j, : packed.shape[1]] = packed
        bits[j, i, : packed.shape[1]] = packed
    return bits.view(np.uint64), full


def _covering_triples(bits, full, cap: int, compiled: bool = True):
    """(triples (<= cap, 3) in lexicographic order, overflow): the triples whose three pairs
    cover every point."""
    k = bits.shape[0]
    kern = kernels.get("cover_triples") if compiled else None
    if kern is not None:
        out = np.empty((cap, 3), dtype=np.int64)
        count = kern(bits, full, out)
        return out[: min(count, cap)].astype(int), count > cap
    passed, count = [], 0
    for a in range(k - 2):
        X = bits[a, a + 1 :]  # (r, w): pairs (a, b)
        Y = bits[a + 1 :, a + 1 :]  # (r, r, w): pairs (b, c)
        cov = ((X[:, None, :] | X[None, :, :] | Y) == full).all(axis=-1)
        b, c = np.nonzero(np.triu(cov, 1))
        if len(b):
            passed.append(np.stack([np.full(len(b), a), a + 1 + b, a + 1 + c], axis=1))
            count += len(b)
            if count > cap:
                T = np.concatenate(passed)
                return T[:cap], True
    T = np.concatenate(passed) if passed else np.zeros((0, 3), dtype=int)
    return T, False


def exact_triple(obj: SetObjective, k: int, U: float, S0, cap: int = 100_000, compiled=True):
    """The exact best-pair minimum over all triples of ``k`` placements, given an incumbent
    ``S0`` of value ``U`` (see the module text). Returns (set, value, stats)."""
    S, value = np.sort(np.asarray(S0, dtype=int)), float(U)
    n_eval, passes = 0, 0
    while True:
        # every triple below ``value`` passes the cover test; too many: the best of those
        # found so far lowers ``value`` and the test runs again (never loses the minimum)
        bits, full = _pair_bits(obj.ev, value, k, compiled)
        T, overflow = _covering_triples(bits, full, cap, compiled)
        passes += 1
        if len(T):
            v = obj(T)
            n_eval += len(T)
            i = int(np.argmin(v))
            if v[i] < value:
                S, value = T[i], float(v[i])
        if not overflow:
            break
    total = k * (k - 1) * (k - 2) // 6
    stats = {
        "triples": total,
        "triples_evaluated": n_eval,
        "pruning_ratio": 1.0 - n_eval / max(1, total),
        "cover_passes": passes,
    }
    return S, value, stats


#: symmetric sets are enumerated exhaustively up to this many, greedy beyond
SYMMETRIC_EXHAUSTIVE = 2_000_000


def _unit_sets(pair_units, centres, n_pairs, with_centre, limit):
    """Every set of ``n_pairs`` mirror pairs (and one centre placement), or None if more
    than ``limit``."""
    count = math.comb(len(pair_units), n_pairs) * (len(centres) if with_centre else 1)
    if count > limit:
        return None
    combos = np.array(list(itertools.combinations(range(len(pair_units)), n_pairs)), dtype=int)
    sets = pair_units[combos].reshape(len(combos), -1)
    if with_centre:
        sets = np.concatenate(
            [np.repeat(sets, len(centres), axis=0), np.tile(centres, len(sets))[:, None]], axis=1
        )
    return sets


def search_symmetric(cand, M, n: int, fusion: str, x0: float):
    """Best ``n`` cameras mirrored in the plane x = x0: ``n // 2`` mirror-image pairs of
    placements (same y, z) and, for odd ``n``, one placement on the plane. Exhaustive over
    those sets up to :data:`SYMMETRIC_EXHAUSTIVE` of them (exact), else greedy by whole
    units with unit swaps. Returns (indices, value, stats)."""
    from optimize.general import _EvalE, _symmetric_pairs

    P = cand.position
    I, J = _symmetric_pairs(P, x0, cand.mirror)
    units = np.stack([I, J], axis=1).astype(int)
    centres = np.nonzero(np.abs(P[:, 0] - x0) < 1e-6)[0]
    if n // 2 > len(units) or (n % 2 and not len(centres)):
        raise InputError(
            f"no symmetric set of {n} cameras: {len(units)} mirror-image placement pairs and "
            f"{len(centres)} placements on x = {x0:g}"
        )
    obj = SetObjective(_EvalE(cand, M), fusion, sites(cand))
    stats = {"symmetric_about_x": x0, "mirror_pairs": len(units), "centre_placements": len(centres)}
    S, value = _symmetric_greedy(obj, units, centres, n)
    stats["method"] = "greedy + local refinement (symmetric units)"
    sets = _unit_sets(units, centres, n // 2, n % 2 == 1, SYMMETRIC_EXHAUSTIVE)
    if sets is not None:  # every symmetric set, against the greedy answer as the bound
        i, v = obj.best(sets, value)
        if i >= 0:
            S, value = sets[i], v
        stats.update(method="exact (every symmetric set)", sets=len(sets))
    stats["point_evaluations"] = obj.point_evaluations
    return np.asarray(S, dtype=int), float(value), stats


def _symmetric_greedy(obj, units, centres, n):
    """Greedy by whole units (a mirror pair, then the centre), then unit swaps."""
    chosen = []
    for _ in range(n // 2):
        base = np.array([u for c in chosen for u in units[c]], dtype=int)
        trial = np.concatenate([np.repeat(base[None], len(units), axis=0), units], axis=1)
        c, _ = obj.best(trial)
        chosen.append(c)
    cen = None
    if n % 2:
        base = units[chosen].ravel()
        trial = np.concatenate([np.repeat(base[None], len(centres), axis=0), centres[:, None]], 1)
        cen = int(centres[obj.best(trial)[0]])

    def expand(ch, ce):
        s = units[ch].ravel()
        return s if ce is None else np.append(s, ce)

    value = float(obj(expand(chosen, cen)[None])[0])
    improved = True
    while improved:
        improved = False
        for p in range(len(chosen)):
            trial = np.array(
                [expand([*chosen[:p], u, *chosen[p + 1 :]], cen) for u in range(len(units))]
            )
            c, v = obj.best(trial, value)
            if c >= 0:
                chosen[p], value, improved = c, v, True
        if cen is not None:
            trial = np.array([expand(chosen, ce) for ce in centres])
            c, v = obj.best(trial, value)
            if c >= 0:
                cen, value, improved = int(centres[c]), v, True
    return expand(chosen, cen), value


def search_cameras(cand, M, n: int, fusion: str = "best-pair", exact: bool | None = None):
    """Best ``n`` placements of ``cand`` for the worst fused E over ``M``.

    ``exact``: run :func:`exact_triple` (``n = 3``, best-pair) after the heuristic; None: when
    its bitset fits :data:`EXACT_BYTES`. Returns (indices (n,), value, stats).
    """
    from optimize.general import _EvalE, search_pairs

    t0 = time.perf_counter()
    if not 2 <= n <= MAX_DESIGN_CAMERAS:
        raise InputError(f"--cameras must be 2..{MAX_DESIGN_CAMERAS} (got {n})")
    if fusion not in FUSIONS:
        raise InputError(f"unknown fusion {fusion!r}; choose one of {', '.join(FUSIONS)}")
    k = len(cand.position)
    if k < n:
        raise InputError(f"{n} cameras need {n} feasible placements; {k} found ({cand.dropped})")
    pair = search_pairs(cand, M, "E")
    ev = _EvalE(cand, M)
    obj = SetObjective(ev, fusion, sites(cand))
    start = np.array([pair.i, pair.j])
    stats = {"fusion": fusion, "cameras": n, "placements_feasible": k}
    stats["measurement_samples"] = len(M)
    stats["pair_search_seconds"] = pair.stats["seconds"]
    if n == 2 and fusion == "best-pair":
        S, value = start, pair.value
        stats["method"] = "exact (pair search)"
    elif n == 2:
        # E_av of two cameras is Theorem 2's E (6e-15 relative, tested): the pair search's
        # answer, its value by the all-views definition
        S, value = start, float(obj(start[None])[0])
        stats["method"] = "pair search (E_av = E for two cameras)"
    else:
        pool = np.arange(k)
        if k > MAX_POOL:  # a spread-out subset (with the best pair), then swaps over all
            pool = np.union1d(spread(cand.position, MAX_POOL), start)
            stats["placements_in_greedy"] = len(pool)
        if fusion == "best-pair":
            S, value, rounds = multistart(obj, cand.position, start, n, pool, STARTS)
        else:
            # all views cost ~100x a pair's E per point: the best-pair answer (fast) and the
            # greedy from the best pair, each refined by all-views swaps; the better one
            bp = SetObjective(ev, "best-pair", obj.site)
            S_bp, _, r0 = multistart(bp, cand.position, start, n, pool, STARTS)
            S1, v1, r1 = refine(obj, S_bp, pool)
            S2, v2, r2 = greedy(obj, start, n, pool)
            (S, value), rounds = min(((S1, v1), (S2, v2)), key=lambda t: t[1]), r0 + r1 + r2
        if len(pool) < k:
            S, value, r = refine(obj, S, np.arange(k))
            rounds += r
        S, value, swaps = prefer_spread(obj, cand.position, S, value, pool)
        stats["spread_swaps"] = swaps
        stats["refinement_rounds"] = rounds
        stats["method"] = "greedy + local refinement"
        stats["heuristic_value"] = value
        words = (len(M) + 63) // 64
        fits = k * k * words * 8 <= EXACT_BYTES
        if exact is None:
            exact = n == 3 and fusion == "best-pair" and fits
        if exact:
            if n != 3 or fusion != "best-pair":
                raise InputError("the exact search covers 3 cameras with best-pair fusion")
            S, value, st = exact_triple(obj, k, value, S)
            stats.update(st)
            stats["method"] = "exact (pruned triples)"
            stats["heuristic_gap"] = stats["heuristic_value"] / value - 1.0
            S, value, swaps = prefer_spread(obj, cand.position, S, value, np.arange(k))
            stats["spread_swaps"] += swaps
    if not np.isfinite(value):
        raise InputError(f"no set of {n} cameras measures every measurement location")
    stats["point_evaluations"] = obj.point_evaluations
    stats["seconds"] = time.perf_counter() - t0
    return np.asarray(S, dtype=int), float(value), stats

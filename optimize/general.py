r"""The general case of Sec. VI (Fig. 13): search all camera pairs over sampled regions.

1. Measurement locations ``M`` and placement locations ``C`` are sampled from the room's
   regions (boxes, unions of boxes, point files, mesh volumes; ``step`` in metres).
2. Placements that cannot see every measurement location past the obstacles are dropped
   (Sec. VI.A), and so are placements inside the measurement hull.
3. Each placement gets its axis and half view from the smallest cone containing ``M``
   (Sec. VI.B, exact, :mod:`optimize.cones`), and its mirror by Theorem 1 ("designed"), or,
   when the room fixes ``eccentricity`` (hardware mode), the fixed mirror if the cone fits
   in its view (``half <= phi_max(eps, tau_max)``), else the placement is infeasible.
4. Every unordered pair of feasible placements is a candidate; the criterion is the worst
   point error over ``M`` (E of Theorem 2, or a covariance measure), the pair with the
   smallest one wins. Pairs need not be symmetric and cameras may differ in height and eps.

Speed-ups, all exact (a pair is dropped only on a proven lower bound):

* for E, per placement ``G_max(c) = max_m |cM| / sqrt(R)``; since ``E >= max(G1, G2)`` at
  every point, a pair whose ``max(G_max)`` is not below the best so far cannot win, and only
  placements with ``G_max < best`` take part at all;
* longest baseline first: pairs are visited by decreasing baseline, so a good incumbent comes
  early;
* farthest point first + early stopping: each batch of pairs is evaluated on the points most
  likely to be worst first, and pairs whose partial maximum already reaches the incumbent
  are dropped before the remaining points are evaluated (any partial maximum is a lower
  bound of the full one).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from optimize import kernels
from optimize.cones import hull_vertices, smallest_cones
from optimize.covariance import CRITERIA as COV_CRITERIA
from optimize.covariance import ray_jacobians_world
from optimize.error_model import CameraArrays, ray_terms
from scenes.camera import (
    DEFAULT_RIM_RADIUS,
    eccentricity_for_view,
    focal_from_tau,
    phi_from_tau,
)
from scenes.errors import InputError
from scenes.triangulation import midpoint_jacobian

CRITERIA = ("E", *COV_CRITERIA)
#: default sample counts when a region has no ``step``
DEFAULT_MEASUREMENT_COUNT = 100
DEFAULT_PLACEMENT_COUNT = 1000


@dataclass
class Candidates:
    """Feasible placements with their cameras (all arrays over placements)."""

    position: np.ndarray  # (k, 3)
    axis: np.ndarray  # (k, 3)
    half: np.ndarray  # (k,) cone half-angle
    eps: np.ndarray  # (k,)
    phi_max: np.ndarray  # (k,) the mirror's half view (>= half)
    f: float | np.ndarray  # pinhole focal length, px (one, or (k,) with catalogue mirrors)
    dropped: dict = field(default_factory=dict)
    #: (k,) the lens half-angle and rim radius (m) of each mirror; None: the room's
    tau: np.ndarray | None = None
    rim: np.ndarray | None = None
    #: (k,) index into ``catalogue`` of each candidate's mirror (catalogue designs only)
    mirror: np.ndarray | None = None
    catalogue: tuple | None = None

    def focal(self) -> np.ndarray:
        """(k,) focal length of every candidate, px."""
        return np.broadcast_to(np.asarray(self.f, dtype=float), self.eps.shape).copy()

    def arrays(self, idx=slice(None)) -> CameraArrays:
        return CameraArrays(
            self.position[idx],
            self.axis[idx],
            self.eps[idx],
            self.focal()[idx],
            self.phi_max[idx],
        )


def sample_room(room, measurement_step=None, placement_step=None):
    """Measurement and placement samples of a room, (n_m, 3) and (n_c, 3), metres."""
    base = getattr(room, "base_dir", None)
    M = room.measurement.samples(
        measurement_step or room.measurement.step, base, DEFAULT_MEASUREMENT_COUNT
    )
    C = room.placement.samples(placement_step or room.placement.step, base, DEFAULT_PLACEMENT_COUNT)
    return M, C


def _segments_blocked(C, M, room) -> np.ndarray:
    """(k,) True where some segment placement -> measurement point crosses an obstacle."""
    from scenes.occlusion import Occluders

    occ = Occluders.of_room(room)
    if not occ:
        return np.zeros(len(C), dtype=bool)
    return occ.blocked(C, M).any(axis=1)


def candidates(room, M, C, mirrors=None) -> Candidates:
    """Feasible placements: visible past obstacles, a cone under 180 deg, a possible mirror.

    ``mirrors``: :class:`optimize.mirrors.MirrorSpec` (None: the default limits). Designed
    mirrors keep to its limits (:func:`optimize.mirrors.limit_eps`); with a catalogue each
    placement is one candidate per catalogue mirror whose view holds its cone. A room's
    fixed mirror (hardware mode) is the user's own and is taken as it is."""
    from optimize.mirrors import MirrorSpec, limit_eps

    mirrors = MirrorSpec() if mirrors is None else mirrors
    cam = room.camera
    tau = math.radians(cam.perspective_fov_deg) / 2.0
    f = focal_from_tau(cam.image_size, tau)
    dropped = {}
    blocked = _segments_blocked(C, M, room)
    dropped["occluded"] = int(blocked.sum())
    C = C[~blocked]
    H = hull_vertices(M)
    axis, half = smallest_cones(C, H)
    if cam.eccentricity is None and mirrors.catalogue is not None:
        return _catalogue_candidates(room, C, axis, half, mirrors.catalogue, dropped)
    rim = None
    if cam.eccentricity is None:
        eps_view = eccentricity_for_view(half, tau, check=False)
        rim0 = cam.mirror_rim_radius or DEFAULT_RIM_RADIUS
        eps, rims, reason = limit_eps(eps_view, tau, rim0, mirrors.limits)
        feasible = reason == ""
        dropped["no_mirror"] = int((reason == "no mirror").sum())
        dropped["eccentricity_below_limit"] = int((reason == "eccentricity below the limit").sum())
        dropped["mirror_size_outside_limits"] = int(
            (reason == "mirror size outside the limits").sum()
        )
        narrowed = feasible & (eps < eps_view)
        dropped["eccentricity_lowered_to_limits"] = int(narrowed.sum())  # kept, wider view
        phi_max = np.where(narrowed, phi_from_tau(np.where(feasible, eps, 2.0), tau), half)
        if np.any(feasible & (rims != rim0)):
            rim = rims[feasible]
    else:
        phim = float(phi_from_tau(cam.eccentricity, tau))
        eps = np.full(len(C), float(cam.eccentricity))
        phi_max = np.full(len(C), phim)
        feasible = np.isfinite(half) & (half <= phim)
        dropped["cone_exceeds_view"] = int((~feasible).sum())
    return Candidates(
        C[feasible],
        axis[feasible],
        half[feasible],
        eps[feasible],
        phi_max[feasible],
        f,
        dropped,
        rim=rim,
    )


def _catalogue_candidates(room, C, axis, half, catalogue, dropped) -> Candidates:
    """One candidate per (placement, catalogue mirror whose view holds the cone), placements
    in order, mirrors in catalogue order within each."""
    W = room.camera.image_size
    ok = np.stack([np.isfinite(half) & (half <= m.phi_max) for m in catalogue], axis=1)
    dropped["no_catalogue_mirror"] = int((~ok.any(axis=1)).sum())
    p, j = np.nonzero(ok)
    tau = np.array([m.tau_max for m in catalogue])[j]
    return Candidates(
        C[p],
        axis[p],
        half[p],
        np.array([m.eccentricity for m in catalogue])[j],
        np.array([m.phi_max for m in catalogue])[j],
        np.array([focal_from_tau(W, t) for t in tau]),
        dropped,
        tau=tau,
        rim=np.array([m.rim_radius for m in catalogue])[j],
        mirror=j,
        catalogue=tuple(catalogue),
    )


# ------------------------------------------------------------------ per-criterion evaluation
def _pair_e(G1, G2, c):
    """Theorem 2's E of a camera pair from G = |OP| / sqrt(R) of each ray and the cosine of
    the angle between the rays (the numpy form of ``_jit.pair_e``'s inner loop)."""
    s2 = 1.0 - c * c
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        E = np.sqrt((G1 * G1 + 2 * G1 * G2 * np.abs(c) + G2 * G2) / s2)
    # inf G (outside a view) times a zero cosine is NaN: every such pair is out
    return np.where((s2 > 1e-24) & (G1 < np.inf) & (G2 < np.inf), E, np.inf)


class _EvalE:
    """E of Theorem 2 from per-placement precomputations: directions D and G = r / sqrt(R)."""

    def __init__(self, cand: Candidates, M):
        # the rays and G of Theorem 2 exactly as point_errors takes them (one cone tolerance)
        (dx, dy, dz), G, inside = ray_terms(M[:, 0], M[:, 1], M[:, 2], cand.arrays())
        r = np.linalg.norm(M[None, :, :] - cand.position[:, None, :], axis=2)
        self.D = np.nan_to_num(np.stack([dx, dy, dz], axis=-1), nan=0.0)  # 0 where r = 0
        self.G = G
        with np.errstate(invalid="ignore", over="ignore"):
            # law of sines: sin(beta) <= baseline / |O_i M|, so E >= G |O_i M| / baseline
            self.H = np.where(inside, self.G * r, np.inf).max(axis=1)
        self.gmax = self.G.max(axis=1)
        self.Dx, self.Dy, self.Dz = (np.ascontiguousarray(self.D[..., a]) for a in range(3))
        self.G = np.ascontiguousarray(self.G)
        self.pos = np.ascontiguousarray(cand.position, dtype=float)
        self.power = 1  # E_w >= max(H_i, H_j) / baseline

    def reduce(self, kernel, i, j, cols, partial, bound):
        """The compiled :meth:`__call__` reduced by max with early exit (``_jit.pair_e``)."""
        g = (self.G, self.Dx, self.Dy, self.Dz, self.gmax, self.H, self.pos, self.power)
        return kernel(*g, i, j, cols, partial, bound)

    kernel = "pair_e"

    def __call__(self, i, j, cols):
        a, b = (i[:, None], cols[None, :]), (j[:, None], cols[None, :])
        c = self.Dx[a] * self.Dx[b] + self.Dy[a] * self.Dy[b] + self.Dz[a] * self.Dz[b]
        return _pair_e(self.G[a], self.G[b], c)

    def block(self, a, b, m):
        """E at point ``m`` for all (a x b) pairs by broadcasting, (len(a), len(b))."""
        G1, G2 = self.G[a, m][:, None], self.G[b, m][None, :]
        c = (
            self.Dx[a, m][:, None] * self.Dx[b, m][None, :]
            + self.Dy[a, m][:, None] * self.Dy[b, m][None, :]
            + self.Dz[a, m][:, None] * self.Dz[b, m][None, :]
        )
        return _pair_e(G1, G2, c)

    def order(self):
        return np.argsort(-np.nanmean(np.where(np.isfinite(self.G), self.G, np.nan), axis=0))


class _EvalCov:
    """A covariance measure from per-placement ray Jacobians B = A A^T (world).

    Bounds (exact, for the pruning): with unit rays meeting at ``P``, the mid-point Jacobian
    maps a change of ray 1 normal to the epipolar plane to ``r1 / 2`` times itself and one in
    the plane to ``r1 / sin(beta)`` along ray 2, so
    ``trace(J1 B1 J1^T) >= lambda_min(B1) r1^2 (1/4 + 1/sin^2 beta)`` (``lambda_min``: the
    smaller non-zero eigenvalue of ``B1``, the image-to-ray covariance), and likewise for
    camera 2. With ``sin(beta) <= 1`` and the law of sines ``sin(beta) <= |O1 O2| / r_i``:
    ``trace_w >= max(gmax_i, gmax_j)`` and ``trace_w >= max(H_i, H_j) / |O1 O2|^2`` per pair
    (``gmax = 1.25 max_m lambda_min r^2``, ``H = max_m lambda_min r^4``). ``maxeig`` and
    ``maxdiag`` are at least a third of the trace; ``det`` has no such bound (zeros).
    """

    kernel = "pair_cov"
    CODES: ClassVar[dict] = {"det": 0, "trace": 1, "maxeig": 2, "maxdiag": 3}

    def __init__(self, cand: Candidates, M, criterion):
        self.criterion = criterion
        A, D, ok = ray_jacobians_world(M, cand.arrays())
        self.D = D
        self.B = A @ np.swapaxes(A, -1, -2)
        self.ok = ok
        self.pos = cand.position
        self.power = 2
        self.gmax = np.zeros(len(cand.position))
        self.H = np.zeros(len(cand.position))
        if criterion != "det":
            AtA = np.swapaxes(A, -1, -2) @ A  # (k, m, 2, 2): its eigenvalues are B's non-zero
            p, q, t = AtA[..., 0, 0], AtA[..., 0, 1], AtA[..., 1, 1]
            with np.errstate(invalid="ignore"):
                lam = 0.5 * (p + t) - np.hypot(0.5 * (p - t), q)
                r2 = np.sum((M[None, :, :] - cand.position[:, None, :]) ** 2, axis=-1)
                h = np.where(ok & np.isfinite(lam), lam * r2, 0.0)
            # rounding margin: a bound may only prune what provably cannot win
            scale = (1.0 - 1e-9) * (1.0 if criterion == "trace" else 1.0 / 3.0)
            self.gmax = scale * 1.25 * h.max(axis=1)
            self.H = scale * (h * r2).max(axis=1)

    def reduce(self, kernel, i, j, cols, partial, bound):
        """The compiled :meth:`__call__` reduced by max with early exit (``_jit.pair_cov``)."""
        if not hasattr(self, "_c"):
            self._c = (
                np.ascontiguousarray(self.D),
                np.ascontiguousarray(self.B),
                np.ascontiguousarray(self.ok),
                self.gmax,
                self.H,
                np.ascontiguousarray(self.pos, dtype=float),
                self.power,
            )
        code = self.CODES[self.criterion]
        return kernel(*self._c, i, j, cols, code, partial, bound)

    def __call__(self, i, j, cols):
        d1, d2 = self.D[i][:, cols], self.D[j][:, cols]
        O1 = np.broadcast_to(self.pos[i][:, None, :], d1.shape)
        O2 = np.broadcast_to(self.pos[j][:, None, :], d2.shape)
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            J1, J2 = midpoint_jacobian(O1, d1, O2, d2)
            S = J1 @ self.B[i][:, cols] @ np.swapaxes(J1, -1, -2)
            S += J2 @ self.B[j][:, cols] @ np.swapaxes(J2, -1, -2)
        ok = self.ok[i][:, cols] & self.ok[j][:, cols]
        ok &= np.linalg.norm(np.cross(d1, d2), axis=-1) > 1e-12
        ok &= np.isfinite(S).all(axis=(-1, -2))
        S = np.where(ok[..., None, None], S, np.eye(3))
        if self.criterion == "det":
            v = np.linalg.det(S)
        elif self.criterion == "trace":
            v = np.trace(S, axis1=-2, axis2=-1)
        elif self.criterion == "maxeig":
            v = np.linalg.eigvalsh(S)[..., -1]
        else:
            v = np.diagonal(S, axis1=-2, axis2=-1).max(axis=-1)
        return np.where(ok, v, np.inf)

    def order(self):
        # farthest from the placements first: the worst-measured points are far ones
        dist = np.linalg.norm(self.D.sum(axis=0), axis=-1)  # long sums: similar directions
        return np.argsort(dist, kind="stable")


# ------------------------------------------------------------------ the search
@dataclass
class SearchResult:
    i: int
    j: int
    value: float
    candidates: Candidates
    stats: dict


def _symmetric_pairs(P, x0, tag=None):
    """Pairs mirrored in the plane x = x0 (same y and z, and the same ``tag``: a catalogue
    candidate's mirror), left member first."""
    tag = np.zeros(len(P), dtype=int) if tag is None else np.asarray(tag)
    key = {
        (*np.round([2 * x0 - p[0], p[1], p[2]], 6), int(t)): n
        for n, (p, t) in enumerate(zip(P, tag, strict=True))
    }
    ii, jj = [], []
    for n, p in enumerate(P):
        m = key.get((*np.round(p, 6), int(tag[n])))
        if m is not None and p[0] < 2 * x0 - p[0]:
            ii.append(n)
            jj.append(m)
    return np.array(ii, int), np.array(jj, int)


def _by_baseline(P, I, J):
    order = np.argsort(-np.linalg.norm(P[I] - P[J], axis=1), kind="stable")
    return I[order], J[order]


def _all_pairs_by_baseline(P, compiled: bool):
    """:func:`_by_baseline` of all pairs; with ``compiled``, pairs and baselines come from a
    kernel (numpy's bits and order, tested) instead of fancy indexing."""
    tri = kernels.get("triu_baselines") if compiled else None
    if tri is not None:
        try:
            I, J, L = tri(np.ascontiguousarray(P, dtype=float))
        except Exception as exc:
            kernels.failed(exc)
        else:
            order = np.argsort(-L, kind="stable")
            return I[order], J[order]
    return _by_baseline(P, *np.triu_indices(len(P), 1))


def _block_pass(ev, P, chunks, best, st, run, rows: int = 128):
    """All pairs of many placements, a block of rows against all later columns at a time.

    Placements are sorted by x. Per block: a band of columns too close to every row is cut
    by the baseline bound ``E_w >= max(H_i, H_j) / |O_i O_j|`` without being looked at; the
    rest get that bound and the ``G_max`` bound by broadcasting; only survivors are
    evaluated (worst points first, with early stopping).
    """
    order = np.argsort(P[:, 0], kind="stable")
    Ps = P[order]
    x = Ps[:, 0]
    gm, H = ev.gmax[order], ev.H[order]
    k = len(order)
    yz = float(np.sum((Ps[:, 1:].max(axis=0) - Ps[:, 1:].min(axis=0)) ** 2))
    for r0 in range(0, k - 1, rows):
        r1 = min(r0 + rows, k - 1)
        ri = np.arange(r0, r1)
        n_all = int((k - 1 - ri).sum())
        bst = best[0]
        rho = H[r0:r1].min() / bst if np.isfinite(bst) else 0.0
        gap = math.sqrt(max(rho * rho - yz, 0.0))
        c0 = max(r0 + 1, int(np.searchsorted(x, x[r0] + gap, side="left")))
        if c0 >= k:
            st["pruned_by_bound"] += n_all
            continue
        cols = np.arange(c0, k)
        # pairs (row, col) with col > row; those in the skipped band count as pruned
        keep = cols[None, :] > ri[:, None]
        n_tri = int(keep.sum())
        if np.isfinite(bst):
            B = np.linalg.norm(Ps[ri][:, None, :] - Ps[cols][None, :, :], axis=-1)
            keep &= np.maximum(H[ri][:, None], H[cols][None, :]) < bst * B
            keep &= np.maximum(gm[ri][:, None], gm[cols][None, :]) < bst
        st["pruned_by_bound"] += n_all - int(keep.sum())
        del n_tri
        a, b = order[ri], order[cols]
        partial = None
        if isinstance(ev, _EvalE) and np.isfinite(bst):
            # E at the first worst-first points by broadcasting (no index arrays)
            partial = np.zeros(keep.shape)
            for m in chunks[0].tolist() + chunks[1][:2].tolist():
                E = ev.block(a, b, m)
                st["point_evaluations"] += E.size
                partial = np.maximum(partial, E)
                before = int(keep.sum())
                keep &= partial < bst
                st["pruned_early"] += before - int(keep.sum())
        pr, pc = np.nonzero(keep)
        if len(pr):
            if partial is None:
                run(a[pr], b[pc])
            else:
                run(a[pr], b[pc], partial[pr, pc], skip_first=3)


def _block_pass_kernel(kernel, ev, P, pts, best, st) -> bool:
    """:func:`_block_pass` for E in one compiled call (``_jit.block_e``): the same pairs in
    the same order, cut by the same bounds (with the running incumbent), so the same winner.
    False if the kernel failed (nothing changed)."""
    order = np.argsort(P[:, 0], kind="stable")
    yz = float(np.sum((P[:, 1:].max(axis=0) - P[:, 1:].min(axis=0)) ** 2))
    args = (ev.G, ev.Dx, ev.Dy, ev.Dz, ev.gmax, ev.H, ev.pos, order.astype(np.int64), yz)
    try:
        count, cut, a, b, bound = kernel(*args, np.ascontiguousarray(pts, np.int64), best[0])
    except Exception as exc:
        kernels.failed(exc)
        return False
    st["point_evaluations"] += int(count)
    st["pruned_by_bound"] += int(cut)
    st["pruned_early"] += len(P) * (len(P) - 1) // 2 - int(cut) - (1 if a >= 0 else 0)
    if a >= 0:
        best[:] = [float(bound), int(a), int(b)]
    return True


def search_pairs(
    cand: Candidates,
    M,
    criterion: str = "E",
    prune: bool = True,
    symmetric_about: float | None = None,
    batch: int = 4096,
    block_threshold: int = 2000,
) -> SearchResult:
    """Exact minimum of the criterion's worst value over ``M`` among all candidate pairs.

    ``prune=False`` evaluates every pair on every point (the baseline of the benchmark);
    ``symmetric_about=x0`` restricts the pairs to mirror images in the plane x = x0.
    """
    t0 = time.perf_counter()
    k = len(cand.position)
    if k < 2:
        raise InputError(f"fewer than two feasible placements ({k}); dropped: {cand.dropped}")
    if criterion not in CRITERIA:
        raise InputError(f"unknown criterion {criterion!r} (one of {', '.join(CRITERIA)})")
    ev = _EvalE(cand, M) if criterion == "E" else _EvalCov(cand, M, criterion)
    pts = ev.order() if prune else np.arange(len(M))
    chunks = [pts[:1], pts[1:8], pts[8:40], pts[40:]] if prune else [pts]
    chunks = [c for c in chunks if len(c)]
    P = cand.position
    gmax = ev.gmax
    st = {"pairs": 0, "pruned_by_bound": 0, "pruned_early": 0, "point_evaluations": 0}
    best = [np.inf, -1, -1]

    # what the pruned numpy search would take (measured: ~0.7 us a pair for E; ~1 us a pair
    # and point for a covariance measure on a small room, less where the bounds bite): the
    # kernels are loaded only when that is more than loading them costs
    est = (7e-7 if criterion == "E" else 1e-6 * len(M)) * k * (k - 1) / 2
    kern = [kernels.get(ev.kernel, numpy_seconds=est) if prune else None]
    # the block pass evaluates ``chunks`` itself and then skips ``pts[:3]``: pts stays put
    reorder = [True]

    def run(I, J, partial0=None, skip_first=0):
        """Evaluate pairs (I, J); ``partial0``: E already known on the first ``skip_first``
        worst-first points."""
        if kern[0] is not None:
            # the kernel applies the bounds per pair with the running incumbent; batches
            # grow, so that the points get reordered by the early incumbents
            start, size = 0, batch // 8
            while start < len(I):
                i, j = I[start : start + size], J[start : start + size]
                p0 = np.zeros(len(i)) if partial0 is None else partial0[start : start + size]
                if not _run_kernel(i, j, p0, skip_first):  # it failed: numpy from here on
                    rest = None if partial0 is None else partial0[start:]
                    run(I[start:], J[start:], rest, skip_first)
                    return
                start, size = start + size, min(2 * size, 64 * batch)
            return
        for start in range(0, len(I), batch):
            i, j = I[start : start + batch], J[start : start + batch]
            partial = np.zeros(len(i)) if partial0 is None else partial0[start : start + batch]
            if prune and np.isfinite(best[0]):
                keep = np.maximum(gmax[i], gmax[j]) < best[0]
                if partial0 is None:  # (the block pass has applied the baseline bound)
                    L = np.linalg.norm(P[i] - P[j], axis=1)
                    keep &= np.maximum(ev.H[i], ev.H[j]) < best[0] * L**ev.power
                st["pruned_by_bound"] += int((~keep).sum())
                i, j, partial = i[keep], j[keep], partial[keep]
            for ci, cols in enumerate(chunks):
                if skip_first:
                    cols = cols[~np.isin(cols, pts[:skip_first])]
                if len(i) == 0:
                    break
                if len(cols) == 0:
                    continue
                partial = np.maximum(partial, ev(i, j, cols).max(axis=1))
                st["point_evaluations"] += len(i) * len(cols)
                if prune and ci < len(chunks) - 1 and np.isfinite(best[0]):
                    keep = partial < best[0]
                    st["pruned_early"] += int((~keep).sum())
                    i, j, partial = i[keep], j[keep], partial[keep]
            if len(partial):
                m = int(np.argmin(partial))
                if partial[m] < best[0]:
                    best[:] = [float(partial[m]), int(i[m]), int(j[m])]

    def _run_kernel(i, j, partial, skip_first):
        """One batch through the compiled kernel: pairs in order, each on the points
        worst-first until it reaches the incumbent (it cannot win) or ends below it (the
        new incumbent); the first pair attaining the minimum wins, as in the numpy path.
        False if the kernel failed (nothing was changed then)."""
        i = np.ascontiguousarray(i, dtype=np.int64)
        j = np.ascontiguousarray(j, dtype=np.int64)
        partial = np.array(partial, dtype=float)  # a copy: the kernel writes into it
        cols = np.ascontiguousarray(pts[skip_first:], dtype=np.int64)
        try:
            count, p, bound, full, cut = ev.reduce(kern[0], i, j, cols, partial, best[0])
        except Exception as exc:  # a kernel that cannot compile here: numpy from now on
            kernels.failed(exc)
            kern[0] = None
            return False
        st["point_evaluations"] += int(count)
        st["pruned_by_bound"] += int(cut)
        st["pruned_early"] += len(i) - int(full) - int(cut)
        if p >= 0:
            best[:] = [float(bound), int(i[p]), int(j[p])]
            if reorder[0] and not skip_first:
                # worst points of the incumbent first: near-optimal pairs share them (the
                # order changes the work, never the maximum)
                e_inc = ev(i[p : p + 1], j[p : p + 1], np.arange(len(M)))[0]
                pts[:] = np.argsort(-e_inc, kind="stable")
        return True

    if symmetric_about is not None:
        I, J = _by_baseline(P, *_symmetric_pairs(P, symmetric_about, cand.mirror))
        st["pairs"] = len(I)
        run(I, J)
    elif not prune or k <= block_threshold:
        I, J = _all_pairs_by_baseline(P, kern[0] is not None)
        st["pairs"] = len(I)
        run(I, J)
    else:
        # an incumbent from the longest baselines among a spread-out subset ...
        sub = np.unique(np.linspace(0, k - 1, 600).round().astype(int))
        I, J = np.triu_indices(len(sub), 1)
        run(*_by_baseline(P, sub[I], sub[J]))
        # ... refined around it: all pairs between the neighbourhoods of its two cameras
        for radius in (0.5, 0.1):
            if best[1] < 0:
                break
            ni = np.nonzero(np.linalg.norm(P - P[best[1]], axis=1) <= radius)[0]
            nj = np.nonzero(np.linalg.norm(P - P[best[2]], axis=1) <= radius)[0]
            ni, nj = ni[:: max(1, len(ni) // 400)], nj[:: max(1, len(nj) // 400)]
            I, J = np.meshgrid(ni, nj, indexing="ij")
            run(I.ravel(), J.ravel())
        st["incumbent"] = best[0]
        if best[1] >= 0:
            # worst points of the incumbent first: near-optimal pairs share them
            e_inc = ev(np.array([best[1]]), np.array([best[2]]), np.arange(len(M)))[0]
            pts[:] = np.argsort(-e_inc, kind="stable")
            chunks[:] = [c for c in (pts[:1], pts[1:8], pts[8:40], pts[40:]) if len(c)]
        st["pairs"] = k * (k - 1) // 2
        reorder[0] = False
        block = kernels.get("block_e") if kern[0] is not None and criterion == "E" else None
        if block is None or not _block_pass_kernel(block, ev, P, pts, best, st):
            _block_pass(ev, P, chunks, best, st, run)
    if not np.isfinite(best[0]):
        raise InputError("no camera pair sees every measurement location from two sides")
    stats = {
        "criterion": criterion,
        "measurement_samples": len(M),
        "placements_feasible": int(k),
        "placements_dropped": cand.dropped,
        **st,
        "seconds": time.perf_counter() - t0,
    }
    return SearchResult(best[1], best[2], best[0], cand, stats)

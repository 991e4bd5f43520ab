"""numba kernels (imported only through :func:`optimize.kernels.get`, never at import time).

Each kernel evaluates one numpy reference's expressions in the same order, per point in
registers; the references are named in each docstring.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_jit = nb.njit(cache=True, nogil=True, error_model="numpy")
_INF = math.inf


@_jit
def _ray(px, py, pz, ox, oy, oz, ax, ay, az, eps, f, cmax, tol):
    """One ray of ``error_model.ray_terms``: (ok, dx, dy, dz, G), branch-free so that the
    point loop vectorizes (NaN/inf at degenerate points are masked by ``ok``)."""
    vx = px - ox
    vy = py - oy
    vz = pz - oz
    r = math.sqrt(vx * vx + vy * vy + vz * vz)
    inv_r = 1.0 / r
    dx = vx * inv_r
    dy = vy * inv_r
    dz = vz * inv_r
    cphi = dx * ax + dy * ay + dz * az
    e2 = eps * eps
    den = 2.0 * eps + (e2 + 1.0) * cphi
    em = e2 - 1.0
    R = em * em * (e2 + 2.0 * eps * cphi + 1.0) / (den * den * den) * f * f
    ok = (r > 0.0) & (cphi >= cmax - tol) & (R > 0.0)
    return ok, dx, dy, dz, r / math.sqrt(R if ok else 1.0)


@_jit
def _errors_row(px, py, pz, o1x, o1y, o1z, a1x, a1y, a1z, e1, f1, m1, o2x, o2y, o2z, a2x,
                a2y, a2z, e2, f2, m2, sdA, tol, out):  # fmt: skip
    # scalar camera arguments: nothing in the loop may alias ``out``, so LLVM vectorizes it
    for m in range(px.shape[0]):
        ok1, ax, ay, az, G1 = _ray(
            px[m], py[m], pz[m], o1x, o1y, o1z, a1x, a1y, a1z, e1, f1, m1, tol
        )
        ok2, bx, by, bz, G2 = _ray(
            px[m], py[m], pz[m], o2x, o2y, o2z, a2x, a2y, a2z, e2, f2, m2, tol
        )
        cos_b = ax * bx + ay * by + az * bz
        cx = ay * bz - az * by
        cy = az * bx - ax * bz
        cz = ax * by - ay * bx
        sin_b = math.sqrt(cx * cx + cy * cy + cz * cz)
        num = G1 * G1 + 2.0 * G1 * G2 * abs(cos_b) + G2 * G2
        E = math.sqrt(num) * (sdA / sin_b)
        out[m] = E if (ok1 & ok2 & (sin_b > 0.0)) else _INF


@_jit
def point_errors(px, py, pz, c1, c2, sdA, tol, out):
    """E of Theorem 2 (``error_model.point_errors``); c1, c2: (K, 9) packed cameras
    (position, axis, eps, f, cos(phi_max)); out: (K, n)."""
    for k in range(out.shape[0]):
        a = c1[k]
        b = c2[k]
        # fmt: off
        _errors_row(px, py, pz, a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8],
                    b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7], b[8], sdA, tol, out[k])
        # fmt: on


@_jit
def _cut(a, b, gmax, H, pos, power, bound):
    """The per-placement bounds of ``general.search_pairs``: True where the pair (a, b)
    provably cannot go below ``bound`` (``max(gmax) >= bound`` or
    ``max(H) >= bound |O_a O_b|^power``)."""
    if max(gmax[a], gmax[b]) >= bound:
        return True
    dx = pos[a, 0] - pos[b, 0]
    dy = pos[a, 1] - pos[b, 1]
    dz = pos[a, 2] - pos[b, 2]
    L = math.sqrt(dx * dx + dy * dy + dz * dz)
    Lp = L if power == 1 else L * L
    return max(H[a], H[b]) >= bound * Lp


@_jit
def _e_at(G1, G2, c):
    """E of one pair at one point from G1, G2 and the cosine (``general._pair_e``)."""
    s2 = 1.0 - c * c
    if s2 > 1e-24 and G1 < _INF and G2 < _INF:
        return math.sqrt((G1 * G1 + 2 * G1 * G2 * abs(c) + G2 * G2) / s2)
    return _INF


@_jit
def pair_e(G, Dx, Dy, Dz, gmax, H, pos, power, i, j, cols, partial, bound):
    """``general._EvalE`` over pairs (i, j) and points ``cols``, reduced by max.

    ``partial`` (per pair) is raised to the maximum over ``cols``. A pair stops as soon as
    its maximum reaches the bound (it cannot win); a pair that finishes below the bound
    becomes the bound (a NaN bound does neither: all pairs on all points). Pairs that
    :func:`_cut` rules out are skipped. Returns (point evaluations, index of the last pair
    that lowered the bound or -1, the bound, how many pairs lowered it, how many were cut).
    """
    count = 0
    best = -1
    full = 0
    cut = 0
    for p in range(i.shape[0]):
        a = i[p]
        b = j[p]
        if _cut(a, b, gmax, H, pos, power, bound):
            cut += 1
            continue
        mx = partial[p]
        for q in range(cols.shape[0]):
            if mx >= bound:
                break
            m = cols[q]
            G1 = G[a, m]
            G2 = G[b, m]
            c = Dx[a, m] * Dx[b, m] + Dy[a, m] * Dy[b, m] + Dz[a, m] * Dz[b, m]
            count += 1
            E = _e_at(G1, G2, c)
            if E > mx:
                mx = E
        partial[p] = mx
        if mx < bound:
            full += 1
            bound = mx
            best = p
    return count, best, bound, full, cut


@_jit
def _midpoint_jacobian(d1, d2, w, J1, J2):
    """``scenes.triangulation.midpoint_jacobian`` at one point, same expression order."""
    a = d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2]
    b = d1[0] * d2[0] + d1[1] * d2[1] + d1[2] * d2[2]
    c = d2[0] * d2[0] + d2[1] * d2[1] + d2[2] * d2[2]
    p = d1[0] * w[0] + d1[1] * w[1] + d1[2] * w[2]
    q = d2[0] * w[0] + d2[1] * w[1] + d2[2] * w[2]
    den = a * c - b * b
    t1 = (b * q - c * p) / den
    t2 = (a * q - b * p) / den
    for col in range(3):
        da1 = 2 * d1[col]
        db1 = d2[col]
        dp1 = w[col]
        db2 = d1[col]
        dc2 = 2 * d2[col]
        dq2 = w[col]
        dden1 = c * da1 - 2 * b * db1
        dden2 = a * dc2 - 2 * b * db2
        dt1_1 = (q * db1 - c * dp1 - t1 * dden1) / den
        dt1_2 = (q * db2 + b * dq2 - p * dc2 - t1 * dden2) / den
        dt2_1 = (q * da1 - p * db1 - b * dp1 - t2 * dden1) / den
        dt2_2 = (a * dq2 - p * db2 - t2 * dden2) / den
        for row in range(3):
            eye = 1.0 if row == col else 0.0
            J1[row, col] = 0.5 * (d1[row] * dt1_1 + t1 * eye + d2[row] * dt2_1)
            J2[row, col] = 0.5 * (d1[row] * dt1_2 + d2[row] * dt2_2 + t2 * eye)


@_jit
def _sandwich_add(J, B, T, S, add):
    """S (+)= J B J^T, the products in numpy matmul's order ((J B) J^T)."""
    for r in range(3):
        for s in range(3):
            T[r, s] = J[r, 0] * B[0, s] + J[r, 1] * B[1, s] + J[r, 2] * B[2, s]
    for r in range(3):
        for s in range(3):
            v = T[r, 0] * J[s, 0] + T[r, 1] * J[s, 1] + T[r, 2] * J[s, 2]
            S[r, s] = S[r, s] + v if add else v


@_jit
def pair_cov(D, B, ok, gmax, H, pos, power, i, j, cols, crit, partial, bound):
    """``general._EvalCov`` over pairs and points, reduced by max (as :func:`pair_e`).

    ``D`` (k, m, 3) unit rays, ``B`` (k, m, 3, 3) ray covariances A A^T, ``ok`` (k, m)
    in-view flags, ``pos`` (k, 3); ``crit``: 0 det, 1 trace, 2 maxeig, 3 maxdiag.
    """
    count = 0
    best = -1
    full = 0
    cut = 0
    J1 = np.empty((3, 3))
    J2 = np.empty((3, 3))
    S1 = np.empty((3, 3))
    S = np.empty((3, 3))
    T = np.empty((3, 3))
    w = np.empty(3)
    for p in range(i.shape[0]):
        a = i[p]
        b = j[p]
        if _cut(a, b, gmax, H, pos, power, bound):
            cut += 1
            continue
        mx = partial[p]
        for k in range(3):
            w[k] = pos[a, k] - pos[b, k]
        for q in range(cols.shape[0]):
            if mx >= bound:
                break
            m = cols[q]
            count += 1
            v = _INF
            if ok[a, m] and ok[b, m]:
                d1 = D[a, m]
                d2 = D[b, m]
                cx = d1[1] * d2[2] - d1[2] * d2[1]
                cy = d1[2] * d2[0] - d1[0] * d2[2]
                cz = d1[0] * d2[1] - d1[1] * d2[0]
                if math.sqrt(cx * cx + cy * cy + cz * cz) > 1e-12:
                    _midpoint_jacobian(d1, d2, w, J1, J2)
                    _sandwich_add(J1, B[a, m], T, S1, False)
                    _sandwich_add(J2, B[b, m], T, S, False)
                    fin = True
                    for r in range(3):
                        for s in range(3):
                            S[r, s] = S1[r, s] + S[r, s]
                            fin = fin and math.isfinite(S[r, s])
                    if fin:
                        if crit == 1:
                            v = S[0, 0] + S[1, 1] + S[2, 2]
                        elif crit == 3:
                            v = max(S[0, 0], S[1, 1], S[2, 2])
                        elif crit == 0:
                            v = np.linalg.det(S)
                        else:
                            # maxeig >= maxdiag: a pair that already loses skips the solve
                            v = max(S[0, 0], S[1, 1], S[2, 2])
                            if not max(v, mx) >= bound:
                                v = np.linalg.eigvalsh(S)[-1]
            if v > mx:
                mx = v
        # the same early-exit bookkeeping as pair_e's (intentional: numba kernels cannot
        # take the criterion as a closure without compiling one kernel per criterion anyway)
        partial[p] = mx
        if mx < bound:
            full += 1
            bound = mx
            best = p
    return count, best, bound, full, cut


@_jit
def block_e(G, Dx, Dy, Dz, gmax, H, pos, order, yz, cols, bound):
    """``general._block_pass`` for E: every pair (order[r], order[c]), c > r, row-major, of
    placements sorted by x, each cut by the bounds of :func:`_cut` with the running bound or
    evaluated on ``cols`` with early exit (as :func:`pair_e`). For a row, columns nearer in
    x than ``sqrt((H_a / bound)^2 - yz)`` (``yz``: the squared y-z extent of all placements)
    are cut without being looked at: there ``|O_a O_b| <= H_a / bound``. The first points'
    values are copied into x-sorted rows first, so that the inner loop reads memory in order.

    Returns (point evaluations, pairs cut, best a, best b, the bound); best -1 if the bound
    was not lowered.
    """
    k = order.shape[0]
    npre = min(3, cols.shape[0])
    x = np.empty(k)
    ps = np.empty((k, 3))
    gm = np.empty(k)
    hs = np.empty(k)
    Gs = np.empty((npre, k))
    Xs = np.empty((npre, k))
    Ys = np.empty((npre, k))
    Zs = np.empty((npre, k))
    for r in range(k):
        a = order[r]
        x[r] = pos[a, 0]
        for t in range(3):
            ps[r, t] = pos[a, t]
        gm[r] = gmax[a]
        hs[r] = H[a]
        for q in range(npre):
            m = cols[q]
            Gs[q, r] = G[a, m]
            Xs[q, r] = Dx[a, m]
            Ys[q, r] = Dy[a, m]
            Zs[q, r] = Dz[a, m]
    count = 0
    cut = 0
    best_a = -1
    best_b = -1
    for r in range(k - 1):
        c0 = r + 1
        g2 = (hs[r] / bound) ** 2 - yz
        if g2 > 0.0:
            c1 = np.searchsorted(x, x[r] + math.sqrt(g2))
            if c1 > c0:
                cut += c1 - c0
                c0 = c1
        for c in range(c0, k):
            if _cut(r, c, gm, hs, ps, 1, bound):
                cut += 1
                continue
            mx = 0.0
            for q in range(npre):
                if mx >= bound:
                    break
                cc = Xs[q, r] * Xs[q, c] + Ys[q, r] * Ys[q, c] + Zs[q, r] * Zs[q, c]
                E = _e_at(Gs[q, r], Gs[q, c], cc)
                count += 1
                if E > mx:
                    mx = E
            if mx >= bound:
                continue
            a = order[r]
            b = order[c]
            for q in range(npre, cols.shape[0]):
                if mx >= bound:
                    break
                m = cols[q]
                cc = Dx[a, m] * Dx[b, m] + Dy[a, m] * Dy[b, m] + Dz[a, m] * Dz[b, m]
                E = _e_at(G[a, m], G[b, m], cc)
                count += 1
                if E > mx:
                    mx = E
            if mx < bound:
                bound = mx
                best_a = a
                best_b = b
    return count, cut, best_a, best_b, bound


@_jit
def triu_baselines(P):
    """All pairs a < b of placements ``P`` (k, 3), row-major as ``np.triu_indices(k, 1)``,
    with their baselines computed as ``np.linalg.norm(P[a] - P[b])`` does (same bits)."""
    k = P.shape[0]
    n = k * (k - 1) // 2
    I = np.empty(n, np.int64)
    J = np.empty(n, np.int64)
    L = np.empty(n)
    p = 0
    for a in range(k):
        for b in range(a + 1, k):
            dx = P[a, 0] - P[b, 0]
            dy = P[a, 1] - P[b, 1]
            dz = P[a, 2] - P[b, 2]
            I[p] = a
            J[p] = b
            L[p] = math.sqrt(dx * dx + dy * dy + dz * dz)
            p += 1
    return I, J, L


@_jit
def _av_f(M, g, nc, u0, u1, u2):
    """sum_i g_i |M_i u| (``multi.all_views_from_rays``'s ``f``)."""
    s = 0.0
    for i in range(nc):
        x0 = M[i, 0, 0] * u0 + M[i, 0, 1] * u1 + M[i, 0, 2] * u2
        x1 = M[i, 1, 0] * u0 + M[i, 1, 1] * u1 + M[i, 1, 2] * u2
        x2 = M[i, 2, 0] * u0 + M[i, 2, 1] * u1 + M[i, 2, 2] * u2
        s += g[i] * math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    return s


@_jit
def all_views(D, G, seen, lattice, steps, n_starts, max_cond, weighted, out):
    """E_av at every point (``multi.all_views_from_rays``, the numpy reference): D (N, n, 3),
    G (N, n), seen (N, n) bool, lattice (L, 3), weighted: rays weighted by
    ``multi.ray_weights`` (else alike) -> out (n,)."""
    N, n = G.shape
    L = lattice.shape[0]
    M = np.empty((N, 3, 3))
    Q = np.empty((N, 3, 3))
    g = np.empty(N)
    vals = np.empty(L)
    A = np.empty((3, 3))
    Ai = np.empty((3, 3))
    top = np.empty(n_starts, np.int64)
    for p in range(n):
        nc = 0
        A[:] = 0.0
        gmin = _INF
        for i in range(N):
            if seen[i, p] and G[i, p] > 0.0 and G[i, p] < gmin:
                gmin = G[i, p]
        for i in range(N):
            if seen[i, p]:
                gi = G[i, p] if G[i, p] < _INF else 0.0
                wt = 1.0
                if weighted:
                    wt = (gmin / gi) ** 2 if gi > 0.0 and gmin < _INF else 0.0
                for a in range(3):
                    for b in range(3):
                        q = ((1.0 if a == b else 0.0) - D[i, p, a] * D[i, p, b]) * wt
                        Q[nc, a, b] = q
                        A[a, b] += q
                g[nc] = gi
                nc += 1
        if nc < 2:
            out[p] = _INF
            continue
        w, V = np.linalg.eigh(A)
        if not (w[0] > 0.0 and w[2] / w[0] < max_cond):
            out[p] = _INF
            continue
        for a in range(3):
            for b in range(3):
                s = 0.0
                for c in range(3):
                    s += V[a, c] / w[c] * V[b, c]
                Ai[a, b] = s
        for i in range(nc):
            for a in range(3):
                for b in range(3):
                    s = 0.0
                    for c in range(3):
                        s += Q[i, a, c] * Ai[c, b]
                    M[i, a, b] = s
        best = 0.0
        for t in range(L):
            vals[t] = _av_f(M, g, nc, lattice[t, 0], lattice[t, 1], lattice[t, 2])
            if vals[t] > best:
                best = vals[t]
        # the n_starts largest values, the lowest index first on ties (a stable sort's order)
        for j in range(n_starts):
            top[j] = -1
            for t in range(L):
                taken = False
                for jj in range(j):
                    if top[jj] == t:
                        taken = True
                if not taken and (top[j] < 0 or vals[t] > vals[top[j]]):
                    top[j] = t
        for st in range(3 + n_starts):
            if st < 3:
                u0, u1, u2 = V[0, st], V[1, st], V[2, st]
            else:
                t = top[st - 3]
                u0, u1, u2 = lattice[t, 0], lattice[t, 1], lattice[t, 2]
            for _ in range(steps):
                v0 = 0.0
                v1 = 0.0
                v2 = 0.0
                for i in range(nc):
                    x0 = M[i, 0, 0] * u0 + M[i, 0, 1] * u1 + M[i, 0, 2] * u2
                    x1 = M[i, 1, 0] * u0 + M[i, 1, 1] * u1 + M[i, 1, 2] * u2
                    x2 = M[i, 2, 0] * u0 + M[i, 2, 1] * u1 + M[i, 2, 2] * u2
                    nx = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
                    wx = g[i] / nx if nx > 0.0 else 0.0
                    v0 += (M[i, 0, 0] * x0 + M[i, 1, 0] * x1 + M[i, 2, 0] * x2) * wx
                    v1 += (M[i, 0, 1] * x0 + M[i, 1, 1] * x1 + M[i, 2, 1] * x2) * wx
                    v2 += (M[i, 0, 2] * x0 + M[i, 1, 2] * x1 + M[i, 2, 2] * x2) * wx
                nv = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
                if nv > 0.0:
                    u0, u1, u2 = v0 / nv, v1 / nv, v2 / nv
            f = _av_f(M, g, nc, u0, u1, u2)
            if f > best:
                best = f
        out[p] = best


@_jit
def cover_bits(G, Dx, Dy, Dz, U, bits):
    """Bit ``p`` of ``bits[a, b]`` (and ``[b, a]``) set where the pair's E (``general._pair_e``,
    the same expression) is below ``U`` at point ``p`` (``multi._pair_bits``, the reference)."""
    k, m = G.shape
    w = bits.shape[2]
    for a in range(k):
        for b in range(a + 1, k):
            for p in range(m):
                g1 = G[a, p]
                g2 = G[b, p]
                c = Dx[a, p] * Dx[b, p] + Dy[a, p] * Dy[b, p] + Dz[a, p] * Dz[b, p]
                s2 = 1.0 - c * c
                if s2 > 1e-24 and g1 < _INF and g2 < _INF:
                    E = math.sqrt((g1 * g1 + 2 * g1 * g2 * abs(c) + g2 * g2) / s2)
                    if E < U:
                        bits[a, b, p >> 6] |= np.uint64(1) << np.uint64(p & 63)
            for t in range(w):
                bits[b, a, t] = bits[a, b, t]


@_jit
def cover_triples(bits, full, out):
    """Triples a < b < c whose three pairs' bits cover ``full``, in lexicographic order: the
    first ``len(out)`` are written to ``out``; returns how many there are
    (``multi.exact_triple``'s numpy loop, the reference)."""
    k = bits.shape[0]
    w = bits.shape[2]
    cap = out.shape[0]
    count = 0
    for a in range(k - 2):
        for b in range(a + 1, k - 1):
            for c in range(b + 1, k):
                ok = True
                for t in range(w):
                    if (bits[a, b, t] | bits[a, c, t] | bits[b, c, t]) != full[t]:
                        ok = False
                        break
                if ok:
                    if count < cap:
                        out[count, 0] = a
                        out[count, 1] = b
                        out[count, 2] = c
                    count += 1
    return count

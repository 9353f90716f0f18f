"""numba kernels of the single-layer assembly (private).

Imported by :mod:`.compiled` on first use only: importing this module imports
numba. Each kernel follows, step by step, the array form it replaces
(:mod:`.quadrature`, :mod:`.single_layer`), in the same order of operations
wherever that order is known (the far field, the pair classification, the sums
of the corrections), so that the two can be read side by side and agree to
round-off. The assembly is a short sequence of them: :func:`geometry`,
:func:`topology`, :func:`far_field` (all pairs), :func:`pair_lists` (the pairs
that need another rule), the rules of those pairs (the semi-analytic rule
:func:`sa_rule`, in :mod:`._semi_analytic` and imported here, :func:`gauss_rule`,
:func:`mid_rule`, the far rule they replace) and :func:`scatter` (their corrections,
summed). Few, self-contained
kernels on purpose: numba compiles each one apart (once, then it loads them from
its on-disk cache, :func:`swimmer_fmu._jit.njit`), at a cost of its own per kernel.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit as _jit
from ._semi_analytic import _LANES, sa_rule  # noqa: F401 (the assembly's kernels, one namespace)


@_jit
def _stokeslet(rx, ry, rz, K):
    """Unscaled Stokeslet K (3, 3) of r as :func:`.quadrature.stokeslet_blocks`."""
    r2 = rx * rx + ry * ry + rz * rz
    inv = 1.0 / math.sqrt(r2) if r2 > 0.0 else 0.0
    inv3 = inv * inv * inv          # numpy: inv**3 (pow), the same to an ulp
    K[0, 0] = rx * rx * inv3 + inv
    K[0, 1] = rx * ry * inv3
    K[0, 2] = rx * rz * inv3
    K[1, 0] = ry * rx * inv3
    K[1, 1] = ry * ry * inv3 + inv
    K[1, 2] = ry * rz * inv3
    K[2, 0] = rz * rx * inv3
    K[2, 1] = rz * ry * inv3
    K[2, 2] = rz * rz * inv3 + inv


@_jit
def mid_rule(nodes, tri, area, pi, pe, blocks):
    """Far (edge-midpoint) rule of the pairs (node ``pi[p]``, triangle ``pe[p]``),
    ``blocks`` (P, 3, 3, 3), as :func:`.quadrature.midpoint_pairs`."""
    K = np.empty((3, 3, 3))
    Y = np.empty((3, 3))
    for p in range(pi.shape[0]):
        x = nodes[pi[p]]
        for r in range(3):
            for c in range(3):
                Y[r, c] = nodes[tri[pe[p], r], c]
        for k in range(3):
            k1 = (k + 1) % 3
            _stokeslet(x[0] - 0.5 * (Y[k, 0] + Y[k1, 0]), x[1] - 0.5 * (Y[k, 1] + Y[k1, 1]),
                       x[2] - 0.5 * (Y[k, 2] + Y[k1, 2]), K[k])
        w = area[pe[p]] / 6.0
        for a in range(3):
            am = (a + 2) % 3
            for j in range(3):
                for k in range(3):
                    blocks[p, a, j, k] = w * (K[a, j, k] + K[am, j, k])


# rows of the Gauss rule's lane scratch (each _LANES long): the 18 sums (a * 6 + c,
# c the upper entries 00 01 02 11 12 22), the node, the vertices and the area
_GX = 18 * _LANES
_GY = 21 * _LANES
_GA = 30 * _LANES
_GROWS = 31


@_jit
def gauss_rule(nodes, tri, area, pi, pe, bary, wq, blocks):
    """Collapsed Gauss rule of the pairs (node ``pi[p]``, triangle ``pe[p]``),
    ``blocks`` (P, 3, 3, 3), as :func:`.quadrature.gauss_pairs`. Up to ``_LANES``
    pairs go side by side, each quantity a row of one scratch array, so that the
    Stokeslets of a point (square roots, divisions) and their sums run in vector
    lanes; each pair's sums still run over its points in order, and the Stokeslet
    is symmetric, so only its upper part is summed (the same bits as one pair at a
    time)."""
    nq = wq.shape[0]
    P = pi.shape[0]
    S = np.empty(_GROWS * _LANES)
    wa_q = np.empty(3)      # a point's weight times each shape function there
    for start in range(0, P, _LANES):
        L = min(_LANES, P - start)
        for l in range(L):
            p = start + l
            n = pi[p]
            for c in range(3):
                S[_GX + c * _LANES + l] = nodes[n, c]
            for r in range(3):
                v = tri[pe[p], r]
                for c in range(3):
                    S[_GY + (3 * r + c) * _LANES + l] = nodes[v, c]
            S[_GA + l] = area[pe[p]]
        for m in range(18):
            for l in range(L):
                S[m * _LANES + l] = 0.0
        for q in range(nq):
            b0 = bary[q, 0]
            b1 = bary[q, 1]
            b2 = bary[q, 2]
            for a in range(3):
                wa_q[a] = wq[q] * bary[q, a]
            for l in range(L):
                rx = S[_GX + l] - (b0 * S[_GY + l] + b1 * S[_GY + 3 * _LANES + l]
                                   + b2 * S[_GY + 6 * _LANES + l])
                ry = S[_GX + _LANES + l] - (b0 * S[_GY + _LANES + l]
                                            + b1 * S[_GY + 4 * _LANES + l]
                                            + b2 * S[_GY + 7 * _LANES + l])
                rz = S[_GX + 2 * _LANES + l] - (b0 * S[_GY + 2 * _LANES + l]
                                                + b1 * S[_GY + 5 * _LANES + l]
                                                + b2 * S[_GY + 8 * _LANES + l])
                r2 = rx * rx + ry * ry + rz * rz
                inv = 1.0 / math.sqrt(r2) if r2 > 0.0 else 0.0
                inv3 = inv * inv * inv
                k0 = rx * rx * inv3 + inv
                k1 = rx * ry * inv3
                k2 = rx * rz * inv3
                k3 = ry * ry * inv3 + inv
                k4 = ry * rz * inv3
                k5 = rz * rz * inv3 + inv
                ar = S[_GA + l]
                for a in range(3):
                    wa = ar * wa_q[a]
                    o = 6 * a * _LANES + l
                    S[o] += wa * k0
                    S[o + _LANES] += wa * k1
                    S[o + 2 * _LANES] += wa * k2
                    S[o + 3 * _LANES] += wa * k3
                    S[o + 4 * _LANES] += wa * k4
                    S[o + 5 * _LANES] += wa * k5
        for l in range(L):
            out = blocks[start + l]
            for a in range(3):
                o = 6 * a * _LANES + l
                out[a, 0, 0] = S[o]
                out[a, 0, 1] = out[a, 1, 0] = S[o + _LANES]
                out[a, 0, 2] = out[a, 2, 0] = S[o + 2 * _LANES]
                out[a, 1, 1] = S[o + 3 * _LANES]
                out[a, 1, 2] = out[a, 2, 1] = S[o + 4 * _LANES]
                out[a, 2, 2] = S[o + 5 * _LANES]


@_jit
def geometry(nodes, tri):
    """Areas (E,), centroids (E, 3) and centroid radii (E,) of the triangles, as
    :func:`swimmer_fmu.mesh.triangle_areas` and :func:`.single_layer.unscaled_single_layer`."""
    E = tri.shape[0]
    area = np.empty(E)
    cent = np.empty((E, 3))
    radii = np.empty(E)
    for e in range(E):
        i0, i1, i2 = tri[e, 0], tri[e, 1], tri[e, 2]
        ax = nodes[i1, 0] - nodes[i0, 0]
        ay = nodes[i1, 1] - nodes[i0, 1]
        az = nodes[i1, 2] - nodes[i0, 2]
        bx = nodes[i2, 0] - nodes[i0, 0]
        by = nodes[i2, 1] - nodes[i0, 1]
        bz = nodes[i2, 2] - nodes[i0, 2]
        cx = ay * bz - az * by
        cy = az * bx - ax * bz
        cz = ax * by - ay * bx
        area[e] = 0.5 * math.sqrt(cx * cx + cy * cy + cz * cz)
        for k in range(3):
            cent[e, k] = (nodes[i0, k] + nodes[i1, k] + nodes[i2, k]) / 3.0
        rmax = 0.0
        for a in range(3):
            ia = tri[e, a]
            dx = nodes[ia, 0] - cent[e, 0]
            dy = nodes[ia, 1] - cent[e, 1]
            dz = nodes[ia, 2] - cent[e, 2]
            r = math.sqrt(dx * dx + dy * dy + dz * dz)
            if a == 0 or r > rmax:
                rmax = r
        radii[e] = rmax
    return area, cent, radii


@_jit
def topology(tri, N, area):
    """The triangles of each node, ascending (CSR: ``ptr`` (N+1,), triangle ``elem``,
    local vertex ``loc``); the edges (M, 2), (u, v) with u < v in the order
    ``np.unique`` sorts them, and the edge of each triangle side k = (k, k+1)
    (E, 3), as :func:`.quadrature.edges_of`; the far-field weight of each edge
    midpoint (M,), ``A_T / 6`` summed in the order of :func:`.quadrature.midpoint_weights`."""
    E = tri.shape[0]
    ptr = np.zeros(N + 1, np.int64)
    for e in range(E):
        for a in range(3):
            ptr[tri[e, a] + 1] += 1
    for i in range(N):
        ptr[i + 1] += ptr[i]
    fill = ptr[:-1].copy()
    elem = np.empty(3 * E, np.int64)
    loc = np.empty(3 * E, np.int64)
    for e in range(E):
        for a in range(3):
            i = tri[e, a]
            elem[fill[i]] = e
            loc[fill[i]] = a
            fill[i] += 1
    nb = np.empty(3 * E, np.int64)          # neighbours v > u of each node u, sorted
    eptr = np.zeros(N + 1, np.int64)
    cnt = 0
    for u in range(N):
        start = cnt
        for s in range(ptr[u], ptr[u + 1]):
            for o in range(1, 3):
                v = tri[elem[s], (loc[s] + o) % 3]
                pos = cnt
                for t in range(start, cnt):
                    if nb[t] >= v:
                        pos = t
                        break
                if v <= u or (pos < cnt and nb[pos] == v):
                    continue
                for t in range(cnt, pos, -1):
                    nb[t] = nb[t - 1]
                nb[pos] = v
                cnt += 1
        eptr[u + 1] = cnt
    edges = np.empty((cnt, 2), np.int64)
    for u in range(N):
        for t in range(eptr[u], eptr[u + 1]):
            edges[t, 0] = u
            edges[t, 1] = nb[t]
    side = np.empty((E, 3), np.int64)
    w_edge = np.zeros(cnt)
    for e in range(E):
        for k in range(3):
            u = min(tri[e, k], tri[e, (k + 1) % 3])
            v = max(tri[e, k], tri[e, (k + 1) % 3])
            for t in range(eptr[u], eptr[u + 1]):
                if nb[t] == v:
                    side[e, k] = t
            w_edge[side[e, k]] += area[e] / 6.0
    return ptr, elem, loc, edges, side, w_edge


@_jit
def far_field(nodes, edges, w_edge, out):
    """Far field of all pairs into ``out`` (N, 3, N, 3), ``out[b, k, i, j] = G[3i+j, 3b+k]``:
    ``sum_m w_m K_jk(x_i - m)`` over the edges m at b in ascending order, as
    :func:`.quadrature.far_field_rows` sums them (sparse product).
    The Stokeslets of an edge's midpoint at all nodes are evaluated once (a pass
    whose square roots and divisions run in vector lanes) and added to the column
    blocks of both its ends; the edges go in ascending order, so every block sums
    its own edges in that order."""
    N = nodes.shape[0]
    M = edges.shape[0]
    K = np.empty((6, N))
    for b in range(N):
        for k in range(3):
            for i in range(N):
                for j in range(3):
                    out[b, k, i, j] = 0.0
    for m in range(M):
        u = edges[m, 0]
        v = edges[m, 1]
        wm = w_edge[m]
        mx = 0.5 * (nodes[u, 0] + nodes[v, 0])
        my = 0.5 * (nodes[u, 1] + nodes[v, 1])
        mz = 0.5 * (nodes[u, 2] + nodes[v, 2])
        for i in range(N):
            dx = nodes[i, 0] - mx
            dy = nodes[i, 1] - my
            dz = nodes[i, 2] - mz
            r2 = dx * dx
            r2 += dy * dy
            r2 += dz * dz
            r = math.sqrt(r2)
            inv = 1.0 / r if r > 0.0 else 0.0
            inv3 = inv * inv
            inv3 *= inv
            cx = dx * inv3
            cy = dy * inv3
            cz = dz * inv3
            K[0, i] = cx * dx + inv
            K[1, i] = cx * dy
            K[2, i] = cx * dz
            K[3, i] = cy * dy + inv
            K[4, i] = cy * dz
            K[5, i] = cz * dz + inv
        for e in range(2):
            blk = out[u] if e == 0 else out[v]
            for i in range(N):
                k01 = wm * K[1, i]
                k02 = wm * K[2, i]
                k12 = wm * K[4, i]
                blk[0, i, 0] += wm * K[0, i]
                blk[0, i, 1] += k01
                blk[0, i, 2] += k02
                blk[1, i, 0] += k01
                blk[1, i, 1] += wm * K[3, i]
                blk[1, i, 2] += k12
                blk[2, i, 0] += k02
                blk[2, i, 1] += k12
                blk[2, i, 2] += wm * K[5, i]


@_jit
def pair_lists(nodes, tri, cent, r2n, r2f, ptr, elem, loc):
    """The pairs that need a rule other than the far one, row by row, as
    :func:`.quadrature.classify_pairs` finds them (same distances, same tests):
    semi-analytic pairs ``(si, se, sv)`` (per row the singular ones, ``sv`` the
    local vertex, then the near ones, eta < eta_near, ``sv`` -1; triangles
    ascending) and Gauss pairs ``(gi, ge)`` (eta < eta_far)."""
    N = nodes.shape[0]
    E = tri.shape[0]
    cls = np.zeros((N, E), np.int8)           # 2 near, 3 Gauss, 0 far or singular
    n_sa = ptr[N]
    n_g = 0
    for i in range(N):
        for e in range(E):
            d2 = 0.0
            for k in range(3):
                t = nodes[i, k] - cent[e, k]
                d2 += t * t
            if d2 < r2f[e] and tri[e, 0] != i and tri[e, 1] != i and tri[e, 2] != i:
                if d2 < r2n[e]:
                    cls[i, e] = 2
                    n_sa += 1
                else:
                    cls[i, e] = 3
                    n_g += 1
    si = np.empty(n_sa, np.int64)
    se = np.empty(n_sa, np.int64)
    sv = np.empty(n_sa, np.int64)
    gi = np.empty(n_g, np.int64)
    ge = np.empty(n_g, np.int64)
    ca = 0
    cg = 0
    for i in range(N):
        for t in range(ptr[i], ptr[i + 1]):
            si[ca], se[ca], sv[ca] = i, elem[t], loc[t]
            ca += 1
        for e in range(E):
            if cls[i, e] == 2:
                si[ca], se[ca], sv[ca] = i, e, -1
                ca += 1
            elif cls[i, e] == 3:
                gi[cg], ge[cg] = i, e
                cg += 1
    return si, se, sv, gi, ge


@_jit
def _add_row_pairs(tri, pi, pe, blocks, mblocks, c, i, corr, used):
    """Add to ``corr`` the corrections of the pairs of row i from the cursor c on;
    return the cursor after them."""
    while c < pi.shape[0] and pi[c] == i:
        for a in range(3):
            b = tri[pe[c], a]
            used[b] = True
            for j in range(3):
                for k in range(3):
                    corr[b, j, k] += blocks[c, a, j, k] - mblocks[c, a, j, k]
        c += 1
    return c


@_jit
def scatter(tri, si, se, bs, ms, gi, ge, bg, mg, out):
    """Add the corrections (accurate rule ``bs``, ``bg`` minus far rule ``ms``, ``mg``)
    to ``out`` (layout of :func:`far_field`), summed per (row, column) node in the
    order of :func:`.single_layer._add_blocks` (semi-analytic pairs in their order,
    then Gauss pairs)."""
    N = out.shape[0]
    corr = np.zeros((N, 3, 3))
    used = np.zeros(N, np.bool_)
    ca = 0
    cg = 0
    for i in range(N):
        ca = _add_row_pairs(tri, si, se, bs, ms, ca, i, corr, used)
        cg = _add_row_pairs(tri, gi, ge, bg, mg, cg, i, corr, used)
        for b in range(N):
            if used[b]:
                used[b] = False
                for k in range(3):
                    for j in range(3):
                        out[b, k, i, j] += corr[b, j, k]
                        corr[b, j, k] = 0.0

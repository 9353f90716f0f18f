"""numba kernels of the single-layer assembly (private).

Imported by :mod:`.compiled` on first use only: importing this module imports
numba. Each kernel follows, step by step, the array form it replaces
(:mod:`.quadrature`, :mod:`.single_layer`), in the same order of operations
wherever that order is known (the far field, the pair classification, the sums
of the corrections), so that the two can be read side by side and agree to
round-off. The assembly is a short sequence of them: :func:`geometry`,
:func:`topology`, :func:`far_field` (all pairs), :func:`pair_lists` (the pairs
that need another rule), the rules of those pairs (:func:`sa_rule`,
:func:`gauss_rule`, :func:`mid_rule`, the far rule they replace) and
:func:`scatter` (their corrections, summed). Few, self-contained
kernels on purpose: numba compiles each one apart (once, then it loads them from
its on-disk cache, :func:`swimmer_fmu._jit.njit`), at a cost of its own per kernel.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit as _jit



@_jit
def sa_rule(nodes, tri, pi, pe, pv, g, gw, blocks):
    """Semi-analytic rule for the pairs (node ``pi[p]``, triangle ``pe[p]``):
    ``blocks[p, a, j, k]`` (P, 3, 3, 3); ``pv[p]`` the local vertex at the node for
    singular pairs, else -1. The steps of
    :func:`.quadrature.semi_analytic_pairs_array` (plane frame, angular points,
    radial moments, accumulation), one pair at a time, with the same points and
    formulas; per point it takes sinh and cosh from one exp, the radial moments
    from a few reciprocals and ``asinh(D / z)`` as a log1p of quantities at hand
    (the same values to a few ulp).

    Two changes of order make it fast, both exact in exact arithmetic:

    - the 2 x ``nq`` points of an edge go through short passes over arrays (the
      points, their exps, the square roots and divisions, their log1p's), so
      that the square roots and divisions of a pass run in vector lanes and the
      calls to exp and log1p do not wait on them;
    - the point sums are moments of the point-to-source vector ``d``
      (``sum w K3 d d^T``, ``sum w K4 d d d`` and lower ones; the symmetric ones
      on their upper parts), and each shape function's block is formed from
      them once per pair: ``phi_a(d) = alpha_a + grad_a . d`` is linear in d,
      so its sum is ``alpha_a`` times a moment plus ``grad_a`` times the next.

    The blocks differ from the array form's in the last bits only (measured
    within 2e-15 of the largest on the demo film).
    """
    nq = g.shape[0]
    w = np.empty((16, 3))
    Y = np.empty((3, 3))
    grad = w[0:3]
    v_nd = w[3:6]
    alpha = w[6]
    nv = w[7]
    pp = w[8]
    a_ = w[9]
    f = w[10]
    d = w[11]
    s_iso = w[12]
    s_nn = w[13]
    lohi = w[14]
    np2 = 2 * nq
    sq = np.empty(np2)
    wsq = np.empty(np2)
    exq = np.empty(np2)
    wtq = np.empty(np2)
    dq = np.empty((3, np2))
    D2q = np.empty(np2)
    Dq = np.empty(np2)
    ssq = np.empty(np2)
    I1q = np.empty(np2)
    tq = np.empty(np2)
    lq = np.zeros(np2)
    mom = np.empty(3)
    V2 = np.empty(3)
    V3 = np.empty(3)
    W1 = np.empty(3)
    M1 = np.empty((3, 3))
    M2 = np.empty((3, 3))
    T3 = np.empty((3, 3, 3))
    T3f = np.empty((3, 3, 3))
    for p in range(pi.shape[0]):
        x = nodes[pi[p]]
        vk = pv[p]
        out = blocks[p]
        for r in range(3):
            for c in range(3):
                Y[r, c] = nodes[tri[pe[p], r], c]
        e1x = Y[1, 0] - Y[0, 0]
        e1y = Y[1, 1] - Y[0, 1]
        e1z = Y[1, 2] - Y[0, 2]
        e2x = Y[2, 0] - Y[0, 0]
        e2y = Y[2, 1] - Y[0, 1]
        e2z = Y[2, 2] - Y[0, 2]
        cx = e1y * e2z - e1z * e2y
        cy = e1z * e2x - e1x * e2z
        cz = e1x * e2y - e1y * e2x
        A2 = math.sqrt(cx * cx + cy * cy + cz * cz)
        nv[0] = cx / A2
        nv[1] = cy / A2
        nv[2] = cz / A2
        zs = ((x[0] - Y[0, 0]) * nv[0] + (x[1] - Y[0, 1]) * nv[1]
              + (x[2] - Y[0, 2]) * nv[2])
        for j in range(3):
            pp[j] = x[j] - zs * nv[j]
        scale = math.sqrt(A2)
        if abs(zs) <= 1e-12 * scale:
            zs = 0.0
        if vk >= 0:
            zs = 0.0
            for j in range(3):
                pp[j] = x[j]
        z = abs(zs)
        iz = 1.0 / z if z > 0.0 else 0.0
        sgn = 0.0 if zs == 0.0 else (1.0 if zs > 0.0 else -1.0)
        for a in range(3):
            b = (a + 1) % 3
            c = (a + 2) % 3
            tx = Y[c, 0] - Y[b, 0]
            ty = Y[c, 1] - Y[b, 1]
            tz = Y[c, 2] - Y[b, 2]
            grad[a, 0] = (nv[1] * tz - nv[2] * ty) / A2
            grad[a, 1] = (nv[2] * tx - nv[0] * tz) / A2
            grad[a, 2] = (nv[0] * ty - nv[1] * tx) / A2
            alpha[a] = 1.0 + (grad[a, 0] * (pp[0] - Y[a, 0])
                              + grad[a, 1] * (pp[1] - Y[a, 1])
                              + grad[a, 2] * (pp[2] - Y[a, 2]))
            # the moments of the pair, summed over its edges and points
            mom[a] = 0.0
            V2[a] = 0.0
            V3[a] = 0.0
            W1[a] = 0.0
            for j in range(3):
                M1[a, j] = 0.0
                M2[a, j] = 0.0
                for k in range(3):
                    T3[a, j, k] = 0.0
        for kk in range(3):
            if vk >= 0 and kk != (vk + 1) % 3:
                continue
            k1 = (kk + 1) % 3
            for j in range(3):
                a_[j] = Y[kk, j] - pp[j]
                f[j] = Y[k1, j] - Y[kk, j]
            bx = a_[0] + f[0]
            by = a_[1] + f[1]
            bz = a_[2] + f[2]
            J = ((a_[1] * bz - a_[2] * by) * nv[0] + (a_[2] * bx - a_[0] * bz) * nv[1]
                 + (a_[0] * by - a_[1] * bx) * nv[2])
            aa = f[0] * f[0] + f[1] * f[1] + f[2] * f[2]
            sa = math.sqrt(aa)
            wstar = -(a_[0] * f[0] + a_[1] * f[1] + a_[2] * f[2]) / aa
            h2 = (a_[0] * a_[0] + a_[1] * a_[1] + a_[2] * a_[2]) - wstar * wstar * aa
            deg = abs(J) <= 1e-12 * A2
            hmin = math.sqrt(max(h2, 0.0))
            if deg or hmin <= 1e-14 * sa:
                hmin = sa
            if deg:
                continue            # zero weight: no contribution
            wc = min(max(wstar, 0.0), 1.0)
            cc = sa / hmin
            icc = 1.0 / cc
            s0 = math.asinh(cc * (0.0 - wstar))
            sc = math.asinh(cc * (wc - wstar))
            s1 = math.asinh(cc * (1.0 - wstar))
            lohi[0] = s0
            lohi[1] = sc
            lohi[2] = s1
            # the 2 nq points of the two pieces, in passes over arrays
            for piece in range(2):
                lo = lohi[piece]
                span = lohi[piece + 1] - lo
                for q in range(nq):
                    sq[piece * nq + q] = lo + span * g[q]
                    wsq[piece * nq + q] = span * gw[q]
            for q in range(np2):
                exq[q] = math.exp(sq[q])
            for q in range(np2):
                ex = exq[q]
                iex = 1.0 / ex
                wq = wstar + 0.5 * (ex - iex) * icc
                wtq[q] = wsq[q] * (0.5 * (ex + iex)) * icc * J
                dx = a_[0] + wq * f[0]
                dy = a_[1] + wq * f[1]
                dz = a_[2] + wq * f[2]
                dq[0, q] = dx
                dq[1, q] = dy
                dq[2, q] = dz
                D2 = dx * dx + dy * dy + dz * dz
                D2 = D2 if D2 > 0.0 else 1.0
                D = math.sqrt(D2)
                ss = math.sqrt(z * z + D2)
                D2q[q] = D2
                Dq[q] = D
                ssq[q] = ss
                I1q[q] = 1.0 / (ss + z)
                # asinh(D / z) = log1p(D / z (1 + D / (s + z))), as s - z = D^2 / (s + z):
                # asinh without its own square root, accurate for small D / z too
                tq[q] = D * iz * (1.0 + D * I1q[q])
            if z > 0.0:
                for q in range(np2):
                    lq[q] = math.log1p(tq[q])
            for q in range(np2):
                wt = wtq[q]
                D2 = D2q[q]
                D = Dq[q]
                ss = ssq[q]
                I1 = I1q[q]
                d[0] = dq[0, q]
                d[1] = dq[1, q]
                d[2] = dq[2, q]
                iD2 = 1.0 / D2
                iss = 1.0 / ss
                zI0 = z * lq[q] / D if z > 0.0 else 0.0
                L = z * zI0
                I2 = (ss - L) * (0.5 * iD2)
                z2K1 = z * iss * I1
                z2K2 = (L - z * z * iss) * iD2
                zK2 = (zI0 - z * iss) * iD2
                K3 = iss * I1 * I1
                zK3 = z * K3
                K4 = (ss + 2.0 * z * z * iss - 3.0 * L) * (0.5 * iD2 * iD2)
                c2 = wt * I2
                c4 = wt * z2K2
                c5 = wt * zK2
                c6 = wt * zK3
                c7 = wt * K3
                c8 = wt * K4
                mom[0] += wt * I1
                mom[1] += wt * z2K1
                for j in range(3):
                    V2[j] += c2 * d[j]
                    V3[j] += c4 * d[j]
                    W1[j] += c5 * d[j]
                    for k in range(j, 3):
                        djk = d[j] * d[k]
                        M1[j, k] += c6 * djk
                        M2[j, k] += c7 * djk
                        for m in range(k, 3):
                            T3[j, k, m] += c8 * djk * d[m]
        # the symmetric moments from their upper parts, then each shape function's
        # block: sum w (alpha_a + grad_a . d) K d d^T = alpha_a M2 + grad_a . T3
        for j in range(3):
            for k in range(j):
                M1[j, k] = M1[k, j]
                M2[j, k] = M2[k, j]
        for j in range(3):
            for k in range(3):
                for m in range(3):
                    a0, a1, a2 = j, k, m
                    if a0 > a1:
                        a0, a1 = a1, a0
                    if a1 > a2:
                        a1, a2 = a2, a1
                    if a0 > a1:
                        a0, a1 = a1, a0
                    T3f[j, k, m] = T3[a0, a1, a2]
        for a in range(3):
            al = alpha[a]
            s_iso[a] = al * mom[0] + (grad[a, 0] * V2[0] + grad[a, 1] * V2[1] + grad[a, 2] * V2[2])
            s_nn[a] = al * mom[1] + (grad[a, 0] * V3[0] + grad[a, 1] * V3[1] + grad[a, 2] * V3[2])
            for j in range(3):
                v_nd[a, j] = -sgn * (al * W1[j] + (grad[a, 0] * M1[0, j] + grad[a, 1] * M1[1, j]
                                                   + grad[a, 2] * M1[2, j]))
                for k in range(3):
                    out[a, j, k] = al * M2[j, k] + (grad[a, 0] * T3f[0, j, k]
                                                    + grad[a, 1] * T3f[1, j, k]
                                                    + grad[a, 2] * T3f[2, j, k])
        for a in range(3):
            for j in range(3):
                for k in range(3):
                    out[a, j, k] += (s_nn[a] * nv[j] * nv[k] + v_nd[a, j] * nv[k]
                                     + nv[j] * v_nd[a, k])
                out[a, j, j] += s_iso[a]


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


@_jit
def gauss_rule(nodes, tri, area, pi, pe, bary, wq, blocks):
    """Collapsed Gauss rule of the pairs (node ``pi[p]``, triangle ``pe[p]``),
    ``blocks`` (P, 3, 3, 3), as :func:`.quadrature.gauss_pairs`: the Stokeslets
    of a pair's points first (a pass whose square roots and divisions run in
    vector lanes), then their sums, point by point in order; the Stokeslet is
    symmetric, so only its upper part is summed (the same bits)."""
    nq = wq.shape[0]
    Y = np.empty((3, 3))
    Kq = np.empty((6, nq))
    for p in range(pi.shape[0]):
        x = nodes[pi[p]]
        for r in range(3):
            for c in range(3):
                Y[r, c] = nodes[tri[pe[p], r], c]
        ar = area[pe[p]]
        out = blocks[p]
        for q in range(nq):
            rx = x[0] - (bary[q, 0] * Y[0, 0] + bary[q, 1] * Y[1, 0] + bary[q, 2] * Y[2, 0])
            ry = x[1] - (bary[q, 0] * Y[0, 1] + bary[q, 1] * Y[1, 1] + bary[q, 2] * Y[2, 1])
            rz = x[2] - (bary[q, 0] * Y[0, 2] + bary[q, 1] * Y[1, 2] + bary[q, 2] * Y[2, 2])
            # as _stokeslet
            r2 = rx * rx + ry * ry + rz * rz
            inv = 1.0 / math.sqrt(r2) if r2 > 0.0 else 0.0
            inv3 = inv * inv * inv
            Kq[0, q] = rx * rx * inv3 + inv
            Kq[1, q] = rx * ry * inv3
            Kq[2, q] = rx * rz * inv3
            Kq[3, q] = ry * ry * inv3 + inv
            Kq[4, q] = ry * rz * inv3
            Kq[5, q] = rz * rz * inv3 + inv
        for a in range(3):
            s00 = s01 = s02 = s11 = s12 = s22 = 0.0
            for q in range(nq):
                wa = ar * (wq[q] * bary[q, a])
                s00 += wa * Kq[0, q]
                s01 += wa * Kq[1, q]
                s02 += wa * Kq[2, q]
                s11 += wa * Kq[3, q]
                s12 += wa * Kq[4, q]
                s22 += wa * Kq[5, q]
            out[a, 0, 0] = s00
            out[a, 0, 1] = out[a, 1, 0] = s01
            out[a, 0, 2] = out[a, 2, 0] = s02
            out[a, 1, 1] = s11
            out[a, 1, 2] = out[a, 2, 1] = s12
            out[a, 2, 2] = s22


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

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



_LANES = 64
# the rows of the lanes' scratch (each _LANES long): the 33 moment sums (rows 0-32),
# then the lanes' quantities of the current edge and point
(_Z, _IZ, _AX, _AY, _AZ, _FX, _FY, _FZ, _J, _WS, _ICC, _LO, _SP, _EX, _WT, _DX, _DY, _DZ,
 _D2, _D, _SS, _I1, _T, _LQ) = ((33 + i) * _LANES for i in range(24))
_ROWS = 33 + 24


@_jit
def sa_rule(nodes, tri, pi, pe, pv, g, gw, blocks):
    """Semi-analytic rule for the pairs (node ``pi[p]``, triangle ``pe[p]``):
    ``blocks[p, a, j, k]`` (P, 3, 3, 3); ``pv[p]`` the local vertex at the node for
    singular pairs, else -1. The steps of
    :func:`.quadrature.semi_analytic_pairs_array` (plane frame, angular points,
    radial moments, accumulation) with the same points and formulas; per point it
    takes sinh and cosh from one exp, the radial moments from a few reciprocals and
    ``asinh(D / z)`` as a log1p of quantities at hand (the same values to a few ulp).

    Three changes of order make it fast, all exact in exact arithmetic and the last
    one exact in floating point too:

    - the point sums are moments of the point-to-source vector ``d``
      (``sum w K3 d d^T``, ``sum w K4 d d d`` and lower ones; the symmetric ones
      on their upper parts), and each shape function's block is formed from
      them once per pair: ``phi_a(d) = alpha_a + grad_a . d`` is linear in d,
      so its sum is ``alpha_a`` times a moment plus ``grad_a`` times the next;
    - a first pass sets up every pair (its plane frame and the edges that
      contribute: all three, the one opposite the node for a singular pair, none
      of zero weight), and the points are then taken for up to ``_LANES`` pairs at
      once, pairs with the same number of edges side by side: each quantity of a
      point is a row of the lanes' scratch, so that the passes without calls
      (square roots, divisions, the moment sums) run in vector lanes and the
      passes of exp and log1p do not wait on them;
    - each pair's sums still run over its edges and points in the order of the
      one-pair-at-a-time loop, lane by lane, so the blocks are the bits that loop
      gave (measured: equal on every pair of the demo and default films).

    The blocks differ from the array form's in the last bits only (measured
    within 2e-15 of the largest on the demo film).
    """
    nq = g.shape[0]
    np2 = 2 * nq
    P = pi.shape[0]
    # ---- pass 1: each pair's plane frame and its active edges (scalar)
    nvp = np.empty((P, 3))
    zp = np.empty(P)
    izp = np.empty(P)
    sgnp = np.empty(P)
    gradp = np.empty((P, 3, 3))
    alphap = np.empty((P, 3))
    ne = np.zeros(P, dtype=np.int64)
    ea = np.empty((P, 3, 3))       # a_ of the active edges, in order
    ef = np.empty((P, 3, 3))       # f
    eJ = np.empty((P, 3))
    ews = np.empty((P, 3))         # wstar
    eicc = np.empty((P, 3))
    elh = np.empty((P, 3, 3))      # s0, sc, s1
    Y = np.empty((3, 3))
    pp = np.empty(3)
    a_ = np.empty(3)
    f = np.empty(3)
    lohi = np.empty(3)
    for p in range(P):
        x = nodes[pi[p]]
        vk = pv[p]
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
        nv0 = cx / A2
        nv1 = cy / A2
        nv2 = cz / A2
        nvp[p, 0] = nv0
        nvp[p, 1] = nv1
        nvp[p, 2] = nv2
        zs = ((x[0] - Y[0, 0]) * nv0 + (x[1] - Y[0, 1]) * nv1
              + (x[2] - Y[0, 2]) * nv2)
        pp[0] = x[0] - zs * nv0
        pp[1] = x[1] - zs * nv1
        pp[2] = x[2] - zs * nv2
        scale = math.sqrt(A2)
        if abs(zs) <= 1e-12 * scale:
            zs = 0.0
        if vk >= 0:
            zs = 0.0
            for j in range(3):
                pp[j] = x[j]
        z = abs(zs)
        zp[p] = z
        izp[p] = 1.0 / z if z > 0.0 else 0.0
        sgnp[p] = 0.0 if zs == 0.0 else (1.0 if zs > 0.0 else -1.0)
        for a in range(3):
            b = (a + 1) % 3
            c = (a + 2) % 3
            tx = Y[c, 0] - Y[b, 0]
            ty = Y[c, 1] - Y[b, 1]
            tz = Y[c, 2] - Y[b, 2]
            g0 = (nv1 * tz - nv2 * ty) / A2
            g1 = (nv2 * tx - nv0 * tz) / A2
            g2 = (nv0 * ty - nv1 * tx) / A2
            gradp[p, a, 0] = g0
            gradp[p, a, 1] = g1
            gradp[p, a, 2] = g2
            alphap[p, a] = 1.0 + (g0 * (pp[0] - Y[a, 0]) + g1 * (pp[1] - Y[a, 1])
                                  + g2 * (pp[2] - Y[a, 2]))
        k = 0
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
            J = ((a_[1] * bz - a_[2] * by) * nv0 + (a_[2] * bx - a_[0] * bz) * nv1
                 + (a_[0] * by - a_[1] * bx) * nv2)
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
            for j in range(3):
                ea[p, k, j] = a_[j]
                ef[p, k, j] = f[j]
            eJ[p, k] = J
            ews[p, k] = wstar
            eicc[p, k] = 1.0 / cc
            elh[p, k, 0] = math.asinh(cc * (0.0 - wstar))
            elh[p, k, 1] = math.asinh(cc * (wc - wstar))
            elh[p, k, 2] = math.asinh(cc * (1.0 - wstar))
            k += 1
        ne[p] = k
    # ---- pass 2: the points, lanes = pairs with the same number of active edges
    order = np.argsort(ne, kind="mergesort")
    S = np.empty(_ROWS * _LANES)    # the lanes' scratch, one row per quantity
    idx = np.empty(_LANES, dtype=np.int64)
    M1 = np.empty((3, 3))
    M2 = np.empty((3, 3))
    T3 = np.empty((3, 3, 3))
    T3f = np.empty((3, 3, 3))
    V2 = np.empty(3)
    V3 = np.empty(3)
    W1 = np.empty(3)
    v_nd = np.empty((3, 3))
    s_iso = np.empty(3)
    s_nn = np.empty(3)
    start = 0
    while start < P:
        kE = ne[order[start]]
        stop = start
        while stop < P and stop - start < _LANES and ne[order[stop]] == kE:
            stop += 1
        L = stop - start
        for l in range(L):
            idx[l] = order[start + l]
            S[_Z + l] = zp[idx[l]]
            S[_IZ + l] = izp[idx[l]]
        for m in range(33):
            for l in range(L):
                S[m * _LANES + l] = 0.0
        anyz = False
        for l in range(L):
            if S[_Z + l] > 0.0:
                anyz = True
        for e in range(kE):
            for l in range(L):
                p = idx[l]
                S[_AX + l] = ea[p, e, 0]
                S[_AY + l] = ea[p, e, 1]
                S[_AZ + l] = ea[p, e, 2]
                S[_FX + l] = ef[p, e, 0]
                S[_FY + l] = ef[p, e, 1]
                S[_FZ + l] = ef[p, e, 2]
                S[_J + l] = eJ[p, e]
                S[_WS + l] = ews[p, e]
                S[_ICC + l] = eicc[p, e]
            for piece in range(2):
                for l in range(L):
                    p = idx[l]
                    S[_LO + l] = elh[p, e, piece]
                    S[_SP + l] = elh[p, e, piece + 1] - S[_LO + l]
                for q in range(nq):
                    gq = g[q]
                    gwq = gw[q]
                    for l in range(L):
                        S[_EX + l] = math.exp(S[_LO + l] + S[_SP + l] * gq)
                    for l in range(L):
                        exl = S[_EX + l]
                        iex = 1.0 / exl
                        icc = S[_ICC + l]
                        wq = S[_WS + l] + 0.5 * (exl - iex) * icc
                        S[_WT + l] = (S[_SP + l] * gwq) * (0.5 * (exl + iex)) * icc * S[_J + l]
                        dx = S[_AX + l] + wq * S[_FX + l]
                        dy = S[_AY + l] + wq * S[_FY + l]
                        dz = S[_AZ + l] + wq * S[_FZ + l]
                        S[_DX + l] = dx
                        S[_DY + l] = dy
                        S[_DZ + l] = dz
                        D2 = dx * dx + dy * dy + dz * dz
                        D2 = D2 if D2 > 0.0 else 1.0
                        D = math.sqrt(D2)
                        z = S[_Z + l]
                        ss = math.sqrt(z * z + D2)
                        S[_D2 + l] = D2
                        S[_D + l] = D
                        S[_SS + l] = ss
                        I1 = 1.0 / (ss + z)
                        S[_I1 + l] = I1
                        S[_T + l] = D * S[_IZ + l] * (1.0 + D * I1)
                    if anyz:
                        for l in range(L):
                            S[_LQ + l] = math.log1p(S[_T + l]) if S[_Z + l] > 0.0 else 0.0
                    else:
                        for l in range(L):
                            S[_LQ + l] = 0.0
                    for l in range(L):
                        wt = S[_WT + l]
                        D2 = S[_D2 + l]
                        D = S[_D + l]
                        ss = S[_SS + l]
                        I1 = S[_I1 + l]
                        z = S[_Z + l]
                        d0 = S[_DX + l]
                        d1 = S[_DY + l]
                        d2 = S[_DZ + l]
                        iD2 = 1.0 / D2
                        iss = 1.0 / ss
                        zI0 = z * S[_LQ + l] / D if z > 0.0 else 0.0
                        Lg = z * zI0
                        I2 = (ss - Lg) * (0.5 * iD2)
                        z2K1 = z * iss * I1
                        z2K2 = (Lg - z * z * iss) * iD2
                        zK2 = (zI0 - z * iss) * iD2
                        K3 = iss * I1 * I1
                        zK3 = z * K3
                        K4 = (ss + 2.0 * z * z * iss - 3.0 * Lg) * (0.5 * iD2 * iD2)
                        c2 = wt * I2
                        c4 = wt * z2K2
                        c5 = wt * zK2
                        c6 = wt * zK3
                        c7 = wt * K3
                        c8 = wt * K4
                        # the 33 sums, written out (rows: mom0, mom1, then for each j the
                        # V2 V3 W1 and upper M1 M2 T3 entries that start at j): with constant
                        # rows the loop over the lanes vectorizes, an inner loop over j, k, m
                        # would index a small array that every lane writes
                        S[0 * _LANES + l] += wt * I1
                        S[1 * _LANES + l] += wt * z2K1
                        S[2 * _LANES + l] += c2 * d0
                        S[3 * _LANES + l] += c4 * d0
                        S[4 * _LANES + l] += c5 * d0
                        d00 = d0 * d0
                        S[5 * _LANES + l] += c6 * d00
                        S[6 * _LANES + l] += c7 * d00
                        S[7 * _LANES + l] += c8 * d00 * d0
                        S[8 * _LANES + l] += c8 * d00 * d1
                        S[9 * _LANES + l] += c8 * d00 * d2
                        d01 = d0 * d1
                        S[10 * _LANES + l] += c6 * d01
                        S[11 * _LANES + l] += c7 * d01
                        S[12 * _LANES + l] += c8 * d01 * d1
                        S[13 * _LANES + l] += c8 * d01 * d2
                        d02 = d0 * d2
                        S[14 * _LANES + l] += c6 * d02
                        S[15 * _LANES + l] += c7 * d02
                        S[16 * _LANES + l] += c8 * d02 * d2
                        S[17 * _LANES + l] += c2 * d1
                        S[18 * _LANES + l] += c4 * d1
                        S[19 * _LANES + l] += c5 * d1
                        d11 = d1 * d1
                        S[20 * _LANES + l] += c6 * d11
                        S[21 * _LANES + l] += c7 * d11
                        S[22 * _LANES + l] += c8 * d11 * d1
                        S[23 * _LANES + l] += c8 * d11 * d2
                        d12 = d1 * d2
                        S[24 * _LANES + l] += c6 * d12
                        S[25 * _LANES + l] += c7 * d12
                        S[26 * _LANES + l] += c8 * d12 * d2
                        S[27 * _LANES + l] += c2 * d2
                        S[28 * _LANES + l] += c4 * d2
                        S[29 * _LANES + l] += c5 * d2
                        d22 = d2 * d2
                        S[30 * _LANES + l] += c6 * d22
                        S[31 * _LANES + l] += c7 * d22
                        S[32 * _LANES + l] += c8 * d22 * d2
        # ---- the blocks of the lanes' pairs
        for l in range(L):
            p = idx[l]
            out = blocks[p]
            mom0 = S[0 * _LANES + l]
            mom1 = S[1 * _LANES + l]
            V2[0] = S[2 * _LANES + l]
            V3[0] = S[3 * _LANES + l]
            W1[0] = S[4 * _LANES + l]
            V2[1] = S[17 * _LANES + l]
            V3[1] = S[18 * _LANES + l]
            W1[1] = S[19 * _LANES + l]
            V2[2] = S[27 * _LANES + l]
            V3[2] = S[28 * _LANES + l]
            W1[2] = S[29 * _LANES + l]
            M1[0, 0] = S[5 * _LANES + l]
            M2[0, 0] = S[6 * _LANES + l]
            M1[0, 1] = S[10 * _LANES + l]
            M2[0, 1] = S[11 * _LANES + l]
            M1[0, 2] = S[14 * _LANES + l]
            M2[0, 2] = S[15 * _LANES + l]
            M1[1, 1] = S[20 * _LANES + l]
            M2[1, 1] = S[21 * _LANES + l]
            M1[1, 2] = S[24 * _LANES + l]
            M2[1, 2] = S[25 * _LANES + l]
            M1[2, 2] = S[30 * _LANES + l]
            M2[2, 2] = S[31 * _LANES + l]
            T3[0, 0, 0] = S[7 * _LANES + l]
            T3[0, 0, 1] = S[8 * _LANES + l]
            T3[0, 0, 2] = S[9 * _LANES + l]
            T3[0, 1, 1] = S[12 * _LANES + l]
            T3[0, 1, 2] = S[13 * _LANES + l]
            T3[0, 2, 2] = S[16 * _LANES + l]
            T3[1, 1, 1] = S[22 * _LANES + l]
            T3[1, 1, 2] = S[23 * _LANES + l]
            T3[1, 2, 2] = S[26 * _LANES + l]
            T3[2, 2, 2] = S[32 * _LANES + l]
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
            sgn = sgnp[p]
            nv0 = nvp[p, 0]
            nv1 = nvp[p, 1]
            nv2 = nvp[p, 2]
            for a in range(3):
                al = alphap[p, a]
                g0 = gradp[p, a, 0]
                g1 = gradp[p, a, 1]
                g2 = gradp[p, a, 2]
                s_iso[a] = al * mom0 + (g0 * V2[0] + g1 * V2[1] + g2 * V2[2])
                s_nn[a] = al * mom1 + (g0 * V3[0] + g1 * V3[1] + g2 * V3[2])
                for j in range(3):
                    v_nd[a, j] = -sgn * (al * W1[j] + (g0 * M1[0, j] + g1 * M1[1, j]
                                                       + g2 * M1[2, j]))
                    for k in range(3):
                        out[a, j, k] = al * M2[j, k] + (g0 * T3f[0, j, k]
                                                        + g1 * T3f[1, j, k]
                                                        + g2 * T3f[2, j, k])
            for a in range(3):
                for j in range(3):
                    nj = nv0 if j == 0 else (nv1 if j == 1 else nv2)
                    for k in range(3):
                        nk = nv0 if k == 0 else (nv1 if k == 1 else nv2)
                        out[a, j, k] += (s_nn[a] * nj * nk + v_nd[a, j] * nk
                                         + nj * v_nd[a, k])
                    out[a, j, j] += s_iso[a]
        start = stop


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
            w0 = wq[q] * b0
            w1 = wq[q] * b1
            w2 = wq[q] * b2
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
                wa = ar * w0
                S[0 * _LANES + l] += wa * k0
                S[1 * _LANES + l] += wa * k1
                S[2 * _LANES + l] += wa * k2
                S[3 * _LANES + l] += wa * k3
                S[4 * _LANES + l] += wa * k4
                S[5 * _LANES + l] += wa * k5
                wa = ar * w1
                S[6 * _LANES + l] += wa * k0
                S[7 * _LANES + l] += wa * k1
                S[8 * _LANES + l] += wa * k2
                S[9 * _LANES + l] += wa * k3
                S[10 * _LANES + l] += wa * k4
                S[11 * _LANES + l] += wa * k5
                wa = ar * w2
                S[12 * _LANES + l] += wa * k0
                S[13 * _LANES + l] += wa * k1
                S[14 * _LANES + l] += wa * k2
                S[15 * _LANES + l] += wa * k3
                S[16 * _LANES + l] += wa * k4
                S[17 * _LANES + l] += wa * k5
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

"""numba kernel of the semi-analytic rule of the single-layer assembly (private).

The rule for the singular and near pairs, the largest part of the assembly, with the
lane width and the rows of its scratch. Imported by :mod:`._kernels`, which holds the
other kernels of the assembly; importing it imports numba.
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

"""Compiled (numba) form of the semi-analytic single-layer rule (private).

:func:`semi_analytic_pairs` here computes exactly what
:func:`swimmer_fmu.stokes.quadrature.semi_analytic_pairs_array` computes (same
formulas, same quadrature points, the same cancellation-free forms of the radial
moments), one pair at a time in compiled loops instead of as whole-batch array
expressions: the batch form allocates some fifty temporaries of (pairs x 3 x 12 x
3) values, and the near-singular pairs take most of the time of a single-layer
assembly (the gain is measured in ``docs/performance.md``). The two agree to
round-off (``tests/test_stokes.py``).

``AVAILABLE`` is False when numba is not installed; the package then uses the
array form (the same integrals to round-off, slower). Compiled code is cached next to this file
(``cache=True``) where that directory is writable, so a process after the first
does not compile again.
"""

from __future__ import annotations

import importlib.util
import math

import numpy as np

# numba is imported (and the kernel compiled, or loaded from its cache) on first
# use, not with the package: ``import swimmer_fmu`` stays fast for the command
# line, the FMU and sweep workers that never assemble a single layer.
AVAILABLE = importlib.util.find_spec("numba") is not None
_COMPILED = []          # the compiled kernel, once made (a cache of code, not of results)


def _kernel(x, Y, g, gw, vertex, out):
    # One loop nest on purpose: numba keeps the per-pair scalars in registers, and
    # the steps follow those of the array form (plane frame, angular points, radial
    # moments, accumulation) in the same order so that the two can be read side by side.
    P = x.shape[0]
    nq = g.shape[0]
    grad = np.empty((3, 3))
    alpha = np.empty(3)
    nv = np.empty(3)
    pp = np.empty(3)
    a_ = np.empty(3)
    f = np.empty(3)
    d = np.empty(3)
    s_iso = np.empty(3)
    s_nn = np.empty(3)
    v_nd = np.empty((3, 3))
    lo = np.empty(2)
    hi = np.empty(2)
    for p in range(P):
        e1x = Y[p, 1, 0] - Y[p, 0, 0]
        e1y = Y[p, 1, 1] - Y[p, 0, 1]
        e1z = Y[p, 1, 2] - Y[p, 0, 2]
        e2x = Y[p, 2, 0] - Y[p, 0, 0]
        e2y = Y[p, 2, 1] - Y[p, 0, 1]
        e2z = Y[p, 2, 2] - Y[p, 0, 2]
        cx = e1y * e2z - e1z * e2y
        cy = e1z * e2x - e1x * e2z
        cz = e1x * e2y - e1y * e2x
        A2 = math.sqrt(cx * cx + cy * cy + cz * cz)
        nv[0] = cx / A2
        nv[1] = cy / A2
        nv[2] = cz / A2
        zs = ((x[p, 0] - Y[p, 0, 0]) * nv[0] + (x[p, 1] - Y[p, 0, 1]) * nv[1]
              + (x[p, 2] - Y[p, 0, 2]) * nv[2])
        for j in range(3):
            pp[j] = x[p, j] - zs * nv[j]
        scale = math.sqrt(A2)
        if abs(zs) <= 1e-12 * scale:
            zs = 0.0
        vk = vertex[p]
        if vk >= 0:
            zs = 0.0
            for j in range(3):
                pp[j] = x[p, j]
        z = abs(zs)
        sgn = 0.0 if zs == 0.0 else (1.0 if zs > 0.0 else -1.0)
        for a in range(3):
            b = (a + 1) % 3
            c = (a + 2) % 3
            tx = Y[p, c, 0] - Y[p, b, 0]
            ty = Y[p, c, 1] - Y[p, b, 1]
            tz = Y[p, c, 2] - Y[p, b, 2]
            grad[a, 0] = (nv[1] * tz - nv[2] * ty) / A2
            grad[a, 1] = (nv[2] * tx - nv[0] * tz) / A2
            grad[a, 2] = (nv[0] * ty - nv[1] * tx) / A2
            alpha[a] = 1.0 + (grad[a, 0] * (pp[0] - Y[p, a, 0])
                              + grad[a, 1] * (pp[1] - Y[p, a, 1])
                              + grad[a, 2] * (pp[2] - Y[p, a, 2]))
            s_iso[a] = 0.0
            s_nn[a] = 0.0
            for j in range(3):
                v_nd[a, j] = 0.0
        for a in range(3):
            for j in range(3):
                for k in range(3):
                    out[p, a, j, k] = 0.0
        for kk in range(3):
            if vk >= 0 and kk != (vk + 1) % 3:
                continue
            k1 = (kk + 1) % 3
            for j in range(3):
                a_[j] = Y[p, kk, j] - pp[j]
                f[j] = Y[p, k1, j] - Y[p, kk, j]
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
            s0 = math.asinh(cc * (0.0 - wstar))
            sc = math.asinh(cc * (wc - wstar))
            s1 = math.asinh(cc * (1.0 - wstar))
            lo[0] = s0
            hi[0] = sc
            lo[1] = sc
            hi[1] = s1
            for piece in range(2):
                span = hi[piece] - lo[piece]
                for q in range(nq):
                    s = lo[piece] + span * g[q]
                    ws = span * gw[q]
                    w = wstar + math.sinh(s) / cc
                    wt = ws * math.cosh(s) / cc * J
                    for j in range(3):
                        d[j] = a_[j] + w * f[j]
                    D2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
                    if not D2 > 0.0:
                        D2 = 1.0
                    D = math.sqrt(D2)
                    ss = math.sqrt(z * z + D2)
                    if z > 0.0:
                        ash = math.asinh(D / z)
                    else:
                        ash = 0.0
                    L = z * z * ash / D
                    zI0 = z * ash / D
                    I1 = 1.0 / (ss + z)
                    I2 = (ss - L) / (2.0 * D2)
                    z2K1 = z / (ss * (ss + z))
                    z2K2 = (L - z * z / ss) / D2
                    zK2 = (zI0 - z / ss) / D2
                    K3 = 1.0 / (ss * (ss + z) ** 2)
                    zK3 = z * K3
                    K4 = (ss + 2.0 * z * z / ss - 3.0 * L) / (2.0 * D2 * D2)
                    for a in range(3):
                        beta = d[0] * grad[a, 0] + d[1] * grad[a, 1] + d[2] * grad[a, 2]
                        al = alpha[a]
                        s_iso[a] += wt * (al * I1 + beta * I2)
                        s_nn[a] += wt * (al * z2K1 + beta * z2K2)
                        cnd = wt * (al * zK2 + beta * zK3) * (-sgn)
                        cdd = wt * (al * K3 + beta * K4)
                        for j in range(3):
                            v_nd[a, j] += cnd * d[j]
                            cj = cdd * d[j]
                            for k in range(3):
                                out[p, a, j, k] += cj * d[k]
        for a in range(3):
            for j in range(3):
                for k in range(3):
                    out[p, a, j, k] += (s_nn[a] * nv[j] * nv[k] + v_nd[a, j] * nv[k]
                                        + nv[j] * v_nd[a, k])
                out[p, a, j, j] += s_iso[a]


def _compiled():
    if not _COMPILED:
        import numba
        _COMPILED.append(numba.njit(cache=True, fastmath=False, nogil=True)(_kernel))
    return _COMPILED[0]


def semi_analytic_pairs(x, Y, g, gw, vertex=None):
    """``I[p, a, j, k]`` (P, 3, 3, 3), m: the compiled semi-analytic rule.

    ``x`` (P, 3) collocation points, ``Y`` (P, 3, 3) triangles, ``g, gw`` the
    Gauss-Legendre points and weights on [0, 1] of one angular piece,
    ``vertex`` (P,) the local vertex at x for singular pairs (or None).
    """
    x = np.ascontiguousarray(x, dtype=float)
    Y = np.ascontiguousarray(Y, dtype=float)
    P = x.shape[0]
    v = (np.full(P, -1, dtype=np.int64) if vertex is None
         else np.ascontiguousarray(vertex, dtype=np.int64))
    out = np.empty((P, 3, 3, 3))
    _compiled()(x, Y, np.ascontiguousarray(g, float), np.ascontiguousarray(gw, float), v,
                out)
    return out

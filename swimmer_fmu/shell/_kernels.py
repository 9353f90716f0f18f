"""The numba kernels of :mod:`swimmer_fmu.shell.compiled` (private; imports numba).

Imported only by :func:`swimmer_fmu.shell.compiled.kernels`, on first use, so that
``import swimmer_fmu`` does not load numba. :func:`element_forces` computes what
:func:`swimmer_fmu.shell.element.corotational_forces` computes, one element at a
time, in the same steps and order so that the two read side by side.

The tangent (:func:`element_tangents`) is the derivative of that same force
in forward mode: every intermediate quantity is carried with its derivatives
along the 18 DOF directions of the element, each step's derivative written next
to the step. The array form differentiates by the complex step, which evaluates
the whole element force once per direction in complex arithmetic; forward mode
computes the real part once, in real arithmetic. Both are exact to round-off and
agree to it (``tests/test_shell_compiled.py``).

:func:`rotation_update` is the multiplicative update of the nodal rotations of
:func:`swimmer_fmu.shell.rotation_update` (Rodrigues' formula, the same series
near zero angle), which Newton applies at every iteration.
"""

from __future__ import annotations

import math

import numpy as np

from .. import _jit as _compile

# the entry kernels are cached on disk where a moved package finds them again (the
# FMU's copy, extracted anew by every host run); the helpers are inlined into them
_jit = _compile.njit
_inline = _compile.njit(inline=True)
# Divisions by constants and repeated divisors are products with reciprocals; the
# results differ from the array form's quotients in the last bit only.
_THIRD = 1.0 / 3.0


@_inline
def _frame(x, Rr):
    """``element_frame``: columns e1, e2, e3 of Rr (3, 3) from node rows x (3, 3)."""
    ax = x[1, 0] - x[0, 0]
    ay = x[1, 1] - x[0, 1]
    az = x[1, 2] - x[0, 2]
    bx = x[2, 0] - x[0, 0]
    by = x[2, 1] - x[0, 1]
    bz = x[2, 2] - x[0, 2]
    la = np.sqrt(ax * ax + ay * ay + az * az)
    nx = ay * bz - az * by
    ny = az * bx - ax * bz
    nz = ax * by - ay * bx
    ln = np.sqrt(nx * nx + ny * ny + nz * nz)
    ia = 1.0 / la
    inn = 1.0 / ln
    e1x, e1y, e1z = ax * ia, ay * ia, az * ia
    e3x, e3y, e3z = nx * inn, ny * inn, nz * inn
    Rr[0, 0], Rr[1, 0], Rr[2, 0] = e1x, e1y, e1z
    Rr[0, 1] = e3y * e1z - e3z * e1y
    Rr[1, 1] = e3z * e1x - e3x * e1z
    Rr[2, 1] = e3x * e1y - e3y * e1x
    Rr[0, 2], Rr[1, 2], Rr[2, 2] = e3x, e3y, e3z


@_inline
def _log_small(Rr, Qa, psi, a):
    """``log_so3_small(Rr^T Qa)`` into ``psi[a]`` (small rotations)."""
    m00 = Rr[0, 0] * Qa[0, 0] + Rr[1, 0] * Qa[1, 0] + Rr[2, 0] * Qa[2, 0]
    m11 = Rr[0, 1] * Qa[0, 1] + Rr[1, 1] * Qa[1, 1] + Rr[2, 1] * Qa[2, 1]
    m22 = Rr[0, 2] * Qa[0, 2] + Rr[1, 2] * Qa[1, 2] + Rr[2, 2] * Qa[2, 2]
    m01 = Rr[0, 0] * Qa[0, 1] + Rr[1, 0] * Qa[1, 1] + Rr[2, 0] * Qa[2, 1]
    m02 = Rr[0, 0] * Qa[0, 2] + Rr[1, 0] * Qa[1, 2] + Rr[2, 0] * Qa[2, 2]
    m10 = Rr[0, 1] * Qa[0, 0] + Rr[1, 1] * Qa[1, 0] + Rr[2, 1] * Qa[2, 0]
    m12 = Rr[0, 1] * Qa[0, 2] + Rr[1, 1] * Qa[1, 2] + Rr[2, 1] * Qa[2, 2]
    m20 = Rr[0, 2] * Qa[0, 0] + Rr[1, 2] * Qa[1, 0] + Rr[2, 2] * Qa[2, 0]
    m21 = Rr[0, 2] * Qa[0, 1] + Rr[1, 2] * Qa[1, 1] + Rr[2, 2] * Qa[2, 1]
    s0 = 0.5 * (m21 - m12)
    s1 = 0.5 * (m02 - m20)
    s2_ = 0.5 * (m10 - m01)
    c = 0.5 * (m00 + m11 + m22 - 1.0)
    s2 = s0 * s0 + s1 * s1 + s2_ * s2_
    if abs(s2) < 1e-4 and c > 0:
        g = 1.0 + s2 * (1.0 / 6.0) + (s2 * s2) * (3.0 / 40.0) + (s2 * s2 * s2) * (5.0 / 112.0)
    else:
        t = np.sqrt(s2)
        cs = c if c > 0 else -c
        ang = np.arctan(t / cs)
        if not c > 0:
            ang = np.pi - ang
        g = ang / t
    psi[a, 0] = g * s0
    psi[a, 1] = g * s1
    psi[a, 2] = g * s2_


@_inline
def _eta(p0, p1, p2):
    """``_jl_inverse_eta``: ``(1 - (a/2) cot(a/2)) / a^2``, series below a^2 = 1e-2."""
    a2 = p0 * p0 + p1 * p1 + p2 * p2
    if abs(a2) < 1e-2:
        return (1.0 / 12.0 + a2 * (1.0 / 720.0) + (a2 * a2) * (1.0 / 30240.0)
                + (a2 * a2 * a2) * (1.0 / 1209600.0))
    a = np.sqrt(a2)
    return (1.0 - 0.5 * a / np.tan(0.5 * a)) / a2


@_inline
def _kinematics(x, Q, w):
    """Frame ``Rr = w[0]``, relative positions ``r = w[1]``, local coordinates
    ``xl = w[2]`` (rows ``Rr^T r_a``) and deformational rotations ``psi = w[3]`` of
    one element: x (3, 3) node rows, Q (3, 3, 3) nodal triads."""
    Rr, r, xl, psi = w[0], w[1], w[2], w[3]
    _frame(x, Rr)
    for j in range(3):
        c = (x[0, j] + x[1, j] + x[2, j]) * _THIRD
        for a in range(3):
            r[a, j] = x[a, j] - c
    for a in range(3):
        for j in range(3):
            xl[a, j] = r[a, 0] * Rr[0, j] + r[a, 1] * Rr[1, j] + r[a, 2] * Rr[2, j]
        _log_small(Rr, Q[a], psi, a)


@_inline
def _local_force(w, X0, K, fl):
    """Local element force ``fl = K d`` (18,), ``d = [xl - X0, psi]`` node-major."""
    xl, psi = w[2], w[3]
    for i in range(18):
        acc = 0.0
        for b in range(3):
            for j in range(3):
                acc += K[i, 6 * b + j] * (xl[b, j] - X0[b, j])
                acc += K[i, 6 * b + 3 + j] * psi[b, j]
        fl[i] = acc


@_inline
def _nodal_output(N, M, gw, Rr, out):
    """Element force out (18,) from the nodal forces N (3, 3) less their mean plus
    the frame-spin term ``gw`` (3, 3) turned by Rr, and the moments M (3, 3)."""
    for i in range(3):
        nm = (N[0, i] + N[1, i] + N[2, i]) * _THIRD
        for a in range(3):
            out[6 * a + i] = (N[a, i] - nm + (gw[a, 0] * Rr[i, 0] + gw[a, 1] * Rr[i, 1]
                                              + gw[a, 2] * Rr[i, 2]))
            out[6 * a + 3 + i] = M[a, i]


@_inline
def _global_force(w, fl, out):
    """Element force in global axes (18,) from the local force fl (18,) and the
    kinematics in w (:func:`_kinematics`); ``w[4:7]`` scratch."""
    Rr, r, xl, psi, N, M, gw = w[0], w[1], w[2], w[3], w[4], w[5], w[6]
    W0 = W1 = W2 = 0.0
    for a in range(3):
        p0, p1, p2 = psi[a, 0], psi[a, 1], psi[a, 2]
        m0, m1, m2 = fl[6 * a + 3], fl[6 * a + 4], fl[6 * a + 5]
        eta = _eta(p0, p1, p2)
        q0 = p1 * m2 - p2 * m1
        q1 = p2 * m0 - p0 * m2
        q2 = p0 * m1 - p1 * m0
        s0 = m0 + 0.5 * q0 + eta * (p1 * q2 - p2 * q1)      # Jl^-T m (local)
        s1 = m1 + 0.5 * q1 + eta * (p2 * q0 - p0 * q2)
        s2 = m2 + 0.5 * q2 + eta * (p0 * q1 - p1 * q0)
        for i in range(3):
            N[a, i] = (fl[6 * a] * Rr[i, 0] + fl[6 * a + 1] * Rr[i, 1]
                       + fl[6 * a + 2] * Rr[i, 2])
            M[a, i] = s0 * Rr[i, 0] + s1 * Rr[i, 1] + s2 * Rr[i, 2]
        W0 += r[a, 1] * N[a, 2] - r[a, 2] * N[a, 1] + M[a, 0]
        W1 += r[a, 2] * N[a, 0] - r[a, 0] * N[a, 2] + M[a, 1]
        W2 += r[a, 0] * N[a, 1] - r[a, 1] * N[a, 0] + M[a, 2]
    W0, W1, W2 = -W0, -W1, -W2
    Wl0 = W0 * Rr[0, 0] + W1 * Rr[1, 0] + W2 * Rr[2, 0]
    Wl1 = W0 * Rr[0, 1] + W1 * Rr[1, 1] + W2 * Rr[2, 1]
    Wl2 = W0 * Rr[0, 2] + W1 * Rr[1, 2] + W2 * Rr[2, 2]
    # frame spin in local axes, as in corotational_forces
    x0, x1, x2 = xl[0, 0], xl[1, 0], xl[2, 0]
    y0, y1, y2 = xl[0, 1], xl[1, 1], xl[2, 1]
    two_a = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
    il12 = 1.0 / (x1 - x0)
    i2a = 1.0 / two_a
    gw[0, 0] = gw[1, 0] = gw[2, 0] = 0.0
    gw[0, 1] = -il12 * Wl2
    gw[1, 1] = il12 * Wl2
    gw[2, 1] = 0.0 * Wl2
    gw[0, 2] = ((x2 - x1) * Wl0 - (y1 - y2) * Wl1) * i2a
    gw[1, 2] = ((x0 - x2) * Wl0 - (y2 - y0) * Wl1) * i2a
    gw[2, 2] = ((x1 - x0) * Wl0 - (y0 - y1) * Wl1) * i2a
    _nodal_output(N, M, gw, Rr, out)


@_inline
def _gather(x, R, tri, R0, e, xe, Qe):
    """Node rows xe (3, 3) and triads ``Qe[a] = R[tri[e, a]] @ R0[e]`` of element e."""
    for a in range(3):
        n = tri[e, a]
        for i in range(3):
            xe[a, i] = x[n, i]
            for j in range(3):
                Qe[a, i, j] = (R[n, i, 0] * R0[e, 0, j] + R[n, i, 1] * R0[e, 1, j]
                               + R[n, i, 2] * R0[e, 2, j])


@_jit
def element_forces(x, R, tri, R0, X0, K, fe):
    """Element forces fe (E, 18) in global axes (``ShellModel.element_forces``)."""
    xe = np.empty((3, 3))
    Qe = np.empty((3, 3, 3))
    w = np.empty((7, 3, 3))
    fl = np.empty(18)
    for e in range(tri.shape[0]):
        _gather(x, R, tri, R0, e, xe, Qe)
        _kinematics(xe, Qe, w)
        _local_force(w, X0[e], K[e], fl)
        _global_force(w, fl, fe[e])


@_jit
def scatter(tri, fe, Ke, f, fabs, Kd, tangent):
    """Assemble element forces into f (6N,), their magnitudes into fabs (6N,) and,
    if ``tangent``, the element tangents into the dense Kd (6N, 6N); all zeroed first."""
    f[:] = 0.0
    fabs[:] = 0.0
    if tangent:
        Kd[:] = 0.0
    dofs = np.empty(18, dtype=np.int64)
    for e in range(tri.shape[0]):
        for a in range(3):
            for j in range(6):
                dofs[6 * a + j] = 6 * tri[e, a] + j
        for i in range(18):
            f[dofs[i]] += fe[e, i]
            fabs[dofs[i]] += abs(fe[e, i])
        if tangent:
            for i in range(18):
                row = dofs[i]
                for k in range(18):
                    Kd[row, dofs[k]] += Ke[e, i, k]


# ----------------------------------------------------------------------------
# Forward-mode tangent: the element force, each quantity carried with its
# derivatives along the 18 DOF directions of the element (trailing axis D).

D = 18


@_inline
def _fwd_unit(v0, v1, v2, dv, u, du):
    """u = v / |v| (3,) and its derivatives du (3, D) from dv (3, D)."""
    ln = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    il = 1.0 / ln
    u[0], u[1], u[2] = v0 * il, v1 * il, v2 * il
    for k in range(D):
        dl = u[0] * dv[0, k] + u[1] * dv[1, k] + u[2] * dv[2, k]
        for i in range(3):
            du[i, k] = (dv[i, k] - u[i] * dl) * il


@_inline
def _fwd_frame(x, dx, Rr, dRr, t):
    """:func:`_frame` and its derivatives dRr (3, 3, D) from dx (3, 3, D); t (4, 3, D) scratch."""
    dd12, dd13, dn, de = t[0], t[1], t[2], t[3]
    a = np.empty(3)
    b = np.empty(3)
    e1 = np.empty(3)
    e3 = np.empty(3)
    for i in range(3):
        a[i] = x[1, i] - x[0, i]
        b[i] = x[2, i] - x[0, i]
        for k in range(D):
            dd12[i, k] = dx[1, i, k] - dx[0, i, k]
            dd13[i, k] = dx[2, i, k] - dx[0, i, k]
    for k in range(D):
        for i in range(3):
            i1 = (i + 1) % 3
            i2 = (i + 2) % 3
            dn[i, k] = (dd12[i1, k] * b[i2] + a[i1] * dd13[i2, k]
                        - dd12[i2, k] * b[i1] - a[i2] * dd13[i1, k])
    n0 = a[1] * b[2] - a[2] * b[1]
    n1 = a[2] * b[0] - a[0] * b[2]
    n2 = a[0] * b[1] - a[1] * b[0]
    _fwd_unit(a[0], a[1], a[2], dd12, e1, de)
    for i in range(3):
        Rr[i, 0] = e1[i]
        for k in range(D):
            dRr[i, 0, k] = de[i, k]
    _fwd_unit(n0, n1, n2, dn, e3, de)
    for i in range(3):
        Rr[i, 2] = e3[i]
        for k in range(D):
            dRr[i, 2, k] = de[i, k]
    for i in range(3):
        i1 = (i + 1) % 3
        i2 = (i + 2) % 3
        Rr[i, 1] = e3[i1] * e1[i2] - e3[i2] * e1[i1]
        for k in range(D):
            dRr[i, 1, k] = (dRr[i1, 2, k] * e1[i2] + e3[i1] * dRr[i2, 0, k]
                            - dRr[i2, 2, k] * e1[i1] - e3[i2] * dRr[i1, 0, k])


@_inline
def _fwd_log(Rr, dRr, Qa, dQa, psi, dpsi, a, m, dm):
    """:func:`_log_small` of ``Rr^T Qa`` into psi[a] and its derivatives dpsi[a] (3, D);
    m (3, 3), dm (3, 3, D) scratch."""
    for i in range(3):
        for j in range(3):
            m[i, j] = Rr[0, i] * Qa[0, j] + Rr[1, i] * Qa[1, j] + Rr[2, i] * Qa[2, j]
            for k in range(D):
                dm[i, j, k] = (dRr[0, i, k] * Qa[0, j] + dRr[1, i, k] * Qa[1, j]
                               + dRr[2, i, k] * Qa[2, j] + Rr[0, i] * dQa[0, j, k]
                               + Rr[1, i] * dQa[1, j, k] + Rr[2, i] * dQa[2, j, k])
    s0 = 0.5 * (m[2, 1] - m[1, 2])
    s1 = 0.5 * (m[0, 2] - m[2, 0])
    s2_ = 0.5 * (m[1, 0] - m[0, 1])
    c = 0.5 * (m[0, 0] + m[1, 1] + m[2, 2] - 1.0)
    s2 = s0 * s0 + s1 * s1 + s2_ * s2_
    series = abs(s2) < 1e-4 and c > 0
    if series:
        g = 1.0 + s2 * (1.0 / 6.0) + (s2 * s2) * (3.0 / 40.0) + (s2 * s2 * s2) * (5.0 / 112.0)
        gp = 1.0 / 6.0 + s2 * (6.0 / 40.0) + (s2 * s2) * (15.0 / 112.0)     # dg / ds2
    else:
        t = np.sqrt(s2)
        cs = c if c > 0 else -c
        u = t / cs
        ang = np.arctan(u)
        if not c > 0:
            ang = np.pi - ang
        g = ang / t
    for k in range(D):
        ds0 = 0.5 * (dm[2, 1, k] - dm[1, 2, k])
        ds1 = 0.5 * (dm[0, 2, k] - dm[2, 0, k])
        ds2 = 0.5 * (dm[1, 0, k] - dm[0, 1, k])
        dsq = 2.0 * (s0 * ds0 + s1 * ds1 + s2_ * ds2)
        if series:
            dg = gp * dsq
        else:
            dc = 0.5 * (dm[0, 0, k] + dm[1, 1, k] + dm[2, 2, k])
            dt = dsq / (2.0 * t)
            dcs = dc if c > 0 else -dc
            dang = (dt * cs - t * dcs) / (cs * cs) / (1.0 + u * u)
            if not c > 0:
                dang = -dang
            dg = (dang - g * dt) / t
        dpsi[a, 0, k] = dg * s0 + g * ds0
        dpsi[a, 1, k] = dg * s1 + g * ds1
        dpsi[a, 2, k] = dg * s2_ + g * ds2
    psi[a, 0] = g * s0
    psi[a, 1] = g * s1
    psi[a, 2] = g * s2_


@_inline
def _fwd_eta(a2):
    """:func:`_eta` as a function of ``a2 = |psi|^2`` and its derivative d eta / d a2."""
    if abs(a2) < 1e-2:
        eta = (1.0 / 12.0 + a2 * (1.0 / 720.0) + (a2 * a2) * (1.0 / 30240.0)
               + (a2 * a2 * a2) * (1.0 / 1209600.0))
        return eta, 1.0 / 720.0 + a2 * (2.0 / 30240.0) + (a2 * a2) * (3.0 / 1209600.0)
    a = np.sqrt(a2)
    th = np.tan(0.5 * a)
    h = 1.0 - 0.5 * a / th
    sn = np.sin(0.5 * a)
    dh_da = -0.5 / th + 0.25 * a / (sn * sn)
    return h / a2, dh_da / (2.0 * a) / a2 - h / (a2 * a2)


@_inline
def _fwd_kinematics(x, dx, Q, dQ, w, dw, t):
    """:func:`_kinematics` into w[:4] (4, 3, 3) and its derivatives into dw
    (4, 3, 3, D) from the DOF directions dx (3, 3, D), dQ (3, 3, 3, D); w[4] and
    t (7, 3, D) scratch."""
    Rr, r, xl, psi = w[0], w[1], w[2], w[3]
    dRr, dr, dxl, dpsi = dw[0], dw[1], dw[2], dw[3]
    _fwd_frame(x, dx, Rr, dRr, t)
    for j in range(3):
        c = (x[0, j] + x[1, j] + x[2, j]) * _THIRD
        for a in range(3):
            r[a, j] = x[a, j] - c
        for k in range(D):
            dc = (dx[0, j, k] + dx[1, j, k] + dx[2, j, k]) * _THIRD
            for a in range(3):
                dr[a, j, k] = dx[a, j, k] - dc
    for a in range(3):
        for j in range(3):
            xl[a, j] = r[a, 0] * Rr[0, j] + r[a, 1] * Rr[1, j] + r[a, 2] * Rr[2, j]
            for k in range(D):
                dxl[a, j, k] = (dr[a, 0, k] * Rr[0, j] + dr[a, 1, k] * Rr[1, j]
                                + dr[a, 2, k] * Rr[2, j] + r[a, 0] * dRr[0, j, k]
                                + r[a, 1] * dRr[1, j, k] + r[a, 2] * dRr[2, j, k])
        _fwd_log(Rr, dRr, Q[a], dQ[a], psi, dpsi, a, w[4], t[4:7])


@_inline
def _fwd_moment(p, dp, fl, dfl, a, s, ds):
    """Node a's ``s = Jl^-T(psi_a) m_a`` (3,) and derivatives ds (3, D)."""
    m0, m1, m2 = fl[6 * a + 3], fl[6 * a + 4], fl[6 * a + 5]
    eta, etap = _fwd_eta(p[0] * p[0] + p[1] * p[1] + p[2] * p[2])
    q0 = p[1] * m2 - p[2] * m1
    q1 = p[2] * m0 - p[0] * m2
    q2 = p[0] * m1 - p[1] * m0
    r0 = p[1] * q2 - p[2] * q1
    r1 = p[2] * q0 - p[0] * q2
    r2 = p[0] * q1 - p[1] * q0
    s[0] = m0 + 0.5 * q0 + eta * r0
    s[1] = m1 + 0.5 * q1 + eta * r1
    s[2] = m2 + 0.5 * q2 + eta * r2
    for k in range(D):
        dp0, dp1, dp2 = dp[0, k], dp[1, k], dp[2, k]
        dm0, dm1, dm2 = dfl[6 * a + 3, k], dfl[6 * a + 4, k], dfl[6 * a + 5, k]
        deta = etap * 2.0 * (p[0] * dp0 + p[1] * dp1 + p[2] * dp2)
        dq0 = dp1 * m2 - dp2 * m1 + p[1] * dm2 - p[2] * dm1
        dq1 = dp2 * m0 - dp0 * m2 + p[2] * dm0 - p[0] * dm2
        dq2 = dp0 * m1 - dp1 * m0 + p[0] * dm1 - p[1] * dm0
        dr0 = dp1 * q2 - dp2 * q1 + p[1] * dq2 - p[2] * dq1
        dr1 = dp2 * q0 - dp0 * q2 + p[2] * dq0 - p[0] * dq2
        dr2 = dp0 * q1 - dp1 * q0 + p[0] * dq1 - p[1] * dq0
        ds[0, k] = dm0 + 0.5 * dq0 + deta * r0 + eta * dr0
        ds[1, k] = dm1 + 0.5 * dq1 + deta * r1 + eta * dr1
        ds[2, k] = dm2 + 0.5 * dq2 + deta * r2 + eta * dr2


@_inline
def _fwd_nodal(w, dw, fl, dfl, N, dN, M, dM, W, dW):
    """Global nodal forces N, moments M (3, 3) of the local force and the frame
    moment ``W = -sum_a (r_a x N_a + M_a)`` (3,), with derivatives (..., D)."""
    Rr, r, psi = w[0], w[1], w[3]
    dRr, dr, dpsi = dw[0], dw[1], dw[3]
    s = np.empty(3)
    ds = np.empty((3, D))
    W[:] = 0.0
    dW[:] = 0.0
    for a in range(3):
        _fwd_moment(psi[a], dpsi[a], fl, dfl, a, s, ds)
        for i in range(3):
            N[a, i] = fl[6 * a] * Rr[i, 0] + fl[6 * a + 1] * Rr[i, 1] + fl[6 * a + 2] * Rr[i, 2]
            M[a, i] = s[0] * Rr[i, 0] + s[1] * Rr[i, 1] + s[2] * Rr[i, 2]
            for k in range(D):
                dN[a, i, k] = (dfl[6 * a, k] * Rr[i, 0] + dfl[6 * a + 1, k] * Rr[i, 1]
                               + dfl[6 * a + 2, k] * Rr[i, 2] + fl[6 * a] * dRr[i, 0, k]
                               + fl[6 * a + 1] * dRr[i, 1, k] + fl[6 * a + 2] * dRr[i, 2, k])
                dM[a, i, k] = (ds[0, k] * Rr[i, 0] + ds[1, k] * Rr[i, 1] + ds[2, k] * Rr[i, 2]
                               + s[0] * dRr[i, 0, k] + s[1] * dRr[i, 1, k]
                               + s[2] * dRr[i, 2, k])
        for i in range(3):
            i1 = (i + 1) % 3
            i2 = (i + 2) % 3
            W[i] -= r[a, i1] * N[a, i2] - r[a, i2] * N[a, i1] + M[a, i]
            for k in range(D):
                dW[i, k] -= (dr[a, i1, k] * N[a, i2] + r[a, i1] * dN[a, i2, k]
                             - dr[a, i2, k] * N[a, i1] - r[a, i2] * dN[a, i1, k] + dM[a, i, k])


@_inline
def _fwd_output(w, dw, N, dN, M, dM, W, dW, out, dout):
    """Element force out (18,) and its derivatives dout (18, D): the nodal forces
    less their mean plus the frame-spin term, and the moments (see
    :func:`_global_force`)."""
    Rr, xl = w[0], w[2]
    dRr, dxl = dw[0], dw[2]
    Wl = np.empty(3)
    dWl = np.empty((3, D))
    gw = np.zeros((3, 3))
    dgw = np.zeros((3, 3, D))
    for j in range(3):
        Wl[j] = W[0] * Rr[0, j] + W[1] * Rr[1, j] + W[2] * Rr[2, j]
        for k in range(D):
            dWl[j, k] = (dW[0, k] * Rr[0, j] + dW[1, k] * Rr[1, j] + dW[2, k] * Rr[2, j]
                         + W[0] * dRr[0, j, k] + W[1] * dRr[1, j, k] + W[2] * dRr[2, j, k])
    x0, x1, x2 = xl[0, 0], xl[1, 0], xl[2, 0]
    y0, y1, y2 = xl[0, 1], xl[1, 1], xl[2, 1]
    two_a = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
    il12 = 1.0 / (x1 - x0)
    i2a = 1.0 / two_a
    gw[0, 1] = -il12 * Wl[2]
    gw[1, 1] = il12 * Wl[2]
    for a in range(3):
        b1 = (a + 1) % 3
        b2 = (a + 2) % 3
        # (x2 - x1, x0 - x2, x1 - x0) and (y1 - y2, y2 - y0, y0 - y1)
        gw[a, 2] = ((xl[b2, 0] - xl[b1, 0]) * Wl[0] - (xl[b1, 1] - xl[b2, 1]) * Wl[1]) * i2a
    for k in range(D):
        dx0, dx1, dx2 = dxl[0, 0, k], dxl[1, 0, k], dxl[2, 0, k]
        dy0, dy1, dy2 = dxl[0, 1, k], dxl[1, 1, k], dxl[2, 1, k]
        d2a = ((dx1 - dx0) * (y2 - y0) + (x1 - x0) * (dy2 - dy0)
               - (dx2 - dx0) * (y1 - y0) - (x2 - x0) * (dy1 - dy0))
        dil12 = -(dx1 - dx0) * il12 * il12
        di2a = -d2a * i2a * i2a
        dgw[0, 1, k] = -dil12 * Wl[2] - il12 * dWl[2, k]
        dgw[1, 1, k] = dil12 * Wl[2] + il12 * dWl[2, k]
        for a in range(3):
            b1 = (a + 1) % 3
            b2 = (a + 2) % 3
            cx = xl[b2, 0] - xl[b1, 0]
            by = xl[b1, 1] - xl[b2, 1]
            dcx = dxl[b2, 0, k] - dxl[b1, 0, k]
            dby = dxl[b1, 1, k] - dxl[b2, 1, k]
            num = cx * Wl[0] - by * Wl[1]
            dnum = dcx * Wl[0] + cx * dWl[0, k] - dby * Wl[1] - by * dWl[1, k]
            dgw[a, 2, k] = dnum * i2a + num * di2a
    _nodal_output(N, M, gw, Rr, out)
    for i in range(3):
        for k in range(D):
            dnm = (dN[0, i, k] + dN[1, i, k] + dN[2, i, k]) * _THIRD
            for a in range(3):
                dout[6 * a + i, k] = (dN[a, i, k] - dnm
                                      + dgw[a, 0, k] * Rr[i, 0] + dgw[a, 1, k] * Rr[i, 1]
                                      + dgw[a, 2, k] * Rr[i, 2] + gw[a, 0] * dRr[i, 0, k]
                                      + gw[a, 1] * dRr[i, 1, k] + gw[a, 2] * dRr[i, 2, k])
                dout[6 * a + 3 + i, k] = dM[a, i, k]


@_jit
def element_tangents(x, R, tri, R0, X0, K, fe, Ke):
    """Element forces fe (E, 18) and tangents Ke (E, 18, 18) in forward mode: the
    derivatives of :func:`element_forces` along each DOF of the element's nodes
    (translations; spatial spins ``dQ = skew(e_j) Q``), exact to round-off like the
    complex step of ``ShellModel._element_tangent_array``."""
    xe = np.empty((3, 3))
    Qe = np.empty((3, 3, 3))
    dx = np.zeros((3, 3, D))
    dQ = np.zeros((3, 3, 3, D))
    w = np.empty((5, 3, 3))
    dw = np.empty((4, 3, 3, D))
    t = np.empty((7, 3, D))
    fl = np.empty(18)
    dd = np.empty((18, D))
    dfl = np.empty((18, D))
    N = np.empty((3, 3))
    M = np.empty((3, 3))
    dN = np.empty((3, 3, D))
    dM = np.empty((3, 3, D))
    W = np.empty(3)
    dW = np.empty((3, D))
    for a in range(3):
        for j in range(3):
            dx[a, j, 6 * a + j] = 1.0
    for e in range(tri.shape[0]):
        _gather(x, R, tri, R0, e, xe, Qe)
        for a in range(3):
            for j in range(3):
                j1 = (j + 1) % 3
                j2 = (j + 2) % 3
                for col in range(3):                      # (e_j x column) of Q_a
                    dQ[a, j1, col, 6 * a + 3 + j] = -Qe[a, j2, col]
                    dQ[a, j2, col, 6 * a + 3 + j] = Qe[a, j1, col]
        _fwd_kinematics(xe, dx, Qe, dQ, w, dw, t)
        _local_force(w, X0[e], K[e], fl)
        for b in range(3):
            for j in range(3):
                for k in range(D):
                    dd[6 * b + j, k] = dw[2, b, j, k]
                    dd[6 * b + 3 + j, k] = dw[3, b, j, k]
        Kl = K[e]
        for i in range(18):
            for k in range(D):
                acc = 0.0
                for j in range(18):
                    acc += Kl[i, j] * dd[j, k]
                dfl[i, k] = acc
        _fwd_nodal(w, dw, fl, dfl, N, dN, M, dM, W, dW)
        _fwd_output(w, dw, N, dN, M, dM, W, dW, fe[e], Ke[e])


@_jit
def rotation_update(Q, phi, out):
    """``out[i] = expm(skew(phi[i])) @ Q[i]`` (N, 3, 3): Rodrigues' formula, with
    the series of its coefficients below 1e-4 rad^2 (as :func:`.rotation.expm_so3`)."""
    E = np.empty((3, 3))
    for i in range(Q.shape[0]):
        v0, v1, v2 = phi[i, 0], phi[i, 1], phi[i, 2]
        a2 = v0 * v0 + v1 * v1 + v2 * v2
        if abs(a2) < 1e-4:
            s = 1.0 - a2 / 6.0 + a2 * a2 / 120.0 - a2 ** 3 / 5040.0
            c = 0.5 - a2 / 24.0 + a2 * a2 / 720.0 - a2 ** 3 / 40320.0
        else:
            a = math.sqrt(a2)
            s = math.sin(a) / a
            c = (1.0 - math.cos(a)) / a2
        # I + s S + c S S, S = skew(v); S S = v v^T - |v|^2 I
        E[0, 0] = 1.0 + c * (-(v1 * v1) - v2 * v2)
        E[1, 1] = 1.0 + c * (-(v0 * v0) - v2 * v2)
        E[2, 2] = 1.0 + c * (-(v0 * v0) - v1 * v1)
        E[0, 1] = -s * v2 + c * (v0 * v1)
        E[1, 0] = s * v2 + c * (v1 * v0)
        E[0, 2] = s * v1 + c * (v0 * v2)
        E[2, 0] = -s * v1 + c * (v2 * v0)
        E[1, 2] = -s * v0 + c * (v1 * v2)
        E[2, 1] = s * v0 + c * (v2 * v1)
        for r in range(3):
            for k in range(3):
                out[i, r, k] = (E[r, 0] * Q[i, 0, k] + E[r, 1] * Q[i, 1, k]
                                + E[r, 2] * Q[i, 2, k])

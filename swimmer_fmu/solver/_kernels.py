"""numba kernels of the Newton updates of a step (private).

Imported by :mod:`.compiled` on first use only: importing this module imports
numba. Each kernel computes what its array form computes, with the same formulas:
:func:`translate` the translation update of
:meth:`swimmer_fmu.solver.problem.StepProblem.translate` (the increment's rigid
rotation applied exactly), :func:`drag_velocity` the velocities the drag acts
on, :func:`turn` the largest turn of an increment (the fail-fast test of a
try), :func:`couple_and_scale` the coupled tangent formed from the shell's and the
translation block, in the units it is factorized in. On the demo's film (33 nodes)
the array forms spend their time on numpy calls over arrays of 33 x 3 values; these
loops do the same arithmetic in a few microseconds. The two forms agree to round-off,
:func:`couple_and_scale` bit for bit (``tests/test_solver_compiled.py``).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit as _jit

__all__ = ["couple_and_scale", "drag_velocity", "residual", "translate", "turn"]


@_jit
def _solve3(J, b, w):
    """``w = J^-1 b`` (3,) by Gaussian elimination with partial pivoting (J kept)."""
    A = np.empty((3, 4))
    for r in range(3):
        for k in range(3):
            A[r, k] = J[r, k]
        A[r, 3] = b[r]
    for col in range(3):
        p = col
        for r in range(col + 1, 3):
            if abs(A[r, col]) > abs(A[p, col]):
                p = r
        if p != col:
            for k in range(4):
                A[col, k], A[p, k] = A[p, k], A[col, k]
        for r in range(col + 1, 3):
            f = A[r, col] / A[col, col]
            for k in range(col, 4):
                A[r, k] -= f * A[col, k]
    for r in range(2, -1, -1):
        t = A[r, 3]
        for k in range(r + 1, 3):
            t -= A[r, k] * w[k]
        w[r] = t / A[r, r]


@_jit
def translate(X0, u, d, weights, out):
    """The translation update of :meth:`StepProblem.translate` into ``out`` (N, 3):
    the increment ``d`` (N, 3) on the displacement ``u`` (N, 3) from ``X0``, its
    rigid rotation (least-squares fit about the weighted centroid) applied exactly
    when it turns the film by 1e-12 .. 1e-2 rad, else ``u + d``."""
    n = X0.shape[0]
    c = np.zeros(3)
    for i in range(n):
        for j in range(3):
            c[j] += weights[i] * (X0[i, j] + u[i, j])
    r = np.empty((n, 3))
    for i in range(n):
        for j in range(3):
            r[i, j] = X0[i, j] + u[i, j] - c[j]
    # J = sum(w r.r) I - sum(w r r^T), b = sum(w r x d)
    J = np.zeros((3, 3))
    b = np.zeros(3)
    rr = 0.0
    for i in range(n):
        wi = weights[i]
        x, y, z = wi * r[i, 0], wi * r[i, 1], wi * r[i, 2]
        rr += x * r[i, 0] + y * r[i, 1] + z * r[i, 2]
        for k in range(3):
            J[0, k] -= x * r[i, k]
            J[1, k] -= y * r[i, k]
            J[2, k] -= z * r[i, k]
        b[0] += y * d[i, 2] - z * d[i, 1]
        b[1] += z * d[i, 0] - x * d[i, 2]
        b[2] += x * d[i, 1] - y * d[i, 0]
    for k in range(3):
        J[k, k] += rr
    w = np.empty(3)
    _solve3(J, b, w)
    a2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
    angle = math.sqrt(a2)
    if not math.isfinite(angle) or angle < 1e-12 or angle > 1e-2:
        for i in range(n):
            for j in range(3):
                out[i, j] = u[i, j] + d[i, j]
        return
    s1 = -a2 / 6.0 + a2 * a2 / 120.0 - a2 ** 3 / 5040.0
    cc = 0.5 - a2 / 24.0 + a2 * a2 / 720.0 - a2 ** 3 / 40320.0
    for i in range(n):
        rx, ry, rz = r[i, 0], r[i, 1], r[i, 2]
        px = w[1] * rz - w[2] * ry
        py = w[2] * rx - w[0] * rz
        pz = w[0] * ry - w[1] * rx
        qx = w[1] * pz - w[2] * py
        qy = w[2] * px - w[0] * pz
        qz = w[0] * py - w[1] * px
        out[i, 0] = u[i, 0] + d[i, 0] + s1 * px + cc * qx
        out[i, 1] = u[i, 1] + d[i, 1] + s1 * py + cc * qy
        out[i, 2] = u[i, 2] + d[i, 2] + s1 * pz + cc * qz


@_jit
def drag_velocity(w0, u, dt, spin, out):
    """``out = w0 + u / dt + spin x u`` (N, 3)."""
    sx, sy, sz = spin[0], spin[1], spin[2]
    for i in range(u.shape[0]):
        ux, uy, uz = u[i, 0], u[i, 1], u[i, 2]
        out[i, 0] = w0[i, 0] + ux / dt + (sy * uz - sz * uy)
        out[i, 1] = w0[i, 1] + uy / dt + (sz * ux - sx * uz)
        out[i, 2] = w0[i, 2] + uz / dt + (sx * uy - sy * ux)


@_jit
def residual(f_int, drag, f_mag, length, moment_scale):
    """The step residual in place of ``f_int`` (6N,): ``f_int[6i + j] += drag[3i + j]
    - f_mag[3i + j]`` on the translations; returns its norm in units of the moment
    scale, ``sqrt(sum (r_t L)^2 + sum r_r^2) / moment_scale``
    (:meth:`FilmModel.residual_norm`), or -1 if the residual is not finite."""
    st = 0.0
    sr = 0.0
    for i in range(drag.shape[0] // 3):
        for j in range(3):
            v = f_int[6 * i + j] + (drag[3 * i + j] - f_mag[3 * i + j])
            f_int[6 * i + j] = v
            v *= length
            st += v * v
        for j in range(3, 6):
            v = f_int[6 * i + j]
            sr += v * v
    s = st + sr
    if not math.isfinite(s):
        return -1.0
    return math.sqrt(s) / moment_scale


@_jit
def turn(X, delta, edges):
    """Largest turn of the increment ``delta`` (6N,): the largest rotation entry, or
    the change of an edge vector over its length, as ``StepProblem.turn``."""
    n = X.shape[0]
    big = 0.0
    for k in range(n):
        for c in range(3):
            a = abs(delta[6 * k + 3 + c])
            if a > big or a != a:
                big = a
    for e in range(edges.shape[0]):
        i, j = edges[e, 0], edges[e, 1]
        dx = delta[6 * j] - delta[6 * i]
        dy = delta[6 * j + 1] - delta[6 * i + 1]
        dz = delta[6 * j + 2] - delta[6 * i + 2]
        ex, ey, ez = X[j, 0] - X[i, 0], X[j, 1] - X[i, 1], X[j, 2] - X[i, 2]
        t = np.sqrt(dx * dx + dy * dy + dz * dz) / np.sqrt(ex * ex + ey * ey + ez * ez)
        if t > big or t != t:
            big = t
    return big


@_jit
def couple_and_scale(K, A, scale):
    """In place of the shell tangent ``K`` (6N, 6N), the coupled tangent in equilibrated
    units, as :meth:`StepProblem.factor_tangent`'s array form forms it: the translation
    block ``A`` (3N, 3N) added on the translation rows and columns (``K[6i + a, 6j + b]
    += A[3i + a, 3j + b]``, a, b < 3), then each entry times its row's ``scale``, then
    times its column's. The same operations on each entry in the same order, so the
    same bits; one pass over ``K`` instead of three, two of them strided."""
    n = A.shape[0] // 3
    n6 = K.shape[0]
    for i in range(n):
        for a in range(6):
            r = 6 * i + a
            if a < 3:
                ra = 3 * i + a
                for j in range(n):
                    for b in range(3):
                        K[r, 6 * j + b] = K[r, 6 * j + b] + A[ra, 3 * j + b]
            sr = scale[r]
            for c in range(n6):
                K[r, c] = K[r, c] * sr * scale[c]

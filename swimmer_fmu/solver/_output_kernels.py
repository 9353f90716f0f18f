"""numba kernels of the swimmer's outputs (private).

Imported by :mod:`swimmer_fmu.solver.model` and :mod:`swimmer_fmu.solver.state` on
first use only: importing this module imports numba. The FMU reports the twist,
the heading, the phase lag and the period-averaged velocity after every
``doStep``; as numpy expressions over a few dozen nodes they cost some 100 us
(about as much as a tenth of a solver step on the demo's film), nearly all of it
in the calls. Each kernel computes what its array form computes, with the same
formulas: :func:`twist_max` the largest twist of ``FilmModel.twist`` (with
``np.unwrap``'s corrections), :func:`heading` ``FilmModel.heading``, :func:`moment_angle`
the angle of a magnetic part's net moment (``FilmModel.magnetization_angle``) and
:func:`track_velocity` that of ``state.track_velocity`` (``np.interp``'s linear
interpolation). The forms agree to round-off (``tests/test_output_kernels.py``).
:func:`outputs` makes the four in one call (``Swimmer.outputs``, once per ``doStep``):
the same kernels, the same bits, one dispatch instead of four.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit as _jit
from .._magnetic_kernels import element_moments

__all__ = ["heading", "moment_angle", "outputs", "track_velocity", "twist_max"]


@_jit(inline=True)
def _angle(dx, dy, dz, F, default):
    """Angle of (dx, dy, dz) in the (e1, e2) plane of the frame F (columns e1, e2, n)."""
    if default:
        return math.atan2(dz, dy)
    return math.atan2(dx * F[0, 1] + dy * F[1, 1] + dz * F[2, 1],
                      dx * F[0, 0] + dy * F[1, 0] + dz * F[2, 0])


@_jit
def twist_max(X, top, bottom, F, default):
    """``max |psi - psi[-1]|``, psi the angles of ``X[top] - X[bottom]`` in the field
    frame unwrapped as ``np.unwrap`` does (a jump between neighbours of pi or more
    corrected by the multiple of 2 pi that brings it into [-pi, pi])."""
    n = top.shape[0]
    psi = np.empty(n)
    for k in range(n):
        i, j = top[k], bottom[k]
        psi[k] = _angle(X[i, 0] - X[j, 0], X[i, 1] - X[j, 1], X[i, 2] - X[j, 2], F, default)
    period = 2.0 * np.pi
    up = np.empty(n)
    up[0] = psi[0]
    correction = 0.0
    for k in range(1, n):
        dd = psi[k] - psi[k - 1]
        # numpy's mod(dd + pi, 2 pi) - pi: fmod, then the sign of the divisor
        r = np.fmod(dd + np.pi, period)
        if r != 0.0:
            if r < 0.0:
                r += period
        else:
            r = 0.0
        ddmod = r - np.pi
        if ddmod == -np.pi and dd > 0:
            ddmod = np.pi
        pc = ddmod - dd
        if abs(dd) < np.pi:
            pc = 0.0
        correction = pc if k == 1 else correction + pc
        up[k] = psi[k] + correction
    best = 0.0
    last = up[n - 1]
    for k in range(n):
        t = abs(up[k] - last)
        if t > best or t != t:
            best = t
    return best


@_jit
def heading(X, a, b, out):
    """Unit vector from the mean of ``X[b]`` to the mean of ``X[a]`` into ``out`` (3,)."""
    for c in range(3):
        sa = 0.0
        for i in a:
            sa += X[i, c]
        sb = 0.0
        for i in b:
            sb += X[i, c]
        out[c] = sa / a.shape[0] - sb / b.shape[0]
    s = math.sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2])
    for c in range(3):
        out[c] /= s


@_jit
def moment_angle(X, tri, moments, F, default):
    """Angle in the field frame of the net moment of the elements ``tri``."""
    mom = np.empty((tri.shape[0], 3))
    element_moments(X, tri, moments, mom)
    sx, sy, sz = 0.0, 0.0, 0.0
    for e in range(tri.shape[0]):
        sx += mom[e, 0]
        sy += mom[e, 1]
        sz += mom[e, 2]
    return _angle(sx, sy, sz, F, default)


@_jit(inline=True)
def _interp(x, xp, fp):
    """``np.interp(x, xp, fp)`` for increasing ``xp`` and ``xp[0] <= x <= xp[-1]``."""
    n = xp.shape[0]
    if x >= xp[n - 1]:
        return fp[n - 1]
    lo, hi = 0, n - 1              # xp[lo] <= x < xp[hi]
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if xp[mid] <= x:
            lo = mid
        else:
            hi = mid
    if xp[lo] == x:
        return fp[lo]
    slope = (fp[lo + 1] - fp[lo]) / (xp[lo + 1] - xp[lo])
    y = slope * (x - xp[lo]) + fp[lo]
    if math.isnan(y):
        y = slope * (x - xp[lo + 1]) + fp[lo + 1]
        if math.isnan(y) and fp[lo] == fp[lo + 1]:
            y = fp[lo]
    return y


@_jit
def track_velocity(track, window, out):
    """Mean centroid velocity over the last ``window`` s of ``track`` into ``out`` (3,)."""
    n = track.shape[0]
    t1 = track[n - 1, 0]
    t0 = max(t1 - window, track[0, 0])
    if t1 - t0 <= 0:
        for c in range(3):
            out[c] = 0.0
        return
    for c in range(3):
        out[c] = (track[n - 1, c + 1] - _interp(t0, track[:, 0], track[:, c + 1])) / (t1 - t0)


@_jit
def outputs(X, top, bottom, a, b, tri, moments, F, default, track, window, out):
    """:func:`heading` into ``out[0:3]``, :func:`track_velocity` into ``out[3:6]``,
    :func:`twist_max` into ``out[6]`` and :func:`moment_angle` of ``tri`` into
    ``out[7]``: the same calls as one by one."""
    heading(X, a, b, out[0:3])
    track_velocity(track, window, out[3:6])
    out[6] = twist_max(X, top, bottom, F, default)
    out[7] = moment_angle(X, tri, moments, F, default)

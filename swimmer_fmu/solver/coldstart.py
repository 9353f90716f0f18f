"""The twisted start of a cold step: the film twisted about its own axis, the twist
solved on a reduced basis.

A strong field switched on at a right angle to the magnetization turns the
magnetic parts by up to a right angle within one step, and the film between them
twists. Newton's linearized rotations cannot reach that from the flat film (its
first increments turn the ends by tens of radians); :func:`twist_start` gives the
damped Newton a start that is already twisted.
"""

from __future__ import annotations

import time as _time

import numpy as np

from ..shell import rotation_update

__all__ = ["twist_start"]


def twist_start(problem, reporter=None):
    """A start for Newton far from the step's solution; ``(u, Q, r_first)`` or None.

    Every cross-section ``x = const`` of the reference film turns rigidly,
    exactly, about the film's long axis through its centroid (the principal axis
    of the nodes at the start of the step) by an angle ``theta(x)``, piecewise
    linear between the reference columns of nodes (the model's twist basis).
    Newton on that reduced problem (one unknown per column; the residual
    projected on the twist modes, the coupled tangent projected likewise, each
    increment capped at 1 rad) sets the twist where the projected residual has
    fallen a thousandfold (at most ``max_newton_iterations`` iterations, without
    a dense factorization of the full system). Full Newton then finishes the
    unchanged step equation from there, so the answer is the same implicit
    step; only the start differs. ``r_first`` is the residual of the untwisted
    start (progress is reported from there).

    Parameters
    ----------
    problem : StepProblem
    reporter : progress reporter or None
    """
    m = problem.model
    n = m.n_nodes
    p = m.params
    X0, Q0 = problem.X0, problem.Q0
    N = m.twist_basis
    k = N.shape[1]
    wts = m.weights
    c = wts @ X0
    r0 = X0 - c
    _, vecs = np.linalg.eigh((r0 * wts[:, None]).T @ r0)
    e = vecs[:, -1]                                  # the film's long axis
    tdof, rdof = m.tdof, m.rdof
    theta = np.zeros(k)
    g0 = r_first = None
    eye = np.broadcast_to(np.eye(3), (n, 3, 3))
    for _ in range(p.max_newton_iterations):
        R = rotation_update(eye, (N @ theta)[:, None] * e)
        X = c + np.einsum("nij,nj->ni", R, r0)
        Q = R @ Q0
        u = X - X0
        r, rn, _, _ = problem.residual(u, Q)
        if r is None:
            return None
        if g0 is None:
            r_first = rn
        if reporter is not None:
            reporter.residual(r_first, rn)
        phi = np.zeros((6 * n, k))                   # d(state) / d(theta)
        phi[tdof] = (np.cross(e, X - c)[:, :, None] * N[:, None, :]).reshape(3 * n, k)
        phi[rdof] = (e[None, :, None] * N[:, None, :]).reshape(3 * n, k)
        g = phi.T @ r
        gn = float(np.linalg.norm(g))
        g0 = gn if g0 is None else g0
        if gn <= 1e-3 * g0:
            break
        t0 = _time.perf_counter()
        _, K = m.shell.forces(X, Q, tangent=True)
        problem.timings["shell_assembly"] += _time.perf_counter() - t0
        Kp = K @ phi
        Kp[tdof] += problem.translation_block(X)[0] @ phi[tdof]
        try:
            d = -np.linalg.solve(phi.T @ Kp, g)
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(d)):
            return None
        big = float(np.max(np.abs(d)))
        theta = theta + (d if big <= 1.0 else d / big)
    return u, Q, r_first

"""The Newton family that solves a :class:`~swimmer_fmu.solver.problem.StepProblem`.

* :func:`newton`: Newton with chord reuse and a round-off-aware stop;
* :func:`damped_newton`: Newton with the turn of each increment capped, for a
  start far from the solution;
* :func:`pseudo_transient`: pseudo-transient continuation, for a step from which
  plain Newton fails.

The globalized two finish with :func:`newton` from their last iterate and solve the
unchanged step equation, so the answer is the same implicit step. Each returns a
:class:`NewtonResult`; what it did is in the result, nothing is left behind in
attributes. Progress inside a globalized solve goes to an explicit ``reporter``
(anything with ``residual(r0, rn)``, e.g.
:class:`~swimmer_fmu.solver.substeps.ProgressReporter`; None reports nothing).
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from .problem import solve_tangent

__all__ = ["NewtonResult", "newton", "damped_newton", "pseudo_transient"]


@dataclass
class NewtonResult:
    """What one Newton solve found and did.

    Attributes
    ----------
    solution : tuple (u (N, 3), Q (N, 3, 3), drag (3N,), f_mag (N, 3)) or None
        The converged increment, rotations, drag forces and magnetic loads; None
        when the solve failed.
    iterations : int
        Newton iterations until convergence (0 when it failed).
    first_turn : float
        Largest turn (rad) of the first increment (0 if none was computed).
    residuals : list of float
        Residual norm at each iterate.
    floor : float
        Round-off floor of the residual at the last factorization of this call.
    tangent : Tangent or None
        The factorized tangent of the last iteration (a plain Newton solve).
    runs : tuple of NewtonResult
        For a globalized solve: the plain :func:`newton` that finished it (empty
        when the globalized iterations failed first).
    globalized : bool
        True for the result of :func:`damped_newton` or :func:`pseudo_transient`.
    """

    solution: Optional[tuple] = None
    iterations: int = 0
    first_turn: float = 0.0
    residuals: list = field(default_factory=list)
    floor: float = 0.0
    tangent: object = None
    runs: tuple = ()
    globalized: bool = False

    @property
    def converged(self):
        return self.solution is not None

    def newton_runs(self):
        """The plain Newton solves in this result: itself, or those that finished it."""
        return self.runs if self.globalized else (self,)


def _globalized(runs=()):
    """The result of a globalized solve, finished by the plain ``runs`` (if any)."""
    last = runs[-1] if runs else NewtonResult()
    return NewtonResult(solution=last.solution, iterations=last.iterations,
                        runs=tuple(runs), globalized=True)


def _report(reporter, r0, rn):
    if reporter is not None:
        reporter.residual(r0, rn)


def newton(problem, u0=None, Q_start=None, far_stop=True, progress_r0=None, reporter=None,
           tangent=None):
    """Newton iterations of one implicit step.

    The factorized tangent is reused while the residual falls at least
    fivefold per iteration (a chord step costs one residual and one pair of
    triangular solves); otherwise it is rebuilt at the current iterate. A
    ``tangent`` given (:class:`~swimmer_fmu.solver.problem.Tangent`, that of the
    last step turned with the field) is used from the first iteration on, under
    the same rule, with its round-off floor.

    Converged when the residual norm is at most ``newton_tol``, or when it
    is at most its round-off floor (:meth:`StepProblem.round_off_floor` at the
    last factorized iterate of this call) and the last iteration no longer
    lowered it fivefold (the rate below which the tangent is rebuilt): Newton
    has then stopped making progress at the floor. On fine meshes the round-off
    of the summed element forces, set by the rounding of the node positions, can
    exceed the tolerance, and no iterate gets reliably below it. On coarse
    meshes the floor is far below the default tolerance and changes nothing.
    What a step reuses from the last one is passed in explicitly (``tangent``):
    the swimmer keeps it in the state (:class:`~swimmer_fmu.solver.state.Chord`), so
    that a run restored with ``set_state`` repeats the original one bit for bit.

    Parameters
    ----------
    problem : StepProblem
    u0, Q_start : start (default: the step's start configuration)
    far_stop : bool
        End at once when the first increment turns part of the film by more
        than ``options.far_turn`` (hopeless from here: the caller globalizes).
    progress_r0 : float or None
        The residual at the start of a globalized solve that this one finishes;
        its progress is then reported from there.
    reporter : progress reporter or None
    """
    m = problem.model
    p = m.params
    n = m.n_nodes
    tol = p.newton_tol
    X0, Q0 = problem.X0, problem.Q0
    u = np.zeros((n, 3)) if u0 is None else u0.copy()
    Q = Q0.copy() if Q_start is None else Q_start.copy()
    out = NewtonResult()
    res = out.residuals
    rn_prev = math.inf
    # round-off floor of rn at the last factorization of this call
    floor = 0.0 if tangent is None else tangent.floor
    out.floor, out.tangent = floor, tangent
    for it in range(p.max_newton_iterations + 1):
        X = X0 + u
        r, rn, drag, f_mag = problem.residual(u, Q)
        if r is None:
            return out
        res.append(rn)
        if progress_r0 is not None:
            _report(reporter, progress_r0, rn)
        if rn <= tol or (rn <= floor and rn > 0.2 * rn_prev):
            out.iterations = it
            out.solution = (u, Q, drag, f_mag)
            return out
        # diverging or stalled: give up early, the caller cuts the step
        if it >= 2 and rn > 1e3 * max(res[0], tol):
            return out
        if it >= 6 and min(res[-6:]) > 0.5 * min(res[:-6]):
            return out
        if it == p.max_newton_iterations:
            return out
        if tangent is None or rn > 0.2 * rn_prev:
            out.tangent = tangent = None
            tangent = problem.chord_factors(u, Q)
            if tangent is None:
                return out
            out.floor = floor = tangent.floor
        out.tangent = tangent
        rn_prev = rn
        t2 = _time.perf_counter()
        delta = tangent.solve(r, m.dof_scale)
        problem.timings["newton_solve"] += _time.perf_counter() - t2
        if not np.all(np.isfinite(delta)):
            return out
        if it == 0:
            out.first_turn = problem.turn(X, delta)
            if far_stop and out.first_turn > problem.options.far_turn:
                return out   # hopeless from here: let the caller globalize
        u, Q = problem.update(u, Q, delta)
    return out


def damped_newton(problem, max_iterations=None, start=None, progress_r0=None, reporter=None):
    """Newton with the turn of each increment capped (globalization).

    For a step that starts far from its solution: a strong field switched on
    at a right angle to the magnetization has its couple at the maximum and
    no restoring stiffness yet, so the first Newton increments turn the
    magnetic ends by tens or hundreds of radians. Each increment is scaled
    so that no nodal triad or mesh edge turns by more than ``options.turn_cap``,
    the range in which linearized rotations mean something; the residual is
    that of the unchanged step equation, so the answer is the same implicit
    step. It starts from ``start = (u, Q)`` if given (the twisted start of
    :func:`~swimmer_fmu.solver.coldstart.twist_start`), else from the step's
    start configuration. Once two increments in a row are taken whole,
    :func:`newton` finishes from the iterate (quadratic convergence, chord
    reuse). It gives up after ``max_iterations`` iterations (default
    ``6 max_newton_iterations``), or when 20 iterations in a row have not
    halved the lowest residual so far.
    """
    m = problem.model
    n = m.n_nodes
    tol = m.params.newton_tol
    cap = problem.options.turn_cap
    X0 = problem.X0
    u, Q = (np.zeros((n, 3)), problem.Q0.copy()) if start is None else start
    sc = m.dof_scale
    whole = 0
    r0 = progress_r0
    history = []
    if max_iterations is None:
        max_iterations = 6 * m.params.max_newton_iterations
    for _ in range(max_iterations):
        r, rn, _, _ = problem.residual(u, Q)
        if r is None:
            return _globalized()
        r0 = rn if r0 is None else r0
        if rn <= tol or whole >= 2:
            return _globalized([newton(problem, u, Q, far_stop=False, progress_r0=r0,
                                       reporter=reporter)])
        history.append(rn)
        if rn > 1e6 * r0:
            return _globalized()
        # no progress: the lowest residual of the last 20 iterations is not
        # below half the lowest before them
        if len(history) > 40 and min(history[-20:]) > 0.5 * min(history[:-20]):
            return _globalized()
        lu = problem.factor_tangent(X0 + u, Q)
        if lu is None:
            return _globalized()
        delta = -sc * solve_tangent(lu, sc * r)
        if not np.all(np.isfinite(delta)):
            return _globalized()
        _report(reporter, r0, rn)
        turn = problem.turn(X0 + u, delta)
        a = 1.0 if turn <= cap else cap / turn
        whole = whole + 1 if a == 1.0 else 0
        u, Q = problem.update(u, Q, delta, a)
    return _globalized()


def pseudo_transient(problem, reporter=None):
    """Solve the step by pseudo-transient continuation.

    Globalized Newton for a step from which plain Newton fails (a strong
    field switched on at a right angle to the magnetization: the magnetic
    load stiffness makes the tangent indefinite and the ends snap round far
    faster than a step). Each iteration solves
    ``(K + D / tau) delta = -r`` with an extra pseudo-drag ``D / tau`` on the
    translations that only changes the iteration matrix, not the residual
    ``r`` of the step equation (pseudo-transient continuation, Kelley &
    Keyes 1998). A step is taken only if it lowers the residual; tau then
    doubles, and a refused step cuts it fourfold; it gives up when tau falls
    below 1e-3 of its start (no descent). Once ``tau > 100 dt`` plain Newton
    finishes from the iterate. At most ``6 max_newton_iterations`` iterations.
    """
    m = problem.model
    n = m.n_nodes
    tol = m.params.newton_tol
    dt = problem.dt
    u, Q = np.zeros((n, 3)), problem.Q0.copy()
    r, rn, _, _ = problem.residual(u, Q)
    if r is None:
        return _globalized()
    r_start = rn
    tau = tau0 = 1e-5 * dt
    sc = m.dof_scale
    for _ in range(6 * m.params.max_newton_iterations):
        if tau > 100.0 * dt or rn <= tol:
            return _globalized([newton(problem, u, Q, far_stop=False, reporter=reporter)])
        lu = problem.factor_tangent(problem.X0 + u, Q, extra=1.0 / tau)
        if lu is None:
            return _globalized()
        delta = -sc * solve_tangent(lu, sc * r)
        if not np.all(np.isfinite(delta)):
            return _globalized()
        u1, Q1 = problem.update(u, Q, delta)
        r1, rn1, _, _ = problem.residual(u1, Q1)
        if r1 is not None:
            _report(reporter, r_start, rn1)
        if r1 is None or rn1 > rn:
            tau *= 0.25
            if tau < 1e-3 * tau0:  # no descent even for tiny pseudo-steps
                return _globalized()
            continue
        tau *= 2.0
        u, Q, r, rn = u1, Q1, r1, rn1
    return _globalized()

"""One implicit time step of the film: its frame, its drag, its predictor, its solve.

:class:`Stepper` makes one try of a step from a :class:`SwimmerState`: it forms
(or reuses) the drag matrix of the start configuration, turns it with the field
for the corotating integrator, predicts the end of the step, solves the
:class:`~swimmer_fmu.solver.problem.StepProblem` (:func:`solve_step`: Newton from
the predictor, then from the start configuration, and, when the sub-step
controller asks for it, a globalized solve) and builds the state at the end of
the step. Each try's outcome is a :class:`StepAttempt`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import magnetics
from ..shell import rotation_update
from ..stokes.compiled import Workspace
from .buffers import BufferPool
from .coldstart import twist_start
from .newton import damped_newton, newton, pseudo_transient
from .options import Globalize
from .problem import Drag, StepProblem, Tangent, _cross, rigid_rotation
from .state import Chord, SwimmerState

__all__ = ["StepAttempt", "solve_step", "Stepper"]


@dataclass(frozen=True)
class StepAttempt:
    """The outcome of one try of a (sub-)step.

    Attributes
    ----------
    dt : float
        Length tried, s.
    globalize : Globalize
    converged : bool
    factorizations : int
        Tangent factorizations of the try.
    runs : tuple of NewtonResult
        The plain Newton solves of the try, in order (also those that finished
        a globalized solve).
    """

    dt: float
    globalize: Globalize
    converged: bool
    factorizations: int
    runs: tuple = ()

    @property
    def first_turn(self):
        """Largest turn (rad) of the first increment of the try's last Newton solve."""
        return self.runs[-1].first_turn if self.runs else 0.0

    @property
    def residuals(self):
        """Residual norms of the try's last Newton solve."""
        return list(self.runs[-1].residuals) if self.runs else []

    @property
    def residual_floor(self):
        """Round-off floor at the last factorization of the try's last Newton solve."""
        return self.runs[-1].floor if self.runs else 0.0

    @property
    def newton_iterations(self):
        """Iterations of the Newton solve that converged (None if none did)."""
        for run in self.runs:
            if run.converged:
                return run.iterations
        return None


def solve_step(problem, u0, Qs, globalize, field_on, reporter=None, tangent=None):
    """One try of the step ``problem`` from the predictor ``(u0, Qs)``.

    Returns ``(solution, runs)``: the converged ``(u, Q, drag, f_mag)`` or None,
    and the plain Newton solves made (:class:`NewtonResult`). ``field_on``: the
    field is not zero (without a field there is nothing to globalize against).
    ``tangent``: a factorized tangent for the first Newton solve to start with.
    """
    p = problem.model.params
    results = []
    if globalize is not Globalize.QUICK:
        # (a quick retry follows a try that just failed far out from this same
        # start: its Newton would repeat that)
        results.append(newton(problem, u0, Qs, tangent=tangent))
        if not results[-1].converged and np.max(np.abs(u0)) > 1e-9 * p.length:
            results.append(newton(problem))                      # plain, from the start
    converged = results and results[-1].converged
    if not converged and globalize is Globalize.QUICK and field_on:
        # the damped Newton from the twisted film; from the unchanged film only
        # if the twist solve itself fails (a step that the twisted start loses,
        # the unchanged film loses too, at a higher cost)
        start = twist_start(problem, reporter) if problem.options.twisted_start else None
        results.append(damped_newton(problem, max_iterations=2 * p.max_newton_iterations,
                                     start=None if start is None else start[:2],
                                     progress_r0=None if start is None else start[2],
                                     reporter=reporter))
    elif not converged and globalize is Globalize.FULL and field_on:
        results.append(pseudo_transient(problem, reporter))
    runs = tuple(run for res in results for run in res.newton_runs())
    return (results[-1].solution if results else None), runs


def _tilt(angular_velocity, axis, dt, default):
    """The rigid turn of a step at ``angular_velocity`` over ``dt``, its part normal
    to the field axis only (``default``: the axis is +x)."""
    if default:
        return angular_velocity * [0.0, dt, dt]
    return (angular_velocity - (angular_velocity @ axis) * axis) * dt


class Stepper:
    """Makes tries of time steps of one film (:class:`FilmModel`).

    Parameters
    ----------
    model : FilmModel
    integrator : {'corotating', 'backward_euler'}
    options : SolverOptions

    Attributes
    ----------
    timings : dict
        Wall time spent per part of the step, s.
    """

    def __init__(self, model, integrator, options):
        self.model = model
        self.integrator = integrator
        self.options = options
        self.timings = {"fluid_assembly": 0.0, "fluid_factorization": 0.0,
                        "shell_assembly": 0.0, "tangent_assembly": 0.0, "newton_solve": 0.0}
        self._drag_cache = None
        self._fluid_work = Workspace()   # scratch of the single-layer assembly
        self._buffers = BufferPool()      # the large matrices of the steps
        # the factors of the latest tangent anchor (TangentAnchor, Tangent), and
        # whether the last try of the current step failed (the next starts afresh)
        self._factors = None
        self._failed = False

    def begin_step(self):
        """A new step starts: its first try may start from the state's chord."""
        self._failed = False

    def _drag(self, X0):
        """The drag matrix at ``X0``; a retried (cut) step starts from the same
        configuration and reuses it."""
        if self._drag_cache is not None and np.array_equal(self._drag_cache[0], X0):
            return self._drag_cache[1]
        D = Drag(self.model, X0, self.timings, work=self._fluid_work, buffers=self._buffers)
        self._drag_cache = (X0.copy(), D)
        return D

    def attempt(self, st, dt, globalize, reporter=None):
        """One implicit step of length ``dt`` from the state ``st``.

        Returns ``(attempt, end)``: the :class:`StepAttempt`, and on success
        ``end = (state, equilibrium_residual)`` (the state at the end of the step,
        its track not yet extended, and the net force and torque on the film),
        else None.

        ``integrator='corotating'``: backward Euler written in the frame that
        turns with the field about its axis n (angle ``dphi`` over the step):
        the nodal velocity at the end of the step is
        ``v = Omega x X + (X - R X0) / dt`` (``R`` the rotation by ``dphi`` about
        n, ``Omega = dphi / dt n``), and the drag matrix is that of the start
        configuration turned by ``R``, ``P D(X0) P^T`` (the Stokes operator is
        objective). Same first-order consistency as backward Euler in the
        laboratory frame, but a film turning rigidly with the field and
        translating along n is integrated exactly at any step size, so the
        periodic state does not depend on dt. ``'backward_euler'``:
        ``v = (X - X0) / dt`` with ``D(X0)``.
        """
        problem, step, c0 = self._problem(st, dt, self._drag(st.positions))
        X0, Rn, default = problem.X0, step.rotation, magnetics.is_default_frame(st.field_frame)
        # predictor: the film turned rigidly with the field about its centroid,
        # plus the rigid turn and the centroid velocity of the last step, both
        # turned with the field (exact for a film at rest in the turning frame)
        # (the tilt only, the part normal to n: a turn about n is the film's own
        # lag or snap, which a predictor must not extrapolate, or it picks the
        # branch of a snap and feeds the Newton error of one step into the next)
        w = Rn @ _tilt(st.angular_velocity, step.axis, dt, default)
        Rp = rotation_update(Rn[None], w[None])[0]
        u0 = (X0 - c0) @ Rp.T + c0 + (Rn @ st.velocity) * dt - X0
        Qs = Rp[None] @ st.rotations
        chord, extra = self._chord(st, dt)
        if chord is not None:
            chord = chord.turned(Rn)
        out, runs = solve_step(problem, u0, Qs, globalize, st.field > 0, reporter, chord)
        attempt = StepAttempt(dt, globalize, out is not None, problem.factorizations + extra,
                              runs)
        if out is None:
            self._failed = True
            return attempt, None
        self._failed = False
        state, balance = self._end_of_step(st, out, dt, step.phase, Rn, c0)
        last = runs[-1].tangent if self.options.reuse_tangent else None
        if last is not None and last.anchor is not None:
            if self._factors is None or self._factors[0] is not last.anchor:
                self._factors = (last.anchor, Tangent(last.lu, last.floor,
                                                      anchor=last.anchor))
            state.chord = Chord(last.anchor, last.R)
        return attempt, (state, balance)

    def _problem(self, st, dt, D):
        """The step of ``dt`` from the state (or anchor) ``st`` with the drag ``D`` of
        its configuration: ``(StepProblem, the field's step, the start centroid)``."""
        m = self.model
        X0 = st.positions
        field = magnetics.RotatingField(st.field, st.phase, st.direction, m.params.frequency,
                                        st.field_frame)
        step = field.step(dt)
        dphi, Rn = step.angle, step.rotation
        default = magnetics.is_default_frame(st.field_frame)
        frame = None
        if self.integrator == "corotating" and dphi != 0.0:
            D = D.turned(Rn)
            spin = np.array([dphi / dt, 0.0, 0.0]) if default else (dphi / dt) * step.axis
            frame = (_cross(np.broadcast_to(spin, X0.shape), X0) + (X0 - X0 @ Rn.T) / dt, spin)
        problem = StepProblem(m, dt, step.vector, X0, st.rotations, D, frame, self.options,
                              self.timings, self._buffers, start=st)
        return problem, step, m.weights @ X0

    def _chord(self, st, dt):
        """The tangent the step of ``dt`` from ``st`` starts with (:class:`Tangent`,
        turned to ``st``), None if none; and the factorizations made to form it
        again (a state restored with an anchor whose factors are not at hand)."""
        c = st.chord
        if c is None or self._failed or not self.options.reuse_tangent or not c.fits(st, dt):
            return None, 0
        extra = 0
        if self._factors is None or self._factors[0] is not c.anchor:
            a = c.anchor
            D = Drag(self.model, a.positions, self.timings, work=self._fluid_work,
                     buffers=self._buffers)
            problem = self._problem(a, a.dt, D)[0]
            base = problem.chord_factors(a.u, a.Q)
            extra = problem.factorizations
            if base is None:
                return None, extra
            self._factors = (a, Tangent(base.lu, base.floor, anchor=a))
        base = self._factors[1]
        return (base if c.turn is None else base.turned(c.turn)), extra

    def _end_of_step(self, st, out, dt, phase, Rn, c0):
        """The state at the end of a solved step, and its net force and torque
        (force times L and torque, in units of the moment scale)."""
        m = self.model
        X0 = st.positions
        u, Q, drag, f_mag = out
        X = X0 + u
        c_new = m.weights @ X
        F = f_mag - drag.reshape(-1, 3)  # magnetic load + fluid force on the film
        net_f = F.sum(axis=0)
        net_t = _cross(X - c_new, F).sum(axis=0)
        S = m.moment_scale
        balance = np.array([np.linalg.norm(net_f) * m.params.length / S,
                            np.linalg.norm(net_t) / S])
        # the step's rigid turn on top of the field's: fit about the centroid
        r_turned = (X0 - c0) @ Rn.T
        w = rigid_rotation(m.weights, r_turned, X - c_new - r_turned)
        state = SwimmerState(st.time + dt, phase, st.field, st.direction, X, Q,
                             (c_new - c0) / dt, st.steps + 1, track=st.track,
                             angular_velocity=w / dt, field_frame=st.field_frame)
        return state, balance

"""The sub-step controller: one step ``dt`` advanced exactly by tries of sub-steps.

:func:`advance_substeps` advances exactly one step ``dt`` by tries (each one
:meth:`~swimmer_fmu.solver.step.Stepper.attempt`): a failed
sub-step is halved, and after a success the next one doubles again (up to what is
left), so a fast transient costs a few short steps rather than the whole interval
at that size. Two kinds of try are globalized (:class:`Globalize`):

* ``QUICK``, once per step, right after a first try that failed far outside
  Newton's reach (its first increment turned part of the film by more than
  ``far_turn``) in a still field, at the same length: damped Newton of at most
  ``2 max_newton_iterations`` iterations from the twisted start. In a still
  field the step ends near an equilibrium, which one long step reaches as well as
  many short ones. In a rotating field the snap is a transient whose course
  decides the state the film settles into (a tilted film swims otherwise than
  an aligned one), so there it is resolved in time by the halvings.
* ``FULL``, once per step, as the try after ``globalize_after`` failures in a row:
  pseudo-transient continuation.

When both fail (fine meshes) the halvings resolve the snap in time. Progress
inside a step goes to a :class:`ProgressReporter`; each try's outcome is a
:class:`~swimmer_fmu.solver.step.StepAttempt`.
"""

from __future__ import annotations

import math

from .options import FarRetry, Globalize
from .state import SwimmerConvergenceError

__all__ = ["ProgressReporter", "advance_substeps"]


class ProgressReporter:
    """Reports the progress inside one step to a ``hook(swimmer, fraction)``.

    The fraction of the step done is the share of the sub-steps converged so far
    plus, inside a globalized try, the try's share times the residual's progress
    on a log scale from its start to the tolerance (at most 0.95 of the share).
    Fractions only go up and stay in (0, 1). With ``hook`` None nothing is reported.
    """

    def __init__(self, hook, swimmer, tol):
        self.hook = hook
        self.swimmer = swimmer
        self.tol = tol
        self.base, self.span = 0.0, 1.0
        self.shown = 0.0

    def begin_try(self, base, span):
        """A try starts with ``base`` of the step done and covers ``span`` of it."""
        self.base, self.span = base, span

    def residual(self, r0, rn):
        """The residual of a globalized solve fell from ``r0`` to ``rn``."""
        if self.hook is None or rn <= 0 or r0 <= self.tol:
            return
        est = math.log(r0 / rn) / math.log(r0 / self.tol)
        frac = self.base + self.span * min(max(est, 0.0), 0.95)
        if frac > self.shown and 0.0 < frac < 1.0:
            self.shown = frac
            self.hook(self.swimmer, frac)

    def done(self, fraction):
        """Sub-steps covering ``fraction`` (< 1) of the step have converged."""
        if self.hook is not None and fraction > self.shown:
            self.shown = fraction
            self.hook(self.swimmer, self.shown)


def advance_substeps(dt, attempt, *, max_step_cuts, options, still, reporter, now):
    """Advance exactly ``dt`` (s) by tries of sub-steps.

    Parameters
    ----------
    attempt : callable(h, globalize) -> StepAttempt
        One try of a sub-step of length ``h``; on success the swimmer has moved on.
    max_step_cuts : int
        Halvings allowed below ``dt``.
    options : SolverOptions
    still : bool
        The field does not turn during the step.
    reporter : ProgressReporter
    now : callable() -> float
        The swimmer's time (for the error message).

    Raises
    ------
    SwimmerConvergenceError
        A sub-step of ``dt / 2**max_step_cuts`` failed.
    """
    h_min = dt / 2.0**max_step_cuts
    remaining, h = dt, dt
    failures = 0          # failed tries in a row
    # the immediate globalized retry: only for a first try that fails far out (a
    # try that fails far out after halvings is a fast transient, which shorter
    # steps resolve)
    far = FarRetry.UNUSED
    n_full = options.globalize_after
    while remaining > 0:
        h = min(h, remaining)
        if remaining - h <= 1e-9 * dt:
            h = remaining  # land exactly
        if failures == n_full:
            globalize = Globalize.FULL
        elif far is FarRetry.DUE:
            globalize = Globalize.QUICK
        else:
            globalize = Globalize.NONE
        if far is FarRetry.DUE:
            far = FarRetry.USED
        reporter.begin_try(1.0 - remaining / dt, h / dt)
        result = attempt(h, globalize)
        if result.converged:
            # after the full globalization, none again within this step
            failures = 0 if failures < n_full else n_full + 1
            remaining -= h
            h *= 2.0
            if remaining > 0:
                reporter.done(1.0 - remaining / dt)
        elif h <= h_min * (1 + 1e-9):
            raise SwimmerConvergenceError(
                f"Newton did not converge at t = {now():.6g} s even with dt = {h:.3g} s "
                f"({max_step_cuts} halvings of {dt:.3g} s, max_step_cuts = "
                f"{max_step_cuts}); the swimmer is left at its last "
                "converged state", now(), h)
        elif far is FarRetry.UNUSED and failures == 0 and globalize is Globalize.NONE and \
                result.first_turn > options.far_turn and still:
            # far outside Newton's reach (not a step too long for the dynamics):
            # the same step again, globalized, before any halving (still field
            # only, see the module docstring)
            far = FarRetry.DUE
        else:
            if globalize is not Globalize.QUICK:
                failures += 1      # (a failed immediate retry does not count)
            h /= 2.0

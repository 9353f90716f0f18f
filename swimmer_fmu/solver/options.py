"""Settings of the nonlinear solve that are not physics: thresholds and switches.

:class:`SolverOptions` holds the numbers that steer the globalization of a hard
step, and the switches that let a study (or a test) take one ingredient of the
solve away to see what it does. The defaults are the solver; a swimmer takes them
as ``Swimmer(params, options=SolverOptions(...))``. :class:`Globalize` and
:class:`FarRetry` are the states of the sub-step controller.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

__all__ = ["SolverOptions", "Globalize", "FarRetry"]


class Globalize(enum.Enum):
    """How a try solves its step.

    ``NONE``: Newton from the predictor (then from the start configuration).
    ``QUICK``: the immediate retry of a try that failed far outside Newton's
    reach: damped Newton from the twisted start, no plain Newton first (it would
    repeat the failure). ``FULL``: plain Newton, then pseudo-transient continuation.
    """

    NONE = "none"
    QUICK = "quick"
    FULL = "full"


class FarRetry(enum.Enum):
    """The immediate globalized retry of a step, at most once per step.

    ``UNUSED``: not yet wanted; ``DUE``: the next try is that retry; ``USED``:
    it was made.
    """

    UNUSED = "unused"
    DUE = "due"
    USED = "used"


@dataclass(frozen=True)
class SolverOptions:
    """Thresholds and switches of the nonlinear solve (defaults: the solver's).

    Attributes
    ----------
    far_turn : float
        rad. A first Newton increment that turns a nodal triad or a mesh edge by
        more than this means the start is far outside Newton's reach (linearized
        rotations mean nothing there): the try ends at once and, in a still
        field, the same step is retried globalized instead of being halved first.
        ``math.inf`` switches that retry off (the step is then cut).
    turn_cap : float
        rad. Largest turn of a nodal triad or a mesh edge per damped-Newton
        iteration: the range in which linearized rotations mean something.
    globalize_after : int
        Failed tries within one step after which the next try is globalized
        (pseudo-transient continuation).
    twisted_start : bool
        Start the damped Newton of a quick retry from the twisted film of the
        cold start (:func:`~swimmer_fmu.solver.coldstart.twist_start`); False
        starts it from the unchanged film.
    round_off_floor : bool
        Accept a Newton iterate at the round-off floor of its residual when the
        tolerance is below that floor; False takes the floor away (only the
        tolerance counts).
    exact_rigid_update : bool
        Apply the rigid turn of a Newton increment exactly
        (:meth:`~swimmer_fmu.solver.problem.StepProblem.translate`); False adds
        every increment (the same solution, another Newton path).
    reuse_tangent : bool
        Start each step's Newton with the factorized tangent of the last converged
        step of the same length, turned with the field (chord iterations; see
        :class:`~swimmer_fmu.solver.problem.Tangent`), and refactorize only when an
        iteration with it does not lower the residual fivefold. The same implicit
        step to the Newton tolerance, another Newton path; False factorizes
        afresh in every step. The state keeps where the tangent was formed
        (:class:`~swimmer_fmu.solver.state.Chord`), so the reuse carries over from one
        ``advance()`` call to the next while the inputs stay the same, and each call
        stays a function of the state it starts from.
    """

    far_turn: float = 5.0
    turn_cap: float = 0.5
    globalize_after: int = 4
    twisted_start: bool = True
    round_off_floor: bool = True
    exact_rigid_update: bool = True
    reuse_tangent: bool = True

    def __post_init__(self):
        for name in ("far_turn", "turn_cap"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v) \
                    or v <= 0:
                raise ValueError(f"{name} must be a number > 0 (rad), got {v!r}")
        if isinstance(self.globalize_after, bool) or not isinstance(self.globalize_after, int) \
                or self.globalize_after < 1:
            raise ValueError(f"globalize_after must be an integer >= 1, "
                             f"got {self.globalize_after!r}")

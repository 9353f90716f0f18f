"""The run protocol: twist the film in a still field, then rotate the field.

A run starts from the flat film. The field is first held still at ``phi0`` for
``twist_periods`` field periods (the bidirectional film twists into its chiral
shape there; optionally the field is raised to B in ``ramp`` equal increments over
the first of those periods, since a strong field switched on at once can defeat
Newton). Then the field rotates for ``cycles`` periods and, with ``periodic_tol``,
one period more at a time until the run is periodic or ``max_cycles`` periods have
run. The command line (``simulate``) and the sweep engine (and through it the
paper's figures) run this one protocol, so a point of a sweep and a command-line
run with the same settings compute the same steps.

:func:`run_protocol` calls only the swimmer's public API (``advance``, ``run``,
``params``, ``positions``, ``centroid``), so any object with that API can be driven.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

__all__ = ["Protocol", "ProtocolRun", "Stage", "DEFAULT_MAX_CYCLES", "default_twist_periods",
           "nominal_period", "nominal_step", "is_periodic", "run_protocol"]

#: periods a run with ``periodic_tol`` may take at most, unless ``max_cycles`` says otherwise
DEFAULT_MAX_CYCLES = 20


class Stage(enum.Enum):
    """The stage a step belongs to; its value is the label the progress shows."""

    TWIST = "twist"     # still field at phi0 (direction 0)
    ROTATE = "rotate"   # rotating field


def default_twist_periods(design):
    """Still-field periods before rotation: 2 for the bidirectional film, which must
    twist first to swim, 0 for the unidirectional one, which twists as it turns."""
    return 2.0 if design == "bidirectional" else 0.0


def nominal_step(params):
    """The solver's nominal time step, s (:attr:`SwimmerParameters.nominal_step`)."""
    return params.nominal_step


def nominal_period(params):
    """The period the protocol counts in, s: ``steps_per_period`` nominal steps
    (:attr:`SwimmerParameters.nominal_period`, equal to ``Swimmer(params).period``), so
    that a stage of whole periods is a whole number of steps."""
    return params.nominal_period


@dataclass(frozen=True)
class Protocol:
    """How one run drives the field.

    Attributes
    ----------
    twist_periods : float
        Field periods (>= 0) of still field at ``phi0`` before the field rotates.
    ramp : int
        0: the still field is on at once; n > 0: it is raised to B in n equal
        increments over the first still period (needs ``twist_periods > 0``).
    cycles : int
        Rotating periods (>= 1); with ``periodic_tol``, the least number.
    direction : int
        Rotation direction of the field about +x, -1 or +1.
    periodic_tol : float or None
        None: exactly ``cycles`` periods. A number in (0, 1): run on, one period
        at a time, until :func:`is_periodic` holds.
    max_cycles : int or None
        The cap on the rotating periods with ``periodic_tol`` (default
        ``DEFAULT_MAX_CYCLES``).

    The values are not checked here: the command line and the sweep spec check
    them where they can name the option or key; the swimmer refuses bad ones too.
    """

    twist_periods: float = 0.0
    ramp: int = 0
    cycles: int = 3
    direction: int = 1
    periodic_tol: float | None = None
    max_cycles: int | None = None

    def static_steps(self, steps_per_period):
        """Time steps of the still stage (for a progress count)."""
        twist, spp = self.twist_periods, steps_per_period
        if not twist > 0:
            return 0
        if not self.ramp:
            return int(math.ceil(twist * spp * (1 - 1e-12)))
        first = min(1.0, twist)
        n = self.ramp * max(1, int(math.ceil(first / self.ramp * spp * (1 - 1e-12))))
        if twist > first:
            n += max(1, int(math.ceil((twist - first) * spp * (1 - 1e-12))))
        return n


@dataclass
class ProtocolRun:
    """What :func:`run_protocol` gives back about the rotating stage.

    Attributes
    ----------
    last : SimulationResult
        The result of the last ``Swimmer.run`` call: with ``periodic_tol`` and
        extra periods, that of the last period alone.
    period_speeds : list of float
        Mean centroid x-velocity of every rotating period, m/s.
    shape_changes : list of float
        Per rotating period, the largest displacement of a node relative to the
        centroid over the period, / L (0 in a periodic state).
    periodic : bool or None
        None without ``periodic_tol``; with it, whether :func:`is_periodic` held.
    """

    last: object
    period_speeds: list
    shape_changes: list
    periodic: bool | None


def is_periodic(speeds, changes, tol):
    """Whether the last two period speeds agree, ``|U_k - U_(k-1)| <= tol |U_k|``, and the
    last period's shape change is at most ``tol`` (the film is the same, up to a
    translation, as one period before). The shape test catches a slow drift of the
    film's orientation that has not reached the speed yet."""
    if len(speeds) < 2:
        return False
    return (abs(speeds[-1] - speeds[-2]) <= tol * abs(speeds[-1])
            and changes[-1] <= tol)


def _staged(hook, stage):
    """``hook`` with the stage bound, or None (the swimmer then skips the call)."""
    if hook is None:
        return None
    return lambda *args: hook(*args, stage)


def _twist(sim, protocol, callback, substep):
    """The still stage: optional ramp of the field, then the rest at B."""
    p = sim.params
    period = nominal_period(p)
    static = protocol.twist_periods * period
    if protocol.ramp:
        first = min(1.0, protocol.twist_periods) * period
        for i in range(1, protocol.ramp + 1):
            sim.advance(first / protocol.ramp, field=p.field * i / protocol.ramp,
                        direction=0, callback=callback, substep=substep)
        static -= first
    if static > 0:
        sim.advance(static, field=p.field, direction=0, callback=callback, substep=substep)


def run_protocol(sim, protocol, *, on_stage=None, on_step=None, on_substep=None,
                 on_period=None):
    """Drive ``sim`` through ``protocol``; exceptions of the swimmer propagate.

    Parameters
    ----------
    sim : Swimmer
        Driven from its current state (a new swimmer: the flat film at rest).
    protocol : Protocol
    on_stage : callable, optional
        ``on_stage(stage)`` as a stage begins (:class:`Stage`; TWIST only when
        ``twist_periods > 0``).
    on_step : callable, optional
        ``on_step(sim, stage)`` after each time step.
    on_substep : callable, optional
        ``on_substep(sim, fraction, stage)`` inside a step that had to be cut
        (see ``Swimmer.advance``).
    on_period : callable, optional
        ``on_period(sim)`` at the end of each whole rotating period, after its
        shape change is recorded.

    Returns
    -------
    ProtocolRun
    """
    import numpy as np

    p = sim.params
    spp = p.steps_per_period
    if protocol.twist_periods > 0:
        if on_stage is not None:
            on_stage(Stage.TWIST)
        _twist(sim, protocol, _staged(on_step, Stage.TWIST), _staged(on_substep, Stage.TWIST))
    if on_stage is not None:
        on_stage(Stage.ROTATE)
    marks = [sim.positions - sim.centroid]
    changes, count = [], [0]

    def rotating_step(s):             # after each rotating step: mark whole periods
        count[0] += 1
        if count[0] % spp == 0:
            rel = s.positions - s.centroid
            changes.append(float(np.max(np.linalg.norm(rel - marks[-1], axis=1)) / p.length))
            marks.append(rel)
            if on_period is not None:
                on_period(s)
        if on_step is not None:
            on_step(s, Stage.ROTATE)

    substep = _staged(on_substep, Stage.ROTATE)
    out = sim.run(cycles=protocol.cycles, direction=protocol.direction,
                  callback=rotating_step, substep=substep)
    speeds = [float(v) for v in out.period_speeds]
    tol = protocol.periodic_tol
    periodic = None
    if tol is not None:
        most = DEFAULT_MAX_CYCLES if protocol.max_cycles is None else protocol.max_cycles
        periodic = is_periodic(speeds, changes, tol)
        while not periodic and len(speeds) < most:
            out = sim.run(cycles=1, direction=protocol.direction, callback=rotating_step,
                          substep=substep)
            speeds += [float(v) for v in out.period_speeds]
            periodic = is_periodic(speeds, changes, tol)
    return ProtocolRun(out, speeds, changes, periodic)

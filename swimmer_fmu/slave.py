"""The ChiralSwimmer FMU: a pythonfmu ``Fmi2Slave`` that maps FMI variables to a
:class:`~swimmer_fmu.solver.Swimmer` (FMI 2.0 co-simulation). No physics lives here.

Variables (the table below and :data:`swimmer_fmu.params.VARIABLES` are the single
source; the builder, :mod:`swimmer_fmu.fmu`, writes their units into
``modelDescription.xml``):

* inputs ``field`` (Real, T, >= 0), ``direction`` (Integer, -1, 0, +1) and the
  rotation axis ``axis.x``, ``axis.y``, ``axis.z`` (Real, any finite vector but zero,
  normalized here), held constant over a communication step (zero-order hold);
* outputs :data:`OUTPUTS` (centroid position and velocity, period-averaged speed,
  maximum twist, phase lag, equilibrium residual, heading of the film);
* parameters: every field of :class:`~swimmer_fmu.params.SwimmerParameters` under
  its own name except ``field``, whose role the input of that name takes (its start
  value is the parameter's default).

Error handling (the statuses and the reasons for them: docs/fmu.md, "Statuses and
errors"). pythonfmu 0.7.0 ignores what the slave methods return except
:meth:`do_step` (``False`` becomes ``fmi2Discard``), turns a Python exception that
escapes a method into ``fmi2Fatal``, and forwards log messages to the host only with
debug logging on. So:

* bad parameters (or a bad start value of ``field`` or of the axis, or a mesh that
  does not fit in memory) raise from :meth:`exit_initialization_mode`: the host
  gets ``fmi2Fatal``, the only non-OK status that call can return, and the reason
  in the exception text, which the wrapper logs; the reason also goes to
  ``sys.stderr``, once, because the host's logger may be off;
* a bad input (NaN or negative field, direction outside {-1, 0, 1}, a zero or
  non-finite axis), a bad step size, a step from behind the instance's time, a
  solver failure after its step cuts, or any unexpected error in a step is logged
  with status ``discard`` and the step returns ``fmi2Discard`` with the instance
  back at the start of the step, so the host may retry with a smaller step or
  restore a saved FMU state and go on;
* a step that starts ahead of the instance's time (hosts that advance their clock
  after a Discard) integrates the gap with the current inputs and is logged with
  status ``warning``;
* a refused ``fmi2SetFMUstate`` (a state of another model or corrupt bytes) is
  logged with status ``warning`` (the call returns OK), the instance keeps its
  state, and the next ``fmi2DoStep`` returns ``fmi2Discard`` until a valid state is
  set, so that the host cannot go on unknowingly from the wrong state.

FMU state: the whole solver state (:class:`~swimmer_fmu.solver.SwimmerState`,
copied, with the field frame), the inputs and the outputs; serialized exactly
(binary64, no pickle).

The variables added with the axis (the axis inputs, the heading outputs) are
registered after the parameters, so that the value references of the others are
those of the FMU without them.

The solver is imported on first use, not with this module: the builder and
pythonfmu import this module to read the variables, which needs only the tables.
"""

from __future__ import annotations

import ctypes
import json
import math
import sys
from dataclasses import dataclass

from pythonfmu import Fmi2Slave
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Integer, Real, String

from . import __version__
from .params import (VARIABLE, VARIABLES, SwimmerParameters, check_axis, check_direction,
                     check_field)

__all__ = ["ChiralSwimmer", "FMUInitializationError", "INPUTS", "OUTPUTS", "PARAMETERS",
           "DEFAULT_EXPERIMENT"]

#: Inputs: (name, kind, unit, start, description).
INPUTS = (
    ("field", float, "T", VARIABLE["field"].default,
     "magnitude B of the rotating magnetic field (>= 0), held constant over a "
     "communication step (zero-order hold)"),
    ("direction", int, "", 1,
     "rotation direction of the field about its axis (axis.x, axis.y, axis.z; +x by "
     "default): +1, -1, or 0 to hold the field still (the bidirectional film twists in "
     "a still field); held constant over a communication step"),
    ("axis.x", float, "", 1.0,
     "x of the field's rotation axis n (the FMU normalizes (axis.x, axis.y, axis.z); "
     "finite, not all zero), held constant over a communication step"),
    ("axis.y", float, "", 0.0, "y of the field's rotation axis n (see axis.x)"),
    ("axis.z", float, "", 0.0, "z of the field's rotation axis n (see axis.x)"),
)

#: The names of the axis inputs, in the order (x, y, z).
AXIS = tuple(row[0] for row in INPUTS if row[0].startswith("axis."))

#: Outputs: (name, unit, description).
OUTPUTS = (
    ("position.x", "m", "x of the film's area centroid"),
    ("position.y", "m", "y of the film's area centroid"),
    ("position.z", "m", "z of the film's area centroid"),
    ("velocity.x", "m/s", "x-velocity of the centroid over the last internal time step"),
    ("velocity.y", "m/s", "y-velocity of the centroid over the last internal time step"),
    ("velocity.z", "m/s", "z-velocity of the centroid over the last internal time step"),
    ("period_speed", "m/s",
     "mean x-velocity of the centroid over the last field period (over the time elapsed "
     "if shorter; 0 at the start)"),
    ("theta_max", "rad", "maximum twist of the film, max |psi(x) - psi(L)|"),
    ("phase_lag", "rad",
     "lag of the magnetization of the end at x = 0 behind the field, in (-pi, pi]"),
    ("equilibrium_residual", "",
     "net force and torque on the film (fluid + magnetic) after the last step, relative "
     "to the bending-moment scale (~1e-11 when converged)"),
    ("heading.x", "",
     "x of the film's heading: the unit vector from the mean position of its x = 0 end "
     "to that of its x = L end (+x at the start)"),
    ("heading.y", "", "y of the film's heading (see heading.x)"),
    ("heading.z", "", "z of the film's heading (see heading.x)"),
)

#: How many inputs and outputs come before the axis inputs and the heading outputs:
#: those are registered after the parameters (value references of the others kept).
_FIRST_INPUTS = next(i for i, row in enumerate(INPUTS) if row[0] in AXIS)
_FIRST_OUTPUTS = next(i for i, row in enumerate(OUTPUTS) if row[0].startswith("heading."))

#: Parameters: the variable table without ``field`` (an input here).
PARAMETERS = tuple(v for v in VARIABLES if v.name != "field")

#: DefaultExperiment: the default bidirectional film in water, turning from t = 0,
#: twenty field periods (it swims about 1.5 film lengths toward -x), sampled twice a
#: period: the step is a multiple of the internal step (period / steps_per_period), so
#: the FMU takes no shorter internal steps than Swimmer.advance would.
DEFAULT_EXPERIMENT = dict(start_time=0.0, stop_time=0.2, step_size=0.005)

_KINDS = {float: Real, int: Integer, str: String}


@dataclass
class _Snapshot:
    """An FMU state: the solver state and the slave's own values (all copies)."""

    swimmer: object            # SwimmerState (with the field frame), or None before
    inputs: dict               # initialization; the inputs as the host set them
    outputs: tuple
    parameters: dict
    error: str = ""            # set on a state that could not be deserialized


_MAGIC = b"ChiralSwimmer FMU state 1\n"


class FMUInitializationError(RuntimeError):
    """Raised by :meth:`ChiralSwimmer.exit_initialization_mode` to refuse the
    parameters; the wrapper makes it ``fmi2Fatal`` and logs its text."""


class ChiralSwimmer(Fmi2Slave):
    """FMI 2.0 co-simulation slave around :class:`~swimmer_fmu.solver.Swimmer`."""

    author = "chiral-swimmer developers"
    description = ("Partially magnetic flexible film swimming in Stokes flow under a "
                   "rotating magnetic field: nonlinear shell finite elements, Stokeslet "
                   "boundary elements and magnetic body couples, implicitly coupled")
    version = __version__
    default_experiment = DefaultExperiment(**DEFAULT_EXPERIMENT)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._par = {v.name: v.default for v in PARAMETERS}
        # the inputs as the host set them (the axis unnormalized)
        self._in = {name: kind(start) for name, kind, _, start, _ in INPUTS}
        self._out = [0.0] * len(OUTPUTS)
        self._sim = None
        self._params = None
        self._init_refusal = ""   # why initialization refused the parameters
        self._state_refusal = ""  # why the last fmi2SetFMUstate was refused
        self._initialized = False
        self._register_inputs(INPUTS[:_FIRST_INPUTS])
        self._register_outputs(range(_FIRST_OUTPUTS))
        self._register_parameters()
        self._register_inputs(INPUTS[_FIRST_INPUTS:])
        self._register_outputs(range(_FIRST_OUTPUTS, len(OUTPUTS)))

    def _register_inputs(self, rows):
        for name, kind, unit, start, text in rows:
            var = _KINDS[kind](name, causality=Fmi2Causality.input,
                               variability=(Fmi2Variability.continuous if kind is float
                                            else Fmi2Variability.discrete),
                               description=text, getter=(lambda n=name: self._in[n]),
                               setter=(lambda v, n=name: self._set_input(n, v)))
            self.register_variable(var, nested=False)

    def _register_outputs(self, indices):
        for k in indices:
            name, unit, text = OUTPUTS[k]
            var = Real(name, causality=Fmi2Causality.output,
                       variability=Fmi2Variability.continuous, initial=Fmi2Initial.calculated,
                       description=text, getter=(lambda k=k: self._out[k]),
                       setter=(lambda v, n=name: self._refuse_set(n)))
            self.register_variable(var, nested=False)

    def _register_parameters(self):
        for v in PARAMETERS:
            var = _KINDS[v.kind](v.name, causality=Fmi2Causality.parameter,
                                 variability=Fmi2Variability.fixed, initial=Fmi2Initial.exact,
                                 description=f"{v.description} ({v.range_text})",
                                 getter=(lambda n=v.name: self._par[n]),
                                 setter=(lambda x, n=v.name: self._set_parameter(n, x)))
            self.register_variable(var, nested=False)

    # ------------------------------------------------------------ setters (never raise)
    def _set_input(self, name, value):
        self._in[name] = value

    def _set_parameter(self, name, value):
        if self._initialized:
            # the call returns OK (pythonfmu cannot say otherwise): a warning, not an error
            self.log(f"parameter {name} cannot change after initialization (it is fixed); "
                     f"{value!r} ignored, it stays {self._par[name]!r}", Fmi2Status.warning)
            return
        self._par[name] = value

    def _refuse_set(self, name):
        self.log(f"{name} is an output: it cannot be set (ignored)", Fmi2Status.warning)

    # ------------------------------------------------------------------ lifecycle
    def exit_initialization_mode(self):
        try:
            self._init_refusal = self._initialize()
        except Exception as exc:
            self._init_refusal = f"initialization failed: {type(exc).__name__}: {exc}"
        self._initialized = True
        if self._init_refusal:
            self._refuse_initialization(self._init_refusal)

    def _refuse_initialization(self, reason):
        # The host's logger may be off (pythonfmu forwards nothing then), so the
        # reason also goes to stderr; this runs once per instance, as initialization does.
        text = f"ChiralSwimmer instance {self.instance_name!r}: {reason}"
        try:
            print(text, file=sys.stderr, flush=True)
        except Exception:  # no usable stderr (e.g. a windowed host): the log remains
            pass
        # The wrapper drains the log queue while the exception is pending, which
        # loses the exception's text ("unknown error"): what is queued goes into it.
        pending = [m.msg for m in self.log_queue]
        self.log_queue.clear()
        _offset_wrapper_release(self)
        raise FMUInitializationError("; ".join(pending + [reason]))

    def _initialize(self):
        """Build the solver; returns why the parameters are refused, or ""."""
        from .solver import Swimmer

        try:
            field = _input_field(self._in["field"])
            _input_axis(self._axis_input())
            params = SwimmerParameters(field=field, **self._par)
        except (TypeError, ValueError) as exc:
            return f"parameters refused: {exc}"
        try:
            self._sim = Swimmer(params)
        except MemoryError as exc:
            return f"parameters refused: the mesh does not fit in memory ({exc})"
        self._params = params
        self._prepare()
        self._update_outputs()
        self.log(f"ChiralSwimmer {__version__}: {params.design}, Fn = "
                 f"{params.fluid_number:.4g}, Mn = {params.magnetic_number:.4g} at the start "
                 f"field, mesh {params.nx} x {params.ny} {params.mesh_grading}, "
                 f"{params.steps_per_period} steps per period", Fmi2Status.ok, "logAll")
        return ""

    def _prepare(self):
        """Load the solver's compiled kernels here, in initialization, so that the first
        doStep of a real-time host meets the time of the others (Swimmer.prepare)."""
        import time
        t0 = time.perf_counter()
        try:
            self._sim.prepare()
        except Exception as exc:  # the kernels then load in the first doStep instead
            self.log(f"the compiled kernels could not be loaded at initialization "
                     f"({type(exc).__name__}: {exc}); the first doStep loads them",
                     Fmi2Status.warning)
            return
        self.log(f"compiled kernels ready in {time.perf_counter() - t0:.3f} s",
                 Fmi2Status.ok, "logAll")

    def do_step(self, current_time, step_size):
        try:
            return self._do_step(current_time, step_size)
        except Exception as exc:  # a bug must not kill the host: discard the step
            if self._sim is not None and self._step_start is not None:
                self._sim.set_state(self._step_start)
                self._update_outputs()
            self.log(f"doStep at t = {current_time!r} s failed unexpectedly: "
                     f"{type(exc).__name__}: {exc}; the instance is back at t = "
                     f"{self._sim.time if self._sim else 0.0!r} s", Fmi2Status.discard)
            return False

    # the state at the start of the current step; a class default so that do_step's
    # handler can tell whether _do_step got as far as saving it
    _step_start = None

    def _refuse(self, text):
        self.log(text, Fmi2Status.discard)
        return False

    def _do_step(self, current_time, step_size):
        from .solver import SwimmerConvergenceError

        self._step_start = None
        refusal = self._init_refusal or self._state_refusal
        if refusal:
            return self._refuse(f"doStep refused: {refusal}")
        if self._sim is None:
            return self._refuse("doStep refused: the instance is not initialized")
        sim = self._sim
        h = float(step_size)
        if not (math.isfinite(h) and h >= 0):
            return self._refuse(f"doStep refused: communication step size must be a finite "
                                f"number >= 0 (s), got {step_size!r}")
        t = float(current_time)
        start = sim.time
        tol = 1e-9 * max(h, abs(t), 1e-300)
        if not math.isfinite(t) or t < start - tol:
            return self._refuse(f"doStep refused: current communication point "
                                f"{current_time!r} s is behind the instance's time "
                                f"{start!r} s (restore a saved FMU state to go back)")
        ahead = t - start > tol
        try:
            field = _input_field(self._in["field"])
            d = _input_direction(self._in["direction"])
            axis = self._unit_axis()
        except ValueError as exc:
            lag = (f"; the instance stays at t = {start!r} s, the next step with valid "
                   "inputs integrates up to it" if ahead else "")
            return self._refuse(f"doStep refused at t = {t!r} s: {exc}; state "
                                f"unchanged{lag}")
        self._step_start = sim.get_state()
        try:
            # land on the host's grid: end exactly at current_time + step_size
            sim.advance(max(t + h - start, 0.0), field=field, direction=d, axis=axis)
        except SwimmerConvergenceError as exc:
            sim.set_state(self._step_start)
            self._update_outputs()
            return self._refuse(
                f"doStep discarded from t = {start!r} s to {t + h!r} s: {exc}. The "
                f"instance is back at t = {start!r} s: retry with a smaller communication "
                "step or restore a saved FMU state")
        self._update_outputs()
        if ahead:
            # Hosts such as Ecos and OMSimulator advance their clock after a
            # discarded step instead of retrying it; refusing from then on would
            # freeze the instance for good.
            self.log(f"doStep from t = {t!r} s, ahead of the instance's time {start!r} s "
                     f"(a host that went on after a discarded step): the gap from "
                     f"{start!r} s to {t!r} s was integrated with the current inputs "
                     f"(field {field!r} T, direction {d:+d}, axis "
                     f"{_axis_text(axis)}), the instance is at "
                     f"t = {sim.time!r} s", Fmi2Status.warning)
        return True

    def terminate(self):
        pass

    def _axis_input(self):
        """The axis inputs as the host set them, (x, y, z)."""
        return tuple(self._in[n] for n in AXIS)

    # the last axis inputs and their unit vector (a host sets the same ones every step)
    _axis_seen = (None, None)

    def _unit_axis(self):
        """The axis inputs normalized (:func:`_input_axis`; ``ValueError`` naming them),
        the last result again while the inputs are unchanged."""
        raw = self._axis_input()
        seen, unit = self._axis_seen
        if raw != seen or any(type(a) is not type(b) for a, b in zip(raw, seen)):
            unit = _input_axis(raw)
            self._axis_seen = (raw, unit)
        return unit.copy()

    # ------------------------------------------------------------------ outputs
    def _update_outputs(self):
        o = self._sim.outputs()
        c, v, res, e = o.centroid, o.velocity, o.equilibrium_residual, o.heading
        self._out = [float(c[0]), float(c[1]), float(c[2]), float(v[0]), float(v[1]),
                     float(v[2]), float(o.mean_velocity[0]), float(o.theta_max),
                     float(o.phase_lag), float(max(res[0], res[1])), float(e[0]),
                     float(e[1]), float(e[2])]

    # ------------------------------------------------------------------ FMU state
    def _get_fmu_state(self):
        return _Snapshot(None if self._sim is None else self._sim.get_state(),
                         dict(self._in), tuple(self._out), dict(self._par))

    def _set_fmu_state(self, state):
        try:
            self._restore(state)
        except Exception as exc:
            self._state_refusal = (f"the last fmi2SetFMUstate was refused "
                                   f"({type(exc).__name__}: {exc}); set a valid FMU state "
                                   "to go on")
            # the call returns OK (pythonfmu cannot say otherwise); the next doStep
            # returns fmi2Discard with this reason
            self.log(self._state_refusal, Fmi2Status.warning)

    def _restore(self, state):
        if not isinstance(state, _Snapshot):
            raise TypeError(f"not a ChiralSwimmer FMU state: {type(state).__name__}")
        if state.error:
            raise ValueError(state.error)
        if state.parameters != self._par:
            diff = sorted(k for k in self._par if state.parameters.get(k) != self._par[k])
            raise ValueError(f"the state belongs to an instance with other parameters "
                             f"({', '.join(diff)})")
        if (state.swimmer is None) != (self._sim is None):
            raise ValueError("the state was saved " + ("before" if state.swimmer is None
                                                       else "after") +
                             " initialization, this instance is not in that phase")
        if self._sim is not None:
            self._sim.set_state(state.swimmer)      # validates, copies
        self._in = dict(state.inputs)
        self._out = list(state.outputs)
        if len(self._out) == _FIRST_OUTPUTS:
            # a state of the FMU before the heading outputs: they follow from the state
            self._out += ([0.0] * 3 if self._sim is None
                          else [float(x) for x in self._sim.heading])
        self._state_refusal = ""

    @staticmethod
    def _fmu_state_to_bytes(state):
        try:
            inputs = state.inputs
            head = {"parameters": state.parameters, "field": float(inputs["field"]).hex(),
                    "direction": int(inputs["direction"]),
                    "axis": [float(inputs[n]).hex() for n in AXIS],
                    "outputs": [float(x).hex() for x in state.outputs],
                    "error": state.error}
            head = json.dumps(head).encode()
            body = b"" if state.swimmer is None else state.swimmer.to_bytes()
            return _MAGIC + len(head).to_bytes(8, "little") + head + body
        except Exception:  # never escape; an empty blob is refused on deserialization
            return b""

    @staticmethod
    def _fmu_state_from_bytes(data):
        try:
            return _snapshot_from_bytes(data)
        except Exception as exc:  # reported when the host sets this state
            return _Snapshot(None, {}, (), {}, error=f"cannot deserialize FMU state: {exc}")


def _snapshot_from_bytes(data):
    from .solver import SwimmerState

    data = bytes(data)
    if not data.startswith(_MAGIC):
        raise ValueError("not a serialized ChiralSwimmer FMU state (wrong header)")
    k = len(_MAGIC)
    n = int.from_bytes(data[k:k + 8], "little")
    head = json.loads(data[k + 8:k + 8 + n].decode())
    body = data[k + 8 + n:]
    swimmer = SwimmerState.from_bytes(body) if body else None
    # a state of the FMU before the axis inputs has no "axis": the default axis
    axis = [float.fromhex(x) for x in head["axis"]] if "axis" in head else \
        [start for name, _, _, start, _ in INPUTS if name in AXIS]
    inputs = {"field": float.fromhex(head["field"]), "direction": int(head["direction"]),
              **dict(zip(AXIS, axis))}
    outputs = tuple(float.fromhex(x) for x in head["outputs"])
    if len(outputs) not in (_FIRST_OUTPUTS, len(OUTPUTS)):
        raise ValueError(f"{len(outputs)} outputs in the state, this FMU has {len(OUTPUTS)}")
    return _Snapshot(swimmer, inputs, outputs, dict(head["parameters"]),
                     str(head.get("error", "")))


def _offset_wrapper_release(slave):
    """Add one reference to the objects pythonfmu 0.7.0 releases twice after an
    exception (``handle_py_exception`` calls ``cleanPyObject``, and
    ``fmi2FreeInstance`` calls it again: the instance, its log queue and its class).

    Without it, a host that frees the instance after the failure (libcosim, Ecos,
    OMSimulator, controllers/runner.py) drops these objects below their true reference
    counts. If a later wrapper releases them once only, the price is one leaked
    instance per failed initialization, not a crash.
    """
    try:
        incref = ctypes.pythonapi.Py_IncRef
    except (AttributeError, OSError):  # no C API in reach: nothing safer to do
        return
    incref.argtypes = [ctypes.py_object]
    incref.restype = None
    for obj in (slave, slave.log_queue, type(slave)):
        incref(obj)


def _input_field(value):
    """The input ``field`` as a float, T; ``ValueError`` naming it as the input."""
    try:
        return check_field(value)
    except ValueError as exc:
        raise ValueError(f"input {exc}") from None


def _input_axis(value):
    """The axis inputs normalized, a unit (3,) array; ``ValueError`` naming them."""
    try:
        return check_axis(value)
    except ValueError as exc:
        raise ValueError(f"input (axis.x, axis.y, axis.z): {exc}") from None


def _axis_text(axis):
    return "(" + ", ".join(repr(float(x)) for x in axis) + ")"


def _input_direction(value):
    """The input ``direction`` as -1, 0 or 1; ``ValueError`` naming it as the input."""
    try:
        return check_direction(value)
    except ValueError as exc:
        raise ValueError(f"input {exc}") from None

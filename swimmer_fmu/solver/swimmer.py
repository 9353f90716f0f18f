"""The swimmer: the time stepper's front, holding the state and the public calls.

:class:`Swimmer` keeps the :class:`~swimmer_fmu.solver.state.SwimmerState` and
answers the observables (centroid, velocity, twist, phase lag); ``advance`` and
``run`` move it on. The parts it composes live beside it: the discrete film
(:mod:`.model`), one step (:mod:`.step`, over the step problem of :mod:`.problem`,
the Newton family of :mod:`.newton` and the cold start of :mod:`.coldstart`) and
the sub-step controller (:mod:`.substeps`).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

try:  # BLAS thread control; optional so that hosts with only numpy and scipy work
    from threadpoolctl import ThreadpoolController as _ThreadpoolController
except ImportError:  # pragma: no cover
    _ThreadpoolController = None

from .. import magnetics
from ..params import INTEGRATORS, SwimmerParameters, check_axis, check_direction, \
    check_duration, check_field, is_real_number
from .model import build_film_model
from .options import Globalize, SolverOptions
from .recording import Recorder
from .state import SwimmerConvergenceError, SwimmerState, check_state_values, \
    extended_track, track_velocity
from .step import StepAttempt, Stepper
from .substeps import ProgressReporter, advance_substeps

__all__ = ["Swimmer", "SwimmerOutputs"]

#: The field (T) that :meth:`Swimmer.prepare` weakens for parameters with none.
_PREPARE_FIELD = SwimmerParameters().field


@functools.lru_cache(maxsize=1)
def _blas_controller():
    """The BLAS libraries of this process (threadpoolctl), found once: finding them
    scans the loaded libraries (milliseconds), setting their threads does not."""
    return None if _ThreadpoolController is None else _ThreadpoolController()


class Swimmer:
    """Time stepper of the free magnetic film in Stokes flow.

    Parameters
    ----------
    params : SwimmerParameters
        Physical parameters, mesh and solver settings (SI units).
    integrator : {'corotating', 'backward_euler'}, optional
        Time integrator: backward Euler in the frame turning with the field (the
        periodic state is then independent of the step size) or in the
        laboratory frame. Default: the parameters' ``integrator`` (itself
        'corotating' by default).
    blas_threads : int or None
        BLAS threads while stepping (threadpoolctl, if installed); default 1,
        which keeps a step steady when other processes load the cores. None
        leaves the process setting alone.
    options : SolverOptions, optional
        Thresholds and switches of the nonlinear solve (default: the solver's).
    orientation : (3, 3) array, optional
        A rotation matrix Q (orthonormal to 1e-12, determinant +1) that turns the
        whole initial problem about the origin of the mesh coordinates: nodal
        positions ``X -> X Q^T``, nodal triads ``-> Q``, the field frame
        ``(e1, e2, n) -> (Q e1, Q e2, Q n)``. Default: the identity (the film
        along +x, the field about +x).

    Notes
    -----
    No global state: several swimmers may run side by side (threads or
    processes). Nothing is printed; long runs report through ``callback``.
    """

    def __init__(self, params: SwimmerParameters, *, integrator=None, blas_threads=1,
                 options=None, orientation=None):
        if blas_threads is not None and (isinstance(blas_threads, bool) or
                                         not isinstance(blas_threads, (int, np.integer))
                                         or blas_threads < 1):
            raise ValueError(f"blas_threads must be None or an integer >= 1, "
                             f"got {blas_threads!r}")
        self.blas_threads = None if blas_threads is None else int(blas_threads)
        if integrator is None:
            integrator = getattr(params, "integrator", "corotating")
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
        if not isinstance(params, SwimmerParameters):
            raise TypeError(f"params must be a SwimmerParameters, got {type(params).__name__}")
        if options is None:
            options = SolverOptions()
        if not isinstance(options, SolverOptions):
            raise TypeError(f"options must be a SolverOptions, got {type(options).__name__}")
        Q = _check_orientation(orientation)
        self.params = p = params
        self.model = m = build_film_model(p)
        n = m.n_nodes
        self._dt_nominal = p.nominal_step
        if Q is None:
            X, R, F = m.nodes.copy(), np.eye(3), np.array(magnetics.DEFAULT_FRAME)
        else:
            X, R, F = m.nodes @ Q.T, Q, Q @ magnetics.DEFAULT_FRAME
        self._state = SwimmerState(0.0, float(p.phi0), float(p.field), 0, X,
                                   np.broadcast_to(R, (n, 3, 3)).copy(), np.zeros(3),
                                   field_frame=F)
        self._state.track = np.array([[0.0, *(m.weights @ X)]])
        self._stepper = Stepper(m, integrator, options)
        self._last_attempt = StepAttempt(0.0, Globalize.NONE, False, 0)
        self._last_newton_iterations = 0
        self._equilibrium_residual = np.zeros(2)

    # ------------------------------------------------------------ the film
    @property
    def integrator(self):
        """The time integrator, 'corotating' or 'backward_euler'."""
        return self._stepper.integrator

    @property
    def options(self):
        """The :class:`SolverOptions` of the nonlinear solve."""
        return self._stepper.options

    @property
    def mesh(self):
        """The flat film mesh (:class:`~swimmer_fmu.mesh.Mesh`, magnetic parts tagged)."""
        return self.model.mesh

    @property
    def nx(self):
        return self.params.nx

    @property
    def ny(self):
        return self.params.ny

    @property
    def n_nodes(self):
        return self.model.n_nodes

    @property
    def triangles(self):
        """Triangles (E, 3) of the film."""
        return self.model.triangles

    @property
    def shell(self):
        """The film's :class:`~swimmer_fmu.shell.ShellModel`."""
        return self.model.shell

    @property
    def fingerprint(self):
        """Digest of the parameters and the mesh (states carry it)."""
        return self.model.fingerprint

    # ------------------------------------------------------ solver reports
    @property
    def timings(self):
        """Wall time spent so far per part of the step, s (a dict; reset its values
        to time a stretch): ``fluid_assembly``, ``fluid_factorization``,
        ``shell_assembly``, ``tangent_assembly``, ``newton_solve``."""
        return self._stepper.timings

    @property
    def equilibrium_residual(self):
        """Net force and torque on the film after the last step, (2,): force times L
        and torque, in units of the moment scale ``G h^3 W / L`` (zero to solver
        tolerance)."""
        return self._equilibrium_residual

    @property
    def last_attempt(self):
        """The :class:`~swimmer_fmu.solver.substeps.StepAttempt` of the last try."""
        return self._last_attempt

    @property
    def last_factorizations(self):
        """Tangent factorizations of the last try (of a sub-step)."""
        return self._last_attempt.factorizations

    @property
    def last_newton_iterations(self):
        """Newton iterations of the last converged Newton solve."""
        return self._last_newton_iterations

    # ------------------------------------------------------------------ state
    @property
    def time(self):
        """Current time, s."""
        return self._state.time

    @property
    def phase(self):
        """Current field angle phi, rad."""
        return self._state.phase

    @property
    def positions(self):
        """Current nodal positions (N, 3), m (a copy)."""
        return self._state.positions.copy()

    @property
    def rotations(self):
        """Current nodal rotations (N, 3, 3) (a copy)."""
        return self._state.rotations.copy()

    @property
    def centroid(self):
        """Area-weighted material centroid of the film (3,), m."""
        return self.model.weights @ self._state.positions

    @property
    def velocity(self):
        """Centroid velocity over the last time step (3,), m/s."""
        return self._state.velocity.copy()

    @property
    def rotating_field(self):
        """The field now (:class:`~swimmer_fmu.magnetics.RotatingField`)."""
        st = self._state
        return magnetics.RotatingField(st.field, st.phase, st.direction, self.params.frequency,
                                       st.field_frame.copy())

    @property
    def field_vector(self):
        """Field vector applied now (3,), T: ``B (cos phi e1 + sin phi e2)``."""
        st = self._state
        return magnetics.field_vector(st.field, st.phase, st.field_frame)

    @property
    def axis(self):
        """The field's rotation axis n now (3,), a unit vector (+x by default)."""
        return self._state.field_frame[:, 2].copy()

    @property
    def field_frame(self):
        """The field frame now (3, 3), columns (e1, e2, n): the field is
        ``B (cos phi e1 + sin phi e2)`` (a copy)."""
        return self._state.field_frame.copy()

    @property
    def heading(self):
        """Unit vector (3,) from the mean position of the nodes of the x = 0 end of
        the film to that of the x = L end (mesh tags ``end_x_min``, ``end_x_max``)."""
        return self.model.heading(self._state.positions)

    @property
    def dt(self):
        """Nominal time step, s (:attr:`SwimmerParameters.nominal_step`)."""
        return self._dt_nominal

    @property
    def period(self):
        """Field period, s (for a static field: ``steps_per_period`` nominal steps)."""
        return self._dt_nominal * self.params.steps_per_period

    def get_state(self):
        """A deep copy of the full solver state (:class:`SwimmerState`), fingerprinted."""
        state = self._state.copy()
        state.fingerprint = self.fingerprint
        return state

    def set_state(self, state):
        """Restore a state from :meth:`get_state` exactly (the swimmer keeps a copy).

        The state is checked first and refused with ``ValueError`` naming what is
        wrong, the swimmer unchanged: it must come from a swimmer with the same
        parameters and mesh (fingerprint), and be sane (finite, rotations
        orthonormal, direction in {-1, 0, 1}, field >= 0).
        """
        if not isinstance(state, SwimmerState):
            raise TypeError(f"state must be a SwimmerState, got {type(state).__name__}")
        n = self.n_nodes
        pos = np.asarray(state.positions)
        rot = np.asarray(state.rotations)
        if pos.shape != (n, 3) or rot.shape != (n, 3, 3):
            raise ValueError(f"state is for another mesh: positions {pos.shape}, "
                             f"expected ({n}, 3)")
        if state.fingerprint and state.fingerprint != self.fingerprint:
            raise ValueError("state belongs to a swimmer with other parameters or another "
                             f"mesh (fingerprint {state.fingerprint}, this swimmer "
                             f"{self.fingerprint})")
        check_state_values(state, n)
        self._state = state.copy()
        self._state.fingerprint = ""

    def mean_velocity(self, window=None):
        """Mean centroid velocity over the last ``window`` seconds, m/s (3,).

        ``window`` defaults to one field period (:attr:`period`) and is cut to
        the time elapsed; at ``t = 0`` the result is zero. The centroid is
        interpolated linearly between converged sub-steps.
        """
        if window is not None and not is_real_number(window):
            raise ValueError(f"window must be a finite number > 0 (s), got {window!r}")
        T = self.period if window is None else float(window)
        if not (math.isfinite(T) and T > 0):
            raise ValueError(f"window must be a finite number > 0 (s), got {window!r}")
        return track_velocity(self._state.track, T)

    def _extend_track(self):
        """Append the current centroid to the track, keep the last period (and one more)."""
        self._state.track = extended_track(self._state.track, self._state.time, self.centroid,
                                           self.period)

    # --------------------------------------------------------------- geometry
    def twist_profile(self):
        """Twist along the film.

        Returns
        -------
        x : (nx + 1,) float
            Reference x stations, m.
        theta : (nx + 1,) float
            ``psi(x) - psi(L)``, rad, with psi the angle in the (e1, e2) plane of
            the field frame (the y-z plane by default, from +y) of the vector from
            the y = -W/2 edge to the y = +W/2 edge, unwrapped along x.
        """
        return self.model.twist_profile(self._state.positions, self._state.field_frame)

    def theta_max(self):
        """Maximum absolute twist, rad."""
        return self.model.twist_max(self._state.positions, self._state.field_frame)

    def magnetization_angle(self, part=0):
        """Angle of the net moment of magnetic part ``part`` in the (e1, e2) plane of
        the field frame, from e1 (the y-z plane from +y by default), rad: the
        field's phase is measured the same way.

        ``part`` 0 is the part at x = 0; for the bidirectional design part 1 is
        the one at x = L (magnetized along -y in the flat state).
        """
        return self.model.magnetization_angle(self._state.positions, part,
                                              self._state.field_frame)

    def phase_lag(self):
        """Lag of the first magnetic part behind the field, rad, in (-pi, pi].

        Positive when the magnetization trails the field in the current
        rotation direction (for direction 0, in the +phi sense).
        """
        return _phase_lag(self._state, self.magnetization_angle(0))

    def outputs(self):
        """What the FMU reports after a step, in one call (:class:`SwimmerOutputs`):
        the same values, bit for bit, as :attr:`centroid`, :attr:`velocity`,
        :meth:`mean_velocity`, :meth:`theta_max`, :meth:`phase_lag`, :attr:`heading`
        and :attr:`equilibrium_residual`, with the compiled outputs in one call
        (about 10 us on 10 x 2, against 25-45 us one by one)."""
        st = self._state
        heading, mean_velocity, theta_max, angle = self.model.outputs(
            st.positions, st.track, self.period, st.field_frame)
        return SwimmerOutputs(self.centroid, st.velocity.copy(), mean_velocity, theta_max,
                              _phase_lag(st, angle), heading,
                              self._equilibrium_residual.copy())

    # ------------------------------------------------------------ time steps
    def _try_step(self, dt, globalize, reporter):
        """One try of a step of ``dt`` from the current state (a
        :class:`StepAttempt`); on success the state moves on."""
        attempt, end = self._stepper.attempt(self._state, dt, globalize, reporter)
        self._last_attempt = attempt
        if attempt.newton_iterations is not None:
            self._last_newton_iterations = attempt.newton_iterations
        if end is not None:
            self._state, self._equilibrium_residual = end
            self._extend_track()
        return attempt

    def _step(self, dt, on_substep=None, on_try=None):
        """Advance exactly ``dt`` by sub-steps (:func:`advance_substeps`).

        BLAS runs on ``blas_threads`` threads meanwhile (threadpoolctl, through a
        controller made once per process): the dense systems here are small, and
        threads that contend with other processes slow a small LU down many times
        over."""
        reporter = ProgressReporter(on_substep, self, self.params.newton_tol)
        self._stepper.begin_step()

        def attempt(h, globalize):
            result = self._try_step(h, globalize, reporter)
            if on_try is not None:
                on_try(self, result)
            return result

        def substeps():
            advance_substeps(dt, attempt, max_step_cuts=self.params.max_step_cuts,
                             options=self._stepper.options, still=self.rotating_field.is_still,
                             reporter=reporter, now=lambda: self.time)

        controller = None if self.blas_threads is None else _blas_controller()
        if controller is not None:
            with controller.limit(limits=self.blas_threads, user_api="blas"):
                return substeps()
        return substeps()

    def _set_inputs(self, field, direction, axis):
        """Set the inputs given (None: unchanged), all checked first: a bad one
        leaves the swimmer unchanged (ValueError)."""
        b = None if field is None else check_field(field)
        s = None if direction is None else check_direction(direction)
        a = None if axis is None else check_axis(axis)
        if b is not None:
            self._state.field = b
        if s is not None:
            self._state.direction = s
        if a is not None:
            self._state.field_frame = magnetics.transport_frame(self._state.field_frame, a,
                                                                self._state.phase)

    def prepare(self):
        """Load the compiled kernels now, so that the first step does not pay for them.

        In every new process, numba loads each compiled kernel from its on-disk
        cache on the kernel's first call (about 0.5 s in all on the reference
        machine; in an environment that has never compiled them, it compiles them
        first, about half a minute once). Without this call the first step pays
        that. A caller whose first step has a deadline calls this beforehand: a
        host that steps in real time, a controller that times its loop. The FMU
        calls it when it leaves its initialization mode.

        This swimmer is not touched. The kernels run on a throwaway film of the
        same design and solver settings: a 4 x 1 mesh, the field weakened
        10^4-fold, one nominal step and the outputs. Its results are dropped, so
        a run is the same bit for bit with or without this call. Calling it
        again costs only that small step (10-20 ms). Without numba, or
        with ``SWIMMER_FMU_COMPILED=0``, there is nothing to load and it returns
        at once.
        """
        from .._jit import enabled
        if not enabled():
            return
        p = self.params
        small = p.replace(nx=max(4, len(p.magnetic_boundaries) + 1), ny=1,
                          field=1e-4 * (p.field if p.field > 0 else _PREPARE_FIELD))
        film = Swimmer(small, integrator=self.integrator, blas_threads=self.blas_threads,
                       options=self.options)
        try:
            film.advance(film.dt, direction=1 if small.frequency > 0 else 0)
        except SwimmerConvergenceError:
            pass                # the kernels it reached are loaded; nothing else matters
        film.theta_max()
        film.magnetization_angle(0)
        film.phase_lag()
        film.mean_velocity()
        _ = film.heading
        film.outputs()

    def advance(self, duration, field=None, direction=None, callback=None, substep=None,
                on_try=None, axis=None):
        """Advance the film by ``duration`` seconds.

        Parameters
        ----------
        duration : float
            s, >= 0; any length: it is split into equal sub-steps no longer than
            the nominal step (period / steps_per_period), landing exactly.
        field : float, optional
            Field magnitude B, T (>= 0); kept for later calls. Default: unchanged.
        direction : {-1, 0, 1}, optional
            Rotation direction; kept for later calls. Default: unchanged
            (0 initially: the field holds still at phi0).
        callback : callable, optional
            Called as ``callback(swimmer)`` after each step (progress, logging).
        substep : callable, optional
            Called as ``substep(swimmer, fraction)`` after each converged sub-step
            that leaves part of a step to go (``fraction`` of that step done, in
            (0, 1)), and as a globalized solve progresses: progress inside a step
            that had to be cut or globalized, e.g. a cold start.
        on_try : callable, optional
            Called as ``on_try(swimmer, attempt)`` after every try of a sub-step,
            converged or not (``attempt`` a
            :class:`~swimmer_fmu.solver.substeps.StepAttempt`: its length, kind,
            factorizations and Newton residuals): the cost of a step, for studies.
        axis : (3,) array, optional
            The field's rotation axis n (normalized here); kept for later calls.
            Default: unchanged (+x initially, or Q x for an ``orientation`` Q).
            A new axis carries the field frame (e1, e2) along by the smallest
            rotation taking the old n to it; an exact reversal n -> -n is the
            rotation by pi about the field's direction now, which keeps the field
            continuous (the same field as reversing ``direction``);
            :func:`~swimmer_fmu.magnetics.transport_frame`.

        Raises
        ------
        ValueError
            Bad duration, field, direction or axis.
        SwimmerConvergenceError
            Newton failed after the allowed step cuts; the swimmer stays at the
            last converged sub-step.

        Notes
        -----
        A step's Newton may start from the factorized tangent of the step before
        (``SolverOptions.reuse_tangent``), also across calls while the step length
        and the inputs stay the same. The state keeps where that tangent was formed
        (:attr:`SwimmerState.chord`), so each call is a function of the state alone:
        the same calls from a restored state, or through the FMU, repeat a run bit
        for bit, however the run is cut into calls.
        """
        duration = check_duration(duration)
        self._set_inputs(field, direction, axis)
        if duration == 0:
            return
        n = max(1, int(math.ceil(duration / self._dt_nominal * (1 - 1e-12))))
        dt = duration / n
        t_end = self._state.time + duration
        for k in range(n):
            self._step(dt, substep, on_try)
            if callback is not None:
                callback(self)
        self._state.time = t_end  # no round-off drift: land exactly
        self._state.track[-1, 0] = t_end

    def run(self, cycles=8, field=None, direction=None, callback=None, substep=None,
            axis=None):
        """Run ``cycles`` field periods and record every step.

        Parameters
        ----------
        cycles : int
            Number of periods (>= 1).
        field, direction, axis : see :meth:`advance`. ``direction`` defaults to +1
            if it is still 0.
        callback : callable(swimmer), optional
        substep : callable(swimmer, fraction), optional
            See :meth:`advance`.

        Returns
        -------
        SimulationResult

        Raises
        ------
        ValueError
            Bad cycles, field, direction or axis, or a static field (frequency 0: there
            is no field period to run; use :meth:`advance`).
        """
        if isinstance(cycles, bool) or not isinstance(cycles, (int, np.integer)) or cycles < 1:
            raise ValueError(f"cycles must be an integer >= 1, got {cycles!r}")
        if self.params.frequency == 0:
            raise ValueError("run() needs a rotating field: frequency is 0, so there is no "
                             "field period to run (use advance() for a static field)")
        if direction is None and self._state.direction == 0:
            direction = 1
        self._set_inputs(field, direction, axis)
        rec = Recorder(self)
        rec.mark_rotation()
        for _ in range(int(cycles) * self.params.steps_per_period):
            self.advance(self._dt_nominal, callback=callback, substep=substep)
            rec.sample()
        return rec.result()


class SwimmerOutputs(NamedTuple):
    """The outputs of :meth:`Swimmer.outputs` (those of the FMU), SI units."""

    centroid: np.ndarray             #: (3,) m, :attr:`Swimmer.centroid`
    velocity: np.ndarray             #: (3,) m/s, :attr:`Swimmer.velocity`
    mean_velocity: np.ndarray        #: (3,) m/s over a period, :meth:`Swimmer.mean_velocity`
    theta_max: float                 #: rad, :meth:`Swimmer.theta_max`
    phase_lag: float                 #: rad, :meth:`Swimmer.phase_lag`
    heading: np.ndarray              #: (3,) unit vector, :attr:`Swimmer.heading`
    equilibrium_residual: np.ndarray  #: (2,), :attr:`Swimmer.equilibrium_residual`


def _phase_lag(state, angle):
    """The phase lag (rad, in (-pi, pi]) of a moment at ``angle`` behind the field of
    ``state``, positive when it trails in the rotation direction."""
    lag = state.phase - angle
    lag = (lag + np.pi) % (2 * np.pi) - np.pi
    return float(-lag if state.direction < 0 else lag)


def _check_orientation(value):
    """The orientation as a (3, 3) float array, None for the identity or None;
    ``ValueError`` naming it unless a rotation matrix (orthonormal to 1e-12, det +1)."""
    if value is None:
        return None
    try:
        Q = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        Q = None
    if Q is None or Q.shape != (3, 3) or not np.all(np.isfinite(Q)) or \
            np.abs(Q.T @ Q - np.eye(3)).max() > 1e-12 or np.linalg.det(Q) <= 0:
        raise ValueError(f"orientation must be a 3 x 3 rotation matrix (orthonormal to 1e-12, "
                         f"determinant +1), got {value!r}")
    return None if np.array_equal(Q, np.eye(3)) else Q

"""The coupled swimmer: shell film + Stokes fluid + magnetic couples, implicit in time.

Each time step ``t -> t + dt`` (README, "Physics and numerical method"):

1. the single-layer matrix ``Gf`` is formed on the configuration at the start of
   the step and factorized once; the drag matrix ``D = Mt Gf^-1`` (3N, 3N)
   maps nodal velocities to the nodal forces exerted on the fluid;
2. the field phase is integrated, ``phi <- phi + s omega dt`` (never reset), and
   the field at the end of the step is ``B (0, cos phi, sin phi)``;
3. Newton iterations solve, for the translation increment ``u`` and the spatial
   nodal spins, the implicit balance at the end of the step

       f_int(x0 + u, R) + A^T D' v(u) - A^T f_mag(x0 + u, B(t + dt)) = 0

   (``A`` picks the translations; the magnetic couples act through the element
   frames as nodal forces, see :mod:`swimmer_fmu.magnetics`). Default
   integrator ``'corotating'``: backward Euler in the frame that turns with the
   field about the x-axis by ``dphi`` over the step (rotation ``Rx``,
   ``Omega = dphi / dt e_x``): ``v = Omega x x + (x - Rx x0) / dt`` and
   ``D' = P D(x0) P^T``, the drag matrix of the start configuration turned by
   ``Rx`` (the Stokes operator is objective). It is first-order consistent like
   backward Euler, but a film that turns rigidly with the field and translates
   along x (the periodic state of both designs) is integrated exactly at any
   step size: the period-averaged speed does not depend on dt, only the
   transients do. ``'backward_euler'``: ``v = u / dt`` and ``D' = D(x0)``, the
   original laboratory-frame scheme, whose O(dt^2) chord error (1.1 % at 32
   steps per period) made 32 steps the old default;
4. the tangent ``K_shell + A^T (D' (I / dt + [Omega x]) - K_mag) A`` (material,
   geometric and load-dependent magnetic stiffness) is factorized in units
   equilibrated by the film length; the predictor turns the film with the
   field; the factorized tangent is reused while the residual falls fivefold
   per iteration; rotations are updated multiplicatively;
5. a sub-step whose Newton iteration fails is halved, and after a success the
   next one doubles again; past ``max_step_cuts`` halvings
   :class:`SwimmerConvergenceError` is raised and the swimmer is left at its
   last converged state. BLAS runs on one thread while stepping (threadpoolctl)
   unless ``blas_threads`` says otherwise.

The convergence test is scale-free: residual forces are weighted by the film
length and compared with the bending-moment scale ``G h^3 W / L``, so two
parameter sets with equal dimensionless groups take identical Newton paths.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import time as _time
from dataclasses import dataclass, field as dc_field, fields

import numpy as np
import scipy.linalg as sla

try:  # BLAS thread control; optional so that hosts with only numpy and scipy work
    from threadpoolctl import threadpool_limits as _threadpool_limits
except ImportError:  # pragma: no cover
    _threadpool_limits = None

from .. import magnetics
from ..mesh import film_mesh
from ..params import INTEGRATORS as _PARAM_INTEGRATORS
from ..params import SwimmerParameters, is_real_number
from ..shell import ShellModel, rotation_update
from ..stokes import single_layer_matrix, traction_force_matrix

__all__ = ["Swimmer", "SwimmerState", "SimulationResult", "SwimmerConvergenceError",
           "Recorder", "INTEGRATORS"]

#: Time integrators: backward Euler in the frame that turns with the field about the
#: x-axis (default), or in the laboratory frame (the original scheme).
INTEGRATORS = _PARAM_INTEGRATORS


class SwimmerConvergenceError(RuntimeError):
    """Newton failed on a time step even after the allowed step cuts.

    Attributes
    ----------
    time : float
        Time of the last converged state, s (the swimmer is left there).
    dt : float
        The smallest step tried, s.
    """

    def __init__(self, message, time, dt):
        super().__init__(message)
        self.time = time
        self.dt = dt


_STATE_MAGIC = b"chiral-swimmer state 1\n"


@dataclass
class SwimmerState:
    """Everything the time stepper needs to continue exactly (copied on get/set).

    Attributes
    ----------
    time : float, s
    phase : float
        Field angle phi, rad (integrated, never reset).
    field : float
        Field magnitude currently applied, T.
    direction : int
        Rotation direction s in {-1, 0, +1}.
    positions : (N, 3) float, m
    rotations : (N, 3, 3) float
    velocity : (3,) float
        Centroid velocity over the last step, m/s.
    steps : int
        Number of converged time steps so far.
    angular_velocity : (3,) float
        Rigid angular velocity of the last step on top of the field's turn
        (least-squares fit about the centroid), rad/s; it and ``velocity`` make
        the predictor of the next step.
    track : (k, 4) float
        ``[t, cx, cy, cz]`` of the centroid after each converged sub-step over
        (at least) the last field period, for :meth:`Swimmer.mean_velocity`.
    fingerprint : str
        Digest of the parameters and mesh the state belongs to ("" = unknown);
        :meth:`Swimmer.set_state` refuses a state of another swimmer.
    """

    time: float
    phase: float
    field: float
    direction: int
    positions: np.ndarray
    rotations: np.ndarray
    velocity: np.ndarray
    steps: int = 0
    track: np.ndarray = dc_field(default_factory=lambda: np.zeros((0, 4)))
    fingerprint: str = ""
    angular_velocity: np.ndarray = dc_field(default_factory=lambda: np.zeros(3))

    def copy(self):
        """A deep copy (arrays copied, scalars as plain Python numbers)."""
        values = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                v = np.array(v, copy=True)
            elif isinstance(v, (bool, np.bool_)):
                v = bool(v)
            elif isinstance(v, (int, np.integer)):
                v = int(v)
            elif isinstance(v, (float, np.floating)):
                v = float(v)
            values[f.name] = v
        return SwimmerState(**values)

    def to_bytes(self):
        """Serialize exactly (binary64 arrays, no pickle): the inverse of :meth:`from_bytes`."""
        scalars, arrays = {}, {}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.ndarray):
                arrays[f.name] = np.ascontiguousarray(v)
            elif isinstance(v, (float, np.floating)):
                scalars[f.name] = ["f", float(v).hex()]   # exact, inf/nan included
            elif isinstance(v, (bool, np.bool_)):
                scalars[f.name] = ["b", bool(v)]
            elif isinstance(v, (int, np.integer)):
                scalars[f.name] = ["i", int(v)]
            elif v is None or isinstance(v, str):
                scalars[f.name] = ["s", v]
            else:
                raise TypeError(f"cannot serialize state field {f.name} of type "
                                f"{type(v).__name__}")
        head = json.dumps(scalars).encode()
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        return _STATE_MAGIC + len(head).to_bytes(8, "little") + head + buf.getvalue()

    @classmethod
    def from_bytes(cls, data):
        """A state from :meth:`to_bytes`; ``ValueError`` for anything else."""
        data = bytes(data)
        if not data.startswith(_STATE_MAGIC) or len(data) < len(_STATE_MAGIC) + 8:
            raise ValueError("not a serialized chiral-swimmer state (wrong header)")
        k = len(_STATE_MAGIC)
        n = int.from_bytes(data[k:k + 8], "little")
        try:
            scalars = json.loads(data[k + 8:k + 8 + n].decode())
            with np.load(io.BytesIO(data[k + 8 + n:]), allow_pickle=False) as z:
                arrays = {name: z[name] for name in z.files}
        except Exception as exc:
            raise ValueError(f"corrupt serialized swimmer state: {exc}") from None
        values = {}
        for f in fields(cls):
            if f.name in arrays:
                values[f.name] = arrays[f.name]
            elif f.name in scalars:
                kind, v = scalars[f.name]
                values[f.name] = float.fromhex(v) if kind == "f" else v
        unknown = set(scalars) | set(arrays)
        unknown -= {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f"serialized swimmer state has unknown fields {sorted(unknown)}")
        try:
            return cls(**values)
        except TypeError as exc:
            raise ValueError(f"serialized swimmer state is incomplete: {exc}") from None


@dataclass
class SimulationResult:
    """Time series of a run, one row per time step (plus the initial state).

    Attributes
    ----------
    t : (n,) s
    centroid : (n, 3) m
    velocity : (n, 3) m/s
    field : (n, 3) T, the field vector
    theta_max : (n,) rad, maximum twist
    phase_lag : (n,) rad, lag of the magnetic part behind the field
    period : float, s (the nominal field period)
    period_speeds : (k,) m/s, mean x-velocity of the centroid over each full period
    """

    t: np.ndarray
    centroid: np.ndarray
    velocity: np.ndarray
    field: np.ndarray
    theta_max: np.ndarray
    phase_lag: np.ndarray
    period: float
    period_speeds: np.ndarray = dc_field(default_factory=lambda: np.zeros(0))

    @property
    def swimming_speed(self):
        """Mean centroid x-velocity over the last full period, m/s.

        Raises ``ValueError`` (saying why) when no full rotating period was recorded,
        e.g. a run that stopped early: the speed is then not defined.
        """
        if not self.period_speeds.size:
            raise ValueError(
                "swimming speed not available: no full rotating field period was recorded "
                f"(recorded {self.t[-1] - self.t[0]:.6g} s, period {self.period:.6g} s)")
        return float(self.period_speeds[-1])

    def to_csv(self, path):
        """Write the time series to ``path`` (SI units, header row), atomically."""
        cols = ["t_s", "x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s",
                "Bx_T", "By_T", "Bz_T", "theta_max_rad", "phase_lag_rad"]
        data = np.column_stack([self.t, self.centroid, self.velocity, self.field,
                                self.theta_max, self.phase_lag])
        tmp = f"{path}.{os.getpid()}.tmp"
        try:
            with open(tmp, "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(cols)
                for row in data:
                    w.writerow([repr(float(v)) for v in row])
            os.replace(tmp, path)   # atomic: a reader never sees half a file
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise


class Recorder:
    """Records a run: one sample per call, for ``Swimmer.advance`` / ``run`` callbacks.

    ``rec = Recorder(sim)`` samples the current state; pass ``rec`` (or a
    function calling it) as ``callback`` and every time step adds a sample of
    time, centroid, velocity, field vector, maximum twist and phase lag.
    :meth:`mark_rotation` marks where the field starts rotating: the period
    speeds are counted in whole field periods from there. :meth:`result` gives
    the :class:`SimulationResult` of what was recorded so far, so a run that
    stopped early (solver failure, interruption) still yields its partial
    result. The command line and ``Swimmer.run`` share it.

    Parameters
    ----------
    sim : Swimmer
        The swimmer to sample (anything with ``time``, ``centroid``,
        ``velocity``, ``field_vector``, ``theta_max()``, ``phase_lag()``,
        ``dt`` and ``params.steps_per_period``).
    """

    def __init__(self, sim):
        self.sim = sim
        self.rows = []
        self.rotation_index = None
        self.sample()

    @property
    def period(self):
        """Field period used for the period speeds, s (nominal step x steps per period)."""
        return self.sim.dt * self.sim.params.steps_per_period

    def sample(self):
        s = self.sim
        self.rows.append((float(s.time), np.array(s.centroid, float),
                          np.array(s.velocity, float), np.array(s.field_vector, float),
                          float(s.theta_max()), float(s.phase_lag())))

    def __call__(self, sim=None):
        self.sample()

    def mark_rotation(self):
        """The field rotates from the last sample on: period speeds start here."""
        self.rotation_index = len(self.rows) - 1

    @property
    def steps(self):
        """Samples recorded after the first (= time steps taken)."""
        return len(self.rows) - 1

    def period_speeds(self):
        """Mean x-velocity of the centroid over each whole period since the mark, m/s."""
        if self.rotation_index is None:
            return np.zeros(0)
        t = np.array([r[0] for r in self.rows[self.rotation_index:]])
        x = np.array([r[1][0] for r in self.rows[self.rotation_index:]])
        T = self.period
        k = int(math.floor((t[-1] - t[0]) / T * (1 + 1e-9)))
        if k < 1:
            return np.zeros(0)
        tk = np.minimum(t[0] + T * np.arange(k + 1), t[-1])
        return np.diff(np.interp(tk, t, x)) / T

    def result(self):
        """:class:`SimulationResult` of the samples so far (partial if the run stopped)."""
        t, c, v, b, th, lag = (np.array(x, float) for x in zip(*self.rows))
        return SimulationResult(t, c.reshape(-1, 3), v.reshape(-1, 3), b.reshape(-1, 3), th,
                                lag, self.period, self.period_speeds())


#: Failed tries within one step after which the next try is globalized.
_GLOBALIZE_AFTER = 4

#: Largest turn (rad) of a node or a mesh edge per damped-Newton iteration.
_TURN_CAP = 0.5

#: A Newton increment that turns part of the film by more than this (rad) means
#: the start is far outside Newton's reach (linearized rotations mean nothing
#: there): a first increment that large ends the try at once, and the same step
#: is retried globalized instead of being halved first.
_FAR_TURN = 5.0


def _rotation_x(angle):
    """Rotation matrix (3, 3) by ``angle`` (rad) about +x."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _skew(v):
    """Skew matrix (3, 3) of v (3,): ``_skew(a) @ b = a x b``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _check_field(value):
    if not is_real_number(value) or not math.isfinite(float(value)) or value < 0:
        raise ValueError(f"field must be a finite number >= 0 (T), got {value!r}")
    return float(value)


def _check_direction(value):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
            or value not in (-1, 0, 1):
        raise ValueError(f"direction must be the integer -1, 0 or +1, got {value!r}")
    return int(value)


def _check_duration(value):
    if not is_real_number(value) or not math.isfinite(float(value)) or value < 0:
        raise ValueError(f"duration must be a finite number >= 0 (s), got {value!r}")
    return float(value)


def memory_estimate(params):
    """Bytes of the dense arrays one time step holds at once (an upper estimate).

    Per step: the single-layer matrix, its LU and the assembly temporaries, the
    traction-force matrix, the drag matrix and its scaled copy (ten (3N)^2 arrays in
    all), the coupled tangent and its factorization (two (6N)^2), N = (nx + 1)(ny + 1)
    nodes, 8 bytes a number, plus 16 MiB of fixed working space (quadrature chunks).
    Measured peaks (tracemalloc, one step): 0.30 / 0.59 / 0.79 of this estimate at
    39 / 105 / 369 nodes.
    """
    n = (params.nx + 1) * (params.ny + 1)
    return 8 * (10 * (3 * n) ** 2 + 2 * (6 * n) ** 2) + 16 * 2**20


def available_memory():
    """Bytes of memory available to this process now (Linux MemAvailable; else None)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def _bytes_text(n):
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}"
        n /= 1024


def _check_state_values(state, n):
    """ValueError naming the first insane entry of a SwimmerState for n nodes."""
    for name in ("time", "phase", "field"):
        v = getattr(state, name)
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) \
                or not math.isfinite(v):
            raise ValueError(f"state.{name} must be a finite number, got {v!r}")
    if state.field < 0:
        raise ValueError(f"state.field must be >= 0 (T), got {state.field!r}")
    if isinstance(state.direction, bool) or state.direction not in (-1, 0, 1):
        raise ValueError(f"state.direction must be -1, 0 or +1, got {state.direction!r}")
    if isinstance(state.steps, bool) or not isinstance(state.steps, (int, np.integer)) \
            or state.steps < 0:
        raise ValueError(f"state.steps must be an integer >= 0, got {state.steps!r}")
    for name, shape in (("positions", (n, 3)), ("rotations", (n, 3, 3)), ("velocity", (3,)),
                        ("angular_velocity", (3,))):
        a = np.asarray(getattr(state, name))
        if a.shape != shape or not np.issubdtype(a.dtype, np.floating) or \
                not np.all(np.isfinite(a)):
            raise ValueError(f"state.{name} must be a finite float array of shape {shape}")
    R = np.asarray(state.rotations)
    err = np.abs(np.einsum("nki,nkj->nij", R, R) - np.eye(3)).max()
    if err > 1e-9 or np.any(np.linalg.det(R) <= 0):
        raise ValueError(f"state.rotations must be proper rotation matrices (max |R^T R - I| "
                         f"= {err:.3g})")
    tr = np.asarray(state.track)
    if tr.ndim != 2 or tr.shape[1] != 4 or tr.shape[0] < 1 or not np.all(np.isfinite(tr)) \
            or np.any(np.diff(tr[:, 0]) < 0) or abs(tr[-1, 0] - state.time) > \
            1e-9 * max(1.0, abs(state.time)):
        raise ValueError("state.track must be a finite (k >= 1, 4) array of [t, centroid] rows, "
                         "increasing in t and ending at state.time")


class Swimmer:
    """Time stepper of the free magnetic film in Stokes flow.

    Parameters
    ----------
    params : SwimmerParameters
        Physical parameters, mesh and solver settings (SI units).
    integrator : {'corotating', 'backward_euler'}, optional
        Time integrator (:meth:`_try_step`): backward Euler in the frame turning
        with the field (the periodic state is then independent of the step size)
        or in the laboratory frame (the original scheme). Default: the
        parameters' ``integrator`` (itself 'corotating' by default).
    blas_threads : int or None
        BLAS threads while stepping (threadpoolctl, if installed); default 1,
        which keeps a step steady when other processes load the cores. None
        leaves the process setting alone.

    Notes
    -----
    No global state: several swimmers may run side by side (threads or
    processes). Nothing is printed; long runs report through ``callback``.
    """

    def __init__(self, params: SwimmerParameters, *, integrator=None, blas_threads=1):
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
        self.integrator = integrator
        if not isinstance(params, SwimmerParameters):
            raise TypeError(f"params must be a SwimmerParameters, got {type(params).__name__}")
        need, have = memory_estimate(params), available_memory()
        if have is not None and need > have:
            raise MemoryError(
                f"a {params.nx} x {params.ny} mesh needs about {_bytes_text(need)} of dense "
                f"matrices per time step, but this machine has {_bytes_text(have)} available; "
                "use a coarser mesh (nx, ny)")
        self.params = p = params
        L, W = p.length, p.width
        lines = sorted({x for a, b, _ in p.magnetic_intervals for x in (a, b)})
        self.mesh = film_mesh(L, W, p.nx, p.ny, x_lines=lines, grading=p.mesh_grading)
        self.nx, self.ny = p.nx, p.ny
        nodes = self.mesh.nodes.copy()
        if p.imperfection > 0:
            # stress-free initial twist of total angle imperfection * pi, linear in x
            ang = p.imperfection * np.pi * nodes[:, 0] / L
            y = nodes[:, 1].copy()
            nodes[:, 1] = y * np.cos(ang)
            nodes[:, 2] = y * np.sin(ang)
        self.reference_nodes = nodes
        tri = self.mesh.triangles
        self.triangles = tri
        n = nodes.shape[0]
        self.n_nodes = n
        area = self.mesh.areas
        cx = self.mesh.centroids[:, 0]
        mag = np.zeros((tri.shape[0], 3))
        part = np.full(tri.shape[0], -1)
        # magnetization across the width (+y in the flat film; turned with the
        # initial twist imperfection, if any)
        ang_e = p.imperfection * np.pi * cx / L
        for k, (a, b, sign) in enumerate(p.magnetic_intervals):
            sel = (cx > a) & (cx < b)
            mag[sel, 1] = sign * p.magnetization * np.cos(ang_e[sel])
            mag[sel, 2] = sign * p.magnetization * np.sin(ang_e[sel])
            part[sel] = k
        self.element_magnetization = mag
        magnetic = part >= 0
        self._mag_tri = tri[magnetic]
        self._mag_part = part[magnetic]
        self._mag_m = magnetics.reference_moments(nodes, self._mag_tri,
                                                  area[magnetic] * p.thickness,
                                                  mag[magnetic])
        # dense (3N, 3N) positions of the 9 x 9 magnetic element blocks
        d3 = (3 * self._mag_tri[:, :, None] + np.arange(3)).reshape(-1, 9)
        rows = np.repeat(d3, 9, axis=1).ravel()
        cols = np.tile(d3, (1, 9)).ravel()
        self._mag_flat = rows * (3 * n) + cols  # flat indices into (3N, 3N)
        self._mag_dofs = d3                     # (Em, 9) translation DOFs of the blocks
        e = np.sort(np.vstack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
        self._edges = np.unique(e, axis=0)  # mesh edges, for the turn of an increment
        w = np.zeros(n)
        for k in range(3):
            np.add.at(w, tri[:, k], area / 3.0)
        self._weights = w / w.sum()
        # piecewise-linear functions of the reference x on the columns of nodes
        # (the twist modes of a cold start, :meth:`_twist_start`)
        xs = nodes[:, 0]
        knots = np.unique(np.round(xs / L, 9)) * L
        j = np.clip(np.searchsorted(knots, xs + 1e-9 * L, side="right") - 1, 0, knots.size - 2)
        t = np.clip((xs - knots[j]) / (knots[j + 1] - knots[j]), 0.0, 1.0)
        basis = np.zeros((n, knots.size))
        basis[np.arange(n), j] = 1.0 - t
        basis[np.arange(n), j + 1] += t
        self._twist_basis = basis
        self.shell = ShellModel(nodes, tri, p.youngs_modulus, p.poisson_ratio, p.thickness)
        mt = traction_force_matrix(nodes, tri)
        self._mt = mt.toarray() if hasattr(mt, "toarray") else np.asarray(mt, float)
        self._tdof = (6 * np.arange(n)[:, None] + np.arange(3)).ravel()
        self._rdof = (6 * np.arange(n)[:, None] + 3 + np.arange(3)).ravel()
        self._dof_scale = np.ones(6 * n)
        self._dof_scale[self._tdof] = L
        G = p.shear_modulus
        self._moment_scale = G * p.thickness**3 * W / L
        if p.frequency > 0:
            self._dt_nominal = 1.0 / (p.frequency * p.steps_per_period)
        else:  # static field: the fluid-elastic time scale 12 mu W L^2 / (G h^3)
            tau = 12 * p.viscosity * W * L**2 / (G * p.thickness**3)
            self._dt_nominal = 2 * np.pi * tau / p.steps_per_period
        self._state = SwimmerState(0.0, float(p.phi0), float(p.field), 0, nodes.copy(),
                                   np.broadcast_to(np.eye(3), (n, 3, 3)).copy(), np.zeros(3))
        self._state.track = np.array([[0.0, *(self._weights @ nodes)]])
        digest = hashlib.sha256(json.dumps(p.to_dict(), sort_keys=True).encode())
        digest.update(np.ascontiguousarray(nodes).tobytes())
        digest.update(np.ascontiguousarray(tri, dtype=np.int64).tobytes())
        self.fingerprint = digest.hexdigest()[:32]
        self._drag_cache = None
        self.last_newton_iterations = 0
        self.last_factorizations = 0
        self.first_turn = 0.0
        self._progress = (None, 0.0, 1.0)   # (substep hook, step fraction done, try's share)
        self._progress_shown = 0.0
        self.last_residuals = []
        self.last_residual_floor = 0.0
        self.equilibrium_residual = np.zeros(2)
        self.timings = {"fluid_assembly": 0.0, "fluid_factorization": 0.0,
                        "shell_assembly": 0.0, "tangent_assembly": 0.0, "newton_solve": 0.0}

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
        return self._weights @ self._state.positions

    @property
    def velocity(self):
        """Centroid velocity over the last time step (3,), m/s."""
        return self._state.velocity.copy()

    @property
    def field_vector(self):
        """Field vector applied now (3,), T."""
        return magnetics.field_vector(self._state.field, self._state.phase)

    @property
    def dt(self):
        """Nominal time step, s (field period / steps_per_period)."""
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
        _check_state_values(state, n)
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
        tr = self._state.track
        t1 = tr[-1, 0]
        t0 = max(t1 - T, tr[0, 0])
        if t1 - t0 <= 0:
            return np.zeros(3)
        c0 = np.array([np.interp(t0, tr[:, 0], tr[:, k]) for k in (1, 2, 3)])
        return (tr[-1, 1:] - c0) / (t1 - t0)

    def _extend_track(self):
        """Append the current centroid to the track, keep the last period (and one more)."""
        tr = self._state.track
        row = np.array([[self._state.time, *self.centroid]])
        tr = np.vstack([tr, row]) if tr.size else row
        old = np.nonzero(tr[:, 0] <= tr[-1, 0] - self.period * (1 + 1e-9))[0]
        if old.size:
            tr = tr[old[-1]:]
        self._state.track = tr

    # --------------------------------------------------------------- geometry
    def twist_profile(self):
        """Twist along the film.

        Returns
        -------
        x : (nx + 1,) float
            Reference x stations, m.
        theta : (nx + 1,) float
            ``psi(x) - psi(L)``, rad, with psi the angle in the y-z plane of the
            vector from the y = -W/2 edge to the y = +W/2 edge, unwrapped along x.
        """
        X = self._state.positions
        nx1 = self.nx + 1
        bot = X[:nx1]
        top = X[self.ny * nx1:]
        d = top - bot
        psi = np.unwrap(np.arctan2(d[:, 2], d[:, 1]))
        return self.mesh.nodes[:nx1, 0].copy(), psi - psi[-1]

    def theta_max(self):
        """Maximum absolute twist, rad."""
        return float(np.max(np.abs(self.twist_profile()[1])))

    def magnetization_angle(self, part=0):
        """Angle in the y-z plane of the net moment of magnetic part ``part``, rad.

        ``part`` 0 is the part at x = 0; for the bidirectional design part 1 is
        the one at x = L (magnetized along -y in the flat state).
        """
        sel = self._mag_part == part
        m = magnetics.element_moments(self._state.positions, self._mag_tri[sel],
                                      self._mag_m[sel]).sum(axis=0)
        return float(np.arctan2(m[2], m[1]))

    def phase_lag(self):
        """Lag of the first magnetic part behind the field, rad, in (-pi, pi].

        Positive when the magnetization trails the field in the current
        rotation direction (for direction 0, in the +phi sense).
        """
        lag = self._state.phase - self.magnetization_angle(0)
        lag = (lag + np.pi) % (2 * np.pi) - np.pi
        return float(-lag if self._state.direction < 0 else lag)

    # ------------------------------------------------------------ time steps
    def _newton(self, dt, B_vec, X0, Q0, D, u0=None, Q_start=None, frame=None,
                far_stop=True, progress_r0=None):
        """Newton iterations of one implicit step; None when they fail.

        The drag acts on the nodal velocity ``v = w0 + u / dt + spin x u``
        (``frame = (w0, spin)``; plain backward Euler: ``w0 = 0, spin = 0``).
        The factorized tangent is reused while the residual falls at least
        fivefold per iteration (a chord step costs one residual and one pair of
        triangular solves); otherwise it is rebuilt at the current iterate.

        Converged when the residual norm is at most ``newton_tol``, or when it
        is at most its round-off floor (:meth:`_round_off_floor` at the last
        factorized iterate of this call, kept in ``last_residual_floor``) and
        the last iteration no longer lowered it fivefold (the rate below which
        the tangent is rebuilt): Newton has then stopped making progress at the
        floor. On fine meshes the round-off of the summed element forces, set
        by the rounding of the node positions, can exceed the tolerance, and no
        iterate gets reliably below it. On coarse meshes the floor is far below
        the default tolerance and changes nothing.
        Nothing is carried from one step to the next but the state, so a run
        restored with :meth:`set_state` repeats the original one bit for bit.
        ``progress_r0``: the residual at the start of a globalized solve that
        this one finishes; its progress is then reported from there.
        """
        p = self.params
        n = self.n_nodes
        L = p.length
        S = self._moment_scale
        tol = p.newton_tol
        u = np.zeros((n, 3)) if u0 is None else u0.copy()
        Q = Q0.copy() if Q_start is None else Q_start.copy()
        self.last_residuals = []
        self.first_turn = 0.0
        tdof, rdof = self._tdof, self._rdof
        if frame is None:
            w0, spin = np.zeros((n, 3)), np.zeros(3)
        else:
            w0, spin = frame
        lu, rn_prev = None, math.inf
        floor = 0.0   # round-off floor of rn at the last factorization of this call
        self.last_residual_floor = floor
        for it in range(p.max_newton_iterations + 1):
            X = X0 + u
            r, rn, drag, f_mag = self._residual(dt, B_vec, X0, u, Q, D, w0, spin)
            if r is None:
                return None
            self.last_residuals.append(rn)
            if progress_r0 is not None:
                self._report_progress(progress_r0, rn)
            if rn <= tol or (rn <= floor and rn > 0.2 * rn_prev):
                self.last_newton_iterations = it
                return u, Q, drag, f_mag
            # diverging or stalled: give up early, the caller cuts the step
            if it >= 2 and rn > 1e3 * max(self.last_residuals[0], tol):
                return None
            if it >= 6 and min(self.last_residuals[-6:]) > 0.5 * min(self.last_residuals[:-6]):
                return None
            if it == p.max_newton_iterations:
                return None
            if lu is None or rn > 0.2 * rn_prev:
                fac = self._factor_tangent(X, Q, D, dt, spin, B_vec,
                                           vel=self._drag_velocity(u, dt, w0, spin))
                if fac is None:
                    return None
                lu, floor = fac
                self.last_residual_floor = floor
            rn_prev = rn
            t2 = _time.perf_counter()
            sc = self._dof_scale
            delta = -sc * sla.lu_solve(lu, sc * r, check_finite=False)
            self.timings["newton_solve"] += _time.perf_counter() - t2
            if not np.all(np.isfinite(delta)):
                return None
            if it == 0:
                self.first_turn = self._turn(X, delta)
                if far_stop and self.first_turn > _FAR_TURN:
                    return None   # hopeless from here: let the caller globalize
            u = self._translate(X0, u, delta[tdof].reshape(n, 3))
            Q = rotation_update(Q, delta[rdof].reshape(n, 3))
        return None

    def _turn(self, X, delta):
        """Largest turn (rad) that the increment ``delta`` gives a nodal triad or a
        mesh edge of the configuration ``X`` (edge: change of the edge vector
        over its length; rigid translations do not count)."""
        d = delta[self._tdof].reshape(-1, 3)
        i, j = self._edges[:, 0], self._edges[:, 1]
        edge = np.linalg.norm(d[j] - d[i], axis=1) / np.linalg.norm(X[j] - X[i], axis=1)
        return float(max(np.max(np.abs(delta[self._rdof])), np.max(edge)))

    def _report_progress(self, r0, rn):
        """Progress inside a globalized solve, for the ``substep`` hook of
        :meth:`advance`: the fraction of the step done before this try plus the
        try's share times the residual's progress on a log scale from its start
        to the tolerance (at most 0.95 of the share, never going back)."""
        hook, base, span = self._progress
        if hook is None or rn <= 0 or r0 <= self.params.newton_tol:
            return
        est = math.log(r0 / rn) / math.log(r0 / self.params.newton_tol)
        frac = base + span * min(max(est, 0.0), 0.95)
        if frac > self._progress_shown and 0.0 < frac < 1.0:
            self._progress_shown = frac
            hook(self, frac)

    def _damped_newton(self, dt, B_vec, X0, Q0, D, frame, max_iterations=None, start=None,
                       progress_r0=None):
        """Newton with the turn of each increment capped (globalization).

        For a step that starts far from its solution: a strong field switched on
        at a right angle to the magnetization has its couple at the maximum and
        no restoring stiffness yet, so the first Newton increments turn the
        magnetic ends by tens or hundreds of radians. Each increment is scaled
        so that no nodal triad or mesh edge turns by more than ``_TURN_CAP``
        (0.5 rad), the range in which linearized rotations mean something; the
        residual is that of the unchanged step equation, so the answer is the
        same implicit step. It starts from ``start = (u, Q)`` if given (the
        twisted start of :meth:`_twist_start`), else from the step's start
        configuration. Once two increments in a row are taken whole,
        :meth:`_newton` finishes from the iterate (quadratic convergence, chord
        reuse). It gives up after ``max_iterations`` iterations (default
        ``6 max_newton_iterations``), or when 20 iterations in a row have not
        halved the lowest residual so far; returns what :meth:`_newton`
        returns, or None.
        """
        n = self.n_nodes
        tol = self.params.newton_tol
        w0, spin = (np.zeros((n, 3)), np.zeros(3)) if frame is None else frame
        u, Q = (np.zeros((n, 3)), Q0.copy()) if start is None else start
        sc = self._dof_scale
        tdof, rdof = self._tdof, self._rdof
        whole = 0
        r0 = progress_r0
        history = []
        if max_iterations is None:
            max_iterations = 6 * self.params.max_newton_iterations
        for _ in range(max_iterations):
            r, rn, _, _ = self._residual(dt, B_vec, X0, u, Q, D, w0, spin)
            if r is None:
                return None
            r0 = rn if r0 is None else r0
            if rn <= tol or whole >= 2:
                return self._newton(dt, B_vec, X0, Q0, D, u, Q, frame, far_stop=False,
                                    progress_r0=r0)
            history.append(rn)
            if rn > 1e6 * r0:
                return None
            # no progress: the lowest residual of the last 20 iterations is not
            # below half the lowest before them
            if len(history) > 40 and min(history[-20:]) > 0.5 * min(history[:-20]):
                return None
            lu = self._factor_tangent(X0 + u, Q, D, dt, spin, B_vec)
            if lu is None:
                return None
            delta = -sc * sla.lu_solve(lu, sc * r, check_finite=False)
            if not np.all(np.isfinite(delta)):
                return None
            self._report_progress(r0, rn)
            turn = self._turn(X0 + u, delta)
            a = 1.0 if turn <= _TURN_CAP else _TURN_CAP / turn
            whole = whole + 1 if a == 1.0 else 0
            u = self._translate(X0, u, a * delta[tdof].reshape(n, 3))
            Q = rotation_update(Q, a * delta[rdof].reshape(n, 3))
        return None

    def _rigid_rotation(self, r, d):
        """Least-squares small rotation ``w`` of the displacements ``d`` of points
        ``r`` (relative to their weighted centroid): ``d ~ t + w x r``."""
        wts = self._weights[:, None]
        J = np.sum(wts * np.sum(r * r, axis=1, keepdims=True)) * np.eye(3) - (r * wts).T @ r
        return np.linalg.solve(J, np.sum(wts * np.cross(r, d), axis=0))

    def _translate(self, X0, u, d):
        """Displacement after the Newton increment ``d`` of the translations.

        The increment's rigid rotation (least-squares fit ``w`` about the
        centroid ``c``) is applied exactly, ``x -> c + exp(w)(x - c)``, and
        only the rest additively. Applied additively, ``x + w x (x - c)``
        stretches the film by O(|w|^2), and a membrane-stiff, pre-twisted film
        answers that spurious stretch with forces that cost a Newton iteration
        when the step tilts the film even slightly. The difference is of second
        order in ``d``, so Newton still converges quadratically to the same
        solution; only its path changes. Increments that turn the film by more
        than 0.01 rad (a snap, a cold start) are applied additively.
        """
        X = X0 + u
        r = X - self._weights @ X
        w = self._rigid_rotation(r, d)
        angle = math.sqrt(float(w @ w))
        if not np.isfinite(angle) or angle < 1e-12 or angle > 1e-2:
            # large increments are far from the solution (a snap, a cold start):
            # there the fit is no rigid turn and the plain update is as good
            return u + d
        R = rotation_update(np.eye(3)[None], w[None])[0]
        # exact rotation of the rigid part, minus its linearization already in d
        return u + d + r @ (R - np.eye(3)).T - np.cross(w, r)

    def _residual(self, dt, B_vec, X0, u, Q, D, w0, spin):
        """Residual of the step equation at ``(X0 + u, Q)``: ``(r, |r|, drag, f_mag)``,
        ``|r|`` in units of the moment scale; ``(None,) * 4`` if not finite."""
        X = X0 + u
        t0 = _time.perf_counter()
        f_int, _ = self.shell.forces(X, Q, tangent=False)
        self.timings["shell_assembly"] += _time.perf_counter() - t0
        f_mag = magnetics.magnetic_forces(X, self._mag_tri, self._mag_m, B_vec)
        r = np.array(f_int, float, copy=True)
        drag = D @ self._drag_velocity(u, dt, w0, spin).ravel()
        tdof = self._tdof
        r[tdof] += drag - f_mag.ravel()
        if not np.all(np.isfinite(r)):
            return None, None, None, None
        return r, self._residual_norm(r), drag, f_mag

    @staticmethod
    def _drag_velocity(u, dt, w0, spin):
        """The nodal velocities the drag acts on, ``w0 + u / dt + spin x u`` (N, 3)."""
        vel = w0 + u / dt
        if spin[0] != 0.0:
            vel += np.cross(spin, u)
        return vel

    def _residual_norm(self, r):
        """Norm of a residual-like vector (6N,) in units of the moment scale
        (forces times the film length)."""
        return math.sqrt(float(np.sum((r[self._tdof] * self.params.length) ** 2)
                               + np.sum(r[self._rdof] ** 2))) / self._moment_scale

    def _round_off_floor(self, X, K, Km, f_abs, D, vel, B_vec):
        """Round-off floor of the residual norm at positions ``X`` (units of ``|r|``).

        The residual sums element internal forces, the drag ``D v`` and the
        magnetic element loads. Its round-off has two parts: the rounding of
        the state itself (positions carry ``eps |X|``, rotations ``eps`` rad),
        which the stiffnesses turn into forces, and the cancellation of the
        summed terms. First-order bound, component by component::

            eps (|K_shell| q + |K_mag| |X| + sum_e |f_e| + |D| |v| + sum_e |f_mag,e|)

        with ``q = (|X|, 1)`` per node (translations, rotations), ``K`` the shell
        tangent (sparse), ``Km`` the magnetic element blocks, ``f_abs`` the
        assembled element force magnitudes and ``v`` the velocities the drag
        acts on; the floor is its norm in the units of :meth:`_residual`. A
        residual below it is zero to working precision.
        """
        eps = np.finfo(float).eps
        n = self.n_nodes
        ax = np.abs(X)
        q = np.ones((n, 6))
        q[:, :3] = ax
        noise = abs(K) @ q.ravel() + f_abs
        km = np.einsum("eij,ej->ei", np.abs(Km), ax[self._mag_tri].reshape(-1, 9))
        tn = np.bincount(self._mag_dofs.ravel(), km.ravel(), 3 * n)
        tn += np.abs(D) @ np.abs(np.asarray(vel).ravel())
        tn += magnetics.magnetic_force_magnitudes(X, self._mag_tri, self._mag_m, B_vec).ravel()
        noise[self._tdof] += tn
        return eps * self._residual_norm(noise)

    def _pseudo_transient(self, dt, B_vec, X0, Q0, D, frame):
        """Solve the same implicit step by pseudo-transient continuation.

        Globalized Newton for a step from which plain Newton fails (a strong
        field switched on at a right angle to the magnetization: the magnetic
        load stiffness makes the tangent indefinite and the ends snap round far
        faster than a step). Each iteration solves
        ``(K + D / tau) delta = -r`` with an extra pseudo-drag ``D / tau`` on the
        translations that only changes the iteration matrix, not the residual
        ``r`` of the step equation (pseudo-transient continuation, Kelley &
        Keyes 1998). A step is taken only if it lowers the residual; tau then
        doubles, and a refused step cuts it fourfold; it gives up when tau falls
        below 1e-3 of its start (no descent). Once ``tau > 100 dt`` plain Newton finishes from the
        iterate. The answer is the solution of the unchanged step equation.
        At most ``6 max_newton_iterations`` iterations. Returns what
        :meth:`_newton` returns, or None (the caller then cuts the step).
        """
        n = self.n_nodes
        tol = self.params.newton_tol
        w0, spin = (np.zeros((n, 3)), np.zeros(3)) if frame is None else frame
        u, Q = np.zeros((n, 3)), Q0.copy()
        r, rn, _, _ = self._residual(dt, B_vec, X0, u, Q, D, w0, spin)
        if r is None:
            return None
        r_start = rn
        tau = tau0 = 1e-5 * dt
        sc = self._dof_scale
        tdof, rdof = self._tdof, self._rdof
        for _ in range(6 * self.params.max_newton_iterations):
            if tau > 100.0 * dt or rn <= tol:
                return self._newton(dt, B_vec, X0, Q0, D, u, Q, frame, far_stop=False)
            lu = self._factor_tangent(X0 + u, Q, D, dt, spin, B_vec, extra=1.0 / tau)
            if lu is None:
                return None
            delta = -sc * sla.lu_solve(lu, sc * r, check_finite=False)
            if not np.all(np.isfinite(delta)):
                return None
            u1 = self._translate(X0, u, delta[tdof].reshape(n, 3))
            Q1 = rotation_update(Q, delta[rdof].reshape(n, 3))
            r1, rn1, _, _ = self._residual(dt, B_vec, X0, u1, Q1, D, w0, spin)
            if r1 is not None:
                self._report_progress(r_start, rn1)
            if r1 is None or rn1 > rn:
                tau *= 0.25
                if tau < 1e-3 * tau0:  # no descent even for tiny pseudo-steps
                    return None
                continue
            tau *= 2.0
            u, Q, r, rn = u1, Q1, r1, rn1
        return None

    def _factor_tangent(self, X, Q, D, dt, spin, B_vec, extra=0.0, vel=None):
        """LU factors of the coupled tangent at (X, Q), units equilibrated.

        The tangent is ``K_shell + P_t^T (D (I / dt + [spin x]) - K_mag) P_t``
        (6N, 6N); rows and columns of translations are scaled by the film length
        so that its entries are commensurate. With ``vel`` (the velocities the
        drag acts on at X) returns ``(lu, floor)``, ``floor`` the residual's
        round-off floor there (:meth:`_round_off_floor`). None if it fails.
        """
        t0 = _time.perf_counter()
        _, K, f_abs = self.shell._assemble(X, Q, True)
        t1 = _time.perf_counter()
        A, Km = self._translation_block(X, D, dt, spin, B_vec, extra)
        floor = None if vel is None else self._round_off_floor(X, K, Km, f_abs, D, vel, B_vec)
        Kt = K.toarray()
        Kt[np.ix_(self._tdof, self._tdof)] += A
        sc = self._dof_scale
        Kt *= sc[:, None]
        Kt *= sc[None, :]
        t2 = _time.perf_counter()
        try:
            lu = sla.lu_factor(Kt, overwrite_a=True, check_finite=False)
        except (sla.LinAlgError, ValueError):
            return None
        t3 = _time.perf_counter()
        self.timings["shell_assembly"] += t1 - t0
        self.timings["tangent_assembly"] += t2 - t1
        self.timings["newton_solve"] += t3 - t2
        self.last_factorizations += 1
        return lu if vel is None else (lu, floor)

    def _translation_block(self, X, D, dt, spin, B_vec, extra=0.0):
        """The fluid and magnetic part of the tangent, on the translations (3N, 3N):
        ``D (I (1 / dt + extra) + [spin x]) - K_mag``; returns it and the magnetic
        element blocks ``K_mag`` (Em, 9, 9)."""
        A = D * (1.0 / dt + extra)
        if spin[0] != 0.0:
            n3 = D.shape[0]
            A += (D.reshape(n3, -1, 3) @ _skew(spin)).reshape(n3, n3)
        Km = magnetics.magnetic_stiffness(X, self._mag_tri, self._mag_m, B_vec)
        np.subtract.at(A.reshape(-1), self._mag_flat, Km.ravel())
        return A, Km

    def _twist_start(self, dt, B_vec, X0, Q0, D, frame):
        """A start for Newton far from the step's solution: the film twisted about
        its own axis, the twist solved on a reduced basis; ``(u, Q)`` or None.

        A strong field switched on at a right angle to the magnetization turns the
        magnetic parts by up to a right angle within one step, and the film between
        them twists. Newton's linearized rotations cannot reach that from the flat
        film (its first increments turn the ends by tens of radians). Here every
        cross-section ``x = const`` of the reference film turns rigidly, exactly,
        about the film's long axis through its centroid (the principal axis of the
        nodes at the start of the step) by an angle ``theta(x)``, piecewise linear
        between the reference columns of nodes. Newton on that reduced problem
        (one unknown per column; the residual projected on the twist modes, the
        coupled tangent projected likewise, each increment capped at 1 rad) sets the
        twist where the projected residual has fallen a thousandfold (at most
        ``max_newton_iterations`` iterations, without a dense factorization of the
        full system). Full Newton then finishes the unchanged step equation from
        there, so the answer is the same implicit step; only the start differs.
        Also returns the residual of the untwisted start (for progress reports).
        """
        n = self.n_nodes
        p = self.params
        w0, spin = (np.zeros((n, 3)), np.zeros(3)) if frame is None else frame
        N = self._twist_basis
        k = N.shape[1]
        wts = self._weights
        c = wts @ X0
        r0 = X0 - c
        _, vecs = np.linalg.eigh((r0 * wts[:, None]).T @ r0)
        e = vecs[:, -1]                                  # the film's long axis
        tdof, rdof = self._tdof, self._rdof
        theta = np.zeros(k)
        g0 = r_first = None
        eye = np.broadcast_to(np.eye(3), (n, 3, 3))
        for _ in range(p.max_newton_iterations):
            R = rotation_update(eye, (N @ theta)[:, None] * e)
            X = c + np.einsum("nij,nj->ni", R, r0)
            Q = R @ Q0
            u = X - X0
            r, rn, _, _ = self._residual(dt, B_vec, X0, u, Q, D, w0, spin)
            if r is None:
                return None
            if g0 is None:
                r_first = rn
            self._report_progress(r_first, rn)
            phi = np.zeros((6 * n, k))                   # d(state) / d(theta)
            phi[tdof] = (np.cross(e, X - c)[:, :, None] * N[:, None, :]).reshape(3 * n, k)
            phi[rdof] = (e[None, :, None] * N[:, None, :]).reshape(3 * n, k)
            g = phi.T @ r
            gn = float(np.linalg.norm(g))
            g0 = gn if g0 is None else g0
            if gn <= 1e-3 * g0:
                break
            t0 = _time.perf_counter()
            _, K = self.shell.forces(X, Q, tangent=True)
            self.timings["shell_assembly"] += _time.perf_counter() - t0
            Kp = K @ phi
            Kp[tdof] += self._translation_block(X, D, dt, spin, B_vec)[0] @ phi[tdof]
            try:
                d = -np.linalg.solve(phi.T @ Kp, g)
            except np.linalg.LinAlgError:
                return None
            if not np.all(np.isfinite(d)):
                return None
            big = float(np.max(np.abs(d)))
            theta = theta + (d if big <= 1.0 else d / big)
        return u, Q, r_first

    def _drag_matrix(self, X):
        t0 = _time.perf_counter()
        G = single_layer_matrix(X, self.triangles, self.params.viscosity)
        t1 = _time.perf_counter()
        lu = sla.lu_factor(G, overwrite_a=True, check_finite=False)
        D = sla.lu_solve(lu, self._mt, trans=1, check_finite=False).T
        self.timings["fluid_assembly"] += t1 - t0
        self.timings["fluid_factorization"] += _time.perf_counter() - t1
        return D

    def _try_step(self, dt, globalize=False):
        """One implicit step from the current state; True on success.

        ``integrator='corotating'``: backward Euler written in the frame that
        turns with the field about the x-axis (angle ``dphi`` over the step):
        the nodal velocity at the end of the step is
        ``v = Omega x X + (X - R X0) / dt`` (``R`` the rotation by ``dphi``,
        ``Omega = dphi / dt e_x``), and the drag matrix is that of the start
        configuration turned by ``R``, ``P D(X0) P^T`` (the Stokes operator is
        objective). Same first-order consistency as backward Euler in the
        laboratory frame, but a film turning rigidly with the field and
        translating along x is integrated exactly at any step size, so the
        periodic state does not depend on dt. ``'backward_euler'``:
        ``v = (X - X0) / dt`` with ``D(X0)`` (the original scheme).
        """
        st = self._state
        p = self.params
        X0 = st.positions
        n = self.n_nodes
        # a retried (cut) step starts from the same configuration: reuse its D
        if self._drag_cache is not None and np.array_equal(self._drag_cache[0], X0):
            D = self._drag_cache[1]
        else:
            D = self._drag_matrix(X0)
            self._drag_cache = (X0.copy(), D)
        phase = st.phase + st.direction * 2 * np.pi * p.frequency * dt
        B_vec = magnetics.field_vector(st.field, phase)
        dphi = phase - st.phase
        Rx = _rotation_x(dphi)
        frame = None
        if self.integrator == "corotating" and dphi != 0.0:
            n3 = 3 * n
            Dt = (Rx @ D.reshape(n, 3, n3)).reshape(n3, n, 3) @ Rx.T
            D = Dt.reshape(n3, n3)
            spin = np.array([dphi / dt, 0.0, 0.0])
            frame = (np.cross(spin, X0) + (X0 - X0 @ Rx.T) / dt, spin)
        c0 = self._weights @ X0
        # predictor: the film turned rigidly with the field about its centroid,
        # plus the rigid turn and the centroid velocity of the last step, both
        # turned with the field (exact for a film at rest in the turning frame)
        # (the tilt only: a turn about x is the film's own lag or snap, which a
        # predictor must not extrapolate, or it picks the branch of a snap and
        # feeds the Newton error of one step into the next)
        w = Rx @ (st.angular_velocity * [0.0, dt, dt])
        Rp = rotation_update(Rx[None], w[None])[0]
        u0 = (X0 - c0) @ Rp.T + c0 + (Rx @ st.velocity) * dt - X0
        Qs = Rp[None] @ st.rotations
        self.last_factorizations = 0      # every factorization of this try
        out = None
        if globalize != "quick":          # (a quick retry follows a try that just failed
            # far out from this same start: its Newton would repeat that)
            out = self._newton(dt, B_vec, X0, st.rotations, D, u0, Qs, frame)
            if out is None and np.max(np.abs(u0)) > 1e-9 * p.length:
                out = self._newton(dt, B_vec, X0, st.rotations, D, None, None, frame)  # plain
        if out is None and globalize == "quick" and st.field > 0:
            # the damped Newton from the twisted film; from the unchanged film only
            # if the twist solve itself fails (it never rescued a step that the
            # twisted start lost: on 56x11 both fail, the second after 41 more
            # factorizations)
            start = self._twist_start(dt, B_vec, X0, st.rotations, D, frame)
            out = self._damped_newton(dt, B_vec, X0, st.rotations, D, frame,
                                      max_iterations=2 * p.max_newton_iterations,
                                      start=None if start is None else start[:2],
                                      progress_r0=None if start is None else start[2])
        elif out is None and globalize and st.field > 0:
            out = self._pseudo_transient(dt, B_vec, X0, st.rotations, D, frame)
        if out is None:
            return False
        u, Q, drag, f_mag = out
        X = X0 + u
        c_new = self._weights @ X
        F = f_mag - drag.reshape(-1, 3)  # magnetic load + fluid force on the film
        net_f = F.sum(axis=0)
        net_t = np.cross(X - c_new, F).sum(axis=0)
        S = self._moment_scale
        self.equilibrium_residual = np.array([np.linalg.norm(net_f) * p.length / S,
                                              np.linalg.norm(net_t) / S])
        # the step's rigid turn on top of the field's: fit about the centroid
        r_turned = (X0 - c0) @ Rx.T
        w = self._rigid_rotation(r_turned, X - c_new - r_turned)
        self._state = SwimmerState(st.time + dt, phase, st.field, st.direction, X, Q,
                                   (c_new - c0) / dt, st.steps + 1, track=st.track,
                                   angular_velocity=w / dt)
        self._extend_track()
        return True

    def _step(self, dt, on_substep=None):
        """Advance exactly ``dt``: a failed sub-step is halved, and after a success
        the next sub-step doubles again (up to what is left), so a fast transient
        costs a few short steps rather than the whole interval at that size.

        BLAS runs on ``blas_threads`` threads meanwhile (threadpoolctl): the dense
        systems here are small, and threads that contend with other processes
        slow a small LU down many times over."""
        if self.blas_threads is not None and _threadpool_limits is not None:
            with _threadpool_limits(limits=self.blas_threads, user_api="blas"):
                return self._substeps(dt, on_substep)
        return self._substeps(dt, on_substep)

    def _substeps(self, dt, on_substep=None):
        self._progress_shown = 0.0
        try:
            self._substeps_loop(dt, on_substep)
        finally:
            self._progress = (None, 0.0, 1.0)  # hold no reference to the caller's hook

    def _field_is_still(self):
        """True when the field does not turn during a step (``direction`` 0 or
        zero frequency)."""
        return self._state.direction == 0 or self.params.frequency == 0

    def _substeps_loop(self, dt, on_substep):
        h_min = dt / 2.0**self.params.max_step_cuts
        remaining, h = dt, dt
        failures = 0          # failed tries in a row
        far = "unused"        # the immediate globalized retry: unused / due / used
        # (only for a first try that fails far out: a try that fails far out
        # after halvings is a fast transient, which shorter steps resolve)
        while remaining > 0:
            h = min(h, remaining)
            if remaining - h <= 1e-9 * dt:
                h = remaining  # land exactly
            # Globalized tries: once right after a first try that failed far
            # outside Newton's reach, at the same length ("quick": a damped
            # Newton of at most 2 max_newton_iterations from the twisted start
            # of _twist_start; in a still field only), and once per step as
            # the fifth try in a row (at dt / 16) after four failures ("full":
            # pseudo-transient continuation). On fine cosine meshes (41x9) both
            # fail and the halvings resolve the snap in time, as before.
            globalize = "full" if failures == _GLOBALIZE_AFTER else far == "due" and "quick"
            if far == "due":
                far = "used"
            self._progress = (on_substep, 1.0 - remaining / dt, h / dt)
            if self._try_step(h, globalize=globalize):
                # after the fifth-try globalization, none again within this step
                failures = 0 if failures < _GLOBALIZE_AFTER else _GLOBALIZE_AFTER + 1
                remaining -= h
                h *= 2.0
                if on_substep is not None and remaining > 0 and \
                        1.0 - remaining / dt > self._progress_shown:
                    self._progress_shown = 1.0 - remaining / dt
                    on_substep(self, self._progress_shown)
            elif h <= h_min * (1 + 1e-9):
                raise SwimmerConvergenceError(
                    f"Newton did not converge at t = {self.time:.6g} s even with dt = {h:.3g} s "
                    f"({self.params.max_step_cuts} halvings of {dt:.3g} s, max_step_cuts = "
                    f"{self.params.max_step_cuts}); the swimmer is left at its last "
                    "converged state", self.time, h)
            elif far == "unused" and failures == 0 and not globalize and \
                    self.first_turn > _FAR_TURN and self._field_is_still():
                # far outside Newton's reach (not a step too long for the
                # dynamics): the same step again, globalized, before any halving.
                # Only in a still field, where the step ends near an equilibrium
                # that one long step reaches as well as many short ones; in a
                # rotating field the snap is a transient whose course decides the
                # state the film settles into (a unidirectional film started by a
                # strong rotating field, solved in one long step, settled tilted
                # 3.4 deg at U* = 0.189 instead of aligned at 0.268), so it is
                # resolved in time by the halvings
                far = "due"
            else:
                if globalize != "quick":
                    failures += 1      # (a failed immediate retry does not count)
                h /= 2.0

    def advance(self, duration, field=None, direction=None, callback=None, substep=None):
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
            (0, 1)): progress inside a step that had to be cut, e.g. a cold start.

        Raises
        ------
        ValueError
            Bad duration, field or direction.
        SwimmerConvergenceError
            Newton failed after the allowed step cuts; the swimmer stays at the
            last converged sub-step.
        """
        duration = _check_duration(duration)
        if field is not None:
            self._state.field = _check_field(field)
        if direction is not None:
            self._state.direction = _check_direction(direction)
        if duration == 0:
            return
        n = max(1, int(math.ceil(duration / self._dt_nominal * (1 - 1e-12))))
        dt = duration / n
        t_end = self._state.time + duration
        for k in range(n):
            self._step(dt, substep)
            if callback is not None:
                callback(self)
        self._state.time = t_end  # no round-off drift: land exactly
        self._state.track[-1, 0] = t_end

    def run(self, cycles=8, field=None, direction=None, callback=None, substep=None):
        """Run ``cycles`` field periods and record every step.

        Parameters
        ----------
        cycles : int
            Number of periods (>= 1). With frequency 0 a "period" is
            ``steps_per_period`` nominal steps.
        field, direction : see :meth:`advance`. ``direction`` defaults to +1
            if it is still 0 and the frequency is positive.
        callback : callable(swimmer), optional
        substep : callable(swimmer, fraction), optional
            See :meth:`advance`.

        Returns
        -------
        SimulationResult
        """
        if isinstance(cycles, bool) or not isinstance(cycles, (int, np.integer)) or cycles < 1:
            raise ValueError(f"cycles must be an integer >= 1, got {cycles!r}")
        if self.params.frequency == 0:
            raise ValueError("run() needs a rotating field: frequency is 0, so there is no "
                             "field period to run (use advance() for a static field)")
        if direction is None and self._state.direction == 0 and self.params.frequency > 0:
            direction = 1
        if field is not None:
            self._state.field = _check_field(field)
        if direction is not None:
            self._state.direction = _check_direction(direction)
        rec = Recorder(self)
        rec.mark_rotation()
        for _ in range(int(cycles) * self.params.steps_per_period):
            self.advance(self._dt_nominal, callback=callback, substep=substep)
            rec.sample()
        return rec.result()

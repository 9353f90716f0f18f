"""Resumable parallel parameter sweeps: many independent swimmer runs, one JSON each.

A *sweep* is a list of points; each point is a full :class:`SwimmerParameters`
plus a run *protocol* (static-field twisting periods, rotating periods,
direction). :func:`load_spec` builds it from a JSON-like spec::

    {"base": {"design": "unidirectional", "nx": 10, "ny": 2, "magnetic_fraction": 0.1},
     "grid": {"fluid_number": [1, 10], "responsiveness": [0.5, 1, 2]},
     "points": [{"fluid_number": 3, "magnetic_number": 3}],
     "protocol": {"twist_periods": 0, "cycles": 3, "direction": 1}}

``base`` holds defaults, ``grid`` axes whose Cartesian product is swept, ``points``
extra points (``grid`` or ``points`` may be absent, not both), ``protocol`` the run
defaults. A key is a :class:`SwimmerParameters` field, one of the dimensionless
groups ``fluid_number`` (Fn), ``magnetic_number`` (Mn), ``responsiveness`` (M* =
Mn / Fn), or a protocol key (``twist_periods``, ``ramp``, ``cycles``, ``direction``,
``periodic_tol``, ``max_cycles``; in ``protocol``, ``grid`` and ``points``). Later levels win (base < grid < point), and
a key replaces the lower levels' keys that fix the same quantity:
``frequency`` / ``fluid_number`` and ``magnetization`` / ``magnetic_number`` /
``responsiveness``. When a point gives a dimensionless group the missing one is
taken from its physical values and the parameters are built by
:meth:`SwimmerParameters.from_dimensionless`.

:func:`run_sweep` runs the points that are not finished yet, on worker processes
of this machine (one BLAS thread each) or on a Dask cluster (``scheduler``
address, needs ``dask.distributed``), and writes each result atomically to
``DIR/point-<key>.json`` as it arrives, then ``DIR/results.csv``. The key hashes
the resolved parameters, the protocol and the package version, so an interrupted
sweep is resumed by running it again, and a changed point is never mistaken for a
finished one. A point whose run fails is recorded with its error (and not retried
unless asked); the other points go on.

Nothing here prints; the command line (``python -m swimmer_fmu sweep``, built by
:func:`add_subparser`) draws the progress from the ``progress`` callback.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import itertools
import json
import math
import os
import socket
import sys
import tempfile
import time
import traceback
import warnings
from dataclasses import dataclass, field as dc_field

from . import __version__
from .params import SwimmerParameters

__all__ = ["SpecError", "SweepPoint", "Sweep", "SweepStatus", "SweepSummary",
           "load_spec", "run_point", "run_sweep", "read_results", "add_subparser"]

PARAMETER_KEYS = tuple(f.name for f in dataclasses.fields(SwimmerParameters))
DIMENSIONLESS_KEYS = ("fluid_number", "magnetic_number", "responsiveness")
PROTOCOL_KEYS = ("twist_periods", "ramp", "cycles", "direction", "periodic_tol", "max_cycles")
#: periods a run with ``periodic_tol`` may take at most, unless ``max_cycles`` says otherwise
DEFAULT_MAX_CYCLES = 20
SPEC_SECTIONS = ("base", "grid", "points", "protocol")
RECORD_FORMAT = "chiral-swimmer sweep point 1"

# keys that fix the same quantity: a later level's key removes the earlier levels' others
_EXCLUSIVE = ({"frequency", "fluid_number"},
              {"magnetization", "magnetic_number", "responsiveness"})
_ALLOWED_TEXT = ("SwimmerParameters fields (" + ", ".join(PARAMETER_KEYS) + "), the groups "
                 "fluid_number, magnetic_number, responsiveness and the protocol keys "
                 + ", ".join(PROTOCOL_KEYS))


class SpecError(ValueError):
    """A sweep spec is malformed; the message names the offending key and value."""


# ----------------------------------------------------------------------- spec

@dataclass(frozen=True)
class SweepPoint:
    """One point of a sweep.

    Attributes
    ----------
    index : int
        Position in the sweep (grid points first, in ``itertools.product`` order
        of the axes as listed, then the extra points).
    where : str
        Where it comes from in the spec, e.g. ``"grid[3]"`` or ``"points[0]"``.
    definition : dict
        The keys this point sets itself (grid values or its ``points`` entry).
    parameters : SwimmerParameters
    protocol : dict
        ``twist_periods`` (float, field periods of static field before rotating),
        ``ramp`` (int, 0: the field is on at once; n: it is raised to B in n equal
        increments over the first static period), ``cycles`` (int, rotating
        periods; with ``periodic_tol`` the least number), ``direction`` (-1 or +1);
        only when set, ``periodic_tol`` (float in (0, 1): run on, one period at a
        time, until the run is periodic to this relative tolerance, see
        :func:`run_point`) and ``max_cycles`` (int >= cycles, the cap; default
        ``DEFAULT_MAX_CYCLES`` = 20). A point without ``periodic_tol`` has the same
        protocol, and key, as before the option existed.
    key : str
        16 hex digits: hash of the parameters, the protocol and the package version.
    """

    index: int
    where: str
    definition: dict
    parameters: SwimmerParameters
    protocol: dict
    key: str

    @property
    def filename(self):
        return f"point-{self.key}.json"

    def payload(self):
        """What a worker needs to run the point (plain, picklable, JSON-able)."""
        return {"key": self.key, "parameters": self.parameters.to_dict(),
                "protocol": dict(self.protocol), "version": __version__}


@dataclass(frozen=True)
class Sweep:
    """A validated sweep: its points and the spec it came from."""

    points: tuple
    spec: dict

    def __len__(self):
        return len(self.points)


def point_key(parameters, protocol, version=__version__):
    """Hash (16 hex digits) of a point's definition: parameters, protocol, package version."""
    text = json.dumps({"parameters": parameters.to_dict(), "protocol": protocol,
                       "version": version}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _check_keys(level, where, allow_protocol=True):
    if not isinstance(level, dict):
        raise SpecError(f"{where} must be a JSON object of keys to values, got {level!r}")
    for k in level:
        if k in PARAMETER_KEYS or k in DIMENSIONLESS_KEYS:
            continue
        if k in PROTOCOL_KEYS:
            if allow_protocol:
                continue
            raise SpecError(f"{where}.{k}: protocol keys belong under 'protocol' (or in "
                            "'grid' / 'points' to vary them), not in 'base'")
        raise SpecError(f"{where}: unknown key {k!r}; allowed: {_ALLOWED_TEXT}")


def _merge(levels):
    out = {}
    for level in levels:
        for k, v in level.items():
            for group in _EXCLUSIVE:
                if k in group:
                    for other in group - {k}:
                        if other in out and other not in level:
                            del out[other]
            out[k] = v
    return out


def _real(where, key, value, minimum=0.0):
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or value < minimum:
        raise SpecError(f"{where}.{key} must be a finite number >= {minimum:g}, got {value!r}")
    return float(value)


def _resolve_protocol(proto, design, where):
    twist = proto.get("twist_periods")
    twist = (2.0 if design == "bidirectional" else 0.0) if twist is None \
        else _real(where, "twist_periods", twist)
    cycles = proto.get("cycles", 3)
    if isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < 1:
        raise SpecError(f"{where}.cycles must be an integer >= 1, got {cycles!r}")
    direction = proto.get("direction", 1)
    if isinstance(direction, bool) or direction not in (-1, 1):
        raise SpecError(f"{where}.direction must be -1 or 1, got {direction!r}")
    ramp = proto.get("ramp", 0)
    if isinstance(ramp, bool) or not isinstance(ramp, int) or ramp < 0:
        raise SpecError(f"{where}.ramp must be an integer >= 0, got {ramp!r}")
    if ramp and twist == 0:
        raise SpecError(f"{where}.ramp = {ramp} raises the static field in steps, but "
                        "twist_periods = 0 (no static stage); give twist_periods > 0")
    out = {"twist_periods": twist, "ramp": int(ramp), "cycles": int(cycles),
           "direction": int(direction)}
    tol = proto.get("periodic_tol")
    most = proto.get("max_cycles")
    if tol is None:
        if most is not None:
            raise SpecError(f"{where}.max_cycles = {most!r} caps the extra periods of a run "
                            "that waits for a periodic state, but periodic_tol is not set; "
                            "give periodic_tol (e.g. 1e-3) or drop max_cycles")
        # no periodicity check: the protocol (and so the key) is what it always was
        return out
    if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not math.isfinite(tol) \
            or not 0 < tol < 1:
        raise SpecError(f"{where}.periodic_tol must be a number in (0, 1) (relative change "
                        f"per period), got {tol!r}")
    most = DEFAULT_MAX_CYCLES if most is None else most
    if isinstance(most, bool) or not isinstance(most, int) or most < cycles:
        raise SpecError(f"{where}.max_cycles must be an integer >= cycles = {cycles}, "
                        f"got {most!r}")
    out["periodic_tol"] = float(tol)
    out["max_cycles"] = int(most)
    return out


def _resolve_parameters(merged, where):
    """SwimmerParameters from merged keys (physical and/or dimensionless)."""
    dimless = {k: merged[k] for k in DIMENSIONLESS_KEYS if k in merged}
    physical = {k: v for k, v in merged.items() if k in PARAMETER_KEYS}
    for a, b in (("magnetic_number", "responsiveness"), ("fluid_number", "frequency"),
                 ("magnetic_number", "magnetization"), ("responsiveness", "magnetization")):
        if a in merged and b in merged:
            raise SpecError(f"{where}: {a} = {merged[a]!r} and {b} = {merged[b]!r} fix the "
                            "same quantity; give one of them")
    try:
        p = SwimmerParameters(**physical)
        if not dimless:
            return p
        fn = _real(where, "fluid_number", dimless["fluid_number"]) \
            if "fluid_number" in dimless else p.fluid_number
        if "responsiveness" in dimless:
            mn = _real(where, "responsiveness", dimless["responsiveness"]) * fn
        elif "magnetic_number" in dimless:
            mn = _real(where, "magnetic_number", dimless["magnetic_number"])
        else:
            mn = p.magnetic_number
        rest = {k: v for k, v in physical.items()
                if k not in ("frequency", "magnetization", "design", "magnetic_fraction")}
        return SwimmerParameters.from_dimensionless(fn, mn, p.magnetic_fraction,
                                                    design=p.design, **rest)
    except (ValueError, TypeError) as exc:
        if isinstance(exc, SpecError):
            raise
        raise SpecError(f"{where}: {exc}") from None


def load_spec(spec):
    """Validate a sweep spec and resolve its points.

    Parameters
    ----------
    spec : dict, str or os.PathLike
        The spec (module docstring), or the path of a JSON file holding it.

    Returns
    -------
    Sweep

    Raises
    ------
    SpecError
        Unreadable file, invalid JSON, unknown section or key, a value out of
        range (the message names the point, the key and the allowed range), no
        points, or two points with the same definition.
    """
    if not isinstance(spec, dict):
        path = os.fspath(spec)
        try:
            with open(path) as fh:
                spec = json.load(fh)
        except OSError as exc:
            raise SpecError(f"cannot read spec {path!r}: {exc.strerror}") from None
        except json.JSONDecodeError as exc:
            raise SpecError(f"spec {path!r} is not valid JSON: {exc}") from None
        if not isinstance(spec, dict):
            raise SpecError(f"spec {path!r} must hold a JSON object with keys "
                            f"{', '.join(SPEC_SECTIONS)}, got {type(spec).__name__}")
    for k in spec:
        if k not in SPEC_SECTIONS:
            raise SpecError(f"unknown spec section {k!r}; allowed: {', '.join(SPEC_SECTIONS)}")
    base = spec.get("base", {})
    _check_keys(base, "base", allow_protocol=False)
    proto = spec.get("protocol", {})
    if not isinstance(proto, dict):
        raise SpecError(f"protocol must be a JSON object, got {proto!r}")
    for k in proto:
        if k not in PROTOCOL_KEYS:
            raise SpecError(f"protocol: unknown key {k!r}; allowed: {', '.join(PROTOCOL_KEYS)}")
    grid = spec.get("grid")
    extra = spec.get("points")
    if grid is None and extra is None:
        raise SpecError("spec has neither 'grid' nor 'points': nothing to sweep")
    definitions = []
    if grid is not None:
        _check_keys(grid, "grid")
        if not grid:
            raise SpecError("grid must name at least one axis, got {}")
        for k, values in grid.items():
            if not isinstance(values, list) or not values:
                raise SpecError(f"grid.{k} must be a non-empty list of values, got {values!r}")
        axes = list(grid)
        for i, combo in enumerate(itertools.product(*(grid[k] for k in axes))):
            definitions.append((f"grid[{i}]", dict(zip(axes, combo))))
    if extra is not None:
        if not isinstance(extra, list):
            raise SpecError(f"points must be a list of JSON objects, got {extra!r}")
        for i, entry in enumerate(extra):
            _check_keys(entry, f"points[{i}]")
            definitions.append((f"points[{i}]", dict(entry)))
    points, seen = [], {}
    for index, (where, definition) in enumerate(definitions):
        merged = _merge([base, definition])
        p = _resolve_parameters(merged, where)
        run = _resolve_protocol({**proto, **{k: v for k, v in definition.items()
                                             if k in PROTOCOL_KEYS}}, p.design, where)
        key = point_key(p, run)
        if key in seen:
            raise SpecError(f"{where} has the same definition as {seen[key]} "
                            f"({json.dumps(definition)}); list each point once")
        seen[key] = where
        points.append(SweepPoint(index, where, definition, p, run, key))
    return Sweep(tuple(points), json.loads(json.dumps(spec)))


# --------------------------------------------------------------- one point

def _limit_blas_threads():
    """One BLAS thread per library in this process, if set before numpy loads.

    Dask workers have loaded numpy already: :func:`run_point` also limits the
    threads through threadpoolctl, which works at any time."""
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"


def _init_pool_worker():
    """Initializer of the local pool's worker processes."""
    import signal

    _limit_blas_threads()
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C is handled by the parent


def _axis_tilt_deg(sim, ends):
    """Angle (deg) between the x-axis and the film's chord: from the mean of its x = 0
    edge nodes to the mean of its x = L edge nodes (0 for a film along the x-axis)."""
    import numpy as np

    X = sim.positions
    chord = X[ends[1]].mean(axis=0) - X[ends[0]].mean(axis=0)
    return float(np.degrees(np.arccos(np.clip(chord[0] / np.linalg.norm(chord), -1.0, 1.0))))


def _is_periodic(speeds, changes, tol):
    """The periodicity test of ``periodic_tol`` (see :func:`run_point`)."""
    if len(speeds) < 2:
        return False
    return (abs(speeds[-1] - speeds[-2]) <= tol * abs(speeds[-1])
            and changes[-1] <= tol)


def run_point(payload):
    """Run one sweep point; never raises for a failed run (the error is recorded).

    Parameters
    ----------
    payload : dict
        ``SweepPoint.payload()``: ``key``, ``parameters`` (dict of
        :class:`SwimmerParameters` fields), ``protocol``, ``version``.

    Returns
    -------
    dict
        The point's record: ``status`` ("ok" or "failed"), ``result`` (ok) or
        ``error`` (failed: type, message, traceback, simulated time reached), the
        wall and CPU time (s; CPU well below wall means the worker shared its core),
        the worker (host:pid), distinct warnings, the payload.
        ``result`` holds ``swimming_speed_m_s`` (U, mean centroid x-velocity over
        the last rotating period), ``normalized_speed`` (U* = U L / (omega W^2)),
        the speeds of every rotating period (m/s and normalized), ``theta_max_rad``
        at the end and ``theta_max_mean_rad`` over the last period, the final twist
        profile (``twist_x_m``, ``twist_theta_rad``), the final phase lag (rad);
        per rotating period the shape change ``period_shape_changes`` (largest
        displacement of a node relative to the centroid over the period, / L: 0 in
        a periodic state) and the tilt of the film's axis from x
        (``period_axis_tilt_deg``, last value also ``axis_tilt_deg``);
        ``cycles_run``, ``last_period_change`` (|U_k - U_(k-1)| / |U_k| of the last
        two periods, None after one) and ``periodic``: None without
        ``periodic_tol``; with it, whether the run met the test below. With a
        static stage: ``static_theta_max_rad``, ``static_twist_theta_rad`` (the
        profile at its end), ``static_magnetization_angles_rad`` (angle in the
        y-z plane of each magnetic part's net moment, as
        ``Swimmer.magnetization_angle``) and ``static_history`` ([t / period,
        theta_max] after each of its steps).

    Notes
    -----
    With ``periodic_tol`` in the protocol the field rotates ``cycles`` periods, then
    one more at a time until the last two period speeds agree,
    ``|U_k - U_(k-1)| <= periodic_tol |U_k|``, and the last period's shape change is
    at most ``periodic_tol`` (the film is the same, up to a translation, as one
    period before), or until ``max_cycles`` periods have run (``periodic`` False).
    The shape test catches a slow drift of the film's orientation that has not
    reached the speed yet.
    """
    from threadpoolctl import threadpool_limits

    t0, c0 = time.perf_counter(), time.process_time()
    record = {"format": RECORD_FORMAT, "key": payload["key"], "status": "failed",
              "parameters": payload["parameters"], "protocol": payload["protocol"],
              "version": payload["version"], "result": None, "error": None,
              "worker": f"{socket.gethostname()}:{os.getpid()}"}
    sim = None
    with threadpool_limits(limits=1), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            import numpy as np
            from .solver import Swimmer

            p = SwimmerParameters.from_dict(payload["parameters"])
            proto = payload["protocol"]
            sim = Swimmer(p)
            period = sim.dt * p.steps_per_period      # nominal period (also if static)
            static = proto["twist_periods"] * period
            history = []

            def static_sample(s):
                history.append([s.time / period, s.theta_max()])

            if proto["ramp"]:
                # raise the field to B in equal increments over the first period of
                # the static stage (a field switched on at once can defeat Newton)
                first = min(1.0, proto["twist_periods"]) * period
                for i in range(1, proto["ramp"] + 1):
                    sim.advance(first / proto["ramp"], field=p.field * i / proto["ramp"],
                                direction=0, callback=static_sample)
                static -= first
            if static > 0:
                sim.advance(static, field=p.field, direction=0, callback=static_sample)
            static_result = {}
            if history:
                static_result = {
                    "static_theta_max_rad": float(sim.theta_max()),
                    "static_twist_theta_rad": np.asarray(sim.twist_profile()[1],
                                                         float).tolist(),
                    "static_magnetization_angles_rad": [
                        sim.magnetization_angle(k) for k in range(len(p.magnetic_intervals))],
                    "static_history": history}
            x_ref = sim.mesh.nodes[:, 0]
            ends = (np.flatnonzero(x_ref <= 1e-12 * p.length),
                    np.flatnonzero(x_ref >= p.length * (1 - 1e-12)))
            marks = [sim.positions - sim.centroid]
            changes, tilts, count = [], [], [0]

            def period_end(s):             # after each rotating step: mark whole periods
                count[0] += 1
                if count[0] % p.steps_per_period == 0:
                    rel = s.positions - s.centroid
                    changes.append(float(np.max(np.linalg.norm(rel - marks[-1], axis=1))
                                         / p.length))
                    marks.append(rel)
                    tilts.append(_axis_tilt_deg(s, ends))

            out = sim.run(cycles=proto["cycles"], direction=proto["direction"],
                          callback=period_end)
            speeds = [float(v) for v in out.period_speeds]
            tol = proto.get("periodic_tol")
            periodic = None
            if tol is not None:
                periodic = _is_periodic(speeds, changes, tol)
                while not periodic and len(speeds) < proto["max_cycles"]:
                    out = sim.run(cycles=1, direction=proto["direction"], callback=period_end)
                    speeds += [float(v) for v in out.period_speeds]
                    periodic = _is_periodic(speeds, changes, tol)
            scale = p.speed_scale
            speeds = np.asarray(speeds, float)
            x, theta = sim.twist_profile()
            last = out.theta_max[-p.steps_per_period:]
            U = out.swimming_speed
            record["result"] = {
                "swimming_speed_m_s": U,
                "normalized_speed": U / scale if scale > 0 else math.nan,
                "period_speeds_m_s": speeds.tolist(),
                "normalized_period_speeds": (speeds / scale).tolist() if scale > 0 else [],
                "theta_max_rad": float(sim.theta_max()),
                "theta_max_mean_rad": float(np.mean(last)),
                "twist_x_m": np.asarray(x, float).tolist(),
                "twist_theta_rad": np.asarray(theta, float).tolist(),
                "phase_lag_rad": float(out.phase_lag[-1]),
                "simulated_time_s": float(sim.time),
                "cycles_run": int(speeds.size),
                "periodic": periodic,
                "last_period_change": (float(abs(speeds[-1] - speeds[-2]) / abs(speeds[-1]))
                                       if speeds.size > 1 and speeds[-1] != 0 else None),
                "period_shape_changes": changes,
                "period_axis_tilt_deg": tilts,
                "axis_tilt_deg": tilts[-1] if tilts else _axis_tilt_deg(sim, ends),
                **static_result,
            }
            record["status"] = "ok"
        except Exception as exc:   # recorded, the sweep goes on
            record["error"] = {"type": type(exc).__name__, "message": str(exc),
                               "traceback": traceback.format_exc(),
                               "simulated_time_s": float(sim.time) if sim is not None
                               else 0.0}
    msgs = []
    for w in caught:
        text = f"{w.category.__name__}: {w.message}"
        if text not in msgs:
            msgs.append(text)
    record["warnings"] = msgs[:10]
    record["wall_time_s"] = time.perf_counter() - t0
    record["cpu_time_s"] = time.process_time() - c0   # < wall: the worker shared its core
    record["finished_at"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    return record


# ---------------------------------------------------------------- backends

class _PoolBackend:
    """Worker processes on this machine (spawned: no state leaks from the parent)."""

    def __init__(self, workers):
        import concurrent.futures as cf
        import multiprocessing

        self._cf = cf
        self.workers = workers
        self.capacity = workers           # at most one point in flight per worker
        self._ctx = multiprocessing.get_context("spawn")
        self._new()

    def _new(self):
        self._ex = self._cf.ProcessPoolExecutor(self.workers, mp_context=self._ctx,
                                                initializer=_init_pool_worker)

    def submit(self, payload):
        return self._ex.submit(run_point, payload)

    def wait(self, futures):
        done, _ = self._cf.wait(futures, return_when=self._cf.FIRST_COMPLETED)
        return done

    def is_crash(self, exc):
        return isinstance(exc, self._cf.process.BrokenProcessPool)

    def restart(self):
        self.close(terminate=True)
        self._new()

    def close(self, terminate=False):
        if terminate:
            # ProcessPoolExecutor has no public way to stop running tasks (3.14 adds
            # terminate_workers); end our own worker processes by their handles.
            for proc in list(getattr(self._ex, "_processes", {}).values()):
                if proc.is_alive():
                    proc.terminate()
        self._ex.shutdown(wait=True, cancel_futures=True)


class _DaskBackend:
    """Tasks on a Dask cluster (``dask.distributed``) at a scheduler address."""

    def __init__(self, address, timeout=30):
        try:
            import distributed
        except ImportError:
            raise RuntimeError("a Dask scheduler needs dask.distributed: install the "
                               "cluster extra, pip install 'chiral-swimmer[cluster]'") from None
        self._d = distributed
        try:
            self.client = distributed.Client(address, timeout=timeout, set_as_default=False)
        except Exception as exc:   # unreachable (OSError), malformed address (ValueError)
            raise RuntimeError(f"cannot connect to the Dask scheduler at {address!r}: "
                               f"{type(exc).__name__}: {exc}") from None
        self.workers = sum(self.client.nthreads().values())
        self.capacity = math.inf          # the scheduler balances; let elastic clusters grow

    def submit(self, payload):
        return self.client.submit(run_point, payload, pure=False,
                                  key=f"swimmer-point-{payload['key']}-{time.time_ns()}")

    def wait(self, futures):
        with self.client.as_current():    # wait() looks the client up; ours is not global
            return self._d.wait(list(futures), return_when="FIRST_COMPLETED").done

    def is_crash(self, exc):
        return False                      # Dask retries lost workers itself

    def restart(self):
        pass

    def close(self, terminate=False):
        self.client.close()


# ---------------------------------------------------------------- the sweep

@dataclass
class SweepStatus:
    """Progress of a running sweep, passed to the ``progress`` callback.

    ``total`` points in the sweep, ``skipped`` already finished before this run,
    ``done`` finished in this run (ok or failed), ``failed`` of all finished points
    (earlier runs included), ``running`` in flight, ``elapsed`` s, ``eta`` s (inf
    until a point has finished in this run), ``last`` the record just written.
    """

    total: int
    skipped: int = 0
    done: int = 0
    failed: int = 0
    running: int = 0
    elapsed: float = 0.0
    eta: float = math.inf
    last: dict | None = None


@dataclass
class SweepSummary:
    """Outcome of :func:`run_sweep`.

    ``records`` holds one record per point in sweep order (None: not finished),
    ``computed`` the keys run in this call, ``skipped`` the keys found finished,
    ``stale`` the point files in the directory that belong to no point of this
    sweep (another spec or package version: kept, left out of results.csv),
    ``interrupted`` whether the run was stopped by KeyboardInterrupt.
    """

    sweep: Sweep
    directory: str
    records: list
    computed: list = dc_field(default_factory=list)
    skipped: list = dc_field(default_factory=list)
    stale: list = dc_field(default_factory=list)
    interrupted: bool = False
    name: str = "results"

    @property
    def failed(self):
        return [r for r in self.records if r is not None and r["status"] != "ok"]

    @property
    def unfinished(self):
        return [pt for pt, r in zip(self.sweep.points, self.records) if r is None]

    @property
    def exit_code(self):
        """0: every point finished ok; 1: some failed or did not run; 130: interrupted."""
        if self.interrupted:
            return 130
        return 0 if not self.failed and not self.unfinished else 1


def _read_umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _read_umask()


def _atomic_write(path, text):
    """Write ``text`` to ``path`` through a temporary file and a rename (never half-written)."""
    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=d)
    try:
        os.chmod(tmp, 0o666 & ~_UMASK)    # mkstemp makes 0600; give the usual mode
        with os.fdopen(fd, "w", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _load_record(path, point):
    """The finished record of ``point`` at ``path``, or None (missing, unreadable, other)."""
    try:
        with open(path) as fh:
            rec = json.load(fh)
    except (OSError, ValueError):
        return None
    if not isinstance(rec, dict) or rec.get("format") != RECORD_FORMAT:
        return None
    if (rec.get("key") != point.key or rec.get("version") != __version__
            or rec.get("parameters") != point.parameters.to_dict()
            or rec.get("protocol") != point.protocol or rec.get("status") not in ("ok", "failed")):
        return None
    return rec


def _annotate(record, point):
    rec = dict(record)
    rec["index"] = point.index
    rec["where"] = point.where
    rec["definition"] = point.definition
    p = point.parameters
    rec["groups"] = {k: v for k, v in p.dimensionless_groups().items()}
    return rec


def run_sweep(sweep, directory, *, workers=None, scheduler=None, retry_failed=False,
              progress=None, name="results"):
    """Run the unfinished points of ``sweep``, writing one JSON per point into ``directory``.

    Parameters
    ----------
    sweep : Sweep, dict or path
        A :class:`Sweep`, or a spec for :func:`load_spec`.
    directory : str or os.PathLike
        Results directory (created). Point files ``point-<key>.json``, the spec
        as ``results.spec.json`` and the table ``results.csv`` go there.
    workers : int, optional
        Local worker processes (>= 1; default: the CPUs available, at most the
        number of points to run). Not allowed with ``scheduler``.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``): the points run as tasks
        there; the workers must have this package installed.
    retry_failed : bool
        Run the points recorded as failed again (default False: they are kept).
    progress : callable, optional
        Called as ``progress(SweepStatus)`` at the start and after each point.
    name : str
        Base name of the table and the spec copy: ``<name>.csv`` and
        ``<name>.spec.json`` (default ``results``: ``results.csv``,
        ``results.spec.json``). Several sweeps can share one directory (and
        each other's finished points) under different names.

    Returns
    -------
    SweepSummary
        Its ``exit_code`` is what the command line returns.

    Raises
    ------
    SpecError
        Invalid spec.
    ValueError
        Bad ``workers`` or both ``workers`` and ``scheduler``.
    RuntimeError
        Dask missing or its scheduler unreachable.
    """
    if not isinstance(sweep, Sweep):
        sweep = load_spec(sweep)
    if scheduler is not None and workers is not None:
        raise ValueError(f"workers = {workers!r} applies to the local process pool; with "
                         f"scheduler = {scheduler!r} the cluster's workers run the points")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    directory = os.fspath(directory)
    os.makedirs(directory, exist_ok=True)
    if not isinstance(name, str) or not name or os.sep in name:
        raise ValueError(f"name must be a non-empty file name without {os.sep!r}, got {name!r}")
    _atomic_write(os.path.join(directory, f"{name}.spec.json"),
                  json.dumps(sweep.spec, indent=2) + "\n")

    records, todo, skipped = [], [], []
    for pt in sweep.points:
        rec = _load_record(os.path.join(directory, pt.filename), pt)
        if rec is not None and (rec["status"] == "ok" or not retry_failed):
            records.append(rec)
            skipped.append(pt.key)
        else:
            records.append(None)
            todo.append(pt)
    keys = {pt.filename for pt in sweep.points}
    stale = sorted(f for f in os.listdir(directory)
                   if f.startswith("point-") and f.endswith(".json") and f not in keys)
    summary = SweepSummary(sweep, directory, records, skipped=skipped, stale=stale,
                           name=name)
    status = SweepStatus(total=len(sweep), skipped=len(skipped),
                         failed=sum(r is not None and r["status"] != "ok" for r in records))
    t0 = time.perf_counter()

    def report(last=None):
        status.elapsed = time.perf_counter() - t0
        left = len(todo) - status.done
        if status.done and left:
            status.eta = status.elapsed / status.done * left
        elif not left:
            status.eta = 0.0
        status.last = last
        if progress is not None:
            progress(status)

    report()
    if todo:
        if scheduler is not None:
            backend = _DaskBackend(scheduler)
        else:
            n = workers if workers is not None else _cpus()
            backend = _PoolBackend(max(1, min(n, len(todo))))
        try:
            _drive(backend, todo, summary, status, report)
        except KeyboardInterrupt:
            summary.interrupted = True
            backend.close(terminate=True)
        else:
            backend.close()
        finally:
            write_results_csv(summary)
    else:
        write_results_csv(summary)
    return summary


def _cpus():
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:   # not on Linux
        return os.cpu_count() or 1


def _drive(backend, todo, summary, status, report):
    """Keep the backend busy with ``todo``; write each record as it arrives."""
    position = {pt.key: i for i, pt in enumerate(summary.sweep.points)}
    queue = list(todo)
    queue.reverse()                      # pop() from the end = sweep order
    inflight = {}                        # future -> point
    crashes = {}                         # key -> worker crashes while in flight

    def finish(pt, record):
        rec = _annotate(record, pt)
        _atomic_write(os.path.join(summary.directory, pt.filename),
                      json.dumps(rec, indent=1, allow_nan=True) + "\n")
        summary.records[position[pt.key]] = rec
        summary.computed.append(pt.key)
        status.done += 1
        status.failed += rec["status"] != "ok"
        status.running = min(len(inflight) + len(queue), backend.capacity)  # refilled next
        report(rec)

    while queue or inflight:
        while queue and len(inflight) < backend.capacity:
            pt = queue.pop()
            inflight[backend.submit(pt.payload())] = pt
        status.running = len(inflight)
        for fut in backend.wait(inflight):
            pt = inflight.pop(fut)
            try:
                record = fut.result()
            except Exception as exc:
                if backend.is_crash(exc):
                    # a worker process died (killed, out of memory, crashed): keep what
                    # had finished; every point then still running is suspect: retry
                    # each once, record it as failed the second time
                    lost = [pt]
                    for other, q in list(inflight.items()):
                        if other.done() and other.exception() is None:
                            finish(q, other.result())
                        else:
                            lost.append(q)
                    inflight.clear()
                    backend.restart()
                    for q in lost:
                        crashes[q.key] = crashes.get(q.key, 0) + 1
                        if crashes[q.key] >= 2:
                            finish(q, _infrastructure_failure(
                                q, "WorkerDied", "a worker process died twice while "
                                "running this point (killed, out of memory or crashed)"))
                        else:
                            queue.append(q)
                    break
                finish(pt, _infrastructure_failure(pt, type(exc).__name__, str(exc)))
                continue
            finish(pt, record)


def _infrastructure_failure(pt, kind, message):
    payload = pt.payload()
    return {"format": RECORD_FORMAT, "key": pt.key, "status": "failed",
            "parameters": payload["parameters"], "protocol": payload["protocol"],
            "version": payload["version"], "result": None,
            "error": {"type": kind, "message": message, "traceback": "",
                      "simulated_time_s": math.nan},
            "worker": "", "warnings": [], "wall_time_s": math.nan,
            "finished_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}


# ---------------------------------------------------------------- results.csv

_FIXED_COLUMNS = ["design", "fluid_number", "magnetic_number", "responsiveness",
                  "magnetic_fraction", "nx", "ny", "mesh_grading", "steps_per_period",
                  "twist_periods", "cycles", "direction", "periodic_tol", "max_cycles"]
_RESULT_COLUMNS = ["swimming_speed_m_s", "normalized_speed", "theta_max_deg",
                   "theta_max_mean_deg", "cycles_run", "periodic", "last_period_change",
                   "axis_tilt_deg", "wall_time_s", "error"]


def _fmt(v):
    if isinstance(v, float):
        return repr(v)
    return "" if v is None else str(v)


def results_table(summary):
    """Header and rows of results.csv (one row per point, in sweep order)."""
    swept = []
    for pt in summary.sweep.points:
        for k in pt.definition:
            if k not in swept and k not in _FIXED_COLUMNS:
                swept.append(k)
    header = ["index", "key", "status"] + swept + _FIXED_COLUMNS + _RESULT_COLUMNS
    rows = []
    for pt, rec in zip(summary.sweep.points, summary.records):
        p, g = pt.parameters, pt.parameters.dimensionless_groups()
        row = [pt.index, pt.key, "pending" if rec is None else rec["status"]]
        row += [pt.definition.get(k, getattr(p, k, "")) for k in swept]
        row += [p.design, g["fluid_number"], g["magnetic_number"], g["responsiveness"],
                p.magnetic_fraction, p.nx, p.ny, p.mesh_grading, p.steps_per_period,
                pt.protocol["twist_periods"], pt.protocol["cycles"], pt.protocol["direction"],
                pt.protocol.get("periodic_tol"), pt.protocol.get("max_cycles")]
        res = (rec or {}).get("result") or {}
        err = (rec or {}).get("error")
        row += [res.get("swimming_speed_m_s"), res.get("normalized_speed"),
                math.degrees(res["theta_max_rad"]) if "theta_max_rad" in res else None,
                math.degrees(res["theta_max_mean_rad"]) if "theta_max_mean_rad" in res else None,
                res.get("cycles_run"), res.get("periodic"), res.get("last_period_change"),
                res.get("axis_tilt_deg"),
                None if rec is None else rec.get("wall_time_s"),
                f"{err['type']}: {err['message']}" if err else None]
        rows.append([_fmt(v) for v in row])
    return header, rows


def write_results_csv(summary):
    """Write ``DIR/<name>.csv`` (default ``results.csv``) atomically; returns its path."""
    header, rows = results_table(summary)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    path = os.path.join(summary.directory, f"{summary.name}.csv")
    _atomic_write(path, buf.getvalue())
    return path


def read_results(sweep, directory):
    """Records of ``sweep``'s points found finished in ``directory`` (None where not)."""
    if not isinstance(sweep, Sweep):
        sweep = load_spec(sweep)
    return [_load_record(os.path.join(os.fspath(directory), pt.filename), pt)
            for pt in sweep.points]


# ---------------------------------------------------------------- command line

def _hms(seconds):
    if not math.isfinite(seconds):
        return "--:--:--"
    s = int(round(seconds))
    return f"{s // 3600:d}:{s // 60 % 60:02d}:{s % 60:02d}"


class SweepProgress:
    """Text progress of a sweep on a stream (stderr): a bar redrawn in place on a
    terminal, otherwise one line per finished point (at most every ``line_every`` s
    unless a point failed). Use as the ``progress`` callback of :func:`run_sweep`."""

    def __init__(self, stream=None, enabled=True, line_every=10.0):
        self.stream = sys.stderr if stream is None else stream
        self.enabled = enabled
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.line_every = line_every
        self._last = -math.inf
        self._drawn = False

    @staticmethod
    def line(s):
        finished = s.skipped + s.done
        frac = finished / s.total if s.total else 1.0
        n = 24
        bar = "#" * int(round(frac * n))
        return (f"[{bar:<{n}}] {finished}/{s.total} points done"
                f" ({s.skipped} skipped: already done), {s.failed} failed, "
                f"{s.running} in flight  elapsed {_hms(s.elapsed)}  ETA {_hms(s.eta)}")

    def __call__(self, s):
        if not self.enabled:
            return
        last = s.last
        if last is not None and last["status"] != "ok":
            self._write_line(f"point {last['index']} ({last['where']}) failed: "
                             f"{last['error']['type']}: {last['error']['message']}")
        now = time.perf_counter()
        finished = s.skipped + s.done == s.total
        if self.tty:
            self.stream.write("\r" + self.line(s) + "\033[K")
            self._drawn = True
            if finished:
                self.stream.write("\n")
                self._drawn = False
            self.stream.flush()
        elif now - self._last >= self.line_every or finished or last is None:
            self._write_line(self.line(s))
            self._last = now

    def _write_line(self, text):
        if self.tty and self._drawn:
            self.stream.write("\r\033[K")
            self._drawn = False
        self.stream.write(text + "\n")
        self.stream.flush()


_SWEEP_HELP = """\
Run every point of SPEC.json that is not finished yet and write one JSON per point
(DIR/point-<key>.json, written atomically as soon as the point finishes) and the table
DIR/results.csv (one row per point; failed points with their error, unfinished ones
'pending'). Running the same command again skips the finished points, so an interrupted
sweep loses nothing; a point whose definition changed (parameters, protocol or package
version: the key is their hash) is run again. A failed point does not stop the others.

SPEC.json:
  {"base": {"design": "unidirectional", "nx": 10, "ny": 2, "magnetic_fraction": 0.1},
   "grid": {"fluid_number": [1, 10], "responsiveness": [0.5, 1, 2]},
   "points": [{"fluid_number": 3, "magnetic_number": 3}],
   "protocol": {"twist_periods": 0, "cycles": 3, "direction": 1}}
base: parameter defaults; grid: axes whose product is swept; points: extra points (one of
grid / points may be absent); protocol: twist_periods, static-field periods before the
field rotates (default 2 bidirectional, 0 unidirectional); ramp, raise the static field
in N equal increments over its first period (default 0: on at once; use ~16 for large
Mn); cycles, rotating periods (default 3); direction (default 1); periodic_tol, run
on past cycles, one period at a time, until two successive period speeds agree to this
relative tolerance and the film's shape changed by at most periodic_tol L over the last
period (default: off, exactly cycles periods); max_cycles, the cap on the periods with
periodic_tol (default 20; the point records whether it became periodic and the periods
run). Keys: any SwimmerParameters field (SI units, as 'python -m swimmer_fmu info'
lists them), fluid_number, magnetic_number, responsiveness (M* = Mn/Fn), and the protocol
keys (also per grid axis or point). See docs/sweep.md."""


def add_subparser(subparsers):
    """Register ``sweep`` on the ``python -m swimmer_fmu`` subparsers; returns its parser."""
    import argparse

    p = subparsers.add_parser(
        "sweep", help="run a resumable parallel parameter sweep (one JSON per point)",
        description=_SWEEP_HELP, formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="exit codes: 0 every point finished, 1 some failed (or did not run), 2 bad "
               "spec or option, 130 interrupted (finished points are kept).\n"
               "example:\n  python -m swimmer_fmu sweep spec.json --out results --workers 2")
    p.add_argument("spec", metavar="SPEC.json", help="the sweep spec (JSON file path; no "
                   "default)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="results directory, created if missing (path, no default: required)")
    p.add_argument("--workers", type=int, metavar="N",
                   help="local worker processes, one BLAS thread each (processes, >= 1; "
                        "default: the CPUs available, at most the points to run)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the points on the Dask cluster of this scheduler "
                        "(e.g. tcp://head:8786; needs the [cluster] extra and the package "
                        "on the workers; default: local processes)")
    p.add_argument("--retry-failed", action="store_true",
                   help="run the points recorded as failed again (default: keep them)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress on stderr (default: progress bar)")
    p.set_defaults(handler=_cmd_sweep)
    return p


def _cmd_sweep(args, parser):
    try:
        sweep = load_spec(args.spec)
    except SpecError as exc:
        parser.error(f"bad spec {args.spec}: {exc}")
    if args.workers is not None and args.workers < 1:
        parser.error(f"argument --workers: must be an integer >= 1, got {args.workers}")
    if args.workers is not None and args.scheduler is not None:
        parser.error("argument --workers: not allowed with --scheduler (the cluster's "
                     "workers run the points)")
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        parser.error(f"argument --out: {args.out!r} exists and is not a directory")
    from ._files import write_problem

    problem = write_problem(args.out)
    if problem:
        parser.error(f"argument --out: {args.out!r}: {problem}")
    import signal

    def _terminate(signum, frame):   # a job manager's kill: stop as on Ctrl-C
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, _terminate)
    except ValueError:               # not the main thread: leave signals alone
        previous = None
    try:
        summary = run_sweep(sweep, args.out, workers=args.workers, scheduler=args.scheduler,
                            retry_failed=args.retry_failed,
                            progress=SweepProgress(enabled=not args.quiet))
    except RuntimeError as exc:      # Dask missing or unreachable
        parser.error(f"argument --scheduler: {exc}")
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    ok = sum(r is not None and r["status"] == "ok" for r in summary.records)
    failed = summary.failed
    print(f"sweep {args.spec}: {len(sweep)} points: {ok} ok, {len(failed)} failed, "
          f"{len(summary.unfinished)} not run; {len(summary.computed)} computed now, "
          f"{len(summary.skipped)} skipped (already done)")
    for rec in failed:
        print(f"  failed: point {rec['index']} ({rec['where']}, {json.dumps(rec['definition'])})"
              f": {rec['error']['type']}: {rec['error']['message']}")
    if summary.stale:
        print(f"  note: {len(summary.stale)} point file(s) in {args.out} belong to no point of "
              "this spec (an earlier spec or package version); kept, not in results.csv")
    print(f"results: {os.path.join(args.out, 'results.csv')}")
    if summary.interrupted:
        print("interrupted: run the same command again to finish the remaining points",
              file=sys.stderr)
    return summary.exit_code

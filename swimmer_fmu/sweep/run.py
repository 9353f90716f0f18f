"""One sweep point on a worker: run its protocol, return its record.

:func:`run_point` is what the backends send to their workers: it takes and
returns plain data (picklable, JSON-able), imports the solver itself and never
raises for a failed run, so that one point cannot stop a sweep. The local pool
pickles it, and :func:`init_pool_worker`, by module path: both stay top-level
functions of this module.
"""

from __future__ import annotations

import math
import os
import socket
import time
import traceback
import warnings

from ..params import SwimmerParameters
from ..protocol import Protocol, Stage, nominal_period, run_protocol

__all__ = ["RECORD_FORMAT", "run_point", "init_pool_worker", "limit_blas_threads"]

RECORD_FORMAT = "chiral-swimmer sweep point 1"


def limit_blas_threads():
    """One BLAS thread per library in this process, if set before numpy loads.

    Dask workers have loaded numpy already: :func:`run_point` also limits the
    threads through threadpoolctl, which works at any time."""
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"


def init_pool_worker():
    """Initializer of the local pool's worker processes."""
    import signal

    limit_blas_threads()
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C is handled by the parent


def _axis_tilt_deg(sim, ends):
    """Angle (deg) between the x-axis and the film's chord: from the mean of its x = 0
    edge nodes to the mean of its x = L edge nodes (0 for a film along the x-axis)."""
    import numpy as np

    X = sim.positions
    chord = X[ends[1]].mean(axis=0) - X[ends[0]].mean(axis=0)
    return float(np.degrees(np.arccos(np.clip(chord[0] / np.linalg.norm(chord), -1.0, 1.0))))


def _static_result(sim, history):
    """What the still stage left: the twist, its profile, the parts' moment angles."""
    import numpy as np

    if not history:
        return {}
    return {"static_theta_max_rad": float(sim.theta_max()),
            "static_twist_theta_rad": np.asarray(sim.twist_profile()[1], float).tolist(),
            "static_magnetization_angles_rad": [
                sim.magnetization_angle(k) for k in range(len(sim.params.magnetic_intervals))],
            "static_history": history}


def _simulate(sim, protocol):
    """Run ``protocol`` on ``sim``; the ``result`` of the point's record."""
    import numpy as np

    p = sim.params
    period = nominal_period(p)
    tags = sim.mesh.node_tags
    ends = (np.flatnonzero(tags["end_x_min"]), np.flatnonzero(tags["end_x_max"]))
    history, static, tilts = [], {}, []

    def on_step(s, stage):
        if stage is Stage.TWIST:
            history.append([s.time / period, s.theta_max()])

    def on_stage(stage):
        if stage is Stage.ROTATE:
            static.update(_static_result(sim, history))

    run = run_protocol(sim, protocol, on_stage=on_stage, on_step=on_step,
                       on_period=lambda s: tilts.append(_axis_tilt_deg(s, ends)))
    out, changes = run.last, run.shape_changes
    scale = p.speed_scale
    speeds = np.asarray(run.period_speeds, float)
    x, theta = sim.twist_profile()
    last = out.theta_max[-p.steps_per_period:]
    U = out.swimming_speed
    return {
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
        "periodic": run.periodic,
        "last_period_change": (float(abs(speeds[-1] - speeds[-2]) / abs(speeds[-1]))
                               if speeds.size > 1 and speeds[-1] != 0 else None),
        "period_shape_changes": changes,
        "period_axis_tilt_deg": tilts,
        "axis_tilt_deg": tilts[-1] if tilts else _axis_tilt_deg(sim, ends),
        **static,
    }


def run_point(payload):
    """Run one sweep point; never raises for a failed run (the error is recorded).

    Parameters
    ----------
    payload : dict
        ``SweepPoint.payload()``: ``key``, ``parameters`` (dict of
        :class:`SwimmerParameters` fields), ``protocol`` (the keys of
        :class:`swimmer_fmu.protocol.Protocol`), ``version``.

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
        ``periodic_tol``; with it, whether the run met
        :func:`swimmer_fmu.protocol.is_periodic`. With a still stage:
        ``static_theta_max_rad``, ``static_twist_theta_rad`` (the profile at its
        end), ``static_magnetization_angles_rad`` (angle in the y-z plane of each
        magnetic part's net moment, as ``Swimmer.magnetization_angle``) and
        ``static_history`` ([t / period, theta_max] after each of its steps).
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
            from ..solver import Swimmer

            sim = Swimmer(SwimmerParameters.from_dict(payload["parameters"]))
            record["result"] = _simulate(sim, Protocol(**payload["protocol"]))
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

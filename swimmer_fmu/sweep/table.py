"""The table of a sweep, ``DIR/results.csv``: one row per point, in sweep order.

Columns: the point's index, key and status, the keys the points vary, the main
parameters and protocol, then the results (speed, twist, periods run, whether the
run became periodic, axis tilt, wall time, error). Floats are written with
``repr`` so that the table holds the records' values exactly.
"""

from __future__ import annotations

import csv
import io
import math
import os

from .._files import atomic_write_text

__all__ = ["results_table", "write_results_csv"]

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
    atomic_write_text(path, buf.getvalue())
    return path

"""Resumable parallel parameter sweeps: many independent swimmer runs, one JSON each.

A sweep is a list of points, each a full :class:`~swimmer_fmu.params.SwimmerParameters`
plus a run protocol (:mod:`swimmer_fmu.protocol`), described by a JSON-like spec
(:mod:`.spec`, :func:`load_spec`). :func:`run_sweep` (:mod:`.store`) runs the points
that are not finished yet, on worker processes of this machine (one BLAS thread
each) or on a Dask cluster (:mod:`.backends`), each through :func:`run_point`
(:mod:`.run`), and writes each record atomically to ``DIR/point-<key>.json`` as it
arrives, then the table ``DIR/results.csv`` (:mod:`.table`). Running it again
resumes it. ``python -m swimmer_fmu sweep`` is its command line (:mod:`.cli`).

Nothing here prints; the command line draws the progress from the ``progress``
callback (:class:`SweepProgress`).

    from swimmer_fmu.sweep import load_spec, run_sweep
    summary = run_sweep(load_spec("spec.json"), "results", workers=2)
"""

from .._progress import SweepProgress
from ..protocol import DEFAULT_MAX_CYCLES
from .cli import add_subparser
from .run import RECORD_FORMAT, run_point
from .spec import (DIMENSIONLESS_KEYS, PARAMETER_KEYS, PROTOCOL_KEYS, SPEC_SECTIONS,
                   SpecError, Sweep, SweepPoint, load_spec, point_key)
from .store import SweepStatus, SweepSummary, read_results, run_sweep
from .table import results_table, write_results_csv

__all__ = ["SpecError", "SweepPoint", "Sweep", "SweepStatus", "SweepSummary",
           "load_spec", "run_point", "run_sweep", "read_results", "add_subparser",
           "point_key", "results_table", "write_results_csv", "SweepProgress",
           "RECORD_FORMAT", "DEFAULT_MAX_CYCLES", "PARAMETER_KEYS", "DIMENSIONLESS_KEYS",
           "PROTOCOL_KEYS", "SPEC_SECTIONS"]

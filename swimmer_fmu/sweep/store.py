"""The results directory of a sweep: one record per point, resumed where it stopped.

:func:`run_sweep` runs the points that are not finished yet on a backend
(:mod:`~swimmer_fmu.sweep.backends`) and writes each record atomically to
``DIR/point-<key>.json`` as it arrives, then the table ``DIR/results.csv``. The key
hashes the resolved parameters, the protocol and the package version, so an
interrupted sweep is resumed by running it again, and a changed point is never
mistaken for a finished one. A point whose run fails is recorded with its error
(and not retried unless asked); the other points go on.

Nothing here prints: the caller draws the progress from the ``progress`` callback
(:class:`swimmer_fmu._progress.SweepProgress` on the command lines).
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, field as dc_field

from .. import __version__
from .._files import atomic_write_text
from .backends import make_backend
from .run import RECORD_FORMAT
from .spec import Sweep, load_spec
from .table import write_results_csv

__all__ = ["SweepStatus", "SweepSummary", "run_sweep", "drive", "read_results"]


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
    atomic_write_text(os.path.join(directory, f"{name}.spec.json"),
                      json.dumps(sweep.spec, indent=2) + "\n")
    summary, todo = _scan(sweep, directory, retry_failed, name)
    status = SweepStatus(total=len(sweep), skipped=len(summary.skipped),
                         failed=len(summary.failed))
    report = _reporter(status, len(todo), progress)
    report()
    if todo:
        backend = make_backend(scheduler, workers, len(todo))
        try:
            drive(backend, todo, summary, status, report)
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


def _scan(sweep, directory, retry_failed, name):
    """The summary of what ``directory`` holds already, and the points still to run."""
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
    return summary, todo


def _reporter(status, n_todo, progress, clock=time.perf_counter):
    """``report(last=None)``: bring ``status`` up to date, pass it to ``progress``."""
    t0 = clock()

    def report(last=None):
        status.elapsed = clock() - t0
        left = n_todo - status.done
        if status.done and left:
            status.eta = status.elapsed / status.done * left
        elif not left:
            status.eta = 0.0
        status.last = last
        if progress is not None:
            progress(status)

    return report


def drive(backend, todo, summary, status, report):
    """Keep ``backend`` busy with the points ``todo``; write each record as it arrives.

    The engine of :func:`run_sweep`, open to any object with the backend interface
    (:mod:`~swimmer_fmu.sweep.backends`): records go into ``summary`` and its
    directory, counts into ``status``, and ``report(record)`` is called after each.
    A point whose worker dies is run again once, and recorded as failed
    (``WorkerDied``) the second time; the points that finished meanwhile are kept.
    """
    position = {pt.key: i for i, pt in enumerate(summary.sweep.points)}
    queue = list(todo)
    queue.reverse()                      # pop() from the end = sweep order
    inflight = {}                        # future -> point
    crashes = {}                         # key -> worker crashes while in flight

    def finish(pt, record):
        rec = _annotate(record, pt)
        atomic_write_text(os.path.join(summary.directory, pt.filename),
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


def read_results(sweep, directory):
    """Records of ``sweep``'s points found finished in ``directory`` (None where not)."""
    if not isinstance(sweep, Sweep):
        sweep = load_spec(sweep)
    return [_load_record(os.path.join(os.fspath(directory), pt.filename), pt)
            for pt in sweep.points]

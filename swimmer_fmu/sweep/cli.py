"""``python -m swimmer_fmu sweep``: its subparser and its command.

The subparser is registered on the package's command line by
:func:`swimmer_fmu.cli.build_parser`; the command checks the options, runs
:func:`~swimmer_fmu.sweep.store.run_sweep` with a progress bar on stderr and
prints a summary of the points.
"""

from __future__ import annotations

import json
import os
import sys

from .._files import output_dir_problem
from .._progress import SweepProgress, progress_wanted
from ..cli.interrupt import stop_on_signals
from ..cli.options import add_progress_options
from .spec import SpecError, load_spec
from .store import run_sweep

__all__ = ["add_subparser"]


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
               "spec or option, 130 interrupted by Ctrl-C (SIGINT), 143 stopped by SIGTERM\n"
               "(on either signal the workers are ended, the finished points kept and "
               "results.csv written).\n"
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
    add_progress_options(p)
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
    problem = output_dir_problem(args.out)
    if problem:
        parser.error(f"argument --out: {problem}")
    # SIGINT and SIGTERM stop the sweep alike: run_sweep ends the workers, keeps the
    # finished points and writes results.csv; the signal only sets the exit code
    with stop_on_signals() as stop:
        try:
            summary = run_sweep(sweep, args.out, workers=args.workers,
                                scheduler=args.scheduler, retry_failed=args.retry_failed,
                                progress=SweepProgress(enabled=progress_wanted(
                                    args.quiet, args.progress)))
        except RuntimeError as exc:      # Dask missing or unreachable
            parser.error(f"argument --scheduler: {exc}")
        _print_summary(args, sweep, summary, parser.prog, stop.name)
    return stop.exit_code if summary.interrupted else summary.exit_code


def _print_summary(args, sweep, summary, prog, signal_name):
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
        done = sum(r is not None for r in summary.records)
        print(f"{prog}: interrupted by {signal_name}: {done} of {len(sweep)} points finished "
              f"and kept in {args.out}; run the same command again to finish the rest",
              file=sys.stderr)

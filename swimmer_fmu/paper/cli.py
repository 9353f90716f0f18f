"""``python -m swimmer_fmu.paper``: the command line (the one place that prints)."""

from __future__ import annotations

import argparse
import json
import sys

from .. import sweep as _sweep
from .._progress import progress_wanted
from ..cli.interrupt import stop_on_signals
from ..cli.options import add_progress_options
from ..cli.parser import Parser
from .data import make_figure
from .figures import FIGURES

_PROG = "python -m swimmer_fmu.paper"

_DESCRIPTION = (
    "Reproduce a figure of the paper (Proc. R. Soc. A 2014): run its sweep\n"
    "(resumable: finished runs under DIR/runs are reused) and write\n"
    "DIR/fig<FIGURE>.png and DIR/fig<FIGURE>.csv (with --quick: fig<FIGURE>_quick.*).\n"
    "See docs/paper.md.")

_EPILOG = (
    "figures:\n"
    "  3a    unidirectional U against omega at several B\n"
    "  3b    unidirectional U* against M*\n"
    "  4a    unidirectional theta_max against Mn\n"
    "  4b    unidirectional theta_max and U* against Fn at M* = 1; U* against L0/L\n"
    "  6a    bidirectional U* against M* and against L0/L\n"
    "  6b    bidirectional U against Fn, twist profiles\n"
    "  7     both designs against Fn and against the twist\n"
    "  10    RFT U(n) / U(1) for a power-law twist\n"
    "  mesh  quick against full settings on 3b and 6a (and two 40x8 runs)\n"
    "  onset bidirectional static twist against Mn on three meshes, with\n"
    "        closed-form strip torsion (why 6a saturates where it does)\n"
    "exit codes: 0 ok, 1 some points failed (drawn without them), 2 usage error,\n"
    "130 interrupted by Ctrl-C (SIGINT), 143 stopped by SIGTERM (the finished runs are\n"
    "kept under DIR/runs with their table DIR/runs/fig<FIGURE>.csv: run again to resume).")


def build_parser():
    """The argument parser of :func:`main` (its ``--help`` is the command's manual)."""
    ap = Parser(prog=_PROG, description=_DESCRIPTION, epilog=_EPILOG,
                formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("figure", choices=list(FIGURES) + ["all"],
                    help="figure to make, or all of them (no default)")
    ap.add_argument("--quick", action="store_true",
                    help="cosine 10x2 mesh, 16 steps per period, fewer points: minutes "
                         "per figure (default: full, cosine 20x4 at 6 steps per period, the "
                         "package defaults, unidirectional runs at 16)")
    ap.add_argument("--out", default="paper", metavar="DIR",
                    help="output directory (path, default paper)")
    ap.add_argument("--workers", type=int, metavar="N",
                    help="local worker processes (>= 1; default: the CPUs available)")
    ap.add_argument("--scheduler", metavar="ADDRESS",
                    help="Dask scheduler address to run the points on (default: local)")
    add_progress_options(ap)
    return ap


def main(argv=None):
    """``python -m swimmer_fmu.paper``; returns the exit code (0 ok, 1 failed points, 2 usage,
    130 interrupted by SIGINT, 143 by SIGTERM)."""
    ap = build_parser()
    try:
        args = ap.parse_args(argv)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else 2
    if args.workers is not None and args.workers < 1:
        ap.print_usage(sys.stderr)
        print(f"{ap.prog}: error: argument --workers: must be >= 1, got {args.workers}",
              file=sys.stderr)
        return 2
    names = list(FIGURES) if args.figure == "all" else [args.figure]
    with stop_on_signals() as stop:
        return _make(ap, args, names, stop)


def _make(ap, args, names, stop):
    """Make the figures ``names``; the exit code (``stop`` tells which signal stopped it)."""
    status = 0
    for name in names:
        try:
            data, png, csv_path = make_figure(
                name, args.quick, args.out, workers=args.workers, scheduler=args.scheduler,
                progress=_sweep.SweepProgress(enabled=progress_wanted(args.quiet,
                                                                      args.progress)))
        except (ValueError, RuntimeError) as exc:
            print(f"{ap.prog}: error: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print(f"{ap.prog}: interrupted by {stop.name} in fig. {name}: the finished runs "
                  f"are kept in {args.out}/runs; run the same command again to resume",
                  file=sys.stderr)
            return stop.exit_code
        print(f"fig. {name}: {png}, {csv_path}"
              + (f"  ({len(data.failed)} point(s) failed, left out)" if data.failed else ""))
        for rec in data.failed:
            print(f"  failed: {json.dumps(rec['definition'])}: {rec['error']['type']}: "
                  f"{rec['error']['message']}")
        if data.failed:
            status = 1
    return status

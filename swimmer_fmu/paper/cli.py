"""``python -m swimmer_fmu.paper``: the command line (the one place that prints)."""

from __future__ import annotations

import argparse
import json
import sys

from .. import sweep as _sweep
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
    "exit codes: 0 ok, 1 some points failed (drawn without them), 2 usage error, "
    "130 interrupted (run again to resume).")


def build_parser():
    """The argument parser of :func:`main` (its ``--help`` is the command's manual)."""
    ap = argparse.ArgumentParser(prog=_PROG, description=_DESCRIPTION, epilog=_EPILOG,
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
    ap.add_argument("--quiet", action="store_true", help="no progress (default: progress)")
    return ap


def main(argv=None):
    """``python -m swimmer_fmu.paper``; returns the exit code (0 ok, 1 failed points, 2 usage,
    130 interrupted)."""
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
    status = 0
    for name in names:
        try:
            data, png, csv_path = make_figure(
                name, args.quick, args.out, workers=args.workers, scheduler=args.scheduler,
                progress=_sweep.SweepProgress(enabled=not args.quiet))
        except (ValueError, RuntimeError) as exc:
            print(f"{ap.prog}: error: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print(f"{ap.prog}: interrupted; run it again to resume", file=sys.stderr)
            return 130
        print(f"fig. {name}: {png}, {csv_path}"
              + (f"  ({len(data.failed)} point(s) failed, left out)" if data.failed else ""))
        for rec in data.failed:
            print(f"  failed: {json.dumps(rec['definition'])}: {rec['error']['type']}: "
                  f"{rec['error']['message']}")
        if data.failed:
            status = 1
    return status

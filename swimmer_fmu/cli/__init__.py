"""The command line: ``python -m swimmer_fmu {simulate,resistance,info,sweep} ...``.

Subcommands
-----------
``simulate`` (:mod:`.simulate`)
    Build :class:`~swimmer_fmu.params.SwimmerParameters` (from physical values or
    from the dimensionless groups Fn and Mn), optionally twist the film in a
    static field, rotate the field for some periods (the run protocol of
    :mod:`swimmer_fmu.protocol`), write the time series to a CSV file (and a
    summary figure), print a summary. A solver failure keeps what was computed:
    the partial time series is written and the exit code is 1.
``resistance`` (:mod:`.resistance`)
    The 6 x 6 rigid-body resistance matrix of the flat film about its centroid
    (Stokes single layer), as a labelled table with units, the drags on their
    own and normalized; ``--refine K`` adds a mesh-convergence table (observed
    order, Richardson estimate, error of the requested mesh).
``info`` (:mod:`.info`)
    The parameter summary and the dimensionless groups, without running.
``sweep`` (:mod:`swimmer_fmu.sweep.cli`)
    A resumable parallel parameter sweep, one JSON per point.

Exit codes: 0 success, 1 solver failure (partial results written), 2 usage
error (bad option or value; the message names it, and a mistyped option the
closest one), 130 interrupted by Ctrl-C (SIGINT), 143 stopped by SIGTERM (partial
results written; :mod:`.interrupt`). Progress goes to stderr, on a terminal only
unless ``--progress`` asks for it.

Only the public API is called (``SwimmerParameters``, ``Swimmer``, ``Recorder``,
``film_mesh``, ``resistance_matrix``); no physics lives here. The heavy modules
(the solver, matplotlib) are imported when a subcommand needs them, so ``--help``
and ``info`` stay fast.
"""

from __future__ import annotations

from .._progress import StepProgress as Progress
from .parser import build_parser

__all__ = ["main", "build_parser", "Progress"]


def main(argv=None):
    """Run the command line with ``argv`` (default ``sys.argv[1:]``); return the exit code.

    Never raises ``SystemExit``: ``--help`` and ``--version`` return 0, usage
    errors (reported on stderr by argparse) return 2, a solver failure 1, SIGINT
    130, SIGTERM 143. ``python -m swimmer_fmu`` passes the code to ``sys.exit``.
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return int(args.handler(args, parser.subcommands[args.command]))
    except SystemExit as exc:  # argparse: --help, --version, usage errors
        code = exc.code
        return code if isinstance(code, int) else (0 if code is None else 2)

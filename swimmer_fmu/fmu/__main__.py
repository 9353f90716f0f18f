"""Command line of the FMU builder.

    python -m swimmer_fmu.fmu build [--out PATH] [--variables]

``build_fmu.py`` at the top of a checkout runs :func:`build_command` with its own
default destination, so both commands take the same options and print the same lines.
"""

from __future__ import annotations

import argparse
import sys
import time
import zipfile
from pathlib import Path

__all__ = ["main", "build_command", "add_build_arguments", "run_build"]

DESCRIPTION = ("Build ChiralSwimmer.fmu (FMI 2.0 co-simulation) from the swimmer_fmu "
               "package: bundle the solver, build with pythonfmu, complete and validate "
               "modelDescription.xml. Refuses (exit 1, problems listed, nothing written) if "
               "the FMU would not validate.")


def add_build_arguments(parser, default_out, default_text):
    """The builder's options on ``parser``; ``default_text`` describes ``default_out``."""
    parser.add_argument("--out", default=str(default_out), metavar="PATH",
                        help=f"where to write the FMU (path ending in .fmu; default "
                             f"{default_text})")
    parser.add_argument("--variables", nargs="?", const="all", choices=("all", "io"),
                        help="print the FMU's variables as a Markdown table and exit (builds "
                             "nothing): all of them (the default), or io for the inputs and "
                             "outputs only")


def run_build(args, parser, name="swimmer_fmu.fmu", stdout=None, stderr=None):
    """Act on parsed options: print the variables, or build and describe the FMU.

    Returns the exit status: 0 built (or variables printed), 1 refused because the FMU
    would not validate; a bad ``--out`` exits with status 2 through ``parser``.
    """
    from .build import build
    from .description import variables_markdown

    stdout = stdout or sys.stdout
    stderr = stderr or sys.stderr
    if args.variables:
        stdout.write(variables_markdown(parameters=args.variables == "all"))
        return 0
    if not args.out.endswith(".fmu"):
        parser.error(f"argument --out: the FMU file name must end in .fmu, got {args.out!r}")
    t0 = time.perf_counter()
    path, problems = build(args.out)
    if problems:
        print(f"{name}: refused, the FMU would not validate ({len(problems)} problems):",
              file=stderr)
        for p in problems:
            print(f"  - {p}", file=stderr)
        return 1
    _describe(path, time.perf_counter() - t0, stdout)
    return 0


def _describe(path, seconds, stream):
    """Print what was built: size, model, platforms, variable counts, experiment."""
    from fmpy import read_model_description

    md = read_model_description(str(path))
    kinds = {}
    for v in md.modelVariables:
        kinds[v.causality] = kinds.get(v.causality, 0) + 1
    with zipfile.ZipFile(path) as z:
        platforms = sorted({n.split("/")[1] for n in z.namelist()
                            if n.startswith("binaries/") and n.count("/") >= 2})
    p = print
    p(f"built {path} ({path.stat().st_size / 1024:.0f} KiB) in {seconds:.1f} s", file=stream)
    p(f"  model {md.modelName} {md.version or ''}, FMI {md.fmiVersion} co-simulation, "
      f"binaries for {', '.join(platforms)}", file=stream)
    p(f"  variables: {kinds.get('input', 0)} inputs, {kinds.get('output', 0)} outputs, "
      f"{kinds.get('parameter', 0)} parameters; validated with fmpy (no problems)",
      file=stream)
    de = md.defaultExperiment
    p(f"  default experiment: {de.startTime} to {de.stopTime} s, step {de.stepSize} s",
      file=stream)


def build_command(argv, prog, default_out, default_text):
    """The builder as one command (``build_fmu.py``): the options of ``build`` under
    ``prog``, writing to ``default_out`` unless told otherwise; returns the exit status."""
    parser = argparse.ArgumentParser(prog=prog, description=DESCRIPTION)
    add_build_arguments(parser, default_out, default_text)
    return run_build(parser.parse_args(argv), parser, name=Path(prog.split()[-1]).stem)


def main(argv=None):
    """``python -m swimmer_fmu.fmu COMMAND``; returns the exit status."""
    parser = argparse.ArgumentParser(
        prog="python -m swimmer_fmu.fmu",
        description="The ChiralSwimmer FMU builder. " + DESCRIPTION,
        epilog="Run 'python -m swimmer_fmu.fmu build --help' for the options.")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    build = commands.add_parser("build", help="build and validate the FMU",
                                description=DESCRIPTION)
    add_build_arguments(build, Path("dist") / "ChiralSwimmer.fmu",
                        "dist/ChiralSwimmer.fmu in the current directory")
    args = parser.parse_args(argv)
    return run_build(args, build)


if __name__ == "__main__":
    sys.exit(main())

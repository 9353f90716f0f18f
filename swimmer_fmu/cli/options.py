"""The options shared by ``simulate`` and ``info``: the parameter table as options.

Every option that defines :class:`~swimmer_fmu.params.SwimmerParameters` is made
from the one variable table (``params.VARIABLES``): its name, unit, range and
default, so the help, the validation and the FMU's variables cannot disagree.
"""

from __future__ import annotations

import argparse

from ..params import VARIABLE, VARIABLES, SwimmerParameters

__all__ = ["HelpFormatter", "add_parameter_options", "add_progress_options", "build_params",
           "parameter_error", "fmt_default", "DEFAULTS"]

DEFAULTS = {v.name: v.default for v in VARIABLES}


def _unit_text(var):
    """Unit as shown in help: "-" for dimensionless numbers, the count's noun for counts."""
    if var.unit == "1":
        return {"nx": "cells", "ny": "cells", "steps_per_period": "steps",
                "max_newton_iterations": "iterations", "max_step_cuts": "halvings"}.get(
                    var.name, "count")
    return var.unit or "-"


# options generated from the parameter table (params.VARIABLES): the physical
# values, then the numerical settings; design and mesh_grading have choices
_PHYSICAL = [v for v in VARIABLES if v.group == "physical"]
_NUMERICAL = [v for v in VARIABLES if v.group == "numerical" and v.kind is not str]
_OPTION_OF = {v.name: v.cli_option for v in VARIABLES}
_OPTION_OF.update(fluid_number="--fluid-number", magnetic_number="--magnetic-number")


def fmt_default(value):
    """A default as the help shows it: floats to 6 significant digits."""
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions as written (their line breaks kept), options in a wide column."""

    def __init__(self, prog):
        super().__init__(prog, max_help_position=34, width=100)


def add_parameter_options(p):
    """Options that define SwimmerParameters (shared by simulate and info)."""
    g = p.add_argument_group("design", "Magnetic layout.")
    v = VARIABLE["design"]
    g.add_argument(v.cli_option, choices=v.choices, default=v.default,
                   help=f"{v.description} (default {v.default})")
    g = p.add_argument_group(
        "dimensionless input",
        "Give both --fluid-number and --magnetic-number to set the groups directly: the\n"
        "frequency and the magnetization are then solved for (so --frequency and\n"
        "--magnetization are not allowed); geometry, material, viscosity and field keep\n"
        "their defaults or the physical values given.")
    g.add_argument("--fluid-number", type=float, metavar="FN",
                   help="fluid number Fn = 12 mu omega W L^2 / (G h^3) (-, >= 0; default: "
                        "from the physical values, "
                        f"{SwimmerParameters().fluid_number:.6g} for the defaults)")
    g.add_argument("--magnetic-number", type=float, metavar="MN",
                   help="magnetic number Mn = 12 M B W L0 / (G h^2) (-, >= 0; default: from "
                        f"the physical values, {SwimmerParameters().magnetic_number:.6g} for "
                        "the defaults)")
    g = p.add_argument_group("physical input", "SI units.")
    for v in _PHYSICAL:
        g.add_argument(v.cli_option, type=float, metavar="VALUE", dest=v.name,
                       help=f"{v.description} ({_unit_text(v)}, {v.range_text}; default "
                            f"{fmt_default(v.default)})")
    g = p.add_argument_group("numerical settings")
    for v in _NUMERICAL:
        g.add_argument(v.cli_option, type=v.kind, metavar="N" if v.kind is int else "VALUE",
                       dest=v.name,
                       help=f"{v.description} ({_unit_text(v)}, {v.range_text}; default "
                            f"{fmt_default(v.default)})")
    for v in VARIABLES:
        if v.group == "numerical" and v.kind is str:
            g.add_argument(v.cli_option, choices=v.choices, dest=v.name,
                           help=f"{v.description} (default {v.default})")


def add_progress_options(g):
    """``--quiet`` and ``--progress`` (one or the other) on the parser or group ``g``.

    Progress goes to stderr, on a terminal by default only: a log or a pipe gets
    the command's output alone unless ``--progress`` asks for the lines too
    (:func:`swimmer_fmu._progress.progress_wanted`).
    """
    x = g.add_mutually_exclusive_group()
    x.add_argument("--quiet", action="store_true",
                   help="no progress on stderr (default: progress only when stderr is a "
                        "terminal)")
    x.add_argument("--progress", action="store_true",
                   help="progress on stderr even when it is not a terminal, as whole lines "
                        "(for a log file; default: only on a terminal)")


def parameter_error(parser, exc):
    """Report a ValueError/TypeError of SwimmerParameters as an argparse error."""
    msg = str(exc)
    field = msg.split(" ", 1)[0]
    opt = _OPTION_OF.get(field)
    parser.error(f"argument {opt}: {msg}" if opt else f"invalid parameters: {msg}")


def build_params(args, parser):
    """SwimmerParameters from the parsed options (parser.error on a bad combination)."""
    given = {v.name: getattr(args, v.name) for v in _PHYSICAL + _NUMERICAL
             if getattr(args, v.name) is not None}
    for v in VARIABLES:
        if v.group == "numerical" and v.kind is str and getattr(args, v.name) is not None:
            given[v.name] = getattr(args, v.name)
    fn, mn = args.fluid_number, args.magnetic_number
    try:
        if fn is None and mn is None:
            return SwimmerParameters(design=args.design, **given)
        clash = [_OPTION_OF[f] + " " + fmt_default(given[f])
                 for f in ("frequency", "magnetization") if f in given]
        dimless = " ".join(f"{o} {fmt_default(v)}" for o, v in
                           (("--fluid-number", fn), ("--magnetic-number", mn)) if v is not None)
        if clash:
            parser.error(f"{dimless} fixes the frequency and the magnetization: do not also "
                         f"pass {' and '.join(clash)} (give either the dimensionless groups "
                         "or the physical values)")
        if fn is None or mn is None:
            missing = "--fluid-number" if fn is None else "--magnetic-number"
            parser.error(f"dimensionless input needs both --fluid-number and "
                         f"--magnetic-number: got {dimless} but no {missing}")
        fraction = given.pop("magnetic_fraction", DEFAULTS["magnetic_fraction"])
        return SwimmerParameters.from_dimensionless(fn, mn, fraction, design=args.design,
                                                    **given)
    except (ValueError, TypeError) as exc:
        parameter_error(parser, exc)

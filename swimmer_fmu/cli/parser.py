"""The parser of ``python -m swimmer_fmu``: one subparser per command module."""

from __future__ import annotations

import argparse
import re

from .. import __version__
from . import info, resistance, simulate
from .options import HelpFormatter

__all__ = ["build_parser"]


class _Parser(argparse.ArgumentParser):
    """ArgumentParser that also takes negative numbers in exponent form as values
    (``--phi0 -1e-3``); plain argparse reads those as unknown options."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(
            r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|nan)$", re.IGNORECASE)


def build_parser():
    """The argparse parser of ``python -m swimmer_fmu`` (subparsers in ``parser.subcommands``).

    Each command's handler is its parser's ``handler`` default, called as
    ``handler(args, subparser)`` and returning the exit code.
    """
    parser = _Parser(
        prog="python -m swimmer_fmu", formatter_class=HelpFormatter,
        description="Chirality-induced swimming of a partially magnetic flexible film "
                    "in Stokes flow.",
        epilog="Run 'python -m swimmer_fmu COMMAND --help' for the options of a command.\n"
               "Exit codes: 0 ok, 1 solver failure (partial results written), "
               "2 usage error, 130 interrupted.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    from ..sweep import add_subparser as add_sweep   # the sweep engine owns its command

    parser.subcommands = {name: module.add_subparser(sub) for name, module in
                          (("simulate", simulate), ("resistance", resistance), ("info", info))}
    parser.subcommands["sweep"] = add_sweep(sub)
    return parser

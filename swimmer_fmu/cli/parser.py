"""The parser of ``python -m swimmer_fmu``: one subparser per command module."""

from __future__ import annotations

import argparse
import difflib
import re
import sys

from .. import __version__
from . import info, resistance, simulate
from .options import HelpFormatter

__all__ = ["Parser", "build_parser"]


def _closest(word, candidates):
    """The candidate ``word`` most likely meant, or None.

    The shortest candidate that ``word`` begins (an abbreviation, which is refused),
    else the closest by difflib's ratio (>= 0.6) with the leading dashes left out:
    counted in, they would make ``--xyz`` "close" to ``--ny``.
    """
    candidates = list(candidates)
    prefixed = sorted((c for c in candidates if c.startswith(word) and c != word), key=len)
    if prefixed:
        return prefixed[0]
    bare = {c.lstrip("-"): c for c in candidates}
    close = difflib.get_close_matches(word.lstrip("-"), list(bare), n=1)
    return bare[close[0]] if close else None


class Parser(argparse.ArgumentParser):
    """The ArgumentParser of the command lines (its subparsers are made of it too).

    - Prefixes of options are not taken for the option (``allow_abbrev`` off):
      ``--cycle`` is refused rather than read as ``--cycles``, so that a typo never
      becomes a silent other setting, and adding an option never changes what an
      old command means.
    - An unknown option is reported with the usage of the command it was given to,
      and the closest option of that command (``did you mean --cycles?``); a
      mistyped command or choice gets the closest one too.
    - Negative numbers in exponent form are values (``--phi0 -1e-3``); plain
      argparse reads those as unknown options.
    """

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(
            r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|nan)$", re.IGNORECASE)
        self.subcommands = {}

    def _check_value(self, action, value):
        if action.choices is not None and value not in action.choices:
            choices = ", ".join(map(repr, action.choices))
            close = _closest(value, map(str, action.choices)) if isinstance(value, str) else None
            hint = f"; did you mean {close!r}?" if close else ""
            raise argparse.ArgumentError(
                action, f"invalid choice: {value!r}{hint} (choose from {choices})")

    def parse_args(self, args=None, namespace=None):
        self._argv = list(sys.argv[1:] if args is None else args)
        args, extras = self.parse_known_args(args, namespace)
        if extras:
            command = self.subcommands.get(getattr(args, "command", None), self)
            command.unrecognized(extras)
        return args

    def error(self, message):
        # an unknown option before any command (``--verson``) would otherwise be
        # reported as a missing command
        if self.subcommands and message.startswith("the following arguments are required"):
            unknown = [a for a in getattr(self, "_argv", ())
                       if a.startswith("-") and a.split("=", 1)[0] not in
                       self._option_string_actions]
            if unknown:
                self.unrecognized(unknown)
        super().error(message)

    def unrecognized(self, extras):
        """Report ``extras`` (arguments nobody took) as this parser's usage error."""
        hints = []
        for word in extras:
            if word.startswith("-") and not self._negative_number_matcher.match(word):
                name = word.split("=", 1)[0]
                close = _closest(name, self._option_string_actions)
                if close:
                    hints.append((name, close))
        if len(hints) == 1:
            hint = f"; did you mean {hints[0][1]}?"
        else:
            hint = "".join(f"; {name}: did you mean {close}?" for name, close in hints)
        self.error("unrecognized arguments: " + " ".join(extras) + hint)


def build_parser():
    """The argparse parser of ``python -m swimmer_fmu`` (subparsers in ``parser.subcommands``).

    Each command's handler is its parser's ``handler`` default, called as
    ``handler(args, subparser)`` and returning the exit code.
    """
    parser = Parser(
        prog="python -m swimmer_fmu", formatter_class=HelpFormatter,
        description="Chirality-induced swimming of a partially magnetic flexible film "
                    "in Stokes flow.",
        epilog="Run 'python -m swimmer_fmu COMMAND --help' for the options of a command.\n"
               "Exit codes: 0 ok, 1 solver failure (partial results written), "
               "2 usage error, 130 interrupted by Ctrl-C (SIGINT), 143 stopped by SIGTERM "
               "(partial results written).")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    from ..sweep import add_subparser as add_sweep   # the sweep engine owns its command

    parser.subcommands = {name: module.add_subparser(sub) for name, module in
                          (("simulate", simulate), ("resistance", resistance), ("info", info))}
    parser.subcommands["sweep"] = add_sweep(sub)
    return parser

#!/usr/bin/env python
"""Build the ChiralSwimmer FMU from this checkout.

    python build_fmu.py [--out dist/ChiralSwimmer.fmu] [--variables]

The same command as ``python -m swimmer_fmu.fmu build`` (the builder lives in
:mod:`swimmer_fmu.fmu`, so that an installed package can build its FMU too), with the
default destination beside this file: ``dist/ChiralSwimmer.fmu`` is where
``python -m controllers.demo`` looks for the FMU in a checkout.
"""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
DEFAULT_OUT = HERE / "dist" / "ChiralSwimmer.fmu"


def main(argv=None):
    # build this checkout's package, not another copy installed in the environment
    sys.path.insert(0, str(HERE))
    from swimmer_fmu.fmu.__main__ import build_command

    return build_command(argv, prog="python build_fmu.py", default_out=DEFAULT_OUT,
                         default_text="dist/ChiralSwimmer.fmu beside build_fmu.py")


if __name__ == "__main__":
    sys.exit(main())

"""``python -m swimmer_fmu``: the command line (see :mod:`swimmer_fmu.cli`)."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())

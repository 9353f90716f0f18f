"""``python -m swimmer_fmu.paper``: see :func:`swimmer_fmu.paper.cli.main`."""

import sys

from .cli import main

sys.exit(main())

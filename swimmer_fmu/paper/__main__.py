"""``python -m swimmer_fmu.paper``."""

import sys

from .figures import main

sys.exit(main())

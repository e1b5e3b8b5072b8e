"""``python -m leopol_addon``: the command-line interface (see :mod:`leopol_addon.cli`)."""

import sys

from .cli import main

sys.exit(main())

"""``python -m lab.runs.experiments``: the same command line as ``python -m lab experiments``."""

import sys

from .cli import main

sys.exit(main())

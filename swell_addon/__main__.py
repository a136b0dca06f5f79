"""``python -m swell_addon`` — the command line (DESIGN.md §5)."""

import sys

from .cli import main

sys.exit(main())

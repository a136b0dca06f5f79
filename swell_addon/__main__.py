"""``python -m swell_addon`` — the command line (see cli.py and the README's "Command line")."""

import sys

from .cli import main

sys.exit(main())

"""Run the Blender tests inside a real Blender:

    blender -b --factory-startup --python tests/run_blender.py -- tests/blender [pytest args]

Blender's Python needs pytest (``<blender python> -m pip install pytest``).
"""

import sys

import pytest

args = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else ["tests/blender"]
code = pytest.main(["--import-mode=importlib", "-p", "no:cacheprovider", *args])
sys.exit(int(code))

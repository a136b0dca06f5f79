"""Blender tests through the bpy wheel: the built zip is installed into a throw-away user folder.

Inside a real Blender (tests/run_blender.py) the extension is installed the same way unless it already is.
"""

import atexit
import glob
import os
import shutil
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
if "bpy" not in sys.modules:
    # a throw-away user folder (the extension and its wheels, ~300 MB), removed when the tests end
    _USER = tempfile.mkdtemp(prefix="swell_blender_user_")
    os.environ["BLENDER_USER_RESOURCES"] = _USER
else:
    _USER = None
for path in (ROOT, Path(__file__).resolve().parent, ROOT / "tests"):  # the core, blender_helpers, corpus_checks
    if str(path) not in sys.path:
        sys.path.insert(0, str(path))

import bpy  # noqa: E402

if _USER is not None:  # registered after bpy's own exit handler, so it runs first
    atexit.register(shutil.rmtree, _USER, ignore_errors=True)


def _install_extension():
    if hasattr(bpy.ops.swell, "load_sample") and "coastal_swell" in str(bpy.context.preferences.addons.keys()):
        return
    zips = sorted(glob.glob(str(ROOT / "dist" / "coastal_swell-*linux*.zip")))
    if not zips:
        pytest.exit("no extension zip in dist/: run `make extension` first", returncode=2)
    bpy.ops.extensions.package_install_files(filepath=zips[-1], repo="user_default", enable_on_install=True)
    assert "bl_ext.user_default.coastal_swell" in bpy.context.preferences.addons.keys()


_install_extension()


@pytest.fixture
def empty_scene():
    bpy.ops.wm.read_homefile(use_empty=True)
    return bpy.context.scene


@pytest.fixture
def sample_grid(empty_scene):
    """A small sample grid (fast): 144×176, 12 frames."""
    assert bpy.ops.swell.load_sample(rows=144, cols=176, frames=12, seed=0) == {"FINISHED"}
    return bpy.context.active_object

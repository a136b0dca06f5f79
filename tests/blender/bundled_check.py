"""Run in a fresh process: hide the test venv's own copies of the add-on's dependencies, install the Linux zip
into a throw-away user folder, and check that the operators work with the wheels the zip brought.

Prints one JSON line: where each dependency was imported from.
"""

import atexit
import importlib.abc
import importlib.machinery
import json
import os
import shutil
import site
import sys
import tempfile

HIDDEN = ("skimage", "scipy", "networkx", "PIL", "imageio", "tifffile", "lazy_loader", "OpenEXR", "Imath",
          "threadpoolctl")
VENV_SITE = [os.path.realpath(p) for p in site.getsitepackages()]


class HideVenvCopies(importlib.abc.MetaPathFinder):
    """Look the dependencies up everywhere but the venv, so only the extension's wheels can serve them."""

    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] not in HIDDEN:
            return None
        entries = [p for p in (path if path is not None else sys.path)
                   if not any(os.path.realpath(p).startswith(v) for v in VENV_SITE)]
        spec = importlib.machinery.PathFinder.find_spec(name, entries, target)
        if spec is None:
            raise ImportError(f"{name} is not bundled (the test venv's copy is hidden)")
        return spec


def main(zip_path):
    os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="swell_bundled_")
    sys.meta_path.insert(0, HideVenvCopies())
    import bpy

    atexit.register(shutil.rmtree, os.environ["BLENDER_USER_RESOURCES"], ignore_errors=True)  # after bpy's

    bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=True)
    bpy.ops.wm.read_homefile(use_empty=True)
    assert bpy.ops.swell.load_sample(rows=144, cols=176, frames=6) == {"FINISHED"}
    ob = bpy.context.active_object
    ob.swell.target_source = "FORMULA"
    assert bpy.ops.swell.synthesize() == {"FINISHED"}
    assert bpy.ops.swell.export_heights(directory=tempfile.mkdtemp(), format="EXR") == {"FINISHED"}
    where = {name: getattr(sys.modules.get(name), "__file__", None) for name in ("skimage", "scipy", "OpenEXR")}
    print(json.dumps({"user": os.environ["BLENDER_USER_RESOURCES"], "where": where,
                      "keys": len(ob.data.shape_keys.key_blocks)}))


if __name__ == "__main__":
    main(sys.argv[1])

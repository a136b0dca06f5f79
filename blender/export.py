"""What Export Heights writes from Blender: the heights the keys show, and the Mesh Cache switch."""

from pathlib import Path

import bpy
import numpy as np

from . import grid
from .grid_data import key_heights


def result_heights(ob) -> np.ndarray:
    """What the shape keys show: the synthesis with every slider preview, or the source before a synthesis."""
    return key_heights(ob)


def use_mesh_cache(ob, path: Path) -> None:
    mod = ob.modifiers.get("Swell Cache") or ob.modifiers.new("Swell Cache", "MESH_CACHE")
    mod.cache_format = "PC2"
    mod.filepath = bpy.path.relpath(str(path)) if bpy.data.filepath else str(path)
    mod.frame_start = float(ob.swell.frame_start)  # scene frame N plays sample N - frame_start
    key = ob.data.shape_keys
    for kb in key.key_blocks if key else ():
        if grid.is_ours(kb.name):
            kb.mute = True

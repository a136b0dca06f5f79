import struct
from pathlib import Path

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, StringProperty

from ..swell_addon import SwellInputError, ensure_writable_dir, save_exr_sequence, save_npz
from . import grid
from .common import NeedsGrid, active_grid, fail, key_heights


def result_heights(ob) -> np.ndarray:
    """What the shape keys show: the synthesis with every slider preview, or the source before a synthesis."""
    return key_heights(ob)


def write_pc2(path: Path, ob, heights: np.ndarray, fps: float) -> None:
    """A Blender/3ds Max ``.pc2`` point cache: header, then float32 xyz per vertex per frame."""
    s = ob.swell
    t, rows, cols = heights.shape
    xy = grid.grid_coords(rows, cols, s.cell_size).reshape(-1, 3)
    with open(path, "wb") as f:
        f.write(struct.pack("<12siiffi", b"POINTCACHE2\0", 1, rows * cols, float(s.frame_start), 1.0, t))
        for i in range(t):
            xy[:, 2] = heights[i].reshape(-1) * np.float32(s.height_scale)
            f.write(xy.astype("<f4").tobytes())


class SWELL_OT_export_heights(NeedsGrid, bpy.types.Operator):
    """Export the grid's result as an EXR sequence (float32, channel Y), an .npz, or a .pc2 point cache"""

    bl_idname = "swell.export_heights"
    bl_label = "Export Heights"
    bl_options = {"REGISTER"}

    directory: StringProperty(name="Folder", subtype="DIR_PATH", default="//swell_export/")
    format: EnumProperty(name="Format", items=(("EXR", "EXR Sequence", "One float32 EXR per frame, channel Y"),
                                                ("NPZ", "NumPy .npz", "All frames in one compressed file"),
                                                ("PC2", "Point Cache .pc2", "Vertex positions for a Mesh Cache "
                                                                            "modifier (long shots)")),
                         default="EXR")
    use_mesh_cache: BoolProperty(name="Switch Grid to Mesh Cache", default=False,
                                 description="PC2 only: add a Mesh Cache modifier reading the file and mute this "
                                             "add-on's shape keys")

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        ob = active_grid(context)
        folder = Path(bpy.path.abspath(self.directory or "//swell_export/"))
        try:
            heights = result_heights(ob)
            ensure_writable_dir(folder)
            name = bpy.path.clean_name(ob.name)
            if self.format == "EXR":
                out = save_exr_sequence(folder / name, heights, prefix="height_", start=ob.swell.frame_start)[0].parent
            elif self.format == "NPZ":
                out = save_npz(folder / f"{name}.npz", heights, cell_size=np.float32(ob.swell.cell_size))
            else:
                out = folder / f"{name}.pc2"
                write_pc2(out, ob, heights, context.scene.render.fps)
                if self.use_mesh_cache:
                    use_mesh_cache(ob, out)
        except (SwellInputError, OSError) as e:
            return fail(self, e)
        self.report({"INFO"}, f"Exported {heights.shape[0]} frames to {out}")
        return {"FINISHED"}


def use_mesh_cache(ob, path: Path) -> None:
    mod = ob.modifiers.get("Swell Cache") or ob.modifiers.new("Swell Cache", "MESH_CACHE")
    mod.cache_format = "PC2"
    mod.filepath = bpy.path.relpath(str(path)) if bpy.data.filepath else str(path)
    mod.frame_start = float(ob.swell.frame_start)  # scene frame N plays sample N - frame_start
    key = ob.data.shape_keys
    for kb in key.key_blocks if key else ():
        if grid.is_ours(kb.name):
            kb.mute = True

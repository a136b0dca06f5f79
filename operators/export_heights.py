from pathlib import Path

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, StringProperty

from ..blender.export import SCENE_FORMATS, export_scene_file, result_heights, use_mesh_cache
from ..blender.frame_data import scene_fps
from ..blender.grid_data import dry_land
from ..swell_addon import SwellInputError, ensure_writable_dir, save_exr_sequence, save_npz, save_pc2
from .common import NeedsGrid, active_grid, fail


class SWELL_OT_export_heights(NeedsGrid, bpy.types.Operator):
    """Export the grid's result: EXR sequence, .npz, .pc2 point cache, or USD / Alembic via Blender's exporters"""

    bl_idname = "swell.export_heights"
    bl_label = "Export Heights"
    bl_options = {"REGISTER"}

    directory: StringProperty(name="Folder", subtype="DIR_PATH", default="//swell_export/")
    format: EnumProperty(name="Format", items=(("EXR", "EXR Sequence", "One float32 EXR per frame, channel Y"),
                                                ("NPZ", "NumPy .npz", "All frames in one compressed file"),
                                                ("PC2", "Point Cache .pc2", "Vertex positions for a Mesh Cache "
                                                                            "modifier (long shots)"),
                                                ("USD", "USD (.usdc)", "The animated grid through Blender's USD "
                                                                       "exporter: points sampled every frame"),
                                                ("ABC", "Alembic (.abc)", "The animated grid through Blender's "
                                                                          "Alembic exporter: points every frame")),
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
            ensure_writable_dir(folder)
            name = bpy.path.clean_name(ob.name)
            if self.format in SCENE_FORMATS:  # Blender's exporters read the scene: no heights to gather
                out = export_scene_file(context, ob, folder / f"{name}{SCENE_FORMATS[self.format]}", self.format)
                self.report({"INFO"}, f"Exported {ob.swell.frames} frames to {out}")
                return {"FINISHED"}
            heights = result_heights(ob)
            if ob.swell.quarter_turns and self.format in ("EXR", "NPZ"):  # as the file the grid came from
                heights = as_in_file(heights, ob)
            if self.format == "EXR":
                out = save_exr_sequence(folder / name, heights, prefix="height_", start=ob.swell.frame_start)[0].parent
            elif self.format == "NPZ":
                land = dry_land(ob)  # a coastal run's dry cells go out with it, so a re-import keeps the beach
                extra = {} if land is None else {"land": as_in_file(land, ob)}
                out = save_npz(folder / f"{name}.npz", heights, cell_size=np.float32(ob.swell.cell_size),
                               fps=np.float32(scene_fps(context.scene)), **extra)
            else:
                out = folder / f"{name}.pc2"
                s = ob.swell
                save_pc2(out, heights, cell_size=s.cell_size, frame_start=s.frame_start, height_scale=s.height_scale)
                if self.use_mesh_cache:
                    use_mesh_cache(ob, out)
        except (SwellInputError, OSError) as e:
            return fail(self, e)
        self.report({"INFO"}, f"Exported {heights.shape[0]} frames to {out}")
        return {"FINISHED"}


def as_in_file(a, ob):
    """``a`` (``(T, H, W)`` or ``(H, W)``) turned back to the order of the file the grid was imported from."""
    if not ob.swell.quarter_turns:
        return a
    return np.ascontiguousarray(np.rot90(a, -ob.swell.quarter_turns, axes=(-2, -1)))

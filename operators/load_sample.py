import bpy
from bpy.props import EnumProperty, IntProperty

from ..blender.grid_data import make_grid
from ..blender.storage import STORAGE_ITEMS
from ..swell_addon import LOAD_BYTES_PER_CELL, SwellInputError, check_memory, make_sample
from .common import fail


class SWELL_OT_load_sample(bpy.types.Operator):
    """Create a grid animated with the built-in sample swell (a bending crest travelling to the shore)"""

    bl_idname = "swell.load_sample"
    bl_label = "Load Sample Swell"
    bl_options = {"REGISTER", "UNDO"}

    rows: IntProperty(name="Rows", default=288, min=32, max=2048)
    cols: IntProperty(name="Columns", default=352, min=32, max=2048)
    frames: IntProperty(name="Frames", default=64, min=1, max=2000)
    seed: IntProperty(name="Seed", default=0, min=0)
    storage: EnumProperty(name="Storage", items=STORAGE_ITEMS, default="AUTO",
                          description="Where the grid keeps its frames (the grid's Storage setting)")

    def execute(self, context):
        try:
            check_memory((self.frames, self.rows, self.cols), bytes_per_cell=LOAD_BYTES_PER_CELL, what="sample")
            sample = make_sample(rows=self.rows, cols=self.cols, frames=self.frames, seed=self.seed)
            make_grid(context, sample.seq, name="Swell Grid", frame_start=context.scene.frame_start,
                      height_scale=1.0, storage=self.storage)
        except (SwellInputError, MemoryError) as e:
            return fail(self, e, subject=f"a {self.frames}x{self.rows}x{self.cols} sample")
        self.report({"INFO"}, f"Sample swell: {self.rows}x{self.cols}, {self.frames} frames")
        return {"FINISHED"}

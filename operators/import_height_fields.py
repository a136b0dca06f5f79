from pathlib import Path

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from ..blender.grid_data import make_grid, turn_back
from ..blender.storage import STORAGE_ITEMS, resolve
from ..swell_addon import (
    IMPORT_BYTES_PER_CELL,
    IMPORT_IMAGES_BYTES_PER_CELL,
    TURN_BYTES_PER_CELL,
    SwellInputError,
    check_memory,
    crests_run_along_x,
    load_heights,
    turned,
)
from .common import fail


class SWELL_OT_import_height_fields(bpy.types.Operator, ImportHelper):
    """Import a height-field sequence (.npz, .npy, or a folder of EXR / 16-bit PNG frames) as an animated grid"""

    bl_idname = "swell.import_height_fields"
    bl_label = "Import Height Fields"
    bl_options = {"REGISTER", "UNDO"}

    filter_glob: StringProperty(default="*.npz;*.npy;*.exr;*.png", options={"HIDDEN"})
    cell_size: FloatProperty(name="Cell Size", default=0.0, min=0.0, unit="LENGTH",
                             description="Distance between grid vertices; 0 uses the file's (else 1 m)")
    height_scale: FloatProperty(name="Height Scale", default=1.0,
                                description="Multiplies the heights (16-bit PNG: metres at full scale)")
    frame_start: IntProperty(name="Frame Start", default=1, description="Scene frame of the first height frame")
    storage: EnumProperty(name="Storage", items=STORAGE_ITEMS, default="AUTO",
                          description="Where the grid keeps its frames (the grid's Storage setting)")
    turn_crests: BoolProperty(name="Turn Crests Across Rows", default=True,
                              description="A sea whose crests run along the file's x axis is turned a quarter so "
                                          "that they cross the grid's rows (a bend needs that), and the object is "
                                          "turned back, so the sea sits as in the file")

    def execute(self, context):
        path = Path(self.filepath)
        # picking one frame of an EXR/PNG sequence loads its whole folder
        if path.suffix.lower() in (".exr", ".png"):
            path = path.parent
        try:
            seq = load_heights(path, cell_size=self.cell_size or None)
            file_rows, file_cols = seq.grid_shape
            turns = int(self.turn_crests and crests_run_along_x(seq.heights, seq.land)[0])
            images = resolve(self.storage, seq.heights.shape) == "IMAGE_SEQUENCE"  # frames to files, one by one
            check_memory(seq.heights.shape, what="import",
                         bytes_per_cell=(IMPORT_IMAGES_BYTES_PER_CELL if images else IMPORT_BYTES_PER_CELL)
                         + TURN_BYTES_PER_CELL * turns)
            seq = turned(seq, turns)
            ob = make_grid(context, seq, name=path.stem or "Swell Grid", frame_start=self.frame_start,
                           height_scale=self.height_scale, storage=self.storage)
            turn_back(ob, turns)
        except (SwellInputError, MemoryError) as e:
            return fail(self, e, subject=str(path))
        turn_note = (f"; its crests ran along x, so the grid ({seq.grid_shape[0]}x{seq.grid_shape[1]}) was turned a "
                     f"quarter and the object turned back") if turns else ""
        self.report({"INFO"}, f"Imported {seq.frames} frames of {file_rows}x{file_cols}{turn_note}")
        return {"FINISHED"}

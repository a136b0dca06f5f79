import bpy

from ..blender.shot import setup_shot
from .common import NeedsGrid, active_grid


class SWELL_OT_setup_shot(NeedsGrid, bpy.types.Operator):
    """Give the grid a water material with foam on the crests, and add a camera, a sun and a sky"""

    bl_idname = "swell.setup_shot"
    bl_label = "Set Up Shot"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        setup_shot(context, active_grid(context))
        self.report({"INFO"}, "Shot ready: render with F12, or blender -b file.blend -a")
        return {"FINISHED"}

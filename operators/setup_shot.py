import bpy

from ..blender.shot import setup_shot
from ..swell_addon import SwellInputError
from .common import NeedsGrid, active_grid, fail


class SWELL_OT_setup_shot(NeedsGrid, bpy.types.Operator):
    """Water material with crest foam and its trail, velocities for motion blur, a camera, a sun and a sky"""

    bl_idname = "swell.setup_shot"
    bl_label = "Set Up Shot"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        try:
            kept = setup_shot(context, active_grid(context))
        except (SwellInputError, MemoryError) as e:
            return fail(self, e, subject="Set Up Shot")
        note = " (the scene's own world is kept in the file, unchanged)" if kept else ""
        self.report({"INFO"}, f"Shot ready{note}: render with F12, or blender -b file.blend -a")
        return {"FINISHED"}

import bpy

from ..blender.shot import setup_shot
from ..swell_addon import SwellInputError
from .common import NeedsGrid, active_grid, fail


class SWELL_OT_setup_shot(NeedsGrid, bpy.types.Operator):
    """A shoreline camera on the bent wave, the sea to the horizon, a physical sky and sun, water over a sand
    seabed with the data's foam, velocities for motion blur; Cycles"""

    bl_idname = "swell.setup_shot"
    bl_label = "Set Up Shot"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        wm = context.window_manager
        wm.progress_begin(0, 100)
        try:
            kept = setup_shot(context, active_grid(context), progress=lambda f: wm.progress_update(int(100 * f)))
        except (SwellInputError, MemoryError) as e:
            return fail(self, e, subject="Set Up Shot")
        finally:
            wm.progress_end()
        note = " (the scene's own world is kept in the file, unchanged)" if kept else ""
        self.report({"INFO"}, f"Shot ready{note}: render with F12, or blender -b file.blend -a")
        return {"FINISHED"}

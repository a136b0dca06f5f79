import bpy

from ..blender.skeleton_view import run_extraction, show_mask, show_skeleton
from ..swell_addon import SwellInputError
from .common import NeedsGrid, active_grid, fail


class SWELL_OT_extract_skeleton(NeedsGrid, bpy.types.Operator):
    """Find the wave crests (mask and one-pixel skeleton) in every frame and show the primary crest"""

    bl_idname = "swell.extract_skeleton"
    bl_label = "Extract Skeleton"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        ob = active_grid(context)
        wm = context.window_manager
        wm.progress_begin(0, 100)
        try:
            res = run_extraction(ob, progress=lambda f, m: wm.progress_update(int(100 * f)))
        except SwellInputError as e:
            return fail(self, e)
        finally:
            wm.progress_end()
        show_skeleton(context, ob, res.primary_skeleton)
        show_mask(ob, res.labels, context.scene.frame_current)
        self.report({"INFO"}, f"{len(res.skeletons)} wave(s) tracked; primary is wave {res.primary}")
        return {"FINISHED"}

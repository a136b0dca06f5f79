import bpy

from ..blender.target_input import new_grease_pencil
from .common import NeedsGrid, active_grid


class SWELL_OT_draw_target(NeedsGrid, bpy.types.Operator):
    """Create a Grease Pencil object over the grid and start drawing where the crest should go (top view)"""

    bl_idname = "swell.draw_target"
    bl_label = "Draw Target Curve"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        grid_ob = active_grid(context)
        gp = new_grease_pencil(f"{grid_ob.name} Target")
        layer = gp.layers.new("Target", set_active=True)
        layer.frames.new(context.scene.frame_current)
        ob = bpy.data.objects.new(gp.name, gp)
        context.scene.collection.objects.link(ob)
        ob.matrix_world = grid_ob.matrix_world.copy()
        ob.location.z += 0.0  # water level: the grid's own origin plane
        grid_ob.swell.target = ob
        grid_ob.swell.target_source = "OBJECT"
        if not bpy.app.background and context.window is not None:
            self._start_drawing(context, ob)
        self.report({"INFO"}, f"Draw the crest on {ob.name}, then Synthesize")
        return {"FINISHED"}

    def _start_drawing(self, context, ob):
        for other in context.view_layer.objects.selected:
            other.select_set(False)
        context.view_layer.objects.active = ob
        ob.select_set(True)
        area = next((a for a in context.window.screen.areas if a.type == "VIEW_3D"), None)
        if area is None:
            return
        region = next(r for r in area.regions if r.type == "WINDOW")
        with context.temp_override(window=context.window, area=area, region=region):
            bpy.ops.view3d.view_axis(type="TOP", align_active=False)
            mode = "PAINT_GREASE_PENCIL" if ob.type == "GREASEPENCIL" else "PAINT_GPENCIL"
            bpy.ops.object.mode_set(mode=mode)

"""The "Swell" tab of the 3D View sidebar: load → skeleton → target → synthesize → decay → shot."""

import bpy


def swell_grid(context):
    ob = context.active_object
    return ob if ob is not None and ob.swell.is_grid else None


class VIEW3D_PT_swell(bpy.types.Panel):
    bl_label = "Coastal Swell"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Swell"

    def draw(self, context):
        layout = self.layout
        col = layout.column(align=True)
        col.label(text="1. Load", icon="MOD_OCEAN")
        col.operator("swell.load_sample", icon="FILE_NEW")
        col.operator("swell.import_height_fields", icon="IMPORT")
        col.operator("swell.import_video", icon="FILE_MOVIE")
        ob = swell_grid(context)
        if ob is None:
            layout.label(text="Select a swell grid, or load one", icon="INFO")
            return
        s = ob.swell
        layout.label(text=f"{ob.name}: {s.rows}x{s.cols}, {s.frames} frames")

        box = layout.box()
        box.label(text="2. Skeleton", icon="OUTLINER_OB_CURVE")
        box.prop(s, "video_dir")
        box.operator("swell.extract_skeleton", icon="MOD_SKIN")

        box = layout.box()
        box.label(text="3. Target", icon="GREASEPENCIL")
        box.prop(s, "target_source", expand=True)
        if s.target_source == "OBJECT":
            box.prop(s, "target")
            box.operator("swell.draw_target", icon="OUTLINER_OB_GREASEPENCIL")
        else:
            box.prop(s, "formula")
            box.prop(s, "formula_column")
            box.prop(s, "formula_amplitude")
            if s.formula == "SINE":
                box.prop(s, "formula_periods")

        box = layout.box()
        box.label(text="4. Synthesize", icon="PLAY")
        box.prop(s, "deform_frames")
        box.prop(s, "mode", expand=True)
        row = box.row(align=True)
        row.prop(s, "alpha")
        row.prop(s, "window")
        box.prop(s, "seed")
        box.prop(s, "storage")
        box.operator("swell.synthesize", icon="SHAPEKEY_DATA")


class _GridSubPanel:
    """A sub-panel of the Swell tab, shown while a swell grid is active."""

    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Swell"
    bl_parent_id = "VIEW3D_PT_swell"

    @classmethod
    def poll(cls, context):
        return swell_grid(context) is not None


class VIEW3D_PT_swell_decay(_GridSubPanel, bpy.types.Panel):
    bl_label = "Height Decay"

    def draw(self, context):
        s = swell_grid(context).swell
        layout = self.layout
        layout.prop(s, "decay_ratio", slider=True)
        row = layout.row(align=True)
        row.prop(s, "decay_start", text="Start")
        row.prop(s, "decay_end", text="End")
        layout.prop(s, "decay_schedule")
        layout.label(text="Moving the slider previews this frame;", icon="INFO")
        layout.label(text="Synthesize writes every frame.")


class VIEW3D_PT_swell_output(_GridSubPanel, bpy.types.Panel):
    bl_label = "Shot and Export"

    def draw(self, context):
        col = self.layout.column(align=True)
        col.operator("swell.setup_shot", icon="SCENE")
        col.operator("swell.export_heights", icon="EXPORT")


classes = (VIEW3D_PT_swell, VIEW3D_PT_swell_decay, VIEW3D_PT_swell_output)

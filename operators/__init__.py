"""Operators of Coastal Swell: each gathers settings, calls one core function, writes Blender data."""

import bpy

from .draw_target import SWELL_OT_draw_target
from .export_heights import SWELL_OT_export_heights
from .extract_skeleton import SWELL_OT_extract_skeleton
from .import_height_fields import SWELL_OT_import_height_fields
from .import_video import SWELL_OT_import_video
from .load_sample import SWELL_OT_load_sample
from .setup_shot import SWELL_OT_setup_shot
from .synthesize import SWELL_OT_synthesize

classes = (
    SWELL_OT_load_sample,
    SWELL_OT_import_height_fields,
    SWELL_OT_import_video,
    SWELL_OT_extract_skeleton,
    SWELL_OT_draw_target,
    SWELL_OT_synthesize,
    SWELL_OT_export_heights,
    SWELL_OT_setup_shot,
)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)


def unregister():
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)

"""Properties and the 3D View N-panel of Coastal Swell."""

import bpy

from . import panel, properties

classes = properties.classes + panel.classes


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.Object.swell = bpy.props.PointerProperty(type=properties.SWELL_PG_settings)


def unregister():
    del bpy.types.Object.swell
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)

"""Coastal Swell — a Blender extension that turns a water height-field sequence into an art-directable swell.

The core (``swell_addon``) never imports bpy; ``operators`` and ``ui`` hold the Blender side.
"""

from . import operators, ui


def register():
    ui.register()
    operators.register()


def unregister():
    operators.unregister()
    ui.unregister()

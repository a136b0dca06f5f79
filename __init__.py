"""Coastal Swell — a Blender extension that turns a water height-field sequence into an art-directable swell.

The core (``swell_addon``) never imports bpy; ``blender`` (the bpy layer), ``operators`` and ``ui`` are the
Blender side.
"""

from . import blender, operators, ui


def register():
    ui.register()
    operators.register()
    blender.register()


def unregister():
    blender.unregister()
    operators.unregister()
    ui.unregister()

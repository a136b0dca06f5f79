"""The Blender layer: grids, shape keys, the cache, strokes, the slider's preview, the shot, exports (bpy side).

The operators (``operators/``) gather what the artist asked for and call these; these call the core
(``swell_addon``) through its front door.
"""

from . import cache, frame_data, image_frames


def register():
    cache.register()
    frame_data.register()
    image_frames.register()


def unregister():
    image_frames.unregister()
    frame_data.unregister()
    cache.unregister()

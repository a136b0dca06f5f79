"""What Export Heights writes from Blender: the heights the keys show, and the Mesh Cache switch."""

from pathlib import Path

import bpy
import numpy as np

from . import grid
from .storage import stored_heights


def result_heights(ob) -> np.ndarray:
    """What the grid shows (its shape keys or its image sequence): the synthesis with every slider preview, or
    the source before a synthesis."""
    return stored_heights(ob)


def use_mesh_cache(ob, path: Path) -> None:
    mod = ob.modifiers.get("Swell Cache") or ob.modifiers.new("Swell Cache", "MESH_CACHE")
    mod.cache_format = "PC2"
    mod.filepath = bpy.path.relpath(str(path)) if bpy.data.filepath else str(path)
    mod.frame_start = float(ob.swell.frame_start)  # scene frame N plays sample N - frame_start
    key = ob.data.shape_keys
    for kb in key.key_blocks if key else ():
        if grid.is_ours(kb.name):
            kb.mute = True


SCENE_FORMATS = {"USD": ".usdc", "ABC": ".abc"}


def export_scene_file(context, ob, path: Path, kind: str) -> Path:
    """Write the grid's animated mesh with Blender's own USD or Alembic exporter, one time sample per frame.

    Only the grid is exported, over its own frames; the selection, the active object and the scene's frame
    range and current frame are put back afterwards, whatever happens.
    """
    scene, s = context.scene, ob.swell
    view_layer = context.view_layer
    selected = [o for o in view_layer.objects if o.select_get()]
    active = view_layer.objects.active
    saved_range = (scene.frame_start, scene.frame_end, scene.frame_current)
    first, last = s.frame_start, s.frame_start + s.frames - 1
    try:
        for o in selected:
            o.select_set(False)
        ob.select_set(True)
        if not ob.select_get():  # a hidden grid cannot be selected: the exporter would write an empty file
            raise OSError(f"{ob.name} is hidden or not in the view layer: show it to export it as {kind}")
        view_layer.objects.active = ob
        scene.frame_start, scene.frame_end = first, last
        if kind == "USD":
            # shape keys off: the exporter then writes the evaluated points at every frame (one time sample
            # each), which every USD reader plays, instead of a blend-shape rig
            result = bpy.ops.wm.usd_export(filepath=str(path), selected_objects_only=True, export_animation=True,
                                           export_shapekeys=False, export_materials=False, export_normals=False,
                                           evaluation_mode="RENDER")
        else:
            result = bpy.ops.wm.alembic_export(filepath=str(path), selected=True, start=first, end=last,
                                               as_background_job=False, evaluation_mode="RENDER", normals=False)
    except RuntimeError as e:  # the exporter's own error report
        raise OSError(f"Blender's {kind} exporter failed on {ob.name}: {e}") from None
    finally:
        ob.select_set(False)
        for o in selected:
            if o.name in view_layer.objects:
                o.select_set(True)
        view_layer.objects.active = active
        scene.frame_start, scene.frame_end = saved_range[0], saved_range[1]
        scene.frame_set(saved_range[2])
    if result != {"FINISHED"} or not path.is_file():
        raise OSError(f"Blender's {kind} exporter did not write {path}")
    return path

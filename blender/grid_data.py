"""A grid's data: its source heights, dry land and shape-key heights, and building a new grid (bpy side)."""

import math

import numpy as np

from ..swell_addon import SwellInputError
from . import cache, grid


def source_heights(ob) -> np.ndarray:
    """The grid's source sequence ``(T, H, W)``: from its cache, else from its shape keys."""
    data = cache.load(ob)
    if "source" in data:
        return data["source"]
    s = ob.swell
    if s.baked:
        raise SwellInputError(f"{ob.name}: its cache {s.cache_path!r} is missing and the shape keys hold a result, "
                              "not the source; import the height field again")
    from .storage import stored_heights

    return stored_heights(ob)


def dry_land(ob):
    """The grid's dry cells, ``(H, W)`` or ``(T, H, W)`` bool, as imported (an ``.npz``'s ``land``), or None."""
    land = cache.load(ob).get("land")
    return None if land is None else np.asarray(land, bool)


def key_heights(ob) -> np.ndarray:
    """What the grid's ``swell_####`` shape keys show, ``(T, H, W)`` in height units (the result once baked)."""
    s = ob.swell
    out = np.empty((s.frames, s.rows, s.cols), np.float32)
    for i in range(s.frames):
        out[i] = key_frame(ob, i)
    return out


def key_frame(ob, i: int) -> np.ndarray:
    """What the grid's shape key of frame ``i`` (0-based) shows, ``(H, W)`` in height units."""
    s = ob.swell
    key = ob.data.shape_keys
    if key is None:
        raise SwellInputError(f"{ob.name}: no shape keys and no cache; load the height field again")
    kb = key.key_blocks.get(grid.key_name(s.frame_start + i))
    if kb is None:
        raise SwellInputError(f"{ob.name}: shape key {grid.key_name(s.frame_start + i)} is missing")
    return grid.read_key_heights(kb, s.rows, s.cols) / np.float32(s.height_scale or 1.0)


def make_grid(context, seq, *, name: str, frame_start: int, height_scale: float, video=None,
              storage: str = "AUTO"):
    """Build a swell grid object from a HeightSequence: mesh, frames (in ``storage``, see ``Object.swell``),
    frame range, settings, cache."""
    t, rows, cols = seq.heights.shape
    from . import image_frames
    from . import storage as storages

    ob = grid.create_grid_object(context, name, rows, cols, seq.cell_size)
    try:
        s = ob.swell
        s.is_grid = True
        s.rows, s.cols, s.frames = rows, cols, t
        s.storage = storage
        s.frame_start = frame_start
        s.cell_size = seq.cell_size
        s.height_scale = height_scale
        s.decay_start = frame_start
        s.decay_end = frame_start + t - 1
        arrays = {"source": seq.heights}
        if video is not None:
            arrays["video"] = video
        if seq.land is not None:
            arrays["land"] = seq.land
        cache.store(ob, fresh=True, **arrays)
        if storages.chosen(ob) == "IMAGE_SEQUENCE":
            image_frames.write(context, ob, seq.heights, video)
        else:
            storages.write_shape_keys(ob, seq.heights)
    except Exception:
        remove_object(ob)
        raise
    grid.set_scene_range(context.scene, frame_start, t)
    for other in context.view_layer.objects.selected:
        other.select_set(False)
    context.view_layer.objects.active = ob
    ob.select_set(True)
    return ob


def turn_back(ob, turned: bool) -> None:
    """Turn a grid made from heights turned a quarter (``numpy.rot90`` from the rows towards the columns) back, so
    the sea sits in the scene as in its file: the object turns a quarter about z and moves by the file's width,
    and the grid remembers the turn (``Object.swell.quarter_turns``)."""
    s = ob.swell
    s.quarter_turns = int(turned)
    if turned:
        # the turned grid's cell (i, j) is the file's (j, W - 1 - i): a quarter turn back about z, and the file's
        # width (the turned grid's rows) along x, put it where the file's cell lies
        ob.rotation_euler.z += math.pi / 2
        ob.location.x += (s.rows - 1) * s.cell_size


def remove_object(ob):
    import bpy

    data = ob.data
    bpy.data.objects.remove(ob, do_unlink=True)
    if data is not None and data.users == 0:
        if isinstance(data, bpy.types.Mesh):
            bpy.data.meshes.remove(data)

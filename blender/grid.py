"""The animated grid: an H×W mesh with one shape key per frame (bpy side)."""

import re

import bpy
import numpy as np

from ..swell_addon import grid_coords

KEY_PREFIX = "swell_"
KEY_RE = re.compile(r"^swell_\d{4,}$")


def key_name(scene_frame: int) -> str:
    return f"{KEY_PREFIX}{scene_frame:04d}"


def is_ours(name: str) -> bool:
    """Shape keys this add-on writes are ``swell_####``; every other key belongs to the user."""
    return bool(KEY_RE.match(name))


def build_mesh(name: str, rows: int, cols: int, cell_size: float) -> bpy.types.Mesh:
    """A flat grid mesh of ``rows × cols`` vertices with quads and UVs, built with foreach_set."""
    me = bpy.data.meshes.new(name)
    nverts = rows * cols
    me.vertices.add(nverts)
    me.vertices.foreach_set("co", grid_coords(rows, cols, cell_size))
    r, c = np.mgrid[0 : rows - 1, 0 : cols - 1]
    v0 = (r * cols + c).ravel()
    quads = np.stack([v0, v0 + 1, v0 + cols + 1, v0 + cols], axis=1).astype(np.int32)
    nfaces = quads.shape[0]
    me.loops.add(nfaces * 4)
    me.loops.foreach_set("vertex_index", quads.ravel())
    me.polygons.add(nfaces)
    me.polygons.foreach_set("loop_start", np.arange(0, nfaces * 4, 4, dtype=np.int32))
    me.polygons.foreach_set("loop_total", np.full(nfaces, 4, np.int32))
    uv = me.uv_layers.new(name="UVMap")
    vi = quads.ravel()
    uvs = np.stack([(vi % cols) / max(cols - 1, 1), (vi // cols) / max(rows - 1, 1)], axis=1).astype(np.float32)
    uv.data.foreach_set("uv", uvs.ravel())
    me.update(calc_edges=True)
    me.validate()
    return me


def create_grid_object(context, name: str, rows: int, cols: int, cell_size: float) -> bpy.types.Object:
    me = build_mesh(name, rows, cols, cell_size)
    ob = bpy.data.objects.new(name, me)
    context.scene.collection.objects.link(ob)
    ob.shape_key_add(name="Basis", from_mix=False)
    me.polygons.foreach_set("use_smooth", np.ones(len(me.polygons), bool))
    return ob


def write_frame_keys(ob: bpy.types.Object, heights: np.ndarray, *, frame_start: int, cell_size: float,
                     height_scale: float = 1.0) -> None:
    """Replace this add-on's shape keys with one key per frame of ``heights`` (``(T, H, W)``).

    Keys the user made (any name other than ``swell_####``) are left alone. Frame ``t`` shows exactly key
    ``t``: value 0/1/0 at frames t-1/t/t+1, LINEAR, so motion blur blends neighbouring frames.
    """
    t, rows, cols = heights.shape
    xy = grid_coords(rows, cols, cell_size).reshape(-1, 3)

    def coords(i):
        xy[:, 2] = heights[i].reshape(-1) * np.float32(height_scale)
        return xy.reshape(-1)

    write_coord_keys(ob, t, coords, frame_start=frame_start)


def write_coord_keys(ob, frames: int, coords, *, frame_start: int) -> None:
    """One ``swell_####`` shape key per frame with vertex positions ``coords(i)`` (flat float32), keyed."""
    if ob.data.shape_keys is None:
        ob.shape_key_add(name="Basis", from_mix=False)
    remove_our_keys(ob)
    names = []
    for i in range(frames):
        kb = ob.shape_key_add(name=key_name(frame_start + i), from_mix=False)
        kb.data.foreach_set("co", coords(i))
        names.append(kb.name)
    key_per_frame(ob, names, frame_start)


def remove_our_keys(ob: bpy.types.Object) -> None:
    key = ob.data.shape_keys
    if key is None:
        return
    fcurves = _fcurves(key)
    if fcurves is not None:
        for fc in [fc for fc in fcurves if _key_of_path(fc.data_path) and is_ours(_key_of_path(fc.data_path))]:
            fcurves.remove(fc)
    for kb in [kb for kb in key.key_blocks if is_ours(kb.name)]:
        ob.shape_key_remove(kb)


def _key_of_path(path: str):
    m = re.match(r'^key_blocks\["(.+)"\]\.value$', path)
    return m.group(1) if m else None


def _fcurves(key):
    ad = key.animation_data
    if ad is None or ad.action is None:
        return None
    act = ad.action
    if hasattr(act, "fcurves"):
        return act.fcurves
    from bpy_extras import anim_utils

    bag = anim_utils.action_get_channelbag_for_slot(act, ad.action_slot)
    return None if bag is None else bag.fcurves


def key_per_frame(ob, names, frame_start):
    """Key each named shape key 0/1/0 around its frame with LINEAR interpolation (4.5 and 5.x)."""
    key = ob.data.shape_keys
    for i, name in enumerate(names):
        key.key_blocks[name].keyframe_insert("value", frame=frame_start + i)
    fcurves = _fcurves(key)
    by_path = {fc.data_path: fc for fc in fcurves}
    linear = bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items["LINEAR"].value
    for i, name in enumerate(names):
        fc = by_path[f'key_blocks["{name}"].value']
        f = frame_start + i
        fc.keyframe_points.clear()
        fc.keyframe_points.add(3)
        fc.keyframe_points.foreach_set("co", [f - 1, 0.0, f, 1.0, f + 1, 0.0])
        fc.keyframe_points.foreach_set("interpolation", [linear] * 3)
        fc.update()


def frame_key(ob, scene_frame: int):
    key = ob.data.shape_keys
    return None if key is None else key.key_blocks.get(key_name(scene_frame))


def read_key_heights(kb, rows: int, cols: int) -> np.ndarray:
    co = np.empty(rows * cols * 3, np.float32)
    kb.data.foreach_get("co", co)
    return co.reshape(rows, cols, 3)[..., 2].copy()


def write_key_heights(kb, heights: np.ndarray, *, cell_size: float, height_scale: float = 1.0) -> None:
    rows, cols = heights.shape
    kb.data.foreach_set("co", grid_coords(rows, cols, cell_size, heights * np.float32(height_scale)))


def set_scene_range(scene, frame_start: int, frames: int) -> None:
    scene.frame_start = frame_start
    scene.frame_end = frame_start + frames - 1


def state_hash(ob) -> str:
    """A digest of an object's mesh and shape keys (for tests that check nothing changed)."""
    import hashlib

    h = hashlib.sha256()
    me = ob.data
    co = np.empty(len(me.vertices) * 3, np.float32)
    me.vertices.foreach_get("co", co)
    h.update(co.tobytes())
    if me.shape_keys:
        for kb in me.shape_keys.key_blocks:
            h.update(kb.name.encode())
            kb.data.foreach_get("co", co)
            h.update(co.tobytes())
    return h.hexdigest()

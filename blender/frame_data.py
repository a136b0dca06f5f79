"""Foam and velocity on the grid's evaluated mesh, every frame, with no Python at render time.

The values of all frames sit in one hidden mesh object of the add-on's (``Object.swell.data_object``): a
point per cell and frame, its position holding ``(foam, velocity, 0)``. A Geometry Nodes modifier on the
grid, first in its stack, samples the points of the current frame (Scene Time → Sample Index, the index in
integer maths: a float index is exact only up to 2²⁴ points) and stores them on the grid's points as the
attributes ``foam`` (0–1) and ``velocity`` (a vector along z, in grid units per second) that the water
material and the USD exporter read. The holder costs 12 bytes per cell and frame, as
much as the shape keys themselves.

Writing is in two steps, so that a failure leaves the shot as it was: :func:`prepare` works out the values
and builds the new mesh, touching nothing in the scene; :func:`commit` swaps it in, and undoes itself if a
step fails.
"""

from dataclasses import dataclass

import bpy
import numpy as np
from bpy.app.handlers import persistent

from ..swell_addon import foam_and_velocity

MODIFIER = "Swell Foam and Velocity"
OWNER = "swell_frame_data"  # custom property: this holder or node tree was made by the add-on for one grid


def scene_fps(scene) -> float:
    """The frames a second the scene plays at (its fps over its fps base)."""
    return scene.render.fps / (scene.render.fps_base or 1.0)


def foam_video(ob):
    """The video brightness the grid's foam follows, ``(T, H, W)``, or None (no video: foam from the heights):
    the one the last synthesis moved with the wave, else the grid's own video."""
    from . import cache
    from .skeleton_view import video_for

    s = ob.swell
    data = cache.load(ob)
    if s.baked and "out_video" in data:
        return data["out_video"]
    if s.baked and "deformed" in data:
        return None  # the result was made without a video: its foam comes from its heights
    return video_for(ob, (s.frames, s.rows, s.cols))


def has_frame_data(ob) -> bool:
    """Whether the grid shows foam and velocity (Set Up Shot made them; Synthesize keeps them up to date)."""
    return ob.swell.data_object is not None and ob.modifiers.get(MODIFIER) is not None


@dataclass
class Prepared:
    """A new holder mesh for one grid, not yet in the scene (see :func:`prepare`)."""

    mesh: bpy.types.Mesh
    frames: int


def prepare(context, ob, frames, video=None) -> Prepared:
    """Work out the foam and velocity of ``frames`` and build the holder's new mesh; the scene is untouched.

    Parameters
    ----------
    frames : sequence of (H, W) ndarray of float
        The heights the grid shows, frame by frame (``len`` and indexing), in height units.
    video : (T, H, W) ndarray, optional
        The video's brightness moved with the wave (see :func:`foam_video`): the foam follows it.
    """
    s = ob.swell
    n = s.rows * s.cols
    fps = scene_fps(context.scene)
    values = np.zeros((len(frames), n, 3), np.float32)
    for i, (foam, velocity) in enumerate(foam_and_velocity(frames, fps=fps, video=video)):
        values[i, :, 0] = foam.reshape(-1)
        values[i, :, 1] = velocity.reshape(-1) * np.float32(s.height_scale)  # the grid's z is height × scale
    mesh = bpy.data.meshes.new(f"{ob.name} Swell Data")
    try:
        mesh.vertices.add(values.shape[0] * n)
        mesh.vertices.foreach_set("co", values.reshape(-1))
    except BaseException:
        bpy.data.meshes.remove(mesh)
        raise
    return Prepared(mesh, values.shape[0])


def discard(prepared: Prepared) -> None:
    """Remove a prepared mesh that was not committed."""
    if prepared.mesh.users == 0:
        bpy.data.meshes.remove(prepared.mesh)


def commit(context, ob, prepared: Prepared) -> None:
    """Show ``prepared`` on ``ob``: the holder takes the new mesh and a new node tree reads it. Cheap, and
    undone in full if any step fails; the old mesh and tree are removed once nothing uses them."""
    s = ob.swell
    old_holder = s.data_object
    mod = ob.modifiers.get(MODIFIER)
    old_tree = mod.node_group if mod is not None else None
    old_mesh = old_holder.data if _ours(old_holder, ob) else None
    made = []
    try:
        if old_mesh is not None:
            old_holder.data = prepared.mesh
            holder = old_holder
        else:  # none yet, or the one a duplicated grid still shares with its original: make this grid's own
            holder = bpy.data.objects.new(prepared.mesh.name, prepared.mesh)
            made.append(holder)
            holder[OWNER] = True
            for coll in ob.users_collection:
                coll.objects.link(holder)
            holder.hide_viewport = holder.hide_render = holder.hide_select = True
            s.data_object = holder
        tree = _new_tree(ob, holder, frame_start=s.frame_start, frames=prepared.frames, cells=s.rows * s.cols)
        made.append(tree)
        if mod is None:
            mod = ob.modifiers.new(MODIFIER, "NODES")
            made.append(mod)
            move_first(context, ob, mod)
        mod.node_group = tree
    except BaseException:
        _undo(ob, old_holder, old_mesh, old_tree, made)
        raise
    if old_mesh is not None and old_mesh.users == 0:
        bpy.data.meshes.remove(old_mesh)
    if old_tree is not None and old_tree.get(OWNER) and old_tree.users == 0:
        bpy.data.node_groups.remove(old_tree)


def write_frame_data(context, ob, frames, video=None) -> None:
    """:func:`prepare` then :func:`commit`: ``ob`` shows the foam and velocity of ``frames``."""
    prepare_and_commit(prepare, commit, discard, context, ob, frames, video)


def prepare_and_commit(prepare_fn, commit_fn, discard_fn, context, ob, frames, video=None) -> None:
    """The two steps of a write that leaves the scene as it was if it fails: what was prepared is discarded."""
    prepared = prepare_fn(context, ob, frames, video)
    try:
        commit_fn(context, ob, prepared)
    except BaseException:
        discard_fn(prepared)
        raise


def remove(ob) -> None:
    """Take the foam and velocity holder off the grid (its modifier, its tree, and the holder if no other grid
    shares it); the image sequence storage brings its own."""
    mod = ob.modifiers.get(MODIFIER)
    if mod is not None:
        tree = mod.node_group
        ob.modifiers.remove(mod)
        if tree is not None and tree.get(OWNER) and tree.users == 0:
            bpy.data.node_groups.remove(tree)
    holder = ob.swell.data_object
    ob.swell.data_object = None
    if holder is not None and holder.get(OWNER) and not any(
            getattr(o, "swell", None) is not None and o.swell.data_object == holder for o in bpy.data.objects):
        _remove_holder(holder)


def _remove_holder(holder) -> None:
    """A holder object, and its mesh once nothing else uses it."""
    mesh = holder.data
    bpy.data.objects.remove(holder)
    if mesh is not None and mesh.users == 0:
        bpy.data.meshes.remove(mesh)


def remove_left_behind() -> int:
    """Remove the holders whose grids are gone, with their meshes: a holder is hidden and unselectable, so the
    artist could not find it to delete it. A grid is gone when it is in no collection (deleted: Blender keeps
    an object that something still points at, such as Set Up Shot's seam, in the file, out of every scene).
    Only the add-on's own holders are looked at; one that a grid still points at stays. Run before every save
    (Save Copy included, so the open file loses them as well) and after a file is opened. Returns how many
    went."""
    used = {o.swell.data_object for o in bpy.data.objects
            if o.users_collection and getattr(o, "swell", None) is not None and o.swell.data_object is not None}
    gone = [o for o in bpy.data.objects if o.get(OWNER) and o.library is None and o not in used]
    for holder in gone:
        _remove_holder(holder)
    return len(gone)


@persistent
def _sweep(*_) -> None:
    remove_left_behind()


_HANDLERS = (bpy.app.handlers.save_pre, bpy.app.handlers.load_post)


def register():
    for handlers in _HANDLERS:
        if _sweep not in handlers:
            handlers.append(_sweep)


def unregister():
    for handlers in _HANDLERS:
        if _sweep in handlers:
            handlers.remove(_sweep)


def _ours(idblock, ob) -> bool:
    """Whether ``idblock`` is the add-on's and serves this grid alone: a duplicated grid shares its original's
    holder until one of the two writes, which then makes its own instead of changing the other's foam."""
    if idblock is None or not idblock.get(OWNER):
        return False
    return not any(o != ob and getattr(o, "swell", None) is not None and o.swell.data_object == idblock
                   for o in bpy.data.objects)


def _undo(ob, old_holder, old_mesh, old_tree, made) -> None:
    """Put the grid's holder, its mesh and the modifier's tree back; remove what ``commit`` made."""
    s = ob.swell
    if old_mesh is not None:
        old_holder.data = old_mesh  # the prepared mesh is left to the caller's discard()
    s.data_object = old_holder
    mod = ob.modifiers.get(MODIFIER)
    for block in reversed(made):
        if isinstance(block, bpy.types.Modifier):
            ob.modifiers.remove(block)
            mod = None
        elif isinstance(block, bpy.types.NodeTree):
            if mod is not None:
                mod.node_group = old_tree
            bpy.data.node_groups.remove(block)
        elif isinstance(block, bpy.types.Object):
            bpy.data.objects.remove(block)


def move_first(context, ob, mod) -> None:
    # first in the stack: a modifier before it (a Subdivision, say) would change which point is which cell
    index = list(ob.modifiers).index(mod)
    if index:
        with context.temp_override(object=ob, active_object=ob):
            bpy.ops.object.modifier_move_to_index(modifier=mod.name, index=0)


def _new_tree(ob, holder, *, frame_start: int, frames: int, cells: int):
    tree = bpy.data.node_groups.new(f"{ob.name} Swell Data", "GeometryNodeTree")
    tree[OWNER] = True
    try:
        tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
        tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
        _build(tree, holder, frame_start=frame_start, frames=frames, cells=cells)
    except BaseException:
        bpy.data.node_groups.remove(tree)
        raise
    return tree


def _int_math(tree, operation, *inputs):
    node = tree.nodes.new("FunctionNodeIntegerMath")
    node.operation = operation
    for socket, value in zip(node.inputs, inputs):
        if isinstance(value, int):
            socket.default_value = value
        else:
            tree.links.new(value, socket)
    return node.outputs[0]


def _build(tree, holder, *, frame_start: int, frames: int, cells: int) -> None:
    """index = clamp(floor(frame) - start, 0, T - 1) · cells + point index, in integers; sample; store."""
    nodes, links = tree.nodes, tree.links
    group_in, group_out = nodes.new("NodeGroupInput"), nodes.new("NodeGroupOutput")
    info = nodes.new("GeometryNodeObjectInfo")
    info.inputs["Object"].default_value = holder
    scene_time = nodes.new("GeometryNodeInputSceneTime")
    whole = nodes.new("FunctionNodeFloatToInt")
    whole.rounding_mode = "FLOOR"
    links.new(scene_time.outputs["Frame"], whole.inputs[0])
    frame = _int_math(tree, "SUBTRACT", whole.outputs[0], frame_start)
    frame = _int_math(tree, "MINIMUM", _int_math(tree, "MAXIMUM", frame, 0), frames - 1)
    index = nodes.new("GeometryNodeInputIndex")
    at = _int_math(tree, "MULTIPLY_ADD", frame, cells, index.outputs[0])
    sample = nodes.new("GeometryNodeSampleIndex")
    sample.data_type, sample.domain = "FLOAT_VECTOR", "POINT"
    position = nodes.new("GeometryNodeInputPosition")
    links.new(info.outputs["Geometry"], sample.inputs["Geometry"])
    links.new(position.outputs[0], sample.inputs["Value"])
    links.new(at, sample.inputs["Index"])
    split = nodes.new("ShaderNodeSeparateXYZ")
    links.new(sample.outputs[0], split.inputs[0])
    vertical = nodes.new("ShaderNodeCombineXYZ")
    links.new(split.outputs["Y"], vertical.inputs["Z"])
    links.new(store_foam_and_velocity(tree, group_in.outputs[0], split.outputs["X"], vertical.outputs[0]),
              group_out.inputs[0])


def store_foam_and_velocity(tree, geometry, foam, velocity):
    """Store Named Attribute nodes putting ``foam`` (float) and ``velocity`` (vector) on the points of
    ``geometry``; returns the geometry socket they give."""
    for name, kind, value in (("foam", "FLOAT", foam), ("velocity", "FLOAT_VECTOR", velocity)):
        store = tree.nodes.new("GeometryNodeStoreNamedAttribute")
        store.data_type, store.domain = kind, "POINT"
        store.inputs["Name"].default_value = name
        tree.links.new(geometry, store.inputs["Geometry"])
        tree.links.new(value, store.inputs["Value"])
        geometry = store.outputs["Geometry"]
    return geometry

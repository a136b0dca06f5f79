"""Foam and velocity on the grid's evaluated mesh, every frame, with no Python at render time.

The values of all frames sit in one hidden mesh object of the add-on's (``Object.swell.data_object``): a
point per cell and frame, its position holding ``(foam, velocity, 0)``. A Geometry Nodes modifier on the
grid samples the points of the current frame (Scene Time → Sample Index) and stores them on the grid's
points as the attributes ``foam`` (0–1) and ``velocity`` (a vector, m/s along z) that the water material,
Cycles' motion blur and the USD and Alembic exporters read. The holder costs 12 bytes per cell and frame,
as much as the shape keys themselves.
"""

import bpy
import numpy as np

from ..swell_addon import foam_and_velocity

MODIFIER = "Swell Foam and Velocity"


def _names(ob):
    return f"{ob.name} Swell Data"


OWNER = "swell_owner"  # custom property on the holder and the node tree: the cache id of the grid they serve


def _owner(ob) -> str:
    return ob.swell.cache_id or ob.name


def has_frame_data(ob) -> bool:
    return ob.swell.data_object is not None and ob.modifiers.get(MODIFIER) is not None


def _ours(idblock, ob) -> bool:
    """Whether ``idblock`` serves this grid alone: a duplicated grid shares its original's holder and tree
    until its first write, which then makes its own instead of changing the original's foam."""
    return idblock is not None and idblock.get(OWNER) == _owner(ob)


def write_frame_data(context, ob, frames) -> None:
    """Work out foam and velocity of ``frames`` (a sequence of ``(H, W)`` heights) and show them on ``ob``.

    The values are worked out in full before the scene is touched; the holder's mesh is replaced whole.
    """
    s = ob.swell
    n = s.rows * s.cols
    fps = context.scene.render.fps / (context.scene.render.fps_base or 1.0)
    values = np.zeros((len(frames), n, 3), np.float32)
    for i, (foam, velocity) in enumerate(foam_and_velocity(frames, fps=fps)):
        values[i, :, 0] = foam.reshape(-1)
        values[i, :, 1] = velocity.reshape(-1) * np.float32(s.height_scale)
    mesh = bpy.data.meshes.new(_names(ob))
    mesh.vertices.add(values.shape[0] * n)
    mesh.vertices.foreach_set("co", values.reshape(-1))
    holder = s.data_object
    if not _ours(holder, ob):
        holder = bpy.data.objects.new(_names(ob), mesh)
        holder[OWNER] = _owner(ob)
        for coll in ob.users_collection:
            coll.objects.link(holder)
        holder.hide_viewport = holder.hide_render = True
        holder.hide_select = True
        s.data_object = holder
    else:
        old = holder.data
        holder.data = mesh
        if old.users == 0:
            bpy.data.meshes.remove(old)
    _attach(ob, holder, frame_start=s.frame_start, frames=values.shape[0])


def _attach(ob, holder, *, frame_start: int, frames: int) -> None:
    mod = ob.modifiers.get(MODIFIER)
    tree = mod.node_group if mod is not None else None
    if not _ours(tree, ob):
        tree = bpy.data.node_groups.new(_names(ob), "GeometryNodeTree")
        tree[OWNER] = _owner(ob)
        tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
        tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    _build(tree, holder, frame_start=frame_start, frames=frames)
    if mod is None:
        mod = ob.modifiers.new(MODIFIER, "NODES")
    mod.node_group = tree


def _math(tree, operation, a, b=None):
    node = tree.nodes.new("ShaderNodeMath")
    node.operation = operation
    for socket, value in ((node.inputs[0], a), (node.inputs[1], b)):
        if value is None:
            continue
        if isinstance(value, (int, float)):
            socket.default_value = float(value)
        else:
            tree.links.new(value, socket)
    return node.outputs[0]


def _build(tree, holder, *, frame_start: int, frames: int) -> None:
    """The node tree: index = clamp(floor(frame) - start, 0, T - 1) · N + point index; sample; store."""
    tree.nodes.clear()
    nodes, links = tree.nodes, tree.links
    group_in, group_out = nodes.new("NodeGroupInput"), nodes.new("NodeGroupOutput")
    info = nodes.new("GeometryNodeObjectInfo")
    info.inputs["Object"].default_value = holder
    scene_time = nodes.new("GeometryNodeInputSceneTime")
    frame = _math(tree, "FLOOR", _math(tree, "SUBTRACT", scene_time.outputs["Frame"], frame_start))
    frame = _math(tree, "MINIMUM", _math(tree, "MAXIMUM", frame, 0.0), frames - 1)
    count = nodes.new("GeometryNodeAttributeDomainSize")
    links.new(group_in.outputs[0], count.inputs[0])
    index = nodes.new("GeometryNodeInputIndex")
    at = _math(tree, "ADD", _math(tree, "MULTIPLY", frame, count.outputs["Point Count"]), index.outputs[0])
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
    geometry = group_in.outputs[0]
    for name, kind, value in (("foam", "FLOAT", split.outputs["X"]), ("velocity", "FLOAT_VECTOR", vertical.outputs[0])):
        store = nodes.new("GeometryNodeStoreNamedAttribute")
        store.data_type, store.domain = kind, "POINT"
        store.inputs["Name"].default_value = name
        links.new(geometry, store.inputs["Geometry"])
        links.new(value, store.inputs["Value"])
        geometry = store.outputs["Geometry"]
    links.new(geometry, group_out.inputs[0])

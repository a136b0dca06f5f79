"""The sea around the grid (bpy side): an ocean ring to the horizon that meets the grid at its edge, and a
sloping seabed under both, so shallow water looks turquoise and deep water dark.

Both are objects of the add-on's (custom property ``swell_shot`` = the grid's name), rebuilt by each Set Up
Shot. At render time they need no Python: the ring is Blender's Ocean modifier (its time a simple-expression
driver) and a Geometry Nodes modifier that blends it into the grid's evaluated edge, whichever storage the
grid uses.
"""

import math

import bpy
import numpy as np

from ..swell_addon import ring_mesh, robust_std
from .frame_data import scene_fps

OWNER = "swell_shot"  # custom property: an object the add-on made for the grid it names
ROLE = "swell_shot_role"  # and which one ("Ocean", "Seabed")
SEAM = 12.0  # metres over which the ring goes from the grid's edge to the open sea
OCEAN_FADE = 150.0  # metres past which the ring's waves fade out (finer than its far vertices)


def owned(owner: str, role: str):
    """The object the add-on made as ``role`` for ``owner`` (a grid's name, or ``"scene"``), or None."""
    return next((o for o in bpy.data.objects if o.get(OWNER) == owner and o.get(ROLE) == role), None)


def new_owned(context, name: str, data, owner: str, role: str):
    ob = bpy.data.objects.new(name, data)
    ob[OWNER], ob[ROLE] = owner, role
    context.scene.collection.objects.link(ob)
    return ob


def shot_object(context, grid_ob, role: str, data):
    """The add-on's ``"<grid> <role>"`` mesh object for this grid, now with ``data`` (its old mesh is freed).
    An object the add-on did not make is never reused, whatever its name: a new one is made beside it."""
    ob = owned(grid_ob.name, role)
    if ob is None or ob.type != "MESH":
        return new_owned(context, f"{grid_ob.name} {role}", data, grid_ob.name, role)
    old = ob.data
    ob.data = data
    if old.users == 0:
        bpy.data.meshes.remove(old)
    return ob


def follow(ob, grid_ob) -> None:
    """Parent ``ob`` to the grid with grid-local coordinates, so it goes where the artist moves the grid."""
    ob.parent = grid_ob
    ob.matrix_parent_inverse.identity()
    ob.matrix_basis.identity()


def mesh_from(name: str, co: np.ndarray, quads: np.ndarray) -> bpy.types.Mesh:
    me = bpy.data.meshes.new(name)
    me.vertices.add(len(co))
    me.vertices.foreach_set("co", co.ravel())
    n = len(quads)
    me.loops.add(n * 4)
    me.loops.foreach_set("vertex_index", quads.ravel())
    me.polygons.add(n)
    me.polygons.foreach_set("loop_start", np.arange(0, n * 4, 4, dtype=np.int32))
    me.polygons.foreach_set("loop_total", np.full(n, 4, np.int32))
    me.update(calc_edges=True)
    me.validate()
    me.polygons.foreach_set("use_smooth", np.ones(n, bool))
    return me


def add_ocean_ring(context, grid_ob, *, level: float, top: float, travel: int, small_wave_std: float, material):
    """The ring (see module doc), its small waves as tall as ``small_wave_std`` (metres, robust std), running
    the way the wave travels; ``top`` is above every height of the grid's (see :func:`seam_tree`)."""
    s = grid_ob.swell
    co, quads = ring_mesh(s.rows, s.cols, s.cell_size)
    ring = shot_object(context, grid_ob, "Ocean", mesh_from(f"{grid_ob.name} Ocean", co, quads))
    follow(ring, grid_ob)
    ring.modifiers.clear()
    ring.data.materials.append(material)
    ocean = ring.modifiers.new("Ocean", "OCEAN")
    ocean.geometry_mode = "DISPLACE"
    ocean.spectrum = "PHILLIPS"
    ocean.resolution = 12
    ocean.spatial_size = 50
    ocean.wind_velocity = 6.0  # Phillips' peak wavelength v²/g ≈ 3.7 m: the small waves of a calm day
    ocean.choppiness = 0.0
    ocean.wave_alignment = 0.3
    ocean.wave_direction = 0.0 if travel > 0 else math.pi
    ocean.wave_scale = 1.0
    fps = scene_fps(context.scene)
    drv = ocean.driver_add("time").driver
    drv.type = "SCRIPTED"
    drv.expression = f"frame / {fps:g}"  # a simple expression: evaluated without Python (farms, no auto-run)
    ocean.wave_scale = _scale_to(context, ring, small_wave_std)
    seam = ring.modifiers.new("Swell Seam", "NODES")
    seam.node_group = seam_tree(grid_ob, level, top)
    return ring


def _scale_to(context, ring, std: float) -> float:
    """The Ocean's wave scale that makes its heights' robust std ``std`` (measured once, over every ring point:
    the Ocean's statistics are the same everywhere)."""
    depsgraph = context.evaluated_depsgraph_get()
    ev = ring.evaluated_get(depsgraph)
    me = ev.to_mesh()
    try:
        z = np.empty(len(me.vertices) * 3, np.float32)
        me.vertices.foreach_get("co", z)
    finally:
        ev.to_mesh_clear()
    spread = robust_std(z[2::3])
    return float(np.clip(std / spread, 0.01, 10.0)) if spread > 1e-9 else 1.0


def _node(tree, kind, **values):
    node = tree.nodes.new(kind)
    for key, value in values.items():
        setattr(node, key, value)
    return node


def _vector_math(tree, operation, a, b):
    """A Vector Math node on sockets or constants; its vector output (its value for ``DISTANCE``)."""
    node = _node(tree, "ShaderNodeVectorMath", operation=operation)
    for socket, value in zip(node.inputs, (a, b)):
        if isinstance(value, bpy.types.NodeSocket):
            tree.links.new(value, socket)
        else:
            socket.default_value = value
    return node.outputs["Value" if operation == "DISTANCE" else "Vector"]


def _smooth_ramp(tree, value, start, end, *, down=False):
    node = _node(tree, "ShaderNodeMapRange", interpolation_type="SMOOTHSTEP")
    node.inputs["From Min"].default_value, node.inputs["From Max"].default_value = start, end
    if down:
        node.inputs["To Min"].default_value, node.inputs["To Max"].default_value = 1.0, 0.0
    tree.links.new(value, node.inputs["Value"])
    return node.outputs["Result"]


def _clamped(tree, value, low, high):
    node = _node(tree, "ShaderNodeClamp")
    tree.links.new(value, node.inputs["Value"])
    node.inputs["Min"].default_value, node.inputs["Max"].default_value = low, high
    return node.outputs[0]


def _cell(tree, value, cell_size):
    """The grid line nearest a coordinate, as an integer."""
    scaled = _node(tree, "ShaderNodeMath", operation="DIVIDE")
    tree.links.new(value, scaled.inputs[0])
    scaled.inputs[1].default_value = cell_size
    whole = _node(tree, "FunctionNodeFloatToInt", rounding_mode="ROUND")
    tree.links.new(scaled.outputs[0], whole.inputs[0])
    return whole.outputs[0]


def _edge_height(tree, grid, edge, s, top: float, level: float):
    """The grid's evaluated position at the footprint point ``edge``: by index, the edge vertex there (the ring's
    lines run along the grid's, so it is one), or by a ray straight down where the artist's modifiers changed
    the grid's vertices (their count differs: the index would point elsewhere)."""
    link = tree.links.new
    xyz = _node(tree, "ShaderNodeSeparateXYZ")
    link(edge, xyz.inputs[0])
    index = _node(tree, "FunctionNodeIntegerMath", operation="MULTIPLY_ADD")
    link(_cell(tree, xyz.outputs[1], s.cell_size), index.inputs[0])
    index.inputs[1].default_value = s.cols
    link(_cell(tree, xyz.outputs[0], s.cell_size), index.inputs[2])
    sample = _node(tree, "GeometryNodeSampleIndex", data_type="FLOAT_VECTOR", domain="POINT")
    link(grid, sample.inputs["Geometry"])
    link(_node(tree, "GeometryNodeInputPosition").outputs[0], sample.inputs["Value"])
    link(index.outputs[0], sample.inputs["Index"])
    above = _node(tree, "ShaderNodeCombineXYZ")
    link(xyz.outputs[0], above.inputs[0])
    link(xyz.outputs[1], above.inputs[1])
    above.inputs[2].default_value = top
    ray = _node(tree, "GeometryNodeRaycast")
    link(grid, ray.inputs["Target Geometry"])
    link(above.outputs[0], ray.inputs["Source Position"])
    ray.inputs["Ray Direction"].default_value = (0.0, 0.0, -1.0)
    ray.inputs["Ray Length"].default_value = 4.0 * (top - level) + 1e3
    count = _node(tree, "GeometryNodeAttributeDomainSize", component="MESH")
    link(grid, count.inputs[0])
    same = _node(tree, "FunctionNodeCompare", data_type="INT", operation="EQUAL")
    a, b = [socket for socket in same.inputs if socket.enabled][:2]  # 4.x keeps every type's inputs, 5.x two
    link(count.outputs["Point Count"], a)
    b.default_value = s.rows * s.cols
    pick = _node(tree, "GeometryNodeSwitch", input_type="VECTOR")
    link(same.outputs[0], pick.inputs["Switch"])
    link(ray.outputs["Hit Position"], pick.inputs["False"])
    link(sample.outputs[0], pick.inputs["True"])
    return pick.outputs[0]


def seam_tree(grid_ob, level: float, top: float):
    """Geometry Nodes: each ring point's height goes smoothly (over :data:`SEAM` metres) from the grid's
    evaluated height at the nearest point of its edge to the open sea (``level`` plus the Ocean's waves, faded
    out far away where the ring's vertices are too sparse for them). At the edge itself the ring takes the
    grid's own vertex heights, every frame. ``top`` is above every height of the grid's, and only a little (a
    float32 hit height far up would lose its millimetres): where the fallback ray starts."""
    s = grid_ob.swell
    # found by its owner, as the objects are: renamed, it is still replaced; an artist's group of that name stays
    for old in [g for g in bpy.data.node_groups if g.get(OWNER) == grid_ob.name and g.get(ROLE) == "Seam"]:
        bpy.data.node_groups.remove(old)
    tree = bpy.data.node_groups.new(f"{grid_ob.name} Swell Seam", "GeometryNodeTree")
    tree[OWNER], tree[ROLE] = grid_ob.name, "Seam"
    tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    link = tree.links.new
    gin, gout = _node(tree, "NodeGroupInput"), _node(tree, "NodeGroupOutput")
    grid = _node(tree, "GeometryNodeObjectInfo", transform_space="RELATIVE")
    grid.inputs["Object"].default_value = grid_ob
    pos = _node(tree, "GeometryNodeInputPosition").outputs[0]
    xyz = _node(tree, "ShaderNodeSeparateXYZ")
    link(pos, xyz.inputs[0])
    # the nearest point of the grid's footprint (a rectangle from the origin), a hair inside for the ray
    inset = 1e-4 * s.cell_size
    width, depth = (s.cols - 1) * s.cell_size, (s.rows - 1) * s.cell_size
    edge = _node(tree, "ShaderNodeCombineXYZ")
    link(_clamped(tree, xyz.outputs[0], inset, width - inset), edge.inputs[0])
    link(_clamped(tree, xyz.outputs[1], inset, depth - inset), edge.inputs[1])
    at_edge = _edge_height(tree, grid.outputs["Geometry"], edge.outputs[0], s, top, level)
    span = _vector_math(tree, "DISTANCE", _vector_math(tree, "MULTIPLY", edge.outputs[0], (1.0, 1.0, 0.0)),
                        _vector_math(tree, "MULTIPLY", pos, (1.0, 1.0, 0.0)))
    to_sea = _smooth_ramp(tree, span, 0.0, SEAM)
    waves = _smooth_ramp(tree, span, OCEAN_FADE, 4.0 * OCEAN_FADE, down=True)
    hit = _node(tree, "ShaderNodeSeparateXYZ")
    link(at_edge, hit.inputs[0])
    sea = _node(tree, "ShaderNodeMath", operation="MULTIPLY_ADD")
    link(xyz.outputs[2], sea.inputs[0])
    link(waves, sea.inputs[1])
    sea.inputs[2].default_value = level
    mix = _node(tree, "ShaderNodeMix", data_type="FLOAT")
    link(to_sea, mix.inputs["Factor"])
    link(hit.outputs[2], mix.inputs[2])
    link(sea.outputs[0], mix.inputs[3])
    out = _node(tree, "ShaderNodeCombineXYZ")
    link(xyz.outputs[0], out.inputs[0])
    link(xyz.outputs[1], out.inputs[1])
    link(mix.outputs[0], out.inputs[2])
    move = _node(tree, "GeometryNodeSetPosition")
    link(gin.outputs[0], move.inputs["Geometry"])
    link(out.outputs[0], move.inputs["Position"])
    link(move.outputs[0], gout.inputs[0])
    return tree


def add_seabed(context, grid_ob, *, shore_x: float, travel: int, floor: float, material, slope: float = 0.04,
               reach: float = 6000.0):
    """A plane at height ``floor`` (grid-local) where the camera stands (``shore_x``), sloping down seawards
    (against ``travel``) by ``slope``, out to ``reach`` metres."""
    s = grid_ob.swell
    middle = (s.rows - 1) * s.cell_size / 2
    near, far = shore_x + travel * 40.0, shore_x - travel * reach
    ys = (middle - reach, middle + reach)
    co = np.array([(x, y, floor - slope * travel * (shore_x - x)) for y in ys for x in (near, far)], np.float32)
    quad = np.array([[0, 1, 3, 2]] if travel < 0 else [[0, 2, 3, 1]], np.int32)  # normal up either way
    bed = shot_object(context, grid_ob, "Seabed", mesh_from(f"{grid_ob.name} Seabed", co, quad))
    follow(bed, grid_ob)
    bed.data.materials.append(material)
    return bed

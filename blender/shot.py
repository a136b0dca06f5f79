"""The shot around the grid: water material, camera, sun and sky (bpy side)."""

import math

import bpy
import numpy as np
from mathutils import Vector

from .grid_data import source_heights

MATERIAL = "Swell Water"


def water_material(name, *, foam_from, foam_full):
    """Principled water whose base colour turns to foam where the vertex is high (animates with the keys)."""
    mat = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    if bpy.app.version < (5, 0, 0):  # always node-based from 5.0 on (the switch is deprecated there)
        mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
    geo = nt.nodes.new("ShaderNodeNewGeometry")
    sep = nt.nodes.new("ShaderNodeSeparateXYZ")
    ramp = nt.nodes.new("ShaderNodeMapRange")
    mix = nt.nodes.new("ShaderNodeMix")
    mix.data_type = "RGBA"
    ramp.inputs["From Min"].default_value = foam_from
    ramp.inputs["From Max"].default_value = max(foam_full, foam_from + 1e-3)
    mix.inputs[6].default_value = (0.02, 0.12, 0.16, 1.0)
    mix.inputs[7].default_value = (0.9, 0.93, 0.95, 1.0)
    bsdf.inputs["Roughness"].default_value = 0.08
    bsdf.inputs["IOR"].default_value = 1.333
    nt.links.new(geo.outputs["Position"], sep.inputs[0])
    nt.links.new(sep.outputs["Z"], ramp.inputs["Value"])
    nt.links.new(ramp.outputs["Result"], mix.inputs["Factor"])
    nt.links.new(mix.outputs[2], bsdf.inputs["Base Color"])
    nt.links.new(ramp.outputs["Result"], bsdf.inputs["Roughness"])
    nt.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    return mat


def add_camera(context, grid_ob, width, depth):
    scene = context.scene
    cam = bpy.data.objects.get("Swell Camera")
    if cam is None:
        cam = bpy.data.objects.new("Swell Camera", bpy.data.cameras.new("Swell Camera"))
        scene.collection.objects.link(cam)
    mw = grid_ob.matrix_world
    # looking along +x (the wave's travel) from behind it, low over the water
    centre = mw @ Vector((width * 0.55, depth * 0.5, 0.0))
    cam.location = centre + Vector((-0.75 * width, -0.15 * depth, 0.18 * width))
    direction = centre - cam.location
    cam.rotation_euler = direction.to_track_quat("-Z", "Y").to_euler()
    cam.data.lens = 30
    scene.camera = cam


def add_sun(context):
    sun = bpy.data.objects.get("Swell Sun")
    if sun is None:
        sun = bpy.data.objects.new("Swell Sun", bpy.data.lights.new("Swell Sun", "SUN"))
        context.scene.collection.objects.link(sun)
    sun.data.energy = 3.0
    sun.rotation_euler = (math.radians(50), math.radians(10), math.radians(-30))


def add_sky(context):
    world = context.scene.world or bpy.data.worlds.new("Swell World")
    context.scene.world = world
    if bpy.app.version < (5, 0, 0):
        world.use_nodes = True
    bg = world.node_tree.nodes.get("Background")
    if bg is not None:
        bg.inputs["Color"].default_value = (0.45, 0.6, 0.8, 1.0)
        bg.inputs["Strength"].default_value = 0.8


def setup_shot(context, ob) -> None:
    """Water material with foam on the crests, a low coastal camera, a sun, a sky; Cycles on the CPU."""
    s = ob.swell
    heights = source_heights(ob)
    lo, hi = float(np.percentile(heights, 50)), float(heights.max())
    mat = water_material(f"{ob.name} {MATERIAL}", foam_from=lo + 0.55 * (hi - lo), foam_full=hi * s.height_scale)
    if ob.data.materials:
        ob.data.materials[0] = mat
    else:
        ob.data.materials.append(mat)
    width, depth = (s.cols - 1) * s.cell_size, (s.rows - 1) * s.cell_size
    add_camera(context, ob, width, depth)
    add_sun(context)
    add_sky(context)
    scene = context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.samples = 32
    scene.cycles.device = "CPU"

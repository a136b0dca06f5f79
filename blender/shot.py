"""The shot around the grid: water material, camera, sun and sky (bpy side)."""

import math

import bpy
from mathutils import Vector

from ..swell_addon import FRAME_DATA_BYTES_PER_CELL, check_memory
from .frame_data import foam_video, write_frame_data
from .grid_data import key_heights
from .image_frames import uses_images

MATERIAL = "Swell Water"


def water_material(name):
    """Principled water turning to white, rough foam where the grid's ``foam`` attribute says (see
    frame_data.py: on the crests, with a fading trail), so it animates with the shot and needs no Python."""
    mat = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    if bpy.app.version < (5, 0, 0):  # always node-based from 5.0 on (the switch is deprecated there)
        mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
    foam = nt.nodes.new("ShaderNodeAttribute")
    foam.attribute_type, foam.attribute_name = "GEOMETRY", "foam"
    rough = nt.nodes.new("ShaderNodeMapRange")
    rough.inputs["To Min"].default_value, rough.inputs["To Max"].default_value = 0.08, 0.7
    mix = nt.nodes.new("ShaderNodeMix")
    mix.data_type = "RGBA"
    mix.inputs[6].default_value = (0.02, 0.12, 0.16, 1.0)
    mix.inputs[7].default_value = (0.9, 0.93, 0.95, 1.0)
    bsdf.inputs["IOR"].default_value = 1.333
    nt.links.new(foam.outputs["Fac"], mix.inputs["Factor"])
    nt.links.new(foam.outputs["Fac"], rough.inputs["Value"])
    nt.links.new(mix.outputs[2], bsdf.inputs["Base Color"])
    nt.links.new(rough.outputs["Result"], bsdf.inputs["Roughness"])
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


WORLD = "swell_world"  # custom property: a world the add-on made


def add_sky(context) -> bool:
    """A plain sky on a world of the add-on's own, made the scene's world. A world the add-on did not make is
    not changed: it gets a fake user, so it stays in the file for the artist to switch back to (True then)."""
    scene = context.scene
    previous = scene.world
    kept = previous is not None and not previous.get(WORLD)
    if kept:
        previous.use_fake_user = True
    world = previous if previous is not None and not kept else None
    world = world or next((w for w in bpy.data.worlds if w.get(WORLD)), None) or bpy.data.worlds.new("Swell World")
    world[WORLD] = True
    scene.world = world
    if bpy.app.version < (5, 0, 0):
        world.use_nodes = True
    bg = world.node_tree.nodes.get("Background")
    if bg is not None:
        bg.inputs["Color"].default_value = (0.45, 0.6, 0.8, 1.0)
        bg.inputs["Strength"].default_value = 0.8
    return kept


def setup_shot(context, ob) -> bool:
    """Water material with foam on the crests, a low coastal camera, a sun, a sky; Cycles on the CPU.

    Returns whether the scene had a world of the artist's (kept unchanged, with a fake user)."""
    s = ob.swell
    check_memory((s.frames, s.rows, s.cols), bytes_per_cell=FRAME_DATA_BYTES_PER_CELL, what="shot's foam")
    if not uses_images(ob):  # an image sequence carries its own foam and velocity
        # first: if the keys cannot be read, nothing has changed
        write_frame_data(context, ob, key_heights(ob), foam_video(ob))
    mat = water_material(f"{ob.name} {MATERIAL}")
    if ob.data.materials:
        ob.data.materials[0] = mat
    else:
        ob.data.materials.append(mat)
    width, depth = (s.cols - 1) * s.cell_size, (s.rows - 1) * s.cell_size
    add_camera(context, ob, width, depth)
    add_sun(context)
    kept = add_sky(context)
    scene = context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.samples = 32
    scene.cycles.device = "CPU"
    return kept

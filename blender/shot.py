"""The shot around the grid (bpy side): a shoreline camera on the wave, the sea to the horizon, a physical
sky with a sun that lights the wave's face, the water and sand materials; Cycles on the CPU.

The sea itself is in shot_sea.py, the materials in shot_material.py, the numbers (the camera's pose, the
ring's mesh) in the core's framing.py.
"""

import math

import bpy
import numpy as np
from mathutils import Euler, Matrix, Vector

from ..swell_addon import FRAME_DATA_BYTES_PER_CELL, camera_pose, check_memory, frame_wave, robust_std
from . import cache
from .frame_data import foam_video, write_frame_data
from .grid_data import dry_land, key_heights
from .image_frames import uses_images
from .shot_material import sand_material, water_material
from .shot_sea import add_ocean_ring, add_seabed, new_owned, owned
from .storage import stored_frame

MATERIAL = "Swell Water"
LENS, SENSOR = 35.0, 36.0  # a 35 mm lens on a full-frame sensor: a camera operator's shoreline wide shot
SUN_ELEVATION, SUN_SIDE = 45.0, 60.0  # degrees: behind the camera and this far to its side, lighting the face
EDGE_BAND = 0.08  # the share of the grid at each edge whose small waves the ocean ring matches


def hero_frame(ob) -> int:
    """The scene frame the shot is framed on: where the bend completes (the wave on the drawn curve)."""
    s = ob.swell
    return s.frame_start + min(max(s.deform_frames, 0), max(s.frames - 1, 0))


def frame_heights(ob, frame: int) -> np.ndarray:
    """What the grid shows at a scene frame, ``(H, W)`` in scene units, from either storage (not the evaluated
    mesh: the artist's own modifiers may change its vertices)."""
    s = ob.swell
    return stored_frame(ob, min(max(frame - s.frame_start, 0), s.frames - 1)) * np.float32(s.height_scale)


def moved_crest(ob, frame: int, later: int):
    """The moved wave's crest line at two scene frames, each ``(H,)`` columns (or None, None)."""
    data = cache.load(ob)
    if not ob.swell.baked or "moved" not in data or "out_skeleton_lines" not in data:
        return None, None
    ids = list(np.asarray(data["out_skeleton_ids"]))
    moved = int(np.asarray(data["moved"]))
    if moved not in ids:
        return None, None
    lines = np.asarray(data["out_skeleton_lines"])[ids.index(moved)]
    first = ob.swell.frame_start
    pick = [lines[min(max(f - first, 0), lines.shape[0] - 1)] for f in (frame, later)]
    return pick[0], pick[1]


def small_wave_std(height: np.ndarray) -> float:
    """The robust spread of the heights near the grid's edges (what the ring must continue)."""
    rows, cols = height.shape
    br, bc = max(1, int(rows * EDGE_BAND)), max(1, int(cols * EDGE_BAND))
    band = np.concatenate([height[:br].ravel(), height[-br:].ravel(), height[:, :bc].ravel(),
                           height[:, -bc:].ravel()])
    return robust_std(band)


def add_camera(context, grid_ob, framing):
    scene = context.scene
    cam = owned("scene", "Camera")
    if cam is None or cam.type != "CAMERA":  # never the artist's camera, whatever its name
        cam = new_owned(context, "Swell Camera", bpy.data.cameras.new("Swell Camera"), "scene", "Camera")
    cam.data.lens, cam.data.sensor_width, cam.data.sensor_fit = LENS, SENSOR, "HORIZONTAL"
    cam.data.clip_end = 20000.0  # the sea reaches the horizon
    aspect = scene.render.resolution_x * scene.render.pixel_aspect_x / max(
        scene.render.resolution_y * scene.render.pixel_aspect_y, 1e-9)
    location, rotation, _ = camera_pose(framing, lens=LENS, sensor=SENSOR, aspect=aspect)
    cam.matrix_world = grid_ob.matrix_world @ Matrix.Translation(location) @ Euler(rotation).to_matrix().to_4x4()
    scene.camera = cam
    return cam


def sun_direction(grid_ob, travel: int) -> Vector:
    """Towards the sun, in world space: behind the camera (which looks against the wave's travel), to its side."""
    e, a = math.radians(SUN_ELEVATION), math.radians(SUN_SIDE)
    local = Vector((travel * math.cos(a) * math.cos(e), math.sin(a) * math.cos(e), math.sin(e)))
    return (grid_ob.matrix_world.to_3x3() @ local).normalized()


def add_sun(context, direction: Vector):
    sun = owned("scene", "Sun")
    if sun is None or sun.type != "LIGHT" or sun.data.type != "SUN":
        sun = new_owned(context, "Swell Sun", bpy.data.lights.new("Swell Sun", "SUN"), "scene", "Sun")
    sun.data.energy = 4.0
    sun.data.angle = math.radians(1.5)  # a little wider than the real sun: fewer fireflies in the glitter
    sun.rotation_euler = direction.to_track_quat("Z", "Y").to_euler()  # a sun lamp shines along its -Z


WORLD = "swell_world"  # custom property: a world the add-on made


SKY = {"altitude": 2.0, "air_density": 1.0, "dust_density": 0.2, "aerosol_density": 0.2, "ozone_density": 3.0}
SKY_STRENGTH = 0.25


def add_sky(context, sun: Vector) -> bool:
    """A physical sky (Nishita; 5.x: multiple scattering) with its sun where the sun lamp is, on a world of the
    add-on's own, made the scene's world. A world the add-on did not make is not changed: it gets a fake
    user, so it stays in the file for the artist to switch back to (True then)."""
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
    nt = world.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputWorld")
    bg = nt.nodes.new("ShaderNodeBackground")
    sky = nt.nodes.new("ShaderNodeTexSky")
    kinds = [item.identifier for item in sky.bl_rna.properties["sky_type"].enum_items]
    sky.sky_type = "NISHITA" if "NISHITA" in kinds else "MULTIPLE_SCATTERING"
    sky.sun_disc = False  # the sun lamp is the sun: the same light in Cycles and EEVEE
    sky.sun_elevation = math.asin(max(min(sun.z, 1.0), -1.0))
    sky.sun_rotation = math.atan2(sun.y, sun.x) - math.pi / 2  # the sky's sun is at +y for rotation 0
    for key, value in SKY.items():
        if hasattr(sky, key):  # dust is "aerosol" from 5.0 on
            setattr(sky, key, value)
    bg.inputs["Strength"].default_value = SKY_STRENGTH
    nt.links.new(sky.outputs["Color"], bg.inputs["Color"])
    nt.links.new(bg.outputs["Background"], out.inputs["Surface"])
    return kept


LAND = "swell_land"  # point attribute: 1 on cells the data flags as dry land (sand in the water material)


def mark_land(ob, land) -> None:
    """The grid's ``swell_land`` attribute from its data's dry land ``land`` (:func:`dry_land`; cells dry in most
    frames); none without."""
    attrs = ob.data.attributes
    if attrs.get(LAND) is not None:
        attrs.remove(attrs[LAND])
    if land is None:
        return
    if land.ndim == 3:
        land = land.mean(axis=0) > 0.5
    attrs.new(LAND, "FLOAT", "POINT").data.foreach_set("value", land.astype(np.float32).ravel())


def render_settings(scene) -> None:
    """Cycles on the CPU, a few dozen samples with the denoiser; EEVEE set to refract like Cycles."""
    scene.render.engine = "CYCLES"
    c = scene.cycles
    c.device, c.samples, c.use_denoising = "CPU", 32, True
    c.caustics_reflective = c.caustics_refractive = False  # the water lets shadow rays through instead
    c.max_bounces, c.diffuse_bounces, c.glossy_bounces, c.transmission_bounces = 8, 2, 4, 8
    c.volume_bounces, c.transparent_max_bounces = 0, 8
    if hasattr(scene.eevee, "use_raytracing"):
        scene.eevee.use_raytracing = True
    try:
        scene.view_settings.look = "AgX - Punchy"  # saturated, as a photographer grades a sea
    except TypeError:  # a studio's own colour config without AgX's looks: its default stays
        pass


def setup_shot(context, ob, progress=None) -> bool:
    """The whole shot (module doc) for the grid ``ob``; Cycles on the CPU. ``progress(fraction)`` follows it.

    Returns whether the scene had a world of the artist's (kept unchanged, with a fake user)."""
    progress = progress or (lambda fraction: None)
    s = ob.swell
    check_memory((s.frames, s.rows, s.cols), bytes_per_cell=FRAME_DATA_BYTES_PER_CELL, what="shot's foam")
    # everything read first: if the frames cannot be read, nothing has changed
    hero = hero_frame(ob)
    height = frame_heights(ob, hero)
    line, later = moved_crest(ob, hero, hero + 4)
    framing = frame_wave(height, s.cell_size, line, later)
    land = dry_land(ob)
    progress(0.1)
    if not uses_images(ob):  # an image sequence carries its own foam and velocity
        write_frame_data(context, ob, key_heights(ob), foam_video(ob))
    progress(0.6)
    mark_land(ob, land)
    water = water_material(f"{ob.name} {MATERIAL}")
    if ob.data.materials:
        ob.data.materials[0] = water
    else:
        ob.data.materials.append(water)
    cam = add_camera(context, ob, framing)
    sun = sun_direction(ob, framing.travel)
    add_sun(context, sun)
    kept = add_sky(context, sun)
    progress(0.7)
    relief = float(np.ptp(height))
    add_ocean_ring(context, ob, level=framing.level, top=float(height.max()) + max(20.0, 10.0 * relief),
                   travel=framing.travel, small_wave_std=small_wave_std(height), material=water)
    shore = (ob.matrix_world.inverted() @ cam.matrix_world.translation).x
    floor = framing.level - max(2.5, 1.5 * (framing.level - framing.trough) + 1.0)  # below every trough
    add_seabed(context, ob, shore_x=shore, travel=framing.travel, floor=floor,
               material=sand_material(f"{ob.name} Swell Sand"))
    render_settings(context.scene)
    progress(1.0)
    return kept

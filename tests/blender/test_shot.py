"""Set Up Shot: what a person sees in the render — a sea to the horizon under a brighter sky, the wave framed,
foam where the crest is, no grid edge, dry land as sand — on both storages."""

import bpy
import numpy as np
import pytest
from blender_helpers import addon_module, evaluated_co, point_attribute
from bpy_extras.object_utils import world_to_camera_view
from mathutils import Vector
from scipy import ndimage as ndi

SIZE = (160, 90)
HERO = 7  # the sample grid starts at frame 1 and bends over 6 frames


@pytest.fixture(params=["SHAPE_KEYS", "IMAGE_SEQUENCE"])
def shot(sample_grid, request):
    ob = sample_grid
    s = ob.swell
    s.storage, s.target_source, s.deform_frames = request.param, "FORMULA", 6
    assert bpy.ops.swell.synthesize() == {"FINISHED"}
    assert bpy.ops.swell.setup_shot() == {"FINISHED"}
    return ob


def _render(tmp_path, name, frame, *, transparent=False):
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = SIZE
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = transparent
    scene.cycles.samples, scene.cycles.seed, scene.cycles.use_denoising = 8, 0, False
    scene.cycles.use_adaptive_sampling = False
    scene.render.image_settings.color_mode = "RGBA"
    scene.frame_set(frame)
    scene.render.filepath = str(tmp_path / f"{name}.png")
    bpy.ops.render.render(write_still=True)
    img = bpy.data.images.load(scene.render.filepath)
    px = np.empty(len(img.pixels), np.float32)
    img.pixels.foreach_get(px)
    bpy.data.images.remove(img)
    return np.flipud(px.reshape(SIZE[1], SIZE[0], 4))  # top row first


def _pixels(points):
    """Pixel (row from the top, column) of world points in the scene camera, and whether each is in front."""
    scene = bpy.context.scene
    ndc = np.array([tuple(world_to_camera_view(scene, scene.camera, Vector(p))) for p in points])
    return (1 - ndc[:, 1]) * SIZE[1], ndc[:, 0] * SIZE[0], ndc[:, 2] > 0


def _moved_line(ob):
    """The moved wave's crest columns per row at the hero frame, as the last synthesis cached them."""
    data = addon_module("blender.cache").load(ob)
    ids = list(np.asarray(data["out_skeleton_ids"]))
    return np.asarray(data["out_skeleton_lines"])[ids.index(int(data["moved"]))][HERO - ob.swell.frame_start]


def _horizon_row():
    cam = bpy.context.scene.camera
    ahead = cam.matrix_world.to_3x3() @ Vector((0, 0, -1))
    ahead.z = 0
    far = cam.matrix_world.translation + ahead.normalized() * 1e5
    far.z = 0
    row, _, _ = _pixels([far])
    return float(row[0])


def test_the_sea_reaches_the_horizon_on_the_upper_third_under_a_brighter_sky(shot, tmp_path):
    horizon = _horizon_row()
    assert SIZE[1] * 0.28 <= horizon <= SIZE[1] * 0.38  # the horizon on the upper third line
    alpha = _render(tmp_path, "alpha", HERO, transparent=True)[..., 3]
    below = int(np.ceil(horizon)) + 1
    # every pixel under the horizon is water (grid or ring): no background between the water and the horizon
    assert alpha[below:].min() > 0.99, np.argwhere(alpha[below:] <= 0.99)[:5]
    assert alpha[: int(horizon) - 1].max() < 0.01  # and only sky above it
    rgb = _render(tmp_path, "shot", HERO)[..., :3]
    sky, water = rgb[: int(horizon) - 1].mean(), rgb[below:].mean()
    assert sky > water + 0.05, (sky, water)
    sea = rgb[below:].reshape(-1, 3).mean(axis=0)
    assert sea[2] > sea[0] and sea[1] > sea[0]  # blue-green water, not grey


def test_foam_in_the_render_lies_on_the_crest(shot, tmp_path):
    ob = shot
    with_foam = _render(tmp_path, "foam", HERO)[..., :3]
    foam = [n for n in ob.data.materials[0].node_tree.nodes
            if n.bl_idname == "ShaderNodeAttribute" and n.attribute_name == "foam"]
    for node in foam:
        node.attribute_name = "no foam"  # the same shot with foam 0 everywhere
    try:
        without = _render(tmp_path, "no_foam", HERO)[..., :3]
    finally:
        for node in foam:
            node.attribute_name = "foam"
    # whiter with foam than without, beyond the path tracer's noise (a 3x3 median of each render)
    lift = ndi.median_filter(with_foam, size=(3, 3, 1)) - ndi.median_filter(without, size=(3, 3, 1))
    foam_px = lift.min(axis=-1) > 0.1
    assert foam_px.sum() >= 15, foam_px.sum()  # the crest's foam shows
    mw = ob.matrix_world
    local = evaluated_co(ob, HERO)
    foamy = point_attribute(ob, HERO, "foam", 1) > 0.25
    rows, cols, front = _pixels([mw @ Vector(p) for p in local[foamy]])
    near = np.zeros(SIZE[::-1], bool)
    ok = front & (rows >= 0) & (rows < SIZE[1]) & (cols >= 0) & (cols < SIZE[0])
    near[rows[ok].astype(int), cols[ok].astype(int)] = True
    near = ndi.binary_dilation(near, iterations=2)
    assert (foam_px & near).sum() >= 0.9 * foam_px.sum()  # white where the data's foam is, nowhere else
    # and that foam is the moved crest's: most foam pixels within a few pixels of its projected line
    s = ob.swell
    line = _moved_line(ob)
    r = np.flatnonzero(np.isfinite(line))
    z = local.reshape(s.rows, s.cols, 3)[r, np.rint(line[r]).astype(int), 2]
    crow, ccol, _ = _pixels([mw @ Vector((c * s.cell_size, y * s.cell_size, h)) for y, c, h in zip(r, line[r], z)])
    fy, fx = np.nonzero(foam_px)
    dist = np.hypot(fy[:, None] - crow[None], fx[:, None] - ccol[None]).min(axis=1)
    assert np.median(dist) <= 0.05 * SIZE[0], np.median(dist)


def test_the_camera_frames_the_moved_crest(shot):
    ob = shot
    s = ob.swell
    line = _moved_line(ob)
    r = np.flatnonzero(np.isfinite(line))
    points = [ob.matrix_world @ Vector((c * s.cell_size, y * s.cell_size, 0.0)) for y, c in zip(r, line[r])]
    rows, cols, front = _pixels(points)
    inside = front & (cols >= 0) & (cols < SIZE[0]) & (rows > _horizon_row()) & (rows < SIZE[1])
    assert inside.mean() >= 0.5  # most of the crest is in the picture, below the horizon
    mid = np.median(cols[inside])
    assert 0.2 * SIZE[0] <= mid <= 0.8 * SIZE[0]


def _ring_at_grid_edge(ob, ring, frame, grid):
    """The ring's evaluated heights at the grid's edge vertices, and those vertices' own heights."""
    s = ob.swell
    edge = np.concatenate([grid[0], grid[-1], grid[:, 0], grid[:, -1]])
    sea = evaluated_co(ring, frame)
    key = lambda xy: np.rint(xy / (s.cell_size / 4)).astype(np.int64)  # noqa: E731
    at = {tuple(k): z for k, z in zip(key(sea[:, :2]), sea[:, 2])}
    return np.array([at[tuple(k)] for k in key(edge[:, :2])]), edge[:, 2], sea


def test_the_ocean_meets_the_grid_at_its_edge_and_continues_its_small_waves(shot):
    ob = shot
    s = ob.swell
    ring = bpy.data.objects[f"{ob.name} Ocean"]
    for frame in (2, HERO, 12):
        grid = evaluated_co(ob, frame).reshape(s.rows, s.cols, 3)
        meet, edge, sea = _ring_at_grid_edge(ob, ring, frame, grid)
        np.testing.assert_allclose(meet, edge, atol=1e-3)  # no step at the seam, every frame
    d = np.hypot(np.maximum(np.maximum(-sea[:, 0], sea[:, 0] - (s.cols - 1) * s.cell_size), 0),
                 np.maximum(np.maximum(-sea[:, 1], sea[:, 1] - (s.rows - 1) * s.cell_size), 0))
    open_sea = sea[(d > 15) & (d < 60), 2]
    spread = 1.4826 * np.median(np.abs(open_sea - np.median(open_sea)))
    band = addon_module("blender.shot").small_wave_std(grid[..., 2])
    assert 0.5 * band <= spread <= 2.0 * band, (spread, band)  # its waves as tall as the grid's near its edge
    assert abs(np.median(open_sea) - np.median(grid[..., 2])) < 0.25 * np.ptp(grid[..., 2])  # and at its level


def test_the_ocean_still_meets_a_grid_the_artist_subdivided(shot):
    # the seam finds each edge vertex by its index; on a grid with more vertices it casts a ray down instead
    ob = shot
    s = ob.swell
    ring = bpy.data.objects[f"{ob.name} Ocean"]
    grid = evaluated_co(ob, HERO).reshape(s.rows, s.cols, 3)
    subdivide = ob.modifiers.new("their subdivision", "SUBSURF")
    subdivide.subdivision_type, subdivide.levels = "SIMPLE", 1  # keeps the edge vertices where they were
    meet, edge, _ = _ring_at_grid_edge(ob, ring, HERO, grid)
    np.testing.assert_allclose(meet, edge, atol=1e-3)


def test_the_sea_goes_where_the_grid_is_moved(shot):
    ob = shot
    s = ob.swell
    ring = bpy.data.objects[f"{ob.name} Ocean"]
    ob.location = (5.0, -3.0, 0.5)
    ob.rotation_euler = (0.0, 0.0, 0.3)
    grid = evaluated_co(ob, HERO).reshape(s.rows, s.cols, 3)
    meet, edge, _ = _ring_at_grid_edge(ob, ring, HERO, grid)  # grid-local both: the ring is the grid's child
    np.testing.assert_allclose(meet, edge, atol=1e-3)
    assert (ring.matrix_world.translation - ob.matrix_world.translation).length < 1e-6


def test_setting_up_again_rebuilds_the_sea_and_leaves_the_artists_objects_alone(sample_grid):
    ob = sample_grid
    scene = bpy.context.scene
    theirs = bpy.data.objects.new(f"{ob.name} Seabed", bpy.data.meshes.new("theirs"))
    camera = bpy.data.objects.new("Swell Camera", bpy.data.cameras.new("their camera"))
    for o in (theirs, camera):
        scene.collection.objects.link(o)
    camera.location = (1.0, 2.0, 3.0)
    their_material = bpy.data.materials.new(f"{ob.name} Swell Water")
    their_material.diffuse_color = (1.0, 0.0, 0.0, 1.0)
    their_group = bpy.data.node_groups.new(f"{ob.name} Swell Seam", "GeometryNodeTree")
    assert bpy.ops.swell.setup_shot() == {"FINISHED"}
    bpy.data.node_groups[[g.get("swell_shot") for g in bpy.data.node_groups].index(ob.name)].name = "renamed"
    assert bpy.ops.swell.setup_shot() == {"FINISHED"}
    owned = [o for o in bpy.data.objects if o.get("swell_shot") == ob.name]
    assert sorted(o.name.split(" ")[-1].split(".")[0] for o in owned) == ["Ocean", "Seabed"]
    assert theirs.get("swell_shot") is None and len(theirs.data.vertices) == 0
    cameras = [o for o in bpy.data.objects if o.type == "CAMERA"]
    assert len(cameras) == 2 and scene.camera is not camera and tuple(camera.location) == (1.0, 2.0, 3.0)
    assert ob.data.materials[0] is not their_material and tuple(their_material.diffuse_color) == (1, 0, 0, 1)
    assert their_material.node_tree is None or not any(n.bl_idname == "ShaderNodeVolumeAbsorption"
                                                       for n in their_material.node_tree.nodes)
    assert len([m for m in bpy.data.meshes if m.name.startswith(f"{ob.name} Ocean")]) == 1  # old ring freed
    seams = [g for g in bpy.data.node_groups if g.get("swell_shot") == ob.name]
    assert len(seams) == 1 and seams[0] is not their_group  # the renamed seam replaced, the artist's group kept
    assert their_group.name == f"{ob.name} Swell Seam" and len(their_group.nodes) == 0


def test_dry_land_in_the_data_is_sand_in_the_shot(empty_scene, tmp_path):
    rng = np.random.default_rng(0)
    heights = rng.normal(0, 0.05, (6, 40, 50)).astype(np.float32)
    land = np.zeros(heights.shape, bool)
    land[:, :, 40:] = True
    heights[land] = 0.0
    path = tmp_path / "coast.npz"
    np.savez(path, heights=heights, cell_size=np.float32(0.5), land=land)
    assert bpy.ops.swell.import_height_fields(filepath=str(path)) == {"FINISHED"}
    ob = bpy.context.active_object
    assert bpy.ops.swell.setup_shot() == {"FINISHED"}
    flag = np.empty(40 * 50, np.float32)
    ob.data.attributes["swell_land"].data.foreach_get("value", flag)
    np.testing.assert_array_equal(flag.reshape(40, 50) > 0.5, land[0])
    nodes = ob.data.materials[0].node_tree.nodes
    assert any(n.bl_idname == "ShaderNodeAttribute" and n.attribute_name == "swell_land" for n in nodes)

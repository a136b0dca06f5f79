"""Exports, the skeleton display, shot setup and the headless .blend path."""

import json
import os
import subprocess
import sys
from pathlib import Path

import bpy
import numpy as np
import pytest
from blender_helpers import addon_module, evaluated_co, point_attribute

from swell_addon.heightfield import load_heights


def synthesized(ob):
    ob.swell.target_source = "FORMULA"
    ob.swell.deform_frames = 6
    assert bpy.ops.swell.synthesize() == {"FINISHED"}
    return addon_module("blender.export").result_heights(ob)


def test_skeleton_object_follows_the_crest(sample_grid):
    assert bpy.ops.swell.extract_skeleton() == {"FINISHED"}
    skel = bpy.data.objects[f"{sample_grid.name} Skeleton"]
    a, b = evaluated_co(skel, 2), evaluated_co(skel, 11)
    shown = (a[:, 2] > -100) & (b[:, 2] > -100)
    assert shown.mean() > 0.6
    assert np.mean(b[shown, 0] - a[shown, 0]) > 0  # the crest travels along +x
    mask = sample_grid.data.attributes["swell_mask"]
    vals = np.empty(len(mask.data), np.float32)
    mask.data.foreach_get("value", vals)
    assert 0 < vals.mean() < 0.5


def test_exr_and_npz_exports_hold_the_result(sample_grid, tmp_path):
    result = synthesized(sample_grid)
    assert bpy.ops.swell.export_heights(directory=str(tmp_path), format="EXR") == {"FINISHED"}
    folder = tmp_path / bpy.path.clean_name(sample_grid.name)
    files = sorted(folder.glob("height_*.exr"))
    assert [f.name for f in files][:2] == ["height_0001.exr", "height_0002.exr"] and len(files) == 12
    np.testing.assert_array_equal(load_heights(folder).heights, result)
    # what is exported is what renders: frame 9 of the files is frame 9 of the evaluated mesh
    shown = evaluated_co(sample_grid, 9)[:, 2].reshape(result.shape[1:])
    np.testing.assert_allclose(load_heights(folder).heights[8], shown, atol=1e-6)
    assert bpy.ops.swell.export_heights(directory=str(tmp_path), format="NPZ") == {"FINISHED"}
    np.testing.assert_array_equal(load_heights(folder.with_suffix(".npz")).heights, result)


def test_pc2_mesh_cache_plays_the_same_shot(sample_grid, tmp_path):
    ob = sample_grid
    result = synthesized(ob)
    before = evaluated_co(ob, 9)
    assert bpy.ops.swell.export_heights(directory=str(tmp_path), format="PC2", use_mesh_cache=True) == {"FINISHED"}
    assert ob.modifiers["Swell Cache"].type == "MESH_CACHE"
    after = evaluated_co(ob, 9)
    np.testing.assert_allclose(after, before, atol=1e-5)
    np.testing.assert_allclose(after[:, 2].reshape(result.shape[1:]), result[8], atol=1e-5)


def test_shot_setup_adds_camera_sun_material_and_keeps_user_objects(sample_grid):
    mine = bpy.data.objects.new("my empty", None)
    bpy.context.scene.collection.objects.link(mine)
    bpy.context.view_layer.objects.active = sample_grid
    assert bpy.ops.swell.setup_shot() == {"FINISHED"}
    scene = bpy.context.scene
    assert scene.camera is not None and scene.camera.name == "Swell Camera"
    assert "Swell Sun" in bpy.data.objects and bpy.data.objects["my empty"] == mine
    mat = sample_grid.data.materials[0]
    assert any(n.type == "BSDF_PRINCIPLED" for n in mat.node_tree.nodes)
    assert scene.render.engine == "CYCLES"


def test_shot_setup_keeps_the_artists_own_world(sample_grid, tmp_path):
    world = bpy.data.worlds.new("artist's world")
    if bpy.app.version < (5, 0, 0):
        world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (1.0, 0.2, 0.1, 1.0)
    bpy.context.scene.world = world
    assert bpy.ops.swell.setup_shot() == {"FINISHED"}
    ours = bpy.context.scene.world
    assert ours != world and ours.name == "Swell World"  # the shot's sky is on a world of its own
    np.testing.assert_allclose(world.node_tree.nodes["Background"].inputs["Color"].default_value,
                               (1.0, 0.2, 0.1, 1.0), atol=1e-6)  # the artist's is unchanged ...
    assert bpy.ops.swell.setup_shot() == {"FINISHED"} and bpy.context.scene.world == ours  # (one, reused)
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "shot.blend"))
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "shot.blend"))
    assert "artist's world" in bpy.data.worlds  # ... and still in the file, for the artist to switch back to


def test_headless_synthesize_on_a_saved_blend(sample_grid, tmp_path):
    ob = sample_grid
    ob.swell.target_source = "FORMULA"
    ob.swell.deform_frames = 5
    name = ob.name
    path = tmp_path / "scene.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    # what `blender -b scene.blend --python-expr "import bpy; bpy.ops.swell.synthesize()"` runs
    assert bpy.context.active_object.name == name
    before = evaluated_co(bpy.data.objects[name], 10)
    assert bpy.ops.swell.synthesize() == {"FINISHED"}
    after = evaluated_co(bpy.data.objects[name], 10)
    assert np.abs(after - before).max() > 0.05
    assert (tmp_path / "swell_cache").is_dir()  # the cache moved next to the .blend, relative path
    assert bpy.data.objects[name].swell.cache_path.startswith("//")


def test_lost_cache_after_a_bake_is_a_clear_error_not_a_silent_rebake(sample_grid, tmp_path):
    ob = sample_grid
    synthesized(ob)
    cache = addon_module("blender.cache")
    cache.base_file(ob).unlink()  # as if the .blend moved without its swell_cache folder
    before = addon_module("blender.grid").state_hash(ob)
    with pytest.raises(RuntimeError, match="shape keys hold a result"):
        bpy.ops.swell.synthesize()
    assert addon_module("blender.grid").state_hash(ob) == before


def _render_saved(args, tmp_path):
    """Run render_saved.py in a fresh process with an empty user folder: no add-on installed."""
    script = Path(__file__).with_name("render_saved.py")
    return subprocess.run([sys.executable, str(script), *map(str, args)], capture_output=True, text=True,
                          timeout=600, env={**os.environ, "BLENDER_USER_RESOURCES": str(tmp_path / "user")})


def _stats(r):
    line = next((ln for ln in r.stdout.splitlines() if ln.startswith("RENDER_STATS ")), None)
    assert r.returncode == 0 and line is not None, (r.stderr or r.stdout)[-2000:]
    return json.loads(line.split(" ", 1)[1])


@pytest.fixture
def saved_shot(sample_grid, tmp_path):
    ob = sample_grid
    ob.swell.target_source, ob.swell.deform_frames = "FORMULA", 6
    assert bpy.ops.swell.synthesize() == {"FINISHED"}
    assert bpy.ops.swell.setup_shot() == {"FINISHED"}
    blend = tmp_path / "shot.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    return blend


def test_the_saved_shot_renders_in_cycles_without_the_add_on_as_in_the_session(saved_shot, tmp_path):
    """`blender -b shot.blend -a` on a machine without the add-on: the same frame as rendered in the session."""
    sys.path.insert(0, str(Path(__file__).parent))
    from render_saved import preview_settings, render_frame

    scene = bpy.context.scene
    preview_settings(scene, "CYCLES")
    here = render_frame(scene, 11, tmp_path / "session.png")
    there = np.array(_stats(_render_saved(["CYCLES", saved_shot, tmp_path, 2, 11], tmp_path))["11"]["pixels"])
    assert here.mean() > 0.02 and here.std() > 0.01  # neither black nor uniform
    assert here[:, 2].mean() > here[:, 0].mean()  # blue-green water
    assert np.abs(there - here).mean() < 0.01, np.abs(there - here).mean()
    stats = _stats(_render_saved(["CYCLES", saved_shot, tmp_path, 2], tmp_path))
    assert np.abs(np.array(stats["2"]["pixels"]) - here).mean() > 0.005  # the keys play: frame 2 differs


def test_the_saved_shot_renders_in_eevee_without_the_add_on(saved_shot, tmp_path):
    probe = _render_saved(["--probe-gl"], tmp_path)
    if "GL_OK" not in probe.stdout:  # checked first: only a machine without any GL context skips
        pytest.skip(f"no GL context on this machine: {(probe.stdout + probe.stderr)[-300:]}")
    stats = _stats(_render_saved(["EEVEE", saved_shot, tmp_path, 2, 11], tmp_path))  # must render, then
    a, b = (np.array(stats[f]["pixels"]) for f in ("2", "11"))
    assert stats["2"]["mean"][2] > stats["2"]["mean"][0]  # blue-green water, not a blank or black frame
    assert a.std() > 0.01
    assert max(stats["2"]["bright"], stats["11"]["bright"]) > 0  # foam on the crest
    assert np.abs(a - b).mean() > 0.005  # the shape keys play: the water moves between the frames
    # EEVEE previews what Cycles renders: the same sky and water colours (its own opaque water surface; the
    # water 0.07 apart on 4.5, 0.10 on 5.3)
    cycles = np.array(_stats(_render_saved(["CYCLES", saved_shot, tmp_path, 11], tmp_path))["11"]["pixels"])
    eevee, cycles = (np.flipud(np.asarray(p).reshape(54, 96, 3)) for p in (b, cycles))  # top row first
    for part in (slice(0, 12), slice(30, 54)):  # the sky, and the water under the horizon (row 18)
        gap = np.abs(eevee[part].mean(axis=(0, 1)) - cycles[part].mean(axis=(0, 1))).max()
        assert gap < 0.12, (part, gap)


def _usd_frames(path):
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(path))
    meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    assert len(meshes) == 1, [str(p.GetPath()) for p in meshes]  # the grid alone
    points = UsdGeom.Mesh(meshes[0]).GetPointsAttr()
    return stage, points


def test_usd_export_holds_one_time_sample_per_frame_with_the_result(sample_grid, tmp_path):
    ob = sample_grid
    result = synthesized(ob)
    bpy.ops.object.camera_add()  # another object, selected too: not exported, and still selected after
    cam = bpy.context.active_object
    bpy.context.view_layer.objects.active = ob
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 3, 40  # the artist's range, not the grid's: put back after
    scene.frame_set(5)
    assert bpy.ops.swell.export_heights(directory=str(tmp_path), format="USD") == {"FINISHED"}
    assert cam.select_get() and bpy.context.view_layer.objects.active == ob
    assert (scene.frame_start, scene.frame_end, scene.frame_current) == (3, 40, 5)
    stage, points = _usd_frames(tmp_path / f"{bpy.path.clean_name(ob.name)}.usdc")
    times = points.GetTimeSamples()
    assert [int(t) for t in times] == list(range(ob.swell.frame_start, ob.swell.frame_start + len(result)))
    up = stage.GetMetadata("upAxis")
    for i in (0, 5, len(result) - 1):
        co = np.asarray(points.Get(times[i]), np.float32)
        z = co[:, 2] if up == "Z" else co[:, 1]
        np.testing.assert_allclose(z.reshape(result.shape[1:]), result[i] * ob.swell.height_scale, atol=1e-5)


@pytest.mark.parametrize("storage", ["SHAPE_KEYS", "IMAGE_SEQUENCE"])
def test_alembic_export_plays_the_same_shot_when_imported(sample_grid, tmp_path, storage):
    ob = sample_grid
    ob.swell.storage = storage
    result = synthesized(ob)
    assert bpy.ops.swell.export_heights(directory=str(tmp_path), format="ABC") == {"FINISHED"}
    path = tmp_path / f"{bpy.path.clean_name(ob.name)}.abc"
    first = ob.swell.frame_start
    bpy.ops.wm.read_homefile(use_empty=True)
    assert bpy.ops.wm.alembic_import(filepath=str(path), as_background_job=False) == {"FINISHED"}
    (imported,) = [o for o in bpy.context.scene.objects if o.type == "MESH"]
    for i in (0, 5, len(result) - 1):
        co = evaluated_co(imported, first + i)
        z = co[:, 2].reshape(result.shape[1:])
        np.testing.assert_allclose(z, result[i], atol=1e-5)


def test_a_bat_pack_of_the_saved_shot_renders_elsewhere_without_the_add_on(saved_shot, tmp_path):
    """What a farm does (Flamenco packs with blender-asset-tracer): pack the shot, move the pack, render it in a
    fresh process with no add-on; the same pixels as the original file."""
    import shutil

    import blender_asset_tracer

    bat = [str(Path(sys.executable).with_name("bat"))]
    if int(blender_asset_tracer.__version__.split(".")[0]) >= 2:
        bat.append("--")  # BAT 2 (the one for Python >= 3.12) reads its arguments after "--", as inside Blender
    packed = subprocess.run([*bat, "pack", str(saved_shot), str(tmp_path / "pack")], capture_output=True,
                            text=True, timeout=300)
    assert packed.returncode == 0, (packed.stderr or packed.stdout)[-2000:]
    farm = tmp_path / "farm" / "shared"
    farm.parent.mkdir()
    shutil.move(tmp_path / "pack", farm)
    # the shot needs no file but itself (the keys are in the .blend; the add-on's caches are not needed)
    assert sorted(p.name for p in farm.rglob("*") if p.is_file()) == ["pack-info.txt", "shot.blend"]
    saved_shot.rename(tmp_path / "gone.blend")  # the original is not there to be found
    there = _stats(_render_saved(["CYCLES", farm / "shot.blend", tmp_path, 11], tmp_path))["11"]
    here = _stats(_render_saved(["CYCLES", tmp_path / "gone.blend", tmp_path, 11], tmp_path))["11"]
    assert np.array(here["pixels"]).std() > 0.01
    assert np.abs(np.array(there["pixels"]) - np.array(here["pixels"])).mean() < 1e-6


def test_the_shot_has_foam_and_velocity_on_every_frame(sample_grid):
    from swell_addon import foam_and_velocity

    ob = sample_grid
    result = synthesized(ob)
    assert bpy.ops.swell.setup_shot() == {"FINISHED"}
    holder = ob.swell.data_object
    assert holder is not None and holder.hide_render and holder.hide_viewport
    fps = bpy.context.scene.render.fps / bpy.context.scene.render.fps_base
    want = list(foam_and_velocity(result, fps=fps))
    for i in (0, 5, len(result) - 1):
        foam = point_attribute(ob, ob.swell.frame_start + i, "foam", 1)
        np.testing.assert_allclose(foam.reshape(result.shape[1:]), want[i][0], atol=1e-6)
        vel = point_attribute(ob, ob.swell.frame_start + i, "velocity", 3)
        assert np.abs(vel[:, :2]).max() == 0.0  # the points move only up and down
        np.testing.assert_allclose(vel[:, 2].reshape(result.shape[1:]), want[i][1] * ob.swell.height_scale,
                                   atol=1e-5)
    # in the first frame (no trail yet) the foam is on the highest water and none is on the lower half
    first = ob.swell.frame_start
    z = evaluated_co(ob, first)[:, 2]
    foam = point_attribute(ob, first, "foam", 1)
    assert foam[z >= np.percentile(z, 99.5)].mean() > 0.5 and foam[z <= np.percentile(z, 50)].max() < 0.05
    # later, foam stays behind where the crest was: some low water has foam, less than the crest's
    z, foam = evaluated_co(ob, first + 8)[:, 2], point_attribute(ob, first + 8, "foam", 1)
    trail = foam[z <= np.percentile(z, 50)]
    assert 0.2 < trail.max() < 1.0


def test_synthesize_after_the_shot_moves_its_foam_with_the_crest(sample_grid):
    ob = sample_grid
    assert bpy.ops.swell.setup_shot() == {"FINISHED"}
    before = point_attribute(ob, 12, "foam", 1).copy()
    result = synthesized(ob)
    after = point_attribute(ob, 12, "foam", 1)
    assert np.abs(after - before).max() > 0.5  # the crest moved, and its foam with it
    from swell_addon import foam_and_velocity

    fps = bpy.context.scene.render.fps / bpy.context.scene.render.fps_base
    want = list(foam_and_velocity(result, fps=fps))[-1][0]
    np.testing.assert_allclose(after.reshape(result.shape[1:]), want, atol=1e-6)


def _ours(kind):
    addon = addon_module("blender.frame_data")
    return [b for b in getattr(bpy.data, kind) if b.get(addon.OWNER)]


@pytest.mark.parametrize("first_write", ["synthesize", "setup_shot"])
def test_a_duplicated_grid_gets_foam_of_its_own(sample_grid, first_write):
    ob = sample_grid
    assert bpy.ops.swell.setup_shot() == {"FINISHED"}
    original = point_attribute(ob, 6, "foam", 1).copy()
    bpy.ops.object.duplicate()
    twin = bpy.context.active_object
    assert twin is not ob and twin.swell.data_object == ob.swell.data_object  # shared until one of them writes
    twin.swell.target_source, twin.swell.deform_frames = "FORMULA", 6
    assert getattr(bpy.ops.swell, first_write)() == {"FINISHED"}
    assert twin.swell.data_object != ob.swell.data_object
    assert twin.modifiers["Swell Foam and Velocity"].node_group != ob.modifiers["Swell Foam and Velocity"].node_group
    np.testing.assert_array_equal(point_attribute(ob, 6, "foam", 1), original)  # the original's foam untouched


def test_set_up_shot_again_or_after_a_save_as_replaces_the_foam_data_without_leaving_any(sample_grid, tmp_path):
    ob = sample_grid
    assert bpy.ops.swell.setup_shot() == {"FINISHED"}
    assert bpy.ops.swell.setup_shot() == {"FINISHED"}
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "a.blend"))
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "b.blend"))  # beside it: the grid gets a new cache id
    ob = bpy.data.objects[ob.name]
    ob.swell.target_source, ob.swell.deform_frames = "FORMULA", 6
    assert bpy.ops.swell.synthesize() == {"FINISHED"}
    (holder,) = _ours("objects")
    assert len(_ours("node_groups")) == 1 and holder == ob.swell.data_object
    assert [m for m in bpy.data.meshes if m.users == 0] == []  # every replaced holder mesh was removed
    assert [m for m in bpy.data.meshes if m.name.startswith(f"{ob.name} Swell Data")] == [holder.data]
    assert [m.name for m in ob.modifiers].count("Swell Foam and Velocity") == 1
    assert ob.modifiers[0].name == "Swell Foam and Velocity"


def _delete(ob):
    """As the artist does it: the object selected alone, then Delete (X in the viewport)."""
    bpy.ops.object.select_all(action="DESELECT")
    ob.select_set(True)
    bpy.context.view_layer.objects.active = ob
    assert bpy.ops.object.delete() == {"FINISHED"}


def _duplicate(ob):
    bpy.ops.object.select_all(action="DESELECT")
    ob.select_set(True)
    bpy.context.view_layer.objects.active = ob
    bpy.ops.object.duplicate()
    return bpy.context.active_object


def test_a_deleted_grids_hidden_foam_holder_goes_when_the_file_is_saved_or_opened(sample_grid, tmp_path):
    ob = sample_grid
    assert bpy.ops.swell.setup_shot() == {"FINISHED"}
    shared = ob.swell.data_object.name
    twin = _duplicate(ob)
    assert twin.swell.data_object.name == shared  # shared until one of the two writes
    foam = point_attribute(twin, 6, "foam", 1).copy()
    _delete(ob)  # the original goes; the seam still points at it, so Blender keeps it, out of every scene
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "a.blend"))
    assert twin.swell.data_object is not None and twin.swell.data_object.name == shared  # the twin's still
    np.testing.assert_array_equal(point_attribute(twin, 6, "foam", 1), foam)
    third = _duplicate(twin)
    third.swell.target_source, third.swell.deform_frames = "FORMULA", 6
    assert bpy.ops.swell.synthesize() == {"FINISHED"}  # a holder of its own
    own, own_mesh = third.swell.data_object.name, third.swell.data_object.data.name
    assert own != shared
    artists = bpy.data.objects.new(f"{third.name} Swell Data (artist's)", bpy.data.meshes.new("artist's"))
    bpy.context.scene.collection.objects.link(artists)
    artists.hide_viewport = True
    _delete(third)
    assert own in bpy.data.objects  # left behind, hidden, until the file is saved
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "b.blend"))
    assert own not in bpy.data.objects and own_mesh not in bpy.data.meshes
    assert [o.name for o in _ours("objects")] == [shared]
    assert artists.name in bpy.data.objects  # the add-on never touches what it did not make
    # a file saved without the add-on's handler (an older version) loses the holder when it is opened
    frame_data = addon_module("blender.frame_data")
    _delete(twin)
    frame_data.unregister()
    try:
        bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "c.blend"))
    finally:
        frame_data.register()
    artists_name = artists.name
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "c.blend"))
    assert _ours("objects") == [] and [m for m in bpy.data.meshes if m.name.startswith(shared)] == []
    assert artists_name in bpy.data.objects


def test_the_foam_modifier_goes_first_in_a_stack_the_artist_made(sample_grid):
    ob = sample_grid
    ob.modifiers.new("Artist's Subdivision", "SUBSURF")
    assert bpy.ops.swell.setup_shot() == {"FINISHED"}
    assert [m.name for m in ob.modifiers] == ["Swell Foam and Velocity", "Artist's Subdivision"]


def test_usd_export_of_a_shot_carries_its_foam_and_velocity(sample_grid, tmp_path):
    from pxr import UsdGeom

    from swell_addon import foam_and_velocity

    ob = sample_grid
    result = synthesized(ob)
    assert bpy.ops.swell.setup_shot() == {"FINISHED"}
    bpy.context.view_layer.objects.active = ob
    assert bpy.ops.swell.export_heights(directory=str(tmp_path), format="USD") == {"FINISHED"}
    stage, points = _usd_frames(tmp_path / f"{bpy.path.clean_name(ob.name)}.usdc")
    mesh = UsdGeom.Mesh(points.GetPrim())
    foam = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("foam")
    fps = bpy.context.scene.render.fps / bpy.context.scene.render.fps_base
    want = list(foam_and_velocity(result, fps=fps))
    i = 7
    t = ob.swell.frame_start + i
    np.testing.assert_allclose(np.asarray(foam.Get(t)).reshape(result.shape[1:]), want[i][0], atol=1e-6)
    up = stage.GetMetadata("upAxis")
    vel = np.asarray(mesh.GetVelocitiesAttr().Get(t))
    np.testing.assert_allclose(vel[:, 2 if up == "Z" else 1].reshape(result.shape[1:]),
                               want[i][1] * ob.swell.height_scale, atol=1e-4)


@pytest.mark.parametrize("storage", ["SHAPE_KEYS", "IMAGE_SEQUENCE"])
def test_motion_blur_blurs_what_moves(sample_grid, tmp_path, storage):
    """Cycles' motion blur on the shot: the render changes where the picture moves between frames (with an
    image sequence the frame's geometry does not change within a frame: the ``velocity`` attribute blurs it)."""
    sys.path.insert(0, str(Path(__file__).parent))
    from render_saved import preview_settings, render_frame

    sample_grid.swell.storage = storage
    synthesized(sample_grid)
    assert bpy.ops.swell.setup_shot() == {"FINISHED"}
    scene = bpy.context.scene
    preview_settings(scene, "CYCLES")
    scene.cycles.samples = 16
    scene.render.resolution_x, scene.render.resolution_y = 160, 90
    sharp = render_frame(scene, 6, tmp_path / "sharp.png")
    scene.render.use_motion_blur, scene.render.motion_blur_shutter = True, 1.0
    blurred = render_frame(scene, 6, tmp_path / "blurred.png")
    scene.render.use_motion_blur = False
    moved = np.abs(render_frame(scene, 7, tmp_path / "7.png") - render_frame(scene, 5, tmp_path / "5.png")).sum(1)
    changed = np.abs(blurred - sharp).sum(1)
    assert changed.max() > 0.1  # something is blurred
    most = changed >= np.percentile(changed, 99)
    # the most blurred pixels are where the picture moves most: 66% of them in its moving tenth (chance: 10%)
    assert np.mean(moved[most] >= np.percentile(moved, 90)) >= 0.4


def test_a_hidden_grid_is_refused_for_usd_rather_than_exported_empty(sample_grid, tmp_path):
    sample_grid.hide_set(True)
    with pytest.raises(RuntimeError, match="hidden"):
        bpy.ops.swell.export_heights(directory=str(tmp_path), format="USD")
    assert not list(tmp_path.glob("*.usdc"))

"""Real seas in Blender: a coastal run's dry land, a curve beside a crest that leaves before the bend ends
(refused, the frame named), and a sea whose crests run along the file's rows (turned on import, or refused when
not). The core's figures on the Ocean corpus are in test_real_seas_ocean.py."""

import numpy as np
import pytest


def test_an_imported_coastal_run_keeps_its_dry_land(empty_scene, tmp_path):
    """Import Height Fields reads the .npz's `land`: no wave on cells flagged dry, and a curve drawn there is
    refused. The flags here also cover wet water (a breakwater's footprint, say), which only the array can say."""
    import bpy
    from blender_helpers import addon_module
    from corpus_checks import COASTAL

    z = np.load(COASTAL)
    land = z["land"].copy()
    land[:, :, 100:120] = True  # wet water, flagged dry: no plateau to find it by
    path = tmp_path / "coast.npz"
    np.savez(path, heights=z["heights"], cell_size=z["cell_size"], land=land)
    assert bpy.ops.swell.import_height_fields(filepath=str(path)) == {"FINISHED"}
    ob = bpy.context.active_object
    assert bpy.ops.swell.extract_skeleton() == {"FINISHED"}
    labels = addon_module("blender.skeleton_view").cached_skeleton(ob).labels
    assert not labels[land].any() and labels[:, :, :100].any()
    s = ob.swell
    s.target_source, s.formula, s.formula_amplitude = "FORMULA", "LINE", 0.0
    s.formula_column = 110.0 / (s.cols - 1)  # a straight line down the flagged band
    before = addon_module("blender.grid").state_hash(ob)
    with pytest.raises(RuntimeError, match="dry land"):
        bpy.ops.swell.synthesize()
    assert addon_module("blender.grid").state_hash(ob) == before


def test_a_curve_beside_a_wave_that_leaves_before_the_bend_ends_is_refused_naming_the_frame(empty_scene):
    """Synthesize stops with the frame where the wave the curve is nearest to is lost, and leaves the grid as it
    was: no bend that stops half way, and no silent success."""
    import bpy
    from blender_helpers import addon_module
    from corpus_checks import COASTAL

    assert bpy.ops.swell.import_height_fields(filepath=str(COASTAL)) == {"FINISHED"}
    ob = bpy.context.active_object
    assert bpy.ops.swell.extract_skeleton() == {"FINISHED"}
    sk = addon_module("blender.skeleton_view").cached_skeleton(ob)
    s = ob.swell
    # a crest in view from the first frame that leaves the grid (through the beach's side) before the bend ends
    gone = [w for w in sk.skeletons if sk.frames_of(w).size and sk.frames_of(w)[0] == 0
            and sk.frames_of(w)[-1] + 1 < s.deform_frames and np.isfinite(sk.skeletons[w][0]).sum() >= 60]
    assert gone, {w: sk.frames_of(w)[[0, -1]] for w in sk.skeletons if sk.frames_of(w).size}
    wave = gone[0]
    s.target_source, s.formula, s.formula_amplitude = "FORMULA", "LINE", 0.0
    s.formula_column = (float(np.nanmean(sk.skeletons[wave][0])) + 3.0) / (s.cols - 1)  # a straight line beside it
    before = addon_module("blender.grid").state_hash(ob)
    with pytest.raises(RuntimeError, match=f"wave {wave}, first seen in frame 0\\) is lost in frame "
                                           f"{sk.frames_of(wave)[-1] + 1}"):
        bpy.ops.swell.synthesize()
    assert addon_module("blender.grid").state_hash(ob) == before and not s.baked


def _turned_coastal(tmp_path):
    """The coastal run turned a quarter, as a file: its crests run along the file's x axis."""
    from corpus_checks import COASTAL

    z = np.load(COASTAL)
    path = tmp_path / "turned.npz"
    np.savez(path, heights=np.rot90(z["heights"], axes=(1, 2)), cell_size=z["cell_size"],
             land=np.rot90(z["land"], axes=(1, 2)))
    return path, np.load(path)


def test_a_sea_whose_crests_run_along_the_rows_is_refused_and_the_grid_left_as_it_was(empty_scene, tmp_path):
    """Imported as it is, a sea whose crests run along the grid's x axis cannot be bent (a column per row):
    Synthesize says so and changes nothing, where it used to bend the wrong water."""
    import bpy
    from blender_helpers import addon_module

    path, _ = _turned_coastal(tmp_path)
    assert bpy.ops.swell.import_height_fields(filepath=str(path), turn_crests=False) == {"FINISHED"}
    ob = bpy.context.active_object
    assert ob.swell.quarter_turns == 0
    s = ob.swell
    s.target_source, s.formula, s.formula_amplitude, s.formula_column = "FORMULA", "LINE", 0.0, 0.5
    before = addon_module("blender.grid").state_hash(ob)
    with pytest.raises(RuntimeError, match="crests run along the grid's x axis"):
        bpy.ops.swell.synthesize()
    assert addon_module("blender.grid").state_hash(ob) == before


def test_a_sea_whose_crests_run_along_the_rows_is_turned_on_import_sits_as_in_its_file_and_bends(empty_scene,
                                                                                                  tmp_path):
    import bpy
    from blender_helpers import evaluated_co
    from mathutils import Vector

    from swell_addon import load_heights

    path, z = _turned_coastal(tmp_path)
    heights = z["heights"]
    cell = float(z["cell_size"])
    assert bpy.ops.swell.import_height_fields(filepath=str(path)) == {"FINISHED"}
    ob = bpy.context.active_object
    s = ob.swell
    assert s.quarter_turns == 1 and (s.rows, s.cols) == (heights.shape[2], heights.shape[1])
    # in the scene each cell of the file sits where an import of the file as it is would put it
    co = evaluated_co(ob, s.frame_start)
    world = np.array([ob.matrix_world @ Vector(v) for v in co[:: 97]])
    r, c = np.unravel_index(np.arange(co.shape[0])[:: 97], (s.rows, s.cols))
    file_r, file_c = c, s.rows - 1 - r  # the turned grid's cell (r, c) is the file's (c, W - 1 - r)
    np.testing.assert_allclose(world[:, 0], file_c * cell, atol=1e-4)
    np.testing.assert_allclose(world[:, 1], file_r * cell, atol=1e-4)
    np.testing.assert_allclose(world[:, 2], heights[0][file_r, file_c], atol=1e-5)
    # the heights and the beach export as the file holds them
    assert bpy.ops.swell.export_heights(directory=str(tmp_path / "out"), format="NPZ") == {"FINISHED"}
    exported = load_heights(tmp_path / "out" / f"{bpy.path.clean_name(ob.name)}.npz")
    np.testing.assert_array_equal(exported.heights, heights)
    np.testing.assert_array_equal(exported.land, z["land"])
    # a video of the file's sea, as the file is, is turned with it for the mask
    from blender_helpers import addon_module
    from PIL import Image

    from swell_addon import load_video

    frames = tmp_path / "video"
    frames.mkdir()
    rng = np.random.default_rng(3)
    for t in range(heights.shape[0]):
        gray = (255 * rng.random(heights.shape[1:])).astype(np.uint8)
        Image.fromarray(gray).save(frames / f"frame_{t + 1:04d}.png")
    s.video_dir = str(frames)
    shown = addon_module("blender.skeleton_view").video_for(ob, (heights.shape[0], s.rows, s.cols))
    np.testing.assert_array_equal(shown, np.rot90(load_video(frames, heights.shape), axes=(1, 2)))
    s.video_dir = ""
    # and it bends
    s.target_source, s.formula, s.formula_amplitude, s.formula_column = "FORMULA", "LINE", 0.0, 0.35
    assert bpy.ops.swell.synthesize() == {"FINISHED"}
    assert s.baked

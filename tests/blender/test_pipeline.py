"""The artist's path headless: load, extract, GP target by script, synthesize, decay, render, save, reopen."""


import bpy
import numpy as np
import pytest
from blender_helpers import addon_module

from swell_addon import target as target_core


def synth_module():
    return addon_module("blender.synthesis")


def gp_target(grid_ob, cells):
    """A Grease Pencil object with one stroke through ``cells`` ((col, row) pairs), built as an artist would."""
    bpy.context.view_layer.objects.active = grid_ob
    assert bpy.ops.swell.draw_target() == {"FINISHED"}
    ob = grid_ob.swell.target
    layer = ob.data.layers[0]
    frame = layer.current_frame() or layer.get_frame_at(bpy.context.scene.frame_current)
    drawing = frame.drawing
    drawing.add_strokes([len(cells)])
    stroke = drawing.strokes[0]
    cs = grid_ob.swell.cell_size
    for p, (c, r) in zip(stroke.points, cells):
        p.position = (c * cs, r * cs, 0.0)
        p.opacity = 1.0
    bpy.context.view_layer.objects.active = grid_ob
    return ob


CELLS = [(92.0, 8.0), (104.0, 72.0), (92.0, 136.0)]


def test_full_artist_path(sample_grid, tmp_path):
    ob = sample_grid
    user_key = ob.shape_key_add(name="my key", from_mix=False)
    assert bpy.ops.swell.extract_skeleton() == {"FINISHED"}
    skel = bpy.data.objects[f"{ob.name} Skeleton"]
    assert skel.parent == ob and skel.data.shape_keys is not None
    gp_target(ob, CELLS)
    ob.swell.deform_frames = 6
    assert bpy.ops.swell.synthesize() == {"FINISHED"}
    keys = [k.name for k in ob.data.shape_keys.key_blocks if k.name.startswith("swell_")]
    assert len(keys) == ob.swell.frames
    assert bpy.ops.swell.synthesize() == {"FINISHED"}  # a second run replaces, not adds
    assert len([k for k in ob.data.shape_keys.key_blocks if k.name.startswith("swell_")]) == ob.swell.frames
    assert ob.data.shape_keys.key_blocks.get("my key") is not None and user_key.name == "my key"

    assert bpy.ops.swell.setup_shot() == {"FINISHED"}
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 80, 60
    scene.cycles.samples = 2
    scene.render.filepath = str(tmp_path / "frame.png")
    scene.frame_set(10)
    bpy.ops.render.render(write_still=True)
    assert (tmp_path / "frame.png").stat().st_size > 0

    path = tmp_path / "shot.blend"
    name = ob.name
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    ob = bpy.data.objects[name]
    assert len([k for k in ob.data.shape_keys.key_blocks if k.name.startswith("swell_")]) == ob.swell.frames


def test_gp_curve_and_formula_give_the_same_target_rows(sample_grid):
    ob = sample_grid
    gp_target(ob, CELLS)
    mod = addon_module("blender.target_input")
    from_gp = mod.target_columns(ob, bpy.context)
    curve = bpy.data.curves.new("c", "CURVE")
    spline = curve.splines.new("POLY")
    spline.points.add(len(CELLS) - 1)
    cs = ob.swell.cell_size
    for p, (c, r) in zip(spline.points, CELLS):
        p.co = (c * cs, r * cs, 0.0, 1.0)
    cob = bpy.data.objects.new("curve target", curve)
    bpy.context.scene.collection.objects.link(cob)
    ob.swell.target = cob
    from_curve = mod.target_columns(ob, bpy.context)
    expected = target_core.columns_from_strokes([np.array(CELLS)], (ob.swell.rows, ob.swell.cols))
    np.testing.assert_allclose(from_gp, expected, atol=1e-4)
    np.testing.assert_allclose(from_curve, expected, atol=1e-4)


def test_cancel_leaves_the_grid_byte_identical(sample_grid, monkeypatch):
    ob = sample_grid
    gp_target(ob, CELLS)
    grid = addon_module("blender.grid")
    before = grid.state_hash(ob)
    mod = synth_module()
    real = mod.run
    monkeypatch.setattr(mod, "run", lambda inputs, progress: real(inputs, lambda f, m: f < 0.5))
    assert bpy.ops.swell.synthesize() == {"CANCELLED"}
    assert grid.state_hash(ob) == before


def test_target_off_the_grid_is_reported_and_nothing_changes(sample_grid):
    ob = sample_grid
    gp_target(ob, [(900.0, 5.0), (920.0, 50.0)])
    grid = addon_module("blender.grid")
    before = grid.state_hash(ob)
    with pytest.raises(RuntimeError, match="misses the 144x176 grid"):
        bpy.ops.swell.synthesize()
    assert grid.state_hash(ob) == before


def test_decay_slider_previews_the_current_frame_and_restores_exactly(sample_grid):
    ob = sample_grid
    ob.swell.target_source = "FORMULA"
    assert bpy.ops.swell.synthesize() == {"FINISHED"}
    bpy.context.scene.frame_set(10)
    kb = ob.data.shape_keys.key_blocks["swell_0010"]
    co0 = np.empty(len(kb.data) * 3, np.float32)
    kb.data.foreach_get("co", co0)
    ob.swell.decay_ratio = 0.0
    co1 = np.empty_like(co0)
    kb.data.foreach_get("co", co1)
    assert np.abs(co1 - co0).max() > 0.05  # the wave came down
    ob.swell.decay_ratio = 1.0
    kb.data.foreach_get("co", co1)
    assert np.array_equal(co1, co0)


def key_co(ob, name):
    kb = ob.data.shape_keys.key_blocks[name]
    co = np.empty(len(kb.data) * 3, np.float32)
    kb.data.foreach_get("co", co)
    return co


def test_slider_preview_equals_the_full_apply(sample_grid):
    ob = sample_grid
    ob.swell.target_source = "FORMULA"
    assert bpy.ops.swell.synthesize() == {"FINISHED"}
    bpy.context.scene.frame_set(9)
    ob.swell.decay_ratio = 0.3  # the preview rewrites frame 9's key
    preview = key_co(ob, "swell_0009")
    assert bpy.ops.swell.synthesize() == {"FINISHED"}  # the full apply writes every frame
    np.testing.assert_allclose(key_co(ob, "swell_0009"), preview, atol=1e-6)


def test_on_a_long_swell_the_slider_uses_the_skirt_the_run_measured(empty_scene, tmp_path):
    # a long swell's troughs lie far past its masks: the run measures the decay's skirt on the shot, and the
    # slider's preview must decay with the same one, not with a skirt of its own (or the old fixed 12 cells)
    rng = np.random.default_rng(4)
    frames, rows, cols = 8, 60, 240
    x = np.arange(cols)[None, :]
    heights = np.stack([np.cos(2 * np.pi * (x - 60 - t) / 120.0) * np.ones((rows, 1))
                        + 0.02 * rng.normal(size=(rows, cols)) for t in range(frames)]).astype(np.float32)
    path = tmp_path / "swell.npz"
    np.savez(path, heights=heights, cell_size=np.float32(1.0))
    assert bpy.ops.swell.import_height_fields(filepath=str(path)) == {"FINISHED"}
    ob = bpy.context.active_object
    s = ob.swell
    s.target_source, s.formula, s.formula_amplitude, s.formula_column = "FORMULA", "LINE", 0.0, 66.0 / (cols - 1)
    assert bpy.ops.swell.synthesize() == {"FINISHED"}
    grow = int(addon_module("blender.cache").load(ob)["decay_grow"])
    assert grow >= 30, grow  # (12 at the least, where most seas' troughs are)
    bpy.context.scene.frame_set(s.frame_start + 4)
    s.decay_ratio = 0.0  # the preview rewrites the frame's key
    preview = key_co(ob, f"swell_{s.frame_start + 4:04d}")
    assert bpy.ops.swell.synthesize() == {"FINISHED"}  # the full apply writes every frame
    np.testing.assert_allclose(key_co(ob, f"swell_{s.frame_start + 4:04d}"), preview, atol=1e-6)


def test_formula_and_a_straight_stroke_give_the_same_rows(sample_grid):
    ob = sample_grid
    s = ob.swell
    s.target_source, s.formula, s.formula_column = "FORMULA", "LINE", 0.5
    mod = addon_module("blender.target_input")
    from_formula = mod.target_columns(ob, bpy.context)
    col = 0.5 * (s.cols - 1)
    gp_target(ob, [(col, 0.0), (col, s.rows - 1.0)])
    s.target_source = "OBJECT"
    np.testing.assert_allclose(mod.target_columns(ob, bpy.context), from_formula, atol=1e-4)


def test_a_new_grid_never_inherits_a_deleted_grids_cache(empty_scene):
    bpy.ops.swell.load_sample(rows=144, cols=176, frames=6, seed=0)
    bpy.ops.swell.extract_skeleton()
    old = bpy.context.active_object
    bpy.data.objects.remove(old)
    bpy.ops.swell.load_sample(rows=144, cols=176, frames=6, seed=5)
    ob = bpy.context.active_object
    assert ob.name == "Swell Grid"
    assert addon_module("blender.skeleton_view").cached_skeleton(ob) is None


def test_command_line_and_blender_defaults_give_bit_identical_heights(empty_scene, tmp_path):
    """`python -m swell_addon synth` with only a target and a decay ratio, and Synthesize with only the same
    two touched: one set of defaults (the core's), so the same heights to the bit."""
    import json

    from swell_addon import cli
    from swell_addon import target as target_core

    assert bpy.ops.swell.load_sample(rows=64, cols=80, frames=10, seed=3) == {"FINISHED"}
    ob = bpy.context.active_object
    s = ob.swell
    source = addon_module("blender.grid_data").source_heights(ob)
    np.savez(tmp_path / "h.npz", heights=source, cell_size=np.float32(s.cell_size))
    # the same curve both ways: the panel's formula, written out as the points it makes
    s.target_source = "FORMULA"
    strokes = target_core.formula_strokes(s.formula, (s.rows, s.cols), column=s.formula_column * (s.cols - 1),
                                          amplitude=s.formula_amplitude * s.cols, periods=s.formula_periods)
    (tmp_path / "t.json").write_text(json.dumps({"points": np.asarray(strokes[0]).tolist()}))
    s.decay_ratio = 0.3
    assert bpy.ops.swell.synthesize() == {"FINISHED"}
    in_blender = addon_module("blender.grid_data").key_heights(ob)
    assert cli.main(["synth", "--heights", str(tmp_path / "h.npz"), "--target", str(tmp_path / "t.json"),
                     "--decay-ratio", "0.3", "--out", str(tmp_path / "o.npz")]) == 0
    with np.load(tmp_path / "o.npz") as z:
        on_the_command_line = z["heights"]
    assert np.abs(on_the_command_line - source).max() > 0.05  # a real bend and decay, not two copies
    np.testing.assert_array_equal(in_blender, on_the_command_line)


@pytest.mark.parametrize("prop", ["deform_frames", "alpha", "window", "decay_ratio"])
def test_the_panels_limits_are_the_cores(prop):
    """Every value the N-panel lets an artist set passes the core's validation; just past its limits fails it."""
    from swell_addon import DecayParams, FillParams, SwellInputError, SwellParams

    build = {
        "deform_frames": lambda v: SwellParams(deform_frames=v),
        "alpha": lambda v: SwellParams(fill=FillParams(alpha=v)),
        "window": lambda v: SwellParams(fill=FillParams(window=v)),
        "decay_ratio": lambda v: SwellParams(decay=DecayParams(ratio=v)),
    }[prop]
    rna = bpy.types.Object.bl_rna.properties["swell"].fixed_type.bl_rna.properties[prop]
    lo, hi = rna.hard_min, rna.hard_max
    build(lo).validate()
    step = 1 if isinstance(lo, int) else 1e-3
    with pytest.raises(SwellInputError):
        build(lo - step).validate()
    if prop in ("alpha", "decay_ratio"):  # the core's range ends where the panel's does
        build(hi).validate()
        with pytest.raises(SwellInputError):
            build(hi + step).validate()


def test_the_panels_tooltips_are_the_cores_help_text():
    from swell_addon import DecayParams, FillParams, SwellParams, help_text

    rna = bpy.types.Object.bl_rna.properties["swell"].fixed_type.bl_rna.properties
    for prop, cls, name in (("deform_frames", SwellParams, "deform_frames"), ("mode", SwellParams, "mode"),
                            ("alpha", FillParams, "alpha"), ("window", FillParams, "window"),
                            ("seed", SwellParams, "seed"), ("decay_ratio", DecayParams, "ratio"),
                            ("decay_schedule", DecayParams, "schedule")):
        assert rna[prop].description == help_text(cls, name) != "", prop

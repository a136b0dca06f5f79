"""The foundation: the zip installs, the operators exist, the grid animates exactly with the heights."""

import bpy
import numpy as np
import pytest
from blender_helpers import evaluated_heights

from swell_addon.heightfield import save_npz
from swell_addon.samples import make_sample

OPERATORS = ("load_sample", "import_height_fields", "import_video", "extract_skeleton", "draw_target", "synthesize",
             "export_heights", "setup_shot")


def test_all_operators_are_registered():
    for name in OPERATORS:
        assert hasattr(bpy.ops.swell, name), name
        assert getattr(bpy.ops.swell, name).idname() == f"SWELL_OT_{name}"


def test_sample_grid_plays_the_sequence_exactly(sample_grid):
    ob = sample_grid
    s = ob.swell
    assert (s.rows, s.cols, s.frames) == (144, 176, 12)
    keys = [kb.name for kb in ob.data.shape_keys.key_blocks]
    assert keys[0] == "Basis" and keys[1:] == [f"swell_{f:04d}" for f in range(1, 13)]
    truth = make_sample(rows=144, cols=176, frames=12, seed=0).seq.heights
    for i in (0, 5, 11):
        np.testing.assert_allclose(evaluated_heights(ob, 1 + i), truth[i], atol=1e-5)
    assert np.abs(evaluated_heights(ob, 1) - evaluated_heights(ob, 2)).max() > 1e-3
    assert (bpy.context.scene.frame_start, bpy.context.scene.frame_end) == (1, 12)


def test_subframes_blend_neighbouring_frames_linearly(sample_grid):
    ob = sample_grid
    a, b = evaluated_heights(ob, 3), evaluated_heights(ob, 4)
    np.testing.assert_allclose(evaluated_heights(ob, 3, subframe=0.25), 0.75 * a + 0.25 * b, atol=1e-5)


def test_import_npz_builds_the_same_grid(empty_scene, tmp_path):
    seq = make_sample(rows=40, cols=48, frames=5, seed=3).seq
    path = save_npz(tmp_path / "h.npz", seq)
    assert bpy.ops.swell.import_height_fields(filepath=str(path), frame_start=10) == {"FINISHED"}
    ob = bpy.context.active_object
    assert ob.swell.frames == 5 and ob.swell.frame_start == 10
    assert abs(ob.swell.cell_size - seq.cell_size) < 1e-6
    np.testing.assert_allclose(evaluated_heights(ob, 12), seq.heights[2], atol=1e-5)


@pytest.mark.parametrize("content", [b"not a zip at all", b"PK\x03\x04 truncated"])
def test_bad_file_gives_one_error_and_changes_nothing(empty_scene, tmp_path, content):
    bad = tmp_path / "broken.npz"
    bad.write_bytes(content)
    before = (len(bpy.data.objects), len(bpy.data.meshes))
    with pytest.raises(RuntimeError, match="broken.npz"):
        bpy.ops.swell.import_height_fields(filepath=str(bad))
    assert (len(bpy.data.objects), len(bpy.data.meshes)) == before


def test_nan_heights_are_refused(empty_scene, tmp_path):
    h = np.zeros((3, 16, 16), np.float32)
    h[1, 2, 3] = np.nan
    np.savez(tmp_path / "nan.npz", heights=h)
    with pytest.raises(RuntimeError, match="frame 1 has NaN"):
        bpy.ops.swell.import_height_fields(filepath=str(tmp_path / "nan.npz"))
    assert len(bpy.data.objects) == 0


def test_operators_that_need_a_grid_are_greyed_out(empty_scene):
    assert not bpy.ops.swell.synthesize.poll()
    assert not bpy.ops.swell.extract_skeleton.poll()


def test_panels_are_registered_and_show_for_a_grid(sample_grid):
    for name in ("VIEW3D_PT_swell", "VIEW3D_PT_swell_decay", "VIEW3D_PT_swell_output"):
        assert hasattr(bpy.types, name), name
    assert bpy.types.VIEW3D_PT_swell_decay.poll(bpy.context)
    bpy.context.view_layer.objects.active = None
    assert not bpy.types.VIEW3D_PT_swell_output.poll(bpy.context)

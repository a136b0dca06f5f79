"""A shot's cache belongs to exactly one grid in one file, follows the file, and stays in step with undo."""

import os
import shutil
from dataclasses import replace

import bpy
import numpy as np
import pytest
from blender_helpers import addon_module

from swell_addon import decay as decay_core
from swell_addon.samples import make_sample

ROWS, COLS, FRAMES = 64, 80, 8


def cache():
    return addon_module("blender.cache")


def source(ob):
    return addon_module("blender.grid_data").source_heights(ob)


def new_grid(seed: int):
    bpy.ops.wm.read_homefile(use_empty=True)
    assert bpy.ops.swell.load_sample(rows=ROWS, cols=COLS, frames=FRAMES, seed=seed) == {"FINISHED"}
    return bpy.context.active_object


def sample_heights(seed: int):
    return make_sample(rows=ROWS, cols=COLS, frames=FRAMES, seed=seed).seq.heights


def synthesize(ob, **settings):
    ob.swell.target_source = "FORMULA"
    ob.swell.deform_frames = 4
    for k, v in settings.items():
        setattr(ob.swell, k, v)
    bpy.context.view_layer.objects.active = ob
    assert bpy.ops.swell.synthesize() == {"FINISHED"}


def key_z(ob, frame):
    kb = ob.data.shape_keys.key_blocks[f"swell_{frame:04d}"]
    co = np.empty(len(kb.data) * 3, np.float32)
    kb.data.foreach_get("co", co)
    return co[2::3].reshape(ob.swell.rows, ob.swell.cols)


def test_two_shots_saved_in_one_folder_keep_their_own_caches(tmp_path):
    a = new_grid(seed=0)
    assert a.name == "Swell Grid"
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "a.blend"))
    synthesize(a)
    bpy.ops.wm.save_mainfile()
    b = new_grid(seed=1)
    assert b.name == "Swell Grid"  # the same name in the same folder
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "b.blend"))
    synthesize(b)
    bpy.ops.wm.save_mainfile()
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "a.blend"))
    a = bpy.data.objects["Swell Grid"]
    np.testing.assert_array_equal(source(a), sample_heights(0))
    assert cache().result_file(a).is_file()
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "b.blend"))
    np.testing.assert_array_equal(source(bpy.data.objects["Swell Grid"]), sample_heights(1))


def test_grids_with_similar_names_in_one_file_keep_their_own_caches(tmp_path):
    a = new_grid(seed=0)
    assert bpy.ops.swell.load_sample(rows=ROWS, cols=COLS, frames=FRAMES, seed=2) == {"FINISHED"}
    b = bpy.context.active_object
    a.name, b.name = "Swell Grid", "Swell_Grid"
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "shot.blend"))
    synthesize(a)
    synthesize(b)
    assert cache().base_file(a) != cache().base_file(b)
    np.testing.assert_array_equal(source(a), sample_heights(0))
    np.testing.assert_array_equal(source(b), sample_heights(2))


def test_save_as_into_another_folder_takes_the_cache_along(tmp_path):
    ob = new_grid(seed=0)
    first, second = tmp_path / "first", tmp_path / "second"
    first.mkdir()
    second.mkdir()
    bpy.ops.wm.save_as_mainfile(filepath=str(first / "shot.blend"))
    synthesize(ob)
    shown = key_z(ob, 5)
    bpy.ops.wm.save_as_mainfile(filepath=str(second / "shot.blend"))
    shutil.rmtree(first)  # the original folder is gone
    bpy.ops.wm.open_mainfile(filepath=str(second / "shot.blend"))
    ob = bpy.data.objects["Swell Grid"]
    np.testing.assert_array_equal(source(ob), sample_heights(0))
    assert (second / "swell_cache").is_dir() and ob.swell.cache_path.startswith("//")
    # the decay slider works on the copy: it has the undecayed result the keys were made from
    bpy.context.scene.frame_set(5)
    ob.swell.decay_ratio = 0.0
    assert np.abs(key_z(ob, 5) - shown).max() > 0.01
    ob.swell.decay_ratio = 1.0
    np.testing.assert_allclose(key_z(ob, 5), shown, atol=1e-6)


def test_a_first_save_moves_the_unsaved_cache_next_to_the_blend(tmp_path):
    ob = new_grid(seed=0)
    unsaved = cache().base_file(ob)
    assert unsaved.name.startswith(f"{cache().SESSION}_") and unsaved.is_file()
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "shot.blend"))
    assert not unsaved.exists()
    assert cache().base_file(ob) == tmp_path / "swell_cache" / f"{ob.swell.cache_id}.npz"
    np.testing.assert_array_equal(source(ob), sample_heights(0))


def test_a_duplicate_gets_its_own_cache_on_its_first_write():
    ob = new_grid(seed=0)
    synthesize(ob)
    original = key_z(ob, 5)
    token = ob.swell.result_token
    dup = ob.copy()
    dup.data = ob.data.copy()
    bpy.context.scene.collection.objects.link(dup)
    assert dup.swell.cache_id == ob.swell.cache_id  # a copy shares the cache until it writes
    synthesize(dup, formula_amplitude=-0.1)
    assert dup.swell.cache_id != ob.swell.cache_id
    assert ob.swell.result_token == token and cache().result_file(ob).is_file()
    # the original's slider still decays its own result
    bpy.context.view_layer.objects.active = ob
    bpy.context.scene.frame_set(5)
    ob.swell.decay_ratio = 0.5
    ob.swell.decay_ratio = 1.0
    np.testing.assert_allclose(key_z(ob, 5), original, atol=1e-6)
    np.testing.assert_array_equal(source(dup), sample_heights(0))


def test_another_grids_cache_is_a_clear_error_not_wrong_heights():
    a = new_grid(seed=0)
    assert bpy.ops.swell.load_sample(rows=ROWS, cols=COLS, frames=FRAMES, seed=1) == {"FINISHED"}
    b = bpy.context.active_object
    shutil.copyfile(cache().base_file(a), cache().base_file(b))  # a's file where b's should be
    with pytest.raises(Exception, match="belongs to another grid"):
        source(b)
    b.swell.target_source = "FORMULA"
    before = addon_module("blender.grid").state_hash(b)
    with pytest.raises(RuntimeError, match="belongs to another grid"):
        bpy.ops.swell.synthesize()
    assert addon_module("blender.grid").state_hash(b) == before


def test_a_cache_for_another_shape_is_refused():
    ob = new_grid(seed=0)
    ob.swell.frames = FRAMES - 2  # as if the file were of another import of other length
    with pytest.raises(Exception, match=f"holds a {FRAMES}x{ROWS}x{COLS} sequence"):
        source(ob)


def test_caches_leave_memory_when_another_file_opens_and_a_changed_file_wins(tmp_path):
    ob = new_grid(seed=0)
    path = cache().base_file(ob)
    source(ob)
    assert str(path) in cache()._MEMORY
    # the file changes on disk (another Blender wrote it): the next load reads it, not the copy in memory
    data = dict(np.load(path))
    data["source"] = data["source"] + np.float32(1.0)
    cache().write_npz(path.with_suffix(".new"), data)  # as the add-on writes: a new file replaces the old
    os.replace(path.with_suffix(".new"), path)
    os.utime(path, ns=(1, 1))
    np.testing.assert_array_equal(source(ob), sample_heights(0) + np.float32(1.0))
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "x.blend"))
    bpy.ops.wm.read_homefile(use_empty=True)
    assert cache()._MEMORY == {}


def test_caches_of_a_gone_unsaved_session_are_removed_at_a_later_start_once_old():
    import time

    folder, _ = cache().cache_dir("")
    old = time.time() - (cache().ORPHAN_DAYS + 1) * 86400
    gone_old = folder / "999999999-0badf00d_deadbeef.npz"  # no process has this id, written days ago
    gone_new = folder / "999999999-0badf00d_cafebabe.npz"  # the same session, written just now: recoverable
    mine = folder / f"{cache().SESSION}_feedface.npz"
    for f in (gone_old, gone_new, mine):
        f.write_bytes(b"x")
    os.utime(gone_old, (old, old))
    os.utime(mine, (old, old))
    # a synthesis's working files: of no use once their Blender is gone, even when just written
    gone_working = folder / f"999999999-0badf00d_deadbeef_0123{cache().SCRATCH_SUFFIX}"
    my_working = folder / f"{cache().SESSION}_feedface_0123{cache().SCRATCH_SUFFIX}"
    for d in (gone_working, my_working):
        d.mkdir()
        (d / "deformed.npy").write_bytes(b"x")
    assert cache().remove_orphans() >= 2
    assert not gone_old.exists() and gone_new.exists() and mine.exists()
    assert not gone_working.exists() and my_working.exists()
    gone_new.unlink()
    mine.unlink()
    import shutil

    shutil.rmtree(my_working)


def test_working_folders_a_crashed_synthesis_left_beside_a_saved_file_go_when_it_opens(tmp_path):
    import shutil

    new_grid(seed=0)
    blend = tmp_path / "shot.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    folder = blend.parent / cache().CACHE_DIR
    crashed = folder / f"999999999-0badf00d_deadbeef_0123{cache().SCRATCH_SUFFIX}"  # its Blender is gone
    running = folder / f"{os.getppid()}-0badf00d_deadbeef_4567{cache().SCRATCH_SUFFIX}"  # another live Blender's
    for d in (crashed, running):
        d.mkdir(parents=True)
        (d / "deformed.npy").write_bytes(b"x")
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    assert not crashed.exists() and running.exists()
    shutil.rmtree(running)


def test_a_recovered_unsaved_file_finds_its_caches():
    # Recover Last Session / Auto Save reopen the grid in another Blender process: another session
    ob = new_grid(seed=0)
    path = cache().base_file(ob)
    real = cache().SESSION
    try:
        cache().SESSION = "1-00000000"
        assert cache().base_file(ob) == path
        np.testing.assert_array_equal(source(ob), sample_heights(0))
    finally:
        cache().SESSION = real


def test_save_as_beside_the_original_gives_the_new_file_caches_of_its_own(tmp_path):
    ob = new_grid(seed=0)
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "shot_v001.blend"))
    synthesize(ob)
    bpy.ops.wm.save_mainfile()
    first_id, first_result = ob.swell.cache_id, cache().result_file(ob)
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "shot_v002.blend"))  # the usual "+" version bump
    assert ob.swell.cache_id != first_id
    for k in range(cache().KEEP_RESULTS + 1):  # v002's own results never prune v001's
        synthesize(ob, formula_amplitude=0.02 + 0.01 * k)
    assert first_result.is_file()
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "shot_copy.blend"), copy=True)
    live = ob.swell.cache_id
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "shot_copy.blend"))
    copy_ob = bpy.data.objects["Swell Grid"]
    assert copy_ob.swell.cache_id != live  # the copy has its own, the file that stayed open kept its ids
    np.testing.assert_array_equal(source(copy_ob), sample_heights(0))
    bpy.ops.wm.open_mainfile(filepath=str(tmp_path / "shot_v001.blend"))
    v1 = bpy.data.objects["Swell Grid"]
    assert v1.swell.cache_id == first_id and cache().result_file(v1) == first_result
    np.testing.assert_array_equal(source(v1), sample_heights(0))


def test_undo_of_a_synthesis_brings_back_the_result_the_slider_decays():
    # Blender's undo (ed.undo) cannot run without a window; it restores the object's properties and shape keys
    # as they were, which is what this does by hand: the slider must then act on the restored result
    ob = new_grid(seed=0)
    synthesize(ob, formula_amplitude=0.06)
    first_token, first = ob.swell.result_token, key_z(ob, 6)
    first_deformed = np.array(cache().load(ob)["deformed"][5])
    synthesize(ob, formula_amplitude=-0.1)
    assert ob.swell.result_token != first_token
    assert np.abs(key_z(ob, 6) - first).max() > 0.01
    ob.swell.result_token = first_token  # "undo"
    addon_module("blender.grid").write_key_heights(
        ob.data.shape_keys.key_blocks["swell_0006"], first, cell_size=ob.swell.cell_size)
    bpy.context.scene.frame_set(6)
    ob.swell.decay_ratio = 0.0
    data = cache().load(ob)
    np.testing.assert_array_equal(data["deformed"][5], first_deformed)
    # (with the decay's skirt the run measured, kept with the result)
    params = replace(addon_module("blender.settings").decay_params(ob.swell), grow=int(data["decay_grow"]))
    skels = {int(i): data["out_skeleton_lines"][k] for k, i in enumerate(data["out_skeleton_ids"])}
    expected = decay_core.decayed_frame(5, data["deformed"], data["out_labels"], skels, params)
    np.testing.assert_allclose(key_z(ob, 6), expected, atol=1e-5)


def test_only_the_newest_results_are_kept():
    ob = new_grid(seed=0)
    keep = cache().KEEP_RESULTS
    for k in range(keep + 2):
        synthesize(ob, formula_amplitude=0.02 + 0.01 * k)
    folder, prefix = cache().cache_dir()
    results = list(folder.glob(f"{prefix}{ob.swell.cache_id}_*.npz"))
    assert len(results) == keep and cache().result_file(ob) in results


@pytest.mark.parametrize("job", ["load", "import", "synthesize", "shot"])
def test_a_job_too_big_for_free_memory_is_refused_before_it_starts(tmp_path, monkeypatch, job):
    bpy.ops.wm.read_homefile(use_empty=True)
    if job in ("synthesize", "shot"):
        assert bpy.ops.swell.load_sample(rows=ROWS, cols=COLS, frames=FRAMES) == {"FINISHED"}
        ob = bpy.context.active_object
        ob.swell.target_source = "FORMULA"
        before = addon_module("blender.grid").state_hash(ob)
    elif job == "import":
        np.savez(tmp_path / "h.npz", heights=sample_heights(0), cell_size=1.0)
    objects = set(bpy.data.objects)
    monkeypatch.setattr(addon_module("swell_addon.memory"), "available_memory", lambda: 1024)
    with pytest.raises(RuntimeError, match=r"needs about .* GiB, but only 0\.0 GiB of memory is free"):
        if job == "load":
            bpy.ops.swell.load_sample(rows=ROWS, cols=COLS, frames=FRAMES)
        elif job == "import":
            bpy.ops.swell.import_height_fields(filepath=str(tmp_path / "h.npz"))
        elif job == "shot":
            bpy.ops.swell.setup_shot()
        else:
            bpy.ops.swell.synthesize()
    assert set(bpy.data.objects) == objects
    if job in ("synthesize", "shot"):
        assert addon_module("blender.grid").state_hash(ob) == before


def test_an_import_into_an_image_sequence_asks_only_for_the_memory_it_takes(tmp_path, monkeypatch):
    """Frames written to files one by one need a fraction of what shape keys need: an import that would not fit
    as shape keys is made as an image sequence (5.4 bytes a cell at its peak, measured; shape keys 24)."""
    bpy.ops.wm.read_homefile(use_empty=True)
    np.savez(tmp_path / "h.npz", heights=sample_heights(0), cell_size=1.0)
    cells = FRAMES * ROWS * COLS
    monkeypatch.setattr(addon_module("swell_addon.memory"), "available_memory", lambda: 10 * cells)
    with pytest.raises(RuntimeError, match="memory is free"):
        bpy.ops.swell.import_height_fields(filepath=str(tmp_path / "h.npz"), storage="SHAPE_KEYS")
    assert bpy.ops.swell.import_height_fields(filepath=str(tmp_path / "h.npz"),
                                              storage="IMAGE_SEQUENCE") == {"FINISHED"}
    assert addon_module("blender.image_frames").uses_images(bpy.context.active_object)


def test_free_memory_is_known_on_this_platform():
    free = addon_module("swell_addon.heightfield").free_memory()
    assert free is not None and 2**20 < free < 2**50


def test_an_unsaved_sessions_caches_outlive_its_quit_for_recovery(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    user = tmp_path / "user"
    script = tmp_path / "session.py"
    zips = sorted((Path(__file__).resolve().parents[2] / "dist").glob("coastal_swell-*linux*.zip"))
    script.write_text(
        "import bpy, os\n"
        f"bpy.ops.extensions.package_install_files(filepath={str(zips[-1])!r}, repo='user_default', "
        "enable_on_install=True)\n"
        "bpy.ops.swell.load_sample(rows=32, cols=40, frames=3)\n"
        "import sys\n"
        "cache = sys.modules['bl_ext.user_default.coastal_swell.blender.cache']\n"
        "print('CACHE', cache.base_file(bpy.context.active_object))\n")
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300,
                       env={**os.environ, "BLENDER_USER_RESOURCES": str(user)})
    line = next((ln for ln in r.stdout.splitlines() if ln.startswith("CACHE ")), None)
    assert r.returncode == 0 and line is not None, r.stderr[-2000:]
    path = Path(line.split(" ", 1)[1])
    assert path.is_file()  # Recover Last Session (quit.blend) can still find it

"""The grid's two storages: shape keys, and an EXR image sequence streamed by Geometry Nodes."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import bpy
import numpy as np
import pytest
from blender_helpers import addon_module, evaluated_heights, point_attribute

FRAMES = (1, 6, 12)  # first, the end of the bend, last


def _synthesize(ob, storage, **settings):
    ob.swell.target_source, ob.swell.deform_frames = "FORMULA", 6
    ob.swell.storage = storage
    for name, value in settings.items():
        setattr(ob.swell, name, value)
    assert bpy.ops.swell.synthesize() == {"FINISHED"}
    return addon_module("blender.export").result_heights(ob)


def _our_keys(ob):
    key = ob.data.shape_keys
    return [] if key is None else [kb.name for kb in key.key_blocks if kb.name.startswith("swell_")]


def test_both_storages_show_the_synthesized_heights_foam_and_velocity(sample_grid):
    ob = sample_grid
    keys = _synthesize(ob, "SHAPE_KEYS")
    assert bpy.ops.swell.setup_shot() == {"FINISHED"}
    on_keys = {f: (evaluated_heights(ob, f), point_attribute(ob, f, "foam", 1), point_attribute(ob, f, "velocity", 3))
               for f in FRAMES}
    images = _synthesize(ob, "IMAGE_SEQUENCE")
    np.testing.assert_array_equal(images, keys)  # the same result, read back from the EXR files
    assert _our_keys(ob) == [] and ob.modifiers[0].name == "Swell Frames"
    assert ob.swell.data_object is None  # the foam holder went: the frames carry foam and velocity
    for f in FRAMES:
        heights, foam, velocity = on_keys[f]
        np.testing.assert_array_equal(evaluated_heights(ob, f), keys[f - 1])
        np.testing.assert_array_equal(evaluated_heights(ob, f), heights)
        np.testing.assert_allclose(point_attribute(ob, f, "foam", 1), foam, atol=1e-6)
        np.testing.assert_allclose(point_attribute(ob, f, "velocity", 3), velocity, atol=1e-5)


def test_switching_storage_converts_at_the_next_synthesize_and_leaves_the_artists_keys(sample_grid):
    ob = sample_grid
    ob.shape_key_add(name="Artist's key", from_mix=False)
    keys = _synthesize(ob, "IMAGE_SEQUENCE")
    image = addon_module("blender.image_frames").image_of(ob)
    assert image is not None and image.source == "SEQUENCE"
    image_name = image.name
    assert "Artist's key" in ob.data.shape_keys.key_blocks
    ob.swell.storage = "SHAPE_KEYS"  # nothing changes until the next Synthesize
    assert ob.modifiers.get("Swell Frames") is not None and _our_keys(ob) == []
    again = _synthesize(ob, "SHAPE_KEYS")
    np.testing.assert_array_equal(again, keys)
    assert ob.modifiers.get("Swell Frames") is None and len(_our_keys(ob)) == ob.swell.frames
    assert image_name not in bpy.data.images  # the add-on's image went with its modifier
    assert "Artist's key" in ob.data.shape_keys.key_blocks
    np.testing.assert_array_equal(evaluated_heights(ob, 6), keys[5])


def test_the_slider_previews_the_current_frame_on_an_image_sequence(sample_grid):
    ob = sample_grid
    _synthesize(ob, "SHAPE_KEYS")
    bpy.context.scene.frame_set(9)
    ob.swell.decay_ratio = 0.3
    on_keys = evaluated_heights(ob, 9)
    ob.swell.decay_ratio = 1.0
    before = _synthesize(ob, "IMAGE_SEQUENCE")
    bpy.context.scene.frame_set(9)
    ob.swell.decay_ratio = 0.3
    np.testing.assert_allclose(evaluated_heights(ob, 9), on_keys, atol=1e-6)  # what the keys' preview shows
    assert np.abs(evaluated_heights(ob, 9) - before[8]).max() > 0.05
    np.testing.assert_array_equal(evaluated_heights(ob, 3), before[2])  # other frames wait for Synthesize


def test_auto_storage_streams_a_shot_whose_keys_would_be_too_large(sample_grid, monkeypatch):
    ob = sample_grid
    storage = addon_module("blender.storage")
    assert storage.chosen(ob) == "SHAPE_KEYS"  # a small grid keeps its keys
    monkeypatch.setattr(storage, "SHAPE_KEY_LIMIT", 1 << 20)
    assert storage.chosen(ob) == "IMAGE_SEQUENCE"
    assert "image sequence" in storage.auto_note(ob, "IMAGE_SEQUENCE")
    _synthesize(ob, "AUTO")
    assert ob.modifiers.get("Swell Frames") is not None and _our_keys(ob) == []


def test_a_saved_image_sequence_shot_reads_its_frames_by_relative_path_wherever_it_goes(sample_grid, tmp_path):
    ob = sample_grid
    heights = _synthesize(ob, "IMAGE_SEQUENCE")
    first = tmp_path / "a" / "shot.blend"
    first.parent.mkdir()
    bpy.ops.wm.save_as_mainfile(filepath=str(first))  # an unsaved session's frames move beside the file
    frames = addon_module("blender.image_frames")
    image = frames.image_of(ob)
    assert image.filepath.startswith("//swell_cache/"), image.filepath
    assert Path(bpy.path.abspath(image.filepath)).is_file()
    second = tmp_path / "b" / "shot.blend"
    second.parent.mkdir()
    bpy.ops.wm.save_as_mainfile(filepath=str(second))  # Save As elsewhere: a copy of the frames goes along
    shutil.rmtree(first.parent)  # the first folder is gone: the second file needs nothing from it
    name = ob.name
    bpy.ops.wm.open_mainfile(filepath=str(second))
    ob = bpy.data.objects[name]
    image = addon_module("blender.image_frames").image_of(ob)
    assert image.filepath.startswith("//swell_cache/"), image.filepath
    for f in FRAMES:
        np.testing.assert_array_equal(evaluated_heights(ob, f), heights[f - 1])


_MEMORY_PROBE = """
import gc, sys
import bpy
bpy.ops.wm.read_homefile(use_empty=True)
kind, frames = sys.argv[1], int(sys.argv[2])
def own():  # Blender's own memory: the file pages of the mapped caches are the system's to drop, not counted
    return next(int(ln.split()[1]) * 1024 for ln in open("/proc/self/status") if ln.startswith("RssAnon"))
gc.collect()
start = own()
bpy.ops.swell.load_sample(rows=200, cols=240, frames=frames, seed=0, storage=kind)
ob = bpy.context.active_object
ob.swell.target_source, ob.swell.deform_frames = "FORMULA", 6
assert bpy.ops.swell.synthesize() == {"FINISHED"}
for f in range(1, frames + 1):  # play the whole shot once
    bpy.context.scene.frame_set(f)
    bpy.context.evaluated_depsgraph_get()
ob.swell.decay_ratio = 0.5  # the slider previews a frame from the cached result
gc.collect()
print("MEMORY", (own() - start) / 2**20)
"""


def _blender_memory(kind, frames, tmp_path):
    """MB a grid of ``frames`` frames takes in a fresh Blender once synthesized and played, the add-on's cached
    arrays included."""
    script = tmp_path / "probe.py"
    script.write_text("import sys\nsys.path[:0] = " + json.dumps([str(Path(__file__).parent)]) +
                      "\nimport conftest\n" + _MEMORY_PROBE)
    r = subprocess.run([sys.executable, str(script), kind, str(frames)], capture_output=True, text=True,
                       timeout=600, env=dict(os.environ))
    line = next((ln for ln in r.stdout.splitlines() if ln.startswith("MEMORY ")), None)
    assert r.returncode == 0 and line is not None, (r.stderr or r.stdout)[-2000:]
    return float(line.split()[1])


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads the resident memory from /proc")
def test_an_image_sequence_keeps_blenders_memory_flat_as_the_shot_gets_longer(tmp_path):
    # 112 frames apart: the image sequence's few MB of noise (allocator arenas, Python's own objects; measured
    # 3.7-10.5 MB over seven runs on both Blender lines, and once 20.6 MB) stay well under the bound. The noise
    # only ever adds, so the image sequence's growth is the smallest of three measurements (of two, 19.4 MB
    # once, on bpy 5.3, against the bound's 18.5)
    def grown_by(kind):
        return _blender_memory(kind, 128, tmp_path) - _blender_memory(kind, 16, tmp_path)

    grown = {"SHAPE_KEYS": grown_by("SHAPE_KEYS"), "IMAGE_SEQUENCE": min(grown_by("IMAGE_SEQUENCE") for _ in range(3))}
    print("grown MB", grown)
    keys_bytes = 112 * 200 * 240 * 24 / 2**20  # 112 more frames of shape keys: 123 MB
    assert grown["SHAPE_KEYS"] > 0.5 * keys_bytes, grown
    assert grown["IMAGE_SEQUENCE"] < 0.15 * keys_bytes, grown


def test_usd_export_of_an_image_sequence_shot_holds_its_heights_and_foam(sample_grid, tmp_path):
    from pxr import Usd, UsdGeom

    ob = sample_grid
    heights = _synthesize(ob, "IMAGE_SEQUENCE")
    bpy.context.view_layer.objects.active = ob
    assert bpy.ops.swell.export_heights(directory=str(tmp_path), format="USD") == {"FINISHED"}
    stage = Usd.Stage.Open(str(tmp_path / f"{bpy.path.clean_name(ob.name)}.usdc"))
    mesh = UsdGeom.Mesh(next(p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)))
    points = mesh.GetPointsAttr()
    assert len(points.GetTimeSamples()) == ob.swell.frames
    up = 2 if stage.GetMetadata("upAxis") == "Z" else 1
    for f in FRAMES:
        t = ob.swell.frame_start + f - 1
        got = np.asarray(points.Get(t))[:, up].reshape(heights.shape[1:])
        np.testing.assert_allclose(got, heights[f - 1] * ob.swell.height_scale, atol=1e-5)
    foam = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("foam")
    assert foam and np.asarray(foam.Get(ob.swell.frame_start + 5)).max() > 0.5  # the crest's foam goes along


def test_a_bat_pack_of_an_image_sequence_shot_renders_elsewhere_without_the_add_on(sample_grid, tmp_path):
    """The farm's packer takes the frames along: the pack, moved, renders with no add-on as the original."""
    import blender_asset_tracer

    sys.path.insert(0, str(Path(__file__).parent))
    from render_saved import preview_settings

    ob = sample_grid
    _synthesize(ob, "IMAGE_SEQUENCE")
    assert bpy.ops.swell.setup_shot() == {"FINISHED"}
    preview_settings(bpy.context.scene, "CYCLES")
    blend = tmp_path / "shot" / "shot.blend"
    blend.parent.mkdir()
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    owner = addon_module("blender.image_frames").OWNER
    for image in (im for im in bpy.data.images if im.get(owner)):  # Report Missing Files finds their files
        assert Path(bpy.path.abspath(image.filepath).replace("<UDIM>", "1001")).is_file(), image.filepath
    bat = [str(Path(sys.executable).with_name("bat"))]
    if int(blender_asset_tracer.__version__.split(".")[0]) >= 2:
        # BAT 2 (Python >= 3.12) reads its arguments after "--", and it packs only the paths Blender reports: of
        # an image sequence its first file, so every frame goes along only through the tiled image's pattern
        bat.append("--")
    packed = subprocess.run([*bat, "pack", str(blend), str(tmp_path / "pack")], capture_output=True, text=True,
                            timeout=300)
    assert packed.returncode == 0, (packed.stderr or packed.stdout)[-2000:]
    farm = tmp_path / "farm" / "shared"
    farm.parent.mkdir()
    shutil.move(tmp_path / "pack", farm)
    exr = sorted(p.name for p in farm.rglob("frame_*.exr"))
    assert len(exr) == ob.swell.frames, exr  # every frame of the sequence went into the pack
    (tmp_path / "shot").rename(tmp_path / "gone")  # the original folder is not there to be found
    here = _render(tmp_path / "gone" / "shot.blend", tmp_path, 9)
    there = _render(farm / "shot.blend", tmp_path, 9)
    assert np.array(here["pixels"]).std() > 0.01
    assert np.abs(np.array(there["pixels"]) - np.array(here["pixels"])).mean() < 1e-6
    assert np.abs(np.array(_render(farm / "shot.blend", tmp_path, 3)["pixels"]) -
                  np.array(there["pixels"])).mean() > 0.005  # the frames play


def _render(blend, tmp_path, frame):
    script = Path(__file__).with_name("render_saved.py")
    r = subprocess.run([sys.executable, str(script), "CYCLES", str(blend), str(tmp_path), str(frame)],
                       capture_output=True, text=True, timeout=600,
                       env={**os.environ, "BLENDER_USER_RESOURCES": str(tmp_path / "user")})
    line = next((ln for ln in r.stdout.splitlines() if ln.startswith("RENDER_STATS ")), None)
    assert r.returncode == 0 and line is not None, (r.stderr or r.stdout)[-2000:]
    return json.loads(line.split(" ", 1)[1])[str(frame)]


def test_each_synthesis_writes_frames_of_its_own_and_only_the_newest_are_kept(sample_grid):
    # undo gives the grid back the image and token it had, so the frames they name must still be there
    ob = sample_grid
    frames = addon_module("blender.image_frames")
    keep = addon_module("blender.cache").KEEP_RESULTS
    shown = []
    for k in range(keep + 2):
        _synthesize(ob, "IMAGE_SEQUENCE", formula_amplitude=0.02 + 0.01 * k)
        shown.append(frames.current_folder(ob))
    assert len(set(shown)) == keep + 2
    assert all(f.is_dir() for f in shown[-keep:]) and not any(f.is_dir() for f in shown[:2])
    folder, prefix = addon_module("blender.cache").grid_dir(ob)
    assert len(list(folder.glob(f"{prefix}{ob.swell.cache_id}_*_frames"))) == keep


def test_a_duplicated_image_sequence_grid_gets_frames_of_its_own(sample_grid):
    ob = sample_grid
    first = _synthesize(ob, "IMAGE_SEQUENCE")
    frames = addon_module("blender.image_frames")
    copy = ob.copy()
    copy.data = ob.data.copy()
    bpy.context.scene.collection.objects.link(copy)
    bpy.context.view_layer.objects.active = copy
    for other in bpy.context.view_layer.objects.selected:
        other.select_set(False)
    copy.select_set(True)
    second = _synthesize(copy, "IMAGE_SEQUENCE", formula_amplitude=-0.1)
    assert copy.swell.cache_id != ob.swell.cache_id
    assert frames.current_folder(copy) != frames.current_folder(ob) and frames.current_folder(ob).is_dir()
    assert frames.image_of(copy) != frames.image_of(ob)
    assert np.abs(second - first).max() > 0.01
    np.testing.assert_array_equal(evaluated_heights(ob, 12), first[11])  # the original plays as before
    np.testing.assert_array_equal(evaluated_heights(copy, 12), second[11])


@pytest.mark.parametrize("storage", ["SHAPE_KEYS", "IMAGE_SEQUENCE"])
def test_with_a_video_the_foam_follows_the_videos_white_water_moved_with_the_wave(sample_grid, tmp_path, storage):
    from PIL import Image

    from swell_addon import foam_and_velocity, make_sample

    ob = sample_grid
    s = ob.swell
    video = make_sample(rows=s.rows, cols=s.cols, frames=s.frames, seed=0).video  # the grid's own sample
    (tmp_path / "video").mkdir()
    for i, frame in enumerate(video):
        Image.fromarray(frame).save(tmp_path / "video" / f"frame_{i + 1:04d}.png")
    s.video_dir = str(tmp_path / "video")
    assert bpy.ops.swell.extract_skeleton() == {"FINISHED"}
    heights = _synthesize(ob, storage)
    assert bpy.ops.swell.setup_shot() == {"FINISHED"}
    data = addon_module("blender.cache").load(ob)
    moved_video = data["out_video"]
    assert moved_video.dtype == np.uint8 and moved_video.shape == heights.shape
    fps = bpy.context.scene.render.fps / bpy.context.scene.render.fps_base
    want = [f for f, _ in foam_and_velocity(heights, fps=fps, video=moved_video)]
    lines = {int(w): data["out_skeleton_lines"][k] for k, w in enumerate(data["out_skeleton_ids"])}
    for t in (2, 9):
        foam = point_attribute(ob, s.frame_start + t, "foam", 1).reshape(heights.shape[1:])
        np.testing.assert_allclose(foam, want[t], atol=1e-5)
        white = moved_video[t] >= np.percentile(moved_video[t], 99)
        assert foam[white].mean() > 0.6 and foam[moved_video[t] <= np.median(moved_video[t])].mean() < 0.05
    crest = max(lines.values(), key=lambda line: np.isfinite(line[9]).sum())[9]
    rows = np.flatnonzero(np.isfinite(crest))
    near = np.abs(np.arange(s.cols)[None, :] - crest[rows, None]) <= 3
    assert foam[rows][near].mean() > 4 * foam.mean()  # on the moved crest

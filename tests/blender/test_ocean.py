"""A height field this project did not make, as a new user would bring it: a Blender Ocean-modifier bake."""

import subprocess
import sys
from pathlib import Path

import bpy
import numpy as np
import pytest
from blender_helpers import addon_module
from scipy import ndimage as ndi

from swell_addon import pipeline, skeleton


def bake_ocean(folder, frames=12):
    """EXR files of a Blender Ocean bake, made in a separate process (see ocean_bake.py)."""
    script = Path(__file__).with_name("ocean_bake.py")
    r = subprocess.run([sys.executable, str(script), str(folder), str(frames)], capture_output=True, text=True,
                       timeout=300)
    files = sorted(folder.glob("disp_*.exr"))
    if r.returncode != 0 or len(files) < frames:
        pytest.skip(f"the Ocean bake did not finish: {r.stderr[-500:]}")
    return files


def test_ocean_bake_crest_lands_on_the_target(empty_scene, tmp_path):
    files = bake_ocean(tmp_path)
    assert bpy.ops.swell.import_height_fields(filepath=str(files[0]), cell_size=0.25) == {"FINISHED"}
    ob = bpy.context.active_object
    s = ob.swell
    assert s.frames == len(files)
    assert bpy.ops.swell.extract_skeleton() == {"FINISHED"}
    cached = addon_module("blender.skeleton_view").cached_skeleton(ob)
    s0 = cached.primary_skeleton[0]
    assert np.mean(~np.isnan(s0)) > 0.6  # the crest runs across the grid (until it leaves by a side)
    s.target_source, s.formula, s.formula_amplitude, s.formula_periods = "FORMULA", "SINE", 0.03, 1.0
    s.formula_column = (float(np.nanmean(s0)) + 8) / (s.cols - 1)
    s.deform_frames = 6
    assert bpy.ops.swell.synthesize() == {"FINISHED"}
    result = addon_module("blender.export").result_heights(ob)
    target = addon_module("blender.target_input").target_columns(ob, bpy.context)
    again = skeleton.extract(result[-1:])
    rows = ~np.isnan(s0) & ~np.isnan(target)  # rows the wave crosses
    errors = [np.abs(line[0] - target)[rows] for line in again.skeletons.values()]
    err = min(errors, key=lambda e: np.nanmedian(e))
    # a choppy sea's crest jitters from row to row, so this is looser than the sample's 1.5 cells on 90%
    assert np.nanmedian(err) <= 1.5 and np.mean(err <= 3.0) >= 0.6, (np.nanmedian(err), np.mean(err <= 3.0))
    assert np.isfinite(result).all()
    # the water the wave left is no grainier than the sea around it (the plain fill was 19x here)
    source = addon_module("blender.grid_data").source_heights(ob)
    params = addon_module("blender.settings").swell_params(s)
    holes = pipeline.synthesize(source, params, target=target, skeleton_result=cached).holes
    ratios = []
    for t in range(len(result) // 2, len(result)):
        inner = ndi.binary_erosion(holes[t], iterations=2)
        sea = ~ndi.binary_dilation(holes[t], iterations=6)
        if inner.sum() >= 50:
            lap = ndi.laplace(result[t])
            ratios.append(lap[inner].std() / lap[sea].std())
    print("Laplacian of the fill over the sea's", np.round(ratios, 2))
    assert ratios and np.mean(ratios) <= 3.0, ratios

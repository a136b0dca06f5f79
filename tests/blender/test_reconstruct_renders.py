"""Heights reconstructed from Cycles renders seen from straight above (swell_addon.reconstruct), against the
heights that were rendered: Blender Ocean bakes and ANUGA's coastal run (tools/ocean_corpus.py), and the
Import Video operator on one of them."""

import subprocess
import sys

import bpy
import numpy as np
import pytest
from blender_helpers import evaluated_heights
from corpus_checks import OCEAN_CASES, OCEAN_DISPLACED, ROOT, crest_rows_on_truth, ensure_corpus, slope_correlation

from swell_addon import reconstruct as rc

CORPUS = ROOT / "build" / "corpus"
SUN = (180.0, 30.0)  # the renders' sun: from -x, 30 degrees up (tools/ocean_corpus.py)
FOAMY = {"tma_144_chop15", "tma_144_chop15_displaced"}  # 30-47% of the sea under the bake's foam: no slope to see
# the bakes as the modifier shows them, moved sideways by their choppiness, as well: their crests are sharp
CASES = (*OCEAN_CASES, *(c for c in OCEAN_DISPLACED if c not in FOAMY), "coastal_anuga")
# the displaced seas, whose curvature is skewed: crests sharp, troughs wide (crest_sharpness -1.8, 1.05 and -0.31 on
# their linear solves, the sign saying which side of the axis the estimate was on; the vertical displacement's
# |0.14| at most)
# (the held-out Pierson-Moskowitz bake's displaced surface, choppiness 1, too: "crests", slope correlation 0.76)
SHARP = {"jonswap_256_chop15_displaced", "tma_256_chop05_displaced", "phillips_144_chop05_displaced",
         "pm_196_chop10_displaced"}


@pytest.fixture(scope="session")
def renders():
    return ensure_corpus(CORPUS, CASES)


def _case(renders, case):
    z = np.load(renders / case / "heights.npz")
    land = z["land"] if "land" in z else None
    return z["heights"], float(z["cell_size"]), land, rc.read_video(renders / case / "frames")


def _water(land, shape):
    return np.ones(shape, bool) if land is None else ~np.asarray(land).reshape(-1, *shape).any(axis=0)


@pytest.mark.parametrize("case", [c for c in CASES if c not in FOAMY])
def test_with_the_sun_given_the_slopes_and_the_crests_come_back(renders, case):
    heights, cell, land, video = _case(renders, case)
    rec = rc.reconstruct(video, cell_size=cell, params=rc.ReconstructParams(light=SUN))
    corr = slope_correlation(heights, rec.heights, SUN[0], cell, _water(land, heights.shape[1:]))
    rows = crest_rows_on_truth(rec.heights, heights, land)
    print(case, "slope correlation", round(corr, 3), "crest rows within 3 cells", round(rows, 3))
    assert corr >= 0.7
    assert rows >= 0.8


@pytest.mark.parametrize("case", [c for c in CASES if c not in FOAMY])
def test_with_the_sun_estimated_the_slopes_come_back_and_the_side_is_said(renders, case):
    heights, cell, land, video = _case(renders, case)
    rec = rc.reconstruct(video, cell_size=cell)
    corr = slope_correlation(heights, rec.heights, SUN[0], cell, _water(land, heights.shape[1:]))
    print(case, "estimated", rec.light, rec.sign_cue, "slope correlation", round(corr, 3))
    if case == "coastal_anuga":  # shoaling waves: steep fronts tell the side
        assert rec.sign_cue == "fronts" and corr >= 0.6
    elif case in SHARP:  # a choppy sea: sharp crests, wide troughs
        assert rec.sign_cue == "crests" and corr >= 0.6
    else:  # a linear Ocean sea is the same upside down: the axis is found, the side is said to be a guess
        assert rec.sign_cue == "undecided" and abs(corr) >= 0.6


def test_import_video_makes_a_grid_that_plays_the_reconstruction(empty_scene, renders):
    folder = renders / "tma_256_chop05" / "frames"
    assert bpy.ops.swell.import_video(filepath=str(folder / "frame_0001.png"), cell_size=0.2, fps=12.0,
                                      light="GIVEN", azimuth=SUN[0], elevation=SUN[1], wave_height=0.5) == {"FINISHED"}
    ob = bpy.context.active_object
    s = ob.swell
    assert s.is_grid and (s.frames, s.rows, s.cols) == (24, 256, 256) and abs(s.cell_size - 0.2) < 1e-6
    assert bpy.path.abspath(s.video_dir).rstrip("/") == str(folder)
    want = rc.reconstruct(rc.read_video(folder), cell_size=0.2,
                          params=rc.ReconstructParams(light=SUN, wave_height=0.5)).heights
    for frame in (1, 12, 24):
        np.testing.assert_allclose(evaluated_heights(ob, frame), want[frame - 1], atol=1e-4)


def test_import_video_of_a_bad_folder_says_which_file_and_changes_nothing(empty_scene, tmp_path):
    from PIL import Image

    rng = np.random.default_rng(3)
    for i, size in enumerate(((32, 40), (32, 40), (30, 40))):
        Image.fromarray(rng.integers(60, 200, size, dtype=np.uint8)).save(tmp_path / f"f_{i:02d}.png")
    before = (len(bpy.data.objects), len(bpy.data.meshes))
    with pytest.raises(RuntimeError, match="f_02.png"):
        bpy.ops.swell.import_video(filepath=str(tmp_path / "f_00.png"))
    assert (len(bpy.data.objects), len(bpy.data.meshes)) == before


def test_a_linear_sea_upside_down_lit_from_the_other_side_renders_the_same(renders, tmp_path):
    # why a linear bake's side stays undecided: Cycles' picture of its surface with the sun from -x and of the
    # surface upside down with the sun from +x are the same picture, so nothing in the video can tell them apart
    # (the same surface with the sun turned is another picture); a choppy sea's upside down is no Ocean sea
    script = (
        "import sys, numpy as np; from pathlib import Path; sys.path.insert(0, sys.argv[1])\n"
        "import ocean_corpus as oc\n"
        "z = np.load(sys.argv[2]); h = z['heights'][:2].astype(np.float32); cell = float(z['cell_size'])\n"
        "for name, hh, turn in (('lit', h, 0.0), ('flipped', -h, 180.0), ('turned', h, 180.0)):\n"
        "    oc.render_video(hh, np.zeros_like(hh), cell, Path(sys.argv[3]) / name, sun_turn=turn)\n"
    )
    case = renders / "phillips_144_chop05" / "heights.npz"
    r = subprocess.run([sys.executable, "-c", script, str(ROOT / "tools"), str(case), str(tmp_path)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    lit, flipped, turned = (rc.read_video(tmp_path / name / "frames") for name in ("lit", "flipped", "turned"))
    assert np.corrcoef(lit.ravel(), flipped.ravel())[0, 1] >= 0.99  # 0.998: the same but for Cycles' noise
    assert np.corrcoef(lit.ravel(), turned.ravel())[0, 1] <= -0.9

"""Every stage on a sea this project did not make: ANUGA's run of oblique swell over a barred, dry beach.

The file and the script that made it are in tests/corpus/ and tools/coastal_anuga.py; the figures are
checked against the output heights (see tests/corpus_checks.py), so the add-on's own masks cannot pass them.
"""

import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage as ndi

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import corpus_checks as cc  # noqa: E402

from swell_addon import deform, pipeline, skeleton  # noqa: E402
from swell_addon.errors import SwellInputError  # noqa: E402


@pytest.fixture(scope="module")
def coastal():
    z = np.load(cc.COASTAL)
    return z["heights"], z["land"]


@pytest.fixture(scope="module", params=["land array", "plateau only"])
def coastal_run(request, coastal):
    heights, land = coastal
    return cc.run_case(heights, land=land if request.param == "land array" else None)


def test_every_crest_is_its_own_region_and_no_frame_is_dropped(coastal):
    heights, land = coastal
    spacing = skeleton.wavelength(heights, ~land)
    assert 15 <= spacing <= 40  # the crests are ~27 cells (40 m) apart offshore
    narrow, two = [], []
    for given in (land, None):
        res = skeleton.extract(heights, land=given)
        two.append(cc.rows_on_two_crests(heights, res.labels, spacing=spacing, land=land))
        for t in range(len(heights)):
            lab = res.labels[t]
            assert not (lab[land[t]] > 0).any()  # the dry beach is never part of a wave
            ids = np.unique(lab[lab > 0])
            assert len(ids) >= 5, t  # six to eight crests in view: none dropped, none merged into one blob
            assert (lab > 0).mean() < 0.45, t
            for w in ids:  # one crest per region: no row of it reaches across to the next crest
                cells = lab == w
                rows = np.flatnonzero(cells.any(axis=1))
                cols = np.where(cells[rows], np.arange(cells.shape[1]), -1)
                extent = cols.max(axis=1) - np.where(cells[rows], cols, 10**6).min(axis=1)
                narrow.extend(extent < 0.75 * spacing)
    # where two crests meet near the inlet a region can join them for a few rows: 3% of region rows at HEAD
    assert np.mean(narrow) >= 0.95, np.mean(narrow)
    # and on the heights themselves (not by the region's width): a region row holding two crests with a trough
    # between them (corpus_checks.rows_on_two_crests), 0.5% of a frame's region rows at most, 0.01% over the shot
    assert all(worst <= 0.02 and shot <= 0.005 for worst, shot in two), two
    # (the figure sees a region that spans the sea: one region over all the water holds two crests on most rows)
    assert cc.rows_on_two_crests(heights, (~land).astype(np.int32), spacing=spacing, land=land)[1] >= 0.5


def test_a_crest_keeps_its_id_for_its_whole_life(coastal):
    heights, land = coastal
    res = skeleton.extract(heights, land=land)
    lives = sorted((len(res.frames_of(w)) for w in res.skeletons), reverse=True)
    # crests travel ~1/3 of their spacing a frame here; at least four are followed through all 48 frames
    assert lives[3] == len(heights), lives[:6]


def test_crest_lands_on_the_curve_without_tearing_and_decays_away(coastal_run):
    f = coastal_run
    assert f["moved"] == f["wave"] and f["moved_frames"] >= f["frames"] - 2 and f["faint_frames"] == [], f
    assert f["crest_median_cells"] <= 1.5 and f["crest_within_3"] >= 0.9, f
    assert f["lap_mean_max"] <= 1.5 and f["lap_spike_max"] <= 2.0, f
    assert f["decay_lap_mean"] <= 1.5 and f["decay_lap_spike"] <= 2.0, f
    assert f["decay_every_lap_mean"] <= 1.5 and f["decay_every_lap_spike"] <= 2.0, f  # every wave, every frame
    assert f["decay_every_step"] <= 1.5, f  # and no frame springs back (0.5x the undecayed result's change)
    # the same without a bend
    assert f["decay_input_lap_mean"] <= 1.5 and f["decay_input_lap_spike"] <= 2.0 and f["decay_input_step"] <= 1.5, f
    for key in ("half", "over_shot"):  # at half height, and dying down over the whole shot
        assert f[f"decay_{key}_lap_mean"] <= 1.5 and f[f"decay_{key}_lap_spike"] <= 1.5, f
        assert f[f"decay_{key}_step"] <= 1.5, f
    assert f["decay_crest_prominence"] <= 0.2, f  # the crest stands no more above its sides than a fifth
    # the sea's own texture comes through the full decay (a known texture laid on the frame)
    assert 0.7 <= f["decay_texture_kept"] <= 1.5 and f["decay_texture_corr"] >= 0.85, f


def test_every_crest_of_the_coastal_run_an_artist_could_pick_lands_on_the_curve_without_tearing(coastal):
    heights, land = coastal
    f = cc.every_wave(heights, land, 8)
    bent = {w: g for w, g in f["waves"].items() if "error" not in g}
    assert len(bent) >= 4, f
    for w, g in f["waves"].items():
        if w not in bent:  # the curve drawn for one lies nearer a crest that leaves the grid within the bend:
            assert "lost in frame" in g["error"], (w, g)  # refused with the frame, never bent wrongly
    for w, g in bent.items():
        assert g["crest_at_end_of_bend"] >= 0.9 and g["lap_mean_max"] <= 1.5 and g["lap_spike_max"] <= 2.0, (w, g)
        assert g["faint_frames"] == [], (w, g)  # the crest shows on the curve in every frame it is bent in


def test_a_run_that_would_bend_nothing_is_an_error(coastal):
    heights, land = coastal
    sk = skeleton.extract(heights, land=land)
    wave = cc.longest_lived(sk, 12)
    ok = ~np.isnan(sk.skeletons[wave][0])
    on_the_crest = np.where(ok, sk.skeletons[wave][0], np.nan)
    # a curve lying on the beach, which no crest crosses
    beach = np.where(ok, heights.shape[2] - 3.0, np.nan)
    with pytest.raises(SwellInputError):
        pipeline.synthesize(heights, pipeline.SwellParams(deform_frames=12), target=beach, skeleton_result=sk)
    # a wave that is lost before the deformation ends: the message names the frame
    short = pipeline.SwellParams(deform_frames=200)
    res_sk = skeleton.SkeletonResult(labels=sk.labels.copy(), skeletons=dict(sk.skeletons), primary=sk.primary)
    res_sk.labels[30:][res_sk.labels[30:] == wave] = 0
    res_sk.skeletons[wave] = sk.skeletons[wave].copy()
    res_sk.skeletons[wave][30:] = np.nan
    with pytest.raises(SwellInputError, match="lost in frame 30"):
        pipeline.synthesize(heights, short, target=on_the_crest + 3, skeleton_result=res_sk)


def test_a_curve_drawn_beside_a_crest_short_in_the_first_frame_bends_it_not_one_across_the_grid():
    # a long swell (PM 256², wind 6 m/s: crests 128 cells apart), the curve drawn the grid's whole height 4
    # cells beside a crest that crossed 69 of its rows in the first frame; another crest crossed 151 of them,
    # 216 cells off, and was the one bent
    frames, rows = 4, 241
    near, far = np.full((frames, rows), np.nan), np.full((frames, rows), np.nan)
    near[0, :69], near[1:] = 48.0, 48.0
    far[:, :151] = 233.0
    target = np.full(rows, 52.0)
    assert pipeline.nearest_wave({1: near, 2: far}, target) == 2  # not knowing how far apart crests lie
    assert pipeline.nearest_wave({1: near, 2: far}, target, spacing=128.0) == 1
    # a crest within half a spacing that crosses a third of the rows still beats a blob nearer a few of them
    blob = np.full((frames, rows), np.nan)
    blob[:, 30:40] = 52.0
    assert pipeline.nearest_wave({1: near, 3: blob}, np.where(np.arange(rows) < 69, 52.0, np.nan), spacing=128.0) == 1
    # and a crest more than half a spacing off, crossing every row, beats a blob on the curve (a curve drawn far
    # from the crest it is for, or a spacing read too short from a video's small lit patches)
    on_curve = np.where(np.isnan(blob), np.nan, 150.0)
    assert pipeline.nearest_wave({2: far, 3: on_curve}, np.full(rows, 150.0), spacing=128.0) == 2


def test_a_sea_whose_crests_run_along_the_rows_is_refused_not_bent_wrongly(coastal):
    heights, land = coastal
    # the coastal run travels 10 degrees from x; turned a quarter, its crests run along the rows, and a bend (a
    # column per row) moved the wrong water and reported success: the crest within 3 cells of the curve on 7%
    # of the rows of an Ocean bake turned so
    turned, turned_land = np.rot90(heights, axes=(1, 2)), np.rot90(land, axes=(1, 2))
    angle, coherence = skeleton.slope_direction(turned, turned_land)
    assert angle > 75 and coherence > 0.9, (angle, coherence)
    with pytest.raises(SwellInputError, match="crests run along the grid's x axis: the sea travels [78][0-9] degrees"):
        pipeline.synthesize(turned, pipeline.SwellParams(deform_frames=12), target=np.full(turned.shape[1], 70.0),
                            land=turned_land)
    assert skeleton.slope_direction(heights, land)[0] < 15


def test_a_turned_sequence_turns_its_dry_land_with_it():
    from swell_addon.heightfield import HeightSequence, turned

    rng = np.random.default_rng(17)
    heights = rng.normal(size=(3, 8, 12)).astype(np.float32)
    for land in (rng.random((8, 12)) > 0.7, rng.random((3, 8, 12)) > 0.7):
        seq = turned(HeightSequence(heights, cell_size=0.5, land=land), 1)
        assert seq.heights.shape == (3, 12, 8) and seq.cell_size == 0.5 and seq.heights.flags.c_contiguous
        np.testing.assert_array_equal(seq.heights, np.rot90(heights, axes=(1, 2)))
        np.testing.assert_array_equal(seq.land, np.rot90(land, axes=(-2, -1)))
        assert turned(seq, 3).heights.tobytes() == heights.tobytes()  # a whole turn gives the file back


def test_cli_reports_which_wave_moved_and_exits_2_when_nothing_would(tmp_path, coastal):
    from swell_addon.cli import main

    heights, land = coastal
    sk = skeleton.extract(heights, land=land)
    wave = cc.longest_lived(sk, 12)
    target = cc.target_for(sk.skeletons, wave)
    rows = np.flatnonzero(~np.isnan(target))
    (tmp_path / "t.json").write_text(json.dumps({"points": [[float(target[r]), float(r)] for r in rows]}))
    args = ["synth", "--heights", str(cc.COASTAL), "--target", str(tmp_path / "t.json"), "--deform-frames", "12",
            "--out", str(tmp_path / "o.npz"), "--json"]
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(args) == 0
    report = json.loads(out.getvalue().strip().splitlines()[-1])
    assert report["moved"] == wave and report["moved_frames"] >= 40 and report["faint_frames"] == []
    assert {"frames", "shape", "seconds"} <= set(report)
    saved = np.load(tmp_path / "o.npz")  # the result can be the next run's input: the beach goes with it
    np.testing.assert_array_equal(saved["land"], land)
    assert saved["heights"].shape == heights.shape
    assert float(saved["cell_size"]) == float(np.load(cc.COASTAL)["cell_size"])
    from swell_addon import load_heights

    assert float(saved["fps"]) == load_heights(cc.COASTAL).fps
    (tmp_path / "b.json").write_text(json.dumps({"points": [[173.0, 0.0], [173.0, 143.0]]}))
    args[4] = str(tmp_path / "b.json")
    assert main(args) == 2


def test_cli_exits_2_naming_the_frame_where_the_wave_to_bend_is_lost_and_writes_nothing(tmp_path, coastal, capsys):
    from swell_addon.cli import main

    heights, land = coastal
    sk = skeleton.extract(heights, land=land)
    # a crest in view from the first frame that leaves the grid before a 12-frame bend ends
    gone = [w for w in sk.skeletons if sk.frames_of(w).size and sk.frames_of(w)[0] == 0 and sk.frames_of(w)[-1] < 11
            and np.isfinite(sk.skeletons[w][0]).sum() >= 60]
    assert gone, {w: sk.frames_of(w)[[0, -1]] for w in sk.skeletons if sk.frames_of(w).size}
    wave = gone[0]
    target = cc.target_for(sk.skeletons, wave)
    rows = np.flatnonzero(~np.isnan(target))
    (tmp_path / "t.json").write_text(json.dumps({"points": [[float(target[r]), float(r)] for r in rows]}))
    code = main(["synth", "--heights", str(cc.COASTAL), "--target", str(tmp_path / "t.json"), "--deform-frames",
                 "12", "--out", str(tmp_path / "o.npz"), "--json"])
    err = capsys.readouterr().err
    assert code == 2 and f"(wave {wave}, first seen in frame 0) is lost in frame {sk.frames_of(wave)[-1] + 1}" in err
    assert not (tmp_path / "o.npz").exists()


def test_a_curve_over_the_dry_beach_is_refused(coastal):
    heights, land = coastal
    beach = np.full(heights.shape[1], heights.shape[2] - 3.0)
    with pytest.raises(SwellInputError, match="dry land"):
        pipeline.synthesize(heights, pipeline.SwellParams(deform_frames=12), target=beach, land=land)


def test_a_crest_unseen_for_a_frame_is_carried_through_it():
    labels = np.zeros((3, 10, 30), np.uint8)
    labels[0, :, 4:7] = 1
    labels[2, :, 12:15] = 1
    lines = np.full((3, 10), np.nan)
    lines[0], lines[2] = 5.0, 13.0
    skeleton.bridge_gaps(labels, {1: lines})
    assert np.all(np.flatnonzero(labels[1, 5] == 1) == [8, 9, 10])  # half way, moved with the line
    np.testing.assert_allclose(lines[1], 9.0)


def _crest_with_a_lit_patch_behind(jumped: set):
    """A crest travelling a column a frame (mask 6 wide, line at 30 + t); in the ``jumped`` frames its id is on
    a patch 14 columns behind it instead (a video's mask losing the crest for a frame), the crest unlabelled."""
    frames, rows, cols = 5, 40, 60
    labels = np.zeros((frames, rows, cols), np.int32)
    lines = np.full((frames, rows), np.nan)
    for t in range(frames):
        at = 30 + t - (14 if t in jumped else 0)
        labels[t, :, at - 3 : at + 3] = 1
        lines[t] = at
    return labels, lines


def test_a_crest_whose_id_jumps_to_a_patch_behind_it_for_a_frame_is_carried_through_that_frame():
    # the displaced JONSWAP render (video mode): the 2nd crest's line jumped 14 cells back for frame 3, 16 off
    # the height ridge; bent, its crest was carried onto the curve faintly there and the neighbour's cells moved
    # for that frame alone (the output's change 3.8x the input's, 1.1x now)
    labels, lines = _crest_with_a_lit_patch_behind({2})
    skeletons = {1: lines.copy()}
    assert skeleton.drop_line_jumps(labels, skeletons) == [(1, 2)]
    skeleton.bridge_gaps(labels, skeletons)
    np.testing.assert_allclose(skeletons[1][2], 32.0)  # where the crest is: half way between frames 1 and 3
    assert np.all(np.flatnonzero(labels[2, 20] == 1) == np.arange(29, 35))  # its mask moved along with it
    np.testing.assert_array_equal(np.delete(skeletons[1], 2, axis=0), np.delete(lines, 2, axis=0))
    # a crest whose id moves on to the patch and stays there keeps it: only a jump away and back is taken off
    labels, lines = _crest_with_a_lit_patch_behind({2, 3, 4})
    skeletons = {1: lines.copy()}
    assert skeleton.drop_line_jumps(labels, skeletons) == []
    np.testing.assert_array_equal(skeletons[1], lines)
    # nor is a jump where another wave holds all the water the crest would be carried onto: it could not be
    # carried through that frame, and a run bending it would be refused as lost there
    labels, lines = _crest_with_a_lit_patch_behind({2})
    labels[2, :, 24:40] = 2
    skeletons = {1: lines.copy()}
    assert skeleton.drop_line_jumps(labels, skeletons) == []
    np.testing.assert_array_equal(skeletons[1], lines)


def _crest_whose_id_goes_to_another(at: int, *, frames: int = 8, speed: float = 1.0, back=()):
    """A crest travelling ``speed`` columns a frame (mask 6 wide); from frame ``at`` on its id is on another crest
    20 columns behind where it would be, travelling a column a frame the other way (the first ran into the next
    crest and was gone), but in the ``back`` frames on its own crest again."""
    rows, cols = 40, int(80 + speed * frames)
    labels = np.zeros((frames, rows, cols), np.uint8)
    lines = np.full((frames, rows), np.nan)
    for t in range(frames):
        c = 60 + speed * t if t < at else 60 + speed * at - 20 - (t - at)
        if t in back:  # back on its own crest
            c = 60 + speed * t
        labels[t, :, int(c) - 3 : int(c) + 3] = 1
        lines[t] = c
    return labels, lines


def test_a_crest_whose_id_goes_over_to_another_crest_for_good_is_split_off_there():
    # a held-out long swell (PM 256², wind 6 m/s): a short crest ran into the next and was gone in frame 13; in
    # frame 14 its id went to another crest 20 cells behind, which the run then pulled onto the curve in its
    # place (the output's change after the bend 2.8x the input's, 1.1x once split)
    labels, lines = _crest_whose_id_goes_to_another(5)
    skeletons = {1: lines.copy()}
    labels, split = skeleton.split_line_jumps(labels, skeletons)
    assert split == {2: 1}
    np.testing.assert_array_equal(skeletons[1][:5], lines[:5])
    assert np.isnan(skeletons[1][5:]).all() and np.isnan(skeletons[2][:5]).all()
    np.testing.assert_array_equal(skeletons[2][5:], lines[5:])
    assert set(np.unique(labels[:5])) == {0, 1} and set(np.unique(labels[5:])) == {0, 2}
    # a fast crest is judged against its own travel: 12 columns a frame is no jump
    labels, lines = _crest_whose_id_goes_to_another(99, speed=12.0)
    skeletons = {1: lines.copy()}
    assert skeleton.split_line_jumps(labels, skeletons)[1] == {}
    np.testing.assert_array_equal(skeletons[1], lines)
    # ...and no move is judged before two in a row agree: a first move that was itself a jump starts over
    for at in (1, 2):
        labels, lines = _crest_whose_id_goes_to_another(at)
        assert skeleton.split_line_jumps(labels, {1: lines.copy()})[1] == {}
    # a line away for two frames (up to the frames a crest may go unseen, 2) and back keeps its id; for 3, not
    labels, lines = _crest_whose_id_goes_to_another(4, back={6, 7})
    skeletons = {1: lines.copy()}
    assert skeleton.split_line_jumps(labels, skeletons)[1] == {}
    np.testing.assert_array_equal(skeletons[1], lines)
    labels, lines = _crest_whose_id_goes_to_another(4, back={7})
    labels, split = skeleton.split_line_jumps(labels, {1: lines.copy()})
    # (frames 4-6 a new wave; frame 7, back on the first crest, a third: a crest's id is not given back)
    assert split == {2: 1, 3: 2} and np.all(labels[4:7].max(axis=(1, 2)) == 2) and labels[7].max() == 3


def test_a_split_off_id_past_255_waves_moves_the_labels_up_a_type():
    labels, lines = _crest_whose_id_goes_to_another(5)
    labels[labels == 1] = 255
    labels, split = skeleton.split_line_jumps(labels, {255: lines.copy()})
    assert split == {256: 255} and labels.dtype == np.uint16 and np.all(labels[5:].max(axis=(1, 2)) == 256)


def test_a_crest_line_on_a_wide_mask_lies_on_the_ridge_not_at_the_searchs_end():
    # a short crest on a long swell's flank (PM 256², wind 6 m/s): its mask's middle lay 8-14 cells from the
    # ridge, and the line, left where the search ended, was carried onto the curve that far from the crest
    rows, cols = 80, 100
    c = np.arange(cols, dtype=np.float64)
    heights = np.repeat(np.exp(-(((c - 62.0) / 25.0) ** 2))[None, :], rows, axis=0)  # rises all the way to 62
    region = np.zeros((rows, cols), bool)
    region[:, 20:71] = True  # its middle, 45, is 17 cells from the ridge
    inner = slice(30, 50)  # (the thinned mask's ends fork into its corners)
    np.testing.assert_allclose(skeleton.skeleton_columns(region, heights, search=8)[inner], 54.0, atol=1.0)
    np.testing.assert_allclose(skeleton.skeleton_columns(region, heights, search=8, climb=16)[inner], 62.0,
                               atol=0.5)
    # the climb stays inside the mask: where the ridge lies beyond it, the line stops at the mask's edge
    region[:, 56:] = False
    np.testing.assert_allclose(skeleton.skeleton_columns(region, heights, search=8, climb=16)[inner], 55.0,
                               atol=1.0)
    # and only runs of rows climb: a row alone at the search's end keeps its place, and so do the rows beside it
    region[:, 56:71] = True
    line = np.full(rows, 45.0)
    lone = np.repeat(np.exp(-(((c - 45.0) / 4.0) ** 2))[None, :], rows, axis=0)  # the crest on the mask's middle
    lone[40] = np.exp(-(((c - 62.0) / 25.0) ** 2))  # but on one row the water rises past the search's end
    got = skeleton.refine_to_ridge(line, lone, region, search=8, climb=16)
    np.testing.assert_allclose(got[[39, 41]], 45.0, atol=0.5)
    assert abs(got[40] - 54.0) <= 1.0, got[40]  # the search's end, as without the climb


def test_a_crest_that_runs_into_another_for_a_few_frames_stays_on_the_curve():
    # a held-out TMA 256² sea (wave alignment 0.3): a short crest ran into a long one side by side for a few
    # frames, its mask there the flank the other's leaves; the bend moved the flank, the ridge stayed where it
    # was, and the run said the crest was bent in every frame
    heights, sk = cc.merging_crest_sea({5, 6, 7})
    res = pipeline.synthesize(heights, pipeline.SwellParams(deform_frames=3), target=np.full(heights.shape[1], 50.0),
                              skeleton_result=sk)
    crest = res.heights[:, :, 20:65].argmax(axis=2) + 20  # each row's crest column, frame by frame
    assert np.all(np.mean(np.abs(crest[3:] - 50) <= 2, axis=1) >= 0.9), crest[3:]
    assert res.faint == () and res.moved_frames == 10 - 1  # frame 0 is where the bend starts: nothing moves
    # the other crest keeps its place and height
    other = res.heights[:, :, 65:90]
    assert np.all(other.argmax(axis=2) + 65 == 75) and np.all(other.max(axis=2) >= 0.9)


def test_a_crest_carried_only_faintly_onto_the_curve_is_reported_not_counted_as_bent():
    # most of the water a crest 2 cells from the grid's side is moved in from lies past the side: 28 cells in,
    # it shows at under a quarter of its height
    heights, sk = cc.edge_crest_sea()
    res = pipeline.synthesize(heights, pipeline.SwellParams(deform_frames=3), target=np.full(heights.shape[1], 30.0),
                              skeleton_result=sk)
    assert res.faint == (2, 3, 4, 5, 6, 7) and res.moved == 1 and res.moved_frames == 1, (res.faint, res.moved_frames)
    assert np.all(np.median(res.heights[3:].max(axis=2), axis=1) < 0.3)
    assert pipeline.faint_warning(res.moved, res.faint) == (
        "wave 1 is only faintly carried onto the target in frames 2-7: it runs into another crest there, or the "
        "water it is moved from lies past the grid's side")
    # 10 cells in it shows: nothing to report
    res = pipeline.synthesize(heights, pipeline.SwellParams(deform_frames=3), target=np.full(heights.shape[1], 10.0),
                              skeleton_result=sk)
    assert res.faint == () and res.moved_frames == 7
    # a crest that would show only faintly in every frame it is bent in: refused, naming them
    with pytest.raises(SwellInputError, match=r"wave 1 would only faintly be carried onto the target in every frame "
                                              r"it is bent in \(frames 1-7\)"):
        pipeline.synthesize(heights, pipeline.SwellParams(deform_frames=3), target=np.full(heights.shape[1], 60.0),
                            skeleton_result=sk)


def test_a_crest_pulled_in_from_the_grids_side_has_no_cliff_behind_it():
    # what lay behind the crest is past the side: the moved crest fades in over its shift, and the fade met the
    # water behind it at a cliff (the changed cells' 99.9th-percentile |Laplacian| 2.2-2.9x the sea's)
    heights, sk = cc.edge_crest_sea()
    bent = {}
    for curve in (6.0, 10.0, 16.0):
        res = bent[curve] = pipeline.synthesize(heights, pipeline.SwellParams(deform_frames=3),
                                                target=np.full(heights.shape[1], curve), skeleton_result=sk)
        spikes = [cc.roughness(heights[t], res.heights[t])[1] for t in range(1, heights.shape[0])]
        assert max(spikes) <= 2.0, (curve, spikes)
    # and 10 cells in, the crest is on the curve at its height
    crest = bent[10.0].heights[3:, :, :30]
    assert np.all(np.median(crest.argmax(axis=2), axis=1) == 10) and np.all(np.median(crest.max(axis=2), axis=1) > 0.9)


def test_a_skirt_stops_half_way_to_the_next_crest():
    from swell_addon.deform import wave_region

    mine = np.zeros((20, 60), bool)
    mine[:, 20:22] = True
    others = np.zeros_like(mine)
    others[:, 40:42] = True
    region = wave_region(mine, margin=15, others=others)
    assert region[:, 21 + 9].all() and not region[:, 21 + 11].any()  # the next crest's side is left alone
    assert region[:, 21 - 15].all()  # where there is no neighbour the full skirt moves


def test_a_crest_moved_in_from_the_grid_edge_ends_without_a_cliff():
    from scipy import ndimage as ndi

    from swell_addon.deform import move_wave

    cols = np.arange(80)[None, :]
    height = np.repeat(np.exp(-((cols - 1.0) / 6.0) ** 2), 30, axis=0).astype(np.float32)  # crest at the edge
    region = np.zeros(height.shape, bool)
    region[:, :20] = True
    mv = move_wave(height, region, np.full(30, -24.0), soft=3.0)
    out = mv.composite(height, np.zeros_like(height))
    # the moved crest fades in over half its 24-cell shift: no step steeper than a tenth of its height per cell
    assert np.abs(np.diff(out[15])).max() <= 0.1, np.abs(np.diff(out[15])).max()
    assert np.abs(ndi.laplace(out)).max() <= 0.05


def test_a_crest_moved_in_from_the_grids_side_on_a_crowded_sea_leaves_no_spike_at_the_side():
    from scipy import ndimage as ndi

    from swell_addon.deform import move_wave

    rows, cols = 40, 80
    c = np.arange(cols)[None, :]
    rng = np.random.default_rng(2)
    swell = np.exp(-(((c - 6.0) / 5.0) ** 2)) + 0.3 * np.cos(2 * np.pi * c / 14.0)
    height = (swell.repeat(rows, 0) + 0.02 * ndi.gaussian_filter(rng.normal(size=(rows, cols)), 1.0)).astype(
        np.float32)
    region = np.zeros(height.shape, bool)
    region[:, :10] = True  # the wave reaches the grid's left side and moves 1.7 cells in from it
    mv = move_wave(height, region, np.full(rows, -1.7), soft=4.0)
    out = mv.composite(height, height, fit=True)  # a crowded sea's fade has its curvature fitted
    changed = np.abs(out - height) > 1e-6
    spike = np.abs(ndi.laplace(out.astype(np.float64)))[changed].max()
    # before: the moved surface was 0 past the side, and the fit read it there: 2.5x the sea's 99.9th percentile
    assert spike <= 1.2 * np.percentile(np.abs(ndi.laplace(height.astype(np.float64))), 99.9), spike


def test_a_wave_decays_without_a_crease_where_its_ring_runs_off_the_grid():
    from scipy import ndimage as ndi

    from swell_addon import decay

    rows, cols = 80, 60
    r = np.arange(rows)[:, None]
    c = np.arange(cols)[None, :]
    crest = 30.0 + 0.35 * r  # leans towards the right side: the ring in front of it leaves the grid half way
    rng = np.random.default_rng(3)
    # the water ahead of the crest stands higher than behind it (the levels of the ring's two sides differ)
    sea = 0.4 * np.tanh((c - crest) / 6.0) + 0.02 * ndi.gaussian_filter(rng.normal(size=(rows, cols)), 1.0)
    height = (np.exp(-(((c - crest) / 3.0) ** 2)) + sea).astype(np.float32)
    labels = (np.abs(c - crest) <= 2).astype(np.int32)
    flat = decay.decay_frame(height, labels, {1: crest[:, 0]}, 0.0, decay.DecayParams(ratio=0.0))
    changed = np.abs(flat - height) > 1e-4
    spike = np.percentile(np.abs(ndi.laplace(flat))[changed], 99.9) / np.percentile(np.abs(ndi.laplace(height)), 99.9)
    assert spike <= 2.0, spike


def test_a_crest_whose_mask_has_broken_into_patches_decays_along_its_whole_line():
    from swell_addon import decay

    rows, cols = 80, 60
    c = np.arange(cols)[None, :]
    crest = np.full(rows, 30.0)
    height = np.repeat(np.exp(-(((c - 30.0) / 3.0) ** 2)), rows, axis=0).astype(np.float32)
    labels = np.zeros((rows, cols), np.int32)
    labels[35:45, 28:33] = 1  # a dying crest: the mask holds one patch, the tracked line the whole crest
    flat = decay.decay_frame(height, labels, {1: crest}, 0.0, decay.DecayParams(ratio=0.0))
    standing = flat[:, 30] - 0.5 * (flat[:, 22] + flat[:, 38])
    assert np.all(standing <= 0.2 * (height[0, 30] - height[0, 22])), standing.max()


def test_two_crests_that_touch_for_a_frame_keep_their_own_ids():
    rows, cols, frames = 40, 60, 4
    c = np.arange(cols)[None, :]
    images, masks = [], []
    for t in range(frames):
        a, b = 15 + t, 35 + t  # both travel one cell a frame
        img = np.exp(-((c - a) / 3.0) ** 2) + np.exp(-((c - b) / 3.0) ** 2)
        m = (np.abs(c - a) <= 2) | (np.abs(c - b) <= 2)
        if t == 2:  # a saddle between them rises into the mask: one region spans both crests
            m = m | ((c > a) & (c < b) & (np.arange(rows)[:, None] > 25))
        images.append(np.repeat(img, rows, axis=0))
        masks.append(np.repeat(m, rows, axis=0) if m.shape[0] == 1 else m)
    images, masks = np.array(images, np.float32), np.array(masks)
    merged = skeleton.track(masks)
    assert merged[2, 10, 17] == merged[2, 10, 37]  # without the image the touching crests are one region
    lab = skeleton.track(masks, images=images)
    for t in range(frames):
        assert lab[t, 10, 15 + t] == lab[0, 10, 15] and lab[t, 10, 35 + t] == lab[0, 10, 35], t
    assert lab[0, 10, 15] != lab[0, 10, 35]
    # the saddle's cells go to the crest they drain to
    assert lab[2, 30, 20] == lab[0, 10, 15] and lab[2, 30, 32] == lab[0, 10, 35]


def test_two_crests_one_region_from_the_first_frame_on_get_their_own_ids_there():
    # a choppy sea's crests join in a network round its troughs: in the first frames one region held every
    # crest, with no crest of an earlier frame to split it by, and the crest a run followed jumped between them
    rows, cols, frames = 40, 70, 6
    c = np.arange(cols)[None, :]
    images, masks = [], []
    for t in range(frames):
        a, b = 15 + 2 * t, 40 + 2 * t
        img = np.exp(-((c - a) / 3.0) ** 2) + np.exp(-((c - b) / 3.0) ** 2)
        m = (np.abs(c - a) <= 2) | (np.abs(c - b) <= 2)
        if t < 2:  # the saddle between them lies within the mask on every row
            m = m | ((c > a) & (c < b))
        images.append(np.repeat(img, rows, axis=0))
        masks.append(np.repeat(m, rows, axis=0))
    images, masks = np.array(images, np.float32), np.array(masks)
    assert skeleton.label_frame(masks[0])[1] == 1
    lab = skeleton.track(masks, images=images, heights=True)
    for t in range(frames):
        assert lab[t, 10, 15 + 2 * t] == lab[-1, 10, 25] and lab[t, 10, 40 + 2 * t] == lab[-1, 10, 50], t
    assert lab[0, 10, 15] != lab[0, 10, 40]
    # the cells between go to the crest they drain to
    assert lab[0, 10, 20] == lab[0, 10, 15] and lab[0, 10, 35] == lab[0, 10, 40]
    # without the first frames tracked backwards the region stays one crest there
    alone = skeleton.track(masks, images=images, heights=True, seed_frames=0)
    assert alone[0, 10, 15] == alone[0, 10, 40]


def _forked_crest(frames=5, rows=60, cols=80):
    """A crest travelling a column a frame, forked at its top: its main ridge and, on rows 0-14, a second one
    16 columns ahead; labels, heights and the main line per frame."""
    c = np.arange(cols)[None, :]
    labels = np.zeros((frames, rows, cols), np.int32)
    heights = np.zeros((frames, rows, cols), np.float32)
    for t in range(frames):
        heights[t] = np.exp(-(((c - 30.0 - t) / 2.0) ** 2))
        heights[t, :15] = np.maximum(heights[t, :15], np.exp(-(((c - 46.0 - t) / 2.0) ** 2))[0])
        labels[t][np.abs(c - 30 - t).repeat(rows, 0) <= 3] = 1
        labels[t, :15][np.abs(c - 46 - t).repeat(15, 0) <= 3] = 1
    return labels, heights, np.array([np.full(rows, 30.0 + t) for t in range(frames)])


def test_a_forked_crests_line_does_not_swing_to_the_other_branch_and_back():
    labels, heights, lines = _forked_crest()
    swung = lines.copy()
    swung[2, :15] += 16.0  # frame 2 only: the longest path took the other branch of the tip
    skeletons = {1: swung.copy()}
    skeleton.keep_branches(skeletons, labels, heights)
    np.testing.assert_allclose(skeletons[1][2], lines[2], atol=0.25)  # back on the branch it was on
    np.testing.assert_array_equal(np.delete(skeletons[1], 2, axis=0), np.delete(swung, 2, axis=0))
    moved_on = lines.copy()
    moved_on[2:, :15] += 16.0  # from frame 2 on: the crest has gone over to that branch, and is left there
    skeletons = {1: moved_on.copy()}
    skeleton.keep_branches(skeletons, labels, heights)
    np.testing.assert_array_equal(skeletons[1], moved_on)


def test_a_crest_keeps_its_id_when_a_piece_beside_it_merges_into_it():
    # frame 0: a long crest at column 50 and a short piece of crest 6 cells off it; frame 1: the piece is gone
    # (into the crest), and another crest lies 20 cells away, within the gate of the first but not of the piece
    rows, cols = 100, 100
    masks = np.zeros((2, rows, cols), bool)
    masks[:, :, 48:53] = True
    masks[0, 40:51, 55:58] = True
    masks[1, :, 28:33] = True
    lab = skeleton.track(masks, gate=24.0)
    # made to match both predictions, the assignment moved the crest's id onto the other crest, 20 cells off,
    # and let the piece take the crest
    assert lab[1, 10, 50] == lab[0, 10, 50], (lab[0, 10, 50], lab[1, 10, 50])
    assert lab[1, 10, 30] not in (lab[0, 10, 50], lab[0, 45, 56])


def test_a_short_piece_beside_a_long_crest_does_not_take_the_crests_continuation():
    # frames 0-2: a 100-row crest and a 15-row piece 6 cells behind its lower end, both travelling a cell a
    # frame; frame 3: the crest comes in two parts on its own line, the piece is gone (into the lower part)
    rows, cols = 120, 100
    masks = np.zeros((4, rows, cols), bool)
    for t in range(3):
        masks[t, 10:110, 57 - t : 64 - t] = True
        masks[t, 95:110, 66 - t : 69 - t] = True
    masks[3, 10:40, 54:61] = True
    masks[3, 45:110, 54:61] = True
    lab = skeleton.track(masks, gate=20.0)
    crest, piece = lab[0, 50, 60], lab[0, 100, 67]
    # the piece's cost counted as much as the crest's: leaving it unmatched at the gate cost more than giving
    # the crest its upper part only, and the piece took the lower part (65 of the crest's 100 rows)
    assert lab[3, 80, 57] == crest and lab[3, 20, 57] == crest, (crest, piece, lab[3, 80, 57], lab[3, 20, 57])


def test_a_crest_that_dies_beside_another_is_not_followed_on_as_its_flank():
    # two crests 14 cells apart, both travelling one cell a frame; from frame 3 the right one has died and the
    # mask is one broad region round the left one: the right one's id must not go on as a strip of that flank
    rows, cols, frames = 40, 70, 6
    c = np.arange(cols)[None, :].astype(np.float64)
    images, masks = [], []
    for t in range(frames):
        a, b = 20 + t, 34 + t
        right = 1.0 if t < 3 else 0.0
        img = np.exp(-((c - a) / 4.0) ** 2) + right * np.exp(-((c - b) / 3.0) ** 2)
        m = (np.abs(c - a) <= 3) | (np.abs(c - b) <= 2) if t < 3 else np.abs(c - a - 4) <= 10
        images.append(np.repeat(img, rows, axis=0))
        masks.append(np.repeat(m, rows, axis=0))
    images, masks = np.array(images, np.float32), np.array(masks)
    # split by brightness alone (video mode: a lit slope is a crest's mask) the dead crest's id goes on
    lit = skeleton.track(masks, images=images)
    left_id, right_id = lit[0, 10, 20], lit[0, 10, 34]
    assert all(np.any(lit[t] == right_id) for t in range(3, frames))
    lab = skeleton.track(masks, images=images, heights=True)
    assert lab[0, 10, 20] == left_id and lab[0, 10, 34] == right_id
    assert not np.any(lab[3:] == right_id)
    assert np.all(lab[3:][masks[3:]] == left_id)  # the whole region is the living crest's


def test_a_sea_between_the_waves_counts_as_crowded_but_calm_water_does_not():
    rng = np.random.default_rng(0)
    c = np.arange(200)[None, :]
    crest = np.repeat(np.exp(-(((c - 23) / 4.0) ** 2)), 60, axis=0)
    waves = crest > 0.2
    calm = crest + 0.01 * rng.normal(size=crest.shape)
    assert not deform.sea_is_crowded(calm, waves, 10)  # a swell over calm water
    swell = np.repeat(0.5 * np.sin(2 * np.pi * c / 40.0), 60, axis=0)
    assert deform.sea_is_crowded(crest + swell, waves, 10)  # the water between has as much relief


def test_a_cross_fade_ends_smoothly_at_a_notch_in_the_skirt():
    from swell_addon.deform import feather

    region = np.ones((60, 60), bool)
    region[40:, 30:] = False  # the next wave's skirt cuts a corner out of this one's
    width = 4.0
    ramp = feather(region, width)
    size = 2 * int(round(1.5 * width)) + 1
    steepest = 1.5 / (0.5 * size)  # a smoothstep over half the box, as along a straight edge
    assert np.abs(np.diff(ramp, axis=0)).max() <= steepest + 1e-3
    assert np.abs(np.diff(ramp, axis=1)).max() <= steepest + 1e-3


def test_a_flattened_crest_leaves_no_ridge_where_its_tip_sharpens_along_it():
    from swell_addon import decay

    rows, cols = 120, 80
    r = np.arange(rows)[:, None]
    c = np.arange(cols)[None, :]
    width = 1.0 + 3.0 * r / rows  # a sharp tip at the top, a blunt crest at the bottom
    rng = np.random.default_rng(5)
    texture = 0.02 * ndi.gaussian_filter(rng.normal(size=(rows, cols)), 1.0)
    height = (np.exp(-(((c - 40.0) / width) ** 2)) + texture).astype(np.float32)
    labels = (np.abs(c - 40) <= 3).repeat(rows, axis=0).astype(np.int32)
    flat = decay.decay_frame(height, labels, {1: np.full(rows, 40.0)}, 0.0, decay.DecayParams(ratio=0.0))
    left = flat - texture  # what the decay left of the wave itself
    for band in (slice(10, 40), slice(80, 110)):
        ridge = np.abs(left[band, 30:51]).max()
        # the tip and the faces went with the wave at both ends, not only on average: no ridge, no grooves
        assert ridge <= 0.05, (band, ridge)


def test_a_bend_never_changes_the_dry_beach(coastal_run):
    # the beach is neither carried along with the wave nor covered by it (before: 540 dry cells changed, by up
    # to 8 mm; 888, by up to 18 mm, once the cells along the crest line moved in full)
    assert coastal_run["dry_cells_changed"] == 0, coastal_run


def test_a_full_decay_never_changes_the_dry_beach(coastal_run):
    # the decay's fade reached the beach beside the waves (1410 dry cells of the last frame, by up to 25 mm)
    assert coastal_run["dry_cells_changed_by_decay"] == 0, coastal_run


def _long_swell():
    """A long swell, 120 cells from crest to crest, its masks holding only the crests' tops (30 cells across):
    ``(height, labels, lines)``."""
    rows, cols = 60, 240
    rng = np.random.default_rng(3)
    x = np.arange(cols)[None, :]
    height = (np.cos(2 * np.pi * (x - 60) / 120.0) * np.ones((rows, 1))
              + 0.02 * ndi.gaussian_filter(rng.normal(size=(rows, cols)), 1.5)).astype(np.float32)
    labels = np.zeros((rows, cols), np.int32)
    labels[:, 45:76], labels[:, 165:196] = 1, 2
    return height, labels, {1: np.full(rows, 60.0), 2: np.full(rows, 180.0)}


def test_a_long_swells_crest_is_flattened_down_to_its_troughs_not_to_a_plateau():
    # a long swell's masks hold only its crests' tops and its troughs lie far past them (a held-out PM 256²: 36
    # cells): a skirt of 12 cells ended half way down the flanks, and each crest was left a plateau at the
    # flanks' height with a crease round its rim. The skirt is measured on the shot: the troughs' distance
    from swell_addon import decay

    height, labels, lines = _long_swell()
    p = decay.resolved(decay.DecayParams(ratio=0.0), height[None], labels[None], {w: v[None] for w, v in lines.items()})
    assert 36 <= p.grow <= 44, p.grow  # the trough between them is 45 cells past the masks (the ring's 4 less)
    trough = height[:, 115:126].mean()

    def left(grow):  # the crest's prominence over the trough after a full decay, as a share of the input's, and spike
        flat = decay.decay_frame(height, labels, lines, 0.0, replace(p, grow=grow))
        share = (flat[:, 55:66].mean() - trough) / (height[:, 55:66].mean() - trough)
        return share, cc.roughness(height, flat, edges=False)[1]

    share, spike = left(p.grow)
    assert share <= 0.05 and spike <= 1.2, (share, spike)
    # the fixed skirt: a plateau half as high as the crest (its crease, 2.1x the sea's, is relaxed away: see the
    # test below)
    share, spike = left(decay.SKIRT_LEAST)
    assert share >= 0.4, share


def test_a_flattened_wave_whose_skirt_ends_on_its_flanks_leaves_no_crease_at_the_rim(monkeypatch):
    # a skirt that stops half way down a wave's flanks (here a long swell's with the least skirt; on the TMA
    # 144² render a back face that runs on past the ring) bends the flattened sea sharply where the skirt ends:
    # 2.1x the sea's 99.9th-percentile |Laplacian|. What bends more than 1.5x the sea's sharpest is relaxed
    # away, on the cells the decay changes only, and every ratio of the decay is as smooth
    from swell_addon import decay

    height, labels, lines = _long_swell()
    p = decay.DecayParams(ratio=0.0, grow=decay.SKIRT_LEAST)

    def spikes(flat):
        return cc.roughness(height, flat, edges=False)[1]

    trough = height[:, 115:126].mean()

    def crest(flat):  # the crest's prominence over the trough, as a share of the input's (a plateau: 0.51)
        return (flat[:, 55:66].mean() - trough) / (height[:, 55:66].mean() - trough)

    relaxed = decay.decay_frame(height, labels, lines, 0.0, p)
    half = decay.decay_frame(height, labels, lines, 0.5, p)
    monkeypatch.setattr(decay, "CREASE_PASSES", 0)
    creased = decay.decay_frame(height, labels, lines, 0.0, p)
    assert spikes(creased) >= 1.8, spikes(creased)
    # (half way the spike was 1.36x unrelaxed already: held as a guard)
    assert spikes(relaxed) <= 1.55 and spikes(half) <= 1.55, (spikes(relaxed), spikes(half))
    # the relaxation rounds the rim only: the crest comes down as far as unrelaxed, no cell moves by more than
    # 0.1, and the water the decay leaves is untouched
    assert abs(crest(relaxed) - crest(creased)) <= 0.01 and crest(relaxed) <= 0.6, (crest(relaxed), crest(creased))
    assert np.abs(relaxed - creased).max() <= 0.1, np.abs(relaxed - creased).max()
    assert np.array_equal(relaxed[creased == height], height[creased == height])


def test_a_flattened_broad_crest_leaves_no_crease_where_its_profile_ends():
    from swell_addon import decay

    rows, cols = 100, 90
    c = np.arange(cols)[None, :]
    rng = np.random.default_rng(5)
    texture = 0.02 * ndi.gaussian_filter(rng.normal(size=(rows, cols)), 1.0)
    # a crest broad enough that its detail (eq. 14) still has relief where the decay's profile reach ends
    height = (np.exp(-(((c - 45.0) / 5.0) ** 2)) + texture).astype(np.float32)
    labels = (np.abs(c - 45) <= 4).repeat(rows, axis=0).astype(np.int32)
    flat = decay.decay_frame(height, labels, {1: np.full(rows, 45.0)}, 0.0, decay.DecayParams(ratio=0.0))
    crease = np.abs(ndi.laplace(flat.astype(np.float64)))[10:90].max()
    # cut off within one cell, the profile left a line either side of the crest at 4x the sea's curvature
    assert crease <= 2.5 * np.percentile(np.abs(ndi.laplace(texture)), 99.9), crease


def test_a_moved_region_that_ends_inside_the_frame_fades_out_at_its_ends():
    from swell_addon.deform import move_wave

    rows, cols = 60, 80
    c = np.arange(cols)[None, :]
    height = np.repeat(np.exp(-(((c - 30.0) / 4.0) ** 2)), rows, axis=0).astype(np.float32)
    region = np.zeros(height.shape, bool)
    region[20:40, 15:45] = True  # the crest's part that moves ends 20 rows from either edge
    mv = move_wave(height, region, np.full(rows, -10.0), soft=4.0)
    out = mv.composite(height, np.zeros_like(height))
    # the moved crest (height 1) fades in over the feather, not from one row to the next
    assert np.abs(np.diff(out, axis=0)).max() <= 0.25, np.abs(np.diff(out, axis=0)).max()


def test_a_broken_crest_keeps_its_id_on_its_longer_part():
    m = np.zeros((3, 60, 40), bool)
    m[0, :, 19:22] = True  # one crest
    m[1, :44, 22:25] = True  # the long part, three cells on: a looser match than ...
    m[1, 38:, 18:21] = True  # ... a short piece beside its end, one cell the other way
    m[2, :44, 23:26] = True
    m[2, 38:, 17:20] = True
    lab = skeleton.track(m, gate=20.0)  # the gate extract() sets on a sea of 40-cell crest spacing
    first = lab[0, 30, 20]
    assert lab[1, 10, 23] == first and lab[2, 10, 24] == first
    assert lab[1, 55, 19] != first  # the piece beside it overlaps its rows: another crest



def _spike(before, after):
    """99.9th-percentile |Laplacian| over the changed cells, over the input's, both off the grid's edge cells."""
    inner = (slice(1, -1), slice(1, -1))
    changed = (np.abs(after - before) > 1e-4)[inner]
    lap_after = np.abs(ndi.laplace(after.astype(np.float64)))[inner]
    lap_before = np.abs(ndi.laplace(before.astype(np.float64)))[inner]
    return np.percentile(lap_after[changed], 99.9) / np.percentile(lap_before, 99.9)


def test_neighbouring_crests_flattened_together_leave_no_step_where_their_skirts_meet():
    from swell_addon import decay

    rows, cols = 80, 90
    c = np.arange(cols)[None, :]
    rng = np.random.default_rng(11)
    texture = 0.02 * ndi.gaussian_filter(rng.normal(size=(rows, cols)), 1.0)
    # two crests 16 cells apart on water that steps up between them: their rings lie at different levels
    sea = np.tanh((c - 45.0) / 4.0) + texture
    height = (np.exp(-(((c - 37.0) / 3.0) ** 2)) + np.exp(-(((c - 53.0) / 3.0) ** 2)) + sea).astype(np.float32)
    labels = np.where(np.abs(c - 37) <= 2, 1, np.where(np.abs(c - 53) <= 2, 2, 0)).repeat(rows, axis=0)
    lines = {1: np.full(rows, 37.0), 2: np.full(rows, 53.0)}
    flat = decay.decay_frame(height, labels.astype(np.int32), lines, 0.0, decay.DecayParams(ratio=0.0))
    # the stronger wave's level taken where the two weights cross put a step down the middle (3.3x)
    assert _spike(height, flat) <= 1.0, _spike(height, flat)


def test_two_crests_flattened_together_leave_no_crease_in_the_trough_between_them():
    from swell_addon import decay

    rows, cols = 80, 120
    c = np.arange(cols)[None, :]
    rng = np.random.default_rng(14)
    texture = 0.02 * ndi.gaussian_filter(rng.normal(size=(rows, cols)), 1.0)
    # crests at columns 48 and 72, the trough midway; each mask holds only its crest's top, so the two waves'
    # weights meet in the trough, where neither wave's mask is
    height = (np.cos(2 * np.pi * (c - 48.0) / 24.0) + texture).astype(np.float32)
    labels = np.where(np.abs(c - 48) <= 4, 1, np.where(np.abs(c - 72) <= 4, 2, 0)).repeat(rows, axis=0)
    lines = {1: np.full(rows, 48.0), 2: np.full(rows, 72.0)}
    flat = decay.decay_frame(height, labels.astype(np.int32), lines, 0.0, decay.DecayParams(ratio=0.0))
    # the larger of the two weights has a kink where they cross: a crease all down the trough (1.99x)
    assert _spike(height, flat) <= 1.3, _spike(height, flat)
    lap = np.abs(ndi.laplace(flat.astype(np.float64)))[5:-5]
    beside = np.concatenate([lap[:, 56:59], lap[:, 62:65]], axis=1)
    assert lap[:, 60].mean() <= 2 * beside.mean(), lap[:, 56:65].mean(axis=0)


def test_a_crest_whose_ring_crosses_the_next_crests_along_it_is_flattened_without_bands_across_it(monkeypatch):
    from swell_addon import decay

    rows, cols = 160, 90
    r = np.arange(rows)[:, None]
    c = np.arange(cols)[None, :]
    rng = np.random.default_rng(17)
    texture = 0.02 * ndi.gaussian_filter(rng.normal(size=(rows, cols)), 1.0)
    # a straight crest, and where its ring lies either side, the next waves' short crests every 48 rows
    beside = np.exp(-(((c - 26.0) / 4.0) ** 2)) + np.exp(-(((c - 64.0) / 4.0) ** 2))
    height = (np.exp(-(((c - 45.0) / 4.0) ** 2)) + 0.4 * np.sin(2 * np.pi * r / 48.0) * beside
              + texture).astype(np.float32)
    labels = (np.abs(c - 45) <= 3).repeat(rows, axis=0).astype(np.int32)
    lines = {1: np.full(rows, 45.0)}
    p = decay.DecayParams(ratio=0.0, grow=12)

    def crest_rows(flat):  # the flattened crest's height, row by row (its texture left out), end rows aside
        return (flat - texture)[30:130, 38:53].mean(axis=1)

    # the flattened crest is as high on every row: its level is the water around it averaged along the crest
    flat = decay.decay_frame(height, labels, lines, 0.0, p)
    along = (np.ptp(crest_rows(flat)), cc.banding(height, flat))
    assert along[0] <= 0.05 and along[1] <= 1.0, along
    # the level smoothed over 4 rows followed the neighbours up and down: bands 0.38 high across the crest
    monkeypatch.setattr(decay, "LEVEL_ALONG", 4.0)
    banded = decay.decay_frame(height, labels, lines, 0.0, p)
    along = (np.ptp(crest_rows(banded)), cc.banding(height, banded))
    assert along[0] >= 0.3 and along[1] >= 1.5, along


def test_a_crest_whose_ring_lies_on_the_next_crest_is_flattened_to_the_water_between_them():
    from swell_addon import decay

    rows, cols = 80, 110
    c = np.arange(cols)[None, :]
    rng = np.random.default_rng(16)
    texture = 0.02 * ndi.gaussian_filter(rng.normal(size=(rows, cols)), 1.0)
    # a crest at column 40 and a taller, wider one at 60, whose mask holds most of the first one's ring
    crests = np.exp(-(((c - 40.0) / 3.0) ** 2)) + 1.5 * np.exp(-(((c - 60.0) / 5.0) ** 2))
    height = (crests + texture).astype(np.float32)
    labels = np.where(np.abs(c - 40) <= 2, 1, np.where(np.abs(c - 60) <= 6, 2, 0)).repeat(rows, axis=0)
    lines = {1: np.full(rows, 40.0), 2: np.full(rows, 60.0)}
    flat = decay.decay_frame(height, labels.astype(np.int32), lines, 0.0, decay.DecayParams(ratio=0.0))
    # its level taken on the next crest, the first one decayed towards that crest's height as the next one was
    # flattened: 0.54 of its height was left
    assert (flat - texture)[:, 20:80].max() <= 0.2, (flat - texture)[:, 20:80].max()


def test_a_crest_line_that_jumps_sideways_is_flattened_without_a_crease_along_the_row():
    from swell_addon import decay

    rows, cols = 80, 90
    r = np.arange(rows)[:, None]
    c = np.arange(cols)[None, :]
    rng = np.random.default_rng(12)
    texture = 0.02 * ndi.gaussian_filter(rng.normal(size=(rows, cols)), 1.0)
    # two en-echelon crests, one fading out as the other rises, in one wave's mask: its line jumps from the
    # first (column 30) to the second (column 60) at row 40
    upper = 0.5 - 0.5 * np.tanh((r - 40.0) / 5.0)
    height = (upper * np.exp(-(((c - 30.0) / 3.0) ** 2)) + (1 - upper) * np.exp(-(((c - 60.0) / 3.0) ** 2))
              + texture).astype(np.float32)
    line = np.where(np.arange(rows) < 40, 30.0, 60.0)
    labels = (height > 0.5).astype(np.int32)
    labels[38:42, 30:61] = 1  # the mask joins them
    flat = decay.decay_frame(height, labels, {1: line}, 0.0, decay.DecayParams(ratio=0.0))
    # measured across the line's jump, the crest beside it stood up undecayed on one side of row 40 (2.3x)
    assert _spike(height, flat) <= 1.0, _spike(height, flat)
    assert np.abs(flat - texture)[:, 20:70].max() <= 0.2  # and both crests went (0.31 was left)


def test_a_crest_that_leans_far_over_is_flattened_without_grooves_along_the_rows():
    from swell_addon import decay

    rows, cols = 40, 200
    c = np.arange(cols)[None, :]
    rng = np.random.default_rng(13)
    texture = 0.02 * ndi.gaussian_filter(rng.normal(size=(rows, cols)), 1.0)
    line = 20.0 + 4.0 * np.arange(rows)  # 4 columns a row: the crest runs nearly along the rows
    square = (c - line[:, None]) / np.hypot(1.0, 4.0)  # the distance square to the crest
    height = (np.exp(-((square / 3.0) ** 2)) + texture).astype(np.float32)
    labels = (np.abs(square) <= 2).astype(np.int32)
    flat = decay.decay_frame(height, labels, {1: line}, 0.0, decay.DecayParams(ratio=0.0))
    # counted along the row, a cell's distance from the crest changed by 4 from one row to the next: a groove
    # along every row (1.19x; 0.32x measured square to the crest)
    assert _spike(height, flat) <= 0.6, _spike(height, flat)
    assert np.abs(flat - texture)[5:35].max() <= 0.2  # and the crest went


def test_a_wave_whose_mask_drops_out_for_a_frame_does_not_spring_back_in_the_decayed_shot():
    from swell_addon import decay

    frames, rows, cols = 9, 60, 60
    c = np.arange(cols)[None, :]
    rng = np.random.default_rng(14)
    texture = 0.02 * ndi.gaussian_filter(rng.normal(size=(frames, rows, cols)), (0, 1, 1))
    heights = (np.exp(-(((c - 30.0) / 3.0) ** 2))[None] + texture).astype(np.float32)
    labels = np.repeat((np.abs(c - 30) <= 2)[None], rows, axis=1).repeat(frames, axis=0).astype(np.int32)
    labels[4] = 0  # the mask misses the crest in one frame, as a video's lit patch or a dying crest's does
    lines = {1: np.where(np.arange(frames)[:, None] == 4, np.nan, np.full((frames, rows), 30.0))}
    p = decay.DecayParams(ratio=0.0)
    out = np.stack([decay.decayed_frame(i, heights, labels, lines, p) for i in range(frames)])
    crest = (out - texture)[:, :, 30].mean(axis=1)
    # on its own, frame 4 kept the whole crest (1.0) between two flattened frames; eased in thirds, a third of it
    assert crest[4] <= 0.45 and crest[4] - crest[3] <= 0.2, crest
    assert crest[[0, 1, 2, 6, 7, 8]].max() <= 0.15, crest  # and the frames around it are as flat as before


def test_a_wave_entering_through_the_grids_side_is_flattened_without_a_curl_at_the_edge():
    from swell_addon import decay

    rows, cols = 40, 60
    c = np.arange(cols, dtype=np.float32)[None, :].repeat(rows, 0)
    # a wave coming in through the right side, 0.7 columns a frame: each frame holds more of it, so each frame's
    # full decay changes the edge more than the frame before's
    here = decay.Change(-1.0 * np.exp(-(((c - 62.0) / 8.0) ** 2)), None)
    before = decay.Change(-0.5 * np.exp(-(((c - 62.7) / 8.0) ** 2)), None)
    after = decay.Change(-1.6 * np.exp(-(((c - 61.3) / 8.0) ** 2)), None)
    flat = decay.eased_decay(np.zeros((rows, cols), np.float32), 0.0, here, (before, 0.7), (after, -0.7))
    bend = np.abs(np.diff(flat[rows // 2], 2))
    # where the neighbour, moved on, came in from past the side, this frame's own change stood in: the ease
    # stopped dead in the last column and the flattened sea curled there (2.9x the row's bend inside)
    assert bend[-3:].max() <= 1.5 * bend[-10:-3].max(), bend[-10:]


def test_a_narrow_decay_far_from_the_crest_stays_finite():
    from swell_addon import decay

    rows, cols = 40, 80
    c = np.arange(cols)[None, :]
    height = np.repeat(np.exp(-(((c - 40.0) / 3.0) ** 2)), rows, axis=0).astype(np.float32)
    labels = (np.abs(c - 40) <= 2).repeat(rows, axis=0).astype(np.int32)
    for sigma in (1.0, 0.8, 0.5):  # far across, every weight underflows: its share of the level was 0/0
        p = decay.DecayParams(ratio=0.0, sigma=sigma)
        flat = decay.decay_frame(height, labels, {1: np.full(rows, 40.0)}, 0.0, p)
        assert np.isfinite(flat).all(), sigma
        # and the crest line comes down. A weight this narrow leaves the crest's faces standing either side of a
        # one-cell groove (0.46-0.54 high, |Laplacian| 2.3-5.1x the crest's own); the relaxation rounds the
        # groove, so the line keeps 0.14, 0.28 and 0.56 of its height, the same on every row but the grid's
        # outermost ones, which it relaxes differently
        line = flat[2:-2, 40]
        assert line.max() <= 0.6 and np.ptp(line) <= 0.05, (sigma, line.max(), np.ptp(line))

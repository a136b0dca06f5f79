"""The core stages on Blender Ocean-modifier seas (four spectra, three choppiness settings, three resolutions).
Importing real seas into Blender is tested in test_real_seas_import.py.

The seas and their top-down Cycles renders are made by tools/ocean_corpus.py in a process of its own (the bake
is a job that outlives the operator) into build/corpus/, once; see tests/corpus_checks.py for the figures.
Every bake is tested twice: as its vertical displacement, and as the surface the modifier shows, moved sideways
by its choppiness (``<case>_displaced``: sharp crests, wide troughs). The bounds a displaced sea is held to more
loosely (its pops after the bend, TMA 144²'s crest rows, the JONSWAP render's cover and its crest when the bend
completes), and the one it is let off (its crest dies, as on the plain TMA 144²), say so where they are asserted.
"""

import numpy as np
import pytest
from corpus_checks import (
    OCEAN_CASES,
    OCEAN_DISPLACED,
    OCEAN_HELD_OUT,
    OCEAN_MERGING,
    OCEAN_WHITECAPS,
    ROOT,
    crest_distance,
    crest_distances,
    ensure_corpus,
    every_wave,
    load_video,
    long_lived_waves,
    rotated,
    run_case,
    target_for,
    whitecap_cells,
)
from scipy import ndimage as ndi

# every test here runs the core alone (no bpy) on the Blender-made corpus: `make test` runs them on one Blender
# line, as it does tests/core, and every test that drives Blender on both (Makefile, README "Two commands")
pytestmark = pytest.mark.core_on_corpus

CORPUS = ROOT / "build" / "corpus"
SEAS = (*OCEAN_CASES, *OCEAN_DISPLACED)

# The bound on spikes, the changed cells' 99.9th-percentile |Laplacian| at most 2x the input frame's own, holds on
# every case: the creases a bend leaves are relaxed away (creases.smoothed, twenty-eighth session). Before, 21 of
# the cases here measured 2.07-8.61x on the corpus_checks.curvature of the twenty-seventh session: a V-shaped
# trough in the fade ahead of a crest held far from where the sea carries it, creases where the fill meets the
# moved water, and on the turned seas cliffs where a crest is pulled in from the grid's side; now 1.50-1.55x.
# Held to 1.75x, under the 2x: the relaxation brings every crease to 1.5x (the highest, 1.55x, on the
# grid's side, where the bend across the side is taken one cell in), so a relaxation that lets creases through
# shows before they reach 2x
SPIKE = 1.75


@pytest.fixture(scope="session")
def ocean_corpus():
    return ensure_corpus(CORPUS, SEAS)


@pytest.fixture(scope="session")
def figures(ocean_corpus):
    out = {}
    for case in SEAS:
        heights = np.load(ocean_corpus / case / "heights.npz")["heights"]
        out[case, "heights"] = run_case(heights)
        out[case, "video"] = run_case(heights, video=load_video(ocean_corpus / case / "frames"))
    for key, f in out.items():
        print(key, f)
    return out


@pytest.mark.parametrize("case", SEAS)
@pytest.mark.parametrize("source", ["heights", "video"])
def test_every_frame_has_its_crests_and_one_is_followed_through_the_shot(figures, case, source):
    f = figures[case, source]
    assert f["regions_per_frame"][0] >= 2, f  # no frame thrown away whole
    # no region is the whole sea; the displaced JONSWAP render's lit slopes are wider than half its crest
    # spacing (its troughs are wide), and they cover up to 0.67 of a frame, each its own crest's
    assert f["cover"][1] <= (0.7 if case == "jonswap_256_chop15_displaced" and source == "video" else 0.6), f
    assert f["longest_track"] >= f["frames"] - 2, f


@pytest.mark.parametrize("case", SEAS)
@pytest.mark.parametrize("source", ["heights", "video"])
def test_no_region_reaches_over_a_trough_to_the_next_crest(figures, case, source):
    # measured on the heights, not on the masks: a region row that holds two of the row's height maxima half a
    # crest spacing apart or more, with the row dipping between them by a fifth of the wave height
    # (corpus_checks.rows_on_two_crests). Where short crests join end to end a region can take a neighbour's
    # tip for a few rows: the most in one frame, 5.1% of a frame's region rows (heights, the displaced JONSWAP
    # 256²), and 9.6% on its render in the first frames, where one lit patch covers two crests until the
    # tracker's predictions part them (frame 8); over the whole shot at most 0.6% and 2.1% (the Phillips render)
    worst, shot = figures[case, source]["two_crest_rows"]
    assert worst <= (0.06 if source == "heights" else 0.1) and shot <= (0.01 if source == "heights" else 0.025), (
        worst, shot)


@pytest.mark.parametrize("case", SEAS)
@pytest.mark.parametrize("source", ["heights", "video"])
def test_a_run_either_bends_the_nearest_wave_or_says_where_it_was_lost(figures, case, source):
    f = figures[case, source]
    if "error" in f:
        assert "lost in frame" in f["error"], f
    else:
        # the wave bent is the one the curve was drawn beside (corpus_checks.target_for), bent in 12 frames or more
        assert f["moved"] == f["wave"] and f["moved_frames"] >= 12, f
        # and in every frame it bent, the crest shows on the curve (pipeline.FAINT: the JONSWAP displaced
        # render's did not in frame 3, 0.08, until a faint frame's retry moved the other wave's cells by its line)
        assert f["faint_frames"] == [], f


@pytest.mark.parametrize("case", SEAS)
@pytest.mark.parametrize("source", ["heights", "video"])
def test_the_crest_a_run_follows_is_on_a_crest_of_the_input_in_every_frame_of_the_bend(figures, case, source):
    # the displaced JONSWAP render's tracked line jumped 14 cells back onto a lit patch for frame 3 and forward
    # again in frame 4, 16 cells off the height ridge; the bend moved its neighbour's cells for that frame, and
    # the output changed 3.8x as much as the input from frame 2 to 3 (skeleton.drop_line_jumps: 1.1x)
    f = figures[case, source]
    if "error" not in f:
        assert f["bent_off_crest"] == [], f


def test_long_crested_sea_lands_on_the_curve_without_tearing(figures):
    f = figures["phillips_144_chop05", "heights"]
    # 0.90 of the curve's rows within 3 cells before the rows a crest's mask loses were carried for 2 frames,
    # 0.89 since: a carried tip row is often one the crest is leaving (its worst pop went from 5.1x to 3.6x);
    # 0.88 with each frame eased into its neighbours (the pop 3.2x -> 2.3x)
    assert f["crest_median_cells"] <= 1.0 and f["crest_within_3"] >= 0.87, f
    assert f["lap_mean_max"] <= 1.5, f
    assert f["decay_lap_mean"] <= 1.5 and f["decay_lap_spike"] <= 2.0 and f["decay_prominence"] <= 0.25, f
    assert 0.7 <= f["decay_texture_kept"] <= 1.5 and f["decay_texture_corr"] >= 0.85, f


@pytest.mark.parametrize("case", SEAS)
def test_the_bent_sea_is_no_rougher_than_the_input(figures, case):
    # over the cells the run changed, every frame: the cross-fade keeps the two surfaces' own curvature and the
    # fill is no grainier than the sea; before the curvature fit the heights-mode runs spiked to 1.5-3.2x, and
    # in earlier sessions tore to 20x (measured against the input's percentile with the grid mirrored past its
    # edge; on its curvature, see SPIKE, the spikes were 1.19-2.50x, the displaced seas' 0.43-2.23x, until the creases
    # were relaxed away: 0.43-1.51x)
    f = figures[case, "heights"]
    assert f["lap_mean_max"] <= 1.5, f
    assert f["lap_spike_max"] <= SPIKE, f


@pytest.fixture(scope="session")
def every_wave_figures(ocean_corpus):
    return {case: every_wave(np.load(ocean_corpus / case / "heights.npz")["heights"], None, 8) for case in SEAS}


@pytest.mark.parametrize("case", SEAS)
def test_every_crest_an_artist_could_pick_bends_without_tearing(every_wave_figures, case):
    # the other tests bend each sea's best-followed crest; here each of its long-lived crests (up to 8, on 60
    # rows or more) is bent in turn. JONSWAP 256²'s third spiked to 2.3x (a neighbour's cells left as specks
    # in the fill) and TMA 144² turned 30° to 3.1x (the grid's side read as 0); where they land varies more
    # from crest to crest (bench/RESULTS.md, twenty-first session). Their pops after the bend are held to the
    # best-followed crest's bounds: JONSWAP 256²'s second popped 4.0x where a short track beside it took its
    # lower part, until the tracker summed its cost over crest rows (2.65x; twenty-second session)
    _every_crest_bends_without_tearing(every_wave_figures[case], pop=3.5 if case in OCEAN_DISPLACED else 3.0)


def _every_crest_bends_without_tearing(f, *, pop):
    """Each crest :func:`every_wave` bent: within both roughness bounds (mean 1.5x, spike ``SPIKE``) and,
    where ``pop`` is given, its worst pop after the bend at most ``pop``; a crest it could not bend was refused as
    lost, never bent wrongly."""
    assert f["waves"], f
    for w, g in f["waves"].items():
        if "error" in g:
            assert "lost in frame" in g["error"], (w, g)
            continue
        assert g["faint_frames"] == [], (w, g)  # the crest shows on the curve in every frame it is bent in
        assert g["lap_mean_max"] <= 1.5 and g["lap_spike_max"] <= SPIKE, (w, g)
        assert pop is None or g["frame_step_after_bend"] <= pop, (w, g)


@pytest.fixture(scope="session")
def turned_wave_figures(ocean_corpus):
    return {case: every_wave(rotated(np.load(ocean_corpus / case / "heights.npz")["heights"], 30.0), None, 8)
            for case in OCEAN_CASES}


@pytest.mark.parametrize("case", OCEAN_CASES)
def test_every_crest_of_a_sea_turned_30_degrees_bends_without_tearing(turned_wave_figures, case):
    # each frame of the bake turned 30° (its own wrap): the crests cross the rows at a slant. PM 196²'s and
    # JONSWAP 256²'s worst crests' means were 1.74x and 1.61x, where a part that had broken off the crest and
    # ran off its own way was held on the curve with it, shearing the rows between (pipeline.drifts_off; 1.46x
    # and 1.18x now). The pops after the bend are held as the plain seas' are: TMA 256²'s reached 4.4x where two
    # crests cross in an X and another id goes on with the lower part, its rows springing back in one frame
    # (2.7x since they are let go of over three, pipeline.hand_over)
    _every_crest_bends_without_tearing(turned_wave_figures[case], pop=3.0)


@pytest.fixture(scope="session")
def held_out_figures():
    folder = ensure_corpus(CORPUS, OCEAN_HELD_OUT)
    return {case: run_case(np.load(folder / case / "heights.npz")["heights"]) for case in OCEAN_HELD_OUT}


@pytest.mark.parametrize("case", OCEAN_HELD_OUT)
def test_a_confused_sea_whose_crests_cross_bends_its_crest_onto_the_curve_without_a_pop(held_out_figures, case):
    # the Ocean modifier's default wave alignment: where two crests crossed in an X, the crest line swapped from
    # the arm across the rows to one along them from frame to frame, and the bend sheared the moved water into
    # streaks along the rows: a pop of 7.7x after the bend, the crest within 3 cells on 62% of the curve's rows
    # when the bend completes (now the arm across the rows, skeleton._path_across_rows: 1.6x, 90%)
    f = held_out_figures[case]
    assert f["moved"] > 0 and f["moved_frames"] >= 12, f
    assert f["crest_at_end_of_bend"][1] >= 0.8 and f["crest_within_3_own_rows"] >= 0.7, f
    assert f["frame_step_after_bend"] <= 3.0, f
    assert f["lap_mean_max"] <= 1.5 and f["lap_spike_max"] <= 2.0, f
    assert f["decay_crest_prominence"] <= 0.2 and 0.7 <= f["decay_texture_kept"] <= 1.5, f
    assert f["decay_every_lap_spike"] <= 2.0 and f["decay_every_step"] <= 3.0, f


def _synth_cli(heights_file, target, out, *extra):
    """``python -m swell_addon synth`` in this process: ``(exit code, its --json record, stderr)``."""
    import contextlib
    import io
    import json

    from swell_addon.cli import main

    rows = np.flatnonzero(np.isfinite(target))
    curve = out.with_suffix(".json")
    curve.write_text(json.dumps({"points": [[float(target[r]), float(r)] for r in rows]}))
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = main(["synth", "--heights", str(heights_file), "--target", str(curve), "--deform-frames", "12",
                     "--out", str(out), "--json", *extra])
    return code, json.loads(stdout.getvalue().strip().splitlines()[-1]), stderr.getvalue()


def test_breaking_crests_white_with_foam_are_found_and_bent_in_video_mode():
    # the paper's kind of video: a choppy JONSWAP sea (choppiness 2) whose sharpest crests carry the Ocean
    # modifier's foam, rendered white (tools/ocean_corpus.py, WHITECAPS): 4% of the sea, short bright streaks
    # beside the troughs' shadows. Tried once when it was made (thirty-third session), nothing tuned on it
    from swell_addon import skeleton

    folder = ensure_corpus(CORPUS, (OCEAN_WHITECAPS,)) / OCEAN_WHITECAPS
    heights = np.load(folder / "heights.npz")["heights"]
    video = load_video(folder / "frames")
    sk = skeleton.extract(heights, video=video)
    white = whitecap_cells(folder)
    assert 0.01 <= white.mean() <= 0.1, white.mean()
    # nearly every whitecap lies in a crest's region (94%), and all but a few within 2 cells of one (99.9%)
    assert (sk.labels > 0)[white].mean() >= 0.9, (sk.labels > 0)[white].mean()
    near = np.stack([ndi.binary_dilation(frame > 0, iterations=2) for frame in sk.labels])
    assert near[white].mean() >= 0.99, near[white].mean()
    f = run_case(heights, video=video, skeleton_result=sk)
    assert f["regions_per_frame"][0] >= 2 and f["cover"][1] <= 0.6 and f["longest_track"] >= f["frames"] - 2, f
    worst, shot = f["two_crest_rows"]
    assert worst <= 0.1 and shot <= 0.025, f
    # the curve's wave bent in every frame, its crest on the curve when the bend completes (median 1.2 cells,
    # 0.73 of the rows within 3); short-crested, it shortens over the shot, 0.71 of its own rows within 3 cells
    assert f["moved"] == f["wave"] and f["moved_frames"] >= 12 and f["faint_frames"] == [], f
    median, within = f["crest_at_end_of_bend"]
    assert median <= 1.5 and within >= 0.65 and f["crest_within_3_own_rows"] >= 0.6, f
    assert f["lap_mean_max"] <= 1.5 and f["lap_spike_max"] <= SPIKE and f["frame_step_after_bend"] <= 3.0, f
    assert f["decay_lap_mean"] <= 1.5 and f["decay_lap_spike"] <= 2.0 and f["decay_crest_prominence"] <= 0.2, f
    # and the slider: every wave flattened, at 0.5, and over the shot, as on the other seas
    assert f["decay_every_lap_mean"] <= 1.5 and f["decay_every_lap_spike"] <= SPIKE, f
    assert f["decay_half_lap_mean"] <= 1.5 and f["decay_half_lap_spike"] <= 1.5 and f["decay_half_step"] <= 2.0, f
    assert f["decay_over_shot_lap_mean"] <= 1.5 and f["decay_over_shot_lap_spike"] <= 1.5, f


def test_a_crest_that_runs_into_another_stays_on_the_curve(tmp_path):
    # a held-out sea (TMA, wave alignment 0.3): a short crest runs into a long one side by side in frames 11-14;
    # its mask there is the flank the other's leaves (the ridge in the other's), and the bend moved the flank:
    # none of its rows on the curve in frames 11-13 (18% in 14), while the run said it was bent in every frame
    from swell_addon import pipeline, skeleton

    path = ensure_corpus(CORPUS, (OCEAN_MERGING,)) / OCEAN_MERGING / "heights.npz"
    heights = np.load(path)["heights"]
    sk = skeleton.extract(heights)
    waves = long_lived_waves(sk, 12)
    assert len(waves) >= 4, waves
    for wave in waves:  # a curve drawn beside each crest an artist could pick
        target = target_for(sk.skeletons, wave)
        res = pipeline.synthesize(heights, pipeline.SwellParams(deform_frames=12), target=target, skeleton_result=sk)
        assert res.moved == wave and res.faint == () and res.moved_frames == len(heights) - 1, (wave, res.faint)
        own = []  # each frame after the bend: the share of the rows where the moved crest still is within 3 cells
        for t in range(12, len(heights)):
            rows = np.flatnonzero(np.isfinite(res.out_skeletons[wave][t]) & np.isfinite(target))
            assert rows.size, (wave, t)
            own.append(crest_distance(res.heights[t], target, rows=rows)[1])
        assert min(own) >= 0.25, (wave, np.round(own, 2))  # the crest that ran into the other: 0.31 in frame 13
    # the command line says so too: which crest, in how many frames, and none only faintly
    code, rec, err = _synth_cli(path, target_for(sk.skeletons, waves[-1]), tmp_path / "o.npz")
    assert code == 0 and rec["moved"] == waves[-1] and rec["faint_frames"] == [] and "warning" not in err, (rec, err)


@pytest.mark.parametrize("case", SEAS)
def test_the_bent_sea_does_not_pop_after_the_bend(figures, case):
    # the output's worst frame-to-frame change after the bend over the input's: crest tips whose mask comes and
    # goes took it to 5.1x (Phillips) and 4.5x (JONSWAP) before the rows a mask loses were carried for 2 frames,
    # 2.4-4.1x after; each frame's change to the sea is now eased into its neighbours' (pipeline.eased):
    # 1.8-2.3x. The displaced seas: 1.3-3.2x, the Pierson-Moskowitz sea's 3.2x where its tip's hook, on
    # another branch for 5 frames, goes. The displaced Phillips sea's crest tip swung between the two branches
    # of a forked mask (3.7x) until skeleton.keep_branches kept it on its own (2.0x); TMA 144²'s crest dies 5
    # frames after the bend (3.1x) and the bend now lets go of it over 3 frames (pipeline.let_go, 1.7x)
    f = figures[case, "heights"]
    assert f["frame_step_after_bend"] <= (3.5 if case in OCEAN_DISPLACED else 3.0), f


@pytest.mark.parametrize("case", SEAS)
def test_the_bent_sea_does_not_pop_after_the_bend_in_video_mode(figures, case):
    # TMA 256²'s render popped 7.9x where the crest's upper 60 rows broke off as a wave of their own and sprang
    # back 30 cells; they go on moving with the crest now (pipeline.broken_off). TMA 144²'s lit patch narrows
    # within its rows while it is held 30 cells from where the sea carries it (1608 to 1166 cells in one frame):
    # 6.0x, 3.1x since each frame's change is eased into its neighbours' (the others 1.6-1.8x). The displaced
    # Phillips render's crest tip swung as its heights' did (4.0x); 2.9x once eased
    f = figures[case, "video"]
    assert f["frame_step_after_bend"] <= 3.5, f


@pytest.mark.parametrize("case", SEAS)
def test_the_bent_sea_is_no_rougher_than_the_input_in_video_mode(figures, case):
    # TMA 144²'s mean was 1.61x while its crest, pinned to the curve, was dragged 30 cells (a third of its
    # 72-cell swell) from where the sea carried it: the moved skirt met the next trough across a 7-cell fade.
    # It was 1.39x once the fade widened with the mismatch of the shift (deform.fade_for_shift), 1.46x since the
    # ridge search reaches 0.3 of the crest spacing (skeleton.VIDEO_RIDGE_SEARCH). The fill was
    # 1.3-1.7x as rough as the hole's water before its texture was matched to the sea's grain. Spikes:
    # 1.1-1.6x; JONSWAP's 2.05x, its crest in the fade at
    # the edge of a lit-slope mask, went when the cells along the crest line moved in full; Phillips' 2.4x,
    # where the crest line jumped between two crests, went with the shear limit, and TMA 256²'s 2.3x, a crest
    # turned to a slant, with the lean stretch
    # The displaced TMA 144² render was 1.57x in its last frames, where the tracked lit patch, no longer on a
    # crest, is held on the curve as far from where the sea carries it as the plain render's was: 1.52x once the
    # offsets were smoothed after the shear limit, 1.44x with each frame eased into its neighbours.
    # (The figures above were measured against the input's percentile with the grid mirrored past its edge;
    # measured on its curvature, see SPIKE, the spikes were 1.59-3.69x, 0.49-1.52x once the creases were relaxed
    # away, and the displaced TMA 144²'s mean 1.54x: the cross-fade across its moved wave's flank, fitted only where
    # it creased the water, was left twice as curved as the two surfaces' own; 1.28x fitted on the whole fade)
    f = figures[case, "video"]
    assert f["lap_mean_max"] <= 1.5, f
    assert f["lap_spike_max"] <= SPIKE, f


@pytest.mark.parametrize("case", SEAS)
def test_the_moved_crest_stays_on_the_curve_while_it_lives(figures, case):
    # over the shot after the bend, on the rows where the moved crest still is: a short-crested sea's crest
    # shortens (JONSWAP: 229 rows to 114) or dies (TMA 144²: 4 frames after the bend), and the rows it has
    # left hold no crest to put there
    # (the displaced TMA 144²'s crest dies 5 frames after the bend, and over its last 3 frames, 45 to 40 rows,
    # it leaves the curve: 0.86; the Pierson-Moskowitz crest shortens from 132 rows to 53, its ends hooking
    # off the curve, and a part that broke off it lies 32 cells away: 0.82)
    f = figures[case, "heights"]
    short_crested = case.startswith(("jonswap", "pm_"))
    least = 0.75 if short_crested else 0.8 if case == "tma_144_chop15_displaced" else 0.9
    assert f["crest_within_3_own_rows"] >= least, f
    alive, frames = f["moved_crest_frames_after_bend"]
    assert alive >= 1 and (alive == frames or case.startswith("tma_144")), f  # both TMA 144² crests die


@pytest.mark.parametrize("case", SEAS)
def test_crest_reaches_the_curve_when_the_bend_completes(figures, case):
    # frame N, where the curve is first reached; later frames are in bench/RESULTS.md (on the short-crested
    # seas the track goes over to another crest a few frames on). JONSWAP's is the lowest, 0.69 of the rows
    # within 3 cells (0.71 before the cells along the crest line moved in full: near the crest's lower end six
    # rows fell just past 3 cells and two came within)
    median, within = figures[case, "heights"]["crest_at_end_of_bend"]
    assert median <= 1.0 and within >= 0.65, (median, within)


@pytest.mark.parametrize("case", SEAS)
def test_a_full_decay_leaves_little_of_the_crest(figures, case):
    # measured across the crest itself (its height over the water a quarter spacing either side): the ring
    # figure, decay_prominence, lands on the next crests of a crowded sea and is reported only
    f = figures[case, "heights"]
    assert f["decay_crest_prominence"] <= 0.2, f


@pytest.mark.parametrize("case", SEAS)
@pytest.mark.parametrize("source", ["heights", "video"])
def test_a_full_decay_of_the_moved_crest_meets_the_water_around_it_without_a_plateau_or_a_crease(figures, case,
                                                                                                   source):
    # the moved crest flattened alone in the last frame it is bent in, the two roughness bounds over the
    # cells the decay changed, and what is left standing across the crest (a render's crest line is moved to the
    # height ridge, so it is measured there too; TMA 144²'s render follows a lit slope whose crest has died by
    # then, and no row of its line stands above the water beside it: nothing is left to measure)
    f = figures[case, source]
    assert f["decay_lap_mean"] <= 1.5 and f["decay_lap_spike"] <= 2.0, f
    if source == "video" and case.startswith("tma_144"):
        assert np.isnan(f["decay_crest_prominence"]), f
    else:
        assert f["decay_crest_prominence"] <= 0.2, f


@pytest.mark.parametrize("case", SEAS)
@pytest.mark.parametrize("source", ["heights", "video"])
def test_a_full_decay_keeps_the_seas_own_texture(figures, case, source):
    f = figures[case, source]
    assert 0.7 <= f["decay_texture_kept"] <= 1.5 and f["decay_texture_corr"] >= 0.85, f


@pytest.mark.parametrize("case", SEAS)
@pytest.mark.parametrize("source", ["heights", "video"])
def test_flattening_every_wave_of_every_frame_leaves_no_step_and_no_crease(figures, case, source):
    # what the decay slider at 0 does to the whole shot: each wave's ring level was the stronger wave's where
    # two skirts met, a step along the line between them (up to 32x the sea's |Laplacian|), a crest line
    # jumping sideways between two en-echelon crests left a crease along the row (4.8x), and the larger of two
    # waves' weights a crease down the trough between them (the TMA 256² render: 2.2x); the grid's outermost
    # cells are left out, where the Laplacian is the slope into the edge
    # (what still bends more than 1.5x the frame's sharpest is relaxed away, decay.decay_change: the TMA 144²
    # render's frame 1, where the flattened skirt of the crest moved near the grid's right side meets a back face
    # running on past the ring, measured 2.02x, 1.60x relaxed; the cases' spikes are 0.42-1.60x, held to SPIKE
    # as the bends are, under the 2x, so that a relaxation letting creases through shows)
    # (and no bands across the flattened sea: with each wave's ring level smoothed over 4 crest rows, not
    # decay.LEVEL_ALONG's 16, the sea blurred bent up to 3.0x as much along the crests as the input; 0.52-1.67x)
    f = figures[case, source]
    assert f["decay_every_lap_mean"] <= 1.5 and f["decay_every_lap_spike"] <= SPIKE, f
    assert f["decay_every_banding"] <= 1.8, f


@pytest.mark.parametrize("case", SEAS)
@pytest.mark.parametrize("source", ["heights", "video"])
def test_every_wave_decayed_part_way_or_over_the_shot_leaves_no_crease_and_no_pop(figures, case, source):
    # the slider at 0.5, and at 0 reached over the whole shot (the smooth schedule): each frame's change is
    # (1 - ratio) times its full one, eased into its neighbours' at their own ratios (means 0.60-1.00x, spikes
    # 0.65-1.41x, steps 0.94-1.77x; thirty-second session)
    f = figures[case, source]
    assert f["decay_half_lap_mean"] <= 1.5 and f["decay_half_lap_spike"] <= 1.5 and f["decay_half_step"] <= 2.0, f
    assert f["decay_over_shot_lap_mean"] <= 1.5 and f["decay_over_shot_lap_spike"] <= 1.5, f
    assert f["decay_over_shot_step"] <= 2.5, f


@pytest.mark.parametrize("case", SEAS)
@pytest.mark.parametrize("source", ["heights", "video"])
def test_a_decay_without_a_bend_flattens_every_wave_without_a_crease(figures, case, source):
    # the input's own masks and crest lines. A render's masks hold lit patches, up to half the sea, so a wave's
    # ring lay on the next waves' crests: decayed towards them as they were flattened, the level turned within
    # a few cells (the TMA 144² render: 2.2x; its level is now taken off the other waves' masks, 1.6x)
    f = figures[case, source]
    assert f["decay_input_lap_mean"] <= 1.5 and f["decay_input_lap_spike"] <= 2.0 and f["decay_input_step"] <= 3.0, f


@pytest.mark.parametrize("case", SEAS)
@pytest.mark.parametrize("source", ["heights", "video"])
def test_the_flattened_shot_does_not_pop_where_a_mask_comes_and_goes(figures, case, source):
    # every wave flattened, the worst frame-to-frame change over the undecayed result's: each frame decayed on
    # its own, a strip a mask held in one frame only, or a wave that was gone, sprang back (1.8-5.7x; eased
    # into the frames either side, 1.0-2.6x)
    assert figures[case, source]["decay_every_step"] <= 3.0, figures[case, source]


@pytest.mark.parametrize("case", SEAS)
def test_video_mode_crest_lands_near_the_curve_on_renders_without_foam(figures, case):
    # the mask sits on the sun-lit slope, its crest line at the mask's edge: the line is moved to the height
    # ridge within 0.3 of the crest spacing, and the cells within the fade's width of it move in full
    # (before, the crest lay in the cross-fade: JONSWAP 3.2 cells from the curve when the bend completed)
    # (the displaced JONSWAP render: 0.63 of the rows within 3 cells)
    f = figures[case, "video"]
    median, within = f["crest_at_end_of_bend"]
    assert median <= 1.5 and within >= (0.6 if case == "jonswap_256_chop15_displaced" else 0.65), f
    if case.startswith("jonswap"):
        # short-crested: over the shot its crest shortens to half the curve, and the rows it has left hold none
        assert f["crest_within_3_own_rows"] >= 0.6, f
    else:
        # over the frames its crest lives in the input (TMA 144²'s dies 8 frames after the bend)
        median, within, frames = f["crest_while_alive"]
        assert frames >= 6 and median <= 1.5 and within >= 0.55, f


def _line_on_crest(heights, sk, frames, *, min_rows=40):
    """Median distance in cells from every crest line (of waves on at least ``min_rows`` rows) to the nearest
    height maximum of its row (corpus_checks.crest_distances), and the share within a cell, over ``frames``."""
    near = np.concatenate([crest_distances(heights[t], np.asarray(lines[t], np.float64)) for t in frames
                           for lines in sk.skeletons.values() if np.isfinite(lines[t]).sum() >= min_rows])
    return float(np.median(near)), float(np.mean(near <= 1.0))


@pytest.mark.parametrize("case, most", [("jonswap_256_chop15_displaced", 0.8), ("tma_256_chop05_displaced", 1.25)])
def test_on_a_choppy_render_the_crest_line_finds_the_crest_past_its_wide_lit_slope(case, most):
    # a choppy sea's lit slopes are wider than half its crest spacing, so their middle is far from the crest:
    # searched within a quarter of the spacing the lines stayed short of it (median 1.05 and 1.73 cells, 49%
    # and 40% within a cell); within 0.3 of it, 0.72 and 1.01 (59%, 49%)
    from swell_addon import skeleton

    folder = ensure_corpus(CORPUS, [case]) / case
    heights = np.load(folder / "heights.npz")["heights"]
    sk = skeleton.extract(heights, video=load_video(folder / "frames"))
    median, within = _line_on_crest(heights, sk, (0, 6, 12, 18))
    assert median <= most and within >= 0.45, (median, within)


@pytest.mark.parametrize("case", OCEAN_CASES)
def test_a_render_with_no_white_water_gives_no_foam_on_its_lit_slopes(ocean_corpus, case):
    # the corpus's Ocean bakes foam next to nothing (their foam maps stay at 0.11-0.39), but for TMA 144², whose
    # map is over 0.5 on 39% of the cells: its render shows it only as a faint sheen on the crests' faces. The
    # renders are lit slopes and glints, 0.13-0.22 over the median at the 99th percentile. Foam from the video
    # brightness covered 8-23% of these seas before its scale had a floor (VIDEO_CONTRAST)
    from swell_addon import foam_and_velocity

    heights = np.load(ocean_corpus / case / "heights.npz")["heights"]
    video = load_video(ocean_corpus / case / "frames")
    foam = np.stack([f for f, _ in foam_and_velocity(heights, fps=24.0, video=video)])
    assert foam.max() < 0.5, foam.max()

"""The stages end to end on the sample: the crest lands on the curve, the holes are filled, the wave decays."""

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage as ndi

from swell_addon import decay, deform, holefill, pipeline, skeleton, structure, target
from swell_addon.errors import SwellCancelled, SwellInputError

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from reference_fill import naive_fill  # noqa: E402

N = 16


@pytest.fixture(scope="module")
def bent(sample):
    sk = skeleton.extract(sample.seq.heights)
    s0 = sk.primary_skeleton[0]
    base = float(np.nanmean(s0)) + 20  # a 15-25 cell shift, bent into an arc
    strokes = target.formula_strokes("ARC", (288, 352), column=base, amplitude=12, row_start=25, row_end=262)
    tgt = target.columns_from_strokes(strokes, (288, 352))
    params = pipeline.SwellParams(deform_frames=N)
    res = pipeline.synthesize(sample.seq, params, target=tgt, skeleton_result=sk)
    return sample, sk, tgt, res


def test_crest_lands_on_the_target_after_n_frames(bent):
    sample, _, tgt, res = bent
    again = skeleton.extract(res.heights)
    rows = ~np.isnan(tgt) & ~np.isnan(sample.crest[0])
    for t in range(N, sample.seq.frames, 6):
        err = np.abs(again.primary_skeleton[t] - tgt)[rows]
        assert np.mean(err <= 1.5) >= 0.9, t
        assert np.nanmedian(err) <= 1.0, t


def test_water_beyond_the_crest_tips_moves_without_shearing():
    # eq. 10 moves each row on its own: an offset that changes fast from row to row shears the water into
    # diagonal streaks. Past the crest's tips (only water there) rows move with the tip; crest rows the
    # target does not reach bend back no steeper than max_slope cells per row.
    rows = np.arange(100, dtype=float)
    crest = np.where((rows >= 30) & (rows < 90), 50.0, np.nan)
    tgt = np.where((rows >= 20) & (rows < 70), 80.0, np.nan)  # reaches above the tip, stops short of the end
    d = deform.row_offsets(crest, tgt, max_slope=0.5)
    assert np.allclose(d[30:65], -30.0, atol=0.1)  # the crest lands on the target
    assert np.allclose(d[:25], d[30], atol=0.1)  # water above the tip moves with it
    assert np.abs(np.diff(d)).max() <= 0.5 + 0.05
    assert np.abs(d[89]) < np.abs(d[69])  # the unreached end bends back towards where it was


def _crest_through_the_frame(cols=80, rows=60, column=30):
    x = np.arange(cols, dtype=np.float32)[None, :]
    height = np.broadcast_to(np.exp(-((x - column) ** 2) / 20.0), (rows, cols)).astype(np.float32)
    region = np.zeros((rows, cols), bool)
    region[:, column - 12 : column + 13] = True
    return height, region


def test_a_crest_that_runs_off_the_top_and_bottom_moves_right_up_to_the_frame_edge():
    # the frame's border is not the wave's end: fading the moved wave there bends it down to the old
    # water in the last rows, a hard line across the render's edge
    height, region = _crest_through_the_frame()
    mv = deform.move_wave(height, region, np.full(height.shape[0], -10.0))
    moved_crest = mv.alpha[:, 40]
    assert moved_crest.min() == 1.0
    assert np.allclose(mv.shifted[[0, -1], 40], height[0, 30], atol=1e-3)


def test_a_wave_whose_source_leaves_the_grid_fades_out_instead_of_ending_in_a_cut():
    height, region = _crest_through_the_frame(column=14)
    region[:, :2] = True  # the skirt reaches the frame's side
    mv = deform.move_wave(height, region, np.full(height.shape[0], -20.0))  # moves 20 cells right
    assert mv.alpha[:, :20].max() == 0.0  # nothing from past the grid shows
    assert np.abs(np.diff(mv.alpha, axis=1)).max() <= 0.3  # a fade over cells, not a step


def test_the_moved_wave_fades_in_without_a_kink():
    # a linear cross-fade starts and stops with a kink, which creases the blend of two sloping surfaces
    region = np.zeros((5, 120), bool)
    region[:, 20:100] = True
    alpha = deform.feather(region, 10.0)[2]
    step = np.abs(np.diff(alpha))
    assert alpha[60] == 1.0 and alpha[19] == 0.0
    assert np.abs(np.diff(alpha, 2)).max() <= 0.4 * step.max()
    assert step.max() <= 1.0 / 10.0 + 0.01  # no steeper than a linear ramp over the width


def test_the_water_behind_the_wave_runs_into_the_moved_wave_instead_of_meeting_it_flat():
    shape = (40, 60)
    known_level, wave_level = 0.0, 1.0
    frame = np.full(shape, known_level, np.float32)
    hole = np.zeros(shape, bool)
    hole[:, 20:40] = True
    covered = np.zeros(shape, bool)
    covered[:, 40:] = True  # the moved wave stands here, at wave_level
    cover = np.full(shape, wave_level, np.float32)
    params = holefill.FillParams(band=0)
    flat, _ = holefill.fill(frame, hole, ~(hole | covered), params=params, ignore=covered)
    joined, _ = holefill.fill(frame, hole, ~(hole | covered), params=params, ignore=covered, cover=cover)
    assert np.abs(flat[:, 20:40]).max() < 0.05  # without the cover: flat up to the wave (a crease)
    profile = joined[20, 20:40]
    assert np.all(np.diff(profile) > 0)  # rises all the way from the old water to the moved wave
    assert 0.3 < profile[10] < 0.7


def test_follow_mode_keeps_travelling_with_the_targets_shape(sample):
    sk = skeleton.extract(sample.seq.heights)
    s0 = sk.primary_skeleton[0]
    tgt = target.columns_from_strokes(
        target.formula_strokes("SINE", (288, 352), column=float(np.nanmean(s0)), amplitude=8, periods=1.5,
                               row_start=25, row_end=262), (288, 352))
    res = pipeline.synthesize(sample.seq, pipeline.SwellParams(deform_frames=8, mode="follow"), target=tgt,
                              skeleton_result=sk)
    line = res.out_skeletons[res.moved]
    rows = ~np.isnan(tgt) & ~np.isnan(line[8]) & ~np.isnan(line[-1])
    assert np.nanmean(line[-1][rows]) - np.nanmean(line[8][rows]) > 10  # still moving along +x
    shape_err = (line[-1] - np.nanmean(line[-1][rows])) - (tgt - np.nanmean(tgt[rows]))
    assert np.nanmedian(np.abs(shape_err[rows])) < 1.0


def _detail(h):
    return h - ndi.gaussian_filter(h, 2.0)


def test_filled_water_does_not_flicker_and_stays_in_range(bent):
    sample, sk, _, res = bent
    ff, cf = [], []
    for t in range(N, sample.seq.frames - 1):
        hole = res.holes[t] & res.holes[t + 1]
        calm = ~ndi.binary_dilation(res.out_labels[t] > 0, iterations=25) & ~ndi.binary_dilation(
            res.holes[t] | (sk.labels[t] > 0), iterations=25)
        ff.append(np.abs(res.heights[t + 1] - res.heights[t])[ndi.binary_erosion(hole, iterations=2)])
        cf.append(np.abs(res.heights[t + 1] - res.heights[t])[calm])
    flicker = np.concatenate(ff).mean() / np.concatenate(cf).mean()
    assert flicker <= 1.5, flicker
    assert np.isfinite(res.heights).all()
    lo, hi = sample.seq.heights.min(), sample.seq.heights.max()
    assert res.heights.min() >= lo - 0.05 and res.heights.max() <= hi + 0.05



def test_filled_water_keeps_calm_waters_fine_detail(bent):
    sample, sk, _, res = bent
    fd, cd = [], []
    for t in range(N, sample.seq.frames):
        calm = ~ndi.binary_dilation((res.out_labels[t] > 0) | res.holes[t] | (sk.labels[t] > 0), iterations=25)
        fd.append(_detail(res.heights[t])[ndi.binary_erosion(res.holes[t], iterations=2)])
        cd.append(_detail(res.heights[t])[calm])
    ratio = np.concatenate(fd).std() / np.concatenate(cd).std()
    assert 0.67 <= ratio <= 1.5, ratio


def _fill_flicker(sample, sk, tgt, alpha):
    params = pipeline.SwellParams(deform_frames=4)
    params.fill.alpha = alpha
    seq = sample.seq.heights[:12]
    sub = skeleton.SkeletonResult(sk.labels[:12], {w: s[:12] for w, s in sk.skeletons.items()}, sk.primary)
    res = pipeline.synthesize(seq, params, target=tgt, skeleton_result=sub)
    diffs = [np.abs(res.heights[t + 1] - res.heights[t])[res.holes[t] & res.holes[t + 1]].mean()
             for t in range(5, 11)]
    return float(np.mean(diffs))


def test_alpha_trades_flicker_for_freezing(bent):
    sample, sk, tgt, _ = bent
    f0, f85, f1 = (_fill_flicker(sample, sk, tgt, a) for a in (0.0, 0.85, 1.0))
    assert f1 > 1.1 * f85, (f1, f85)
    assert f0 < f85, (f0, f85)


def test_seam_is_no_rougher_than_calm_water(bent):
    sample, sk, _, res = bent
    t = sample.seq.frames - 1
    g = np.hypot(*np.gradient(ndi.gaussian_filter(res.heights[t], 0.7)))
    band = ndi.binary_dilation(res.holes[t], iterations=1) & ~ndi.binary_erosion(res.holes[t], iterations=1)
    band &= ~ndi.binary_dilation(res.out_labels[t] > 0, iterations=14)
    calm = ~ndi.binary_dilation((res.out_labels[t] > 0) | res.holes[t] | (sk.labels[t] > 0), iterations=25)
    # like with like: the seam's median slope against calm water's median, its steepest against calm's steepest
    for q in (50, 95, 99):
        assert np.percentile(g[band], q) <= 1.2 * np.percentile(g[calm], q), q


def test_same_seed_same_output_bitwise(bent):
    sample, sk, tgt, res = bent
    again = pipeline.synthesize(sample.seq, pipeline.SwellParams(deform_frames=N), target=tgt, skeleton_result=sk)
    assert np.array_equal(again.heights, res.heights)


def test_batched_fill_matches_the_naive_reference_statistically(rng):
    field = ndi.gaussian_filter(rng.normal(size=(48, 48)), 1.5).astype(np.float32)
    hole = np.zeros_like(field, bool)
    hole[20:26, 20:26] = True
    params = holefill.FillParams(candidates=200, band=0)
    fast, _ = holefill.fill(field, hole, ~hole, params=params, rng=np.random.default_rng(0))
    slow = naive_fill(field, hole, ~hole, params=params, rng=np.random.default_rng(0))
    assert np.isfinite(fast).all() and np.isfinite(slow).all()
    assert abs(fast[hole].std() - slow[hole].std()) < 0.5 * field.std()


@pytest.mark.parametrize("banded", [True, False])
def test_membrane_continues_a_plane_exactly_and_both_solvers_agree(banded, monkeypatch):
    # a plane is harmonic, so the smoothest surface through its rim is the plane itself; the banded
    # Cholesky (strip-shaped holes) and conjugate gradients (holes too wide for a band) must both find it
    if not banded:
        monkeypatch.setattr(structure, "BANDED_MAX_ENTRIES", 0)
    y, x = np.mgrid[0:64, 0:80].astype(np.float32)
    plane = (0.03 * x - 0.02 * y + 1.0).astype(np.float32)
    hole = np.zeros(plane.shape, bool)
    hole[5:60, 30:41] = True  # a strip, as a moved wave leaves
    hole[10:20, 50:75] = True  # a second, wider part
    hole[40:45, 45:70] = True
    out = structure.membrane(np.where(hole, 0, plane), hole, ~hole)
    assert np.abs(out - plane)[hole].max() < 1e-3 * np.ptp(plane)  # the faint pull to the mean, no more
    assert np.array_equal(out[~hole], plane[~hole])
    # with cells that leave the surface free (the moved wave), both solvers give the same surface
    free = np.zeros(plane.shape, bool)
    free[5:60, 41:44] = True
    wavy = (plane + 0.1 * np.sin(x / 5.0) * np.cos(y / 7.0)).astype(np.float32)
    got = structure.membrane(wavy, hole, ~(hole | free))
    monkeypatch.setattr(structure, "BANDED_MAX_ENTRIES", 0 if banded else 1 << 21)
    other = structure.membrane(wavy, hole, ~(hole | free))
    assert np.abs(got - other)[hole].max() < 1e-4


def test_fill_on_a_smooth_sloping_sea_is_no_grainier_than_the_sea():
    # an Ocean bake's water is long smooth slopes with little texture: copying heights cell by cell from
    # windows at other levels turns grainy; the structure/texture split continues the slopes instead
    rng = np.random.default_rng(3)
    y, x = np.mgrid[0:96, 0:96].astype(np.float32)
    field = 0.5 * np.sin(x / 7.0 + 0.3 * np.sin(y / 11.0)) + 0.2 * np.sin(y / 13.0 + x / 17.0)
    field = (field + 0.01 * ndi.gaussian_filter(rng.normal(size=field.shape), 1.0)).astype(np.float32)
    hole = np.zeros(field.shape, bool)
    hole[16:80, 40:52] = True
    inner, sea = ndi.binary_erosion(hole, iterations=2), ~ndi.binary_dilation(hole, iterations=6)

    def grain(structure):
        params = holefill.FillParams(structure=structure, band=0)
        out, _ = holefill.fill(field, hole, ~hole, params=params, rng=np.random.default_rng(0))
        lap = ndi.laplace(out)
        return lap[inner].std() / lap[sea].std()

    assert grain(2.0) <= 1.5
    assert grain(0.0) >= 3.0  # the paper's plain fill, for contrast: this is what the split fixes


def test_a_grainy_synthesised_texture_is_smoothed_to_the_seas_own_grain_and_keeps_its_relief():
    # Efros-Leung copies each cell from its own window: on a sea whose texture is smooth, the seams between
    # neighbouring cells' sources show as grain; match_grain blurs the hole's texture until it is as rough
    # for its relief as the known water's, and scales it back to the relief it had
    rng = np.random.default_rng(11)
    texture = ndi.gaussian_filter(rng.normal(size=(80, 80)), 1.5).astype(np.float32)
    texture /= texture.std()
    hole = np.zeros(texture.shape, bool)
    hole[20:60, 30:50] = True
    grainy = texture.copy()
    grainy[hole] = rng.permutation(texture[~hole])[: hole.sum()]  # the sea's values, each from elsewhere
    out = structure.match_grain(grainy, hole, ~hole)
    inner, known = ndi.binary_erosion(hole, iterations=2), ndi.binary_erosion(~hole, iterations=2)

    def grain(a, cells):
        return np.abs(ndi.laplace(a.astype(np.float64)))[cells].mean() / a[cells].std()

    assert grain(grainy, inner) > 3 * grain(texture, known)
    assert grain(out, inner) <= 1.2 * grain(texture, known)
    assert out[hole].std() == pytest.approx(grainy[hole].std(), rel=1e-3)  # the relief is kept
    np.testing.assert_array_equal(out[~hole], grainy[~hole])  # the known water is not touched
    # a texture that is already as fine as the water around is left as it is
    np.testing.assert_array_equal(structure.match_grain(texture, hole, ~hole), texture)


def test_water_filled_on_a_smooth_slope_between_sharp_crests_is_as_smooth_as_its_rim():
    # a choppy sea's texture lives on its sharp crests; copied onto the smooth back face a bend uncovers, it made
    # that water 2.3x as curved as it was (TMA 144², the Ocean modifier's displaced surface): the synthesised
    # texture has at most the relief of the known water on the hole's rim
    rng = np.random.default_rng(3)
    r, c = np.mgrid[0:80, 0:120].astype(np.float64)
    crests = sum(np.exp(-0.5 * ((c - x0 - 3 * np.sin(r / 9.0)) / 1.2) ** 2) for x0 in (20, 60, 100))
    field = (0.02 * c + 0.3 * np.sin(r / 13.0) + crests * (1 + 0.05 * rng.normal(size=r.shape))).astype(np.float32)
    hole = np.zeros(field.shape, bool)
    hole[15:65, 70:90] = True  # between the crests at 60 and 100
    out, _ = holefill.fill(field, hole, ~hole, params=holefill.FillParams(), rng=np.random.default_rng(0))
    lap = np.abs(ndi.laplace(out.astype(np.float64)))
    sea = np.abs(ndi.laplace(field.astype(np.float64)))
    assert lap[ndi.binary_erosion(hole)].mean() <= 0.5 * sea.mean()  # 0.36; 1.18 with the whole sea's relief
    rim = ndi.binary_dilation(hole, iterations=4) & ~hole
    texture = out - structure.low_pass(out, np.ones(out.shape, bool), 2.0)
    assert texture[hole].std() <= 1.1 * texture[rim].std()


def test_the_hole_a_crest_moved_a_little_uncovers_keeps_the_curve_of_its_water():
    # a row moved by less than the cross-fade's width uncovers mostly its own skirt: straight across a concave
    # back face the membrane ran up to 0.17 m above the water (the displaced TMA 144², frame 1 of the bend)
    rng = np.random.default_rng(2)
    r, c = np.mgrid[0:60, 0:160].astype(np.float64)
    face = -0.004 * (c - 100.0) ** 2 + 0.01 * ndi.gaussian_filter(rng.normal(size=r.shape), 1.5)
    field = face.astype(np.float32)
    hole = np.zeros(field.shape, bool)
    hole[:, 110:124] = True
    offsets = np.full(60, 2.0)  # the crest moved 2 cells; the fade is 7.2 wide

    def filled(guide):
        plan = holefill.plan_fill(field, hole, ~hole, guide=guide)
        return holefill.fill(field, hole, ~hole, plan=plan, rng=np.random.default_rng(0))[0]

    guided = filled(pipeline.own_skirt(offsets, 7.2))
    straight = filled(None)
    off_guided, off_straight = (np.abs(f - face)[hole].max() for f in (guided, straight))
    assert off_straight >= 0.2  # the membrane alone: a chord across the curve (0.25)
    assert off_guided <= 0.4 * off_straight  # 0.09: 0.72 of the curvature kept, the crest moved 2 of 7.2
    assert pipeline.own_skirt(np.full(60, 8.0), 7.2) is None  # moved past the fade: the membrane's as before
    # a part of a hole that touches no known water has no rim for the curvature to stand on: it stays level
    island = np.zeros(field.shape, bool)
    island[20:30, 40:50] = True
    free = np.zeros(field.shape, bool)
    free[18:32, 38:52] = True  # a ring of cells neither known nor solved (about to be covered)
    lap = np.full(field.shape, -0.008)
    out = structure.membrane(field, island, ~free, lap=lap)
    assert np.abs(out[island] - field[~free].mean()).max() < 0.05  # 140 m off with the curvature kept there


def test_decay_to_zero_flattens_the_crest_and_keeps_detail(sample):
    sk = skeleton.extract(sample.seq.heights[:1])
    h = sample.seq.heights[0]
    p = decay.resolved(decay.DecayParams(ratio=0.0), sample.seq.heights[:1], sk.labels, sk.skeletons)
    out = decay.decay_frame(h, sk.labels[0], {w: s[0] for w, s in sk.skeletons.items()}, 0.0, p)
    w = sk.primary
    mask = sk.labels[0] == w
    reach = p.grow + p.ring  # the level is measured on the water just past the decay's reach
    ring = ndi.binary_dilation(mask, iterations=reach + 4) & ~ndi.binary_dilation(mask, iterations=reach)
    level_in, level_out = h[ring].mean(), out[ring].mean()
    before = np.percentile(h[mask], 95) - level_in
    after = np.percentile(out[mask], 95) - level_out
    assert after <= 0.2 * before
    # surface detail: a texture laid on the sea comes through the decay. (The input's own high-pass inside the
    # mask is partly the crest's shape, its tip and the curvature of its faces, which must go with the wave.)
    rng = np.random.default_rng(7)
    texture = ndi.gaussian_filter(rng.normal(size=h.shape), 1.0).astype(np.float32)
    texture *= np.float32(0.03 / texture.std())
    skels = {k: s[0] for k, s in sk.skeletons.items()}
    kept = decay.decay_frame(h + texture, sk.labels[0], skels, 0.0, p) - out
    inner = ndi.binary_erosion(mask, iterations=2)
    d_in, d_out = _detail(texture)[inner], _detail(kept)[inner]
    assert 0.7 <= d_out.std() / d_in.std() <= 1.5
    assert np.corrcoef(d_in, d_out)[0, 1] >= 0.9  # the same texture, not noise of the same strength


def test_decay_ratio_one_is_identity_and_schedules_are_monotonic(sample):
    sk = skeleton.extract(sample.seq.heights[:1])
    h = sample.seq.heights[0]
    skels = {w: s[0] for w, s in sk.skeletons.items()}
    assert decay.decay_frame(h, sk.labels[0], skels, 1.0, decay.DecayParams()) is h
    for kind in decay.SCHEDULES:
        p = decay.DecayParams(ratio=0.2, start=5, end=25, schedule=kind)
        r = [decay.ratio_at(t, p) for t in range(40)]
        assert r[:5] == [1.0] * 5 and abs(r[25] - 0.2) < 1e-12 and np.all(np.diff(r) <= 1e-12)


def test_frames_before_decay_start_are_untouched(sample):
    params = pipeline.SwellParams()
    params.decay = decay.DecayParams(ratio=0.0, start=6, end=9)
    h = sample.seq.heights[:10]
    res = pipeline.synthesize(h, params)
    assert np.array_equal(res.heights[:6], h[:6])
    assert not np.array_equal(res.heights[9], h[9])


def test_lazy_decay_gives_the_same_frames_one_at_a_time(sample):
    params = pipeline.SwellParams()
    params.decay = decay.DecayParams(ratio=0.0, start=3, end=8)
    h = sample.seq.heights[:10]
    eager = pipeline.synthesize(h, params)
    lazy = pipeline.synthesize(h, params, lazy_decay=True)
    assert lazy._heights is None  # no decayed copy of the whole sequence was made
    frames = lazy.frames
    assert frames.shape == h.shape and len(frames) == 10
    for i in range(10):
        assert np.array_equal(frames[i], eager.heights[i]), i
    assert np.array_equal(lazy.heights, eager.heights)


def test_cancel_stops_with_nothing_returned(small_sample):
    calls = []

    def progress(f, m):
        calls.append(f)
        return len(calls) < 3

    with pytest.raises(SwellCancelled):
        pipeline.synthesize(small_sample.seq, progress=progress)


def test_target_off_the_grid_is_a_clear_error():
    with pytest.raises(SwellInputError, match="misses the 50x60 grid"):
        target.columns_from_strokes([[[500, 1], [510, 40]]], (50, 60))


def test_strokes_in_any_direction_and_pieces_join(rng):
    down = [[10.0, 0.0], [14.0, 49.0]]
    up = down[::-1]
    pieces = [[[10.0, 0.0], [12.0, 24.5]], [[14.0, 49.0], [12.0, 24.5]]]
    a, b, c = (target.columns_from_strokes(s, (50, 30)) for s in ([down], [up], pieces))
    np.testing.assert_allclose(a, b)
    np.testing.assert_allclose(a, c, atol=1e-9)


def test_scribbled_stroke_is_thinned_to_one_column_per_row(monkeypatch):
    # an artist's scribble: down the crest, back up a third of the way, down again, wobbling either side
    down = np.linspace(0, 39, 120)
    back = np.linspace(39, 26, 40)
    again = np.linspace(26, 39, 40)
    rows_drawn = np.r_[down, back, again]
    cols_drawn = 15 + 1.2 * np.sin(np.arange(rows_drawn.size) * 0.7)
    thinned = []
    real = target._rasterise_and_thin
    monkeypatch.setattr(target, "_rasterise_and_thin", lambda *a: thinned.append(1) or real(*a))
    line = target.columns_from_strokes([np.stack([cols_drawn, rows_drawn], 1)], (40, 30))
    assert thinned  # rows that go back and forth are thinned, not resampled as a function of the row
    assert line.shape == (40,)
    assert np.nanmax(np.abs(line - 15)) <= 2.0 and np.isnan(line).mean() < 0.15
    # the thinned line runs down the middle of the scribble: its wobble averaged out, no zig-zag
    assert np.nanmax(np.abs(np.diff(line))) <= 1.5


def test_decayed_base_never_drops_below_the_ring_level(sample):
    sk = skeleton.extract(sample.seq.heights[:1])
    skels = {w: s[0] for w, s in sk.skeletons.items()}
    for ratio in (0.0, 0.4):
        parts = decay.decay_parts(sample.seq.heights[0], sk.labels[0], skels, ratio, decay.DecayParams())
        lo = np.minimum(parts.base, parts.level)
        hi = np.maximum(parts.base, parts.level)
        assert np.all(parts.new_base >= lo - 1e-5) and np.all(parts.new_base <= hi + 1e-5)  # eq. 19-20
        assert (parts.weight > 0.5).sum() > 1000

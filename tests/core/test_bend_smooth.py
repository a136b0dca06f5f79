"""The bend on a crowded sea: no crease where the moved wave cross-fades into water at another level."""

import numpy as np
import pytest
from scipy import ndimage as ndi
from scipy.sparse import linalg as sparse_linalg

from swell_addon import creases, decay, deform, pipeline, skeleton, structure


def _fade_scene(rows=60, cols=100):
    c = np.arange(cols)[None, :]
    rng = np.random.default_rng(5)
    texture = ndi.gaussian_filter(rng.normal(size=(rows, cols)), 1.5) * 0.02
    top = (0.3 + 0.3 * np.cos(2 * np.pi * (c - 50) / 40.0) + texture).astype(np.float32)  # the moved crest, raised
    bottom = (0.2 * np.cos(2 * np.pi * (c - 7) / 26.0) + texture[::-1]).astype(np.float32)  # other water
    region = np.zeros((rows, cols), bool)
    region[:, 30:70] = True
    return top, bottom, region


def _move(top, region, soft):
    alpha = deform.feather(region, soft)
    rows = top.shape[0]
    return deform.Move(top, alpha, np.zeros_like(region), region & (alpha >= 1), region, np.ones(rows, bool),
                       np.full(rows, 1.0))


def _curvature(a):
    return np.abs(ndi.laplace(a.astype(np.float64)))


def test_a_cross_fade_into_water_at_another_level_leaves_no_crease():
    top, bottom, region = _fade_scene()
    mv = _move(top, region, soft=8.0)
    out = mv.composite(top, bottom, fit=True)
    fade = ndi.binary_dilation((mv.alpha > 0) & (mv.alpha < 1))
    a = mv.alpha[fade]
    own = (a * _curvature(top)[fade] + (1 - a) * _curvature(bottom)[fade]).mean()  # the two surfaces' own
    linear = bottom + mv.alpha * (top - bottom)
    assert _curvature(linear)[fade].mean() / own > 1.3  # the plain linear fade adds a ridge along the fade ...
    assert _curvature(out)[fade].mean() / own <= 1.0  # ... the corrected one no more than the two surfaces
    spike = np.percentile(_curvature(out)[fade], 99.9)
    assert spike <= max(np.percentile(_curvature(top), 99.9), np.percentile(_curvature(bottom), 99.9))
    # and it is still a cross-fade: the moved sea inside, the other water past the fit's reach untouched
    np.testing.assert_allclose(out[mv.alpha >= 1], top[mv.alpha >= 1], atol=1e-6)
    outside = ~ndi.binary_dilation(region, iterations=deform.FIT_REACH + 1)
    np.testing.assert_array_equal(out[outside], bottom[outside])


def test_a_step_across_the_fade_is_spread_into_the_water_beyond_it(monkeypatch):
    # the moved wave stands 0.5 above the water it fades into (a crest moved half a wavelength: the held-out TMA
    # 225² sea's 41 cells): over the fade (soft 8: 12 cells) the fit alone cannot bend it less than ~3·step/width²;
    # reaching FIT_REACH steps into the water beyond spreads it
    rows, cols = 60, 100
    c = np.arange(cols)[None, :]
    texture = ndi.gaussian_filter(np.random.default_rng(5).normal(size=(rows, cols)), 1.5) * 0.005
    top = (0.5 + 0.05 * np.cos(2 * np.pi * (c - 50) / 60.0) + texture).astype(np.float32)
    bottom = (0.05 * np.cos(2 * np.pi * c / 50.0) + texture[::-1]).astype(np.float32)
    region = np.zeros((rows, cols), bool)
    region[:, 30:70] = True
    mv = _move(top, region, soft=8.0)
    dry = np.zeros_like(region)
    dry[:, :27] = True  # land within the reach of the fade's outer edge (column 30): never moved
    reach = deform.FIT_REACH
    monkeypatch.setattr(deform, "FIT_REACH", 0)
    within = mv.composite(top, bottom, fit=True, still=dry)
    monkeypatch.setattr(deform, "FIT_REACH", reach)
    spread = mv.composite(top, bottom, fit=True, still=dry)
    wet = mv.composite(top, bottom, fit=True)
    assert not np.array_equal(wet[dry], bottom[dry])  # (without the land the fit reaches those cells)
    dry[:, 27:] = False
    changed = ndi.binary_dilation(region, iterations=8) & ~(mv.alpha >= 1)
    a = np.clip(mv.alpha[changed], 0, 1)
    own = (a * _curvature(top)[changed] + (1 - a) * _curvature(bottom)[changed]).mean()
    assert _curvature(within)[changed].mean() > 1.3 * own
    assert _curvature(spread)[changed].mean() <= 0.8 * _curvature(within)[changed].mean()
    assert np.percentile(_curvature(spread)[changed], 99) <= 0.8 * np.percentile(_curvature(within)[changed], 99)
    np.testing.assert_array_equal(spread[dry], bottom[dry])
    np.testing.assert_allclose(spread[mv.alpha >= 1], top[mv.alpha >= 1], atol=1e-6)


def test_a_fade_across_calm_water_beside_chop_is_fitted_too():
    # the fade runs across choppy water (top half: its cusps are the fade's sharpest curvature) and calm water
    # (bottom half), where the moved wave stands 0.05-0.15 above the water around it: the cross-fade's bend there is
    # small beside the cusps, but twice the calm water's own. Fitted only where it was large beside the cusps, the
    # calm half was left as the linear fade made it (the displaced TMA 144²'s render: changed cells 1.54x the
    # input's)
    rows, cols = 60, 100
    c, r = np.arange(cols)[None, :], np.arange(rows)[:, None]
    rng = np.random.default_rng(5)
    chop = np.zeros((rows, cols))
    chop.flat[rng.integers(0, rows * cols, 300)] = rng.normal(size=300)
    chop = ndi.gaussian_filter(chop, 0.8) * 0.15
    bottom = (0.02 * np.cos(2 * np.pi * c / 26.0) + np.where(r < rows // 2, chop, 0.0)).astype(np.float32)
    top = (bottom + 0.1 + 0.05 * np.cos(2 * np.pi * (c - 50) / 40.0)).astype(np.float32)
    region = np.zeros((rows, cols), bool)
    region[:, 30:70] = True
    mv = _move(top, region, soft=8.0)
    out = mv.composite(top, bottom, fit=True)
    linear = mv.composite(top, bottom)  # (unfitted)
    calm = ndi.binary_dilation((mv.alpha > 0) & (mv.alpha < 1))
    calm[: rows // 2 + 5] = False
    a = mv.alpha[calm]
    own = (a * _curvature(top)[calm] + (1 - a) * _curvature(bottom)[calm]).mean()
    assert _curvature(linear)[calm].mean() > 2.0 * own
    assert _curvature(out)[calm].mean() <= 0.85 * _curvature(linear)[calm].mean()


def test_crest_cells_are_held_where_the_moved_wave_shows():
    top, bottom, region = _fade_scene()
    mv = _move(top, region, soft=8.0)
    keep = np.zeros_like(region)
    keep[:, 30:40] = True  # a crest line inside the fade
    shows = keep & (mv.alpha >= deform.HOLD_ALPHA)
    assert shows.any() and (keep & ~shows & (mv.alpha > 0)).any()
    free = mv.composite(top, bottom, fit=True)
    held = mv.composite(top, bottom, keep=keep, fit=True)
    uncorrected = mv.composite(top, bottom)
    assert not np.allclose(free[shows], uncorrected[shows], atol=1e-4)
    # where the wave shows: held (softly, by a penalty on moving it), here within 1% of what the free fit moves it
    moved_free = np.abs(free - uncorrected)[shows].max()
    assert np.abs(held - uncorrected)[shows].max() <= 0.01 * moved_free
    faint = keep & ~shows & (mv.alpha > 0)  # where the water under it shows more: fitted, as if not held
    assert not np.allclose(held[faint], uncorrected[faint], atol=1e-4)


def test_banded_solve_of_pieces_is_the_sparse_solve():
    ring = np.zeros((30, 40), bool)
    ring[3:27, 5:35] = True
    ring[8:22, 10:30] = False  # a ring: one component wide both ways
    ring[:, 20] = False  # cut into two pieces coupled only through the least-squares ring below
    fitted = ndi.binary_dilation(ring, structure=structure.CROSS)
    lap = deform._laplacian_matrix(fitted, ring)
    normal = (lap.T @ lap).tocsr()  # the fade fit's normal equations, as solved in the pipeline
    rhs = np.random.default_rng(0).normal(size=lap.shape[1])
    want = sparse_linalg.spsolve(normal.tocsc(), rhs)
    got = structure.spd_solve(normal, ring, rhs)
    np.testing.assert_allclose(got, want, rtol=1e-8, atol=1e-8 * np.abs(want).max())


def test_a_crest_line_that_jumps_to_another_crest_is_followed_no_steeper_than_the_shear_limit():
    # a video mask's lit patch spans two crests: its line jumps 25 cells over 14 rows, the curve is straight
    crest = np.r_[np.full(60, 100.0), np.linspace(100.0, 125.0, 14), np.full(60, 125.0)]
    off = deform.row_offsets(crest, np.full(crest.size, 110.0))
    assert np.abs(np.diff(off)).max() <= deform.MAX_SHEAR + 1e-3
    # away from the jump every row still reaches the curve exactly
    assert np.allclose(off[:20], -10.0, atol=1e-6) and np.allclose(off[-20:], 15.0, atol=1e-6)


def test_where_the_shear_limit_starts_and_stops_the_water_it_moves_is_not_creased_along_the_row():
    # the jumping line of the test above, over water that slopes across the rows (a wave's face)
    crest = np.r_[np.full(60, 100.0), np.linspace(100.0, 125.0, 14), np.full(60, 125.0)]
    slope = 0.1
    height = np.repeat(slope * np.arange(240, dtype=np.float32)[None, :], crest.size, axis=0)
    region = np.zeros(height.shape, bool)
    region[:, 60:180] = True

    def crease(settle):
        off = deform.row_offsets(crest, np.full(crest.size, 110.0), settle=settle)
        moved = deform.move_wave(height, region, off, soft=4.0).shifted.astype(np.float64)
        # a plane moved by row offsets d is curved only by d'' (times its slope): |Laplacian| = slope·|d''|
        return np.abs(ndi.laplace(moved)[2:-2, 90:150]).max(), np.abs(np.diff(off)).max()

    kinked, _ = crease(0.0)
    smooth, steepest = crease(deform.SETTLE)
    assert kinked >= 0.5 * slope * deform.MAX_SHEAR  # the limit's fit alone bends within a row or two
    assert smooth <= kinked / 3  # the bend spread over a few rows (0.27 of it)
    assert steepest <= deform.MAX_SHEAR + 1e-3  # and the smoothing keeps the limit


def test_the_shear_limit_is_the_least_squares_fit_and_leaves_gentle_offsets_alone():
    rng = np.random.default_rng(3)
    gentle = np.cumsum(rng.uniform(-0.5, 0.5, 80))
    assert deform.lipschitz(gentle, 1.0) is gentle
    step = np.r_[np.zeros(20), np.full(20, 8.0)]
    out = deform.lipschitz(step, 1.0)
    assert np.abs(np.diff(out)).max() <= 1.0 + 1e-3
    # the fit is symmetric about the step, a ramp of slope 1 across it, and flat far from it
    assert np.allclose(out + out[::-1], 8.0, atol=1e-2)
    assert np.allclose(out[:14], 0.0, atol=1e-2) and np.allclose(out[-14:], 8.0, atol=1e-2)


def _slanted_crest(warped: bool):
    """A straight crest (Gaussian profile 3 cells wide) moved onto a 45° lean; the Laplacian's peak on the
    moved crest's middle rows over the source crest's."""
    from scipy import ndimage as ndi

    rows, cols = 40, 120
    c = np.arange(cols)[None, :]
    height = np.repeat(np.exp(-(((c - 30.0) / 3.0) ** 2)), rows, axis=0).astype(np.float32)
    source = np.full(rows, 30.0)
    target = 40.0 + np.arange(rows, dtype=np.float64)  # one cell a row
    offsets = source - target
    warp = (target, deform.lean_stretch(source, offsets), 8.0) if warped else None
    mv = deform.move_wave(height, np.ones((rows, cols), bool), offsets, soft=1.0, warp=warp)
    peak = np.abs(ndi.laplace(mv.shifted.astype(np.float64)))[10:30].max()
    return peak / np.abs(ndi.laplace(height.astype(np.float64))).max()


def test_a_crest_set_at_a_slant_keeps_its_profile_across_itself():
    # shifting rows keeps the profile along each row, so at 45° the crest is 1/sqrt(2) as wide across
    # itself and twice as sharp; widened about the crest, it is as sharp as it was
    assert _slanted_crest(False) == pytest.approx(2.0, rel=0.1)
    assert _slanted_crest(True) == pytest.approx(1.0, abs=0.15)


def test_the_lean_stretch_widens_only_where_the_crest_turns_and_never_narrows():
    s = np.full(60, 30.0)
    d = np.zeros(60)
    d[30:] = -np.arange(30, dtype=np.float64)  # the lower half turned to one cell a row
    g = deform.lean_stretch(s, d)
    assert g[:15] == pytest.approx(1.0, abs=0.01) and g[50:] == pytest.approx(np.sqrt(2.0), abs=0.02)
    assert np.all(np.abs(np.diff(g)) < 0.1)  # eased from row to row: no step to tear the water across
    assert g.min() >= 1.0 and deform.lean_stretch(30.0 + np.arange(60.0), np.arange(60.0)).min() >= 1.0


def _lit_slope_sea(frames=3, rows=60, cols=100, spacing=24.0):
    """A crowded swell, crests at columns 30, 54 and 78, whose masks hold only each crest's left (sun-lit)
    face, from the trough up to the crest: what a video of a sea without foam gives."""
    rng = np.random.default_rng(3)
    c = np.arange(cols)[None, :]
    swell = np.cos(2 * np.pi * (c - 30) / spacing) * np.ones((rows, 1))
    heights = np.stack([swell + 0.02 * ndi.gaussian_filter(rng.normal(size=(rows, cols)), 1.5)
                        for _ in range(frames)]).astype(np.float32)
    labels = np.zeros(heights.shape, np.int32)
    lines = {}
    for w, crest in enumerate((30, 54, 78), start=1):
        labels[:, :, crest - 11 : crest + 1] = w
        lines[w] = np.full((frames, rows), float(crest))
    return heights, skeleton.SkeletonResult(labels=labels, skeletons=lines, primary=1, spacing=spacing)


def test_a_crest_at_the_edge_of_its_mask_moves_in_full():
    heights, sk = _lit_slope_sea()
    target = np.full(heights.shape[1], 33.0)
    res = pipeline.synthesize(heights, pipeline.SwellParams(deform_frames=1), target=target, skeleton_result=sk)
    assert res.moved == 1
    for t in (1, 2):
        out = res.heights[t]
        near = out[:, 27:40]
        peak = 27 + near.argmax(axis=1)
        # the crest is at the curve and as high as it was: not half cross-faded into the water it left
        # (in the fade, it came out a cell short of the curve and 5% low, its front blended with the old water)
        assert np.all(np.abs(peak - 33) <= 1) and np.median(peak) == 33, peak
        assert np.median(out[:, 33]) >= 0.98 * np.median(heights[t, :, 30]), out[:, 33]


def _straight_crest_sea(frames, rows, cols, seed):
    """One straight crest at column 40 on a gently textured sea: its heights, its mask (wave 1) and its line."""
    rng = np.random.default_rng(seed)
    c = np.arange(cols)[None, :]
    crest = np.exp(-(((c - 40.0) / 4.0) ** 2)) * np.ones((rows, 1))
    heights = np.stack([crest + 0.02 * ndi.gaussian_filter(rng.normal(size=(rows, cols)), 1.5)
                        for _ in range(frames)]).astype(np.float32)
    labels = np.zeros(heights.shape, np.int32)
    labels[:, :, 36:45] = 1
    return heights, labels, {1: np.full((frames, rows), 40.0)}


def _flickering_tip_sea(frames=6, rows=80, cols=100):
    """One straight crest at column 40 on a gently textured sea, its mask and line losing their first 20 rows
    in frame 4 only (a crest tip that drops out of the mask for a frame, as on the Phillips bake)."""
    heights, labels, lines = _straight_crest_sea(frames, rows, cols, 7)
    labels[4, :20] = 0
    lines[1][4, :20] = np.nan
    return heights, skeleton.SkeletonResult(labels=labels, skeletons=lines, primary=1, spacing=40.0)


def test_a_crest_tip_that_drops_out_of_the_mask_for_a_frame_stays_bent():
    heights, sk = _flickering_tip_sea()
    target = np.full(heights.shape[1], 52.0)
    res = pipeline.synthesize(heights, pipeline.SwellParams(deform_frames=2), target=target, skeleton_result=sk)
    peak = res.heights[:, :20, 30:60].argmax(axis=2) + 30  # the tip rows' crest column, frame by frame
    # before: the tip rows jumped back to column 40 in frame 4 and out to 52 again in frame 5
    assert np.all(np.abs(peak[3:6] - 52) <= 1), peak[3:6]
    step = np.abs(np.diff(res.heights[3:6], axis=0)).max()
    assert step <= 0.2, step  # the crest (height 1) does not come and go


def test_rows_another_crest_takes_over_are_let_go_of_over_frames_without_a_crater():
    # an X crossing: from frame 4 another id (wave 2) goes on with the crest's first 20 rows. Before, they sprang
    # back from the curve (column 52) to column 40 in one frame (pipeline.hand_over)
    frames, rows, cols = 8, 80, 100
    heights, labels, lines = _straight_crest_sea(frames, rows, cols, 11)
    labels[4:, :20] = 2
    lines[1][4:, :20] = np.nan
    lines[2] = np.full((frames, rows), np.nan)
    lines[2][4:, :20] = 40.0
    sk = skeleton.SkeletonResult(labels=labels, skeletons=lines, primary=1, spacing=40.0)
    target = np.full(rows, 52.0)
    res = pipeline.synthesize(heights, pipeline.SwellParams(deform_frames=2), target=target, skeleton_result=sk)
    peak = res.heights[:, :20, 30:60].argmax(axis=2) + 30  # the taken rows' crest column, frame by frame
    med = np.median(peak, axis=1)
    # offsets 12, 8, 4, 0 cells (the frames eased into their neighbours): 51, 49, 43, 40; before 52, 40, 40
    assert med[3] >= 51 and med[4] >= 47 and med[7] == 40, med
    assert np.all(np.diff(med[3:8]) <= 0) and np.abs(np.diff(med[3:8])).max() <= 6, med
    # no crater: every taken row keeps a crest at least half as high as the input's (a crest that touched the
    # moved one and runs off is not taken: test_a_crest_that_touched_the_moved_one_and_runs_off_is_left_to_the_sea)
    assert res.heights[4:, :20, 30:60].max(axis=2).min() >= 0.5 * heights[4:, :20, 30:60].max(axis=2).min()


def _swell(rows=80, cols=288, wavelength=72.0, seed=3):
    c = np.arange(cols)[None, :]
    rng = np.random.default_rng(seed)
    texture = ndi.gaussian_filter(rng.normal(size=(rows, cols)), 2.0) * 0.3
    return (np.cos(2 * np.pi * (c - cols // 2) / wavelength) * np.ones((rows, 1)) + texture).astype(np.float32)


def test_shift_mismatch_of_a_swell_is_zero_a_wavelength_on_and_largest_half_way():
    m = deform.shift_mismatch(_swell())
    assert m[0] == 0.0
    assert m[72] < 0.1  # moved a whole wavelength, every crest lands on a crest
    assert 1.3 < m[36] < 1.5  # half way, on a trough: sqrt(2) for a pure swell
    assert 0.9 < m[18] < 1.2  # a quarter: unrelated


def test_a_crest_moved_a_third_of_a_wavelength_fades_into_the_sea_without_a_ridge(monkeypatch):
    sea, lam = _swell(), 72.0
    region = np.zeros(sea.shape, bool)
    region[:, 124:165] = True  # the crest at column 144 and its faces
    offsets = np.full(sea.shape[0], -24.0)
    mismatch = deform.shift_mismatch(sea)
    narrow = 7.2  # the crowded sea's fade for this swell (a tenth of its spacing)
    wide = deform.fade_for_shift(narrow, offsets, mismatch, lam)
    assert wide > narrow
    # moved by a whole wavelength the moved sea is in step with the sea around it: nothing to widen
    assert deform.fade_for_shift(narrow, np.full(sea.shape[0], -72.0), mismatch, lam) == narrow

    reach = deform.FIT_REACH

    def fade_roughness(soft):
        mv = deform.move_wave(sea, region, offsets, soft=soft)
        out = mv.composite(sea, np.where(mv.ignore, mv.shifted, sea), fit=True)
        # the fade and the water past it the fit may reach
        fade = ndi.binary_dilation((mv.alpha > 0) & (mv.alpha < 1), iterations=reach + 1) & (mv.alpha < 1)
        return np.abs(ndi.laplace(out.astype(np.float64)))[fade].mean() / np.abs(ndi.laplace(sea)).mean()

    # the fit spread into the water past the fade (FIT_REACH) bends the step little even over the narrow fade
    # (1.16x, widened 1.07x)
    assert fade_roughness(narrow) < 1.25 and fade_roughness(wide) < 1.25
    # fitted on the fade alone, the step from crest skirt to trough bent over a few cells is a ridge (1.47x);
    # widened, 1.29x
    monkeypatch.setattr(deform, "FIT_REACH", 0)
    assert fade_roughness(narrow) > 1.4
    assert fade_roughness(wide) < 1.35


def _breaking_crest_sea(*, broken_rows=24, frames=8, rows=80, cols=100):
    """One straight crest at column 40 whose first ``broken_rows`` rows break off as a wave of their own (id 2)
    in frame 5, and another crest (id 3) that rises at column 80 in the same frame."""
    heights, _ = _flickering_tip_sea(frames=frames, rows=rows, cols=cols)
    c = np.arange(cols)[None, :]
    heights[5:] += (np.exp(-(((c - 80.0) / 4.0) ** 2)) * np.ones((rows, 1))).astype(np.float32)
    labels = np.zeros(heights.shape, np.int32)
    labels[:, :, 36:45] = 1
    labels[5:, :broken_rows, 36:45] = 2
    labels[5:, :, 76:85] = 3
    lines = {w: np.full((frames, rows), np.nan) for w in (1, 2, 3)}
    lines[1][:] = 40.0
    lines[1][5:, :broken_rows] = np.nan
    lines[2][5:, :broken_rows] = 40.0
    lines[3][5:] = 80.0
    return heights, skeleton.SkeletonResult(labels=labels, skeletons=lines, primary=1, spacing=40.0)


def test_a_part_broken_off_the_crest_is_found_and_a_crest_rising_beside_it_is_not():
    _, sk = _breaking_crest_sea()
    assert pipeline.broken_off(sk, 1) == {2: 5}
    # a "part" bigger than what is left of the crest is not a fragment of it: the tracker may have kept the id
    # on the fragment, and the bend would drag the bigger crest for the rest of the shot
    _, sk = _breaking_crest_sea(broken_rows=60)
    assert pipeline.broken_off(sk, 1) == {}


def test_a_part_broken_off_the_crest_goes_on_moving_with_it():
    heights, sk = _breaking_crest_sea()
    target = np.full(heights.shape[1], 52.0)
    res = pipeline.synthesize(heights, pipeline.SwellParams(deform_frames=2), target=target, skeleton_result=sk)
    peak = res.heights[:, :24, 30:60].argmax(axis=2) + 30  # the broken-off rows' crest column, frame by frame
    # before: left where the sea had it, the part sprang back to column 40 in frame 5
    assert np.all(np.abs(peak[3:] - 52) <= 1), peak[3:]
    step = np.abs(np.diff(res.heights[3:], axis=0))[:, :, :70].max()  # (the rising crest at column 80 aside)
    assert step <= 0.2, step
    assert np.all(res.out_labels[5:, :24][:, :, 48:57] == 1)  # and it is the moved wave's, where it is now
    assert not (res.out_labels[5:] == 2).any()  # not still the part's where it was
    assert np.isnan(res.out_skeletons[2][5:]).all() and np.isfinite(sk.skeletons[2][5:]).any()  # (input kept)


def _hooked_crest_sea(drift, *, frames=12, rows=80, cols=120, born=5, jump_at=None):
    """One straight crest at column 40 whose first 24 rows break off in frame ``born`` as a wave of their own
    (id 2) that then runs off at ``drift`` columns a frame while the rest stays: a crest that touched another.
    ``jump_at``: the part's line is 36 columns on from that frame (its id gone on with another crest)."""
    rng = np.random.default_rng(11)
    c = np.arange(cols)[None, :]
    part_col = 40.0 + drift * np.maximum(np.arange(frames) - born, 0)
    if jump_at is not None:
        part_col[jump_at:] += 36.0
    heights = np.empty((frames, rows, cols), np.float32)
    labels = np.zeros(heights.shape, np.int32)
    lines = {w: np.full((frames, rows), np.nan) for w in (1, 2)}
    for t in range(frames):
        col = np.where(np.arange(rows) < 24, part_col[t], 40.0)[:, None]
        heights[t] = np.exp(-(((c - col) / 4.0) ** 2)) + 0.02 * ndi.gaussian_filter(rng.normal(size=(rows, cols)), 1.5)
        labels[t][np.abs(c - col) <= 4] = 1
        lines[1][t] = col[:, 0]
        if t >= born:
            labels[t, :24][labels[t, :24] == 1] = 2
            lines[2][t, :24] = part_col[t]
            lines[1][t, :24] = np.nan
    return heights, skeleton.SkeletonResult(labels=labels, skeletons=lines, primary=1, spacing=40.0)


def test_a_part_that_runs_off_its_own_way_is_not_a_piece_of_the_crest():
    # a part that keeps with the crest, give or take a bend (half a cell a frame), is one of its pieces
    assert pipeline.broken_off(_hooked_crest_sea(0.5)[1], 1) == {2: 5}
    # one that runs off at 2.5 cells a frame is another crest that touched it
    assert pipeline.broken_off(_hooked_crest_sea(2.5)[1], 1) == {}
    # a jump of its line is its id gone on with another crest, not its travel; and two frames do not tell
    assert pipeline.broken_off(_hooked_crest_sea(0.5, jump_at=8)[1], 1) == {2: 5}
    assert pipeline.broken_off(_hooked_crest_sea(2.5, frames=8)[1], 1) == {2: 5}


def test_a_crest_that_touched_the_moved_one_and_runs_off_is_left_to_the_sea():
    heights, sk = _hooked_crest_sea(2.5)
    res = pipeline.synthesize(heights, pipeline.SwellParams(deform_frames=2), target=np.full(heights.shape[1], 52.0),
                              skeleton_result=sk)
    peak = res.heights[:, :, 20:90].argmax(axis=2) + 20  # each row's crest column, frame by frame
    where_the_sea_has_it = (40.0 + 2.5 * (np.arange(heights.shape[0]) - 5))[7:, None]
    # before, it was dragged onto the curve (column 52) for the rest of the shot
    assert np.all(np.abs(peak[7:, :16] - where_the_sea_has_it) <= 1), peak[7:, :16]
    # and the moved crest's rows next to it are on the curve: holding both, the offsets' shear limit pulled them
    # up to 7 cells off it as the two drew apart
    assert np.all(np.abs(peak[7:, 24:] - 52) <= 1), peak[7:, 24:]


def test_in_follow_mode_a_part_that_outlives_its_crest_goes_on_travelling():
    frames, rows, cols = 10, 80, 100
    rng = np.random.default_rng(4)
    c = np.arange(cols)[None, :]
    heights = np.stack([np.exp(-(((c - 30.0 - 3 * t) / 4.0) ** 2)) * np.ones((rows, 1))
                        + 0.02 * ndi.gaussian_filter(rng.normal(size=(rows, cols)), 1.5)
                        for t in range(frames)]).astype(np.float32)
    labels = np.zeros(heights.shape, np.int32)
    lines = {w: np.full((frames, rows), np.nan) for w in (1, 2)}
    for t in range(frames):
        col = 30 + 3 * t
        labels[t, :, col - 4 : col + 5] = 1
        lines[1][t] = col
        if t >= 5:  # the first 24 rows break off, and from frame 8 they are all that is left
            labels[t, :24, col - 4 : col + 5] = 2
            lines[2][t, :24] = col
            lines[1][t, :24] = np.nan
        if t >= 8:
            labels[t][labels[t] == 1] = 0
            lines[1][t] = np.nan
    sk = skeleton.SkeletonResult(labels=labels, skeletons=lines, primary=1, spacing=40.0)
    params = pipeline.SwellParams(deform_frames=2, mode="follow")
    res = pipeline.synthesize(heights, params, target=np.full(rows, 45.0), skeleton_result=sk)
    peak = res.heights[:, :24].mean(axis=1).argmax(axis=1)  # the part's crest column, frame by frame
    # the curve's shape, carried on as the crest travels (3 cells a frame); before, once only the part was left
    # its travel read as 0 and it jumped back to the curve (21 cells)
    want = 45 + 3 * np.arange(frames)
    assert np.all(np.abs(peak[2:] - want[2:]) <= 1), peak


def test_a_crowded_seas_bend_uses_the_fade_its_shift_needs():
    sea = np.stack([_swell(rows=60)] * 3)
    lam = 72.0
    crests = np.cos(2 * np.pi * (np.arange(sea.shape[2]) - sea.shape[2] // 2) / lam) > 0.3
    labels = np.zeros(sea.shape, np.int32)
    ids, _ = ndi.label(crests)
    labels[:] = ids[None, None, :]
    moved = int(ids[sea.shape[2] // 2])
    line = np.full((3, sea.shape[1]), float(sea.shape[2] // 2))
    lines = {moved: line}
    sk = skeleton.SkeletonResult(labels=labels, skeletons=lines, primary=moved, spacing=lam)
    params = pipeline.SwellParams(deform_frames=1)
    plan = pipeline._plan_bend(sea, sk, moved, line[0] + 24.0, params)
    assert plan.crowded
    p = pipeline.prepare_bend(sea[1], labels[1], 1, plan)
    narrow = deform.move_wave(sea[1], p.region, p.offsets, soft=plan.soft)

    def fade_cells(mv):
        return int(((mv.alpha > 0) & (mv.alpha < 1)).sum())

    assert fade_cells(p.move) > 1.15 * fade_cells(narrow)


def _dying_crest_sea(frames=12, rows=80, cols=100, dies=7):
    """One straight crest at column 40, fading, whose mask and line end in frame ``dies`` while it still stands
    half its height (as the displaced TMA 144²'s crest does, 5 frames after the bend)."""
    rng = np.random.default_rng(11)
    c = np.arange(cols)[None, :]
    amp = np.linspace(1.0, 0.2, frames)
    heights = np.stack([a * np.exp(-(((c - 40.0) / 4.0) ** 2)) * np.ones((rows, 1))
                        + 0.02 * ndi.gaussian_filter(rng.normal(size=(rows, cols)), 1.5) for a in amp]).astype(
        np.float32)
    labels = np.zeros(heights.shape, np.int32)
    labels[:dies, :, 36:45] = 1
    lines = {1: np.full((frames, rows), 40.0)}
    lines[1][dies:] = np.nan
    return heights, skeleton.SkeletonResult(labels=labels, skeletons=lines, primary=1, spacing=40.0)


def test_a_bent_crest_that_dies_is_let_go_over_frames_not_at_once():
    heights, sk = _dying_crest_sea()
    res = pipeline.synthesize(heights, pipeline.SwellParams(deform_frames=2), target=np.full(80, 52.0),
                              skeleton_result=sk)
    change = np.abs(res.heights - heights).max(axis=(1, 2))
    # the change fades over the frames after the last the crest is in (6), and is gone 4 frames on
    assert np.all(np.diff(change[5:11]) < 0) and np.all(change[10:] == 0), change
    # before: the moved crest (half the held one's height) went back to where the sea has it in one frame, a
    # step of 0.7 of the change the frame before
    steps = np.abs(np.diff(res.heights - heights, axis=0)).max(axis=(1, 2))
    assert steps[5:].max() <= 0.35 * change[5], (steps, change)
    # and decayed away over frames 0-3, the crest let go of does not come back on the curve (it did, to 0.31,
    # while the frames letting go of it had no wave for the decay to flatten)
    flat = pipeline.synthesize(heights, pipeline.SwellParams(deform_frames=2, decay=decay.DecayParams(
        ratio=0.0, start=0, end=3)), target=np.full(80, 52.0), skeleton_result=sk)
    assert np.asarray(flat.heights)[3:, :, 46:59].max() <= 0.06


def test_a_few_cells_of_a_neighbour_inside_the_moved_wave_leave_no_speck_in_the_fill():
    rows, frames = 60, 3
    heights, labels, lines = _straight_crest_sea(frames, rows, 100, 5)
    labels[:, 30:32, 38:40] = 2  # a neighbour's 4 cells where the two masks met in a ragged seam
    lines[2] = np.full((frames, rows), np.nan)
    lines[2][:, 30:32] = 38.5
    sk = skeleton.SkeletonResult(labels=labels, skeletons=lines, primary=1, spacing=40.0)
    res = pipeline.synthesize(heights, pipeline.SwellParams(deform_frames=1), target=np.full(rows, 52.0),
                              skeleton_result=sk)
    out = res.heights[2]
    # before: the 4 cells kept the crest's old height, a speck 0.44 off the filled hole round them
    assert np.abs(out[30:32, 38:40] - np.median(out[25:37, 36:42])).max() <= 0.15, out[28:34, 36:42]
    assert pipeline.enclaves(labels[0] == 1).sum() == 4 and not pipeline.enclaves(labels[0] >= 0).any()


def test_a_dead_crest_let_go_of_in_follow_mode_moves_on_as_it_travelled():
    rng = np.random.default_rng(11)
    frames, rows, cols, dies = 12, 80, 100, 7
    c = np.arange(cols)[None, :]
    amp = np.linspace(1.0, 0.2, frames)
    heights = np.stack([a * np.exp(-(((c - 30.0 - t) / 4.0) ** 2)) * np.ones((rows, 1))  # a column a frame
                        + 0.02 * ndi.gaussian_filter(rng.normal(size=(rows, cols)), 1.5)
                        for t, a in enumerate(amp)]).astype(np.float32)
    labels = np.zeros(heights.shape, np.int32)
    lines = {1: np.full((frames, rows), np.nan)}
    for t in range(dies):
        labels[t, :, 26 + t : 35 + t] = 1
        lines[1][t] = 30.0 + t
    sk = skeleton.SkeletonResult(labels=labels, skeletons=lines, primary=1, spacing=40.0)
    foam = (0.2 + 0.7 * np.exp(-(((c[None] - 30.0 - np.arange(frames)[:, None, None]) / 2.0) ** 2))
            * np.ones(heights.shape)).astype(np.float32)
    res = pipeline.synthesize(heights, pipeline.SwellParams(deform_frames=2, mode="follow"), frames=foam,
                              target=np.full(rows, 40.0), skeleton_result=sk)
    assert res.let_go == (7, 8, 9)
    peak = [int(np.argmax((res.heights[t] - heights[t]).mean(axis=0))) for t in range(6, 10)]
    assert np.all(np.diff(peak) == 1), peak  # the bent crest goes on a column a frame as it fades
    # and so does the foam it carried, shifted linearly (as the move carries it: no ring round its edge)
    lit = res.video.astype(np.float32) - np.rint(foam * 255)
    moved = [int(np.argmax(lit[t].mean(axis=0))) for t in range(6, 10)]
    assert np.all(np.diff(moved) == 1) and np.all(np.diff(lit[6:10].max(axis=(1, 2))) < 0), (moved, lit.max((1, 2)))


def test_a_dead_crest_let_go_of_fades_from_the_video_as_from_the_heights():
    heights, sk = _dying_crest_sea()
    c = np.arange(heights.shape[2])[None, None, :]
    video = (0.2 + 0.7 * np.exp(-(((c - 40.0) / 2.0) ** 2)) * np.ones(heights.shape)).astype(np.float32)  # foam
    res = pipeline.synthesize(heights, pipeline.SwellParams(deform_frames=2), frames=video,
                              target=np.full(80, 52.0), skeleton_result=sk)
    assert res.let_go == (7, 8, 9)
    change = np.abs(res.video.astype(np.float32) - np.rint(video * 255)).max(axis=(1, 2))
    # the foam moved onto the curve goes as the crest's height does, a quarter a frame, and is gone 4 frames on
    # (before: the input's video from the first frame letting go, a step of the whole change)
    assert np.all(np.diff(change[6:11]) < 0) and np.all(change[10:] == 0), change
    steps = np.abs(np.diff(res.video.astype(np.float32), axis=0)[6:]).max(axis=(1, 2))
    assert steps.max() <= 0.35 * change[6], (steps, change)


def _swell_with_a_cliff(rows=60, cols=90):
    """A swell of 30-cell waves and, in its first 20 columns, the same swell's crest moved to column 10 with its
    back (columns 0-3) at the fill's level: the cliff a crest pulled in from the grid's side leaves."""
    rng = np.random.default_rng(3)
    c = np.arange(cols)[None, :]
    texture = ndi.gaussian_filter(rng.normal(size=(rows, cols)), 1.5) * 0.02
    height = (0.5 * np.cos(2 * np.pi * c / 30.0) + texture).astype(np.float32)
    out = height.copy()
    moved = 0.5 * np.cos(2 * np.pi * (c[:, :20] - 10) / 30.0) + texture[:, :20]  # meets the sea at column 20
    out[:, :20] = np.where(c[:, :20] < 4, np.float32(-0.3), moved)
    return height, out


def _spike(height, out):
    changed = out != height
    return np.percentile(creases.curvature(out)[changed], 99.9) / creases.sharpest(height)


def test_a_cliff_the_bend_leaves_is_relaxed_away_and_the_crest_and_the_water_it_did_not_change_are_kept():
    height, out = _swell_with_a_cliff()
    assert _spike(height, out) > 3.0  # the cliff
    result = creases.smoothed(height, out)
    assert _spike(height, result) <= 1.51  # (the limit, 1.5x)
    changed = out != height
    assert np.array_equal(result[~changed], height[~changed])
    # the crest is still its row's top, as high, and the water away from the cliff is as it was
    assert np.mean(result[:, :20].argmax(axis=1) == 10) >= 0.9
    assert np.abs(result[:, 10] - out[:, 10]).max() < 0.01
    assert np.abs(result[:, 14:] - out[:, 14:]).max() < 1e-3


def test_a_change_without_a_crease_is_left_exactly_as_it_is():
    height, _ = _swell_with_a_cliff()
    bump = np.exp(-((np.arange(90)[None, :] - 45.0) / 10.0) ** 2).astype(np.float32)
    out = height + 0.1 * bump
    assert np.array_equal(creases.smoothed(height, out), out)
    with pytest.raises(ValueError, match="limit must be > 0, got 0"):
        creases.smoothed(height, out, limit=0)


def test_a_cusp_the_sea_had_or_the_moved_water_shows_in_full_stays_sharp():
    height, _ = _swell_with_a_cliff()
    q = creases.sharpest(height)
    cusp = np.zeros(height.shape, np.float32)
    cusp[20:40, 45] = 1.5 * q  # a fold 3x as sharp as the sea's 99.9th percentile (its second differences: -3q)
    sea = height + cusp  # the input's own fold...
    barely = sea + 1e-4 * np.exp(-((np.arange(90)[None, :] - 45.0) / 8.0) ** 2).astype(np.float32)
    assert np.array_equal(creases.smoothed(sea, barely), barely)  # ...under a change too small to crease it
    # a fold the moved wave brings in full: kept where the frame shows that water's own bend, relaxed elsewhere
    moved = height + cusp
    allowed = np.where(cusp > 0, 4.0 * q, 0.0)
    assert np.array_equal(creases.smoothed(height, moved, own=lambda bends: allowed), moved)
    relaxed = creases.smoothed(height, moved)
    assert _spike(height, relaxed) <= 1.51 and not np.array_equal(relaxed, moved)


def test_a_change_along_the_grids_side_is_relaxed_along_the_side():
    height, _ = _swell_with_a_cliff()
    out = height.copy()
    out[0, 10:60] += np.where(np.arange(50) % 2 == 0, 0.3, -0.3).astype(np.float32)  # the first row only, jagged
    result = creases.smoothed(height, out)
    along = np.abs(np.diff(result[0].astype(np.float64), 2))[9:59]  # (at the changed columns, 10-59)
    assert np.abs(np.diff(out[0].astype(np.float64), 2))[9:59].min() > 20 * creases.sharpest(height)  # before
    assert along.max() <= 1.51 * creases.sharpest(height) and np.array_equal(result[1:], height[1:])


def test_a_move_knows_where_its_water_comes_from_past_the_grids_side():
    rows, cols = 20, 40
    height = np.tile(np.cos(np.arange(cols) / 3.0), (rows, 1)).astype(np.float32)
    region = np.zeros((rows, cols), bool)
    region[5:15, :12] = True  # a wave at the grid's left side
    offsets = np.zeros(rows)
    offsets[5:15] = -6.0  # moved 6 cells right: its first 6 columns come from past the side
    inside = deform.move_wave(height, region, offsets, soft=2.0).from_the_grid()
    assert inside[:5].all() and inside[15:].all()  # rows that do not move
    assert not inside[5:15, :8].any()  # samples 6 cells past the side, and the 2 cells a cubic reaches past it
    assert inside[5:15, 8:20].all()


def test_the_curvature_is_the_laplacian_inside_and_taken_one_cell_in_on_the_grids_side():
    rng = np.random.default_rng(11)
    a = rng.normal(size=(9, 12))
    bends = creases.curvature(a)
    assert np.allclose(bends[1:-1, 1:-1], np.abs(ndi.laplace(a))[1:-1, 1:-1])
    # the first row: its second difference along the row, and across the side the second row's
    assert np.allclose(bends[0, 1:-1], np.abs(a[0, :-2] - 2 * a[0, 1:-1] + a[0, 2:] + a[0, 1:-1] - 2 * a[1, 1:-1]
                                              + a[2, 1:-1]))
    assert np.isclose(bends[0, 0], abs(a[0, 0] - 2 * a[0, 1] + a[0, 2] + a[0, 0] - 2 * a[1, 0] + a[2, 0]))
    assert creases.curvature(a.astype(np.float32)).dtype == np.float32 and bends.dtype == np.float64

"""After the bend, each frame's change to the sea is eased into its neighbours' (pipeline.eased)."""

from dataclasses import replace

import numpy as np

from swell_addon import pipeline


def _frame(height, out, covered):
    f = pipeline.BentFrame(out.astype(np.float32), covered >= 1, covered > 0, np.full(height.shape[0], np.nan),
                           True, {})
    rows, cols = height.shape
    return f, pipeline._Layers(height.astype(np.float32), (0, rows, 0, cols), (out - height).astype(np.float32),
                               covered.astype(np.float32))


def _swell(t, rows=20, cols=60, speed=2.5):
    c = np.arange(cols)[None, :] - speed * t
    return np.repeat(0.3 * np.cos(2 * np.pi * c / 17.0), rows, axis=0)


def test_a_strip_that_joins_the_moved_wave_for_one_frame_comes_in_at_a_third_of_its_height():
    # the moved wave, held on the curve, and moved water that a mask holds in one frame only: (1, 1, 1) / 3 of a
    # one-frame jump is a third of it, so the output's change from frame to frame is a third there
    rows, cols = 20, 60
    crest = np.zeros((rows, cols))
    crest[:, 28:33] = 1.0
    strip = np.zeros((rows, cols))
    strip[:, 36:48] = 0.5
    sea = np.zeros((rows, cols))
    covered = (crest > 0).astype(float)
    frames = [_frame(sea, crest, covered), _frame(sea, crest + strip, covered + (strip > 0)),
              _frame(sea, crest, covered)]
    f, here = frames[1]
    out = pipeline.eased(f, here, (frames[0][1], 0.0), (frames[2][1], 0.0)).heights
    assert np.allclose(out[:, 40:44], 0.5 / 3, atol=0.01)
    assert np.allclose(out[:, 28:33], 1.0, atol=1e-3)  # the wave held in all three frames is as it was
    # a frame whose neighbour has no bent wave takes its own change in its place
    alone = pipeline.eased(f, here, None, (frames[2][1], 0.0)).heights
    assert np.allclose(alone[:, 40:44], 0.5 * 2 / 3, atol=0.01)
    # a neighbour in the shot with no bent wave (the wave has died there) changes nothing: the wave fades out
    dying = pipeline.eased(f, here, (frames[0][1], 0.0), (pipeline._unchanged(here), 0.0)).heights
    # (the crest is 5 cells wide, so a little of its loss is the frame's own finer detail, kept)
    assert np.all((dying[:, 30] > 0.66) & (dying[:, 30] < 0.72))
    # and the dry beach is never changed, whatever the neighbours did there
    dry = np.zeros((rows, cols), bool)
    dry[:, 40:] = True  # (the strip's right half)
    beached = pipeline.eased(f, replace(here, dry=dry), (frames[0][1], 0.0), (frames[2][1], 0.0)).heights
    assert np.all(beached[:, 40:] == here.height[:, 40:])


def test_the_held_wave_over_a_travelling_sea_comes_out_as_it_was():
    # the moved crest is held on the curve while the sea under it travels 2.5 cells a frame: averaging the
    # frames' changes as they were would leave the sea's second difference in time as a copy of its crests
    rows, cols = 20, 60
    crest = np.zeros((rows, cols))
    crest[:, 24:37] = np.exp(-(((np.arange(24, 37) - 30.0) / 2.0) ** 2))
    covered = np.clip(np.abs(np.arange(cols) - 30.0) < 8, 0, 1)[None, :].repeat(rows, 0).astype(float)
    covered[:, 20:22] = 0.5
    covered[:, 38:40] = 0.5
    frames = []
    for t in range(3):
        sea = _swell(t)
        frames.append(_frame(sea, sea * (1 - covered) + covered * crest, covered))
    f, here = frames[1]
    out = pipeline.eased(f, here, (frames[0][1], 0.0), (frames[2][1], 0.0)).heights
    assert np.abs(out - f.heights).max() < 1e-5
    # as they were, the copy is there
    naive = here.height + (here.change + frames[0][1].change + frames[2][1].change) / 3
    assert np.abs(naive - f.heights).max() > 0.05


def test_in_follow_mode_a_travelling_crest_is_moved_on_before_it_is_averaged():
    rows, cols = 20, 60
    sea = np.zeros((rows, cols))
    frames = []
    for t in range(3):
        crest = np.repeat(np.exp(-(((np.arange(cols) - 25.0 - 2.0 * t) / 1.5) ** 2))[None, :], rows, axis=0)
        frames.append(_frame(sea, crest, (crest > 0.01).astype(float)))
    f, here = frames[1]
    # the crest travels 2 columns a frame: frame 0's is moved on by +2, frame 2's by -2
    out = pipeline.eased(f, here, (frames[0][1], 2.0), (frames[2][1], -2.0)).heights
    assert np.abs(out - f.heights).max() < 0.02
    smeared = pipeline.eased(f, here, (frames[0][1], 0.0), (frames[2][1], 0.0)).heights
    assert out.max() > smeared.max() + 0.1  # averaged in place, the crest is a third lower


def test_a_change_at_the_grids_side_is_not_faded_by_the_travel_that_brings_in_nothing():
    # in follow mode the neighbours are moved on by the crest's travel; past the grid's side there is nothing to
    # bring in, and the frame's own change stands in there (filled with 0, a quarter of it was lost)
    rows, cols = 20, 60
    sea = np.zeros((rows, cols))
    out = np.zeros((rows, cols))
    out[:, 40:] = 1.0  # moved water up to the grid's right side, the same in all three frames
    frames = [_frame(sea, out, (out > 0).astype(float)) for _ in range(3)]
    f, here = frames[1]
    eased = pipeline.eased(f, here, (frames[0][1], 3.0), (frames[2][1], -3.0)).heights
    assert np.allclose(eased[:, 50:], 1.0, atol=1e-3)  # (the left edge, at 40, is smeared by the made-up travel)


def test_the_crest_travel_between_frames_is_measured_from_the_neighbour_to_this_frame():
    shapes = np.array([[10.0, 11.0], [12.5, 13.5], [np.nan, 16.0]])
    assert pipeline._travel(shapes, 0, 1) == 2.5  # frame 0's crest moves on 2.5 columns to reach frame 1's
    assert pipeline._travel(shapes, 2, 1) == -2.5
    assert pipeline._travel(np.full((2, 3), np.nan), 0, 1) == 0.0


def test_in_a_follow_mode_run_the_eased_frames_keep_the_travelling_crest_and_the_bend_is_left_alone(monkeypatch):
    import swell_addon as core
    from swell_addon import skeleton, target

    sample = core.make_sample(frames=16, seed=0)
    h = sample.seq.heights
    sk = skeleton.extract(h)
    column = float(np.nanmean(sk.primary_skeleton[0])) + 20
    curve = target.columns_from_strokes(target.formula_strokes("ARC", h.shape[1:], column=column, amplitude=12,
                                                               row_start=25, row_end=262), h.shape[1:])
    params = pipeline.SwellParams(deform_frames=6, mode="follow")
    eased = pipeline.synthesize(h, params, target=curve, skeleton_result=sk)
    monkeypatch.setattr(pipeline, "EASE", 0.0)
    plain = pipeline.synthesize(h, params, target=curve, skeleton_result=sk)
    for t in range(7):  # the bend, its last frame included, is as it was
        assert np.array_equal(eased.deformed[t], plain.deformed[t])
    # after it the crest travels about a cell a frame; the neighbours moved on by that travel keep its height
    # (moved the wrong way, 4% lower)
    for t in range(7, 16):
        line = plain.out_skeletons[plain.moved][t]
        rows = np.flatnonzero(np.isfinite(line))
        cols = np.rint(line[rows]).astype(int)
        assert not np.array_equal(eased.deformed[t], plain.deformed[t])
        assert eased.deformed[t][rows, cols].mean() >= 0.99 * plain.deformed[t][rows, cols].mean()

"""Foam on the crests with a trail behind them, and the heights' velocity."""

import numpy as np
import pytest

from swell_addon import foam_and_velocity, make_sample
from swell_addon.errors import SwellInputError


def _moving_crest(frames=12, rows=20, cols=120, speed=4.0):
    c = np.arange(cols)[None, None, :]
    t = np.arange(frames)[:, None, None]
    crest = 30.0 + speed * t
    h = 0.2 * np.cos(2 * np.pi * c / 40.0) * 0.05 + np.exp(-((c - crest) / 4.0) ** 2)
    return np.broadcast_to(h, (frames, rows, cols)).astype(np.float32), crest[:, 0, 0]


def test_foam_is_on_the_crest_and_not_in_calm_water():
    s = make_sample(rows=96, cols=128, frames=6, seed=0)
    heights = s.seq.heights
    out = list(foam_and_velocity(heights, fps=24.0))
    foam = out[0][0]
    assert foam.dtype == np.float32 and 0.0 <= foam.min() and foam.max() <= 1.0
    rows = np.flatnonzero(np.isfinite(s.crest[0]))
    on_crest = foam[rows, np.rint(s.crest[0][rows]).astype(int)]
    far = np.abs(np.arange(heights.shape[2])[None, :] - s.crest[0][rows, None]) > 30  # far from the swell's crest
    assert on_crest.mean() > 0.5, on_crest.mean()
    assert foam[rows][far].mean() < 0.05


def test_the_foam_trails_behind_the_crest_and_fades():
    heights, crest = _moving_crest()
    foam = np.stack([f for f, _ in foam_and_velocity(heights, fps=24.0, trail=0.9)])
    behind = int(round(crest[0]))  # where the crest was in frame 0
    assert foam[0, 10, behind] > 0.9
    left = foam[:, 10, behind]
    assert np.all(np.diff(left[3:]) < 0) and left[-1] > 0.2  # fading, not gone: a trail
    np.testing.assert_allclose(left[6] / left[5], 0.9, rtol=1e-5)
    ahead = int(round(crest[-1])) + 15
    assert foam[:, 10, ahead].max() < 0.05  # nothing ahead of the crest


def test_a_shot_that_opens_on_calm_water_does_not_foam_on_its_ripples():
    heights, _ = _moving_crest(frames=10)
    heights = heights.copy()
    calm = 0.01 * np.cos(2 * np.pi * np.arange(heights.shape[2]) / 40.0)
    heights[:4] = calm  # ripples only: the swell arrives at frame 4
    foam = np.stack([f for f, _ in foam_and_velocity(heights, fps=24.0)])
    assert foam[:4].max() < 0.05  # ripples are no crest
    assert foam[9].max() > 0.9  # the swell's crest foams


def test_velocity_is_the_heights_change_per_second():
    heights, _ = _moving_crest()
    vel = [v for _, v in foam_and_velocity(heights, fps=24.0)]
    np.testing.assert_allclose(vel[5], (heights[6] - heights[4]) * 12.0, atol=1e-5)
    np.testing.assert_allclose(vel[0], (heights[1] - heights[0]) * 24.0, atol=1e-5)
    np.testing.assert_allclose(vel[-1], (heights[-1] - heights[-2]) * 24.0, atol=1e-5)


@pytest.mark.parametrize("kw", [{"fps": 0.0}, {"fps": 24.0, "trail": 1.0}])
def test_bad_settings_are_refused_with_the_value(kw):
    heights, _ = _moving_crest(frames=2)
    with pytest.raises(SwellInputError, match=str(list(kw.values())[-1])):
        list(foam_and_velocity(heights, **kw))


def test_with_a_video_the_foam_is_where_the_water_is_white():
    heights, crest = _moving_crest()
    video = np.full(heights.shape, 0.3, np.float32)
    rng = np.random.default_rng(0)
    video += rng.normal(0, 0.02, video.shape).astype(np.float32)
    patch = (slice(4, 9), slice(70, 76))  # foam where no crest stands: the video decides
    video[(slice(None),) + patch] = 0.95
    foam = np.stack([f for f, _ in foam_and_velocity(heights, fps=24.0, video=video)])
    assert foam[(slice(None),) + patch].min() > 0.9
    calm = np.ones(heights.shape[1:], bool)
    calm[patch] = False
    assert foam[:, calm].mean() < 0.02  # the crest itself, grey in this video, is not foam
    as_bytes = np.stack([f for f, _ in foam_and_velocity(heights, fps=24.0,
                                                         video=np.rint(video * 255).astype(np.uint8))])
    np.testing.assert_allclose(as_bytes, foam, atol=0.05)  # 0-255 frames read as 0-1


def test_the_video_moves_with_the_bent_wave_so_its_foam_lands_on_the_curve():
    from swell_addon import pipeline, target
    from swell_addon.skeleton import extract

    s = make_sample(rows=96, cols=128, frames=12, seed=1)
    video = s.video.astype(np.float32) / 255.0
    sk = extract(s.seq.heights, video=video)
    crest = sk.primary_skeleton[0]
    shape = s.seq.heights.shape[1:]
    strokes = target.formula_strokes("LINE", shape, column=float(np.nanmean(crest)) + 12, amplitude=0,
                                     row_start=4, row_end=shape[0] - 5)
    res = pipeline.synthesize(s.seq, pipeline.SwellParams(deform_frames=5), frames=video,
                              target=target.columns_from_strokes(strokes, shape), skeleton_result=sk)
    assert res.video.dtype == np.uint8 and res.video.shape == s.seq.heights.shape
    t = 8
    line = res.out_skeletons[res.moved][t]
    rows = np.flatnonzero(np.isfinite(line))
    brightest = np.argmax(res.video[t][rows].astype(np.float32), axis=1)
    assert np.median(np.abs(brightest - line[rows])) <= 3  # the white water went with the crest
    before = np.argmax(video[t][rows], axis=1)
    assert np.median(np.abs(before - line[rows])) > 6  # (it was elsewhere in the input)


def test_a_video_with_no_white_water_gives_no_foam():
    # a lit sea with no foam: brightness follows the slopes (Lambertian), 0.15 either side of its level
    heights, _ = _moving_crest()
    slope = np.gradient(heights, axis=2)
    video = (0.45 + 0.15 * slope / np.abs(slope).max()).astype(np.float32)
    foam = np.stack([f for f, _ in foam_and_velocity(heights, fps=24.0, video=video)])
    assert foam.max() < 0.05, foam.max()

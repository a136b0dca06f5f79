import numpy as np
import pytest

from swell_addon import skeleton as sk


def test_sample_is_seeded_and_shaped(small_sample):
    from swell_addon.samples import make_sample

    again = make_sample(rows=96, cols=128, frames=12, seed=1)
    np.testing.assert_array_equal(again.seq.heights, small_sample.seq.heights)
    assert small_sample.video.dtype == np.uint8 and small_sample.video.shape == (12, 96, 128)
    assert small_sample.crest.shape == (12, 96)


def test_primary_crest_travels_along_x(sample):
    c = np.nanmean(sample.crest, axis=1)
    assert np.all(np.diff(c) > 0)


@pytest.mark.parametrize("source", ["heights", "video"])
def test_skeleton_matches_truth_within_one_cell(sample, source):
    video = sample.video.astype(np.float32) / 255 if source == "video" else None
    res = sk.extract(sample.seq.heights, video=video)
    truth = sample.crest
    rows = ~np.isnan(truth)
    err = np.abs(res.primary_skeleton - truth)[rows]
    assert np.mean(err <= 1.0) >= 0.9  # NaN (missed rows) count as failures


def test_flat_water_gives_an_empty_mask():
    res = sk.extract(np.zeros((3, 40, 40), np.float32))
    assert not res.masks.any() and res.primary == 0 and np.isnan(res.primary_skeleton).all()


def _ridge(rows, cols, centre, width=3.0, amp=1.0):
    x = np.arange(cols)[None, :]
    return amp * np.exp(-(((x - np.asarray(centre)[:, None]) / width) ** 2))


def test_parallel_waves_keep_separate_labels_through_time():
    rows, cols = 64, 96
    frames = np.stack([_ridge(rows, cols, np.full(rows, 25.0 + t)) + _ridge(rows, cols, np.full(rows, 60.0 + t))
                       for t in range(5)]).astype(np.float32)
    res = sk.extract(frames, params=sk.SkeletonParams(radius=2, downsample=1, min_area=20))
    assert len(res.skeletons) == 2
    for t in range(5):
        ids = set(np.unique(res.labels[t])) - {0}
        assert ids == set(res.skeletons)
    left = min(res.skeletons, key=lambda w: np.nanmean(res.skeletons[w][0]))
    np.testing.assert_allclose(np.nanmedian(res.skeletons[left], axis=1), 25 + np.arange(5), atol=0.6)


def test_crest_touching_the_border_and_leaning():
    rows, cols = 60, 80
    centre = 20 + 0.5 * np.arange(rows)  # leans, runs off the top and bottom edges
    res = sk.extract(_ridge(rows, cols, centre)[None].astype(np.float32),
                     params=sk.SkeletonParams(radius=2, downsample=1, min_area=10))
    line = res.primary_skeleton[0]
    ok = ~np.isnan(line)
    assert ok.mean() > 0.9
    assert np.max(np.abs(line[ok] - centre[ok])) <= 1.0


def test_longest_path_drops_a_side_branch():
    skel = np.zeros((9, 9), bool)
    skel[:, 4] = True
    skel[4, 5:8] = True  # a spur
    path = sk.longest_path(skel)
    assert len(path) == 9 and set(path[:, 1]) == {4}


def test_where_two_crests_cross_in_an_x_the_crest_line_is_the_arm_across_the_rows():
    rows, cols = 100, 220
    r, c = np.arange(rows)[:, None], np.arange(cols)[None, :]
    across = np.abs(c - (100 + 0.3 * r)) <= 2  # a crest across the rows, leaning 0.3 cells a row
    along = (np.abs(c - (115 + 3.0 * (r - 50))) <= 6) & (np.abs(r - 50) <= 30)  # one along them, 3 a row
    line = sk.skeleton_columns(across | along)
    # the longest path runs along the other arm (61 rows, 2/3 of its steps along a row): the crest line was
    # there, and on a confused sea it swapped arms from frame to frame (the bend popped 7.7x)
    assert np.isfinite(line).sum() >= 95
    assert np.nanmax(np.abs(line - (100 + 0.3 * np.arange(rows)))) <= 1.5


def test_track_gives_a_new_id_to_a_new_wave():
    m = np.zeros((2, 20, 20), bool)
    m[:, 2:18, 3:5] = True
    m[1, 2:18, 12:14] = True
    lab = sk.track(m)
    assert set(np.unique(lab[0])) == {0, 1} and set(np.unique(lab[1])) == {0, 1, 2}
    assert lab[1][5, 3] == 1


def test_track_keeps_every_id_apart_past_255_waves():
    # a blob that vanishes every other frame comes back as a new wave each time: 300 waves in 600 frames
    m = np.zeros((600, 3, 3), bool)
    m[::2, 1, 1] = True
    lab = sk.track(m)
    assert lab[::2, 1, 1].tolist() == list(range(1, 301))
    assert lab.dtype == np.uint16 and sk.track(m[:20]).dtype == np.uint8


def test_core_imports_without_blender():
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    code = "import sys, swell_addon, swell_addon.pipeline, swell_addon.cli; assert 'bpy' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], cwd=root, check=True)


def test_video_at_twice_the_grid_resolution_is_resampled(tmp_path, small_sample):
    from PIL import Image

    from swell_addon.video import load_video

    for i, frame in enumerate(small_sample.video):
        Image.fromarray(np.repeat(np.repeat(frame, 2, axis=0), 2, axis=1)).save(tmp_path / f"f_{i:04d}.png")
    video = load_video(tmp_path, small_sample.seq.heights.shape)
    np.testing.assert_allclose(video, small_sample.video / 255.0, atol=1e-6)

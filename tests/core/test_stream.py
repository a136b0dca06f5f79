"""The streaming core: the same frames as the whole-sequence pipeline, from files read one frame at a time."""

import sys
from pathlib import Path

import numpy as np
import pytest

from swell_addon import pipeline, skeleton, target
from swell_addon.frames import DiskFrames, LazyFrames, exr_folder, npy_frames
from swell_addon.heightfield import load_heights, save_exr_sequence

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import corpus_checks as cc  # noqa: E402


def _arc(shape, column, amplitude=6):
    strokes = target.formula_strokes("ARC", shape, column=column, amplitude=amplitude, row_start=4,
                                     row_end=shape[0] - 5)
    return target.columns_from_strokes(strokes, shape)


class _Counted(LazyFrames):
    """An array read through LazyFrames, counting how many frames are held at once by whoever reads it."""

    def __init__(self, a):
        super().__init__(a.shape[0], a.shape[1:], a.dtype, lambda i: a[i].copy())


@pytest.mark.parametrize("decay", [1.0, 0.2])
def test_the_stream_writes_the_whole_pipelines_frames_bit_for_bit(small_sample, decay):
    heights = small_sample.seq.heights
    tgt = _arc(heights.shape[1:], 80.0)
    params = pipeline.SwellParams(deform_frames=5, decay=pipeline.decay_mod.DecayParams(ratio=decay))
    whole = pipeline.synthesize(heights, params, target=tgt)
    out = np.full(heights.shape, np.nan, np.float32)
    written = []

    def write(i, frame):
        out[i] = frame
        written.append(i)

    res = pipeline.synthesize_stream(_Counted(heights), write, params, target=tgt)
    assert written == list(range(heights.shape[0]))  # every frame once, in order
    np.testing.assert_array_equal(out, whole.heights)
    assert (res.moved, res.moved_frames) == (whole.moved, whole.moved_frames) and res.moved > 0


def test_the_stream_reads_a_folder_of_exr_frames_and_an_npy_memory_map(small_sample, tmp_path):
    heights = small_sample.seq.heights
    save_exr_sequence(tmp_path / "in", heights, prefix="frame_")
    np.save(tmp_path / "in.npy", heights)
    tgt = _arc(heights.shape[1:], 80.0)
    params = pipeline.SwellParams(deform_frames=5)
    whole = pipeline.synthesize(load_heights(tmp_path / "in"), params, target=tgt).heights
    for source in (exr_folder(tmp_path / "in"), npy_frames(tmp_path / "in.npy")):
        got = {}
        pipeline.synthesize_stream(source, got.__setitem__, params, target=tgt)
        np.testing.assert_array_equal(np.stack([got[i] for i in range(len(got))]), whole)


def _coastal(frames):
    seq = load_heights(Path(__file__).resolve().parents[1] / "corpus" / "coastal_anuga.npz")
    return seq.heights[:frames], (seq.land if seq.land.ndim == 2 else seq.land[:frames])


def test_the_stream_keeps_a_coastal_runs_dry_land_and_bends_the_same_wave(tmp_path):
    heights, land = _coastal(16)
    tgt = _arc(heights.shape[1:], 100.0, amplitude=3)
    params = pipeline.SwellParams(deform_frames=6)
    whole = pipeline.synthesize(heights, params, target=tgt, land=land)
    got = {}
    res = pipeline.synthesize_stream(_Counted(heights), got.__setitem__, params, target=tgt, land=land)
    np.testing.assert_array_equal(np.stack([got[i] for i in range(16)]), whole.heights)
    assert res.moved == whole.moved


def test_the_stream_follows_a_forked_crest_and_lets_go_of_a_dying_one_as_the_whole_pipeline_does(tmp_path,
                                                                                                 monkeypatch):
    heights, land = _coastal(20)
    # a crest whose line swings to its fork's other branch and back (wave 12, frames 14 and 16) is kept on its
    # own branch alike when the lines are kept per frame on disk
    whole = skeleton.extract(heights, land=land)
    with DiskFrames(heights.shape, np.int32, folder=tmp_path) as labels:
        streamed = skeleton.extract(heights, land=land, labels_out=labels)
        assert sorted(streamed.skeletons) == sorted(whole.skeletons)
        for w, lines in whole.skeletons.items():
            np.testing.assert_array_equal(np.asarray(streamed.skeletons[w]), lines)
    with monkeypatch.context() as m:
        m.setattr(skeleton, "keep_branches", lambda *args, **kwargs: None)
        swung = skeleton.extract(heights, land=land).skeletons[12]
    mended = np.flatnonzero(np.any(np.nan_to_num(np.abs(whole.skeletons[12] - swung)) > 0, axis=1))
    assert mended.tolist() == [14, 16]
    # the curve drawn along a crest that dies two frames after the bend (wave 8, last seen in frame 7): the
    # stream lets go of it over the same frames, bit for bit
    tgt = cc.target_for(whole.skeletons, 8)
    params = pipeline.SwellParams(deform_frames=5)
    res = pipeline.synthesize(heights, params, target=tgt, land=land)
    assert res.moved == 8 and res.let_go == (8, 9, 10)
    got = {}
    stream = pipeline.synthesize_stream(_Counted(heights), got.__setitem__, params, target=tgt, land=land)
    np.testing.assert_array_equal(np.stack([got[i] for i in range(len(heights))]), res.heights)
    assert (stream.moved, stream.moved_frames) == (res.moved, res.moved_frames)


def test_a_bad_frame_in_a_streamed_folder_names_the_file(small_sample, tmp_path):
    heights = small_sample.seq.heights
    save_exr_sequence(tmp_path / "in", heights, prefix="frame_")
    save_exr_sequence(tmp_path / "odd", heights[:1, :50, :60], prefix="frame_", start=7)
    (tmp_path / "odd" / "frame_0007.exr").replace(tmp_path / "in" / "frame_0007.exr")
    with pytest.raises(pipeline.SwellInputError, match="frame_0007.exr: frame 6 is 50x60"):
        pipeline.synthesize_stream(exr_folder(tmp_path / "in"), lambda i, f: None, pipeline.SwellParams())


def test_the_label_store_on_disk_reads_back_what_was_written_and_cleans_up(tmp_path):
    store = DiskFrames((3, 4, 5), np.int32, folder=tmp_path)
    store[1] = np.arange(20).reshape(4, 5)
    np.testing.assert_array_equal(store[1], np.arange(20).reshape(4, 5))
    np.testing.assert_array_equal(store[0], np.zeros((4, 5), np.int32))  # never written: zeros
    assert store[0:2].shape == (2, 4, 5)
    with pytest.raises(ValueError, match="shape"):
        store[2] = np.zeros((5, 4))
    store.close()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("with_video", [False, True])
def test_a_synthesis_keeping_its_sequences_on_files_gives_the_same_result_bit_for_bit(small_sample, tmp_path,
                                                                                      with_video):
    """What Blender's Synthesize does: the deformed heights, the labels and the moved video go to .npy files
    (page cache) instead of memory; the frames, labels and crest lines are those of a run in memory."""
    heights = small_sample.seq.heights
    video = small_sample.video.astype(np.float32) / np.float32(255) if with_video else None
    tgt = _arc(heights.shape[1:], 80.0)
    params = pipeline.SwellParams(deform_frames=5, decay=pipeline.decay_mod.DecayParams(ratio=0.3))
    whole = pipeline.synthesize(heights, params, frames=video, target=tgt)
    made = {}

    def allocate(name, shape, dtype):
        made[name] = np.lib.format.open_memmap(tmp_path / f"{name}.npy", mode="w+", dtype=dtype, shape=shape)
        return made[name]

    filed = pipeline.synthesize(heights, params, frames=video, target=tgt, allocate=allocate)
    assert set(made) == {"labels", "out_labels", "deformed"} | ({"video"} if with_video else set())
    assert filed.deformed is made["deformed"] and filed.out_labels is made["out_labels"]
    np.testing.assert_array_equal(filed.heights, whole.heights)
    np.testing.assert_array_equal(filed.out_labels, whole.out_labels)
    np.testing.assert_array_equal(filed.labels, whole.labels)
    assert filed.moved == whole.moved and filed.moved_frames == whole.moved_frames > 0
    for w, line in whole.out_skeletons.items():
        np.testing.assert_array_equal(np.asarray(filed.out_skeletons[w]), line)
    if with_video:
        np.testing.assert_array_equal(filed.video, whole.video)
    np.testing.assert_array_equal(np.load(tmp_path / "deformed.npy"), whole.deformed)  # on the file, in full


def test_a_coastal_run_with_its_sequences_on_files_gives_the_same_result_bit_for_bit(tmp_path):
    """The same on water another program made (ANUGA's coastal run, a dry beach, many crests)."""
    heights, land = _coastal(16)
    tgt = _arc(heights.shape[1:], 100.0, amplitude=3)
    params = pipeline.SwellParams(deform_frames=6, decay=pipeline.decay_mod.DecayParams(ratio=0.3))
    whole = pipeline.synthesize(heights, params, target=tgt, land=land)

    def allocate(name, shape, dtype):
        return np.lib.format.open_memmap(tmp_path / f"{name}.npy", mode="w+", dtype=dtype, shape=shape)

    filed = pipeline.synthesize(heights, params, target=tgt, land=land, allocate=allocate)
    np.testing.assert_array_equal(filed.heights, whole.heights)
    np.testing.assert_array_equal(filed.out_labels, whole.out_labels)
    assert filed.moved == whole.moved and filed.moved_frames == whole.moved_frames > 0


@pytest.mark.parametrize("bend, start, frames", [(True, 3, None), (False, 0, None), (False, 3, None), (False, 0, 1)])
def test_the_stream_eases_the_decay_as_the_whole_pipeline_and_its_lazy_frames_do(small_sample, bend, start, frames):
    # each frame's decay is eased with the frames either side: the stream writes a frame once the next is done,
    # the lazy frames decay their neighbours too, and frames before the decay's start are no one's neighbour
    heights = small_sample.seq.heights[:frames]
    tgt = _arc(heights.shape[1:], 80.0) if bend else None
    decay = pipeline.decay_mod.DecayParams(ratio=0.2, start=start, end=start + 3)
    params = pipeline.SwellParams(deform_frames=min(5, len(heights)), decay=decay)
    whole = pipeline.synthesize(heights, params, target=tgt)
    lazy = pipeline.synthesize(heights, params, target=tgt, lazy_decay=True).frames
    got = {}
    pipeline.synthesize_stream(_Counted(heights), got.__setitem__, params, target=tgt)
    assert sorted(got) == list(range(len(heights)))
    for i in range(len(heights)):
        np.testing.assert_array_equal(got[i], whole.heights[i])
        np.testing.assert_array_equal(lazy[i], whole.heights[i])
    np.testing.assert_array_equal(whole.heights[:start], whole.deformed[:start])  # not decayed before the start

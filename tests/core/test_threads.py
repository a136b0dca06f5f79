"""Worker threads: the frames made ahead on other threads are the frames made one by one."""

import threading

import numpy as np
import pytest

from swell_addon import pipeline, skeleton, target
from swell_addon.errors import SwellCancelled, SwellInputError
from swell_addon.frames import ReadAhead, worker_pool, worker_threads


def _arc(shape, column, amplitude=6):
    strokes = target.formula_strokes("ARC", shape, column=column, amplitude=amplitude, row_start=4,
                                     row_end=shape[0] - 5)
    return target.columns_from_strokes(strokes, shape)


def test_read_ahead_gives_every_frame_in_order_and_out_of_order():
    made = []

    def get(i):
        made.append(i)
        return np.full((2, 3), i, np.float32)

    with worker_pool() as pool, ReadAhead(7, (2, 3), np.float32, get, pool) as frames:
        got = [float(frames[i][0, 0]) for i in range(7)]
        assert float(frames[2][0, 0]) == 2.0  # back to an earlier frame: made again, on this thread
    assert got == [float(i) for i in range(7)]
    assert sorted(set(made)) == list(range(7))


def test_an_error_on_a_worker_thread_reaches_the_caller_with_its_message():
    def get(i):
        if i == 3:
            raise SwellInputError("frame_0003.exr: frame 3 holds NaN heights")
        return np.zeros((2, 2))

    with worker_pool() as pool, ReadAhead(6, (2, 2), np.float64, get, pool) as frames:
        frames[0], frames[1], frames[2]
        with pytest.raises(SwellInputError, match="frame 3 holds NaN"):
            frames[3]


@pytest.mark.parametrize("decay", [1.0, 0.3])
def test_threaded_and_one_thread_runs_give_the_same_frames_bit_for_bit(small_sample, monkeypatch, decay):
    heights = small_sample.seq.heights
    tgt = _arc(heights.shape[1:], 80.0)
    params = pipeline.SwellParams(deform_frames=5, decay=pipeline.decay_mod.DecayParams(ratio=decay))
    monkeypatch.setenv("SWELL_THREADS", "2")
    threaded = pipeline.synthesize(heights, params, target=tgt)
    monkeypatch.setenv("SWELL_THREADS", "0")
    serial = pipeline.synthesize(heights, params, target=tgt)
    np.testing.assert_array_equal(threaded.heights, serial.heights)
    np.testing.assert_array_equal(threaded.labels, serial.labels)
    assert threaded.moved == serial.moved and threaded.moved_frames == serial.moved_frames > 0


def test_a_cancelled_run_leaves_no_worker_thread_behind(small_sample, monkeypatch):
    monkeypatch.setenv("SWELL_THREADS", "2")
    heights = small_sample.seq.heights
    before = threading.active_count()
    calls = []

    def progress(fraction, message):
        calls.append(message)
        return len(calls) < 5  # cancel while the masks are being made ahead

    with pytest.raises(SwellCancelled):
        skeleton.extract(heights, progress=progress)
    assert threading.active_count() == before
    calls.clear()

    def stop_in_the_bend(fraction, message):
        calls.append(message)
        return not message.startswith("deform + fill 3/")

    with pytest.raises(SwellCancelled):
        pipeline.synthesize(heights, pipeline.SwellParams(deform_frames=5), target=_arc(heights.shape[1:], 80.0),
                            progress=stop_in_the_bend)
    assert threading.active_count() == before


@pytest.mark.parametrize("value", ["two", "-1"])
def test_a_bad_thread_count_is_refused_by_name(monkeypatch, value):
    monkeypatch.setenv("SWELL_THREADS", value)
    with pytest.raises(SwellInputError, match=f"SWELL_THREADS.*'{value}'"):
        worker_threads()


def test_the_one_blas_thread_limit_holds_until_the_last_thread_leaves():
    # two runs side by side (a worker's membrane, another synthesis): the first out must not lift the limit
    # under the other, whose matrix products would then round differently from one run to the next
    from threadpoolctl import threadpool_info

    from swell_addon import structure

    def blas_threads():
        return {lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"}

    before = blas_threads()
    first, second = structure.one_blas_thread(), structure.one_blas_thread()
    first.__enter__()
    second.__enter__()
    assert blas_threads() == {1}
    first.__exit__(None, None, None)
    assert blas_threads() == {1}
    second.__exit__(None, None, None)
    assert blas_threads() == before

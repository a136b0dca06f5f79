"""Synthesize's Blender side: gather the inputs on the main thread, run the core, write the result."""

from typing import NamedTuple

import numpy as np

from ..swell_addon import BYTES_PER_CELL, FRAME_DATA_BYTES_PER_CELL, check_memory, synthesize
from ..swell_addon.pipeline import faint_warning
from . import cache, frame_data, grid, image_frames, storage
from .grid_data import dry_land, source_heights
from .settings import swell_params
from .skeleton_view import cached_skeleton, show_skeleton, store_skeleton, video_for
from .target_input import target_columns


class Inputs(NamedTuple):
    """What :func:`gather` reads from Blender for one synthesis (on the main thread)."""

    heights: np.ndarray
    params: object
    video: object
    target: object
    skeleton: object  # the cached SkeletonResult, or None: the run extracts it
    land: object
    scratch: object  # the run's working folder (see cache.new_scratch), or None: its sequences in memory
    name: str  # the grid's, for error messages made on the worker thread


def gather(context, ob) -> Inputs:
    """Everything the pipeline needs, read from Blender on the main thread."""
    heights = source_heights(ob)
    extra = FRAME_DATA_BYTES_PER_CELL if storage.wants_foam(ob) else 0  # the shot's foam and velocity, rewritten
    # before the worker; with its sequences on files the run itself holds a few frames (the core checks those)
    # and, for a grid with a video, the video as floats
    has_video = bool(ob.swell.video_dir) or "video" in cache.load(ob)
    own = VIDEO_BYTES_PER_CELL * has_video if cache.can_scratch() else BYTES_PER_CELL
    check_memory(heights.shape, bytes_per_cell=own + extra, what="synthesis")
    params = swell_params(ob.swell)
    video = video_for(ob, heights.shape)
    sk = cached_skeleton(ob, heights.shape)
    tgt = None
    if ob.swell.target is not None or ob.swell.target_source == "FORMULA":
        tgt = target_columns(ob, context)
    # the last result is replaced by this run; out of memory meanwhile, it stays on disk if the run fails
    cache.release_result(ob)
    # the run's sequences go to files (page cache, not Blender's memory), removed by discard() when it ends
    return Inputs(heights, params, video, tgt, sk, dry_land(ob), cache.new_scratch(ob), ob.name)


def discard(inputs) -> None:
    """Remove the working files of a synthesis that has ended (applied, failed or cancelled)."""
    if inputs is not None:
        cache.discard_scratch(inputs.scratch)


VIDEO_BYTES_PER_CELL = 4  # the video's brightness as float32, held for the mask while a synthesis runs
RUNNING: set = set()  # cache ids of the grids a modal synthesis is working on


def apply_result(context, ob, res, sk_was_cached, progress=None) -> str:
    """Write the result: cache, then the frames. Runs only after the pipeline fully succeeded; returns the
    storage written (``'SHAPE_KEYS'`` or ``'IMAGE_SEQUENCE'``, see :func:`storage.chosen`).

    The cache goes first: if it cannot be written (disk full), the scene is still untouched. An image sequence
    is then written to a folder of its own, and shown only at the end. If anything fails later, the
    grid goes back to its previous cache files (a key write that stops half way leaves the keys it wrote: the
    error says so). ``progress(fraction)`` follows the writing of an image sequence, frame by frame.
    """
    s = ob.swell
    ids = np.array(sorted(res.out_skeletons), np.int32)
    lines = cache.Stacked([res.out_skeletons[i] for i in ids], res.labels.shape[:2])
    before = s.cache_id, s.result_token
    kind = storage.chosen(ob)
    # a shot's foam and velocity follow the new result: worked out before anything is written (decaying the
    # frames once for them and the keys), swapped in last. An image sequence carries its own.
    shot = kind == "SHAPE_KEYS" and storage.wants_foam(ob)
    frames = res.heights if shot else res.frames
    prepared = frame_data.prepare(context, ob, frames, res.video) if shot else None
    images = None
    try:
        # no decayed copy is kept: the frames hold the result, and the slider decays the cached undecayed ones
        cache.store(ob, deformed=res.deformed, out_labels=res.out_labels, out_skeleton_ids=ids,
                    out_skeleton_lines=lines, out_video=res.video, moved=np.int32(res.moved),
                    decay_grow=np.int32(res.decay.grow))  # the skirt the run measured: the slider's too
        if not sk_was_cached:
            store_skeleton(ob, res.input)
        if kind == "IMAGE_SEQUENCE":
            # after the cache: a duplicated grid has its own id by now, so its frames are named for it alone
            images = image_frames.prepare(context, ob, frames, res.video, progress)
            image_frames.commit(context, ob, images)
        elif hasattr(frames, "ahead"):  # decayed frame by frame, the next ones on worker threads
            with frames.ahead() as decayed:
                storage.write_shape_keys(ob, decayed)
        else:
            storage.write_shape_keys(ob, frames)
        if prepared is not None:
            frame_data.commit(context, ob, prepared)
    except Exception:
        s.cache_id, s.result_token = before  # the grid shows its previous result's files again
        if prepared is not None:
            frame_data.discard(prepared)
        if images is not None and s.frames_token != images.token:
            image_frames.discard(images)
        raise
    s.baked = True
    if res.moved:
        show_skeleton(context, ob, res.out_skeletons[res.moved])
    grid.set_scene_range(context.scene, s.frame_start, s.frames)
    return kind


def failure(ob, err) -> str:
    """An error the pipeline did not expect, as the artist reads it (the traceback is on the console)."""
    name = getattr(ob, "name", ob)
    if isinstance(err, MemoryError):
        return f"{name}: out of memory during synthesis; use fewer frames or a smaller grid. Nothing was changed"
    return (f"{name}: synthesis failed ({type(err).__name__}: {err}); nothing was changed. The details are on "
            "the system console; please report them")


def run(inputs, progress):
    allocate = None if inputs.scratch is None else cache.scratch_allocator(inputs.scratch, inputs.name)
    return synthesize(inputs.heights, inputs.params, frames=inputs.video, target=inputs.target, progress=progress,
                      skeleton_result=inputs.skeleton, lazy_decay=True, land=inputs.land, allocate=allocate)


def summary(res, seconds):
    sec = res.seconds
    t = len(res.frames)
    bent = f"; bent wave {res.moved} in {res.moved_frames} frames" if res.moved else ""
    return (f"Synthesized {t} frames in {seconds:.1f} s "
            f"(deform {1000 * sec['deform'] / t:.0f} ms, fill {1000 * sec['holefill'] / t:.0f} ms per frame){bent}")


def warning(ob, res) -> str | None:
    """What the artist must know of a run that succeeded: the frames whose moved crest did not reach the curve."""
    text = faint_warning(res.moved, res.faint)
    return None if text is None else f"{ob.name}: {text}"

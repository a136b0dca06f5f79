"""The whole synthesis: skeleton → target → deformation → hole fill → decay (docs/ARCHITECTURE.md)."""

from __future__ import annotations

import threading
import time
from collections import deque
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np
from scipy import ndimage as ndi

from . import creases, deform, holefill, skeleton
from . import decay as decay_mod
from .errors import SwellCancelled, SwellInputError
from .frames import ReadAhead, worker_pool
from .heightfield import HeightSequence, validate_heights
from .memory import check_memory
from .morph import bbox
from .structure import one_blas_thread
from .target import check_overlap


@dataclass
class SwellParams:
    """Every setting of the synthesis, with the defaults the N-panel shows.

    Attributes
    ----------
    deform_frames : int
        Frames the crest takes to reach the target (``N``, eq. 8).
    mode : {'absolute', 'follow'}
        Absolute: the crest settles on the curve. Follow: it takes the curve's shape and keeps travelling.
    margin : int or None
        Cells around the wave's mask that move with it (its skirt); None: 5 × the mask disk radius.
    seed : int
        Seed of the hole fill's random choices.
    skeleton : SkeletonParams
    fill : FillParams
    decay : DecayParams
    """

    deform_frames: int = field(default=24, metadata={"help": "Frames the crest takes to reach the target"})
    mode: str = field(default="absolute", metadata={
        "help": "Absolute: the crest settles on the curve and stays. Follow: it takes the curve's shape and keeps "
                "travelling"})
    margin: int | None = None
    seed: int = field(default=0, metadata={"help": "Seed of the hole fill's random choices; the same seed gives "
                                                   "bit-identical output"})
    skeleton: skeleton.SkeletonParams = field(default_factory=skeleton.SkeletonParams)
    fill: holefill.FillParams = field(default_factory=holefill.FillParams)
    decay: decay_mod.DecayParams = field(default_factory=decay_mod.DecayParams)

    def validate(self, shape=None):
        if self.deform_frames < 1:
            raise SwellInputError(f"deform frames must be >= 1, got {self.deform_frames}")
        if self.mode.lower() not in deform.MODES:
            raise SwellInputError(f"mode must be 'absolute' or 'follow', got {self.mode!r}")
        if self.margin is not None and self.margin < 0:
            raise SwellInputError(f"margin must be >= 0, got {self.margin}")
        self.fill.validate()
        self.decay.validate()
        if shape is not None:
            self.skeleton.resolved(shape)
        return self


@dataclass
class SynthResult:
    """What :func:`synthesize` returns.

    Attributes
    ----------
    heights : (T, H, W) ndarray of float32
        The result (built on first use when :func:`synthesize` ran with ``lazy_decay``).
    frames : DecayedFrames
        The result one frame at a time, without holding the whole result (what the shape keys are written from).
    deformed : (T, H, W) ndarray of float32
        The result before decay (the slider previews decay of these); the input itself when nothing moved.
    masks, labels : (T, H, W) ndarray
        Of the input, as :func:`skeleton.extract` gives them (masks are ``labels > 0``, worked out when asked for).
    skeletons : (T, H) ndarray of float64
        The input's primary crest.
    out_labels : (T, H, W) ndarray of unsigned or int32 (as ``labels``)
        Wave ids at their place in the result (the moved wave at its new place).
    out_skeletons : dict of int to (T, H) ndarray
        Crest lines in the result.
    holes : PackedMasks
        Cells synthesised by the hole fill: ``holes[i]`` is frame ``i``'s ``(H, W)`` bool mask,
        ``np.asarray(holes)`` all of them.
    moved : int
        Id of the wave that was moved (0 = none).
    moved_frames : int
        Frames in which the moved wave was bent and its crest shows at its new place (0 when nothing moved).
    seconds : dict of str to float
        Wall seconds per stage, summed over frames.
    input : SkeletonResult
        The input's masks, labels and skeletons (to cache for the next run).
    decay : DecayParams
        The run's decay, its ``grow`` (the skirt) measured on the input when it was None: what a later decay of
        ``deformed`` (the slider) must use to match ``heights``.
    video : (T, H, W) ndarray of uint8, or None
        The video's brightness (0-255) moved with the wave as the heights were, when the run had a video: the
        foam follows it (:func:`swell_addon.foam_and_velocity`).
    let_go : tuple of int
        The frames after the moved crest died in which the bend lets go of it (:func:`let_go`): the moved
        wave's mask and line there are the last bent frame's, fading, so a decay flattens it too.
    faint : tuple of int
        The frames in which the wave was bent but its crest is carried onto the curve only faintly
        (:data:`FAINT`): not counted in ``moved_frames``; :func:`faint_warning` words it.
    """

    deformed: np.ndarray
    labels: np.ndarray
    skeletons: np.ndarray
    out_labels: np.ndarray
    out_skeletons: dict
    holes: PackedMasks
    moved: int
    seconds: dict
    input: skeleton.SkeletonResult | None = None
    moved_frames: int = 0
    decay: decay_mod.DecayParams = field(default_factory=decay_mod.DecayParams)
    video: np.ndarray | None = None
    let_go: tuple = ()
    faint: tuple = ()
    _heights: np.ndarray | None = field(default=None, repr=False)

    @property
    def masks(self) -> np.ndarray:
        return self.labels > 0

    @property
    def frames(self) -> DecayedFrames:
        return DecayedFrames(self)

    @property
    def heights(self) -> np.ndarray:
        if self._heights is None:
            frames = self.frames
            if not frames.decays_any():
                self._heights = self.deformed
            else:
                with frames.ahead() as decayed:
                    self._heights = np.stack([decayed[i] for i in range(len(frames))])
        return self._heights


class PackedMasks:
    """A ``(T, H, W)`` bool sequence kept at one bit per cell; ``masks[i]`` unpacks frame ``i``."""

    def __init__(self, shape):
        self.shape = tuple(shape)
        self._bits = np.zeros((shape[0], shape[1], (shape[2] + 7) // 8), np.uint8)

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, i: int) -> np.ndarray:
        return np.unpackbits(self._bits[i], axis=-1, count=self.shape[2]).astype(bool)

    def __setitem__(self, i: int, mask: np.ndarray) -> None:
        self._bits[i] = np.packbits(mask, axis=-1)

    def __array__(self, dtype=None, copy=None):
        out = np.unpackbits(self._bits, axis=-1, count=self.shape[2]).astype(bool)
        return out if dtype is None else out.astype(dtype)


class DecayedFrames:
    """The result of a synthesis frame by frame: ``frames[i]`` is frame ``i`` after the decay, ``(H, W)``.

    Decaying a frame takes a few milliseconds, so the shape keys can be written straight from here without
    the whole decayed sequence in memory next to the undecayed one the slider needs.
    """

    def __init__(self, result: SynthResult):
        self._r = result
        self.shape = result.deformed.shape
        r = result
        self._changes = decay_mod.ChangeCache(lambda j: decay_mod.decay_change(
            r.deformed[j], r.out_labels[j], _frame_skeletons(r.out_skeletons, j), r.decay))

    def __len__(self) -> int:
        return self.shape[0]

    def decays_any(self) -> bool:
        return _decays_any(self._r.decay, len(self))

    @contextmanager
    def ahead(self):
        """``with frames.ahead() as seq:`` the same frames, for reading in order (writing the shape keys): the
        next ones are decayed on worker threads meanwhile."""
        with worker_pool() as pool, ReadAhead(len(self), self.shape[1:], np.float32, self.__getitem__, pool) as seq:
            yield seq

    def __getitem__(self, i: int) -> np.ndarray:
        r = self._r
        if r._heights is not None:
            return r._heights[i]
        return _timed(r.seconds, decay_mod.decayed_frame, i, r.deformed, r.out_labels, r.out_skeletons, r.decay,
                      changes=self._changes)


def _tally(i, f, seconds, faint: list) -> int:
    """Frame ``i``'s part of the run's figures: its time added to ``seconds``; 1 when its moved crest shows at its
    new place, and ``i`` appended to ``faint`` when rows moved but the crest shows only faintly (:data:`FAINT`)."""
    if f is None:
        return 0
    for k, v in f.seconds.items():
        seconds[k] += v
    if f.bent and f.shown < FAINT:
        faint.append(i)
        return 0
    return int(f.bent)


def _check_shown(moved: int, moved_frames: int, faint: list) -> None:
    """Refuse a run that bent its wave in no frame: nothing the curve asks for would show."""
    if moved_frames:
        return
    if faint:
        raise SwellInputError(f"wave {moved} would only faintly be carried onto the target in every frame it is bent "
                              f"in (frames {frame_ranges(faint)}): it runs into other crests, or the water it is "
                              f"moved from lies past the grid's side; draw the curve nearer the crest, or beside one "
                              f"that stays apart from its neighbours")
    raise SwellInputError(f"wave {moved} is already on the target in every frame; nothing was bent")


def frame_ranges(frames) -> str:
    """``[3, 4, 5, 9]`` as ``"3-5, 9"``."""
    frames = sorted(int(f) for f in frames)
    runs = []
    for f in frames:
        if runs and f == runs[-1][1] + 1:
            runs[-1][1] = f
        else:
            runs.append([f, f])
    return ", ".join(str(a) if a == b else f"{a}-{b}" for a, b in runs)


def faint_warning(moved: int, faint) -> str | None:
    """The warning for a run whose moved crest is carried onto the curve only faintly in the ``faint`` frames."""
    if not faint:
        return None
    return (f"wave {moved} is only faintly carried onto the target in frames {frame_ranges(faint)}: it runs into "
            f"another crest there, or the water it is moved from lies past the grid's side")


def _skirt_measured(params: SwellParams, heights, sk, seconds) -> SwellParams:
    """``params`` with the decay's skirt measured on the input's waves where it is not set
    (:func:`~swell_addon.decay.skirt_for`): the bend moves one wave, the troughs stay where they are. Measured
    even when the run decays nothing: the result carries it, and Blender's slider decays the result later."""
    if params.decay.grow is not None:
        return params
    return replace(params, decay=_timed(seconds, decay_mod.resolved, params.decay, heights, sk.labels, sk.skeletons))


def _decays_any(params, frames: int) -> bool:
    return params.ratio < 1.0 and any(decay_mod.ratio_at(i, params) < 1.0 for i in range(frames))


def _decay_change(height, labels, skeletons, i, params, seconds):
    """Frame ``i``'s :func:`~swell_addon.decay.decay_change` (None where its ratio is 1: no frame reads it then)."""
    if decay_mod.ratio_at(i, params) >= 1.0:
        return None
    return _timed(seconds, decay_mod.decay_change, height, labels, _frame_skeletons(skeletons, i), params)


def _timed(seconds, fn, *args, **kwargs):
    """``fn(*args, **kwargs)``, its time added to ``seconds["decay"]`` (frames are decayed on several threads)."""
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    with _TIMES:
        seconds["decay"] += time.perf_counter() - t0
    return out


_TIMES = threading.Lock()


def nearest_wave(skeletons: dict, target: np.ndarray, *, spacing: float = 0.0) -> int:
    """The wave whose crest is nearest to the target (mean distance over shared rows) when the shot starts.

    The artist draws the curve over the first frame, so a wave in view there wins over one that only
    enters later; waves that first appear later are compared at their first frame only when none is there.
    With ``spacing`` (the crest spacing in cells), among the waves crossing a third of the curve's rows one
    within half of it is taken before any farther one: the curve is drawn beside the crest it is for, and the
    next crest is a spacing away.
    """
    # a wave crossing a third of the curve's rows beats a small blob that happens to lie nearer a few of them
    rows = int(np.sum(~np.isnan(target)))
    # ...and one within half a spacing is looked for first: a curve drawn the grid's whole height beside a crest
    # that crossed 69 of its 241 rows in the first frame, but all of them later, went to one crossing 151, 216
    # cells off (PM 256², wind 6 m/s: crests 128 cells apart), which was then bent across half the grid. (Only
    # among waves crossing a third of the rows: a blob on the curve does not beat a crest farther off, and a
    # spacing read too short, as from a video's small lit patches, leaves the choice as it was)
    tiers = [(True, 1 / 3), (False, 1 / 3), (True, 0.0), (False, 0.0)]
    near = [(first, share, 0.5 * spacing) for first, share in tiers[:2]] if spacing > 0 else []
    for first_frame_only, share, reach in near + [(first, share, np.inf) for first, share in tiers]:
        best, best_d = 0, reach
        for w, sk in skeletons.items():
            s0 = sk[0] if first_frame_only else deform.first_valid(sk)
            both = ~np.isnan(s0) & ~np.isnan(target)
            if both.sum() < max(3, share * rows):
                continue
            d = float(np.mean(np.abs(s0[both] - target[both])))
            if d < best_d:
                best, best_d = w, d
        if best:
            return best
    return 0


def synthesize(seq, params: SwellParams | None = None, frames=None, target=None, progress=None,
               skeleton_result: skeleton.SkeletonResult | None = None, lazy_decay: bool = False,
               land=None, allocate=None) -> SynthResult:
    """Run the pipeline on a sequence.

    Parameters
    ----------
    seq : HeightSequence or (T, H, W) ndarray of float32
    params : SwellParams, optional
    frames : (T, H, W) ndarray of float in [0, 1], optional
        Gray video frames for the mask (foam bright); None uses the heights.
    target : (H,) ndarray of float, optional
        Target crest column per row (NaN where absent); None: no deformation.
    progress : callable(fraction, message) -> bool, optional
        Called between frames; returning False raises :class:`SwellCancelled` and nothing is returned.
    skeleton_result : SkeletonResult, optional
        A cached skeleton of the same input, to skip that stage.
    lazy_decay : bool
        Leave the decay to ``result.frames[i]`` (one frame at a time, when it is needed) instead of building the
        whole decayed sequence here; saves a copy of the sequence in memory.
    land : (H, W) or (T, H, W) ndarray of bool, optional
        Dry cells, never part of a wave (``seq.land`` when ``seq`` carries one).
    allocate : callable(name, shape, dtype) -> writable ndarray, optional
        Where the run's whole sequences are kept (``"deformed"``, ``"out_labels"``, ``"video"`` and, when no
        ``skeleton_result`` is given, the skeleton's ``"labels"``): e.g. ``numpy.lib.format.open_memmap`` on
        files, so that they take the system's page cache rather than the process's memory. Default: memory.

    Returns
    -------
    SynthResult

    Raises
    ------
    SwellInputError
        Bad input, or a target that would bend nothing: no wave crosses its rows, or the wave nearest to it is
        lost before the deformation ends (the message names the frame).
    """
    heights = seq.heights if isinstance(seq, HeightSequence) else validate_heights(seq)
    if land is None and isinstance(seq, HeightSequence):
        land = seq.land
    params = (params or SwellParams()).validate(heights.shape[1:])
    n = heights.shape[0]
    # with the sequences on files, the run holds a few frames' working arrays (as synthesize_stream does)
    check_memory(heights.shape if allocate is None else (min(n, 8),) + heights.shape[1:])
    t_total = time.perf_counter()
    seconds = dict.fromkeys(("skeleton", "deform", "holefill", "decay"), 0.0)
    on_files = allocate is not None
    if allocate is None:
        def allocate(name, shape, dtype):
            return np.empty(shape, dtype)

    def report(fraction, message):
        if progress is not None and progress(min(max(fraction, 0.0), 1.0), message) is False:
            raise SwellCancelled("cancelled")

    if target is not None:  # (before the skeleton, which takes a while)
        check_crests_cross_rows(heights, land)
    t0 = time.perf_counter()
    if skeleton_result is None:
        skeleton_result = skeleton.extract(heights, video=frames, land=land, params=params.skeleton,
                                           progress=lambda f, m: report(0.3 * f, m),
                                           labels_out=allocate("labels", heights.shape, np.int32) if on_files
                                           else None)
    seconds["skeleton"] = time.perf_counter() - t0
    sk = skeleton_result
    params = _skirt_measured(params, heights, sk, seconds)
    out_labels = _copied(allocate, "out_labels", sk.labels)
    out_skel = dict(sk.skeletons)  # only the moved wave's lines change: it gets a copy of its own below
    # nothing is written into ``deformed`` unless a wave moves, so without a target it can be the input itself
    deformed = _copied(allocate, "deformed", heights) if target is not None else heights
    holes = PackedMasks(heights.shape)
    moved = moved_frames = 0
    faint: list = []
    video = None if frames is None else _video_bytes(allocate, frames)

    decaying = not lazy_decay and _decays_any(params.decay, n)
    decayed = np.empty_like(deformed) if decaying else None  # each frame's decay_change first, then its result
    changes = [None] * n  # each frame's decay_change, its values kept in ``decayed``

    letting_go = []

    def after(i, f):  # on a worker thread, while the next frame is filled: frame i's results and its decay
        if f is not None:
            if f.move is None:
                letting_go.append(i)
            deformed[i], holes[i] = f.heights, f.hole
            _record_bent(f, i, out_labels[i], out_skel, moved)
            if video is not None and f.move is not None:
                video[i] = _video_byte(f.move.carry(video[i], _calm_level(video[i], sk.labels[i])))
            elif video is not None and f.fading is not None:  # a frame letting go of a dead crest moves nothing:
                # the foam it had goes as its height does (the last bent frame's own is read from the input,
                # which another thread may be writing over)
                k = i - f.fading[0]
                then = _video_byte(np.asarray(frames[k]) * 255)
                video[i] = _video_byte(faded_layer(then, video[i], _calm_level(then, sk.labels[k]), f.fading))
        if decaying:
            change = _decay_change(deformed[i], out_labels[i], out_skel, i, params.decay, seconds)
            if change is not None:
                decayed[i] = change.values
                changes[i] = change._replace(values=decayed[i])

    with worker_pool() as pool:
        if target is not None:
            target, moved = _wave_to_move(heights, sk, target, land, params)
            plan = _plan_bend(heights, sk, moved, target, params, land=land)
            _own_lines(out_skel, sk, plan)
            for i, f, _ in _bend_all(heights, sk, plan, lambda f, m: report(0.3 + 0.7 * f, m), pool=pool,
                                     after=after):
                moved_frames += _tally(i, f, seconds, faint)
            _check_shown(moved, moved_frames, faint)
        elif decaying:
            with ReadAhead(n, (), object, lambda i: after(i, None), pool) as frames_done:
                for i in range(n):
                    frames_done[i]
                    report(0.3 + 0.7 * (i + 1) / n, f"decay {i + 1}/{n}")

    if decaying:
        _ease_in_place(deformed, decayed, changes, out_skel, params.decay, seconds,
                       lambda i: report(1.0, f"decay {i + 1}/{n}"))
    res = SynthResult(
        deformed=deformed, labels=sk.labels, skeletons=sk.primary_skeleton, out_labels=out_labels,
        out_skeletons=out_skel, holes=holes, moved=moved, seconds=seconds, input=sk, decay=params.decay,
        moved_frames=moved_frames, video=video, let_go=tuple(sorted(letting_go)), faint=tuple(faint),
    )
    res._heights = decayed
    seconds["total"] = time.perf_counter() - t_total
    return res


def _ease_in_place(deformed, decayed, changes, skeletons, params, seconds, report) -> None:
    """``decayed[i]``, frame ``i``'s decay change (``changes[i]``, whose values it holds), replaced in order by
    the frame after the eased decay; ``report(i)`` after each (it raises to cancel)."""
    n = len(changes)
    before = None  # the frame before's change, kept once its place in ``decayed`` holds its result
    for i in range(n):
        here = changes[i] if changes[i] is None else changes[i]._replace(values=decayed[i].copy())

        def change(j, i=i, here=here, before=before):
            return before if j == i - 1 else here if j == i else changes[j]

        decayed[i] = _timed(seconds, decay_mod.eased_frame, i, n, deformed[i], change, skeletons, params)
        before = here
        report(i)


def _own_lines(out_skel: dict, sk, plan, *, sparse: bool = False) -> None:
    """Copies of the crest lines the bend changes (the moved wave's and its parts'): the input's are the
    skeleton cache's. ``sparse`` keeps a :class:`~swell_addon.frames.CrestLines` one (the streamed run's)."""
    for w in (plan.wave, *plan.pieces):
        out_skel[w] = sk.skeletons[w].copy() if sparse else np.array(sk.skeletons[w], np.float64)


def _record_bent(f, i: int, wave_ids: np.ndarray, out_skel: dict, moved: int) -> None:
    """Frame ``i``'s wave ids (written in place) and crest lines after the bend: the cells that moved are the
    moved wave's where they are now, and its broken-off parts have no line of their own any more."""
    wave_ids[f.moved_from if f.moved_from is not None else wave_ids == moved] = 0
    wave_ids[f.wave_mask & (wave_ids == 0)] = moved
    out_skel[moved][i] = f.crest
    for p in f.pieces:
        out_skel[p][i] = np.nan


def _copied(allocate, name, a) -> np.ndarray:
    out = allocate(name, a.shape, a.dtype)
    for i in range(a.shape[0]):  # frame by frame: no whole temporary when ``a`` is read from a file
        out[i] = a[i]
    return out


def _video_bytes(allocate, frames) -> np.ndarray:
    """The video's brightness as 0-255 bytes, ``(T, H, W)`` uint8, made frame by frame."""
    out = allocate("video", frames.shape, np.uint8)
    for i in range(frames.shape[0]):
        out[i] = _video_byte(np.asarray(frames[i]) * 255)
    return out


def _video_byte(brightness) -> np.ndarray:
    """``(H, W)`` brightness on 0-255 as bytes."""
    return np.rint(np.clip(brightness, 0, 255)).astype(np.uint8)


def _calm_level(video_frame: np.ndarray, wave_ids: np.ndarray) -> float:
    """The brightness of a frame's calm water (of the whole frame where it has none): a filled hole's."""
    calm = wave_ids == 0
    return float(np.median(video_frame[calm])) if calm.any() else float(np.median(video_frame))


@dataclass
class StreamResult:
    """What :func:`synthesize_stream` returns: the run's figures (its frames went to ``write``)."""

    frames: int
    moved: int
    moved_frames: int
    seconds: dict
    faint: tuple = ()


def synthesize_stream(source, write, params: SwellParams | None = None, *, frames=None, target=None, land=None,
                      progress=None, workdir=None) -> StreamResult:
    """The pipeline of :func:`synthesize`, frame by frame, holding a few frames rather than the sequence.

    Parameters
    ----------
    source : (T, H, W) sequence of float32
        The heights, read one frame at a time: a memory-mapped ``.npy``, a folder of EXR frames
        (:func:`swell_addon.frames.exr_folder`) or an array.
    write : callable(i, frame)
        Given each result frame ``(H, W)`` float32 in order, once.
    frames : (T, H, W) sequence of float in [0, 1], optional
        Gray video frames for the mask, read one at a time too.
    workdir : str or Path, optional
        Where the wave labels are kept on disk meanwhile (1 int32 per cell and frame; default: the system's
        temporary folder). They are removed when the run ends.

    The other arguments and the errors are :func:`synthesize`'s; the frames written equal its ``heights``.
    Held in memory: a frame's working arrays and the fill's previous frame, the last three frames done with their
    decay changes (a frame's decay is eased with the next one's), plus every wave's crest line in the frames it
    is in (8 bytes per row).
    """
    from .frames import DiskFrames

    params = (params or SwellParams()).validate(source.shape[1:])
    n = len(source)
    check_memory((min(n, 8),) + tuple(source.shape[1:]))
    seconds = dict.fromkeys(("skeleton", "deform", "holefill", "decay"), 0.0)
    t_total = time.perf_counter()

    def report(fraction, message):
        if progress is not None and progress(min(max(fraction, 0.0), 1.0), message) is False:
            raise SwellCancelled("cancelled")

    if target is not None:
        check_crests_cross_rows(source, land)
    with DiskFrames(source.shape, np.int32, folder=workdir) as labels:
        t0 = time.perf_counter()
        sk = skeleton.extract(source, video=frames, land=land, params=params.skeleton, labels_out=labels,
                              progress=lambda f, m: report(0.3 * f, m))
        seconds["skeleton"] = time.perf_counter() - t0
        params = _skirt_measured(params, source, sk, seconds)
        out_skel = dict(sk.skeletons)  # only the moved wave's lines change: it gets a copy of its own below
        moved = moved_frames = 0
        faint: list = []

        def after(i, f):  # on a worker thread, while the next frame is filled: frame i and its decay change
            height, wave_ids = (source[i] if f is None else f.heights), sk.labels[i]
            if f is not None:
                _record_bent(f, i, wave_ids, out_skel, moved)
            height = np.asarray(height, np.float32)
            return height, _decay_change(height, wave_ids, out_skel, i, params.decay, seconds)

        held = {}  # the last three frames done, with their decay changes: a frame is written once the next is

        def done(i, frame):
            held[i] = frame
            held.pop(i - 3, None)
            if i > 0:
                ease_and_write(i - 1)

        def ease_and_write(i):
            write(i, _timed(seconds, decay_mod.eased_frame, i, n, held[i][0], lambda j: held[j][1], out_skel,
                            params.decay))

        with worker_pool() as pool:
            if target is not None:
                target, moved = _wave_to_move(source, sk, target, land, params)
                plan = _plan_bend(source, sk, moved, target, params, land=land)
                _own_lines(out_skel, sk, plan, sparse=True)
                for i, f, frame in _bend_all(source, sk, plan, lambda f, m: report(0.3 + 0.7 * f, m), pool=pool,
                                             after=after):
                    moved_frames += _tally(i, f, seconds, faint)
                    done(i, frame)
            else:
                with ReadAhead(n, (), object, lambda i: after(i, None), pool) as frames_done:
                    for i in range(n):
                        done(i, frames_done[i])
                        report((i + 1) / n, f"frame {i + 1}/{n}")
            ease_and_write(n - 1)
        if target is not None:
            _check_shown(moved, moved_frames, faint)
    seconds["total"] = time.perf_counter() - t_total
    return StreamResult(n, moved, moved_frames, seconds, tuple(faint))


def _wave_to_move(heights, sk, target, land, params) -> tuple[np.ndarray, int]:
    """The curve as an array and the wave it bends, checked: refused when it would bend nothing."""
    target = np.asarray(target, np.float64)
    if target.shape != (heights.shape[1],):
        raise SwellInputError(f"target must have one column per row ({heights.shape[1]}), got {target.shape}")
    first_land = land[:1] if land is not None and np.ndim(land) == 3 else land
    check_on_water(target, skeleton.dry_cells(np.asarray(heights[:1]), first_land, params.skeleton))
    moved = nearest_wave(sk.skeletons, target, spacing=sk.spacing or 0.0)
    if moved == 0:
        raise SwellInputError("no wave crosses the target's rows; nothing to deform")
    check_overlap(target, deform.first_valid(sk.skeletons[moved]))
    check_followed(sk, moved, params.deform_frames)
    return target, moved


# a crest is bent one row at a time (a column per row): the Ocean bakes turned 45 degrees (reading 40-49) still
# have the crest within 3 cells of the curve on 25-88% of the rows when the bend completes, one turned 60
# (reading 55) on 20% (bench/corpus.py --turned)
MAX_TRAVEL_ANGLE = 50.0


def crests_run_along_x(heights, land=None) -> tuple[bool, float]:
    """``(along, angle)``: whether the sea's crests run along the grid's ``x`` axis (it travels more than
    ``MAX_TRAVEL_ANGLE`` degrees from it, with a clear direction), and that angle. ``land``: dry cells, as
    :func:`synthesize` takes them. A quarter turn (``numpy.rot90(heights, axes=(1, 2))``) makes them cross the
    rows."""
    angle, coherence = skeleton.slope_direction(heights, land)
    return angle > MAX_TRAVEL_ANGLE and coherence >= 0.3, angle


def check_crests_cross_rows(heights, land=None) -> None:
    """Refuse a sea whose crests run along the grid's ``x`` axis (:func:`crests_run_along_x`): its crest lines and
    the curve, a column per row, could not follow them, and a run would bend the wrong water and report
    success."""
    along, angle = crests_run_along_x(heights, land)
    if along:
        raise SwellInputError(
            f"the crests run along the grid's x axis: the sea travels {angle:.0f} degrees from it, and a bend needs "
            f"crests that cross the grid's rows (travel within {MAX_TRAVEL_ANGLE:.0f} degrees of x); import them with "
            f"Turn Crests Across Rows on (Blender), or turn the height fields a quarter turn "
            f"(numpy.rot90(heights, axes=(1, 2))) and draw the curve again")


def check_on_water(target: np.ndarray, dry: np.ndarray | None) -> None:
    """Refuse a curve drawn mostly over dry land (``dry``: (1, H, W) bool of the first frame, or None)."""
    if dry is None:
        return
    rows = np.flatnonzero(~np.isnan(target))
    cols = np.clip(np.rint(target[rows]).astype(np.int64), 0, dry.shape[2] - 1)
    on_land = int(dry[0, rows, cols].sum())
    if rows.size and on_land > rows.size / 2:
        raise SwellInputError(f"the target lies on dry land on {on_land} of its {rows.size} rows in frame 0; "
                              f"draw it over the water")


def check_followed(sk: skeleton.SkeletonResult, wave: int, deform_frames: int) -> None:
    """Refuse to bend a wave that is not followed until the deformation ends: it would stop half way."""
    present = sk.frames_of(wave)
    n = sk.labels.shape[0]
    need = min(deform_frames, n - 1)
    if present.size == 0:
        raise SwellInputError(f"wave {wave} has no crest in any frame; nothing to deform")
    gaps = np.setdiff1d(np.arange(present[0], need + 1), present)
    if present[-1] < need or gaps.size:
        lost = int(gaps[0]) if gaps.size else int(present[-1]) + 1
        raise SwellInputError(
            f"the wave nearest the target (wave {wave}, first seen in frame {int(present[0])}) is lost in frame "
            f"{lost}, before the deformation ends in frame {need}; use at most {max(lost - 1, 1)} deform frames "
            f"or draw the curve nearer a wave that stays in view")


def _frame_skeletons(skeletons: dict, i: int) -> dict:
    return {w: s[i] for w, s in skeletons.items()}


def default_margin(params: SwellParams, shape) -> int:
    radius, _ = params.skeleton.resolved(shape)
    return params.margin if params.margin is not None else 5 * radius


@dataclass
class BentFrame:
    """One frame after the bend and the fill (see :func:`compose_bend`).

    Attributes
    ----------
    heights : (H, W) ndarray of float32
        The frame with the wave moved and the water it left filled (after the bend, eased into the frames either
        side: :func:`eased`).
    hole : (H, W) ndarray of bool
        The cells the fill synthesised.
    wave_mask : (H, W) ndarray of bool
        Where the moved wave's mask is now.
    crest : (H,) ndarray of float
        Its crest line now (NaN where the wave has none).
    bent : bool
        Whether any row moved.
    seconds : dict of str to float
        ``deform`` and ``holefill`` wall time.
    move : deform.Move or None
        The move itself (to carry another layer of the frame along, :meth:`deform.Move.carry`); None in a frame
        that lets go of a crest that has died (:func:`let_go`), where nothing moves.
    moved_from : (H, W) ndarray of bool
        The cells of the input that moved: the wave's mask, its broken-off parts' (:func:`broken_off`) and the
        small patches its region closed round (:func:`enclaves`); none in a :func:`let_go` frame.
    pieces : tuple of int
        The ids of the parts that moved with it in this frame.
    shown : float
        How much of the moved crest the frame shows at its new place: the move's mean opacity along the moved
        crest line, over the rows that move (1: all of it; see :data:`FAINT`).
    fading : tuple or None
        In a :func:`let_go` frame, ``(frames, move, alpha, step, dry)``: how many frames after the last bent one
        it is, that frame's move, how faint and how far moved on its change is here, and the frame's dry cells or
        None (for :func:`faded_layer`).
    """

    heights: np.ndarray
    hole: np.ndarray
    wave_mask: np.ndarray
    crest: np.ndarray
    bent: bool
    seconds: dict
    move: deform.Move | None = None
    moved_from: np.ndarray | None = None
    pieces: tuple = ()
    fading: tuple | None = None
    shown: float = 1.0


# the cross-fade's curvature fit leaves the cells within this many columns of the moved crest line as they
# are: on a crowded sea the crest can lie in the fade, and fitting it moved its height maximum (JONSWAP: 71% of
# the curve's rows within 3 cells when the bend completes, 66% with 2 columns held, 70% with 4)
KEEP_CREST = 4
LEAN_REACH = 0.25  # × crest spacing: how far either side of the moved crest its profile across it is kept
MIN_STRETCH = 0.01  # a crest turned so little that its rows would widen by less than this stays unwidened


@dataclass
class _Bend:
    """What every frame of one bend shares: the wave, its crest and target shapes, the skirt and the fade."""

    wave: int
    own: np.ndarray
    shapes: np.ndarray
    margin: int
    soft: float
    params: SwellParams
    crowded: bool = False
    reach: float = 0.0  # cells either side of the crest that keep its profile across it (0: no widening)
    dry: object = None  # (T, H, W) bool frames read one at a time (skeleton.dry_cells), or None: all water
    labels: object = None  # (T, H, W) wave ids of the input (to carry the rows a crest loses), or None
    spacing: float = 0.0  # the crest spacing in cells
    mismatch: np.ndarray = field(default_factory=lambda: np.zeros(0))  # deform.shift_mismatch of the first frame
    pieces: dict = field(default_factory=dict)  # broken_off(): id -> the frame it broke off in
    lines: np.ndarray | None = None  # (T, H): the crest's lines with its parts' (with_pieces)
    skeletons: dict = field(default_factory=dict)  # every wave's crest lines (SkeletonResult.skeletons)

    def pieces_in(self, i: int) -> list:
        return [p for p, born in self.pieces.items() if born <= i]


def _plan_bend(heights, sk, moved, target, params, *, land=None) -> _Bend:
    own = sk.skeletons[moved]
    pieces = broken_off(sk, moved)
    lines = with_pieces(own, pieces, sk.skeletons)
    # follow mode's travel is measured on the crest with its parts: once only a part is left, it goes on
    shapes = deform.shape_sequence(lines, target, params.deform_frames, mode=params.mode)
    margin = default_margin(params, heights.shape[1:])
    spacing = sk.spacing if sk.spacing else skeleton.wavelength(heights)
    # over calm water a linear fade creases nothing (the sample: mean |Laplacian| 1.05x with it, 1.02x with its
    # creased part fitted), so the fade's curvature fit (about 16 ms a frame on a 256² Ocean bake, one thread)
    # runs only on a crowded sea
    crowded = deform.sea_is_crowded(heights[0], sk.labels[0] > 0, margin)
    soft = deform.cross_fade_width(heights[0], sk.labels[0] > 0, margin, spacing, crowded=crowded)
    dry = skeleton.dry_cells(heights, land, params.skeleton, lazy=True)
    mismatch = np.zeros(0)
    if crowded:
        mismatch = deform.shift_mismatch(heights[0], None if dry is None else ~np.asarray(dry[0]))
    return _Bend(moved, own, shapes, margin, soft, params, crowded, reach=LEAN_REACH * spacing, dry=dry,
                 labels=sk.labels, spacing=spacing, mismatch=mismatch, pieces=pieces, lines=lines,
                 skeletons=sk.skeletons)


# a new region is a piece broken off the moved crest when at least PIECE_SHARE of it lay in the crest's mask the
# frame before, its crest line is within PIECE_REACH cells of the crest's line there, it is on rows the rest of
# the crest leaves free (sharing at most PIECE_OVERLAP of its own) and at most PIECE_SIZE of that rest's size.
# On the corpus: the TMA 256² render's upper rows share 0.08 and are 0.37 of the rest. JONSWAP's lower rows
# (0.32-0.35 shared, 0.14-0.27 of the rest) are en-echelon crests whose join, moved, shears the water into a
# diagonal fold on the render (spike 1.48x -> 1.96x, up to 2.0x with its frames' gray levels jittered by one);
# the TMA 144² render's crest top (0.48 shared, 0.88 of the rest) popped 12.3x moved with it
PIECE_SHARE, PIECE_REACH, PIECE_OVERLAP, PIECE_SIZE = 0.5, 4.0, 0.15, 0.5
# a part that, over its life, drifts off the crest by more than PIECE_DRIFT cells a frame on average is not one of
# its pieces (drifts_off). Parts of the corpus: the TMA 256² render's, which goes on with the crest, 0.24 a frame;
# a bent JONSWAP crest's at 45°, 0.73 and 1.1 (landing the crest needs them); a hook at a PM crest's end that runs
# off the other way, 1.7; 4 cells in all, however long the part lives, dropped the JONSWAP 45° ones (the crest on
# 9% of the curve's rows when the bend completes, against 63%). A step of more than PIECE_JUMP cells is an id that
# jumped to another crest, not travel
PIECE_DRIFT, PIECE_JUMP = 1.5, 6.0


def with_pieces(own, pieces: dict, skeletons: dict) -> np.ndarray:
    """``(T, H)`` float64: the crest's lines, its parts' (:func:`broken_off`) on the rows it has none."""
    lines = np.array(own, np.float64)
    for p, born in pieces.items():
        part = np.asarray(skeletons[p], np.float64)
        lines[born:] = np.where(np.isnan(lines[born:]), part[born:], lines[born:])
    return lines


def broken_off(sk: skeleton.SkeletonResult, wave: int) -> dict:
    """The waves that broke off ``wave``: ``{id: the frame it broke off in}``.

    A crest that breaks in two keeps its id on the part the tracker matched; the other part is a new wave from
    then on. Left where the sea carries it while the rest of the crest is held on the curve, it sprang back by
    the whole offset in one frame (the TMA 256² render: the crest's upper 60 rows, 30 cells; 7.9x the input's
    change from one frame to the next, 3.4x with it moving on with the crest). A part more than half the size
    of the rest is not counted: there the tracker may have kept the id on a fragment of what it followed (TMA
    144²: an en-echelon crest 25 cells off the curve, which the bend would drag for the rest of the shot).
    """
    own = sk.skeletons[wave]
    born: dict = {}  # frame -> the waves whose crest line starts there (from the lines: no pass over the labels)
    for p, lines in sk.skeletons.items():
        present = np.flatnonzero(np.isfinite(lines).any(axis=1))
        if p != wave and present.size and present[0] > 0:
            born.setdefault(int(present[0]), []).append(p)
    pieces: dict = {}
    for t in sorted(born):
        now, prev = np.asarray(own[t], np.float64), np.asarray(own[t - 1], np.float64)
        shared = np.isfinite(now) & np.isfinite(prev)
        if not shared.any():
            continue
        step = float(np.median(now[shared] - prev[shared]))
        was = skeleton.shift_columns(np.isin(np.asarray(sk.labels[t - 1]), [wave, *pieces]), int(round(step)))
        lab = np.asarray(sk.labels[t])
        rest = int(np.sum(lab == wave))
        for p in born[t]:
            if (_is_a_piece(lab == p, np.asarray(sk.skeletons[p][t], np.float64), was, prev + step, now, rest)
                    and not drifts_off(own, sk.skeletons[p], t)):
                pieces[p] = t
    return pieces


def drifts_off(own, part, born: int) -> bool:
    """Whether a part that broke off a crest in frame ``born`` goes its own way: its travel less the crest's,
    frame by frame over its life, comes to more than ``PIECE_DRIFT`` cells a frame (over at least 3 frames).
    ``own``, ``part``: ``(T, H)`` crest lines, NaN where there is none.

    Such a part is another crest that touched this one (a hook at a short crest's end that runs off the other
    way, PM 196² turned 30°: 11.9 cells in 7 frames). Moved with the crest, it was held on the curve with it, and
    the rows between the two sheared the water at the offsets' limit, 1.25 cells a row (the changed cells' mean
    |Laplacian| 1.74x the input's; 1.46x left to the sea). A bending crest's parts drift more slowly. A step of
    more than ``PIECE_JUMP`` cells is an id that jumped to another crest, not travel (JONSWAP 256² turned 45°:
    the crest's id 36 cells on in one frame, its parts the crest's continuation), and a frame where either has
    no row in common with the frame before is not counted (a part that outlives the crest goes on with its own
    travel; a part gone for a frame is measured again when it is back).
    """
    drift, frames = 0.0, 0
    for t in range(born + 1, len(part)):
        mine, theirs = decay_mod.crest_travel(own, t - 1, t), decay_mod.crest_travel(part, t - 1, t)
        if mine is None or theirs is None or max(abs(mine), abs(theirs)) > PIECE_JUMP:
            continue
        drift, frames = drift + theirs - mine, frames + 1
    return frames >= 3 and abs(drift) > PIECE_DRIFT * frames


def _is_a_piece(cells, line, was, ahead, now, rest) -> bool:
    if cells.sum() > PIECE_SIZE * rest or (cells & was).sum() < PIECE_SHARE * cells.sum():
        return False
    rows = np.isfinite(line)
    on_old = rows & np.isfinite(ahead)
    if on_old.sum() < 3 or np.median(np.abs(line[on_old] - ahead[on_old])) > PIECE_REACH:
        return False  # not the crest's own line carried on: another crest that rose in its mask
    return (rows & np.isfinite(now)).sum() <= PIECE_OVERLAP * rows.sum()  # not side by side with the rest


# a crest row the wave's mask loses after the bend is carried along for this many frames (2 against 3 on the
# corpus: the TMA 256² render's |Laplacian| spike 1.50x against 2.28x the sea's, the other figures alike)
CARRY_FRAMES = 2


def carried_rows(own: np.ndarray, labels, wave: int, i: int, *, frames: int = CARRY_FRAMES):
    """The rows the wave's crest crossed within the last ``frames`` frames but not in frame ``i``.

    A crest's mask often loses a few rows at its tip for a frame (Phillips 144², frames 16–19: the crest's
    first row 0, 16, 0, 11): a bend that stops moving them there shows the water they hold jump back to where
    it was and forth again (the output changed 5× as much as the input from one frame to the next). Those
    rows go on with the crest for ``frames`` frames: their line the last one seen, moved on as the crest
    travelled since, their cells the mask they had then, whichever wave's mask holds them now (the caller moves
    the ones no wave holds, and those :func:`hand_over` passes on).

    Returns ``(line, cells, age)``: ``(H,)`` columns, NaN where nothing is carried, ``(H, W)`` bool, and
    ``(H,)`` int, how many frames ago each carried row was last seen (0 where none is carried); or None when no
    row is carried.
    """
    now = np.asarray(own[i], np.float64)
    missing = np.isnan(now)
    if not missing.any() or labels is None:
        return None
    line = np.full(now.shape, np.nan)
    age = np.zeros(now.shape, np.int64)
    cells = None
    for k in range(1, frames + 1):
        j = i - k
        if j < 0:
            break
        before = np.asarray(own[j], np.float64)
        take = missing & np.isnan(line) & np.isfinite(before)
        shared = np.isfinite(before) & ~missing
        if not take.any() or not shared.any():
            continue
        step = _travel(own, j, i)  # the crest's travel from frame j to frame i
        line[take] = before[take] + step
        age[take] = k
        mask = skeleton.shift_columns(np.asarray(labels[j]) == wave, int(round(step)))
        mask[~take] = False
        cells = mask if cells is None else cells | mask
    return None if cells is None else (line, cells, age)


def travelling_with(plan: _Bend, labels, cells, i: int) -> np.ndarray:
    """``(H, W)`` bool: every cell of the other waves found on ``cells`` in frame ``i`` that travel with the moved
    crest (:func:`drifts_off` says they do not go their own way from frame ``i`` on): an id that goes on with the
    same crest, not another crest that touched it and runs off. (Within 3 frames of the shot's end no id can be
    seen to drift off, and every one counts as travelling with it.)"""
    ids = [int(w) for w in np.unique(labels[cells]) if w > 0 and w != plan.wave and int(w) in plan.skeletons]
    along = [w for w in ids if not drifts_off(plan.own, plan.skeletons[w], i)]
    return np.isin(labels, along) if along else np.zeros(labels.shape, bool)


def hand_over(line, cells, age, waves, mine, shape, *, frames: int = CARRY_FRAMES):
    """The carried rows another wave's mask has taken over, let go of over ``frames + 1`` frames:
    ``(line, taken)``, the carried ``line`` with those rows' offsets scaled by ``1 - age / (frames + 1)`` and
    ``(H, W)`` bool, the other wave's cells on them, which move with the crest. ``waves``: ``(H, W)`` bool, the
    other waves' cells that may be taken (:func:`travelling_with`).

    Where two crests cross in an X and the other's mask takes over rows this crest had, those rows, bent the
    frame before, sprang back in one frame (TMA 256² turned 30°: the output changed 4.4x as much as the input).
    Often the other id goes on with the same crest. Carried in full onto its cells for two frames (2.4x), then
    dropped, the water moved off them was filled for those frames, a crater 10 cells across in that crest; let go
    of a third at a time (2.7x), the crest steps back to its own place and the cells it leaves are filled as
    behind any moved crest, the filled strip narrowing frame by frame. (Its own water left under them instead,
    unfilled, showed the crest twice, at its old place and at its new one.)
    """
    other = cells & waves & ~mine
    rows = np.isfinite(line) & (other.sum(axis=1) > 0.5 * np.maximum(cells.sum(axis=1), 1))
    shape = np.asarray(shape, np.float64)
    rows &= np.isfinite(shape)
    if not rows.any():
        return line, np.zeros(cells.shape, bool)
    kept = 1.0 - age / (frames + 1.0)
    return np.where(rows, shape + kept * (line - shape), line), other & rows[:, None]


@dataclass
class _Prepared:
    """The part of a frame's bend that needs no earlier frame (see :func:`prepare_bend`)."""

    height: np.ndarray
    mine: np.ndarray
    region: np.ndarray
    dry: np.ndarray | None
    offsets: np.ndarray
    crest: np.ndarray
    move: deform.Move
    calm: np.ndarray
    fill: holefill.FillPlan
    seconds: dict
    pieces: tuple = ()
    enclosed: np.ndarray | None = None  # the patches of other waves its region closed round (enclaves)


def prepare_bend(height, labels, i, plan: _Bend) -> _Prepared:
    """Frame ``i``'s moved wave (eq. 9–10), the water its hole is filled from and the smooth part of the fill:
    nothing of the frame before is needed, so the next frames are prepared on other threads while this one is
    filled."""
    t0 = time.perf_counter()
    params, wave = plan.params, plan.wave
    pieces = tuple(plan.pieces_in(i))
    mine = labels == wave if not pieces else np.isin(labels, (wave, *pieces))  # its broken-off parts move too
    whole_line = plan.own[i] if plan.lines is None else plan.lines[i]
    line, moving = whole_line, mine
    # (while the bend is under way every row's offset changes from frame to frame anyway, and carried rows
    # sheared the water at a render's crest ends into streaks: TMA 256² render, |Laplacian| spike 1.86x)
    carried = carried_rows(plan.own, plan.labels, wave, i) if i > params.deform_frames else None
    taken = None
    if carried is not None:
        carried_line, cells, age = carried
        carried_line, taken = hand_over(carried_line, cells, age, travelling_with(plan, labels, cells, i), mine,
                                        plan.shapes[i])
        line = np.where(np.isnan(line), carried_line, line)
        moving = mine | (cells & (labels == 0)) | taken
    offsets = deform.row_offsets(line, plan.shapes[i])
    soft = deform.fade_for_shift(plan.soft, offsets, plan.mismatch, plan.spacing) if plan.crowded else plan.soft
    region, enclosed, dry, crest, mv = _moved(height, labels, i, plan, moving, mine, line, whole_line, offsets, soft)
    if shown_at(mv, crest) < FAINT:
        # the crest ran into another for a few frames: the tracker keeps its id on the flank the other's mask
        # leaves it (skeleton.bridge_gaps), its ridge is in the other's, and the region, kept off the other, was
        # too thin for the fade to reach the ridge (a held-out TMA 256² sea at wave alignment 0.3: 4 frames with
        # none of the crest's rows on the curve). The other's cells within the fade's reach of the line move
        # with it, as they would were the two one crest, where that shows it (the same sea: 31-62% of its rows
        # within 3 cells in those frames; 2 of the 4 were still under FAINT with the cells of the other crest's
        # mask on the rows its line runs through alone). A retry that does not reach FAINT is not kept: the
        # frame is reported, and the other wave keeps its cells (they would be relabelled the moved wave's)
        near = deform.near_line(whole_line, labels.shape, int(np.ceil(1.5 * soft)) + KEEP_CREST) & (labels > 0) & ~mine
        if near.any():
            again = _moved(height, labels, i, plan, moving | near, mine | near, line, whole_line, offsets, soft)
            if shown_at(again.move, again.crest) >= FAINT:
                mine = mine | near
                region, enclosed, dry, crest, mv = again
    calm = holefill.calm_water(labels > 0, region | mv.new_region, mv.hole, plan.margin, params.fill.band)
    t1 = time.perf_counter()
    fill = holefill.plan_fill(height, mv.hole, calm, params=params.fill, ignore=mv.ignore, cover=mv.shifted,
                              guide=own_skirt(offsets, soft))
    if taken is not None and taken.any():  # the water moved off the other id's cells is the moved wave's now
        mine = mine | taken
    return _Prepared(height, mine, region, dry, offsets, crest, mv, calm, fill,
                     {"deform": t1 - t0, "holefill": time.perf_counter() - t1}, pieces, enclosed)


def _moved(height, labels, i, plan: _Bend, moving, mine, line, whole_line, offsets, soft) -> _Moved:
    """The frame's moved region and its move (see :func:`prepare_bend`)."""
    # the cells within the fade's width of the crest line move too: a video's mask can end at the crest (it
    # covers the sun-lit slope), and the crest then lay in the cross-fade and came out 3.2 cells from the curve
    # on the JONSWAP render, against 0.8 with them (its |Laplacian| spike 2.05x the sea's, 1.48x with them)
    region = deform.wave_region(moving, margin=plan.margin, others=(labels > 0) & ~mine, crest=line,
                                reach=int(np.ceil(1.5 * soft)) + KEEP_CREST)
    enclosed = enclaves(region)
    region |= enclosed
    dry = None if plan.dry is None else np.asarray(plan.dry[i])
    if dry is not None and dry.any():
        region &= ~dry  # the beach is never carried along with the wave
    else:
        dry = None
    crest = whole_line - offsets
    warp = None
    stretch = deform.lean_stretch(whole_line, offsets)  # all 1 where the crest has under 3 rows
    if plan.reach > 0 and stretch.max() > 1.0 + MIN_STRETCH:  # (2-3 ms a frame at 288×352; 1% wider is not seen)
        rows, ok = np.arange(crest.size), np.isfinite(crest)
        warp = (np.interp(rows, rows[ok], crest[ok]), stretch, plan.reach)
    mv = deform.move_wave(height, region, offsets, soft=soft, warp=warp)
    return _Moved(region, enclosed, dry, crest, mv)


class _Moved(NamedTuple):
    """:func:`_moved`'s result: the frame's moved region, the patches it closed round, its dry cells or None, the
    moved crest line and the move."""

    region: np.ndarray
    enclosed: np.ndarray
    dry: np.ndarray | None
    crest: np.ndarray
    move: deform.Move


ENCLAVE = 25  # cells: a patch of the water the moved wave leaves that it closes round moves with it


def enclaves(region: np.ndarray, *, size: int = ENCLAVE) -> np.ndarray:
    """``(H, W)`` bool: the patches of up to ``size`` cells that ``region`` closes round (4-connected).

    Where a neighbour's mask meets the moved wave's in a ragged seam (a watershed split of two crests that
    touched), a few of its cells lie inside the moved wave's region; kept as they were, each stood in the
    filled hole as a speck of the old water (JONSWAP 256², the changed cells' |Laplacian| 2.3x the sea's)."""
    box = bbox(region, 1)
    out = np.zeros(region.shape, bool)
    if box is None:
        return out
    r0, r1, c0, c1 = box
    sub = region[r0:r1, c0:c1]
    inside = ndi.binary_fill_holes(sub) & ~sub
    if not inside.any():
        return out
    lab, n = ndi.label(inside)
    small = np.flatnonzero(np.bincount(lab.ravel())[1:] <= size) + 1
    out[r0:r1, c0:c1] = np.isin(lab, small)
    return out


def own_skirt(offsets: np.ndarray, soft: float) -> np.ndarray | None:
    """How much of the water each row's hole uncovers is the wave's own skirt, moved a little: ``(H,)`` weights
    in [0, 1], ``1 - |offset| / soft`` (None where no row moves less than the fade is wide).

    The hole of a row moved by less than the cross-fade's width is mostly the fade's outer part, water the
    moved skirt still almost covers: the fill's membrane keeps that much of the input's own curvature there
    (:func:`structure.structure_parts`). Straight across it, it ran up to 0.17 m above the water, on the concave
    back face of the displaced TMA 144² (moved 2 cells in frame 1 of the bend: the changed cells' mean
    |Laplacian| 1.40x the input's, 1.26x kept).
    """
    w = np.clip(1.0 - np.abs(np.asarray(offsets, np.float64)) / max(soft, 1e-9), 0.0, 1.0)
    return w if w.any() else None


def fill_bend(p: _Prepared, i, plan: _Bend, *, prev_out=None, sources=None, prev_water=None):
    """The fill of a prepared frame (eq. 11–13): ``(background, sources, seconds)``, the unblended fill and its
    source map (what the next frame's fill reads: blending what it copies would blur it a little more every
    frame) and the time it took. ``prev_*``: the frame before's, and where it was water."""
    params, mv = plan.params, p.move
    t0 = time.perf_counter()
    # the fill synthesises the water behind the wave; the moved wave is then laid over it
    background, sources = holefill.fill(p.height, mv.hole, p.calm, prev=prev_out, params=params.fill,
                                        rng=np.random.default_rng([params.seed, i]), sources=sources,
                                        prev_water=prev_water, fallback=~p.region, ignore=mv.ignore,
                                        cover=mv.shifted, plan=p.fill)
    return background, sources, time.perf_counter() - t0


def compose_bend(p: _Prepared, plan: _Bend, background, fill_seconds) -> BentFrame:
    """The moved wave laid over the filled water, seamed: the frame's :class:`BentFrame`."""
    mv, height = p.move, p.height
    t0 = time.perf_counter()
    seam = holefill.blend_seam(background, holefill.seam_band(mv.hole, p.offsets), sigma=plan.params.fill.seam)
    held = deform.near_line(p.crest, height.shape, KEEP_CREST) if plan.crowded else None
    out = mv.composite(height, np.where(mv.ignore, mv.shifted, seam), keep=held, fit=plan.crowded, still=p.dry)
    if p.dry is not None:  # nor is the moved wave laid over it
        out = np.where(p.dry, height, out)
    wave_mask = mv.shift_mask(p.mine)
    seconds = {"deform": p.seconds["deform"] + (time.perf_counter() - t0),
               "holefill": p.seconds["holefill"] + fill_seconds}
    moved_from = p.mine if p.enclosed is None else p.mine | p.enclosed  # (no neighbour keeps cells that moved)
    return BentFrame(out, mv.hole, wave_mask, p.crest, bool(mv.active.any()), seconds, mv, moved_from, p.pieces,
                     shown=shown_at(mv, p.crest))


# a bent frame whose moved crest line is shown at less than this opacity on average carries the crest onto the curve
# only faintly: where the tracker bridged a crest that ran into another for a few frames (skeleton.bridge_gaps) and
# its region, kept off the other, is too thin for the fade to reach the ridge (a held-out TMA 256² sea at wave
# alignment 0.3: 0.0-0.25 in frames 11-14, none of the crest's rows on the curve, before prepare_bend moved the
# other's cells near the line too), or where the water a crest is moved in from lies past the grid's side (a crest
# 2 cells from the side moved 28 cells in shows at under a quarter of its height; 10 cells in, it is not faint).
# Every long-lived crest of the unturned corpus, bent in heights mode, shows at 0.43 or more in every frame; the
# JONSWAP displaced render's bent crest at 0.08 in frame 3, where its neighbour's mask spans it (0.93 with the retry)
FAINT = 0.3


def shown_at(move: deform.Move, crest: np.ndarray) -> float:
    """The move's mean opacity on the moved crest line ``crest`` (``(H,)`` columns), over the rows that move;
    1.0 where no row with a crest moves (nothing to judge: only carried rows or none move)."""
    rows = np.flatnonzero(np.isfinite(crest) & move.active)
    if rows.size == 0:
        return 1.0
    cols = np.clip(np.rint(crest[rows]).astype(np.int64), 0, move.alpha.shape[1] - 1)
    return float(np.mean(move.alpha[rows, cols]))


# after the bend, each frame's change to the sea is averaged with the changes of the frames either side, each
# weighing EASE: where a mask gains or loses a strip from one frame to the next (a lit patch, a crest tip), the
# moved water otherwise jumps in one frame. On the corpus the worst frame-to-frame change after the bend went
# from 6.0x the input's to 3.1x (the TMA 144² render), 4.1x to 2.0x (JONSWAP 256²), the roughness and the crest's
# place as they were within 0.01 but for the coastal run's spike, 1.31x -> 1.44x (bench/RESULTS.md, eighteenth
# session; the weights are equal thirds since the twenty-sixth: 3.6x -> 2.8x at worst, the renders included).
# The video layer moved with the wave and the decay's masks are the frame's own, not eased
EASE, EASE_FINE = decay_mod.EASE, decay_mod.EASE_FINE  # (the decay eases its frames with the same weights)
HOLE_RIM = 2.0  # cells over which a hole's rim is eased from the hole's own water to the input's (see eased)


@dataclass
class _Layers:
    """A composited frame's parts, for :func:`eased`: the input (``height``, ``(H, W)``), and on ``box``
    (``(r0, r1, c0, c1)``, where the frame changes anything; None: nowhere) its change to the input (``change``)
    and how much of the input each cell no longer shows (``covered``: 1 inside the hole but for its rim, eased
    over ``HOLE_RIM`` cells, the moved wave's opacity elsewhere, 0 on rows that do not move), float32; its
    ``dry`` cells or None."""

    height: np.ndarray
    box: tuple | None
    change: np.ndarray
    covered: np.ndarray
    dry: np.ndarray | None = None

    def on(self, box: tuple) -> tuple[np.ndarray, np.ndarray]:
        """``(change, covered)`` on ``box`` (which holds this frame's), 0 outside this frame's own."""
        r0, r1, c0, c1 = box
        change = np.zeros((r1 - r0, c1 - c0), np.float32)
        covered = np.zeros_like(change)
        if self.box is not None:
            a0, a1, b0, b1 = self.box
            sub = (slice(a0 - r0, a1 - r0), slice(b0 - c0, b1 - c0))
            change[sub], covered[sub] = self.change, self.covered
        return change, covered


def layers_of(height: np.ndarray, out: np.ndarray, move: deform.Move, dry=None) -> _Layers:
    """The :class:`_Layers` of a composited frame: ``height`` the input, ``out`` the result, ``move`` its move."""
    height = np.asarray(height, np.float32)
    change = out - height
    # how much of the input each cell shows no more: the moved wave's opacity, all of it on the hole, eased
    # across the hole's rim (a step there creased the Ocean seas along the rim: spikes 1.9x -> 3.0x)
    hole = np.zeros(move.hole.shape, np.float32)
    box = bbox(move.hole, int(4 * HOLE_RIM) + 1)
    if box is not None:
        r0, r1, c0, c1 = box
        hole[r0:r1, c0:c1] = ndi.gaussian_filter(move.hole[r0:r1, c0:c1].astype(np.float32), HOLE_RIM)
    covered = np.where(move.active[:, None], np.maximum(move.alpha, hole), np.float32(0))
    box = bbox((change != 0) | (covered > 0))
    if box is None:
        return _Layers(height, None, np.zeros((0, 0), np.float32), np.zeros((0, 0), np.float32), dry)
    r0, r1, c0, c1 = box
    return _Layers(height, box, change[r0:r1, c0:c1].copy(), covered[r0:r1, c0:c1].copy(), dry)


def _unchanged(like: _Layers) -> _Layers:
    """The layers of a frame that changes nothing (over ``like``'s input)."""
    empty = np.zeros((0, 0), np.float32)
    return _Layers(like.height, None, empty, empty)


# frames over which the bend lets go of a moved crest that has died (is in no frame of the input any more):
# each goes on with the last bent frame's change, fading by a quarter a frame. Before, the change stopped at
# once and only the ease of the frame before spread it: the displaced TMA 144², whose crest dies 5 frames after
# the bend, popped 3.1x the sea's own change where it did
LET_GO = 3


def let_go(last: tuple, height: np.ndarray, frames: int, step: float, dry=None) -> tuple[BentFrame, _Layers]:
    """The frame ``frames`` after the last bent one, whose moved crest has died: over ``height``, its input,
    that frame's change to the sea moved on by ``step`` columns and faded to ``1 - frames / (LET_GO + 1)``,
    ``dry`` cells left as they are. ``last``: the last bent frame's :class:`BentFrame` and layers. Returns the
    frame and its layers: nothing in it moved, and its wave mask and crest line are the last bent frame's
    moved on, so that a decay flattens what is left of the crest there too.

    The change is added as it was: what the last frame hid is not taken over this frame's input, as
    :func:`eased` takes it, since the crest it hid is gone; blending the two surfaces there made the changed
    cells 1.33x as rough as the input's on TMA 144², against 1.0x this way."""
    if not 1 <= frames <= LET_GO:
        raise ValueError(f"a crest is let go of over frames 1 to {LET_GO} after the last bent one, not {frames}")
    bent, layers = last
    height = np.asarray(height, np.float32)
    rows, cols = height.shape
    alpha = np.float32(1.0 - frames / (LET_GO + 1))
    shift = int(round(step))
    mask = skeleton.shift_columns(bent.wave_mask, shift)
    if dry is not None:
        mask &= ~dry

    def frame(out):
        return BentFrame(out, np.zeros((rows, cols), bool), mask, bent.crest + shift, False, {}, None,
                         np.zeros((rows, cols), bool), fading=(frames, bent.move, alpha, step, dry))

    if layers.box is None:
        return frame(height.copy()), _Layers(height, None, np.zeros((0, 0), np.float32),
                                             np.zeros((0, 0), np.float32), dry)
    r0, r1, c0, c1 = layers.box
    pad = int(np.ceil(abs(step))) + 2  # (a cubic's taps reach 2 columns past the shift)
    box = (r0, r1, max(c0 - pad, 0), min(c1 + pad, cols))
    change, _ = layers.on(box)
    faded = alpha * _shifted(change, step)
    if dry is not None:
        faded = np.where(dry[box[0] : box[1], box[2] : box[3]], np.float32(0), faded)
    faded = faded.astype(np.float32)
    out = height.copy()
    out[box[0] : box[1], box[2] : box[3]] += faded
    return frame(out), _Layers(height, box, faded, np.zeros_like(faded), dry)


def faded_layer(layer_then: np.ndarray, layer_now: np.ndarray, level: float, fading: tuple) -> np.ndarray:
    """Another layer of a :func:`let_go` frame (the video's brightness, ``(H, W)``): ``layer_now``, this frame's
    input, plus the change the last bent frame's move made to ``layer_then``, its input (:meth:`deform.Move.carry`
    with ``level`` in the hole), faded and moved on as the heights' (``fading``: :attr:`BentFrame.fading`)."""
    _, move, alpha, step, dry = fading
    then = np.asarray(layer_then, np.float32)
    # linear, as the move carries the layer: a cubic's overshoot rings round sharp foam
    change = _shifted(move.carry(then, level) - then, step, cubic=False)
    if dry is not None:
        change[dry] = 0.0  # (as the heights' change: nothing of the crest is carried onto the beach)
    return np.asarray(layer_now, np.float32) + np.float32(alpha) * change


def eased(f: BentFrame, here: _Layers, before, after) -> BentFrame:
    """``f`` with its change to the sea averaged with the neighbouring frames' in equal thirds (``EASE``), but for
    detail finer than ``EASE_FINE`` cells, which stays the frame's own.

    ``before``, ``after``: ``(layers, step)`` of the frames either side, or None past the shot's ends (this
    frame's own change stands in). Each neighbour's change is taken over this frame's input where
    it hid its own, ``change + covered·(its height - this height)``: the input it hid travels with the sea, and
    averaged in place its second difference in time stayed as a faint copy of each crest on the hole and under
    the fade (the coastal run, whose crests move 2-3 cells a frame: the changed cells' mean |Laplacian| 1.13x
    -> 1.32x). It is then moved on by ``step`` columns along the rows, the moved crest's travel between the
    frames (0 where it is held on the curve; follow mode's, so a travelling crest is not smeared); where that
    brings it in from past the grid's side, this frame's own change stands in. ``dry`` cells stay as they were.
    """
    sides = [side for side in (before, after) if side is not None]
    boxes = [layers.box for layers in (here, *(side[0] for side in sides)) if layers.box is not None]
    if not sides or not boxes:
        return f  # (with no neighbour the average is the frame's own change)
    # only the box where any of the three frames changes anything can change, grown by the reach of the shift
    # (a cubic's taps reach 2 columns past it) and of the blur (gaussian_filter's default truncate, 4 sigma)
    reach = max(abs(side[1]) for side in sides)
    pad = int(np.ceil(reach)) + 2 + int(np.ceil(4 * EASE_FINE)) + 2
    rows, cols = f.heights.shape
    box = (max(min(b[0] for b in boxes) - pad, 0), min(max(b[1] for b in boxes) + pad, rows),
           max(min(b[2] for b in boxes) - pad, 0), min(max(b[3] for b in boxes) + pad, cols))
    win = (slice(box[0], box[1]), slice(box[2], box[3]))
    height = here.height[win]
    change, _ = here.on(box)

    def neighbour(side):
        if side is None:
            return change
        layers, step = side
        other, covered = layers.on(box)
        seen = other + covered * layers.height[win]
        if step == 0:
            return seen - covered * height
        moved = _shifted(seen, step) - _shifted(covered, step) * height
        inside = _shifted(np.ones_like(seen), step)  # 0 where the shift brings in nothing from the grid
        return inside * moved + (1 - inside) * change

    # only what differs at more than EASE_FINE cells: the fill's fine texture differs a little from frame to
    # frame, and averaged it lost a tenth of its relief (the sample: 0.71 -> 0.65 of calm water's detail)
    mixed = change + EASE * sum(ndi.gaussian_filter(neighbour(side) - change, EASE_FINE, mode="nearest")
                                for side in (before, after))
    if here.dry is not None:
        mixed = np.where(here.dry[win], np.float32(0), mixed)
    out = f.heights.copy()
    out[win] = height + mixed
    return replace(f, heights=out)


def unfolded(f: BentFrame, height: np.ndarray) -> BentFrame:
    """``f`` with the creases its bend left relaxed away (:func:`creases.smoothed`); where it shows the moved water
    in full, that water may bend as sharply as it did in ``height``, its input. The time it takes counts as the
    deformation's."""
    t0 = time.perf_counter()
    move = f.move

    def own(bends):  # the input's own bends, carried with the water it shows in full (not what shearing rows makes)
        shown = (move.alpha >= 1.0 - 1e-4) & move.from_the_grid()  # (as move_wave's fully covered cells)
        return np.where(shown, move.carry(bends, 0.0), 0.0)

    out = creases.smoothed(height, f.heights, own=None if move is None else own)
    return replace(f, heights=out, seconds=f.seconds | {"deform": f.seconds.get("deform", 0.0)
                                                                  + time.perf_counter() - t0})


def _shifted(field: np.ndarray, step: float, *, cubic: bool = True) -> np.ndarray:
    """``field`` moved ``step`` columns along its rows (towards higher columns), 0 where it comes in from off
    the grid; ``cubic``: Keys-cubic samples, else linear."""
    return field if step == 0 else deform.shift_rows(field, np.full(field.shape[0], -float(step)), cubic=cubic)


def _moved_on(shapes, j: int, g: BentFrame, k: int, f: BentFrame) -> float:
    """The moved crest's travel from frame ``j`` (its :class:`BentFrame` ``g``) to frame ``k`` (``f``), columns:
    the shapes' (:func:`_travel`), but a frame that lets go of a dead crest has no shape of its own, and is as
    far on from the last bent frame as :func:`let_go` carried it (taken as 0, a neighbour's change was averaged
    in where the fading crest had been, a column a frame behind it in follow mode)."""
    going = next((x.fading for x in (f, g) if x.fading is not None), None)
    if going is None:
        return _travel(shapes, j, k)
    last = (k if f.fading is not None else j) - going[0]  # the last bent frame

    def on(i, x):
        return x.fading[3] if x.fading is not None else _travel(shapes, last, i)

    return on(k, f) - on(j, g)


def _travel(lines, i: int, j: int) -> float:
    """A crest's median shift along the rows from frame ``i`` to frame ``j`` (0: held in place, or no row in
    both); ``lines`` ``(T, H)``, NaN where it has none."""
    return decay_mod.crest_travel(lines, i, j) or 0.0


class _Done:
    """A job already done, for when there is no worker thread: ``result()`` as a future's."""

    def __init__(self, value):
        self._value = value

    def result(self):
        return self._value


def _bend_all(heights, sk, plan: _Bend, report, *, pool=None, after=None):
    """Every frame of the bend, in order (the fill's temporal term reads the frame before): yields
    ``(i, BentFrame or None, after(i, frame))``, None where the wave is not in the frame (but for the
    ``LET_GO`` frames after the last bent one after the bend, :func:`let_go`'s).

    On ``pool``'s threads (:func:`~swell_addon.frames.worker_pool`) the next frames are prepared while this one
    is filled, and a filled frame is composited, eased into its neighbours once the next one is composited too
    (after the bend, :func:`eased`), then given to ``after`` (which must only touch frame ``i`` of what it
    writes), while the next is filled: only the fill itself runs on the caller's thread.
    """
    n = heights.shape[0]
    prev_out = sources = prev_water = None

    def prepare(i):
        labels = sk.labels[i]
        there = np.isin(labels, [plan.wave, *plan.pieces_in(i)])
        return prepare_bend(heights[i], labels, i, plan) if np.any(there) else None

    def finish(i, p, background, seconds):
        if p is None:
            return None
        f = compose_bend(p, plan, background, seconds)
        if i <= plan.params.deform_frames:  # (the frames after the bend's last are unfolded once eased)
            f = unfolded(f, p.height)
        # (a frame before the last of the bend is neither eased nor a neighbour of one that is)
        keep = i >= plan.params.deform_frames
        return f, (layers_of(p.height, f.heights, f.move, p.dry) if keep else None)

    def settle(k, before, here, after_):
        f = None if here is None else here[0]
        if f is not None and k > plan.params.deform_frames:
            # each neighbour moved on by the moved crest's travel from that frame to this one; a frame of the shot
            # with no bent wave in it (the wave has died) counts as one that changes nothing, so the wave fades
            # out over two frames (the displaced TMA 144²'s pop where its crest dies 3.97x -> 3.10x); past the
            # shot's end this frame's own change stands in
            sides = [(None if k + d > last else (_unchanged(here[1]), 0.0)) if s is None
                     else (s[1], _moved_on(plan.shapes, k + d, s[0], k, f)) for s, d in ((before, -1), (after_, 1))]
            f = eased(f, here[1], *sides)
            f = unfolded(f, here[1].height)  # (last of the bend's steps: only the decay comes after)
        return f, (None if after is None else after(k, f))

    def submit(fn, *args):
        return pool.submit(fn, *args) if pool is not None else _Done(fn(*args))

    composing, settling, raw = deque(), deque(), {}
    last = n - 1
    bent_last = None  # the last frame after the bend with the wave in it: (index, (BentFrame, its layers))
    with ReadAhead(n, (), object, prepare, pool) as ready, one_blas_thread():
        for i in range(n):
            p = ready[i]
            if p is None:
                took = None
                prev_out, prev_water = heights[i], sk.labels[i] == 0
            else:
                prev_out, sources, took = fill_bend(p, i, plan, prev_out=prev_out, sources=sources,
                                                    prev_water=prev_water)
                prev_water = p.calm | p.move.hole
            composing.append((i, submit(finish, i, p, prev_out, took)))
            # a composited frame is eased once the frame after it is composited too
            while composing and (len(composing) > 1 or i == last):
                j, job = composing.popleft()
                raw[j] = job.result()
                if raw[j] is not None and raw[j][1] is not None:
                    bent_last = (j, raw[j])
                elif raw[j] is None and bent_last is not None and j - bent_last[0] <= LET_GO:
                    # the moved crest has died: the bend lets go of it over a few frames, carried on at the
                    # travel it had (none where it was held on the curve; follow mode's own)
                    k, last_bent = bent_last
                    # (the rate from two frames after the bend: during it the shapes move on to the curve)
                    rate = _travel(plan.shapes, k - 1, k) if k - 1 >= plan.params.deform_frames else 0.0
                    step = rate * (j - k)
                    raw[j] = let_go(last_bent, heights[j], j - k, step,
                                    None if plan.dry is None else np.asarray(plan.dry[j]))
                for k in (j - 1, j) if j == last else (j - 1,):
                    if k >= 0:
                        settling.append((k, submit(settle, k, raw.get(k - 1), raw[k], raw.get(k + 1))))
                        raw.pop(k - 1, None)
            while settling and (len(settling) > 1 or i == last):
                j, job = settling.popleft()
                f, extra = job.result()
                report((j + 1) / n, f"deform + fill {j + 1}/{n}" if f is not None else f"deform {j + 1}/{n}")
                yield j, f, extra



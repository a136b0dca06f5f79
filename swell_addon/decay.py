"""Height decay (paper §5, eq. 14–20): the wave dies down to the water around it and keeps its detail.

``h = h_base + h_detail`` with a Gaussian base (eq. 14). For each wave, the level it decays to, ``h_end``, is
the mean base height on a ring around its mask (eq. 15). At the crest the base loses
``(h_base[j, S(j)] - h_end)(1 - ratio)`` (eq. 16), fading with a Gaussian of the distance to the crest
(eq. 17–18); every other cell of the wave likewise moves ``(1 - ratio)`` of its own way to ``h_end``, so the base
never crosses ``h_end`` (eq. 19–20) and troughs rise as crests fall. The weight uses a feathered mask so the
decayed base meets the surrounding water without a seam, and the crest's sharp tip, which eq. 14 files under
detail, goes with the wave.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np
from scipy import ndimage as ndi

from . import creases
from .errors import SwellInputError
from .morph import bbox
from .skeleton import SkeletonParams, plateau

SCHEDULES = ("LINEAR", "SMOOTH", "EXPONENTIAL")
SOFT_SMOOTH = 2  # cells: the decay weight is averaged over a box this many cells either side
PROFILE_REACH = 3.5  # × sigma_base: how far either side of the crest eq. 14's detail holds the wave's own shape
PROFILE_ALONG = 16.0  # rows (Gaussian sigma) the crest's profile is averaged over: its shape changes along a crest
# rows (Gaussian sigma) a wave's ring level is smoothed over along its crest: on a crowded sea the ring crosses the
# next crests and troughs every few rows, and a level smoothed over 4 rows jumped with them, bands across every
# flattened wave (the sea blurred bent 2.3-3.0x as much along the crests as the input on the TMA 144² seas, every
# wave flattened; 0.9-1.7x with 16; the flattened shot's worst frame-to-frame change on the displaced Phillips
# 144², 2.38x -> 1.84x; bench/RESULTS.md, thirty-first session)
LEVEL_ALONG = 16.0
LEAN_SMOOTH = 4.0  # rows (Gaussian sigma) a crest line's lean is smoothed over before it turns the decay's distances
LINE_JUMP = 10.0  # cells a crest line may move sideways from one row to the next and stay one crest (_line_parts)
RING_CLEAR = 0.1  # ring share off other waves' masks below which a level uses the whole ring (from 2x: the clear part)
# the most relaxation steps a frame's full decay is given (0: none): the bend's own budget
CREASE_PASSES = creases.PASSES


@dataclass
class DecayParams:
    """Settings of the decay.

    Attributes
    ----------
    ratio : float
        Final height ratio in [0, 1]: 1 keeps the wave, 0 flattens it to the surrounding level.
    start, end : int
        Frames (0-based) over which the ratio goes from 1 to ``ratio``; after ``end`` it stays.
    schedule : {'LINEAR', 'SMOOTH', 'EXPONENTIAL'}
        How the ratio goes from 1 to ``ratio``: constant rate, ease in and out (default), or fast then settling.
    sigma_base : float
        Gaussian sigma (cells) that splits base from detail (eq. 14).
    sigma : float or None
        Across-crest Gaussian sigma (cells) of eq. 18; None: half the wave's width.
    ring : int
        Width (cells) of the ring around the mask where ``h_end`` is measured (eq. 15).
    grow : int or None
        Cells the wave's mask is grown by first, so the decay covers the wave's skirt (the mask of §3.1 holds
        only the top of the crest) and the ring lies on calm water. None: measured on the shot, so that the
        skirt and ring reach the troughs beside the waves (:func:`skirt_for`, at least :data:`SKIRT_LEAST`); a
        frame decayed on its own (:func:`decay_frame`) measures it on that frame.
    """

    ratio: float = field(default=1.0, metadata={
        "help": "Final wave height as a fraction of the original: 1 keeps the wave, 0 lets it die down to the "
                "surrounding water"})
    start: int = 0
    end: int = 0
    schedule: str = field(default="SMOOTH", metadata={
        "help": "How the height goes down between the decay's start and end: linear, smooth (ease in and out) or "
                "exponential (fast, then settling)"})
    sigma_base: float = 2.5
    sigma: float | None = None
    ring: int = 4
    grow: int | None = None

    def validate(self):
        if not (0.0 <= self.ratio <= 1.0):
            raise SwellInputError(f"decay ratio must be in [0, 1], got {self.ratio!r}")
        if self.start < 0 or self.end < self.start:
            raise SwellInputError(f"decay frames must satisfy 0 <= start <= end, got {self.start}..{self.end}")
        if self.schedule.upper() not in SCHEDULES:
            raise SwellInputError(f"decay schedule must be one of {', '.join(SCHEDULES)}, got {self.schedule!r}")
        if self.sigma_base <= 0 or (self.sigma is not None and self.sigma <= 0) or self.ring < 1:
            raise SwellInputError(f"decay sigma_base, sigma and ring must be > 0, got {self.sigma_base!r}, "
                                  f"{self.sigma!r}, {self.ring!r}")
        if self.grow is not None and self.grow < 0:
            raise SwellInputError(f"decay grow must be >= 0 cells (or None: measured), got {self.grow!r}")
        return self


# a wave's mask is grown by at least SKIRT_LEAST cells before its decay and by at most SKIRT_MOST: most seas' troughs
# lie 10-19 cells (median) past the masks, where the 12 cells (and the 4 of the ring) reach; a long swell's lie 36
# cells past them (a held-out PM 256², wind 6 m/s), and the decay stopped half way down the flanks, every crest
# flattened to a plateau with a crease round its rim (|Laplacian| 2.8x the sea's; bench/RESULTS.md, twenty-sixth
# session)
SKIRT_LEAST, SKIRT_MOST = 12, 48
SKIRT_FRAMES = 8  # frames of a shot sampled (evenly) for its troughs' distance


def skirt_for(heights, labels, skeletons: dict, params: DecayParams, *, frames: int = SKIRT_FRAMES) -> int:
    """How many cells a shot's wave masks are grown by before the decay (``params.grow`` when it is set): the
    median over the waves' crest rows of the distance, along the row, from the mask's edge to the first
    trough past it (where the water, smoothed as eq. 14's base is, rises again), less the ring, within
    ``[SKIRT_LEAST, SKIRT_MOST]``. Troughs the grid's side cuts off do not count.

    ``heights``, ``labels``: ``(T, H, W)`` sequences, read frame by frame; ``skeletons``: wave id to ``(T, H)``
    crest lines. ``frames`` of them, evenly spaced, are looked at.
    """
    if params.grow is not None:
        return int(params.grow)
    n = len(heights)
    reach = []
    for t in np.unique(np.linspace(0, n - 1, min(frames, n)).round().astype(np.int64)) if n else ():
        lab = np.asarray(labels[t])
        if not lab.any():
            continue
        base = ndi.gaussian_filter(np.asarray(heights[t], np.float32), params.sigma_base, mode="nearest")
        boxes = ndi.find_objects(lab)
        for w, box in enumerate(boxes, start=1):
            if box is None or w not in skeletons:
                continue
            r0, r1 = box[0].start, box[0].stop  # (a wave's rows only: the walk runs along them, off its box)
            line = np.asarray(skeletons[w][t], np.float64)[r0:r1]
            rows = np.flatnonzero(np.isfinite(line))
            if rows.size:
                reach.append(_troughs_past(base[r0:r1], lab[r0:r1] == w, rows, line[rows],
                                           most=SKIRT_MOST + params.ring))
    found = np.concatenate(reach) if reach else np.zeros(0)
    if found.size == 0:
        return SKIRT_LEAST
    return int(np.clip(round(float(np.median(found))) - params.ring, SKIRT_LEAST, SKIRT_MOST))


def _troughs_past(base, mine, rows, cols, *, most: int) -> np.ndarray:
    """On each of ``rows`` (a crest at ``cols``), either side: the distance from the edge of ``mine`` (the wave's
    cells) to the first cell past it where ``base`` rises again, ``most`` where there is none that near; only
    troughs inside the grid."""
    width = base.shape[1]
    c = np.clip(np.rint(cols).astype(np.int64), 0, width - 1)
    run = mine[rows].sum(axis=1).max()  # (the crest lies in its mask: its edge is no farther off than this)
    steps = np.arange(min(width, int(run) + most + 2))
    out = []
    for sign in (-1, 1):
        at = c[:, None] + sign * steps[None, :]
        inside = (at >= 0) & (at < width)
        at = np.clip(at, 0, width - 1)
        edge = np.argmax(~(mine[rows[:, None], at] & inside), axis=1)  # the first step off the wave
        prof = base[rows[:, None], at]
        rises = np.zeros(at.shape, bool)
        rises[:, :-1] = (prof[:, 1:] >= prof[:, :-1]) & inside[:, 1:]
        rises &= steps[None, :] >= edge[:, None]
        # a trough the grid's side cuts off is not counted; one past the window is at least ``most`` off
        beyond = ~rises.any(axis=1) & inside[:, -1]
        found = (rises.any(axis=1) | beyond) & (edge > 0)
        out.append(np.where(beyond, most, np.argmax(rises, axis=1) - edge)[found])
    return np.concatenate(out)


def resolved(params: DecayParams, heights, labels, skeletons: dict) -> DecayParams:
    """``params`` with its ``grow`` measured on the shot (:func:`skirt_for`) when it is None."""
    return params if params.grow is not None else replace(params, grow=skirt_for(heights, labels, skeletons, params))


def ratio_at(frame: int, params: DecayParams) -> float:
    """The height ratio at ``frame``: 1 before ``start``, ``params.ratio`` from ``end`` on, monotonic between."""
    if frame < params.start:
        return 1.0
    span = params.end - params.start
    u = 1.0 if span <= 0 else min(max((frame - params.start) / span, 0.0), 1.0)
    kind = params.schedule.upper()
    if kind == "SMOOTH":
        u = u * u * (3 - 2 * u)
    elif kind == "EXPONENTIAL":
        u = (1 - np.exp(-4.0 * u)) / (1 - np.exp(-4.0))
    return float(1.0 + (params.ratio - 1.0) * u)


def split(height: np.ndarray, sigma_base: float):
    """``(base, detail)`` with ``base = Gaussian(height, sigma_base)`` (eq. 14)."""
    base = ndi.gaussian_filter(height, sigma_base, mode="nearest")
    return base, height - base


@dataclass
class DecayParts:
    """The pieces of one frame's decay (for the preview and for checking eq. 19–20).

    Attributes
    ----------
    box : tuple of slice
        The part of the frame the waves touch; everything outside is unchanged.
    base, detail : ndarray of float32
        The split of eq. 14 on ``box``.
    weight : ndarray of float32
        How strongly each cell follows its wave down, in [0, 1] (eq. 17–18 with the feathered mask); where waves'
        skirts overlap, ``1 - prod(1 - w)`` of their weights.
    level : ndarray of float32
        The ring level ``h_end`` of the wave each cell belongs to (eq. 15); where waves' skirts overlap, their
        levels averaged with their weights.
    new_base, new_detail : ndarray of float32
        The decayed base (always between ``base`` and ``level``) and the detail without the crest's tip.
    """

    box: tuple
    base: np.ndarray
    detail: np.ndarray
    weight: np.ndarray
    level: np.ndarray
    new_base: np.ndarray
    new_detail: np.ndarray


def decay_frame(height: np.ndarray, labels: np.ndarray, skeletons: dict, ratio: float,
                params: DecayParams) -> np.ndarray:
    """Decay every wave of one frame by ``ratio``, the frame on its own (a shot's frames are decayed by
    :func:`decayed_frame`, each eased into its neighbours).

    Parameters
    ----------
    height : (H, W) ndarray of float32
    labels : (H, W) ndarray of int
        Wave ids (0 = water), at the wave's current place.
    skeletons : dict of int to (H,) ndarray of float
        Crest column per row of each wave id in this frame, NaN where absent.
    ratio : float
        1 = unchanged (returns the input untouched), 0 = flattened.

    Returns
    -------
    (H, W) ndarray of float32
    """
    if ratio >= 1.0:
        return height
    change = decay_change(height, labels, skeletons, params)
    return height if change is None else height + np.float32(1.0 - ratio) * change.values


class Change(NamedTuple):
    """A full decay's change to one frame: ``values`` ``(H, W)`` float32 (0 where nothing changes) and the
    frame's ``dry`` cells, ``(H, W)`` bool or None."""

    values: np.ndarray
    dry: np.ndarray | None


def decay_change(height: np.ndarray, labels: np.ndarray, skeletons: dict, params: DecayParams) -> Change | None:
    """What a full decay (ratio 0) changes in one frame (arguments as :func:`decay_frame`'s), its creases relaxed
    away (:func:`creases.smoothed`); None when no wave decays. A decay by ``ratio`` changes the frame by
    ``(1 - ratio)`` times as much."""
    parts = decay_parts(height, labels, skeletons, 0.0, params)
    if parts is None:
        return None
    values = np.zeros(height.shape, np.float32)
    values[parts.box] = parts.new_base + parts.new_detail - height[parts.box]
    # a dry beach (a flat plateau) stays as it is: the wave's fade reached it (coastal run: 1410 dry cells of
    # its last frame changed, by up to 25 mm)
    dry = None
    inside = plateau(height[parts.box], min_area=SkeletonParams().resolved(height.shape)[1])
    if inside.any():
        values[parts.box][inside] = 0.0
        dry = np.zeros(height.shape, bool)
        dry[parts.box] = inside
    # what still bends more sharply than the sea does (a skirt that ends on a wave's flank, a back face running
    # on past the ring its level is read on) is relaxed away, as a bend's creases are: every wave of the TMA 144²
    # render flattened spiked to 2.02x the frame's 99.9th-percentile |Laplacian| there, 1.60x relaxed. The change
    # is the full decay's, so every ratio, (1 - ratio) of it, bends no more sharply than the input or it does
    h32 = np.asarray(height, np.float32)  # (unchanged cells stay exactly 0)
    values = creases.smoothed(h32, h32 + values, passes=CREASE_PASSES) - h32
    return Change(values, dry)


# a shot's decay changes each frame by its own change averaged with the neighbouring frames', each weighing
# EASE (moved on by the sea's travel between the frames), but for detail finer than EASE_FINE cells: a wave's
# mask gains or loses a strip from one frame to the next, or the wave is gone, and the water it held jumped
# back in one frame (every wave of the bent corpus flattened: the worst frame-to-frame change 1.8-5.7x the
# undecayed result's on the Ocean seas, 1.0-2.6x eased; bench/RESULTS.md, nineteenth session). Equal thirds,
# not (1, 2, 1) / 4: the worst such change over the corpus, heights and renders, 2.76x -> 1.94x, and the bend's
# worst pop after it 3.64x -> 2.81x, the crests' place and roughness within 0.1 (twenty-sixth session)
EASE = 1 / 3
EASE_FINE = 1.0


def sea_travel(skeletons: dict, i: int, j: int) -> float:
    """The waves' shift along the rows from frame ``i`` to frame ``j`` (columns): the median over the waves in
    both frames (on 3 rows or more) of each one's :func:`crest_travel`; 0 when none is. ``skeletons``: wave id
    to ``(T, H)`` crest lines."""
    steps = [s for s in (crest_travel(lines, i, j, rows=3) for lines in skeletons.values()) if s is not None]
    return float(np.median(steps)) if steps else 0.0


def crest_travel(lines, i: int, j: int, *, rows: int = 1) -> float | None:
    """A crest's median shift along the rows from frame ``i`` to frame ``j`` (columns); None when it has fewer
    than ``rows`` rows in both. ``lines``: ``(T, H)``, NaN where it has none."""
    d = np.asarray(lines[j], np.float64) - np.asarray(lines[i], np.float64)
    d = d[np.isfinite(d)]
    return float(np.median(d)) if d.size >= rows else None


def eased_decay(height: np.ndarray, ratio: float, here: Change | None, before=None, after=None) -> np.ndarray:
    """One frame of a shot decayed by ``ratio``, its change eased into the neighbouring frames'.

    ``here``: the frame's :func:`decay_change`; ``before``, ``after``: ``(change, step)`` of the frames either
    side (``step`` the sea's travel from there to here in columns, :func:`sea_travel`), or None where there is
    none (past the shot's ends, or a frame that does not decay): this frame's own change stands in. A neighbour
    whose change is None changes nothing, so a wave that is gone fades out over two frames.
    """
    if ratio >= 1.0:
        return height
    sides = [side for side in (before, after) if side is not None]
    own = np.zeros(height.shape, np.float32) if here is None else here.values
    changes = [own] + [np.zeros_like(own) if c is None else c.values for c, _ in sides]
    reach = max([abs(step) for _, step in sides], default=0.0)
    box = bbox(np.logical_or.reduce([c != 0 for c in changes]), 2 + int(np.ceil(reach)) + int(np.ceil(4 * EASE_FINE)))
    if box is None:
        return height
    win = (slice(box[0], box[1]), slice(box[2], box[3]))
    mixed = own[win].copy()
    for change, (_, step) in zip(changes[1:], sides):
        theirs = change[win]
        if step:  # moved on as far as the sea travelled
            theirs = _moved_along_rows(theirs, step)
        mixed += np.float32(EASE) * ndi.gaussian_filter(theirs - own[win], EASE_FINE, mode="nearest")
    # a dry beach stays as it is, whatever the neighbours' changes bring onto it: the frame's own dry cells and
    # a plateau found on the window itself, wherever any of the three frames has one
    if here is not None and here.dry is not None:
        mixed[here.dry[win]] = 0.0
    if any(c is not None and c.dry is not None for c, _ in sides) or (here is None and sides):
        mixed[plateau(height[win], min_area=SkeletonParams().resolved(height.shape)[1])] = 0.0
    out = height.copy()
    out[win] = height[win] + np.float32(1.0 - ratio) * mixed
    return out


def _moved_along_rows(a: np.ndarray, step: float) -> np.ndarray:
    """``a`` moved ``step`` columns along its rows (towards higher columns, linearly between two), its edge
    column carried on where it comes in from past the edge.

    (This frame's own change stood in there: the ease stopped dead at the grid's side, and where a wave entered
    through it the flattened sea curled down in the last cells, |Laplacian| 2.3x the sea's on the TMA 144²
    render.)
    """
    k = int(np.floor(step))
    f = np.float32(step - k)
    pad = abs(k) + 1
    padded = np.pad(a, ((0, 0), (pad, pad)), mode="edge")
    w = a.shape[1]
    out = padded[:, pad - k : pad - k + w]
    return out if f == 0 else (1 - f) * out + f * padded[:, pad - k - 1 : pad - k - 1 + w]


def decayed_frame(i: int, heights, labels, skeletons: dict, params: DecayParams, *, changes=None) -> np.ndarray:
    """Frame ``i`` of a shot after the decay: ``(H, W)`` float32.

    ``heights``, ``labels``: the shot's ``(T, H, W)`` heights and wave ids, read frame by frame; ``skeletons``:
    wave id to ``(T, H)`` crest lines. ``changes``, optional: a callable ``j -> decay_change`` for frame ``j``
    (a :class:`ChangeCache`), in place of computing them here. A ``params.grow`` of None is measured on the
    shot (:func:`resolved`) at each call: pass the resolved params (a run's ``SynthResult.decay``) for a shot's
    frames.
    """
    params = resolved(params, heights, labels, skeletons)

    def change(j):
        return decay_change(np.asarray(heights[j]), np.asarray(labels[j]), {w: s[j] for w, s in skeletons.items()},
                            params)

    return eased_frame(i, len(heights), np.asarray(heights[i]), changes or change, skeletons, params)


def eased_frame(i: int, n: int, height: np.ndarray, change, skeletons: dict, params: DecayParams) -> np.ndarray:
    """Frame ``i`` of an ``n``-frame shot after the decay, from ``height`` (the frame) and ``change`` (a callable
    ``j -> decay_change`` of frame ``j``, asked only for this frame and its neighbours that decay)."""
    ratio = ratio_at(i, params)
    if ratio >= 1.0:
        return height
    sides = [(change(j), sea_travel(skeletons, j, i)) if 0 <= j < n and ratio_at(j, params) < 1.0 else None
             for j in (i - 1, i + 1)]
    return eased_decay(height, ratio, change(i), *sides)


class ChangeCache:
    """``cache(j)``: frame ``j``'s :func:`decay_change`, made once by ``compute(j)`` and kept for the last
    ``keep`` frames asked for (a frame's neighbours read it too); safe across threads (a change may be made
    twice at once, never a different one)."""

    def __init__(self, compute, keep: int = 8):
        self._compute, self._keep = compute, keep
        self._kept: dict = {}
        self._lock = threading.Lock()

    def __call__(self, j: int):
        with self._lock:
            if j in self._kept:
                return self._kept[j]
        change = self._compute(j)
        with self._lock:
            self._kept[j] = change
            while len(self._kept) > self._keep:
                del self._kept[next(iter(self._kept))]  # the oldest first
        return change


def decay_parts(height, labels, skeletons, ratio, params) -> DecayParts | None:
    """The decay of one frame, in parts (see :class:`DecayParts`); None when nothing changes."""
    if ratio >= 1.0 or not labels.any():
        return None
    ids = [w for w in np.flatnonzero(np.bincount(labels.ravel())) if w > 0 and w in skeletons]
    if not ids:
        return None
    # unresolved (a frame decayed on its own, decay_frame): the skirt is measured on this frame alone; a run, and
    # decayed_frame, measure it once on the whole shot
    params = resolved(params, height[None], labels[None], {w: np.asarray(s)[None] for w, s in skeletons.items()})
    rows, cols = height.shape
    lines = {w: _line_cells(skeletons[w], cols) for w in ids}
    ys, xs = np.nonzero(labels)
    ys = np.concatenate([ys] + [r for r, _ in lines.values()])
    xs = np.concatenate([xs] + [c for _, c in lines.values()])
    # the weight reaches grow + ring cells from a wave (and the smoothing of its edge a little further); the base
    # split needs 3 sigma_base more of untouched water for the Gaussian not to see the box's edge
    pad = int(np.ceil(params.grow + params.ring + SOFT_SMOOTH + 3 * params.sigma_base)) + 2
    r0, r1 = max(ys.min() - pad, 0), min(ys.max() + pad + 1, rows)
    c0, c1 = max(xs.min() - pad, 0), min(xs.max() + pad + 1, cols)
    box = (slice(r0, r1), slice(c0, c1))
    base, detail = split(height[box], params.sigma_base)
    new_detail = detail.copy()
    lab = labels[box]
    # a cell follows the waves down by 1 - prod(1 - weight): the larger of two weights has a kink where they
    # cross, a crease all down the trough between two waves whose skirts meet there (every wave of the TMA 144²
    # render flattened: |Laplacian| spike 4.3x the sea's, 2.3x with the product)
    stays = np.ones_like(base)
    # where waves' skirts overlap, their levels and crest profiles are blended by their weights: the stronger
    # one deciding switched from one ring level to the other where the weights cross, a step all along the
    # line two waves meet on (every wave of a JONSWAP render flattened: |Laplacian| spike 32x the sea's)
    total = np.zeros_like(base)
    level_sum = np.zeros_like(base)
    profile_sum = np.zeros_like(base)
    for w in ids:
        # the wave is its mask and its crest line: on a dying or breaking crest the mask keeps only patches of
        # a crest the line still follows (coastal run: a fifth of its rows), and the rest stood up undecayed
        core = lab == w
        lr, lc = lines[w]
        inside = (lr >= r0) & (lr < r1) & (lc >= c0) & (lc < c1)
        core[lr[inside] - r0, lc[inside] - c0] = True
        line = np.asarray(skeletons[w][r0:r1], np.float64) - c0
        others = (lab > 0) & ~core
        for part, part_line in _line_parts(core, line):
            # (a stretch's ring may lie on the wave's other stretches' crests as well)
            _add_wave(part, part_line, base, detail, params, (stays, total, level_sum, profile_sum),
                      others | (core & ~part))
    # (where every weight has underflowed, far across a narrow wave's crest, nothing moves: no level is needed)
    reached = total > np.float32(1e-12)
    weight = 1 - stays
    level = np.divide(level_sum, total, out=base.copy(), where=reached)
    new_detail -= np.divide(profile_sum, total, out=np.zeros_like(base), where=reached) * np.float32(1.0 - ratio)
    # eq. 16 per cell: every cell of a wave moves (1 - ratio) of its way to its h_end; at the crest this is the
    # paper's h_diff, elsewhere it never overshoots h_end, so eq. 19-20's clamp holds by construction and the
    # trough in front of the crest rises as the crest falls (no dark line is left behind)
    new_base = base - weight * (base - level) * np.float32(1.0 - ratio)
    return DecayParts(box, base, detail, weight, level, new_base.astype(np.float32), new_detail)


def _add_wave(core, crest, base, detail, params, sums, others=None) -> None:
    """One wave's (or one stretch of its crest's) weight, level and crest profile, added to ``sums`` in place.

    ``core``: ``(h, w)`` bool, the wave's cells on the decay's box; ``crest``: ``(h,)`` its crest column per
    row on the box, NaN where absent; ``others``: ``(h, w)`` bool or None, the other waves' cells.
    """
    stays, total, level_sum, profile_sum = sums
    wbox = bbox(core, params.grow + params.ring + 2)
    if wbox is None:
        return
    y0, y1, x0, x1 = wbox
    sub = (slice(y0, y1), slice(x0, x1))
    # one distance map gives the grown mask (the wave's skirt), the ring around it and the feather
    dist = ndi.distance_transform_edt(~core[sub]).astype(np.float32)
    mask = dist <= params.grow
    ring = (dist <= params.grow + params.ring) & ~mask
    crest = crest[y0:y1]
    ok = ~np.isnan(crest)
    if not ring.any() or not ok.any():
        return
    crest = np.where(ok, crest, np.interp(np.arange(crest.size), np.flatnonzero(ok), crest[ok]))
    # the distance across the crest, square to it: counted along the row, a crest that leans far over (5
    # columns a row) is as far from a cell on the next row as its whole width, and the flattened wave kept a
    # groove along each row there (JONSWAP 256²: |Laplacian| 2.0x the sea's)
    lean = ndi.gaussian_filter1d(np.gradient(crest) if crest.size > 1 else np.zeros(1), LEAN_SMOOTH, mode="nearest")
    square = (1.0 / np.sqrt(1.0 + lean * lean)).astype(np.float32)[:, None]
    width = mask.sum(axis=1)
    sigma = params.sigma if params.sigma is not None else max(float(np.median((width * square[:, 0])[width > 0])),
                                                                1.0)
    across = (np.arange(x0, x1, dtype=np.float32)[None, :] - crest[:, None].astype(np.float32)) * square
    # the level is the water's around the wave, not the next waves': on a crowded sea the ring lies on their
    # crests, and a wave decayed towards a neighbour's crest while that one was flattened (every wave of the
    # TMA 144² render flattened: the level turned 0.6 within a few cells, |Laplacian| 2.2x the sea's, 1.6x now)
    # (a ring with less than RING_CLEAR of it clear keeps them all, and between one and two RING_CLEAR the two
    # levels are blended: a hard switch from one frame to the next would be a pop)
    use = 0.0
    if others is not None:
        clear = ring & ~others[sub]
        share = float(clear.sum()) / float(ring.sum())
        use = min(max((share - RING_CLEAR) / RING_CLEAR, 0.0), 1.0)
    # (the whole ring's level only where it counts: most rings are clear enough for the clear part's alone)
    h_end = _ring_level(base[sub], ring, across) if use < 1.0 else None  # eq. 15
    if use > 0:
        clear_level = _ring_level(base[sub], clear, across, half=_half_width(ring, across))
        h_end = clear_level if h_end is None else use * clear_level + (1 - use) * h_end
    # the weight falls smoothly (C1) from the grown mask's inner half to the ring's outer edge: a decay that
    # stopped within a few cells left a crease all round the flattened wave
    reach = np.float32(0.5 * params.grow + params.ring)
    u = np.clip((np.float32(params.grow + params.ring) - dist) / max(reach, np.float32(1.0)), 0, 1)
    soft = u * u * (3 - 2 * u)
    # the distance to a mask with a notch (a crest's broken end, two arms) has creases where the nearest
    # mask cell jumps from one arm to the other; flattened, the wave kept them as sharp lines
    soft = ndi.uniform_filter(soft, 2 * SOFT_SMOOTH + 1, mode="nearest")
    wgt = soft * np.exp(-(across * across) / np.float32(2 * sigma * sigma))  # eq. 17-18
    stays[sub] *= 1 - wgt
    total[sub] += wgt
    level_sum[sub] += wgt * h_end
    reach = int(np.ceil(PROFILE_REACH * params.sigma_base))
    # over every cell the weight reaches: cut at the grown mask, the taken profile left a step round its end
    shape = _crest_profile(detail[sub], across, soft > 0, reach=reach, along=PROFILE_ALONG)
    profile_sum[sub] += wgt * shape * soft


def _line_parts(core, line):
    """The stretches of a wave's crest line between its jumps, each with the wave's cells nearest to it:
    ``[(core, line), ...]`` (one entry when the line never jumps).

    A crest line that jumps sideways from one row to the next (two en-echelon crests in one mask, a crest and
    the part that broke off it) gave every cell's distance across the crest a step there, and the flattened
    wave a crease along the row (the TMA 256² render: 35 cells, |Laplacian| spike 4.8x the sea's). Each
    stretch decays as a wave of its own, blended with the others where their skirts overlap.
    """
    rows = np.flatnonzero(np.isfinite(line))
    if rows.size < 2:
        return [(core, line)]
    cuts = np.flatnonzero(np.abs(np.diff(line[rows])) > LINE_JUMP * np.diff(rows)) + 1
    if not cuts.size:
        return [(core, line)]
    stretch = np.zeros(core.shape, np.int32)  # which stretch each line cell belongs to (1-based)
    cols = np.clip(np.rint(line[rows]).astype(np.int64), 0, core.shape[1] - 1)
    for k, part in enumerate(np.split(np.arange(rows.size), cuts), start=1):
        stretch[rows[part], cols[part]] = k
    _, (iy, ix) = ndi.distance_transform_edt(stretch == 0, return_indices=True)
    nearest = stretch[iy, ix]
    parts = []
    for k, part in enumerate(np.split(rows, cuts), start=1):
        own = np.full(line.shape, np.nan)
        own[part] = line[part]
        parts.append((core & (nearest == k), own))
    return parts


def _line_cells(line, cols: int):
    """``(rows, cols)`` int arrays of the cells a crest line (column per row, NaN where absent) passes."""
    rows = np.flatnonzero(np.isfinite(line))
    return rows, np.clip(np.rint(np.asarray(line)[rows]).astype(np.int64), 0, cols - 1)


def _half_width(ring, across) -> float:
    """A wave's half-width across its crest: the farthest ring cell's distance (at least 1)."""
    return max(float(np.abs(across[ring]).max()) if ring.any() else 1.0, 1.0)


def _ring_level(base, ring, across, smooth: float | None = None, *, half: float | None = None):
    """The level a wave decays to (eq. 15), taken per row and per side of the crest and blended across it.

    One mean over the whole ring flattens the wave to a plane, a plateau on a sea that slopes or swells
    around it; the ring's own level on each row, in front of and behind the crest, smoothed along the crest (over
    ``smooth`` rows, Gaussian sigma; None: :data:`LEVEL_ALONG`) and blended linearly between the two sides, meets
    the water around the wave everywhere.
    """
    smooth = LEVEL_ALONG if smooth is None else smooth
    sides = [ring & side for side in (across < 0, across >= 0)]
    # the two sides' ring sums and counts, smoothed along the rows in one pass
    stacked = np.stack([np.where(cells, base, 0).sum(axis=1, dtype=np.float64) for cells in sides]
                       + [cells.sum(axis=1).astype(np.float64) for cells in sides])
    stacked = ndi.gaussian_filter1d(stacked, smooth, axis=1, mode="nearest")
    levels, trust = [], []
    for num, den in zip(stacked[:2], stacked[2:]):
        levels.append(num / np.maximum(den, 1e-9))
        # a side with few ring cells near a row (the grid's edge, the crest's end) hands over to the other side
        # gradually: switching where it runs out put a step in the level, a crease across the decayed wave
        # (over as many rows as the smoothing spans: trusted in full from half the side's usual cell count)
        usual = float(np.median(den[den > 1e-3])) if np.any(den > 1e-3) else 1.0
        trust.append(np.clip(den / max(0.5 * usual, 1.0), 0.0, 1.0))
    (back, front), (wb, wf) = levels, trust
    whole = float(base[ring].mean())
    back_or_whole = wb * back + (1 - wb) * whole
    front_or_whole = wf * front + (1 - wf) * whole
    back, front = wb * back + (1 - wb) * front_or_whole, wf * front + (1 - wf) * back_or_whole
    # the blend runs across the crest over the wave's half-width, from the back's level to the front's
    half = _half_width(ring, across) if half is None else half
    t = np.clip(0.5 + across / np.float32(2 * half), 0, 1)
    # smoothed again after the hand-over: where the ring bends round the crest's end its two sides change fast
    # from row to row, and a kink in the level is a crease in the flattened wave
    back, front = ndi.gaussian_filter1d(np.stack([back, front]), smooth, axis=1, mode="nearest")
    return (back[:, None] + t * (front - back)[:, None]).astype(np.float32)


def _crest_profile(detail, across, mask, reach: int = 3, along: float | None = None):
    """The detail the rows near each row share at the same distance from the crest (the wave's own shape).

    The detail of eq. 14 also holds the crest's sharp tip and the curvature of its faces, the same from row to
    row; left in, a flattened wave would leave ridges and grooves behind, parallel to the crest. Averaged along
    the crest the sea's random texture cancels out and the wave's own profile remains, so only that shared part
    is taken away with the wave. ``along`` (Gaussian sigma in rows) makes the average local, for a crest whose
    profile changes along its length; None averages over the whole crest.
    """
    offset = np.rint(across).astype(np.int64)
    near = mask & (np.abs(offset) <= reach)
    if not near.any():
        return np.zeros_like(detail)
    bins = 2 * reach + 1
    rows = np.broadcast_to(np.arange(detail.shape[0])[:, None], detail.shape)
    idx = rows[near] * bins + offset[near] + reach
    sums = np.bincount(idx, weights=detail[near], minlength=detail.shape[0] * bins).reshape(-1, bins)
    counts = np.bincount(idx, minlength=detail.shape[0] * bins).reshape(-1, bins).astype(np.float64)
    if along is None:
        sums, counts = sums.sum(axis=0, keepdims=True), counts.sum(axis=0, keepdims=True)
    else:
        # (the grid's first and last rows are not the crest's ends: "nearest", or they would count half)
        sums, counts = ndi.gaussian_filter1d(np.stack([sums, counts]), along, axis=1, mode="nearest")
    profile = np.where(counts > 0.1, sums / np.maximum(counts, 1e-9), 0.0)
    # read back at each cell's own distance, linearly between the bins and tapered to 0 at the reach: taking
    # the nearest bin put a small step along the crest wherever the rounding flips (a crease down the middle)
    profile[:, [0, -1]] = 0.0
    pos = np.clip(across[near] + reach, 0, bins - 1)
    lo = np.minimum(np.floor(pos).astype(np.int64), bins - 2)
    u = pos - lo
    r = rows[near] if along is not None else np.zeros(int(near.sum()), np.int64)
    # and eased out over the reach's outer half: a profile that still had relief a cell before the reach and
    # fell to 0 within that cell left a crease either side of the flattened crest (TMA 256² render: 2.2x spike)
    t = np.clip((np.abs(across[near]) - 0.5 * reach) / (0.5 * reach), 0.0, 1.0)
    taper = 1.0 - t * t * (3.0 - 2.0 * t)
    out = np.zeros_like(detail)
    out[near] = (taper * ((1 - u) * profile[r, lo] + u * profile[r, lo + 1])).astype(np.float32)
    return out


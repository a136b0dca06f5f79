"""Wave masks and crest skeletons (paper §3.2, eq. 2–5).

The mask follows the marker-controlled recipe of the paper: opening by reconstruction (eq. 2), closing by
reconstruction (eq. 3), then the regional maxima of the result taken with a dynamic ``h`` (eq. 4). Each
connected region is one wave. Its skeleton is the thinned mask reduced to its longest path, then to one
sub-pixel column per row, refined to the height maximum of the crest near the thinned line.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage as ndi
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from skimage import morphology

from .errors import SwellCancelled, SwellInputError
from .frames import CrestLines, LazyFrames, ReadAhead, worker_pool
from .heightfield import validate_land
from .morph import bbox

EIGHT = np.ones((3, 3), bool)
CREST_HALF = 0.4  # a mask cell is at least this far up from its local trough to its local crest
FLAT = 1e-6  # a 3x3 window whose heights vary less than this share of the frame's range is a plateau (dry land)


@dataclass
class SkeletonParams:
    """Settings of the mask and skeleton stage.

    Attributes
    ----------
    radius : int or None
        Disk radius of the structuring element of eq. 2–3 in cells; None scales 4 px per 288 rows of grid.
    h : float
        Dynamic of the regional maxima (eq. 4), in units of the local wave height (the range between the
        troughs and crests within one wavelength), in (0, 1].
    level : float
        Fraction of ``h`` a cell's dome must reach to be in the mask, in (0, 1].
    min_area : int or None
        Smallest wave region in cells; None scales 0.2% of the grid.
    downsample : int
        Work at up to 1/downsample resolution for the morphology (1 = full; never below 72 cells across).
    calm : float
        Water whose local wave height is below this share of the frame's holds no crest (ripples on calm water
        are not waves), in [0, 1).
    max_gap : int
        Frames a crest may go unseen (merged with a neighbour, broken up) and still keep its id.
    """

    radius: int | None = None
    h: float = 0.6
    level: float = 0.35
    min_area: int | None = None
    downsample: int = 4
    calm: float = 0.25
    max_gap: int = 2

    def resolved(self, shape):
        rows, cols = shape
        radius = self.radius if self.radius is not None else max(2, round(4 * min(rows, cols) / 288))
        min_area = self.min_area if self.min_area is not None else max(8, int(0.002 * rows * cols))
        if radius < 1:
            raise SwellInputError(f"skeleton radius must be >= 1 cell, got {radius}")
        if not 0 < self.h <= 1:
            raise SwellInputError(f"skeleton h must be in (0, 1], got {self.h}")
        if not 0 < self.level <= 1:
            raise SwellInputError(f"skeleton level must be in (0, 1], got {self.level}")
        if self.downsample not in (1, 2, 4):
            raise SwellInputError(f"skeleton downsample must be 1, 2 or 4, got {self.downsample}")
        if not 0 <= self.calm < 1:
            raise SwellInputError(f"skeleton calm must be in [0, 1), got {self.calm}")
        if self.max_gap < 0:
            raise SwellInputError(f"skeleton max_gap must be >= 0, got {self.max_gap}")
        return radius, min_area


@dataclass
class SkeletonResult:
    """Masks, tracked labels and skeletons of a sequence.

    Attributes
    ----------
    masks : (T, H, W) ndarray of bool
        All waves (``labels > 0``, worked out when asked for, not stored).
    labels : (T, H, W) ndarray of uint8, uint16 or int32
        0 = no wave, else the tracked wave id (1, 2, ...).
    skeletons : dict of int to (T, H) ndarray of float64
        Crest column per row of each wave id, NaN where the wave is absent.
    primary : int
        Id of the primary wave (the largest at its first frame); 0 if no wave was found.
    spacing : float or None
        The sea's dominant crest spacing in cells (:func:`wavelength`); None when not measured.
    """

    labels: np.ndarray
    skeletons: dict = field(default_factory=dict)
    primary: int = 0
    spacing: float | None = None

    @property
    def masks(self) -> np.ndarray:
        return self.labels > 0

    @property
    def primary_skeleton(self) -> np.ndarray:
        """``(T, H)`` crest columns of the primary wave, all NaN when there is none."""
        t, h, _ = self.labels.shape
        return self.skeletons.get(self.primary, np.full((t, h), np.nan))

    def frames_of(self, wave: int) -> np.ndarray:
        """Frame indices where ``wave`` has a crest line."""
        sk = self.skeletons.get(wave)
        return np.zeros(0, np.int64) if sk is None else np.flatnonzero(~np.isnan(sk).all(axis=1))


def normalise(frame: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """Map a frame to [0, 1] by its 1st and 99.9th percentiles (robust to a few spikes), on ``valid`` cells."""
    sample = frame if valid is None or not valid.any() else frame[valid]
    lo, hi = np.percentile(sample, (1.0, 99.9))
    if hi - lo < 1e-9:
        return np.zeros(frame.shape, np.float32)
    return np.clip((frame - lo) / (hi - lo), 0.0, 1.0).astype(np.float32)


def plateau(frame: np.ndarray, *, min_area: int) -> np.ndarray:
    """Dry land stored as a constant height: connected areas of at least ``min_area`` cells where it is flat.

    Water always moves a little; a model that stores its dry cells at one height leaves an exactly flat area.
    """
    span = float(np.ptp(frame))
    if span <= 0:
        return np.zeros(frame.shape, bool)
    # water almost never has two equal neighbours: count those first, and only look for areas if there are many
    if np.count_nonzero(np.abs(np.diff(frame, axis=1)) <= FLAT * span) < min_area:
        return np.zeros(frame.shape, bool)
    flat = (ndi.maximum_filter(frame, 3) - ndi.minimum_filter(frame, 3)) <= FLAT * span
    if not flat.any():
        return flat
    # a cell whose whole 3x3 window is flat has only plateau cells around it: growing by one takes in the rim
    return ndi.binary_dilation(morphology.remove_small_objects(flat, max_size=min_area - 1, connectivity=2), EIGHT)


def wavelength(images: np.ndarray, valid: np.ndarray | None = None) -> float:
    """The dominant crest spacing along ``x`` in cells: the peak of the rows' mean power spectrum.

    Wavelengths longer than half the grid are not counted (a slope or a swell that does not repeat within the
    frame says nothing about the crest spacing).
    """
    frames = np.asarray(images[: min(len(images), 4)], np.float32)
    cols = frames.shape[-1]
    if valid is not None:
        fill = np.array([np.median(f[v]) if v.any() else 0.0 for f, v in zip(frames, valid[: len(frames)])],
                        np.float32)
        frames = np.where(valid[: len(frames)], frames, fill[:, None, None])
    rows = frames.reshape(-1, cols)
    rows = (rows - rows.mean(axis=1, keepdims=True)) * np.hanning(cols).astype(np.float32)
    power = (np.abs(np.fft.rfft(rows, axis=1)) ** 2).mean(axis=0)
    k = np.arange(power.size)
    usable = k >= 2
    if not usable.any() or not power[usable].any():
        return float(cols)
    return float(cols / k[usable][np.argmax(power[usable])])


def slope_direction(images, dry=None, *, samples: int = 8) -> tuple[float, float]:
    """``(angle, coherence)``: the sea's dominant slope direction, in degrees from the grid's ``x`` axis folded
    into [0, 90] (the way the crests face, so the way the sea travels), and how much of the slope lies along it,
    in [0, 1] (0: no direction stands out).

    From the structure tensor of the slopes of ``samples`` frames spread over the shot, one frame at a time.
    Each frame's mean slope (a tilt of the whole surface) is taken off, and the slopes are smoothed over 2 cells
    first (fine chop weighs as the square of its wavenumber); ``dry``, ``(T, H, W)`` or ``(H, W)`` bool or None:
    cells left out, with 2 cells of their rim (a beach's step is no crest).

    ``images``: ``(T, H, W)`` heights, any sequence whose frames index as arrays.
    """
    n = len(images)
    jxx = jyy = jxy = 0.0
    for i in np.unique(np.rint(np.linspace(0, n - 1, min(n, samples))).astype(np.int64)):
        frame = ndi.gaussian_filter(np.asarray(images[i], np.float32), 2.0, mode="nearest")
        gy, gx = np.gradient(frame)
        if dry is not None:
            wet = ~ndi.binary_dilation(np.asarray(dry[i] if np.ndim(dry) == 3 else dry, bool), iterations=2)
            gy, gx = gy[wet], gx[wet]
        if gx.size == 0:
            continue
        gx, gy = gx - gx.mean(), gy - gy.mean()
        jxx, jyy, jxy = jxx + float(np.dot(gx.ravel(), gx.ravel())), jyy + float(np.dot(gy.ravel(), gy.ravel())), \
            jxy + float(np.dot(gx.ravel(), gy.ravel()))
    total = jxx + jyy
    if total <= 0:
        return 0.0, 0.0
    angle = abs(0.5 * float(np.degrees(np.arctan2(2 * jxy, jxx - jyy))))
    return angle, float(np.hypot(jxx - jyy, 2 * jxy) / total)


def wave_mask(image: np.ndarray, *, radius: int, h: float = 0.6, level: float = 0.5, window: float | None = None,
              valid: np.ndarray | None = None, calm: float = 0.25) -> np.ndarray:
    """The wave mask of one gray frame (paper eq. 2–4), with the dynamic ``h`` taken locally.

    Eq. 2–3 filter the frame (opening then closing by reconstruction). Eq. 4's regional maxima are then taken
    on the frame normalised by its local wave height, the range between the lowest and the highest cell within
    ``window`` cells (about one wavelength): a sea with many crests of different heights gives every crest its
    own dome, where one ``h`` for the whole frame would merge the low ones or lose them.

    Parameters
    ----------
    image : (H, W) ndarray of float
        Gray frame in [0, 1], crests bright.
    radius : int
        Radius of the disk ``B`` in cells.
    h : float
        Dynamic of the regional maxima, in units of the local wave height.
    level : float
        A cell belongs to the mask when its h-dome reaches ``level * h``.
    window : float, optional
        Side of the local window in cells; None: a quarter of the smaller grid side.
    valid : (H, W) ndarray of bool, optional
        Water cells; the others (dry land) are never in the mask and do not count as crest or trough.
    calm : float
        Where the local wave height is below this share of the frame's, there is no crest.

    Returns
    -------
    (H, W) ndarray of bool
    """
    img = np.asarray(image, np.float32)
    if img.ndim != 2:
        raise SwellInputError(f"wave_mask needs a 2-D frame, got shape {img.shape}")
    valid = np.ones(img.shape, bool) if valid is None else valid
    if not valid.any() or np.ptp(img[valid]) < 1e-6:
        return np.zeros(img.shape, bool)
    low = np.float32(np.percentile(img[valid], 5))
    img = np.where(valid, img, low)  # land reads as a trough: it neither stands out nor joins a crest
    disk = morphology.disk(radius)
    opened = morphology.reconstruction(ndi.grey_erosion(img, footprint=disk), img, method="dilation")
    dilated = ndi.grey_dilation(opened, footprint=disk)
    closed = 1.0 - morphology.reconstruction(1.0 - dilated, 1.0 - opened, method="dilation")
    size = max(3, int(round(window if window is not None else min(img.shape) / 4)))
    big = np.float32(np.inf)
    lo = ndi.minimum_filter(np.where(valid, closed, big), size=size)
    hi = ndi.maximum_filter(np.where(valid, closed, -big), size=size)
    lo = ndi.uniform_filter(np.where(np.isfinite(lo), lo, closed), size)
    hi = ndi.uniform_filter(np.where(np.isfinite(hi), hi, closed), size)
    bottom, top = np.percentile(closed[valid], (0.5, 99.5))
    span = float(top - bottom)
    local = np.maximum(hi - lo, max(calm * span, 1e-6))
    norm = np.clip((closed - lo) / local, 0.0, 1.0)
    dome = norm - morphology.reconstruction(norm - h, norm, method="dilation")
    return (dome >= level * h) & (norm >= CREST_HALF) & valid


def frame_masks(images: np.ndarray, params: SkeletonParams, *, land: np.ndarray | None = None,
                window: float | None = None) -> np.ndarray:
    """Masks ``(T, H, W)`` bool of every frame, small regions and dry land removed.

    ``land`` is ``(T, H, W)`` bool (True = dry) or None; ``window`` the local window of :func:`wave_mask`
    in full-resolution cells.
    """
    t, rows, cols = images.shape
    radius, min_area = params.resolved((rows, cols))
    # the coarse grid keeps at least 72 cells across, so small grids are not reduced to a few blobs
    f = max(1, min(params.downsample, min(rows, cols) // 72))
    out = np.zeros(images.shape, bool)
    for i in range(t):
        valid = np.ones((rows, cols), bool) if land is None else ~land[i]
        img = normalise(images[i], valid)
        if f > 1:
            small = _downsample(img, f)
            small_valid = _downsample(valid.astype(np.float32), f) > 0.5
            m = wave_mask(small, radius=max(1, round(radius / f)), h=params.h, level=params.level,
                          window=None if window is None else window / f, valid=small_valid, calm=params.calm)
            m = _upsample_mask(m, f, (rows, cols), img, small) & valid
        else:
            m = wave_mask(img, radius=radius, h=params.h, level=params.level, window=window, valid=valid,
                          calm=params.calm)
        out[i] = morphology.remove_small_objects(m, max_size=min_area - 1, connectivity=2) if m.any() else m
    return out


def _downsample(img, f):
    rows, cols = img.shape
    r, c = rows // f * f, cols // f * f
    small = img[:r, :c].reshape(r // f, f, c // f, f).mean(axis=(1, 3))
    return small.astype(np.float32)


def _upsample_mask(mask_small, f, shape, img, small):
    """Nearest upsampling of a coarse mask, with the edge refined at full resolution.

    A full-resolution cell joins the mask when its coarse cell is in it, or when it touches the coarse mask and
    is at least as bright as the coarse mask's dimmest cell next to it (so the border is not blocky, and a low
    crest's edge is judged against that crest, not against the frame's highest).
    """
    rows, cols = shape
    big = np.zeros(shape, bool)
    up = np.repeat(np.repeat(mask_small, f, axis=0), f, axis=1)
    big[: up.shape[0], : up.shape[1]] = up
    if not big.any():
        return big
    edge = ndi.binary_dilation(big, EIGHT, iterations=f) & ~big
    # the edge reaches f cells past the coarse mask: one coarse cell, so a 5-cell window at the coarse level
    dimmest = ndi.minimum_filter(np.where(mask_small, small, np.inf), size=5)
    threshold = np.full(shape, np.inf, np.float32)
    threshold[: up.shape[0], : up.shape[1]] = np.repeat(np.repeat(dimmest, f, axis=0), f, axis=1)
    return big | (edge & (img >= threshold))


def label_frame(mask: np.ndarray) -> tuple[np.ndarray, int]:
    """8-connected labels of one mask."""
    lab, n = ndi.label(mask, structure=EIGHT)
    return lab.astype(np.int32), n


def row_centres(lab: np.ndarray, n: int) -> np.ndarray:
    """``(n + 1, H)`` mean column of each region on each row, NaN where the region does not cross the row."""
    rows, cols = lab.shape
    flat = lab.astype(np.int64) * rows + np.arange(rows)[:, None]
    weights = np.broadcast_to(np.arange(cols, dtype=np.float64)[None, :], lab.shape)
    sums = np.bincount(flat.ravel(), weights=weights.ravel(), minlength=(n + 1) * rows).reshape(n + 1, rows)
    counts = np.bincount(flat.ravel(), minlength=(n + 1) * rows).reshape(n + 1, rows)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(counts > 0, sums / counts, np.nan)
    out[0] = np.nan
    return out


@dataclass
class _Track:
    line: np.ndarray  # (H,) crest centre per row when last seen
    last: int  # frame it was last seen
    speed: float | None = None  # cells per frame along x, None until measured


def _crest_distance(pred: np.ndarray, line: np.ndarray, *, min_shared: int = 3) -> float:
    """Median |column difference| over the rows two crest lines share; inf when they share too few rows."""
    both = ~np.isnan(pred) & ~np.isnan(line)
    shared = int(both.sum())
    need = max(min_shared, int(0.3 * min(np.sum(~np.isnan(pred)), np.sum(~np.isnan(line)))))
    if shared < need:
        return np.inf
    return float(np.median(np.abs(pred[both] - line[both])))


# frames tracked backwards to split the first frame's regions that span several crests. A choppy sea's crests join
# in a network round its troughs (a held-out JONSWAP 196², choppiness 1.8: in frames 0-3 one region held every
# crest, 43-46% of the grid), and nothing split it: the tracker splits a region by the crests it predicts from the
# frame before, and the first frame has none. Tracked back from frame 7, where five crests are apart, frame 0 held
# six; the crest a run followed then stayed on its crest (it had jumped between three, +12.6, +43.1 and -12.0 cells)
SEED_FRAMES = 8


def track(masks: np.ndarray, *, gate: float | None = None, max_gap: int = 2, images: np.ndarray | None = None,
          out=None, heights: bool = False, seed_frames: int = SEED_FRAMES) -> np.ndarray:
    """Label the waves of every frame with ids that persist across frames.

    Each crest is predicted from its own measured speed along ``x`` (a new crest from the sea's median
    speed), then regions and predictions are paired by :func:`scipy.optimize.linear_sum_assignment` on the
    crest lines' distance plus a penalty for the predicted rows a region leaves uncovered, each pair's cost and
    each prediction's price for staying unmatched multiplied by the predicted crest's rows (a long crest's misfit
    weighs more than a short piece's); pairs farther apart
    than ``gate`` cells (half of it, at least 4, once a crest's own speed is known) are not the same crest. A
    crest that goes unseen (merged with a neighbour, broken up) keeps its id for ``max_gap`` frames; a part of
    a broken crest on rows its partner does not cover takes the same id. Ids of vanished waves are retired,
    never reused.

    Parameters
    ----------
    masks : (T, H, W) ndarray of bool
    gate : float, optional
        Largest distance in cells between a predicted crest and the region that continues it; None: half
        the crest spacing, estimated from the masks.
    max_gap : int
    images : (T, H, W) ndarray of float, optional
        The mask source (crests high). With it, a region that two or more predicted crests run through (crests
        that touched in this frame) is split between them along the valley of the image (a watershed from the
        predicted lines), so each crest keeps its id instead of one taking the whole region.

    out : writable (T, H, W) sequence of int32, optional
        Where the labels go (a store on disk, :class:`~swell_addon.frames.DiskFrames`); masks and images are
        then read one frame at a time, so that nothing of the whole sequence is held.
    heights : bool
        ``images`` are the heights (not a video's brightness): a part of a split region that holds no ridge of
        its own goes back to the crest it is the flank of (see :func:`split_merged`). The first frame's regions
        are then also split where the first ``seed_frames`` frames, tracked backwards, run two crests side by
        side through one of them (:func:`_first_frame_split`).
    seed_frames : int
        0 or 1: the first frame is not split so.

    Returns
    -------
    (T, H, W) ndarray of uint8, uint16 or int32: the smallest that holds every id (or ``out``)
    """
    from scipy.optimize import linear_sum_assignment

    # the (T, H, W) labels are the largest array after the heights; retired ids are never reused, so a long,
    # busy sea can outgrow a small type, and the whole array then moves up to the next
    labels = np.zeros(masks.shape, np.uint8) if out is None else out
    tracks: dict[int, _Track] = {}
    next_id = 1
    head, first = _first_frame_split(masks, images, gate=gate, max_gap=max_gap, heights=heights, seed=seed_frames)
    for t in range(masks.shape[0]):
        lab, n = label_frame(head[t] if t < len(head) else masks[t])
        if t == 0 and first is not None:
            lab, n = _split_by(lab, n, first, apart=gate)
        if n == 0:
            continue
        lines = row_centres(lab, n)
        live = [w for w, tr in tracks.items() if t - tr.last <= max_gap + 1]
        speeds = [tracks[w].speed for w in live if tracks[w].speed is not None]
        sea = float(np.median(speeds)) if speeds else 0.0
        limit = gate if gate is not None else _default_gate(lines[1:])
        ids = np.zeros(n + 1, np.int64)
        if live:
            preds = [tracks[w].line + (tracks[w].speed if tracks[w].speed is not None else sea) * (t - tracks[w].last)
                     for w in live]
            if images is not None:
                lab, n = split_merged(lab, n, preds, images[t], flanks=heights)
                lines = row_centres(lab, n)
                ids = np.zeros(n + 1, np.int64)
            cost = np.array([[_crest_distance(p, lines[j]) for j in range(1, n + 1)] for p in preds])
            # a crest whose own speed is known is predicted to within a few cells: one much farther off is
            # another crest it touched or that rose near it (a jump of half a wavelength in one frame)
            known = np.array([tracks[w].speed is not None for w in live])
            cost[known] = np.where(cost[known] <= max(4.0, 0.5 * limit), cost[known], np.inf)
            # of the pieces a crest may continue as, the one that covers more of its rows wins: a perfect match on a
            # short broken-off end would otherwise take the id and leave the rest of the crest a new wave
            covered = np.array([[_coverage(p, lines[j]) for j in range(1, n + 1)] for p in preds])
            pairs = np.where(cost <= limit, cost + 0.5 * limit * (1 - covered), np.inf)
            # a prediction may also stay unmatched, at the price of a pair at the gate with its best coverage: made
            # to match as many as it could, the assignment gave a crest's id to a branch of it 27 cells off so that
            # a small piece's prediction could take the crest itself (a Pierson-Moskowitz bake, 196², whose
            # spectral spacing reads 98 cells)
            admissible = np.where(cost <= limit, covered, 0.0)
            best = admissible.max(axis=1) if n else np.zeros(len(preds))
            alone = np.full((len(preds), len(preds)), np.inf)
            np.fill_diagonal(alone, limit + 0.5 * limit * (1 - best))
            # each crest's cost counts once per row it has: what is minimised is the misfit summed over crest rows.
            # Counted once per crest, a 42-row piece 5.5 cells off took a 144-row crest's continuation 0.5 cells
            # off, since leaving the piece unmatched cost more than moving the crest onto its own smaller part
            # (JONSWAP 256², the bent crest popped 4.0x the sea's own change as its rows sprang back). A forbidden
            # pair (inf) stays forbidden however long the crest; the diagonal of ``alone`` is finite, so there is
            # always an assignment
            size = np.maximum([np.sum(np.isfinite(p)) for p in preds], 1).astype(np.float64)[:, None]
            pairs, alone = pairs * size, alone * size
            rows_i, cols_j = linear_sum_assignment(np.hstack([pairs, alone]))
            inside = cols_j < n
            rows_i, cols_j = rows_i[inside], cols_j[inside]
            for i, j in zip(rows_i, cols_j):
                if cost[i, j] <= limit:
                    ids[j + 1] = live[i]
            # a broken crest: a part on rows its matched partner leaves free joins the same id
            for j in np.flatnonzero(ids[1:] == 0):
                for i in np.argsort(cost[:, j]):
                    if cost[i, j] > limit:
                        break
                    w = live[i]
                    if all(_overlap(lines[k], lines[j + 1]) <= 0.1 for k in np.flatnonzero(ids == w)):
                        ids[j + 1] = w
                        break
        for j in np.flatnonzero(ids[1:] == 0) + 1:
            ids[j] = next_id
            tracks[next_id] = _Track(lines[j].copy(), t, None)
            next_id += 1
        for w in set(int(v) for v in ids[1:]):
            parts = np.flatnonzero(ids == w)
            line = _merge_lines(lines[parts])
            tr = tracks[w]
            if tr.last < t:
                moved = np.nanmedian(line - tr.line) if np.any(~np.isnan(line) & ~np.isnan(tr.line)) else np.nan
                if np.isfinite(moved):
                    step = moved / (t - tr.last)
                    tr.speed = step if tr.speed is None else 0.5 * (tr.speed + step)
            tr.line, tr.last = line, t
        while out is None and next_id - 1 > np.iinfo(labels.dtype).max:
            labels = labels.astype(np.uint16 if labels.dtype == np.uint8 else np.int32)
        labels[t] = ids[lab]
    return labels


def _first_frame_split(masks, images, *, gate, max_gap, heights, seed):
    """The first ``seed`` masks (read once, kept) and the first frame's labels as the same frames tracked
    backwards give them (None when not worked out): a region of the first frame that spans several crests has
    no prediction to split it, but the crests that are apart a few frames later do.

    Only on the heights: the renders' lit patches, split so, gave the displaced JONSWAP render's bent crest a
    line off any crest in 3 frames of its bend, and TMA 256²'s render its crest on 0.49 of the curve's rows
    instead of 0.95 (bench/RESULTS.md)."""
    k = min(seed, masks.shape[0])
    if images is None or not heights or k < 2:
        return [], None
    head = [np.asarray(masks[i], bool) for i in range(k)]
    shape = head[0].shape
    # (read backwards frame by frame, as the tracker reads: no copy of the frames is stacked)
    back = track(LazyFrames(k, shape, bool, lambda i: head[k - 1 - i]), gate=gate, max_gap=max_gap,
                 heights=heights, seed_frames=0,
                 images=LazyFrames(k, shape, np.float32, lambda i: np.asarray(images[k - 1 - i])))
    return head, back[-1]


def _split_by(lab: np.ndarray, n: int, other: np.ndarray, *, apart: float | None) -> tuple[np.ndarray, int]:
    """``lab``'s ``n`` regions cut where ``other`` (labels of the same cells) runs two crests side by side through
    one of them, ``apart`` cells apart or more (None: :func:`_default_gate`'s): the new labels, numbered from 1,
    and their count. The other parts of a region (pieces of one crest, end to end) stay together, and no two
    regions are joined."""
    if apart is None:
        apart = _default_gate(row_centres(lab, n)[1:])
    out, count = np.zeros(lab.shape, np.int32), 0
    for j in range(1, n + 1):
        region = lab == j
        ids, sizes = np.unique(other[region], return_counts=True)
        groups: list[list] = []  # each a crest: parts of ``other`` no two of which lie side by side
        for w in ids[np.argsort(-sizes, kind="stable")]:
            part = region & (other == w)
            line = row_centres(part.astype(np.int32), 1)[1]
            for g in groups:
                if not any(_side_by_side(line, theirs, apart) for theirs, _ in g):
                    g.append((line, part))
                    break
            else:
                groups.append([(line, part)])
        for g in groups:
            count += 1
            for _, part in g:
                out[part] = count
    return out, count


def _side_by_side(a: np.ndarray, b: np.ndarray, apart: float) -> bool:
    """Whether two crest lines (a column per row) run beside each other, at least ``apart`` cells apart (median),
    over half the shorter one's rows or more (:func:`_overlap`): two crests, not two pieces of one."""
    if _overlap(a, b) < 0.5:
        return False
    both = np.isfinite(a) & np.isfinite(b)
    return bool(np.median(np.abs(a[both] - b[both])) >= apart)


def split_merged(lab: np.ndarray, n: int, preds: list, image: np.ndarray, *, min_rows: int = 8,
                 flanks: bool = False) -> tuple[np.ndarray, int]:
    """Split each region that two or more predicted crest lines run through, along the image's valleys.

    A predicted line runs through a region where, on at least ``min_rows`` rows (and a fifth of its own), the
    cell at its predicted column lies in the region. Those cells seed a watershed of ``-image`` inside the
    region, so the region's cells go to the crest whose ridge they drain to. With ``flanks`` (the image is the
    heights), a part that holds no ridge of its own goes to the part uphill of it: it is the other
    crest's flank, where a predicted crest that has died ran on (TMA 144², the Ocean modifier's displaced
    surface: a dying crest's id went on as slivers beside the crest that took its place, and the bend dragged
    them 38 cells onto the curve for 7 frames). Returns the new labels and count.
    """
    from skimage.segmentation import watershed

    rows, cols = lab.shape
    seeds = []
    for p in preds:
        r = np.flatnonzero(np.isfinite(p))
        c = np.rint(p[r]).astype(np.int64)
        inside = (c >= 0) & (c < cols)
        r, c = r[inside], c[inside]
        seeds.append((r, c, lab[r, c], max(min_rows, int(0.2 * np.sum(np.isfinite(p))))))
    out, next_label = lab, n
    for j in range(1, n + 1):
        through = [(r[hit == j], c[hit == j]) for r, c, hit, need in seeds if np.sum(hit == j) >= need]
        if len(through) < 2:
            continue
        if out is lab:
            out = lab.copy()
        region = lab == j
        r0, r1, c0, c1 = bbox(region, 1)
        sub = region[r0:r1, c0:c1]
        markers = np.zeros(sub.shape, np.int32)
        for k, (r, c) in enumerate(through, start=1):
            markers[r - r0, c - c0] = k
        img = np.asarray(image[r0:r1, c0:c1], np.float64)
        parts = watershed(-img, markers, mask=sub, connectivity=2)
        if flanks:
            parts = _flanks_merged(parts, img, len(through), edges=(c0 == 0, c1 == cols))
        view = out[r0:r1, c0:c1]
        kept = [k for k in range(1, len(through) + 1) if (parts == k).any()]
        for k in kept[1:]:  # the first part left keeps the region's label
            next_label += 1
            view[parts == k] = next_label
    return out, next_label


FLANK_RIDGE = 0.5  # a part whose highest cell tops its row neighbours on fewer of its rows than this is a flank


def _flanks_merged(parts, img, count, *, edges=(False, False)):
    """``parts`` (``(H, W)`` int, 1..``count``) with each flank (see :data:`FLANK_RIDGE`) given to the part
    uphill of its highest cells. ``edges``: whether the box's first and last columns are the grid's (a crest
    whose top lies there counts as a ridge; inside the grid the box has a column of margin)."""
    cols = parts.shape[1]
    for k in range(1, count + 1):
        cells = parts == k
        r = np.flatnonzero(cells.any(axis=1))
        if r.size == 0:
            continue
        masked = np.where(cells[r], img[r], -np.inf)
        c = np.argmax(masked, axis=1)
        left = np.where(c > 0, img[r, np.maximum(c - 1, 0)], -np.inf if edges[0] else np.inf)
        right = np.where(c < cols - 1, img[r, np.minimum(c + 1, cols - 1)], -np.inf if edges[1] else np.inf)
        top = img[r, c]
        ridge = (top >= left) & (top >= right)
        if ridge.mean() >= FLANK_RIDGE:
            continue
        # the neighbouring part on the uphill side of each row's top cell
        up = np.where(left > right, parts[r, np.maximum(c - 1, 0)], parts[r, np.minimum(c + 1, cols - 1)])
        up = up[(up > 0) & (up != k)]
        if up.size:
            parts[cells] = np.bincount(up).argmax()
    return parts


def _coverage(pred: np.ndarray, line: np.ndarray) -> float:
    """The share of a predicted crest's rows that ``line`` crosses."""
    rows = int(np.sum(~np.isnan(pred)))
    return float(np.sum(~np.isnan(pred) & ~np.isnan(line))) / rows if rows else 0.0


def _overlap(a: np.ndarray, b: np.ndarray) -> float:
    """The share of the shorter of two crest lines' rows that both cross (parts of one broken crest barely do)."""
    shorter = min(int(np.sum(~np.isnan(a))), int(np.sum(~np.isnan(b))))
    return float(np.sum(~np.isnan(a) & ~np.isnan(b))) / shorter if shorter else 0.0


def _merge_lines(lines: np.ndarray) -> np.ndarray:
    """One crest line from the parts of a broken crest (mean where parts share a row, NaN where none is)."""
    if len(lines) == 1:
        return lines[0]
    count = np.sum(~np.isnan(lines), axis=0)
    return np.where(count > 0, np.nansum(lines, axis=0) / np.maximum(count, 1), np.nan)


def _default_gate(lines: np.ndarray) -> float:
    """Half the median spacing between neighbouring crests of one frame (a crest cannot be nearer another)."""
    centres = np.sort(np.nanmedian(lines, axis=1)) if lines.size else np.zeros(0)
    centres = centres[np.isfinite(centres)]
    if centres.size < 2:
        return 12.0
    return float(max(4.0, 0.5 * np.median(np.diff(centres))))


def longest_path(skel: np.ndarray, *, along: float | None = None) -> np.ndarray:
    """The pixels of the longest path through a thinned mask, ``(N, 2)`` int (row, col), in path order.

    The skeleton is treated as a graph (8-neighbours, diagonal steps √2 long); its longest shortest path (two
    sweeps of Dijkstra, exact on trees) drops every side branch. With ``along``, a path's length is the rows
    it crosses instead, each step within a row counting ``along`` (> 0) of one.
    """
    if along is not None and not along > 0:
        raise ValueError(f"along must be > 0 (a step along a row has a length), got {along!r}")
    rr, cc = np.nonzero(skel)
    n = rr.size
    if n <= 2:
        return np.stack([rr, cc], axis=1)
    index = -np.ones(skel.shape, np.int64)
    index[rr, cc] = np.arange(n)
    src, dst, wgt = [], [], []
    rows, cols = skel.shape
    diagonal = 2**0.5 if along is None else 1.0
    for dr, dc, w in ((0, 1, 1.0 if along is None else along), (1, -1, diagonal), (1, 0, 1.0), (1, 1, diagonal)):
        r2, c2 = rr + dr, cc + dc
        ok = (r2 >= 0) & (r2 < rows) & (c2 >= 0) & (c2 < cols)
        j = np.full(n, -1)
        j[ok] = index[r2[ok], c2[ok]]
        has = j >= 0
        src.append(np.flatnonzero(has))
        dst.append(j[has])
        wgt.append(np.full(int(has.sum()), w))
    src, dst, wgt = np.concatenate(src), np.concatenate(dst), np.concatenate(wgt)
    graph = coo_matrix((wgt, (src, dst)), shape=(n, n)).tocsr()
    d0 = dijkstra(graph, directed=False, indices=int(np.argmin(rr)))
    d0[~np.isfinite(d0)] = -1
    a = int(np.argmax(d0))
    da, pred = dijkstra(graph, directed=False, indices=a, return_predecessors=True)
    da[~np.isfinite(da)] = -1
    b = int(np.argmax(da))
    path = [b]
    while path[-1] != a and pred[path[-1]] >= 0:
        path.append(int(pred[path[-1]]))
    path = np.array(path[::-1])
    return np.stack([rr[path], cc[path]], axis=1)


def skeleton_columns(
    region: np.ndarray, height: np.ndarray | None = None, *, search: int = 3, smooth: float = 2.0, climb: int = 0
) -> np.ndarray:
    """One crest column per row of one wave region (paper eq. 5, reduced to rows).

    Parameters
    ----------
    region : (H, W) ndarray of bool
        The wave's mask.
    height : (H, W) ndarray of float, optional
        A smooth field whose ridge is the crest (heights or gray frame). When given, each row's column is
        moved to the ridge's sub-pixel maximum within ``search`` cells of the thinned line.
    search : int
        Half-width of that search in cells.
    smooth : float
        Gaussian sigma in rows of the smoothing along the crest: a crest line is smooth along ``y``, while the
        surface detail moves the per-row maximum by a cell or so at random.
    climb : int
        Up to how many cells past ``search`` a row whose highest cell in the search is at its end goes on uphill,
        inside the mask (see :func:`refine_to_ridge`).

    Returns
    -------
    (H,) ndarray of float64
        Column per row, NaN on rows the wave does not cross.
    """
    parts, n = label_frame(region)
    if n > 1:  # a broken crest keeps one id (see track): each part gives its own rows
        lines = np.stack([_thinned_columns(parts == k, height, search, climb) for k in range(1, n + 1)])
        return smooth_along_rows(_merge_lines(lines), sigma=smooth)
    return smooth_along_rows(_thinned_columns(region, height, search, climb), sigma=smooth)


# (_path_across_rows) a longest path with more than ALONG_SHARE of its steps along a row runs along the rows: a
# digital line leaning L cells a row takes (L - 1) / L of its steps along them, so 0.25 is a lean of 1.33 (53°
# from the columns), past the steepest crest a bend takes (travel within 50° of x: 1.19 a row, 0.16). The path
# across the rows instead counts a step along a row as ALONG_A_ROW of one across.
ALONG_SHARE, ALONG_A_ROW = 0.25, 0.1


def _path_across_rows(skel: np.ndarray) -> np.ndarray:
    """The thinned mask's longest path (:func:`longest_path`), or, where that runs along the rows, the path
    across the most rows if it crosses more of them.

    A bend moves rows, so a crest line is a path across them: where two crests cross in an X, the longest path
    swapped from frame to frame between an arm across the rows and one along them (Phillips 144² at wave
    alignment 0: the crest line jumped, and the moved water popped 7.7x the input's change). The distinct rows
    each path covers decide, since counted along a path, a side branch it doubles back down counts twice.
    """
    path = longest_path(skel)
    if path.shape[0] < 3 or np.mean(np.diff(path[:, 0]) == 0) <= ALONG_SHARE:
        return path
    across = longest_path(skel, along=ALONG_A_ROW)
    return across if np.unique(across[:, 0]).size > np.unique(path[:, 0]).size else path


def _thinned_columns(region, height, search, climb=0):
    """One connected region's crest column per row: thinned, longest path, gaps filled, refined to the ridge."""
    rows, cols = region.shape
    out = np.full(rows, np.nan)
    if not region.any():
        return out
    r0, r1 = np.flatnonzero(region.any(axis=1))[[0, -1]]
    c0, c1 = np.flatnonzero(region.any(axis=0))[[0, -1]]
    box = region[r0 : r1 + 1, c0 : c1 + 1]
    path = _path_across_rows(morphology.skeletonize(box))
    if path.size == 0:
        return out
    sums = np.bincount(path[:, 0], weights=path[:, 1], minlength=box.shape[0])
    counts = np.bincount(path[:, 0], minlength=box.shape[0])
    hit = counts > 0
    out[r0 : r1 + 1][hit] = sums[hit] / counts[hit] + c0
    # The path may skip a row where it steps diagonally through a lean; fill single gaps by interpolation.
    covered = np.flatnonzero(~np.isnan(out))
    if covered.size >= 2:
        inner = np.arange(covered[0], covered[-1] + 1)
        out[inner] = np.interp(inner, covered, out[covered])
    if height is not None:
        out = refine_to_ridge(out, height, region, search=search, climb=climb)
    return out


def smooth_along_rows(columns: np.ndarray, *, sigma: float) -> np.ndarray:
    """NaN-aware Gaussian smoothing of a column-per-row line; NaN rows stay NaN."""
    if sigma <= 0:
        return columns
    ok = ~np.isnan(columns)
    if ok.sum() < 2:
        return columns
    filled = np.where(ok, columns, 0.0)
    num = ndi.gaussian_filter1d(filled, sigma, mode="nearest")
    den = ndi.gaussian_filter1d(ok.astype(np.float64), sigma, mode="nearest")
    out = np.full_like(columns, np.nan)
    out[ok] = num[ok] / den[ok]
    return out


def refine_to_ridge(columns: np.ndarray, height: np.ndarray, region: np.ndarray, *, search: int = 3,
                    climb: int = 0) -> np.ndarray:
    """Move each row's column to the sub-pixel crest of ``height`` within ``search`` cells, inside the mask.

    Where the highest cell within ``search`` is the search's last on ``CLIMB_ROWS`` rows in a row or more and
    a row still rises past it inside the mask, that row goes on uphill for up to ``climb`` more cells to the top
    (and is refined about it): a wide mask's middle can lie farther than ``search`` from its crest (a short crest
    on a long swell's flank, 8-14 cells), and the line, left at the search's end, was carried onto the curve that
    far from the crest.

    The crest of a swell is sharp and lopsided (steep front, long back), so a parabola through the top three
    samples leans half a cell towards the back. Instead the two flanks are taken as straight lines (through
    the samples one and two cells either side of the top) and the crest is where they meet; a parabola is the
    fallback where a flank is missing.
    """
    rows, cols = height.shape
    valid = np.flatnonzero(~np.isnan(columns))
    if valid.size == 0:
        return columns
    centre = np.rint(columns[valid]).astype(np.int64)
    offs = np.arange(-search - 2, search + 3)
    cc = np.clip(centre[:, None] + offs[None, :], 0, cols - 1)
    vals = height[valid[:, None], cc].astype(np.float64)
    inside = region[valid[:, None], cc] & (np.abs(offs) <= search)[None, :]
    k = np.argmax(np.where(inside, vals, -np.inf), axis=1)
    n = np.arange(valid.size)
    best = cc[n, k].astype(np.float64)
    at = lambda d: vals[n, np.clip(k + d, 0, offs.size - 1)]  # noqa: E731
    l2, l1, mid, r1, r2 = at(-2), at(-1), at(0), at(1), at(2)
    rise, fall = l1 - l2, r2 - r1
    shift = np.zeros(valid.size)
    with np.errstate(invalid="ignore", divide="ignore"):
        meet = ((r1 - l1) + rise * -1 - fall * 1) / (rise - fall)
        good = (rise > 0) & (fall < 0) & np.isfinite(meet)
        denom = l1 - 2 * mid + r1
        parabola = 0.5 * (l1 - r1) / denom
        fallback = ~good & (denom < -1e-12) & np.isfinite(parabola)
    shift[good] = meet[good]
    shift[fallback] = parabola[fallback]
    out = columns.copy()
    out[valid] = best + np.clip(shift, -1.0, 1.0)
    if climb > 0:
        # only runs of rows: a row alone at the search's end has a second top beside its crest (a broad or
        # double crest), and climbed to it, it put a kink in the line (TMA 144² displaced: 4-10 cells on a row
        # here and there, and the sea flattened under the bend changed 1.4x as much from one frame to the next)
        ends = np.zeros(rows, bool)
        ends[valid] = np.abs(offs[k]) == search
        ends = ndi.binary_opening(ends, np.ones(CLIMB_ROWS, bool))[valid]
        start = cc[n, k]
        top = _uphill(valid, start, np.sign(offs[k]) * ends, height, region, climb)
        climbed = valid[top != start]
        if climbed.size:  # (the rows that climbed only, each refined about the top it reached)
            at = np.full(columns.shape, np.nan)
            at[climbed] = top[top != start]
            out[climbed] = refine_to_ridge(at, height, region, search=1)[climbed]
    return out


CLIMB_ROWS = 5  # the fewest rows in a row at the search's end that climb on (refine_to_ridge)


def _uphill(rows, start, step, height, region, most):
    """``(N,)`` int columns: each of ``rows`` walked from ``start`` by ``step`` (-1, 0 or +1 a cell) while the next
    cell is in ``region`` and higher, for up to ``most`` cells."""
    cols = height.shape[1]
    at, going = start.copy(), step != 0
    for _ in range(most):
        nxt = np.clip(at + step, 0, cols - 1)
        going &= (nxt != at) & region[rows, nxt] & (height[rows, nxt] > height[rows, at])
        if not going.any():
            break
        at = np.where(going, nxt, at)
    return at


def extract(
    heights: np.ndarray,
    *,
    video: np.ndarray | None = None,
    land: np.ndarray | None = None,
    params: SkeletonParams | None = None,
    progress=None,
    labels_out=None,
) -> SkeletonResult:
    """Masks, tracked labels and per-row skeletons of a whole sequence.

    Parameters
    ----------
    heights : (T, H, W) ndarray of float32
        The height field; it is the mask source when ``video`` is None, and the ridge the skeleton is refined to.
    video : (T, H, W) ndarray of float in [0, 1], optional
        Gray frames with bright foam on the crest, the paper's input.
    land : (H, W) or (T, H, W) ndarray of bool, optional
        Dry cells, never part of a wave. Areas where the heights are exactly flat count as dry as well.
    params : SkeletonParams, optional
    progress : callable(fraction, message) -> bool, optional
        Called after each frame; returning False stops with :class:`~swell_addon.errors.SwellCancelled`.
    labels_out : writable (T, H, W) sequence of int32, optional
        Where the labels go (see :func:`track`); with ``heights`` (and ``video``) a sequence read frame by frame
        (:mod:`swell_addon.frames`), no whole ``(T, H, W)`` array is then made.

    Returns
    -------
    SkeletonResult
    """
    params = params or SkeletonParams()
    if video is not None and video.shape != heights.shape:
        raise SwellInputError(f"video frames {video.shape} do not match the height field {heights.shape}")
    dry = dry_cells(heights, land, params, lazy=labels_out is not None)
    source = heights if video is None else video
    t = heights.shape[0]
    spacing = wavelength(source, None if dry is None else ~np.asarray(dry[:4]))

    def make_mask(i):  # on a worker thread, frames ahead of the tracker
        return frame_masks(source[i : i + 1], params, land=None if dry is None else dry[i : i + 1], window=spacing)[0]

    with worker_pool() as pool:
        made = ReadAhead(t, heights.shape[1:], bool, make_mask, pool)

        def mask_of(i):  # made as the tracker asks for it, frame by frame: the labels say it all afterwards
            m = made[i]
            _report(progress, 0.7 * (i + 1) / t, f"mask {i + 1}/{t}")
            return m

        masks = LazyFrames(t, heights.shape[1:], bool, mask_of)
        with made:
            labels = track(masks, gate=max(4.0, 0.5 * spacing), max_gap=params.max_gap, images=source,
                           out=labels_out, heights=video is None)
        skeletons = _crest_lines(heights, labels, video is not None, params, progress, pool,
                                 streamed=labels_out is not None, spacing=spacing)
    primary = _primary_id(labels, source)
    drop_line_jumps(labels, skeletons, dry)
    if video is None:  # (a video's lines lie on lit patches, which come and go: see split_line_jumps)
        labels, _ = split_line_jumps(labels, skeletons, max_gap=params.max_gap)
    bridge_gaps(labels, skeletons, dry)
    return SkeletonResult(labels=labels, skeletons=skeletons, primary=primary, spacing=spacing)


# a choppy sea's lit slopes are wider than half its crest spacing (its troughs are wide), so their middle lies
# farther from the crest: a quarter of the spacing left the lines 0.9-1.4 cells (median) short of the crest on
# the displaced JONSWAP render (tools/ocean_corpus.py), and the displaced Phillips render's crest within 3 cells
# on 0.62 of its rows when the bend completed. At 0.3: 0.77, and the TMA 256² render's 0.94 / 0.95 of its rows
# over the shot / where its crest is (0.87 / 0.87 at a quarter); at 0.35 the TMA 144² render's changed cells
# were 1.55x as rough as its input (1.39x at a quarter, 1.46x at 0.3)
VIDEO_RIDGE_SEARCH = 0.3
# (heights) how far past its search a crest row goes on uphill to the ridge's top, in crest spacings
CLIMB = 0.25


def _crest_lines(heights, labels, from_video, params, progress, pool, *, streamed, spacing):
    """Every wave's crest line in every frame, ``{id: (T, H) lines}``, frames worked out on ``pool``'s threads."""
    t = heights.shape[0]
    # the crest line is moved to the height ridge within ``search`` cells of the mask's middle. A video's mask
    # can sit on the sun-lit slope rather than on the crest (renders without foam): there the ridge is looked
    # for within VIDEO_RIDGE_SEARCH of the crest spacing, which never reaches the next crest (Ocean renders: the
    # crest landed 0.8-1.3 cells from the curve instead of 1.8-3.9; a short-crested JONSWAP sea 7.4 instead of 5.2)
    search = max(3, 2 * params.downsample)
    climb = 0 if from_video else int(round(CLIMB * spacing))
    if from_video:
        search = max(search, int(round(VIDEO_RIDGE_SEARCH * spacing)))

    def frame_lines(i):
        ridge = _smooth_ridge(heights[i])
        frame = labels[i]
        ids = np.unique(frame)
        return {int(w): skeleton_columns(frame == w, ridge, search=search, climb=climb) for w in ids[ids > 0]}

    skeletons = {}
    with ReadAhead(t, (), object, frame_lines, pool) as lines:
        for i in range(t):
            for w, line in lines[i].items():
                if w not in skeletons:
                    # streamed, each wave keeps the lines of the frames it is in only (most of a long shot's
                    # waves live briefly)
                    skeletons[w] = CrestLines(*heights.shape[:2]) if streamed else np.full(heights.shape[:2],
                                                                                           np.nan)
                skeletons[w][i] = line
            _report(progress, 0.7 + 0.3 * (i + 1) / t, f"skeleton {i + 1}/{t}")
    keep_branches(skeletons, labels, heights, max_gap=params.max_gap)
    return skeletons


BRANCH_JUMP = 4.0  # cells off the crest's own move from the frame before: a row's line went to another branch
SWING_FRAMES = 3  # a row back on its branch by the 3rd frame after the last it was on swung (one that stays moved on)


def keep_branches(skeletons: dict, labels, heights, *, max_gap: int = 2, jump: float = BRANCH_JUMP,
                  frames: int = SWING_FRAMES) -> None:
    """Put each crest line's rows that swing to another branch of a forked mask for a frame or two back on the
    branch they were on (:func:`on_its_branch`), frame by frame, in place.

    ``skeletons`` as :func:`extract` gives them, ``labels`` ``(T, H, W)`` and ``heights`` ``(T, H, W)`` (read one
    frame at a time, and only in the frames where a line swings).
    """
    last: dict[int, tuple[int, np.ndarray]] = {}  # each wave's latest frame and line, as kept
    for i in range(len(heights)):
        frame = ridge = None
        for w, sk in skeletons.items():
            line = sk[i]
            if np.isnan(line).all():
                continue
            seen = last.get(w)
            if seen is not None and i - seen[0] <= max_gap + 1:
                ahead = [sk[j] for j in range(i + 1, min(i + frames, len(heights)))]
                rows = swinging(line, seen[1], ahead, jump=jump)
                if rows.any():
                    if frame is None:
                        frame, ridge = np.asarray(labels[i]), _smooth_ridge(np.asarray(heights[i], np.float32))
                    kept = on_its_branch(line, seen[1], rows, frame == w, ridge, jump=jump)
                    if kept is not line:
                        sk[i] = line = kept
            last[w] = (i, line)


def swinging(line: np.ndarray, before: np.ndarray, ahead: list, *, jump: float = BRANCH_JUMP) -> np.ndarray:
    """``(H,)`` bool: the rows of ``line`` more than ``jump`` cells off where the crest's own move from ``before``
    (the median over the rows both cross) takes them, that come back there in one of the ``ahead`` frames."""
    both = np.isfinite(line) & np.isfinite(before)
    if both.sum() < 3:
        return np.zeros(line.shape, bool)
    off = both & (np.abs(line - before - float(np.median(line[both] - before[both]))) > jump)
    back = np.zeros(line.shape, bool)
    if not off.any():
        return back
    for later in ahead:
        shared = np.isfinite(later) & np.isfinite(before)
        if shared.sum() < 3:
            continue  # (a frame the crest went unseen in)
        near = shared & (np.abs(later - before - float(np.median(later[shared] - before[shared]))) <= jump)
        back |= off & near
    return back


def on_its_branch(line: np.ndarray, before: np.ndarray, swung: np.ndarray, region: np.ndarray, ridge: np.ndarray,
                  *, jump: float = BRANCH_JUMP, smooth: float = 2.0) -> np.ndarray:
    """``line`` with its ``swung`` rows, off the branch they were on in ``before`` (:func:`swinging`), put back.

    Where a crest forks, the longest path through the thinned mask takes whichever branch is the longer in
    that frame, so the rows of a forked tip can swing to the other branch and back (the displaced Phillips
    sea: 15 cells for two frames, a pop of 3.7x the sea's own change once the bent crest followed). Such a row
    (off for one or two frames: :func:`swinging` over the frames after) goes to the ridge top nearest the
    place the crest's own move takes it, if ``region`` holds one within ``jump`` cells of it on that row, and
    the rows round it are smoothed again (``smooth``, sigma in rows). A row that stays on the other branch is
    left there: the crest has moved on to it (on the Phillips sea,
    holding such rows on the old branch for the rest of the shot put the bent crest on the curve on 0.88 of
    its rows instead of 0.92).

    Parameters
    ----------
    line, before : (H,) ndarray of float64
        The crest's column per row in this frame and in the last one it was seen in (NaN: not on that row).
    swung : (H,) ndarray of bool
        The rows to put back.
    region : (H, W) ndarray of bool
        The wave's mask in this frame.
    ridge : (H, W) ndarray of float
        The field whose ridge is the crest (as :func:`skeleton_columns` takes it).

    Returns
    -------
    (H,) ndarray of float64: ``line`` itself when no row is put back
    """
    off = np.flatnonzero(swung)
    if off.size == 0:
        return line
    both = np.isfinite(line) & np.isfinite(before)
    pred = before + float(np.median(line[both] - before[both]))
    cols = ridge.shape[1]
    reach = int(np.ceil(jump))
    offs = np.arange(-reach, reach + 1)
    cc = np.rint(pred[off]).astype(np.int64)[:, None] + offs[None, :]
    inside = (cc >= 1) & (cc <= cols - 2)  # a top needs a neighbour either side to be one
    c = np.clip(cc, 1, cols - 2)
    r = off[:, None]
    top = inside & region[r, c] & (ridge[r, c] >= ridge[r, c - 1]) & (ridge[r, c] >= ridge[r, c + 1])
    if not top.any():
        return line
    k = np.argmin(np.where(top, np.abs(offs)[None, :] + 0.0, np.inf), axis=1)  # the top nearest the place
    got = top[np.arange(off.size), k]
    rows = off[got]
    at = np.full(line.shape, np.nan)
    at[rows] = c[got, k[got]]
    out = line.copy()
    out[rows] = refine_to_ridge(at, ridge, region, search=1)[rows]
    near = np.zeros(line.shape, bool)
    near[rows] = True
    near = ndi.binary_dilation(near, iterations=int(np.ceil(3 * smooth))) & np.isfinite(out)
    out[near] = smooth_along_rows(out, sigma=smooth)[near]
    return out


WHOLE_JUMP = 8.0  # cells a crest's whole line may move in one frame and back in the next and keep its id there
JUMP_BACK = 0.25  # how far short of where it was (a share of the jump there and back) a line jumping back comes


def _line_move(a: np.ndarray, b: np.ndarray, rows: int) -> float | None:
    """The median move from line ``a`` to line ``b`` over the rows both cross; None where they share fewer than
    half of ``rows`` (the jumped line's), or fewer than 3."""
    both = np.isfinite(a) & np.isfinite(b)
    if both.sum() < max(3, 0.5 * rows):
        return None
    return float(np.median(b[both] - a[both]))


def drop_line_jumps(labels, skeletons: dict, dry=None, *, jump: float = WHOLE_JUMP) -> list:
    """Take each crest's id off the frames where its whole line jumps away for one frame and comes back (in
    place): the tracker gave the id to another patch there, and the crest went unseen (:func:`bridge_gaps` then
    carries it through those frames as through any other gap). Returns the ``(id, frame)`` pairs taken off.

    A video's mask on the sun-lit slope can lose a crest for a frame, and the id goes to a lit patch behind it:
    on the displaced JONSWAP render the 2nd crest's line jumped 14 cells back in frame 3 and forward again in
    frame 4, 16 cells off the height ridge, with a mask 13 cells across against 34 and 33 either side. Bent, the
    crest was carried onto the curve only faintly there, and its neighbour's cells moved with it for that frame
    alone. The patch is left to no wave in that frame. A jump is kept where the crest's last mask, carried along,
    would find no free water in that frame (:func:`bridge_gaps` could not carry it, and the run would refuse to
    bend it as lost there).

    ``labels`` ``(T, H, W)`` (read and written a frame at a time); ``skeletons`` as :func:`extract` gives them;
    ``dry`` ``(T, H, W)`` bool or None, as :func:`bridge_gaps` takes it.
    """
    dropped = []
    for w, sk in skeletons.items():
        lines = np.array(sk, np.float64)
        present = np.isfinite(lines).any(axis=1)
        for t in np.flatnonzero(present[:-2] & present[1:-1] & present[2:]) + 1:
            if not present[t - 1]:  # (the frame before was taken off: this one is not judged against it)
                continue
            rows = int(np.isfinite(lines[t]).sum())
            there, back = _line_move(lines[t - 1], lines[t], rows), _line_move(lines[t], lines[t + 1], rows)
            # away and back by as much (which makes the two opposite): a crest that moves on to another place
            # and stays there is not a jump
            if there is None or back is None or min(abs(there), abs(back)) <= jump \
                    or abs(there + back) > JUMP_BACK * abs(there - back):
                continue
            frame = np.asarray(labels[t]).copy()
            frame[frame == w] = 0
            _, cells = _carried(np.asarray(labels[t - 1]) == w, lines[t - 1], lines[t + 1], 0.5, frame,
                                None if dry is None else dry[t])
            if not cells.any():
                continue
            labels[t] = frame
            sk[t] = np.full(lines.shape[1], np.nan)
            present[t] = False
            dropped.append((int(w), int(t)))
    return dropped


def split_line_jumps(labels, skeletons: dict, *, max_gap: int = 2, jump: float = WHOLE_JUMP):
    """Give a crest's frames from the one its whole line jumps in onwards a new id: there the tracker handed its
    id to another crest, and the crest it had followed was gone.

    The tracker pairs a crest with a region by the masks' middles, which wander as a mask grows and shrinks, so it
    lets a known crest's prediction reach half its gate (32 cells on a long swell, crests 128 apart). A short crest
    riding on a long swell (PM 256², wind 6 m/s) ran into the next crest and was gone in frame 13; in frame 14 its
    id went to another crest 20 cells behind, which a run that had bent the first then pulled onto the curve. The
    crest lines are on the ridges, so their move tells: a line that moves more than ``jump`` cells farther than
    its own travel so far (its median move a frame, each new frame's move averaged in by half, as :func:`track`
    does) and is not back within ``max_gap`` frames has gone to another crest (a jump away for a frame and back
    is mostly :func:`drop_line_jumps`'s). Its travel is known once two moves in a row agree within
    ``jump``; no move is judged before that, nor one over fewer than half its rows' worth of shared rows, nor
    across a gap of more than ``max_gap`` frames.

    In heights mode only (:func:`extract`): a video's crest lines lie on sun-lit patches, which come and go. Split
    there too, the held-out Phillips render (wave alignment 0) lost its bent crest 10 frames after the bend, and
    the crest lay within 3 cells of the curve on 0.27 of its rows over the shot instead of 0.54.

    Parameters
    ----------
    labels : (T, H, W) ndarray of int, or a writable sequence of such frames
        The tracked ids (:func:`track`); frames are rewritten where an id is split, one frame at a time.
    skeletons : dict
        The crest lines, as :func:`extract` gives them (changed in place).
    max_gap : int
        Frames a crest may go unseen and keep its id (:func:`track`'s).
    jump : float
        Cells off its own travel past which a crest line has gone to another crest.

    Returns
    -------
    (labels, split) : the labels (an array moved up to a larger integer type when the new ids need it) and
    ``{new id: the id it was split from}``.
    """
    split, starts = {}, {}  # new id -> the id it was split from, and the first frame it holds
    todo = list(skeletons)
    next_id = max(skeletons, default=0) + 1
    while todo:
        w = todo.pop()
        at = _jump_frame(np.array(skeletons[w], np.float64), max_gap=max_gap, jump=jump)
        if at is None:
            continue
        new, next_id = next_id, next_id + 1
        tail = skeletons[w].copy()
        for t in range(len(tail)):
            if t < at:
                tail[t] = np.nan
            else:
                skeletons[w][t] = np.nan
        skeletons[new], split[new], starts[new] = tail, w, at
        todo.append(new)
    if not split:
        return labels, split
    if isinstance(labels, np.ndarray) and next_id - 1 > np.iinfo(labels.dtype).max:  # (as track moves them up)
        labels = labels.astype(np.uint16 if next_id - 1 <= np.iinfo(np.uint16).max else np.int32)
    # each tracked id's frames from a split on belong to the last id split off it by then
    owners: dict[int, list] = {}
    for new in sorted(split, key=starts.get):
        root = new
        while root in split:
            root = split[root]
        owners.setdefault(root, []).append((starts[new], new))
    for t in range(min(starts.values()), len(labels)):  # (a frame before every split is read not at all)
        now = {root: [w for start, w in chain if start <= t] for root, chain in owners.items()}
        now = {root: ws[-1] for root, ws in now.items() if ws}
        if not now:
            continue
        frame = np.asarray(labels[t])
        hit = [root for root in now if (frame == root).any()]
        if hit:
            frame = frame.copy()
            for root in hit:
                frame[frame == root] = now[root]
            labels[t] = frame
    return labels, split


def _jump_frame(lines: np.ndarray, *, max_gap: int, jump: float) -> int | None:
    """The first frame whose crest line (``lines``, ``(T, H)``) moves more than ``jump`` cells off the crest's own
    travel and is not back within ``max_gap`` frames (see :func:`split_line_jumps`); None when none does."""
    present = np.flatnonzero(np.isfinite(lines).any(axis=1))
    speed, known, ka, k = None, False, 0, 1  # (ka, k: the indices into ``present`` of the two frames compared)
    while k < present.size:
        a, b = present[ka], present[k]
        if (b - a) - (k - ka) > max_gap:  # (frames with no line between them; frames jumped away are not counted)
            speed, known, ka, k = None, False, k, k + 1
            continue
        move = _line_move(lines[a], lines[b], int(np.isfinite(lines[b]).sum()))
        if move is None:
            ka, k = k, k + 1
            continue
        off = speed is not None and abs(move - speed * (b - a)) > jump
        if known and off:
            back = _back_at(lines, present, k, a, speed, max_gap=max_gap, jump=jump)
            if back is None:
                return int(b)
            k = back  # away and back: judged from the frame before it left again
            continue
        step = move / (b - a)
        # its travel is known once two moves in a row agree: a first move that was itself a jump starts over
        known = speed is not None and not off
        speed = step if speed is None or off else 0.5 * (speed + step)
        ka, k = k, k + 1
    return None


def _back_at(lines, present, k, a, speed, *, max_gap, jump):
    """The index into ``present`` of the first frame after ``present[k]`` (at most ``max_gap`` frames after it)
    whose line is back where the crest's travel from frame ``a`` takes it, within ``jump``; None if none is."""
    b = present[k]
    for j in range(k + 1, present.size):
        c = present[j]
        if c - b > max_gap:
            break
        move = _line_move(lines[a], lines[c], int(np.isfinite(lines[c]).sum()))
        if move is not None and abs(move - speed * (c - a)) <= jump:
            return j
    return None


def bridge_gaps(labels: np.ndarray, skeletons: dict, dry: np.ndarray | None = None) -> None:
    """Fill the frames a tracked crest went unseen in (see :func:`track`), in place.

    A crest that merged with a neighbour or broke up for a frame or two keeps its id, but without a mask and a
    crest line in those frames a run that bends it would drop it there and the wave would jump back to where
    it was for a frame. Its crest line is interpolated between the frames around the gap, and its mask is the
    last one seen moved along with the line (only onto water no other wave holds; ``dry`` is (T, H, W) bool).
    """
    for w, sk in skeletons.items():
        present = np.flatnonzero(~np.isnan(sk).all(axis=1))
        for a, b in zip(present[:-1], present[1:]):
            if b - a < 2:
                continue
            last = labels[a] == w
            for t in range(a + 1, b):
                frame = labels[t]  # (a copy, from a store on disk: written back below)
                line, cells = _carried(last, sk[a], sk[b], (t - a) / (b - a), frame, None if dry is None else dry[t])
                frame[cells] = w
                labels[t] = frame
                sk[t] = np.where(cells.any(axis=1), line, np.nan)


def _carried(last: np.ndarray, before: np.ndarray, after: np.ndarray, u: float, frame: np.ndarray, dry=None):
    """``(line, cells)``: a crest unseen in a frame ``u`` of the way from the frame it was last seen in to the one it
    is seen in again. Its line is interpolated between ``before`` and ``after``; its cells are its last mask
    ``last`` moved along with it, onto the cells no wave holds in ``frame`` (and not ``dry``)."""
    line = (1 - u) * before + u * after
    moved = line - before
    # the two ends share no row (the crest broke and came back elsewhere): carried along unmoved
    step = float(np.median(moved[~np.isnan(moved)])) if np.any(~np.isnan(moved)) else 0.0
    line = np.where(np.isnan(line), before + step, line)
    cells = shift_columns(last, int(round(step))) & (np.asarray(frame) == 0)
    if dry is not None:
        cells &= ~np.asarray(dry)
    return line, cells


def shift_columns(mask: np.ndarray, step: int) -> np.ndarray:
    """``mask`` moved ``step`` columns (towards higher columns when positive), nothing wrapping round."""
    out = np.zeros_like(mask)
    if step > 0:
        out[:, step:] = mask[:, :-step]
    elif step < 0:
        out[:, :step] = mask[:, -step:]
    else:
        out[:] = mask
    return out


def dry_cells(heights: np.ndarray, land: np.ndarray | None, params: SkeletonParams, *, lazy: bool = False
              ) -> np.ndarray | None:
    """``(T, H, W)`` bool of dry cells (given, or flat plateaus of the heights), or None when all is water.

    ``lazy`` (the streaming core): a sequence whose frames are worked out when they are asked for, never None
    (an all-water frame is all False, which every user of it treats as None).
    """
    t, rows, cols = heights.shape
    _, min_area = params.resolved((rows, cols))
    if lazy:
        given = None if land is None else validate_land(land, heights.shape)

        def dry(i):
            flat = plateau(heights[i], min_area=min_area)
            return flat if given is None else flat | (given if given.ndim == 2 else given[i])

        return LazyFrames(t, (rows, cols), bool, dry)
    out = np.zeros(heights.shape, bool)
    if land is not None:
        out |= np.broadcast_to(validate_land(land, heights.shape), heights.shape)
    for i in range(t):
        out[i] |= plateau(heights[i], min_area=min_area)
    return out if out.any() else None


def _smooth_ridge(heights):
    """Heights lightly blurred across the crest only (along ``x``), so detail does not pull the crest line."""
    return ndi.gaussian_filter1d(heights, 0.6, axis=-1, mode="nearest")


def _primary_id(labels, source):
    """The wave with the largest mass (area times brightness above the frame's median) at its first frame."""
    for frame, image in zip(labels, source):
        if frame.any():
            weight = np.clip(image - np.median(image), 0, None).ravel()
            mass = np.bincount(frame.ravel(), weights=weight)
            mass[0] = -1
            return int(mass.argmax())
    return 0


def _report(progress, fraction, message):
    if progress is not None and progress(fraction, message) is False:
        raise SwellCancelled("cancelled")

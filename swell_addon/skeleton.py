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

from .errors import SwellInputError

EIGHT = np.ones((3, 3), bool)
MAX_COVER = 0.6  # a "wave" over more of the frame than this is the whole sea, not a crest


@dataclass
class SkeletonParams:
    """Settings of the mask and skeleton stage.

    Attributes
    ----------
    radius : int or None
        Disk radius of the structuring element in cells; None scales 4 px per 288 rows of grid.
    h : float
        Dynamic of the regional maxima, in units of the frame's normalised range [0, 1].
    level : float
        Fraction of ``h`` a cell's dome must reach to be in the mask, in (0, 1].
    min_area : int or None
        Smallest wave region in cells; None scales 0.2% of the grid.
    downsample : int
        Work at up to 1/downsample resolution for the morphology (1 = full; never below 72 cells across),
        the mask's edge is then refined at full resolution.
    """

    radius: int | None = None
    h: float = 0.7
    level: float = 0.5
    min_area: int | None = None
    downsample: int = 4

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
    """

    labels: np.ndarray
    skeletons: dict = field(default_factory=dict)
    primary: int = 0

    @property
    def masks(self) -> np.ndarray:
        return self.labels > 0

    @property
    def primary_skeleton(self) -> np.ndarray:
        """``(T, H)`` crest columns of the primary wave, all NaN when there is none."""
        t, h, _ = self.labels.shape
        return self.skeletons.get(self.primary, np.full((t, h), np.nan))


def normalise(frame: np.ndarray) -> np.ndarray:
    """Map a frame to [0, 1] by its 1st and 99.9th percentiles (robust to a few spikes)."""
    lo, hi = np.percentile(frame, (1.0, 99.9))
    if hi - lo < 1e-9:
        return np.zeros(frame.shape, np.float32)
    return np.clip((frame - lo) / (hi - lo), 0.0, 1.0).astype(np.float32)


def wave_mask(image: np.ndarray, *, radius: int, h: float = 0.7, level: float = 0.5) -> np.ndarray:
    """The wave mask of one gray frame (paper eq. 2–4).

    Parameters
    ----------
    image : (H, W) ndarray of float
        Gray frame in [0, 1], crests bright.
    radius : int
        Radius of the disk ``B`` in cells.
    h : float
        Dynamic of the regional maxima (eq. 4).
    level : float
        A cell belongs to the mask when its h-dome reaches ``level * h``.

    Returns
    -------
    (H, W) ndarray of bool
    """
    img = np.asarray(image, np.float32)
    if img.ndim != 2:
        raise SwellInputError(f"wave_mask needs a 2-D frame, got shape {img.shape}")
    if np.ptp(img) < 1e-6:
        return np.zeros(img.shape, bool)
    disk = morphology.disk(radius)
    opened = morphology.reconstruction(ndi.grey_erosion(img, footprint=disk), img, method="dilation")
    dilated = ndi.grey_dilation(opened, footprint=disk)
    closed = 1.0 - morphology.reconstruction(1.0 - dilated, 1.0 - opened, method="dilation")
    dome = closed - morphology.reconstruction(closed - h, closed, method="dilation")
    mask = dome >= level * h
    # a frame with no crest standing out (flat water, or detail the opening removed) is all within h of its
    # top: that is no wave, not one wave everywhere
    return mask if mask.mean() <= MAX_COVER else np.zeros(img.shape, bool)


def frame_masks(images: np.ndarray, params: SkeletonParams) -> np.ndarray:
    """Masks ``(T, H, W)`` bool of every frame, small regions removed."""
    t, rows, cols = images.shape
    radius, min_area = params.resolved((rows, cols))
    # the coarse grid keeps at least 72 cells across, so small grids are not reduced to a few blobs
    f = max(1, min(params.downsample, min(rows, cols) // 72))
    out = np.zeros(images.shape, bool)
    for i in range(t):
        img = normalise(images[i])
        if f > 1:
            small = _downsample(img, f)
            m = wave_mask(small, radius=max(1, round(radius / f)), h=params.h, level=params.level)
            m = _upsample_mask(m, f, (rows, cols), img, small)
        else:
            m = wave_mask(img, radius=radius, h=params.h, level=params.level)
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
    is at least as bright as the coarse mask's dimmest cell (so the border is not blocky).
    """
    rows, cols = shape
    big = np.zeros(shape, bool)
    up = np.repeat(np.repeat(mask_small, f, axis=0), f, axis=1)
    big[: up.shape[0], : up.shape[1]] = up
    if not big.any():
        return big
    edge = ndi.binary_dilation(big, EIGHT, iterations=f) & ~big
    threshold = small[mask_small].min()
    return big | (edge & (img >= threshold))


def label_frame(mask: np.ndarray) -> tuple[np.ndarray, int]:
    """8-connected labels of one mask."""
    lab, n = ndi.label(mask, structure=EIGHT)
    return lab.astype(np.int32), n


def track(masks: np.ndarray) -> np.ndarray:
    """Label the waves of every frame with ids that persist across frames.

    A region of frame ``t`` takes the id of the region of frame ``t-1`` it overlaps most; when two regions
    claim the same id, the larger overlap wins and the other gets a new id. Unmatched regions get new ids;
    ids of vanished waves are retired, never reused.

    Returns
    -------
    (T, H, W) ndarray of uint8, uint16 or int32: the smallest that holds every id
    """
    # the (T, H, W) labels are the largest array after the heights; retired ids are never reused, so a long,
    # busy sea can outgrow a small type, and the whole array then moves up to the next
    labels = np.zeros(masks.shape, np.uint8)
    next_id = 1
    prev = None
    for t in range(masks.shape[0]):
        lab, n = label_frame(masks[t])
        if n == 0:
            prev = labels[t]
            continue
        ids = np.zeros(n + 1, np.int32)
        if prev is not None and prev.any():
            pairs = np.bincount(prev.ravel().astype(np.int64) * (n + 1) + lab.ravel(), minlength=0)
            nprev = int(prev.max())
            pairs = np.pad(pairs, (0, (nprev + 1) * (n + 1) - pairs.size)).reshape(nprev + 1, n + 1)
            pairs[0, :] = 0
            pairs[:, 0] = 0
            taken = set()
            for new, old in sorted(
                ((j, int(pairs[:, j].argmax())) for j in range(1, n + 1) if pairs[:, j].max() > 0),
                key=lambda jo: -pairs[jo[1], jo[0]],
            ):
                if old not in taken:
                    ids[new] = old
                    taken.add(old)
        for j in range(1, n + 1):
            if ids[j] == 0:
                ids[j] = next_id
                next_id += 1
            next_id = max(next_id, int(ids[j]) + 1)
        while next_id - 1 > np.iinfo(labels.dtype).max:
            labels = labels.astype(np.uint16 if labels.dtype == np.uint8 else np.int32)
        labels[t] = ids[lab]
        prev = labels[t]
    return labels


def longest_path(skel: np.ndarray) -> np.ndarray:
    """The pixels of the longest path through a thinned mask, ``(N, 2)`` int (row, col), in path order.

    The skeleton is treated as a graph (8-neighbours, diagonal steps √2 long); its longest shortest path (two
    sweeps of Dijkstra, exact on trees) drops every side branch.
    """
    rr, cc = np.nonzero(skel)
    n = rr.size
    if n <= 2:
        return np.stack([rr, cc], axis=1)
    index = -np.ones(skel.shape, np.int64)
    index[rr, cc] = np.arange(n)
    src, dst, wgt = [], [], []
    rows, cols = skel.shape
    for dr, dc, w in ((0, 1, 1.0), (1, -1, 2**0.5), (1, 0, 1.0), (1, 1, 2**0.5)):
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
    region: np.ndarray, height: np.ndarray | None = None, *, search: int = 3, smooth: float = 2.0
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

    Returns
    -------
    (H,) ndarray of float64
        Column per row, NaN on rows the wave does not cross.
    """
    rows, cols = region.shape
    out = np.full(rows, np.nan)
    if not region.any():
        return out
    r0, r1 = np.flatnonzero(region.any(axis=1))[[0, -1]]
    c0, c1 = np.flatnonzero(region.any(axis=0))[[0, -1]]
    box = region[r0 : r1 + 1, c0 : c1 + 1]
    path = longest_path(morphology.skeletonize(box))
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
        out = refine_to_ridge(out, height, region, search=search)
    return smooth_along_rows(out, sigma=smooth)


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


def refine_to_ridge(columns: np.ndarray, height: np.ndarray, region: np.ndarray, *, search: int = 3) -> np.ndarray:
    """Move each row's column to the sub-pixel crest of ``height`` within ``search`` cells, inside the mask.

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
    return out


def extract(
    heights: np.ndarray,
    *,
    video: np.ndarray | None = None,
    params: SkeletonParams | None = None,
    progress=None,
) -> SkeletonResult:
    """Masks, tracked labels and per-row skeletons of a whole sequence.

    Parameters
    ----------
    heights : (T, H, W) ndarray of float32
        The height field; it is the mask source when ``video`` is None, and the ridge the skeleton is refined to.
    video : (T, H, W) ndarray of float in [0, 1], optional
        Gray frames with bright foam on the crest, the paper's input.
    params : SkeletonParams, optional
    progress : callable(fraction, message) -> bool, optional
        Called after each frame; returning False stops with :class:`InterruptedError`.

    Returns
    -------
    SkeletonResult
    """
    params = params or SkeletonParams()
    if video is not None and video.shape != heights.shape:
        raise SwellInputError(f"video frames {video.shape} do not match the height field {heights.shape}")
    source = heights if video is None else video
    t = heights.shape[0]
    masks = np.zeros(heights.shape, bool)
    for i in range(t):
        masks[i] = frame_masks(source[i : i + 1], params)[0]
        _report(progress, 0.7 * (i + 1) / t, f"mask {i + 1}/{t}")
    labels = track(masks)
    del masks  # the labels say it all: masks == labels > 0
    primary = _primary_id(labels, source)
    skeletons = {}
    for i in range(t):
        ridge = _smooth_ridge(heights[i])
        ids = np.unique(labels[i])
        for w in ids[ids > 0]:
            sk = skeletons.setdefault(int(w), np.full(heights.shape[:2], np.nan))
            sk[i] = skeleton_columns(labels[i] == w, ridge, search=max(3, 2 * params.downsample))
        _report(progress, 0.7 + 0.3 * (i + 1) / t, f"skeleton {i + 1}/{t}")
    return SkeletonResult(labels=labels, skeletons=skeletons, primary=primary)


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
        raise InterruptedError("cancelled")

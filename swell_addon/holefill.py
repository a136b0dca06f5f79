"""Spatio-temporal Efros–Leung hole filling (paper §4.3, eq. 11–13).

The hole is filled onion-peel fashion from its rim inwards. For a rim cell ``p`` the distance to a candidate
window ``ω`` of calm water is ``s = α·d(ω_t(p), ω) + (1-α)·d(ω_{t-1}(p), ω)`` (eq. 12): Gaussian-weighted
SSD over the known cells of ``p``'s window in this frame, plus the same SSD against the previous output
frame's window at ``p``. Both terms share the candidate, so they fold into one weighted SSD
``Σ W (c - z)²`` with ``W = αGM + (1-α)G`` and ``z = (αGMq + (1-α)Gr) / W``; expanded, a whole peel against the
whole candidate set is two matrix products. One candidate is drawn uniformly among those within
``(1+ε)·s_best`` (eq. 13) by a seeded generator.

:func:`fill` validates and orchestrates; :func:`efros_leung` is the paper's search. By default
(``FillParams.structure > 0``) the search runs on the water's texture only and the smooth surface is continued
across the hole as a membrane (``structure.py``, beyond the paper).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage as ndi

from .errors import SwellInputError
from .morph import bbox, grow
from .structure import structure_parts, with_structure

CROSS = ndi.generate_binary_structure(2, 1)
MIN_CANDIDATES = 64
TAP_FLOOR = 0.01  # window weights below this share of the centre's are left out


@dataclass
class FillParams:
    """Settings of the hole fill.

    Attributes
    ----------
    window : int
        Odd window width ``w`` in cells (≥ 3).
    alpha : float
        Weight of spatial likeness against temporal likeness, in [0, 1] (paper: 0.85).
    epsilon : float
        Candidates within ``(1 + epsilon)`` of the best distance are equally likely (≥ 0).
    candidates : int
        Most candidate windows per frame, sampled from calm water near the hole.
    band : int
        Candidates come from within this many cells of the hole (0 = anywhere).
    seam : float
        Gaussian sigma of the seam blend in cells (0 = none).
    coherence : float
        A cell keeps copying from last frame's source while that is within ``(1 + coherence)`` of the best
        distance (≥ 0). Larger keeps the filled water evolving like real water for longer; 0 is eq. 13 alone.
    structure : float
        Gaussian sigma in cells that splits the water into structure (the smooth surface) and texture (what is
        left). The structure is continued smoothly across the hole from its rim (a membrane), the texture is
        synthesised by Efros–Leung, and the two are added. 0 synthesises the heights themselves (the paper),
        which on a smooth sea full of slopes (an Ocean bake) copies mismatched levels and turns grainy.
    """

    window: int = field(default=9, metadata={
        "help": "Hole fill: width of the matched neighbourhood in cells (odd). Larger copies bigger structures, "
                "slower"})
    alpha: float = field(default=0.85, metadata={
        "help": "Hole fill: spatial likeness vs. temporal smoothness. Low values freeze the filled water, high "
                "values make it flicker; 0.85 balances them"})
    epsilon: float = 0.1
    candidates: int = 400
    band: int = 48
    seam: float = 1.0
    coherence: float = 3.0
    structure: float = 2.0

    def validate(self):
        if not isinstance(self.window, (int, np.integer)) or self.window < 3 or self.window % 2 == 0:
            raise SwellInputError(f"window must be an odd integer >= 3, got {self.window!r}")
        if not 0.0 <= self.alpha <= 1.0:
            raise SwellInputError(f"alpha must be in [0, 1], got {self.alpha!r}")
        if self.epsilon < 0:
            raise SwellInputError(f"epsilon must be >= 0, got {self.epsilon!r}")
        if self.coherence < 0:
            raise SwellInputError(f"coherence must be >= 0, got {self.coherence!r}")
        if self.candidates < 1:
            raise SwellInputError(f"candidates must be >= 1, got {self.candidates!r}")
        if self.structure < 0:
            raise SwellInputError(f"structure sigma must be >= 0, got {self.structure!r}")
        return self


def gaussian_window(window: int) -> np.ndarray:
    """Efros–Leung's Gaussian weights of a ``window``×``window`` patch, sigma = window / 6.4, flattened.

    Weights under 1% of the centre's (the window's corners, 0.4% of the whole weight at any width) are set to
    0, and the search leaves those cells out: the window is a disc, and a quarter of the work is gone.
    """
    r = window // 2
    y, x = np.mgrid[-r : r + 1, -r : r + 1]
    g = np.exp(-(x * x + y * y) / (2 * (window / 6.4) ** 2))
    g[g < TAP_FLOOR] = 0.0
    return (g / g.sum()).astype(np.float32).ravel()


def window_offsets(window: int, row_stride: int) -> tuple[np.ndarray, np.ndarray]:
    """The weighted cells of a window: their weights and their flat offsets from the window's top-left cell."""
    gauss = gaussian_window(window)
    taps = np.flatnonzero(gauss > 0)
    return gauss[taps], (taps // window) * row_stride + taps % window


def whole_windows(mask: np.ndarray, window: int) -> np.ndarray:
    """Cells whose whole ``window``×``window`` neighbourhood lies in ``mask`` (a separable erosion)."""
    return ndi.minimum_filter(mask.view(np.uint8), size=window, mode="constant", cval=0).astype(bool)


def candidate_centres(whole: np.ndarray, hole: np.ndarray, *, window: int, band: int, limit: int, rng,
                      preferred: np.ndarray | None = None, near: np.ndarray | None = None) -> np.ndarray:
    """Flat indices of candidate window centres near the hole, among ``whole`` (:func:`whole_windows` of water).

    ``preferred`` (flat indices, e.g. the previous frame's picks) are kept first when they are still valid.
    ``near``: the cells within ``band`` of the hole, when they are known already.
    """
    r = window // 2
    ok = whole.copy()
    if band > 0 and hole.any():
        near = grow(hole, band) if near is None else near
        ok_near = ok & near
        ok = ok_near if ok_near.sum() >= min(limit, 64) else ok
    ok[:r, :] = ok[-r:, :] = False
    ok[:, :r] = ok[:, -r:] = False
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        return idx
    keep = np.empty(0, np.int64)
    if preferred is not None and preferred.size:
        keep = np.unique(preferred[ok.ravel()[preferred]])[: limit // 2]
    rest = np.setdiff1d(idx, keep, assume_unique=False)
    take = min(limit - keep.size, rest.size)
    pick = rng.choice(rest, size=take, replace=False) if take < rest.size else rest
    return np.concatenate([keep, np.sort(pick)])


def fill(frame: np.ndarray, hole: np.ndarray, calm: np.ndarray, *, prev: np.ndarray | None = None,
         params: FillParams | None = None, rng=None, sources: np.ndarray | None = None,
         prev_water: np.ndarray | None = None, fallback: np.ndarray | None = None,
         ignore: np.ndarray | None = None, cover: np.ndarray | None = None, plan: FillPlan | None = None):
    """Fill ``hole`` in one frame by spatio-temporal Efros–Leung sampling.

    Parameters
    ----------
    frame : (H, W) ndarray of float32
        Heights; values inside ``hole`` are ignored.
    hole : (H, W) ndarray of bool
        Cells to synthesise.
    calm : (H, W) ndarray of bool
        Water the candidates may be taken from (known, no wave).
    prev : (H, W) ndarray of float32, optional
        The previous OUTPUT frame, for the temporal term; None uses the spatial term alone.
    params : FillParams, optional
    rng : numpy.random.Generator, optional
        Source of the random choices (seeded by the caller for reproducible output).
    sources : (H, W) ndarray of int64, optional
        The previous frame's source map (flat index of the window each cell was copied from, -1 = none).
        While the temporal term is on, a cell's own previous source, taken in this frame, competes as a
        candidate: where it is within ``(1+ε)·s_best`` it wins, so the filled water evolves as the water it
        was copied from does, instead of freezing or flickering.
    prev_water : (H, W) ndarray of bool, optional
        Where ``prev`` was water (not a wave); the temporal term ignores the other cells.
    ignore : (H, W) ndarray of bool, optional
        Cells that are neither known water nor to be filled (covered by the moved wave).
    cover : (H, W) ndarray of float32, optional
        The heights the moved wave puts on the ``ignore`` cells. With ``params.structure > 0`` the smooth
        surface of the fill then runs into them where the hole meets the moved wave (without it, it arrives
        there flat, and the cross-fade into a sloping moved wave shows as a crease).
    fallback : (H, W) ndarray of bool, optional
        Where candidates may come from when ``calm`` has fewer whole windows than the hole has cells (too little
        to stand for the water), default: anywhere known.
    plan : FillPlan, optional
        :func:`plan_fill` of the same frame, hole, ``calm``, ``ignore`` and ``cover``, worked out beforehand (it
        needs nothing of the frame before, so the next frames' are made while this one is filled).

    Returns
    -------
    filled : (H, W) ndarray of float32
    sources : (H, W) ndarray of int64
        This frame's source map (feed back next frame).
    """
    params = (params or FillParams()).validate()
    rng = rng if rng is not None else np.random.default_rng(0)
    out = np.asarray(frame, np.float32).copy()
    unknown = hole if ignore is None else hole | ignore
    if not hole.any():
        return out, np.full(out.shape, -1, np.int64)
    if unknown.all():
        raise SwellInputError("the hole covers the whole frame: there is no water to synthesise from")

    def search(field, prev_field):
        return efros_leung(field, hole, calm, prev=prev_field, params=params, rng=rng, sources=sources,
                           prev_water=prev_water, fallback=fallback, ignore=ignore, plan=plan)

    if params.structure > 0:
        parts = plan.parts if plan is not None else None
        held = None if cover is None or ignore is None else (ignore, cover)
        # (the search reads the previous frame's texture in the windows of the hole's cells only)
        out, src_map = with_structure(out, hole, unknown, prev, params.structure, search, held, parts=parts,
                                      reach=params.window // 2)
    else:
        out, src_map = search(out, prev)
    if params.alpha == 0.0 and prev is not None:
        # pure temporal likeness: last frame's own water is the exact best match everywhere, a frozen fill
        still = hole & (np.ones(hole.shape, bool) if prev_water is None else prev_water)
        out[still] = np.asarray(prev, np.float32)[still]
        src_map[still] = -1
    return out, src_map


@dataclass
class FillPlan:
    """What a frame's fill needs that no earlier frame decides (:func:`plan_fill`).

    Attributes
    ----------
    whole : (H, W) ndarray of bool
        Centres of whole windows of calm water (:func:`whole_windows`).
    near : (H, W) ndarray of bool or None
        Cells within ``band`` of the hole (None: no band).
    peels : tuple of ndarray
        The hole's cells ``(rows, cols)`` in onion-peel order and where each peel starts.
    parts : tuple or None
        The smooth surface, texture and membrane the structure split makes (None: no split).
    """

    whole: np.ndarray
    near: np.ndarray | None
    peels: tuple
    parts: tuple | None


def plan_fill(frame: np.ndarray, hole: np.ndarray, calm: np.ndarray, *, params: FillParams | None = None,
              ignore: np.ndarray | None = None, cover: np.ndarray | None = None,
              guide: np.ndarray | None = None) -> FillPlan:
    """The part of :func:`fill` that reads nothing of the frame before (the arguments are its own, and ``guide``:
    ``(H,)`` weights of the frame's own curvature kept under the hole, :func:`structure.structure_parts`)."""
    params = (params or FillParams()).validate()
    unknown = hole if ignore is None else hole | ignore
    whole = whole_windows(calm & ~unknown, params.window)
    near = grow(hole, params.band) if params.band > 0 and hole.any() else None
    parts = None
    if params.structure > 0 and hole.any() and not unknown.all():
        held = None if cover is None or ignore is None else (ignore, cover)
        parts = structure_parts(np.asarray(frame, np.float32), hole, unknown, params.structure, held, guide)
    return FillPlan(whole, near, onion_peels(hole, unknown), parts)


def onion_peels(hole: np.ndarray, unknown: np.ndarray) -> tuple:
    """``(rows, cols, starts)``: the hole's cells ordered by their 4-connected steps from the known water, and
    where each step's peel starts in that order (the last entry ends the last peel)."""
    layers = ndi.distance_transform_cdt(unknown, metric="taxicab")
    order = np.argsort(layers[hole], kind="stable")
    h_r, h_c = np.nonzero(hole)
    h_r, h_c = h_r[order], h_c[order]
    return h_r, h_c, np.searchsorted(layers[h_r, h_c], np.arange(1, layers.max() + 2))


def efros_leung(frame: np.ndarray, hole: np.ndarray, calm: np.ndarray, *, prev, params: FillParams, rng,
                sources=None, prev_water=None, fallback=None, ignore=None, plan: FillPlan | None = None):
    """The paper's fill of ``hole`` in ``frame`` (eq. 11–13), onion peel by onion peel: ``(filled, sources)``.

    The arguments are :func:`fill`'s (``frame`` is the texture when the structure is split off); each peel
    is matched against the whole candidate set in one matrix product (see the module's docstring).
    """
    out = np.asarray(frame, np.float32).copy()
    src_map = np.full(out.shape, -1, np.int64)
    unknown = hole if ignore is None else hole | ignore
    w, r = params.window, params.window // 2
    rows, cols = out.shape
    preferred = None
    if sources is not None:
        preferred = np.unique(sources[hole & (sources >= 0)])
    whole = whole_windows(calm & ~unknown, w) if plan is None else plan.whole
    centres = candidate_centres(whole, hole, window=w, band=params.band, limit=params.candidates, rng=rng,
                                preferred=preferred, near=None if plan is None else plan.near)
    scarce = centres.size < MIN_CANDIDATES or whole.sum() < hole.sum()
    if scarce:
        # a sea with crests everywhere (an Ocean bake) has little calm water: sample the waves around instead
        whole = whole_windows(~unknown if fallback is None else fallback & ~unknown, w)
        centres = candidate_centres(whole, hole, window=w, band=0, limit=params.candidates, rng=rng,
                                    preferred=preferred)
    if centres.size == 0:
        out[hole] = float(out[~unknown].mean())
        return out, src_map
    gauss, taps = window_offsets(w, cols + 2 * r)  # offsets into the padded frame
    own_taps = window_offsets(w, cols)[1] - (r * cols + r)  # into the frame, from the window's centre
    flat_out = out.ravel()
    cand = flat_out[centres[:, None] + own_taps[None, :]]
    # (2 taps, N): [c²; -2c]
    stacked = np.vstack([(cand * cand).T, -2.0 * cand.T]).astype(np.float32)
    centre_vals = flat_out[centres]
    alpha = params.alpha if prev is not None else 1.0
    coherent = sources is not None and 0.0 < alpha < 1.0  # alpha = 0 asks for a frozen fill, 1 for none
    column_of = None
    if coherent:
        column_of = np.full(out.size, -1, np.int64)
        column_of[centres] = np.arange(centres.size)
        column_of[~whole.ravel()] = -2  # not a whole window of water: never a source
    # the padded layers, flat: value (filled as the peels go), known, previous frame's water, previous frame.
    # The temporal term only counts where the previous frame was water: where the wave stood, it says nothing
    val = np.pad(out, r, mode="reflect").ravel()
    known = np.pad(~unknown, r, constant_values=False).ravel().astype(np.float32)
    if alpha < 1.0:
        water = np.ones(out.shape, bool) if prev_water is None else prev_water
        was_water = np.pad(water, r, constant_values=False).ravel().astype(np.float32)
        before = np.pad(np.asarray(prev, np.float32), r, mode="reflect").ravel()
    space_gauss, time_gauss = alpha * gauss, (1 - alpha) * gauss
    pad_cols = cols + 2 * r
    # onion peels: the k-th rim is the hole's cells k steps (4-connected) from the known water
    h_r, h_c, bounds = onion_peels(hole, unknown) if plan is None else plan.peels
    for k in range(len(bounds) - 1):
        rr, cc = h_r[bounds[k] : bounds[k + 1]], h_c[bounds[k] : bounds[k + 1]]
        if rr.size == 0:
            continue
        at = (rr * pad_cols + cc)[:, None] + taps[None, :]  # each cell's window in the padded frame
        weight = space_gauss * known[at]
        target = weight * val[at]
        if alpha < 1.0:
            tw = time_gauss * was_water[at]
            weight = weight + tw
            target = target + tw * before[at]
        # Σ W (c - z)² = Σ W c² - 2 Σ (W z) c + Σ W z², one matrix product for the whole peel. The per-row
        # normalisation by Σ W does not change which candidates pass, so it is left out.
        const = (target * target / np.maximum(weight, 1e-12)).sum(axis=1)
        prod = np.hstack([weight, target]) @ stacked
        best = np.maximum(prod.min(axis=1) + const, 0.0)
        slack = 1e-5 * const + 1e-12  # float32 rounding of the expanded sum
        choice = _pick_uniformly(prod <= (best * (1.0 + params.epsilon) + slack - const)[:, None], rng)
        vals = centre_vals[choice]
        picked = centres[choice]
        if coherent:
            _prefer_own_source(vals, picked, sources[rr, cc], column_of, prod, flat_out, own_taps, weight, target,
                               const, best * (1.0 + params.coherence) + slack)
        out[rr, cc] = vals
        centre = (rr + r) * pad_cols + cc + r
        val[centre] = vals
        known[centre] = 1.0
        src_map[rr, cc] = picked
    return out, src_map


def _pick_uniformly(ok: np.ndarray, rng) -> np.ndarray:
    """For each row of a boolean matrix, the column of one of its True entries, uniformly at random (eq. 13)."""
    flat = np.flatnonzero(ok)  # one index array, not two: rows and columns only for the entries picked
    rows = flat // ok.shape[1]
    counts = np.bincount(rows, minlength=ok.shape[0])
    starts = np.cumsum(counts) - counts
    pick = starts + np.minimum((rng.random(ok.shape[0]) * counts).astype(np.int64), np.maximum(counts - 1, 0))
    return flat[pick] - rows[pick] * ok.shape[1]


def _prefer_own_source(vals, picked, own, column_of, prod, flat_out, own_taps, weight, target, const, limit):
    """Where a cell's previous source (in this frame) is within the acceptance limit, take it instead.

    ``column_of`` maps a flat cell to its column among the candidates (-1: not one, -2: not a whole window of
    water). A source among the candidates has its distance in ``prod`` already; the others are worked out.
    """
    col = np.where(own >= 0, column_of[np.maximum(own, 0)], -2)
    d_own = np.full(own.size, np.inf, np.float32)
    listed = np.flatnonzero(col >= 0)
    d_own[listed] = prod[listed, col[listed]] + const[listed]
    other = np.flatnonzero(col == -1)
    if other.size:
        win = flat_out[own[other][:, None] + own_taps[None, :]]
        wv, tv = weight[other], target[other]
        d_own[other] = (wv * win * win).sum(axis=1) - 2.0 * (tv * win).sum(axis=1) + const[other]
    take = np.flatnonzero(d_own <= limit)
    vals[take] = flat_out[own[take]]
    picked[take] = own[take]


def blend_seam(field: np.ndarray, band: np.ndarray, *, sigma: float) -> np.ndarray:
    """Replace ``field`` on ``band`` by its Gaussian blur, feathered, so a pasted region meets its surround."""
    if sigma <= 0 or not band.any():
        return field
    r0, r1, c0, c1 = bbox(band, int(4 * sigma) + 2)
    sub = (slice(r0, r1), slice(c0, c1))
    f = field[sub]
    blurred = ndi.gaussian_filter(f, sigma, mode="nearest", truncate=2.5)
    weight = np.clip(ndi.gaussian_filter(band[sub].astype(np.float32), sigma, mode="nearest", truncate=2.5) * 2, 0, 1)
    out = field.copy()
    out[sub] = f + weight * (blurred - f)
    return out.astype(np.float32, copy=False)


def calm_water(waves, moving, hole, margin, band):
    """Water away from every wave's whole body (a skirt is smooth and would be copied as flat water).

    Candidates are only taken within ``band`` cells of the hole, so only that box is worked out.
    """
    calm = np.zeros(waves.shape, bool)
    box = bbox(hole, band + 2) if band > 0 else bbox(np.ones_like(hole), 0)
    if box is None:
        return ~grow(waves | moving, margin)
    r0, r1, c0, c1 = box
    sub = (slice(r0, r1), slice(c0, c1))
    calm[sub] = ~grow((waves & ~moving)[sub], margin) & ~ndi.binary_dilation(moving[sub], iterations=2)
    return calm


def seam_band(hole, offsets, width: int = 1):
    """Cells on the outline of the filled hole, on rows that moved."""
    edges = np.zeros(hole.shape, bool)
    box = bbox(hole, width + 2)
    if box is None:
        return edges
    r0, r1, c0, c1 = box
    h = hole[r0:r1, c0:c1]
    edges[r0:r1, c0:c1] = ndi.binary_dilation(h ^ ndi.binary_erosion(h), iterations=width)
    edges[np.abs(offsets) <= 1e-3] = False
    return edges

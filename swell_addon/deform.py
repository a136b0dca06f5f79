"""Skeleton-driven deformation (paper §4.2, eq. 8–10).

The crest goes from its own shape to the target over ``N`` frames: ``T_t = S_0 + (t/N)(T - S_0)`` (absolute)
or, in follow mode, the same plus the wave's own travel ``median_j(S_t - S_0)`` (it keeps moving, with
the target's shape; the literal ``S_t + (t/N)(T - S_0)`` would also keep the wave's own bending).
Each row of the wave region moves by ``D_t = S_t - T_t`` (eq. 9): a cell at column ``c`` goes to
``c - D_t[j]`` (eq. 10), with linear interpolation so that sub-cell offsets give a smooth crest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage as ndi
from scipy import sparse

from .errors import SwellInputError
from .morph import bbox, grow
from .structure import CROSS, spd_solve

MODES = ("absolute", "follow")
# the cross-fade's curvature fit (Move.composite(fit=True), _keep_curvature): the crest's cells are held where the
# moved wave's opacity is at least HOLD_ALPHA, by a penalty of HOLD_WEIGHT on moving them (the Laplacian's normal
# equations have 20 on their diagonal; 1 or 5 let JONSWAP's crest drift off the curve)
HOLD_ALPHA, HOLD_WEIGHT = 0.5, 20.0
# and it runs this many 4-connected steps past the fade into the water the moved wave does not cover: a fade
# bridging a step between the two surfaces is curved ~3·step/width² whatever the fit does, and the water beyond
# spreads the bend
# (the held-out TMA 225² sea, a crest moved 41 cells: the changed cells' mean |Laplacian| 1.54x the input's, 1.44x)
FIT_REACH = 6
# a moved crest's offsets change by at most this many cells from one row to the next: where a crest line jumps
# between two real crests (a video mask's lit patch spanning both), following it shears the water between into
# chevrons (Phillips render: spike 2.4x the input's; 0.5-1.0 pulled crests off the curve elsewhere)
MAX_SHEAR = 1.25
# rows over which the offsets are smoothed once more after the shear limit: the limit's fit bends sharply where it
# starts and stops, and each bend creased the water along its row (TMA 256², heights: spike 1.28x -> 1.09x; the
# displaced Phillips 144²'s pops 5.5x -> 4.9x)
SETTLE = 2.0


def shape_sequence(skeletons: np.ndarray, target: np.ndarray, frames: int, *, mode: str = "absolute") -> np.ndarray:
    """The crest shape ``T_t`` of every frame (eq. 8).

    Parameters
    ----------
    skeletons : (T, H) ndarray of float
        The wave's own crest ``S_t``, NaN where absent.
    target : (H,) ndarray of float
        The target crest, NaN where the curve does not reach.
    frames : int
        ``N`` ≥ 1: the frame at which the target is reached (held after).
    mode : {'absolute', 'follow'}

    Returns
    -------
    (T, H) ndarray of float64
    """
    mode = mode.lower()
    if mode not in MODES:
        raise SwellInputError(f"deformation mode must be 'absolute' or 'follow', got {mode!r}")
    if frames < 1:
        raise SwellInputError(f"deform frames must be >= 1, got {frames}")
    s = np.asarray(skeletons, np.float64)
    s0 = first_valid(s)
    u = np.minimum(np.arange(s.shape[0]) / frames, 1.0)[:, None]
    shapes = s0[None, :] + u * (target[None, :] - s0[None, :])
    if mode == "follow":
        # The wave's own travel, as one shift per frame: its shape is the target's, its motion its own.
        with np.errstate(all="ignore"):
            travel = np.nanmedian(s - s0[None, :], axis=1)
        # a frame without the crest holds the travel so far (0 before the crest is first seen)
        seen = np.isfinite(travel)
        last = np.maximum.accumulate(np.where(seen, np.arange(travel.size), 0))
        travel = np.where(np.cumsum(seen) > 0, np.nan_to_num(travel[last]), 0.0)
        shapes = shapes + travel[:, None]
    return shapes


def first_valid(s):
    """Per row, the skeleton at the first frame where it exists (``S_0``)."""
    ok = ~np.isnan(s)
    first = np.argmax(ok, axis=0)
    out = s[first, np.arange(s.shape[1])]
    out[~ok.any(axis=0)] = np.nan
    return out


def row_offsets(skeleton: np.ndarray, shape_t: np.ndarray, *, feather: float = 16.0, smooth: float = 3.0,
                max_slope: float = 0.5, max_shear: float = MAX_SHEAR, settle: float = SETTLE) -> np.ndarray:
    """Offsets ``D_t = S_t - T_t`` per row (eq. 9), smooth everywhere.

    Crest rows the target does not reach take the offset of the nearest row it does, faded to 0 (the crest
    bends back to where it was) over ``feather`` rows or, for a large offset, over as many rows as keep the
    fade within ``max_slope`` cells per row. Rows beyond the crest's ends hold only the water around its tips:
    they move rigidly with the nearest crest row, since fading them shears that water into diagonal streaks
    (eq. 10 moves each row on its own). Everything is then smoothed along the rows (Gaussian, ``smooth`` rows),
    so there is never a step and a crest line that jitters from row to row (a choppy sea) does not tear the
    water into streaks, and held to at most ``max_shear`` cells per row (:func:`lipschitz`), then smoothed
    again by ``settle`` rows, which keeps that bound: the limit's fit bends where it starts and stops, and a
    bend in the offsets is a crease along the row wherever the water slopes across it.

    Returns
    -------
    (H,) ndarray of float64
    """
    s = np.asarray(skeleton, np.float64)
    d = s - np.asarray(shape_t, np.float64)
    ok = np.isfinite(d)
    if not ok.any():
        return np.zeros_like(d)
    if not ok.all():
        dist, (idx,) = ndi.distance_transform_edt(~ok, return_indices=True)
        length = np.maximum(max(feather, 1e-9), np.abs(d[idx]) / max(max_slope, 1e-9))
        d = np.where(ok, d, d[idx] * np.clip(1.0 - dist / length, 0.0, 1.0))
    crest = np.isfinite(s)
    if not crest.all():
        rows = np.flatnonzero(crest)
        d = np.interp(np.arange(d.size), rows, d[rows])  # linear across gaps, constant past the ends
    d = lipschitz(ndi.gaussian_filter1d(d, smooth, mode="nearest"), max_shear)
    # an average of offsets that change by at most max_shear a row changes by at most that too
    return ndi.gaussian_filter1d(d, settle, mode="nearest") if settle > 0 else d


def lipschitz(d: np.ndarray, slope: float, *, tol: float = 1e-3, iterations: int = 200) -> np.ndarray:
    """The offsets closest to ``d`` (least squares) that change by at most ``slope`` from one row to the next.

    Only the rows around a steeper stretch change. The two one-sided limits are each an isotonic regression
    (``d - slope·j`` may only fall, ``d + slope·j`` only rise), and Dykstra's alternating projections between
    them converge to the projection onto both.
    """
    if d.size < 3 or np.abs(np.diff(d)).max() <= slope + tol:
        return d
    from scipy.optimize import isotonic_regression

    ramp = slope * np.arange(d.size)
    x, p, q = d.astype(np.float64), 0.0, 0.0
    for _ in range(iterations):
        y = isotonic_regression(x + p - ramp, increasing=False).x + ramp
        p = x + p - y
        x = isotonic_regression(y + q + ramp).x - ramp
        q = y + q - x
        if np.abs(np.diff(x)).max() <= slope + tol:
            break
    return x


def lean_stretch(skeleton: np.ndarray, offsets: np.ndarray, *, smooth: float = 6.0, limit: float = 2.0) -> np.ndarray:
    """How much wider, along its row, each row of the moved wave must be to keep its profile across the crest.

    A row offset keeps the profile along the row; turned to a new lean, a crest whose profile is ``w`` across
    it spans ``w·sqrt(1 + lean²)`` of a row, so a crest set at a slant (an S-bend of the curve) came out
    narrower across itself, and steeper (TMA 256² render: 1.3 cells a row, spikes 2.3× the input's). The
    factor is ``sqrt((1 + T'²) / (1 + S'²))`` of the target's and the source crest's leans (cells per row,
    smoothed over ``smooth`` rows), within ``[1, limit]`` (a crest turned upright is not narrowed: on the held
    crest cells that sharpened it, JONSWAP 256² spike 1.95× → 2.35×), and smoothed again.

    Returns
    -------
    (H,) ndarray of float64
    """
    s = np.asarray(skeleton, np.float64)
    ok = np.isfinite(s)
    if ok.sum() < 3:
        return np.ones(s.size)
    rows = np.arange(s.size)
    # the leans smoothed, not the lines: a smoothed line loses its slope at the grid's first and last rows
    ls = ndi.gaussian_filter1d(np.gradient(np.interp(rows, rows[ok], s[ok])), smooth, mode="nearest")
    lt = ls - ndi.gaussian_filter1d(np.gradient(np.asarray(offsets, np.float64)), smooth, mode="nearest")
    g = np.clip(np.sqrt((1.0 + lt * lt) / (1.0 + ls * ls)), 1.0, limit)
    # past the crest's ends the rows move rigidly with its end rows (row_offsets), widened as they are: a step
    # back to 1 there tore the water across
    return ndi.gaussian_filter1d(g, smooth, mode="nearest")


def _source_columns(cols: int, offsets: np.ndarray, warp=None) -> np.ndarray:
    """Where each output cell of a window samples its row: ``c + offsets[j]``, and with ``warp = (centre,
    stretch, reach)`` (per-row crest column in the window's columns, per-row factor, cells) the row widened by
    ``stretch`` about its crest out to half the reach, the factor easing (smoothstep) to 1 at ``reach`` cells,
    a plain shift beyond.

    The source distance ``m(x)`` of an output distance ``x`` from the crest has ``m' = 1/g + (1 - 1/g)·s``, with
    ``s`` the smoothstep from ``|x| = reach/2`` to ``reach``; it is C2, so the warp adds no crease of its own.
    """
    c = np.arange(cols, dtype=np.float32)[None, :]
    src = c + offsets.astype(np.float32)[:, None]
    if warp is None:
        return src
    centre, stretch, reach = warp
    inv = (1.0 / np.asarray(stretch, np.float32))[:, None]
    x = c - np.asarray(centre, np.float32)[:, None]
    a = np.abs(x)
    reach = max(float(reach), 1.0)
    ease = np.float32(0.5 * reach)  # the smoothstep's span, from half the reach to the reach
    t = np.clip((a - ease) / ease, 0.0, 1.0)
    eased = np.where(a < reach, ease * (t ** 3 - 0.5 * t ** 4), a - np.float32(reach) + 0.5 * ease)
    m = np.sign(x) * (a * inv + (1.0 - inv) * eased)
    return src + (m - x)


def shift_rows(field: np.ndarray, offsets: np.ndarray, *, fill: float = 0.0, cubic: bool = True,
               warp=None) -> np.ndarray:
    """Sample ``field`` at ``(j, c + offsets[j])``: row ``j`` moves by ``-offsets[j]``.

    Cubic convolution (Keys, a = -0.5) keeps the water's fine detail through a sub-cell shift, where linear
    interpolation would blur it by up to half; ``cubic=False`` is linear (for masks).

    Parameters
    ----------
    field : (H, W) ndarray
    offsets : (H,) ndarray of float
    fill : float or None
        Value for samples that fall off the grid; None: the nearest edge cell's (the field carried on past its
        sides).
    warp : tuple, optional
        ``(centre, stretch, reach)``: each row also widened about its crest (:func:`_source_columns`).

    Returns
    -------
    (H, W) ndarray of float32
    """
    rows, cols = field.shape
    src = _source_columns(cols, offsets, warp)
    left = np.floor(src)
    u = src - left
    left = left.astype(np.int32)
    inside = (src >= 0) & (src <= cols - 1)
    flat = np.ascontiguousarray(field, dtype=np.float32).ravel()
    row_start = (np.arange(rows, dtype=np.int32) * cols)[:, None]
    if cubic:
        taps, weights = (-1, 0, 1, 2), _keys_weights(u)
    else:
        taps, weights = (0, 1), (1 - u, u)
    out = np.zeros(src.shape, np.float32)
    for k, wk in zip(taps, weights):
        out += wk * flat.take(row_start + np.clip(left + k, 0, cols - 1))
    return out if fill is None else np.where(inside, out, np.float32(fill))


def _keys_weights(u):
    """Cubic convolution weights of taps -1, 0, 1, 2 for fractional positions ``u`` (a = -0.5)."""
    u2, u3 = u * u, u * u * u
    return (
        -0.5 * u3 + u2 - 0.5 * u,
        1.5 * u3 - 2.5 * u2 + 1.0,
        -1.5 * u3 + 2.0 * u2 + 0.5 * u,
        0.5 * u3 - 0.5 * u2,
    )


def wave_region(label_mask: np.ndarray, *, margin: int, others: np.ndarray | None = None,
                crest: np.ndarray | None = None, reach: int = 0) -> np.ndarray:
    """The cells that move with the wave: its mask grown by ``margin`` cells (the wave's skirt).

    With ``others`` (the other waves' masks), the skirt stops half way to them: on a sea crowded with crests a
    full skirt reaches the next crest, which would then be carried along and torn from its own place. With
    ``crest`` (its crest line, a column per row), the cells within ``reach`` columns of it move too, up to the
    other waves' masks.
    """
    region = _skirt(label_mask, margin, others)
    if crest is None or reach <= 0:
        return region
    band = near_line(crest, label_mask.shape, reach)
    box = bbox(band, 2)
    if box is None:
        return region
    r0, r1, c0, c1 = box
    sub = (slice(r0, r1), slice(c0, c1))
    theirs = others[sub] if others is not None else np.zeros(band[sub].shape, bool)
    region[sub] |= band[sub] & ~ndi.binary_dilation(theirs)
    return region


def _skirt(label_mask, margin, others):
    """The mask grown by ``margin``, cut half way to the ``others`` masks (None: not cut)."""
    region = grow(label_mask, margin)
    if others is None:
        return region
    # a region cell is within ``margin`` of the wave, so only other waves within ``margin`` of it can be nearer
    box = bbox(region, int(np.ceil(margin)) + 1)
    if box is None:
        return region
    r0, r1, c0, c1 = box
    near = others[r0:r1, c0:c1]
    if not near.any():
        return region
    mine = ndi.distance_transform_edt(~label_mask[r0:r1, c0:c1])
    theirs = ndi.distance_transform_edt(~near)
    region[r0:r1, c0:c1] &= mine <= theirs
    return region


def near_line(line: np.ndarray, shape, width: int) -> np.ndarray:
    """``(H, W)`` bool: the cells within ``width`` columns of ``line`` (a column per row, NaN for none)."""
    rows = np.flatnonzero(np.isfinite(line))
    out = np.zeros(shape, bool)
    if rows.size:
        cols = np.rint(line[rows]).astype(np.int64)[:, None] + np.arange(-width, width + 1)[None, :]
        ok = (cols >= 0) & (cols < shape[1])
        out[np.repeat(rows, ok.shape[1]).reshape(ok.shape)[ok], cols[ok]] = True
    return out


def feather(region: np.ndarray, width: float) -> np.ndarray:
    """1 at least ``1.5·width`` cells inside ``region``, falling smoothly (C¹) to 0 at its edge, 0 outside.

    A box average of the region over ``2·round(1.5·width) + 1`` cells, rescaled so that the edge maps to 0: separable,
    so much cheaper than a distance transform, and smooth, which is all a cross-fade needs. The frame's
    border is not an edge: a wave that runs off the grid goes on past it, and fading it there would bend the
    moved wave down to the old water in the last rows (a hard line across a render's edge).
    """
    if width <= 0:
        return region.astype(np.float32)
    # smoothstep over 1.5x the width: as steep at its middle as a linear ramp over the width, but without the
    # kinks where a linear ramp starts and stops, which crease a cross-fade between two surfaces of different
    # slope (the moved wave's front running over the water ahead). On the Ocean bake's last frames this took
    # the cross-fades' mean |Laplacian| from 2.7x / 1.5x the sea's (front / back) to 2.2x / 1.0x.
    size = 2 * int(round(1.5 * width)) + 1
    mean = ndi.uniform_filter(region.astype(np.float32), size=size, mode="nearest")
    ramp = np.where(region, np.clip(2.0 * mean - 1.0, 0.0, 1.0), 0.0)
    # the box average stays high up to the edge of a notch in the region (a skirt cut short by the next wave
    # beside the crest's end, most of the box still inside): there the cross-fade would end in a step as high as
    # the wave, a tear along the notch. The distance to the edge takes it to 0 there; along a straight edge the
    # two ramps are the same. (The Euclidean distance: a taxicab or chessboard one, 5x cheaper, is off by up to
    # 1.4x along a slanted edge, and let the tears back in or steepened the fade: spikes 3.4-7x on the Ocean seas.)
    if not region.all():  # (with no edge in the window there is nothing to cap: the EDT would be nonsense)
        ramp = np.minimum(ramp, ndi.distance_transform_edt(region) / (0.5 * size))
    return (ramp * ramp * (3.0 - 2.0 * ramp)).astype(np.float32)


@dataclass
class Move:
    """One frame's moved wave, before compositing (see :func:`move_wave`).

    Attributes
    ----------
    shifted : (H, W) ndarray of float32
        The whole frame shifted by the row offsets.
    alpha : (H, W) ndarray of float32
        Opacity of ``shifted`` in the result: the wave region's feather, moved.
    hole : (H, W) ndarray of bool
        Cells of the old wave region where the water behind the wave shows: to be synthesised.
    ignore : (H, W) ndarray of bool
        Cells of the old region the moved wave covers fully: neither known water nor to be filled.
    new_region : (H, W) ndarray of bool
        Where the wave is now (alpha > 0).
    active : (H,) ndarray of bool
        Rows that move; the others stay exactly as they were.
    offsets : (H,) ndarray of float
        The row offsets.
    window : tuple of slice
        The part of the frame that can change.
    warp : tuple or None
        ``(centre, stretch, reach)`` over the whole frame's rows and columns (see :func:`shift_rows`).
    """

    shifted: np.ndarray
    alpha: np.ndarray
    hole: np.ndarray
    ignore: np.ndarray
    new_region: np.ndarray
    active: np.ndarray
    offsets: np.ndarray
    window: tuple = (slice(None), slice(None))
    warp: tuple | None = None

    def _warp(self):
        """The warp in the window's rows and columns."""
        if self.warp is None:
            return None
        rows, cols = self.window
        centre, stretch, reach = self.warp
        return centre[rows] - (cols.start or 0), stretch[rows], reach

    def carry(self, field: np.ndarray, hole_value: float) -> np.ndarray:
        """Another layer of the frame (the video's brightness, ``(H, W)``) moved as the wave was: the shifted
        layer where the moved wave shows, ``hole_value`` where the water behind it was synthesised (a hole
        filled from calm water holds no foam), the layer as it was elsewhere."""
        field = np.asarray(field, np.float32)
        base = np.where(self.hole, np.float32(hole_value), field)
        rows, _ = self.window
        shifted = field.copy()
        shifted[self.window] = shift_rows(field[self.window], self.offsets[rows], cubic=False, warp=self._warp())
        out = base + self.alpha * (shifted - base)
        return np.where(self.active[:, None], out, field).astype(np.float32)

    def from_the_grid(self) -> np.ndarray:
        """``(H, W)`` bool: where the moved water's samples all lie on the grid, a cell from its side (the second
        difference of the moved water there is the water's own, not the carried-on edge's); the rows that do not
        move, everywhere."""
        rows, _ = self.window
        inside = np.ones(self.alpha.shape, bool)
        width = self.alpha[self.window].shape[1]
        # (the window holds the moved region with room for its shift, so only the grid's sides bound the samples)
        src = _source_columns(width, self.offsets[rows], self._warp())
        inside[self.window] = (src >= 2) & (src <= width - 3)  # a cubic's taps reach a cell left, two right
        return inside | ~self.active[:, None]

    def shift_mask(self, mask: np.ndarray) -> np.ndarray:
        """Where the cells of ``mask`` (inside the moving region) are after the move."""
        out = mask.copy()
        rows, cols = self.window
        moved = shift_rows(mask[self.window].astype(np.float32), self.offsets[rows], cubic=False,
                           warp=self._warp()) >= 0.5
        act = self.active[rows]
        out[self.window] = np.where(act[:, None], moved, mask[self.window])
        return out

    def composite(self, height: np.ndarray, background: np.ndarray, *, sigma: float = 2.0,
                  keep: np.ndarray | None = None, fit: bool = False, still: np.ndarray | None = None) -> np.ndarray:
        """The moved wave over the background, on rows that move; ``height`` elsewhere.

        Smooth parts blend linearly, ``alpha·shifted + (1 - alpha)·background``. Fine detail blends with
        weights normalised to keep its variance, ``(a·d1 + (1-a)·d2) / sqrt(a² + (1-a)²)``: a plain linear
        mix of two unrelated textures is up to √2 smoother where they cross-fade. With ``fit``, the fade's
        curvature is then fitted to the two surfaces' own (see :func:`_keep_curvature`), the ``keep`` cells
        (``(H, W)`` bool) held close to where they are; its reach past the fade never takes the ``still`` cells
        (``(H, W)`` bool: dry land).
        """
        a = self.alpha
        out = background + a * (self.shifted - background)
        edge = (a > 0) & (a < 1)
        box = bbox(edge, int(3 * sigma) + 1)
        if box is not None and sigma > 0:
            r0, r1, c0, c1 = box
            sub = (slice(r0, r1), slice(c0, c1))
            s, b, w = self.shifted[sub], background[sub], a[sub]
            ds = s - ndi.gaussian_filter(s, sigma, mode="nearest", truncate=2.5)
            db = b - ndi.gaussian_filter(b, sigma, mode="nearest", truncate=2.5)
            linear = w * ds + (1 - w) * db
            norm = np.sqrt(w * w + (1 - w) * (1 - w))
            out[sub] = np.where(edge[sub], out[sub] - linear + linear / norm, out[sub])
        if fit and box is not None and sigma > 0:
            r0, r1, c0, c1 = bbox(edge, int(3 * sigma) + 1 + FIT_REACH)
            sub = (slice(r0, r1), slice(c0, c1))
            free = np.broadcast_to(self.active[r0:r1, None], (r1 - r0, c1 - c0))
            if still is not None:
                free = free & ~still[sub]
            out[sub] = _keep_curvature(out[sub], self.shifted[sub], background[sub], a[sub],
                                       None if keep is None else keep[sub], free=free)
        return np.where(self.active[:, None], out, height).astype(np.float32)


def _keep_curvature(blend, top, bottom, a, keep=None, free=None):
    """``blend`` on the cross-fade ``0 < a < 1``, corrected so its Laplacian is the two surfaces' own, mixed.

    A linear cross-fade of two surfaces at different heights adds ``2∇a·∇(top - bottom) + (top - bottom)Δa`` to the
    curvature: a ridge or a groove along the fade wherever the moved wave meets water at another level (the
    Ocean seas' fades were 2.5-3x as rough as either surface). The correction, on the fade's cells, makes the
    Laplacian there and on the ring around it the mix ``a·Δtop + (1 - a)·Δbottom`` in the least-squares sense:
    fitting the ring too keeps the correction's slope continuous where the fade ends (Poisson's equation
    alone, exact on the fade, leaves a kink all along its edges). The ``keep`` cells the moved wave shows on
    are moved only against a penalty of ``HOLD_WEIGHT`` per unit squared. With ``free`` (``(h, w)`` bool), the
    correction also reaches ``FIT_REACH`` 4-connected steps into the free water past the fade's outer edge
    (through free water only).
    """
    fade = (a > 0) & (a < 1)
    # held only where the moved wave shows more than the water under it: where the fade runs across the crest's
    # end, holding it kept the crease there. Held softly (a penalty on moving them, not fixed): fixed, the held
    # cells kept every 2x spike of JONSWAP's worst frame (2.1x; penalised, 1.9x, the crest where it was)
    held = fade & keep & (a >= HOLD_ALPHA) if keep is not None else np.zeros_like(fade)
    if not fade.any():
        return blend
    # the fade and the water within FIT_REACH of it on the ``free`` cells (rows that move, no land), never the
    # moved wave's side (its crest is where the curve asks)
    solve = fade
    if FIT_REACH > 0 and free is not None:
        past = (a <= 0) & free
        solve = fade | (ndi.binary_dilation(fade, structure=CROSS, iterations=FIT_REACH, mask=fade | past) & past)
    # fitted on every cell of the fade. Fitted only where it creased the water (before: a residual over 0.3 of the
    # fade's 99th-percentile curvature), the rest of a fade across a moved wave's flank stayed as rough as the
    # cross-fade made it, twice the two surfaces' own (the displaced TMA 144²'s render: changed cells 1.54x the
    # input's, 1.28x fitted everywhere)
    fitted = ndi.binary_dilation(solve, structure=CROSS)
    fr, fc = np.nonzero(fitted)
    fa = a[fr, fc]
    target = fa * laplace_at(top, fr, fc) + (1 - fa) * laplace_at(bottom, fr, fc) - laplace_at(blend, fr, fc)
    lap = _laplacian_matrix(fitted, solve)
    normal = lap.T @ lap
    if held.any():
        normal = normal + sparse.diags(HOLD_WEIGHT * held[solve].astype(np.float64))
    fix = spd_solve(normal.tocsr(), solve, lap.T @ target)
    out = blend.copy()
    out[solve] += fix.astype(np.float32)
    return out


def laplace_at(field: np.ndarray, r: np.ndarray, c: np.ndarray) -> np.ndarray:
    """``ndi.laplace(field)`` (5-point, reflecting at the border) at the cells ``(r, c)`` only, float64."""
    rows, cols = field.shape
    f = field.astype(np.float64, copy=False)
    up, down = f[np.maximum(r - 1, 0), c], f[np.minimum(r + 1, rows - 1), c]
    left, right = f[r, np.maximum(c - 1, 0)], f[r, np.minimum(c + 1, cols - 1)]
    return up + down + left + right - 4.0 * f[r, c]


def _laplacian_matrix(rows_mask, cols_mask):
    """The 5-point Laplacian (``ndi.laplace``'s, reflecting at the border) from the ``cols_mask`` cells to the
    ``rows_mask`` cells, as a sparse matrix in the masks' C order."""
    shape = rows_mask.shape
    col_index = np.full(shape, -1, np.int64)
    col_index[cols_mask] = np.arange(int(cols_mask.sum()))
    r, c = np.nonzero(rows_mask)
    i_list, j_list, v_list = [], [], []
    me = np.arange(r.size)
    for dy, dx, w in ((0, 0, -4.0), (0, 1, 1.0), (0, -1, 1.0), (1, 0, 1.0), (-1, 0, 1.0)):
        nr = np.clip(r + dy, 0, shape[0] - 1)  # a reflected neighbour past the border is the cell itself
        nc = np.clip(c + dx, 0, shape[1] - 1)
        j = col_index[nr, nc]
        ok = j >= 0
        i_list.append(me[ok])
        j_list.append(j[ok])
        v_list.append(np.full(int(ok.sum()), w))
    return sparse.csr_matrix((np.concatenate(v_list), (np.concatenate(i_list), np.concatenate(j_list))),
                             shape=(r.size, int(cols_mask.sum())))


def _fade_before_the_grid_ends(offsets, c0, c1, cols, soft):
    """``(rows, c1 - c0)`` weights that fade a moved row out before its source runs off the grid.

    Past the grid there is nothing to move in, so a wave that reaches the frame's side would otherwise end
    in a hard cut where its source leaves the grid. The fade is ``soft`` cells wide, or half the shift when
    that is more (a crest that runs off the grid and is moved far inwards would otherwise end in a cliff as
    high as the wave, a few cells wide), and never wider than the shift (a small shift shows almost nothing
    from past the edge); a smoothstep, so the fade has no kink where it starts or stops.
    """
    d = np.asarray(offsets, np.float64)[:, None]
    src = np.arange(c0, c1, dtype=np.float64)[None, :] + d
    room = np.where(d < 0, src, cols - 1 - src)
    width = np.maximum(np.minimum(np.maximum(soft, 0.5 * np.abs(d)), np.abs(d)), 1e-6)
    u = np.clip((room + 1.0) / width, 0.0, 1.0)
    return (u * u * (3.0 - 2.0 * u)).astype(np.float32)


def move_wave(height: np.ndarray, region: np.ndarray, offsets: np.ndarray, *, soft: float = 8.0,
              eps: float = 1e-3, warp=None) -> Move:
    """Move the wave region of one frame by its row offsets (eq. 10), with a feathered edge.

    The region's edge fades over ``soft`` cells, so where the moved wave meets the water around it the two
    blend instead of meeting at a step (a sea full of crests, like an Ocean bake, has no calm margin).

    Parameters
    ----------
    height : (H, W) ndarray of float32
    region : (H, W) ndarray of bool
        Cells that belong to the moving wave.
    offsets : (H,) ndarray of float
        ``D_t`` per row.
    warp : tuple, optional
        ``(centre, stretch, reach)``: the moved crest's column per row (NaN-free), :func:`lean_stretch`'s
        factors and the reach in cells; the wave is also widened about its crest (see :func:`shift_rows`).

    Returns
    -------
    Move
    """
    active = np.abs(offsets) > eps
    none = np.zeros(region.shape, bool)
    if not active.any() or not region.any():
        return Move(height, np.zeros(region.shape, np.float32), none, none.copy(), region.copy(), active, offsets)
    # only the region's box, widened by the largest offset, can change: shift that window, not the frame
    pad = int(np.ceil(np.abs(offsets).max())) + 3
    if warp is not None:  # widened, a row reaches up to three quarters of the reach farther
        pad += int(np.ceil(0.75 * warp[2] * float(np.max(np.abs(1.0 - 1.0 / np.asarray(warp[1]))))))
    r0, r1, c0, c1 = bbox(region, 0)
    c0, c1 = max(c0 - pad, 0), min(c1 + pad, region.shape[1])
    # a row of water above and below the region, unless the frame ends there: the feather takes a window's
    # border for the frame's (not an edge), so a region cut at its own first and last rows kept its full
    # opacity there and ended in a tear across the sea as high as the wave
    r0, r1 = max(r0 - 1, 0), min(r1 + 1, region.shape[0])
    win = (slice(r0, r1), slice(c0, c1))
    local = None if warp is None else (np.asarray(warp[0])[r0:r1] - c0, np.asarray(warp[1])[r0:r1], warp[2])
    shifted = height.copy()
    # past the grid's side the water is carried on from its edge, not 0: the wave fades out before its source
    # leaves the grid (below), but the fade's curvature fit reads the moved surface a cell beyond, and a 0 there
    # put a spike at the fade's outer edge as high as the water (TMA 144² turned 30°, a crest moved in from the
    # left side: the changed cells' |Laplacian| 3.1x the sea's)
    shifted[win] = shift_rows(height[win], offsets[r0:r1], warp=local, fill=None)
    alpha = np.zeros(region.shape, np.float32)
    alpha[win] = np.clip(shift_rows(feather(region[win], soft), offsets[r0:r1], cubic=False, warp=local), 0.0, 1.0)
    alpha[win] *= _fade_before_the_grid_ends(offsets[r0:r1], c0, c1, region.shape[1], soft)
    alpha[~active] = 0.0
    full = alpha >= 1.0 - 1e-4
    hole = region & ~full & active[:, None]
    ignore = region & full
    return Move(shifted, alpha, hole, ignore, alpha > 0, active, offsets, win, warp)


def shift_mismatch(height: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """How unlike itself the sea is when shifted along its rows: ``(W,)`` float64, per shift of ``k`` columns,
    ``sqrt(E[(h(x + k) - h(x))²] / 2 var h)``, 0 at ``k = 0`` and about 1 where the two are unrelated (up to
    √2 half a wavelength along a swell, where a crest lands on a trough).

    From the rows' autocorrelation (FFTs along the rows, zero-padded so the lags do not wrap), over the pairs of
    ``valid`` cells only (``(H, W)`` bool, None: all): each lag's mean over the pairs of water it has.
    """
    h = np.asarray(height, np.float64)
    valid = np.ones(h.shape, bool) if valid is None else np.asarray(valid, bool)
    cols = h.shape[1]
    if not valid.any():
        return np.zeros(cols)
    h = np.where(valid, h - h[valid].mean(), 0.0)

    def correlate(a):
        spectrum = np.fft.rfft(a, n=2 * cols, axis=1)
        return np.fft.irfft((spectrum * spectrum.conj()).real.sum(axis=0), n=2 * cols)[:cols]

    auto = correlate(h) / np.maximum(np.rint(correlate(valid.astype(np.float64))), 1.0)
    if auto[0] <= 0:
        return np.zeros(cols)
    return np.sqrt(np.clip(1.0 - auto / auto[0], 0.0, None))


def fade_for_shift(soft: float, offsets: np.ndarray, mismatch: np.ndarray, spacing: float) -> float:
    """The cross-fade width for one frame's move: ``soft``, or wider where the rows move far enough that the
    moved water no longer matches the water it fades into.

    Moved by a third of a wavelength, a crest's skirt meets the next trough: bridged over the crowded sea's
    fade (TMA 144², 7 cells in a 72-cell swell, moved 30 cells) the step bent the water 7x as sharply as the
    sea does. A fade ``FADE_PER_MISMATCH`` of the crest spacing wide per unit of :func:`shift_mismatch` keeps
    the bridge about as curved as the sea; a shift by a whole wavelength lands in step and widens nothing.
    """
    moving = np.abs(np.asarray(offsets, np.float64))
    moving = moving[moving > 0]
    if moving.size == 0 or mismatch.size == 0:
        return soft
    worst = float(np.interp(moving, np.arange(mismatch.size), mismatch).max())
    return max(soft, FADE_PER_MISMATCH * spacing * worst)


FADE_PER_MISMATCH = 0.1


CROWDED = 0.25  # below this share of calm water, the sea counts as crowded with crests
ROUGH_BETWEEN = 0.5  # or when the water between the waves varies by more than this share of the waves' own spread


def cross_fade_width(height: np.ndarray, waves: np.ndarray, margin: int, spacing: float, *,
                     crowded: bool | None = None) -> float:
    """How many cells the moved strip's edge fades over (``move_wave``'s ``soft``), from the first frame.

    A sea crowded with crests needs a wider cross-fade where the moved strip meets water that moved
    differently, never narrower than a tenth of the crest spacing: a fade much narrower than the sea's own
    slopes creases it (TMA 144²: a 3-cell fade in a 72-cell swell gave a 6.6x |Laplacian| spike, a 7-cell one
    1.6x). A swell over calm water does with a narrow one, which keeps the filled water steady.
    """
    if crowded if crowded is not None else sea_is_crowded(height, waves, margin):
        return max(margin / 2.0, spacing / 10.0)
    return max(margin / 5.0, 2.0)


def sea_is_crowded(height: np.ndarray, waves: np.ndarray, margin: int) -> bool:
    """Whether the water between the waves of one frame is a sea of its own rather than calm water.

    Crowded: less than ``CROWDED`` of the frame lies ``margin`` cells clear of every wave, or the water there
    varies by more than ``ROUGH_BETWEEN`` of the waves' own spread (an Ocean bake's troughs are as high-relief
    as its crests; the water around our sample's swell has a tenth of its spread).
    """
    if not waves.any():
        return False
    clear = ~grow(waves, margin)
    if clear.mean() < CROWDED:
        return True
    return float(height[clear].std()) > ROUGH_BETWEEN * float(height[waves].std())

"""Creases a bend leaves, relaxed away: the last step of a bent frame.

Where the moved wave fades into the water around it, or into the water synthesised behind it, the two surfaces
seldom meet with the same slope; where a crest is moved in from the grid's side, what lay past the side is not
there to move in at all, and the fade leaves a cliff as high as the wave. The surface then bends more sharply
there than anything in the sea does: a crease.

A changed cell may bend (its ``|Laplacian|``) as sharply as ``LIMIT`` times the input frame's own 99.9th
percentile, as sharply as it did in the input, or as sharply as the moved wave's own water it shows (a cusp of a
choppy crest stays a cusp). Where a cell bends more, the excess is taken off by raising or lowering the cell
itself, a little at a time, until no cell exceeds its limit or ``PASSES`` steps are done: a crease is rounded off
to the sea's sharpest bend, and everything that bends less is left as it is. Cells the run did not change are
never touched. On the grid's outermost rows and columns a cell's bend along the side is relaxed; its bend across
the side, which :func:`curvature` takes one cell in, is the next cell's (a corner bends along neither side and
is left).
"""

from __future__ import annotations

import numpy as np

from .morph import bbox

# a changed cell bends at most LIMIT times the input frame's 99.9th-percentile |Laplacian| (or as much as it did, or
# as the moved water it shows); the excess is relaxed away in up to PASSES steps, over-relaxed by RELAX (red-black
# successive over-relaxation: on TMA 256² and PM 196² 14 steps a frame, against 73 taking off half the excess a step)
LIMIT = 1.5
PASSES = 300
RELAX = 1.5
# a round of ROUND steps relaxes the box round the cells still creased, SPREAD cells wider than them
ROUND, SPREAD = 10, 8


def curvature(height: np.ndarray) -> np.ndarray:
    """``|Laplacian|`` of a ``(H, W)`` field: the sum of its second differences along the two axes, each
    taken one cell in on the grid's outermost cells along it (a mirrored or carried-on edge reads the slope into
    the side as curvature)."""
    return np.abs(_second_differences(height, edge="inside"))


def _second_differences(height: np.ndarray, *, edge: str) -> np.ndarray:
    """The sum of a field's second differences along both axes, ``(H, W)`` (float32 for float32 heights, else
    float64); on the outermost cells along an axis, that axis's is taken one cell in (``edge="inside"``) or is 0
    (``"none"``: the surface goes on past the side as it leaves it)."""
    a = np.asarray(height)
    a = a if a.dtype in (np.float32, np.float64) else a.astype(np.float64)
    out = np.zeros(a.shape, a.dtype)
    if a.shape[0] >= 3:
        out[1:-1] += _second(a[:-2], a[1:-1], a[2:])
        if edge == "inside":
            out[0] += out[1]
            out[-1] += out[-2]
    if a.shape[1] >= 3:
        along = _second(a[:, :-2], a[:, 1:-1], a[:, 2:])
        out[:, 1:-1] += along
        if edge == "inside":
            out[:, 0] += along[:, 0]
            out[:, -1] += along[:, -1]
    return out


def _second(before, at, after) -> np.ndarray:
    """``before - 2 * at + after`` in that order, in one new array (the frame's whole check is mostly this)."""
    out = np.multiply(at, 2)
    np.subtract(before, out, out=out)
    out += after
    return out


def _own_weight(shape) -> np.ndarray:
    """How much each cell's :func:`_second_differences` (``edge="none"``) changes as the cell itself rises by 1:
    -2 per axis it is not on the outermost cells of."""
    weight = np.zeros(shape)
    for axis, n in enumerate(shape):
        along = np.full(n, -2.0)
        along[[0, -1]] = 0.0
        weight += along.reshape((-1, 1) if axis == 0 else (1, -1))
    return weight


def _excess(local, free, most, tolerance: float):
    """How much more each ``free`` cell of ``local`` bends than ``most`` lets it (signed as its bend), or None where
    none bends more by over ``tolerance``."""
    bend = _second_differences(local, edge="none")
    excess = np.where(free, np.sign(bend) * np.maximum(np.abs(bend) - most, 0.0), 0.0)
    return excess if np.any(np.abs(excess) > tolerance) else None


def _relax(local, free, most, weight, steps: int, tolerance: float) -> None:
    """Up to ``steps`` relaxation steps on ``local`` (in place), stopping once no free cell bends more than it may.

    A step moves each free cell by the excess over its own weight in its bend, which takes the excess off it and
    changes its neighbours': over-relaxed (``RELAX``), the cells of a checkerboard's one colour, then the other's
    (none of a colour is another's neighbour, so each half step does what it means to).
    """
    divide = np.where(free, weight, 1.0)
    rows, cols = np.indices(local.shape)
    colours = ((rows + cols) % 2 == 0, (rows + cols) % 2 == 1)
    for _ in range(steps):
        relaxed = False
        for colour in colours:
            excess = _excess(local, free & colour, most, tolerance)
            if excess is not None:
                local -= RELAX * excess / divide
                relaxed = True
        if not relaxed:
            return


def sharpest(height: np.ndarray) -> float:
    """A frame's yardstick of sharp: its 99.9th-percentile :func:`curvature` (the nearest cell's)."""
    return _top(curvature(np.asarray(height, np.float32)))


def _top(bends: np.ndarray) -> float:
    """The 99.9th percentile of ``bends`` (the nearest cell's)."""
    flat = bends.ravel()
    k = int(round(0.999 * (flat.size - 1)))
    above = flat.size - k  # (the cells from the k-th up)
    if flat.size >= 64 * above and not np.isnan(flat).any():  # (a NaN sorts last, the largest)
        # the value lies among the few largest: a sample's 99th percentile bounds it from below, and only the
        # cells over that bound are sorted (a frame's whole partition took 1 ms, as long as the rest of the check)
        sample = flat[:: max(1, flat.size // 4096)]
        bound = np.partition(sample, int(0.99 * (sample.size - 1)))[int(0.99 * (sample.size - 1))]
        high = flat[flat >= bound]
        if high.size >= above:
            at = high.size - above
            return float(np.partition(high, at)[at])
    return float(np.partition(flat, k)[k])


def smoothed(height: np.ndarray, out: np.ndarray, *, own=None, limit: float = LIMIT,
             passes: int = PASSES) -> np.ndarray:
    """``out`` with its creases relaxed away.

    Parameters
    ----------
    height : (H, W) ndarray of float32
        The input frame.
    out : (H, W) ndarray of float32
        The bent frame.
    own : callable, optional
        ``own(bends)``, ``(H, W)`` float (≥ 0), given ``height``'s :func:`curvature`: how sharply each cell may
        bend in any case (the water's own bend where the moved wave shows it); called only when a cell bends more
        than ``limit`` lets it.
    limit : float
        A changed cell may bend ``limit`` times ``height``'s 99.9th-percentile ``|Laplacian|``, or as much as it
        did in ``height`` (> 0).
    passes : int
        The most relaxation steps (≥ 0).

    Returns
    -------
    (H, W) ndarray of float32
        ``out`` where nothing bends more than it may; the cells the run did not change exactly as they were.
    """
    if limit <= 0:
        raise ValueError(f"a crease's limit must be > 0, got {limit!r}")
    if passes < 0:
        raise ValueError(f"passes must be >= 0, got {passes!r}")
    height = np.asarray(height, np.float32)
    out = np.asarray(out, np.float32)
    changed = out != height
    box = bbox(changed, 1)
    if box is None or passes == 0:
        return out
    r0, r1, c0, c1 = box
    win = (slice(r0, r1), slice(c0, c1))
    bends = curvature(height)  # (the input's, once: the yardstick, each cell's own and the moved water's)
    most = limit * _top(bends)
    if most == 0 or not np.isfinite(out[win]).all():
        # (a frame flat but for what the run put on it has no sharpness to measure against; a relaxed NaN spreads)
        return out
    # a cell may bend as it did: the input's own sharp folds, under a change too small to crease them, stay
    most = np.maximum(most, bends[win])
    if not np.any(changed[win] & (curvature(out[win]) > most)):
        return out  # (the window's own sides are unchanged water or the grid's: read as the frame's)
    if own is not None:
        most = np.maximum(most, own(bends)[win])
    # the window reaches a cell past what changed (unchanged water) but where it ends at the grid's side: a free
    # cell's second differences read the same cells in the window as in the frame
    local, free = out[win].astype(np.float64), changed[win]
    weight = _own_weight(local.shape)
    free = free & (weight != 0)  # (a corner of the grid bends along neither side)
    tolerance = 1e-3 * float(np.min(most))
    done = 0
    while done < passes:
        excess = _excess(local, free, most, tolerance)
        if excess is None:
            break
        # the creases are few and small: relax them on their own box for a while, then look at the whole again
        r0, r1, c0, c1 = bbox(np.abs(excess) > tolerance, SPREAD)
        sub = (slice(r0, r1), slice(c0, c1))
        inside = free[sub].copy()
        for side, at_edge in ((np.s_[0, :], r0 > 0), (np.s_[-1, :], r1 < local.shape[0]),
                              (np.s_[:, 0], c0 > 0), (np.s_[:, -1], c1 < local.shape[1])):
            if at_edge:
                inside[side] = False  # (a cell on the box's side has neighbours outside it)
        steps = min(ROUND, passes - done)
        _relax(local[sub], inside, most[sub], weight[sub], steps, tolerance)
        done += steps
    result = out.copy()
    result[win] = local
    return result

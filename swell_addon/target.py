"""The artist's target curve, reduced to one column per row (paper §4.1).

A target comes as strokes: polylines of ``(col, row)`` points in grid cells, drawn in any direction, possibly
several. Clean strokes that run monotonically along the rows are resampled exactly; scribbly ones (going back
and forth) are rasterised, thinned and reduced to their longest path, as the paper does for sketched curves.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy import ndimage as ndi
from skimage import morphology

from .errors import SwellInputError
from .skeleton import longest_path

FORMULAS = ("LINE", "ARC", "SINE")


def columns_from_strokes(strokes, shape) -> np.ndarray:
    """Target column per row of the grid.

    Parameters
    ----------
    strokes : list of (N, 2) array_like of float
        Each stroke's points as ``(col, row)`` in grid cells.
    shape : tuple of int
        Grid ``(H, W)``.

    Returns
    -------
    (H,) ndarray of float64
        Column per row, NaN on rows the curve does not reach.

    Raises
    ------
    SwellInputError
        When there is no point, a point is not finite, or the curve misses the grid.
    """
    rows, cols = shape
    strokes = [_as_points(s, i) for i, s in enumerate(strokes)]
    strokes = [s for s in strokes if len(s)]
    if not strokes:
        raise SwellInputError("the target curve has no points")
    line = _join(strokes)
    inside = (line[:, 1] >= -0.5) & (line[:, 1] <= rows - 0.5) & (line[:, 0] >= -0.5) & (line[:, 0] <= cols - 0.5)
    if not inside.any():
        lo, hi = line.min(axis=0), line.max(axis=0)
        raise SwellInputError(
            f"the target curve misses the {rows}x{cols} grid (it spans columns {lo[0]:.1f}..{hi[0]:.1f}, "
            f"rows {lo[1]:.1f}..{hi[1]:.1f})"
        )
    drow = np.diff(line[:, 1])
    if len(line) >= 2 and (np.all(drow > 0) or np.all(drow < 0)):
        out = _resample_monotonic(line, rows)
    else:
        out = _rasterise_and_thin(line, shape)
    out[(out < -0.5) | (out > cols - 0.5)] = np.nan
    if np.isnan(out).all():
        raise SwellInputError(f"the target curve has no row inside the {rows}x{cols} grid")
    return out


def _as_points(stroke, i):
    a = np.asarray(stroke, dtype=np.float64)
    if a.size == 0:
        return a.reshape(0, 2)
    if a.ndim != 2 or a.shape[1] != 2:
        raise SwellInputError(f"target stroke {i} must be a list of [col, row] pairs, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise SwellInputError(f"target stroke {i} has a NaN or infinite point")
    return a


def _join(strokes):
    """Orient every stroke to run along increasing rows and chain them in row order."""
    oriented = [s if s[-1, 1] >= s[0, 1] else s[::-1] for s in strokes]
    oriented.sort(key=lambda s: s[:, 1].mean())
    line = np.concatenate(oriented)
    keep = np.ones(len(line), bool)
    keep[1:] = np.any(np.diff(line, axis=0) != 0, axis=1)
    return line[keep]


def _resample_monotonic(line, rows):
    order = np.argsort(line[:, 1])
    r, c = line[order, 1], line[order, 0]
    grid = np.arange(rows, dtype=np.float64)
    out = np.interp(grid, r, c)
    out[(grid < r[0] - 1e-9) | (grid > r[-1] + 1e-9)] = np.nan
    return out


def _rasterise_and_thin(line, shape):
    rows, cols = shape
    seg = np.diff(line, axis=0)
    steps = np.maximum(1, np.ceil(np.abs(seg).max(axis=1) * 3).astype(int)) if len(line) > 1 else np.array([1])
    pts = [line[:1]]
    for a, d, n in zip(line[:-1], seg, steps):
        u = np.arange(1, n + 1)[:, None] / n
        pts.append(a + u * d)
    pts = np.concatenate(pts)
    rr, cc = np.rint(pts[:, 1]).astype(int), np.rint(pts[:, 0]).astype(int)
    ok = (rr >= 0) & (rr < rows) & (cc >= 0) & (cc < cols)
    img = np.zeros(shape, bool)
    img[rr[ok], cc[ok]] = True
    img = ndi.binary_closing(ndi.binary_dilation(img), iterations=1)
    path = longest_path(morphology.skeletonize(img))
    out = np.full(rows, np.nan)
    if path.size:
        sums = np.bincount(path[:, 0], weights=path[:, 1], minlength=rows)
        counts = np.bincount(path[:, 0], minlength=rows)
        hit = counts > 0
        out[hit] = sums[hit] / counts[hit]
    return out


def formula_strokes(kind: str, shape, *, column: float, amplitude: float = 0.0, periods: float = 1.0,
                    row_start: float = 0.0, row_end: float | None = None, samples: int = 256):
    """A parametric target as one stroke.

    Parameters
    ----------
    kind : {'LINE', 'ARC', 'SINE'}
        Straight line along the rows at ``column``; a bow whose middle sits ``amplitude`` cells further along +x;
        a sine of ``amplitude`` cells with ``periods`` periods over the rows.
    shape : tuple of int
        Grid ``(H, W)``.
    column : float
        Column of the curve's base line.
    row_start, row_end : float
        Rows spanned (default: the whole grid).

    Returns
    -------
    list of one (samples, 2) ndarray of (col, row)
    """
    rows, _ = shape
    kind = kind.upper()
    if kind not in FORMULAS:
        raise SwellInputError(f"unknown target formula {kind!r} (use one of {', '.join(FORMULAS)})")
    row_end = rows - 1 if row_end is None else row_end
    if not row_end > row_start:
        raise SwellInputError(f"target formula rows must increase, got {row_start}..{row_end}")
    r = np.linspace(row_start, row_end, samples)
    u = (r - row_start) / (row_end - row_start)
    if kind == "LINE":
        c = np.full_like(r, column)
    elif kind == "ARC":
        c = column + amplitude * (1 - (2 * u - 1) ** 2)
    else:
        c = column + amplitude * np.sin(2 * np.pi * periods * u)
    return [np.stack([c, r], axis=1)]


def load_target_json(path) -> list:
    """Strokes from a JSON file ``{"points": [[col, row], ...]}`` or ``{"strokes": [[[col, row], ...], ...]}``."""
    p = Path(path)
    if not p.is_file():
        raise SwellInputError(f"{p}: no such target file")
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise SwellInputError(f"{p}: not valid JSON ({e})") from None
    if not isinstance(data, dict) or not ({"points", "strokes"} & set(data)):
        raise SwellInputError(f"{p}: expected an object with 'points' or 'strokes'")
    strokes = data.get("strokes", [data.get("points")])
    if not isinstance(strokes, list) or not strokes:
        raise SwellInputError(f"{p}: 'strokes' must be a non-empty list")
    out = []
    for i, s in enumerate(strokes):
        if not isinstance(s, list) or not all(
            isinstance(q, list) and len(q) == 2 and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                        for v in q) for q in s
        ):
            raise SwellInputError(f"{p}: stroke {i} must be a list of [col, row] number pairs")
        out.append(np.asarray(s, dtype=np.float64).reshape(-1, 2))
    if not any(len(s) for s in out):
        raise SwellInputError(f"{p}: the target has no points")
    return out


def check_overlap(target: np.ndarray, skeleton_rows: np.ndarray) -> None:
    """Raise when the target shares no row with the wave it should move."""
    if not np.any(~np.isnan(target) & ~np.isnan(skeleton_rows)):
        t = np.flatnonzero(~np.isnan(target))
        s = np.flatnonzero(~np.isnan(skeleton_rows))
        span = lambda a: f"{a[0]}..{a[-1]}" if a.size else "none"  # noqa: E731
        raise SwellInputError(f"the target (rows {span(t)}) shares no row with the wave (rows {span(s)})")

"""The fill's split into a smooth surface and a texture: beyond the paper.

The paper synthesises the heights themselves (eq. 11–13). On a sea of long smooth slopes (a Blender Ocean
bake) that copies windows at other levels and turns the fill grainy (19x the sea's |Laplacian|), so by default
(``FillParams.structure > 0``) the heights are split into a smooth surface and the rest; the surface is
continued across the hole as a membrane from its rim (Laplace's equation, :func:`membrane`; Poisson's where the
hole is mostly the moved wave's own skirt, :func:`guided_curvature`), the texture is synthesised by the paper's
search, and the two are added.
"""

from __future__ import annotations

import threading
from contextlib import contextmanager

import numpy as np
from scipy import linalg, sparse
from scipy import ndimage as ndi
from scipy.sparse import csgraph
from scipy.sparse import linalg as sparse_linalg
from threadpoolctl import ThreadpoolController

from .morph import bbox

CROSS = ndi.generate_binary_structure(2, 1)
_BLAS = {"controller": None, "users": 0, "limiter": None}  # one limit for every thread that asks for it
_BLAS_LOCK = threading.Lock()


@contextmanager
def one_blas_thread():
    """Context manager: BLAS and LAPACK on one thread while it (or another thread's) is open.

    LAPACK's banded Cholesky of a hole's narrow band (45 wide) ran 3x slower when OpenBLAS split it across
    the threads of a 2-core machine, and a peel's matrix product of the fill (200 × 122 by 122 × 400) 15%
    slower; the bend runs its frames' other stages on the second core instead. The limit is the process's:
    the first thread in sets it and the last one out restores it, so a thread leaving never lifts it under
    another still inside (the products would then round differently from one run to the next).
    """
    with _BLAS_LOCK:
        if _BLAS["users"] == 0:
            if _BLAS["controller"] is None:  # made on first use, after scipy has loaded its BLAS
                _BLAS["controller"] = ThreadpoolController()
            _BLAS["limiter"] = _BLAS["controller"].limit(limits=1, user_api="blas")
        _BLAS["users"] += 1
    try:
        yield
    finally:
        with _BLAS_LOCK:
            _BLAS["users"] -= 1
            if _BLAS["users"] == 0:
                _BLAS["limiter"].restore_original_limits()
                _BLAS["limiter"] = None


def with_structure(out, hole, unknown, prev, sigma, search, held=None, parts=None, *, reach=None):
    """The smooth surface continued as a membrane from the rim, plus the texture ``search`` synthesises.

    ``search(texture, prev_texture)`` fills the hole of the texture and returns ``(filled, extra)``; the
    result is ``(out, extra)`` with ``out``'s hole cells replaced. ``held = (cells, heights)``: more cells,
    outside the hole, where the membrane holds the given heights. ``parts``: :func:`structure_parts` of the
    same arguments, worked out beforehand (they need nothing of ``prev``). ``reach``: how many cells past the
    hole ``search`` reads ``prev_texture`` (None: it may read it anywhere); the texture is then made only there.
    """
    _, texture, surface = parts if parts is not None else structure_parts(out, hole, unknown, sigma, held)
    prev_texture = None
    if prev is not None:
        prev_texture = texture_of(np.asarray(prev, np.float32), sigma, None if reach is None else (hole, reach))
    filled, extra = search(texture, prev_texture)
    filled = match_grain(filled, hole, ~unknown)
    out[hole] = surface[hole] + filled[hole]
    return out, extra


def texture_of(field, sigma, near=None):
    """``field`` less its Gaussian blur (``sigma``, edges ``"nearest"``), ``(H, W)`` float32.

    ``near = (mask, reach)``: made only on ``mask``'s box grown by ``reach`` cells (0 elsewhere), from a box a
    blur's radius wider, so that there it is the same to the bit as made on the whole frame (a Gaussian's value
    depends on the cells within its radius only, and the wider box's edges are past them or are the frame's own).
    """
    if near is None:
        return field - ndi.gaussian_filter(field, sigma, mode="nearest")
    mask, reach = near
    out = np.zeros(field.shape, np.float32)
    inner = bbox(mask, reach)
    if inner is None:
        return out
    i0, i1, j0, j1 = inner
    wider = int(4.0 * sigma + 0.5) + 1  # scipy's radius, at its default truncate of 4, and a cell
    rows, cols = field.shape
    r0, r1, c0, c1 = max(i0 - wider, 0), min(i1 + wider, rows), max(j0 - wider, 0), min(j1 + wider, cols)
    sub = field[r0:r1, c0:c1]
    made = sub - ndi.gaussian_filter(sub, sigma, mode="nearest")
    out[i0:i1, j0:j1] = made[i0 - r0 : i1 - r0, j0 - c0 : j1 - c0]
    return out


def structure_parts(out, hole, unknown, sigma, held=None, guide=None):
    """``(smooth, texture, surface)`` of a frame whose ``hole`` is to be filled (see :func:`with_structure`):
    the smooth surface of the known cells, their texture (the rest; 0 elsewhere), and the membrane across the
    hole, each ``(H, W)`` float32. ``guide``, ``(H,)`` weights in [0, 1] or None: on each row, the share of the
    frame's own smooth curvature (its values under the hole blurred by ``sigma``) the membrane keeps."""
    known = ~unknown
    smooth = low_pass(out, known, sigma)
    texture = np.where(known, out - smooth, np.float32(0))
    lap = None if guide is None else guided_curvature(out, hole, sigma, guide)
    if held is None:
        surface = membrane(out, hole, known, guess=smooth, lap=lap)
    else:
        cells, heights = held
        surface = membrane(np.where(cells, heights, out), hole, known | cells, guess=smooth, lap=lap)
    return smooth, texture, surface


def guided_curvature(field, hole, sigma, rows):
    """``(H, W)`` float64: ``rows[r]`` times the Laplacian of ``field`` blurred by ``sigma``, on the hole's box."""
    lap = np.zeros(field.shape)
    box = bbox(hole, int(np.ceil(3 * sigma)) + 2)
    if box is None:
        return lap
    r0, r1, c0, c1 = box
    blurred = ndi.gaussian_filter(np.asarray(field[r0:r1, c0:c1], np.float64), sigma, mode="nearest")
    lap[r0:r1, c0:c1] = np.asarray(rows, np.float64)[r0:r1, None] * ndi.laplace(blurred)
    return lap


# the blurs match_grain tries, smallest first (cells)
GRAIN_SIGMAS = (0.5, 0.6, 0.7, 0.85, 1.0, 1.2, 1.4, 1.7, 2.0, 2.5)
# the known water within this many cells of the hole is the most relief the synthesised texture may have
RIM_RELIEF = 4


def match_grain(texture: np.ndarray, hole: np.ndarray, known: np.ndarray) -> np.ndarray:
    """The synthesised texture on ``hole`` blurred just enough that its curvature per unit of relief is the
    known water's, then scaled back to the relief it had, or to the relief of the known water on the hole's rim
    when that is less.

    Efros–Leung copies every cell from its own source, so neighbouring cells of the fill come from different
    windows: on a smooth sea (an Ocean bake, most of whose texture is slopes a few cells long) those seams
    show as grain, the fill's |Laplacian| 1.3-1.7x the sea's around at the same relief. Water whose own
    texture is that fine (the sample) is not blurred. The rim's relief caps it because the candidates come
    from the whole band around the hole: on a choppy sea the texture lives on the sharp crests, and copied onto
    the smooth back face a bend uncovers it made that water 2.3x as curved as it was (TMA 144², the Ocean
    modifier's displaced surface).
    """
    if not hole.any():
        return texture
    box = bbox(hole, max(8, RIM_RELIEF))
    if box is None:
        return texture
    sub = (slice(box[0], box[1]), slice(box[2], box[3]))
    t, h, k = texture[sub].astype(np.float64), hole[sub], known[sub]
    trial = _smoothed_to_grain(t, h, k)
    relief = float(t[h].std())
    rim = ndi.binary_dilation(h, structure=CROSS, iterations=RIM_RELIEF) & k
    if rim.sum() >= 50:
        relief = min(relief, float(t[rim].std()))
    spread = float(trial[h].std())
    if trial is t and not spread > relief * (1 + 1e-6):
        return texture
    if spread > 1e-12:
        trial = np.where(h, trial * (relief / spread), trial)
    out = texture.copy()
    out[sub] = trial.astype(np.float32)
    return out


def _smoothed_to_grain(t, h, k):
    """``t`` (float64) with its ``h`` cells blurred by the least of :data:`GRAIN_SIGMAS` that brings their
    grain (:func:`_grain`) to within 5% of the ``k`` cells'; ``t`` itself when it is no grainier already."""
    inner_k = ndi.binary_erosion(k, structure=CROSS, iterations=2)
    inner_h = ndi.binary_erosion(h, structure=CROSS)
    if inner_k.sum() < 50 or inner_h.sum() < 20:
        return t
    want = _grain(t, inner_k)
    if not _grain(t, inner_h) > want * 1.05:
        return t
    for sigma in GRAIN_SIGMAS:
        trial = np.where(h, ndi.gaussian_filter(t, sigma, mode="nearest"), t)
        if _grain(trial, inner_h) <= want * 1.05:
            break
    return trial


def _grain(field, cells):
    """Mean |Laplacian| over the std of ``field`` on ``cells``: how rough it is for its relief."""
    lap = np.abs(ndi.laplace(field))[cells]
    spread = float(field[cells].std())
    return float(lap.mean()) / spread if spread > 1e-12 else 0.0


def low_pass(field: np.ndarray, known: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur of ``field`` over the ``known`` cells only (normalised convolution), ``(H, W)`` float32."""
    k = known.astype(np.float32)
    num = ndi.gaussian_filter(np.where(known, field, 0).astype(np.float32), sigma, mode="nearest")
    den = ndi.gaussian_filter(k, sigma, mode="nearest")
    return np.where(den > 1e-6, num / np.maximum(den, 1e-6), field).astype(np.float32)


def membrane(field: np.ndarray, solve: np.ndarray, known: np.ndarray, *, guess: np.ndarray | None = None,
             rtol: float = 1e-6, lap: np.ndarray | None = None) -> np.ndarray:
    """``field`` with its ``solve`` cells replaced by the smoothest surface through the ``known`` cells around.

    Solves Laplace's equation on the ``solve`` cells, one sparse system with one unknown per cell: known
    neighbours hold the surface, any other neighbour (the frame's edge, cells about to be covered) leaves it
    free. With ``lap`` (``(H, W)``), Poisson's equation instead: the surface's Laplacian on the ``solve`` cells is
    ``lap``'s, except on a part that touches no known cell (there ``lap`` has nothing to stand on, and the pull
    below would balance its whole sum). A faint pull towards the known mean keeps such a part well defined. The system
    is symmetric positive definite. A hole left by a moved wave is a strip, so with its cells numbered across
    the strip the matrix is narrowly banded and a banded Cholesky solve (LAPACK) is exact and fastest; a hole
    too wide for that is solved by conjugate gradients started from ``guess`` (a blur of the known water),
    with a direct sparse solve if they do not converge.
    """
    rows, cols = field.shape
    r_idx, c_idx = np.nonzero(solve)
    n = r_idx.size
    out = np.array(field, np.float32, copy=True)
    if n == 0:
        return out
    index = np.full(field.shape, -1, np.int64)
    index[r_idx, c_idx] = np.arange(n)
    pull = 1e-4
    diag = np.full(n, pull)
    rhs = np.full(n, pull * float(field[known].mean()))
    if lap is not None:
        rhs -= np.asarray(lap, np.float64)[r_idx, c_idx] * _held_parts(solve, known)[r_idx, c_idx]
    i_list, j_list = [], []
    for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        nr, nc = r_idx + dy, c_idx + dx
        inside = (nr >= 0) & (nr < rows) & (nc >= 0) & (nc < cols)
        me, rr, cc = np.flatnonzero(inside), nr[inside], nc[inside]
        other = index[rr, cc]
        free, fixed = other >= 0, known[rr, cc]
        diag[me[free | fixed]] += 1.0
        i_list.append(me[free])
        j_list.append(other[free])
        np.add.at(rhs, me[fixed], field[rr[fixed], cc[fixed]])
    i_all, j_all = np.concatenate(i_list), np.concatenate(j_list)
    banded = _banded_solve(r_idx, c_idx, diag, i_all, j_all, rhs)
    if banded is not None:
        out[r_idx, c_idx] = banded
        return out
    a = sparse.csr_matrix((np.concatenate([diag, -np.ones(i_all.size)]),
                           (np.concatenate([np.arange(n), i_all]), np.concatenate([np.arange(n), j_all]))),
                          shape=(n, n))
    x0 = None if guess is None else np.asarray(guess, np.float64)[r_idx, c_idx]
    x, info = sparse_linalg.cg(a, rhs, x0=x0, rtol=rtol, maxiter=4 * n + 100)
    out[r_idx, c_idx] = x if info == 0 else sparse_linalg.spsolve(a.tocsc(), rhs)
    return out


def _held_parts(solve, known):
    """``(H, W)`` bool: the ``solve`` cells of the 4-connected parts that touch a ``known`` cell."""
    out = np.zeros(solve.shape, bool)
    box = bbox(solve, 1)
    if box is None:
        return out
    sub = (slice(box[0], box[1]), slice(box[2], box[3]))
    parts, _ = ndi.label(solve[sub], structure=CROSS)
    touching = np.unique(parts[ndi.binary_dilation(known[sub], structure=CROSS) & solve[sub]])
    out[sub] = np.isin(parts, touching[touching > 0])
    return out


BANDED_MAX_ENTRIES = 1 << 21  # 8 MiB of float32 band storage; wider holes go to conjugate gradients


def _banded_solve(r_idx, c_idx, diag, i_all, j_all, rhs):
    """Solve ``(diag - adjacency) x = rhs`` by banded Cholesky, or None when no numbering keeps the band narrow."""
    n = r_idx.size
    upper = i_all < j_all
    values = np.concatenate([diag, np.full(int(upper.sum()), -1.0)])
    rows = np.concatenate([np.arange(n), i_all[upper]])
    cols = np.concatenate([np.arange(n), j_all[upper]])
    return banded_spd_solve(r_idx, c_idx, (values, rows, cols), rhs)


def spd_solve(matrix, solve: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve a sparse symmetric positive definite system with one unknown per ``solve`` cell (C order):
    banded Cholesky when a numbering keeps the band narrow, else a direct sparse solve."""
    r_idx, c_idx = np.nonzero(solve)
    coo = sparse.triu(matrix, format="coo")
    # in double precision: a least-squares system's normal equations square its condition number (float32 was
    # off by up to 7e-3 of the solution on a 60-cell fade)
    x = banded_spd_solve(r_idx, c_idx, (coo.data, coo.row, coo.col), rhs, dtype=np.float64)
    return x if x is not None else sparse_linalg.spsolve(sparse.csc_matrix(matrix), rhs)


def banded_spd_solve(r_idx, c_idx, upper, rhs, *, dtype=np.float32):
    """Solve the SPD system given by its upper triangle ``(values, rows, cols)`` (diagonal included) by banded
    Cholesky, or None when no numbering keeps the band narrow.

    Cells are numbered component by component (of the matrix's graph), each across its narrower direction (row
    by row or column by column), which keeps every coupled pair within the band of the widest row or column of
    one component.
    """
    values, i_all, j_all = upper
    n = r_idx.size
    graph = sparse.coo_matrix((np.ones(i_all.size, np.int8), (i_all, j_all)), shape=(n, n))
    count, labels = csgraph.connected_components(graph, directed=False)
    # each component across its own narrower side: a ring's or a thin piece's band is then the piece's width
    spans = []
    for v in (r_idx, c_idx):
        lo, hi = np.full(count, n + v.max()), np.full(count, -1)
        np.minimum.at(lo, labels, v)
        np.maximum.at(hi, labels, v)
        spans.append(hi - lo)
    by_row = (spans[1] <= spans[0])[labels]
    major, minor = np.where(by_row, r_idx, c_idx), np.where(by_row, c_idx, r_idx)
    pos = np.empty(n, np.int64)
    pos[np.lexsort((minor, major, labels))] = np.arange(n)
    width = int(np.abs(pos[i_all] - pos[j_all]).max()) if i_all.size else 0
    if (width + 1) * n > BANDED_MAX_ENTRIES:
        return None
    # float32 by default, in LAPACK's layout, so the solve works in place: the band is the fill's largest array,
    # and single precision stays within 2e-6 of the float64 solve on the sample's holes (Laplace's equation)
    band = np.zeros((width + 1, n), dtype, order="F")
    lo, hi = np.minimum(pos[i_all], pos[j_all]), np.maximum(pos[i_all], pos[j_all])
    band[width + lo - hi, hi] = values
    b = np.empty(n, dtype)
    b[pos] = rhs
    with one_blas_thread():
        return linalg.solveh_banded(band, b, overwrite_ab=True, overwrite_b=True, check_finite=False)[pos]

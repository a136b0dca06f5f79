"""The straightforward per-pixel Efros–Leung hole fill: the reference bench/run.py times ours against, and the
tests compare it with. Never used by the add-on."""

from dataclasses import replace

import numpy as np
from scipy import ndimage as ndi

from swell_addon.holefill import CROSS, FillParams, candidate_centres, gaussian_window, whole_windows
from swell_addon.structure import with_structure


def naive_fill(frame, hole, calm, *, prev=None, params=None, rng=None, ignore=None):
    """The straightforward per-pixel Efros–Leung reference, for benchmarks and cross-checks.

    Same distance and the same kind of candidate set as :func:`fill`, but one hole cell at a time: each cell's
    window is compared with every candidate window by broadcasting, with no batching, expansion or reuse.
        """
    params = (params or FillParams()).validate()
    rng = rng if rng is not None else np.random.default_rng(0)
    out = np.asarray(frame, np.float32).copy()
    hole = hole.copy()
    w, r = params.window, params.window // 2
    rows, cols = out.shape
    unknown = hole if ignore is None else hole | ignore
    if params.structure > 0:  # the same split as fill(): the per-pixel search runs on the texture
        texture_params = replace(params, structure=0.0)

        def search(texture, prev_texture):
            return naive_fill(texture, hole, calm, prev=prev_texture, params=texture_params, rng=rng,
                              ignore=ignore), None

        return with_structure(out, hole, unknown, prev, params.structure, search)[0]
    centres = candidate_centres(whole_windows(calm & ~unknown, w), hole, window=w, band=params.band,
                                limit=params.candidates, rng=rng)
    cand = np.stack([out[c // cols - r : c // cols + r + 1, c % cols - r : c % cols + r + 1] for c in centres])
    gauss = gaussian_window(w).reshape(w, w)
    alpha = params.alpha if prev is not None else 1.0
    pad_prev = np.pad(np.asarray(prev, np.float32), r, mode="reflect") if prev is not None else None
    known = ~unknown
    while hole.any():
        rim = hole & ndi.binary_dilation(known | (ignore if ignore is not None else False), CROSS)
        rim = rim if rim.any() else hole
        pad_val = np.pad(out, r, mode="reflect")
        pad_known = np.pad(known, r, constant_values=False)
        for i, j in zip(*np.nonzero(rim)):
            q = pad_val[i : i + w, j : j + w]
            m = pad_known[i : i + w, j : j + w]
            d = alpha * np.sum(gauss * m * (q - cand) ** 2, axis=(1, 2))
            if pad_prev is not None:
                d += (1 - alpha) * np.sum(gauss * (pad_prev[i : i + w, j : j + w] - cand) ** 2, axis=(1, 2))
            ok = np.flatnonzero(d <= d.min() * (1 + params.epsilon) + 1e-12)
            out[i, j] = cand[ok[rng.integers(ok.size)], r, r]
        known |= rim
        hole &= ~rim
    return out

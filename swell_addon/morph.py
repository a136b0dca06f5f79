"""Small morphology helpers shared by the stages (scipy underneath, cropped to where the mask is)."""

from __future__ import annotations

import numpy as np
from scipy import ndimage as ndi


def bbox(mask: np.ndarray, pad: int = 0):
    """``(r0, r1, c0, c1)`` of the mask's True cells grown by ``pad`` and clipped to the array, or None."""
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    h, w = mask.shape
    return (max(rows[0] - pad, 0), min(rows[-1] + pad + 1, h), max(cols[0] - pad, 0), min(cols[-1] + pad + 1, w))


def grow(mask: np.ndarray, radius: float) -> np.ndarray:
    """Cells within Euclidean distance ``radius`` of the mask (a disk dilation), computed on the mask's box."""
    box = bbox(mask, int(np.ceil(radius)) + 1)
    if box is None or radius <= 0:
        return mask.copy()
    r0, r1, c0, c1 = box
    out = np.zeros(mask.shape, bool)
    out[r0:r1, c0:c1] = ndi.distance_transform_edt(~mask[r0:r1, c0:c1]) <= radius
    return out

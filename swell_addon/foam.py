"""Foam and vertical velocity per cell and frame, from the heights or a video (beyond the paper).

Foam comes where the video is brighter than the water usually is (breaking water is white), when the shot has
a video; else where a crest stands above the water around it (its height over a Gaussian of a quarter of the
crest spacing). It stays behind as a fading trail once the crest has moved on, as the foam an Ocean
modifier leaves does: ``foam_t = max(source_t, trail · foam_(t-1))``. Velocity is the heights' central
difference in time (the grid's points move only up and down), for motion blur and exports.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np
from scipy import ndimage as ndi

from .errors import SwellInputError
from .skeleton import wavelength

TRAIL = 0.9  # foam kept from one frame to the next where no crest renews it (half gone in ~7 frames)
FOAM_FROM, FOAM_FULL = 0.35, 0.85  # crest height over its surroundings, as a share of the shot's tallest
SCALE_FRAMES = 8
# with a video, the brightness over the water's usual level that counts as the foam's full scale is at least
# this (the frames in [0, 1]): a render or a clip with no white water in it then has no foam, instead of foam on
# its lit slopes and glints (Blender Ocean renders lit by a low sun stand up to 0.24 over their median: 8-23% of
# the sea was foam before; 0.4 still left 0.57 on TMA 144²'s glints); the sample's white crests stand 0.51 over
VIDEO_CONTRAST = 0.5


def foam_and_velocity(frames: Sequence[np.ndarray], *, fps: float, trail: float = TRAIL,
                      video: Sequence[np.ndarray] | None = None) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Per frame, ``(foam, velocity)``: each ``(H, W)`` float32.

    Parameters
    ----------
    frames : sequence of (H, W) ndarray of float
        Heights, frame by frame (``len`` and indexing; read in order, and up to 8 spread frames first for
        the foam's scale).
    fps : float
        Frames per second, > 0: the velocity is in height units per second.
    trail : float
        Share of the foam kept from one frame to the next, in [0, 1).
    video : sequence of (H, W) ndarray, optional
        The video's brightness frame by frame, in [0, 1] (or 0-255 as uint8), moved with the wave as the
        heights were (``SynthResult.video``). Given, the foam is where the water is brighter than its usual
        brightness (breaking water is white), instead of where a crest stands above the water around it.

    Yields
    ------
    foam : (H, W) ndarray of float32 in [0, 1]
    velocity : (H, W) ndarray of float32
        ``dh/dt``: central difference, one-sided at the first and last frame (0 for a single frame).
    """
    n = len(frames)
    if n == 0:
        return
    if not np.isfinite(fps) or fps <= 0:
        raise SwellInputError(f"fps must be > 0, got {fps!r}")
    if not 0.0 <= trail < 1.0:
        raise SwellInputError(f"foam trail must be in [0, 1), got {trail!r}")
    if video is not None and len(video) != n:
        raise SwellInputError(f"{len(video)} video frames for {n} height frames")
    first = np.asarray(frames[0], np.float32)
    picks = np.unique(np.linspace(0, n - 1, min(n, SCALE_FRAMES)).astype(int))
    if video is None:
        sigma = max(1.0, wavelength(first[None]) / 4.0)

        def standing(i, height):
            return _above(height, sigma)
    else:
        # how much brighter than the water's usual brightness (the median of the spread frames)
        level = np.float32(np.median([np.median(_brightness(video[i])) for i in picks]))

        def standing(i, height):
            return _brightness(video[i]) - level
    # the tallest crest (the brightest foam) of up to 8 frames spread over the shot sets the scale: a shot that
    # opens on calm water does not foam on its ripples (or all over, once the swell comes)
    scale = max(max(float(np.percentile(standing(i, np.asarray(frames[i], np.float32)), 99.5)) for i in picks),
                1e-9 if video is None else VIDEO_CONTRAST)
    foam = None
    prev, cur = None, first
    for i in range(n):
        nxt = np.asarray(frames[i + 1], np.float32) if i + 1 < n else None
        u = np.clip((standing(i, cur) / scale - FOAM_FROM) / (FOAM_FULL - FOAM_FROM), 0.0, 1.0)
        source = u * u * (3.0 - 2.0 * u)
        foam = source if foam is None else np.maximum(source, trail * foam)
        yield foam.astype(np.float32), _velocity(prev, cur, nxt, fps)
        prev, cur = cur, nxt


def _brightness(frame) -> np.ndarray:
    """A video frame in [0, 1], float32 (uint8 frames are 0-255)."""
    a = np.asarray(frame)
    return a.astype(np.float32) / np.float32(255.0) if a.dtype == np.uint8 else a.astype(np.float32, copy=False)


def _above(height, sigma):
    """How far each cell stands above the water around it (a Gaussian of ``sigma`` cells)."""
    return height - ndi.gaussian_filter(height, sigma, mode="nearest")


def _velocity(prev, cur, nxt, fps):
    if prev is not None and nxt is not None:
        return ((nxt - prev) * (0.5 * fps)).astype(np.float32)
    if nxt is not None:
        return ((nxt - cur) * fps).astype(np.float32)
    if prev is not None:
        return ((cur - prev) * fps).astype(np.float32)
    return np.zeros_like(cur, np.float32)

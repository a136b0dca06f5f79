"""The shot around a grid, as numbers: the ocean ring that continues the grid to the horizon, and a camera that
frames the wave (no bpy; ``blender/shot.py`` builds them).

Grid-local metres throughout: ``x`` along the columns, ``y`` along the rows (:func:`grid_coords`), ``z`` up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import SwellInputError

FAR = 6000.0  # metres from the grid to the ring's outer edge: a 1-pixel error at the horizon from 2 m up
RING_GROWTH = 1.12  # each ring line this much farther from the last than the one before


def _outward(first: float, far: float, growth: float) -> np.ndarray:
    """Distances of lines past an edge: ``first·growth``, then each step ``growth`` times the last, to ``far``."""
    steps = first * growth ** np.arange(1, 400)
    out = np.cumsum(steps)
    return out[: int(np.searchsorted(out, far)) + 1]


def robust_std(values) -> float:
    """The spread of ``values`` (any shape) as a normal distribution's std, from the median absolute deviation:
    a sea's few tall crests or a flat beach do not weigh on it."""
    v = np.asarray(values, np.float64).ravel()
    return 1.4826 * float(np.median(np.abs(v - np.median(v))))


def ring_mesh(rows: int, cols: int, cell_size: float, *, far: float = FAR, growth: float = RING_GROWTH):
    """A flat sea around a ``rows × cols`` grid, with a hole exactly the grid's size.

    Its inner edge has a vertex at every grid edge vertex (so the two surfaces meet point for point), and its
    lines grow apart geometrically outwards, so it reaches ``far`` metres with few vertices.

    Returns
    -------
    co : (N, 3) ndarray of float32
        Vertex positions in grid-local metres, ``z`` = 0.
    quads : (F, 4) ndarray of int32
        Counter-clockwise seen from above (normals up, like the grid's).
    """
    if rows < 2 or cols < 2:
        raise SwellInputError(f"a grid needs at least 2x2 vertices for a sea around it, got {rows}x{cols}")
    if not cell_size > 0:
        raise SwellInputError(f"cell size must be > 0, got {cell_size!r}")
    out = _outward(cell_size, far, growth)
    xs = np.r_[-out[::-1], np.arange(cols) * cell_size, (cols - 1) * cell_size + out]
    ys = np.r_[-out[::-1], np.arange(rows) * cell_size, (rows - 1) * cell_size + out]
    n = out.size
    ny, nx = ys.size, xs.size
    inside = np.zeros((ny - 1, nx - 1), bool)
    inside[n : n + rows - 1, n : n + cols - 1] = True
    fr, fc = np.nonzero(~inside)
    v0 = fr * nx + fc
    quads = np.stack([v0, v0 + 1, v0 + nx + 1, v0 + nx], axis=1)
    used = np.unique(quads)
    index = np.full(ny * nx, -1, np.int64)
    index[used] = np.arange(used.size)
    gx, gy = np.meshgrid(xs, ys)
    co = np.stack([gx.ravel()[used], gy.ravel()[used], np.zeros(used.size)], axis=1).astype(np.float32)
    return co, index[quads].astype(np.int32)


@dataclass
class Framing:
    """Where the wave is in the shot's hero frame.

    Attributes
    ----------
    x, y : float
        The crest's middle, grid-local metres.
    travel : int
        +1 when the wave travels towards +x, -1 towards -x.
    amplitude : float
        The crest's height over the frame's median level, metres (≥ a tenth of the frame's relief).
    level : float
        The frame's median height: the open sea's level.
    trough : float
        The frame's lowest height.
    length : float
        The crest's length across the rows it crosses, metres (0 when unknown).
    """

    x: float
    y: float
    travel: int
    amplitude: float
    level: float
    trough: float
    length: float = 0.0


def frame_wave(height: np.ndarray, cell_size: float, line=None, later_line=None) -> Framing:
    """Find the wave to frame in one frame of heights.

    Parameters
    ----------
    height : (H, W) ndarray of float
        The hero frame, metres.
    cell_size : float
    line : (H,) ndarray of float, optional
        The moved crest's column per row in that frame (NaN where absent). Without it, the crest is each
        row's highest cell.
    later_line : (H,) ndarray of float, optional
        The same crest some frames later: which way it travels (else +x).
    """
    h = np.asarray(height, np.float64)
    rows = np.arange(h.shape[0])
    if line is None or not np.isfinite(line).any():
        line = np.argmax(h, axis=1).astype(np.float64)
    ok = np.isfinite(line)
    col = float(np.median(line[ok]))
    row = float(np.median(rows[ok]))
    cells = np.clip(np.rint(line[ok]).astype(int), 0, h.shape[1] - 1)
    level = float(np.median(h))
    relief = float(np.ptp(h))
    amplitude = max(float(np.median(h[rows[ok], cells])) - level, 0.1 * relief, 1e-3)
    travel = 1
    if later_line is not None:
        both = ok & np.isfinite(later_line)
        if both.any() and float(np.median(later_line[both] - line[both])) < 0:
            travel = -1
    length = float(np.ptp(rows[ok])) * cell_size
    return Framing(x=col * cell_size, y=row * cell_size, travel=travel, amplitude=amplitude, level=level,
                   trough=float(h.min()), length=length)


def vertical_fov(lens: float, sensor: float, aspect: float) -> float:
    """Vertical field of view (radians) of a camera whose sensor width fits the frame's width (16:9 etc.)."""
    return 2.0 * math.atan(sensor / 2.0 / lens / aspect)


def camera_pose(framing: Framing, *, lens: float = 35.0, sensor: float = 36.0, aspect: float = 16 / 9,
                oblique: float = 25.0):
    """A shoreline camera for the wave: on the side the wave travels to, looking back at its face from
    ``oblique`` degrees off its travel (so the crest runs across the frame at a slant and its bend shows), at
    the height of a low drone, with the horizon on the upper third line.

    Twenty crest heights away, or a quarter of the crest's length when that is farther: a low, long swell
    (a coastal run's 0.4 m crests 200 m long) seen from 8 m is a flat sheet; from a quarter of its length the
    frame holds the crest, the water ahead of it and the next crests. The camera is a quarter of its distance
    up, so the crest is seen from 14° above as the distance grows.

    Returns
    -------
    location : tuple of 3 float
        Grid-local metres.
    rotation : tuple of 3 float
        XYZ Euler angles (radians) of a Blender camera (which looks along its local -Z).
    pitch : float
        Radians below the horizontal the camera looks.
    """
    a = framing.amplitude
    distance = max(20.0 * a, 0.25 * framing.length, 8.0)
    height = framing.level + max(0.25 * distance, 1.7)
    # the horizon sits tan(pitch)/tan(fov/2) above the frame's centre: a third of the half-height is the line
    pitch = math.atan(math.tan(vertical_fov(lens, sensor, aspect) / 2.0) / 3.0)
    phi = math.radians(oblique)
    back = (framing.travel * math.cos(phi), math.sin(phi))  # from the crest to the camera
    location = (framing.x + distance * back[0], framing.y + distance * back[1], height)
    yaw = math.atan2(back[0], -back[1])  # a camera turned by yaw about z looks along (-sin yaw, cos yaw)
    return location, (math.pi / 2 - pitch, 0.0, yaw), pitch

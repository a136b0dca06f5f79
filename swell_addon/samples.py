"""The built-in sample: a procedural coastal swell with its foam video and ground truth.

The primary wave is one crest line that bends along ``y`` and travels along ``+x`` with an asymmetric
cross-section (sharp crest, steep shoreward face, long gentle back). Two weaker parallel swells follow it,
and a dispersive directional spectrum (deep-water ``omega = sqrt(g k)``) adds small moving detail.
The "video" is what a camera
looking down would see: dark water, bright foam on the crest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import SwellInputError
from .heightfield import HeightSequence

GRAVITY = 9.81


@dataclass
class Sample:
    """What :func:`make_sample` returns.

    Attributes
    ----------
    seq : HeightSequence
        Heights ``(T, H, W)`` float32 metres.
    video : (T, H, W) ndarray of uint8
        Gray frames, foam bright.
    crest : (T, H) ndarray of float
        The primary wave's true crest column per row and frame, NaN where it is absent.
    """

    seq: HeightSequence
    video: np.ndarray
    crest: np.ndarray


def make_sample(
    *, rows: int = 288, cols: int = 352, frames: int = 64, seed: int = 0, cell_size: float = 0.25, fps: float = 24.0
) -> Sample:
    """Generate the sample swell.

    Parameters
    ----------
    rows, cols : int
        Grid size (``H``, ``W``), each ≥ 32.
    frames : int
        Number of frames ``T`` ≥ 1.
    seed : int
        Seed of every random choice; the same seed gives the same sample.
    cell_size : float
        Metres per cell.
    fps : float
        Frame rate.

    Returns
    -------
    Sample
    """
    if rows < 32 or cols < 32:
        raise SwellInputError(f"sample size {rows}x{cols} is too small, need at least 32x32")
    if frames < 1:
        raise SwellInputError(f"sample frames must be >= 1, got {frames}")
    rng = np.random.default_rng(seed)
    t = np.arange(frames, dtype=np.float32)
    y = np.arange(rows, dtype=np.float32)
    x = np.arange(cols, dtype=np.float32)
    scale = cols / 352.0  # shapes are designed at 288x352 and scale with the grid

    # every wave is added into one heights array and one foam array: the sample peaks at about 3x its heights
    heights = np.zeros((frames, rows, cols), np.float32)
    foam = np.zeros_like(heights)
    crest, presence = _primary_crest(rng, t, y, rows, cols, scale)
    _add_swell(heights, foam, crest, presence, x, scale, amplitude=1.2)
    for lag, amp in ((0.26, 0.35), (0.48, 0.22)):
        sec_crest, sec_presence = _primary_crest(rng, t, y, rows, cols, scale, lag=lag * cols)
        _add_swell(heights, foam, sec_crest, sec_presence, x, scale, amplitude=amp, foam_scale=amp / 1.2)
    detail = _detail(rng, frames, rows, cols, cell_size, fps, std=0.03)
    heights += detail

    texture = _foam_texture(rng, rows, cols)
    shift = np.round(crest - crest[:1]).astype(np.int64)  # foam texture rides with the crest
    video = np.empty((frames, rows, cols), np.uint8)
    col = np.arange(cols)[None, :]
    for i in range(frames):  # frame by frame: a (T, H, W) index array would be twice the heights' size
        foam_tex = np.take_along_axis(texture, (col - shift[i][:, None]) % cols, axis=1)
        gray = 0.22 + 2.5 * detail[i] + foam[i] * (0.55 + 0.35 * foam_tex)
        video[i] = np.clip(gray * 255.0, 0, 255)

    truth = np.where((presence >= 0.5) & (crest >= 0) & (crest <= cols - 1), crest, np.nan)
    seq = HeightSequence(heights, cell_size=cell_size, fps=fps, source="sample")
    return Sample(seq=seq, video=video, crest=truth.astype(np.float64))


def _primary_crest(rng, t, y, rows, cols, scale, *, lag=0.0):
    """Crest column ``(T, H)`` and presence ``(H,)`` in [0, 1] of one swell line."""
    x0 = 0.40 * cols - lag
    speed = 0.9 * scale * (1 + 0.1 * rng.standard_normal())
    phase = rng.uniform(0, 2 * np.pi, 3)
    yn = y / rows
    bend = (
        10 * scale * np.sin(2 * np.pi * 0.8 * yn + phase[0])
        + 4 * scale * np.sin(2 * np.pi * 1.7 * yn + phase[1])
        + 14 * scale * (yn - 0.5) ** 2
    )
    wobble = 2.5 * scale * np.sin(2 * np.pi * 1.1 * yn[None, :] + phase[2] + 0.04 * t[:, None])
    crest = x0 + speed * t[:, None] + bend[None, :] + wobble
    ends = 0.08 + 0.02 * rng.uniform(-1, 1, 2)
    presence = _smoothstep((yn - ends[0]) / 0.05) * _smoothstep((1 - ends[1] - yn) / 0.05)
    return crest.astype(np.float32), presence.astype(np.float32)


def _smoothstep(u):
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3 - 2 * u)


def _add_swell(heights, foam, crest, presence, x, scale, *, amplitude, foam_scale=None):
    """Add one crest line with an asymmetric cross-section to ``heights``, its foam to ``foam`` (``(T, H, W)``).

    Foam of a weaker line (``foam_scale``, its share of the primary's) shows only where it is brighter.
    """
    f32 = np.float32
    frames, rows = crest.shape
    front, back = f32(5.0 * scale), f32(12.0 * scale)
    reach = 8 * float(back)  # exp(-8^1.5) < 1e-9: nothing of the wave beyond this
    wiggle = np.cos(np.linspace(0, 5, rows, dtype=np.float32))
    along = (presence * (f32(0.85) + f32(0.15) * wiggle))[:, None]
    for t in range(frames):  # only the columns near this frame's crest
        lo, hi = max(int(crest[t].min() - reach), 0), min(int(crest[t].max() + reach) + 1, x.size)
        if lo >= hi:
            continue
        d = x[None, lo:hi] - crest[t][:, None]
        u = np.abs(d) / np.where(d >= 0, front, back)
        profile = np.exp(-(u * np.sqrt(u)))  # u^1.5: a sharp, Stokes-like crest over a long flat back
        v = (d - f32(2.2) * front) / front
        trough = f32(-0.12) * np.exp(-(v * v))
        heights[t, :, lo:hi] += f32(amplitude) * along * (profile + trough)
        lit = np.clip((profile - f32(0.45)) / f32(0.4), f32(0), f32(1))
        lit = along * lit * np.where(d >= 0, f32(1.0), f32(0.8))
        if foam_scale is None:
            foam[t, :, lo:hi] = lit
        else:
            np.maximum(foam[t, :, lo:hi], lit * foam_scale, out=foam[t, :, lo:hi])


def _detail(rng, frames, rows, cols, cell_size, fps, *, std):
    """Small moving detail from a directional deep-water spectrum, ``(T, H, W)`` float32 with the given std."""
    ky = np.fft.fftfreq(rows, d=cell_size)[:, None] * 2 * np.pi
    kx = np.fft.rfftfreq(cols, d=cell_size)[None, :] * 2 * np.pi
    k = np.hypot(kx, ky)
    k_peak = 2 * np.pi / (12 * cell_size)
    with np.errstate(divide="ignore", invalid="ignore"):
        cos_dir = np.where(k > 0, kx / k, 0.0)
        spectrum = np.where(k > 0, (k / k_peak) ** -3.0 * np.exp(-1.25 * (k_peak / k) ** 2), 0.0)
    spectrum *= np.clip(cos_dir, 0, None) ** 2
    spectrum[k > 4 * k_peak] = 0.0
    amp = np.sqrt(spectrum) * (rng.standard_normal(k.shape) + 1j * rng.standard_normal(k.shape))
    omega = np.sqrt(GRAVITY * k)
    dt = 1.0 / fps
    out = np.empty((frames, rows, cols), np.float32)
    step = np.exp(-1j * omega * dt)
    coeff = amp.astype(np.complex128)
    total = total_sq = 0.0
    for i in range(frames):  # the moments frame by frame: out.std() would make a temporary the size of out
        frame = np.fft.irfft2(coeff, s=(rows, cols))
        out[i] = frame
        total += float(frame.sum())
        total_sq += float(np.square(frame).sum())
        coeff = coeff * step
    s = np.sqrt(max(total_sq / out.size - (total / out.size) ** 2, 0.0))
    if s > 0:
        out *= np.float32(std / s)
    return out


def _foam_texture(rng, rows, cols):
    """A blotchy foam texture ``(H, W)`` in [0, 1]."""
    from scipy.ndimage import gaussian_filter

    n = gaussian_filter(rng.standard_normal((rows, cols)).astype(np.float32), 1.5, mode="wrap")
    n -= n.min()
    return n / max(float(n.max()), 1e-6)

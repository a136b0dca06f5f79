"""Height fields from a top-down video of the sea: shape from shading, refined non-linearly and along the flow.

The paper starts from heights reconstructed from shoreline video (its ref. [26]); this is that step. Turbid
coastal water is close to matte (Lambertian), so a frame's brightness, over that of flat water, tells the slope
along the sun's direction: ``J = I / I_flat = (sin(el) - cos(el) * dh/dd) / (sin(el) * sqrt(1 + |grad h|^2))``
with ``d`` the unit vector towards the sun in the image. Per frame:

1. **Linear solve.** ``dh/dd ~ tan(el) * (1 - J)``, integrated in the Fourier domain with a Tikhonov term that
   leaves the directions shading cannot see (wave vectors across the light) at zero instead of blowing them up.
2. **Non-linear refinement.** The full Lambertian model is fitted by fixed-point steps: the slope is solved again
   with the darkening ``1 / sqrt(1 + |grad h|^2)`` of the current surface taken out of the brightness, and the
   flat water's brightness re-estimated from the model's mean.
3. **Foam and glints** (brighter than a matte surface lit by that sun can be) carry no slope: their cells are
   filled in the solve by the surface itself (a few Gerchberg-Papoulis passes) and flagged as ``foam``.
4. **Temporal refinement.** Where a frame has foam, the optical flow of the pair of frames before it
   (``skimage.registration``'s iterative Lucas-Kanade, on frames shrunk three times; the foam would hide the
   water it needs) carries the previous frame's surface onto this one, and the carried surface stands in under
   the foam (slope error there 2-4 times lower than the fill alone). A blend of the two everywhere (``temporal``) evens
   out per-frame noise but blurs: on the Ocean renders it cost 1-4% of the crest rows, so it is off by default.

Shading does not give the vertical scale: ``wave_height`` (significant wave height, 4 standard deviations of the
heights) sets it; without it the scale is the matte model's own with the mean brightness that of flat water lit
by the sun alone (no sky light): a sky adds to every cell's brightness and makes the waves come out lower.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from numpy.fft import fftfreq, irfft2, rfft2, rfftfreq
from scipy import ndimage as ndi

from .errors import SwellCancelled, SwellInputError
from .framing import robust_std

MIN_FRAMES = 2  # the flow needs a pair
MIN_CONTRAST = 0.002  # a frame whose brightness spreads less than this (robust std over median) shows no waves
AUTO_ELEVATION = 45.0  # the sun's elevation assumed by ``light=None`` (the azimuth is estimated)
# a slope skewness along the travel this far from 0 settles the sign (linear Ocean bakes: |skew| <= 0.06 in the
# truth, <= 0.13 in their linear solves; the shoaling coastal run: -3.4, and -2.1 in its linear solve)
SKEW_CUE = 0.5
# a skewness of the surface's curvature (smoothed by CREST_SIGMA cells) this far from 0 settles it when the fronts
# do not: a choppy sea's crests are sharper than its troughs are round. The Ocean modifier's displaced surfaces, the
# linear solves of their renders at the estimated axis and 45 degrees: JONSWAP 256², choppiness 1.5, -1.79; TMA 256²,
# 0.5, 1.05; Phillips 144², 0.5, -0.31 (each sign: which side of the axis the estimate was on). The bakes' vertical
# displacement alone, with no chop: |skew| <= 0.14 (0.25 at 1 cell, where the renders' noise skews it more);
# 12 random linear seas shaded as matte water in numpy: <= 0.06
# (test_a_random_linear_sea_is_never_said_to_be_settled_by_its_crests)
CREST_CUE, CREST_SIGMA = 0.2, 2.0
PAD = 16  # cells of mirrored border around each frame for the Fourier solve (the sea does not repeat)


@dataclass
class ReconstructParams:
    """Settings of :func:`reconstruct` (the command line's ``reconstruct`` options)."""

    light: tuple[float, float] | None = field(default=None, metadata={
        "help": "Sun (azimuth, elevation) in degrees: azimuth in the image from +column towards image up; "
                "None estimates the azimuth from the video"})
    wave_height: float | None = field(default=None, metadata={
        "help": "Significant wave height in metres (4 std of the heights); None takes the matte-water scale"})
    iterations: int = field(default=3, metadata={"help": "Non-linear shading refinement steps"})
    regularise: float = field(default=0.05, metadata={
        "help": "Tikhonov weight of the wave directions across the light, which shading cannot see"})
    temporal: float = field(default=0.0, metadata={
        "help": "Weight of the previous frame's surface, carried along the optical flow, blended into each frame "
                "(it always stands in under foam); above 0 it evens out noise but blurs"})

    def validate(self) -> ReconstructParams:
        if self.light is not None:
            az, el = self.light
            if not np.isfinite(az):
                raise SwellInputError(f"light azimuth must be a number of degrees, got {az!r}")
            if not (np.isfinite(el) and 0.0 < el <= 90.0):
                raise SwellInputError(f"light elevation must be in (0, 90] degrees, got {el!r}")
        if self.wave_height is not None and not (np.isfinite(self.wave_height) and self.wave_height > 0):
            raise SwellInputError(f"wave height must be > 0 metres, got {self.wave_height!r}")
        if not 0 <= self.iterations <= 20:
            raise SwellInputError(f"iterations must be in [0, 20], got {self.iterations!r}")
        if not (np.isfinite(self.regularise) and self.regularise > 0):
            raise SwellInputError(f"regularise must be > 0, got {self.regularise!r}")
        if not (np.isfinite(self.temporal) and 0 <= self.temporal <= 4):
            raise SwellInputError(f"temporal weight must be in [0, 4], got {self.temporal!r}")
        return self


@dataclass
class Reconstruction:
    """What :func:`reconstruct` made.

    Attributes
    ----------
    heights : (T, H, W) ndarray of float32
        Metres, mean 0 per frame.
    foam : (T, H, W) ndarray of float32 in [0, 1]
        Water brighter than the matte model allows (breaking water, glints).
    light : tuple of float
        ``(azimuth, elevation)`` in degrees, as given or as estimated.
    light_estimated : bool
        Whether ``light`` came from the video (then its elevation is :data:`AUTO_ELEVATION`, assumed).
    sign_cue : str
        What settled the concave/convex choice of an estimated light: ``"foam"``, ``"fronts"``, ``"crests"``
        or ``"undecided"`` (no foam, no front/back and no crest/trough asymmetry: the sun may be opposite);
        ``"given"`` otherwise.
    scale : str
        ``"wave_height"`` or ``"matte"`` (see the module's notes).
    seconds : dict of str to float
        ``reconstruct`` wall time.
    """

    heights: np.ndarray
    foam: np.ndarray
    light: tuple[float, float]
    light_estimated: bool
    sign_cue: str
    scale: str
    seconds: dict

    def notes(self) -> list[str]:
        """What the reconstruction assumed, one line each, for the command line and Blender's report."""
        az, el = self.light
        out = []
        if self.light_estimated:
            how = {"foam": "the foam on the crests", "fronts": "the wave fronts being steeper than their backs",
                   "crests": "the crests being sharper than the troughs",
                   "undecided": "nothing: the sea shows no foam, no steeper fronts and no sharper crests"}[
                self.sign_cue]
            out.append(f"light estimated: azimuth {az:.0f} degrees (which side settled by {how}); elevation "
                       f"{el:.0f} degrees assumed")
            if self.sign_cue == "undecided":
                out.append(f"the sun may be at azimuth {(az + 180) % 360:.0f} instead (crests and troughs swapped); "
                           "give --light if you know it")
        if self.scale == "matte":
            out.append("vertical scale from the shading (matte water, lit by the sun alone); give the wave height "
                       "to set it")
        return out


def read_video(folder) -> np.ndarray:
    """A folder of gray or colour frames (PNG/JPEG/TIFF/EXR, sorted by name) as ``(T, H, W)`` float32 linear
    brightness (see :func:`read_linear`).

    Raises :class:`SwellInputError` naming the file for a missing folder, an unreadable file, a frame of
    another size than the first, fewer than two frames, or a frame with no contrast.
    """
    from .heightfield import frame_files
    from .video import IMAGE_SUFFIXES

    folder = Path(folder)
    if not folder.is_dir():
        raise SwellInputError(f"{folder}: no such video folder")
    files = frame_files(folder, IMAGE_SUFFIXES)
    if len(files) < MIN_FRAMES:
        raise SwellInputError(f"{folder}: {len(files)} image frame(s); the optical flow needs at least {MIN_FRAMES}")
    first = read_linear(files[0])
    out = np.empty((len(files),) + first.shape, np.float32)
    for i, f in enumerate(files):
        img = first if i == 0 else read_linear(f)
        if img.shape != first.shape:
            raise SwellInputError(f"{f}: frame {i} is {img.shape[0]}x{img.shape[1]}, the first frame "
                                  f"{files[0].name} is {first.shape[0]}x{first.shape[1]}")
        out[i] = img
    check_contrast(out, files)
    return out


def srgb_to_linear(v: np.ndarray) -> np.ndarray:
    """sRGB-encoded values in [0, 1] to linear light (IEC 61966-2-1)."""
    v = np.clip(v, 0.0, 1.0)
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4).astype(np.float32)


def read_linear(path: Path) -> np.ndarray:
    """One frame's brightness in linear light, ``(H, W)`` float32 >= 0.

    EXR frames hold linear light already (channel ``Y``, else ``G`` of RGB, else ``R``); PNG, JPEG and TIFF frames
    are sRGB-encoded, as cameras and renderers write them, and are decoded: shading is linear in light, and
    the encoded values made the waves 40% too low and put a fifth more crest rows off the true crests
    (Ocean renders).
    """
    from .heightfield import read_exr_height
    from .video import read_gray

    path = Path(path)
    if path.suffix.lower() == ".exr":
        return np.maximum(read_exr_height(path), 0.0)
    return srgb_to_linear(read_gray(path))


def check_contrast(video: np.ndarray, files=None) -> None:
    """Refuse a frame whose brightness hardly varies: it shows no waves to reconstruct."""
    for i, frame in enumerate(video):
        spread = robust_std(frame) / max(float(np.median(frame)), 1e-12)
        if spread < MIN_CONTRAST:
            name = files[i] if files is not None else f"frame {i}"
            raise SwellInputError(f"{name}: frame {i} has no contrast (brightness spread {spread:.2%} of its median); "
                                  "it shows no waves")


def sun_direction(azimuth: float) -> np.ndarray:
    """The unit vector towards the sun in the grid's ``(column, row)`` axes (azimuth from +column towards -row)."""
    a = np.radians(azimuth)
    return np.array([np.cos(a), -np.sin(a)])


def integrate_slope(slope: np.ndarray, d: np.ndarray, *, cell: float, regularise: float) -> np.ndarray:
    """The surface whose slope along ``d`` is ``slope`` (dimensionless), in metres, mean 0.

    A Fourier solve of ``i (d . k) H = S`` with Tikhonov weight ``regularise * |k|^2``: the wave vectors across
    ``d``, which a slope along ``d`` does not see, are left at zero. The frame is mirrored ``PAD`` cells out so that
    its edges do not wrap onto each other.
    """
    rows, cols = slope.shape
    pad = min(PAD, rows - 1, cols - 1)
    s = np.pad(slope - slope.mean(), pad, mode="reflect")
    ky = 2 * np.pi * fftfreq(s.shape[0], d=cell)[:, None]
    kx = 2 * np.pi * rfftfreq(s.shape[1], d=cell)[None, :]
    dk = d[0] * kx + d[1] * ky
    denom = dk * dk + regularise * (kx * kx + ky * ky)
    denom[0, 0] = 1.0
    spec = -1j * dk * rfft2(s) / denom
    spec[0, 0] = 0.0
    return irfft2(spec, s=s.shape)[pad : pad + rows, pad : pad + cols]


def _slope_along(h: np.ndarray, d: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """``(dh/dd, sqrt(1 + |grad h|^2))`` of a surface in metres on cells of ``cell`` metres."""
    gy, gx = np.gradient(h, cell)
    return d[0] * gx + d[1] * gy, np.sqrt(1.0 + gx * gx + gy * gy)


def matte_limit(elevation: float) -> float:
    """The brightest a matte surface lit by a sun at ``elevation`` degrees can be, over flat water's."""
    return 1.0 / np.sin(np.radians(elevation))


def _foam_start(j: np.ndarray, elevation: float) -> float:
    """The brightness (over the median) above which a cell is foam or a glint: beyond both the matte limit and
    six robust spreads over the median."""
    mid = float(np.median(j))
    return max(matte_limit(elevation) * mid, mid + 6.0 * robust_std(j))


def bright_cells(frame: np.ndarray, elevation: float) -> np.ndarray:
    """Cells brighter than matte water lit by that sun can be (breaking water, glints), ``(H, W)`` bool."""
    return frame > _foam_start(frame, elevation)


def foam_cells(frame: np.ndarray, elevation: float) -> tuple[np.ndarray, np.ndarray]:
    """``(cells the shading cannot use, foam 0-1)``: the bright cells grown by one, and how far over the start
    each is (full at half as bright again)."""
    start = _foam_start(frame, elevation)
    amount = np.clip((frame - start) / max(0.5 * start, 1e-12), 0.0, 1.0)
    return ndi.binary_dilation(frame > start), amount.astype(np.float32)


def shape_from_shading(frame: np.ndarray, d: np.ndarray, elevation: float, *, cell: float, params,
                       prior: np.ndarray | None = None, foam=None) -> tuple[np.ndarray, np.ndarray]:
    """One frame's surface in metres (matte scale) and its foam, from its brightness.

    ``prior`` (the previous frame's surface carried along the flow) stands in for the foam cells; ``foam``, the
    frame's :func:`foam_cells` when the caller has them already.
    """
    tan_el = np.tan(np.radians(elevation))
    img = frame.astype(np.float64)
    foam, amount = foam_cells(img, elevation) if foam is None else foam
    water = ~foam
    flat = float(np.mean(img[water])) if water.any() else float(np.mean(img))
    j = img / max(flat, 1e-6)
    h = np.zeros_like(img) if prior is None else prior.astype(np.float64)
    slope = tan_el * (1.0 - j)
    for step in range(params.iterations + 1):
        if step:
            # the matte model of the current surface: its darkening taken out, flat water's brightness refitted
            along, norm = _slope_along(h, d, cell)
            model = (1.0 - along / tan_el) / norm
            flat_scale = float(np.mean(j[water])) / max(float(np.mean(model[water])), 1e-6)
            slope = tan_el * (1.0 - j / flat_scale * norm)
        if foam.any():  # no slope seen under foam: the surface's own (or the carried one's) stands in
            slope = np.where(foam, _slope_along(h, d, cell)[0], slope)
        h = integrate_slope(slope, d, cell=cell, regularise=params.regularise)
    return h, amount


FLOW_SHRINK = 3  # the flow is measured on frames this many times smaller: a swell moves smoothly


def flow_between(reference: np.ndarray, moving: np.ndarray) -> np.ndarray:
    """Optical flow ``(2, H, W)`` (rows, columns) with ``reference(x) ~ moving(x + flow)``, measured on frames
    shrunk ``FLOW_SHRINK`` times (iterative Lucas-Kanade, ``skimage.registration.optical_flow_ilk``)."""
    from skimage.registration import optical_flow_ilk

    rows, cols = reference.shape
    f = FLOW_SHRINK
    r2, c2 = rows // f * f, cols // f * f

    def shrink(a):
        return a[:r2, :c2].reshape(r2 // f, f, c2 // f, f).mean(axis=(1, 3))

    small = optical_flow_ilk(shrink(reference), shrink(moving), radius=4, num_warp=2)
    return np.stack([ndi.zoom(f * v, (rows / v.shape[0], cols / v.shape[1]), order=1) for v in small])


def carry(surface: np.ndarray, flow: np.ndarray) -> np.ndarray:
    """``surface`` moved along ``flow`` (see :func:`flow_between`), the edges held."""
    rows, cols = surface.shape
    rr, cc = np.mgrid[0:rows, 0:cols].astype(np.float64)
    return ndi.map_coordinates(surface, [rr + flow[0], cc + flow[1]], order=1, mode="nearest")


def estimate_azimuth_axis(video: np.ndarray, *, frames: int = 8) -> float:
    """The sun's azimuth up to a half turn, in [0, 180) degrees, from the brightness's spectrum.

    Brightness is the slope along the light, ``i (d . k) H(k)``: the spectrum has a notch along the wave
    vectors across the light, whatever the sea's own spectrum. The notch is found in the power per direction
    (each ring of ``|k|`` normalised, so the sea's long waves do not outweigh the rest), averaged over up to
    ``frames`` frames; the light is a quarter turn from it.
    """
    t, rows, cols = video.shape
    picks = np.unique(np.linspace(0, t - 1, min(frames, t)).astype(int))
    ky = fftfreq(rows)[:, None] * np.ones((1, cols // 2 + 1))
    kx = rfftfreq(cols)[None, :] * np.ones((rows, 1))
    radius = np.hypot(kx, ky)
    band = (radius > 2.0 / min(rows, cols)) & (radius < 0.25)  # above the frame's size, below the noise
    # the angle of k in the image's (column, up) axes, folded to [0, 180)
    angle = np.degrees(np.arctan2(-ky, kx)) % 180.0
    power = np.zeros_like(radius)
    window = np.outer(np.hanning(rows), np.hanning(cols))
    for i in picks:
        f = video[i].astype(np.float64)
        power += np.abs(rfft2((f - f.mean()) * window)) ** 2
    rings = np.rint(radius * min(rows, cols)).astype(int)
    ring_mean = np.bincount(rings[band], power[band]) / np.maximum(np.bincount(rings[band]), 1)
    norm = power[band] / np.maximum(ring_mean[rings[band]], 1e-30)
    bins = np.floor(angle[band] / 2.0).astype(int) % 90
    profile = np.bincount(bins, norm, 90) / np.maximum(np.bincount(bins, minlength=90), 1)
    profile = ndi.gaussian_filter1d(profile, 3.0, mode="wrap")  # 6 degrees
    notch = (np.argmin(profile) + 0.5) * 2.0
    return float((notch + 90.0) % 180.0)


def travel_direction(video: np.ndarray, *, pairs: int = 4) -> np.ndarray:
    """The way the pattern moves, ``(rows, columns)`` per frame, median flow over up to ``pairs`` frame pairs."""
    t = video.shape[0]
    picks = np.unique(np.linspace(1, t - 1, min(pairs, t - 1)).astype(int))
    pulls = [np.median(flow_between(video[i], video[i - 1]).reshape(2, -1), axis=1) for i in picks]
    return -np.median(pulls, axis=0)  # frame i at x looks like frame i-1 at x + flow: it moved by -flow


def settle_side(video: np.ndarray, azimuth: float, elevation: float, *, cell: float, params,
                frames: int = 8) -> tuple[int, str]:
    """Whether the sun is at ``azimuth`` (+1) or opposite (-1), and what said so (see :func:`sign_cue`).

    A matte image is the same for a surface lit from one side and the same surface upside down lit from the
    other, so only the sea's physics can tell. It is read on the linear solve of up to ``frames`` frames: the
    non-linear model with a guessed elevation skews the slopes along the light by itself (Ocean renders:
    skewness -1.3 to -2.5 where the sea has 0.0), the linear solve does not (|skew| <= 0.13 there; -2.1 on the
    shoaling coastal run, whose fronts are steep).
    """
    t = video.shape[0]
    picks = np.unique(np.linspace(0, t - 1, min(frames, t)).astype(int))
    d = sun_direction(azimuth)
    linear = replace(params, iterations=0)
    heights = np.stack([shape_from_shading(video[i], d, elevation, cell=cell, params=linear)[0] for i in picks])
    foam = np.stack([bright_cells(video[i], elevation) for i in picks])
    return sign_cue(heights, foam, travel_direction(video))


def sign_cue(heights: np.ndarray, foam: np.ndarray, travel: np.ndarray) -> tuple[int, str]:
    """``(+1 or -1, cue)``: whether ``heights`` are right way up, from physics.

    Breaking water (foam) sits on the crests; without foam, the fronts of travelling waves are steeper than
    their backs, so the slope along the travel direction is skewed towards steep descents; without that, a
    choppy sea's crests are sharp and its troughs wide, so its curvature is skewed towards sharp peaks
    (``"crests"``). None of them: +1, ``"undecided"``.
    """
    if foam.mean() > 0.002:
        on_foam = float(heights[foam].mean()) - float(heights.mean())
        return (1 if on_foam >= 0 else -1), "foam"
    gy, gx = np.gradient(heights, axis=(1, 2))
    u = travel / max(float(np.hypot(*travel)), 1e-9)
    skew = _skewness((u[1] * gx + u[0] * gy).ravel())
    if abs(skew) >= SKEW_CUE:
        return (1 if skew < 0 else -1), "fronts"
    sharp = crest_sharpness(heights)
    if abs(sharp) >= CREST_CUE:
        return (1 if sharp > 0 else -1), "crests"
    return 1, "undecided"


def crest_sharpness(heights: np.ndarray, *, sigma: float = CREST_SIGMA) -> float:
    """The skewness of ``-∇²h`` over ``heights`` ((T, H, W), smoothed by ``sigma`` cells first): positive where
    the crests are sharper than the troughs, negative upside down, about 0 on a linear sea."""
    return _skewness(np.concatenate([-ndi.laplace(ndi.gaussian_filter(np.asarray(f, np.float64), sigma)).ravel()
                                     for f in heights]))


def _skewness(values: np.ndarray) -> float:
    centred = values - values.mean()
    return float(np.mean(centred**3) / max(float(np.mean(centred**2)), 1e-30) ** 1.5)


def reconstruct(video: np.ndarray, *, cell_size: float, params: ReconstructParams | None = None,
                progress=None) -> Reconstruction:
    """Heights and foam of every frame of a top-down video of the sea.

    Parameters
    ----------
    video : (T, H, W) ndarray of float >= 0
        Linear brightness (:func:`read_video`) of frames seen from straight above, image row 0 = grid row 0,
        T >= 2.
    cell_size : float
        Metres per cell (> 0).
    params : ReconstructParams, optional
    progress : callable(fraction, message) -> bool, optional
        Returning False stops with :class:`~swell_addon.errors.SwellCancelled`.

    Returns
    -------
    Reconstruction
    """
    params = (params or ReconstructParams()).validate()
    video = np.asarray(video)
    if video.ndim != 3 or video.shape[0] < MIN_FRAMES:
        raise SwellInputError(f"video must be (T, H, W) with T >= {MIN_FRAMES}, got shape {video.shape}")
    if not (np.isfinite(cell_size) and cell_size > 0):
        raise SwellInputError(f"cell size must be > 0 metres, got {cell_size!r}")
    check_contrast(video)
    t0 = time.perf_counter()
    estimated = params.light is None
    cue = "given"
    if estimated:
        az, el = estimate_azimuth_axis(video), AUTO_ELEVATION
        sign, cue = settle_side(video, az, el, cell=cell_size, params=params)
        if sign < 0:
            az = (az + 180.0) % 360.0
    else:
        az, el = params.light
    d = sun_direction(az)
    t = video.shape[0]
    heights = np.empty(video.shape, np.float32)
    foam = np.empty(video.shape, np.float32)
    prev = None
    for i in range(t):
        prior = None
        # the flow is worth its ~25 ms a frame where shading sees nothing (foam, glints) or a blend is asked for;
        # it is measured on the pair before, whose water the foam does not hide (waves move steadily)
        cells = foam_cells(video[i], el)
        if prev is not None and (params.temporal > 0 or bool(cells[0].any())):
            pair = (i - 1, i - 2) if i >= 2 else (i, i - 1)
            prior = carry(prev, flow_between(video[pair[0]], video[pair[1]]))
        h, foam[i] = shape_from_shading(video[i], d, el, cell=cell_size, params=params, prior=prior, foam=cells)
        if prior is not None and params.temporal > 0:
            h = (h + params.temporal * prior) / (1.0 + params.temporal)
        heights[i] = prev = h
        if progress is not None and progress((i + 1) / t, f"reconstruct {i + 1}/{t}") is False:
            raise SwellCancelled("reconstruction cancelled")
    heights -= heights.mean(axis=(1, 2), keepdims=True)
    scale = "matte"
    if params.wave_height is not None:
        heights *= np.float32(params.wave_height / max(4.0 * float(heights.std()), 1e-12))
        scale = "wave_height"
    return Reconstruction(heights, foam, (float(az), float(el)), estimated, cue, scale,
                          {"reconstruct": time.perf_counter() - t0})

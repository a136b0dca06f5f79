"""Heights from a top-down video (swell_addon.reconstruct), on a sea this project did not make.

The video here is ANUGA's coastal run (tests/corpus/) shaded as matte water in numpy, so the answer is known
exactly; the Cycles renders of the Ocean bakes and of the same run are tested in
tests/blender/test_reconstruct_renders.py.
"""

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
import corpus_checks as cc  # noqa: E402
from ocean_corpus import displaced_surface  # noqa: E402

from swell_addon import cli  # noqa: E402
from swell_addon import reconstruct as rc  # noqa: E402
from swell_addon.errors import SwellInputError  # noqa: E402


def matte(heights, cell, azimuth, elevation, *, ambient=0.0):
    """Linear brightness of matte water under a sun at (azimuth, elevation), ``(T, H, W)``."""
    d = rc.sun_direction(azimuth)
    el = np.radians(elevation)
    gy, gx = np.gradient(heights.astype(np.float64), cell, axis=(1, 2))
    lit = (np.sin(el) - np.cos(el) * (d[0] * gx + d[1] * gy)) / np.sqrt(1 + gx * gx + gy * gy)
    return (0.4 * np.clip(lit, 0, None) + ambient).astype(np.float32)


@pytest.fixture(scope="module")
def coastal():
    z = np.load(cc.COASTAL)
    return z["heights"][:24], float(z["cell_size"]), z["land"][:24]


def test_a_matte_video_with_the_sun_given_gives_back_the_slopes_and_the_crests(coastal):
    heights, cell, land = coastal
    rec = rc.reconstruct(matte(heights, cell, 200.0, 35.0), cell_size=cell,
                         params=rc.ReconstructParams(light=(200.0, 35.0)))
    assert rec.heights.shape == heights.shape and rec.heights.dtype == np.float32
    water = ~land.any(axis=0)
    assert cc.slope_correlation(heights, rec.heights, 200.0, cell, water) >= 0.9
    assert cc.crest_rows_on_truth(rec.heights, heights, land) >= 0.8
    assert rec.light == (200.0, 35.0) and rec.scale == "matte" and not rec.foam.any()


def test_the_matte_scale_comes_out_right_without_sky_light_and_the_wave_height_sets_it_otherwise(coastal):
    heights, cell, land = coastal
    water = ~land.any(axis=0)
    d = rc.sun_direction(160.0)

    def slope_std(h):  # what shading sees: the slope along the light (not the long swell across it)
        return float(np.std([rc._slope_along(f.astype(np.float64), d, cell)[0][water] for f in h]))

    rec = rc.reconstruct(matte(heights, cell, 160.0, 40.0), cell_size=cell, params=rc.ReconstructParams(
        light=(160.0, 40.0)))
    assert 0.8 <= slope_std(rec.heights) / slope_std(heights) <= 1.25
    hs = 4.0 * float(heights.std())
    given = rc.reconstruct(matte(heights, cell, 160.0, 40.0, ambient=0.2), cell_size=cell,
                           params=rc.ReconstructParams(light=(160.0, 40.0), wave_height=hs))
    assert given.scale == "wave_height"
    assert 4.0 * float(given.heights.std()) == pytest.approx(hs, rel=1e-3)


# this long-crested swell travels along the columns; lit from well off that axis (65 degrees), the sea's own
# narrow spread of directions outweighs the light's notch and the estimate is 58 degrees off (see the README)
@pytest.mark.parametrize("azimuth", [0.0, 20.0, 30.0, 150.0, 160.0])
def test_the_estimated_sun_lies_on_the_true_axis(coastal, azimuth):
    heights, cell, _ = coastal
    axis = rc.estimate_azimuth_axis(matte(heights, cell, azimuth, 35.0))
    off = abs((axis - azimuth + 90.0) % 180.0 - 90.0)
    assert off <= 25.0, (axis, azimuth)


def test_the_steeper_wave_fronts_say_which_side_the_sun_is_on(coastal):
    heights, cell, land = coastal
    for azimuth in (200.0, 20.0):  # the same sea lit from either side of the axis
        rec = rc.reconstruct(matte(heights, cell, azimuth, 35.0), cell_size=cell)
        assert rec.light_estimated and rec.sign_cue == "fronts"
        assert abs((rec.light[0] - azimuth + 180.0) % 360.0 - 180.0) <= 30.0, rec.light
        assert cc.slope_correlation(heights, rec.heights, azimuth, cell, ~land.any(axis=0)) >= 0.6


def test_a_sea_with_no_fronts_and_no_foam_is_said_to_be_undecided():
    # a linear sea (sum of sines) is the same upside down: nothing physical can pick the sun's side
    rows, cols, t = 96, 112, 6
    rr, cc_ = np.mgrid[0:rows, 0:cols]
    heights = np.stack([0.3 * np.sin(2 * np.pi * (cc_ - 1.5 * i) / 23.0) + 0.1 * np.sin(
        2 * np.pi * (0.8 * cc_ + 0.6 * rr - 1.1 * i) / 11.0) for i in range(t)])
    rec = rc.reconstruct(matte(heights, 0.5, 0.0, 40.0), cell_size=0.5)
    assert rec.sign_cue == "undecided"
    assert any("instead" in line for line in rec.notes())


def choppy_sea(rows=96, cols=128, frames=6, cell=0.5, *, chop=0.7):
    """Three Gerstner waves, their points moved sideways towards the crests as the Ocean modifier's choppiness
    moves them (by ``chop``; 0: three sines), resampled onto the grid by the corpus tool's own step."""
    yy, xx = np.mgrid[0:rows, 0:cols] * cell
    waves = ((2 * np.pi / 16.0, 0.0, 0.5, 0.0), (0.5, 0.38, 0.25, 1.3), (0.81, -0.39, 0.12, 2.1))  # kx, ky, a, phase
    out = []
    for i in range(frames):
        dx, dy, dz = np.zeros(xx.shape), np.zeros(xx.shape), np.zeros(xx.shape)
        for kx, ky, a, phase in waves:
            k = np.hypot(kx, ky)
            theta = kx * xx + ky * yy - np.sqrt(9.81 * k) * 0.1 * i + phase
            dx -= chop * a * kx / k * np.sin(theta)
            dy -= chop * a * ky / k * np.sin(theta)
            dz += a * np.cos(theta)
        out.append(displaced_surface([dx, dz, dy], np.zeros(xx.shape), cell)[0])
    return np.stack(out), cell


def test_sharper_crests_than_troughs_say_which_side_the_sun_is_on():
    # a choppy sea has no steeper fronts (a Gerstner wave's front is its back's mirror), but its crests are
    # sharp and its troughs wide: upside down, the troughs would be the sharp ones
    heights, cell = choppy_sea()
    for azimuth in (200.0, 20.0):  # the same sea lit from either side of the axis
        rec = rc.reconstruct(matte(heights, cell, azimuth, 35.0), cell_size=cell)
        assert rec.light_estimated and rec.sign_cue == "crests"
        assert abs((rec.light[0] - azimuth + 180.0) % 360.0 - 180.0) <= 30.0, rec.light
        assert cc.slope_correlation(heights, rec.heights, azimuth, cell, np.ones(heights.shape[1:], bool)) >= 0.9
        assert any("sharper than the troughs" in line for line in rec.notes())
    # the same waves with no chop: the same either way up, so nothing settles the side
    flat, _ = choppy_sea(chop=0.0)
    assert abs(rc.crest_sharpness(flat)) < rc.CREST_CUE
    assert rc.reconstruct(matte(flat, cell, 200.0, 35.0), cell_size=cell).sign_cue == "undecided"


def linear_sea(seed, *, n=96, frames=8, cell=0.5, spread=4, peak=20.0):
    """A linear sea of random phases: a Pierson-Moskowitz-like spectrum peaked at ``peak`` cells, spread about a
    random wind direction as ``cos^spread``, travelling by the dispersion relation, std 0.6 m."""
    rng = np.random.default_rng(seed)
    ky, kx = np.meshgrid(*(np.fft.fftfreq(n, cell) * 2 * np.pi,) * 2, indexing="ij")
    k = np.maximum(np.hypot(kx, ky), 1e-9)
    towards = np.cos(np.arctan2(ky, kx) - rng.uniform(0, 2 * np.pi))
    spectrum = np.exp(-1.25 * (2 * np.pi / (peak * cell) / k) ** 2) / k**4 * np.maximum(towards, 0) ** spread
    spectrum[(k < 1e-6) | (k > 0.7 * np.pi / cell)] = 0
    amplitude = np.sqrt(spectrum) * (rng.normal(size=k.shape) + 1j * rng.normal(size=k.shape))
    out = np.stack([np.real(np.fft.ifft2(amplitude * np.exp(-0.15j * np.sqrt(9.81 * k) * i))) for i in range(frames)])
    return (out * (0.6 / out[0].std())).astype(np.float32), cell


def test_a_random_linear_sea_is_never_said_to_be_settled_by_its_crests():
    # the crest cue's threshold stands on the noise of a linear sea's solve, which is the same upside down: here
    # 12 of them, lit from anywhere, read |crest_sharpness| <= 0.06 against the threshold's 0.2
    for seed in range(6):
        for spread in (2, 8):
            heights, cell = linear_sea(seed, spread=spread)
            azimuth = float(np.random.default_rng(100 + seed).uniform(0, 360))
            rec = rc.reconstruct(matte(heights, cell, azimuth, 30.0, ambient=0.05), cell_size=cell)
            assert rec.sign_cue == "undecided", (seed, spread)


def test_foam_is_found_and_the_surface_under_it_is_carried_from_the_frame_before(coastal):
    heights, cell, land = coastal
    video = matte(heights, cell, 200.0, 35.0)
    rows, cols = heights.shape[1:]
    rr, cc_ = np.mgrid[0:rows, 0:cols]
    blob = (rr - 70) ** 2 + (cc_ - 60) ** 2 < 8**2
    video[5][blob] = 1.2  # white water, far brighter than matte water can be
    params = rc.ReconstructParams(light=(200.0, 35.0))
    rec = rc.reconstruct(video[:6], cell_size=cell, params=params)
    assert rec.foam[5][blob].mean() > 0.9 and rec.foam[5][~blob].mean() < 0.01
    d = rc.sun_direction(200.0)
    alone, _ = rc.shape_from_shading(video[5], d, 35.0, cell=cell, params=params)

    def slope_error(h):  # under the foam
        return np.abs(rc._slope_along(h.astype(np.float64), d, cell)[0]
                      - rc._slope_along(heights[5].astype(np.float64), d, cell)[0])[blob].mean()

    assert slope_error(rec.heights[5]) < 0.5 * slope_error(alone)


def test_png_frames_are_decoded_from_srgb_and_exr_frames_read_as_linear(tmp_path):
    Image.fromarray(np.full((8, 8), 128, np.uint8)).save(tmp_path / "a.png")
    assert rc.read_linear(tmp_path / "a.png")[0, 0] == pytest.approx(0.2158, abs=1e-3)
    from swell_addon import write_exr_channels

    write_exr_channels(tmp_path / "b.exr", {"Y": np.full((8, 8), 3.5, np.float32)})
    assert rc.read_linear(tmp_path / "b.exr")[0, 0] == pytest.approx(3.5)


def _frames(folder, video):
    folder.mkdir()
    for i, f in enumerate(video):
        Image.fromarray((255 * np.clip(f, 0, 1) ** (1 / 2.2)).astype(np.uint8)).save(folder / f"f_{i:03d}.png")
    return folder


def test_the_command_line_writes_heights_and_foam_and_reports_the_light(coastal, tmp_path, capsys):
    heights, cell, _ = coastal
    folder = _frames(tmp_path / "video", matte(heights[:6], cell, 200.0, 35.0))
    out = tmp_path / "h.npz"
    assert cli.main(["reconstruct", "--video", str(folder), "--cell-size", str(cell), "--fps", "2",
                     "--light", "200,35", "--out", str(out), "--json"]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["frames"] == 6 and line["shape"] == [6, *heights.shape[1:]] and line["light"] == [200.0, 35.0]
    assert set(line["seconds"]) == {"load", "reconstruct", "total"}
    z = np.load(out)
    assert z["heights"].shape == z["foam"].shape == (6, *heights.shape[1:])
    assert float(z["cell_size"]) == pytest.approx(cell) and float(z["fps"]) == 2.0
    assert cli.main(["reconstruct", "--video", str(folder), "--cell-size", str(cell), "--fps", "2",
                     "--out", str(tmp_path / "auto.npz")]) == 0
    assert "elevation 45 degrees assumed" in capsys.readouterr().out


def _refused(capsys, *argv):
    assert cli.main(["reconstruct", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    return err[0]


def test_bad_videos_are_refused_with_the_file_and_the_problem(coastal, tmp_path, capsys):
    heights, cell, _ = coastal
    good = matte(heights[:3], cell, 200.0, 35.0)
    base = ["--cell-size", "1.5", "--fps", "2", "--out", str(tmp_path / "o.npz")]
    sizes = _frames(tmp_path / "sizes", good)
    Image.fromarray(np.zeros((10, 12), np.uint8)).save(sizes / "f_001.png")
    assert "f_001.png" in _refused(capsys, "--video", str(sizes), *base)
    one = _frames(tmp_path / "one", good[:1])
    assert "at least 2" in _refused(capsys, "--video", str(one), *base)
    broken = _frames(tmp_path / "broken", good)
    (broken / "f_002.png").write_bytes(b"not a png")
    assert "f_002.png" in _refused(capsys, "--video", str(broken), *base)
    flat = _frames(tmp_path / "flat", np.full_like(good, 0.4))
    msg = _refused(capsys, "--video", str(flat), *base)
    assert "no contrast" in msg and "f_000.png" in msg
    for light in ("90,95", "90,0"):
        assert "elevation" in _refused(capsys, "--video", str(sizes), "--light", light, *base)
    assert "--cell-size" in _refused(capsys, "--video", str(one), "--cell-size", "0", "--fps", "2",
                                     "--out", str(tmp_path / "o.npz"))


def test_bad_parameters_are_refused_with_the_value():
    with pytest.raises(SwellInputError, match="120"):
        rc.ReconstructParams(light=(0.0, 120.0)).validate()
    with pytest.raises(SwellInputError, match="-1"):
        rc.ReconstructParams(wave_height=-1.0).validate()
    with pytest.raises(SwellInputError, match="T >= 2"):
        rc.reconstruct(np.ones((1, 8, 8), np.float32), cell_size=1.0)

import numpy as np
import pytest

from swell_addon.errors import SwellInputError
from swell_addon.heightfield import HeightSequence, load_heights, save_exr_sequence, save_npz


def test_npz_round_trip_keeps_heights_and_cell_size(tmp_path, rng):
    h = rng.normal(size=(3, 10, 12)).astype(np.float32)
    save_npz(tmp_path / "a.npz", HeightSequence(h, cell_size=0.5))
    seq = load_heights(tmp_path / "a.npz")
    np.testing.assert_array_equal(seq.heights, h)
    assert seq.cell_size == 0.5


def test_exr_folder_round_trip(tmp_path, rng):
    h = rng.normal(size=(2, 9, 11)).astype(np.float32)
    save_exr_sequence(tmp_path / "exr", h)
    np.testing.assert_array_equal(load_heights(tmp_path / "exr").heights, h)


def test_ocean_bake_rgba_reads_green_as_height(tmp_path, rng):
    import OpenEXR

    g = rng.normal(size=(12, 10)).astype(np.float32)
    rgba = np.stack([g * 0, g, g * 0, np.ones_like(g)], axis=-1).astype(np.float16)
    for i in range(2):
        OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage},
                     {"RGBA": rgba}).write(str(tmp_path / f"disp_{i:04d}.exr"))
    np.testing.assert_allclose(load_heights(tmp_path).heights[1], g.astype(np.float16), atol=1e-6)


def test_png16_sequence_scales_heights(tmp_path):
    from PIL import Image

    for i in range(2):
        a = np.full((9, 9), 65535 * (i + 1) // 2, np.uint16)
        Image.fromarray(a).save(tmp_path / f"f{i}.png")
    seq = load_heights(tmp_path, height_scale=2.0)
    np.testing.assert_allclose(seq.heights[:, 0, 0], [1.0, 2.0], atol=1e-4)


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda p: np.save(p / "x.npy", np.zeros((8, 8))), "frames, rows, columns"),
        (lambda p: np.save(p / "x.npy", np.zeros((0, 8, 8))), "no frames"),
        (lambda p: np.save(p / "x.npy", np.array([[["a"] * 8] * 8])), "numeric"),
        (lambda p: np.save(p / "x.npy", np.array([1, "a"], dtype=object), allow_pickle=True), "pickled"),
        (lambda p: (p / "x.npy").write_bytes(b"\x93NUMPY garbage"), "x.npy"),
    ],
)
def test_bad_npy_is_refused_with_a_clear_message(tmp_path, make, message):
    make(tmp_path)
    with pytest.raises(SwellInputError, match=message):
        load_heights(tmp_path / "x.npy")


def test_npz_without_heights_names_what_it_found(tmp_path):
    np.savez(tmp_path / "x.npz", depth=np.zeros((2, 8, 8)))
    with pytest.raises(SwellInputError, match="no array named 'heights'.*depth"):
        load_heights(tmp_path / "x.npz")


def test_exr_frames_of_different_sizes_name_the_frame(tmp_path):
    save_exr_sequence(tmp_path, np.zeros((1, 9, 9), np.float32), prefix="a_")
    save_exr_sequence(tmp_path, np.zeros((1, 10, 9), np.float32), prefix="b_")
    with pytest.raises(SwellInputError, match="b_0001.exr: frame 1 is 10x9"):
        load_heights(tmp_path)


def test_truncated_exr_is_reported(tmp_path):
    save_exr_sequence(tmp_path, np.zeros((2, 9, 9), np.float32))
    f = sorted(tmp_path.glob("*.exr"))[1]
    f.write_bytes(f.read_bytes()[:40])
    with pytest.raises(SwellInputError, match="not a readable EXR"):
        load_heights(tmp_path)


def test_free_memory_comes_from_psutil_where_it_is_installed(monkeypatch):
    import psutil

    from swell_addon.heightfield import free_memory

    monkeypatch.setattr(psutil, "virtual_memory", lambda: type("vm", (), {"available": 123456789})())
    assert free_memory() == 123456789

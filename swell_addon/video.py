"""Gray video frames for the wave mask (foam bright on the crest)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import SwellInputError
from .heightfield import frame_files, read_exr_height

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".exr")


def load_video(folder, shape) -> np.ndarray:
    """Read an image sequence matching a height grid.

    Parameters
    ----------
    folder : str or Path
        Folder of PNG/JPG/TIFF/EXR frames, sorted by name, one per height frame.
    shape : tuple of int
        ``(T, H, W)`` of the height field. Frames whose size is a clean integer multiple or fraction of
        ``(H, W)`` are resampled (block mean or repetition); other sizes are refused.

    Returns
    -------
    (T, H, W) ndarray of float32 in [0, 1]
    """
    files = _video_files(folder, shape)
    t, rows, cols = shape
    out = np.empty(shape, np.float32)
    for i, f in enumerate(files):
        out[i] = _fit(read_gray(f), rows, cols, f, i)
    return out


def video_frames(folder, shape):
    """As :func:`load_video`, but each frame is read when it is asked for (the streaming core's input)."""
    from .frames import LazyFrames

    files = _video_files(folder, shape)
    t, rows, cols = shape
    return LazyFrames(t, (rows, cols), np.float32,
                      lambda i: _fit(read_gray(files[i]), rows, cols, files[i], i).astype(np.float32))


def _video_files(folder, shape) -> list[Path]:
    """The frame files of a video folder, one per height frame (else a clear error)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise SwellInputError(f"{folder}: no such video folder")
    files = frame_files(folder, IMAGE_SUFFIXES)
    if not files:
        raise SwellInputError(f"{folder}: no image frames (.png, .jpg, .tif, .exr)")
    if len(files) != shape[0]:
        raise SwellInputError(f"{folder}: {len(files)} video frames, but the height field has {shape[0]}")
    return files


def read_gray(path: Path) -> np.ndarray:
    if path.suffix.lower() == ".exr":
        a = read_exr_height(path)
        lo, hi = float(a.min()), float(a.max())
        return (a - lo) / (hi - lo) if hi > lo else np.zeros_like(a)
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            im.load()
            a = np.asarray(im.convert("F") if im.mode not in ("I;16", "I;16B", "I") else im, dtype=np.float32)
            full = 65535.0 if im.mode.startswith("I") else 255.0
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError) as e:
        raise SwellInputError(f"{path}: not a readable image ({e})") from None
    return np.clip(a / full, 0, 1)


def _fit(img, rows, cols, path, i):
    h, w = img.shape
    if (h, w) == (rows, cols):
        return img
    if h % rows == 0 and w % cols == 0 and h // rows == w // cols:
        f = h // rows
        return img.reshape(rows, f, cols, f).mean(axis=(1, 3))
    if rows % h == 0 and cols % w == 0 and rows // h == cols // w:
        f = rows // h
        return np.repeat(np.repeat(img, f, axis=0), f, axis=1)
    raise SwellInputError(f"{path}: video frame {i} is {h}x{w}, which does not match the {rows}x{cols} grid "
                          "by a whole factor")

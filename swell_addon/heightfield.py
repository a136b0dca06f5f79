"""Height-field sequences: read, validate, write.

A sequence is a ``(T, H, W)`` ndarray of float32 heights in metres; axis 1 is the row (``y``), axis 2 the
column (``x``), row 0 first. Readers accept ``.npz`` (key ``heights``), ``.npy``, a folder of EXR files (one
per frame) and a folder of 16-bit PNG files. Every reader validates what it reads and raises
:class:`~swell_addon.errors.SwellInputError` naming the file and the problem.
"""

from __future__ import annotations

import os
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import SwellInputError

EXR_SUFFIXES = (".exr",)
PNG_SUFFIXES = (".png",)
MIN_GRID = 8


@dataclass
class HeightSequence:
    """A validated height-field sequence.

    Attributes
    ----------
    heights : (T, H, W) ndarray of float32
        Heights in metres, finite.
    cell_size : float
        Distance between neighbouring grid cells in metres, > 0.
    fps : float
        Frames per second of the source, > 0.
    source : str
        Where the sequence came from (for messages).
    land : (H, W) or (T, H, W) ndarray of bool, optional
        Dry cells (never part of a wave), when the source says which they are.
    """

    heights: np.ndarray
    cell_size: float = 1.0
    fps: float = 24.0
    source: str = "<memory>"
    land: np.ndarray | None = None

    def __post_init__(self):
        self.heights = validate_heights(self.heights, source=self.source)
        if self.land is not None:
            self.land = validate_land(self.land, self.heights.shape, source=self.source)
        if not np.isfinite(self.cell_size) or self.cell_size <= 0:
            raise SwellInputError(f"{self.source}: cell_size must be > 0, got {self.cell_size!r}")
        if not np.isfinite(self.fps) or self.fps <= 0:
            raise SwellInputError(f"{self.source}: fps must be > 0, got {self.fps!r}")

    @property
    def frames(self) -> int:
        return self.heights.shape[0]

    @property
    def grid_shape(self) -> tuple[int, int]:
        return self.heights.shape[1:]


def validate_heights(heights, *, source: str = "<memory>") -> np.ndarray:
    """Check a height array and return it as C-contiguous float32 ``(T, H, W)``.

    A single ``(H, W)`` frame is refused: a sequence needs a time axis.

    Raises
    ------
    SwellInputError
        On a wrong number of dimensions, an empty or too small grid, a non-numeric dtype, or NaN/inf values
        (the message gives the first bad frame).
    """
    a = np.asarray(heights)
    if a.dtype.kind not in "fiu" or a.dtype.kind == "b":
        raise SwellInputError(f"{source}: heights must be numeric, got dtype {a.dtype}")
    if a.ndim != 3:
        raise SwellInputError(f"{source}: heights must be a (frames, rows, columns) array, got shape {a.shape}")
    t, h, w = a.shape
    if t == 0:
        raise SwellInputError(f"{source}: the sequence has no frames (shape {a.shape})")
    if h < MIN_GRID or w < MIN_GRID:
        raise SwellInputError(f"{source}: grid {h}x{w} is too small, need at least {MIN_GRID}x{MIN_GRID}")
    a = np.ascontiguousarray(a, dtype=np.float32)
    finite = np.isfinite(a).reshape(t, -1).all(axis=1)
    if not finite.all():
        bad = int(np.flatnonzero(~finite)[0])
        raise SwellInputError(f"{source}: frame {bad} has NaN or infinite heights")
    return a


def validate_land(land, shape, *, source: str = "<memory>") -> np.ndarray:
    """Check a dry-cell mask against a ``(T, H, W)`` sequence: bool, ``(H, W)`` or ``(T, H, W)``."""
    a = np.asarray(land)
    if a.dtype != bool:
        raise SwellInputError(f"{source}: 'land' must be a boolean array, got dtype {a.dtype}")
    if a.shape not in (tuple(shape[1:]), tuple(shape)):
        raise SwellInputError(f"{source}: 'land' has shape {a.shape}; the heights need {tuple(shape[1:])} or "
                              f"{tuple(shape)}")
    return a


def turned(seq: HeightSequence, quarter_turns: int) -> HeightSequence:
    """``seq`` turned ``quarter_turns`` quarter turns over its rows and columns (``numpy.rot90``, from the rows
    towards the columns): its heights and its dry land."""
    k = quarter_turns % 4
    if k == 0:
        return seq
    land = None if seq.land is None else np.ascontiguousarray(np.rot90(seq.land, k, axes=(-2, -1)))
    return HeightSequence(np.ascontiguousarray(np.rot90(seq.heights, k, axes=(1, 2))), cell_size=seq.cell_size,
                          fps=seq.fps, source=seq.source, land=land)


def load_heights(path, *, cell_size: float | None = None, height_scale: float = 1.0, fps: float = 24.0):
    """Read a height-field sequence from a file or a folder.

    Parameters
    ----------
    path : str or Path
        ``.npz`` (array ``heights``; optional ``cell_size``, ``fps`` and a boolean ``land`` of dry cells),
        ``.npy``, or a folder of ``.exr`` or
        16-bit ``.png`` frames, sorted by name.
    cell_size : float, optional
        Overrides the file's cell size (default: the file's, else 1 m).
    height_scale : float
        Multiplies the heights (16-bit PNG: metres per full-scale value).
    fps : float
        Frame rate when the file does not carry one.

    Returns
    -------
    HeightSequence
    """
    p = Path(path)
    if not p.exists():
        raise SwellInputError(f"{p}: no such file or folder")
    stored_cell, stored_fps, land = None, None, None
    if p.is_dir():
        heights = _load_folder(p)
    elif p.suffix.lower() == ".npz":
        heights, stored_cell, stored_fps, land = _load_npz(p)
    elif p.suffix.lower() == ".npy":
        heights = _load_npy(p)
    else:
        raise SwellInputError(f"{p}: unknown height-field format {p.suffix!r} (use .npz, .npy or a folder)")
    heights = validate_heights(heights, source=str(p))
    if height_scale != 1.0:
        if not np.isfinite(height_scale) or height_scale == 0:
            raise SwellInputError(f"{p}: height scale must be finite and non-zero, got {height_scale!r}")
        heights = heights * np.float32(height_scale)
    cs = cell_size if cell_size is not None else (stored_cell if stored_cell is not None else 1.0)
    return HeightSequence(heights, cell_size=float(cs), fps=float(stored_fps or fps), source=str(p), land=land)


def _load_npz(p: Path):
    if not zipfile.is_zipfile(p):
        raise SwellInputError(f"{p}: not a readable .npz archive (not a zip file)")
    try:
        with np.load(p, allow_pickle=False) as z:
            if not isinstance(z, np.lib.npyio.NpzFile):
                raise SwellInputError(f"{p}: not an .npz archive")
            if "heights" not in z.files:
                raise SwellInputError(f"{p}: no array named 'heights' (found: {', '.join(z.files) or 'none'})")
            with z.zip.open("heights.npy") as member:
                _check_npy_header(member, p)
            heights = z["heights"]
            cell = _scalar(z, "cell_size", p)
            fps = _scalar(z, "fps", p)
            land = None
            if "land" in z.files:
                with z.zip.open("land.npy") as member:
                    _check_npy_header(member, p)
                land = z["land"]
    except SwellInputError:
        raise
    except Exception as e:  # untrusted bytes: zip, header and array parsing fail in many ways
        raise _unreadable(p, ".npz archive", e) from None
    return heights, cell, fps, land


def _unreadable(p, what, e):
    if isinstance(e, ValueError) and "pickle" in str(e).lower():
        return SwellInputError(f"{p}: holds pickled objects, which are refused for safety")
    detail = str(e).splitlines()[0][:160] if str(e) else type(e).__name__
    return SwellInputError(f"{p}: not a readable {what} ({detail})")


def _check_npy_header(f, p):
    """Read an .npy header and refuse object arrays and arrays too large for memory, before loading."""
    version = np.lib.format.read_magic(f)
    if version == (1, 0):
        shape, _, dtype = np.lib.format.read_array_header_1_0(f)
    else:
        shape, _, dtype = np.lib.format.read_array_header_2_0(f)
    if dtype.hasobject:
        raise SwellInputError(f"{p}: holds pickled objects, which are refused for safety")
    need = int(np.prod(shape, dtype=np.int64)) * max(dtype.itemsize, 1)
    free = free_memory()
    if free is not None and need > free:
        raise SwellInputError(f"{p}: the array {shape} needs {need / 2**30:.1f} GiB, more than the free memory")


def free_memory():
    """Bytes of memory the system can give a new job without swapping (None where it cannot say).

    psutil's ``virtual_memory().available`` (Linux, macOS, Windows; bundled with the extension), else Linux's
    ``/proc/meminfo``.
    """
    try:
        import psutil
    except ImportError:
        psutil = None
    if psutil is not None:
        try:
            return int(psutil.virtual_memory().available)
        except (OSError, RuntimeError, AttributeError):
            pass
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def _scalar(z, key, p):
    if key not in z.files:
        return None
    v = np.asarray(z[key])
    if v.size != 1 or v.dtype.kind not in "fiu":
        raise SwellInputError(f"{p}: '{key}' must be one number, got shape {v.shape} dtype {v.dtype}")
    v = float(v.reshape(()))
    if not np.isfinite(v) or v <= 0:
        raise SwellInputError(f"{p}: '{key}' must be > 0, got {v!r}")
    return v


def _load_npy(p: Path):
    with open(p, "rb") as f:
        if f.read(6) != b"\x93NUMPY":
            raise SwellInputError(f"{p}: not a readable .npy file (no NumPy header)")
    try:
        with open(p, "rb") as f:
            _check_npy_header(f, p)
        return np.load(p, allow_pickle=False)
    except SwellInputError:
        raise
    except Exception as e:  # untrusted bytes: the header is parsed as a Python literal
        raise _unreadable(p, ".npy file", e) from None


def frame_files(folder: Path, suffixes) -> list[Path]:
    """The files in ``folder`` ending in one of ``suffixes``, sorted by name."""
    return sorted(f for f in folder.iterdir() if f.is_file() and f.suffix.lower() in suffixes)


def _load_folder(p: Path):
    exrs, pngs = frame_files(p, EXR_SUFFIXES), frame_files(p, PNG_SUFFIXES)
    if exrs and pngs:
        raise SwellInputError(f"{p}: holds both .exr and .png frames; keep one kind per folder")
    if exrs:
        return _stack(p, exrs, read_exr_height)
    if pngs:
        return _stack(p, pngs, read_png16)
    raise SwellInputError(f"{p}: no .exr or .png frames in this folder")


def _stack(folder, files, reader):
    first = reader(files[0])
    out = np.empty((len(files),) + first.shape, np.float32)
    out[0] = first
    for i, f in enumerate(files[1:], start=1):
        frame = reader(f)
        check_frame_size(files, i, frame, first.shape)
        out[i] = frame
    return out


def check_frame_size(files, i: int, frame: np.ndarray, shape) -> None:
    """Refuse frame ``i`` of a folder when its size is not the first frame's, naming both files."""
    if frame.shape != tuple(shape):
        raise SwellInputError(f"{files[i]}: frame {i} is {frame.shape[0]}x{frame.shape[1]}, but {files[0].name} is "
                              f"{shape[0]}x{shape[1]}")


def read_exr_height(path) -> np.ndarray:
    """One height frame from an EXR file: channel ``Y`` or ``R``, or ``G`` of RGB(A) (Blender's Ocean bake).

    Returns
    -------
    (H, W) ndarray of float32, row 0 = top row of the image.
    """
    import OpenEXR

    path = Path(path)
    try:
        with OpenEXR.File(str(path), separate_channels=True) as f:
            ch = f.channels()
            for name in ("Y", "R" if "G" not in ch else "G", "R"):
                if name in ch:
                    a = np.asarray(ch[name].pixels, dtype=np.float32)
                    break
            else:
                raise SwellInputError(f"{path}: no height channel (want Y, R or G; found {', '.join(ch)})")
    except SwellInputError:
        raise
    except Exception as e:  # OpenEXR raises RuntimeError/OSError/TypeError for damaged files
        raise SwellInputError(f"{path}: not a readable EXR file ({e})") from None
    if a.ndim != 2:
        raise SwellInputError(f"{path}: height channel has shape {a.shape}, expected 2-D")
    return a


def read_png16(path) -> np.ndarray:
    """One frame of a 16-bit grayscale PNG as heights in [0, 1] (full scale = 1; scale with ``height_scale``)."""
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    try:
        with Image.open(path) as im:
            im.load()
            a = np.asarray(im)
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError) as e:
        raise SwellInputError(f"{path}: not a readable PNG file ({e})") from None
    if a.ndim == 3:
        a = a[..., 0]
    if a.dtype == np.uint8:
        raise SwellInputError(f"{path}: 8-bit PNG has too few levels for heights; save 16-bit grayscale")
    if a.dtype.kind not in "iu":
        raise SwellInputError(f"{path}: unsupported PNG pixel type {a.dtype}")
    return a.astype(np.float32) / np.float32(65535.0)


def save_npz(path, seq: HeightSequence | np.ndarray, **extra) -> Path:
    """Write ``heights`` (and ``cell_size``, ``fps`` and any ``extra`` arrays) to an ``.npz`` file."""
    path = Path(path)
    if isinstance(seq, HeightSequence):
        extra.setdefault("cell_size", np.float32(seq.cell_size))
        extra.setdefault("fps", np.float32(seq.fps))
        heights = seq.heights
    else:
        heights = validate_heights(seq, source=str(path))
    ensure_writable_dir(path.parent)
    np.savez_compressed(path, heights=heights, **extra)
    return path


def write_exr(path, height: np.ndarray) -> None:
    """Write one ``(H, W)`` frame as a float32 single-channel (``Y``) ZIP-compressed EXR."""
    import OpenEXR

    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    OpenEXR.File(header, {"Y": np.ascontiguousarray(height, dtype=np.float32)}).write(str(path))


def write_exr_channels(path, channels: dict) -> None:
    """Write ``(H, W)`` float32 channels (e.g. ``{"R": height, "G": foam, "B": velocity}``) to one ZIP EXR."""
    import OpenEXR

    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    data = {name: np.ascontiguousarray(a, dtype=np.float32) for name, a in channels.items()}
    OpenEXR.File(header, data).write(str(path))


def read_exr_channel(path, name: str) -> np.ndarray:
    """One channel of an EXR file, ``(H, W)`` float32, row 0 = top row of the image."""
    import OpenEXR

    try:
        with OpenEXR.File(str(path), separate_channels=True) as f:
            ch = f.channels()
            if name not in ch:
                raise SwellInputError(f"{path}: no channel {name!r} (found {', '.join(ch)})")
            return np.asarray(ch[name].pixels, dtype=np.float32)
    except SwellInputError:
        raise
    except Exception as e:  # OpenEXR raises RuntimeError/OSError/TypeError for damaged files
        raise SwellInputError(f"{path}: not a readable EXR file ({e})") from None


def save_exr_sequence(folder, heights, *, prefix: str = "height_", start: int = 1) -> list[Path]:
    """Write each frame of ``heights`` to ``folder/prefix####.exr`` (numbered from ``start``).

    ``heights`` is a ``(T, H, W)`` array, or any sequence of ``(H, W)`` frames (``len`` and indexing), which is
    read and written one frame at a time (a lazily decayed result is never held whole).
    """
    folder = Path(folder)
    whole = isinstance(heights, np.ndarray)
    if whole:
        heights = validate_heights(heights, source=str(folder))
    ensure_writable_dir(folder)
    paths = []
    for i in range(len(heights)):
        h = heights[i] if whole else validate_heights(np.asarray(heights[i])[None], source=f"{folder} frame {i}")[0]
        f = folder / f"{prefix}{i + start:04d}.exr"
        write_exr(f, h)
        paths.append(f)
    return paths


def ensure_writable_dir(folder: Path) -> None:
    """Create ``folder`` if needed; raise a clear error when it cannot be written."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise SwellInputError(f"{folder}: cannot create output folder ({e.strerror or e})") from None
    if not os.access(folder, os.W_OK):
        raise SwellInputError(f"{folder}: output folder is not writable")


def grid_coords(rows: int, cols: int, cell_size: float, heights=None) -> np.ndarray:
    """Flat float32 xyz of a grid's vertices (row-major: vertex ``r*W + c`` is cell ``(r, c)``), ``(H·W·3,)``.

    ``x`` runs along the columns and ``y`` along the rows, ``cell_size`` apart; ``z`` is ``heights`` (or 0).
    """
    y, x = np.mgrid[0:rows, 0:cols].astype(np.float32)
    z = np.zeros((rows, cols), np.float32) if heights is None else np.asarray(heights, np.float32)
    return np.stack([x * cell_size, y * cell_size, z], axis=-1).reshape(-1)


def save_pc2(path, heights: np.ndarray, *, cell_size: float, frame_start: int = 1, height_scale: float = 1.0):
    """Write a ``.pc2`` point cache (Blender's Mesh Cache, 3ds Max): a header, then float32 xyz per vertex per
    frame, the vertices as :func:`grid_coords` numbers them.

    Parameters
    ----------
    heights : (T, H, W) ndarray of float
    cell_size : float
        Vertex spacing.
    frame_start : int
        The scene frame of the first sample.
    height_scale : float
        Multiplies the heights.
    """
    import struct

    t, rows, cols = heights.shape
    xyz = grid_coords(rows, cols, cell_size).reshape(-1, 3)
    try:
        with open(path, "wb") as f:
            f.write(struct.pack("<12siiffi", b"POINTCACHE2\0", 1, rows * cols, float(frame_start), 1.0, t))
            for i in range(t):
                xyz[:, 2] = np.asarray(heights[i], np.float32).reshape(-1) * np.float32(height_scale)
                f.write(xyz.astype("<f4").tobytes())
    except OSError as e:
        raise SwellInputError(f"{path}: cannot write the point cache ({e.strerror or e})") from None
    return path

"""Frame sequences that are not held in memory whole: the streaming core's input, labels and output.

Everything the pipeline reads of a ``(T, H, W)`` sequence is ``len``, ``.shape``, ``seq[i]`` (one ``(H, W)``
frame), ``seq[a:b]`` (a few frames, stacked) and iteration, so an ndarray, a memory-mapped ``.npy``, a folder of
EXR frames read on demand (:func:`exr_folder`) and a store on disk (:class:`DiskFrames`) all serve.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .errors import SwellInputError


class _Frames:
    """What both sequences share: ``len``, ``seq[i]`` (negative ``i`` from the end), ``seq[a:b]`` stacked, and
    iteration; a subclass reads one frame in ``_frame(i)``."""

    shape: tuple
    dtype: np.dtype

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, i):
        if isinstance(i, slice):
            picks = range(*i.indices(len(self)))
            return np.stack([self._frame(k) for k in picks]) if len(picks) else np.zeros((0,) + self.shape[1:],
                                                                                         self.dtype)
        i = int(i)
        if i < 0:
            i += len(self)
        if not 0 <= i < len(self):
            raise IndexError(f"frame {i} of {len(self)}")
        return self._frame(i)

    def __iter__(self):
        return (self._frame(i) for i in range(len(self)))


class LazyFrames(_Frames):
    """A read-only ``(T, H, W)`` sequence whose frame ``i`` is ``get(i)``, made when asked for and not kept."""

    def __init__(self, n: int, frame_shape, dtype, get):
        self.shape = (int(n),) + tuple(frame_shape)
        self.dtype = np.dtype(dtype)
        self._frame = get


def worker_threads() -> int:
    """Worker threads the per-frame stages use beside the caller's: ``SWELL_THREADS`` from the environment
    (0: none, every frame on the caller's thread), else the machine's cores, at most 4. numpy, scipy and
    scikit-image release the GIL in their loops, so frames made side by side take about half the time."""
    given = os.environ.get("SWELL_THREADS", "").strip()
    if given:
        try:
            n = int(given)
        except ValueError:
            n = -1
        if n < 0:
            raise SwellInputError(f"SWELL_THREADS must be a whole number of threads (0 or more), got {given!r}")
        return n
    return max(1, min(4, os.cpu_count() or 1))


@contextmanager
def worker_pool():
    """A thread pool of :func:`worker_threads` threads for :class:`ReadAhead`, or None when there are none."""
    n = worker_threads()
    if n == 0:
        yield None
        return
    with ThreadPoolExecutor(n) as pool:
        yield pool


class ReadAhead(_Frames):
    """A read-only ``(T, H, W)`` sequence whose frame ``i`` is ``get(i)``, read in order: while the caller
    works on frame ``i``, the next ``ahead`` frames (default: one for each worker thread) are made on the threads
    of ``pool`` (None: none, each frame is made when it is asked for).

    ``get`` must be safe to run on several threads at once (it reads its own frame and makes a new array).
    Only the frames ahead are held; asking for a frame out of order makes it on the caller's thread. Close it
    (or leave its ``with`` block) to drop what is still being made.
    """

    def __init__(self, n: int, frame_shape, dtype, get, pool, *, ahead: int | None = None):
        self.shape = (int(n),) + tuple(frame_shape)
        self.dtype = np.dtype(dtype)
        self._get, self._pool = get, pool
        self._ahead = 0 if pool is None else (worker_threads() if ahead is None else int(ahead))
        self._pending: dict[int, object] = {}

    def _frame(self, i: int):
        job = self._pending.pop(i, None)
        for k in [k for k in self._pending if k < i]:
            self._pending.pop(k).cancel()
        for k in range(i + 1, min(i + 1 + self._ahead, self.shape[0])):
            if k not in self._pending:
                self._pending[k] = self._pool.submit(self._get, k)
        return job.result() if job is not None else self._get(i)

    def close(self) -> None:
        for job in self._pending.values():
            job.cancel()
        self._pending.clear()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def exr_folder(folder) -> LazyFrames:
    """The height frames of a folder of EXR files (sorted by name), each read when it is asked for.

    Every file's size is checked when it is read: a frame of another size is an error naming the file.
    """
    from .heightfield import EXR_SUFFIXES, check_frame_size, frame_files, read_exr_height

    folder = Path(folder)
    files = frame_files(folder, EXR_SUFFIXES)
    if not files:
        raise SwellInputError(f"{folder}: no .exr frames in this folder")
    first = read_exr_height(files[0])

    def get(i):
        frame = read_exr_height(files[i])
        check_frame_size(files, i, frame, first.shape)
        if not np.all(np.isfinite(frame)):
            raise SwellInputError(f"{files[i]}: frame {i} holds NaN or infinite heights")
        return frame

    return LazyFrames(len(files), first.shape, np.float32, get)


def npy_frames(path) -> np.ndarray:
    """A ``(T, H, W)`` float32 ``.npy``, memory-mapped: frames are read from the file as they are used."""
    try:
        a = np.load(path, mmap_mode="r")
    except (OSError, ValueError) as e:
        raise SwellInputError(f"{path}: not a readable .npy file ({e})") from None
    if a.ndim != 3 or a.dtype != np.float32:
        raise SwellInputError(f"{path}: a streamed .npy must be (T, H, W) float32, got {a.shape} {a.dtype}")
    return a


class DiskFrames(_Frames):
    """A writable ``(T, H, W)`` sequence kept on disk, one ``.npy`` per frame in a folder of its own (removed by
    :meth:`close`, or when the store is garbage collected); frames never written read as zeros."""

    def __init__(self, shape, dtype, *, folder=None):
        self.shape = tuple(int(v) for v in shape)
        self.dtype = np.dtype(dtype)
        self._dir = Path(tempfile.mkdtemp(prefix="swell_frames_", dir=folder))

    def _path(self, i: int) -> Path:
        return self._dir / f"{i:06d}.npy"

    def _frame(self, i: int) -> np.ndarray:
        p = self._path(i)
        return np.load(p) if p.is_file() else np.zeros(self.shape[1:], self.dtype)

    def __setitem__(self, i: int, frame) -> None:
        frame = np.asarray(frame)
        if frame.shape != self.shape[1:]:
            raise ValueError(f"frame of shape {frame.shape}, the store holds {self.shape[1:]}")
        np.save(self._path(int(i)), frame.astype(self.dtype, copy=False))

    def close(self) -> None:
        shutil.rmtree(self._dir, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        self.close()


class CrestLines:
    """One wave's crest line per frame, ``(T, H)`` float64 with NaN where it has none, holding only the frames it
    has a line in: on a long shot most waves live for a few frames of it (the sample over 400 frames: 282 waves,
    124 MB as full arrays). Reads and writes of one frame are direct; anything else works on the full array
    (``np.asarray``), made when asked for."""

    def __init__(self, frames: int, rows: int):
        self.shape = (int(frames), int(rows))
        self.dtype = np.dtype(np.float64)
        self._lines: dict[int, np.ndarray] = {}

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, key):
        if isinstance(key, (int, np.integer)):
            i = int(key) + (self.shape[0] if key < 0 else 0)
            if not 0 <= i < self.shape[0]:
                raise IndexError(f"frame {key} of {self.shape[0]}")
            line = self._lines.get(i)
            return line.copy() if line is not None else np.full(self.shape[1], np.nan)
        return np.asarray(self)[key]

    def __setitem__(self, i, line) -> None:
        line = np.asarray(line, np.float64)
        if np.isnan(line).all():
            self._lines.pop(int(i), None)
        else:
            self._lines[int(i)] = line.copy()

    def __iter__(self):
        return (self[i] for i in range(self.shape[0]))

    def __array__(self, dtype=None, copy=None):
        out = np.full(self.shape, np.nan)
        for i, line in self._lines.items():
            out[i] = line
        return out if dtype is None else out.astype(dtype)

    def copy(self) -> CrestLines:
        out = CrestLines(*self.shape)
        out._lines = {i: line.copy() for i, line in self._lines.items()}
        return out

"""How much memory a job needs, and refusing one that would not fit, before any work starts."""

from __future__ import annotations

import ctypes
import sys

import numpy as np

from .errors import SwellInputError
from .heightfield import free_memory

# Memory a job needs beyond what is already held, per cell of the (T, H, W) sequence, from the process's peak
# resident memory measured in Blender 4.5 and 5.3 (100 frames of 288x352; bench/RESULTS.md), with a margin:
# Synthesize 9.3 B (the deformed copy, labels, moved labels, skeleton, fill scratch, the new keys),
# Load Sample Swell 29.8 B and Import 28.0 B (the sequence, its cache, the shape keys and Blender's evaluated
# copy of them). The command line's synth needs about the same as Synthesize without the keys.
BYTES_PER_CELL = 12
LOAD_BYTES_PER_CELL = 36
IMPORT_BYTES_PER_CELL = 34
# the same import into an image sequence (the frames written to EXR files one by one, the cache mapped): 5.4 B at
# its peak over the empty file, the 4 B of the heights already loaded when the check is made included
IMPORT_IMAGES_BYTES_PER_CELL = 4
# an import turned a quarter (its crests ran along x) holds the turned float32 copy beside the file's heights
# while it is made, and its finite check (counted, not measured: 4 + 1 B)
TURN_BYTES_PER_CELL = 5
# a shot's foam and velocity (Set Up Shot; Synthesize again once a grid has them), at their peak: the heights
# read (4 B), the values (12 B), the new holder mesh (12.8 B measured: 3.19x the sequence in Blender 4.5) and
# the old one until it is swapped out (12.8 B)
FRAME_DATA_BYTES_PER_CELL = 44


def check_memory(shape, *, bytes_per_cell: int = BYTES_PER_CELL, what: str = "job") -> None:
    """Refuse a job whose arrays would not fit in the memory this machine has free (before any work starts)."""
    need = int(np.prod(shape, dtype=np.int64)) * bytes_per_cell
    avail = available_memory()
    if avail is not None and need > avail:
        raise SwellInputError(
            f"a {shape[0]}x{shape[1]}x{shape[2]} {what} needs about {need / 2**30:.1f} GiB, but only "
            f"{avail / 2**30:.1f} GiB of memory is free; use fewer frames or a smaller grid"
        )


def available_memory():
    """Bytes of memory free for a new job (None where the system does not say)."""
    return free_memory()


def release_freed_memory() -> bool:
    """Give the memory a finished job freed back to the system; True if the C library could.

    glibc keeps the heap pages a process frees for its own reuse, so after a synthesis Blender would hold on to
    its working memory (tens of MB on a 64-frame 200x240 grid, more with worker threads, each with its own
    arena). ``malloc_trim`` hands them back. A no-op off glibc (macOS, Windows, musl).
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        trim = ctypes.CDLL(None).malloc_trim  # the process's own C library
    except (OSError, AttributeError):
        return False
    trim.argtypes, trim.restype = [ctypes.c_size_t], ctypes.c_int
    trim(0)
    return True

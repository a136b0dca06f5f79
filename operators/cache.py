"""Per-grid cache of arrays (source heights, skeleton, undecayed result) in an .npz beside the .blend.

Kept in memory too, so the decay slider's preview does not touch the disk. The file sits at
``//swell_cache/<object>.npz`` when the .blend is saved (a relative path, so the shot moves between machines),
else in the extension's user cache folder.
"""

import os
import tempfile
import uuid
import zipfile
from pathlib import Path

import bpy
import numpy as np
from numpy.lib import format as npy_format

_MEMORY: dict = {}
_PARTIAL: set = set()  # entries of _MEMORY with arrays released: the rest is read from the file when asked for


def _user_cache_dir() -> Path:
    pkg = __package__.rsplit(".", 1)[0]
    try:
        return Path(bpy.utils.extension_path_user(pkg, path="cache", create=True))
    except (ValueError, AttributeError, RuntimeError):
        d = Path(tempfile.gettempdir()) / "coastal_swell_cache"
        d.mkdir(parents=True, exist_ok=True)
        return d


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)


def cache_file(ob) -> Path:
    if ob.swell.cache_path:
        return Path(bpy.path.abspath(ob.swell.cache_path))
    return new_cache_path(ob)


def new_cache_path(ob) -> Path:
    if bpy.data.filepath:
        return Path(bpy.path.abspath("//swell_cache")) / f"{_safe(ob.name)}.npz"
    return _user_cache_dir() / f"{_safe(ob.name)}_{uuid.uuid4().hex[:12]}.npz"


def load(ob) -> dict:
    path = cache_file(ob)
    key = str(path)
    if key in _MEMORY and key not in _PARTIAL:
        return _MEMORY[key]
    data = _read(path, keep=_MEMORY.get(key, {}))
    _MEMORY[key] = data
    _PARTIAL.discard(key)
    return data


def _read(path: Path, keep: dict, skip=()) -> dict:
    """The arrays of the cache file, reusing those already in ``keep`` and leaving out ``skip``."""
    data = dict(keep)
    if not path.is_file():
        return data
    with np.load(path, allow_pickle=False) as z:
        for k in z.files:
            if k not in data and k not in skip:
                data[k] = z[k]
    return data


def release(ob, *names: str) -> None:
    """Drop arrays from memory (not from the file) while a new result is built; read again if asked for."""
    key = str(cache_file(ob))
    data = _MEMORY.get(key)
    if data is not None and any(n in data for n in names):
        for n in names:
            data.pop(n, None)
        _PARTIAL.add(key)


def store(ob, fresh: bool = False, **arrays) -> None:
    """Merge ``arrays`` into the grid's cache (None removes a key) and write it; ``fresh`` starts it anew.

    A new grid always starts fresh, so it never inherits the arrays of a deleted grid of the same name.
    """
    if fresh:
        data = {}
    else:
        old = str(cache_file(ob))
        # arrays about to be replaced are not read back from the file first (they may be the size of the shot)
        data = _read(Path(old), keep=_MEMORY.get(old, {}), skip=arrays) if old in _PARTIAL else dict(load(ob))
    for k, v in arrays.items():
        if v is None:
            data.pop(k, None)
        else:
            data[k] = np.asarray(v)
    path = cache_file(ob)
    if bpy.data.filepath and not ob.swell.cache_path.startswith("//"):
        path = new_cache_path(ob)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    write_npz(tmp, data)
    os.replace(tmp, path)
    old_key = str(cache_file(ob))
    _MEMORY.pop(old_key, None)
    _PARTIAL.discard(old_key)
    ob.swell.cache_path = bpy.path.relpath(str(path)) if bpy.data.filepath else str(path)
    _MEMORY[str(path)] = data
    _PARTIAL.discard(str(path))


def write_npz(path: Path, arrays: dict) -> None:
    """What ``np.savez`` writes, without the 16 MiB copy numpy makes of every array it puts in a zip."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED, allowZip64=True) as zf:
        for name, a in arrays.items():
            a = np.asarray(a)
            a = a if a.flags.c_contiguous else a.copy(order="C")
            with zf.open(f"{name}.npy", "w", force_zip64=True) as f:
                npy_format.write_array_header_2_0(f, npy_format.header_data_from_array_1_0(a))
                f.write(memoryview(a.reshape(-1).view(np.uint8)))

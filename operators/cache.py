"""Per-grid cache of arrays (source heights, skeleton, result) in an .npz beside the .blend.

Kept in memory too, so the decay slider's preview does not touch the disk. The file sits at
``//swell_cache/<object>.npz`` when the .blend is saved (a relative path, so the shot moves between machines),
else in the extension's user cache folder.
"""

import os
import tempfile
import uuid
from pathlib import Path

import bpy
import numpy as np

_MEMORY: dict = {}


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
    if key in _MEMORY:
        return _MEMORY[key]
    if not path.is_file():
        return {}
    with np.load(path, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    _MEMORY[key] = data
    return data


def store(ob, fresh: bool = False, **arrays) -> None:
    """Merge ``arrays`` into the grid's cache (None removes a key) and write it; ``fresh`` starts it anew.

    A new grid always starts fresh, so it never inherits the arrays of a deleted grid of the same name.
    """
    data = {} if fresh else dict(load(ob))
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
    np.savez(tmp, **data)
    os.replace(tmp, path)
    _MEMORY.pop(str(cache_file(ob)), None)
    ob.swell.cache_path = bpy.path.relpath(str(path)) if bpy.data.filepath else str(path)
    _MEMORY[str(path)] = data

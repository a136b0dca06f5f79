"""Per-grid cache of arrays (source heights, video, skeleton, undecayed result) in .npz files (bpy side).

Every grid has its own id (``Object.swell.cache_id``), so its files belong to exactly one grid:

- ``<id>.npz`` holds what the grid was made from (source heights, video, skeleton);
- ``<id>_<token>.npz`` holds one synthesis result, and ``Object.swell.result_token`` names the one the grid
  shows. Undo restores the token together with the shape keys, so the decay slider and a new synthesis act on
  the result the scene shows. The newest ``KEEP_RESULTS`` results of a grid are kept.

Both sit in ``//swell_cache/`` beside a saved .blend (relative, so the shot moves between machines with its
folder; Save As into another folder takes them along, Save As into the same folder gives the new file ids of
its own) or, for an unsaved file, in the extension's user cache under the session's process id and a token
(kept after Blender quits or crashes, for Recover Last Session and Auto Save; removed at a later start once
their Blender is gone and they are ``ORPHAN_DAYS`` old).
Each file records its grid's id and sequence shape, checked on every load: a mismatch is an error, never
wrong heights. The files are uncompressed zips, so a large array is read by mapping its bytes in the file
(``np.memmap``, read-only): a grid's sequences take page cache the system can drop, not Blender's own
memory, and the slider's preview reads one frame. The maps are kept, keyed by file, and dropped when the file
on disk changes or another .blend is opened. A file is never rewritten in place (a new file replaces it), so a
map always sees the bytes it was made from. On Windows, where a mapped file cannot be replaced or deleted,
the arrays are read into memory instead.
"""

import errno
import os
import re
import shutil
import struct
import tempfile
import time
import uuid
import zipfile
from pathlib import Path

import bpy
import numpy as np
from bpy.app.handlers import persistent
from numpy.lib import format as npy_format

from ..swell_addon import SwellInputError

CACHE_DIR = "swell_cache"
KEEP_RESULTS = 8  # results of one grid kept for undo; older ones are deleted
RESULT_ARRAYS = ("deformed", "out_labels", "out_skeleton_ids", "out_skeleton_lines", "out_video", "moved",
                 "decay_grow")
_META = ("_owner", "_shape")

ORPHAN_DAYS = 3  # an unsaved session's files outlive it this long: Recover Last Session / Auto Save need them
# this Blender's unsaved caches: its process id (to tell a live session) and a random token (two Blenders in
# separate process namespaces, a sandbox or another machine sharing the folder, may have the same pid)
SESSION = f"{os.getpid()}-{uuid.uuid4().hex[:8]}"
_SESSION_RE = re.compile(r"^(\d+)-[0-9a-f]{8}_")

_MEMORY: dict = {}  # path -> (stamp of the file when read, {name: array})
MAP_BYTES = 1 << 20  # arrays this large are mapped from their file, not read (see the module's docstring)
_CAN_MAP = os.name != "nt"
_SAVING: dict = {}  # the .blend path before a save and the ids given anew, for save_post


def new_id() -> str:
    return uuid.uuid4().hex[:16]


def _user_cache_dir() -> Path:
    pkg = __package__.rsplit(".", 1)[0]
    try:
        return Path(bpy.utils.extension_path_user(pkg, path="cache", create=True))
    except (ValueError, AttributeError, RuntimeError):
        d = Path(tempfile.gettempdir()) / "coastal_swell_cache"
        d.mkdir(parents=True, exist_ok=True)
        return d


def cache_dir(blend: str | None = None) -> tuple[Path, str]:
    """The folder of the caches of the .blend at ``blend`` (default: the open one) and their name prefix."""
    blend = bpy.data.filepath if blend is None else blend
    if blend:
        return Path(blend).parent / CACHE_DIR, ""
    return _user_cache_dir(), f"{SESSION}_"


def _grid_dir(ob, blend: str | None = None) -> tuple[Path, str]:
    """Where ``ob``'s files are: beside the .blend, or for an unsaved file in the user cache under the prefix
    of the session that wrote them (a file recovered after a crash or a quit finds its caches there)."""
    folder, prefix = cache_dir(blend)
    blend = bpy.data.filepath if blend is None else blend
    if not blend and ob.swell.cache_path and os.path.isabs(ob.swell.cache_path):
        recorded = Path(ob.swell.cache_path)
        m = _SESSION_RE.match(recorded.name)
        if m and recorded.parent == folder and recorded.is_file():
            prefix = recorded.name[: m.end()]
    return folder, prefix


def grid_dir(ob, blend: str | None = None) -> tuple[Path, str]:
    """The folder of ``ob``'s cache files and their name prefix (see :func:`_grid_dir`)."""
    return _grid_dir(ob, blend)


def base_file(ob, blend: str | None = None) -> Path:
    folder, prefix = _grid_dir(ob, blend)
    return folder / f"{prefix}{ob.swell.cache_id}.npz"


def result_file(ob, token: str | None = None, blend: str | None = None) -> Path | None:
    token = ob.swell.result_token if token is None else token
    if not token:
        return None
    folder, prefix = _grid_dir(ob, blend)
    return folder / f"{prefix}{ob.swell.cache_id}_{token}.npz"


def _legacy_file(ob) -> Path | None:
    """The single cache file of a grid made before grids had ids (``cache_path``)."""
    return Path(bpy.path.abspath(ob.swell.cache_path)) if ob.swell.cache_path else None


def load(ob) -> dict:
    """The grid's arrays: its base file and its current result, checked to be this grid's."""
    if not ob.swell.cache_id:
        legacy = _legacy_file(ob)
        return dict(_read(ob, legacy)) if legacy is not None else {}
    data = dict(_read(ob, base_file(ob)))
    res = result_file(ob)
    if res is not None:
        # missing when more than KEEP_RESULTS syntheses were undone: the slider then has nothing to preview
        data.update(_read(ob, res))
    return data


def _stamp(path: Path):
    try:
        st = path.stat()
    except OSError:
        return None
    return st.st_mtime_ns, st.st_size


def _read(ob, path: Path) -> dict:
    """The arrays of one cache file (from memory while the file is unchanged), checked against ``ob``."""
    key, stamp = str(path), _stamp(path)
    if stamp is None:
        _MEMORY.pop(key, None)
        return {}
    held = _MEMORY.get(key)
    if held is not None and held[0] == stamp:
        data = held[1]
    else:
        try:
            data = read_npz(path)
        except (OSError, ValueError, zipfile.BadZipFile) as e:
            raise SwellInputError(f"{ob.name}: its cache file {path} cannot be read ({e}); import again") from e
        _MEMORY[key] = (stamp, data)
    _check_owner(ob, path, data)
    return data


def _check_owner(ob, path: Path, data: dict) -> None:
    s = ob.swell
    owner = str(data["_owner"]) if "_owner" in data else None
    if owner is not None and s.cache_id and owner != s.cache_id:
        raise SwellInputError(f"{ob.name}: the cache file {path} belongs to another grid ({owner}, this one is "
                              f"{s.cache_id}); import the height field again")
    shape = tuple(int(v) for v in data["_shape"]) if "_shape" in data else None
    if shape is None and "source" in data:
        shape = tuple(data["source"].shape)
    if shape is not None and shape != (s.frames, s.rows, s.cols):
        raise SwellInputError(f"{ob.name}: the cache file {path} holds a {shape[0]}x{shape[1]}x{shape[2]} "
                              f"sequence, but the grid is {s.frames}x{s.rows}x{s.cols}; import again")


def release_result(ob) -> None:
    """Drop the grid's current result from memory (not from the file) while a new one is built."""
    res = result_file(ob) if ob.swell.cache_id else None
    if res is not None:
        _MEMORY.pop(str(res), None)


def store(ob, fresh: bool = False, **arrays) -> None:
    """Merge ``arrays`` into the grid's cache (None removes a key) and write it; ``fresh`` starts it anew.

    Result arrays (``RESULT_ARRAYS``) go to a new result file, which the grid then shows; the rest to its base
    file. A new grid always starts fresh with a new id, so it never inherits another grid's arrays, and a grid
    that shares its id with another (a duplicate) gets its own id and copy on its first write.
    """
    s = ob.swell
    if fresh or not s.cache_id or _shared(ob):
        old = {} if fresh else load(ob)
        s.cache_id = new_id()
        s.result_token = ""
        if old:
            # (the decayed "result" of grids made before grids had ids: the keys hold it)
            base_part = {k: v for k, v in old.items() if k not in RESULT_ARRAYS and k not in _META + ("result",)}
            result_part = {k: v for k, v in old.items() if k in RESULT_ARRAYS}
            _write(ob, base_file(ob), base_part)
            if result_part:
                _write_result(ob, result_part)
    base_new = {k: v for k, v in arrays.items() if k not in RESULT_ARRAYS}
    result_new = {k: v for k, v in arrays.items() if k in RESULT_ARRAYS}
    if base_new or not base_file(ob).is_file():
        data = {k: v for k, v in _read(ob, base_file(ob)).items() if k not in _META}
        _merge(data, base_new)
        _write(ob, base_file(ob), data)
    if result_new:
        _write_result(ob, {k: v for k, v in result_new.items() if v is not None})
    s.cache_path = _shown_path(base_file(ob))


class Stacked:
    """``np.stack(pieces)`` as :func:`write_npz` writes it: one piece at a time, never the whole stack in memory
    (every wave's crest lines over a long shot: 1000 frames of 200 rows, 700 waves, 1.1 GB as one array).

    ``pieces`` is a sequence of arrays (or of what ``np.asarray`` makes one of), all of ``piece_shape``."""

    def __init__(self, pieces, piece_shape, dtype=np.float64):
        self.pieces = pieces
        self.dtype = np.dtype(dtype)
        self.shape = (len(pieces), *piece_shape)


def _merge(data: dict, arrays: dict) -> None:
    for k, v in arrays.items():
        if v is None:
            data.pop(k, None)
        else:
            data[k] = v if isinstance(v, Stacked) else np.asarray(v)


def _write_result(ob, arrays: dict) -> None:
    token = new_id()
    _write(ob, result_file(ob, token), arrays)
    ob.swell.result_token = token
    _prune_results(ob)


def _prune_results(ob) -> None:
    """Delete this grid's results beyond the newest ``KEEP_RESULTS`` (never the one it shows)."""
    folder, prefix = _grid_dir(ob)
    mine = sorted(folder.glob(f"{prefix}{ob.swell.cache_id}_*.npz"), key=lambda p: p.stat().st_mtime_ns)
    current = result_file(ob)
    for old in mine[:-KEEP_RESULTS]:
        if old != current:
            old.unlink(missing_ok=True)
            _MEMORY.pop(str(old), None)


def _shared(ob) -> bool:
    cid = ob.swell.cache_id
    return any(o is not ob and o.type == "MESH" and o.swell.is_grid and o.swell.cache_id == cid
               for o in bpy.data.objects)


def _shown_path(path: Path) -> str:
    return bpy.path.relpath(str(path)) if bpy.data.filepath else str(path)


def _write(ob, path: Path, arrays: dict) -> None:
    s = ob.swell
    data = dict(arrays)
    data["_owner"] = np.str_(s.cache_id)
    data["_shape"] = np.array([s.frames, s.rows, s.cols], np.int64)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    try:
        write_npz(tmp, data)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)  # a disk that filled up keeps no half-written file
        raise
    # read back when asked for (as maps where they can be): the arrays just written leave memory with their writer
    _MEMORY.pop(str(path), None)
    _evict()


def _evict() -> None:
    """Keep in memory only the files the grids of the open .blend show now (their base and current result)."""
    wanted = set()
    for ob in grids():
        wanted.add(str(base_file(ob)))
        res = result_file(ob)
        if res is not None:
            wanted.add(str(res))
    for key in [k for k in _MEMORY if k not in wanted]:
        del _MEMORY[key]


def write_npz(path: Path, arrays: dict) -> None:
    """What ``np.savez`` writes, without the 16 MiB copy numpy makes of every array it puts in a zip."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED, allowZip64=True) as zf:
        for name, a in arrays.items():
            pieces = a.pieces if isinstance(a, Stacked) else None
            if pieces is None:
                a = np.asarray(a)
                a = a if a.flags.c_contiguous else a.copy(order="C")
            header = {"descr": npy_format.dtype_to_descr(a.dtype), "fortran_order": False, "shape": a.shape}
            with zf.open(f"{name}.npy", "w", force_zip64=True) as f:
                npy_format.write_array_header_2_0(f, header)
                for piece in ([a] if pieces is None else pieces):
                    piece = np.ascontiguousarray(piece, a.dtype)
                    if pieces is not None and piece.shape != a.shape[1:]:
                        raise ValueError(f"{name}: a piece of shape {piece.shape}, the stack holds {a.shape[1:]}")
                    f.write(memoryview(piece.reshape(-1).view(np.uint8)))


def read_npz(path: Path, *, map_bytes: int | None = None) -> dict:
    """The arrays of an ``.npz`` file written by :func:`write_npz`: those of at least ``map_bytes`` (default
    ``MAP_BYTES``; never on Windows) as read-only maps of the file, the rest read. A compressed member is read."""
    map_bytes = MAP_BYTES if map_bytes is None else map_bytes
    data = {}
    with open(path, "rb") as f, zipfile.ZipFile(f) as zf:
        for info in zf.infolist():
            name = info.filename.removesuffix(".npy")
            if _CAN_MAP and info.compress_type == zipfile.ZIP_STORED and info.file_size >= map_bytes:
                data[name] = _map_member(f, info)
            else:
                with zf.open(info) as member:
                    data[name] = npy_format.read_array(member, allow_pickle=False)
    return data


def _map_member(f, info: zipfile.ZipInfo) -> np.ndarray:
    f.seek(info.header_offset)
    local = f.read(30)
    if local[:4] != b"PK\x03\x04":
        raise ValueError(f"member {info.filename} has no local header")
    name_len, extra_len = struct.unpack("<HH", local[26:30])
    f.seek(info.header_offset + 30 + name_len + extra_len)
    version = npy_format.read_magic(f)
    read_header = npy_format.read_array_header_1_0 if version == (1, 0) else npy_format.read_array_header_2_0
    shape, fortran, dtype = read_header(f)
    if dtype.hasobject:
        raise ValueError(f"member {info.filename} holds Python objects")
    if int(np.prod(shape, dtype=np.int64)) == 0:
        return np.zeros(shape, dtype)
    # the open file, not its path again: a file that replaced it meanwhile has other offsets
    mapped = np.memmap(f, dtype=dtype, mode="r", offset=f.tell(), shape=shape, order="F" if fortran else "C")
    return np.asarray(mapped)  # a plain read-only array (the map stays open while it is used)


SCRATCH_SUFFIX = ".synthesizing"


def can_scratch() -> bool:
    """Whether a synthesis keeps its sequences on files here (see :func:`new_scratch`)."""
    return _CAN_MAP and hasattr(os, "posix_fallocate")


def new_scratch(ob) -> Path | None:
    """A new folder beside the grid's cache for the sequences of a synthesis in progress (see
    :func:`scratch_allocator`), or None where a synthesis keeps them in memory: where files cannot be given their
    disk space ahead (``os.posix_fallocate``; a write into a mapped file on a full disk kills the process) or
    mapped files cannot be deleted (Windows).

    The folder is named for this Blender's session (``<pid>-<token>_<id>_<token>.synthesizing``), whatever the
    grid's files are named for, so that only a folder whose Blender is gone counts as left over: those in the
    same folder are removed first (a crashed run's; another running Blender's stay)."""
    if not can_scratch():
        return None
    folder, _ = _grid_dir(ob)
    remove_left_over_scratch(folder)
    scratch = folder / f"{SESSION}_{ob.swell.cache_id}_{new_id()}{SCRATCH_SUFFIX}"
    scratch.mkdir(parents=True)
    return scratch


def remove_left_over_scratch(folder: Path) -> int:
    """Remove the synthesis working folders in ``folder`` whose Blender is no longer running; their count."""
    gone = 0
    for p in folder.glob(f"*{SCRATCH_SUFFIX}"):
        m = _SESSION_RE.match(p.name)
        try:
            left_over = m is not None and not p.name.startswith(f"{SESSION}_") and not _pid_alive(int(m.group(1)))
        except (OverflowError, ValueError):
            continue
        if left_over:
            shutil.rmtree(p, ignore_errors=True)
            gone += 1
    return gone


def scratch_allocator(scratch: Path, name: str):
    """``allocate(array, shape, dtype)`` for :func:`swell_addon.synthesize`: each sequence a ``.npy`` file in
    ``scratch``, its disk space taken before it is mapped; no space is a :class:`SwellInputError` naming the
    folder (``name``: the grid's, for the message). Runs on the synthesis's worker thread: no bpy."""
    def allocate(array, shape, dtype):
        path = scratch / f"{array}.npy"
        size = int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize
        try:
            out = npy_format.open_memmap(path, mode="w+", dtype=dtype, shape=tuple(shape))
            with open(path, "r+b") as f:
                os.posix_fallocate(f.fileno(), 0, os.path.getsize(path))
        except OSError as e:
            what = "no disk space" if e.errno in (errno.ENOSPC, errno.EDQUOT) else "cannot make room"
            raise SwellInputError(f"{name}: {what} for the synthesis's working files in {scratch} "
                                  f"({size / 2**20:.0f} MB for its {array}: {e.strerror}); "
                                  "free some space or use fewer frames. Nothing was changed") from e
        return out
    return allocate


def discard_scratch(scratch: Path | None) -> None:
    if scratch is not None:
        shutil.rmtree(scratch, ignore_errors=True)


def grids():
    return [o for o in bpy.data.objects if o.type == "MESH" and o.swell.is_grid and o.swell.cache_id]


@persistent
def _before_save(target, *_):
    """Save As or Save Copy to another .blend in the same folder: its grids get ids of their own first, so the
    two files never share (or prune, or overwrite) each other's caches."""
    before = bpy.data.filepath
    _SAVING.update(before=before, renamed={})
    if not target or (before and os.path.abspath(target) == os.path.abspath(before)):
        return
    if not before or cache_dir(target)[0] != cache_dir(before)[0]:
        # another folder: the arrays are copied after the save, under the same ids; the frames an image
        # sequence reads go first, so the saved file points at its own copy (by a relative path)
        _frames_along(target)
        return
    for ob in grids():
        try:
            _copy_to_new_id(ob)
        except OSError as e:
            print(f"Coastal Swell: {ob.name}: could not give the saved copy caches of its own ({e})")


def _frames_along(target) -> None:
    from . import image_frames

    for ob in grids():
        try:
            image_frames.save_beside(ob, bpy.data.filepath, target)
        except OSError as e:
            print(f"Coastal Swell: {ob.name}: its frames could not be copied beside {target} ({e}); the saved "
                  "file reads them where they are")


def _copy_to_new_id(ob) -> None:
    """Give ``ob`` a new id, and copies of its base file, current result and frames under it (owned by the new
    id)."""
    from . import image_frames

    old_id, old_base, old_result = ob.swell.cache_id, base_file(ob), result_file(ob)
    old_frames = image_frames.current_folder(ob) if ob.swell.frames_token else None
    pairs = [(src, {k: v for k, v in _read(ob, src).items() if k not in _META}) for src in (old_base, old_result)
             if src is not None and src.is_file()]
    ob.swell.cache_id = new_id()
    for src, data in pairs:
        _write(ob, base_file(ob) if src == old_base else result_file(ob), data)
    if old_frames is not None and old_frames.is_dir():
        shutil.copytree(old_frames, image_frames.current_folder(ob), dirs_exist_ok=True)
        image_frames.repoint(ob)
    _SAVING["renamed"][ob.name_full] = old_id


@persistent
def _after_save(target, *_):
    """Take the caches along to the folder the .blend was saved in (Save As, Save Copy, a first save)."""
    from . import image_frames

    before = _SAVING.pop("before", bpy.data.filepath)
    renamed = _SAVING.pop("renamed", {})
    copy_saved = bpy.data.filepath != target  # Save Copy: the open file is still the old one
    moved = not before and not copy_saved  # an unsaved session became this file
    for ob in grids():
        try:
            _take_along(ob, before, target, moved)
        except OSError as e:  # the save itself succeeded: say so, and keep the files where they are
            print(f"Coastal Swell: {ob.name}: its cache could not be copied beside {target} ({e}); it stays in "
                  f"{base_file(ob, before).parent}")
        if copy_saved and ob.name_full in renamed:
            ob.swell.cache_id = renamed[ob.name_full]  # the copy keeps the new ids, the open file its own
            image_frames.repoint(ob)
        if not copy_saved:
            ob.swell.cache_path = _shown_path(base_file(ob))
            image_frames.repoint(ob)


def _take_along(ob, before, target, moved) -> None:
    from . import image_frames

    frames = image_frames.folder_for(ob, ob.swell.frames_token, before) if ob.swell.frames_token else None
    if frames is not None and frames == image_frames.folder_for(ob, ob.swell.frames_token, target):
        frames = None
    pairs = [(base_file(ob, before), base_file(ob, target))]
    if ob.swell.result_token:
        pairs.append((result_file(ob, blend=before), result_file(ob, blend=target)))
    for src, dst in pairs:
        if src == dst or not src.is_file():
            continue
        dst.parent.mkdir(parents=True, exist_ok=True)
        if not dst.is_file() or _stamp(dst) != _stamp(src):
            # a new file replaces the old, never a rewrite in place: another Blender may have it mapped
            partial = dst.with_suffix(".partial.npz")
            try:
                shutil.copy2(src, partial)
                os.replace(partial, dst)
            except BaseException:
                partial.unlink(missing_ok=True)
                raise
    if moved:  # only once every file is beside the .blend: a failed copy keeps the originals
        for src, _ in pairs:
            if src.is_file():
                src.unlink(missing_ok=True)
                _MEMORY.pop(str(src), None)
        if frames is not None and image_frames.current_folder(ob).is_dir():
            shutil.rmtree(frames, ignore_errors=True)


@persistent
def _after_load(*_):
    """Another .blend is open: the caches of the one before leave memory, and the working folders a crashed
    synthesis left beside this one's caches go."""
    _MEMORY.clear()
    if bpy.data.filepath:
        remove_left_over_scratch(cache_dir()[0])


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    if os.name == "nt":
        import ctypes

        handle = ctypes.windll.kernel32.OpenProcess(0x1000, False, pid)  # PROCESS_QUERY_LIMITED_INFORMATION
        if not handle:
            return False
        code = ctypes.c_ulong()
        ctypes.windll.kernel32.GetExitCodeProcess(handle, ctypes.byref(code))
        ctypes.windll.kernel32.CloseHandle(handle)
        return code.value == 259  # STILL_ACTIVE
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_orphans(*, days: float = ORPHAN_DAYS) -> int:
    """Delete the caches of unsaved sessions whose Blender is no longer running and that are older than
    ``days`` (kept that long for Recover Last Session and Auto Save); their count."""
    oldest = time.time() - days * 86400
    folder = _user_cache_dir()
    # a synthesis's working files are of no use once their Blender is gone, however young
    gone = remove_left_over_scratch(folder)
    for p in folder.glob("*.npz"):
        m = _SESSION_RE.match(p.name)
        if m is None or p.name.startswith(f"{SESSION}_"):
            continue
        try:
            stale = p.stat().st_mtime < oldest and not _pid_alive(int(m.group(1)))
        except (OSError, OverflowError, ValueError):
            continue
        if stale:
            p.unlink(missing_ok=True)
            gone += 1
    return gone


_HANDLERS = ((bpy.app.handlers.save_pre, _before_save), (bpy.app.handlers.save_post, _after_save),
             (bpy.app.handlers.load_post, _after_load))


def register():
    for handlers, fn in _HANDLERS:
        if fn not in handlers:
            handlers.append(fn)
    try:
        remove_orphans()
    except OSError:
        pass  # a read-only or missing user folder: nothing to clean


def unregister():
    for handlers, fn in _HANDLERS:
        if fn in handlers:
            handlers.remove(fn)
    _MEMORY.clear()

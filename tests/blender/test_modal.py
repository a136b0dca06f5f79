"""The modal Synthesize: invoke → worker thread → modal timer steps, run without a window.

Blender runs `INVOKE_DEFAULT` as `execute()` in background mode (tests, `blender -b`), so these call what
invoke() runs with a window, the operator's start(), then its modal(), with stand-ins for the window manager
and the operator instance; Blender's own event loop is the one part they cannot run.
"""

import time
import types

import bpy
import numpy as np
import pytest
from blender_helpers import addon_module


class _WindowManager:
    def __init__(self):
        self.progress, self.handlers, self.timers = [], [], 0

    def event_timer_add(self, step, window=None):
        self.timers += 1
        return object()

    def event_timer_remove(self, timer):
        self.timers -= 1

    def modal_handler_add(self, op):
        self.handlers.append(op)

    def progress_begin(self, a, b):
        self.progress.append("begin")

    def progress_update(self, v):
        self.progress.append(v)

    def progress_end(self):
        self.progress.append("end")


class _Context:
    """``bpy.context`` with a window, a window manager and a workspace status bar that record what they get."""

    def __init__(self):
        self.window = object()
        self.window_manager = _WindowManager()
        self.status = []
        self.workspace = types.SimpleNamespace(status_text_set=self.status.append)

    def __getattr__(self, name):
        return getattr(bpy.context, name)


def _operator():
    cls = addon_module("operators.synthesize").SWELL_OT_synthesize
    op = types.SimpleNamespace(reports=[])
    op.report = lambda kind, msg: op.reports.append((set(kind), msg))
    _bind(cls, op, ("_conclude",))
    return cls, op


# the operator's own methods and its worker's (operators/common.py's WorkerJob), bound to a stand-in
WORKER_METHODS = ("start", "modal", "finish", "cancel", "_end_ui", "start_worker", "worker_progress", "_run_worker",
                  "worker_step")


def _bind(cls, op, extra=()):
    for name in WORKER_METHODS + tuple(extra):
        setattr(op, name, types.MethodType(getattr(cls, name), op))


def _event(kind):
    return types.SimpleNamespace(type=kind)


def _slow_worker(monkeypatch):
    """The real synthesis, 10 ms slower at every progress step, so there is time to press Esc."""
    mod = addon_module("blender.synthesis")
    real = mod.run

    def slow(inputs, progress):
        def later(f, m):
            time.sleep(0.01)
            return progress(f, m)
        return real(inputs, later)

    monkeypatch.setattr(mod, "run", slow)


def _working_folders(ob):
    """The folders of a synthesis in progress beside the grid's cache (its sequences as .npy files)."""
    cache = addon_module("blender.cache")
    folder, _ = cache.grid_dir(ob)
    return list(folder.glob(f"*_{ob.swell.cache_id}_*{cache.SCRATCH_SUFFIX}"))


def _drive(op, ctx, timeout=60.0):
    """Timer steps until the operator finishes, as Blender would send them."""
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < timeout:
        out = op.modal(ctx, _event("TIMER"))
        if out != {"PASS_THROUGH"}:
            return out
        time.sleep(0.02)
    raise AssertionError("the modal synthesis did not finish")


def test_invoke_runs_in_a_thread_lets_events_through_and_bakes(sample_grid):
    ob = sample_grid
    ob.swell.target_source, ob.swell.deform_frames = "FORMULA", 6
    grid = addon_module("blender.grid")
    before = grid.state_hash(ob)
    cls, op = _operator()
    ctx = _Context()
    assert op.start(ctx) == {"RUNNING_MODAL"}
    assert ctx.window_manager.handlers == [op] and ctx.window_manager.timers == 1
    assert len(_working_folders(ob)) == 1  # the run's sequences go to files, not to Blender's memory
    # the viewport and the rest of the UI get their events while the worker runs
    for kind in ("MOUSEMOVE", "LEFTMOUSE", "WHEELUPMOUSE", "G"):
        assert op.modal(ctx, _event(kind)) == {"PASS_THROUGH"}
    assert _drive(op, ctx) == {"FINISHED"}
    assert ctx.window_manager.timers == 0 and ctx.window_manager.progress[-1] == "end"
    assert ctx.status[-1] is None  # the status bar is given back
    assert grid.state_hash(ob) != before and ob.swell.baked
    assert any("Synthesized" in msg for _, msg in op.reports)
    assert _working_folders(ob) == []


@pytest.fixture
def slow_run(sample_grid, monkeypatch):
    """A formula-target grid, its state before, and a started slow modal run: ``(ob, before, cls, op, ctx)``."""
    sample_grid.swell.target_source = "FORMULA"
    before = addon_module("blender.grid").state_hash(sample_grid)
    _slow_worker(monkeypatch)
    cls, op = _operator()
    ctx = _Context()
    assert op.start(ctx) == {"RUNNING_MODAL"}
    return sample_grid, before, cls, op, ctx


def test_esc_cancels_the_worker_and_leaves_the_grid_as_it_was(slow_run):
    ob, before, cls, op, ctx = slow_run
    grid = addon_module("blender.grid")
    assert op.modal(ctx, _event("ESC")) == {"RUNNING_MODAL"}  # Esc is the operator's, not the viewport's
    assert _drive(op, ctx) == {"CANCELLED"}
    assert grid.state_hash(ob) == before
    assert any("cancelled" in msg for _, msg in op.reports)
    assert _working_folders(ob) == []


@pytest.mark.parametrize("error", [np.linalg.LinAlgError("Matrix is singular"), MemoryError(), KeyError("x")])
def test_any_failure_of_the_worker_is_a_clear_error_and_changes_nothing(sample_grid, monkeypatch, error):
    ob = sample_grid
    ob.swell.target_source = "FORMULA"
    grid = addon_module("blender.grid")
    before = grid.state_hash(ob)
    mod = addon_module("blender.synthesis")

    def broken(inputs, progress):
        progress(0.3, "fill")
        raise error

    monkeypatch.setattr(mod, "run", broken)
    cls, op = _operator()
    ctx = _Context()
    assert op.start(ctx) == {"RUNNING_MODAL"}
    assert _drive(op, ctx) == {"CANCELLED"}
    assert grid.state_hash(ob) == before and not ob.swell.baked
    kinds, msg = op.reports[-1]
    assert kinds == {"ERROR"} and ob.name in msg and "nothing was changed" in msg.lower()
    assert ("out of memory" in msg) if isinstance(error, MemoryError) else (type(error).__name__ in msg)
    # the same failure in the non-modal path (blender -b) is reported the same way
    with pytest.raises(RuntimeError, match="(?i)nothing was changed"):
        bpy.ops.swell.synthesize()
    assert grid.state_hash(ob) == before


def test_blender_ending_the_operator_stops_the_worker_and_gives_the_ui_back(slow_run):
    ob, before, cls, op, ctx = slow_run
    grid = addon_module("blender.grid")
    synthesis = addon_module("blender.synthesis")
    assert ob.swell.cache_id in synthesis.RUNNING
    assert not cls.poll(bpy.context)  # no second run on the same grid meanwhile
    op.cancel(ctx)  # e.g. another file is opened
    op._thread.join(60)
    assert not op._thread.is_alive()
    assert ctx.window_manager.timers == 0 and ctx.status[-1] is None and not synthesis.RUNNING
    assert grid.state_hash(ob) == before
    assert _working_folders(ob) == []


def test_no_disk_space_for_the_working_files_is_a_clear_error_and_changes_nothing(sample_grid, monkeypatch):
    import errno

    ob = sample_grid
    ob.swell.target_source = "FORMULA"
    grid = addon_module("blender.grid")
    before = grid.state_hash(ob)

    def full(fd, offset, length):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(addon_module("blender.cache").os, "posix_fallocate", full)
    cls, op = _operator()
    _bind(cls, op, ("execute", "_run_here"))
    assert op.execute(bpy.context) == {"CANCELLED"}
    kinds, msg = op.reports[-1]
    assert kinds == {"ERROR"} and ob.name in msg and "no disk space" in msg and "Nothing was changed" in msg, msg
    assert grid.state_hash(ob) == before and not ob.swell.baked
    assert _working_folders(ob) == []


def _video_folder(tmp_path, frames=6, size=(48, 64), bad=None):
    """A small top-down 'video': a lit swell moving to the right, one PNG per frame (``bad``: a frame of
    another size)."""
    from PIL import Image

    y, x = np.mgrid[0 : size[0], 0 : size[1]]
    folder = tmp_path / "video"
    folder.mkdir()
    for i in range(frames):
        shape = (size[0], size[1] - 2) if i == bad else size
        img = 120 + 60 * np.sin(2 * np.pi * (x[: shape[0], : shape[1]] - 2 * i) / 16.0)
        Image.fromarray(img.astype(np.uint8)).save(folder / f"frame_{i + 1:04d}.png")
    return folder


def _import_operator(folder, **props):
    cls = addon_module("operators.import_video").SWELL_OT_import_video
    op = types.SimpleNamespace(reports=[], filepath=str(folder / "frame_0001.png"), cell_size=0.5, fps=24.0,
                               light="GIVEN", azimuth=180.0, elevation=30.0, wave_height=0.5, frame_start=1,
                               storage="SHAPE_KEYS", **props)
    op.report = lambda kind, msg: op.reports.append((set(kind), msg))
    _bind(cls, op, ("_folder", "_params"))
    return op


def test_import_video_runs_in_a_thread_and_makes_the_grid(empty_scene, tmp_path):
    folder = _video_folder(tmp_path)
    op, ctx = _import_operator(folder), _Context()
    before = len(bpy.data.objects)
    assert op.start(ctx) == {"RUNNING_MODAL"}
    assert ctx.window_manager.handlers == [op] and ctx.window_manager.timers == 1
    for kind in ("MOUSEMOVE", "LEFTMOUSE", "G"):
        assert op.modal(ctx, _event(kind)) == {"PASS_THROUGH"}
    assert _drive(op, ctx) == {"FINISHED"}
    assert len(bpy.data.objects) == before + 1
    s = bpy.context.active_object.swell
    assert s.is_grid and (s.frames, s.rows, s.cols) == (6, 48, 64)
    assert ctx.window_manager.timers == 0 and ctx.window_manager.progress[-1] == "end" and ctx.status[-1] is None
    assert any("Reconstructed 6 frames" in msg for _, msg in op.reports)


def test_esc_cancels_an_import_and_makes_nothing(empty_scene, tmp_path, monkeypatch):
    mod = addon_module("operators.import_video")
    real = mod.reconstruct

    def slow(folder, params, cell_size, progress):
        return real(folder, params, cell_size, lambda f, m: time.sleep(0.05) or progress(f, m))

    monkeypatch.setattr(mod, "reconstruct", slow)
    op, ctx = _import_operator(_video_folder(tmp_path, frames=12)), _Context()
    before = (len(bpy.data.objects), len(bpy.data.meshes))
    assert op.start(ctx) == {"RUNNING_MODAL"}
    assert op.modal(ctx, _event("ESC")) == {"RUNNING_MODAL"}
    assert _drive(op, ctx) == {"CANCELLED"}
    assert (len(bpy.data.objects), len(bpy.data.meshes)) == before
    assert any("cancelled" in msg and "nothing was changed" in msg for _, msg in op.reports)


def test_a_bad_video_in_the_modal_import_names_the_file_and_makes_nothing(empty_scene, tmp_path):
    op, ctx = _import_operator(_video_folder(tmp_path, bad=3)), _Context()
    before = (len(bpy.data.objects), len(bpy.data.meshes))
    assert op.start(ctx) == {"RUNNING_MODAL"}
    assert _drive(op, ctx) == {"CANCELLED"}
    kinds, msg = op.reports[-1]
    assert kinds == {"ERROR"} and "frame_0004.png" in msg, msg
    assert (len(bpy.data.objects), len(bpy.data.meshes)) == before


def test_a_run_whose_crest_is_carried_only_faintly_warns_which_frames(empty_scene, tmp_path):
    from corpus_checks import edge_crest_sea

    heights, _ = edge_crest_sea()  # a crest 2 cells from the grid's side: 28 cells in, it shows faintly
    np.savez(tmp_path / "edge.npz", heights=heights)
    assert bpy.ops.swell.import_height_fields(filepath=str(tmp_path / "edge.npz"), cell_size=0.5) == {"FINISHED"}
    ob = bpy.context.active_object
    s = ob.swell
    s.target_source, s.formula, s.formula_amplitude, s.deform_frames = "FORMULA", "SINE", 0.0, 3
    s.formula_column = 30.0 / (s.cols - 1)
    cls, op = _operator()
    _bind(cls, op, ("execute", "_run_here"))
    assert op.execute(bpy.context) == {"FINISHED"}
    kinds, msg = op.reports[-1]
    assert kinds == {"WARNING"} and msg.startswith(ob.name), op.reports
    assert "is only faintly carried onto the target in frames" in msg and msg.endswith("-7: it runs into another "
                                                                                      "crest there, or the water it "
                                                                                      "is moved from lies past the "
                                                                                      "grid's side"), msg
    assert ob.swell.baked and any("Synthesized" in m and "bent wave" in m for _, m in op.reports), op.reports

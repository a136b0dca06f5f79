import threading
import time
import traceback

import bpy
import numpy as np

from ..swell_addon import SwellCancelled, SwellInputError, check_memory, synthesize
from . import cache, grid
from .common import NeedsGrid, active_grid, dry_land, fail, source_heights
from .extract_skeleton import cached_skeleton, show_skeleton, store_skeleton, video_for
from .settings import swell_params
from .target_input import target_columns


def gather(context, ob):
    """Everything the pipeline needs, read from Blender on the main thread."""
    heights = source_heights(ob)
    check_memory(heights.shape, what="synthesis")  # before the worker starts, not inside it
    params = swell_params(ob.swell)
    video = video_for(ob, heights.shape)
    sk = cached_skeleton(ob, heights.shape)
    tgt = None
    if ob.swell.target is not None or ob.swell.target_source == "FORMULA":
        tgt = target_columns(ob, context)
    # the last result is replaced by this run; out of memory meanwhile, it stays on disk if the run fails
    cache.release(ob, *RESULT_ARRAYS)
    return heights, params, video, tgt, sk, dry_land(ob)


RESULT_ARRAYS = cache.RESULT_ARRAYS


def apply_result(context, ob, res, sk_was_cached):
    """Write the result: cache, then shape keys. Runs only after the pipeline fully succeeded.

    The cache goes first: if it cannot be written (disk full), the scene is still untouched. If the keys then
    cannot be written, the grid goes back to showing its previous result.
    """
    s = ob.swell
    ids = np.array(sorted(res.out_skeletons), np.int32)
    lines = np.stack([res.out_skeletons[i] for i in ids]) if ids.size else np.zeros((0,) + res.labels.shape[:2])
    before = s.result_token, s.cache_id
    # no decayed copy is kept: the keys hold the result, and the slider decays the cached undecayed frames
    cache.store(ob, deformed=res.deformed, out_labels=res.out_labels, out_skeleton_ids=ids,
                out_skeleton_lines=lines)
    if not sk_was_cached:
        store_skeleton(ob, res.input)
    try:
        grid.write_frame_keys(ob, res.frames, frame_start=s.frame_start, cell_size=s.cell_size,
                              height_scale=s.height_scale)
    except Exception:
        if s.cache_id == before[1]:
            s.result_token = before[0]
        raise
    s.baked = True
    if res.moved:
        show_skeleton(context, ob, res.out_skeletons[res.moved])
    grid.set_scene_range(context.scene, s.frame_start, s.frames)


class SWELL_OT_synthesize(NeedsGrid, bpy.types.Operator):
    """Bend the crest onto the target, fill the water it leaves, apply the height decay, and bake one shape key
    per frame (Esc cancels; a cancelled run changes nothing)"""

    bl_idname = "swell.synthesize"
    bl_label = "Synthesize"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        ob = active_grid(context)
        wm = context.window_manager
        t0 = time.perf_counter()
        try:
            inputs = gather(context, ob)
            wm.progress_begin(0, 100)
            try:
                res = run(inputs, lambda f, m: wm.progress_update(int(100 * f)) or True)
            finally:
                wm.progress_end()
        except SwellInputError as e:
            return fail(self, e)
        except SwellCancelled:
            self.report({"WARNING"}, "Synthesis cancelled; nothing was changed")
            return {"CANCELLED"}
        except Exception as e:  # a bug or a library failure: said plainly, the scene untouched
            traceback.print_exc()
            return fail(self, failure(ob, e))
        return self.finish(context, ob, res, inputs, t0)

    def finish(self, context, ob, res, inputs, t0):
        try:
            apply_result(context, ob, res, inputs[4] is not None)
        except OSError as e:
            return fail(self, f"{ob.name}: cannot write the cache ({e}); nothing was changed")
        self.report({"INFO"}, summary(res, time.perf_counter() - t0))
        return {"FINISHED"}

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        return self.start(context)

    def start(self, context):
        """Gather the inputs, start the worker thread, the timer and the modal handler."""
        ob = active_grid(context)
        try:
            self._inputs = gather(context, ob)
        except SwellInputError as e:
            return fail(self, e)
        self._ob_name = ob.name
        self._t0 = time.perf_counter()
        self._fraction, self._message, self._cancel = 0.0, "starting", False
        self._result, self._error = None, None
        self._thread = threading.Thread(target=self._work, daemon=True)
        self._thread.start()
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.progress_begin(0, 100)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def _work(self):
        def progress(f, m):
            self._fraction, self._message = f, m
            return not self._cancel

        try:
            self._result = run(self._inputs, progress)
        except BaseException as e:  # whatever it is, the main thread reports it; the thread never dies silently
            traceback.print_exc()
            self._error = e

    def modal(self, context, event):
        """Esc cancels; the timer shows progress and, when the worker is done, applies or reports; every other
        event goes on to Blender, so the viewport and the rest of the UI keep working meanwhile."""
        if event.type == "ESC":
            self._cancel = True
            return {"RUNNING_MODAL"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        wm = context.window_manager
        wm.progress_update(int(100 * self._fraction))
        context.workspace.status_text_set(f"Coastal Swell: {self._message} ({100 * self._fraction:.0f}%) — Esc cancels")
        if self._thread.is_alive():
            return {"PASS_THROUGH"}
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        context.workspace.status_text_set(None)
        if isinstance(self._error, SwellCancelled):
            self.report({"WARNING"}, "Synthesis cancelled; nothing was changed")
            return {"CANCELLED"}
        ob = bpy.data.objects.get(self._ob_name)
        if isinstance(self._error, SwellInputError):
            return fail(self, self._error)
        if self._error is not None:
            return fail(self, failure(ob or self._ob_name, self._error))
        if ob is None:
            return fail(self, f"{self._ob_name}: the grid was deleted during synthesis")
        return self.finish(context, ob, self._result, self._inputs, self._t0)


def failure(ob, err) -> str:
    """An error the pipeline did not expect, as the artist reads it (the traceback is on the console)."""
    name = getattr(ob, "name", ob)
    if isinstance(err, MemoryError):
        return f"{name}: out of memory during synthesis; use fewer frames or a smaller grid. Nothing was changed"
    return (f"{name}: synthesis failed ({type(err).__name__}: {err}); nothing was changed. The details are on "
            "the system console; please report them")


def run(inputs, progress):
    heights, params, video, tgt, sk, land = inputs
    return synthesize(heights, params, frames=video, target=tgt, progress=progress, skeleton_result=sk,
                      lazy_decay=True, land=land)


def summary(res, seconds):
    sec = res.seconds
    t = len(res.frames)
    bent = f"; bent wave {res.moved} in {res.moved_frames} frames" if res.moved else ""
    return (f"Synthesized {t} frames in {seconds:.1f} s "
            f"(deform {1000 * sec['deform'] / t:.0f} ms, fill {1000 * sec['holefill'] / t:.0f} ms per frame){bent}")

import time
import traceback

import bpy

from ..blender import storage, synthesis
from ..swell_addon import SwellCancelled, SwellInputError, release_freed_memory
from .common import NeedsGrid, WorkerJob, active_grid, fail

CANCEL_WAIT_S = 30.0  # the longest a cancel from outside waits for the worker to stop; one frame takes < 1 s


class SWELL_OT_synthesize(NeedsGrid, WorkerJob, bpy.types.Operator):
    """Bend the crest onto the target, fill the water it leaves, apply the height decay, and bake one shape key
    per frame (Esc cancels; a cancelled run changes nothing)"""

    bl_idname = "swell.synthesize"
    bl_label = "Synthesize"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        ob = active_grid(context)
        t0 = time.perf_counter()
        try:
            inputs = synthesis.gather(context, ob)
        except SwellInputError as e:
            return fail(self, e)
        except Exception as e:
            traceback.print_exc()
            return fail(self, synthesis.failure(ob, e))
        try:
            return self._run_here(context, ob, inputs, t0)
        finally:
            synthesis.discard(inputs)
            release_freed_memory()

    def _run_here(self, context, ob, inputs, t0):
        wm = context.window_manager
        try:
            wm.progress_begin(0, 100)
            try:
                res = synthesis.run(inputs, lambda f, m: wm.progress_update(int(100 * f)) or True)
            finally:
                wm.progress_end()
        except SwellInputError as e:
            return fail(self, e)
        except SwellCancelled:
            self.report({"WARNING"}, "Synthesis cancelled; nothing was changed")
            return {"CANCELLED"}
        except Exception as e:  # a bug or a library failure: said plainly, the scene untouched
            traceback.print_exc()
            return fail(self, synthesis.failure(ob, e))
        return self.finish(context, ob, res, inputs, t0)

    def finish(self, context, ob, res, inputs, t0):
        wm = context.window_manager
        wm.progress_begin(0, 100)  # writing a long image sequence takes a while: the bar shows it
        try:
            kind = synthesis.apply_result(context, ob, res, inputs.skeleton is not None,
                                          lambda f: wm.progress_update(int(100 * f)))
        except OSError as e:
            return fail(self, f"{ob.name}: cannot write the cache ({e}); nothing was changed")
        except Exception as e:  # after the cache: the keys may already show part of the new result
            return fail(self, f"{ob.name}: writing the result failed ({type(e).__name__}: {e}); the grid keeps its "
                              "previous cache files, and its shape keys may show part of the new result: run "
                              "Synthesize again")
        finally:
            wm.progress_end()
        self.report({"INFO"}, synthesis.summary(res, time.perf_counter() - t0) + storage.auto_note(ob, kind))
        warning = synthesis.warning(ob, res)
        if warning:
            self.report({"WARNING"}, warning)
        return {"FINISHED"}

    def invoke(self, context, event):
        if bpy.app.background or context.window is None:
            return self.execute(context)
        return self.start(context)

    @classmethod
    def poll(cls, context):
        if not super().poll(context):
            return False
        if active_grid(context).swell.cache_id in synthesis.RUNNING:
            cls.poll_message_set("This grid is being synthesized (Esc cancels)")
            return False
        return True

    def start(self, context):
        """Gather the inputs, start the worker thread, the timer and the modal handler."""
        ob = active_grid(context)
        try:
            self._inputs = synthesis.gather(context, ob)
        except SwellInputError as e:
            return fail(self, e)
        except Exception as e:
            traceback.print_exc()
            return fail(self, synthesis.failure(ob, e))
        self._ob_name, self._cache_id = ob.name, ob.swell.cache_id
        synthesis.RUNNING.add(self._cache_id)
        self._t0 = time.perf_counter()
        inputs = self._inputs
        return self.start_worker(context, lambda progress: synthesis.run(inputs, progress), "starting")

    def modal(self, context, event):
        """Esc cancels; the timer shows progress and, when the worker is done, applies or reports; every other
        event goes on to Blender, so the viewport and the rest of the UI keep working meanwhile."""
        running = self.worker_step(context, event)
        if running is not None:
            return running
        inputs, self._inputs = self._inputs, None
        try:
            return self._conclude(context, inputs)
        finally:
            synthesis.discard(inputs)
            release_freed_memory()

    def _conclude(self, context, inputs):
        """Report the worker's error, or apply its result (on the main thread)."""
        if isinstance(self._error, SwellCancelled):
            self.report({"WARNING"}, "Synthesis cancelled; nothing was changed")
            return {"CANCELLED"}
        ob = bpy.data.objects.get(self._ob_name)
        if isinstance(self._error, SwellInputError):
            return fail(self, self._error)
        if self._error is not None:
            return fail(self, synthesis.failure(ob or self._ob_name, self._error))
        if ob is None or ob.swell.cache_id != self._cache_id:
            return fail(self, f"{self._ob_name}: the grid was deleted or replaced during synthesis; nothing was "
                              "changed")
        res, self._result = self._result, None
        return self.finish(context, ob, res, inputs, self._t0)

    def cancel(self, context):
        """Blender ends the run from outside: the worker stops (at its next frame), and its working files go."""
        WorkerJob.cancel(self, context)
        self._thread.join(CANCEL_WAIT_S)  # it would go on writing into the folder being removed
        synthesis.discard(self._inputs)

    def _end_ui(self, context):
        WorkerJob._end_ui(self, context)
        synthesis.RUNNING.discard(self._cache_id)

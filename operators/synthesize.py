import threading
import time
import traceback

import bpy

from ..blender import storage, synthesis
from ..swell_addon import SwellCancelled, SwellInputError
from .common import NeedsGrid, active_grid, fail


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
            inputs = synthesis.gather(context, ob)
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
            kind = synthesis.apply_result(context, ob, res, inputs[4] is not None,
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
        self._workspace = context.workspace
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
            self._result = synthesis.run(self._inputs, progress)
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
        context.window_manager.progress_update(int(100 * self._fraction))
        self._workspace.status_text_set(f"Coastal Swell: {self._message} ({100 * self._fraction:.0f}%) — Esc cancels")
        if self._thread.is_alive():
            return {"PASS_THROUGH"}
        self._end_ui(context)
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
        return self.finish(context, ob, self._result, self._inputs, self._t0)

    def cancel(self, context):
        """Blender ends the operator from outside (a file is opened, the window closes): stop the worker and give
        the UI back; nothing is written."""
        self._cancel = True
        self._end_ui(context)

    def _end_ui(self, context):
        if getattr(self, "_timer", None) is not None:
            context.window_manager.event_timer_remove(self._timer)
            context.window_manager.progress_end()
            self._timer = None
        self._workspace.status_text_set(None)
        synthesis.RUNNING.discard(self._cache_id)

"""What the operators share: the active grid, the poll that needs one, error reporting, a worker thread."""

import threading
import traceback

from ..swell_addon import SwellCancelled, SwellInputError


def active_grid(context):
    ob = context.active_object
    return ob if ob is not None and ob.type == "MESH" and ob.swell.is_grid else None


class NeedsGrid:
    """Operator mixin: greyed out, with a tooltip saying why, unless a swell grid is active."""

    @classmethod
    def poll(cls, context):
        if active_grid(context) is None:
            cls.poll_message_set("Select a swell grid first (Load Sample Swell or Import Height Fields)")
            return False
        return True


def fail(op, err, *, subject: str = "the job") -> set:
    """Report ``err`` as the operator's error and cancel (nothing was changed); an out-of-memory error is said
    as such, naming ``subject``."""
    if isinstance(err, MemoryError):
        err = f"{subject}: out of memory; use fewer frames or a smaller grid. Nothing was changed"
    op.report({"ERROR"}, str(err))
    return {"CANCELLED"}


class WorkerJob:
    """Operator mixin: ``work(progress)`` on a worker thread while a modal timer shows its progress in the
    status bar; Esc cancels (``progress`` then returns False), every other event goes on to Blender.

    ``work`` must not touch Blender data; its result (``self._result``) or error (``self._error``) is for the
    operator's ``modal()`` to use, on the main thread, once :meth:`worker_step` returns None.
    """

    def start_worker(self, context, work, message):
        self._fraction, self._message, self._cancel = 0.0, message, False
        self._result, self._error = None, None
        self._workspace = context.workspace
        self._thread = threading.Thread(target=self._run_worker, args=(work,), daemon=True)
        self._thread.start()
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.1, window=context.window)
        wm.progress_begin(0, 100)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def worker_progress(self, fraction, message):
        self._fraction, self._message = fraction, message
        return not self._cancel

    def _run_worker(self, work):
        try:
            self._result = work(self.worker_progress)
        except BaseException as e:  # the main thread reports it; the thread never dies silently
            if not isinstance(e, (SwellInputError, SwellCancelled)):
                traceback.print_exc()
            self._error = e

    def worker_step(self, context, event):
        """What ``modal()`` returns while the worker runs; None once it is done (and the UI is given back)."""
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
        return None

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

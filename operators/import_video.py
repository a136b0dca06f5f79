from pathlib import Path

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from ..blender.grid_data import make_grid
from ..blender.storage import STORAGE_ITEMS
from ..swell_addon import (
    IMPORT_BYTES_PER_CELL,
    HeightSequence,
    ReconstructParams,
    SwellCancelled,
    SwellInputError,
    check_memory,
    read_video,
    reconstruct_video,
)
from .common import WorkerJob, fail


class SWELL_OT_import_video(WorkerJob, bpy.types.Operator, ImportHelper):
    """Reconstruct height fields from a top-down video of the sea (shape from shading) and make the animated
    grid; the video stays the grid's mask video (Esc cancels; a cancelled import makes nothing)"""

    bl_idname = "swell.import_video"
    bl_label = "Import Video"
    bl_options = {"REGISTER", "UNDO"}

    filter_glob: StringProperty(default="*.png;*.jpg;*.jpeg;*.tif;*.tiff;*.exr", options={"HIDDEN"})
    cell_size: FloatProperty(name="Cell Size", default=0.5, min=1e-4, unit="LENGTH",
                             description="Ground distance of one pixel of the frames")
    fps: FloatProperty(name="FPS", default=24.0, min=0.01, description="Frames per second of the video")
    light: EnumProperty(name="Sun", default="AUTO", items=(
        ("AUTO", "Estimate", "Azimuth from the video (elevation taken as 45°; which side by the foam, the "
                             "steeper wave fronts or the sharper crests)"),
        ("GIVEN", "Given", "The sun's azimuth and elevation below")))
    azimuth: FloatProperty(name="Azimuth", default=0.0, soft_min=0.0, soft_max=360.0,
                           description="Sun azimuth in degrees, in the image from +column (right) towards up")
    elevation: FloatProperty(name="Elevation", default=45.0, min=0.1, max=90.0,
                             description="Sun elevation in degrees above the horizon")
    wave_height: FloatProperty(name="Wave Height", default=0.0, min=0.0, unit="LENGTH",
                               description="Significant wave height (4 std of the heights); 0 takes the scale from "
                                           "the shading (matte water lit by the sun alone)")
    frame_start: IntProperty(name="Frame Start", default=1, description="Scene frame of the first video frame")
    storage: EnumProperty(name="Storage", items=STORAGE_ITEMS, default="AUTO",
                          description="Where the grid keeps its frames (the grid's Storage setting)")
    # set when the artist opened the file browser: the import then runs on a worker thread (a script that
    # calls the operator directly gets its grid before the call returns)
    on_worker: BoolProperty(default=False, options={"HIDDEN", "SKIP_SAVE"})

    def draw(self, context):
        col = self.layout.column()
        for name in ("cell_size", "fps", "light"):
            col.prop(self, name)
        sub = col.column()
        sub.enabled = self.light == "GIVEN"
        sub.prop(self, "azimuth")
        sub.prop(self, "elevation")
        for name in ("wave_height", "frame_start", "storage"):
            col.prop(self, name)

    def invoke(self, context, event):
        self.on_worker = not bpy.app.background and context.window is not None
        return ImportHelper.invoke(self, context, event)

    def execute(self, context):
        # after the file browser, with a window: the reconstruction runs on a worker thread, Esc cancels
        if self.on_worker and context.window is not None:
            return self.start(context)
        wm = context.window_manager
        wm.progress_begin(0.0, 1.0)
        try:
            video, rec = reconstruct(self._folder(), self._params(), self.cell_size,
                                     lambda f, _msg: wm.progress_update(0.9 * f))
            return self.finish(context, video, rec)
        except (SwellInputError, MemoryError) as e:
            return fail(self, e, subject=str(self._folder()))
        except SwellCancelled:
            self.report({"WARNING"}, "Import cancelled; nothing was changed")
            return {"CANCELLED"}
        finally:
            wm.progress_end()

    def _folder(self) -> Path:
        folder = Path(self.filepath)
        return folder.parent if folder.suffix else folder  # a frame picked: its folder is the video

    def _params(self) -> ReconstructParams:
        return ReconstructParams(light=(self.azimuth, self.elevation) if self.light == "GIVEN" else None,
                                 wave_height=self.wave_height or None)

    def finish(self, context, video, rec):
        """Make the grid of a finished reconstruction (on the main thread) and say what was found."""
        folder = self._folder()
        try:
            seq = HeightSequence(rec.heights, cell_size=self.cell_size, fps=self.fps, source=str(folder))
            ob = make_grid(context, seq, name=folder.name or "Swell Video", frame_start=self.frame_start,
                           height_scale=1.0, storage=self.storage)
        except (SwellInputError, MemoryError) as e:
            return fail(self, e, subject=str(folder))
        ob.swell.video_dir = bpy.path.relpath(str(folder)) if bpy.data.filepath else str(folder)
        az, el = rec.light
        notes = " ".join(rec.notes())
        self.report({"INFO"}, f"Reconstructed {video.shape[0]} frames of {video.shape[1]}x{video.shape[2]}, sun at "
                              f"azimuth {az:.0f}°, elevation {el:.0f}°. {notes}".strip())
        return {"FINISHED"}

    def start(self, context):
        """Start the worker thread, the timer and the modal handler."""
        folder, params, cell_size = self._folder(), self._params(), self.cell_size
        return self.start_worker(
            context, lambda progress: reconstruct(folder, params, cell_size, lambda f, m: progress(0.9 * f, m)),
            "reading the frames")

    def modal(self, context, event):
        """Esc cancels; the timer shows progress and, when the worker is done, makes the grid or reports; every
        other event goes on to Blender, so the rest of the UI keeps working meanwhile."""
        running = self.worker_step(context, event)
        if running is not None:
            return running
        if isinstance(self._error, SwellCancelled):
            self.report({"WARNING"}, "Import cancelled; nothing was changed")
            return {"CANCELLED"}
        if isinstance(self._error, (SwellInputError, MemoryError)):
            return fail(self, self._error, subject=str(self._folder()))
        if self._error is not None:
            return fail(self, f"{self._folder()}: the reconstruction failed ({type(self._error).__name__}: "
                              f"{self._error}); nothing was changed")
        return self.finish(context, *self._result)


def reconstruct(folder: Path, params: ReconstructParams, cell_size: float, progress):
    """The video of ``folder`` read and reconstructed (no Blender data touched: it runs on a worker thread):
    ``(video, Reconstruction)``. ``progress(fraction, message)`` returning False cancels."""
    params.validate()
    video = read_video(folder)
    check_memory(video.shape, bytes_per_cell=IMPORT_BYTES_PER_CELL, what="import")
    return video, reconstruct_video(video, cell_size=cell_size, params=params, progress=progress)

"""The grid object's settings, ``Object.swell``; every setting the core also has takes the core's default and
help text (its dataclass field's ``metadata["help"]``)."""

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty, StringProperty

from ..blender.storage import STORAGE_ITEMS
from ..swell_addon import DecayParams, FillParams, SwellParams, help_text


def _target_poll(self, ob):
    return ob.type in {"GREASEPENCIL", "GPENCIL", "CURVE"}


def _decay_update(self, context):
    from ..blender import preview

    try:
        preview.preview_decay(self.id_data, context.scene)
    except Exception as e:  # a property callback must not raise: the slider keeps its value, the keys theirs
        print(f"Coastal Swell: no decay preview for {self.id_data.name}: {type(e).__name__}: {e}")


def _odd_window(self, context):
    if self.window % 2 == 0:  # the hole fill's window is odd (the core refuses even ones): step to the next
        self.window += 1


class SWELL_PG_settings(bpy.types.PropertyGroup):
    is_grid: BoolProperty(name="Swell Grid", description="This object is a Coastal Swell grid", default=False)
    rows: IntProperty(name="Rows", min=0)
    cols: IntProperty(name="Columns", min=0)
    frames: IntProperty(name="Frames", min=0)
    frame_start: IntProperty(name="Frame Start", default=1, description="Scene frame of the sequence's first frame")
    cell_size: FloatProperty(name="Cell Size", default=0.25, min=1e-4, unit="LENGTH",
                             description="Distance between neighbouring grid vertices")
    height_scale: FloatProperty(name="Height Scale", default=1.0, description="Multiplies the heights")
    baked: BoolProperty(name="Baked", default=False,
                        description="The swell_#### keys hold a synthesized result, not the source heights")
    cache_path: StringProperty(name="Cache", subtype="FILE_PATH", options={"PATH_SUPPORTS_BLEND_RELATIVE"},
                               description="File holding this grid's source heights and skeleton (shown; the "
                                           "files are found by the grid's cache id)")
    cache_id: StringProperty(name="Cache Id", description="Names this grid's cache files in swell_cache/; "
                                                          "unique to the grid")
    result_token: StringProperty(name="Result", description="Which synthesis result in the cache the shape keys "
                                                            "show (undo restores it with them)")
    quarter_turns: IntProperty(name="Quarter Turns", default=0, min=0, max=1,
                               description="Set by Import Height Fields (do not change it): 1 when the file's "
                                           "heights were turned a quarter so that their crests cross the grid's "
                                           "rows; the object is turned back, so the sea sits as in the file, and "
                                           "Export Heights (EXR, .npz) turns the heights back")
    video_dir: StringProperty(name="Video Frames", subtype="DIR_PATH", options={"PATH_SUPPORTS_BLEND_RELATIVE"},
                              description="Optional folder of gray video frames (foam bright) for the wave mask")
    storage: EnumProperty(
        name="Storage",
        items=STORAGE_ITEMS,
        default="AUTO",
        description="Where the grid's frames are kept; a change takes effect at the next Synthesize, which "
                    "writes this storage and removes the other",
    )
    frames_token: StringProperty(name="Frames", description="Which folder of EXR frames in the cache the grid's "
                                                            "image sequence shows (empty: shape keys)")
    data_object: PointerProperty(name="Foam and Velocity Data", type=bpy.types.Object,
                                 description="The add-on's hidden object holding every frame's foam and velocity "
                                             "(made by Set Up Shot, kept up to date by Synthesize)")
    target: PointerProperty(name="Target", type=bpy.types.Object, poll=_target_poll,
                            description="Grease Pencil or curve object whose stroke is where the crest should go")
    target_source: EnumProperty(
        name="Target From",
        items=(("OBJECT", "Object", "A Grease Pencil stroke or curve drawn over the grid"),
               ("FORMULA", "Formula", "A parametric curve: line, arc or sine")),
        default="OBJECT",
    )
    formula: EnumProperty(name="Formula", items=(("LINE", "Line", "Straight line across the rows"),
                                                 ("ARC", "Arc", "A bow, its middle pushed ahead"),
                                                 ("SINE", "Sine", "A sine wave along the crest")), default="ARC")
    formula_column: FloatProperty(name="Column", default=0.55, min=0.0, max=1.0, subtype="FACTOR",
                                  description="Base position of the formula curve across the grid (0 = left edge)")
    formula_amplitude: FloatProperty(name="Amplitude", default=0.06, min=-0.5, max=0.5, subtype="FACTOR",
                                     description="Bend of the formula curve as a fraction of the grid width")
    formula_periods: FloatProperty(name="Periods", default=1.0, min=0.1, max=10.0,
                                   description="Number of sine periods along the crest")
    deform_frames: IntProperty(name="Deform Frames", default=SwellParams.deform_frames, min=1,
                               description=help_text(SwellParams, "deform_frames"))
    mode: EnumProperty(
        name="Mode",
        items=(("ABSOLUTE", "Absolute", "The crest settles on the drawn curve and stays there"),
               ("FOLLOW", "Follow", "The crest takes the curve's shape and keeps travelling")),
        default=SwellParams.mode.upper(), description=help_text(SwellParams, "mode"),
    )
    alpha: FloatProperty(name="Alpha", default=FillParams.alpha, min=0.0, max=1.0,
                         description=help_text(FillParams, "alpha"))
    window: IntProperty(name="Window", default=FillParams.window, min=3, max=31, step=2, update=_odd_window,
                        description=help_text(FillParams, "window"))
    seed: IntProperty(name="Seed", default=SwellParams.seed, min=0, description=help_text(SwellParams, "seed"))
    decay_ratio: FloatProperty(name="Height Decay", default=DecayParams.ratio, min=0.0, max=1.0, subtype="FACTOR",
                               update=_decay_update, description=help_text(DecayParams, "ratio"))
    decay_start: IntProperty(name="Decay Start", default=1, description="Scene frame where the decay begins")
    decay_end: IntProperty(name="Decay End", default=64, description="Scene frame where the decay is complete")
    decay_schedule: EnumProperty(
        name="Schedule",
        items=(("LINEAR", "Linear", "Constant rate"), ("SMOOTH", "Smooth", "Ease in and out"),
               ("EXPONENTIAL", "Exponential", "Fast at first, then settling")),
        default=DecayParams.schedule, update=_decay_update, description=help_text(DecayParams, "schedule"),
    )


classes = (SWELL_PG_settings,)

"""``Object.swell`` → the core's SwellParams (the only place the panel's settings are translated)."""

from ..swell_addon.decay import DecayParams
from ..swell_addon.holefill import FillParams
from ..swell_addon.pipeline import SwellParams


def decay_params(s) -> DecayParams:
    start = max(s.decay_start - s.frame_start, 0)
    end = max(s.decay_end - s.frame_start, start)
    return DecayParams(ratio=s.decay_ratio, start=start, end=end, schedule=s.decay_schedule)


def swell_params(s) -> SwellParams:
    return SwellParams(
        deform_frames=s.deform_frames,
        mode=s.mode.lower(),
        seed=s.seed,
        fill=FillParams(window=s.window if s.window % 2 else s.window + 1, alpha=s.alpha),
        decay=decay_params(s),
    )

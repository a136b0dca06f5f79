"""``Object.swell`` → the core's SwellParams (the only place the panel's settings are translated)."""

from ..swell_addon import DecayParams, FillParams, SwellParams


def typed(value: float) -> float:
    """The number the artist typed: Blender keeps float properties in 32 bits (0.85 comes back as
    0.8500000238), so the core would otherwise get a slightly other value than the command line does."""
    return round(float(value), 6)


def decay_params(s) -> DecayParams:
    start = max(s.decay_start - s.frame_start, 0)
    end = max(s.decay_end - s.frame_start, start)
    return DecayParams(ratio=typed(s.decay_ratio), start=start, end=end, schedule=s.decay_schedule)


def swell_params(s) -> SwellParams:
    return SwellParams(
        deform_frames=s.deform_frames,
        mode=s.mode.lower(),
        seed=s.seed,
        fill=FillParams(window=s.window, alpha=typed(s.alpha)),  # the core refuses an even window, with its value
        decay=decay_params(s),
    )

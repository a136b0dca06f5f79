"""Speed of the video reconstruction at the paper's 288×352, as JSON.

    python bench/reconstruct.py [--frames N]

The video is the built-in sample's (bright foam on its crests, so the foam path with its optical flow runs on
every frame that has foam). Prints the per-frame seconds of the whole reconstruction with the sun given and
estimated, and of the plain linear Fourier solve alone (no refinement, no foam handling), measured in one run.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from swell_addon import make_sample  # noqa: E402
from swell_addon import reconstruct as rc  # noqa: E402


def per_frame(fn, frames: int) -> float:
    t0 = time.perf_counter()
    fn()
    return (time.perf_counter() - t0) / frames


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=24)
    args = ap.parse_args(argv)
    sample = make_sample(rows=288, cols=352, frames=args.frames, seed=0)
    video = rc.srgb_to_linear(sample.video.astype(np.float32) / 255.0)
    cell = float(sample.seq.cell_size)
    given = rc.ReconstructParams(light=(0.0, 45.0))
    d = rc.sun_direction(0.0)

    def plain():
        for f in video:
            j = f / f.mean()
            rc.integrate_slope(1.0 - j, d, cell=cell, regularise=given.regularise)

    out = {"frames": args.frames, "grid": [288, 352], "machine": platform.processor() or platform.machine(),
           "foam_frames": int(sum(bool(rc.bright_cells(f, 45.0).any()) for f in video)),
           "seconds_per_frame": {
               "plain_linear_fourier": per_frame(plain, args.frames),
               "reconstruct_sun_given": per_frame(lambda: rc.reconstruct(video, cell_size=cell, params=given),
                                                  args.frames),
               "reconstruct_sun_estimated": per_frame(lambda: rc.reconstruct(video, cell_size=cell), args.frames),
           }}
    out["seconds_per_frame"] = {k: round(v, 5) for k, v in out["seconds_per_frame"].items()}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())

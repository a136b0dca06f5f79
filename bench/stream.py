"""Peak memory of the command line's synthesis, streamed (a folder of EXR frames in and out) against the whole
sequence in memory (an .npz out), as the shot gets longer.

    python bench/stream.py [--size 288x352] [--frames 100 400] [--whole] [--json]

For each length: the built-in sample is written as a folder of float32 EXR frames, a curve is put 20 cells
ahead of its first crest, and ``python -m swell_addon synth --heights IN --target T --out OUT`` runs in a fresh
process, which reports its own peak resident memory (``VmHWM``, Linux). Prints one JSON line per run: grid,
frames, peak RSS in MB, the sequence's own size in MB, and the wall seconds per frame.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

# the child's own peak: VmHWM, its memory's high-water mark since it started (``ru_maxrss`` would also count the
# parent's memory at the fork, which Linux carries over the exec)
PROBE = ("import sys; sys.path.insert(0, {root!r}); from swell_addon import cli; code = cli.main({argv!r}); "
         "print('PEAK', next(ln.split()[1] for ln in open('/proc/self/status') if ln.startswith('VmHWM'))); "
         "sys.exit(code)")


def make_input(folder: Path, rows: int, cols: int, frames: int) -> Path:
    """The sample as EXR frames, and a target curve 20 cells ahead of its first crest."""
    from swell_addon import make_sample, save_exr_sequence
    from swell_addon.skeleton import extract

    sample = make_sample(rows=rows, cols=cols, frames=frames, seed=0)
    save_exr_sequence(folder / "in", sample.seq.heights, prefix="frame_")
    crest = extract(sample.seq.heights[:2]).primary_skeleton[0]
    del sample
    ok = np.flatnonzero(np.isfinite(crest))
    rows_at = ok[:: max(1, ok.size // 8)]
    points = [[float(crest[r]) + 20.0, int(r)] for r in rows_at]
    (folder / "target.json").write_text(json.dumps({"points": points}))
    return folder / "target.json"


def run(folder: Path, target: Path, out: Path) -> tuple[float, float, dict]:
    argv = ["synth", "--heights", str(folder / "in"), "--target", str(target), "--out", str(out), "--json"]
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", PROBE.format(root=str(ROOT), argv=argv)], capture_output=True,
                       text=True)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"synth failed: {r.stderr[-2000:]}")
    lines = r.stdout.strip().splitlines()
    peak_kb = int(next(ln for ln in lines if ln.startswith("PEAK")).split()[1])
    record = json.loads(next(ln for ln in lines if ln.startswith("{")))
    return peak_kb / 1024.0, wall, record


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--size", default="288x352")
    p.add_argument("--frames", type=int, nargs="+", default=[100, 400])
    p.add_argument("--whole", action="store_true", help="also run the whole-sequence path (.npz out) for contrast")
    p.add_argument("--json", action="store_true")
    p.add_argument("--workdir", type=Path, default=None, help="where the input and output frames go")
    args = p.parse_args(argv)
    rows, cols = (int(v) for v in args.size.lower().split("x"))
    for n in args.frames:
        folder = Path(tempfile.mkdtemp(prefix="swell_stream_bench_", dir=args.workdir))
        try:
            target = make_input(folder, rows, cols, n)
            outs = [("stream", folder / "out")] + ([("whole", folder / "out.npz")] if args.whole else [])
            for kind, out in outs:
                peak, wall, record = run(folder, target, out)
                print(json.dumps({"path": kind, "grid": [rows, cols], "frames": n, "peak_rss_mb": round(peak, 1),
                                  "sequence_mb": round(n * rows * cols * 4 / 2**20, 1),
                                  "seconds_per_frame": round(wall / n, 4), "moved": record.get("moved"),
                                  "moved_frames": record.get("moved_frames")}), flush=True)
        finally:
            shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()

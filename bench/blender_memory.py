"""Blender's own memory once a grid is made, synthesized, played and previewed, as the shot gets longer.

    python bench/blender_memory.py [--frames 16 64 128] [--storage IMAGE_SEQUENCE SHAPE_KEYS] [--unmapped]

Each run is a fresh Blender (the ``bpy`` wheel of the running Python, the add-on installed from ``dist/`` as the
Blender tests do): Load Sample Swell (200×240), Synthesize (formula target, 6 deform frames), every frame
played once, the decay slider moved. Memory is the process's anonymous resident memory (``RssAnon``, Linux):
what Blender itself holds, not the file pages of the mapped caches, which the system can drop. ``--unmapped``
measures the add-on as it was before its caches were mapped: arrays read into memory, the synthesis's sequences
in memory, no ``malloc_trim``. Prints one JSON line per run: storage, frames, MB after the load, the synthesis's
peak (sampled every 2 ms), MB at the end, the sequence's own size, and the Synthesize's wall seconds.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

PROBE = """
import gc, json, sys, threading, time
sys.path[:0] = [{tests!r}]
import conftest  # installs and enables the add-on, as in the Blender tests
import bpy
bpy.ops.wm.read_homefile(use_empty=True)
pkg = "bl_ext.user_default.coastal_swell"
if {unmapped!r}:
    sys.modules[pkg + ".blender.cache"]._CAN_MAP = False
    sys.modules[pkg + ".operators.synthesize"].release_freed_memory = lambda: None
def own():
    return next(int(ln.split()[1]) for ln in open("/proc/self/status") if ln.startswith("RssAnon")) / 1024
gc.collect(); start = own()
bpy.ops.swell.load_sample(rows=200, cols=240, frames={frames}, seed=0, storage={storage!r})
gc.collect(); loaded = own() - start
ob = bpy.context.active_object
ob.swell.target_source, ob.swell.deform_frames = "FORMULA", 6
peak, done = [own()], threading.Event()
def sample():  # the synthesis's peak, every 2 ms
    while not done.is_set():
        peak[0] = max(peak[0], own())
        time.sleep(0.002)
watcher = threading.Thread(target=sample)
watcher.start()
t0 = time.perf_counter()
assert bpy.ops.swell.synthesize() == {{"FINISHED"}}
seconds = time.perf_counter() - t0
done.set(); watcher.join()
for f in range(1, {frames} + 1):
    bpy.context.scene.frame_set(f)
    bpy.context.evaluated_depsgraph_get()
ob.swell.decay_ratio = 0.5
gc.collect()
print("RESULT", json.dumps({{"storage": {storage!r}, "frames": {frames}, "unmapped": {unmapped!r},
                             "after_load_mb": round(loaded, 1), "synthesis_peak_mb": round(peak[0] - start, 1),
                             "at_end_mb": round(own() - start, 1), "synthesize_s": round(seconds, 2),
                             "sequence_mb": round({frames} * 200 * 240 * 4 / 2**20, 1)}}))
"""


def measure(storage: str, frames: int, unmapped: bool) -> dict:
    code = PROBE.format(tests=str(ROOT / "tests" / "blender"), storage=storage, frames=frames, unmapped=unmapped)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=900)
    line = next((ln for ln in r.stdout.splitlines() if ln.startswith("RESULT ")), None)
    if r.returncode != 0 or line is None:
        raise SystemExit((r.stderr or r.stdout)[-2000:])
    return json.loads(line.split(" ", 1)[1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, nargs="+", default=[16, 64, 128])
    ap.add_argument("--storage", nargs="+", default=["IMAGE_SEQUENCE", "SHAPE_KEYS"])
    ap.add_argument("--unmapped", action="store_true")
    args = ap.parse_args(argv)
    for storage in args.storage:
        for frames in args.frames:
            print(json.dumps(measure(storage, frames, args.unmapped)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

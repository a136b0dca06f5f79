"""Benchmarks: per-stage milliseconds per frame on the sample at the paper's resolution (288x352).

Prints one JSON object on the last line of stdout. Each stage is timed against a plain reference in the same
run, so the ratio is what to compare across machines:

- skeleton: ours (morphology at 1/4 resolution, edge refined at full) vs. the same scikit-image calls at full
  resolution;
- hole fill: ours (a whole onion peel against the candidate matrix with BLAS) vs. a per-pixel loop
  (``naive_fill`` in tests/reference_fill.py) on the same frames and holes;
- decay; every stage on one thread, then the whole synthesis (skeleton to decay) with the worker threads, wall
  clock, against the same on one thread (``SWELL_THREADS=0``);
- inside Blender (with --blender): grid load, shape-key write per frame, the decay slider's round trip,
  a 100-frame shot end to end with peak memory, and Set Up Shot (its time and the memory its foam and velocity
  add).

    python bench/run.py [--frames 48] [--naive-frames 2] [--blender] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

import numpy as np  # noqa: E402
from reference_fill import naive_fill  # noqa: E402

import swell_addon as core  # noqa: E402


def ms(seconds, frames):
    return round(1000.0 * seconds / max(frames, 1), 3)


class serial:
    """``with serial():`` every stage on the calling thread (``SWELL_THREADS=0``), as a plain implementation runs."""

    def __enter__(self):
        self._was = os.environ.get("SWELL_THREADS")
        os.environ["SWELL_THREADS"] = "0"

    def __exit__(self, *exc):
        if self._was is None:
            del os.environ["SWELL_THREADS"]
        else:
            os.environ["SWELL_THREADS"] = self._was


def bench_core(frames: int, naive_frames: int) -> dict:
    """Per-stage times on one thread (as the plain references run, and comparable with every earlier round),
    then the whole synthesis with the worker threads, wall clock (the stages overlap there)."""
    sample = core.make_sample(frames=frames, seed=0)
    h = sample.seq.heights
    with serial():
        t0 = time.perf_counter()
        sk = core.extract(h)
        t_ours = time.perf_counter() - t0
        t0 = time.perf_counter()
        core.extract(h[: max(frames // 4, 4)], params=core.SkeletonParams(downsample=1))
        t_ref = (time.perf_counter() - t0) / max(frames // 4, 4) * frames

    s0 = sk.primary_skeleton[0]
    column = float(np.nanmean(s0)) + 20  # a 15-25 cell shift into a bend, as in the hole-fill issue
    strokes = core.formula_strokes("ARC", h.shape[1:], column=column, amplitude=12, row_start=25, row_end=262)
    tgt = core.columns_from_strokes(strokes, h.shape[1:])
    params = core.SwellParams(deform_frames=min(16, frames - 1))
    params.decay = core.DecayParams(ratio=0.2, start=0, end=frames - 1)
    with serial():
        res = core.synthesize(sample.seq, params, target=tgt, skeleton_result=sk)
    sec = res.seconds
    # the same synthesis with the worker threads (frames ahead prepared, masks, composites and decays beside
    # the fill): the whole, wall clock
    t0 = time.perf_counter()
    sk_threads = core.extract(h)
    t_threads = time.perf_counter() - t0
    t_threads += core.synthesize(sample.seq, params, target=tgt, skeleton_result=sk_threads).seconds["total"]

    naive_s, fast_s = _fill_side_by_side(h, sk, tgt, params, naive_frames)
    return {
        "grid": list(h.shape[1:]),
        "frames": frames,
        "threads": core.worker_threads(),
        "ms_per_frame": {
            "whole_synthesis": ms(t_threads, frames),
            "whole_synthesis_one_thread": ms(t_ours + sec["total"], frames),
            "skeleton": ms(t_ours, frames),
            "skeleton_reference": ms(t_ref, frames),
            "deform": ms(sec["deform"], frames),
            "holefill": ms(sec["holefill"], frames),
            "deform_plus_holefill": ms(sec["deform"] + sec["holefill"], frames),
            "decay": ms(sec["decay"], frames),
            "holefill_same_frames_ours": ms(fast_s, naive_frames),
            "holefill_same_frames_naive": ms(naive_s, naive_frames),
        },
        "ratios": {
            "skeleton_reference_over_ours": round(t_ref / t_ours, 2),
            "holefill_naive_over_ours": round(naive_s / fast_s, 1),
            "one_thread_over_threads": round((t_ours + sec["total"]) / t_threads, 2),
        },
        "hole_cells_per_frame": int(np.asarray(res.holes).sum() / frames),
    }


def _fill_side_by_side(h, sk, tgt, params, n):
    """Fill the holes of ``n`` late frames with both implementations (spatial term only, same candidates)."""
    own = sk.skeletons[core.nearest_wave(sk.skeletons, tgt)]
    shapes = core.shape_sequence(own, tgt, params.deform_frames)
    margin = core.default_margin(params, h.shape[1:])
    fast = naive = 0.0
    for i in range(h.shape[0] - n, h.shape[0]):
        mine = sk.labels[i] == core.nearest_wave(sk.skeletons, tgt)
        region = core.wave_region(mine, margin=margin)
        mv = core.move_wave(h[i], region, core.row_offsets(own[i], shapes[i]))
        calm = ~core.wave_region((sk.labels[i] > 0) | region | mv.new_region, margin=2)
        t0 = time.perf_counter()
        core.fill(h[i], mv.hole, calm, params=params.fill, rng=np.random.default_rng(i), ignore=mv.ignore)
        fast += time.perf_counter() - t0
        t0 = time.perf_counter()
        naive_fill(h[i], mv.hole, calm, params=params.fill, rng=np.random.default_rng(i), ignore=mv.ignore)
        naive += time.perf_counter() - t0
    return naive, fast


def bench_blender(frames_long: int = 100) -> dict:
    import atexit
    import glob
    import shutil
    import tempfile

    temp_user = None
    if "BLENDER_USER_RESOURCES" not in os.environ:
        temp_user = os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="swell_bench_user_")
    import bpy

    if temp_user:  # registered after bpy's own exit handler, so it runs first
        atexit.register(shutil.rmtree, temp_user, ignore_errors=True)

    zips = sorted(glob.glob(str(ROOT / "dist" / "coastal_swell-*linux*.zip")))
    if not zips:
        raise SystemExit("error: no extension zip in dist/ (run make extension)")
    bpy.ops.extensions.package_install_files(filepath=zips[-1], repo="user_default", enable_on_install=True)
    grid = sys.modules["bl_ext.user_default.coastal_swell.blender.grid"]
    bpy.ops.wm.read_homefile(use_empty=True)
    base_rss = _rss()
    t0 = time.perf_counter()
    bpy.ops.swell.load_sample(rows=288, cols=352, frames=frames_long)
    t_load = time.perf_counter() - t0
    ob = bpy.context.active_object
    heights = core.make_sample(frames=frames_long).seq.heights
    t0 = time.perf_counter()
    grid.write_frame_keys(ob, heights, frame_start=1, cell_size=ob.swell.cell_size)
    t_keys = time.perf_counter() - t0
    seq_bytes = heights.nbytes
    del heights  # the benchmark's own copy is not the add-on's memory
    s = ob.swell
    s.target_source, s.formula, s.formula_column, s.formula_amplitude = "FORMULA", "ARC", 0.5, 0.07
    s.deform_frames, s.decay_ratio, s.decay_start, s.decay_end = 24, 0.3, 60, frames_long
    t0 = time.perf_counter()
    bpy.ops.swell.synthesize()
    t_shot = time.perf_counter() - t0
    bpy.context.scene.frame_set(80)
    t0 = time.perf_counter()
    for v in (0.2, 0.5, 0.8, 1.0, 0.4):
        s.decay_ratio = v
    t_slider = (time.perf_counter() - t0) / 5
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 - base_rss
    rss = _rss()
    t0 = time.perf_counter()
    assert bpy.ops.swell.setup_shot() == {"FINISHED"}  # the material, every frame's foam and velocity
    t_setup = time.perf_counter() - t0
    bpy.context.scene.frame_set(81)
    bpy.context.active_object.evaluated_get(bpy.context.evaluated_depsgraph_get())
    setup_added = _rss() - rss
    sea = [o for o in bpy.data.objects if o.get("swell_shot") == ob.name]
    with_sea = _frame_change_ms(bpy, range(30, 40))
    for o in sea:
        o.hide_viewport = True  # out of the depsgraph: a frame change evaluates the grid alone
    without_sea = _frame_change_ms(bpy, range(40, 50))
    for o in sea:
        o.hide_viewport = False
    t0 = time.perf_counter()
    assert bpy.ops.swell.synthesize() == {"FINISHED"}  # again, now keeping the shot's foam and velocity too
    t_shot_with_foam = time.perf_counter() - t0
    memory = _memory_pass(bpy, frames_long, seq_bytes)
    return {
        "blender": bpy.app.version_string,
        "frames": frames_long,
        "load_sample_s": round(t_load, 3),
        "shape_key_write_ms_per_frame": ms(t_keys, frames_long),
        "shot_end_to_end_s": round(t_shot, 2),
        "slider_round_trip_ms": round(1000 * t_slider, 2),
        "setup_shot_s": round(t_setup, 2),
        "shot_end_to_end_with_foam_s": round(t_shot_with_foam, 2),
        # one scene frame change after Set Up Shot (grid, its foam and velocity, the ocean ring and its seam)
        "frame_change_ms_with_sea": with_sea,
        "frame_change_ms_without_sea": without_sea,
        # resident memory Set Up Shot added (the foam and velocity holder, evaluated), over the sequence's bytes
        "setup_shot_rss_added_over_sequence_bytes": round(setup_added / seq_bytes, 2),
        # what the timed shot added to the process's peak resident memory, over the sequence's bytes
        "process_peak_rss_added_over_sequence_bytes": round(peak / seq_bytes, 2),
        "memory_over_sequence_bytes": memory,
    }


def _frame_change_ms(bpy, frames) -> float:
    """Milliseconds per scene frame change, the depsgraph evaluated (what playback and a render's sync pay)."""
    scene = bpy.context.scene
    frames = list(frames)
    t0 = time.perf_counter()
    for f in frames:
        scene.frame_set(f)
        bpy.context.evaluated_depsgraph_get()
    return ms(time.perf_counter() - t0, len(frames))


def _memory_pass(bpy, frames: int, seq_bytes: int) -> dict:
    """The same shot again on a fresh scene, splitting memory into the add-on's arrays and Blender's own data.

    The add-on's arrays are what tracemalloc sees (numpy reports to it); Blender's data (mesh, shape keys and
    the depsgraph's evaluated copy of them) is the rest of what malloc has handed out. Run after the timed
    shot because tracemalloc slows Python down.
    """
    import gc
    import tracemalloc

    bpy.ops.wm.read_homefile(use_empty=True)
    gc.collect()
    malloc0 = _malloc_in_use()
    tracemalloc.start()
    bpy.ops.swell.load_sample(rows=288, cols=352, frames=frames)
    _, load_peak = tracemalloc.get_traced_memory()
    s = bpy.context.active_object.swell
    s.target_source, s.formula, s.formula_column, s.formula_amplitude = "FORMULA", "ARC", 0.5, 0.07
    s.deform_frames, s.decay_ratio, s.decay_start, s.decay_end = 24, 0.3, 60, frames
    tracemalloc.reset_peak()
    bpy.ops.swell.synthesize()
    bpy.context.scene.frame_set(80)  # the depsgraph's evaluated copy of the keys
    gc.collect()
    kept, synth_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    out = {
        "addon_peak_load_sample": round(load_peak / seq_bytes, 2),
        "addon_peak_synthesize": round(synth_peak / seq_bytes, 2),
        "addon_kept_after": round(kept / seq_bytes, 2),
    }
    malloc1 = _malloc_in_use()
    if malloc0 is not None and malloc1 is not None:
        out["blender_data_after"] = round((malloc1 - malloc0 - kept) / seq_bytes, 2)
    return out


def _malloc_in_use():
    """Bytes malloc has handed out and not had back (glibc's mallinfo2), None where that is not available."""
    import ctypes
    import ctypes.util

    class MallInfo2(ctypes.Structure):
        _fields_ = [(n, ctypes.c_size_t) for n in
                    ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks", "fordblks",
                     "keepcost")]

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c"))
        libc.mallinfo2.restype = MallInfo2
    except (OSError, AttributeError, TypeError):
        return None
    info = libc.mallinfo2()
    return info.uordblks + info.hblkhd


def _rss() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def machine() -> dict:
    return {"python": platform.python_version(), "cpu": platform.processor() or platform.machine(),
            "cores": os.cpu_count(), "numpy": np.__version__}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=48)
    ap.add_argument("--naive-frames", type=int, default=2)
    ap.add_argument("--blender", action="store_true", help="also time the Blender side (needs the bpy wheel)")
    ap.add_argument("--json", action="store_true", help="only the JSON line")
    args = ap.parse_args(argv)
    out = {"machine": machine(), "core": bench_core(args.frames, args.naive_frames)}
    if args.blender:
        out["blender"] = bench_blender()
    if not args.json:
        print(json.dumps(out, indent=2))
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())

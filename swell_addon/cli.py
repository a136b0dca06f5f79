"""Command line: ``sample``, ``skeleton``, ``synth`` (the contract is in the README's "Command line").

Bad input exits with status 2 and one line on stderr naming the file or argument and the problem.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from .decay import SCHEDULES, DecayParams
from .deform import MODES
from .errors import SwellInputError
from .holefill import FillParams
from .params import default, help_text
from .pipeline import SwellParams, faint_warning
from .reconstruct import ReconstructParams


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def _size(text):
    try:
        rows, cols = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must look like 288x352, got {text!r}") from None
    return rows, cols


def _light(text):
    if text.strip().lower() == "auto":
        return None
    try:
        az, el = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"light must look like 270,35 (azimuth,elevation) or auto, got {text!r}") \
            from None
    return az, el  # its range is the core's to check (ReconstructParams.validate)


def _help(cls, name: str) -> str:
    """The N-panel's tooltip for the same setting, with its default (argparse needs its % doubled)."""
    return f"{help_text(cls, name)} (default {default(cls, name)})".replace("%", "%%")


def build_parser():
    p = _Parser(prog="python -m swell_addon", description="Coastal Swell: skeleton-driven swell synthesis.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    s = sub.add_parser("sample", help="write the built-in sample swell")
    s.add_argument("--out", required=True, type=Path)
    s.add_argument("--size", type=_size, default=(288, 352), help="rows x columns (default 288x352)")
    s.add_argument("--frames", type=int, default=64)
    s.add_argument("--seed", type=int, default=0)

    k = sub.add_parser("skeleton", help="wave masks and crest skeletons")
    k.add_argument("--heights", required=True, type=Path)
    k.add_argument("--frames", type=Path, help="folder of gray video frames (foam bright)")
    k.add_argument("--out", required=True, type=Path)
    k.add_argument("--json", action="store_true", help="print timings as JSON on the last line")

    r = sub.add_parser("reconstruct", help="height fields from a top-down video of the sea (shape from shading)")
    r.add_argument("--video", required=True, type=Path,
                   help="folder of gray or colour frames (PNG/JPEG/TIFF: sRGB; EXR: linear), seen from straight above")
    r.add_argument("--cell-size", required=True, type=float, help="metres per pixel of the frames")
    r.add_argument("--fps", required=True, type=float, help="frames per second of the video")
    r.add_argument("--light", type=_light, default=None,
                   help="AZ,EL in degrees: sun azimuth in the image from +column towards image up, elevation; "
                        "or auto (default): the azimuth from the video, the elevation taken as 45")
    r.add_argument("--wave-height", type=float, help=_help(ReconstructParams, "wave_height"))
    r.add_argument("--out", required=True, type=Path, help="an .npz: heights, foam, cell_size, fps")
    r.add_argument("--json", action="store_true")

    y = sub.add_parser("synth", help="the whole pipeline")
    y.add_argument("--heights", required=True, type=Path)
    y.add_argument("--frames", type=Path)
    y.add_argument("--target", type=Path, help='JSON {"points": [[col, row], ...]} in grid cells')
    # every default is the core's (SwellParams, FillParams, DecayParams), as in Blender's N-panel
    y.add_argument("--deform-frames", type=int, default=SwellParams.deform_frames,
                   help=_help(SwellParams, "deform_frames"))
    y.add_argument("--mode", choices=MODES, default=SwellParams.mode, help=_help(SwellParams, "mode"))
    y.add_argument("--decay-ratio", type=float, help=_help(DecayParams, "ratio"))
    y.add_argument("--decay-start", type=int, help="first frame of the decay (default 0)")
    y.add_argument("--decay-end", type=int, help="frame where the decay is complete (default: the last)")
    y.add_argument("--decay-schedule", choices=tuple(k.lower() for k in SCHEDULES),
                   default=DecayParams.schedule.lower(), help=_help(DecayParams, "schedule"))
    y.add_argument("--alpha", type=float, default=FillParams.alpha, help=_help(FillParams, "alpha"))
    y.add_argument("--window", type=int, default=FillParams.window, help=_help(FillParams, "window"))
    y.add_argument("--seed", type=int, default=SwellParams.seed, help=_help(SwellParams, "seed"))
    y.add_argument("--out", required=True, type=Path,
                   help="an .npz (heights, masks, skeletons), or a folder of EXR frames frame_0001.exr... (channel Y)")
    y.add_argument("--json", action="store_true")
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        commands = {"sample": cmd_sample, "skeleton": cmd_skeleton, "synth": cmd_synth, "reconstruct": cmd_reconstruct}
        return commands[args.command](args)
    except SwellInputError as e:
        sys.stderr.write(f"error: {e}\n")
        return 2
    except MemoryError:
        sys.stderr.write("error: out of memory; use fewer frames or a smaller grid\n")
        return 2


def cmd_sample(args) -> int:
    from PIL import Image

    from .heightfield import ensure_writable_dir, save_npz
    from .samples import make_sample

    rows, cols = args.size
    sample = make_sample(rows=rows, cols=cols, frames=args.frames, seed=args.seed)
    out = args.out
    ensure_writable_dir(out / "frames")
    save_npz(out / "heights.npz", sample.seq)
    np.savez_compressed(out / "truth.npz", crest=sample.crest)
    for i, frame in enumerate(sample.video):
        Image.fromarray(frame).save(out / "frames" / f"frame_{i + 1:04d}.png")
    print(f"wrote {out / 'heights.npz'} ({sample.seq.frames} frames, {rows}x{cols}), frames/, truth.npz")
    return 0


def _load(args):
    from .heightfield import load_heights
    from .video import load_video

    t0 = time.perf_counter()
    seq = load_heights(args.heights)
    frames = load_video(args.frames, seq.heights.shape) if args.frames else None
    return seq, frames, time.perf_counter() - t0


FRAME_NAME = re.compile(r"frame_\d{4,}\.exr")


def _check_out(path: Path, *, folder_ok: bool = False):
    """An ``.npz`` to write, or (``folder_ok``) a folder of EXR frames: new, empty, or holding only frames."""
    from .heightfield import ensure_writable_dir

    if path.suffix.lower() != ".npz":
        if not folder_ok:
            raise SwellInputError(f"{path}: output must be an .npz file")
        if path.exists() and not path.is_dir():
            raise SwellInputError(f"{path}: output is a file, not a folder of EXR frames (or name an .npz)")
        others = sorted(p.name for p in path.iterdir() if not FRAME_NAME.fullmatch(p.name)) if path.exists() else []
        if others:  # never overwrite or delete what this command did not write
            raise SwellInputError(f"{path}: output folder holds other files ({', '.join(others[:3])}); "
                                  "name an empty folder or an .npz")
        ensure_writable_dir(path)
        return
    ensure_writable_dir(path.parent if str(path.parent) else Path("."))
    if path.exists() and path.is_dir():
        raise SwellInputError(f"{path}: output is a folder")


def _save(path: Path, **arrays):
    try:
        np.savez_compressed(path, **arrays)
    except OSError as e:
        raise SwellInputError(f"{path}: cannot write output ({e.strerror or e})") from None


def cmd_skeleton(args) -> int:
    from .skeleton import extract

    _check_out(args.out)
    seq, frames, t_load = _load(args)
    t0 = time.perf_counter()
    res = extract(seq.heights, video=frames, land=seq.land)
    t_sk = time.perf_counter() - t0
    _save(args.out, masks=res.masks, labels=res.labels.astype(np.int32),  # int32 in the file, always
          skeletons=res.primary_skeleton)
    _print_json(args, seq.heights.shape, {"load": t_load, "skeleton": t_sk, "deform": 0.0, "holefill": 0.0,
                                          "decay": 0.0, "total": t_load + t_sk})
    return 0


def params_from_args(args, frames_total: int):
    ratio = DecayParams.ratio if args.decay_ratio is None else args.decay_ratio
    start = args.decay_start if args.decay_start is not None else 0
    end = args.decay_end if args.decay_end is not None else frames_total - 1
    return SwellParams(
        deform_frames=args.deform_frames, mode=args.mode, seed=args.seed,
        fill=FillParams(window=args.window, alpha=args.alpha),
        decay=DecayParams(ratio=ratio, start=start, end=end, schedule=args.decay_schedule.upper()),
    ).validate()


def cmd_synth(args) -> int:
    from .pipeline import synthesize
    from .target import columns_from_strokes, load_target_json

    _check_out(args.out, folder_ok=True)
    if args.decay_ratio is not None and not 0.0 <= args.decay_ratio <= 1.0:
        raise SwellInputError(f"--decay-ratio must be in [0, 1], got {args.decay_ratio}")
    strokes = load_target_json(args.target) if args.target else None
    if args.out.suffix.lower() != ".npz":
        return cmd_synth_to_folder(args, strokes)
    seq, frames, t_load = _load(args)
    params = params_from_args(args, seq.frames)
    target = None
    if strokes is not None:
        try:
            target = columns_from_strokes(strokes, seq.grid_shape)
        except SwellInputError as e:
            raise SwellInputError(f"{args.target}: {e}") from None
    res = synthesize(seq, params, frames=frames, target=target)
    land = {} if seq.land is None else {"land": seq.land}  # the output can be the next run's input
    _save(args.out, heights=res.heights, masks=res.masks, skeletons=res.skeletons,
          cell_size=np.float32(seq.cell_size), fps=np.float32(seq.fps), **land)
    return _report_synth(args, seq.heights.shape, res, t_load)


def _report_synth(args, shape, res, t_load) -> int:
    sec = dict(res.seconds)
    sec["load"] = t_load
    sec["total"] = sec["total"] + t_load
    faint = [int(i) for i in res.faint]
    _print_json(args, shape, sec, moved=int(res.moved), moved_frames=int(res.moved_frames), faint_frames=faint)
    if res.moved and not args.json:
        print(f"bent wave {res.moved} in {res.moved_frames} of {shape[0]} frames")
    warning = faint_warning(res.moved, faint)
    if warning:  # on stderr, so the --json line stays the only line on stdout
        print(f"warning: {warning}", file=sys.stderr)
    return 0


def _stream_source(args):
    """The heights and video of ``synth`` read one frame at a time where the input allows: a folder of EXR
    frames or an ``.npy`` (memory-mapped) is streamed; an ``.npz`` or PNG frames are read whole first."""
    from .frames import exr_folder, npy_frames
    from .heightfield import EXR_SUFFIXES, PNG_SUFFIXES, frame_files, load_heights
    from .video import video_frames

    t0 = time.perf_counter()
    p, land = args.heights, None
    if p.is_dir() and frame_files(p, EXR_SUFFIXES):
        source = exr_folder(p)
        if frame_files(p, PNG_SUFFIXES):
            raise SwellInputError(f"{p}: holds both .exr and .png frames; keep one kind per folder")
    elif p.is_file() and p.suffix.lower() == ".npy":
        source = npy_frames(p)
    else:
        seq = load_heights(p)
        source, land = seq.heights, seq.land
    video = video_frames(args.frames, source.shape) if args.frames else None
    return source, video, land, time.perf_counter() - t0


def cmd_synth_to_folder(args, strokes) -> int:
    """``synth --out FOLDER``: the streaming core, each result frame written as it is made.

    The frames go to a hidden folder beside ``FOLDER`` and are moved into it once the run has succeeded: a run
    refused at its end (its crest carried onto the curve in no frame) or stopped by an error wrote frames over
    an earlier run's before, and the folder then held neither run's shot.
    """
    from .heightfield import write_exr
    from .pipeline import synthesize_stream
    from .target import columns_from_strokes

    source, video, land, t_load = _stream_source(args)
    params = params_from_args(args, len(source))
    target = None
    if strokes is not None:
        try:
            target = columns_from_strokes(strokes, source.shape[1:])
        except SwellInputError as e:
            raise SwellInputError(f"{args.target}: {e}") from None
    staging = _staging_folder(args.out)

    def write(i, frame):
        name = f"frame_{i + 1:04d}.exr"
        try:
            write_exr(staging / name, frame)
        except OSError as e:
            raise SwellInputError(f"{args.out / name}: cannot write output ({e.strerror or e})") from None

    try:
        res = synthesize_stream(source, write, params, frames=video, target=target, land=land)
        _publish_frames(staging, args.out, len(source))
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return _report_synth(args, source.shape, res, t_load)


def _staging_folder(out: Path) -> Path:
    """A new hidden folder beside ``out`` (on the same disk, so its files move into ``out`` without a copy)."""
    try:
        return Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".partial", dir=out.parent))
    except OSError as e:
        raise SwellInputError(f"{out.parent}: cannot write output ({e.strerror or e})") from None


def _publish_frames(staging: Path, out: Path, frames: int) -> None:
    """Move a finished run's frames from ``staging`` into ``out``, and remove a longer earlier run's extra frames
    (the folder holds this run's shot)."""
    try:
        for path in sorted(staging.iterdir()):
            os.replace(path, out / path.name)
        for old in out.iterdir():
            if FRAME_NAME.fullmatch(old.name) and int(old.name[6:-4]) > frames:
                old.unlink()
    except OSError as e:
        raise SwellInputError(f"{out}: cannot write output ({e.strerror or e})") from None


def cmd_reconstruct(args) -> int:
    from .reconstruct import read_video, reconstruct

    _check_out(args.out)
    for name, value in (("--cell-size", args.cell_size), ("--fps", args.fps)):
        if not (np.isfinite(value) and value > 0):
            raise SwellInputError(f"{name} must be > 0, got {value:g}")
    params = ReconstructParams(light=args.light, wave_height=args.wave_height).validate()
    t0 = time.perf_counter()
    video = read_video(args.video)
    t_load = time.perf_counter() - t0
    rec = reconstruct(video, cell_size=args.cell_size, params=params)
    _save(args.out, heights=rec.heights, foam=rec.foam, cell_size=np.float32(args.cell_size),
          fps=np.float32(args.fps), light=np.array(rec.light, np.float32))
    seconds = {"load": t_load, "reconstruct": rec.seconds["reconstruct"]}
    seconds["total"] = time.perf_counter() - t0
    az, el = rec.light
    if args.json:
        print(json.dumps({"frames": int(video.shape[0]), "shape": [int(v) for v in video.shape],
                          "seconds": {k: round(v, 6) for k, v in seconds.items()},
                          "light": [round(az, 2), round(el, 2)],
                          "light_estimated": rec.light_estimated, "sign_cue": rec.sign_cue, "scale": rec.scale}))
        return 0
    print(f"wrote {args.out} ({video.shape[0]} frames, {video.shape[1]}x{video.shape[2]})")
    for line in rec.notes():
        print(line)
    return 0


def _print_json(args, shape, seconds, **extra):
    if not args.json:
        print(f"wrote {args.out}")
        return
    keys = ("load", "skeleton", "deform", "holefill", "decay", "total")
    print(json.dumps({"frames": int(shape[0]), "shape": [int(v) for v in shape],
                      "seconds": {k: round(float(seconds.get(k, 0.0)), 6) for k in keys}, **extra}))

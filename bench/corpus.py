"""The real-seas figures for every corpus case, as JSON, and one picture per case for docs/.

    python bench/corpus.py [--pictures docs] [--json] [--table] [--displaced] [--turned DEG] [--waves K]

Needs the Ocean seas in build/corpus/ (tools/ocean_corpus.py, or the Blender tests make them). ``--displaced``
runs the same bakes as the surface the modifier shows, moved sideways by their choppiness, instead (made into
build/corpus/ when missing; with a Python that has the ``bpy`` wheel). Per case and
mask source (heights; the top-down renders as video): regions per frame and mask cover (min, max), the
longest track, the crest rows followed steadily (corpus_checks.steady_crest_rows), the wave moved and in how
many frames, the crest's distance to the curve (median cells from
each curve row to the nearest height maximum of the output row, frames N..T; share within 3 cells; the same
share over only the rows where the moved crest still is, and in how many frames after N it still is), the
roughness over the changed cells (worst frame's mean |Laplacian| ratio and 99.9th-percentile spike ratio),
and a full decay of the moved wave (roughness, prominence left over a ring 16–20 cells out and across the
crest itself, detail kept, and how much of a known texture laid on the sea comes through it: std ratio and
correlation), the frames the moved crest still lies on a crest of the input (``crest_while_alive``: median,
share within 3, frames), and the worst pop after the bend (``frame_step_after_bend``: the output's
99.9th-percentile change from one frame to the next over the input's), and how much of the sea's relief the
filled hole has (``fill_relief``: its high-pass std over the sea's, lowest and median frame). Every wave of
every frame decayed (``decay_every_*``: to 0; ``decay_half_*``: to 0.5; ``decay_over_shot_*``: to 0 over the
whole shot; ``decay_input_*``: to 0 on the input's own masks, as without a bend): the worst frame's mean and
99.9th-percentile |Laplacian| over the changed cells (the grid's outermost cells left out) and the worst
frame-to-frame change, over the undecayed sea's; every wave flattened, also how much the sea bends along the
crests, blurred, over the input (``decay_every_banding``, worst frame: bands across the flattened sea). How
often a region reaches over a trough to the next crest, on the heights (``two_crest_rows``, the worst frame's
and the whole shot's share of region rows; corpus_checks.rows_on_two_crests).

``--waves K`` bends, in heights mode, each of up to ``K`` of every case's long-lived crests in turn (the ones
an artist could pick, corpus_checks.long_lived_waves) rather than the best one alone, and gives per case the
crest when the bend completes (share of the curve's rows within 3 cells), the share over the rows where the
moved crest still is, the worst mean and spike roughness and the worst pop after the bend, per wave, with
their mean and worst. ``--table`` prints the figures the issue's bounds are on as a Markdown table (the one in
bench/RESULTS.md) before the JSON line. The default run adds the held-out confused sea (heights and render) and
the held-out sea whose short crests run into each other (heights), and the sea whose sharpest crests are white
with foam (heights and render; its picture shows the render too).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

import numpy as np  # noqa: E402
from corpus_checks import (  # noqa: E402
    COASTAL,
    OCEAN_CASES,
    OCEAN_DISPLACED,
    OCEAN_HELD_OUT,
    OCEAN_MERGING,
    OCEAN_WHITECAPS,
    ensure_corpus,
    every_wave,
    load_video,
    rotated,
    run_case,
)


def shade(h: np.ndarray) -> np.ndarray:
    """A hill-shaded height map, (H, W, 3) uint8: light from the upper left, blue-green by height."""
    gy, gx = np.gradient(h.astype(np.float64))
    scale = 3.0 / max(float(np.std(np.hypot(gx, gy))), 1e-9) * 0.15
    nx, ny, nz = -gx * scale, -gy * scale, np.ones_like(h)
    norm = np.sqrt(nx * nx + ny * ny + nz * nz)
    light = np.array([-0.5, 0.5, 0.7]) / np.linalg.norm([-0.5, 0.5, 0.7])
    lit = np.clip((nx * light[0] + ny * light[1] + nz * light[2]) / norm, 0, 1)
    u = (h - h.min()) / max(float(np.ptp(h)), 1e-9)
    base = np.stack([0.15 + 0.5 * u, 0.35 + 0.45 * u, 0.45 + 0.4 * u], axis=-1)
    return (255 * np.clip(base * (0.35 + 0.65 * lit[..., None]), 0, 1)).astype(np.uint8)


def picture(name, heights, kept: dict, out_dir: Path, *, video=None):
    """Input and output at the end of the deformation, side by side, the curve in red; with ``video``, that
    frame of the video before them."""
    from PIL import Image

    res, target, t = kept["result"], kept["target"], kept["deform_frames"]
    tiles = []
    shown = [] if video is None else [np.repeat((255 * np.clip(video[t], 0, 1)).astype(np.uint8)[..., None], 3, 2)]
    for img in (*shown, heights[t], res.heights[t]):
        rgb = shade(img) if img.ndim == 2 else img.copy()
        rows = np.flatnonzero(~np.isnan(target))
        rgb[rows, np.clip(np.rint(target[rows]).astype(int), 0, img.shape[1] - 1)] = (255, 60, 40)
        tiles.append(np.pad(rgb, ((3, 3), (3, 3), (0, 0)), constant_values=255))
    pic = Image.fromarray(np.concatenate(tiles, axis=1))
    scale = max(1, 512 // pic.width + 1)
    pic = pic.resize((pic.width * scale, pic.height * scale), Image.NEAREST)
    pic.save(out_dir / f"corpus_{name}.png", optimize=True)


def foam_picture(cases, out_dir: Path, frames=(10, 20, -1)):
    """Foam (red, from swell_addon.foam_and_velocity) over the shaded heights of each sea, three frames a row."""
    from PIL import Image

    from swell_addon import foam_and_velocity

    rows = []
    for h in cases:
        foam = [f for f, _ in foam_and_velocity(h, fps=24.0)]
        tiles = []
        for t in frames:
            f = foam[t][..., None]
            rgb = (shade(h[t]) * (1 - f) + np.array([255, 30, 20]) * f).astype(np.uint8)
            tiles.append(np.pad(rgb, ((3, 3), (3, 3), (0, 0)), constant_values=255))
        rows.append(np.concatenate(tiles, axis=1))
    width = max(r.shape[1] for r in rows)
    pic = np.concatenate([np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0)), constant_values=255) for r in rows])
    Image.fromarray(pic).save(out_dir / "foam_corpus.png", optimize=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--pictures", type=Path)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--displaced", action="store_true")
    ap.add_argument("--turned", type=float, metavar="DEG",
                    help="only the Ocean bakes' heights, each frame turned DEG degrees (the bake's own wrap)")
    ap.add_argument("--waves", type=int, metavar="K",
                    help="heights only: bend each of up to K long-lived crests of every case in turn")
    ap.add_argument("--table", action="store_true",
                    help="also print the figures the issue's bounds are on as a Markdown table (bench/RESULTS.md)")
    args = ap.parse_args(argv)
    if args.table and args.waves:
        ap.error("--table tabulates the best-followed crest of each case; --waves gives per-crest figures instead")
    z = np.load(COASTAL)
    cases = [] if args.displaced or args.turned is not None else [("coastal_anuga", z["heights"], z["land"], None)]
    oceans = OCEAN_DISPLACED if args.displaced else OCEAN_CASES
    if args.displaced:
        ensure_corpus(ROOT / "build" / "corpus", oceans)
    for case in oceans:
        folder = ROOT / "build" / "corpus" / case
        h = np.load(folder / "heights.npz")["heights"]
        if args.turned is not None:
            cases.append((f"{case}_turned{args.turned:g}", rotated(h, args.turned), None, None))
            continue
        cases.append((case, h, None, None))
        cases.append((case + "_video", h, None, load_video(folder / "frames")))
    if not args.displaced and args.turned is None:  # the held-out confused sea, its heights (its render's too)
        held = ensure_corpus(ROOT / "build" / "corpus", (*OCEAN_HELD_OUT, OCEAN_MERGING, OCEAN_WHITECAPS))
        for case in OCEAN_HELD_OUT:
            h = np.load(held / case / "heights.npz")["heights"]
            cases += [(case, h, None, None), (case + "_video", h, None, load_video(held / case / "frames"))]
        # and the held-out sea whose short crests run into each other (test_a_crest_that_runs_into_another_...)
        cases.append((OCEAN_MERGING, np.load(held / OCEAN_MERGING / "heights.npz")["heights"], None, None))
        # and the sea whose sharpest crests are white with foam, its render as video (and its heights)
        h = np.load(held / OCEAN_WHITECAPS / "heights.npz")["heights"]
        cases += [(OCEAN_WHITECAPS, h, None, None),
                  (OCEAN_WHITECAPS + "_video", h, None, load_video(held / OCEAN_WHITECAPS / "frames"))]
    out = {}
    if args.waves:
        for name, h, land, video in cases:
            if video is None:
                out[name] = round_all(every_wave(h, land, args.waves))
                if not args.json:
                    print(name, out[name], flush=True)
        print(json.dumps(out))
        return 0
    for name, h, land, video in cases:
        t0 = time.perf_counter()
        kept = {}
        f = run_case(h, land=land, video=video, keep=kept)
        f["seconds"] = round(time.perf_counter() - t0, 2)
        out[name] = {k: (round(v, 3) if isinstance(v, float) else v) for k, v in f.items()}
        if args.pictures and kept and (video is None or name == OCEAN_WHITECAPS + "_video"):
            picture(name, h, kept, args.pictures, video=video)
        if not args.json:
            print(name, out[name], flush=True)
    if args.pictures and not args.displaced and args.turned is None:
        sea = dict((name, h) for name, h, _, _ in cases)
        foam_picture([sea["coastal_anuga"], sea["tma_256_chop05"]], args.pictures)
    if args.table:
        print("\n".join(table(out)))
    print(json.dumps(out))
    return 0


# the columns of --table: a heading and how its cell is made from a case's figures
def _cell(f, *keys):
    """The figures ``keys`` (``"name"`` or ``("name", index)``) of one case, 2 places, joined by " / "."""
    parts = []
    for key in keys:
        name, i = key if isinstance(key, tuple) else (key, None)
        v = f.get(name)
        v = v[i] if v is not None and i is not None else v
        parts.append("—" if v is None else f"{v:.2f}" if isinstance(v, float) else str(v))
    return " / ".join(parts)


TABLE = (
    ("regions a frame (most) / cover (most)", lambda f: _cell(f, ("regions_per_frame", 1), ("cover", 1))),
    ("region rows over two crests, %: worst frame / shot", lambda f: "—" if "two_crest_rows" not in f else
        " / ".join(f"{100 * v:.1f}" for v in f["two_crest_rows"])),
    ("moved: the curve's wave / frames", lambda f: "—" if "moved" not in f else
        f"{'yes' if f['moved'] == f['wave'] else 'no'} / {f['moved_frames']}"),
    ("crest when the bend completes: median cells / within 3", lambda f: _cell(f, ("crest_at_end_of_bend", 0),
                                                                              ("crest_at_end_of_bend", 1))),
    ("within 3 on its own rows", lambda f: _cell(f, "crest_within_3_own_rows")),
    ("bend: mean / spike", lambda f: _cell(f, "lap_mean_max", "lap_spike_max")),
    ("pop after the bend", lambda f: _cell(f, "frame_step_after_bend")),
    ("moved crest flattened: mean / spike / left standing / texture kept",
     lambda f: _cell(f, "decay_lap_mean", "decay_lap_spike", "decay_crest_prominence", "decay_texture_kept")),
    ("every wave flattened: mean / spike / banding / pop",
     lambda f: _cell(f, "decay_every_lap_mean", "decay_every_lap_spike", "decay_every_banding", "decay_every_step")),
    ("at 0.5: mean / spike", lambda f: _cell(f, "decay_half_lap_mean", "decay_half_lap_spike")),
    ("over the shot: mean / spike", lambda f: _cell(f, "decay_over_shot_lap_mean", "decay_over_shot_lap_spike")),
    ("no bend: mean / spike", lambda f: _cell(f, "decay_input_lap_mean", "decay_input_lap_spike")),
    ("fill relief: lowest / median", lambda f: _cell(f, ("fill_relief", 0), ("fill_relief", 1))),
)


def table(out: dict) -> list[str]:
    """``out``'s cases as the rows of a Markdown table of :data:`TABLE`'s columns."""
    lines = ["| case | " + " | ".join(head for head, _ in TABLE) + " |", "|---" * (len(TABLE) + 1) + "|"]
    for name, f in out.items():
        lines.append(f"| {name} | " + " | ".join(make(f) for _, make in TABLE) + " |")
    return lines


def round_all(v):
    """``v`` with every float rounded to 3 places, through dicts and lists (for the JSON line)."""
    if isinstance(v, float):
        return round(v, 3)
    if isinstance(v, dict):
        return {k: round_all(x) for k, x in v.items()}
    if isinstance(v, list):
        return [round_all(x) for x in v]
    return v


if __name__ == "__main__":
    sys.exit(main())

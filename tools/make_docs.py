"""Regenerate the README pictures in docs/ from the sample (small PNGs)."""

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from swell_addon import (  # noqa: E402
    SwellParams,
    columns_from_strokes,
    decayed_frame,
    extract,
    formula_strokes,
    make_sample,
    ratio_at,
    synthesize,
)

DOCS = ROOT / "docs"


def gray(h, lo, hi):
    return (np.clip((h - lo) / (hi - lo), 0, 1) * 255).astype(np.uint8)


def rgb(a):
    return np.stack([a] * 3, axis=-1)


def draw_line(img, line, colour):
    for j, c in enumerate(line):
        if not np.isnan(c) and 0 <= round(c) < img.shape[1]:
            img[j, int(round(c))] = colour


def label(im: Image.Image, text):
    ImageDraw.Draw(im).text((6, 4), text, fill=(255, 255, 0))
    return im


def main():
    DOCS.mkdir(exist_ok=True)
    s = make_sample(frames=48)
    h = s.seq.heights
    lo, hi = float(h.min()), float(h.max())
    sk = extract(h)
    t = 20
    a = rgb((s.video[t] * 0.7).astype(np.uint8))
    wave = sk.labels[t] > 0
    a[wave] = (a[wave] * 0.5 + np.array([200, 40, 40]) * 0.5).astype(np.uint8)
    draw_line(a, sk.primary_skeleton[t], (60, 255, 60))
    Image.fromarray(a).save(DOCS / "skeleton.png", optimize=True)

    s0 = sk.primary_skeleton[0]
    strokes = formula_strokes("ARC", h.shape[1:], column=float(np.nanmean(s0)) + 20, amplitude=12,
                                     row_start=25, row_end=262)
    tgt = columns_from_strokes(strokes, h.shape[1:])
    params = SwellParams(deform_frames=16)
    res = synthesize(s.seq, params, target=tgt, skeleton_result=sk)
    t = 30
    before = rgb(gray(h[t], lo, hi))
    draw_line(before, tgt, (255, 200, 0))
    after = rgb(gray(res.heights[t], lo, hi))
    draw_line(after, tgt, (255, 200, 0))
    Image.fromarray(np.hstack([before, after])).save(DOCS / "target.png", optimize=True)

    hole = rgb(gray(res.heights[t], lo, hi))
    hole[res.holes[t]] = (30, 30, 120)
    filled = rgb(gray(res.heights[t], lo, hi))
    Image.fromarray(np.hstack([hole, filled])).save(DOCS / "holefill.png", optimize=True)

    dp = replace(res.decay, ratio=0.0, start=16, end=47, schedule="SMOOTH")  # (with the skirt the run measured)
    frames = []
    for f in (16, 32, 47):
        r = ratio_at(f, dp)
        out = decayed_frame(f, res.deformed, res.out_labels, res.out_skeletons, dp)
        frames.append(np.asarray(label(Image.fromarray(rgb(gray(out, lo, hi))), f"frame {f}, ratio {r:.2f}")))
    Image.fromarray(np.hstack(frames)).save(DOCS / "decay.png", optimize=True)
    for p in sorted(DOCS.glob("*.png")):
        print(p.relative_to(ROOT), f"{p.stat().st_size / 1024:.0f} KiB")


if __name__ == "__main__":
    main()

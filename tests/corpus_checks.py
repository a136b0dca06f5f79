"""What the corpus tests and bench/corpus.py measure on seas this project did not make.

Every figure is taken from the output heights, not from the add-on's own masks: the crest's distance to the
curve is the distance from each curve row to the nearest height maximum of that output row.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy import ndimage as ndi

ROOT = Path(__file__).resolve().parents[1]
COASTAL = ROOT / "tests" / "corpus" / "coastal_anuga.npz"
# (the last, a Pierson-Moskowitz bake, was held out while the code was tuned on the others)
OCEAN_CASES = ("phillips_144_chop05", "jonswap_256_chop15", "tma_144_chop15", "tma_256_chop05", "pm_196_chop10")
# the same bakes as the surface the modifier shows, moved sideways by their choppiness (tools/ocean_corpus.py):
# the reconstruction and the synthesis are tested on them too (test_real_seas_ocean.py, its bounds)
OCEAN_DISPLACED = tuple(case + "_displaced" for case in OCEAN_CASES)
# held out until the twenty-third session (then mended on it), tested in heights mode alone: the Ocean modifier's
# default wave alignment (0, waves from every direction: crests that cross in X's), its render mostly foam
OCEAN_HELD_OUT = ("phillips_144_confused",)
# a held-out sea whose short crests run into each other side by side for a few frames
OCEAN_MERGING = "tma_256_align03"
# a choppy sea rendered with the modifier's foam white on its sharpest crests, the paper's kind of video
OCEAN_WHITECAPS = "jonswap_196_whitecaps"


def load_video(folder: Path) -> np.ndarray:
    from PIL import Image

    files = sorted(folder.glob("frame_*.png"))
    return np.stack([np.asarray(Image.open(f).convert("L")) for f in files]).astype(np.float32) / 255.0


def whitecap_cells(folder: Path) -> np.ndarray:
    """``(T, H, W)`` bool: where a whitecaps case's render shows its foam white (more than half way from the
    water's gray to white; tools/ocean_corpus.py, ``WHITECAPS``)."""
    import json

    lo, hi = json.loads(str(np.load(folder / "heights.npz")["settings"]))["whitecaps"]
    return (np.load(folder / "foam.npy") - lo) / (hi - lo) > 0.5


def target_for(skeletons: dict, wave: int, *, shift: float = 4.0, amplitude: float = 3.0):
    """A drawn curve near ``wave``'s first crest: its lean shifted ``shift`` cells ahead, with a gentle bend."""
    from swell_addon.deform import first_valid
    from swell_addon.skeleton import smooth_along_rows

    s0 = first_valid(skeletons[wave])
    rows = np.arange(s0.size)
    ok = ~np.isnan(s0)
    # an artist follows the crest's lean, not its wiggles
    lean = smooth_along_rows(s0, sigma=20.0)
    bend = amplitude * np.sin(np.pi * (rows - rows[ok][0]) / max(ok.sum(), 1))
    return np.where(ok, lean + shift + bend, np.nan)


def longest_lived(res, frames_needed: int) -> int:
    """The wave an artist would pick: in view from frame 0 through ``frames_needed``, then the one followed for
    the most frames, then the largest at frame 0 (0 if none is in view that long).

    A wave whose crest runs along the grid's side (within a twentieth of the width) in any frame it is seen is
    taken only when no other qualifies: holding it on a curve would ask for water from beyond the grid.
    """
    ranked = _ranked(res, frames_needed)
    return max(ranked, key=lambda r: r[0])[1] if ranked else 0  # (the first of equals, as the waves come)


def _ranked(res, frames_needed: int, *, min_rows: int = 0) -> list:
    """``[((inside, frames followed, size in frame 0), id)]`` of the waves in view from frame 0 through
    ``frames_needed`` with a crest on ``min_rows`` rows or more in frame 0; ``inside``: never along the grid's
    side (within a twentieth of its width)."""
    cols = res.labels.shape[2]
    side = cols / 20.0
    out = []
    for w in res.skeletons:
        present = res.frames_of(w)
        if present.size == 0 or present[0] != 0 or not np.all(np.isin(np.arange(frames_needed + 1), present)):
            continue
        if min_rows and np.isfinite(res.skeletons[w][0]).sum() < min_rows:
            continue
        with np.errstate(all="ignore"):
            centre = np.nanmedian(res.skeletons[w][present], axis=1)
        inside = bool(np.all((centre > side) & (centre < cols - 1 - side)))
        out.append(((inside, present.size, int(np.sum(res.labels[0] == w))), int(w)))
    return out


def long_lived_waves(res, frames_needed: int, *, min_rows: int = 60) -> list:
    """Every wave an artist could pick to bend, best first: in view from frame 0 through ``frames_needed``, a
    crest on ``min_rows`` rows or more in frame 0 and never along the grid's side (see :func:`longest_lived`),
    ranked by the frames it is followed for, then by its size in frame 0."""
    return [w for key, w in sorted(_ranked(res, frames_needed, min_rows=min_rows), reverse=True) if key[0]]


def steady_crest_rows(res, *, min_run: int = 12, jump: float = 6.0) -> int:
    """How much of the sea the tracker follows steadily: crest rows, summed over frames, of tracks in the frames
    where they have run at least ``min_run`` frames without a jump.

    A jump: the crest line moves more than ``jump`` cells (median over the rows it shares with the frame before)
    or shares fewer than half of the shorter line's rows with it (the id went to another crest, or to a piece).
    """
    total = 0
    for sk in res.skeletons.values():
        run, prev = 0, None
        for line in sk:
            ok = ~np.isnan(line)
            if ok.sum() < 10:
                run, prev = 0, None
                continue
            if prev is not None:
                both = ok & ~np.isnan(prev)
                if both.sum() < 0.5 * min(ok.sum(), (~np.isnan(prev)).sum()) or np.median(
                        np.abs(line[both] - prev[both])) > jump:
                    run = 0
            run, prev = run + 1, line
            if run >= min_run:
                total += int(ok.sum())
    return total


def crest_distance(out_frame: np.ndarray, target: np.ndarray, *, search: float = 12.0, rows=None):
    """Per curve row, the distance in cells from the curve to the nearest height maximum of the output row.

    Returns ``(median, share within 3 cells)`` over the rows the curve covers, or over ``rows`` of them (rows
    with no maximum within ``search`` cells count as misses).
    """
    d = crest_distances(out_frame, target, search=search, rows=rows)
    return float(np.median(d)), float(np.mean(d <= 3.0))


def crest_distances(frame: np.ndarray, line: np.ndarray, *, search: float = 12.0, rows=None) -> np.ndarray:
    """The distances :func:`crest_distance` sums up, one per row (inf: no maximum within ``search`` cells)."""
    smooth = ndi.gaussian_filter1d(frame.astype(np.float64), 1.0, axis=1)
    peak = (smooth > np.roll(smooth, 1, axis=1)) & (smooth >= np.roll(smooth, -1, axis=1))
    peak[:, [0, -1]] = False
    d = []
    for r in np.flatnonzero(~np.isnan(line)) if rows is None else rows:
        near = np.abs(np.flatnonzero(peak[r]) - line[r])
        d.append(near.min() if near.size and near.min() <= search else np.inf)
    return np.asarray(d)


def frame_step(inp: np.ndarray, out: np.ndarray) -> float:
    """Two consecutive frames: the output's 99.9th-percentile |change| over the input's."""
    return float(np.percentile(np.abs(out[1] - out[0]), 99.9) / max(np.percentile(np.abs(inp[1] - inp[0]), 99.9),
                                                                      1e-12))


def on_a_crest(frame: np.ndarray, line: np.ndarray) -> bool:
    """Whether a crest line (a column per row) lies within 3 cells of a height maximum on at least half its rows."""
    return bool(np.isfinite(line).any()) and crest_distance(frame, line)[1] >= 0.5


def curvature(a: np.ndarray) -> np.ndarray:
    """``|Laplacian|`` of a ``(H, W)`` field, ``(H, W)`` float64: the sum of the second differences along both
    axes, taken at the grid's outermost cells one cell in (the same three cells as there).

    ``scipy.ndimage.laplace`` mirrors the grid past its edge, so on the outermost cells it gives the slope into
    the edge, not a curvature: a crest held a few cells from the grid's side has a steep face there, and it read
    as a spike of 3.0x the sea's (a held-out TMA 196²) where the surface is as smooth as anywhere (1.4x). A strip
    cut along the side still shows: the second difference one cell in spans the outermost cell. (The core's own,
    :func:`swell_addon.creases.curvature`, in double precision: the crease relaxation bounds what this measures.)
    """
    from swell_addon import creases

    return creases.curvature(np.asarray(a, np.float64))


def roughness(inp: np.ndarray, out: np.ndarray, *, edges: bool = True) -> tuple[float, float]:
    """Over the cells a run changed in one frame: mean |Laplacian| of the output over the input's on the same
    cells, and the output's 99.9th-percentile |Laplacian| there over the input frame's own 99.9th percentile
    (:func:`curvature`).

    ``edges=False`` leaves out the grid's outermost rows and columns. ``(nan, nan)`` when no cell changed.
    """
    changed = np.abs(out - inp) > 1e-4 * max(float(np.ptp(inp)), 1e-9)
    la = curvature(inp)
    lb = curvature(out)
    if not edges:
        inner = (slice(1, -1), slice(1, -1))
        changed, la, lb = changed[inner], la[inner], lb[inner]
    if changed.sum() < 20:
        return float("nan"), float("nan")
    return float(lb[changed].mean() / la[changed].mean()), float(np.percentile(lb[changed], 99.9)
                                                                 / np.percentile(la, 99.9))


def banding(inp: np.ndarray, out: np.ndarray, *, sigma: float = 2.0) -> float:
    """How much the output bends along the crests (along the grid's columns, which crests cross: bands across
    them) over the input, on the cells a run changed in one frame: the mean |second difference| along axis 0 of
    both blurred by ``sigma`` (the sea's fine texture left out). A decay whose level jumps from one crest row to
    the next leaves bands across a flattened sea that read as 1.0 or more while every wave's cross-crest bend is a
    third of the input's. ``nan`` when under 20 cells changed.
    """
    changed = (np.abs(out - inp) > 1e-4 * max(float(np.ptp(inp)), 1e-9))[1:-1]
    if changed.sum() < 20:
        return float("nan")

    def along(a):
        b = ndi.gaussian_filter(np.asarray(a, np.float64), sigma, mode="nearest")
        return np.abs(b[:-2] - 2 * b[1:-1] + b[2:])

    return float(along(out)[changed].mean() / along(inp)[changed].mean())


def decay_figures(inp: np.ndarray, out: np.ndarray, wave_mask: np.ndarray, sigma_base: float = 2.5):
    """``(prominence left, detail kept)`` of a decayed wave in one frame.

    Prominence: the wave's 95th-percentile height above the mean of a ring 16–20 cells out, after over before.
    Detail: the high-pass (minus a Gaussian of ``sigma_base``) std inside the wave, after over before. Before,
    that includes the crest's own tip and faces, which a flattened wave loses by design (see
    :func:`texture_kept`).
    """
    ring = ndi.binary_dilation(wave_mask, iterations=20) & ~ndi.binary_dilation(wave_mask, iterations=16)
    before = np.percentile(inp[wave_mask], 95) - inp[ring].mean()
    after = np.percentile(out[wave_mask], 95) - out[ring].mean()
    inner = ndi.binary_erosion(wave_mask, iterations=2)
    return float(after / before), float(high_pass(out, sigma_base)[inner].std()
                                        / high_pass(inp, sigma_base)[inner].std())


def crest_prominence(before: np.ndarray, after: np.ndarray, line: np.ndarray, reach: float) -> float:
    """How much of the crest stands above the water beside it after a decay, over before: per crest row, the
    height on the line minus the mean of the heights ``reach`` cells either side, median over the rows.

    Unlike :func:`decay_figures`' ring, which on a crowded sea lands on the next crest or trough (its
    "before" can be near 0, and the ratio anything), this looks only across the crest itself.
    """
    rows = np.flatnonzero(np.isfinite(line))
    cols = before.shape[1]
    c = np.clip(np.rint(line[rows]).astype(int), 0, cols - 1)
    lo, hi = np.clip(c - int(round(reach)), 0, cols - 1), np.clip(c + int(round(reach)), 0, cols - 1)

    def stand(h):
        return h[rows, c] - 0.5 * (h[rows, lo] + h[rows, hi])

    b, a = stand(before), stand(after)
    keep = b > 0
    return float(np.median(a[keep]) / np.median(b[keep])) if keep.any() else float("nan")


def high_pass(a: np.ndarray, sigma: float) -> np.ndarray:
    return a - ndi.gaussian_filter(a, sigma, mode="nearest")


def texture_kept(decay_fn, inp: np.ndarray, wave_mask: np.ndarray, *, sigma_base: float = 2.5, seed: int = 7):
    """How much of a known texture laid on the sea comes through a decay: ``(std ratio, correlation)``.

    The decay is linear in the heights for fixed masks, so ``decay(h + T) - decay(h)`` is what it does to the
    texture ``T`` alone (Gaussian noise smoothed by one cell, at a tenth of the frame's std): its high-pass over
    ``T``'s inside the wave, and how alike the two are (1, 1 = the sea's detail kept exactly).
    """
    rng = np.random.default_rng(seed)
    tex = ndi.gaussian_filter(rng.normal(size=inp.shape), 1.0)
    tex = (tex * (0.1 * float(inp.std()) / tex.std())).astype(np.float32)
    kept = decay_fn(inp + tex) - decay_fn(inp)
    inner = ndi.binary_erosion(wave_mask, iterations=2)
    a, b = high_pass(tex, sigma_base)[inner], high_pass(kept, sigma_base)[inner]
    return float(b.std() / a.std()), float(np.corrcoef(a, b)[0, 1])


def fill_relief(heights: np.ndarray, res, dry=None, *, sigma: float = 4.0) -> list[float]:
    """How much of the sea's relief the filled hole has: per frame with a hole of 50 cells or more, the std of
    the output's high-pass (``sigma`` cells) on the hole over the input's on the frame's water (away from dry
    land); ``[lowest,
    median]`` over the frames (``[nan, nan]`` without a hole). Level water gives 0 and a fill as rough as the
    sea about 1; the membrane alone, which carries the rim's slopes across, gives 0.42 on JONSWAP 256². Where the
    water behind the wave is calmer than the rest of the sea (the sample), lower is right."""
    ratios = []
    for t in range(heights.shape[0]):
        hole = np.asarray(res.holes[t])
        if hole.sum() < 50:
            continue
        # the step from the beach to the water is no relief of the sea: water within 2 sigma of dry land is left out
        water = (np.ones(hole.shape, bool) if dry is None
                 else ~ndi.binary_dilation(np.asarray(dry[t]), iterations=int(np.ceil(2 * sigma))))
        sea = high_pass(heights[t].astype(np.float64), sigma)[water].std()
        if sea > 1e-12:
            ratios.append(float(high_pass(np.asarray(res.heights[t], np.float64), sigma)[hole].std() / sea))
    return [float(np.min(ratios)), float(np.median(ratios))] if ratios else [float("nan")] * 2


def rows_on_two_crests(heights: np.ndarray, labels, *, spacing: float, land=None, drop: float = 0.2) -> list[float]:
    """How often a wave's region reaches over a trough to the next crest, measured on the heights (not on the
    masks).

    ``heights`` and ``labels`` are ``(T, H, W)``, ``land`` ``(H, W)`` or ``(T, H, W)`` bool (dry) or None. A region
    row counts when the region holds two height maxima of the row at least half the crest ``spacing`` apart,
    with the row dipping between them by more than ``drop`` of the frame's wave height (its 5th to 95th
    percentile, on the water); any two of its maxima, so a ripple in the trough between does not hide the
    span. Maxima nearer each other are the short waves riding on one crest. Returns ``[worst frame, all
    frames]``: the share of region rows (a row counted once per region on it) that reach over; 0 when none does.
    """
    dry = None if land is None else np.broadcast_to(np.asarray(land, bool), heights.shape)
    worst, hits_all, rows_all = 0.0, 0, 0
    for t in range(heights.shape[0]):
        h = np.asarray(heights[t], np.float64)
        lab = np.asarray(labels[t])
        wet = h if dry is None else h[~dry[t]]
        if wet.size == 0:
            continue
        lo, hi = np.percentile(wet, (5, 95))
        peak = np.zeros(h.shape, bool)
        peak[:, 1:-1] = (h[:, 1:-1] > h[:, :-2]) & (h[:, 1:-1] >= h[:, 2:])
        peak &= lab > 0
        hits = 0
        for r in np.flatnonzero(peak.sum(axis=1) >= 2):
            cols = np.flatnonzero(peak[r])
            ids = lab[r, cols]
            for w in np.unique(ids):
                c = cols[ids == w]
                if any(c[j] - c[i] >= 0.5 * spacing
                       and min(h[r, c[i]], h[r, c[j]]) - h[r, c[i] : c[j] + 1].min() > drop * (hi - lo)
                       for i in range(len(c)) for j in range(i + 1, len(c))):
                    hits += 1
        rows = sum(len(np.unique(row[row > 0])) for row in lab)
        worst = max(worst, hits / rows if rows else 0.0)
        hits_all, rows_all = hits_all + hits, rows_all + rows
    return [float(worst), float(hits_all / rows_all) if rows_all else 0.0]


def sea_figures(heights: np.ndarray, sk, land=None) -> dict:
    """The figures of a sea that do not depend on the wave bent: how it is tracked, how often a region reaches
    over a trough to the next crest (:func:`rows_on_two_crests`, off the dry cells of ``land`` and the heights'
    own plateaus), and every wave of the input flattened, as a decay without a bend does (the worst frame's mean
    and 99.9th-percentile |Laplacian|, the grid's outermost cells left out, and frame-to-frame change over the
    input's)."""
    from swell_addon import decay, skeleton

    n = heights.shape[0]
    lens = [len(sk.frames_of(w)) for w in sk.skeletons]
    figures = {"longest_track": int(max(lens) if lens else 0), "steady_crest_rows": steady_crest_rows(sk)}
    figures["regions_per_frame"] = [int(v) for v in np.percentile([len(np.unique(f)) - 1 for f in sk.labels],
                                                                   (0, 100))]
    figures["cover"] = [round(float(v), 3) for v in np.percentile(sk.labels.reshape(n, -1).astype(bool).mean(1),
                                                                 (0, 100))]
    dry = skeleton.dry_cells(heights, land, skeleton.SkeletonParams())
    # the heights' own crest spacing: a video's sk.spacing is its renders'
    spacing = skeleton.wavelength(heights, None if dry is None else ~np.asarray(dry[:4]))
    figures["two_crest_rows"] = rows_on_two_crests(heights, sk.labels, spacing=spacing, land=dry)
    p = decay.resolved(decay.DecayParams(ratio=0.0), heights, sk.labels, sk.skeletons)  # as a run measures it
    flat = np.stack([decay.decayed_frame(i, heights, sk.labels, sk.skeletons, p) for i in range(n)])
    rough = np.array([roughness(heights[i], flat[i], edges=False) for i in range(n)])
    figures["decay_input_lap_mean"], figures["decay_input_lap_spike"] = (float(v) for v in np.nanmax(rough, axis=0))
    figures["decay_input_step"] = float(max(frame_step(heights[t : t + 2], flat[t : t + 2]) for t in range(n - 1)))
    return figures


def run_case(heights: np.ndarray, *, video=None, land=None, deform_frames: int | None = None, keep=None,
             wave: int | None = None, skeleton_result=None, sea: bool = True):
    """The whole check on one sea: bend its longest-lived large wave (or ``wave``) onto a curve, then decay it
    fully.

    Returns a dict of figures (see bench/corpus.py for what each means). ``keep``, a dict, receives the
    synthesis result and the curve (``"result"``, ``"target"``) when the run bent a wave. ``skeleton_result``:
    the sea's :func:`swell_addon.skeleton.extract`, when already made. ``sea``: the figures that do not depend
    on the wave bent too (:func:`sea_figures`).
    """
    from swell_addon import decay, pipeline, skeleton
    from swell_addon.errors import SwellInputError

    n = heights.shape[0]
    frames = deform_frames or min(12, n // 2)
    sk = skeleton_result if skeleton_result is not None else skeleton.extract(heights, video=video, land=land)
    wave = longest_lived(sk, frames) if wave is None else wave
    figures = {"frames": n, "shape": list(heights.shape), "wave": int(wave)} | (sea_figures(heights, sk, land) if sea
                                                                                else {})
    if wave == 0:
        return figures
    target = target_for(sk.skeletons, wave)
    params = pipeline.SwellParams(deform_frames=frames)
    try:
        res = pipeline.synthesize(heights, params, target=target, skeleton_result=sk, land=land)
    except SwellInputError as e:  # refused with a reason: recorded, never a silent success
        figures["error"] = str(e)
        return figures
    if keep is not None:
        keep.update(result=res, target=target, deform_frames=frames)
    figures["moved"], figures["moved_frames"] = int(res.moved), int(res.moved_frames)
    # the frames of the bend where the crest line the run follows is not on a crest of the input (the tracker's
    # id went to another patch for a frame)
    followed = sk.skeletons[res.moved]
    figures["bent_off_crest"] = [t for t in range(frames + 1) if np.isfinite(followed[t]).any()
                                 and not on_a_crest(heights[t], followed[t])]
    figures["faint_frames"] = [int(i) for i in res.faint]  # bent, but the crest carried onto the curve faintly
    dist = [crest_distance(res.heights[t], target) for t in range(frames, n)]
    figures["crest_median_cells"] = float(np.median([d[0] for d in dist]))
    figures["crest_within_3"] = float(np.mean([d[1] for d in dist]))
    figures["crest_at_end_of_bend"] = list(dist[0])  # frame N, where the curve is first reached
    # the same over the frames where the wave still has a crest in the input: its tracked crest line lies on
    # a height maximum of the input on at least half its rows (a dying crest of a video's lit patch does not)
    live = [d for t, d in zip(range(frames, n), dist) if on_a_crest(heights[t], sk.skeletons[wave][t])]
    figures["crest_while_alive"] = ([float(np.median([d[0] for d in live])), float(np.mean([d[1] for d in live]))]
                                    if live else [float("inf"), 0.0]) + [len(live)]
    # the same on the rows where the moved crest still is: a crest of a short-crested sea shortens and dies
    # (the frames that let go of it once it has died are not its own)
    own, alive = [], 0
    lives = [t for t in range(frames, n) if t not in res.let_go]
    for t in lives:
        rows = np.flatnonzero(np.isfinite(res.out_skeletons[res.moved][t]) & np.isfinite(target))
        if rows.size:
            alive += 1
            own.append(crest_distance(res.heights[t], target, rows=rows)[1] * rows.size)
    covered = sum(int(np.sum(np.isfinite(res.out_skeletons[res.moved][t]) & np.isfinite(target))) for t in lives)
    figures["crest_within_3_own_rows"] = float(sum(own) / covered) if covered else 0.0
    figures["moved_crest_frames_after_bend"] = [alive, n - frames]
    # a pop: the output's frame-to-frame change over the input's (99.9th percentiles), once the bend is done
    # (during it the wave is meant to move faster than the water does)
    figures["frame_step_after_bend"] = float(max((frame_step(heights[t : t + 2], res.heights[t : t + 2])
                                                  for t in range(frames, n - 1)), default=float("nan")))
    dry = skeleton.dry_cells(heights, land, skeleton.SkeletonParams())
    figures["dry_cells_changed"] = 0 if dry is None else int((np.abs(res.heights - heights) > 0)[dry].sum())
    figures["fill_relief"] = fill_relief(heights, res, dry)
    rough = np.array([roughness(heights[t], res.heights[t]) for t in range(n)])
    figures["lap_mean_max"] = float(np.nanmax(rough[:, 0]))
    figures["lap_spike_max"] = float(np.nanmax(rough[:, 1]))
    # every wave of every frame flattened, as the decay slider at 0 does: the worst frame's roughness, and the
    # worst frame-to-frame change over the undecayed result's
    p = decay.DecayParams(ratio=0.0, grow=res.decay.grow)  # (the skirt the run measured on the sea)
    # (a frame's full change does not depend on the ratio: made once, it serves the three decays below)
    changes = decay.ChangeCache(lambda j: decay.decay_change(res.deformed[j], res.out_labels[j],
                                                             {w: s[j] for w, s in res.out_skeletons.items()}, p),
                                keep=n)
    flat = np.stack([decay.decayed_frame(i, res.deformed, res.out_labels, res.out_skeletons, p, changes=changes)
                     for i in range(n)])
    every = np.array([roughness(res.deformed[i], flat[i], edges=False) for i in range(n)])
    figures["decay_every_lap_mean"] = float(np.nanmax(every[:, 0]))
    figures["decay_every_lap_spike"] = float(np.nanmax(every[:, 1]))
    figures["decay_every_banding"] = float(np.nanmax([banding(res.deformed[i], flat[i]) for i in range(n)]))
    figures["decay_every_step"] = float(max(frame_step(res.deformed[t : t + 2], flat[t : t + 2]) for t in range(n - 1)))
    if dry is not None:  # the waves beside the beach flattened too, each frame eased into its neighbours
        figures["dry_cells_changed_by_decay"] = int(sum((np.abs(flat[i] - res.deformed[i]) > 0)[dry[i]].sum()
                                                        for i in range(n)))
    # the same at half height, and dying down over the whole shot (the slider's default smooth schedule)
    for key, p_other in (("half", replace(p, ratio=0.5)), ("over_shot", replace(p, end=n - 1))):
        other = np.stack([decay.decayed_frame(i, res.deformed, res.out_labels, res.out_skeletons, p_other,
                                              changes=changes) for i in range(n)])
        rough = np.array([roughness(res.deformed[i], other[i], edges=False) for i in range(n)])
        figures[f"decay_{key}_lap_mean"], figures[f"decay_{key}_lap_spike"] = (float(v) for v in
                                                                                np.nanmax(rough, axis=0))
        figures[f"decay_{key}_step"] = float(max(frame_step(res.deformed[t : t + 2], other[t : t + 2])
                                                 for t in range(n - 1)))
    del flat, other
    # full decay of the moved wave at its new place, on the last frame
    present = [i for i in range(frames, n) if i not in res.let_go and np.any(res.out_labels[i] == wave)]
    if not present:
        return figures
    t = present[-1]
    only = np.where(res.out_labels[t] == wave, wave, 0)
    flat = decay.decay_frame(res.deformed[t], only, {wave: res.out_skeletons[wave][t]}, 0.0, p)
    rough_d = roughness(res.deformed[t], flat)
    figures["decay_lap_mean"], figures["decay_lap_spike"] = rough_d
    figures["decay_prominence"], figures["decay_detail"] = decay_figures(res.deformed[t], flat, only > 0)
    reach = max(3.0, (sk.spacing or 24.0) / 4.0)  # a quarter of the crest spacing: the crest's own faces
    figures["decay_crest_prominence"] = crest_prominence(res.deformed[t], flat, res.out_skeletons[wave][t], reach)
    skel = {wave: res.out_skeletons[wave][t]}
    figures["decay_texture_kept"], figures["decay_texture_corr"] = texture_kept(
        lambda h: decay.decay_frame(h, only, skel, 0.0, p), res.deformed[t], only > 0)
    return figures


def slope_correlation(truth: np.ndarray, rec: np.ndarray, azimuth: float, cell: float, water=None) -> float:
    """Mean over frames of the correlation of the true and reconstructed slope along the sun's direction."""
    from swell_addon.reconstruct import sun_direction

    d = sun_direction(azimuth)
    water = np.ones(truth.shape[1:], bool) if water is None else water

    def along(h):
        gy, gx = np.gradient(h.astype(np.float64), cell)
        return (d[0] * gx + d[1] * gy)[water]

    return float(np.mean([np.corrcoef(along(a), along(b))[0, 1] for a, b in zip(truth, rec)]))


def crest_rows_on_truth(rec: np.ndarray, truth: np.ndarray, land=None, *, within: float = 3.0) -> float:
    """Share of the crest rows of the skeletons extracted from ``rec`` that lie within ``within`` cells of a crest
    line extracted (the same way) from ``truth`` in the same frame and row."""
    from swell_addon import skeleton

    got, want = skeleton.extract(rec, land=land), skeleton.extract(truth, land=land)
    t, rows, _ = truth.shape
    true_cols = np.full((t, rows, max(len(want.skeletons), 1)), np.nan)
    for k, lines in enumerate(want.skeletons.values()):
        true_cols[:, :, k] = lines
    hits = total = 0
    for lines in got.skeletons.values():
        ok = np.isfinite(lines)
        with np.errstate(invalid="ignore"):
            near = np.nanmin(np.abs(true_cols - lines[..., None]), axis=2, initial=np.inf,
                             where=np.isfinite(true_cols))
        hits += int(np.sum(near[ok] <= within))
        total += int(ok.sum())
    return hits / total if total else 0.0


def ensure_corpus(folder: Path, cases) -> Path:
    """Make the corpus cases ``folder`` lacks with tools/ocean_corpus.py, in a process of its own (the Ocean bake
    is a job that outlives the operator), and return ``folder``."""
    import subprocess
    import sys

    missing = [c for c in cases if not (folder / c / "frames").is_dir()]
    if missing:
        r = subprocess.run([sys.executable, str(ROOT / "tools" / "ocean_corpus.py"), str(folder), *missing],
                           capture_output=True, text=True, timeout=900)
        assert r.returncode == 0, r.stderr[-2000:]
    return folder


WAVE_FIGURES = ("crest_at_end_of_bend", "crest_within_3_own_rows", "lap_mean_max", "lap_spike_max",
                "frame_step_after_bend")


def merging_crest_sea(merged, *, frames=10, rows=80, cols=120):
    """Two straight crests, at columns 40 (id 1) and 75 (id 2), whose masks run together in the ``merged``
    frames as a tracker leaves them there: the ridge at column 40 in wave 2's mask, wave 1 keeping only the two
    columns of its flank that wave 2 leaves free, its crest line still on the ridge (skeleton.bridge_gaps)."""
    from scipy import ndimage as ndi

    from swell_addon import skeleton

    rng = np.random.default_rng(5)
    c = np.arange(cols)[None, :]
    heights = np.empty((frames, rows, cols), np.float32)
    labels = np.zeros(heights.shape, np.int32)
    lines = {w: np.full((frames, rows), np.nan) for w in (1, 2)}
    for t in range(frames):
        heights[t] = (np.exp(-(((c - 40.0) / 4.0) ** 2)) + np.exp(-(((c - 75.0) / 4.0) ** 2))
                      + 0.02 * ndi.gaussian_filter(rng.normal(size=(rows, cols)), 1.5))
        labels[t][:, 36:45], labels[t][:, 71:80] = 1, 2
        lines[1][t], lines[2][t] = 40.0, 75.0
        if t in merged:
            labels[t][:, 38:80] = 2
    return heights, skeleton.SkeletonResult(labels=labels, skeletons=lines, primary=1, spacing=35.0)


def edge_crest_sea(*, frames=8, rows=80, cols=120):
    """One straight crest 2 cells from the grid's left side (id 1): moved far in, most of the water it is moved
    from lies past the side, so it can only be carried in faintly."""
    from scipy import ndimage as ndi

    from swell_addon import skeleton

    rng = np.random.default_rng(5)
    c = np.arange(cols)[None, :]
    heights = np.empty((frames, rows, cols), np.float32)
    labels = np.zeros(heights.shape, np.int32)
    lines = {1: np.full((frames, rows), 2.0)}
    for t in range(frames):
        heights[t] = np.exp(-(((c - 2.0) / 4.0) ** 2)) + 0.02 * ndi.gaussian_filter(rng.normal(size=(rows, cols)), 1.5)
        labels[t][:, :7] = 1
    return heights, skeleton.SkeletonResult(labels=labels, skeletons=lines, primary=1, spacing=35.0)


def rotated(heights: np.ndarray, degrees: float) -> np.ndarray:
    """``(T, H, W)`` heights with each frame turned about its centre (an Ocean bake tiles, so it wraps)."""
    return np.stack([ndi.rotate(f, degrees, reshape=False, order=3, mode="grid-wrap") for f in heights]).astype(
        np.float32)


def every_wave(heights, land, most: int) -> dict:
    """Up to ``most`` of the sea's long-lived crests bent in turn: per wave its figures, then their mean and
    worst (the lowest shares, the highest roughness and pop). Each wave's curve is drawn near it
    (:func:`target_for`) and the run bends the wave nearest the curve, as for an artist: ``"moved"`` says which
    it was, or ``"error"`` why the run refused."""
    from swell_addon import skeleton

    sk = skeleton.extract(heights, land=land)
    frames = min(12, heights.shape[0] // 2)
    per_wave = {}
    for w in long_lived_waves(sk, frames)[:most]:
        f = run_case(heights, land=land, wave=w, skeleton_result=sk, sea=False)
        per_wave[w] = {k: (f[k][1] if k == "crest_at_end_of_bend" else f[k]) if k in f else None
                       for k in WAVE_FIGURES} | ({"error": f["error"]} if "error" in f else
                                                 {"moved": f["moved"], "faint_frames": f["faint_frames"]})
    out = {"waves": per_wave}
    for k in WAVE_FIGURES:
        vals = [v[k] for v in per_wave.values() if v[k] is not None]
        if vals:
            low = k in ("crest_at_end_of_bend", "crest_within_3_own_rows")
            out[k] = {"mean": float(np.mean(vals)), "worst": float(min(vals) if low else max(vals))}
    return out

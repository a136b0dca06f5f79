"""Ocean test seas made by Blender's Ocean modifier, with top-down Cycles renders of them as video.

Run with a Python that has the ``bpy`` wheel (``make corpus`` does):

    python tools/ocean_corpus.py OUT_DIR [CASE ...]

Each case is one bake of the Ocean modifier (its own FFT spectrum code, not this project's), read back from
its ``disp_####.exr`` (G = height) and ``foam_####.exr`` files, and rendered from straight above in Cycles as
a gray video: a diffuse sea lit by a low sun, the modifier's own foam white. Read so, the heights are the
vertical displacement alone: the choppiness changes a case's foam, not its heights. The same case with
``_displaced`` after its name (``jonswap_256_chop15_displaced``; not made by default) is the surface the
modifier shows, its points moved sideways as well as up and resampled onto the grid
(:func:`displaced_surface`): sharper crests and wider troughs. It writes
``OUT_DIR/<case>/heights.npz`` (``heights`` (T, H, W) float32 m, ``cell_size``, ``fps``, ``settings``),
``OUT_DIR/<case>/frames/frame_0001.png`` … (8-bit gray, image row 0 = grid row 0) and ``foam.npy``.
The cases cover four spectra, three choppiness settings and three resolutions (the modifier's ``resolution``
12 → 144², 14 → 196², 16 → 256² cells); ``pm_196_chop10`` (Pierson–Moskowitz) was held out while the code was
tuned on the others, and ``phillips_144_confused`` (the modifier's default wave alignment, 0: waves from every
direction) after that; ``tma_256_align03`` (wave alignment 0.3 over 10 m of water: short crests that run into each
other side by side for a few frames) is a held-out sea one test bends; ``jonswap_196_whitecaps`` (choppiness 2)
is rendered with its foam white on its sharpest crests (``WHITECAPS``), as the paper's video shows breaking
crests. ``pm_196_chop10``'s wind is 4 m/s: at 11 m/s the spectrum's peak wavelength, about 0.83 U² m (100 m), is
twice the bake's 50 m, and one crest fills the
grid. ``HELD_OUT`` lists more seas, each tried once after the code was tuned; they are made only when named.
The case ``coastal_anuga`` renders
the committed coastal run the same way (no foam), with its heights and dry land copied beside the frames.
Everything is seeded: the same wheel gives the same files.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy import ndimage as ndi

FRAMES = 24
FPS = 12.0  # sea seconds per frame: 1/12 s, so crests move about a cell a frame
SPATIAL_SIZE = 50.0  # metres across the bake
CASES = {
    "phillips_144_chop05": dict(spectrum="PHILLIPS", resolution=12, choppiness=0.5, wind_velocity=12.0,
                                wave_alignment=0.8, random_seed=3),
    "jonswap_256_chop15": dict(spectrum="JONSWAP", resolution=16, choppiness=1.5, wind_velocity=14.0,
                               wave_alignment=0.7, fetch_jonswap=60.0, random_seed=5),
    "tma_144_chop15": dict(spectrum="TEXEL_MARSEN_ARSLOE", resolution=12, choppiness=1.5, wind_velocity=12.0,
                           wave_alignment=0.9, depth=20.0, random_seed=11),
    "tma_256_chop05": dict(spectrum="TEXEL_MARSEN_ARSLOE", resolution=16, choppiness=0.5, wind_velocity=10.0,
                           wave_alignment=0.6, depth=12.0, random_seed=2),
    "pm_196_chop10": dict(spectrum="PIERSON_MOSKOWITZ", resolution=14, choppiness=1.0, wind_velocity=4.0,
                          wave_alignment=0.75, random_seed=7),
    # the modifier's default wave alignment, 0: waves from every direction, crests that cross in X's
    "phillips_144_confused": dict(spectrum="PHILLIPS", resolution=12, choppiness=1.0, wind_velocity=12.0,
                                  wave_alignment=0.0, random_seed=21),
    # wave alignment 0.3 over shallow water: short crests that run into each other side by side for a few frames
    "tma_256_align03": dict(spectrum="TEXEL_MARSEN_ARSLOE", resolution=16, choppiness=1.0, wind_velocity=11.0,
                            wave_alignment=0.3, depth=10.0, random_seed=32),
    # whitecaps: a choppy sea whose sharpest crests carry the modifier's foam, rendered white (WHITECAPS), the
    # paper's video. No foam is carried over from frame to frame (fade 0): the foam is where the surface folds now
    "jonswap_196_whitecaps": dict(spectrum="JONSWAP", resolution=14, choppiness=2.0, wind_velocity=12.0,
                                  wave_alignment=0.8, fetch_jonswap=60.0, random_seed=71, foam_coverage=0.3,
                                  bake_foam_fade=0.0),
    # held-out seas, each tried once after the code was tuned (bench/RESULTS.md gives their figures; HELD_OUT)
    "phillips_168_chop20": dict(spectrum="PHILLIPS", resolution=13, choppiness=2.0, wind_velocity=10.0,
                                wave_alignment=0.85, random_seed=41),
    "jonswap_224_align05": dict(spectrum="JONSWAP", resolution=15, choppiness=1.2, wind_velocity=13.0,
                                wave_alignment=0.5, fetch_jonswap=120.0, random_seed=42),
    "tma_196_deep": dict(spectrum="TEXEL_MARSEN_ARSLOE", resolution=14, choppiness=0.8, wind_velocity=9.0,
                         wave_alignment=0.7, depth=40.0, random_seed=43),
    # a long swell: crests about 128 cells apart
    "pm_256_wind6": dict(spectrum="PIERSON_MOSKOWITZ", resolution=16, choppiness=1.0, wind_velocity=6.0,
                         wave_alignment=0.6, random_seed=44),
    # (displaced) a choppy sea whose sharp crests join in a network round pit-like troughs
    "jonswap_196_chop18": dict(spectrum="JONSWAP", resolution=14, choppiness=1.8, wind_velocity=11.0,
                               wave_alignment=0.8, fetch_jonswap=60.0, random_seed=61),
    # (displaced) long, smooth crests over 15 m of water, one with a hook at its end
    "tma_225_shallow": dict(spectrum="TEXEL_MARSEN_ARSLOE", resolution=15, choppiness=1.0, wind_velocity=12.0,
                            wave_alignment=0.9, depth=15.0, random_seed=62),
}
# made only when named (``python tools/ocean_corpus.py OUT_DIR pm_256_wind6``), not by default; no test reads them
HELD_OUT = ("phillips_168_chop20", "jonswap_224_align05", "tma_196_deep", "pm_256_wind6", "jonswap_196_chop18",
            "tma_225_shallow")
COMMON = dict(spatial_size=int(SPATIAL_SIZE), wave_scale=1.5, use_foam=True, foam_coverage=0.1,
              bake_foam_fade=0.9)
# the cases whose render shows the bake's foam as an artist's shader would: the bake's foam from the first of
# the two percentiles of the shot's foam (water) to the second (white). The modifier's foam varies little
# (JONSWAP 196², choppiness 2: 0.2944-0.2983, min to max), so drawn as it is it only tints the sea; so drawn, 4%
# of the sea is white, on the crests. The two foam values are kept in the case's settings ("whitecaps")
WHITECAPS = {"jonswap_196_whitecaps": (90.0, 99.0)}


def whitecaps(foam: np.ndarray, span) -> np.ndarray:
    """The foam a render shows, in [0, 1]: ``foam`` from ``span[0]`` (none) to ``span[1]`` (white), linearly."""
    lo, hi = span
    return np.clip((np.asarray(foam, np.float32) - lo) / (hi - lo), 0.0, 1.0)


def bake(case: str, folder: Path) -> dict:
    import bpy

    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.mesh.primitive_plane_add(size=2)
    ob = bpy.context.active_object
    m = ob.modifiers.new("Ocean", "OCEAN")
    settings = dict(COMMON, **CASES[case])
    for key, value in settings.items():
        setattr(m, key, value)
    m.frame_start, m.frame_end = 1, FRAMES
    m.filepath = str(folder)
    # the bake evaluates the modifier's animated time at every frame: without keys the sea stands still
    for frame, value in ((1, 0.0), (FRAMES, (FRAMES - 1) / FPS)):
        m.time = value
        ob.keyframe_insert(f'modifiers["{m.name}"].time', frame=frame)
    for fc in _fcurves(ob):
        for k in fc.keyframe_points:
            k.interpolation = "LINEAR"

    with bpy.context.temp_override(object=ob, active_object=ob):
        bpy.ops.object.ocean_bake(modifier="Ocean")
    _wait_for(folder, "disp_*.exr", FRAMES)
    _wait_for(folder, "foam_*.exr", FRAMES)
    return settings


def _fcurves(ob):
    act = ob.animation_data.action
    if hasattr(act, "fcurves"):  # up to 4.5
        return act.fcurves
    from bpy_extras import anim_utils

    return anim_utils.action_get_channelbag_for_slot(act, ob.animation_data.action_slot).fcurves


def _wait_for(folder, pattern, count, timeout=300):
    """The bake runs as a job that returns before its files exist: wait until they stop growing."""
    deadline, sizes = time.time() + timeout, None
    while time.time() < deadline:
        files = sorted(folder.glob(pattern))
        now = [f.stat().st_size for f in files]
        if len(files) >= count and now == sizes and all(now):
            return files
        sizes = now
        time.sleep(0.5)
    raise RuntimeError(f"the Ocean bake did not write {count} {pattern} files in {folder}")


def read_channel(path: Path, channel: int) -> np.ndarray:
    import OpenEXR

    with OpenEXR.File(str(path)) as f:
        pixels = next(iter(f.channels().values())).pixels
    a = np.asarray(pixels, np.float32)
    return a[..., channel] if a.ndim == 3 else a


def displaced_surface(disp, foam, cell: float, *, tolerance: float = 1e-3, most: int = 400):
    """The heights and foam of the sea the modifier shows, on the grid: ``((H, W), (H, W))`` float32.

    The bake's ``disp`` is a displacement per texture cell: R along +x (columns), G up, B along +y (rows, once
    flipped as the heights are), in metres. With choppiness the modifier moves each point sideways as well as
    up (towards the crests, which sharpen, the troughs widening); the grid point ``X`` shows the height of the
    texture point ``u`` with ``u + d(u) = X``, found by a damped fixed-point iteration on the periodic tile
    until no point is off by more than ``tolerance`` cells (undamped, it diverged on 3.6% of JONSWAP 256²'s
    cells; damped by 0.7, the worst frames still had 0.003 cells to go after ``most`` steps, where the surface
    folds). Reading G alone gives the same sea at choppiness 0. The surface's mean is below 0 (JONSWAP 256²:
    -0.14 to -0.25 m, about half its std), since the wide troughs take more of the grid than the crests; it is
    left as the modifier's mesh shows it.
    """
    dx, height, dy = (np.asarray(a, np.float64) for a in disp)
    rows, cols = height.shape
    yy, xx = np.mgrid[0:rows, 0:cols].astype(np.float64)
    dx, dy = dx / cell, dy / cell
    u, v = xx.copy(), yy.copy()
    for _ in range(most):
        at = [v, u]
        off_x = u + ndi.map_coordinates(dx, at, order=1, mode="grid-wrap") - xx
        off_y = v + ndi.map_coordinates(dy, at, order=1, mode="grid-wrap") - yy
        if max(float(np.abs(off_x).max()), float(np.abs(off_y).max())) <= tolerance:
            break
        u, v = u - 0.7 * off_x, v - 0.7 * off_y
    at = [v, u]
    return (ndi.map_coordinates(height, at, order=1, mode="grid-wrap").astype(np.float32),
            ndi.map_coordinates(np.asarray(foam, np.float64), at, order=1, mode="grid-wrap").astype(np.float32))


def render_video(heights: np.ndarray, foam: np.ndarray, cell: float, out: Path, *, sun_turn: float = 0.0) -> None:
    """Top-down Cycles renders: a grid carrying the heights, diffuse gray water, the bake's foam white; the sun
    30° up from -x, turned ``sun_turn`` degrees about the vertical (180: from +x)."""
    import bpy
    from PIL import Image

    t, rows, cols = heights.shape
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    me = bpy.data.meshes.new("sea")
    yy, xx = np.mgrid[0:rows, 0:cols].astype(np.float32) * cell
    me.vertices.add(rows * cols)
    quads = (np.arange(rows - 1)[:, None] * cols + np.arange(cols - 1)[None, :]).ravel()
    loops = np.stack([quads, quads + 1, quads + cols + 1, quads + cols], axis=1).ravel()
    me.loops.add(loops.size)
    me.loops.foreach_set("vertex_index", loops.astype(np.int32))
    me.polygons.add(quads.size)
    me.polygons.foreach_set("loop_start", np.arange(0, loops.size, 4, dtype=np.int32))
    me.polygons.foreach_set("use_smooth", np.ones(quads.size, bool))
    attr = me.attributes.new("foam", "FLOAT", "POINT")
    ob = bpy.data.objects.new("sea", me)
    scene.collection.objects.link(ob)
    mat = bpy.data.materials.new("water")
    mat.use_nodes = True
    nodes = mat.node_tree.nodes
    bsdf = nodes["Principled BSDF"]
    bsdf.inputs["Roughness"].default_value = 0.6
    foam_in = nodes.new("ShaderNodeAttribute")
    foam_in.attribute_name = "foam"
    mix = nodes.new("ShaderNodeMix")
    mix.data_type = "RGBA"
    mix.inputs["A"].default_value = (0.12, 0.16, 0.18, 1.0)
    mix.inputs["B"].default_value = (0.95, 0.95, 0.95, 1.0)
    mat.node_tree.links.new(foam_in.outputs["Fac"], mix.inputs["Factor"])
    mat.node_tree.links.new(mix.outputs["Result"], bsdf.inputs["Base Color"])
    me.materials.append(mat)
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
    sun.data.energy = 4.0
    # low, from -x (turned by sun_turn): wave fronts lit
    sun.rotation_euler = (np.radians(60), 0.0, np.radians(-90 + sun_turn))
    scene.collection.objects.link(sun)
    cam = bpy.data.objects.new("cam", bpy.data.cameras.new("cam"))
    cam.data.type = "ORTHO"
    cam.data.ortho_scale = max(rows, cols) * cell
    cam.location = ((cols - 1) / 2 * cell, (rows - 1) / 2 * cell, 100.0)
    scene.collection.objects.link(cam)
    scene.camera = cam
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 8
    scene.cycles.use_denoising = False
    scene.render.resolution_x, scene.render.resolution_y = cols, rows
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    scene.render.image_settings.color_mode = "BW"
    scene.world = bpy.data.worlds.new("sky")
    scene.world.color = (0.05, 0.05, 0.05)
    frames = out / "frames"
    frames.mkdir(parents=True, exist_ok=True)
    for i in range(t):
        co = np.stack([xx, yy, heights[i]], axis=-1).ravel()
        me.vertices.foreach_set("co", co)
        attr.data.foreach_set("value", np.clip(foam[i], 0, 1).ravel())
        me.update()
        path = out / f"render_{i:04d}.png"
        scene.render.filepath = str(path)
        bpy.ops.render.render(write_still=True)
        img = np.asarray(Image.open(path).convert("L"))
        # the camera looks down, so the image's top row is the grid's last row
        Image.fromarray(np.ascontiguousarray(img[::-1])).save(frames / f"frame_{i + 1:04d}.png")
        path.unlink()


# another model's sea rendered the same way: the coastal run (tests/corpus/coastal_anuga.npz, from
# tools/coastal_anuga.py), for the video reconstruction's tests: non-linear shoaling waves, whose fronts are
# steeper than their backs, and a dry beach
RENDERED = {"coastal_anuga": Path(__file__).resolve().parents[1] / "tests" / "corpus" / "coastal_anuga.npz"}


def render_case(case: str, root: Path) -> Path:
    """Top-down renders of a sea made by another program (``RENDERED``), with its heights beside them."""
    out = root / case
    t0 = time.time()
    z = np.load(RENDERED[case])
    heights, cell = z["heights"].astype(np.float32), float(z["cell_size"])
    out.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out / "heights.npz", heights=heights, cell_size=np.float32(cell), fps=z["fps"],
                        land=z["land"])
    render_video(heights, np.zeros_like(heights), cell, out)
    print(f"{case}: {heights.shape} cells of {cell:.3f} m rendered, {time.time() - t0:.0f} s")
    return out


DISPLACED = "_displaced"


def make_case(case: str, root: Path) -> Path:
    if case in RENDERED:
        return render_case(case, root)
    out = root / case
    bake_dir = out / "bake"
    t0 = time.time()
    displaced = case.endswith(DISPLACED)
    settings = bake(case.removesuffix(DISPLACED), bake_dir)
    disp = sorted(bake_dir.glob("disp_*.exr"))[:FRAMES]
    foams = sorted(bake_dir.glob("foam_*.exr"))[:FRAMES]
    # EXR rows run top to bottom; the grid's row 0 is the image's bottom row, as Blender shows the texture
    cell = SPATIAL_SIZE / read_channel(disp[0], 1).shape[1]
    heights, foam = [], []
    for d, f in zip(disp, foams):
        if displaced:
            h, fo = displaced_surface([read_channel(d, c)[::-1] for c in range(3)], read_channel(f, 0)[::-1], cell)
        else:
            h, fo = read_channel(d, 1)[::-1], read_channel(f, 0)[::-1]
        heights.append(h)
        foam.append(fo)
    heights, foam = np.stack(heights).astype(np.float32), np.stack(foam).astype(np.float32)
    fps = FPS
    shown = foam
    if case.removesuffix(DISPLACED) in WHITECAPS:
        span = WHITECAPS[case.removesuffix(DISPLACED)]
        settings = dict(settings, whitecaps=[float(v) for v in np.percentile(foam, span)])
        shown = whitecaps(foam, settings["whitecaps"])
    np.savez_compressed(out / "heights.npz", heights=heights, cell_size=np.float32(cell), fps=np.float32(fps),
                        settings=np.array(json.dumps(dict(settings, displaced=displaced))))
    np.save(out / "foam.npy", foam)
    render_video(heights, shown, cell, out)
    for f in bake_dir.iterdir():
        f.unlink()
    bake_dir.rmdir()
    print(f"{case}: {heights.shape} cells of {cell:.3f} m, foam {np.mean(shown > 0.5):.1%}, {time.time() - t0:.0f} s")
    return out


def main(argv) -> int:
    root = Path(argv[0])
    cases = argv[1:] or [*(c for c in CASES if c not in HELD_OUT), *RENDERED]
    for case in cases:
        if case.removesuffix(DISPLACED) not in CASES and case not in RENDERED:
            known = ", ".join([*CASES, *RENDERED, *(c + DISPLACED for c in CASES)])
            print(f"unknown case {case!r}; known: {known}", file=sys.stderr)
            return 2
        make_case(case, root)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

"""make demo: sample → skeleton → built-in target (a bend of the crest) → synthesize with decay → shape keys →
Set Up Shot → demo/swell_demo.blend → Cycles renders: the bent wave (frame 21) and the decayed one (48) at
960×540, a strip of six frames (demo/contact_sheet.png), and the wave as captured with the same camera
(demo/before.png: the input's frame 21, rendered after the .blend is saved).

    python tools/demo.py [--docs]

``--docs`` renders the README's pictures instead, at 1280×720 (docs/shot.jpg, docs/before_after.jpg,
docs/contact_sheet.jpg).
"""

import atexit
import glob
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "demo"
TEMP_USER = None
if "BLENDER_USER_RESOURCES" not in os.environ:
    TEMP_USER = os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="swell_demo_user_")
T0 = time.perf_counter()


def step(msg):
    print(f"[{time.perf_counter() - T0:6.1f} s] {msg}", flush=True)


HERO, DECAYED, STRIP = 21, 48, (1, 11, 21, 30, 39, 48)


def main():
    import bpy

    docs = "--docs" in sys.argv
    if TEMP_USER:  # registered after bpy's own exit handler, so it runs first
        atexit.register(shutil.rmtree, TEMP_USER, ignore_errors=True)

    zips = sorted(glob.glob(str(ROOT / "dist" / "coastal_swell-*linux*.zip")))
    if not zips:
        sys.exit("error: no extension zip in dist/ (run make extension)")
    step("installing the extension")
    bpy.ops.extensions.package_install_files(filepath=zips[-1], repo="user_default", enable_on_install=True)
    bpy.ops.wm.read_homefile(use_empty=True)
    OUT.mkdir(exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(OUT / "swell_demo.blend"))  # caches go next to it
    step("loading the sample swell (288x352, 48 frames)")
    bpy.ops.swell.load_sample(rows=288, cols=352, frames=48)
    ob = bpy.context.active_object
    step("extracting the skeleton")
    bpy.ops.swell.extract_skeleton()
    s = ob.swell
    s.target_source, s.formula, s.formula_column, s.formula_amplitude = "FORMULA", "ARC", 0.5, 0.07
    s.deform_frames = HERO - 1
    s.decay_ratio, s.decay_start, s.decay_end = 0.25, 30, 48
    step("synthesizing (deform, hole fill, decay) and writing shape keys")
    bpy.ops.swell.synthesize()
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = (1280, 720) if docs else (960, 540)
    step("setting up the shot (camera on the bent crest, sea to the horizon, sky, water)")
    bpy.ops.swell.setup_shot()
    scene.cycles.samples = 24 if docs else 16
    bpy.ops.wm.save_as_mainfile(filepath=str(OUT / "swell_demo.blend"), compress=True)
    big = {f: render(scene, f, OUT / f"frame_{f:04d}.png") for f in (HERO, DECAYED)}
    strip = [render(scene, f, OUT / f"strip_{f:04d}.png", scale=50) for f in STRIP]
    contact_sheet(strip, OUT / "contact_sheet.png", columns=3)
    (OUT / "swell_demo.png").write_bytes(big[HERO].read_bytes())
    step("the wave as captured, same camera (the input's frames on the grid; not saved)")
    show_input(bpy.context, ob)
    before = render(scene, HERO, OUT / "before.png")
    if docs:
        write_docs(big, before, strip)
    step(f"done: {OUT / 'swell_demo.blend'}, {OUT / 'swell_demo.png'}, {OUT / 'contact_sheet.png'}")


def render(scene, frame, path, *, scale=100):
    import bpy

    step(f"rendering frame {frame} ({scene.render.resolution_x * scale // 100}x"
         f"{scene.render.resolution_y * scale // 100})")
    scene.render.resolution_percentage = scale
    scene.frame_set(frame)
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    scene.render.resolution_percentage = 100
    return Path(path)


def show_input(context, ob):
    """Put the sample's own heights (and their foam) back on the grid: the "before" picture."""
    addon = sys.modules["bl_ext.user_default.coastal_swell.blender"]
    from importlib import import_module

    grid_data = import_module(addon.__name__ + ".grid_data")
    storage = import_module(addon.__name__ + ".storage")
    frame_data = import_module(addon.__name__ + ".frame_data")
    heights = grid_data.source_heights(ob)
    storage.write_shape_keys(ob, heights)
    frame_data.write_frame_data(context, ob, heights, None)


def write_docs(big, before, strip):
    from PIL import Image

    DOCS = ROOT / "docs"
    Image.open(big[HERO]).convert("RGB").save(DOCS / "shot.jpg", quality=88, optimize=True)
    contact_sheet((before, big[HERO], big[DECAYED]), DOCS / "before_after.jpg", columns=3, size=(640, 360),
                  quality=85, optimize=True)
    contact_sheet(strip, DOCS / "contact_sheet.jpg", columns=3, quality=85, optimize=True)


def contact_sheet(paths, out, *, columns=2, size=None, **save):
    """The pictures in ``columns``, each resized to ``size`` when given; ``save`` goes to PIL's save."""
    from PIL import Image

    ims = [Image.open(p).convert("RGB") for p in paths]
    if size is not None:
        ims = [im.resize(size, Image.LANCZOS) for im in ims]
    w, h = ims[0].size
    rows = -(-len(ims) // columns)
    sheet = Image.new("RGB", (w * columns, h * rows))
    for k, im in enumerate(ims):
        sheet.paste(im, ((k % columns) * w, (k // columns) * h))
    sheet.save(out, **save)


if __name__ == "__main__":
    main()

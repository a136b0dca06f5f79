"""make demo: sample → skeleton → built-in target (a bend of the crest) → synthesize with decay → shape keys →
demo/swell_demo.blend → Cycles renders before/after → demo/contact_sheet.png."""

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


def main():
    import bpy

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
    s.deform_frames = 20
    s.decay_ratio, s.decay_start, s.decay_end = 0.25, 30, 48
    step("synthesizing (deform, hole fill, decay) and writing shape keys")
    bpy.ops.swell.synthesize()
    step("setting up the shot")
    bpy.ops.swell.setup_shot()
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 320, 180
    scene.cycles.samples = 8
    bpy.ops.wm.save_as_mainfile(filepath=str(OUT / "swell_demo.blend"), compress=True)
    shots = []
    for f in (1, 16, 30, 48):
        step(f"rendering frame {f}")
        scene.frame_set(f)
        scene.render.filepath = str(OUT / f"frame_{f:04d}.png")
        bpy.ops.render.render(write_still=True)
        shots.append(scene.render.filepath)
    contact_sheet(shots, OUT / "contact_sheet.png")
    (OUT / "swell_demo.png").write_bytes(Path(shots[-1]).read_bytes())
    step(f"done: {OUT / 'swell_demo.blend'}, {OUT / 'contact_sheet.png'}")


def contact_sheet(paths, out):
    from PIL import Image

    ims = [Image.open(p).convert("RGB") for p in paths]
    w, h = ims[0].size
    sheet = Image.new("RGB", (w * 2, h * 2))
    for k, im in enumerate(ims):
        sheet.paste(im, ((k % 2) * w, (k // 2) * h))
    sheet.save(out)


if __name__ == "__main__":
    main()

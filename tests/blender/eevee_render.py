"""Render frames of a saved .blend with EEVEE, in a process of its own, and print their pixel statistics.

EEVEE needs an OpenGL context; without a GPU Blender falls back to software GL, which is slow and, on some
machines, not there at all, so the test runs this apart and skips when it cannot render.

    python eevee_render.py SHOT.blend OUT_FOLDER FRAME [FRAME ...]
"""

import json
import sys
from pathlib import Path

import bpy
import numpy as np


def main(blend: str, out: Path, frames: list[int]) -> int:
    bpy.ops.wm.open_mainfile(filepath=blend)  # the add-on is not installed here: the .blend renders on its own
    scene = bpy.context.scene
    engines = [e.identifier for e in bpy.types.RenderSettings.bl_rna.properties["engine"].enum_items]
    scene.render.engine = "BLENDER_EEVEE_NEXT" if "BLENDER_EEVEE_NEXT" in engines else "BLENDER_EEVEE"
    scene.render.resolution_x, scene.render.resolution_y = 96, 54
    scene.eevee.taa_render_samples = 1
    stats = {"engine": scene.render.engine}
    for f in frames:
        scene.frame_set(f)
        path = out / f"eevee_{f:04d}.png"
        scene.render.filepath = str(path)
        bpy.ops.render.render(write_still=True)
        img = bpy.data.images.load(str(path))
        px = np.empty(len(img.pixels), np.float32)
        img.pixels.foreach_get(px)
        rgb = px.reshape(-1, 4)[:, :3]
        stats[str(f)] = {"mean": rgb.mean(axis=0).tolist(), "bright": float((rgb.min(axis=1) > 0.6).mean()),
                         "pixels": rgb.round(3).tolist()}
    print("EEVEE_STATS " + json.dumps(stats))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], Path(sys.argv[2]), [int(f) for f in sys.argv[3:]]))

"""Render frames of a saved .blend in a process of its own (no add-on installed) and print their pixels.

    python render_saved.py ENGINE SHOT.blend OUT_FOLDER FRAME [FRAME ...]   (ENGINE: CYCLES or EEVEE)
    python render_saved.py --probe-gl                                        (can this machine make a GL context?)

Prints one line ``RENDER_STATS {json}``: per frame the mean colour, the share of bright pixels and the pixels.
The settings (size, samples, seed) are those of :func:`preview_settings`, which the tests use in-session too.
"""

import json
import sys
from pathlib import Path

import bpy
import numpy as np

SIZE = (96, 54)


def preview_settings(scene, engine: str) -> None:
    """A small, fast, deterministic render: the same in every process."""
    engines = [e.identifier for e in bpy.types.RenderSettings.bl_rna.properties["engine"].enum_items]
    if engine == "EEVEE":
        engine = "BLENDER_EEVEE_NEXT" if "BLENDER_EEVEE_NEXT" in engines else "BLENDER_EEVEE"
        scene.eevee.taa_render_samples = 1
    else:
        scene.cycles.device = "CPU"
        scene.cycles.samples = 4
        scene.cycles.seed = 0
        scene.cycles.use_denoising = False
        scene.cycles.use_adaptive_sampling = False
    scene.render.engine = engine
    scene.render.resolution_x, scene.render.resolution_y = SIZE
    scene.render.resolution_percentage = 100


def render_frame(scene, frame: int, path: Path) -> np.ndarray:
    """Render ``frame`` to ``path`` and read it back as ``(H·W, 3)`` floats."""
    scene.frame_set(frame)
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    img = bpy.data.images.load(str(path))
    px = np.empty(len(img.pixels), np.float32)
    img.pixels.foreach_get(px)
    bpy.data.images.remove(img)
    return px.reshape(-1, 4)[:, :3]


def probe_gl() -> int:
    """Render an empty 8×8 scene with EEVEE: whether this machine can make the GL context EEVEE needs at all.

    (``gpu`` module drawing is refused in background mode even where EEVEE renders, so only a render can say.)
    """
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    preview_settings(scene, "EEVEE")
    scene.render.resolution_x = scene.render.resolution_y = 8
    cam = bpy.data.objects.new("probe camera", bpy.data.cameras.new("probe camera"))
    scene.collection.objects.link(cam)
    scene.camera = cam
    try:
        bpy.ops.render.render()
    except Exception as e:  # noqa: BLE001 - any failure means no GL here
        print(f"GL_MISSING {type(e).__name__}: {e}")
        return 0
    print("GL_OK")
    return 0


def main(engine: str, blend: str, out: Path, frames: list[int]) -> int:
    bpy.ops.wm.open_mainfile(filepath=blend)  # the add-on is not installed here: the .blend renders on its own
    scene = bpy.context.scene
    preview_settings(scene, engine)
    stats = {"engine": scene.render.engine}
    for f in frames:
        rgb = render_frame(scene, f, out / f"{engine.lower()}_{f:04d}.png")
        stats[str(f)] = {"mean": rgb.mean(axis=0).tolist(), "bright": float((rgb.min(axis=1) > 0.6).mean()),
                         "pixels": rgb.round(4).tolist()}
    print("RENDER_STATS " + json.dumps(stats))
    return 0


if __name__ == "__main__":
    if sys.argv[1:] == ["--probe-gl"]:
        sys.exit(probe_gl())
    sys.exit(main(sys.argv[1], sys.argv[2], Path(sys.argv[3]), [int(f) for f in sys.argv[4:]]))

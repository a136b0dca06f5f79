"""Bake a small Blender Ocean modifier to EXR files, in a process of its own.

The bake runs as a job that outlives the operator call; resetting the scene while it still runs can abort
Blender, so the test bakes here and only reads the files.

    python ocean_bake.py FOLDER [FRAMES]
"""

import sys
import time
from pathlib import Path

import bpy


def main(folder: Path, frames: int) -> int:
    folder.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.mesh.primitive_plane_add(size=2)
    ob = bpy.context.active_object
    m = ob.modifiers.new("Ocean", "OCEAN")
    m.resolution, m.spatial_size, m.wave_scale, m.choppiness = 16, 50, 2.0, 0.8
    m.wave_alignment, m.wind_velocity = 0.9, 12
    m.frame_start, m.frame_end = 1, frames
    m.filepath = str(folder)
    with bpy.context.temp_override(object=ob, active_object=ob):
        bpy.ops.object.ocean_bake(modifier="Ocean")
    deadline = time.time() + 120
    sizes = None
    while time.time() < deadline:
        files = sorted(folder.glob("disp_*.exr"))
        now = [f.stat().st_size for f in files]
        if len(files) >= frames and now == sizes:  # all there and no longer growing
            return 0
        sizes = now
        time.sleep(0.5)
    return 1


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]), int(sys.argv[2]) if len(sys.argv) > 2 else 12))

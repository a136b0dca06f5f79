"""Coastal Swell core: skeleton-driven synthesis of coastal swell height fields.

Pure numpy / scipy / scikit-image / OpenEXR. Never imports ``bpy``; the Blender side (the extension's
``blender``, ``operators`` and ``ui`` packages), the benchmarks and the tools use only the names exported
here: the whole synthesis and its parameters, and each of the paper's stages on its own.
"""

__version__ = "0.1.0"

from .decay import SCHEDULES, DecayParams, decay_frame, decayed_frame, ratio_at  # noqa: E402
from .deform import MODES, move_wave, row_offsets, shape_sequence, wave_region  # noqa: E402
from .errors import SwellCancelled, SwellInputError  # noqa: E402
from .foam import foam_and_velocity  # noqa: E402
from .frames import worker_threads  # noqa: E402
from .framing import Framing, camera_pose, frame_wave, ring_mesh, robust_std, vertical_fov  # noqa: E402
from .heightfield import (  # noqa: E402
    HeightSequence,
    ensure_writable_dir,
    free_memory,
    grid_coords,
    load_heights,
    read_exr_channel,
    save_exr_sequence,
    save_npz,
    save_pc2,
    turned,
    write_exr_channels,
)
from .holefill import FillParams, fill  # noqa: E402
from .memory import (  # noqa: E402
    BYTES_PER_CELL,
    FRAME_DATA_BYTES_PER_CELL,
    IMPORT_BYTES_PER_CELL,
    IMPORT_IMAGES_BYTES_PER_CELL,
    LOAD_BYTES_PER_CELL,
    TURN_BYTES_PER_CELL,
    check_memory,
    release_freed_memory,
)
from .params import default, help_text  # noqa: E402
from .pipeline import SwellParams, SynthResult, crests_run_along_x, default_margin, nearest_wave, synthesize  # noqa: E402
from .reconstruct import Reconstruction, ReconstructParams, read_video  # noqa: E402
from .reconstruct import reconstruct as reconstruct_video  # noqa: E402  (the name ``reconstruct`` is the module)
from .samples import make_sample  # noqa: E402
from .skeleton import SkeletonParams, SkeletonResult, extract  # noqa: E402
from .target import columns_from_strokes, formula_strokes, load_target_json  # noqa: E402
from .video import load_video  # noqa: E402

__all__ = [
    "BYTES_PER_CELL", "FRAME_DATA_BYTES_PER_CELL", "IMPORT_BYTES_PER_CELL",
    "IMPORT_IMAGES_BYTES_PER_CELL", "LOAD_BYTES_PER_CELL", "MODES", "SCHEDULES", "TURN_BYTES_PER_CELL",
    "DecayParams", "FillParams", "Framing", "HeightSequence", "ReconstructParams", "Reconstruction",
    "SkeletonParams", "SkeletonResult", "SwellCancelled",
    "SwellInputError", "SwellParams", "SynthResult",
    "camera_pose", "check_memory", "columns_from_strokes", "crests_run_along_x", "decay_frame", "decayed_frame",
    "default", "default_margin",
    "ensure_writable_dir",
    "extract", "foam_and_velocity", "frame_wave", "help_text",
    "fill", "formula_strokes", "move_wave", "nearest_wave", "row_offsets", "shape_sequence", "wave_region",
    "free_memory", "grid_coords", "load_heights", "load_target_json", "load_video", "make_sample", "ratio_at",
    "read_exr_channel", "read_video", "reconstruct_video", "release_freed_memory",
    "ring_mesh", "robust_std", "save_exr_sequence", "save_npz", "save_pc2", "synthesize", "turned",
    "vertical_fov", "worker_threads",
    "write_exr_channels",
    "__version__",
]

"""Coastal Swell core: skeleton-driven synthesis of coastal swell height fields.

Pure numpy / scipy / scikit-image / OpenEXR. Never imports ``bpy``; the Blender side lives in the extension's
``operators`` and ``ui`` packages.
"""

__version__ = "0.1.0"

from .errors import SwellInputError  # noqa: E402
from .heightfield import HeightSequence, load_heights  # noqa: E402

__all__ = ["HeightSequence", "SwellInputError", "load_heights", "__version__"]

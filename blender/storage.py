"""Where a grid's frames are kept: shape keys, or an image sequence streamed by Geometry Nodes (bpy side)."""

from . import frame_data, grid, image_frames

STORAGE_ITEMS = (
    ("AUTO", "Auto", "Shape keys while they would take up to 300 MB, else an image sequence"),
    ("SHAPE_KEYS", "Shape Keys", "One shape key per frame, in the .blend (every frame in memory)"),
    ("IMAGE_SEQUENCE", "Image Sequence", "Float EXR frames beside the .blend, read per frame by Geometry Nodes "
                                         "(memory stays flat however long the shot)"),
)
SHAPE_KEY_LIMIT = 300 * 2**20  # bytes: beyond this, Auto storage writes an image sequence
SHAPE_KEY_BYTES_PER_CELL = 24  # x, y, z float32 per vertex and frame, and the depsgraph's evaluated copy


def chosen(ob, frames: int | None = None) -> str:
    """``'SHAPE_KEYS'`` or ``'IMAGE_SEQUENCE'``: the grid's setting, Auto resolved by the shape keys' size."""
    s = ob.swell
    return resolve(s.storage, (s.frames if frames is None else frames, s.rows, s.cols))


def resolve(setting: str, shape) -> str:
    """A Storage setting for a ``(T, H, W)`` sequence, Auto resolved by the size its shape keys would take."""
    if setting != "AUTO":
        return setting
    t, rows, cols = shape
    return "IMAGE_SEQUENCE" if t * rows * cols * SHAPE_KEY_BYTES_PER_CELL > SHAPE_KEY_LIMIT else "SHAPE_KEYS"


def auto_note(ob, kind: str) -> str:
    """What the report says when Auto picked the image sequence."""
    if ob.swell.storage == "AUTO" and kind == "IMAGE_SEQUENCE":
        return (f" (stored as an image sequence: shape keys would take over {SHAPE_KEY_LIMIT // 2**20} MB; "
                "Storage in the panel chooses)")
    return ""


def stored_heights(ob):
    """What the grid shows, ``(T, H, W)`` in height units: its image sequence or its shape keys."""
    from .grid_data import key_heights

    return image_frames.read_heights(ob) if image_frames.uses_images(ob) else key_heights(ob)


def stored_frame(ob, i: int):
    """Frame ``i`` (0-based) of what the grid shows, ``(H, W)`` in height units."""
    from .grid_data import key_frame

    return image_frames.read_frame(ob, i) if image_frames.uses_images(ob) else key_frame(ob, i)


def write_shape_keys(ob, frames) -> None:
    """Shape keys for ``frames``; an image sequence the grid had comes off it (its files stay for undo)."""
    s = ob.swell
    grid.write_frame_keys(ob, frames, frame_start=s.frame_start, cell_size=s.cell_size, height_scale=s.height_scale)
    image_frames.remove(ob)


def wants_foam(ob) -> bool:
    """Whether a shot was set up on the grid (Set Up Shot), so that its foam and velocity are kept up to date
    whichever storage it has (an image sequence always carries them; shape keys need the foam holder)."""
    from .shot import MATERIAL

    if frame_data.has_frame_data(ob):
        return True
    return image_frames.uses_images(ob) and any(m is not None and m.name.endswith(MATERIAL)
                                                for m in ob.data.materials)

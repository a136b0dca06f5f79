"""Image Sequence storage (``Object.swell.storage``): the grid's frames streamed from EXR files, not stored.

Every frame is one float32 EXR file, ``frame_####.exr`` (numbered from 1), channel ``R`` the height, ``G`` the
foam (0-1) and ``B`` the vertical velocity (height units per second), in a folder of the grid's cache
(``//swell_cache/<id>_<token>_frames`` beside a saved .blend, relative, so the shot moves with its folder).
One file, not one per layer: Blender holds a loaded frame as four float channels whatever the file has, so
three single-channel files cost three times the memory. A Geometry Nodes modifier on the grid, first in its
stack, reads the current frame's pixel of each vertex (Image Texture, closest pixel, its Frame input from Scene
Time, all in integer maths), moves the vertex up by its height and stores the ``foam`` and ``velocity``
attributes the material, motion blur and the exporters read. No shape keys and no Python at render time.

Farm packers take the paths Blender reports, and Blender reports an image sequence as its first file: BAT 2
(the packer Flamenco uses) packs only that one. So the tree also holds, unlinked and never evaluated, a *tiled*
image whose path is ``frame<UDIM>.exr`` in the same folder: packers expand ``<UDIM>`` to every file that fits
(``frame*.exr``, all the frames), and its one tile, ``frame1001.exr``, is a one-pixel file written with the
frames, so that *Report Missing Files* finds it there. The frames' own names (``frame_0001.exr``) never match
the tile's.

Blender keeps the frames it has loaded in its image cache (up to Preferences > System > Memory Cache Limit);
while the add-on is enabled, a frame-change handler frees all but the frame shown, so that memory does not grow
with the shot's length.

Like :mod:`frame_data`, writing is in two steps so that a failure leaves the scene as it was: :func:`prepare`
writes the files into a folder of their own, touching nothing in the scene; :func:`commit` shows them.
"""

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import bpy
import numpy as np
from bpy.app.handlers import persistent

from ..swell_addon import SwellInputError, foam_and_velocity, read_exr_channel, write_exr_channels
from . import cache, frame_data, grid

MODIFIER = "Swell Frames"
OWNER = "swell_frames"  # custom property: an image or node tree the add-on made for one grid's frames
CHANNELS = ("R", "G", "B")  # height, foam, velocity
ALL_FRAMES = "frame<UDIM>.exr"  # the tiled image's path in the frames folder: a packer globs it to frame*.exr
TILE_FILE = "frame1001.exr"  # its one tile (UDIM 1001), a single pixel: the path the pattern names exists


def uses_images(ob) -> bool:
    """Whether the grid shows its frames from an image sequence (else from shape keys)."""
    return bool(ob.swell.frames_token) and ob.modifiers.get(MODIFIER) is not None


def folder_for(ob, token: str, blend: str | None = None) -> Path:
    folder, prefix = cache.grid_dir(ob, blend)
    return folder / f"{prefix}{ob.swell.cache_id}_{token}_frames"


def frame_file(folder: Path, i: int) -> Path:
    """The file of frame ``i`` (0-based)."""
    return folder / f"frame_{i + 1:04d}.exr"


@dataclass
class Prepared:
    """A grid's frames written to their own folder, not yet shown (see :func:`prepare`)."""

    folder: Path
    token: str
    frames: int


def prepare(context, ob, frames, video=None, progress=None) -> Prepared:
    """Write ``frames`` (a sequence of ``(H, W)`` heights in height units) with their foam and velocity (the
    foam following ``video``, the moved video's brightness, when there is one) to a new folder of the grid's
    cache; the scene is untouched. A failure (a full disk) leaves no folder behind. ``progress(fraction)`` is
    called after each frame."""
    fps = frame_data.scene_fps(context.scene)
    token = cache.new_id()
    folder = folder_for(ob, token)
    partial = folder.with_name(folder.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    try:
        partial.mkdir(parents=True)
        n = len(frames)
        write_exr_channels(partial / TILE_FILE, {c: np.zeros((1, 1), np.float32) for c in CHANNELS})
        for i, (foam, velocity) in enumerate(foam_and_velocity(frames, fps=fps, video=video)):
            # Blender's image rows run bottom to top: the file's first row is the grid's last
            layers = (frames[i], foam, velocity)
            write_exr_channels(frame_file(partial, i), {c: np.flipud(np.asarray(v, np.float32))
                                                        for c, v in zip(CHANNELS, layers)})
            if progress is not None:
                progress((i + 1) / n)
        os.replace(partial, folder)
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    return Prepared(folder, token, n)


def discard(prepared: Prepared) -> None:
    """Remove the folder of frames that were prepared but not shown."""
    shutil.rmtree(prepared.folder, ignore_errors=True)


def commit(context, ob, prepared: Prepared) -> None:
    """Show ``prepared`` on ``ob``: new images and node tree, the modifier first in the stack; the add-on's own
    shape keys and foam holder go (every other key and modifier stays). Undone in full if a step fails."""
    s = ob.swell
    made = []
    mod = ob.modifiers.get(MODIFIER)
    old_tree = mod.node_group if mod is not None else None
    try:
        image = _sequence_image(ob, prepared)
        made.append(image)
        every = _all_frames_image(ob, prepared)
        made.append(every)
        tree = _new_tree(ob, image, every, frame_start=s.frame_start, frames=prepared.frames,
                         cols=s.cols, rows=s.rows, scale=s.height_scale)
        made.append(tree)
        if mod is None:
            mod = ob.modifiers.new(MODIFIER, "NODES")
            made.append(mod)
            frame_data.move_first(context, ob, mod)
        mod.node_group = tree
    except BaseException:
        if mod is not None:
            mod.node_group = old_tree
        for block in reversed(made):
            if isinstance(block, bpy.types.Modifier):
                ob.modifiers.remove(block)
            elif isinstance(block, bpy.types.NodeTree):
                bpy.data.node_groups.remove(block)
            elif isinstance(block, bpy.types.Image):
                bpy.data.images.remove(block)
        raise
    s.frames_token = prepared.token
    prune(ob, cache.KEEP_RESULTS)
    grid.remove_our_keys(ob)
    frame_data.remove(ob)
    if old_tree is not None:
        _remove_tree(old_tree)


def write(context, ob, frames, video=None) -> None:
    """:func:`prepare` then :func:`commit`."""
    frame_data.prepare_and_commit(prepare, commit, discard, context, ob, frames, video)


def remove(ob) -> None:
    """Take the image sequence off the grid (its modifier, tree and images; the files stay for undo)."""
    mod = ob.modifiers.get(MODIFIER)
    if mod is not None:
        tree = mod.node_group
        ob.modifiers.remove(mod)
        if tree is not None:
            _remove_tree(tree)
    ob.swell.frames_token = ""


def current_folder(ob) -> Path:
    return folder_for(ob, ob.swell.frames_token)


def read_heights(ob) -> np.ndarray:
    """The heights the grid's image sequence holds, ``(T, H, W)`` in height units (the slider's previews
    included)."""
    s = ob.swell
    out = np.empty((s.frames, s.rows, s.cols), np.float32)
    for i in range(s.frames):
        out[i] = read_frame(ob, i)
    return out


def read_frame(ob, i: int) -> np.ndarray:
    """Frame ``i``'s heights in the grid's image sequence, ``(H, W)`` in height units."""
    path = frame_file(current_folder(ob), i)
    if not path.is_file():
        raise SwellInputError(f"{ob.name}: frame file {path} is missing; run Synthesize again")
    return np.flipud(read_exr_channel(path, "R"))


def write_frame(ob, i: int, height: np.ndarray) -> None:
    """Replace frame ``i``'s heights (the decay slider's preview; its foam and velocity stay) and have Blender
    read the file again."""
    path = frame_file(current_folder(ob), i)
    layers = {c: read_exr_channel(path, c) for c in CHANNELS}
    layers["R"] = np.flipud(np.asarray(height, np.float32))
    tmp = path.with_name(path.stem + ".tmp.exr")
    write_exr_channels(tmp, layers)
    os.replace(tmp, path)
    image = image_of(ob)
    if image is not None:
        image.reload()
    ob.update_tag()


def image_of(ob, node: str = "frames"):
    """The grid's frame sequence image (``node="all frames"``: the tiled image for packers), or None."""
    mod = ob.modifiers.get(MODIFIER)
    tree = mod.node_group if mod is not None else None
    found = tree.nodes.get(node) if tree is not None else None
    return found.inputs["Image"].default_value if found is not None else None


def repoint(ob, blend: str | None = None) -> None:
    """Point the grid's images at its frames folder as seen from ``blend`` (relative once the file is saved)."""
    _point(ob, _shown(frame_file(folder_for(ob, ob.swell.frames_token, blend), 0)))


@persistent
def free_cached_frames(*_) -> None:
    """Drop every loaded frame of the add-on's sequences once a frame is shown (frame_change_post, after the
    depsgraph has read it): Blender loads the one it needs next time, and holds no more than that."""
    for image in bpy.data.images:
        if image.get(OWNER) and image.has_data:
            image.buffers_free()


def save_beside(ob, before: str, target: str) -> None:
    """Before a save into another folder: copy the grid's frames beside ``target`` and point its image there,
    relative to the saved file (Blender rebases relative paths from ``before``'s folder to ``target``'s as it
    saves; an unsaved file's paths have no base and are written as they are)."""
    if not ob.swell.frames_token:
        return
    src, dst = folder_for(ob, ob.swell.frames_token, before), folder_for(ob, ob.swell.frames_token, target)
    if src == dst or not src.is_dir():
        return
    if not dst.is_dir():
        partial = dst.with_name(dst.name + ".partial")
        shutil.rmtree(partial, ignore_errors=True)
        shutil.copytree(src, partial)
        os.replace(partial, dst)
    base = os.path.dirname(before) if before else os.path.dirname(target)
    _point(ob, "//" + Path(os.path.relpath(frame_file(dst, 0), base)).as_posix())


def prune(ob, keep: int) -> None:
    """Delete this grid's frame folders beyond the newest ``keep`` (never the one it shows)."""
    folder, prefix = cache.grid_dir(ob)
    mine = sorted(folder.glob(f"{prefix}{ob.swell.cache_id}_*_frames"), key=lambda p: p.stat().st_mtime_ns)
    current = current_folder(ob) if ob.swell.frames_token else None
    for old in mine[:-keep]:
        if old != current:
            shutil.rmtree(old, ignore_errors=True)


def register():
    if free_cached_frames not in bpy.app.handlers.frame_change_post:
        bpy.app.handlers.frame_change_post.append(free_cached_frames)


def unregister():
    if free_cached_frames in bpy.app.handlers.frame_change_post:
        bpy.app.handlers.frame_change_post.remove(free_cached_frames)


def _point(ob, first: str) -> None:
    """Set the sequence image's path to ``first`` (its first frame file, as Blender shows it) and the tiled
    image's to the pattern beside it."""
    image, every = image_of(ob), image_of(ob, "all frames")
    if image is not None:
        image.filepath = first
    if every is not None:  # a string, not a Path: on Windows a Path reads Blender's "//" as a network share
        every.filepath = first[:max(first.rfind("/"), first.rfind("\\")) + 1] + ALL_FRAMES


def _shown(path: Path) -> str:
    return bpy.path.relpath(str(path)) if bpy.data.filepath else str(path)


def _sequence_image(ob, prepared: Prepared):
    path = frame_file(prepared.folder, 0)
    image = bpy.data.images.load(str(path), check_existing=False)
    image.name = f"{ob.name} Swell Frames"
    image[OWNER] = True
    image.source = "SEQUENCE"
    image.colorspace_settings.name = "Non-Color"  # the values are data: no view transform, ever
    image.filepath = _shown(path)
    return image


def _all_frames_image(ob, prepared: Prepared):
    image = bpy.data.images.new(f"{ob.name} Swell Frames (all, for packers)", 1, 1, float_buffer=True)
    image[OWNER] = True
    image.filepath = _shown(prepared.folder / ALL_FRAMES)  # before the source: a tiled image scans its folder
    image.source = "TILED"
    image.colorspace_settings.name = "Non-Color"
    return image


def _remove_tree(tree) -> None:
    if not tree.get(OWNER) or tree.users > 0:
        return
    images = [n.inputs["Image"].default_value for n in tree.nodes if n.bl_idname == "GeometryNodeImageTexture"]
    bpy.data.node_groups.remove(tree)
    for image in images:
        if image is not None and image.get(OWNER) and image.users == 0:
            bpy.data.images.remove(image)


def _new_tree(ob, image, every, **layout):
    tree = bpy.data.node_groups.new(f"{ob.name} Swell Frames", "GeometryNodeTree")
    tree[OWNER] = True
    try:
        tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
        tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
        _build(tree, image, **layout)
        packers = tree.nodes.new("GeometryNodeImageTexture")  # linked to nothing: never evaluated
        packers.name, packers.label = "all frames", "every frame file, for farm packers (not evaluated)"
        packers.inputs["Image"].default_value = every
        packers.location = (0, -400)
    except BaseException:
        bpy.data.node_groups.remove(tree)
        raise
    return tree


def _math(tree, kind, operation, *inputs):
    node = tree.nodes.new(kind)
    node.operation = operation
    for socket, value in zip(node.inputs, inputs):
        if isinstance(value, (int, float)):
            socket.default_value = value
        else:
            tree.links.new(value, socket)
    return node.outputs[0]


def _build(tree, image, *, frame_start, frames, cols, rows, scale) -> None:
    """file = clamp(floor(frame) - start + 1, 1, T); pixel = (index mod W, index div W) at its centre; sample
    the frame there; offset z by height (R) · scale; store foam (G) and velocity (z = B · scale)."""
    nodes, links = tree.nodes, tree.links
    group_in, group_out = nodes.new("NodeGroupInput"), nodes.new("NodeGroupOutput")
    scene_time = nodes.new("GeometryNodeInputSceneTime")
    whole = nodes.new("FunctionNodeFloatToInt")
    whole.rounding_mode = "FLOOR"
    links.new(scene_time.outputs["Frame"], whole.inputs[0])
    number = _math(tree, "FunctionNodeIntegerMath", "SUBTRACT", whole.outputs[0], frame_start - 1)
    number = _math(tree, "FunctionNodeIntegerMath", "MINIMUM",
                   _math(tree, "FunctionNodeIntegerMath", "MAXIMUM", number, 1), frames)
    index = nodes.new("GeometryNodeInputIndex").outputs[0]
    col = _math(tree, "FunctionNodeIntegerMath", "MODULO", index, cols)
    row = _math(tree, "FunctionNodeIntegerMath", "DIVIDE_FLOOR", index, cols)
    uv = nodes.new("ShaderNodeCombineXYZ")
    links.new(_math(tree, "ShaderNodeMath", "DIVIDE", _math(tree, "ShaderNodeMath", "ADD", col, 0.5), float(cols)),
              uv.inputs[0])
    links.new(_math(tree, "ShaderNodeMath", "DIVIDE", _math(tree, "ShaderNodeMath", "ADD", row, 0.5), float(rows)),
              uv.inputs[1])
    tex = nodes.new("GeometryNodeImageTexture")
    tex.name = tex.label = "frames"
    tex.interpolation, tex.extension = "Closest", "EXTEND"
    tex.inputs["Image"].default_value = image
    links.new(uv.outputs[0], tex.inputs["Vector"])
    links.new(number, tex.inputs["Frame"])
    split = nodes.new("FunctionNodeSeparateColor")
    links.new(tex.outputs["Color"], split.inputs[0])
    value = dict(zip(("height", "foam", "velocity"), split.outputs[:3]))
    up = nodes.new("ShaderNodeCombineXYZ")
    links.new(_math(tree, "ShaderNodeMath", "MULTIPLY", value["height"], float(scale)), up.inputs[2])
    move = nodes.new("GeometryNodeSetPosition")
    links.new(group_in.outputs[0], move.inputs["Geometry"])
    links.new(up.outputs[0], move.inputs["Offset"])
    vertical = nodes.new("ShaderNodeCombineXYZ")
    links.new(_math(tree, "ShaderNodeMath", "MULTIPLY", value["velocity"], float(scale)), vertical.inputs[2])
    geometry = frame_data.store_foam_and_velocity(tree, move.outputs[0], value["foam"], vertical.outputs[0])
    links.new(geometry, group_out.inputs[0])

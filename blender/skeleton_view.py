"""The skeleton in Blender: the video for the mask, the cached SkeletonResult, the crest polyline, the mask."""

import bpy
import numpy as np

from ..swell_addon import SkeletonResult, extract, load_video
from . import cache, grid
from .grid_data import dry_land, source_heights

MASK_ATTRIBUTE = "swell_mask"


def video_for(ob, shape):
    s = ob.swell
    if s.video_dir:
        # the frames are as the file's heights were: a grid imported turned a quarter turns them too
        k = s.quarter_turns
        file_shape = (shape[0], shape[2], shape[1]) if k % 2 else tuple(shape)
        video = load_video(bpy.path.abspath(s.video_dir), file_shape)
        return np.ascontiguousarray(np.rot90(video, k, axes=(1, 2))) if k else video
    data = cache.load(ob)
    if "video" in data:
        return data["video"].astype(np.float32) / np.float32(255.0)
    return None


def run_extraction(ob, progress=None):
    heights = source_heights(ob)
    video = video_for(ob, heights.shape)
    res = extract(heights, video=video, land=dry_land(ob), progress=progress)
    store_skeleton(ob, res)
    return res


def store_skeleton(ob, res):
    ids = np.array(sorted(res.skeletons), np.int32)
    stack = cache.Stacked([res.skeletons[i] for i in ids], res.labels.shape[:2])
    cache.store(ob, masks=None, labels=res.labels, skeleton_ids=ids, skeleton_lines=stack,
                primary=np.int32(res.primary), skeleton_video=np.str_(ob.swell.video_dir),
                spacing=np.float64(res.spacing if res.spacing is not None else np.nan))


def cached_skeleton(ob, shape=None):
    """The stored SkeletonResult, or None when there is none or it was made from other inputs."""
    data = cache.load(ob)
    if "labels" not in data:
        return None
    if shape is not None and data["labels"].shape != tuple(shape):
        return None
    if str(data.get("skeleton_video", "")) != ob.swell.video_dir:  # another video folder: extract again
        return None
    skels = {int(i): data["skeleton_lines"][k] for k, i in enumerate(data["skeleton_ids"])}
    if "spacing" not in data:  # cached before the spacing was: extract again, as the command line would
        return None
    spacing = float(data["spacing"])
    return SkeletonResult(labels=data["labels"], skeletons=skels, primary=int(data["primary"]),
                          spacing=None if np.isnan(spacing) else spacing)


def show_skeleton(context, grid_ob, lines):
    """A polyline object parented to the grid that follows the primary crest frame by frame."""
    s = grid_ob.swell
    name = f"{grid_ob.name} Skeleton"
    ob = bpy.data.objects.get(name)
    t, rows = lines.shape
    valid = ~np.isnan(lines)
    if not valid.any():
        return None
    if ob is not None and (ob.type != "MESH" or len(ob.data.vertices) != rows or ob.get("swell_skeleton") is None):
        ob = None
        name = name + ".new"
    if ob is None:
        me = bpy.data.meshes.new(name)
        me.vertices.add(rows)
        me.edges.add(rows - 1)
        me.edges.foreach_set("vertices", np.stack([np.arange(rows - 1), np.arange(1, rows)], 1).ravel())
        me.update()
        ob = bpy.data.objects.new(name, me)
        ob["swell_skeleton"] = True
        ob.display_type = "WIRE"
        ob.show_in_front = True
        ob.hide_render = True
        context.scene.collection.objects.link(ob)
        ob.parent = grid_ob
    peak = np.float32(source_heights(grid_ob).max() * s.height_scale + 0.05)
    rr = np.arange(rows)

    def coords(i):
        line = lines[i]
        ok = ~np.isnan(line)
        if ok.any():
            filled = np.interp(rr, rr[ok], line[ok])
        else:
            filled = np.full(rows, np.nan)
        xyz = np.stack([filled * s.cell_size, rr * s.cell_size, np.full(rows, peak)], axis=1).astype(np.float32)
        xyz[~ok, 2] = -1000.0 if ok.any() else 0.0  # rows the crest does not cross hide below the water
        return np.nan_to_num(xyz, nan=0.0).ravel()

    ob.data.vertices.foreach_set("co", coords(0))
    grid.write_coord_keys(ob, t, coords, frame_start=s.frame_start)
    return ob


def show_mask(ob, labels, scene_frame):
    """Store the wave mask of ``scene_frame`` as a point attribute (0/1) the viewport can colour."""
    s = ob.swell
    i = min(max(scene_frame - s.frame_start, 0), labels.shape[0] - 1)
    me = ob.data
    attr = me.attributes.get(MASK_ATTRIBUTE)
    if attr is None:
        attr = me.attributes.new(MASK_ATTRIBUTE, "FLOAT", "POINT")
    attr.data.foreach_set("value", (labels[i] > 0).reshape(-1).astype(np.float32))

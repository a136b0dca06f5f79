"""Read the artist's target curve into grid cells: Grease Pencil (4.5 / 5.x), curves, or a formula."""

import bpy
import numpy as np

from ..swell_addon import SwellInputError, columns_from_strokes, formula_strokes


def world_to_cells(grid_ob, points_world: np.ndarray) -> np.ndarray:
    """``(N, 3)`` world positions → ``(N, 2)`` ``(col, row)`` in the grid's cells."""
    inv = np.array(grid_ob.matrix_world.inverted(), dtype=np.float64)
    homo = np.c_[points_world, np.ones(len(points_world))]
    local = homo @ inv.T
    cell = grid_ob.swell.cell_size
    return np.stack([local[:, 0] / cell, local[:, 1] / cell], axis=1)


def gp_strokes_world(ob, scene) -> list:
    """Every stroke of the current frame of every visible layer, as world-space ``(N, 3)`` arrays."""
    strokes = []
    mw = np.array(ob.matrix_world, dtype=np.float64)
    if ob.type == "GPENCIL":  # 4.2 legacy (not a supported line, kept for older files)
        for layer in ob.data.layers:
            frame = layer.active_frame
            for st in frame.strokes if frame else ():
                co = np.empty(len(st.points) * 3, np.float32)
                st.points.foreach_get("co", co)
                strokes.append(_apply(mw, co.reshape(-1, 3)))
        return strokes
    for layer in ob.data.layers:
        if layer.hide:
            continue
        frame = layer.current_frame()
        if frame is None:
            frame = layer.get_frame_at(scene.frame_current)
        if frame is None:
            continue
        drawing = frame.drawing
        n = len(drawing.attributes["position"].data) if "position" in drawing.attributes else 0
        if n == 0:
            continue
        pos = np.empty(n * 3, np.float32)
        drawing.attributes["position"].data.foreach_get("vector", pos)
        pos = pos.reshape(-1, 3)
        offsets = [o.value for o in drawing.curve_offsets]
        m = mw @ np.array(layer.matrix_local, dtype=np.float64)
        for a, b in zip(offsets[:-1], offsets[1:]):
            strokes.append(_apply(m, pos[a:b]))
    return strokes


def _apply(m, pts):
    homo = np.c_[pts.astype(np.float64), np.ones(len(pts))]
    return (homo @ m.T)[:, :3]


def curve_strokes_world(ob, depsgraph) -> list:
    """The evaluated polyline(s) of a curve object in world space, one per spline."""
    ev = ob.evaluated_get(depsgraph)
    me = ev.to_mesh()
    try:
        n = len(me.vertices)
        co = np.empty(n * 3, np.float32)
        me.vertices.foreach_get("co", co)
        co = co.reshape(-1, 3)
        ed = np.empty(len(me.edges) * 2, np.int32)
        me.edges.foreach_get("vertices", ed)
        ed = ed.reshape(-1, 2)
    finally:
        ev.to_mesh_clear()
    mw = np.array(ob.matrix_world, dtype=np.float64)
    # splits: where consecutive vertices are not joined by an edge
    joined = set(map(tuple, np.sort(ed, axis=1).tolist()))
    strokes, start = [], 0
    for i in range(1, n + 1):
        if i == n or (i - 1, i) not in joined:
            if i - start >= 2:
                strokes.append(_apply(mw, co[start:i]))
            start = i
    return strokes


def target_columns(grid_ob, context) -> np.ndarray:
    """The grid's target as one column per row ``(H,)``, from its settings."""
    s = grid_ob.swell
    shape = (s.rows, s.cols)
    if s.target_source == "FORMULA":
        strokes = formula_strokes(s.formula, shape, column=s.formula_column * (s.cols - 1),
                                              amplitude=s.formula_amplitude * s.cols, periods=s.formula_periods)
        return columns_from_strokes(strokes, shape)
    ob = s.target
    if ob is None:
        raise SwellInputError(f"{grid_ob.name}: no target; draw one (Draw Target Curve) or pick a curve")
    if ob.type in {"GREASEPENCIL", "GPENCIL"}:
        world = gp_strokes_world(ob, context.scene)
    elif ob.type == "CURVE":
        world = curve_strokes_world(ob, context.evaluated_depsgraph_get())
    else:
        raise SwellInputError(f"{ob.name}: the target must be a Grease Pencil or curve object, not {ob.type}")
    if not world:
        raise SwellInputError(f"{ob.name}: the target has no stroke on frame {context.scene.frame_current}")
    cells = [world_to_cells(grid_ob, w) for w in world]
    try:
        return columns_from_strokes(cells, shape)
    except SwellInputError as e:
        raise SwellInputError(f"{ob.name}: {e}") from None


def new_grease_pencil(name: str):
    """A Grease Pencil data-block of the running Blender line (4.5: grease_pencils_v3, 5.x: grease_pencils)."""
    coll = getattr(bpy.data, "grease_pencils_v3", None)  # an empty collection is falsy: test for None
    if coll is None:
        coll = bpy.data.grease_pencils
    return coll.new(name)

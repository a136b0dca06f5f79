"""Helpers shared by the Blender tests."""

import sys

import bpy
import numpy as np


def addon_module(name: str):
    """A module of the installed extension, e.g. ``addon_module("blender.grid")``."""
    return sys.modules[f"bl_ext.user_default.coastal_swell.{name}"]


def evaluated_co(ob, frame: int, subframe: float = 0.0) -> np.ndarray:
    """``(N, 3)`` vertex positions of ``ob`` as evaluated at a scene frame (shape keys, modifiers applied)."""
    bpy.context.scene.frame_set(frame, subframe=subframe)
    ev = ob.evaluated_get(bpy.context.evaluated_depsgraph_get())
    me = ev.to_mesh()
    co = np.empty(len(me.vertices) * 3, np.float32)
    me.vertices.foreach_get("co", co)
    ev.to_mesh_clear()
    return co.reshape(-1, 3)


def evaluated_heights(ob, frame: int, subframe: float = 0.0) -> np.ndarray:
    """``(H, W)`` heights of a swell grid as evaluated at a scene frame."""
    s = ob.swell
    return evaluated_co(ob, frame, subframe)[:, 2].reshape(s.rows, s.cols)


def point_attribute(ob, frame: int, name: str, width: int) -> np.ndarray:
    """A point attribute of ``ob`` as evaluated at a scene frame: ``(N,)`` or ``(N, 3)`` for ``width`` 3."""
    bpy.context.scene.frame_set(frame)
    ev = ob.evaluated_get(bpy.context.evaluated_depsgraph_get())
    attr = ev.data.attributes[name]
    vals = np.empty(len(attr.data) * width, np.float32)
    attr.data.foreach_get("vector" if width == 3 else "value", vals)
    return vals.reshape(-1, width) if width == 3 else vals

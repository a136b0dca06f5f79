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

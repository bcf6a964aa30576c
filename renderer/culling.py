"""Frustum culling: which point sets (bounding boxes, Bezier control nets) lie wholly outside
the view volume. Used by the pipeline for objects and by the Bezier objects for patches."""
from __future__ import annotations

import numpy as np


def outside_frustum(points: np.ndarray, mvp: np.ndarray, reverse_z: bool) -> np.ndarray:
    """True where (..., K, 3) object-space point sets lie wholly outside one clip plane, so nothing
    of their convex hull (a mesh's bounding box, a Bezier patch's control net) can be visible.
    Returns a bool array of shape (...)."""
    points = np.asarray(points, dtype=np.float64)
    return outside_clip(points @ mvp[:, :3].T + mvp[:, 3], reverse_z)


def outside_clip(clip: np.ndarray, reverse_z: bool) -> np.ndarray:
    """outside_frustum of point sets already in clip space, (..., K, 4) -> (...) bool. The six
    comparisons go into one boolean array and are reduced together (reductions over a middle
    axis, or of floats, cost NumPy several times more on arrays this small)."""
    x, y, z, w = clip[..., 0], clip[..., 1], clip[..., 2], clip[..., 3]
    z_low = 0.0 if reverse_z else -1.0                # the [0, 1] clip range of reverse-Z
    beyond = np.empty((6,) + w.shape, dtype=bool)
    np.greater(x, w, out=beyond[0])
    np.less(x, -w, out=beyond[1])
    np.greater(y, w, out=beyond[2])
    np.less(y, -w, out=beyond[3])
    np.greater(z, w, out=beyond[4])
    np.less(z, z_low * w, out=beyond[5])
    return beyond.all(-1).any(0)


_CORNER_IS_MIN = np.array([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)]) == 0


def box_corners(bounds: np.ndarray) -> np.ndarray:
    """The 8 corners (8, 3) of an axis-aligned box given as (2, 3) min, max."""
    return np.where(_CORNER_IS_MIN, bounds[0], bounds[1])


def visible_patches(patches: np.ndarray, mvp: np.ndarray, reverse_z: bool) -> np.ndarray:
    """(N,) bool: patches whose control net is not wholly outside one clip plane (a patch lies in
    the convex hull of its control points, so the others cannot be seen)."""
    return ~outside_frustum(patches.reshape(len(patches), 16, 3), mvp, reverse_z)

"""Frustum culling: which point sets (bounding boxes, Bezier control nets) lie wholly outside
the view volume. Used by the pipeline for objects and by the Bezier objects for patches."""
from __future__ import annotations

import numpy as np


def outside_frustum(points: np.ndarray, mvp: np.ndarray, reverse_z: bool) -> np.ndarray:
    """True where (..., K, 3) object-space point sets lie wholly outside one clip plane, so nothing
    of their convex hull (a mesh's bounding box, a Bezier patch's control net) can be visible.
    Returns a bool array of shape (...)."""
    points = np.asarray(points, dtype=np.float64)
    clip = points @ mvp[:, :3].T + mvp[:, 3]          # (..., K, 4)
    x, y, z, w = np.moveaxis(clip, -1, 0)
    z_low = 0.0 if reverse_z else -1.0                # the [0, 1] clip range of reverse-Z
    return ((x > w).all(-1) | (x < -w).all(-1) | (y > w).all(-1) | (y < -w).all(-1)
            | (z > w).all(-1) | (z < z_low * w).all(-1))


def box_corners(bounds: np.ndarray) -> np.ndarray:
    """The 8 corners (8, 3) of an axis-aligned box given as (2, 3) min, max."""
    index = np.array([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)])
    return np.where(index == 0, bounds[0], bounds[1])


def visible_patches(patches: np.ndarray, mvp: np.ndarray, reverse_z: bool) -> np.ndarray:
    """(N,) bool: patches whose control net is not wholly outside one clip plane (a patch lies in
    the convex hull of its control points, so the others cannot be seen)."""
    return ~outside_frustum(patches.reshape(len(patches), 16, 3), mvp, reverse_z)

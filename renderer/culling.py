"""Frustum culling: which point sets (bounding boxes, Bezier control nets) lie wholly outside
the view volume. Used by the pipeline for objects and by the Bezier objects for patches."""
from __future__ import annotations

import numpy as np


def outside_frustum(points: np.ndarray, mvp: np.ndarray, reverse_z: bool) -> np.ndarray:
    """True where (..., K, 3) object-space point sets lie wholly outside one clip plane, so nothing
    of their convex hull (a mesh's bounding box, a Bezier patch's control net) can be visible.
    Returns a bool array of shape (...)."""
    points = np.asarray(points, dtype=np.float64)
    flat = np.ascontiguousarray(points.reshape(-1, 3).T)
    return outside_clip_rows(clip_rows(flat, mvp), points.shape[-2], reverse_z).reshape(points.shape[:-2])


def clip_rows(points_t: np.ndarray, mvp: np.ndarray) -> np.ndarray:
    """Clip coordinates (4, M) of object-space points given as rows (3, M): x, y, z and w each
    contiguous, so the plane tests below run on whole rows. The same bits as the points as
    (M, 3) times mvp (tested)."""
    return mvp[:, :3] @ points_t + mvp[:, 3:]


def outside_clip_rows(clip: np.ndarray, k: int, reverse_z: bool) -> np.ndarray:
    """outside_frustum of the sets of k consecutive points of clip rows (4, M) -> (M // k,) bool.
    The six comparisons go into one boolean array reduced along its last axis (reductions over
    a middle axis, strided rows, or of floats cost NumPy several times more on arrays this small)."""
    x, y, z, w = clip
    beyond = np.empty((6, clip.shape[1]), dtype=bool)
    np.greater(x, w, out=beyond[0])
    np.less(x, -w, out=beyond[1])
    np.greater(y, w, out=beyond[2])
    np.less(y, -w, out=beyond[3])
    np.greater(z, w, out=beyond[4])
    np.less(z, (0.0 if reverse_z else -1.0) * w, out=beyond[5])   # the [0, 1] clip range of reverse-Z
    return beyond.reshape(6, -1, k).all(-1).any(0)


def box_outside_clip(clip_corners: list, reverse_z: bool) -> bool:
    """outside_frustum of one box given by its corners' clip coordinates as Python floats,
    [[x, y, z, w], ...]: a handful of points, where the float comparisons cost less than
    NumPy's calls (IEEE comparisons alike: NaN compares false in both)."""
    z_low = 0.0 if reverse_z else -1.0
    return (all(x > w for x, _, _, w in clip_corners) or all(x < -w for x, _, _, w in clip_corners)
            or all(y > w for _, y, _, w in clip_corners) or all(y < -w for _, y, _, w in clip_corners)
            or all(z > w for _, _, z, w in clip_corners) or all(z < z_low * w for _, _, z, w in clip_corners))


_CORNER_IS_MIN = np.array([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)]) == 0


def box_corners(bounds: np.ndarray) -> np.ndarray:
    """The 8 corners (8, 3) of an axis-aligned box given as (2, 3) min, max."""
    return np.where(_CORNER_IS_MIN, bounds[0], bounds[1])


def visible_patches(patches: np.ndarray, mvp: np.ndarray, reverse_z: bool) -> np.ndarray:
    """(N,) bool: patches whose control net is not wholly outside one clip plane (a patch lies in
    the convex hull of its control points, so the others cannot be seen)."""
    return ~outside_frustum(patches.reshape(len(patches), 16, 3), mvp, reverse_z)

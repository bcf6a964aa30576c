"""Frustum culling: which point sets (bounding boxes, Bezier control nets) lie wholly outside
the view volume. Used by the pipeline for objects and by the Bezier objects for patches."""
from __future__ import annotations

import math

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


# Rounding allowance of a clip coordinate, per unit of the sum of its terms' magnitudes: a
# 3-term dot plus a constant in float64 is off by at most about 4 ulps of that sum, with or
# without FMA; 32 leaves room for the allowance's own arithmetic.
_CLIP_ROUNDING = 32 * 2.0 ** -52


def box_inside_clip(clip_corners: list, extent: list, mvp_rows: list, reverse_z: bool) -> bool:
    """Whether every point of a box lies inside the clip volume with room for rounding: then
    outside_frustum is False for any set of points in the box, however each point's clip
    coordinates round (a Bezier object in view skips the test of its patches). clip_corners: the
    box's 8 corners in clip space as floats, [[x, y, z, w], ...]; extent: the largest |coordinate|
    of the box per axis; mvp_rows: the matrix as floats. Conservative: a box touching a plane (or
    NaN, inf) is not inside.

    Each plane is a(q) <= 0 (x - w, -x - w, y - w, -y - w, z - w, z_low w - z), linear in q, so
    its largest value over the box is at a corner; a point's computed a and the corners' are
    each within E of the exact ones, E the rounding allowance of the rows involved; so
    a(corner) + 2 E <= 0 at every corner keeps every point's computed a <= 0."""
    x_err, y_err, z_err, w_err = (_CLIP_ROUNDING * (abs(r0) * extent[0] + abs(r1) * extent[1]
                                                    + abs(r2) * extent[2] + abs(r3))
                                  for r0, r1, r2, r3 in mvp_rows)
    x_room, y_room = 2.0 * (x_err + w_err), 2.0 * (y_err + w_err)
    far_room = 2.0 * (z_err + w_err)
    z_low, near_room = (0.0, 2.0 * z_err) if reverse_z else (-1.0, far_room)
    return all(abs(x) + x_room <= w < math.inf and abs(y) + y_room <= w and z + far_room <= w
               and z_low * w + near_room <= z for x, y, z, w in clip_corners)


_CORNER_IS_MIN = np.array([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)]) == 0


def box_corners(bounds: np.ndarray) -> np.ndarray:
    """The 8 corners (8, 3) of an axis-aligned box given as (2, 3) min, max."""
    return np.where(_CORNER_IS_MIN, bounds[0], bounds[1])


def visible_patches(patches: np.ndarray, mvp: np.ndarray, reverse_z: bool,
                    points_t: np.ndarray | None = None) -> np.ndarray:
    """(N,) bool: patches whose control net is not wholly outside one clip plane (a patch lies in
    the convex hull of its control points, so the others cannot be seen). points_t: the control
    points as rows (3, 16 N), as outside_frustum makes them, when kept (camera-free)."""
    if points_t is None:
        return ~outside_frustum(patches.reshape(len(patches), 16, 3), mvp, reverse_z)
    return ~outside_clip_rows(clip_rows(points_t, mvp), 16, reverse_z)

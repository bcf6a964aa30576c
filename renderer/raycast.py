"""Exact ray queries in float64 for the reference renderer: whether a segment or ray from each
shaded point towards a light meets any triangle of the shadow casters (hard shadows).

Triangles go into a bounding volume hierarchy built in NumPy: sorted along a Morton curve of
their centroids, cut into leaves of LEAF triangles, and paired level by level into a balanced
binary tree whose boxes bound their children. A query walks the tree for many rays at once:
its frontier is a set of (ray, node) pairs; each step keeps the pairs whose ray meets the node's
box, opens inner nodes into their two children and tests the leaves' triangles (Moller-Trumbore),
dropping every pair of a ray once it is blocked (any hit ends a shadow ray).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LEAF = 8                  # triangles per leaf
_CHUNK_RAYS = 1 << 14     # rays walked together (bounds the frontier's arrays)
_MORTON_BITS = 10         # per axis: 30-bit codes


@dataclass(frozen=True)
class TriangleTree:
    """A balanced BVH over triangles. Level 0 holds the leaves; level k + 1 pairs level k's nodes
    (2j, 2j + 1) into node j (a lone last node is carried up unpaired). `low`/`high` hold each
    level's boxes, `corners` the triangles in leaf order, `ids` their indices in the input."""
    corners: np.ndarray          # (T', 3, 3) float64, leaf order, padded to whole leaves by repeats
    ids: np.ndarray              # (T',) int64 index of each in the triangles given
    low: tuple[np.ndarray, ...]  # per level, (n_k, 3) box minima
    high: tuple[np.ndarray, ...]  # per level, (n_k, 3) box maxima

    @property
    def depth(self) -> int:
        return len(self.low)


def _spread(x: np.ndarray) -> np.ndarray:
    """Each of the low 10 bits of x moved to every third bit (for 30-bit Morton codes)."""
    x = x.astype(np.uint64) & np.uint64(0x3FF)
    for shift, mask in ((16, 0x30000FF), (8, 0x300F00F), (4, 0x30C30C3), (2, 0x9249249)):
        x = (x | (x << np.uint64(shift))) & np.uint64(mask)
    return x


def build(corners: np.ndarray) -> TriangleTree:
    """The tree over (T, 3, 3) triangle corners (T >= 1), float64."""
    corners = np.asarray(corners, dtype=np.float64)
    if corners.ndim != 3 or corners.shape[1:] != (3, 3) or not len(corners):
        raise ValueError(f"corners: expected (T, 3, 3) with T >= 1, got {corners.shape}")
    centroid = corners.mean(axis=1)
    lo, hi = centroid.min(axis=0), centroid.max(axis=0)
    cells = (1 << _MORTON_BITS) - 1
    grid = np.floor((centroid - lo) / np.where(hi > lo, hi - lo, 1.0) * cells)
    code = _spread(grid[:, 0]) << np.uint64(2) | _spread(grid[:, 1]) << np.uint64(1) | _spread(grid[:, 2])
    order = np.argsort(code, kind="stable")
    pad = -len(order) % LEAF
    if pad:                                        # whole leaves: repeat the last triangle
        order = np.concatenate([order, np.full(pad, order[-1])])
    leaf_corners = corners[order]
    boxes = leaf_corners.reshape(-1, LEAF * 3, 3)
    low, high = [boxes.min(axis=1)], [boxes.max(axis=1)]
    while len(low[-1]) > 1:
        a, b = low[-1], high[-1]
        odd = len(a) % 2
        pairs = len(a) // 2
        new_low = np.minimum(a[0:2 * pairs:2], a[1:2 * pairs:2])
        new_high = np.maximum(b[0:2 * pairs:2], b[1:2 * pairs:2])
        if odd:
            new_low, new_high = np.vstack([new_low, a[-1:]]), np.vstack([new_high, b[-1:]])
        low.append(new_low)
        high.append(new_high)
    return TriangleTree(leaf_corners, order.astype(np.int64), tuple(low), tuple(high))


def _meets_box(origin, inverse, t_min, t_max, low, high) -> np.ndarray:
    """Slab test of rays (origin + t d, 1/d given) against boxes, for t in [t_min, t_max]."""
    with np.errstate(invalid="ignore"):
        t0 = (low - origin) * inverse
        t1 = (high - origin) * inverse
    near = np.nanmax(np.minimum(t0, t1), axis=1)   # a 0 * inf (on a slab's plane) counts as inside
    far = np.nanmin(np.maximum(t0, t1), axis=1)
    return np.maximum(near, t_min) <= np.minimum(far, t_max)


def _meets_triangle(origin, direction, t_min, t_max, corners) -> np.ndarray:
    """Moller-Trumbore: rays meet triangles (F, 3, 3) at a t in (t_min, t_max), edges included."""
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    e1, e2 = b - a, c - a
    p = np.cross(direction, e2)
    det = np.einsum("ij,ij->i", e1, p)
    ok = det != 0.0
    inv = np.divide(1.0, det, out=np.zeros_like(det), where=ok)
    s = origin - a
    u = np.einsum("ij,ij->i", s, p) * inv
    q = np.cross(s, e1)
    v = np.einsum("ij,ij->i", direction, q) * inv
    t = np.einsum("ij,ij->i", e2, q) * inv
    return ok & (u >= 0.0) & (v >= 0.0) & (u + v <= 1.0) & (t > t_min) & (t < t_max)


def blocked(tree: TriangleTree, origin: np.ndarray, direction: np.ndarray, t_min: np.ndarray | float,
            t_max: np.ndarray | float, skip: np.ndarray | None = None) -> np.ndarray:
    """(R,) bool: ray r = origin[r] + t direction[r] meets a triangle of the tree at some t in
    (t_min, t_max) (an open interval; t_max may be inf). skip: (R,) index of a triangle (in the
    triangles given to build, -1 for none) that ray r ignores, its own surface's."""
    origin = np.asarray(origin, dtype=np.float64)
    direction = np.asarray(direction, dtype=np.float64)
    count = len(origin)
    t_min = np.broadcast_to(np.asarray(t_min, dtype=np.float64), (count,))
    t_max = np.broadcast_to(np.asarray(t_max, dtype=np.float64), (count,))
    skip = np.full(count, -1, dtype=np.int64) if skip is None else np.asarray(skip, dtype=np.int64)
    result = np.zeros(count, dtype=bool)
    with np.errstate(divide="ignore"):
        inverse = 1.0 / direction
    for start in range(0, count, _CHUNK_RAYS):
        part = slice(start, start + _CHUNK_RAYS)
        result[part] = _walk(tree, origin[part], direction[part], inverse[part], t_min[part], t_max[part], skip[part])
    return result


def _walk(tree, origin, direction, inverse, t_min, t_max, skip) -> np.ndarray:
    hit = np.zeros(len(origin), dtype=bool)
    rays = np.arange(len(origin))
    nodes = np.zeros(len(origin), dtype=np.int64)
    for level in range(tree.depth - 1, -1, -1):
        low, high = tree.low[level][nodes], tree.high[level][nodes]
        keep = _meets_box(origin[rays], inverse[rays], t_min[rays], t_max[rays], low, high)
        rays, nodes = rays[keep], nodes[keep]
        if level == 0:
            break
        below = len(tree.low[level - 1])            # open each node into the children it has
        children = np.stack([2 * nodes, 2 * nodes + 1], axis=1).reshape(-1)
        rays = np.repeat(rays, 2)
        real = children < below
        rays, nodes = rays[real], children[real]
        if not len(rays):
            return hit
    for k in range(LEAF):                          # the leaves' triangles, one slot at a time
        live = ~hit[rays]
        rays, nodes = rays[live], nodes[live]
        if not len(rays):
            break
        triangle = nodes * LEAF + k
        own = tree.ids[triangle] == skip[rays]
        meets = _meets_triangle(origin[rays], direction[rays], t_min[rays], t_max[rays],
                                tree.corners[triangle]) & ~own
        hit[rays[meets]] = True
    return hit

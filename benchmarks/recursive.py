"""The seed's recursive de Casteljau tessellation, kept only to compare with renderer.tessellate.

`tessellate_recursive` splits every patch into quadrants `depth` times and draws each leaf's
corner quad as two triangles (unwelded); docs/benchmarks.md times it against the grid path.
"""
from __future__ import annotations

import numpy as np

from renderer.bezier import _check_patches, split_patch


def tessellate_recursive(patches, depth: int) -> tuple[np.ndarray, np.ndarray]:
    """The seed's divide_patch: split every patch recursively `depth` times, then draw each
    leaf's corner quad as two triangles. For comparison with tessellate (same grid points).

    Recursion over quadrants, each call vectorized over all patches. Returns
    (triangles (N * 2 * 4**depth, 3, 3) float64, counter-clockwise in (u, v),
     corners (N, 2**depth + 1, 2**depth + 1, 3) float64: the leaf corners on the grid).
    """
    P = _check_patches(patches)
    if int(depth) != depth or depth < 0:
        raise ValueError(f"depth: must be an integer >= 0, got {depth!r}")
    side = 2 ** int(depth)
    corners = np.empty((P.shape[0], side + 1, side + 1, 3))
    leaves = []

    def divide(Q, level, a0, b0):
        if level == 0:
            # draw_patch: the leaf's corners are points of the surface.
            corners[:, a0, b0] = Q[:, 0, 0]
            corners[:, a0 + 1, b0] = Q[:, 3, 0]
            corners[:, a0 + 1, b0 + 1] = Q[:, 3, 3]
            corners[:, a0, b0 + 1] = Q[:, 0, 3]
            leaves.append(np.stack([Q[:, 0, 0], Q[:, 3, 0], Q[:, 3, 3],
                                    Q[:, 0, 0], Q[:, 3, 3], Q[:, 0, 3]], axis=1))
            return
        sub = split_patch(Q)
        half = 2 ** (level - 1)
        for a in (0, 1):
            for b in (0, 1):
                divide(sub[:, a, b], level - 1, a0 + a * half, b0 + b * half)

    divide(P, int(depth), 0, 0)
    tris = np.concatenate(leaves, axis=1).reshape(-1, 3, 3)
    return tris, corners

"""The reference's exact ray queries (renderer.raycast) against brute force over every triangle,
and the closed-form cases: a segment that stops short, a ray's own triangle skipped, edges."""
from __future__ import annotations

import numpy as np
import pytest

from renderer import raycast


def brute(corners, origin, direction, t_min, t_max, skip=None):
    hits = np.zeros(len(origin), dtype=bool)
    for r in range(len(origin)):
        n = len(corners)
        meets = raycast._meets_triangle(np.repeat(origin[r:r + 1], n, 0), np.repeat(direction[r:r + 1], n, 0),
                                        t_min, t_max[r], corners)
        if skip is not None and skip[r] >= 0:
            meets[skip[r]] = False
        hits[r] = meets.any()
    return hits


@pytest.mark.parametrize("count", [1, 7, 8, 9, 500])
def test_the_tree_agrees_with_every_triangle_tested(count):
    rng = np.random.default_rng(count)
    corners = rng.uniform(-1, 1, (count, 1, 3)) + rng.normal(scale=0.2, size=(count, 3, 3))
    tree = raycast.build(corners)
    origin = rng.uniform(-1.5, 1.5, (400, 3))
    direction = rng.normal(size=(400, 3))
    t_max = np.where(rng.random(400) < 0.5, np.inf, rng.uniform(0.1, 3.0, 400))
    skip = rng.integers(-1, count, 400)
    got = raycast.blocked(tree, origin, direction, 1e-12, t_max, skip)
    assert np.array_equal(got, brute(corners, origin, direction, 1e-12, t_max, skip))
    assert 0 < got.sum() < 400 or count == 1


def test_segments_stop_short_and_own_triangles_are_skipped():
    square = np.array([[[-1, -1, 0], [1, -1, 0], [1, 1, 0]], [[-1, -1, 0], [1, 1, 0], [-1, 1, 0]]], float)
    tree = raycast.build(square)
    origin = np.array([[0.2, 0.3, -1.0]] * 4)
    direction = np.array([[0, 0, 1.0]] * 4)
    # reaches the plane at t = 1: blocked beyond it, not before; the far side of an edge counts
    got = raycast.blocked(tree, origin, direction, 0.0, np.array([0.999, 1.001, np.inf, np.inf]),
                          skip=np.array([-1, -1, -1, 1]))
    # (0.2, 0.3) lies above the diagonal, in triangle 1 only: skipping it leaves nothing in the way
    assert got.tolist() == [False, True, True, False]
    on_edge = raycast.blocked(tree, np.array([[0.5, 0.5, -1.0]]), np.array([[0, 0, 1.0]]), 0.0, np.inf)
    assert on_edge.tolist() == [True]                  # the shared diagonal belongs to both
    assert raycast.blocked(tree, origin[:1], -direction[:1], 0.0, np.inf).tolist() == [False]   # away from it


def test_bad_corners_are_refused():
    with pytest.raises(ValueError, match="corners"):
        raycast.build(np.zeros((0, 3, 3)))

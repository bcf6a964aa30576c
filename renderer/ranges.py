"""The number ranges the float32 GPU pipeline carries, checked wherever a number comes in.

The GPU computes in float32 (max 3.4e38): lengths are squared in the shader and colours
are multiplied by colours and by 1 / attenuation, so each kind of number gets a range
whose products stay finite. docs/scene-format.md lists them.
"""
from __future__ import annotations

import numpy as np

COORD_MAX = 1e15          # |coordinate|: positions, vertices, control points, translate, near, far
                          # (a distance squared, times attenuation c <= 1e6, stays below 1e38)
SIZE_MIN = 1e-15          # smallest |scale factor| and perspective near plane (1 / size <= 1e15)
SCALE_RATIO_MAX = 1e11    # largest / smallest |scale factor|; inside normal_matrix's 1e12 singular limit
COLOUR_MAX = 1e6          # colour components (light colour x material colour <= 1e12)
ATTENUATION_MAX = 1e6     # each attenuation coefficient a, b, c
ATTENUATION_MIN_A = 1e-6  # the constant term a: 1 / attenuation <= 1e6
EXPONENT_MAX = 1e6        # shininess and spot exponent


def largest_magnitude(values) -> float:
    """max |x| over an array, 0.0 for an empty one (float64, never warns)."""
    values = np.asarray(values, dtype=np.float64)
    return float(np.max(np.abs(values))) if values.size else 0.0

"""The number ranges the float32 GPU pipeline carries, checked wherever a number comes in.

The GPU computes in float32 (max 3.4e38). Positions and matrices are checked against that
range when a frame is prepared (prepare.py); the ranges here keep the shader's products
finite: colours are multiplied by colours and by 1 / attenuation, so an inf times a zero
(a NaN pixel the reference never makes) cannot occur. docs/scene-format.md lists them.
"""
from __future__ import annotations

import numpy as np

FLOAT32_MAX = float(np.finfo(np.float32).max)
COORD_MAX = FLOAT32_MAX   # |coordinate| of a mesh vertex or .bpt control point (stored as float32)
SIZE_MIN = 1e-15          # smallest |scale factor| and perspective near plane (1 / size <= 1e15)
SCALE_RATIO_MAX = 1e11    # largest / smallest |scale factor|; inside normal_matrix's 1e12 singular limit
COLOUR_MAX = 1e6          # colour components: light colour x material colour <= 1e12
ATTENUATION_MIN_A = 1e-20  # the constant term a: 1 / attenuation <= 1e20, so a lit colour <= 1e32
                           # (b and c only shrink the factor: a far light's d (b + c d) = inf gives 0)
EXPONENT_MAX = 1e6        # shininess and spot exponent


def largest_magnitude(values) -> float:
    """max |x| over an array, 0.0 for an empty one, NaN if it holds one (never warns). Taken as
    max(max x, -min x) in the array's own float type (exact): no float64 copy and no array of
    |x|, which for a large mesh file's first frame cost more than the maximum (fresh pages)."""
    values = np.asarray(values)
    if not values.size:
        return 0.0
    if values.dtype.kind != "f":
        values = values.astype(np.float64)
    high, low = float(values.max()), float(values.min())
    return high if high != high else low if low != low else max(high, -low) + 0.0   # + 0.0: no -0.0

"""Image-space masks shared by the comparison and the reference: 3x3 dilation, the band along a
coverage boundary, and the pixels next to a change of label (visible object)."""
from __future__ import annotations

import numpy as np


def dilate3x3(mask: np.ndarray) -> np.ndarray:
    """True where the 3 x 3 neighbourhood holds a True; the border replicates outwards,
    so the image edge itself never looks like a coverage boundary."""
    h, w = mask.shape
    padded = np.pad(mask, 1, mode="edge")
    out = np.zeros_like(mask)
    for dy in range(3):
        for dx in range(3):
            out |= padded[dy:dy + h, dx:dx + w]
    return out


def edge_band(covered: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels within one pixel (8-neighbourhood) of a coverage boundary,
    i.e. whose 3 x 3 neighbourhood holds both covered and uncovered pixels."""
    return dilate3x3(covered) & dilate3x3(~covered)


def label_changes(labels: np.ndarray) -> np.ndarray:
    """True where the 3x3 neighbourhood holds a label different from the pixel's own."""
    h, w = labels.shape
    padded = np.pad(labels, 1, mode="edge")
    out = np.zeros(labels.shape, dtype=bool)
    for dy in range(3):
        for dx in range(3):
            out |= padded[dy:dy + h, dx:dx + w] != labels
    return out

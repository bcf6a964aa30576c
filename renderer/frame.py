"""The Frame: the outputs asked for, as NumPy arrays, and where they came from.

Images are (H, W, 4) uint8 with row 0 at the top; every other output (renderer.outputs) is
None unless asked for. renderer.files writes them to files.
"""
from __future__ import annotations

import io
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .files import encode_image, save_image


@dataclass
class Frame:
    """One rendered image and the outputs asked for with it (renderer.outputs), as NumPy arrays
    with row 0 at the top; `save(path)` writes the colour image."""
    color: np.ndarray                      # (H, W, 4) uint8, row 0 = top
    depth: np.ndarray | None = None        # (H, W) float32 window depth, or None
    linear_depth: np.ndarray | None = None # (H, W) float32 distance along the view axis, -z_eye (inf on background), or None
    normal: np.ndarray | None = None       # (H, W, 3) float32 world-space unit normals (0 on background), or None
    object_id: np.ndarray | None = None    # (H, W) int32: k + 1 where scene.objects[k] is seen, 0 on background
    gl_renderer: str = ""                  # GL_RENDERER of the context that made it
    projection: np.ndarray = field(default_factory=lambda: np.eye(4))  # (4, 4) float64
    reverse_z: bool = False                # depth is 1 at near, 0 at far (cleared to 0) instead of GL's [0, 1]
    edge_mask: np.ndarray | None = None    # (H, W) bool, reference only: pixels within 1 px of a silhouette

    @property
    def width(self) -> int:
        return int(self.color.shape[1])

    @property
    def height(self) -> int:
        return int(self.color.shape[0])

    def save(self, path: str | os.PathLike) -> Path:
        """Write the colour image in the format its extension names (formats.IMAGE_FORMATS); atomically."""
        return save_image(self.color, path)

    def _repr_png_(self) -> bytes:
        """The colour image as PNG bytes: Jupyter shows a Frame as its picture."""
        buffer = io.BytesIO()
        encode_image(self.color, buffer, "PNG")
        return buffer.getvalue()


def linear_depth_from(depth: np.ndarray, projection: np.ndarray, reverse_z: bool) -> np.ndarray:
    """Distance along the view axis (eye-space -z), (H, W) float32, from read-back window depth;
    inf where nothing was drawn (the cleared depth). The "linear_depth" output, on every backend.

    Inverts the projection's depth rows, so it holds for perspective, frustum and ortho alike:
    z_ndc = (P22 z_e + P23) / (P32 z_e + P33) solved for z_e, in float64.
    """
    d = np.asarray(depth, dtype=np.float64)
    P = projection
    if reverse_z:
        background = d <= 0.0
        z_ndc = d                          # [0, 1] clip range (glClipControl ZERO_TO_ONE)
    else:
        background = d >= 1.0
        z_ndc = 2.0 * d - 1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        z_eye = (P[2, 3] - z_ndc * P[3, 3]) / (z_ndc * P[3, 2] - P[2, 2])
    dist = -z_eye
    dist[background] = np.inf
    return dist.astype(np.float32)

"""The Frame: what one render returns (colour, optional depth, provenance).

Images are (H, W, 4) uint8 with row 0 at the top; depth is window depth in
[0, 1] as float32, read back only when asked for.
"""
from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass
class Frame:
    color: np.ndarray                      # (H, W, 4) uint8, row 0 = top
    depth: np.ndarray | None = None        # (H, W) float32 window depth, or None
    gl_renderer: str = ""                  # GL_RENDERER of the context that made it
    projection: np.ndarray = field(default_factory=lambda: np.eye(4))  # (4, 4) float64
    reverse_z: bool = False                # depth holds n/z (cleared to 0) instead of [0,1] GL depth
    edge_mask: np.ndarray | None = None    # (H, W) bool, reference only: pixels within 1 px of a silhouette

    @property
    def width(self) -> int:
        return int(self.color.shape[1])

    @property
    def height(self) -> int:
        return int(self.color.shape[0])

    def linear_depth(self) -> np.ndarray:
        """Eye-space distance along the view axis, (H, W) float64; inf where nothing was drawn.

        Inverts the projection's depth rows, so it holds for perspective, frustum and
        ortho alike: z_ndc = (P22 z_e + P23) / (P32 z_e + P33) solved for z_e.
        """
        if self.depth is None:
            raise ValueError("depth: this frame was rendered without depth=True")
        d = self.depth.astype(np.float64)
        P = self.projection
        if self.reverse_z:
            background = d <= 0.0
            z_ndc = d                      # [0, 1] clip range (glClipControl ZERO_TO_ONE)
        else:
            background = d >= 1.0
            z_ndc = 2.0 * d - 1.0
        with np.errstate(divide="ignore", invalid="ignore"):
            z_eye = (P[2, 3] - z_ndc * P[3, 3]) / (z_ndc * P[3, 2] - P[2, 2])
        dist = -z_eye
        dist[background] = np.inf
        return dist

    def save(self, path: str | os.PathLike) -> Path:
        """Write the colour image as PNG; never leaves a half-written file at `path`."""
        return save_png(self.color, path)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: str | os.PathLike, write) -> Path:
    """Call write(binary_file) on a temporary file beside `path`, then rename it over `path`.

    A reader never sees a half-written file, and a failed write leaves `path` untouched.
    The file gets the usual permissions (0666 less the umask), not mkstemp's 0600.
    """
    path = Path(path)
    directory = path.parent if str(path.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=directory)
    try:
        with os.fdopen(fd, "wb") as handle:
            write(handle)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def save_png(image: np.ndarray, path: str | os.PathLike) -> Path:
    """Write an (H, W, 3|4) uint8 image to `path` atomically (temporary file, then rename)."""
    from PIL import Image

    image = np.ascontiguousarray(image)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] not in (3, 4):
        raise ValueError(f"image: expected (H, W, 3|4) uint8, got {image.shape} {image.dtype}")
    mode = "RGBA" if image.shape[2] == 4 else "RGB"
    return atomic_write(path, lambda handle: Image.fromarray(image, mode).save(handle, format="PNG"))


def load_png(path: str | os.PathLike) -> np.ndarray:
    """Read a PNG as (H, W, 4) uint8 (RGB images get alpha 255)."""
    from PIL import Image

    with Image.open(path) as img:
        return np.asarray(img.convert("RGBA")).copy()

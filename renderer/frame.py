"""The Frame: what one render returns (the outputs asked for, provenance), and how its arrays
are written: PNG (colour, normals as n * 0.5 + 0.5, 16-bit object IDs) or .npy, atomically.

Images are (H, W, 4) uint8 with row 0 at the top; every other output (renderer.outputs) is
None unless asked for.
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
    linear_depth: np.ndarray | None = None # (H, W) float32 eye-space distance (inf on background), or None
    normal: np.ndarray | None = None       # (H, W, 3) float32 world-space unit normals (0 on background), or None
    object_id: np.ndarray | None = None    # (H, W) int32: k + 1 where scene.objects[k] is seen, 0 on background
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

    def save(self, path: str | os.PathLike) -> Path:
        """Write the colour image as PNG; never leaves a half-written file at `path`."""
        return save_png(self.color, path)

    def _repr_png_(self) -> bytes:
        """The colour image as PNG bytes: Jupyter shows a Frame as its picture."""
        return png_bytes(self.color)


def linear_depth_from(depth: np.ndarray, projection: np.ndarray, reverse_z: bool) -> np.ndarray:
    """Eye-space distance along the view axis, (H, W) float32, from read-back window depth;
    inf where nothing was drawn (the cleared depth).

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


def png_bytes(image: np.ndarray) -> bytes:
    """An (H, W, 3|4) uint8 image as PNG file bytes."""
    import io

    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image), "RGBA" if image.shape[2] == 4 else "RGB").save(buffer, format="PNG")
    return buffer.getvalue()


def normal_image(normal: np.ndarray) -> np.ndarray:
    """World-space normals (H, W, 3) as an 8-bit RGB image: round((n * 0.5 + 0.5) * 255), so a
    component of -1 is 0, 0 is 128 (the background's (0, 0, 0) is (128, 128, 128)) and 1 is 255."""
    return np.rint(np.clip(np.asarray(normal, np.float64) * 0.5 + 0.5, 0.0, 1.0) * 255.0).astype(np.uint8)


def save_npy(array: np.ndarray, path: str | os.PathLike) -> Path:
    """Write an array as .npy atomically (its dtype kept: float32 normals and depth)."""
    return atomic_write(path, lambda handle: np.save(handle, array))


def save_id_png(object_id: np.ndarray, path: str | os.PathLike) -> Path:
    """Write (H, W) object IDs as a 16-bit greyscale PNG (Pillow mode "I;16"), atomically."""
    from PIL import Image

    ids = np.asarray(object_id)
    if ids.ndim != 2 or (ids.size and (ids.min() < 0 or ids.max() > 0xFFFF)):
        raise ValueError(f"object_id: expected (H, W) values in [0, 65535] for a 16-bit PNG, "
                         f"got shape {ids.shape} range [{ids.min() if ids.size else 0}, {ids.max() if ids.size else 0}]")
    image = Image.fromarray(np.ascontiguousarray(ids.astype("<u2")))   # uint16: mode "I;16"
    return atomic_write(path, lambda handle: image.save(handle, format="PNG"))


# How `save_output` writes each output, by file suffix.
OUTPUT_FILES = {
    "color": {".png": lambda frame, path: save_png(frame.color, path)},
    "depth": {".npy": lambda frame, path: save_npy(frame.depth, path)},
    "linear_depth": {".npy": lambda frame, path: save_npy(frame.linear_depth, path)},
    "normal": {".png": lambda frame, path: save_png(normal_image(frame.normal), path),
               ".npy": lambda frame, path: save_npy(frame.normal, path)},
    "object_id": {".png": lambda frame, path: save_id_png(frame.object_id, path),
                  ".npy": lambda frame, path: save_npy(frame.object_id, path)},
}


def output_suffix_error(name: str, path: str | os.PathLike) -> str | None:
    """Why `path` cannot hold output `name` (its suffix is not one OUTPUT_FILES writes), or None."""
    suffixes = OUTPUT_FILES[name]
    if Path(path).suffix.lower() in suffixes:
        return None
    return f"expected a {' or '.join(suffixes)} file for {name}, got {str(path)!r}"


def save_output(frame: "Frame", name: str, path: str | os.PathLike) -> Path:
    """Write one output of `frame` to `path` in the format its suffix names (OUTPUT_FILES), atomically."""
    error = output_suffix_error(name, path)
    if error:
        raise ValueError(error)
    if getattr(frame, name) is None:
        raise ValueError(f"{name}: this frame was rendered without it (outputs=...)")
    return OUTPUT_FILES[name][Path(path).suffix.lower()](frame, path)


def load_png(path: str | os.PathLike) -> np.ndarray:
    """Read a PNG as (H, W, 4) uint8 (RGB images get alpha 255)."""
    from PIL import Image

    with Image.open(path) as img:
        return np.asarray(img.convert("RGBA")).copy()

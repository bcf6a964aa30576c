"""Every size limit of the renderer, in one place, each with the reason for its value.

Limits are checked from the numbers (counts, file sizes, image sizes) before anything is
allocated, and a value beyond one is a one-line SceneError or RendererError naming the field
and the limit (the command line exits 2). docs/scene-format.md ("Limits") lists them all.
"""
from __future__ import annotations

import os

from .errors import RendererError, SceneError

__all__ = [
    "MAX_BPT_FILE_BYTES", "MAX_IMAGE_SAMPLES", "MAX_MESH_FILE_BYTES", "MAX_OBJECTS",
    "MAX_PATCH_SEGMENTS", "MAX_SCENE_FILE_BYTES", "MAX_SPHERE_SEGMENTS", "MAX_TRIANGLES",
    "check_count", "check_file_size", "check_gpu_image_size", "check_image_size", "check_triangles",
]

# Triangles drawn in one frame. 2**22 = 4,194,304 is the teapot's 32 patches at
# MAX_PATCH_SEGMENTS (32 x 256 x 256 x 2) and a 2048-segment sphere; tessellating that many
# peaks at about 1 GB of memory (the teapot at 600 segments, 23 million triangles, used 6.1 GB).
MAX_TRIANGLES = 2 ** 22

# Segments along each side of one Bezier patch (`subdivisions`, and the finest grid a tolerance
# may ask for): at 256 a patch is 131,072 triangles, far below a pixel on any image the
# renderer can make, and the teapot stays within MAX_TRIANGLES.
MAX_PATCH_SEGMENTS = 256

# Segments around the built-in sphere (`segments`): 2048 gives 4,190,208 triangles, the most
# that fits in MAX_TRIANGLES (a sphere has about segments**2 triangles).
MAX_SPHERE_SEGMENTS = 2048

# Objects in one scene: each is a draw call and about 0.1 ms of Python preparation, so
# 10,000 objects prepare in about a second; a million ran for minutes.
MAX_OBJECTS = 10_000

# Scene (TOML) files: 10,000 objects of a few hundred bytes each fit in well under 16 MiB, and
# Python's TOML parser reads that much in a few seconds.
MAX_SCENE_FILE_BYTES = 16 * 2 ** 20

# Mesh files, checked before trimesh reads them: MAX_TRIANGLES triangles take about 200 MB as
# binary STL (50 bytes a triangle) or OBJ text, so 256 MiB admits any mesh the frame can draw.
MAX_MESH_FILE_BYTES = 256 * 2 ** 20

# .bpt patch files: one patch is 17 lines, about 500 bytes, so 16 MiB holds some 30,000 patches
# (the teapot has 32); the pure-Python reader takes a few seconds for that much.
MAX_BPT_FILE_BYTES = 16 * 2 ** 20

# width x height x samples of one image: 2**26 (8192 x 8192, or 4096 x 4096 with 4 samples).
# Each sample costs 8 bytes of framebuffer (RGBA8 + 32-bit depth) and each pixel another 8 to
# 16 bytes of read-back and resolve, so the largest image takes about 1.5 GB.
MAX_IMAGE_SAMPLES = 2 ** 26


def check_count(field: str, count: int, limit: int, what: str, name: str) -> None:
    """SceneError if `count` (of `what`) exceeds `limit` (the constant called `name`)."""
    if count > limit:
        raise SceneError(f"{field}: {count} {what} exceed the limit of {limit} ({name})")


def check_triangles(field: str, count: int) -> None:
    """SceneError if `count` triangles (of one object, or a frame so far) exceed MAX_TRIANGLES.
    Call it with the count computed from the grid or file header, before building the mesh."""
    if count > MAX_TRIANGLES:
        raise SceneError(f"{field}: {count} triangles exceed the limit of {MAX_TRIANGLES} "
                         f"triangles per frame (MAX_TRIANGLES)")


def check_file_size(field: str, path: str | os.PathLike, limit: int, kind: str) -> None:
    """SceneError if the file at `path` is larger than `limit` bytes (checked before reading it).
    OSError from stat (a missing file) passes through for the caller to report."""
    size = os.stat(path).st_size
    if size > limit:
        raise SceneError(f"{field}: the {kind} file is {size} bytes, more than the limit of "
                         f"{limit} bytes ({limit / 2 ** 20:g} MiB)")


def check_image_size(width: int, height: int, samples: int = 1) -> None:
    """RendererError if width x height x samples exceeds MAX_IMAGE_SAMPLES (before any GL call)."""
    total = width * height * samples
    if total > MAX_IMAGE_SAMPLES:
        field, shown = "width x height", f"{width} x {height}"
        if samples > 1:
            field, shown = field + " x samples", f"{shown} x {samples}"
        raise RendererError(f"{field}: {shown} = {total} exceeds the limit of {MAX_IMAGE_SAMPLES} "
                            f"pixel samples per image (MAX_IMAGE_SAMPLES)")


def check_gpu_image_size(width: int, height: int, gl_info: dict, gl_renderer: str) -> None:
    """RendererError if the image is larger than the context's GL_MAX_RENDERBUFFER_SIZE or
    GL_MAX_VIEWPORT_DIMS (the framebuffer could not be complete); gl_info is ModernGL's ctx.info."""
    renderbuffer = int(gl_info["GL_MAX_RENDERBUFFER_SIZE"])
    viewport = tuple(int(v) for v in gl_info["GL_MAX_VIEWPORT_DIMS"])
    for name, value, axis in (("width", width, 0), ("height", height, 1)):
        maximum = min(renderbuffer, viewport[axis])
        if value > maximum:
            which = "GL_MAX_RENDERBUFFER_SIZE" if renderbuffer <= viewport[axis] else "GL_MAX_VIEWPORT_DIMS"
            raise RendererError(f"{name}: {value} exceeds this GPU's maximum of {maximum} "
                                f"({which} of {gl_renderer})")

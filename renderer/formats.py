"""Every file format by extension, in one place: the mesh and patch files a scene reads and the
image, animation and output files a render writes. The command (its checks and help), the API
(renderer.files, renderer.animation, scene validation) and batches read these tables.
"""
from __future__ import annotations

import os

MESH_EXTENSIONS = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf")   # what mesh_files reads
BEZIER_EXTENSIONS = (".bpt",)
# Extension -> Pillow format of a colour image. JPEG has no alpha channel: it is dropped there.
IMAGE_FORMATS = {".png": "PNG", ".jpg": "JPEG", ".jpeg": "JPEG", ".webp": "WEBP", ".tif": "TIFF", ".tiff": "TIFF"}
# Extension -> an animation's format (renderer.animation); MP4 needs the video extra.
ANIMATION_FORMATS = {".gif": "GIF", ".png": "APNG", ".webp": "WebP", ".mp4": "MP4"}
# Each output other than colour (renderer.outputs): what its file is, and its encoding by
# extension (renderer.files.ENCODERS); "-" (standard output) writes the first.
OUTPUT_FORMATS = {
    "depth": ("a NumPy .npy file", {".npy": "npy"}),
    "linear_depth": ("a NumPy .npy file", {".npy": "npy"}),
    "normal": ("a PNG (n * 0.5 + 0.5, 8 bits) or a NumPy .npy file", {".png": "normal png", ".npy": "npy"}),
    "object_id": ("a 16-bit PNG or a NumPy .npy file", {".png": "16-bit png", ".npy": "npy"}),
}


def extension(path: str | os.PathLike) -> str:
    """The file name's extension, lower case ("" without one)."""
    return os.path.splitext(os.fspath(path))[1].lower()


def is_mesh_file(source) -> bool:
    """A str or path whose extension is one of the mesh formats."""
    return isinstance(source, (str, os.PathLike)) and extension(source) in MESH_EXTENSIONS


def listed(extensions, sep: str = " ") -> str:
    """The extensions for a help text: '.obj .stl ...'."""
    return sep.join(extensions)

"""Mesh files and the images of scene materials, read from disk.

OBJ (with its MTL material libraries), PLY, STL, OFF, glTF and GLB are read by the renderer's
own readers (obj_files, plain_mesh_files, gltf_files; trimesh is never imported for a file) into
a MeshFile: the renderer.Mesh of the file with what reading found, the warnings of a file that is
imperfect but usable (a missing material library or texture: the default in its place) and every
file read, which the caches key the mesh by (`unchanged`). Counts and sizes are checked before
anything is built (limits.py); values against the float32 ranges (ranges.py).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from . import geometry, limits
from .errors import SceneError, warn
from .inputs import MeshFileError, NoTriangles, file_stamp, read_stamped, show_path
from .mesh import MeshArrays, build_mesh
from .named_files import NamedFiles
from .ranges import COORD_MAX, largest_magnitude

__all__ = ["MeshFile", "load_geometry", "load_mesh_file", "load_texture", "unchanged"]


class MeshFile(geometry.Mesh):
    """A mesh file's renderer.Mesh, with (neither is part of its content key):
    warnings: one line each of what could not be used as the file gives it, without the field;
    files: (path, inputs.file_stamp) of the mesh file and of every file it named, as they were
    when read (None: not there); lights: a glTF's KHR_lights_punctual lights in the file's space
    (gltf_files._Document.punctual_lights), () for other files."""

    __slots__ = ("warnings", "files", "lights")


def _reader(suffix: str):
    """The reader of an extension (formats.MESH_EXTENSIONS), its module imported when first used."""
    if suffix == ".obj":
        from .obj_files import read_obj

        return read_obj
    if suffix in (".gltf", ".glb"):
        from . import gltf_files

        return gltf_files.read_gltf if suffix == ".gltf" else gltf_files.read_glb
    from . import plain_mesh_files

    return {".ply": plain_mesh_files.read_ply, ".stl": plain_mesh_files.read_stl,
            ".off": plain_mesh_files.read_off}[suffix]


def load_geometry(path: str | Path, field_path: str = "mesh") -> MeshFile:
    """A mesh file as a MeshFile: positions, faces, the file's normals, vertex colours, texture
    coordinates and materials where it has them, the nodes of a glTF scene with their transforms.
    The file must be a regular file of at most MAX_MESH_FILE_BYTES; the files it names are read
    only from inside its own folder tree (named_files). A SceneError naming field_path for a fault
    of the file; what it names but cannot be used is in the result's warnings."""
    path = Path(path)
    shown = repr(show_path(path))
    data, stamp = read_stamped(path, field_path, limit=(limits.MAX_MESH_FILE_BYTES, "mesh", "MAX_MESH_FILE_BYTES"))
    files = NamedFiles(path, len(data))
    reader = _reader(path.suffix.lower())
    try:
        arrays = reader(data, files)
        arrays = _checked(arrays)
    except NoTriangles:
        raise SceneError(f"{field_path}: no triangles in mesh file {shown}") from None
    except MeshFileError as error:
        raise SceneError(f"{field_path}: {shown} {error}") from None
    except RecursionError:
        raise SceneError(f"{field_path}: {shown} is nested too deeply") from None
    lights = arrays.pop("lights", ())
    try:
        mesh = MeshFile(**arrays)
    except SceneError as error:            # geometry.Mesh's own checks, worded for the file
        raise SceneError(f"{field_path}: in mesh file {shown}: {error}") from None
    object.__setattr__(mesh, "warnings", files.all_warnings())
    object.__setattr__(mesh, "files", ((str(path), stamp), *files.files))
    object.__setattr__(mesh, "lights", tuple(lights))
    return mesh


def _checked(arrays: dict) -> dict:
    """The reader's arrays with the checks every format shares (MeshFileError): triangles within
    MAX_TRIANGLES, finite positions within +-COORD_MAX (the float32 range the GPU carries)."""
    arrays = {key: value for key, value in arrays.items() if value is not None}
    if "materials" in arrays:
        arrays = _merged_materials(arrays)
    faces = arrays["faces"]
    if not len(faces):
        raise NoTriangles("has no triangles")
    if len(faces) > limits.MAX_TRIANGLES:
        raise MeshFileError(f"has {len(faces)} triangles, more than the limit of {limits.MAX_TRIANGLES} triangles "
                            f"per frame (MAX_TRIANGLES)")
    positions = arrays["positions"]
    if not np.isfinite(positions).all():
        raise MeshFileError("has vertex positions that are not finite (or its nodes' transforms make them so)")
    largest = largest_magnitude(positions)
    if largest > COORD_MAX:
        raise MeshFileError(f"has vertex coordinates of {largest:.3g}; they must be within +-{COORD_MAX:g} (the "
                            f"float32 range the GPU carries)")
    return arrays


def _merged_materials(arrays: dict) -> dict:
    """The faces of equal materials in one group: one piece, one draw."""
    materials = arrays["materials"]
    unique: dict = {}
    slot = np.array([unique.setdefault(m, len(unique)) for m in materials], dtype=np.int64)
    if len(unique) < len(materials):
        arrays = {**arrays, "materials": tuple(unique), "groups": slot[arrays["groups"]]}
    return arrays


def load_mesh_file(path: str | Path, field_path: str = "mesh", crease_angle: float | None = None,
                   fix_winding: bool = False, strict: bool = False) -> MeshArrays:
    """A mesh file's MeshArrays: load_geometry, its warnings issued (RendererWarning, or
    SceneError where strict), then build_mesh (the same path as arrays)."""
    loaded = load_geometry(path, field_path)
    for message in loaded.warnings:
        warn(f"{field_path}: {message}", strict)
    return build_mesh(loaded, crease_angle, fix_winding)


def unchanged(loaded: MeshFile) -> bool:
    """Whether every file a mesh file named is as it was when read (the mesh file itself is the
    caller's key): an edited material library, texture or buffer makes the mesh a new one."""
    return all(file_stamp(path) == stamp for path, stamp in loaded.files[1:])


def load_texture(path: str | Path, field_path: str = "texture") -> geometry.Texture:
    """An image file (PNG, JPEG, GIF, BMP, TGA or WebP) as a Texture: a regular file of at most
    MAX_MESH_FILE_BYTES whose size is read from its header and checked against MAX_TEXTURE_SIDE
    before a pixel is decoded (image_files)."""
    from . import image_files

    path = Path(path)
    data = read_stamped(path, field_path, limit=(limits.MAX_MESH_FILE_BYTES, "texture", "MAX_MESH_FILE_BYTES"))[0]
    try:
        size = image_files.image_size(data, path.suffix)
        image_files.check_side(size[1], size[2])
        return geometry.Texture(image_files.decode(data, size), field_path)
    except image_files.ImageProblem as problem:
        raise SceneError(f"{field_path}: cannot read the image {show_path(path)!r}: {problem}") from None

"""The files a mesh file names (an OBJ's material libraries and textures, a glTF's buffers and
images, a PLY's texture): read only from inside the mesh file's own folder tree, each size checked
before it is read, each read once; what was read is recorded (the caches' keys) and what could
not be used becomes a warning (or, for geometry, an error).

The mesh readers (obj_files, gltf_files, plain_mesh_files) report faults of the file itself as
inputs.MeshFileError, without the field: mesh_files words them into the SceneError that names it.
"""
from __future__ import annotations

import os
from pathlib import Path

from . import geometry, image_files, limits
from .inputs import FileProblem, FileTooLarge, MeshFileError, file_stamp, inside, read_file, show_path

_NAME_LIMIT = 60          # the end of a named file's name shown in a message
MAX_WARNINGS = 4          # warning lines one mesh file gives; more are counted in the last


def shown(name: str, limit: int = _NAME_LIMIT) -> str:
    """A name from a file for a message: its end, at most `limit` characters, control characters
    escaped (repr quotes it)."""
    text = "".join(c if c.isprintable() else "?" for c in str(name))
    return repr(text if len(text) <= limit else "..." + text[-(limit - 3):])


def refers(name: str, reason: str) -> str:
    return f"refers to {shown(name)}: {reason}"


class NamedFiles:
    """What one mesh file reads besides itself. Budgets (limits.py): the glTF buffers share
    MAX_MESH_FILE_BYTES with the mesh file, the material libraries MAX_MATERIAL_FILE_BYTES, the
    images MAX_MESH_FILE_BYTES again and their texels MAX_MESH_TEXELS (from the headers).

    files: (path, stamp) of each file the mesh named, in the order asked, stamp None-free for one
    read (inputs.file_stamp as read) and what file_stamp gave for one that could not be (so that
    one appearing later is seen by the caches); warnings: the lines of what could not be used.
    """

    def __init__(self, path: Path, size: int):
        self.path = Path(path)
        self.root = self.path.parent
        self.mesh = shown(show_path(self.path), 80)
        self.files: list[tuple[str, tuple | None]] = []
        self.warnings: list[str] = []
        self._dropped = 0
        self._left = {"buffer": limits.MAX_MESH_FILE_BYTES - size, "material library": limits.MAX_MATERIAL_FILE_BYTES,
                      "image": limits.MAX_MESH_FILE_BYTES}
        self._texels = limits.MAX_MESH_TEXELS
        self._done: dict[tuple, object] = {}    # (path, kind) -> bytes, Texture or the FileProblem

    # --- messages --------------------------------------------------------------------------------
    def about(self, name: str, reason: str) -> str:
        """The mesh file's name and what is wrong with a file it names: a warning's start."""
        return f"{self.mesh} {refers(name, reason)}"

    def warn(self, message: str) -> None:
        """A line of what could not be used (at most MAX_WARNINGS; the last counts the rest)."""
        if message in self.warnings:
            return
        if len(self.warnings) < MAX_WARNINGS:
            self.warnings.append(message)
        else:
            self._dropped += 1

    def all_warnings(self) -> tuple[str, ...]:
        extra = (f"{self.mesh}: {self._dropped} more warnings like these",) if self._dropped else ()
        return tuple(self.warnings) + extra

    # --- reading ---------------------------------------------------------------------------------
    def _locate(self, name: str, base: Path | None) -> Path:
        """The path of `name` inside the tree, trying `\\` as a folder separator where the name as
        written is not there (files written on Windows); FileProblem if it lies outside."""
        name = name.strip()
        if not name:
            raise FileProblem("an empty file name")
        path = inside(self.root, name, base)
        if path is None:
            raise FileProblem("outside the mesh file's folder")
        if "\\" in name and not os.path.lexists(path):
            other = inside(self.root, name.replace("\\", "/"), base)
            if other is not None and os.path.lexists(other):
                return other
        return path

    def exists(self, name: str, base: Path | None = None) -> bool:
        """Whether `name` is a file inside the tree (it is not read)."""
        try:
            return os.path.isfile(self._locate(name, base))
        except FileProblem:
            return False

    def read(self, name: str, kind: str, base: Path | None = None) -> tuple[Path, bytes]:
        """(path, bytes) of the file `name` of a kind with a budget ("buffer", "material library",
        "image"), named by a file in the folder `base` (default: the mesh file's); FileProblem(why)
        if it is outside the tree, missing, not a regular file or beyond the budget left."""
        path = self._locate(name, base)
        key = (os.path.normpath(os.path.abspath(path)), kind)
        done = self._done.get(key)
        if done is None:
            left, budget = self._left[kind], _BUDGETS[kind]
            try:
                data, stamp = read_file(path, (left, kind, budget))
            except FileProblem as problem:
                self.files.append((str(path), file_stamp(path)))
                done = problem
                if isinstance(problem, FileTooLarge) and left < getattr(limits, budget):
                    done = FileTooLarge(f"{problem.size} bytes, more than the {left} bytes left of the limit of "
                                        f"{getattr(limits, budget)} for this mesh's {kind} files ({budget})",
                                        problem.size)
            else:
                self.files.append((str(path), stamp))
                self._left[kind] -= len(data)
                done = data
            self._done[key] = done
        if isinstance(done, FileProblem):
            raise done
        return path, done

    def required(self, name: str, kind: str, base: Path | None = None) -> bytes:
        """read(), a problem raised as MeshFileError naming both files (geometry cannot do without)."""
        try:
            return self.read(name, kind, base)[1]
        except FileProblem as problem:
            raise MeshFileError(refers(name, str(problem))) from None

    def texture(self, name: str, base: Path | None = None, what: str = "its material is drawn untextured"):
        """The Texture of the image file `name`, or None with a warning naming the file, why and
        `what` happens instead (missing, outside, not an image, too large, undecodable)."""
        try:
            path, data = self.read(name, "image", base)
        except FileProblem as problem:
            self.warn(f"{self.about(name, str(problem))}; {what}")
            return None
        return self.image(data, name, what, path.suffix, key=path)

    def image(self, data: bytes, name: str, what: str, suffix: str = "", key=None):
        """The Texture of image bytes (a file's, or a glTF buffer view's: key None), or None with
        a warning; their size is checked from the header against MAX_TEXTURE_SIDE and the texels
        left (MAX_MESH_TEXELS) before anything is decoded."""
        done = self._done.get((key, "texture")) if key is not None else None
        if done is None:
            done = self._decoded(data, suffix)
            if key is not None:
                self._done[(key, "texture")] = done
        if isinstance(done, image_files.ImageProblem):
            self.warn(f"{self.about(name, str(done))}; {what}")
            return None
        return done

    def _decoded(self, data: bytes, suffix: str):
        try:
            size = image_files.image_size(data, suffix)
            image_files.check_side(size[1], size[2])
            texels = size[1] * size[2]
            if texels > self._texels:
                raise image_files.ImageProblem(
                    f"{size[1]} x {size[2]} texels, more than the {self._texels} left of the limit of "
                    f"{limits.MAX_MESH_TEXELS} for one mesh's textures (MAX_MESH_TEXELS)")
            self._texels -= texels
            return geometry.Texture(image_files.decode(data, size))
        except image_files.ImageProblem as problem:
            return problem


_BUDGETS = {"buffer": "MAX_MESH_FILE_BYTES", "material library": "MAX_MATERIAL_FILE_BYTES",
            "image": "MAX_MESH_FILE_BYTES"}

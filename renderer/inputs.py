"""Reading the files a scene names: regular files only, checked on the open descriptor.

A FIFO, device, socket or directory is refused before any byte is read, so no input can
make the renderer hang on a read. Also owns the trimesh resolver that keeps a mesh's
material libraries and textures inside the mesh file's own directory tree.
"""
from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

from . import limits
from .errors import SceneError

_PATH_LIMIT = 100          # longest path shown in a message (its tail: the file name matters most)

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def show_path(path) -> str:
    """The path for a message, cut to its last _PATH_LIMIT characters."""
    text = os.fsdecode(path) if isinstance(path, (bytes, os.PathLike)) else str(path)
    text = text.replace("\x00", "\\0")
    return text if len(text) <= _PATH_LIMIT else "..." + text[-(_PATH_LIMIT - 3):]


def kind_of(mode: int) -> str:
    for test, name in _KINDS:
        if test(mode):
            return name
    return "not a regular file"


def _os_problem(error: OSError) -> str:
    if isinstance(error, FileNotFoundError) or error.errno == errno.ENOTDIR:
        return "file not found"
    if error.errno == errno.ELOOP:
        return "symbolic link loop"
    if isinstance(error, PermissionError):
        return "permission denied"
    if error.errno == errno.ENAMETOOLONG:
        return "file name too long"
    return f"cannot open ({error.strerror or type(error).__name__})"


def _where(field: str, problem: str, path, named: bool) -> str:
    # named: the field already names the file (a scene file's own path), so do not repeat it
    return f"{field}: {problem}" if named else f"{field}: {problem}: {show_path(path)}"


def check_regular(path, field: str, error=SceneError, named: bool = False) -> Path:
    """The path if it names an existing regular file (symlinks followed); else `error` naming field."""
    try:
        mode = os.stat(path).st_mode
    except ValueError:                      # os.stat's answer to an embedded NUL byte
        raise error(f"{field}: the path contains a NUL byte: {show_path(path)!r}") from None
    except OSError as exc:
        raise error(_where(field, _os_problem(exc), path, named)) from None
    if not stat.S_ISREG(mode):
        raise error(_where(field, f"{kind_of(mode)}, not a regular file", path, named)) from None
    return Path(path)


def read_regular(path, field: str, error=SceneError, named: bool = False, limit: tuple | None = None) -> bytes:
    """All bytes of a regular file. Opened non-blocking and checked with fstat before reading,
    so a FIFO swapped in after a check cannot block the open or the read. limit, when given, is
    (max bytes, kind, limit name) for limits.check_file_size, checked before reading."""
    check_regular(path, field, error, named)
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        raise error(_where(field, _os_problem(exc), path, named)) from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise error(_where(field, f"{kind_of(mode)}, not a regular file", path, named))
        if limit is not None:
            max_bytes, kind, name = limit
            limits.check_file_size(field, os.fstat(fd).st_size, max_bytes, kind, name)
        os.set_blocking(fd, True)
        with os.fdopen(fd, "rb", closefd=False) as handle:
            return handle.read()
    except OSError as exc:
        raise error(_where(field, f"cannot read ({exc.strerror or exc})", path, named)) from None
    finally:
        os.close(fd)


def inside(root: Path, name: str) -> Path | None:
    """root / name if it stays inside root both as written and with symlinks resolved, else None."""
    if "\x00" in name or os.path.isabs(name):
        return None
    lexical = Path(os.path.normpath(root / name))
    real_root = root.resolve()
    try:
        real = lexical.resolve()
    except (OSError, RuntimeError):         # a symlink loop
        return None
    if not (lexical.is_relative_to(root) and real.is_relative_to(real_root)):
        return None
    return lexical


def restricted_resolver(root: Path, field: str):
    """A trimesh Resolver serving only regular files inside `root` (the mesh file's directory).

    trimesh asks its resolver for every file an OBJ names (`mtllib`, `map_Kd` textures) and
    a glTF's buffers and images; anything outside root, or not a regular file, is reported
    to trimesh as missing and recorded in `refused` (name, why): trimesh would load the geometry
    without it, so the caller makes it an error naming the file.
    """
    from trimesh.resolvers import Resolver

    refused: list[tuple[str, str]] = []       # shared by the namespaced resolvers

    class _Restricted(Resolver):
        def __init__(self, directory: Path):
            self.parent = Path(directory)
            self.refused = refused

        def get(self, name):
            path = inside(self.parent, str(name).strip())
            if path is None:
                refused.append((str(name)[:100], "outside the mesh file's directory"))
                raise FileNotFoundError(f"{name!r} is outside {self.parent}")
            try:
                return read_regular(path, field)
            except SceneError as exc:
                refused.append((str(name)[:100], str(exc).split(": ", 1)[-1]))
                raise FileNotFoundError(str(exc)) from None

        def write(self, name, data):
            raise PermissionError("the renderer never writes through a mesh resolver")

        def namespaced(self, namespace):
            path = inside(self.parent, str(namespace))
            if path is None:
                refused.append((str(namespace)[:100], "outside the mesh file's directory"))
                raise FileNotFoundError(f"{namespace!r} is outside {self.parent}")
            return _Restricted(path)

        def keys(self):
            return iter(())             # no directory listing: only names the file gives

    return _Restricted(Path(root))

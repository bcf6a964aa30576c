"""Reading the files a scene names: regular files only, checked on the open descriptor.

A FIFO, device, socket or directory is refused before any byte is read, so no input can
make the renderer hang on a read; and whether a file a mesh file names lies inside the mesh
file's own folder tree (`inside`).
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


class FileProblem(Exception):
    """Why a file cannot be read, in a few words without its path ("file not found", "a FIFO,
    not a regular file"): read_file's error, worded into a message by its caller."""


class MeshFileError(Exception):
    """A fault of a mesh file or of a file it needs: one line that follows the file's name, without
    the field ("line 12: index 0 ...", "refers to 'a.bin': file not found", "has 5 faces, more ...");
    mesh_files words it into the SceneError naming the field."""


class NoTriangles(MeshFileError):
    """A file with nothing to draw (or nothing its reader could take for triangles)."""


class FileTooLarge(FileProblem):
    """A file beyond its size limit (the message names the limit, not the path); size: its bytes."""

    def __init__(self, message: str, size: int):
        super().__init__(message)
        self.size = size


def _stamp(info: os.stat_result) -> tuple[int, int, int, int]:
    return (info.st_mtime_ns, info.st_size, info.st_ino, stat.S_IFMT(info.st_mode))


def file_stamp(path) -> tuple[int, int, int, int] | None:
    """(mtime_ns, size, inode, file type) of what `path` names now (symlinks followed), None if
    nothing: equal stamps mean an unchanged file to the caches."""
    try:
        return _stamp(os.stat(path))
    except (OSError, ValueError):
        return None


def read_file(path, limit: tuple | None = None) -> tuple[bytes, tuple]:
    """(all bytes, file_stamp as read) of a regular file, or FileProblem. Opened non-blocking and
    checked with fstat before reading, so a FIFO swapped in after a check cannot block the open
    or the read. limit, when given, is (max bytes, kind, limit name), checked before reading."""
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(path, flags)
    except ValueError:                      # an embedded NUL byte
        raise FileProblem("the path contains a NUL byte") from None
    except OSError as exc:
        raise FileProblem(_os_problem(exc)) from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise FileProblem(f"{kind_of(info.st_mode)}, not a regular file")
        if limit is not None and info.st_size > limit[0]:
            raise FileTooLarge(limits.file_size_problem(info.st_size, *limit), info.st_size)
        os.set_blocking(fd, True)
        with os.fdopen(fd, "rb", closefd=False) as handle:
            return handle.read(), _stamp(info)
    except OSError as exc:
        raise FileProblem(f"cannot read ({exc.strerror or exc})") from None
    finally:
        os.close(fd)


def read_regular(path, field: str, error=SceneError, named: bool = False, limit: tuple | None = None) -> bytes:
    """All bytes of a regular file (read_file), or `error` naming field (and the path unless
    named: the field already names it). limit: as read_file's."""
    return read_stamped(path, field, error, named, limit)[0]


def read_stamped(path, field: str, error=SceneError, named: bool = False, limit: tuple | None = None):
    """(bytes, file_stamp as read) of a regular file: read_regular with the stamp."""
    check_regular(path, field, error, named)
    try:
        return read_file(path, limit)
    except FileProblem as problem:
        raise error(_where(field, str(problem), path, named or isinstance(problem, FileTooLarge))) from None


def inside(root: Path, name: str, base: Path | None = None) -> Path | None:
    """The path `name` names, written in a file in the folder `base` (default root), if it lies
    inside root's folder tree both as written (normalised: `../tex.png` from a subfolder is
    inside) and with symbolic links resolved; an absolute name too if it lies inside. Else None."""
    if "\x00" in name:
        return None
    lexical = Path(os.path.normpath((root if base is None else base) / name))
    top = Path(os.path.normpath(os.path.abspath(root)))
    if not Path(os.path.abspath(lexical)).is_relative_to(top):
        return None
    try:
        real, real_root = lexical.resolve(), top.resolve()
    except (OSError, RuntimeError):         # a symlink loop
        return None
    return lexical if real.is_relative_to(real_root) else None

"""Outputs to files: claimed before rendering (OutputFile: regular files only, symlinks written
through, a temporary file beside the target), written atomically, and removed when a command is
interrupted (on_signal, signals_deferred); each output's encoding by extension (renderer.formats):
colour in an image format, normals as PNG (n * 0.5 + 0.5) or .npy, object IDs as 16-bit PNG or
.npy, depths as .npy.
"""
from __future__ import annotations

import contextlib
import errno
import io
import os
import signal
import stat
import threading
from pathlib import Path

import numpy as np

from .errors import OutputError
from .formats import IMAGE_FORMATS, OUTPUT_FORMATS, extension

STDOUT = "-"                              # the output name that means standard output (PNG)


def image_format(path: str | os.PathLike, field: str = "path") -> str:
    """The Pillow format for an output name: by extension, PNG for "-"; OutputError otherwise."""
    name = os.fspath(path)
    if name == STDOUT:
        return "PNG"
    suffix = extension(name)
    if suffix not in IMAGE_FORMATS:
        from .inputs import show_path

        raise OutputError(f"{field}: unsupported image extension {suffix[:20]!r} in {show_path(name)!r} "
                         f"(allowed: {', '.join(IMAGE_FORMATS)}, or - for PNG on standard output)")
    return IMAGE_FORMATS[suffix]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


# tempfile.mkstemp's flags: a new file (never an existing one, nor through a symlink), closed on exec.
_NEW_FILE_FLAGS = os.O_RDWR | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)


def new_file_beside(directory, prefix: str, suffix: str) -> tuple[int, str]:
    """(descriptor, path) of a new empty file, mode 0600, named prefix + 12 random hex digits +
    suffix in `directory`: tempfile.mkstemp's file, without importing tempfile (with shutil
    and random, milliseconds of every cold start)."""
    for _ in range(100):
        path = os.path.join(directory, f"{prefix}{os.urandom(6).hex()}{suffix}")
        try:
            return os.open(path, _NEW_FILE_FLAGS, 0o600), path
        except FileExistsError:
            continue                                   # a name taken: draw another
    raise FileExistsError(errno.EEXIST, f"no unused temporary name in {directory}")


def _stdout_open(stream) -> bool:
    """Whether standard output can be written: Python makes it None when descriptor 1 was closed
    at start; a stream on a descriptor closed since fails fstat (a stream without one, such as a
    test's capture, is written through its buffer)."""
    if stream is None:
        return False
    try:
        descriptor = stream.fileno()
    except (AttributeError, ValueError, OSError):
        return True
    try:
        os.fstat(descriptor)
    except OSError:
        return False
    return True


class OutputFile:
    """One output, claimed before the work that fills it and written atomically after.

    `OutputFile(path)` checks the destination at once: an existing path that is not a
    regular file (a FIFO, a device, a directory) is refused, a symlink is followed to its
    target (the temporary file goes in the target's directory, so the rename replaces the
    target and the link stays), and a temporary file is created beside it, so an unwritable
    directory is found before rendering. `commit(write)` calls write(binary_file) and renames;
    leaving the `with` block without a commit (an error, SIGINT, SIGTERM turned into
    SystemExit) removes the temporary file. "-" (STDOUT) writes to standard output instead.
    Raises OutputError (a ValueError: bad destination) or OSError, each starting with `field`.
    """

    def __init__(self, path: str | os.PathLike, field: str = "path"):
        from .inputs import check_regular, kind_of, show_path

        self.field = field
        self.tmp: str | None = None
        self.stdout = os.fspath(path) == STDOUT
        if self.stdout:
            import sys

            if not _stdout_open(sys.stdout):   # `>&-`: found before the work, not at the write
                raise OutputError(f"{field}: standard output is closed; give a file name instead of -")
            self.path = Path(STDOUT)
            return
        name = os.fspath(path)
        if "\x00" in name:
            raise OutputError(f"{field}: the path contains a NUL byte: {show_path(name)!r}")
        target = Path(os.path.realpath(name))           # through every symlink, to the real file
        self.mode = 0o666 & ~_umask()
        try:
            info = os.stat(target)
        except FileNotFoundError:
            info = None
        except OSError:
            check_regular(name, field, error=OutputError)  # one line for loops, permissions ...
            raise
        if info is not None:
            if not stat.S_ISREG(info.st_mode):
                raise OutputError(f"{field}: {show_path(name)} is {kind_of(info.st_mode)}; "
                                 f"refusing to replace it (give a regular file)")
            self.mode = stat.S_IMODE(info.st_mode)       # replacing a file keeps its permissions
        directory = target.parent
        if not directory.is_dir():
            raise OutputError(f"{field}: directory does not exist: {show_path(directory)}")
        self.path = target
        try:
            # The target's extension last, so that Pillow takes the format from the name (encode_image).
            fd, self.tmp = new_file_beside(directory, f".{target.name[:64]}.", ".tmp" + target.suffix[:16])
        except OSError as exc:
            raise OSError(exc.errno, f"{field}: cannot write in {show_path(directory)}: "
                                     f"{exc.strerror or exc}") from None
        os.close(fd)

    def commit(self, write) -> Path:
        if self.stdout:
            import sys

            buffer = io.BytesIO()                       # whole image first: no half PNG on a pipe
            write(buffer)
            sys.stdout.flush()
            sys.stdout.buffer.write(buffer.getvalue())
            sys.stdout.buffer.flush()
            return self.path
        if self.tmp is None:
            raise OutputError(f"{self.field}: this output was already written or discarded")
        try:
            with open(self.tmp, "wb") as handle:
                write(handle)
            os.chmod(self.tmp, self.mode)
            os.replace(self.tmp, self.path)
        except OSError as exc:
            from .inputs import show_path

            raise OSError(exc.errno, f"{self.field}: cannot write {show_path(self.path)}: "
                                     f"{exc.strerror or exc}") from None
        finally:
            self.discard()
        self.tmp = None
        return self.path

    def discard(self) -> None:
        """Remove the temporary file if it is still there (nothing was committed)."""
        tmp, self.tmp = self.tmp, None
        if tmp is not None and os.path.lexists(tmp):
            os.unlink(tmp)

    def __enter__(self) -> "OutputFile":
        return self

    def __exit__(self, *exc) -> None:
        self.discard()


_holding = 0                      # claims in progress in the main thread
_held: list[int] = []             # signals that arrived during one


def _raise_for(signum: int) -> None:
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise SystemExit(128 + signum)


def on_signal(signum: int, frame) -> None:
    """SIGINT/SIGTERM handler for a command (cli.py installs it): raise KeyboardInterrupt or
    SystemExit(128 + signum), so unwinding removes claimed temporary files; during a claim,
    wait until the file is registered. Python runs handlers in the main thread only, so a
    flag works where a signal mask would not (another thread may take the signal)."""
    if _holding:
        _held.append(signum)
        return
    _raise_for(signum)


@contextlib.contextmanager
def signals_deferred():
    """Hold on_signal's exception until the block ends (main thread only: handlers run there)."""
    global _holding
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _holding += 1
    try:
        yield
    finally:
        _holding -= 1
        if not _holding and _held:
            signum = _held[0]
            _held.clear()
            _raise_for(signum)


def claim(stack: contextlib.ExitStack, path: str | os.PathLike, field: str = "path") -> "OutputFile":
    """OutputFile(path, field) entered on `stack`, with no moment at which a signal could leave
    its temporary file behind."""
    with signals_deferred():
        return stack.enter_context(OutputFile(path, field))


def atomic_write(path: str | os.PathLike, write, field: str = "path") -> Path:
    """Call write(binary_file) on a temporary file beside `path`'s target, then rename it there.

    A reader never sees a half-written file, a failed write leaves `path` untouched, an
    existing non-regular `path` is refused and a symlink is written through (OutputFile).
    A new file gets the usual permissions (0666 less the umask), not mkstemp's 0600.
    """
    with contextlib.ExitStack() as stack:
        return claim(stack, path, field).commit(write)


def encode_image(image: np.ndarray, handle, format: str = "PNG") -> None:
    """Write an (H, W, 3|4) uint8 image to a binary file in a Pillow format (JPEG drops alpha)."""
    from PIL import Image

    image = np.ascontiguousarray(image)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] not in (3, 4):
        raise ValueError(f"image: expected (H, W, 3|4) uint8, got {image.shape} {image.dtype}")
    if format == "JPEG":
        image = np.ascontiguousarray(image[..., :3])
    img = Image.fromarray(image, "RGBA" if image.shape[2] == 4 else "RGB")
    options = {"JPEG": {"quality": 95}, "WEBP": {"lossless": True}, "TIFF": {"compression": "tiff_deflate"}}
    name = getattr(handle, "name", None)
    if isinstance(name, str) and IMAGE_FORMATS.get(extension(name)) == format:
        # Pillow takes the format from the name and imports that plugin alone; given format=
        # it imports five (5-7 ms of a cold start).
        img.save(handle, **options.get(format, {}))
    else:
        img.save(handle, format=format, **options.get(format, {}))


def save_image(image: np.ndarray, path: str | os.PathLike, field: str = "path") -> Path:
    """Write an image in the format its extension names (PNG, JPEG, WebP, TIFF), atomically."""
    format = image_format(path, field)
    return atomic_write(path, lambda handle: encode_image(image, handle, format), field)


def save_png(image: np.ndarray, path: str | os.PathLike) -> Path:
    """Write an (H, W, 3|4) uint8 image to `path` as PNG, atomically (temporary file, then rename)."""
    return atomic_write(path, lambda handle: encode_image(image, handle, "PNG"))


def load_png(path: str | os.PathLike, field: str = "image") -> np.ndarray:
    """Read a PNG (or any image Pillow reads) as (H, W, 4) uint8; RGB images get alpha 255.

    The file must be a regular file (inputs.read_regular), so a FIFO cannot block the read.
    """
    from PIL import Image

    from .inputs import read_regular

    data = read_regular(path, field, error=ValueError)
    with Image.open(io.BytesIO(data)) as img:
        return np.asarray(img.convert("RGBA")).copy()


def normal_image(normal: np.ndarray) -> np.ndarray:
    """World-space normals (H, W, 3) as an 8-bit RGB image: round((n * 0.5 + 0.5) * 255), so a
    component of -1 is 0, 0 is 128 (the background's (0, 0, 0) is (128, 128, 128)) and 1 is 255."""
    return np.rint(np.clip(np.asarray(normal, np.float64) * 0.5 + 0.5, 0.0, 1.0) * 255.0).astype(np.uint8)


def encode_npy(array: np.ndarray, handle) -> None:
    """NumPy's .npy, the dtype kept (float32 normals and depths, int32 IDs)."""
    np.save(handle, array)


def encode_normal_png(normal: np.ndarray, handle) -> None:
    encode_image(normal_image(normal), handle, "PNG")


def encode_id_png(object_id: np.ndarray, handle) -> None:
    """(H, W) object IDs as a 16-bit greyscale PNG (Pillow mode "I;16")."""
    from PIL import Image

    ids = np.asarray(object_id)
    if ids.ndim != 2 or (ids.size and (ids.min() < 0 or ids.max() > 0xFFFF)):
        raise ValueError(f"object_id: a 16-bit PNG holds (H, W) values in [0, 65535], got shape {ids.shape}")
    Image.fromarray(np.ascontiguousarray(ids.astype("<u2"))).save(handle, format="PNG")   # uint16: "I;16"


# The encodings renderer.formats.OUTPUT_FORMATS names.
ENCODERS = {"npy": encode_npy, "normal png": encode_normal_png, "16-bit png": encode_id_png}


def output_encoder(name: str, path: str | os.PathLike, field: str = "path"):
    """encode(array, binary_file) for output `name` written to `path`, by its extension
    (formats.OUTPUT_FORMATS); OutputError naming `field` for any other extension."""
    what, encodings = OUTPUT_FORMATS[name]
    text = os.fspath(path)
    if text == STDOUT:
        return ENCODERS[next(iter(encodings.values()))]
    suffix = extension(text)
    if suffix not in encodings:
        raise OutputError(f"{field}: writes {what}; give a name ending in {' or '.join(encodings)} "
                          f"(or - for standard output), got {text[:100]!r}")
    return ENCODERS[encodings[suffix]]


def save_output(frame, name: str, path: str | os.PathLike, field: str = "path") -> Path:
    """Write output `name` of `frame` to `path` in the format its extension names, atomically."""
    if name == "color":
        return save_image(frame.color, path, field)
    encode = output_encoder(name, path, field)
    array = getattr(frame, name)
    if array is None:
        raise ValueError(f"{name}: this frame was rendered without the {name!r} output")
    return atomic_write(path, lambda handle: encode(array, handle), field)

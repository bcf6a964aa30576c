"""The files of a dataset that renderer.batch writes: each view's PNG and .npz (the same bytes in
every mode), the check --resume makes before it keeps them, the cameras.json index (merged with
the scenes other batches listed, under a lock on the folder) and camera files read back.

Nothing here renders; renderer.dataset plans, renders and calls these.
"""
from __future__ import annotations

import contextlib
import io
import json
import os
import stat
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from . import limits
from .errors import RendererError
from .files import atomic_write
from .inputs import kind_of, read_regular, show_path
from .outputs import OUTPUTS

__all__ = ["CAMERAS_FILE", "CONVENTION", "MISSING", "CameraEntry", "png_bytes", "npz_bytes", "view_files",
           "check_view_files", "view_problem", "read_index", "index_conflict", "merge_index", "read_camera_file"]

CAMERAS_FILE = "cameras.json"

CONVENTION = (
    "Matrices act on column vectors (p_camera = world_to_camera @ p_world, homogeneous). The camera "
    "frame is OpenGL's: x right, y up, the camera looking down -z. K is OpenCV's intrinsics of the "
    "image (pixels, pixel centres at integer coordinates, x right, y down; null for an orthographic "
    "camera); OpenCV's camera frame is diag(1, -1, -1, 1) @ world_to_camera. projection is the "
    "OpenGL clip matrix (NDC z in [-1, 1], or [0, 1] with reverse_z). Images are PNG RGBA, row 0 at "
    "the top; the .npz beside an image holds its other outputs as float32/int32 arrays of the same "
    "height and width.")

# zlib level of the batch's PNGs: at 256 x 256 the teapot took 2.7 ms and 20.6 KB at level 3
# against 5.9 ms and 17.3 KB at Pillow's default 6, which cost as much as rendering the view.
PNG_LEVEL = 3
# zlib level of the .npz members: a 256 x 256 depth took 2.1 ms and 51.0 KB at level 1 against
# 8.2 ms and 49.7 KB at zlib's default 6.
NPZ_LEVEL = 1
# The zip date of every .npz member: np.savez stamps the time of writing, which would make two
# runs of the same batch differ.
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)
# Bytes a view's file may have beyond its pixels (PNG chunks, .npy headers, zip records) before
# --resume calls it too large to be one, checked before it is read.
_FILE_SLACK = 1 << 16


# --------------------------------------------------------------------------- a view's files

def png_bytes(color: np.ndarray) -> bytes:
    """The view's colour as an RGBA PNG (the same pixels as `renderer render -o x.png`)."""
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(color), "RGBA").save(buffer, format="PNG", compress_level=PNG_LEVEL)
    return buffer.getvalue()


def npz_bytes(arrays: Mapping[str, np.ndarray]) -> bytes:
    """np.savez_compressed's format (np.load reads it) without the time of writing in it."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", allowZip64=True) as archive:
        for name, array in arrays.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, np.asanyarray(array), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
            info.external_attr = 0o644 << 16
            archive.writestr(info, member.getvalue(), compress_type=zipfile.ZIP_DEFLATED, compresslevel=NPZ_LEVEL)
    return buffer.getvalue()


def view_files(scene: str, view: int, extra: Iterable[str]) -> list[str]:
    """The paths of a view's files relative to the dataset folder: its PNG, and its .npz where
    there are outputs besides the colour."""
    stem = f"{scene}/{view:04d}"
    return [stem + ".png"] + ([stem + ".npz"] if list(extra) else [])


def _existing(path: Path, what: str = "the file of a view") -> os.stat_result | None:
    """The file's stat, or None if nothing is there; RendererError for anything but a regular
    file (a FIFO would block --resume's read and the write that replaces it)."""
    try:
        info = os.stat(path)
    except FileNotFoundError:
        return None
    except OSError as error:
        raise RendererError(f"out: cannot read {show_path(path)}: {error.strerror or error}") from None
    if not stat.S_ISREG(info.st_mode):
        raise RendererError(f"out: {show_path(path)} is {kind_of(info.st_mode)}, not a regular file "
                            f"({what}: remove it)")
    return info


def check_view_files(out: Path, scene: str, view: int, extra: list[str]) -> list[os.stat_result | None]:
    """The stat of each of the view's files (view_files), None for one that is not there; a
    RendererError for a path that is not a regular file (it could be neither read safely nor
    replaced)."""
    return [_existing(out / relative) for relative in view_files(scene, view, extra)]


MISSING = "missing"


def view_problem(out: Path, scene: str, view: int, width: int, height: int, extra: list[str]) -> str | None:
    """Why the view's files are not a complete view of this batch (--resume): MISSING where none
    is there, else a short reason; None where they are complete. Complete means that each file
    decodes in full (every PNG chunk's CRC and every pixel, every .npz member and its CRC) into
    what this batch writes: a (height, width) RGBA PNG and an .npz of exactly the `extra`
    outputs in their shapes and dtypes. A path that is not a regular file is a RendererError."""
    found = check_view_files(out, scene, view, extra)
    if all(info is None for info in found):
        return MISSING
    png, npz = (found + [None])[:2]
    if png is None:
        return "its PNG is missing"
    if extra and npz is None:
        return "its .npz is missing"
    paths = [out / relative for relative in view_files(scene, view, extra)]
    problem = _png_problem(paths[0], png.st_size, width, height)
    if problem is None and extra:
        problem = _npz_problem(paths[1], npz.st_size, width, height, extra)
    return problem


def _png_problem(path: Path, size: int, width: int, height: int) -> str | None:
    from PIL import Image

    if size > 2 * height * (4 * width + 1) + _FILE_SLACK:
        return "its PNG is larger than one of this size"
    data = read_regular(path, "out", error=RendererError)
    try:
        with Image.open(io.BytesIO(data), formats=["PNG"]) as image:
            if image.size != (width, height) or image.mode != "RGBA":
                return "its PNG is of another size or mode"
            image.verify()                       # every chunk's CRC, up to IEND
        with Image.open(io.BytesIO(data), formats=["PNG"]) as image:
            image.load()                         # every pixel decoded
    except Exception:        # Pillow raises several types (OSError, SyntaxError, zlib.error ...) for a bad file
        return "its PNG does not decode"
    return None


def _expected(name: str, width: int, height: int) -> tuple[tuple[int, ...], np.dtype]:
    output = OUTPUTS[name]
    shape = (height, width) if output.components == 1 else (height, width, output.components)
    return shape, np.dtype(output.dtype)


def _npz_problem(path: Path, size: int, width: int, height: int, extra: list[str]) -> str | None:
    expected = {f"{name}.npy": _expected(name, width, height) for name in extra}
    most = sum(int(np.prod(shape)) * dtype.itemsize for shape, dtype in expected.values())
    if size > 2 * most + _FILE_SLACK:
        return "its .npz is larger than one of this size"
    data = read_regular(path, "out", error=RendererError)
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            members = archive.infolist()
            if sorted(member.filename for member in members) != sorted(expected):
                return "its .npz holds other outputs"
            for member in members:
                shape, dtype = expected[member.filename]
                if member.file_size > int(np.prod(shape)) * dtype.itemsize + _FILE_SLACK:
                    return "its .npz holds an array of another shape or dtype"
                raw = archive.read(member)       # the member's CRC is checked at its end
                array = np.lib.format.read_array(io.BytesIO(raw), allow_pickle=False)
                if array.shape != shape or array.dtype != dtype:
                    return "its .npz holds an array of another shape or dtype"
    except Exception:        # zipfile, zlib and numpy raise several types for a bad file
        return "its .npz does not decode"
    return None


# --------------------------------------------------------------------------- the index

def _read_json(path: Path, field: str, what: str) -> Any:
    data = read_regular(path, field, error=RendererError,
                        limit=(limits.MAX_INDEX_FILE_BYTES, what, "MAX_INDEX_FILE_BYTES"))
    try:
        return json.loads(data)
    except (ValueError, RecursionError) as error:     # JSONDecodeError, UnicodeDecodeError
        raise RendererError(f"{field}: {show_path(path)} is not JSON ({error})") from None


def read_index(out: Path, replace_invalid: bool = False) -> dict | None:
    """out/cameras.json as batch writes it ({"convention", "outputs", "images"}), None if there
    is none; RendererError for a file that is not such an index (None where replace_invalid:
    --overwrite replaces it), and for a path that is not a regular file in any case."""
    path = out / CAMERAS_FILE
    if _existing(path, "the dataset's index") is None:
        return None
    try:
        document = _read_json(path, "out", "index")
    except RendererError:
        if replace_invalid:
            return None
        raise
    problem = None
    if not isinstance(document, dict) or not isinstance(document.get("images"), list):
        problem = "no list of images"
    elif not isinstance(document.get("outputs"), list) or not all(isinstance(n, str) for n in document["outputs"]):
        problem = "no list of outputs"
    else:
        bad = next((i for i, e in enumerate(document["images"])
                    if not isinstance(e, dict) or not isinstance(e.get("scene"), str)), None)
        if bad is not None:
            problem = f"images[{bad}] names no scene"
    if problem is None or replace_invalid:
        return None if problem else document
    raise RendererError(f"out: {show_path(path)} is not an index batch writes ({problem}): move it away, "
                        f"or pass --overwrite to replace it")


def index_conflict(index: dict | None, outputs: tuple[str, ...], replaced: set[str]) -> str | None:
    """Why this batch's entries cannot join the index: it lists other outputs for scenes that
    stay in it (one index, one set of outputs). None where they can."""
    if index is None or list(outputs) == index["outputs"]:
        return None
    kept = sorted({entry["scene"] for entry in index["images"]} - replaced)
    if not kept:
        return None
    return (f"out: {CAMERAS_FILE} lists the outputs {','.join(index['outputs'])} for scenes this batch does "
            f"not render ({', '.join(kept)[:80]}), not {','.join(outputs)}: use another folder")


@contextlib.contextmanager
def _locked(out: Path):
    """An exclusive lock on the dataset folder (flock on its descriptor: released by the kernel
    when the process ends, however it ends), so that two batches merge the index in turn."""
    try:
        import fcntl
    except ImportError:                          # no flock (Windows): one batch at a time
        yield
        return
    fd = os.open(out, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) | getattr(os, "O_CLOEXEC", 0))
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
        except OSError as error:
            raise RendererError(f"out: cannot lock {show_path(out)} to update its {CAMERAS_FILE}: "
                                f"{error.strerror or error}") from None
        yield
    finally:
        os.close(fd)                             # closing it releases the lock


def merge_index(out: Path, scenes: Mapping[str, list[dict]], dropped: set[str], outputs: tuple[str, ...],
                replace_invalid: bool) -> None:
    """Write out/cameras.json: the entries of `scenes` (name -> entries) in place of the ones the
    index had for them, without those of `dropped` scenes, and every other scene's as they were,
    sorted by scene and view. Read and written under the folder's lock, so a batch running at the
    same time loses none of its scenes. replace_invalid: an existing file that is not an index is
    replaced (--overwrite) rather than refused."""
    replaced = set(scenes) | set(dropped)
    with _locked(out):
        index = read_index(out, replace_invalid)
        conflict = index_conflict(index, outputs, replaced)
        if conflict is not None:
            raise RendererError(conflict + " (another batch wrote it meanwhile)")
        images = [entry for entry in (index["images"] if index else []) if entry["scene"] not in replaced]
        for entries in scenes.values():
            images.extend(entries)
        images.sort(key=lambda entry: (entry["scene"], entry.get("view") if isinstance(entry.get("view"), int) else -1))
        # One image a line: a dataset of thousands of views stays readable and diffable.
        head = json.dumps({"convention": CONVENTION, "outputs": list(outputs)})[:-1]
        lines = ",\n".join(" " + json.dumps(entry) for entry in images)
        text = f'{head}, "images": [\n{lines}\n]}}\n' if images else f'{head}, "images": []}}\n'
        atomic_write(out / CAMERAS_FILE, lambda handle: handle.write(text.encode()), "out")


# --------------------------------------------------------------------------- camera files

@dataclass(frozen=True)
class CameraEntry:
    """One entry of a camera file, its fields checked for type: `field` names it in messages
    ("cameras: images[3]"), index is its place in the list, scene is None where it names none
    (every scene), view None where it gives no number."""
    field: str
    index: int
    scene: str | None
    view: int | None
    width: int | None
    height: int | None
    record: dict


def read_camera_file(source, field: str = "cameras") -> list[CameraEntry]:
    """The entries of a camera file in the format batch writes (a path, or the document as
    parsed JSON): {"images": [{"K", "world_to_camera", ...}, ...]}. RendererError naming the
    entry's index and key for anything malformed; the matrices are checked by
    views.camera_from_record."""
    if isinstance(source, (str, os.PathLike)):
        document = _read_json(Path(source), field, "camera")
    else:
        document = source
    images = document.get("images") if isinstance(document, Mapping) else None
    if not isinstance(images, list):
        raise RendererError(f"{field}: expected an object with a list \"images\" (the format batch writes), "
                            f"got {type(images if isinstance(document, Mapping) else document).__name__}")
    if not images:
        raise RendererError(f"{field}: the list \"images\" is empty")
    entries = []
    for index, entry in enumerate(images):
        where = f"{field}: images[{index}]"
        if not isinstance(entry, Mapping):
            raise RendererError(f"{where}: expected an object, got {type(entry).__name__}")
        for key in ("K", "world_to_camera"):
            if key not in entry:
                raise RendererError(f"{where}.{key}: missing (every entry needs K and world_to_camera)")
        scene = entry.get("scene")
        if scene is not None and (not isinstance(scene, str) or not scene):
            raise RendererError(f"{where}.scene: expected a scene name, got {_shown(scene)}")
        numbers = {}
        for key, low, high in (("view", 0, limits.MAX_VIEWS - 1), ("width", 1, None), ("height", 1, None)):
            value = entry.get(key)
            if value is not None and (type(value) is not int or value < low or (high is not None and value > high)):
                bound = f"in [{low}, {high}]" if high is not None else f">= {low}"
                raise RendererError(f"{where}.{key}: expected an integer {bound}, got {_shown(value)}")
            numbers[key] = value
        entries.append(CameraEntry(where, index, scene, numbers["view"], numbers["width"], numbers["height"],
                                   dict(entry)))
    return entries


def _shown(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."

"""STL, PLY and OFF files, read by the renderer itself: tables of vertices and faces.

STL: binary (known by its size, 84 + 50 bytes a triangle) or ASCII (`vertex` lines); every
triangle its own three corners, those at one position welded into one vertex. PLY: ASCII or binary
of either byte order, `vertex` x y z with optional normals (nx ny nz), colours (red green blue
[alpha]) and texture coordinates (s t, u v, texture_u texture_v), `face` vertex_indices (polygons
as fans) with optional per-corner `texcoord`, and a `comment TextureFile` image; other elements
are skipped. OFF: `OFF` (or `COFF`, `NOFF`) with vertex and face counts; comments after `#`.
"""
from __future__ import annotations

import re
import struct

import numpy as np

from . import geometry, limits
from .inputs import MeshFileError, NoTriangles
from .mesh import weld
from .named_files import NamedFiles
from .text_tables import Lines, fans


def _check(count: int, limit: int, what: str, name: str) -> None:
    if count > limit:
        raise MeshFileError(f"has {count} {what}, more than the limit of {limit} ({name})")


# --------------------------------------------------------------------------- STL

_STL_RECORD = np.dtype([("normal", "<f4", (3,)), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])


def read_stl(data: bytes, files: NamedFiles) -> dict:
    if len(data) >= 84:
        count = int.from_bytes(data[80:84], "little")
        if len(data) == 84 + 50 * count:
            _check(count, limits.MAX_TRIANGLES, "triangles", "MAX_TRIANGLES")
            corners = np.frombuffer(data, _STL_RECORD, count, 84)["corners"]
            return _soup(corners.reshape(-1, 3).astype(np.float64))
    if not data.lstrip()[:5].lower() == b"solid":
        raise MeshFileError(f"is neither a binary STL file ({len(data)} bytes, not 84 + 50 a triangle) nor "
                            f"an ASCII one (`solid` ...)")
    lines = Lines(data, "STL")
    chosen = np.flatnonzero(lines.starting(b"vertex"))
    _check(len(chosen), limits.MAX_MESH_VERTICES, "`vertex` lines", "MAX_MESH_VERTICES")
    if not len(chosen):
        raise NoTriangles("has no triangles")
    if len(chosen) % 3 or (lines.words[chosen] != 4).any():
        raise MeshFileError("is an ASCII STL file whose facets are not three `vertex x y z` lines each")
    return _soup(lines.numbers(chosen, b"vertex").reshape(-1, 3))


def _soup(positions: np.ndarray) -> dict:
    """The mesh of triangles given corner by corner: corners at one position, bit for bit, made one
    vertex (numbered in order of first use), so that the mesh is hashed and checked at its own
    size, not three times it. build_mesh welds again (0.0 and -0.0 alike), with the same result: a
    file with a -0.0 keeps its soup, so each vertex keeps its own corner's bits."""
    corners = len(positions)
    if not corners or ((positions == 0) & np.signbit(positions)).any():
        return {"positions": positions, "faces": np.arange(corners, dtype=np.int64).reshape(-1, 3)}
    ids = weld(positions)
    first = np.full(int(ids.max()) + 1, corners, dtype=np.int64)
    np.minimum.at(first, ids, np.arange(corners))       # each vertex's first corner
    by_first_use = np.argsort(first)
    number = np.empty_like(by_first_use)
    number[by_first_use] = np.arange(len(by_first_use))
    return {"positions": positions[first[by_first_use]], "faces": number[ids].reshape(-1, 3)}


# --------------------------------------------------------------------------- OFF

def read_off(data: bytes, files: NamedFiles) -> dict:
    if b"#" in data:
        data = re.sub(rb"#[^\n]*", b"", data)
    lines = Lines(data, "OFF")
    used = np.flatnonzero(lines.words > 0)
    if not len(used):
        raise NoTriangles("is empty")
    header = re.match(rb"(?:ST)?C?N?4?n?OFF", lines.line(used[0]))
    if header is None:
        raise MeshFileError("is not an OFF file (it does not start with OFF)")
    counts = lines.line(used[0])[header.end():].split()       # the counts may follow on its line
    rest = used[1:]
    if len(counts) < 2:
        if not len(rest):
            raise MeshFileError("has no vertex and face counts")
        counts, rest = lines.line(rest[0]).split(), rest[1:]
    try:
        vertices, faces = int(counts[0]), int(counts[1])
    except (ValueError, IndexError):
        raise MeshFileError("has no vertex and face counts after OFF") from None
    _check(vertices, limits.MAX_MESH_VERTICES, "vertices", "MAX_MESH_VERTICES")
    _check(faces, limits.MAX_TRIANGLES, "faces", "MAX_TRIANGLES")
    if vertices < 0 or faces < 0 or len(rest) < vertices + faces:
        raise MeshFileError(f"has {len(rest)} lines of vertices and faces, fewer than its counts ({vertices} + "
                            f"{faces})")
    vertex_lines, face_lines = rest[:vertices], rest[vertices:vertices + faces]
    if not faces:
        raise NoTriangles("has no faces")
    if (lines.words[vertex_lines] < 3).any():
        raise MeshFileError(f"line {int(vertex_lines[lines.words[vertex_lines] < 3][0]) + 1}: a vertex needs 3 "
                            f"coordinates")
    table = ragged(lines.numbers(vertex_lines), lines.words[vertex_lines])
    positions = table.take([0, 1, 2])
    numbers = lines.numbers(face_lines)
    per_line = lines.words[face_lines]
    corners, indices, _ = ragged(numbers, per_line).list_at(0, "a face", face_lines)
    indices = _indices(indices, vertices, lines, face_lines, corners)
    return {"positions": positions, "faces": indices[fans(corners)]}


def _indices(values: np.ndarray, count: int, lines, chosen, corners) -> np.ndarray:
    """Integer vertex indices in [0, count) (MeshFileError naming the line of the first that is not)."""
    bad = (values != np.round(values)) | (values < 0) | (values >= count)
    if bad.any():
        face = int(np.searchsorted(np.cumsum(corners), np.flatnonzero(bad)[0], side="right"))
        raise MeshFileError(f"line {int(chosen[face]) + 1}: a face refers to vertex {values[np.flatnonzero(bad)[0]]:g}, "
                            f"not one of the {count}")
    return values.astype(np.int64)


class ragged:
    """The numbers of lines with different counts (flat, `counts` per line), read column by column:
    `take` scalars at fixed places, `list_at` a list (its length, then its items) at a place."""

    def __init__(self, flat: np.ndarray, counts: np.ndarray):
        self.flat = flat
        self.counts = np.asarray(counts, dtype=np.int64)
        self.offsets = np.cumsum(self.counts) - self.counts
        self.place = np.zeros(len(self.counts), dtype=np.int64)     # where the next property starts

    def take(self, columns) -> np.ndarray:
        """(lines, len(columns)) float64 at the given places of every line (checked present)."""
        return self.flat[self.offsets[:, None] + np.asarray(columns)]

    def scalar(self) -> np.ndarray:
        values = self.flat[self.offsets + self.place]
        self.place += 1
        return values

    def list_at(self, place: int | None, what: str, chosen: np.ndarray):
        """((lines,) list lengths, flat items, (lines,) item offsets) of the list starting at
        `place` on each line (None: the next property); MeshFileError naming the line (chosen: the
        line index of each) where one is too short."""
        if place is not None:
            self.place[:] = place
        missing = self.place >= self.counts
        if missing.any():
            raise MeshFileError(f"line {int(chosen[np.flatnonzero(missing)[0]]) + 1}: {what} without its count")
        lengths = self.flat[self.offsets + self.place]
        bad = (lengths != np.round(lengths)) | (lengths < 0)
        if bad.any():
            raise MeshFileError(f"line {int(chosen[np.flatnonzero(bad)[0]]) + 1}: {what} whose count is not a "
                                f"whole number")
        lengths = lengths.astype(np.int64)
        first = self.offsets + self.place + 1
        short = first + lengths > self.offsets + self.counts
        if short.any():
            raise MeshFileError(f"line {int(chosen[np.flatnonzero(short)[0]]) + 1}: {what} with fewer numbers "
                                f"than its count")
        if what.endswith("face") and (lengths < 3).any():
            raise MeshFileError(f"line {int(chosen[np.flatnonzero(lengths < 3)[0]]) + 1}: {what} of fewer than "
                                f"3 corners")
        items = self.flat[np.repeat(first, lengths) + _ramp(lengths)]
        self.place += 1 + lengths
        return lengths, items, first


def _ramp(lengths: np.ndarray) -> np.ndarray:
    """0, 1, ..., n - 1 for each n of lengths, concatenated."""
    total = int(lengths.sum())
    return np.arange(total) - np.repeat(np.cumsum(lengths) - lengths, lengths)


# --------------------------------------------------------------------------- PLY

_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
              "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
              "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}
_UV_NAMES = (("s", "t"), ("u", "v"), ("texture_u", "texture_v"), ("texture_s", "texture_t"))
_MAX_HEADER = 1 << 16


def _ply_header(data: bytes):
    """(format, [(element, count, [(property, dtype, list count dtype or None)])], texture file or
    None, offset of the body)."""
    end = data.find(b"end_header", 0, _MAX_HEADER)
    if not data.startswith(b"ply") or end < 0:
        raise MeshFileError("is not a PLY file (no `ply` ... `end_header` header in its first 64 KiB)")
    newline = data.find(b"\n", end)
    body = len(data) if newline < 0 else newline + 1
    fmt, elements, texture = None, [], None
    for number, raw in enumerate(data[:end].decode("ascii", errors="replace").splitlines(), start=1):
        words = raw.split()
        if not words or words[0] in ("ply", "obj_info"):
            continue
        if words[0] == "comment":
            if len(words) >= 3 and words[1].lower() == "texturefile":
                texture = raw.split(None, 2)[2].strip()
            continue
        if words[0] == "format" and len(words) >= 2:
            fmt = words[1]
        elif words[0] == "element" and len(words) == 3 and words[2].isdigit():
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property" and elements:
            if len(words) == 5 and words[1] == "list" and words[2] in _PLY_TYPES and words[3] in _PLY_TYPES:
                elements[-1][2].append((words[4], _PLY_TYPES[words[3]], _PLY_TYPES[words[2]]))
            elif len(words) == 3 and words[1] in _PLY_TYPES:
                elements[-1][2].append((words[2], _PLY_TYPES[words[1]], None))
            else:
                raise MeshFileError(f"header line {number}: a property that is not `property TYPE NAME` or "
                                    f"`property list TYPE TYPE NAME`")
        else:
            raise MeshFileError(f"header line {number}: not a PLY header statement")
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise MeshFileError("has no `format ascii|binary_little_endian|binary_big_endian` line")
    return fmt, elements, texture, body


def read_ply(data: bytes, files: NamedFiles) -> dict:
    fmt, elements, texture_name, body = _ply_header(data)
    counts = {name: count for name, count, _ in elements}
    _check(counts.get("vertex", 0), limits.MAX_MESH_VERTICES, "vertices", "MAX_MESH_VERTICES")
    _check(counts.get("face", 0), limits.MAX_TRIANGLES, "faces", "MAX_TRIANGLES")
    if not (counts.get("face") or counts.get("tristrips")) or not counts.get("vertex"):
        raise NoTriangles("has no faces")
    read = _ply_ascii if fmt == "ascii" else _ply_binary
    tables = read(data, body, elements, "<" if fmt == "binary_little_endian" else ">")
    vertex, face = tables.get("vertex", {}), tables.get("face", {})
    if not counts.get("face"):
        face = {"vertex_indices": _strips(tables.get("tristrips", {}).get("vertex_indices"))}
    for needed in ("x", "y", "z"):
        if needed not in vertex:
            raise MeshFileError(f"has no vertex property {needed!r}")
    index_name = next((n for n in ("vertex_indices", "vertex_index") if n in face), None)
    if index_name is None or not isinstance(face[index_name], tuple):
        raise MeshFileError("has no face list `vertex_indices`")
    lengths, indices = face[index_name]
    if (lengths < 3).any():
        raise MeshFileError("has a face of fewer than 3 corners")
    count = counts["vertex"]
    if len(indices) and (indices.min() < 0 or indices.max() >= count):
        bad = indices.min() if indices.min() < 0 else indices.max()
        raise MeshFileError(f"has a face that refers to vertex {int(bad)}, not one of the {count}")
    indices = indices.astype(np.int64)
    positions = np.stack([vertex[k] for k in "xyz"], axis=1).astype(np.float64)
    result = {"positions": positions}
    if all(k in vertex for k in ("nx", "ny", "nz")):
        result["normals"] = np.stack([vertex[k] for k in ("nx", "ny", "nz")], axis=1).astype(np.float64)
    colors = _ply_colors(vertex)
    if colors is not None:
        result["colors"] = colors
    corners = fans(lengths)
    uvs = next((np.stack([vertex[u], vertex[v]], axis=1).astype(np.float64)
                for u, v in _UV_NAMES if u in vertex and v in vertex), None)
    texcoord = face.get("texcoord")
    if isinstance(texcoord, tuple) and np.array_equal(texcoord[0], 2 * lengths):
        # One uv pair per corner: a vertex per distinct (vertex, uv) of the corners.
        corner_uv = texcoord[1].reshape(-1, 2).astype(np.float64)
        pairs = np.ascontiguousarray(np.column_stack([indices.astype(np.float64), corner_uv]))
        _, first, new = np.unique(pairs.view(np.dtype((np.void, 24))).reshape(-1), return_index=True,
                                  return_inverse=True)
        keep = indices[first]
        result = {key: value[keep] for key, value in result.items()}
        result["uvs"] = corner_uv[first]
        result["faces"] = new.reshape(-1)[corners]
    else:
        if uvs is not None:
            result["uvs"] = uvs
        result["faces"] = indices[corners]
    if texture_name is not None and "uvs" in result:
        texture = files.texture(texture_name, what="the mesh is drawn untextured")
        if texture is not None:
            result["materials"] = (geometry.FileMaterial(texture=texture),)
            result["groups"] = np.zeros(len(result["faces"]), dtype=np.int64)
            result.pop("colors", None)   # a textured PLY shows its texture (as trimesh, Blender and MeshLab)
    return result


def _strips(lists) -> tuple[np.ndarray, np.ndarray]:
    """(lengths, indices) of the triangles of PLY triangle strips (`tristrips`, strips separated by
    -1), every other one turned to keep the winding; triangles with a repeated corner (the joins
    of strips) are left out."""
    if not isinstance(lists, tuple):
        raise MeshFileError("has a `tristrips` element without a `vertex_indices` list")
    values = lists[1].astype(np.int64)
    restart = values < 0
    strip_start = np.concatenate([[0], np.flatnonzero(restart) + 1])
    position = np.arange(len(values)) - np.repeat(strip_start, np.diff(np.concatenate([strip_start, [len(values)]])))
    k = np.arange(max(len(values) - 2, 0))
    a, b, c = values[k], values[k + 1], values[k + 2]
    keep = ~(restart[k] | restart[k + 1] | restart[k + 2]) & (a != b) & (b != c) & (a != c)
    odd = position[k] % 2 == 1
    triangles = np.stack([np.where(odd, b, a), np.where(odd, a, b), c], axis=1)[keep]
    _check(len(triangles), limits.MAX_TRIANGLES, "triangles", "MAX_TRIANGLES")
    return np.full(len(triangles), 3, dtype=np.int64), triangles.reshape(-1)


def _ply_colors(vertex: dict) -> np.ndarray | None:
    names = [n for n in ("red", "green", "blue", "alpha") if n in vertex][:4]
    if names[:3] != ["red", "green", "blue"]:
        return None
    channels = []
    for name in names:                   # integers of their type's full range, floats in [0, 1]
        values = vertex[name]
        scale = np.iinfo(values.dtype).max if values.dtype.kind in "iu" else 1.0
        channels.append(np.clip(np.nan_to_num(values.astype(np.float64) / scale), 0.0, 1.0))
    if len(channels) == 3:
        channels.append(np.ones(len(channels[0])))
    return np.stack(channels, axis=1)


def _ply_ascii(data: bytes, body: int, elements, order: str) -> dict:
    lines = Lines(data[body:], "PLY")
    used = np.flatnonzero(lines.words > 0)
    tables, at = {}, 0
    for name, count, properties in elements:
        chosen = used[at:at + count]
        if len(chosen) < count:
            raise MeshFileError(f"has {len(chosen)} lines for its {count} {name} elements")
        at += count
        if name not in ("vertex", "face", "tristrips"):
            continue
        numbers = lines.numbers(chosen)
        table = ragged(numbers, lines.words[chosen])
        columns = {}
        for prop, kind, list_type in properties:
            if list_type is None:
                if np.any(table.place >= table.counts):
                    raise MeshFileError(f"has a {name} line without its {prop!r}")
                columns[prop] = _declared(table.scalar(), kind, name, prop)
            else:
                lengths, items, _ = table.list_at(None, f"a {name} {prop!r} list", chosen)
                columns[prop] = (lengths, items)
        tables[name] = columns
    return tables


def _declared(values: np.ndarray, kind: str, name: str, prop: str) -> np.ndarray:
    """ASCII values as the type the header declares (a `float` is a float32, as in a binary file)."""
    dtype = np.dtype(kind)
    if dtype.kind == "f":
        if np.abs(values[np.isfinite(values)]).max(initial=0.0) > np.finfo(dtype).max:
            raise MeshFileError(f"has a {name} {prop!r} beyond the range of its type {kind}")
        return values.astype(dtype)
    info = np.iinfo(dtype)
    if not (np.isfinite(values).all() and (values == np.round(values)).all()
            and values.min(initial=0) >= info.min and values.max(initial=0) <= info.max):
        raise MeshFileError(f"has a {name} {prop!r} that is not an integer of its type {kind}")
    return values.astype(dtype)


def _ply_binary(data: bytes, body: int, elements, order: str) -> dict:
    tables, offset = {}, body
    for name, count, properties in elements:
        lists = [p for p in properties if p[2] is not None]
        if not lists:
            record = np.dtype([(p, order + t) for p, t, _ in properties])
            if record.itemsize * count > len(data) - offset:
                raise MeshFileError(f"ends before its {count} {name} elements ({record.itemsize} bytes each)")
            table = np.frombuffer(data, record, count, offset)
            offset += record.itemsize * count
            tables[name] = {p: table[p] for p in record.names}
            continue
        columns, offset = _binary_lists(data, offset, name, count, properties, order)
        tables[name] = columns
    return tables


def _binary_lists(data: bytes, offset: int, name: str, count: int, properties, order: str):
    """The columns of `count` binary elements with list properties, and the offset after them:
    read at once where every list of the first element's lengths repeats (a mesh of triangles),
    else element by element."""
    first = offset
    fields = []
    for prop, item, list_type in properties:
        if list_type is None:
            fields.append((prop, order + item))
            first += np.dtype(item).itemsize
        else:
            if first + np.dtype(list_type).itemsize > len(data):
                raise MeshFileError(f"ends before its {count} {name} elements")
            length = int(np.frombuffer(data, order + list_type, 1, first)[0])
            fields.append((prop + "#", order + list_type))
            fields.append((prop, order + item, (length,)))
            first += np.dtype(list_type).itemsize + length * np.dtype(item).itemsize
    record = np.dtype(fields)
    if count and record.itemsize * count <= len(data) - offset:
        table = np.frombuffer(data, record, count, offset)
        heads = [f[0] for f in fields if f[0].endswith("#")]
        if all((table[h] == table[h][0]).all() for h in heads):
            columns = {}
            for prop, item, list_type in properties:
                if list_type is None:
                    columns[prop] = table[prop]
                else:
                    values = table[prop].reshape(count, -1)
                    columns[prop] = (np.full(count, values.shape[1], dtype=np.int64), values.reshape(-1))
            return columns, offset + record.itemsize * count
    return _binary_lists_one_by_one(data, offset, name, count, properties, order)


def _binary_lists_one_by_one(data: bytes, offset: int, name: str, count: int, properties, order: str):
    """Elements whose lists differ in length (polygons of several sizes): the place of each value
    found element by element (about a microsecond each), the values then gathered at once."""
    places = {p: [] for p, _, _ in properties}
    lengths = {p: [] for p, _, t in properties if t is not None}
    heads = [(p, struct.Struct(order + np.dtype(t or i).char), t is not None, np.dtype(i).itemsize) for p, i, t in properties]
    view, size = memoryview(data), len(data)
    for _ in range(count):
        for prop, head, is_list, item_size in heads:
            if offset + head.size > size:
                raise MeshFileError(f"ends before its {count} {name} elements")
            if not is_list:
                places[prop].append(offset)
                offset += head.size
                continue
            length = head.unpack_from(view, offset)[0]
            offset += head.size
            if length < 0 or offset + length * item_size > size:
                raise MeshFileError(f"ends before its {count} {name} elements")
            places[prop].append(offset)
            lengths[prop].append(length)
            offset += length * item_size
    raw = np.frombuffer(data, np.uint8)
    columns = {}
    for prop, item, list_type in properties:
        width = np.dtype(item).itemsize
        starts = np.array(places[prop], dtype=np.int64)
        if list_type is None:
            at = starts
        else:
            counts = np.array(lengths[prop], dtype=np.int64)
            at = np.repeat(starts, counts) + _ramp(counts) * width
        values = raw[at[:, None] + np.arange(width)].copy().view(order + item).reshape(-1)
        columns[prop] = values if list_type is None else (counts, values)
    return columns, offset

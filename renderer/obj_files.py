"""Wavefront OBJ files and their MTL material libraries, read by the renderer itself.

`v` (with optional vertex colours), `vt`, `vn`, `f` (polygons as fans, negative indices
relative), `usemtl` and `mtllib`; the other statements (`o`, `g`, `s`, `l`, `p`, comments) are
skipped. Each distinct (v, vt, vn) a corner names is one vertex. Faces use the material of the
`usemtl` before them; a material library or texture that cannot be read, or a material no
library defines, is a warning and the scene's default material (or no texture) in its place.
"""
from __future__ import annotations

import numpy as np

from . import geometry, limits
from .errors import SceneError
from .inputs import FileProblem, MeshFileError, NoTriangles
from .named_files import NamedFiles, shown
from .text_tables import Lines, fans, ints

_SLASH, _SPACE, _NEWLINE = ord("/"), 32, 10


def read_obj(data: bytes, files: NamedFiles) -> dict:
    """The arrays of an OBJ file (mesh_files.load_geometry's keys); MeshFileError for a fault."""
    if b"\\" in data:                                         # a line continued on the next
        data = data.replace(b"\\\r\n", b" ").replace(b"\\\n", b" ")
    lines = Lines(data, "OBJ")
    kinds = {name: np.flatnonzero(lines.starting(name)) for name in (b"v", b"vt", b"vn", b"f", b"usemtl", b"mtllib")}
    short = lines.words[kinds[b"f"]] < 4
    if short.any():          # `f 1 2`: a line, not a face (as trimesh and Blender, not drawn)
        files.warn(f"{files.mesh} line {int(kinds[b'f'][short][0]) + 1}: a face of fewer than 3 corners "
                   f"({int(short.sum())} such); they are not drawn")
        kinds[b"f"] = kinds[b"f"][~short]
    for name in (b"v", b"vt", b"vn"):
        _check_count(len(kinds[name]), limits.MAX_MESH_VERTICES, f"`{name.decode()}` lines", "MAX_MESH_VERTICES")
    _check_count(len(kinds[b"f"]), limits.MAX_TRIANGLES, "faces", "MAX_TRIANGLES")
    for name in (b"usemtl", b"mtllib"):
        _check_count(len(kinds[name]), limits.MAX_MESH_PARTS, f"`{name.decode()}` lines", "MAX_MESH_PARTS")
    face_lines = kinds[b"f"]
    if not len(face_lines) or not len(kinds[b"v"]):
        raise NoTriangles("has no faces")
    positions, colors = _vertices(lines, kinds[b"v"], files)
    uvs = _table(lines, kinds[b"vt"], "vt", 1, 2) if len(kinds[b"vt"]) else None
    normals = _table(lines, kinds[b"vn"], "vn", 3, 3) if len(kinds[b"vn"]) else None
    corners, per_face = _corners(lines, face_lines, {b"v": kinds[b"v"], b"vt": kinds[b"vt"], b"vn": kinds[b"vn"]},
                                 (len(positions), 0 if uvs is None else len(uvs), 0 if normals is None else len(normals)),
                                 files)
    vertex, faces = _triangles(corners, per_face)
    v, vt, vn = (corners[:, k][vertex] for k in range(3))
    result = {"positions": positions[v], "faces": faces,
              "colors": None if colors is None else colors[v],
              # A corner without vt samples nothing: (0, 0) stands in (a texture needs all of them).
              "uvs": None if uvs is None or (vt < 0).all() else np.where(vt[:, None] >= 0, uvs[vt], 0.0),
              "normals": None if normals is None or (vn < 0).any() else normals[vn]}
    _materials(result, lines, kinds, face_lines, per_face, files)
    return result


def _check_count(count: int, limit: int, what: str, name: str) -> None:
    if count > limit:
        raise MeshFileError(f"has {count} {what}, more than the limit of {limit} ({name})")


def _first_line(lines: Lines, chosen: np.ndarray, bad: np.ndarray) -> int:
    return int(chosen[np.flatnonzero(bad)[0]]) + 1


def _vertices(lines: Lines, chosen: np.ndarray, files: NamedFiles):
    """((V, 3) positions, (V, 4) colours or None) of the `v` lines: x y z [w] or x y z r g b
    (colours clipped to [0, 1]; ones that are not finite are a warning and none)."""
    table = _rows(lines, chosen, "v", 3)
    colors = None
    if table.shape[1] >= 6:
        rgb = table[:, 3:6]
        if np.isfinite(rgb).all():
            colors = np.hstack([np.clip(rgb, 0.0, 1.0), np.ones((len(rgb), 1))])
        else:
            files.warn(f"{files.mesh} has vertex colours that are not finite numbers; drawn without them")
    return table[:, :3], colors


def _rows(lines: Lines, chosen: np.ndarray, keyword: str, least: int) -> np.ndarray:
    """The numbers of the chosen `keyword` lines, one row each, as many columns as the shortest
    line has (MeshFileError if a line has fewer than `least`)."""
    counts = lines.words[chosen] - 1
    if counts.min() < least:
        line = _first_line(lines, chosen, counts < least)
        raise MeshFileError(f"line {line}: `{keyword}` needs at least {least} numbers")
    flat = lines.numbers(chosen, keyword.encode())
    width = int(counts.min())
    if counts.max() == width:
        return flat.reshape(-1, width)
    offsets = np.cumsum(counts) - counts
    return flat[offsets[:, None] + np.arange(width)]


def _table(lines: Lines, chosen: np.ndarray, keyword: str, least: int, width: int) -> np.ndarray:
    table = _rows(lines, chosen, keyword, least)
    if table.shape[1] < width:
        table = np.hstack([table, np.zeros((len(table), width - table.shape[1]))])
    return table[:, :width]


def _corners(lines: Lines, face_lines: np.ndarray, where: dict, sizes: tuple,
             files: NamedFiles) -> tuple[np.ndarray, np.ndarray]:
    """((C, 3) int64 zero-based v, vt, vn index of every corner, -1 where not given; (F,) corners of
    each face). A corner is v, v/vt, v//vn or v/vt/vn, an empty place standing for none (`1/2/`,
    `1//`); negative indices count back from the last of their kind before the face."""
    per_face = lines.words[face_lines] - 1
    count = int(per_face.sum())
    text = lines.text(face_lines, b"f")
    if b"/" not in text:                         # positions alone: no mask of places written
        values = ints(text)                      # the text's numbers, or None for a word that is not one
        corners = np.full((count, 3), -1, dtype=np.int64)
        corners[:, 0] = lines.numbers(face_lines, b"f", np.int64) if values is None else values
        written = None
    else:
        corners = np.zeros((count, 3), dtype=np.int64)
        written = np.zeros((count, 3), dtype=bool)
        corner, place = _places(text, count, face_lines, per_face)
        corners[corner, place] = _face_ints(text.replace(b"/", b" "), lines, face_lines)
        written[corner, place] = True
        if not written[:, 0].all():
            line = _line_of_corner(face_lines, per_face, int(np.flatnonzero(~written[:, 0])[0]))
            raise MeshFileError(f"line {line}: a corner without its vertex index (v/vt/vn)")
    for k, (name, size) in enumerate(zip((b"v", b"vt", b"vn"), sizes)):
        if written is None and k:
            break                                # the places not given are -1 already
        chosen = placed = np.ones(count, dtype=bool) if written is None else written[:, k]
        if not chosen.any():
            continue
        if k and size == 0 and chosen.any():
            # Faces naming texture coordinates or normals of a file that has none: drawn without.
            what = "texture coordinates (vt)" if k == 1 else "normals (vn)"
            files.warn(f"{files.mesh} has faces that refer to {what}, but no `{name.decode()}` lines; drawn "
                       f"without them")
            chosen[:] = False
            continue
        if chosen.all():
            chosen = slice(None)                 # every corner: a view, not a boolean gather
        values = corners[chosen, k]
        if (values == 0).any():
            corner = np.flatnonzero(placed)[np.flatnonzero(values == 0)[0]]
            raise MeshFileError(f"line {_line_of_corner(face_lines, per_face, corner)}: index 0 "
                                f"(OBJ indices start at 1)")
        if values.min(initial=1) > 0:
            resolved = values - 1
        else:
            face_of = np.repeat(np.arange(len(per_face)), per_face)
            before = np.searchsorted(where[name], face_lines)[face_of[chosen]]    # of its kind before the face
            resolved = np.where(values > 0, values - 1, before + values)
        bad = (resolved < 0) | (resolved >= size)
        if bad.any():
            corner = np.flatnonzero(placed)[np.flatnonzero(bad)[0]]
            raise MeshFileError(f"line {_line_of_corner(face_lines, per_face, corner)}: index "
                                f"{int(values[np.flatnonzero(bad)[0]])} refers to none of the {size} "
                                f"`{name.decode()}` lines")
        corners[chosen, k] = resolved
    if written is not None:
        corners[~written] = -1                   # not given
    return corners, per_face


def _places(text: bytes, count: int, face_lines: np.ndarray, per_face: np.ndarray):
    """((N,) corner and (N,) place (0 v, 1 vt, 2 vn) of each number written in the face text, in
    order); MeshFileError for a corner of more than three places or two numbers in one."""
    array = np.frombuffer(text, np.uint8)
    blank = (array == _SPACE) | (array == _NEWLINE)
    corner = np.cumsum(~blank & np.concatenate([[True], blank[:-1]])) - 1   # the corner of each byte
    slashes = np.cumsum(array == _SLASH)
    starts = np.flatnonzero(~blank & np.concatenate([[True], blank[:-1]]))
    place = slashes - (slashes[starts] - (array[starts] == _SLASH))[corner]   # slashes before, in its corner
    number = ~blank & (array != _SLASH)
    first = np.flatnonzero(number & ~np.concatenate([[False], number[:-1]]))
    corner_of, place_of = corner[first], place[first]
    bad = place_of > 2
    if len(first) > 1:
        bad[1:] |= (corner_of[1:] == corner_of[:-1]) & (place_of[1:] == place_of[:-1])
    too_many = ~blank & (place > 2)
    if bad.any() or too_many.any():
        which = corner_of[np.flatnonzero(bad)[0]] if bad.any() else corner[np.flatnonzero(too_many)[0]]
        raise MeshFileError(f"line {_line_of_corner(face_lines, per_face, int(which))}: a corner is not v, v/vt, "
                            f"v//vn or v/vt/vn")
    return corner_of, place_of


def _face_ints(text: bytes, lines: Lines, face_lines: np.ndarray) -> np.ndarray:
    from .text_tables import ints

    values = ints(text)
    if values is None:                     # the line to name
        for index in face_lines.tolist():
            if ints(lines.line(index)[1:].replace(b"/", b" ")) is None:
                raise MeshFileError(f"line {index + 1}: a word that is not an integer")
    return values


def _line_of_corner(face_lines: np.ndarray, per_face: np.ndarray, corner: int) -> int:
    face = int(np.searchsorted(np.cumsum(per_face), corner, side="right"))
    return int(face_lines[face]) + 1


def _triangles(corners: np.ndarray, per_face: np.ndarray):
    """((V,) corner standing for each vertex, (T, 3) int64 faces): one vertex per distinct
    (v, vt, vn) of the corners, polygons as fans from their first corner."""
    triangle_corners = fans(per_face)
    v, vt, vn = corners.T
    if (vt < 0).all() and (vn < 0).all():
        key = v
    else:
        span_t = int(vt.max()) + 2
        first = v * span_t + (vt + 1)
        _, key = np.unique(first, return_inverse=True)
        if (vn >= 0).any():
            _, key = np.unique(key.reshape(-1) * (int(vn.max()) + 2) + (vn + 1), return_inverse=True)
    key = key.reshape(-1)
    used = np.zeros(int(key.max()) + 1, dtype=bool)
    used[key] = True
    index = np.cumsum(used) - 1                           # keys in ascending order, unreferenced ones gone
    representative = np.empty(int(used.sum()), dtype=np.int64)
    representative[index[key]] = np.arange(len(key))
    return representative, index[key][triangle_corners]


# --------------------------------------------------------------------------- materials

def _materials(result: dict, lines: Lines, kinds: dict, face_lines: np.ndarray, per_face: np.ndarray,
               files: NamedFiles) -> None:
    """groups and materials of the result: faces use the material of the `usemtl` before them."""
    usemtl = kinds[b"usemtl"]
    names = [_rest(lines, index, 6) for index in usemtl.tolist()]
    library = _libraries(lines, kinds[b"mtllib"], files, set(names))   # read (or warned about) even if unused
    if not len(usemtl):
        return
    run = np.searchsorted(usemtl, face_lines) - 1                  # -1: before every usemtl
    slot_of_name: dict[str, int] = {}
    run_slot = np.full(len(usemtl) + 1, -1, dtype=np.int64)      # the last entry: no usemtl yet
    for number in np.unique(run[run >= 0]).tolist():
        slot_of_name.setdefault(names[number], len(slot_of_name))
        run_slot[number] = slot_of_name[names[number]]
    if len(slot_of_name) > limits.MAX_MESH_MATERIALS:
        raise MeshFileError(f"uses {len(slot_of_name)} materials, more than the limit of "
                            f"{limits.MAX_MESH_MATERIALS} (MAX_MESH_MATERIALS)")
    materials = [_material(name, library, files) for name in slot_of_name]
    if (run < 0).any():
        materials.append(None)
        run_slot[-1] = len(materials) - 1
    if all(m is None for m in materials):
        return
    face_slot = run_slot[run]
    result["groups"] = np.repeat(face_slot, per_face - 2)
    result["materials"] = tuple(materials)
    if any(m is not None and m.texture is not None for m in materials):
        result["colors"] = None          # a textured OBJ shows its texture (as trimesh, Blender and MeshLab)


def _rest(lines: Lines, index: int, skip: int) -> str:
    return lines.line(index)[skip:].strip().decode("utf-8", errors="replace")


def _libraries(lines: Lines, mtllib: np.ndarray, files: NamedFiles, wanted: set[str]) -> dict:
    """{material name: (statements, folder of its library, library name)} of the wanted materials
    of every library the file names (the first definition of a name wins); a library that cannot
    be read is a warning."""
    library: dict = {}
    files.libraries = []
    for index in mtllib.tolist():
        rest = _rest(lines, index, 6)
        for name in _library_names(rest, files):
            try:
                path, data = files.read(name, "material library")
            except FileProblem as problem:
                files.warn(f"{files.about(name, str(problem))}; its materials are the default one")
                continue
            files.libraries.append(name)
            for material, statements in parse_mtl(data, wanted).items():
                library.setdefault(material, (statements, path.parent, name))
    return library


def _library_names(rest: str, files: NamedFiles) -> list[str]:
    """The files of an `mtllib` line: the whole rest if that file is there (a name with spaces),
    else its words (the statement's list of files)."""
    words = rest.split()
    return [rest] if len(words) > 1 and files.exists(rest) else words


def parse_mtl(data: bytes, wanted: set[str] | None = None) -> dict[str, dict[str, list[str]]]:
    """{material name: {statement (lower case): its words}} of an MTL file (of the wanted
    materials only, where given); the last statement of a kind in a material counts."""
    materials: dict[str, dict[str, list[str]]] = {}
    current = None
    for line in data.decode("utf-8", errors="replace").splitlines():
        words = line.split()
        if not words or words[0].startswith("#"):
            continue
        key = words[0].lower()
        if key == "newmtl":
            name = line.strip()[6:].strip()
            current = materials.setdefault(name, {}) if wanted is None or name in wanted else None
        elif current is not None:
            current[key] = words[1:] if key != "map_kd" else [line.strip()[6:].strip()]
    return materials


# MTL statement (lower case) -> FileMaterial field, and the field's statement as MTL spells it
_FIELDS = (("ka", "ambient"), ("kd", "diffuse"), ("ks", "specular"), ("ke", "emissive"), ("ns", "shininess"))
_STATEMENT = {"ambient": "Ka", "diffuse": "Kd", "specular": "Ks", "emissive": "Ke", "shininess": "Ns", "alpha": "d"}
# map_Kd options and the numbers each takes (the texture transform ones are not applied)
_MAP_OPTIONS = {"-blendu": 1, "-blendv": 1, "-bm": 1, "-boost": 1, "-cc": 1, "-clamp": 1, "-imfchan": 1,
                "-mm": 2, "-o": 3, "-s": 3, "-t": 3, "-texres": 1, "-type": 1}


def _material(name: str, library: dict, files: NamedFiles):
    """The FileMaterial of a used material, or None (the default material) with a warning if no
    library defines it or its numbers are out of range."""
    if name not in library:
        where = (f"which {shown(files.libraries[0])} does not define" if len(files.libraries) == 1 else
                 "which none of its material libraries defines" if files.libraries else
                 "but it names no material library that can be read")
        files.warn(f"{files.mesh} uses material {shown(name)}, {where}; drawn with the default material")
        return None
    statements, folder, library_name = library[name]
    fields = {}
    for key, field in _FIELDS:
        if key in statements:
            fields[field] = _numbers(statements[key], key, name, library_name, files)
    if "d" in statements:
        fields["alpha"] = _numbers(statements["d"], "d", name, library_name, files)
    elif "tr" in statements:
        tr = _numbers(statements["tr"], "tr", name, library_name, files)
        fields["alpha"] = None if tr is None else [1.0 - tr[0]]
    fields = {k: (v if k not in ("shininess", "alpha") else v[0]) for k, v in fields.items() if v is not None}
    texture = None
    if "map_kd" in statements:
        image = _map_file(statements["map_kd"][0])
        if image:
            texture = files.texture(image, folder, f"material {shown(name, 40)} is drawn untextured")
    try:
        return geometry.FileMaterial(**fields, texture=texture)
    except SceneError as error:
        field, _, problem = str(error).partition(": ")
        files.warn(f"{shown(library_name)} material {shown(name, 40)}: {_STATEMENT.get(field, field)} {problem}; "
                   f"drawn with the default material")
        return None


def _numbers(words: list[str], key: str, material: str, library: str, files: NamedFiles):
    try:
        numbers = [float(w) for w in words[:3]]
    except ValueError:
        numbers = []
    if not numbers or (key in ("ns", "d", "tr") and len(numbers) != 1):
        files.warn(f"{shown(library)} material {shown(material, 40)}: {key} is not given as numbers; its "
                   f"default is used")
        return None
    return numbers


def _map_file(rest: str) -> str:
    """The file name of a `map_Kd` statement after its options (`-s 1 1 1`, `-clamp on` ...)."""
    words = rest.split()
    while words and words[0].lower() in _MAP_OPTIONS:
        most = _MAP_OPTIONS[words.pop(0).lower()]
        for _ in range(most):
            if len(words) > 1 and (_is_number(words[0]) or words[0].lower() in ("on", "off") or most == 1):
                words.pop(0)
    return " ".join(words)


def _is_number(word: str) -> bool:
    try:
        float(word)
    except ValueError:
        return False
    return True

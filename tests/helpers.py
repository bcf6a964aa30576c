"""Helpers shared by test modules (tests import them from here, never from each other).

Hand-made PreparedFrames in GL window coordinates for the reference and GPU tests, the
depth-pair frames with their closed-form winners (D24 rounding, reverse-Z float32), and a
counter of the GL calls a GLBackend makes.
"""
from __future__ import annotations

import numpy as np

from renderer import gl_calls, transforms
from renderer.mesh import MeshArrays
from renderer.prepare import DrawItem, PreparedFrame
from renderer.shading import LIGHT_DIRECTIONAL, EyeLight, EyeMaterial


# --- hand-made frames -----------------------------------------------------------------------------
def window_mvp(width: int, height: int) -> np.ndarray:
    """Object x, y are GL window pixels (origin bottom-left), object z is NDC z."""
    m = np.eye(4)
    m[0, 0], m[0, 3] = 2.0 / width, -1.0
    m[1, 1], m[1, 3] = 2.0 / height, -1.0
    return m


def material(emissive=(0.0, 0.0, 0.0), ambient=(0.0, 0.0, 0.0), diffuse=(0.0, 0.0, 0.0), alpha=1.0):
    return EyeMaterial(ambient=np.array(ambient, float), diffuse=np.array(diffuse, float),
                       specular=np.zeros(3), emissive=np.array(emissive, float), shininess=1.0, alpha=alpha)


def light_towards_viewer(ambient=(0.0, 0.0, 0.0)) -> EyeLight:
    """A white directional light shining along -z (l = +z, towards the eye), eye space."""
    return EyeLight(kind=LIGHT_DIRECTIONAL, position=np.array([0.0, 0.0, 1.0]), axis=np.zeros(3),
                    ambient=np.array(ambient, float), diffuse=np.ones(3), specular=np.zeros(3),
                    attenuation=np.array([1.0, 0.0, 0.0]), cos_cutoff=-1.0, exponent=0.0)


def item(positions, indices, *, mat=None, normals=None, shading="gouraud", mvp=None, model_view=None,
         two_sided=False, cull_back=False, mirrored=False, size=(16, 16)) -> DrawItem:
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    if normals is None:
        normals = np.tile([0.0, 0.0, 1.0], (len(positions), 1))
    model_view = np.eye(4) if model_view is None else model_view
    return DrawItem(mesh=MeshArrays(positions, normals, np.asarray(indices).reshape(-1, 3)), shading=shading,
                    two_sided=two_sided, cull_back=cull_back, mirrored=mirrored,
                    material=mat or material(emissive=(1.0, 1.0, 1.0)), model_view=model_view,
                    mvp=window_mvp(*size) if mvp is None else mvp,
                    normal_matrix=np.linalg.inv(model_view[:3, :3]).T)


def frame(draws, size=(16, 16), *, lights=(), background=(0.0, 0.0, 0.0, 1.0), reverse_z=False,
          projection=None, viewer_at_infinity=False) -> PreparedFrame:
    return PreparedFrame(width=size[0], height=size[1], background=np.array(background, float),
                         projection=np.eye(4) if projection is None else projection, view=np.eye(4),
                         lights=tuple(lights), global_ambient=np.zeros(3), blinn=False,
                         viewer_at_infinity=viewer_at_infinity, reverse_z=reverse_z, draws=tuple(draws))


def perspective_setup(width, height, fovy=60.0, near=1.0, far=20.0):
    return transforms.perspective(fovy, width / height, near, far)


# --- depth formats: D24 for standard frames, float32 for reverse-Z -------------------------------
F32 = np.float32
RED, GREEN = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)


def quarter_d24(m: int) -> int:
    """Closed form of llvmpipe's D24 value of the float32 depth z = m 2^-25, 2^23 <= m < 2^24.

    In [0.25, 0.5) the exact product z (2^24 - 1) = m/2 - m 2^-25 lies 0.25..0.5 below m/2;
    float32's spacing there is 0.5, so the float32 product is m/2 - 1/2. Rounded to the nearest
    integer, ties to even: (m - 1)/2 for odd m; m/2 - 1 or m/2 (whichever is even) for even m.
    With m = 4j + r that is 2j for r = 0, 1, 2 and 2j + 1 for r = 3: buckets of 3 and 1 float32
    values, where rounding the exact product would give 2j, 2j, 2j+1, 2j+1 and truncating
    the float32 product 2j-1, 2j, 2j, 2j+1.
    """
    j, r = divmod(m, 4)
    return 2 * j + (1 if r == 3 else 0)


def quarter_depth(m: int) -> float:
    return m * 2.0 ** -25


def depth_pairs_frame(pairs, *, reverse_z=False, lights=()):
    """Pair i: a red quad and then a green one over the 2 x 4 pixels at columns 2i, 2i + 1.

    pairs: (first, second) window depths, each a float (exact in float32) or (depth, t): the
    quad's vertices carry `depth` and its mvp adds t to the clip z, so the GPU's float32
    clip z is round(depth + t) while the float64 pipeline keeps depth + t exactly.
    """
    size = (2 * len(pairs), 4)
    draws = []
    for i, pair in enumerate(pairs):
        for spec, colour in zip(pair, (RED, GREEN)):
            depth, t = spec if isinstance(spec, tuple) else (spec, 0.0)
            z_ndc = depth if reverse_z else 2.0 * depth - 1.0     # window = (z_ndc + 1) / 2
            assert float(F32(z_ndc)) == z_ndc, "hand-made depths must be float32 values"
            mvp = window_mvp(*size)
            mvp[2, 3] = t
            corners = [(2 * i, 0, z_ndc), (2 * i + 2, 0, z_ndc), (2 * i + 2, 4, z_ndc), (2 * i, 4, z_ndc)]
            draws.append(item(corners, [[0, 1, 2], [0, 2, 3]], mvp=mvp, size=size,
                              mat=material(emissive=colour)))
    return frame(draws, size, lights=lights, reverse_z=reverse_z)


def pair_winners(f) -> list[str]:
    """'first', 'second' or 'none' per pair, read at each pair's pixels (all must agree)."""
    names = {(255, 0, 0): "first", (0, 255, 0): "second", (0, 0, 0): "none"}
    out = []
    for i in range(f.color.shape[1] // 2):
        seen = {tuple(int(c) for c in p[:3]) for p in f.color[:, 2 * i:2 * i + 2].reshape(-1, 4)}
        assert len(seen) == 1, f"pair {i}: mixed pixels {seen}"
        out.append(names[seen.pop()])
    return out


# (first, second) as m of z = m 2^-25 in [0.25, 0.5): the second is nearer by 1..2 float32 steps.
J = 2_400_001                                 # any j with 2^21 < j < 2^22 - 1: m in [2^23, 2^24)
D24_PAIRS = [(4 * J + 2, 4 * J + 1),          # one D24 value: tie, the first stays
             (4 * J + 1, 4 * J),              # tie (truncation would separate them)
             (4 * J + 2, 4 * J),              # tie, two float32 steps apart (every other rule separates)
             (4 * J + 3, 4 * J + 2),          # 2j+1 against 2j: the second wins (exact rounding: tie)
             (4 * J + 4, 4 * J + 3),          # 2j+2 against 2j+1: the second wins
             (4 * J, 4 * J - 1)]              # 2j against 2j-1: the second wins


def d24_pair_expectation():
    """Pairs of window depths and the winner of each under LESS on D24 values (closed form)."""
    pairs = [(quarter_depth(a), quarter_depth(b)) for a, b in D24_PAIRS]
    winners = ["second" if quarter_d24(b) < quarter_d24(a) else "first" for a, b in D24_PAIRS]
    # In [0.5, 1) float32 and D24 have the same spacing: one float32 step is one D24 step.
    pairs.append((0.75, float(np.nextafter(F32(0.75), F32(0)))))
    winners.append("second")
    # z_ndc = 1 - 2^-24 (the float32 below 1): window depth 1 - 2^-25 rounds to 1.0 in float32,
    # D24 16777215 = the cleared value, fails LESS. 1 - 2^-23 gives 1 - 2^-24, D24 16777214.
    pairs.append((1.0 - 2.0 ** -25, 1.0 - 2.0 ** -25))
    winners.append("none")
    pairs.append((1.0 - 2.0 ** -24, 1.0 - 2.0 ** -24))
    winners.append("first")
    return pairs, winners


# Reverse-Z pairs around 0.5 (float32 spacing 2^-24 above it): the second quad's clip z is
# 0.5 + t, which float32 rounds to 0.5 (a tie: the first stays) or to 0.5 + 2^-24 (GREATER wins).
REVERSE_Z_PAIRS = [(0.5, (0.5, 2.0 ** -30), "first"),        # far below half a step
                   (0.5, (0.5, 2.0 ** -25), "first"),        # exactly half a step: ties to even, 0.5
                   (0.5, (0.5, 3.0 * 2.0 ** -26), "second"),  # 3/4 step: rounds up
                   (0.5, (0.5, 2.0 ** -24), "second"),
                   # Where D24 ties (4j and 4j+1 share a D24 value) float32 still separates.
                   (quarter_depth(4 * J), quarter_depth(4 * J + 1), "second")]


# --- GPU against the reference --------------------------------------------------------------------
def assert_matches_reference(gpu, prepared):
    """The GPU frame equals the reference's within compare's default tolerances (float32 GPU
    arithmetic against float64), off the reference's exclusion mask. Returns the reference frame."""
    from renderer import reference
    from renderer.compare import compare
    from renderer.shading import to_unorm8

    ref = reference.render_prepared(prepared)
    background = tuple(int(v) for v in to_unorm8(prepared.background))
    report = compare(gpu.color, ref.color, exclude=ref.edge_mask, background=background)
    assert report.passed, str(report)
    return ref


# --- scenes ----------------------------------------------------------------------------------------
def icosphere_scene(directory, subdivisions: int = 4):
    """(Scene, triangles): a Phong-lit unit icosphere (a binary PLY file written in `directory`)
    filling most of a 64x64 view, as the benchmark's small viewports draw it."""
    import trimesh

    from renderer.scene import Scene

    path = directory / f"icosphere{subdivisions}.ply"
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    sphere.export(path)
    return Scene.from_dict({
        "background": [0.08, 0.09, 0.11, 1.0], "ambient": [0.06, 0.06, 0.07],
        "camera": {"eye": [0.0, 0.6, 3.2], "target": [0, 0, 0], "fovy": 45.0, "near": 0.5, "far": 20.0},
        "lights": [{"type": "point", "position": [3.0, 4.0, 5.0], "specular": [1, 1, 1]}],
        "materials": {"m": {"ambient": [0.3, 0.1, 0.1], "diffuse": [0.8, 0.25, 0.2], "specular": [0.6, 0.6, 0.6],
                            "shininess": 40.0}},
        "objects": [{"mesh": str(path), "material": "m", "shading": "phong"}]}), len(sphere.faces)


# --- GL calls ---------------------------------------------------------------------------------------
def counted_gl_calls(backend):
    """renderer.gl_calls.counted_gl_calls of `backend` (a GLBackend), its raw GL functions included."""
    return gl_calls.counted_gl_calls(backend._raw)


# --- files for dataset batches --------------------------------------------------------------------
TETRA_OBJ = """mtllib tetra.mtl
v 0 0 0
v 1 0 0
v 0 1 0
v 0 0 1
vt 0 0
vt 1 0
vt 0 1
usemtl painted
f 1/1 3/3 2/2
f 1/1 2/2 4/3
f 1/1 4/3 3/2
f 2/1 3/2 4/3
"""
TETRA_MTL = "newmtl painted\nKa 0.4 0.3 0.2\nKd 0.9 0.6 0.3\nmap_Kd stripes.png\n"


def copied_scenes(directory) -> list:
    """teapot.toml and teapots.toml, the shipped scenes, copied into `directory` (their stems
    name a batch's folders)."""
    import shutil
    from pathlib import Path

    from renderer.resources import default_scene_path

    shipped = default_scene_path().parent
    return [Path(shutil.copy(shipped / name, Path(directory) / name)) for name in ("teapot.toml", "teapots.toml")]


def tree(directory) -> dict:
    """{path relative to directory: bytes} of every regular file below it."""
    return {str(p.relative_to(directory)): p.read_bytes() for p in sorted(directory.rglob("*")) if p.is_file()}


def run_command(argv, capsys) -> tuple:
    """(exit code, standard output, standard error) of renderer.cli.main(argv), argparse's exits too."""
    from renderer.cli import main

    try:
        code = main([str(a) for a in argv])
    except SystemExit as exit:
        code = exit.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def write_tetra(directory):
    """tetra.obj: a tetrahedron whose .mtl material carries a striped texture (in the file's
    folder), so that its scene holds a Mesh, a FileMaterial and a Texture."""
    from pathlib import Path

    from PIL import Image

    directory = Path(directory)
    (directory / "tetra.obj").write_text(TETRA_OBJ)
    (directory / "tetra.mtl").write_text(TETRA_MTL)
    stripes = np.zeros((8, 8, 3), np.uint8)
    stripes[::2] = (250, 40, 40)
    stripes[1::2] = (40, 200, 250)
    Image.fromarray(stripes).save(directory / "stripes.png")
    return directory / "tetra.obj"


# --- mesh files -----------------------------------------------------------------------------------
def corner_rows(mesh, *names, decimals: int | None = None) -> np.ndarray:
    """(T, 9 k) float64: each triangle's corners' positions (then the named per-vertex arrays of
    the renderer.Mesh, normals made unit), each triangle turned to start at its smallest corner
    (winding kept), rows sorted (by the values rounded to `decimals` where given, so that two
    readers' roundings apart sort alike): equal for two meshes of the same triangles however
    their vertices and triangles are ordered."""
    faces = np.asarray(mesh.faces)
    corners = np.asarray(mesh.positions, np.float64)[faces]
    if decimals is not None:
        corners = np.round(corners, decimals)
    best = np.zeros(len(faces), dtype=int)
    for k in (1, 2):
        a, b = corners[np.arange(len(faces)), best], corners[:, k]
        less = (b[:, 0] < a[:, 0]) | ((b[:, 0] == a[:, 0]) & ((b[:, 1] < a[:, 1]) |
                                                             ((b[:, 1] == a[:, 1]) & (b[:, 2] < a[:, 2]))))
        best = np.where(less, k, best)
    faces = np.take_along_axis(faces, (best[:, None] + np.arange(3)) % 3, axis=1)
    arrays = [np.asarray(mesh.positions, np.float64)]
    for name in names:
        values = np.asarray(getattr(mesh, name), np.float64)
        if name == "normals":
            values = values / np.linalg.norm(values, axis=1, keepdims=True)
        arrays.append(values)
    rows = np.hstack([a[faces].reshape(len(faces), -1) for a in arrays])
    keys = rows if decimals is None else np.round(rows, decimals)
    return rows[np.lexsort(keys.T[::-1])]


class GltfBuilder:
    """A glTF 2.0 document made in memory: accessors of NumPy arrays in one binary buffer, meshes,
    nodes (roots of the one scene unless given as children), materials and images; `write` puts
    it in a .gltf with its .bin beside it (or in a data URI) or in a .glb."""

    COMPONENTS = {np.dtype(np.float32): 5126, np.dtype(np.uint32): 5125, np.dtype(np.uint16): 5123,
                  np.dtype(np.uint8): 5121, np.dtype(np.int16): 5122, np.dtype(np.int8): 5120}
    TYPES = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4"}

    def __init__(self):
        self.doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": []}], "nodes": [], "meshes": [],
                    "accessors": [], "bufferViews": [], "buffers": [{"byteLength": 0}]}
        self.blob = bytearray()

    def view(self, data: bytes, **extra) -> int:
        while len(self.blob) % 4:
            self.blob.append(0)
        self.doc["bufferViews"].append({"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data), **extra})
        self.blob += data
        return len(self.doc["bufferViews"]) - 1

    def accessor(self, array, normalized: bool = False, **extra) -> int:
        array = np.ascontiguousarray(array)
        array = array.reshape(len(array), -1)
        entry = {"bufferView": self.view(array.tobytes()), "componentType": self.COMPONENTS[array.dtype],
                 "count": len(array), "type": self.TYPES[array.shape[1]], **extra}
        if normalized:
            entry["normalized"] = True
        if array.shape[1] == 3 and array.dtype == np.float32:
            entry["min"], entry["max"] = array.min(0).tolist(), array.max(0).tolist()
        self.doc["accessors"].append(entry)
        return len(self.doc["accessors"]) - 1

    def mesh(self, positions, indices=None, *, normals=None, uvs=None, colors=None, material=None, mode=None,
             primitives=None) -> int:
        """A mesh of one primitive (or of several: primitives, a list of such dicts)."""
        if primitives is None:
            primitive = {"attributes": {"POSITION": self.accessor(np.asarray(positions, np.float32))}}
            if indices is not None:
                primitive["indices"] = self.accessor(np.asarray(indices, np.uint32).reshape(-1))
            for name, values in (("NORMAL", normals), ("TEXCOORD_0", uvs), ("COLOR_0", colors)):
                if values is not None:
                    values = np.asarray(values)
                    primitive["attributes"][name] = self.accessor(values if values.dtype != np.float64 else
                                                                  values.astype(np.float32),
                                                                  normalized=values.dtype.kind in "iu")
            if material is not None:
                primitive["material"] = material
            if mode is not None:
                primitive["mode"] = mode
            primitives = [primitive]
        self.doc["meshes"].append({"primitives": primitives})
        return len(self.doc["meshes"]) - 1

    def node(self, mesh=None, children=(), root: bool = True, **fields) -> int:
        node = {**fields}
        if mesh is not None:
            node["mesh"] = mesh
        if children:
            node["children"] = list(children)
        self.doc["nodes"].append(node)
        index = len(self.doc["nodes"]) - 1
        if root:
            self.doc["scenes"][0]["nodes"].append(index)
        return index

    def material(self, **fields) -> int:
        self.doc.setdefault("materials", []).append(fields)
        return len(self.doc["materials"]) - 1

    def texture(self, image: dict) -> int:
        """A texture of an image entry ({"uri": ...} or {"bufferView": ..., "mimeType": ...})."""
        self.doc.setdefault("images", []).append(image)
        self.doc.setdefault("textures", []).append({"source": len(self.doc["images"]) - 1})
        return len(self.doc["textures"]) - 1

    def write(self, path, binary: str = "file"):
        """path (.gltf or .glb); for .gltf the buffer is a file (path's stem + .bin) or, with
        binary "data", a data URI."""
        import base64
        import json
        from pathlib import Path

        path = Path(path)
        while len(self.blob) % 4:
            self.blob.append(0)
        doc = json.loads(json.dumps(self.doc))
        doc["buffers"][0]["byteLength"] = len(self.blob)
        if path.suffix == ".glb":
            text = json.dumps(doc).encode()
            text += b" " * (-len(text) % 4)
            chunks = (len(text).to_bytes(4, "little") + b"JSON" + text
                      + len(self.blob).to_bytes(4, "little") + b"BIN\x00" + bytes(self.blob))
            path.write_bytes(b"glTF" + (2).to_bytes(4, "little") + (12 + len(chunks)).to_bytes(4, "little") + chunks)
        else:
            if binary == "data":
                doc["buffers"][0]["uri"] = "data:application/octet-stream;base64," + base64.b64encode(self.blob).decode()
            else:
                doc["buffers"][0]["uri"] = path.stem + ".bin"
                (path.parent / (path.stem + ".bin")).write_bytes(bytes(self.blob))
            path.write_text(json.dumps(doc))
        return path

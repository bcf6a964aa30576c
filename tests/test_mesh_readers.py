"""The renderer's mesh readers (renderer/mesh_files.py and the readers it calls) against trimesh
(an independent reader) on files trimesh writes, and on hand-written files of each statement
the formats allow: positions, faces, normals, texture coordinates, colours, node transforms.
RENDERER_MODELS=/folder adds a (slow) comparison over every mesh file in that folder."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import trimesh
from PIL import Image

from helpers import GltfBuilder, corner_rows
from renderer.errors import SceneError
from renderer.geometry import from_trimesh
from renderer.mesh_files import load_geometry


def checker_material() -> trimesh.visual.material.SimpleMaterial:
    image = Image.fromarray((np.indices((8, 8)).sum(0) % 2 * 255).astype(np.uint8)).convert("RGB")
    return trimesh.visual.material.SimpleMaterial(image=image, diffuse=[200, 200, 200, 255])


def shapes() -> dict[str, trimesh.Trimesh]:
    ball = trimesh.creation.icosphere(2)
    ball.vertex_normals                                # cached: trimesh writes them
    box = trimesh.creation.box((1, 2, 3))
    box.visual.vertex_colors = (np.arange(len(box.vertices) * 4).reshape(-1, 4) * 9 % 256).astype(np.uint8)
    quad = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 3]], process=False)
    quad.visual = trimesh.visual.TextureVisuals(uv=[[0, 0], [1, 0], [1, 1], [0, 1]], material=checker_material())
    return {"ball": ball, "box": box, "quad": quad}


# (format, shape, the per-vertex arrays both readers must give alike)
WRITTEN = [("obj", "ball", ("normals",)), ("obj", "box", ()), ("obj", "quad", ("uvs",)),
           ("ply", "ball", ("normals",)), ("ply", "box", ("colors",)), ("ply", "quad", ("uvs",)),
           ("stl", "ball", ()), ("stl", "box", ()), ("off", "ball", ()), ("off", "box", ()),
           ("glb", "ball", ("normals",)), ("glb", "box", ("colors",)), ("glb", "quad", ("uvs",)),
           ("gltf", "ball", ("normals",))]


@pytest.mark.parametrize("kind, shape, names", WRITTEN, ids=[f"{k}-{s}" for k, s, _ in WRITTEN])
def test_files_trimesh_writes_read_as_trimesh_reads_them(tmp_path, kind, shape, names):
    path = tmp_path / f"{shape}.{kind}"
    shapes()[shape].export(path)
    ours = load_geometry(path)
    theirs = from_trimesh(trimesh.load(path, process=False))
    assert ours.warnings == ()
    assert len(ours.faces) == len(theirs.faces) > 0
    np.testing.assert_allclose(corner_rows(ours, *names), corner_rows(theirs, *names), rtol=0, atol=1e-6)
    if shape == "quad" and kind != "ply":            # the texture the file names, as trimesh reads it
        ours_texture, = [m.texture for m in ours.materials if m is not None]
        np.testing.assert_array_equal(ours_texture.rgba[..., :3], theirs.materials[0].texture.rgba[..., :3])


def test_binary_and_ascii_files_of_a_format_read_alike(tmp_path):
    ball = shapes()["ball"]
    for kind in ("ply", "stl"):
        (tmp_path / f"b.{kind}").write_bytes(trimesh.exchange.export.export_mesh(ball, None, file_type=kind,
                                                                                 encoding="binary")
                                             if kind == "ply" else ball.export(file_type="stl"))
        (tmp_path / f"a.{kind}").write_bytes(ball.export(file_type=kind, encoding="ascii") if kind == "ply" else
                                             ball.export(file_type="stl_ascii").encode())
        binary, text = load_geometry(tmp_path / f"b.{kind}"), load_geometry(tmp_path / f"a.{kind}")
        np.testing.assert_allclose(binary.positions, text.positions, rtol=1e-6, atol=1e-6)
        np.testing.assert_array_equal(binary.faces, text.faces)


# --------------------------------------------------------------------------- OBJ

def test_obj_statements_as_the_format_gives_them(tmp_path):
    """Negative indices, polygons as fans from their first corner, v/vt, v//vn, v/vt/vn and
    empty places, vertex colours, CRLF, tabs, indented lines, comments and continued lines;
    `o`, `g`, `s` and `l` skipped."""
    path = tmp_path / "all.obj"
    path.write_bytes(b"# comment\r\no thing\r\nv 0 0 0 1 0 0\r\nv 1 0 0 0 1 0\r\n  v 1 1 0 0 0 1\r\n"
                     b"v\t0 1 0  1 1 1\r\nvt 0 0\nvt 1 0\nvt 1 1\nvn 0 0 1\ng part\ns 1\n"
                     b"f -4/1/1 -3/2/1 \\\n -2/3/1 -1/2/1\nl 1 2\nf 1/1/ 3/3/ 4/2/\nf 1//1 2//1 3//1\n")
    mesh = load_geometry(path)
    # the quad as a fan (1 2 3), (1 3 4); then (1 3 4) with texture coordinates; then (1 2 3)
    corners = mesh.positions[mesh.faces]
    np.testing.assert_array_equal(corners[:, :, :2], [[[0, 0], [1, 0], [1, 1]], [[0, 0], [1, 1], [0, 1]],
                                                      [[0, 0], [1, 1], [0, 1]], [[0, 0], [1, 0], [1, 1]]])
    np.testing.assert_array_equal(mesh.colors[mesh.faces[0], :3], np.eye(3))
    assert mesh.normals is None                      # the second face has none
    np.testing.assert_array_equal(mesh.uvs[mesh.faces[2]], [[0, 0], [1, 1], [1, 0]])
    np.testing.assert_array_equal(mesh.uvs[mesh.faces[3]], 0.0)   # no vt there: (0, 0)


def test_obj_unreferenced_vertices_are_left_out(tmp_path):
    """A `v` no face uses (a far-away point) would widen the box the camera frames."""
    path = tmp_path / "stray.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 1e6 1e6 1e6\nv 0 1 0\nf 1 2 4\n")
    mesh = load_geometry(path)
    assert len(mesh.positions) == 3 and mesh.positions.max() == 1.0


def test_obj_names_with_spaces_and_options(tmp_path):
    """`mtllib` with a name with spaces (or a list of files), map_Kd options before the name,
    names written with Windows' backslashes."""
    (tmp_path / "tex dir").mkdir()
    Image.fromarray(np.full((2, 2, 3), 200, np.uint8)).save(tmp_path / "tex dir" / "skin.png")
    (tmp_path / "my lib.mtl").write_text("newmtl a\nKd 1 0 0\nmap_Kd -s 1 1 1 -clamp on tex dir\\skin.png\n")
    (tmp_path / "b.mtl").write_text("newmtl b\nKd 0 0 1\n")
    (tmp_path / "m.obj").write_text("mtllib my lib.mtl\nmtllib b.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\n"
                                    "usemtl a\nf 1/1 2/1 3/1\nusemtl b\nf 1 3 2\n")
    mesh = load_geometry(tmp_path / "m.obj")
    assert mesh.warnings == ()
    a, b = mesh.materials
    assert a.diffuse == (1.0, 0.0, 0.0) and a.texture.rgba.shape == (2, 2, 4) and b.diffuse == (0.0, 0.0, 1.0)
    np.testing.assert_array_equal(mesh.groups, [0, 1])


# --------------------------------------------------------------------------- PLY, STL, OFF

def ply_header(fmt: str, vertices: int, faces: int, extra: str = "") -> bytes:
    return (f"ply\nformat {fmt} 1.0\ncomment made by hand\nelement vertex {vertices}\nproperty float x\n"
            f"property float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
            f"element face {faces}\nproperty list uchar int vertex_indices\n{extra}end_header\n").encode()


def test_ply_byte_orders_ascii_and_polygons_of_several_sizes_read_alike(tmp_path):
    """A triangle and a quad (so the binary lists differ in length: element by element) and a
    skipped element after them, in ASCII and both byte orders."""
    points = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0]], np.float32)
    colors = np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255], [255, 255, 255], [0, 0, 0]], np.uint8)
    faces = [[0, 1, 2], [1, 4, 2, 3]]
    edge = "element edge 1\nproperty int vertex1\nproperty int vertex2\n"
    text = ply_header("ascii", 5, 2, edge) + b"".join(
        " ".join(map(str, [*p, *c])).encode() + b"\n" for p, c in zip(points.tolist(), colors.tolist()))
    text += b"3 0 1 2\n4 1 4 2 3\n0 1\n"
    (tmp_path / "a.ply").write_bytes(text)
    for order, name in (("<", "binary_little_endian"), (">", "binary_big_endian")):
        body = b"".join(p.astype(order + "f4").tobytes() + c.tobytes() for p, c in zip(points, colors))
        body += b"".join(bytes([len(f)]) + np.array(f, order + "i4").tobytes() for f in faces)
        body += np.array([0, 1], order + "i4").tobytes()
        (tmp_path / f"{name}.ply").write_bytes(ply_header(name, 5, 2, edge) + body)
    meshes = [load_geometry(tmp_path / f"{n}.ply") for n in ("a", "binary_little_endian", "binary_big_endian")]
    for mesh in meshes:
        np.testing.assert_array_equal(mesh.positions, points)
        np.testing.assert_array_equal(mesh.faces, [[0, 1, 2], [1, 4, 2], [1, 2, 3]])
        np.testing.assert_allclose(mesh.colors[:, :3], colors / 255.0)


def test_ply_triangle_strips_and_per_corner_texture_coordinates(tmp_path):
    strip = tmp_path / "strip.ply"
    strip.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\n"
                      b"element tristrips 1\nproperty list int int vertex_indices\nend_header\n"
                      b"0 0 0\n1 0 0\n0 1 0\n1 1 0\n2 1 0\n6 0 1 2 3 -1 4\n")
    # strip 0 1 2 3: (0 1 2) and (2 1 3) turned; the restart leaves 4 alone
    np.testing.assert_array_equal(load_geometry(strip).faces, [[0, 1, 2], [2, 1, 3]])
    corners = tmp_path / "corners.ply"
    corners.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                        b"element face 2\nproperty list uchar int vertex_indices\nproperty list uchar float texcoord\n"
                        b"end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2 6 0 0 1 0 0 1\n3 0 2 1 6 0.5 0.5 0 1 1 0\n")
    mesh = load_geometry(corners)
    assert len(mesh.positions) == 4                 # vertex 0 twice (two uvs), 1 and 2 once (the same uvs)
    np.testing.assert_array_equal(mesh.uvs[mesh.faces], [[[0, 0], [1, 0], [0, 1]], [[0.5, 0.5], [0, 1], [1, 0]]])


def test_stl_binary_known_by_its_size_even_if_it_starts_with_solid(tmp_path):
    ball = shapes()["ball"]
    data = bytearray(ball.export(file_type="stl"))
    data[:5] = b"solid"                            # some exporters write this into the binary header
    (tmp_path / "b.stl").write_bytes(bytes(data))
    two = ("solid a\n" + "".join(f"facet normal 0 0 1\n outer loop\n  vertex {x} 0 0\n  vertex {x + 1} 0 0\n"
                                 f"  vertex {x} 1 0\n endloop\nendfacet\n" for x in (0, 5)) + "endsolid a\n"
           "solid b\nfacet normal 0 0 1\nouter loop\nvertex 9 9 9\nvertex 10 9 9\nvertex 9 10 9\nendloop\nendfacet\n"
           "endsolid b\n")
    (tmp_path / "two.stl").write_text(two)
    assert load_geometry(tmp_path / "b.stl").triangle_count == len(ball.faces)
    mesh = load_geometry(tmp_path / "two.stl")
    assert mesh.triangle_count == 3 and mesh.positions.max() == 10.0


def test_off_counts_comments_and_polygons(tmp_path):
    path = tmp_path / "m.off"
    path.write_text("# made by hand\nOFF 5 2 0\n0 0 0\n1 0 0\n1 1 0 # a comment\n0 1 0\n2 0 0\n"
                    "3 0 1 4\n4 0 1 2 3 255 0 0\n")
    mesh = load_geometry(path)
    np.testing.assert_array_equal(mesh.faces, [[0, 1, 4], [0, 1, 2], [0, 2, 3]])


# --------------------------------------------------------------------------- glTF

TRIANGLE = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)


def rotation_z(degrees: float) -> np.ndarray:
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])


def test_gltf_nodes_draw_their_meshes_with_their_world_transforms(tmp_path):
    """A mesh drawn by three nodes (instancing): a root with T, R (quaternion) and S, its child with
    a column-major matrix, and a mirroring node, whose faces turn to stay front faces."""
    gltf = GltfBuilder()
    mesh = gltf.mesh(TRIANGLE, [0, 1, 2], normals=np.tile([0, 0, 1], (3, 1)).astype(np.float32))
    half = np.sin(np.radians(45))
    child_matrix = np.eye(4)
    child_matrix[:3, 3] = [0, 0, 5]
    child = gltf.node(mesh, root=False, matrix=child_matrix.T.reshape(-1).tolist())
    gltf.node(mesh, children=[child], translation=[10, 0, 0], rotation=[0, 0, half, half], scale=[2, 2, 2])
    gltf.node(mesh, scale=[-1, 1, 1])
    for path in (gltf.write(tmp_path / "nodes.gltf"), gltf.write(tmp_path / "nodes.glb"),
                 gltf.write(tmp_path / "data.gltf", binary="data")):
        loaded = load_geometry(path)
        assert loaded.triangle_count == 3 and loaded.warnings == ()
        root = np.array([[1, 0, 0, 10], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]) @ rotation_z(90) @ np.diag([2, 2, 2, 1])
        expected = [(root, TRIANGLE), (root @ child_matrix, TRIANGLE), (np.diag([-1, 1, 1, 1]), TRIANGLE)]
        for k, (matrix, points) in enumerate(expected):
            corners = loaded.positions[loaded.faces[k]]
            moved = points @ matrix[:3, :3].T + matrix[:3, 3]
            if k == 2:
                moved = moved[::-1]                      # mirrored: the winding turned
            np.testing.assert_allclose(corners, moved, atol=1e-12)
        normals = loaded.normals[loaded.faces[:, 0]]
        np.testing.assert_allclose(normals / np.linalg.norm(normals, axis=1, keepdims=True),
                                   [[0, 0, 1], [0, 0, 1], [0, 0, 1]], atol=1e-12)


def test_gltf_modes_sparse_accessors_strides_and_normalized_attributes(tmp_path):
    gltf = GltfBuilder()
    points = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [2, 0, 0]], np.float32)
    strip = gltf.mesh(points, [0, 1, 2, 3], mode=5)
    fan = gltf.mesh(points, [0, 1, 3, 2], mode=6)
    gltf.node(strip)
    gltf.node(fan, translation=[0, 0, 1])
    # interleaved POSITION and TEXCOORD_0 (uint16, normalized) in one strided view, sparse POSITION
    records = np.zeros(3, dtype=[("p", "<f4", 3), ("uv", "<u2", 2)])
    records["p"] = TRIANGLE
    records["uv"] = [[0, 0], [65535, 0], [0, 65535]]
    view = gltf.view(records.tobytes(), byteStride=records.itemsize)
    gltf.doc["accessors"] += [{"bufferView": view, "componentType": 5126, "count": 3, "type": "VEC3"},
                              {"bufferView": view, "byteOffset": 12, "componentType": 5123, "normalized": True,
                               "count": 3, "type": "VEC2"}]
    sparse_view = gltf.view(np.array([2], "<u4").tobytes() + np.array([[0, 2, 0]], "<f4").tobytes())
    gltf.doc["accessors"][-2]["sparse"] = {"count": 1, "indices": {"bufferView": sparse_view, "componentType": 5125},
                                           "values": {"bufferView": sparse_view, "byteOffset": 4}}
    colors = gltf.accessor(np.array([[255, 0, 0, 255], [0, 255, 0, 255], [0, 0, 255, 128]], np.uint8),
                           normalized=True)
    count = len(gltf.doc["accessors"])
    interleaved = gltf.mesh(None, primitives=[{"attributes": {"POSITION": count - 3, "TEXCOORD_0": count - 2,
                                                              "COLOR_0": colors}}])
    gltf.node(interleaved, translation=[0, 0, 2])
    loaded = load_geometry(gltf.write(tmp_path / "modes.glb"))
    corners = loaded.positions[loaded.faces]
    np.testing.assert_array_equal(corners[:2, :, :2], [[[0, 0], [1, 0], [0, 1]], [[0, 1], [1, 0], [1, 1]]])  # strip
    np.testing.assert_array_equal(corners[2:4, :, :2], [[[0, 0], [1, 0], [1, 1]], [[0, 0], [1, 1], [0, 1]]])  # fan
    np.testing.assert_array_equal(corners[4], [[0, 0, 2], [1, 0, 2], [0, 2, 2]])     # the sparse substitution
    np.testing.assert_allclose(loaded.uvs[loaded.faces[4]], [[0, 1], [1, 1], [0, 0]])  # v flipped
    np.testing.assert_allclose(loaded.colors[loaded.faces[4]], [[1, 0, 0, 1], [0, 1, 0, 1], [0, 0, 1, 128 / 255]])
    np.testing.assert_array_equal(loaded.colors[loaded.faces[0]], 1.0)   # parts without COLOR_0: white


def test_gltf_materials(tmp_path):
    """Metallic-roughness to Phong (geometry.file_material's mapping), emissive strength, OPAQUE
    ignoring the texture's alpha, the texture's TEXCOORD set."""
    png = tmp_path / "skin.png"
    Image.fromarray(np.dstack([np.full((2, 2, 3), 100, np.uint8), np.full((2, 2), 10, np.uint8)])).save(png)
    gltf = GltfBuilder()
    texture = gltf.texture({"uri": "skin.png"})
    plain = gltf.material(pbrMetallicRoughness={"baseColorFactor": [0.5, 0.25, 1, 1], "metallicFactor": 0.5,
                                                "roughnessFactor": 0.5},
                          emissiveFactor=[1, 0.5, 0], extensions={"KHR_materials_emissive_strength": {"emissiveStrength": 2}})
    opaque = gltf.material(pbrMetallicRoughness={"baseColorTexture": {"index": texture, "texCoord": 1}})
    blended = gltf.material(pbrMetallicRoughness={"baseColorTexture": {"index": texture}}, alphaMode="BLEND")
    uv0, uv1 = np.zeros((3, 2), np.float32), np.array([[0, 0], [1, 0], [0, 1]], np.float32)
    for material in (plain, opaque, blended):
        mesh = gltf.mesh(TRIANGLE, [0, 1, 2], uvs=uv0, material=material)
        gltf.doc["meshes"][mesh]["primitives"][0]["attributes"]["TEXCOORD_1"] = gltf.accessor(uv1)
        gltf.node(mesh)
    loaded = load_geometry(gltf.write(tmp_path / "materials.gltf"))
    first, second, third = loaded.materials
    assert first.diffuse == (0.5, 0.25, 1.0) and first.emissive == (2.0, 1.0, 0.0)
    np.testing.assert_allclose(first.specular, [0.04 * 0.5 + 0.5 * 0.5, 0.04 * 0.5 + 0.25 * 0.5, 0.04 * 0.5 + 0.5])
    assert first.shininess == pytest.approx(30.0)
    assert (second.texture.rgba[..., 3] == 255).all() and second.alpha == 1.0        # OPAQUE
    assert (third.texture.rgba[..., 3] == 10).all() and third.texture.translucent    # BLEND
    np.testing.assert_allclose(loaded.uvs[loaded.faces[1]], [[0, 1], [1, 1], [0, 0]])  # TEXCOORD_1, flipped


# --------------------------------------------------------------------------- real models

MODELS = os.environ.get("RENDERER_MODELS")


def _in_order(mesh, name: str) -> np.ndarray:
    values = np.asarray(getattr(mesh, name), np.float64)
    if name == "normals":
        values = values / np.linalg.norm(values, axis=1, keepdims=True)
    return values[np.asarray(mesh.faces)]


@pytest.mark.slow
@pytest.mark.skipif(not MODELS, reason="set RENDERER_MODELS to a folder of mesh files to compare with trimesh")
def test_real_models_read_as_trimesh_reads_them():
    """Every mesh file trimesh reads into triangles gives the same triangles here (positions;
    normals, texture coordinates and colours where both have them)."""
    suffixes = {".obj", ".ply", ".stl", ".off", ".glb", ".gltf"}
    checked, differing = 0, []
    for path in sorted(p for p in Path(MODELS).rglob("*") if p.suffix.lower() in suffixes):
        try:
            theirs = from_trimesh(trimesh.load(path, process=False))
        except Exception:                          # trimesh reads no triangles: nothing to compare with
            continue
        try:
            ours = load_geometry(path)
        except SceneError as error:
            differing.append(f"{path.name}: {error}")
            continue
        checked += 1
        scale = max(1.0, float(np.abs(theirs.positions).max()))
        for name, tolerance in (("positions", 1e-5 * scale), ("normals", 1e-5), ("uvs", 1e-5), ("colors", 1 / 255)):
            if name != "positions" and (getattr(ours, name) is None or getattr(theirs, name) is None):
                continue                           # trimesh keeps colours of textured meshes and uvs of untextured ones
            extra = () if name == "positions" else (name,)
            # The same triangles in the same order, or in another (trimesh orders a file's parts its own way)
            if not any(a.shape == b.shape and np.allclose(a, b, rtol=0, atol=tolerance) for a, b in (
                    (_in_order(ours, name), _in_order(theirs, name)),
                    (corner_rows(ours, *extra), corner_rows(theirs, *extra)),
                    (corner_rows(ours, *extra, decimals=int(3 - np.log10(scale))),
                     corner_rows(theirs, *extra, decimals=int(3 - np.log10(scale)))))):
                differing.append(f"{path.name} {name}")
    assert checked and not differing, differing


def test_integer_words_read_alike_on_both_paths():
    """text_tables.ints reads unsigned words with np.fromstring and the rest by digit columns: both
    give int(word) for every word of up to 18 digits, none where a word is no integer or longer,
    and nothing (not a 0) for a text of blanks alone."""
    from renderer.text_tables import ints

    rng = np.random.default_rng(3)
    for signed in (False, True):
        numbers = rng.integers(0, 10 ** rng.integers(1, 19, 4000), dtype=np.int64)
        if signed:
            numbers = np.where(rng.random(4000) < 0.5, -numbers, numbers)
        separators = rng.choice([" ", "  ", "\n", " \n "], 4000)
        text = "".join(f"{n}{s}" for n, s in zip(numbers.tolist(), separators)).encode()
        np.testing.assert_array_equal(ints(text), numbers)
        np.testing.assert_array_equal(ints(b"  " + text), numbers)        # leading blanks
    for text in (b"", b" ", b" \n \n"):
        assert ints(text).tolist() == []
    for text in (b"1 2x 3", b"1 1000000000000000000", b"12345678901234567890", b"1 - 2", b"1-2", b"1.5"):
        assert ints(text) is None, text

"""Mesh files as users find them and as attackers make them.

Imperfect but usable (a missing, refused or broken material library or texture, a material
beyond the ranges): a one-line warning naming the file and why, the default in its place, the
render goes on; strict (--strict) makes it the error. Unusable or hostile (instanced glTF, node
cycles, huge named files, decompression bombs): one line, exit 2, before anything is built.
"""
from __future__ import annotations

import os
import struct
import warnings
import zlib
from pathlib import Path

import numpy as np
import pytest

from renderer.inputs import show_path
from renderer.named_files import shown
from PIL import Image

import renderer
from helpers import GltfBuilder
from renderer import image_files, limits, named_files
from renderer.cli import main
from renderer.errors import RendererWarning, SceneError
from renderer.mesh_files import load_geometry, load_mesh_file
from renderer.prepare import prepare_frame
from renderer.scene import Scene

TRIANGLE = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\n"
SIZE = ["--width", "24", "--height", "16"]


def one_line(message: str) -> str:
    assert "\n" not in message and len(message) <= 300, message
    return message


def png_claiming(width: int, height: int) -> bytes:
    """A PNG whose header says width x height RGB texels over a few bytes of pixel data: a
    decompression bomb if it were decoded."""
    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)

    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(bytes(100))) + chunk(b"IEND", b"")


def good_png(path: Path, colour=(200, 60, 60)) -> Path:
    Image.fromarray(np.full((4, 4, 3), colour, np.uint8)).save(path)
    return path


def textured_obj(folder: Path, texture: str, mtl: str | None = None) -> Path:
    (folder / "m.mtl").write_text(mtl if mtl is not None else f"newmtl skin\nKd 0.5 0.5 0.5\nmap_Kd {texture}\n")
    (folder / "m.obj").write_text(f"mtllib m.mtl\n{TRIANGLE}usemtl skin\nf 1/1 2/2 3/3\n")
    return folder / "m.obj"


def warning_of(path: Path) -> str:
    loaded = load_geometry(path, "objects[0].mesh")
    message, = loaded.warnings
    return one_line(message)


# --------------------------------------------------------------------------- the lenient mode

def broken_textures(folder: Path) -> dict[str, tuple[str, str]]:
    """name -> (file name written in the MTL, the reason the warning gives)."""
    good = good_png(folder / "good.png").read_bytes()
    (folder / "empty.png").write_bytes(b"")
    (folder / "text.png").write_text("not an image at all\n")
    (folder / "header.png").write_bytes(good[:33])                     # the signature and IHDR only
    corrupt = bytearray(good)
    corrupt[41:60] = b"\xff" * 19                                       # inside the compressed pixels
    (folder / "corrupt.png").write_bytes(bytes(corrupt))
    (folder / "bomb.png").write_bytes(png_claiming(12000, 12000))
    (folder / "huge.png").write_bytes(png_claiming(20000, 20000))
    Image.fromarray(np.zeros((4, 4, 3), np.uint8)).save(folder / "other.tif")
    os.mkfifo(folder / "pipe.png")
    (folder / "escape.png").symlink_to(folder.parent / "outside.png")
    good_png(folder.parent / "outside.png")
    return {"missing": ("nowhere.png", "file not found"), "empty": ("empty.png", "an empty file"),
            "text": ("text.png", "not a PNG, JPEG, GIF, BMP, TGA or WebP image"),
            "header only": ("header.png", "cannot be decoded as PNG"), "corrupt": ("corrupt.png", "cannot be decoded as PNG"),
            "bomb": ("bomb.png", "12000 x 12000 texels; each side must be in [1, 8192] (MAX_TEXTURE_SIDE)"),
            "huge bomb": ("huge.png", "20000 x 20000 texels"), "TIFF": ("other.tif", "not a PNG"),
            "FIFO": ("pipe.png", "a FIFO, not a regular file"), "outside": ("../outside.png", "outside the mesh file's folder"),
            "symlink out": ("escape.png", "outside the mesh file's folder"),
            "absolute": ("/etc/passwd", "outside the mesh file's folder")}


CASES = ("missing", "empty", "text", "header only", "corrupt", "bomb", "huge bomb", "TIFF", "FIFO", "outside",
         "symlink out", "absolute")


@pytest.mark.parametrize("case", CASES)
def test_a_texture_a_mesh_file_names_that_cannot_be_used_is_a_warning(tmp_path, monkeypatch, case):
    """The warning names the mesh file, the texture and why; the material keeps its colours and
    is drawn untextured; strict makes the same line the error. Pillow decodes nothing whose header
    is beyond the limits, and no other warning (Pillow's, NumPy's) reaches the user."""
    folder = tmp_path / "model"
    folder.mkdir()
    name, reason = broken_textures(folder)[case]
    decoded = []
    real_decode = image_files.decode
    monkeypatch.setattr(image_files, "decode", lambda data, size: decoded.append(size) or real_decode(data, size))
    path = textured_obj(folder, name)
    with warnings.catch_warnings():
        warnings.simplefilter("error")               # Pillow's DecompressionBombWarning, NumPy's, ...
        loaded = load_geometry(path, "objects[0].mesh")
    message, = loaded.warnings
    assert one_line(message).startswith(f"{shown(show_path(path), 80)} refers to {name!r}: {reason}"), message
    assert message.endswith("material 'skin' is drawn untextured")
    material, = loaded.materials
    assert material.texture is None and material.diffuse == (0.5, 0.5, 0.5)
    if "bomb" in case or case in ("text", "empty", "TIFF"):
        assert decoded == []                          # refused from the header alone
    with pytest.raises(SceneError) as caught:
        load_mesh_file(path, "objects[0].mesh", strict=True)
    assert one_line(str(caught.value)) == f"objects[0].mesh: {message}"


def test_the_command_renders_with_the_warning_and_strict_makes_it_exit_2(tmp_path, capsys, backend):
    """`renderer render model.obj` of a mesh whose library is missing: exit 0 and one warning line,
    not even an object naming a material of its own fails; --strict: exit 2, nothing written."""
    (tmp_path / "m.obj").write_text(f"mtllib gone.mtl\n{TRIANGLE}usemtl skin\nf 1 2 3\n")
    out = tmp_path / "out.png"
    assert main(["render", str(tmp_path / "m.obj"), "-o", str(out), *SIZE, "--backend", backend]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(one_line(line).startswith("renderer render: warning: objects[0].mesh: ") for line in err)
    assert "refers to 'gone.mtl': file not found" in err[0] and "uses material 'skin'" in err[1]
    assert out.exists()
    out.unlink()
    scene = tmp_path / "s.toml"
    scene.write_text('[materials.red]\ndiffuse = [1, 0, 0]\n[[objects]]\nmesh = "m.obj"\nmaterial = "red"\n')
    assert main(["render", str(scene), "-o", str(out), *SIZE, "--backend", backend]) == 0
    assert "refers to 'gone.mtl'" in capsys.readouterr().err and out.exists()
    out.unlink()
    for command in (["render", str(tmp_path / "m.obj"), "-o", str(out)], ["check", str(tmp_path / "m.obj")]):
        assert main([*command, *SIZE, "--backend", backend, "--strict"]) == 2
        err = capsys.readouterr().err.strip()
        assert one_line(err).startswith(f"renderer {command[0]}: error: scene: ") and "'gone.mtl': file not found" in err
        assert not out.exists()


def test_a_cached_lenient_mesh_still_raises_under_strict(renderer_for, backend, tmp_path):
    """The warnings travel with the loaded mesh: a Renderer (or renderer.render's pool) that drew
    the file leniently before raises under strict, from its caches."""
    folder = tmp_path / "model"
    folder.mkdir()
    path = textured_obj(folder, "nowhere.png")
    scene = renderer.framing.mesh_file_scene(path)
    r = renderer_for(24, 16)
    with pytest.warns(RendererWarning, match="refers to 'nowhere.png'"):
        r.render(scene)
    for _ in range(2):                                 # the last frame again, then a fresh prepare
        with pytest.raises(SceneError, match="refers to 'nowhere.png'"):
            r.render(scene, strict=True)
        with pytest.raises(SceneError, match="refers to 'nowhere.png'"):
            r.prepare(renderer.framing.mesh_file_scene(path), strict=True)
    with pytest.warns(RendererWarning):
        renderer.render(str(path), 24, 16, backend=backend)
    with pytest.raises(SceneError, match="refers to 'nowhere.png'"):
        renderer.render(str(path), 24, 16, backend=backend, strict=True)


def test_a_library_in_a_subfolder_may_name_files_anywhere_inside_the_tree(tmp_path):
    """`../skin.png` from a material library in a subfolder lies inside the mesh's own folder tree."""
    (tmp_path / "materials").mkdir()
    good_png(tmp_path / "skin.png")
    (tmp_path / "materials" / "m.mtl").write_text("newmtl skin\nmap_Kd ../skin.png\n")
    (tmp_path / "m.obj").write_text(f"mtllib materials/m.mtl\n{TRIANGLE}usemtl skin\nf 1/1 2/2 3/3\n")
    loaded = load_geometry(tmp_path / "m.obj")
    assert loaded.warnings == () and loaded.materials[0].texture.rgba.shape == (4, 4, 4)


@pytest.mark.parametrize("statement, problem", [
    ("Kd 3e38 0 0", "Kd must be in [0, 1e+06], got 3e+38, 0, 0"), ("Ks 1 1 1e7", "Ks must be in [0, 1e+06]"),
    ("Ka -1 0 0", "Ka must be in [0, 1e+06]"), ("Ns 1e9", "Ns must be in [0, 1e+06]"), ("d 2", "d must be in [0, 1]"),
    ("Ke nan 0 0", "Ke must be in [0, 1e+06]")])
def test_file_material_numbers_beyond_the_scene_ranges_draw_the_default_material(tmp_path, statement, problem):
    """An MTL material out of the ranges a scene's materials must keep (ranges.py) is refused:
    the default material in its place, with a warning naming the library, the material and the
    value (a Kd of 3e38 made kd Ld overflow float32 on the GPU)."""
    path = textured_obj(tmp_path, "", mtl=f"newmtl skin\n{statement}\n")
    message = warning_of(path)
    assert message == f"'m.mtl' material 'skin': {problem}" + message[len(f"'m.mtl' material 'skin': {problem}"):]
    assert message.endswith("; drawn with the default material")
    assert load_geometry(path).materials == ()       # no material of the file's: the scene's default for all


def test_gltf_material_numbers_beyond_the_ranges_and_bad_texture_indices(tmp_path):
    gltf = GltfBuilder()
    bright = gltf.material(emissiveFactor=[1e30, 0, 0])
    lost = gltf.material(pbrMetallicRoughness={"baseColorTexture": {"index": 7}})
    points = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    for material in (bright, lost, 5):
        gltf.node(gltf.mesh(points, [0, 1, 2], uvs=np.zeros((3, 2), np.float32), material=material))
    path = gltf.write(tmp_path / "m.gltf")
    loaded = load_geometry(path)
    assert [one_line(w) for w in loaded.warnings] == [
        f"'{path}' meshes[2].primitives[0].material: 5 is not one of its 2 materials; drawn with the default material",
        f"'{path}' materials[0] emissive: must be in [0, 1e+06], got 1e+30, 0, 0; drawn with the default material",
        f"'{path}' materials[1] texture 7 is not one of its 0 textures; materials[1] is drawn untextured"]
    default, untextured = loaded.materials                # slots 0 and 2 are the default material
    assert default is None and untextured.texture is None


def test_file_materials_in_range_render_as_the_reference(tmp_path, backend):
    """`renderer check` (GPU against the float64 reference) of a mesh whose library asks for the
    largest colours the ranges allow passes, where Kd 3e38 failed on 680 of 3,072 pixels."""
    path = textured_obj(tmp_path, "", mtl="newmtl skin\nKd 1e6 1e6 1e6\nKs 1e6 0 0\nNs 1e6\n")
    assert main(["check", str(path), "--width", "64", "--height", "48", "--backend", backend]) == 0


# --------------------------------------------------------------------------- invented data

def test_texture_coordinates_without_a_material_render_as_the_file_without_them(tmp_path, renderer_for):
    """Nothing a loader invents is the file's: an OBJ with `vt` lines and no material renders byte
    for byte as the same OBJ without them (trimesh drew its made-up grey 2 x 2 image: level 49
    against 141), from the file and as a trimesh object alike."""
    import trimesh

    ball = trimesh.creation.icosphere(2)
    uvs = ball.vertices[:, :2] * 0.5 + 0.5
    lines = [f"v {x} {y} {z}" for x, y, z in ball.vertices] + [f"vt {u} {v}" for u, v in uvs]
    (tmp_path / "with.obj").write_text("\n".join(lines + [f"f {a + 1}/{a + 1} {b + 1}/{b + 1} {c + 1}/{c + 1}"
                                                          for a, b, c in ball.faces]) + "\n")
    (tmp_path / "without.obj").write_text("\n".join(lines[:len(ball.vertices)] + [f"f {a + 1} {b + 1} {c + 1}"
                                                                                   for a, b, c in ball.faces]) + "\n")
    r = renderer_for(48, 36)
    plain = r.render(str(tmp_path / "without.obj")).color
    assert (plain[..., :3] != plain[0, 0, :3]).any(axis=-1).sum() > 150          # drawn, lit
    np.testing.assert_array_equal(r.render(str(tmp_path / "with.obj")).color, plain)
    from_trimesh = trimesh.load(tmp_path / "with.obj", process=False)
    assert from_trimesh.visual.kind == "texture"          # trimesh's made-up material is there ...
    assert renderer.geometry.as_mesh(from_trimesh).materials == ()      # ... and not taken


# --------------------------------------------------------------------------- hostile structure

def instanced(tmp_path: Path, nodes: int) -> Path:
    gltf = GltfBuilder()
    points = np.random.default_rng(1).random((2100, 3)).astype(np.float32)
    mesh = gltf.mesh(points, np.arange(4050 * 3) % 2100)
    for k in range(nodes):
        gltf.node(mesh, translation=[float(k), 0.0, 0.0])
    return gltf.write(tmp_path / f"instanced_{nodes}.glb")


@pytest.mark.parametrize("nodes, expect", [
    (60_000, "draws meshes at more than 10000 nodes (MAX_MESH_PARTS)"),
    (2_000, "draws 4195800 triangles (its nodes' instances) or more, more than the limit of 4194304")])
def test_instanced_gltf_is_counted_from_its_structure_before_anything_is_built(tmp_path, monkeypatch, nodes, expect):
    """A 3 MB glTF of 60,000 nodes sharing one 4,050-triangle mesh reached 6 GB: its instanced
    triangles and parts are counted from the JSON before any accessor is read."""
    from renderer import gltf_files

    path = instanced(tmp_path, nodes)
    monkeypatch.setattr(gltf_files._Document, "strided", lambda *a: pytest.fail("an accessor was read"))
    with pytest.raises(SceneError) as caught:
        load_geometry(path, "objects[0].mesh")
    assert one_line(str(caught.value)).startswith(f"objects[0].mesh: '{path}' {expect}")


@pytest.mark.parametrize("links, expect", [
    ({0: [1], 1: [0]}, "nodes[0] is its own ancestor (a cycle)"), ({0: [0]}, "nodes[0] is its own ancestor (a cycle)"),
    ({0: [2], 1: [2]}, "nodes[2] has two parents (glTF nodes form trees)")])
def test_gltf_node_cycles_and_shared_children_are_one_line_errors(tmp_path, links, expect):
    """`Iteration limit exceeded!` escaped the loader for 0 -> 1 -> 0."""
    gltf = GltfBuilder()
    mesh = gltf.mesh(np.eye(3, dtype=np.float32), [0, 1, 2])
    for k in range(3):
        gltf.node(mesh, root=k < 2)
    for parent, children in links.items():
        gltf.doc["nodes"][parent]["children"] = children
    with pytest.raises(SceneError) as caught:
        load_geometry(gltf.write(tmp_path / "nodes.gltf", binary="data"), "objects[0].mesh")
    assert one_line(str(caught.value)) == f"objects[0].mesh: '{tmp_path / 'nodes.gltf'}' {expect}"


def sparse(path: Path, size: int) -> Path:
    with open(path, "wb") as handle:
        handle.truncate(size)
    return path


def test_named_files_beyond_their_budget_are_never_read(tmp_path, monkeypatch):
    """A 2 GiB material library (read whole before: 4.2 GB) is a warning and the default material;
    a 3 GiB glTF buffer (3.1 GB before) an error naming it and the limit: neither is read."""
    opened = []
    real_read = named_files.read_file
    monkeypatch.setattr(named_files, "read_file",
                        lambda path, limit=None: opened.append(Path(path).name) or real_read(path, limit))
    sparse(tmp_path / "big.mtl", 2 * 2 ** 30)
    (tmp_path / "m.obj").write_text(f"mtllib big.mtl\n{TRIANGLE}usemtl a\nf 1 2 3\n")
    library, material = load_geometry(tmp_path / "m.obj").warnings
    assert one_line(library).startswith(f"'{tmp_path / 'm.obj'}' refers to 'big.mtl': the material library file is "
                                        f"2147483648 bytes, more than the limit of 16777216 bytes (16 MiB, "
                                        f"MAX_MATERIAL_FILE_BYTES)")
    gltf = GltfBuilder()
    gltf.node(gltf.mesh(np.eye(3, dtype=np.float32), [0, 1, 2]))
    path = gltf.write(tmp_path / "m.gltf")
    sparse(tmp_path / "m.bin", 3 * 2 ** 30)
    with pytest.raises(SceneError) as caught:
        load_geometry(path, "objects[0].mesh")
    left = limits.MAX_MESH_FILE_BYTES - path.stat().st_size          # what the .gltf itself took
    assert one_line(str(caught.value)) == (f"objects[0].mesh: '{path}' refers to 'm.bin': 3221225472 bytes, more "
                                           f"than the {left} bytes left of the limit of {limits.MAX_MESH_FILE_BYTES} "
                                           f"for this mesh's buffer files (MAX_MESH_FILE_BYTES)")
    assert opened == ["big.mtl", "m.bin"]             # tried, refused on the descriptor's size


def test_texels_of_a_mesh_s_textures_are_bounded_together(tmp_path, monkeypatch):
    monkeypatch.setattr(limits, "MAX_MESH_TEXELS", 40)
    for k, name in enumerate(("a.png", "b.png", "c.png")):
        good_png(tmp_path / name, (k, 0, 0))           # 16 texels each
    (tmp_path / "m.mtl").write_text("".join(f"newmtl {n}\nmap_Kd {n}.png\n" for n in "abc"))
    (tmp_path / "m.obj").write_text(f"mtllib m.mtl\n{TRIANGLE}" + "".join(f"usemtl {n}\nf 1/1 2/2 3/3\n" for n in "abc"))
    loaded = load_geometry(tmp_path / "m.obj")
    assert [m.texture is not None for m in loaded.materials] == [True, True, False]
    assert "4 x 4 texels, more than the 8 left of the limit of 40 for one mesh's textures (MAX_MESH_TEXELS)" \
        in one_line(loaded.warnings[0])


# --------------------------------------------------------------------------- accepted nonsense

@pytest.mark.parametrize("body, expect", [
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "line 4: index 0 (OBJ indices start at 1)"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", "line 4: index 4 refers to none of the 3 `v` lines"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -4\n", "line 4: index -4 refers to none of the 3 `v` lines"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 1e39 0\nf 1/1 2/1 3/1\n", "uvs: components must be within +-3.4e+38"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 1e300 1e300 1e300\nf 1//1 2//1 3//1\n", "normals: components must be within +-3.4e+38"),
    ("v 0 0 0\nv 1 0 x\nv 0 1 0\nf 1 2 3\n", "line 2: a word that is not a number"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/2/3/4 2 3\n", "line 4: a corner is not v, v/vt, v//vn or v/vt/vn"),
])
def test_obj_nonsense_is_refused_naming_the_line(tmp_path, body, expect):
    """Indices that name nothing, and values the GPU would turn into inf or zero normals."""
    (tmp_path / "m.obj").write_text(body)
    with pytest.raises(SceneError) as caught:
        load_geometry(tmp_path / "m.obj", "objects[0].mesh")
    assert expect in one_line(str(caught.value)) and str(caught.value).startswith("objects[0].mesh: ")


def test_messages_keep_the_limit_and_the_file_within_300_characters(tmp_path):
    """Paths are cut from their start, so what a message is about (the file named, the reason,
    the limit) survives the command's 300-character cut."""
    deep = tmp_path
    for _ in range(6):
        deep = deep / ("d" * 40)
    deep.mkdir(parents=True)
    (deep / "m.obj").write_text(f"mtllib {'x' * 200}.mtl\n{TRIANGLE}f 1 2 3\n")
    message = warning_of(deep / "m.obj")
    assert "xxxx.mtl': file not found; its materials are the default one" in message and message.count("x") < 70
    sparse(deep / "big.mtl", 2 ** 31)
    (deep / "m.obj").write_text(f"mtllib big.mtl\n{TRIANGLE}f 1 2 3\n")
    assert warning_of(deep / "m.obj").endswith("(16 MiB, MAX_MATERIAL_FILE_BYTES); its materials are the default one")


def test_a_scene_of_mesh_file_warnings_prepares_with_each_line(tmp_path):
    folder = tmp_path / "model"
    folder.mkdir()
    path = textured_obj(folder, "nowhere.png")
    scene = Scene.from_dict({"objects": [{"mesh": str(path)}, {"mesh": "cube"}, {"mesh": str(path)}]})
    prepared = prepare_frame(scene, 16, 12)
    assert [w.split(":")[0] for w in prepared.warnings] == ["objects[0].mesh", "objects[2].mesh"]


@pytest.mark.parametrize("fields, expect", [
    ({"matrix": [1e308, 0, 0, 0, 0, 1e308, 0, 0, 0, 0, 1e308, 0, 0, 0, 0, 1]}, "vertex positions that are not finite"),
    ({"scale": [1e200, 1e200, 1e200]}, r"has vertex coordinates of 3e\+238; they must be within"),
    ({"scale": [1e-320, 1, 1]}, None), ({"scale": [0, 1, 1]}, None)])
def test_extreme_node_transforms_are_one_line_errors_or_computed_normals(tmp_path, fields, expect):
    """A transform beyond float64 or a flattening one: no NumPy warning reaches the user; the
    positions are refused, or normals that the transform cannot carry are computed instead."""
    gltf = GltfBuilder()
    mesh = gltf.mesh(np.eye(3, dtype=np.float32) * 3e38, [0, 1, 2], normals=np.tile([0, 0, 1], (3, 1)).astype(np.float32))
    gltf.node(children=[gltf.node(mesh, root=False)], **fields)
    path = gltf.write(tmp_path / "t.gltf", binary="data")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        if expect is None:
            assert load_geometry(path).normals is None
        else:
            with pytest.raises(SceneError, match=expect):
                load_geometry(path)

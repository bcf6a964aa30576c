"""Size limits (renderer/limits.py): each one rejects from the numbers, before allocating, with a
one-line error naming the field and the limit, and the command exits 2 writing nothing."""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from renderer import limits, reference
from renderer.bezier import load_bpt
from renderer.cli import main
from renderer.errors import RendererError, SceneError
from renderer.pipeline import Renderer
from renderer.mesh_files import load_mesh_file
from renderer.prepare import prepare_frame
from renderer.scene import Scene, SceneObject, load_scene

DOCS = Path(__file__).parent.parent / "docs" / "scene-format.md"


def one_line(message: str) -> str:
    assert "\n" not in message and len(message) <= 300, message
    return message


def sparse_file(path: Path, size: int) -> Path:
    """A file of `size` bytes that takes no disk space (reading it would allocate `size`)."""
    with open(path, "wb") as handle:
        handle.truncate(size)
    return path


# --------------------------------------------------------------------------- scene fields

@pytest.mark.parametrize("obj, field, limit", [
    ({"bezier": "teapot", "subdivisions": 257}, "objects[0].subdivisions", limits.MAX_PATCH_SEGMENTS),
    ({"bezier": "teapot", "subdivisions": 600}, "objects[0].subdivisions", limits.MAX_PATCH_SEGMENTS),
    ({"bezier": "teapot", "subdivisions": 1000}, "objects[0].subdivisions", limits.MAX_PATCH_SEGMENTS),
    ({"bezier": "teapot", "subdivisions": 2 ** 31}, "objects[0].subdivisions", limits.MAX_PATCH_SEGMENTS),
    ({"bezier": "teapot", "subdivisions": 2 ** 63 - 1}, "objects[0].subdivisions", limits.MAX_PATCH_SEGMENTS),
    ({"mesh": "sphere", "segments": 2049}, "objects[0].segments", limits.MAX_SPHERE_SEGMENTS),
    ({"mesh": "sphere", "segments": 10 ** 6}, "objects[0].segments", limits.MAX_SPHERE_SEGMENTS),
])
def test_scene_fields_beyond_their_limit_are_rejected(obj, field, limit):
    with pytest.raises(SceneError) as caught:
        Scene.from_dict({"objects": [obj]})
    message = one_line(str(caught.value))
    assert message.startswith(f"{field}: ") and f"limit of {limit}" in message, message


def test_scene_fields_at_their_limit_are_accepted():
    scene = Scene.from_dict({"objects": [{"bezier": "teapot", "subdivisions": limits.MAX_PATCH_SEGMENTS},
                                         {"mesh": "sphere", "segments": limits.MAX_SPHERE_SEGMENTS}]})
    assert scene.objects[0].subdivisions == limits.MAX_PATCH_SEGMENTS


def test_object_count_is_limited_before_the_objects_are_built():
    tables = [{"mesh": "cube"}] * limits.MAX_OBJECTS
    assert len(Scene.from_dict({"objects": tables}).objects) == limits.MAX_OBJECTS
    with pytest.raises(SceneError) as caught:
        Scene.from_dict({"objects": [{"mesh": "cube"}] * (limits.MAX_OBJECTS + 1)})
    assert one_line(str(caught.value)) == (f"objects: {limits.MAX_OBJECTS + 1} exceeds the limit of "
                                            f"{limits.MAX_OBJECTS} objects (MAX_OBJECTS)")
    # a million tables fail just as fast: the count is checked before any SceneObject is made
    with pytest.raises(SceneError, match="MAX_OBJECTS"):
        Scene.from_dict({"objects": [{"mesh": "cube"}] * 10 ** 6})
    with pytest.raises(SceneError, match="^objects: 10001 exceeds"):
        Scene(objects=(SceneObject(mesh="cube"),) * (limits.MAX_OBJECTS + 1))


def test_cli_rejects_subdivisions_600_with_exit_2(tmp_path, capsys):
    scene = tmp_path / "fine.toml"
    scene.write_text('[[objects]]\nbezier = "teapot"\nsubdivisions = 600\n')
    out = tmp_path / "out.png"
    assert main(["render", str(scene), "-o", str(out)]) == 2
    err = one_line(capsys.readouterr().err.strip())
    assert "objects[0].subdivisions: 600 exceeds the limit of 256" in err
    assert not out.exists()


# --------------------------------------------------------------------------- file sizes

def test_scene_file_size_is_checked_before_reading(tmp_path, capsys):
    path = sparse_file(tmp_path / "huge.toml", limits.MAX_SCENE_FILE_BYTES + 1)
    with pytest.raises(SceneError) as caught:
        load_scene(path)
    message = one_line(str(caught.value))
    assert "MAX_SCENE_FILE_BYTES" in message and f"{limits.MAX_SCENE_FILE_BYTES + 1} bytes" in message
    assert main(["render", str(path), "-o", str(tmp_path / "out.png")]) == 2
    assert "MAX_SCENE_FILE_BYTES" in one_line(capsys.readouterr().err.strip())


def test_mesh_file_size_is_checked_before_trimesh_reads_it(tmp_path):
    path = sparse_file(tmp_path / "huge.obj", limits.MAX_MESH_FILE_BYTES + 1)
    scene = Scene.from_dict({"objects": [{"mesh": str(path)}]})
    with pytest.raises(SceneError) as caught:
        prepare_frame(scene, 32, 24)
    message = one_line(str(caught.value))
    assert message.startswith("objects[0].mesh: the mesh file is") and "MAX_MESH_FILE_BYTES" in message


def test_bpt_file_size_is_checked_before_reading(tmp_path):
    path = sparse_file(tmp_path / "huge.bpt", limits.MAX_BPT_FILE_BYTES + 1)
    with pytest.raises(SceneError, match="MAX_BPT_FILE_BYTES"):
        load_bpt(path)
    scene = Scene.from_dict({"objects": [{"bezier": str(path)}]})
    with pytest.raises(SceneError) as caught:
        prepare_frame(scene, 32, 24)
    message = one_line(str(caught.value))
    assert message.startswith("objects[0].bezier: ") and "MAX_BPT_FILE_BYTES" in message


# --------------------------------------------------------------------------- triangles

def cubes(count: int, far_away: int = 0) -> Scene:
    """`count` unit cubes in view (12 triangles each) and `far_away` more behind the camera."""
    objects = [{"mesh": "cube", "scale": [0.2] * 3, "translate": [i - count / 2, 0, 0]} for i in range(count)]
    objects += [{"mesh": "cube", "translate": [0, 0, 50]}] * far_away
    return Scene.from_dict({"objects": objects, "camera": {"eye": [0, 0, 20]}})


def test_triangles_per_frame_are_limited(monkeypatch):
    monkeypatch.setattr(limits, "MAX_TRIANGLES", 100)
    assert len(prepare_frame(cubes(8, far_away=3), 32, 24).draws) == 8    # 96 drawn; culled ones don't count
    with pytest.raises(SceneError) as caught:
        prepare_frame(cubes(9), 32, 24)
    assert one_line(str(caught.value)) == ("objects[8]: 108 triangles in the frame up to this object exceed "
                                           "the limit of 100 triangles per frame (MAX_TRIANGLES)")


def test_mesh_file_triangles_are_limited_before_normals(tmp_path, monkeypatch):
    path = tmp_path / "quad.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n")
    assert load_mesh_file(path).triangle_count == 2
    quads = tmp_path / "quads.obj"                       # 2 faces, 4 triangles
    quads.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\nf 4 3 2 1\n")
    monkeypatch.setattr(limits, "MAX_TRIANGLES", 3)
    assert load_mesh_file(path).triangle_count == 2
    with pytest.raises(SceneError, match=r"^objects\[3\]\.mesh: '.*quads.obj' has 4 triangles, more than the "
                                         r"limit of 3 \(MAX_TRIANGLES\)$"):
        load_mesh_file(quads, "objects[3].mesh")
    monkeypatch.setattr(limits, "MAX_TRIANGLES", 1)
    with pytest.raises(SceneError, match=r"^objects\[3\]\.mesh: '.*quad.obj' has 2 faces, more than the limit "
                                         r"of 1 \(MAX_TRIANGLES\)$"):
        load_mesh_file(path, "objects[3].mesh")


def teapot_with(**tessellation) -> Scene:
    d = load_scene(Path(__file__).parent.parent / "scenes" / "teapot.toml").to_dict()
    for key in ("subdivisions", "tolerance", "tolerance_px"):
        d["objects"][0].pop(key, None)
    d["objects"][0].update(tessellation)
    return Scene.from_dict(d)


@pytest.mark.parametrize("tessellation, field", [({"tolerance": 1e-5}, "objects[0].tolerance"),
                                                 ({"tolerance_px": 1e-4}, "objects[0].tolerance_px")])
def test_tolerance_grids_are_limited_before_tessellating(tessellation, field):
    """tolerance = 1e-5 used 3.7 GB: the grid a tolerance asks for is bounded by MAX_PATCH_SEGMENTS."""
    with pytest.raises(SceneError) as caught:
        prepare_frame(teapot_with(**tessellation), 640, 480)
    message = one_line(str(caught.value))
    assert message.startswith(f"{field}: needs more than {limits.MAX_PATCH_SEGMENTS} segments per side")
    assert message.endswith("(MAX_PATCH_SEGMENTS)")


def test_many_patches_are_limited_by_their_triangle_count(tmp_path, monkeypatch):
    """A .bpt of many patches at a valid subdivisions: the count after seam matching is checked
    before any vertex is allocated (tessellate is never called)."""
    from renderer import bezier, tessellate

    path = tmp_path / "teapots.bpt"
    bezier.write_bpt(path, np.concatenate([bezier.teapot_patches() + [10.0 * k, 0, 0] for k in range(4)]))
    monkeypatch.setattr(tessellate, "tessellate", lambda *a, **k: pytest.fail("tessellated anyway"))
    with pytest.raises(SceneError) as caught:
        prepare_frame(Scene.from_dict({"objects": [{"bezier": str(path), "subdivisions": 200}],
                                       "camera": {"eye": [15, 0, 80], "target": [15, 0, 0], "far": 200}}),
                      64, 48)
    assert one_line(str(caught.value)) == (
        f"objects[0].subdivisions: {128 * 200 * 200 * 2} triangles exceed the limit of "
        f"{limits.MAX_TRIANGLES} triangles per frame (MAX_TRIANGLES)")


def test_check_triangles_is_the_helper_for_grids():
    limits.check_triangles("objects[0].tolerance", limits.MAX_TRIANGLES)
    with pytest.raises(SceneError, match=r"^objects\[0\]\.tolerance: 4194305 triangles exceed"):
        limits.check_triangles("objects[0].tolerance", limits.MAX_TRIANGLES + 1)
    with pytest.raises(SceneError, match=r"more than 2\*\*99 triangles"):
        limits.check_triangles("x", 2 ** 99 + 1)


# --------------------------------------------------------------------------- image size

def gpu_maxima(renderer) -> tuple[int, int]:
    info = renderer.backend.ctx.info
    dims = info["GL_MAX_VIEWPORT_DIMS"]
    size = info["GL_MAX_RENDERBUFFER_SIZE"]
    return min(size, dims[0]), min(size, dims[1])


def test_image_larger_than_the_gpu_allows_is_refused(renderer_for, backend):
    max_w, max_h = gpu_maxima(renderer_for(8, 8))
    for size, field, value, maximum in (((max_w + 1, 8), "width", max_w + 1, max_w),
                                        ((8, max_h + 1), "height", max_h + 1, max_h)):
        if size[0] * size[1] > limits.MAX_IMAGE_SAMPLES:
            continue                                     # the memory limit answers first
        with pytest.raises(RendererError) as caught:
            Renderer(*size, backend=backend)
        assert one_line(str(caught.value)).startswith(
            f"{field}: {value} exceeds this GPU's maximum of {maximum} (")


def test_image_memory_is_checked_before_a_context_is_made(monkeypatch):
    import renderer.gl

    def no_context(*args, **kwargs):
        raise AssertionError("a context was created for an image beyond MAX_IMAGE_SAMPLES")

    monkeypatch.setattr(renderer.gl, "create_context", no_context)
    for size, samples in (((20000, 20000), 1), ((8193, 8192), 1), ((4096, 4097), 4)):
        with pytest.raises(RendererError, match=r"^width x height.* exceeds the limit of 67108864 pixel samples"):
            Renderer(*size, samples=samples)


@pytest.mark.parametrize("command", ["render", "check"])
def test_cli_names_the_option_for_an_impossible_size(tmp_path, capsys, command, renderer_for, backend):
    max_w, _ = gpu_maxima(renderer_for(8, 8))
    out = tmp_path / "out.png"
    cases = [(["--width", str(max_w + 1), "--height", "8"], f"--width: {max_w + 1} exceeds this GPU's maximum of {max_w}"),
             (["--width", "100000", "--height", "10"], f"--width: 100000 exceeds this GPU's maximum of {max_w}"),
             (["--width", "20000", "--height", "20000"], "--width x --height: 20000 x 20000 = 400000000 exceeds")]
    for options, expected in cases:
        argv = [command, *options, "--backend", backend] + (["-o", str(out)] if command == "render" else [])
        assert main(argv) == 2
        err = one_line(capsys.readouterr().err.strip())
        assert err.startswith(f"renderer {command}: error: {expected}"), err
        assert not out.exists()


def test_reference_frame_size_is_limited(capsys):
    width, height = 4096, limits.MAX_REFERENCE_PIXELS // 4096 + 1
    prepared = prepare_frame(Scene(), width, height)
    with pytest.raises(RendererError, match="MAX_REFERENCE_PIXELS"):
        reference.render_prepared(prepared)
    assert main(["check", "--width", str(width), "--height", str(height)]) == 2
    assert one_line(capsys.readouterr().err.strip()).startswith(
        f"renderer check: error: --width x --height: {width} x {height} = ")


# --------------------------------------------------------------------------- documentation

def test_every_limit_is_documented_with_its_value():
    text = DOCS.read_text()
    section = text[text.index("## Limits"):]
    for name in (n for n in limits.__all__ if n.startswith("MAX_")):
        value = getattr(limits, name)
        assert name in section, name
        row = next(line for line in section.splitlines() if line.startswith(f"| `{name}` |"))
        shown = {f"{value:,}", str(value), f"{value / 2 ** 20:g} MiB"}
        assert any(re.search(rf"(?<![\d,]){re.escape(s)}(?![\d,])", row) for s in shown), (name, row)


# --------------------------------------------------------------------------- mesh files

def test_mesh_file_counts_are_limited_before_anything_is_built(tmp_path, monkeypatch):
    """Each count that drives the cost of a mesh file is checked from the file (its lines, header
    or JSON) before arrays are made: one line naming the limit."""
    import trimesh

    from renderer import gltf_files
    from helpers import GltfBuilder

    triangle = "v 0 0 0\nv 1 0 0\nv 0 1 0\n"
    cases = []
    (tmp_path / "lines.obj").write_text(triangle + "f 1 2 3\n" + "# c\n" * 10)
    cases.append(("MAX_TEXT_LINES", 12, "lines.obj", "has 14 lines, more than the limit of 12 lines of a text OBJ file"))
    (tmp_path / "long.obj").write_text(triangle + "f 1 2 3" + " " * 100 + "\n")
    cases.append(("MAX_TEXT_LINE_BYTES", 50, "long.obj", "line 4: 107 bytes, more than the limit of 50 bytes a line"))
    (tmp_path / "vertices.obj").write_text(triangle + "v 1 1 0\nf 1 2 3\n")
    cases.append(("MAX_MESH_VERTICES", 3, "vertices.obj", "has 4 `v` lines, more than the limit of 3"))
    (tmp_path / "vertices.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 100000000\n"
                                            b"property float x\nproperty float y\nproperty float z\nelement face 1\n"
                                            b"property list uchar int vertex_indices\nend_header\n")
    cases.append(("MAX_MESH_VERTICES", 1000, "vertices.ply", "has 100000000 vertices, more than the limit of 1000"))
    (tmp_path / "faces.stl").write_bytes(bytes(80) + (10 ** 4).to_bytes(4, "little") + bytes(50 * 10 ** 4))
    cases.append(("MAX_TRIANGLES", 1000, "faces.stl", "has 10000 triangles, more than the limit of 1000"))
    (tmp_path / "materials.obj").write_text(triangle + "".join(f"usemtl m{k}\nf 1 2 3\n" for k in range(3)))
    cases.append(("MAX_MESH_MATERIALS", 2, "materials.obj", "uses 3 materials, more than the limit of 2"))
    cases.append(("MAX_MESH_PARTS", 2, "materials.obj", "has 3 `usemtl` lines, more than the limit of 2"))
    gltf = GltfBuilder()
    mesh = gltf.mesh(np.eye(3, dtype=np.float32), [0, 1, 2])
    for k in range(5):
        gltf.node(mesh, translation=[k, 0, 0])
    gltf.write(tmp_path / "nodes.gltf", binary="data")
    cases.append(("MAX_MESH_PARTS", 4, "nodes.gltf", "draws meshes at more than 4 nodes"))
    cases.append(("MAX_GLTF_JSON_VALUES", 20, "nodes.gltf", "JSON values, more than the limit of 20"))
    for limit, value, name, expect in cases:
        with monkeypatch.context() as patch:
            patch.setattr(limits, limit, value)
            patch.setattr(gltf_files._Document, "strided", lambda *a: pytest.fail("an accessor was read"))
            with pytest.raises(SceneError) as caught:
                load_mesh_file(tmp_path / name, "objects[0].mesh")
        message = one_line(str(caught.value))
        assert message.startswith(f"objects[0].mesh: '{tmp_path / name}' ") and expect in message, (limit, message)
        assert message.endswith(f"({limit})") or f"({limit})" in message, message
    # a trimesh.Scene: its nodes and the triangles they draw counted from the graph, not dump()
    box = trimesh.creation.box()
    scene = trimesh.Scene()
    for k in range(5):
        scene.add_geometry(box, transform=trimesh.transformations.translation_matrix([3 * k, 0, 0]))
    monkeypatch.setattr(trimesh.Scene, "dump", lambda *a, **k: pytest.fail("dumped"))
    monkeypatch.setattr(limits, "MAX_MESH_PARTS", 4)
    with pytest.raises(SceneError, match=r"^objects\[0\]\.mesh: the trimesh.Scene's nodes: 5 exceeds the limit of 4 "
                                         r"nodes with geometry \(MAX_MESH_PARTS\)$"):
        Scene.from_dict({"objects": [{"mesh": scene}]})
    monkeypatch.setattr(limits, "MAX_MESH_PARTS", 5)
    monkeypatch.setattr(limits, "MAX_TRIANGLES", 59)
    with pytest.raises(SceneError, match=r"^objects\[0\]\.mesh: the trimesh.Scene: 60 triangles \(drawn by its nodes\) exceed"):
        Scene.from_dict({"objects": [{"mesh": scene}]})
    monkeypatch.setattr(limits, "MAX_TRIANGLES", 60)
    assert len(Scene.from_dict({"objects": [{"mesh": scene}]}).objects[0].mesh.faces) == 60


@pytest.mark.parametrize("values", [[], [-0.0], [0.0, -0.0], [np.nan, 1.0], [1.0, np.nan], [-np.inf, 2.0], [3, -7],
                                    [True, False], np.int8([-5]), [1e39, -1e300], np.float32([-3.3e38, 1.0]),
                                    np.float16([-2.0, 65504.0]), [[1.0, -2.0], [3.0, 4.0]], 5.0],
                         ids=lambda values: repr(np.asarray(values).tolist()))
def test_largest_magnitude_is_the_largest_absolute_value(values):
    """ranges.largest_magnitude (max(max x, -min x), no copies) is max |x| in float64 by definition,
    the sign of a zero included, NaN where the array holds one."""
    from renderer.ranges import largest_magnitude

    array = np.asarray(values, dtype=np.float64)
    expected = float(np.max(np.abs(array))) if array.size else 0.0
    got = largest_magnitude(values)
    assert (got != got) if expected != expected else (got == expected and math.copysign(1, got) == 1)

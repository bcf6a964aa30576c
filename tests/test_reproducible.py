"""A frame is a pure function of (scene, size, options): whatever a Renderer drew before, in any
order, with repeats and camera moves away and back, it is byte-identical to a fresh render."""
from __future__ import annotations

import random

import numpy as np
import pytest

import renderer
from renderer import reference
from renderer.compare import compare
from renderer.prepare import prepare_frame
from renderer.scene import Scene, load_scene
from renderer.resources import scenes_dir

WIDTH, HEIGHT = 160, 120


def shipped_scenes() -> list[Scene]:
    return [load_scene(path) for path in sorted(scenes_dir().glob("*.toml"))]


def teapot_variant(size: float, distance: float, tolerance: dict, eye_x: float = 0.0) -> Scene:
    """The default teapot scene with the teapot scaled, the camera moved and a tessellation option."""
    d = load_scene(scenes_dir() / "teapot.toml").to_dict()
    d["objects"][0] = {**d["objects"][0], "scale": [size] * 3, **tolerance}
    for key in ("subdivisions", "tolerance", "tolerance_px"):
        if key not in tolerance:
            d["objects"][0].pop(key, None)
    d["camera"]["eye"] = [eye_x, 0.5 * distance, distance]
    return Scene.from_dict(d)


def generated_scenes() -> list[Scene]:
    return [
        teapot_variant(1.0, 6.0, {}),
        teapot_variant(1.0, 6.4, {}, eye_x=0.3),               # a small move: the same rung
        teapot_variant(1.0, 12.0, {}),                          # far away: a coarser grid
        teapot_variant(0.4, 3.0, {"tolerance_px": 0.25}),
        teapot_variant(2.0, 20.0, {"tolerance_px": 2.0}),
        teapot_variant(1.0, 8.0, {"tolerance": 0.02}),
        teapot_variant(1.0, 8.0, {"subdivisions": 3}),
    ]


def fresh_color(gl_factory, scene: Scene, backend: str) -> np.ndarray:
    with gl_factory.new_renderer(backend, WIDTH, HEIGHT) as fresh:
        return fresh.render(scene).color


def test_shuffled_orders_match_fresh_renders(renderer_for, backend, gl_factory):
    scenes = shipped_scenes() + generated_scenes()
    truth = [fresh_color(gl_factory, scene, backend) for scene in scenes]
    shared = renderer_for(WIDTH, HEIGHT)          # the session's Renderer: other tests drew with it
    order = list(range(len(scenes))) * 3          # every scene three times: repeats, moves and back
    random.Random(9).shuffle(order)
    differing = [i for i in order if not np.array_equal(shared.render(scenes[i]).color, truth[i])]
    assert differing == [], f"frames that differ from a fresh render: scenes {sorted(set(differing))}"


def test_module_render_is_independent_of_what_ran_before(backend, gl_factory):
    """renderer.render shares one Renderer per size: the image-baseline tests use it in any order."""
    teapot, teapots = shipped_scenes()
    expected = fresh_color(gl_factory, teapots, backend)
    renderer.render(teapot, WIDTH, HEIGHT, backend=backend)
    assert np.array_equal(renderer.render(teapots, WIDTH, HEIGHT, backend=backend).color, expected)


def test_reference_agrees_after_another_scene(renderer_for):
    """The frame after another scene matches the reference exactly as a fresh frame does."""
    teapot, teapots = shipped_scenes()
    shared = renderer_for(WIDTH, HEIGHT)
    shared.render(teapot)
    prepared = prepare_frame(teapots, WIDTH, HEIGHT, cache=shared.mesh_cache)
    expected = reference.render_prepared(prepared)
    report = compare(shared.render_prepared(prepared), expected, exclude=expected.edge_mask, background=None)
    assert report.passed, str(report)
    fresh = reference.render_prepared(prepare_frame(teapots, WIDTH, HEIGHT))
    assert np.array_equal(expected.color, fresh.color)


@pytest.mark.parametrize("eye_x", [0.0, 0.3, -0.4])
def test_pixel_tolerance_grid_depends_on_the_camera_only(eye_x):
    """The mesh a pixel-tolerance object gets is the same from a cache that saw other cameras."""
    from renderer.prepare import MeshCache

    scene = teapot_variant(1.0, 6.0, {}, eye_x=eye_x)
    warm = MeshCache()
    for other in (teapot_variant(1.0, 30.0, {}), teapot_variant(1.0, 3.0, {}), scene):
        mesh = prepare_frame(other, WIDTH, HEIGHT, cache=warm).draws[0].mesh
    assert mesh.key == prepare_frame(scene, WIDTH, HEIGHT).draws[0].mesh.key


def test_shuffled_orders_with_edited_named_files_match_fresh_renders(renderer_for, backend, gl_factory, tmp_path):
    """A Renderer that drew a mesh file sees every edit of a file it named (the material library,
    its texture, a glTF's .bin and image): in a shuffled order of renders and edits, each frame
    equals a fresh Renderer's of the files as they are then (the caches key a mesh file by every
    file it read); renderer.render()'s pool alike."""
    from PIL import Image

    from helpers import GltfBuilder
    from renderer.framing import mesh_file_scene

    def png(colour):
        return lambda path: Image.fromarray(np.kron(np.indices((2, 2)).sum(0) % 2, np.ones((4, 4)))[..., None]
                                            .repeat(3, -1).astype(np.uint8) * np.array(colour, np.uint8)).save(path)

    quad = "v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
    (tmp_path / "m.obj").write_text(f"mtllib m.mtl\n{quad}usemtl skin\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n")
    gltf = GltfBuilder()
    skin = gltf.material(pbrMetallicRoughness={"baseColorTexture": {"index": gltf.texture({"uri": "g.png"})}})
    points = np.array([[-1, -1, 0], [1, -1, 0], [0, 1, 0.5]], np.float32)
    gltf.node(gltf.mesh(points, [0, 1, 2], uvs=np.array([[0, 0], [1, 0], [0.5, 1]], np.float32), material=skin))
    gltf.write(tmp_path / "g.gltf")
    blob = (tmp_path / "g.bin").read_bytes()
    moved = bytearray(blob)
    moved[:36] = (points * [1.0, 0.5, 1.0]).astype(np.float32).tobytes()    # POSITION comes first
    # each named file in two versions, written by a function of the path
    versions = {
        "m.mtl": [lambda p: p.write_text("newmtl skin\nKd 1 1 1\nmap_Kd m.png\n"),
                  lambda p: p.write_text("newmtl skin\nKd 0.2 1 0.2\nmap_Kd m.png\n")],
        "m.png": [png((250, 40, 40)), png((40, 40, 250))],
        "g.bin": [lambda p: p.write_bytes(blob), lambda p: p.write_bytes(bytes(moved))],
        "g.png": [png((40, 250, 40)), png((250, 250, 40))],
    }
    state = {name: 0 for name in versions}
    for name, write in versions.items():
        write[0](tmp_path / name)
    scenes = [mesh_file_scene(tmp_path / "m.obj"), mesh_file_scene(tmp_path / "g.gltf"),
              Scene.from_dict({"camera": {"eye": [0, 0, 5]}, "objects": [
                  {"mesh": str(tmp_path / "m.obj"), "translate": [-1.2, 0, 0]},
                  {"mesh": str(tmp_path / "g.gltf"), "translate": [1.2, 0, 0]}]})]
    truths: dict = {}

    def truth(index: int) -> np.ndarray:
        key = (index, tuple(sorted(state.items())))
        if key not in truths:
            with gl_factory.new_renderer(backend, 48, 36) as fresh:
                truths[key] = fresh.render(scenes[index]).color
        return truths[key]

    shared = renderer_for(48, 36)
    rng = random.Random(4)
    steps = [("render", k) for k in range(3)] + [("render", rng.randrange(3)) if rng.random() < 0.6 else
                                                  ("edit", rng.choice(sorted(versions))) for _ in range(24)]
    differing = []
    for step, (action, what) in enumerate(steps):
        if action == "edit":
            state[what] = 1 - state[what]
            versions[what][state[what]](tmp_path / what)
            continue
        if not np.array_equal(shared.render(scenes[what]).color, truth(what)):
            differing.append((step, what, dict(state)))
        if what == 0 and not np.array_equal(renderer.render(scenes[0], 48, 36, backend=backend).color, truth(0)):
            differing.append((step, "renderer.render", dict(state)))
    assert differing == [], differing
    # every edit shows: the frames of a mesh file differ between different versions of its files
    for index, names in ((0, ("m.mtl", "m.png")), (1, ("g.bin", "g.png"))):
        seen = {}
        for (k, files), color in truths.items():
            if k == index:
                seen.setdefault(tuple(v for n, v in files if n in names), set()).add(color.tobytes())
        assert all(len(colors) == 1 for colors in seen.values()) and len(seen) >= 2
        assert len({colors.pop() for colors in seen.values()}) == len(seen), index


def test_a_library_edit_that_merges_materials_draws_every_face(renderer_for, backend, gl_factory, tmp_path):
    """Two materials made equal by an edit of their library become one piece: the pieces are
    cached by the mesh's groups too, not by the geometry alone (whose key the edit leaves)."""
    from renderer.framing import mesh_file_scene

    (tmp_path / "m.obj").write_text("mtllib m.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\n"
                                    "usemtl a\nf 1 2 3\nusemtl b\nf 1 3 4\n")
    scene = mesh_file_scene(tmp_path / "m.obj")
    shared = renderer_for(32, 24)
    frames = []
    for library in ("newmtl a\nKd 1 0 0\nnewmtl b\nKd 0 0 1\n", "newmtl a\nKd 1 0 0\nnewmtl b\nKd 1 0 0\n",
                    "newmtl a\nKd 0 1 0\nnewmtl b\nKd 1 0 0\n"):
        (tmp_path / "m.mtl").write_text(library)
        frames.append(shared.render(scene).color)
        with gl_factory.new_renderer(backend, 32, 24) as fresh:
            assert np.array_equal(frames[-1], fresh.render(scene).color)
    assert len({f.tobytes() for f in frames}) == 3

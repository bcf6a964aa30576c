"""Every cache (docs/architecture.md, "Caches") saves work and changes no pixel. The shipped
scenes and the stress scenes below, with every output, MSAA 1 and 4, rendered in shuffled orders
(each several times, others in between) by one Renderer equal fresh Renderers byte for byte, with
the GL backend's caches as shipped and shrunk until every frame evicts; a new camera rewrites
only the blocks' camera parts and the same frame again re-issues its commands; the Renderer's
scene-level caches follow the scene, its files and its camera."""
from __future__ import annotations

import dataclasses
import math
import os
import random

import numpy as np
import pytest

from helpers import counted_gl_calls
from renderer import Mesh, gl
from renderer import mesh as meshes
from renderer.outputs import OUTPUTS
from renderer.prepare import MeshCache, prepare_frame
from renderer.resources import scenes_dir
from renderer.scene import Camera, Light, Material, Scene, SceneObject, load_scene

WIDTH, HEIGHT = 48, 36
EVERY_OUTPUT = tuple(OUTPUTS)


def orbit(scene: Scene, count: int, step_degrees: float) -> list[Scene]:
    camera = scene.camera
    target, offset = np.asarray(camera.target), np.asarray(camera.eye) - np.asarray(camera.target)
    scenes = []
    for k in range(count):
        c, s = math.cos(math.radians(step_degrees * k)), math.sin(math.radians(step_degrees * k))
        eye = target + np.array([c * offset[0] + s * offset[2], offset[1], -s * offset[0] + c * offset[2]])
        scenes.append(Scene(**{**scene.__dict__, "camera": Camera(**{**camera.__dict__, "eye": tuple(eye)})}))
    return scenes


def varied_scenes() -> list[Scene]:
    """Shipped scenes, an orbit of the teapot (one rung, then others), poses that differ only in
    the sign of a zero, an ortho camera, a mirrored object and a transparent one."""
    teapot = load_scene(scenes_dir() / "teapot.toml")
    scenes = [load_scene(path) for path in sorted(scenes_dir().glob("*.toml"))]
    scenes += orbit(teapot, 6, 7.0)
    lights = teapot.lights
    materials = {"glass": Material(diffuse=(0.2, 0.5, 0.9), specular=(0.5, 0.5, 0.5), alpha=0.5),
                 "zero": Material(ambient=(-0.0, 0.2, 0.0))}
    objects = (SceneObject(mesh="sphere", translate=(0.0, -0.0, 0.0), rotate=(0.0, 0.0, 1.0, 0.0)),
               SceneObject(mesh="sphere", translate=(-0.0, 0.0, 0.0), rotate=(30.0, 0.0, 1.0, 0.0),
                           scale=(-1.0, 1.0, 1.0), material="zero"),
               SceneObject(mesh="cube", translate=(0.5, 0.2, 1.0), material="glass", shading="flat"))
    for camera in (Camera(eye=(0.3, 1.0, 4.0)),
                   Camera(eye=(0.0, 0.0, 4.0), projection="ortho", left=-2.0, right=2.0, bottom=-1.5,
                          top=1.5, near=-0.0, far=10.0),
                   Camera(eye=(0.0, 0.0, 4.0), projection="ortho", left=-2.0, right=2.0, bottom=-1.5,
                          top=1.5, near=0.0, far=10.0)):
        scenes.append(Scene(camera=camera, lights=lights, materials=materials, objects=objects))
    return scenes


def content_variants() -> list[Scene]:
    """Two objects and two lights seen from three cameras, and from one of them with a light's
    colours (twice alike but for the sign of a zero), a material's colours, the ambient, the
    lighting model or the object order changed: each shares all but one part of its compiled
    frame's key with another; then the sphere's material a PBR one, and that with its metallic,
    roughness or base colour and alpha mode changed."""
    lights = (Light(type="point", position=(2.0, 3.0, 4.0), specular=(1.0, 1.0, 1.0)),
              Light(type="spot", position=(0.0, 2.5, 1.5), direction=(0.0, -1.0, -0.5), cutoff=30.0,
                    exponent=4.0, attenuation=(1.0, 0.1, 0.0)))
    materials = {"red": Material(diffuse=(0.8, 0.2, 0.1), specular=(0.5, 0.5, 0.5)),
                 "blue": Material(diffuse=(0.1, 0.3, 0.9))}
    objects = (SceneObject(mesh="sphere", material="red", translate=(-0.6, 0.0, 0.0), scale=(0.6, 0.6, 0.6)),
               SceneObject(mesh="cube", material="blue", translate=(0.7, 0.0, 0.0), scale=(0.4, 0.4, 0.4),
                           rotate=(30.0, 1.0, 1.0, 0.0)))
    base = Scene(camera=Camera(eye=(0.3, 1.0, 4.0)), lights=lights, materials=materials, objects=objects)
    variants = orbit(base, 3, 20.0)
    brighter = (dataclasses.replace(lights[0], diffuse=(1.0, 0.9, 0.5)), lights[1])
    shinier = (dataclasses.replace(lights[0], specular=(0.4, 1.0, 0.2)), lights[1])
    glowing = Material(diffuse=(0.8, 0.2, 0.1), specular=(0.9, 0.1, 0.5), emissive=(0.1, 0.0, 0.2))
    # Lights equal field by field but for the sign of a zero: one entry of the light terms' cache.
    signed = (dataclasses.replace(lights[0], ambient=(0.1, -0.0, 0.0), diffuse=(1.0, 0.9, -0.0)), lights[1])
    unsigned = (dataclasses.replace(lights[0], ambient=(0.1, 0.0, 0.0), diffuse=(1.0, 0.9, 0.0)), lights[1])
    variants += [
        dataclasses.replace(base, lights=signed),
        dataclasses.replace(base, lights=unsigned),
        dataclasses.replace(base, lights=brighter),
        dataclasses.replace(base, lights=shinier),            # ks Ls, formed on the CPU (renderer.uniforms)
        dataclasses.replace(base, materials={**materials, "red": Material(diffuse=(0.2, 0.8, 0.1))}),
        dataclasses.replace(base, materials={**materials, "red": glowing}),   # ke + ka Ga and ks Ls
        dataclasses.replace(base, ambient=(0.3, 0.1, 0.1)),
        dataclasses.replace(base, lighting="blinn"),
        dataclasses.replace(base, objects=objects[::-1]),
    ]
    pbr = Material(model="pbr", base_color=(0.8, 0.2, 0.1), metallic=0.3, roughness=0.4)   # its own switches
    variants += [dataclasses.replace(base, materials={**materials, "red": replaced})
                 for replaced in (pbr, dataclasses.replace(pbr, metallic=0.9), dataclasses.replace(pbr, roughness=0.8),
                                  dataclasses.replace(pbr, base_color=(0.2, 0.8, 0.1, 0.5), alpha_mode="blend"))]
    # One soup of Python triangles (no normals) built at three crease angles: three meshes (three
    # images) whose GPU keys build_mesh derives from the one source's key.
    ball = meshes.sphere(8)
    soup = Mesh(ball.positions[ball.indices].reshape(-1, 3), np.arange(3 * len(ball.indices)).reshape(-1, 3))
    variants += [dataclasses.replace(base, objects=(dataclasses.replace(objects[0], mesh=soup, crease_angle=angle),
                                                    objects[1])) for angle in (None, 10.0, 90.0)]
    return variants


def state_variants() -> list[Scene]:
    """Frames whose draws differ in their raster state and resources: a texture, reverse-Z, a
    transparent draw (blending, no depth writes), draws of one program, a two-sided quad beside a
    mirrored sphere (winding and culling change between the draws)."""
    lights = (Light(type="point", position=(2.0, 3.0, 4.0), specular=(1.0, 1.0, 1.0)),)
    checker = np.kron((np.indices((4, 4)).sum(0) % 2)[..., None] * np.array([200, 30, 30, 255]),
                      np.ones((1, 1, 1))).astype(np.uint8)
    checker[..., 3] = 255
    floor = Mesh([[-2, -1, 2], [2, -1, 2], [2, -1, -2], [-2, -1, -2]], [[0, 1, 2], [0, 2, 3]],
                 normals=np.tile([0.0, 1.0, 0.0], (4, 1)), uvs=[[0, 0], [2, 0], [2, 2], [0, 2]])
    materials = {"red": Material(diffuse=(0.8, 0.2, 0.1), specular=(0.5, 0.5, 0.5)),
                 "blue": Material(diffuse=(0.1, 0.3, 0.9)), "glass": Material(diffuse=(0.2, 0.5, 0.9), alpha=0.5),
                 "tiles": Material(texture=checker, diffuse=(1.0, 1.0, 1.0)),
                 "pbr_tiles": Material(model="pbr", base_color_texture=checker, metallic_roughness_texture=checker[::-1],
                                       emissive_texture=checker[:, ::-1], emissive=(0.2, 0.2, 0.2), metallic=0.5,
                                       normal_texture=checker[..., ::-1])}
    sphere = SceneObject(mesh="sphere", material="red", translate=(-0.6, 0.0, 0.0), scale=(0.6, 0.6, 0.6))
    cube = SceneObject(mesh="cube", material="blue", translate=(0.7, 0.0, 0.0), scale=(0.4, 0.4, 0.4),
                       rotate=(30.0, 1.0, 1.0, 0.0), shading="flat")
    camera = Camera(eye=(0.3, 1.0, 4.0))
    scene = lambda *objects, **options: Scene(camera=options.get("camera", camera), lights=lights,
                                              materials=materials, objects=objects)
    return [
        scene(sphere),
        scene(sphere, cube),
        scene(SceneObject(mesh=floor, material="tiles")),
        scene(SceneObject(mesh=floor, material="pbr_tiles")),       # textures on units 1 to 4, tangents
        scene(sphere, cube, camera=Camera(eye=(0.3, 1.0, 4.0), reverse_z=True)),
        scene(sphere, dataclasses.replace(cube, material="glass", shading="phong")),
        scene(sphere, dataclasses.replace(sphere, translate=(0.8, 0.0, 0.0))),
        scene(SceneObject(mesh=floor, material="blue", two_sided=True, rotate=(60.0, 1.0, 0.0, 0.0)),
              dataclasses.replace(sphere, scale=(-0.6, 0.6, 0.6))),
    ]



def more_meshes_than_the_gpu_keeps() -> Scene:
    """GPU_MESH_CAPACITY + 4 distinct small spheres in a grid, one scene."""
    from renderer.gl import GPU_MESH_CAPACITY

    objects = tuple(SceneObject(mesh="sphere", segments=3 + k, scale=(0.15, 0.15, 0.15),
                                translate=(-1.5 + 3.0 * (k % 6) / 5, -1.0 + 2.0 * (k // 6) / 6, 0.0))
                    for k in range(GPU_MESH_CAPACITY + 4))
    return Scene(camera=Camera(eye=(0.0, 0.0, 4.0)), lights=load_scene(scenes_dir() / "teapot.toml").lights,
                 objects=objects)


def more_textures_than_the_gpu_keeps() -> Scene:
    """GPU_TEXTURE_CAPACITY + 2 textured quads in one scene, each its own texture."""
    count = gl.GPU_TEXTURE_CAPACITY + 2
    quad = Mesh([[-0.5, -0.5, 0], [0.5, -0.5, 0], [0.5, 0.5, 0], [-0.5, 0.5, 0]], [[0, 1, 2], [0, 2, 3]],
                normals=np.tile([0.0, 0.0, 1.0], (4, 1)), uvs=[[0, 0], [1, 0], [1, 1], [0, 1]])
    materials = {f"t{k}": Material(texture=np.full((2, 2, 4), (10 * k, 255 - 10 * k, 128, 255), np.uint8),
                                   diffuse=(1.0, 1.0, 1.0)) for k in range(count)}
    objects = tuple(SceneObject(mesh=quad, material=f"t{k}", translate=(-2.0 + 0.25 * k, 0.0, -0.01 * k),
                                scale=(0.3, 0.3, 0.3)) for k in range(count))
    return Scene(camera=Camera(eye=(0.0, 0.0, 4.0)), lights=(Light(type="point", position=(0.0, 0.0, 5.0)),),
                 materials=materials, objects=objects)


def corpus(samples: int) -> list[Scene]:
    """The shipped scenes and the stress scenes: orbits, signed zeros, ortho, mirroring,
    transparency, every light kind, textures, reverse-Z, more meshes and textures than kept.
    With MSAA (a fresh context's first multisampled frame costs llvmpipe some 0.1 s, its first
    resolve blit) the shipped scenes and those whose raster state, outputs or resources differ."""
    shipped, varied = varied_scenes()[:2], varied_scenes()[-3:]
    if samples > 1:
        return shipped + varied + state_variants()
    return (varied_scenes() + state_variants() + content_variants()
            + [more_meshes_than_the_gpu_keeps(), more_textures_than_the_gpu_keeps()])


# Capacities so small that every frame evicts something (each frame still keeps what it uses).
TINY = {"GPU_MESH_CAPACITY": 1, "GPU_TEXTURE_CAPACITY": 1, "PROGRAM_CAPACITY": 2, "FRAMEBUFFER_CAPACITY": 1,
        "COMPILED_FRAME_CAPACITY": 1}
# The outputs asked for in turn: a frame's colour is the same bytes whatever else it carries.
OUTPUT_SETS = (EVERY_OUTPUT, ("color",), ("color", "depth"), ("color", "normal", "object_id"))


@pytest.mark.parametrize("samples", [1, 4])
def test_shuffled_frames_match_fresh_renders(gl_factory, backend, monkeypatch, samples):
    """Every corpus scene, in a shuffled order with repeats (some at once, some with others in
    between) and other outputs asked for each time, on one Renderer with the caches as shipped and
    on one whose caches evict at every frame, equals a fresh Renderer's frame of that scene with
    every output, byte for byte in each output asked for."""
    scenes = corpus(samples)
    truth = []
    for scene in scenes:
        with gl_factory.new_renderer(backend, WIDTH, HEIGHT, samples) as fresh:
            truth.append(fresh.render(scene, outputs=EVERY_OUTPUT))
    assert all(frame.color[..., :3].max() > 0 for frame in truth)     # something was drawn in each
    shipped = gl_factory.new_renderer(backend, WIDTH, HEIGHT, samples)
    for name, capacity in TINY.items():
        monkeypatch.setattr(gl, name, capacity)
    tiny = gl_factory.new_renderer(backend, WIDTH, HEIGHT, samples)
    runs = [[i] * (1 + i % 3) for i in range(len(scenes))] + [[i] for i in range(len(scenes))]
    random.Random(8 + samples).shuffle(runs)
    differing = []
    for visit, i in enumerate(i for run in runs for i in run):
        outputs = OUTPUT_SETS[visit % len(OUTPUT_SETS)]
        for shared in (shipped, tiny):
            frame = shared.render(scenes[i], outputs=outputs)
            differing += [(i, name) for name in outputs if not np.array_equal(getattr(frame, name),
                                                                              getattr(truth[i], name))]
    assert differing == [], f"outputs that differ from a fresh render: {sorted(set(differing))}"
    assert len(tiny.backend._meshes.objects) < len(shipped.backend._meshes.objects)


def test_a_new_camera_rewrites_the_camera_parts_and_a_repeat_reissues_the_commands(renderer_for):
    """An orbit's frames share one compiled frame, each writing its uniform buffer once; the
    same PreparedFrame again writes nothing and compiles nothing; a changed material compiles
    a frame of its own."""
    renderer = renderer_for(WIDTH, HEIGHT)
    base = content_variants()[0]
    views = orbit(base, 3, 10.0)
    backend = renderer.backend
    renderer.render(views[0])
    compiled = backend._frames.objects.copy()
    with counted_gl_calls(backend) as calls:
        renderer.render(views[1])
    assert calls["Buffer.write"] == 1 and backend._frames.objects == compiled
    with counted_gl_calls(backend) as calls:
        renderer.render(views[1])
    assert calls["Buffer.write"] == 0 and calls["VertexArray.render"] == len(base.objects)
    recoloured = dataclasses.replace(views[1], materials={**base.materials, "blue": Material(diffuse=(0.9, 0.9, 0.1))})
    with counted_gl_calls(backend) as calls:
        renderer.render(recoloured)
    assert len(backend._frames.objects) == len(compiled) + 1 and calls["Context.buffer"] == 1


def test_the_same_prepared_frame_again_skips_its_key_and_keeps_each_outputs_pixels(renderer_for, gl_factory,
                                                                                   backend, monkeypatch):
    """The frame drawn last holds a prepared frame's camera: drawn again with the same outputs its
    key is not built; with other outputs in between, each comes out as a fresh Renderer's."""
    renderer = renderer_for(WIDTH, HEIGHT)
    prepared = renderer.prepare(content_variants()[0])
    with gl_factory.new_renderer(backend, WIDTH, HEIGHT) as fresh:
        truth = fresh.render_prepared(prepared, EVERY_OUTPUT)
    keys, frame_key = [], gl.frame_key
    monkeypatch.setattr(gl, "frame_key", lambda prepared, names: keys.append(names) or frame_key(prepared, names))
    for names in (("color",), ("color",), EVERY_OUTPUT, EVERY_OUTPUT, ("color",), EVERY_OUTPUT):
        frame = renderer.render_prepared(prepared, names)
        assert all(np.array_equal(getattr(frame, name), getattr(truth, name)) for name in names), names
    assert keys == [("color",), EVERY_OUTPUT, ("color",), EVERY_OUTPUT]     # built where the outputs change


def test_prepared_frames_from_warm_caches_equal_cold_ones():
    scenes = varied_scenes() + state_variants()          # with a PBR normal map: the tangents cached
    cold = [frame_arrays(prepare_frame(scene, WIDTH, HEIGHT)) for scene in scenes]
    warm_cache = MeshCache()
    order = list(range(len(scenes))) * 2
    random.Random(13).shuffle(order)
    for i in order:
        assert frame_arrays(prepare_frame(scenes[i], WIDTH, HEIGHT, cache=warm_cache)) == cold[i], f"scene {i}"


def frame_arrays(prepared) -> list:
    """Every number of a PreparedFrame, as bytes (so -0.0 and 0.0 differ), and the keys."""
    out = [prepared.projection.tobytes(), prepared.view.tobytes(), prepared.background.tobytes()]
    for light in prepared.lights:
        out += [light.key] + [np.asarray(getattr(light, name)).tobytes() for name in light.__dataclass_fields__
                              if name != "key"]
    for draw in prepared.draws:
        out += [draw.mesh.key, draw.shading, str((draw.cull_back, draw.mirrored, draw.two_sided)),
                draw.model_view.tobytes(), draw.mvp.tobytes(), draw.normal_matrix.tobytes(),
                draw.world_normal_matrix.tobytes(), str(draw.object_index), draw.material.key]
    return out


def test_cached_arrays_are_read_only():
    prepared = prepare_frame(varied_scenes()[-3], WIDTH, HEIGHT)
    with pytest.raises(ValueError):
        prepared.projection[0, 0] = 2.0
    with pytest.raises(ValueError):
        prepared.draws[0].material.diffuse[0] = 0.0


def test_errors_are_raised_again_from_a_warm_cache():
    """lru_cache keeps results only: a bad camera fails on every frame, not just the first."""
    from renderer.errors import SceneError

    camera = Camera(projection="ortho", left=0.0, right=1e-39, bottom=-1.0, top=1.0, near=0.0, far=10.0)
    scene = Scene(camera=camera, objects=(SceneObject(mesh="cube"),))
    for _ in range(2):
        with pytest.raises(SceneError, match="camera: the projection matrix"):
            prepare_frame(scene, WIDTH, HEIGHT)


def test_a_renderer_keeps_the_scene_plan_while_only_the_camera_changes(renderer_for, tmp_path):
    """Renderer.prepare takes the objects' camera-free part from the frame before when only the
    camera (or the lights) changed, and plans anew when a material, an object or a file did;
    each prepared frame equals a cold prepare_frame's."""
    renderer = renderer_for(WIDTH, HEIGHT)
    base, moved = orbit(varied_scenes()[-3], 2, 30.0)
    recoloured = dataclasses.replace(moved, materials={**moved.materials, "glass": Material(diffuse=(1.0, 0.0, 0.0))})

    def plan_after(scene):
        prepared = renderer.prepare(scene)
        cold = prepare_frame(scene, WIDTH, HEIGHT)
        for ours, theirs in zip(prepared.draws, cold.draws, strict=True):
            assert ours.mesh.key == theirs.mesh.key and ours.material.key == theirs.material.key
            assert ours.mvp.tobytes() == theirs.mvp.tobytes()
        return renderer._last.plan

    first = plan_after(base)
    assert plan_after(moved) is first                        # the camera moved: kept
    assert plan_after(recoloured) is not first               # a material changed: planned anew
    assert plan_after(dataclasses.replace(recoloured, objects=recoloured.objects[:2])) is not first


def test_the_last_projection_is_kept_for_the_same_lens_and_signs_of_zeros(renderer_for):
    """A Renderer takes the last frame's projection for a camera of the same lens: cameras that
    differ in their eye, in a lens value or only in the sign of a zero (near = -0.0 and 0.0 of an
    ortho camera), in turn, each give the projection computed afresh, bit for bit."""
    from renderer.prepare import checked_projection

    renderer = renderer_for(WIDTH, HEIGHT)
    ortho = dict(projection="ortho", left=-2.0, right=2.0, bottom=-1.5, top=1.5, far=10.0)
    cameras = [Camera(eye=(0.0, 0.0, 4.0)), Camera(eye=(1.0, 0.0, 4.0)), Camera(eye=(1.0, 0.0, 4.0), fovy=50.0),
               Camera(eye=(0.0, 0.0, 4.0), near=-0.0, **ortho), Camera(eye=(0.0, 0.0, 4.0), near=0.0, **ortho),
               Camera(eye=(0.0, 1.0, 4.0), near=0.0, **ortho), Camera(eye=(0.0, 0.0, 4.0), near=-0.0, **ortho)]
    base = Scene(objects=(SceneObject(mesh="sphere"),), lights=load_scene(scenes_dir() / "teapot.toml").lights)
    for i in [i for i in range(len(cameras)) for _ in range(2)] + [4, 3, 4, 3, 0, 2, 0, 6, 5]:
        prepared = renderer.prepare(dataclasses.replace(base, camera=cameras[i]))
        assert prepared.projection.tobytes() == checked_projection(cameras[i], WIDTH, HEIGHT).tobytes(), i


def test_a_file_changed_under_the_same_scene_object_is_read_again(renderer_for, gl_factory, backend, tmp_path):
    """The same Scene object rendered again takes its files' stamps again (only their list is
    the last frame's): a mesh or texture file rewritten between two frames shows in the second,
    as in a fresh Renderer's frame, and rewriting it back gives the first frame again."""
    import trimesh
    from PIL import Image

    mesh_path, texture_path = tmp_path / "shape.ply", tmp_path / "skin.png"
    Image.fromarray(np.full((4, 4, 3), (250, 40, 40), np.uint8)).save(texture_path)
    trimesh.creation.icosphere(2).export(mesh_path)
    floor = Mesh([[-2, -1, 2], [2, -1, 2], [2, -1, -2], [-2, -1, -2]], [[0, 1, 2], [0, 2, 3]],
                 normals=np.tile([0.0, 1.0, 0.0], (4, 1)), uvs=[[0, 0], [1, 0], [1, 1], [0, 1]])
    scene = Scene.from_dict({
        "camera": {"eye": [0.0, 0.4, 3.0]},
        "materials": {"m": {"diffuse": [0.3, 0.7, 0.3]}, "skin": {"texture": str(texture_path), "diffuse": [1, 1, 1]}},
        "objects": [{"mesh": str(mesh_path), "material": "m"}, {"mesh": floor, "material": "skin"}],
        "lights": [{"type": "point", "position": [2.0, 3.0, 4.0]}],
    })
    renderer = renderer_for(WIDTH, HEIGHT)
    first = renderer.render(scene).color
    assert np.array_equal(renderer.render(scene).color, first)          # unchanged: the same frame

    def fresh() -> np.ndarray:
        with gl_factory.new_renderer(backend, WIDTH, HEIGHT) as other:
            return other.render(scene).color

    trimesh.creation.box((1.2, 1.2, 1.2)).export(mesh_path)
    boxed = renderer.render(scene).color
    assert not np.array_equal(boxed, first) and np.array_equal(boxed, fresh())
    Image.fromarray(np.full((8, 8, 3), (40, 40, 250), np.uint8)).save(texture_path)
    recoloured = renderer.render(scene).color
    assert not np.array_equal(recoloured, boxed) and np.array_equal(recoloured, fresh())
    trimesh.creation.icosphere(2).export(mesh_path)
    Image.fromarray(np.full((4, 4, 3), (250, 40, 40), np.uint8)).save(texture_path)
    assert np.array_equal(renderer.render(scene).color, first)
    # A moving camera (new Scene objects, the same objects and materials) takes the last plan
    # and checks the stamps while it draws: a file rewritten between two views shows in the second.
    views = orbit(scene, 3, 10.0)[1:]
    renderer.render(views[0])
    trimesh.creation.box((1.2, 1.2, 1.2)).export(mesh_path)
    moved = renderer.render(views[1]).color
    with gl_factory.new_renderer(backend, WIDTH, HEIGHT) as other:
        assert np.array_equal(moved, other.render(views[1]).color)
    trimesh.creation.icosphere(2).export(mesh_path)
    with gl_factory.new_renderer(backend, WIDTH, HEIGHT) as other:
        assert not np.array_equal(moved, other.render(views[1]).color)


def test_a_pbr_texture_or_environment_file_changed_under_the_same_scene_object_is_read_again(
        renderer_for, gl_factory, backend, tmp_path):
    """As above for the files only PBR materials read: a metallic-roughness texture and the
    environment (.hdr) rewritten between two frames of one Scene object show in the second, as in
    a fresh Renderer's frame (they were missing from the files whose stamps the last frame keeps)."""
    from PIL import Image

    from renderer.hdr import write_hdr

    texture_path, sky_path = tmp_path / "mr.png", tmp_path / "sky.hdr"
    Image.fromarray(np.full((4, 4, 3), (0, 200, 0), np.uint8)).save(texture_path)       # rough dielectric
    write_hdr(sky_path, np.full((8, 16, 3), 0.5, np.float32))
    quad = Mesh([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 1, 2], [0, 2, 3]],
                normals=np.tile([0.0, 0.0, 1.0], (4, 1)), uvs=[[0, 0], [1, 0], [1, 1], [0, 1]])
    scene = Scene.from_dict({
        "camera": {"eye": [0.0, 0.0, 3.0]}, "environment": str(sky_path),
        "materials": {"m": {"model": "pbr", "base_color": [0.9, 0.6, 0.3], "metallic_roughness_texture": str(texture_path)}},
        "objects": [{"mesh": quad, "material": "m"}],
        "lights": [{"type": "point", "position": [2.0, 3.0, 4.0]}],
    })
    renderer = renderer_for(WIDTH, HEIGHT)
    first = renderer.render(scene).color

    def fresh() -> np.ndarray:
        with gl_factory.new_renderer(backend, WIDTH, HEIGHT) as other:
            return other.render(scene).color

    Image.fromarray(np.full((4, 4, 3), (0, 40, 255), np.uint8)).save(texture_path)      # smooth metal
    metal = renderer.render(scene).color
    assert not np.array_equal(metal, first) and np.array_equal(metal, fresh())
    write_hdr(sky_path, np.full((8, 16, 3), 2.0, np.float32))
    brighter = renderer.render(scene).color
    assert not np.array_equal(brighter, metal) and np.array_equal(brighter, fresh())


def test_a_pbr_material_key_holds_its_sampling_whichever_texture_it_has():
    """Every texture of a PBR material is sampled with its texture_filter and texture_wrap: two
    materials that differ only there have different keys (so different compiled frames) even
    where the base colour has no texture."""
    from renderer.geometry import Texture
    from renderer.shading import EyeMaterial

    texture = Texture(np.full((4, 4, 3), 128, np.uint8))
    keys = {EyeMaterial(ambient=[0, 0, 0], diffuse=[1, 1, 1], specular=[0, 0, 0], emissive=[0, 0, 0], shininess=1.0,
                        alpha=1.0, model="pbr",
                        **{name: texture}, texture_filter=filter_, texture_wrap=wrap).key
            for name in ("metallic_roughness_texture", "occlusion_texture", "emissive_texture", "normal_texture")
            for filter_, wrap in (("mipmap", "repeat"), ("nearest", "clamp"))}
    assert len(keys) == 8


def test_a_bezier_mesh_key_stands_for_its_content():
    """A tessellated Bezier mesh is keyed by its patches and matched grid instead of a hash of
    its arrays: over cameras and image sizes that choose several grids, one key always comes
    with the same arrays, and another grid with another key."""
    from renderer.mesh import MeshArrays

    teapot = load_scene(scenes_dir() / "teapot.toml")
    content_of: dict[str, tuple] = {}
    for k, view in enumerate(orbit(teapot, 6, 40.0)):
        for width, height in ((64, 48), (320, 240), (1280, 960)):
            mesh = prepare_frame(view, width, height, cache=MeshCache()).draws[0].mesh
            assert mesh.key.startswith("bezier-")
            arrays = tuple(a.tobytes() for a in (mesh.positions, mesh.normals, mesh.indices))
            assert content_of.setdefault(mesh.key, arrays) == arrays
            assert MeshArrays(mesh.positions, mesh.normals, mesh.indices).key not in content_of
    assert len(content_of) >= 3
    assert len(set(content_of.values())) == len(content_of)


# --- the Renderer's hot paths: uniforms per draw, materials, files, read-back ---------------------

def _two_colour_scene(eye=(0.0, 0.0, 7.0)) -> Scene:
    return Scene.from_dict({
        "background": [0.0, 0.0, 0.0, 1.0],
        "camera": {"eye": list(eye), "target": [0, 0, 0], "up": [0, 1, 0], "fovy": 40.0, "near": 1.0, "far": 20.0},
        "lights": [{"type": "directional", "direction": [0, 0, -1], "specular": [0, 0, 0]}],
        "materials": {"red": {"diffuse": [0.9, 0.0, 0.0]}, "green": {"diffuse": [0.0, 0.9, 0.0]}},
        "objects": [{"mesh": "sphere", "material": "red", "translate": [-1.2, 0, 0]},
                    {"mesh": "sphere", "material": "green", "translate": [1.2, 0, 0]}],
    })


def _fresh(gl_factory, scene, backend, **kwargs):
    with gl_factory.new_renderer(backend, 80, 60) as r:
        return r.render(scene, **kwargs)


def test_two_draws_sharing_a_program_keep_their_own_uniforms(renderer_for, backend, gl_factory):
    r = renderer_for(80, 60)
    scene = _two_colour_scene()
    first = r.render(scene).color
    r.render(_two_colour_scene(eye=(0.5, 0.3, 7.0)))            # different matrices in between
    again = r.render(scene).color
    np.testing.assert_array_equal(first, again)
    # Left sphere red only, right sphere green only: no uniform leaked between the two draws.
    left, right = first[30, 20, :3].astype(int), first[30, 60, :3].astype(int)
    assert left[0] > 150 and left[1] == 0 and right[1] > 150 and right[0] == 0
    np.testing.assert_array_equal(first, _fresh(gl_factory, scene, backend).color)


def test_a_changed_material_or_camera_is_rendered_afresh(renderer_for, backend, gl_factory):
    r = renderer_for(80, 60)
    scene = _two_colour_scene()
    before = r.render(scene).color
    scene.materials["red"] = Material(diffuse=(0.0, 0.0, 0.9))   # the mutable part of a frozen Scene
    after = r.render(scene).color
    assert after[30, 20, 2] > 150 and after[30, 20, 0] == 0 and before[30, 20, 0] > 150
    np.testing.assert_array_equal(after, _fresh(gl_factory, scene, backend).color)
    moved = dataclasses.replace(scene, camera=dataclasses.replace(scene.camera, eye=(0.0, 2.0, 7.0)))
    np.testing.assert_array_equal(r.render(moved).color, _fresh(gl_factory, moved, backend).color)
    flat = r.render(scene, shading="flat").color                # the shading override is part of the key
    np.testing.assert_array_equal(flat, _fresh(gl_factory, scene, backend, shading="flat").color)


def test_a_rewritten_mesh_file_is_loaded_again(renderer_for, tmp_path):
    r = renderer_for(80, 60)
    path = tmp_path / "tri.obj"
    path.write_text("v -1 -1 0\nv 1 -1 0\nv 0 1 0\nf 1 2 3\n")
    scene = Scene.from_dict({"camera": {"eye": [0, 0, 4], "target": [0, 0, 0], "up": [0, 1, 0]},
                             "lights": [{"type": "directional", "direction": [0, 0, -1]}],
                             "objects": [{"mesh": str(path)}]})
    small = (r.render(scene).color[..., :3] > 0).any(-1).sum()
    path.write_text("v -2 -2 0\nv 2 -2 0\nv 0 2 0\nf 1 2 3\n")
    stat = path.stat()
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10 ** 9))   # a new mtime even on coarse clocks
    large = (r.render(scene).color[..., :3] > 0).any(-1).sum()
    assert large > 2 * small > 0


def test_depth_rows_match_colour_rows(renderer_for):
    # Top-first read-back (GL_MESA_pack_invert or a flipped copy) applies to depth as well.
    r = renderer_for(80, 60)
    scene = _two_colour_scene()
    scene = dataclasses.replace(scene, background=(0.0, 0.0, 1.0, 1.0),
                                camera=dataclasses.replace(scene.camera, target=(0.0, -1.0, 0.0)))
    frame = r.render(scene, outputs=("color", "depth"))
    covered = frame.color[..., 2] < 255                         # the spheres have no blue at all
    np.testing.assert_array_equal(covered, frame.depth < 1.0)
    top, bottom = covered[:30].sum(), covered[30:].sum()
    assert top > bottom          # looking below the spheres: they sit in the upper half

"""The per-frame fast paths change no bit: cached model matrices, projections, materials, grids and
box corners, the one-test `to_gl`, the planes tested together in culling, the colours converted
at once, and a GLBackend reusing a prepared frame's uniform slots and vertex arrays. Each is
compared with the plain computation, and frames of a shuffled camera sequence with fresh ones."""
from __future__ import annotations

import dataclasses
import math
import random
import re

import numpy as np
import pytest

from renderer import lights, prepare, transforms
from renderer import Mesh
from renderer.culling import (box_corners, box_inside_clip, box_outside_clip, clip_rows, outside_frustum,
                              visible_patches)
from renderer.gl import uniform_values
from renderer.prepare import MeshCache, prepare_frame
from renderer.resources import scenes_dir
from renderer.scene import Camera, Light, Material, Scene, SceneObject, load_scene

WIDTH, HEIGHT = 96, 72


def clear_caches() -> None:
    for cached in (prepare._model_matrix_of, prepare._projection_of, prepare._eye_material_of,
                   lights._camera_free_of):
        cached.cache_clear()
    prepare._last_lens = (None, None, (), None)
    lights._FREE_PARTS.clear()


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


def frame_arrays(prepared) -> list[bytes]:
    """Every number of a PreparedFrame, as bytes (so -0.0 and 0.0 differ)."""
    out = [prepared.projection.tobytes(), prepared.view.tobytes(), prepared.background.tobytes()]
    for light in prepared.lights:
        out += [np.asarray(getattr(light, name)).tobytes() for name in light.__dataclass_fields__]
    for draw in prepared.draws:
        out += [draw.mesh.key, draw.shading, str((draw.cull_back, draw.mirrored, draw.two_sided)),
                draw.model_view.tobytes(), draw.mvp.tobytes(), draw.normal_matrix.tobytes(),
                draw.world_normal_matrix.tobytes(), str(draw.object_index)]
        out += [np.asarray(getattr(draw.material, name)).tobytes() for name in draw.material.__dataclass_fields__]
    return out


def test_prepared_frames_from_warm_caches_equal_cold_ones():
    scenes = varied_scenes()
    cold = []
    for scene in scenes:
        clear_caches()
        cold.append(frame_arrays(prepare_frame(scene, WIDTH, HEIGHT)))
    warm_cache = MeshCache()
    order = list(range(len(scenes))) * 2
    random.Random(13).shuffle(order)
    for i in order:
        assert frame_arrays(prepare_frame(scenes[i], WIDTH, HEIGHT, cache=warm_cache)) == cold[i], f"scene {i}"


def test_signed_zeros_are_different_cache_entries():
    """-0.0 and 0.0 compare equal; the caches key on the bits, so each pose gets its own entry
    (and each equals the plain model_matrix of its pose)."""
    clear_caches()
    plus = prepare._model_matrix((0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0), (1.0, 1.0, 1.0))
    minus = prepare._model_matrix((-0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0), (1.0, 1.0, 1.0))
    assert plus.tobytes() == prepare.model_matrix(SceneObject(mesh="cube")).tobytes()
    assert minus.tobytes() == prepare.model_matrix(SceneObject(mesh="cube", translate=(-0.0, 0.0, 0.0))).tobytes()
    assert prepare._model_matrix_of.cache_info().currsize == 2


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


def plain_uniforms(prepared, draw) -> list[tuple[str, bytes]]:
    """uniform_values as it was: each value converted on its own, by NumPy."""
    from renderer.lights import LIGHT_UNIFORMS

    f32 = lambda values: np.asarray(values, dtype="f4").tobytes()   # noqa: E731
    m = draw.material
    plain = lambda a: np.ascontiguousarray(np.asarray(a, float).T, dtype=np.float32).tobytes()   # noqa: E731
    return ([("u_mvp", plain(draw.mvp)), ("u_model_view", plain(draw.model_view)),
             ("u_normal_matrix", plain(draw.normal_matrix)), ("u_world_normal_matrix", plain(draw.world_normal_matrix)),
             ("u_object_id", np.int32(draw.object_index + 1).tobytes()), ("u_global_ambient", f32(prepared.global_ambient)),
             ("u_ka", f32(m.ambient)), ("u_kd", f32(m.diffuse)), ("u_ke", f32(m.emissive)),
             ("u_shininess", f32([m.shininess])), ("u_alpha", f32([m.alpha]))]
            + ([("u_texture", np.int32(0).tobytes())] if m.texture is not None else [])
            + ([(name, np.asarray([getattr(light, field) for light in prepared.lights], dtype=dtype).tobytes())
                for name, dtype, field in LIGHT_UNIFORMS] if prepared.lights else [])
            + [("u_ambient_emissive", f32([float32_sum(e, float32_product(a, g)) for e, a, g
                                           in zip(m.emissive, m.ambient, prepared.global_ambient)]))]
            + ([(name, f32([float32_product(k, x) for light in prepared.lights for k, x in zip(k3, getattr(light, field))]))
                for name, k3, field in (("u_diffuse_product", m.diffuse, "diffuse"),
                                        ("u_specular_product", m.specular, "specular"))] if prepared.lights else []))


def float32_product(a: float, b: float) -> float:
    """The float32 product of a and b rounded to float32 first: their float64 product is exact
    (24 + 24 significant bits), so one rounding to float32 is the correctly rounded product."""
    return float(np.float32(float(np.float32(a)) * float(np.float32(b))))


def float32_sum(a: float, b: float) -> float:
    """The float32 sum of a and b rounded to float32 first."""
    return float(np.float32(a) + np.float32(b))


def test_uniform_bytes_equal_one_conversion_each():
    for scene in varied_scenes():
        prepared = prepare_frame(scene, WIDTH, HEIGHT)
        for draw in prepared.draws:
            assert uniform_values(prepared, draw) == plain_uniforms(prepared, draw)


def test_uniform_values_of_a_program_are_its_own_names_only(renderer_for):
    """After a program's first draw the backend asks for the uniforms it has: the same bytes as
    the full list, filtered, and the frame the same."""
    renderer = renderer_for(WIDTH, HEIGHT)
    for scene in varied_scenes():
        prepared = prepare_frame(scene, WIDTH, HEIGHT)
        renderer.render_prepared(prepared)
        backend = renderer.backend
        for draw in prepared.draws:
            key = tuple(sorted(prepared.defines(draw).items()))
            wanted = backend._uniform_names[key]
            assert wanted and wanted <= {name for name, _ in uniform_values(prepared, draw)}
            assert uniform_values(prepared, draw, wanted) == [
                (name, data) for name, data in uniform_values(prepared, draw) if name in wanted]


def test_to_gl_fast_path_keeps_every_check():
    rng = np.random.default_rng(5)
    for shape in ((4, 4), (3, 3)):
        for _ in range(200):
            m = rng.standard_normal(shape) * np.exp(rng.uniform(-80, 80, shape))
            assert transforms.to_gl(m) == np.ascontiguousarray(m.T, dtype=np.float32).tobytes()
        for bad in (np.inf, np.nan, 1e39):
            m = np.eye(shape[0])
            m[0, 1] = bad
            with pytest.raises(ValueError, match="to_gl"):
                transforms.to_gl(m)


def test_matrices_converted_together_are_the_bytes_of_each():
    """to_gl_each (one range test, one float32 conversion) gives to_gl's bytes for each matrix,
    and where one matrix is out of range or not finite, the error to_gl gives for it."""
    rng = np.random.default_rng(34)
    for _ in range(500):
        matrices = [rng.standard_normal(shape) * np.exp(rng.uniform(-80, 80, shape))
                    for shape in rng.choice([(4, 4), (3, 3)], int(rng.integers(1, 5)))]
        if rng.random() < 0.3:
            matrices[int(rng.integers(len(matrices)))].flat[0] = rng.choice([np.inf, np.nan, 1e39])
        try:
            expected = [transforms.to_gl(m) for m in matrices]
        except ValueError as error:
            with pytest.raises(ValueError, match=re.escape(str(error).splitlines()[0])):
                transforms.to_gl_each(matrices)
        else:
            assert transforms.to_gl_each(matrices) == expected
    assert transforms.to_gl_each([]) == []


def test_culling_matches_plane_by_plane():
    """outside_frustum tests the planes together; here each of the six on its own."""
    rng = np.random.default_rng(7)
    for _ in range(500):
        points = rng.standard_normal((int(rng.integers(1, 20)), 8, 3)) * 3 + rng.standard_normal(3) * 3
        mvp = rng.standard_normal((4, 4))
        if rng.random() < 0.3:                   # overflowed and undefined coordinates too
            points.flat[rng.integers(points.size, size=3)] = rng.choice([np.inf, -np.inf, np.nan], 3)
        with np.errstate(invalid="ignore"):
            clip = points @ mvp[:, :3].T + mvp[:, 3]
            x, y, z, w = np.moveaxis(clip, -1, 0)
            for reverse_z in (False, True):
                low = 0.0 if reverse_z else -1.0
                expected = ((x > w).all(-1) | (x < -w).all(-1) | (y > w).all(-1) | (y < -w).all(-1)
                            | (z > w).all(-1) | (z < low * w).all(-1))
                assert np.array_equal(outside_frustum(points, mvp, reverse_z), expected)


def test_look_at_cross_products_are_numpy_bits():
    rng = np.random.default_rng(11)
    for _ in range(2000):
        a, b = (rng.standard_normal(3) * np.exp(rng.uniform(-30, 30, 3)) for _ in range(2))
        assert np.array(transforms._cross3(a.tolist(), b.tolist())).tobytes() == np.cross(a, b).tobytes()


def numpy_look_at(eye, target, up) -> np.ndarray:
    """look_at in NumPy arrays throughout (as it was written before its Python-float path)."""
    def unit(v):
        m = float(np.abs(v).max())
        w = v / m
        n = float(np.sqrt(w @ w))
        return w / n

    e, t, up = (np.asarray(x, dtype=np.float64) for x in (eye, target, up))
    n = unit(e - t)
    u = unit(np.cross(unit(up), n))
    v = np.cross(n, u)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = u, v, n
    m[:3, 3] = -(m[:3, :3] @ e)
    return m


def test_look_at_is_the_numpy_formula_bit_for_bit():
    """The per-frame look_at (Python floats where they give NumPy's bits) against the same
    formula in NumPy arrays, over random cameras at every scale."""
    rng = np.random.default_rng(12)
    for _ in range(3000):
        scale = np.exp(rng.uniform(-40, 40))
        eye, target = rng.standard_normal(3) * scale, rng.standard_normal(3) * scale
        up = rng.standard_normal(3) * np.exp(rng.uniform(-20, 20))
        expected = numpy_look_at(eye, target, up)
        assert transforms.look_at(eye, target, up).tobytes() == expected.tobytes()
        assert transforms.look_at_finite(tuple(eye), tuple(target), tuple(up)).tobytes() == expected.tobytes()


def test_shuffled_cameras_match_fresh_renders(renderer_for, gl_factory, backend):
    """One Renderer through a shuffled sequence of scenes and cameras (each twice: the second
    time the prepared frame and the GPU's uniform slots are warm) equals fresh Renderers byte
    for byte."""
    scenes = varied_scenes()
    truth = []
    for scene in scenes:
        with gl_factory.new_renderer(backend, WIDTH, HEIGHT) as fresh:
            truth.append(fresh.render(scene).color)
    shared = renderer_for(WIDTH, HEIGHT)
    order = list(range(len(scenes))) * 2
    random.Random(21).shuffle(order)
    order += order[-1:]                          # one unchanged scene in a row
    differing = [i for i in order if not np.array_equal(shared.render(scenes[i]).color, truth[i])]
    assert differing == [], f"frames that differ from a fresh render: scenes {sorted(set(differing))}"
    assert all(image[..., :3].max() > 0 for image in truth)   # something was drawn in each


def more_meshes_than_the_gpu_keeps() -> Scene:
    """GPU_MESH_CAPACITY + 4 distinct small spheres in a grid, one scene."""
    from renderer.gl import GPU_MESH_CAPACITY

    objects = tuple(SceneObject(mesh="sphere", segments=3 + k, scale=(0.15, 0.15, 0.15),
                                translate=(-1.5 + 3.0 * (k % 6) / 5, -1.0 + 2.0 * (k // 6) / 6, 0.0))
                    for k in range(GPU_MESH_CAPACITY + 4))
    return Scene(camera=Camera(eye=(0.0, 0.0, 4.0)), lights=load_scene(scenes_dir() / "teapot.toml").lights,
                 objects=objects)


def test_a_frame_with_more_meshes_than_the_gpu_keeps_draws_again_the_same(gl_factory, backend):
    """A frame whose meshes overflow GPU_MESH_CAPACITY evicts some of its own buffers while it
    draws; drawing the same prepared frame again must rebuild what it cached, not reuse released
    vertex arrays."""
    scene = more_meshes_than_the_gpu_keeps()
    with gl_factory.new_renderer(backend, WIDTH, HEIGHT) as fresh:
        expected = fresh.render(scene).color
    with gl_factory.new_renderer(backend, WIDTH, HEIGHT) as again:
        prepared = again.prepare(scene)
        frames = [again.render_prepared(prepared).color for _ in range(3)]
    assert expected[..., :3].max() > 0
    assert all(np.array_equal(frame, expected) for frame in frames)


def test_normal_matrix_and_mirroring_from_the_cached_model_equal_the_plain_ones():
    """prepare_frame takes the SVD check and the determinant's sign from the cached model matrix:
    for random poses (mirrored, non-uniform, huge and tiny scales) and cameras, its normal matrix
    and mirrored flag have the bits of unit_normal_matrix(model_view) and det(model_view) < 0."""
    rng = np.random.default_rng(5)
    lights = load_scene(scenes_dir() / "teapot.toml").lights
    for k in range(200):
        # every 7th pose up to the scene's largest ratio of scale factors (1e11), where the SVD
        # is taken of the model-view matrix again
        spread = 5.4 if k % 7 == 0 else 1.0
        scale = tuple(float(v) for v in rng.choice([-1.0, 1.0], 3) * 10.0 ** rng.uniform(-spread, spread, 3))
        obj = SceneObject(mesh="sphere", scale=scale, translate=tuple(float(v) for v in rng.uniform(-1, 1, 3)),
                          rotate=(float(rng.uniform(-180, 180)), *(float(v) for v in rng.standard_normal(3))))
        eye = tuple(float(v) for v in rng.standard_normal(3) * 5.0 + np.array([0.0, 0.0, 8.0]))
        scene = Scene(camera=Camera(eye=eye, far=1e6), lights=lights, objects=(obj,))
        draws = prepare_frame(scene, 32, 32, cull=False).draws
        view = transforms.look_at(eye, (0.0, 0.0, 0.0), (0.0, 1.0, 0.0))
        model_view = view @ prepare.model_matrix(obj)
        assert draws[0].model_view.tobytes() == model_view.tobytes()
        assert draws[0].normal_matrix.tobytes() == prepare.unit_normal_matrix(model_view).tobytes()
        assert draws[0].mirrored == bool(np.linalg.det(model_view[:3, :3]) < 0.0)


def test_the_per_frame_inverse_is_numpys_bit_for_bit():
    """transforms.inverse_regular (the gufunc behind np.linalg.inv, without its checks) against
    np.linalg.inv, on random 3x3 blocks at every scale and of 4x4 matrices (strided)."""
    rng = np.random.default_rng(41)
    for _ in range(3000):
        m = rng.standard_normal((4, 4)) * np.exp(rng.uniform(-60, 60))
        for block in (m[:3, :3], np.ascontiguousarray(m[:3, :3])):
            assert transforms.inverse_regular(block).tobytes() == np.linalg.inv(block).tobytes()


def test_light_uniforms_are_numpys_float32_and_int32_arrays():
    """light_uniforms packs Python numbers by struct: the bytes of NumPy's arrays, for random
    lights of every kind at every scale (subnormal and overflowing float32 included)."""
    rng = np.random.default_rng(42)
    kinds = list(lights.LIGHT_KINDS.values())
    for _ in range(300):
        eye_lights = []
        for _ in range(int(rng.integers(1, lights.MAX_LIGHTS + 1))):
            vector = lambda: rng.standard_normal(3) * np.exp(rng.uniform(-110, 95, 3))  # noqa: E731
            eye_lights.append(lights.EyeLight(
                kind=kinds[int(rng.integers(len(kinds)))].number, position=vector(), axis=vector(),
                ambient=rng.random(3), diffuse=rng.random(3), specular=rng.random(3), attenuation=vector(),
                cos_cutoff=float(rng.uniform(-1, 1)), exponent=float(rng.uniform(0, 128))))
        with np.errstate(over="ignore"):              # NumPy warns where a value overflows float32
            expected = [(name, np.asarray([getattr(light, field) for light in eye_lights], dtype=dtype).tobytes())
                        for name, dtype, field in lights.LIGHT_UNIFORMS]
        assert lights.light_uniforms(tuple(eye_lights)) == expected
        wanted = frozenset(["u_light_position", "u_light_axis"])
        assert lights.light_uniforms(tuple(eye_lights), wanted) == [(n, d) for n, d in expected if n in wanted]


def test_the_last_lens_is_kept_by_its_values_and_the_signs_of_its_zeros():
    """_projection keeps the last lens: cameras that differ in their eye, in a lens value or only
    in the sign of a zero (near = -0.0 and 0.0 of an ortho camera), in turn, at two sizes, each
    give the projection matrix computed afresh."""
    ortho = dict(projection="ortho", left=-2.0, right=2.0, bottom=-1.5, top=1.5, far=10.0)
    cameras = [Camera(eye=(0.0, 0.0, 4.0)), Camera(eye=(1.0, 0.0, 4.0)), Camera(eye=(1.0, 0.0, 4.0), fovy=50.0),
               Camera(eye=(0.0, 0.0, 4.0), near=-0.0, **ortho), Camera(eye=(0.0, 0.0, 4.0), near=0.0, **ortho),
               Camera(eye=(0.0, 1.0, 4.0), near=0.0, **ortho), Camera(eye=(0.0, 0.0, 4.0), near=-0.0, **ortho)]
    order = [i for i in range(len(cameras)) for _ in range(2)] + [4, 3, 4, 3, 0, 2, 0, 6, 5]
    for i in order:
        for width, height in ((WIDTH, HEIGHT), (HEIGHT, HEIGHT)):
            got = prepare._projection(cameras[i], width, height)
            assert got.tobytes() == prepare.projection_matrix(cameras[i], width, height).tobytes(), (i, width)



def memo_variants() -> list[tuple[Scene, tuple]]:
    """(scene, outputs): two objects and two lights seen from three cameras, and from one of them
    with a light's colours, a material's colours, the ambient, the lighting model, the object order
    or the outputs changed: each may be drawn from a memo made by another (a GLBackend keeps a
    draw's program and camera-free uniforms by what the draw is drawn with)."""
    lights = (Light(type="point", position=(2.0, 3.0, 4.0), specular=(1.0, 1.0, 1.0)),
              Light(type="spot", position=(0.0, 2.5, 1.5), direction=(0.0, -1.0, -0.5), cutoff=30.0,
                    exponent=4.0, attenuation=(1.0, 0.1, 0.0)))
    materials = {"red": Material(diffuse=(0.8, 0.2, 0.1), specular=(0.5, 0.5, 0.5)),
                 "blue": Material(diffuse=(0.1, 0.3, 0.9))}
    objects = (SceneObject(mesh="sphere", material="red", translate=(-0.6, 0.0, 0.0), scale=(0.6, 0.6, 0.6)),
               SceneObject(mesh="cube", material="blue", translate=(0.7, 0.0, 0.0), scale=(0.4, 0.4, 0.4),
                           rotate=(30.0, 1.0, 1.0, 0.0)))
    base = Scene(camera=Camera(eye=(0.3, 1.0, 4.0)), lights=lights, materials=materials, objects=objects)
    color = ("color",)
    variants = [(scene, color) for scene in orbit(base, 3, 20.0)]
    brighter = (dataclasses.replace(lights[0], diffuse=(1.0, 0.9, 0.5)), lights[1])
    shinier = (dataclasses.replace(lights[0], specular=(0.4, 1.0, 0.2)), lights[1])
    glowing = Material(diffuse=(0.8, 0.2, 0.1), specular=(0.9, 0.1, 0.5), emissive=(0.1, 0.0, 0.2))
    variants += [
        (dataclasses.replace(base, lights=brighter), color),
        (dataclasses.replace(base, lights=shinier), color),        # ks Ls, formed on the CPU (colour_products)
        (dataclasses.replace(base, materials={**materials, "red": Material(diffuse=(0.2, 0.8, 0.1))}), color),
        (dataclasses.replace(base, materials={**materials, "red": glowing}), color),   # ke + ka Ga and ks Ls
        (dataclasses.replace(base, ambient=(0.3, 0.1, 0.1)), color),
        (dataclasses.replace(base, lighting="blinn"), color),
        (dataclasses.replace(base, objects=objects[::-1]), ("color", "object_id")),
        (base, ("color", "normal", "object_id")),
    ]
    return variants


def test_draw_memos_match_fresh_renders(gl_factory, backend):
    """One Renderer through the memo variants in a shuffled order, each three times, equals a
    fresh Renderer per variant byte for byte, in every output; and the memos were used."""
    variants = memo_variants()
    truth = []
    for scene, outputs in variants:
        with gl_factory.new_renderer(backend, WIDTH, HEIGHT) as fresh:
            truth.append(fresh.render(scene, outputs=outputs))
    shared = gl_factory.new_renderer(backend, WIDTH, HEIGHT)
    hits = []
    memos = shared.backend._draw_memos

    class Counting(type(memos)):
        def get(self, key, default=None):
            found = super().get(key, default)
            hits.append(found is not None)
            return found

    shared.backend._draw_memos = Counting()
    order = list(range(len(variants))) * 3
    random.Random(5).shuffle(order)
    differing = []
    for i in order:
        scene, outputs = variants[i]
        frame = shared.render(scene, outputs=outputs)
        for name in outputs:
            if not np.array_equal(getattr(frame, name), getattr(truth[i], name)):
                differing.append((i, name))
    assert differing == [], f"outputs that differ from a fresh render: {sorted(set(differing))}"
    assert sum(hits) >= 10 and not all(hits), (sum(hits), len(hits))
    assert all(frame.color[..., :3].max() > 0 for frame in truth)


def test_draw_memos_drop_the_vertex_arrays_of_evicted_meshes(gl_factory, backend):
    """More meshes than GPU_MESH_CAPACITY seen from two cameras in turn: each frame evicts
    buffers the memos' vertex arrays read; the frames still equal fresh renders."""
    scene = more_meshes_than_the_gpu_keeps()
    views = orbit(scene, 2, 3.0)
    truth = []
    for view in views:
        with gl_factory.new_renderer(backend, WIDTH, HEIGHT) as fresh:
            truth.append(fresh.render(view).color)
    shared = gl_factory.new_renderer(backend, WIDTH, HEIGHT)
    for k in range(4):
        assert np.array_equal(shared.render(views[k % 2]).color, truth[k % 2]), k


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
            assert ours.mesh.key == theirs.mesh.key and ours.material == theirs.material
            assert ours.mvp.tobytes() == theirs.mvp.tobytes()
        return renderer._last[3]

    first = plan_after(base)
    assert plan_after(moved) is first                        # the camera moved: kept
    assert plan_after(recoloured) is not first               # a material changed: planned anew
    assert plan_after(dataclasses.replace(recoloured, objects=recoloured.objects[:2])) is not first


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


def test_clip_rows_are_the_bits_of_the_point_rows_product():
    """culling.clip_rows multiplies (4, 3) by points as rows (3, M): the same bits as the
    points (M, 3) times the matrix's transpose, which the culling was first written with."""
    rng = np.random.default_rng(31)
    for _ in range(2000):
        points = rng.standard_normal((int(rng.integers(1, 600)), 3)) * np.exp(rng.uniform(-20, 20))
        mvp = rng.standard_normal((4, 4)) * np.exp(rng.uniform(-5, 5, (4, 4)))
        rows = clip_rows(np.ascontiguousarray(points.T), mvp)
        assert rows.T.tobytes() == np.ascontiguousarray(points @ mvp[:, :3].T + mvp[:, 3]).tobytes()


def test_box_culling_in_floats_matches_the_array_test():
    """box_outside_clip (Python floats, for an object's 8 box corners) against outside_frustum,
    infinities and NaNs included."""
    rng = np.random.default_rng(32)
    for _ in range(3000):
        points = rng.standard_normal((8, 3)) * 3 + rng.standard_normal(3) * 4
        mvp = rng.standard_normal((4, 4))
        if rng.random() < 0.2:
            points.flat[rng.integers(points.size, size=2)] = rng.choice([np.inf, -np.inf, np.nan], 2)
        with np.errstate(invalid="ignore", over="ignore"):
            clip = points @ mvp[:, :3].T + mvp[:, 3]
            for reverse_z in (False, True):
                assert box_outside_clip(clip.tolist(), reverse_z) == bool(outside_frustum(points, mvp, reverse_z))


def test_a_box_inside_the_view_holds_no_point_set_outside_it():
    """box_inside_clip (a Bezier object's patches skip their test) is sound: where it holds, no
    set of points in the box, corners and faces included, is outside one plane by outside_frustum;
    for random matrices (perspective-like and affine), boxes at every scale and both depth
    ranges. Boxes just inside a plane by less than rounding are not taken to be inside, and both
    answers occur."""
    rng = np.random.default_rng(43)
    answers = set()
    for k in range(4000):
        scale = np.exp(rng.uniform(-20, 20))
        low = rng.standard_normal(3) * scale
        bounds = np.stack([low, low + rng.uniform(0.01, 2, 3) * scale])
        corners = box_corners(bounds)
        mvp = rng.standard_normal((4, 4)) / scale
        mvp[3] = [0.0, 0.0, 0.0, 1.0] if k % 2 else mvp[3]          # affine (ortho-like) or projective
        if k % 3 == 0:                                                 # move the box near the view's centre
            mvp[:3, 3] -= (corners @ mvp[:3, :3].T).mean(axis=0)
            mvp[3, 3] += 1.5 * np.abs(corners @ mvp[:3, :3].T).max() + abs(float((corners @ mvp[3, :3]).min()))
        # the corners, the face centres and random points of the box, in sets of 16 (a patch's size)
        t = rng.random((14 * 16, 3))
        t[:8 * 16:16] = corners - bounds[0]
        t[:8 * 16:16] /= bounds[1] - bounds[0]
        points = bounds[0] + t * (bounds[1] - bounds[0])
        extent = np.abs(bounds).max(axis=0).tolist()
        for reverse_z in (False, True):
            clip = (corners @ mvp[:, :3].T + mvp[:, 3]).tolist()
            inside = box_inside_clip(clip, extent, mvp.tolist(), reverse_z)
            answers.add(inside)
            if inside:
                assert not outside_frustum(points.reshape(-1, 16, 3), mvp, reverse_z).any()
                assert not outside_frustum(corners[:, None, :], mvp, reverse_z).any()
    assert answers == {True, False}
    # A box touching the x plane to within rounding is not inside; well within, it is.
    corners = box_corners(np.array([[-1.0, -0.5, -0.5], [1.0, 0.5, 0.5]]))
    for margin, expected in ((0.0, False), (1e-15, False), (1e-6, True)):
        mvp = np.diag([1.0 - margin, 1.0, 1.0, 1.0])
        clip = (corners @ mvp[:, :3].T + mvp[:, 3]).tolist()
        assert box_inside_clip(clip, [1.0, 0.5, 0.5], mvp.tolist(), False) is expected


def test_a_bezier_object_well_in_view_is_the_mesh_of_every_patch_test(monkeypatch):
    """bezier_mesh with the box test (patches in view untested) gives the mesh it gives with the
    patch test alone, for cameras around the teapot, near and far, in, partly in and out of view."""
    from renderer import bezier_objects

    obj = load_scene(scenes_dir() / "teapot.toml").objects[0]
    box_test = bezier_objects.box_inside_clip
    answers, caches = [], (MeshCache(), MeshCache())           # one per way: grids shared between cameras
    rng = np.random.default_rng(44)
    for _ in range(80):
        camera = Camera(eye=tuple(float(v) for v in rng.standard_normal(3) * rng.uniform(3, 40)),
                        target=tuple(float(v) for v in rng.standard_normal(3) * 2), fovy=float(rng.uniform(10, 90)))
        model_view = transforms.look_at(camera.eye, camera.target, camera.up) @ prepare.model_matrix(obj)
        projection = prepare.projection_matrix(camera, WIDTH, HEIGHT)
        meshes = []
        for test, cache in ((lambda *a: answers.append(box_test(*a)) or answers[-1], caches[0]),
                            (lambda *a: False, caches[1])):
            monkeypatch.setattr(bezier_objects, "box_inside_clip", test)
            meshes.append(bezier_objects.bezier_mesh(obj, "objects[0]", cache, model_view, projection,
                                                     WIDTH, HEIGHT))
        got, expected = meshes
        assert (got is None) == (expected is None)
        if got is not None:
            assert got.key == expected.key and got.indices.tobytes() == expected.indices.tobytes()
    assert True in answers and False in answers


def test_smallest_pixel_tolerance_is_the_minimum_of_the_patches_bit_for_bit():
    """smallest_tolerance_from_pixels (one minimum over every control point's w) equals the
    smallest of patch_tolerances_from_pixels, bit for bit, for perspective, reverse-Z, frustum
    and ortho lenses, any pose and scale, any image size and pixel tolerance."""
    from renderer.bezier import teapot_patches
    from renderer.tessellate import patch_tolerances_from_pixels, smallest_tolerance_from_pixels

    patches = teapot_patches()
    points_t = np.ascontiguousarray(patches.reshape(-1, 3).T)
    rng = np.random.default_rng(33)
    for k in range(1500):
        eye = rng.standard_normal(3) * math.exp(rng.uniform(-3, 5))
        view = transforms.look_at(eye, rng.standard_normal(3), (0.0, 1.0, 0.0))
        model = (transforms.rotate(rng.uniform(0, 360), rng.standard_normal(3))
                 @ transforms.scale(np.exp(rng.uniform(-5, 5, 3))))
        lens = k % 4
        if lens < 2:
            projection = transforms.perspective(rng.uniform(5, 120), rng.uniform(0.3, 3),
                                                math.exp(rng.uniform(-6, 0)), 100.0, reverse_z=lens == 1)
        elif lens == 2:
            projection = transforms.frustum(-1.0, 1.5, -0.5, 1.0, 0.2, 30.0)
        else:
            projection = transforms.ortho(-2.0, 2.0, -1.5, 1.5, 0.1, 50.0)
        width, height = (int(v) for v in rng.integers(1, 4000, 2))
        tolerance_px = math.exp(rng.uniform(-4, 2))
        expected = patch_tolerances_from_pixels(patches, view @ model, projection, width, height, tolerance_px).min()
        got = smallest_tolerance_from_pixels(patches, view @ model, projection, width, height, tolerance_px)
        assert np.float64(got).tobytes() == np.float64(expected).tobytes()
        # with the control points as rows kept (bezier_objects keeps them per patch set)
        kept = smallest_tolerance_from_pixels(patches, view @ model, projection, width, height, tolerance_px,
                                              points_t)
        assert np.float64(kept).tobytes() == np.float64(expected).tobytes()
        mvp = projection @ view @ model
        assert np.array_equal(visible_patches(patches, mvp, lens == 1, points_t),
                              visible_patches(patches, mvp, lens == 1))


def test_the_kept_up_vector_keeps_the_sign_of_zero():
    """look_at keeps each up vector's unit by its bits: (0, 1, -0.0) and (0, 1, 0.0) in either
    order give the bits the NumPy formula gives each."""
    eye, target = (1.0, 2.0, 3.0), (0.0, 0.0, 0.0)
    for ups in (((0.0, 1.0, -0.0), (0.0, 1.0, 0.0)), ((0.0, 1.0, 0.0), (0.0, 1.0, -0.0))):
        transforms._UP_UNITS.clear()
        for up in ups + ups:
            assert transforms.look_at_finite(eye, target, up).tobytes() == numpy_look_at(eye, target, up).tobytes()


def replay_variants() -> list[tuple[Scene, tuple, bool]]:
    """(scene, outputs, may replay): frames a GLBackend may draw again as they were (one or
    several opaque draws of their own programs, textures, extra outputs, reverse-Z) and frames
    it must set up again (a transparent draw, draws of one program, different culling)."""
    lights = (Light(type="point", position=(2.0, 3.0, 4.0), specular=(1.0, 1.0, 1.0)),)
    checker = np.kron((np.indices((4, 4)).sum(0) % 2)[..., None] * np.array([200, 30, 30, 255]),
                      np.ones((1, 1, 1))).astype(np.uint8)
    checker[..., 3] = 255
    floor = Mesh([[-2, -1, 2], [2, -1, 2], [2, -1, -2], [-2, -1, -2]], [[0, 1, 2], [0, 2, 3]],
                 normals=np.tile([0.0, 1.0, 0.0], (4, 1)), uvs=[[0, 0], [2, 0], [2, 2], [0, 2]])
    materials = {"red": Material(diffuse=(0.8, 0.2, 0.1), specular=(0.5, 0.5, 0.5)),
                 "blue": Material(diffuse=(0.1, 0.3, 0.9)), "glass": Material(diffuse=(0.2, 0.5, 0.9), alpha=0.5),
                 "tiles": Material(texture=checker, diffuse=(1.0, 1.0, 1.0))}
    sphere = SceneObject(mesh="sphere", material="red", translate=(-0.6, 0.0, 0.0), scale=(0.6, 0.6, 0.6))
    cube = SceneObject(mesh="cube", material="blue", translate=(0.7, 0.0, 0.0), scale=(0.4, 0.4, 0.4),
                       rotate=(30.0, 1.0, 1.0, 0.0), shading="flat")
    camera = Camera(eye=(0.3, 1.0, 4.0))
    scene = lambda *objects, **options: Scene(camera=options.get("camera", camera), lights=lights,
                                              materials=materials, objects=objects)
    color = ("color",)
    return [
        (scene(sphere), color, True),
        (scene(sphere, cube), ("color", "normal", "object_id", "linear_depth"), True),
        (scene(SceneObject(mesh=floor, material="tiles")), ("color", "depth"), True),
        (scene(sphere, cube, camera=Camera(eye=(0.3, 1.0, 4.0), reverse_z=True)), ("color", "depth"), True),
        (scene(sphere, dataclasses.replace(cube, material="glass", shading="phong")), color, False),
        (scene(sphere, dataclasses.replace(sphere, translate=(0.8, 0.0, 0.0))), color, False),   # one program
        # A two-sided quad and a mirrored sphere: winding and culling differ between the draws.
        (scene(SceneObject(mesh=floor, material="blue", two_sided=True, rotate=(60.0, 1.0, 0.0, 0.0)),
               dataclasses.replace(sphere, scale=(-0.6, 0.6, 0.6))), color, False),
    ]


def test_frames_drawn_again_as_they_were_match_fresh_renders(gl_factory, backend):
    """A GLBackend draws the frame it drew last again with its clear, draw calls and read-back
    alone (the replay) where nothing else needs setting; in a shuffled order with repeats, every
    output of every frame equals a fresh Renderer's byte for byte, the replay was taken for the
    frames that allow it and never for the others."""
    variants = replay_variants()
    truth = []
    for scene, outputs, _ in variants:
        with gl_factory.new_renderer(backend, WIDTH, HEIGHT) as fresh:
            truth.append(fresh.render(scene, outputs=outputs))
    shared = gl_factory.new_renderer(backend, WIDTH, HEIGHT)
    replayed = []
    original = shared.backend._replay_frame

    def counting(replay, meanwhile):
        replayed.append(replay.prepared)
        return original(replay, meanwhile)

    shared.backend._replay_frame = counting
    runs = [[i] * (2 + i % 2) for i in range(len(variants))] + [[i] for i in range(len(variants))] * 2
    random.Random(8).shuffle(runs)
    order = [i for run in runs for i in run]     # every frame drawn again at once, and in between others
    differing, prepared_of = [], {}
    for i in order:
        scene, outputs, _ = variants[i]
        before = len(replayed)
        frame = shared.render(scene, outputs=outputs)
        prepared_of.setdefault(i, set()).update(replayed[before:])
        differing += [(i, name) for name in outputs if not np.array_equal(getattr(frame, name), getattr(truth[i], name))]
    assert differing == [], f"outputs that differ from a fresh render: {sorted(set(differing))}"
    for i, (_, _, may_replay) in enumerate(variants):
        repeats = sum(1 for a, b in zip(order, order[1:]) if a == b == i)
        assert (len(prepared_of.get(i, ())) > 0) == (may_replay and repeats > 0), (i, may_replay, repeats)
    assert all(frame.color[..., :3].max() > 0 for frame in truth)


def test_a_frame_with_more_textures_than_the_gpu_keeps_is_set_up_again(gl_factory, backend):
    """More textured draws in one frame than GPU_TEXTURE_CAPACITY: uploading the last ones
    releases the first, so the frame is never replayed; drawing it again equals a fresh render."""
    from renderer.gl import GPU_TEXTURE_CAPACITY

    count = GPU_TEXTURE_CAPACITY + 2
    quad = Mesh([[-0.5, -0.5, 0], [0.5, -0.5, 0], [0.5, 0.5, 0], [-0.5, 0.5, 0]], [[0, 1, 2], [0, 2, 3]],
                normals=np.tile([0.0, 0.0, 1.0], (4, 1)), uvs=[[0, 0], [1, 0], [1, 1], [0, 1]])
    materials = {f"t{k}": Material(texture=np.full((2, 2, 4), (10 * k, 255 - 10 * k, 128, 255), np.uint8),
                                   diffuse=(1.0, 1.0, 1.0)) for k in range(count)}
    objects = tuple(SceneObject(mesh=quad, material=f"t{k}", translate=(-2.0 + 0.25 * k, 0.0, -0.01 * k),
                                scale=(0.3, 0.3, 0.3)) for k in range(count))
    scene = Scene(camera=Camera(eye=(0.0, 0.0, 4.0)), lights=(Light(type="point", position=(0.0, 0.0, 5.0)),),
                  materials=materials, objects=objects)
    with gl_factory.new_renderer(backend, WIDTH, HEIGHT) as fresh:
        expected = fresh.render(scene).color
    again = gl_factory.new_renderer(backend, WIDTH, HEIGHT)
    frames = [again.render(scene).color for _ in range(3)]
    assert again.backend._replay is None
    assert len(np.unique(expected.reshape(-1, 4), axis=0)) > count
    assert all(np.array_equal(frame, expected) for frame in frames)


def test_msaa_frames_are_set_up_again_and_match_fresh_renders(gl_factory, backend):
    """With MSAA the resolve sets state of its own after the draws, so a frame drawn again takes
    the full path (no replay); every output still equals a fresh MSAA Renderer's."""
    scene, outputs, _ = replay_variants()[1]
    with gl_factory.new_renderer(backend, WIDTH, HEIGHT, samples=4) as fresh:
        expected = fresh.render(scene, outputs=outputs)
    shared = gl_factory.new_renderer(backend, WIDTH, HEIGHT, samples=4)
    for _ in range(3):
        frame = shared.render(scene, outputs=outputs)
        assert shared.backend._replay is None
        for name in outputs:
            np.testing.assert_array_equal(getattr(frame, name), getattr(expected, name))


def test_a_bezier_mesh_key_stands_for_its_content():
    """A tessellated Bezier mesh is keyed by its patches and matched grid instead of a hash of
    its arrays: over cameras and image sizes that choose several grids, one key always comes
    with the same arrays, and another grid with another key."""
    from renderer.mesh import Mesh as GpuMesh

    teapot = load_scene(scenes_dir() / "teapot.toml")
    content_of: dict[str, tuple] = {}
    for k, view in enumerate(orbit(teapot, 6, 40.0)):
        for width, height in ((64, 48), (320, 240), (1280, 960)):
            mesh = prepare_frame(view, width, height, cache=MeshCache()).draws[0].mesh
            assert mesh.key.startswith("bezier-")
            arrays = tuple(a.tobytes() for a in (mesh.positions, mesh.normals, mesh.indices))
            assert content_of.setdefault(mesh.key, arrays) == arrays
            assert GpuMesh(mesh.positions, mesh.normals, mesh.indices).key not in content_of
    assert len(content_of) >= 3
    assert len(set(content_of.values())) == len(content_of)


def test_bounds_along_rows_equal_the_first_axis_reduction():
    from renderer.mesh import bounds_of

    rng = np.random.default_rng(35)
    for n in (1, 2, 3, 7, 100, 4099):
        for dtype in (np.float32, np.float64):
            points = (rng.standard_normal((n, 3)) * np.exp(rng.uniform(-30, 30, (n, 3)))).astype(dtype)
            expected = np.stack([points.min(0), points.max(0)])
            assert bounds_of(points).dtype == expected.dtype
            assert np.array_equal(bounds_of(points), expected)
            points[rng.integers(n)] = (np.nan, -0.0, np.inf)
            assert np.array_equal(bounds_of(points), np.stack([points.min(0), points.max(0)]), equal_nan=True)

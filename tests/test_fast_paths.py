"""The per-frame fast paths give NumPy's bits: matrices converted together (to_gl_each), the
Python-float look_at and culling tests, the inverse without checks, the normal matrix and
mirroring from the planned model, bounds along rows, the pixel tolerance's one minimum, and the
uniform blocks' bytes (renderer.uniforms) against NumPy's one conversion per value, at the
offsets the driver gives each member."""
from __future__ import annotations

import ctypes
import math
import re

import numpy as np
import pytest

from renderer import lights, prepare, transforms, uniforms
from renderer.culling import (box_corners, box_inside_clip, box_outside_clip, clip_rows, outside_frustum,
                              visible_patches)
from renderer.prepare import MeshCache, prepare_frame
from renderer.resources import scenes_dir
from renderer.scene import Camera, Scene, SceneObject, load_scene

WIDTH, HEIGHT = 96, 72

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


def test_normal_matrix_and_mirroring_from_the_planned_model_equal_the_plain_ones():
    """prepare_frame takes the SVD check and the determinant's sign from the planned model matrix:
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


# --- the uniform blocks ---------------------------------------------------------------------------

def std140_bytes(kind: str, values) -> bytes:
    """NumPy's bytes of one block member, each value converted on its own, laid out by std140:
    a mat3's columns and each array element padded to 16 bytes."""
    if kind in ("mat4", "mat3"):
        columns = np.ascontiguousarray(np.asarray(values, float).T, dtype=np.float32)
        return b"".join(column.tobytes() + (b"\0" * 4 if kind == "mat3" else b"") for column in columns)
    dtype = "i4" if kind == "int" else "f4"
    array = np.asarray(values, dtype=dtype)
    if array.ndim == 0 or (kind == "vec3" and array.ndim == 1):      # one value
        return array.tobytes()
    return b"".join(element.tobytes().ljust(16, b"\0") for element in array)


def expected_members(prepared, draw) -> dict[str, tuple[str, object]]:
    """Every member of the Frame and Draw blocks: (type, value), from the prepared frame's float64
    numbers; the colour products in float32 (each operand rounded once, one product rounding)."""
    lights_, material = prepared.lights, draw.material
    f32 = lambda v: np.asarray(v, dtype=np.float32)                        # noqa: E731
    members = {"u_projection": ("mat4", prepared.projection), "u_view_rotation": ("mat3", prepared.view[:3, :3]),
               "u_global_ambient": ("vec3", prepared.global_ambient), "u_mvp": ("mat4", draw.mvp),
               "u_model_view": ("mat4", draw.model_view), "u_normal_matrix": ("mat3", draw.normal_matrix),
               "u_world_normal_matrix": ("mat3", draw.world_normal_matrix), "u_ka": ("vec3", material.ambient),
               "u_shininess": ("float", material.shininess), "u_kd": ("vec3", material.diffuse),
               "u_alpha": ("float", material.alpha), "u_ke": ("vec3", material.emissive),
               "u_object_id": ("int", draw.object_index + 1),
               "u_ambient_emissive": ("vec3", [float32_sum(e, float32_product(a, g)) for e, a, g
                                               in zip(material.emissive, material.ambient, prepared.global_ambient)])}
    if lights_:
        members.update({f"u_light_{field}": (kind, [getattr(light, field) for light in lights_])
                        for field, kind in (("position", "vec3"), ("axis", "vec3"), ("kind", "int"),
                                            ("ambient", "vec3"), ("diffuse", "vec3"), ("attenuation", "vec3"),
                                            ("cos_cutoff", "float"), ("exponent", "float"))})
        for name, k, field in (("u_diffuse_product", material.diffuse, "diffuse"),
                               ("u_specular_product", material.specular, "specular")):
            members[name] = ("vec3", f32([[float32_product(a, b) for a, b in zip(k, getattr(light, field))]
                                          for light in lights_]))
    return members


def packed_blocks(prepared, draw) -> tuple[bytes, dict, bytes, dict]:
    """(Frame block bytes, offsets, Draw block bytes, offsets) as a GLBackend packs them."""
    count = len(prepared.lights)
    frame_camera, frame_rest, draw_camera, draw_rest = (uniforms.layout(part, count) for part in (
        uniforms.FRAME_CAMERA, uniforms.FRAME_REST, uniforms.DRAW_CAMERA, uniforms.DRAW_REST))
    frame = uniforms.frame_camera(prepared, frame_camera) + uniforms.frame_rest(prepared, frame_rest)
    block = uniforms.draw_camera(draw, draw_camera) + uniforms.draw_rest(prepared, draw, draw_rest)
    shift = lambda part, size: {name: offset + size for name, offset in part.offsets.items()}   # noqa: E731
    return (frame, {**frame_camera.offsets, **shift(frame_rest, frame_camera.struct.size)},
            block, {**draw_camera.offsets, **shift(draw_rest, draw_camera.struct.size)})


def random_lights(rng, count: int) -> tuple:
    kinds = list(lights.LIGHT_KINDS.values())
    vector = lambda: rng.standard_normal(3) * np.exp(rng.uniform(-40, 40, 3))   # noqa: E731
    return tuple(lights.EyeLight(kind=kinds[int(rng.integers(len(kinds)))].number, position=vector(), axis=vector(),
                                 ambient=rng.random(3), diffuse=rng.random(3), specular=rng.random(3),
                                 attenuation=vector(), cos_cutoff=float(rng.uniform(-1, 1)),
                                 exponent=float(rng.uniform(0, 128))) for _ in range(count))


def test_block_bytes_are_numpys_one_conversion_each():
    """Each member of the packed blocks, at its offset, holds NumPy's float32 (int32) bytes of
    its value, for the shipped and varied scenes and for random lights of every kind (0 to 8)."""
    import dataclasses

    rng = np.random.default_rng(42)
    frames = [prepare_frame(load_scene(path), WIDTH, HEIGHT) for path in sorted(scenes_dir().glob("*.toml"))]
    sphere = prepare_frame(Scene(camera=Camera(eye=(0.3, 1.0, 4.0)), objects=(SceneObject(mesh="sphere"),)),
                           WIDTH, HEIGHT)
    frames += [dataclasses.replace(sphere, lights=random_lights(rng, count)) for count in range(lights.MAX_LIGHTS + 1)]
    checked = 0
    for prepared in frames:
        for draw in prepared.draws:
            frame, frame_offsets, block, draw_offsets = packed_blocks(prepared, draw)
            for name, (kind, value) in expected_members(prepared, draw).items():
                data, offset = (frame, frame_offsets[name]) if name in frame_offsets else (block, draw_offsets[name])
                expected = std140_bytes(kind, value)
                assert data[offset:offset + len(expected)] == expected, name
                checked += 1
    assert checked > 200


def float32_product(a: float, b: float) -> float:
    """The float32 product of a and b rounded to float32 first: their float64 product is exact
    (24 + 24 significant bits), so one rounding to float32 is the correctly rounded product."""
    return float(np.float32(float(np.float32(a)) * float(np.float32(b))))


def float32_sum(a: float, b: float) -> float:
    """The float32 sum of a and b rounded to float32 first."""
    return float(np.float32(a) + np.float32(b))


_GL_UNIFORM_OFFSET, _GL_INVALID_INDEX = 0x8A3B, 0xFFFFFFFF


@pytest.mark.parametrize("count", [0, 1, 3, lights.MAX_LIGHTS])
def test_block_offsets_and_sizes_are_the_drivers(backend, gl_factory, count):
    """uniforms.layout's offset of every member and each block's size against what the driver
    reports for the compiled shaders (glGetActiveUniformsiv, GL_UNIFORM_OFFSET)."""
    from renderer.shaders import expand

    gl = gl_factory.context(backend)
    defines = {"SHADING_PHONG": True, "NUM_LIGHTS": count, "OUT_NORMAL": 1, "OUT_OBJECT_ID": 2}
    program = gl.ctx.program(vertex_shader=expand("mesh.vert", defines)[0],
                             fragment_shader=expand("mesh.frag", defines)[0])
    indices_of = ctypes.CFUNCTYPE(None, ctypes.c_uint, ctypes.c_int, ctypes.POINTER(ctypes.c_char_p),
                                  ctypes.POINTER(ctypes.c_uint))(gl.proc_address("glGetUniformIndices"))
    active = ctypes.CFUNCTYPE(None, ctypes.c_uint, ctypes.c_int, ctypes.POINTER(ctypes.c_uint), ctypes.c_uint,
                              ctypes.POINTER(ctypes.c_int))(gl.proc_address("glGetActiveUniformsiv"))
    for block, parts in (("Frame", (uniforms.FRAME_CAMERA, uniforms.FRAME_REST)),
                         ("Draw", (uniforms.DRAW_CAMERA, uniforms.DRAW_REST))):
        camera, rest = (uniforms.layout(part, count) for part in parts)
        ours = {**camera.offsets, **{name: offset + camera.struct.size for name, offset in rest.offsets.items()}}
        names = [name + ("[0]" if any(n == name and array for n, _, array in parts[0] + parts[1]) else "")
                 for name in ours]
        index = (ctypes.c_uint * len(names))()
        indices_of(program.glo, len(names), (ctypes.c_char_p * len(names))(*[n.encode() for n in names]), index)
        assert _GL_INVALID_INDEX not in list(index), (block, names)
        offsets = (ctypes.c_int * len(names))()
        active(program.glo, len(names), index, _GL_UNIFORM_OFFSET, offsets)
        assert dict(zip(ours, offsets)) == ours, block
        assert program[block].size == camera.struct.size + rest.struct.size

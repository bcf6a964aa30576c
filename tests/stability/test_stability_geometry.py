"""Geometry and lighting at the edges: zero-area triangles, degenerate normals, duplicated
vertices, a light on the surface, shininess 0 and 1e4, attenuation that reaches zero,
colours above 1, huge and tiny scales, far lights. Each case equals the NumPy reference and,
where one exists, a closed form; invalid input is a SceneError naming the field."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from renderer import mesh as meshes
from renderer import mesh_files
from renderer import reference, shading
from renderer.compare import compare
from renderer.errors import SceneError
from renderer.prepare import model_matrix, prepare_frame
from renderer.scene import Scene
from renderer.shading import to_unorm8

DEPTH = ("color", "depth")   # the outputs of a frame with depth

HEAD_ON = dict(type="directional", direction=[0.0, 0.0, -1.0])   # towards -z: lights a +z face


def facing_plane(**obj) -> dict:
    """The built-in plane turned to face a camera on +z (normal +z), 2 x 2 units."""
    return dict(dict(mesh="plane", rotate=[90.0, 1.0, 0.0, 0.0]), **obj)


def base_scene(objects, lights=(HEAD_ON,), materials=None, **top) -> dict:
    scene = dict(camera=dict(eye=[0.0, 0.0, 4.0], target=[0.0, 0.0, 0.0]),
                 lights=list(lights), objects=list(objects), **top)
    if materials:
        scene["materials"] = materials
    return scene


def write_obj(path, vertices, faces, normals=None) -> str:
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in vertices]
    if normals is not None:
        lines += [f"vn {x!r} {y!r} {z!r}" for x, y, z in normals]
        lines += ["f " + " ".join(f"{i + 1}//{i + 1}" for i in f) for f in faces]
    else:
        lines += ["f " + " ".join(str(i + 1) for i in f) for f in faces]
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def covered(frame) -> np.ndarray:
    return np.any(frame.color[..., :3] != 0, axis=2)


# --------------------------------------------------------------------------- meshes

QUAD = [(-1.0, -1.0, 0.0), (1.0, -1.0, 0.0), (1.0, 1.0, 0.0), (-1.0, 1.0, 0.0)]


def test_zero_area_triangles(stress, stability_case, tmp_path):
    case = stability_case("geometry: zero-area triangles (collinear, repeated vertex, all equal)",
                          "no fragments from them: image = the quad without them; = reference")
    extra = [(0.0, 0.0, 0.0), (0.5, 0.5, 0.0)]
    faces = [(0, 1, 2), (0, 2, 3)]
    degenerate = [(0, 4, 2), (1, 1, 3), (4, 4, 4), (4, 5, 2)]       # collinear along the diagonal
    clean = write_obj(tmp_path / "clean.obj", QUAD, faces)
    dirty = write_obj(tmp_path / "dirty.obj", QUAD + extra, faces + degenerate)
    for shade_mode in ("phong", "gouraud", "flat"):
        frame, ref, report = stress.against_reference(
            base_scene([dict(mesh=dirty, shading=shade_mode)], lights=[dict(type="point", position=[0.5, 0.8, 2.0])]))
        assert report.passed, (shade_mode, str(report))
        expected = stress.gpu(base_scene([dict(mesh=clean, shading=shade_mode)],
                                         lights=[dict(type="point", position=[0.5, 0.8, 2.0])]))
        assert np.array_equal(frame.color, expected.color), shade_mode
    case.observed = "phong, gouraud, flat: bit-identical to the clean quad, = reference"


def test_duplicated_vertices(stress, stability_case, tmp_path):
    case = stability_case("geometry: duplicated vertices (unwelded quad, unused copies)",
                          "no cracks: coverage and colour = the welded quad; = reference")
    welded = write_obj(tmp_path / "welded.obj", QUAD, [(0, 1, 2), (0, 2, 3)])
    # Each triangle with its own copies of the shared diagonal, plus two unused duplicates.
    unwelded = write_obj(tmp_path / "unwelded.obj",
                         [QUAD[0], QUAD[1], QUAD[2], QUAD[0], QUAD[2], QUAD[3], QUAD[1], QUAD[1]],
                         [(0, 1, 2), (3, 4, 5)])
    light = [dict(type="point", position=[0.3, -0.4, 1.5], attenuation=[1.0, 0.3, 0.2])]
    for shade_mode in ("phong", "gouraud"):
        frame, _, report = stress.against_reference(base_scene([dict(mesh=unwelded, shading=shade_mode)], light))
        assert report.passed, str(report)
        expected = stress.gpu(base_scene([dict(mesh=welded, shading=shade_mode)], light))
        same = compare(frame.color, expected.color)         # no mask: a crack would show anywhere
        assert same.passed and same.n_coverage_diff == 0, str(same)
    case.observed = f"coverage diffs 0, max diff {max(same.max_abs_error)}"


def test_zero_normals_in_a_mesh_file(stress, stability_case, tmp_path):
    case = stability_case("geometry: zero normal vectors in an OBJ (vn 0 0 0)",
                          "finite; = reference; zero normals light as the zero vector (ambient "
                          "only) or are replaced by the Gouraud average")
    path = write_obj(tmp_path / "zero.obj", QUAD, [(0, 1, 2), (0, 2, 3)],
                     normals=[(0.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)])
    loaded = mesh_files.load_mesh_file(path)
    assert np.all(np.isfinite(loaded.normals))
    scene = base_scene([dict(mesh=path)], materials=dict(m=dict(ambient=[0.2, 0.2, 0.2])),
                       ambient=[0.5, 0.5, 0.5])
    frame, _, report = stress.against_reference(scene)
    assert report.passed, str(report)
    used = "kept (zero)" if np.any(np.linalg.norm(loaded.normals, axis=1) == 0) else "replaced by vertex_normals"
    case.observed = f"loader: file normals {used}; = reference"


def _with_normals(prepared, normals):
    """The prepared frame with its first draw's vertex normals replaced (render_prepared input)."""
    draw = prepared.draws[0]
    mesh = meshes.MeshArrays(draw.mesh.positions, normals, draw.mesh.indices)
    return dataclasses.replace(prepared, draws=(dataclasses.replace(draw, mesh=mesh),))


@pytest.mark.parametrize("shade_mode", ["phong", "gouraud"])
def test_zero_and_cancelling_normals_reach_the_shader(stress, stability_case, shade_mode):
    """Zero normals, and opposite normals whose interpolation passes through zero, straight into
    the GPU and reference paths (render_prepared): safe_normalize must give 0, never NaN."""
    case = stability_case(f"geometry: zero / cancelling vertex normals into the shader ({shade_mode})",
                          "= reference; where all three normals are 0: ka (Ga + La) exactly")
    scene = base_scene([facing_plane(material="m", shading=shade_mode)],
                       lights=[dict(type="point", position=[0.2, 0.3, 1.0], ambient=[0.1, 0.2, 0.3])],
                       materials=dict(m=dict(ambient=[0.4, 0.6, 0.8], specular=[0.5, 0.5, 0.5])),
                       ambient=[0.5, 0.5, 0.5])
    prepared = prepare_frame(Scene.from_dict(scene), stress.width, stress.height)
    # Plane vertices: 0 (-1, 0, -1), 1 (1, 0, -1), 2 (1, 0, 1), 3 (-1, 0, 1); triangles (3 2 1), (3 1 0).
    # In (3 2 1) the normal 0.37 n3 + ... - n1 passes through zero on a line; the weights are
    # uneven so that line does not run through pixel centres (on it the sign is rounding noise).
    normals = np.array([[0.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.37, 0.0]])
    zeroed = _with_normals(prepared, normals)
    gpu = stress.renderer.render_prepared(zeroed, outputs=DEPTH)
    ref = reference.render_prepared(zeroed, outputs=DEPTH)
    report = compare(gpu.color, ref.color, exclude=ref.edge_mask)
    assert report.passed, str(report)
    all_zero = _with_normals(prepared, np.zeros((4, 3)))
    flat = stress.renderer.render_prepared(all_zero, outputs=DEPTH)
    expected = to_unorm8(np.array([0.4 * 0.6, 0.6 * 0.7, 0.8 * 0.8]))   # ka * (Ga + La)
    inside = covered(flat)
    assert inside.sum() > 100
    assert np.abs(flat.color[inside][:, :3].astype(int) - expected).max() <= 1
    case.observed = f"vs reference max {max(report.max_abs_error)}; all-zero: ambient {expected.tolist()}"


# --------------------------------------------------------------------------- lights

OBLIQUE_PLANE = dict(rotate=[61.3, 1.0, 0.13, 0.05], scale=[1.37, 1.0, 1.21], translate=[0.11, -0.07, 0.03])


@pytest.mark.parametrize("pose", ["facing", "oblique"])
@pytest.mark.parametrize("shade_mode", ["phong", "gouraud", "flat"])
def test_light_exactly_on_the_surface(stress, stability_case, shade_mode, pose):
    """Point lights in the plane: one on an edge, one exactly on vertex 2 (d = 0 there, a > 0).
    l is perpendicular to n everywhere else and undefined (0) at the vertex, so the plane shows
    only its ambient terms. In the oblique pose the float32 eye-space positions of vertex and
    light differ by ~1e-7 (the reference's by ~1e-16): without the relative guard
    (POSITION_REL_EPS) the GPU gave that vertex a random l and Gouraud spread it (155/255 off).
    ks = 0: with the light in the plane the specular gate l.n > 0 is decided by rounding."""
    case = stability_case(f"lighting: point light exactly on the surface, at a vertex ({shade_mode}, {pose})",
                          "finite; = reference; every pixel = ke + ka (Ga + La) (l.n = 0, l = 0 at d = 0)")
    pose_fields = (dict(scale=[1.5, 1.0, 1.5]) if pose == "facing"
                   else dict(OBLIQUE_PLANE))
    obj = dict(dict(mesh="plane", material="m", shading=shade_mode, rotate=[90.0, 1.0, 0.0, 0.0]), **pose_fields)
    scene = dict(camera=dict(eye=[0.0, 0.0, 4.0] if pose == "facing" else [-2.2, 1.1, 3.3],
                             target=[0.0, 0.0, 0.0] if pose == "facing" else [0.05, -0.1, 0.0]),
                 materials=dict(m=dict(ambient=[0.5, 0.5, 0.5], emissive=[0.1, 0.0, 0.0])),
                 ambient=[0.3, 0.3, 0.3], objects=[obj])
    model = model_matrix(Scene.from_dict(scene).objects[0])
    on_edge = (model @ [1.0, 0.0, 0.0, 1.0])[:3]
    vertex = (model @ [1.0, 0.0, 1.0, 1.0])[:3]        # vertex 2 of the plane, in float64
    scene["lights"] = [dict(type="point", position=on_edge.tolist(), ambient=[0.2, 0.2, 0.2],
                            attenuation=[0.5, 0.0, 2.0]),
                       dict(type="point", position=vertex.tolist(), attenuation=[1.0, 0.0, 1.0])]
    frame, _, report = stress.against_reference(scene)
    assert report.passed, str(report)
    inside = covered(frame)
    expected = to_unorm8(np.array([0.1 + 0.5 * (0.3 + 0.2), 0.5 * 0.5, 0.5 * 0.5]))
    err = np.abs(frame.color[inside][:, :3].astype(int) - expected).max()
    assert inside.sum() > 300 and err <= 1, err
    case.observed = f"ambient-only on {int(inside.sum())} px (err {err}); = reference"


@pytest.mark.parametrize("shininess", [0.0, 1e-3, 1e4])
def test_extreme_shininess(stress, stability_case, shininess):
    case = stability_case(f"lighting: shininess {shininess:g}",
                          "= reference; shininess 0: specular adds exactly ks Ls wherever l.n > 0")
    def scene(ks):
        return base_scene([facing_plane(material="m")],
                          lights=[dict(type="point", position=[0.4, 0.3, 1.0])],
                          materials=dict(m=dict(diffuse=[0.3, 0.3, 0.3], specular=[ks] * 3,
                                                shininess=shininess)))
    frame, _, report = stress.against_reference(scene(0.2))
    assert report.passed, str(report)
    if shininess == 0.0:
        # S = max(r.v, 0)^0 = 1 (safe_pow's limit), so the image is the diffuse one + 0.2 * 255.
        plain = stress.gpu(scene(0.0))
        inside = covered(plain)
        added = frame.color[inside][:, :3].astype(int) - plain.color[inside][:, :3]
        assert np.abs(added - 51).max() <= 1, (added.min(), added.max())
        case.observed = f"specular adds {added.min()}..{added.max()} levels (0.2 * 255 = 51)"
    else:
        case.observed = f"vs reference max {max(report.max_abs_error)}"


@pytest.mark.parametrize("attenuation", [[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0],
                                         [1.0, -1.0, 0.0], [1.0, 0.0, -0.01], [-1.0, 2.0, 0.0]])
def test_attenuation_reaching_zero_is_an_error(stability_case, attenuation):
    case = stability_case(f"lighting: attenuation {attenuation} (a + b d + c d^2 = 0 at some d >= 0)",
                          "SceneError naming lights[0].attenuation, no division by zero")
    with pytest.raises(SceneError, match=r"lights\[0\]\.attenuation") as error:
        Scene.from_dict(base_scene([facing_plane()], lights=[dict(type="point", position=[0, 0, 1],
                                                                  attenuation=attenuation)]))
    case.observed = str(error.value)[:90]


@pytest.mark.parametrize("distance", [1e10, 1e20, 1e30])
@pytest.mark.parametrize("attenuation", [[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
def test_far_point_light(stress, stability_case, distance, attenuation):
    """|to_light|^2 overflows float32 beyond 1.8e19: safe_length must keep l and d finite."""
    case = stability_case(f"lighting: point light {distance:g} away, attenuation {attenuation}",
                          "lit like a directional light: kd Ld / a; = reference")
    frame, _, report = stress.against_reference(
        base_scene([facing_plane(material="m")], lights=[dict(type="point", position=[0.0, 0.0, distance],
                                                              attenuation=attenuation)],
                   materials=dict(m=dict(ambient=[0, 0, 0], diffuse=[0.8, 0.8, 0.8]))))
    assert report.passed, str(report)
    expected = to_unorm8(np.array([0.8 / attenuation[0]] * 3))
    inside = covered(frame)
    assert inside.sum() > 500 and np.abs(frame.color[inside][:, :3].astype(int) - expected).max() <= 1
    case.observed = f"colour {frame.color[inside][0, :3].tolist()} (closed form {expected.tolist()})"


@pytest.mark.parametrize("shade_mode", ["phong", "gouraud"])
def test_colours_above_one_are_clamped(stress, stability_case, shade_mode):
    case = stability_case(f"lighting: colours above 1 ({shade_mode})",
                          "each channel = round(255 clip(ke + kd Ld, 0, 1)); = reference")
    scene = base_scene([facing_plane(material="m", shading=shade_mode)],
                       lights=[dict(HEAD_ON, diffuse=[2.0, 0.8, 0.3])],
                       materials=dict(m=dict(ambient=[0, 0, 0], diffuse=[3.0, 0.5, 2.0],
                                             emissive=[0.0, 0.0, 5.0])))
    frame, _, report = stress.against_reference(scene)
    assert report.passed, str(report)
    expected = to_unorm8(np.clip(np.array([0.0, 0.0, 5.0]) + np.array([3.0, 0.5, 2.0]) * [2.0, 0.8, 0.3], 0, 1))
    inside = covered(frame)
    assert np.abs(frame.color[inside][:, :3].astype(int) - expected).max() <= 1
    case.observed = f"colour {expected.tolist()}"


def test_background_above_one_is_an_error(stability_case):
    case = stability_case("scene: background [1.5, 0, 0, 1]", "SceneError naming background")
    with pytest.raises(SceneError, match=r"^background") as error:
        Scene.from_dict(dict(background=[1.5, 0.0, 0.0, 1.0]))
    case.observed = str(error.value)[:90]


def test_no_lights(stress, stability_case):
    case = stability_case("lighting: a scene without lights (in_normal unused by the shader)",
                          "renders ke + ka Ga; = reference")
    frame, _, report = stress.against_reference(dict(
        camera=dict(eye=[0, 0, 4]), ambient=[0.5, 0.5, 0.5], lights=[],
        materials=dict(m=dict(ambient=[0.4, 0.3, 0.8], emissive=[0.2, 0.0, 0.0])),
        objects=[dict(mesh="sphere", material="m")]))
    assert report.passed, str(report)
    inside = covered(frame)
    expected = to_unorm8(np.array([0.2 + 0.2, 0.15, 0.4]))
    assert inside.sum() > 300 and np.abs(frame.color[inside][:, :3].astype(int) - expected).max() <= 1
    case.observed = f"colour {expected.tolist()}"


# --------------------------------------------------------------------------- scales

def scaled_scene(s: float) -> dict:
    """One scene at world scale s: positions, sizes, near/far scaled; attenuation coefficients
    b / s and c / s^2 so the attenuation of every point is the same as at s = 1."""
    return dict(
        camera=dict(eye=[s * 1.0, s * 1.5, s * 4.0], target=[0.0, 0.0, 0.0], near=0.1 * s, far=100.0 * s),
        lights=[dict(type="point", position=[s * 2.0, s * 3.0, s * 2.0], attenuation=[1.0, 0.2 / s, 0.05 / s ** 2])],
        materials=dict(m=dict(diffuse=[0.7, 0.5, 0.3], specular=[0.6, 0.6, 0.6], shininess=20.0)),
        objects=[dict(mesh="sphere", material="m", scale=[s, s, s], translate=[-0.7 * s, 0.0, 0.0]),
                 dict(mesh="cube", shading="gouraud", scale=[0.5 * s, 0.5 * s, 0.5 * s],
                      translate=[1.0 * s, 0.0, 0.0], rotate=[25.0, 1.0, 1.0, 0.0])],
    )


@pytest.mark.parametrize("s", [1e-6, 1e6])
def test_huge_and_tiny_scales(stress, stability_case, s):
    case = stability_case(f"geometry: whole scene at scale {s:g} (camera, light, near/far scaled)",
                          "image = the scene at scale 1 (2/255 off silhouettes); = reference")
    unit = stress.gpu(scaled_scene(1.0))
    mask = stress.reference(scaled_scene(1.0)).edge_mask
    frame, _, report = stress.against_reference(scaled_scene(s))
    assert report.passed, str(report)
    same = compare(frame.color, unit.color, exclude=mask)
    assert same.passed, str(same)
    case.observed = f"max diff to scale 1: {max(same.max_abs_error)}, coverage diffs {same.n_coverage_diff}"


# --------------------------------------------------------------------------- NumPy twin

finite = st.floats(-1e30, 1e30, allow_nan=False, allow_infinity=False)
vectors = st.one_of(hnp.arrays(np.float64, (8, 3), elements=finite),
                    hnp.arrays(np.float64, (8, 3), elements=st.sampled_from([0.0, 1e-30, -1e-300, 1.0, 1e30])))


@pytest.fixture
def twin_case(stability_case):
    case = stability_case("shading twin: hypothesis over normals, positions, lights from 0 to 1e30, "
                          "shininess [0, 1e4], attenuation a > 0",
                          "shade() finite in [0, 1]; safe_normalize unit or zero; safe_pow finite")
    case.examples = 0
    return case


@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(normal=vectors, position=vectors, light_position=hnp.arrays(np.float64, (3,), elements=finite),
       shininess=st.one_of(st.just(0.0), st.floats(0.0, 1e4)),
       att=st.tuples(st.floats(1e-6, 10.0), st.floats(0.0, 10.0), st.floats(0.0, 10.0)),
       blinn=st.booleans())
def test_shading_twin_never_nan(twin_case, normal, position, light_position, shininess, att, blinn):
    material = shading.EyeMaterial(ambient=np.full(3, 0.2), diffuse=np.full(3, 0.7), specular=np.full(3, 0.5),
                                   emissive=np.zeros(3), shininess=shininess, alpha=1.0)
    light = shading.EyeLight(kind=shading.LIGHT_SPOT, position=light_position, axis=np.array([0.0, 0.0, -1.0]),
                             ambient=np.full(3, 0.1), diffuse=np.ones(3), specular=np.ones(3),
                             attenuation=np.array(att), cos_cutoff=0.5, exponent=shininess / 100.0)
    point = dataclasses.replace(light, kind=shading.LIGHT_POINT)
    rgba = shading.shade(position, normal, -position, material, [light, point], np.full(3, 0.1), blinn)
    assert np.all(np.isfinite(rgba)) and rgba.min() >= 0.0 and rgba.max() <= 1.0
    n = shading.safe_normalize(normal)
    lengths = np.linalg.norm(n, axis=1)
    assert np.all(np.isfinite(n)) and np.all((np.abs(lengths - 1.0) < 1e-12) | (lengths == 0.0))
    assert np.all(np.isfinite(shading.safe_pow(n[:, 0], shininess)))     # cosines, as shade() uses
    twin_case.examples += 1
    twin_case.observed = f"{twin_case.examples} examples finite"

"""Projection at the edges: near 1e-6, far 1e9 and inf, reverse-Z, fovy 1e-3..179.9, aspect
1e-3..1e3, look_at with up nearly parallel to the view. Each render is checked against a
closed form (where a camera-facing rectangle lands, its colour, its window depth) and the
NumPy reference; invalid cameras must raise a SceneError naming the field."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from renderer.errors import SceneError
from renderer.prepare import prepare_frame
from renderer.scene import Scene
from renderer.shading import to_unorm8

KD = (0.6, 0.4, 0.2)          # *255 = 153, 102, 51: far from rounding ties
EXPECTED_RGB = to_unorm8(np.array(KD))
SETTINGS = settings(max_examples=100, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])


def rectangle_scene(camera: dict, distance: float, half_ndc=(0.5, 0.4), centre_ndc=(0.1, -0.05),
                    width=64, height=48) -> dict:
    """A camera-facing rectangle at eye distance `distance` that covers NDC
    [cx - hx, cx + hx] x [cy - hy, cy + hy] of a perspective camera at the origin looking
    down -z; lit head-on by a directional light, so every covered pixel has colour kd."""
    fovy = camera.get("fovy", 45.0)
    aspect = camera.get("aspect", width / height)
    t = math.tan(math.radians(fovy) / 2.0)
    sx, sy = distance * t * aspect, distance * t      # eye units per NDC unit at that depth
    cam = dict(eye=[0.0, 0.0, 0.0], target=[0.0, 0.0, -1.0], **camera)
    return dict(
        camera=cam,
        lights=[dict(type="directional", direction=[0.0, 0.0, -1.0])],
        materials=dict(m=dict(ambient=[0, 0, 0], diffuse=list(KD))),
        objects=[dict(mesh="plane", material="m", rotate=[90.0, 1.0, 0.0, 0.0],
                      # y (the plane's normal axis) scaled like x and z: a 1 beside 1e-9
                      # would make the normal matrix (rightly) count as singular.
                      scale=[half_ndc[0] * sx, math.sqrt(half_ndc[0] * sx * half_ndc[1] * sy),
                             half_ndc[1] * sy],
                      translate=[centre_ndc[0] * sx, centre_ndc[1] * sy, -distance])],
    )


def expected_coverage(half_ndc, centre_ndc, width, height):
    """(inside, certain): pixel centres inside the rectangle, and pixels more than 1 px from
    its boundary (where coverage must match exactly). Rows top-down like Frame.color."""
    x = (np.arange(width) + 0.5) / width * 2.0 - 1.0
    y = 1.0 - (np.arange(height) + 0.5) / height * 2.0
    X, Y = np.meshgrid(x, y)
    dx = half_ndc[0] - np.abs(X - centre_ndc[0])      # > 0 inside, in NDC
    dy = half_ndc[1] - np.abs(Y - centre_ndc[1])
    inside = (dx > 0) & (dy > 0)
    px, py = 2.0 / width, 2.0 / height                 # one pixel in NDC
    clearly_inside = (dx > px) & (dy > py)
    clearly_outside = (dx < -px) | (dy < -py)
    return inside, clearly_inside | clearly_outside


def window_depth(distance, near, far, reverse_z):
    """Closed-form window depth of an eye distance for the four perspective mappings."""
    if reverse_z:
        return near / distance if math.isinf(far) else near * (far - distance) / ((far - near) * distance)
    if math.isinf(far):
        return 1.0 - near / distance
    return far * (distance - near) / ((far - near) * distance)


def check_rectangle(stress, camera, distance, half_ndc=(0.5, 0.4), centre_ndc=(0.1, -0.05)):
    """Render, then check coverage, colour and depth against the closed form and the
    reference. Returns a one-line summary of what was measured."""
    scene = rectangle_scene(camera, distance, half_ndc, centre_ndc, stress.width, stress.height)
    gpu, ref, report = stress.against_reference(scene)
    inside, certain = expected_coverage(half_ndc, centre_ndc, stress.width, stress.height)
    covered = np.any(gpu.color[..., :3] != 0, axis=2)
    wrong = (covered != inside) & certain
    assert not wrong.any(), f"{int(wrong.sum())} pixels off the closed-form rectangle"
    interior = inside & certain
    colour_err = np.abs(gpu.color[interior][:, :3].astype(int) - EXPECTED_RGB[:3]).max()
    assert colour_err <= 2, f"interior colour off by {colour_err}"
    d_expected = window_depth(distance, camera["near"], camera["far"], camera.get("reverse_z", False))
    d = gpu.depth[interior].astype(np.float64)
    if camera.get("reverse_z", False):
        rel = np.abs(d / d_expected - 1.0).max()        # float32 depth: relative precision
        assert rel <= 1e-5, f"reverse-Z depth {d.min()}..{d.max()} vs {d_expected} (rel {rel:.2e})"
        depth_note = f"depth rel err {rel:.1e}"
    else:
        err = np.abs(d - d_expected).max()              # 24-bit UNORM: absolute precision
        assert err <= 4e-7, f"depth {d.min()}..{d.max()} vs {d_expected} (err {err:.2e})"
        depth_note = f"depth err {err:.1e}"
    assert report.passed, str(report)
    return f"colour err {colour_err}, {depth_note}, vs reference max {max(report.max_abs_error)}"


# --------------------------------------------------------------------------- fixed extremes

EXTREMES = [
    ("near 1e-6, far 1e9", dict(near=1e-6, far=1e9), 1e-5),
    ("near 1e-6, far inf", dict(near=1e-6, far=math.inf), 1e-5),
    ("near 1e-6, far 1e9, reverse-Z, object at 1e8", dict(near=1e-6, far=1e9, reverse_z=True), 1e8),
    ("near 1e-6, far inf, reverse-Z, object at 1e8", dict(near=1e-6, far=math.inf, reverse_z=True), 1e8),
    ("near 0.1, far inf, reverse-Z", dict(near=0.1, far=math.inf, reverse_z=True), 5.0),
    ("fovy 1e-3", dict(fovy=1e-3, near=1.0, far=1e4), 100.0),
    ("fovy 179.9", dict(fovy=179.9, near=1e-3, far=10.0), 1.0),
    ("fovy 179.9, reverse-Z, far inf", dict(fovy=179.9, near=1e-3, far=math.inf, reverse_z=True), 1.0),
    ("aspect 1e-3", dict(aspect=1e-3, near=0.1, far=100.0), 5.0),
    ("aspect 1e3", dict(aspect=1e3, near=0.1, far=100.0), 5.0),
    # The rectangle is scaled by ~1e12: its normals must not fall below MIN_LENGTH (found by hypothesis).
    ("fovy 179.9, aspect 10, reverse-Z, far inf, object at 1e9",
     dict(fovy=179.9, aspect=10.0, near=1.0, far=math.inf, reverse_z=True), 1e9),
    ("aspect 1e3, fovy 1e-3, reverse-Z", dict(aspect=1e3, fovy=1e-3, near=0.1, far=math.inf, reverse_z=True), 5.0),
]


@pytest.mark.parametrize("name, camera, distance", EXTREMES, ids=[e[0] for e in EXTREMES])
def test_projection_extremes(stress, stability_case, name, camera, distance):
    case = stability_case(f"projection: {name}",
                          "rectangle where the closed form puts it, colour kd, closed-form depth, "
                          "= reference")
    camera = dict(fovy=45.0, **camera) if "fovy" not in camera else dict(camera)
    case.observed = check_rectangle(stress, camera, distance)


@st.composite
def cameras(draw):
    fovy = draw(st.one_of(st.sampled_from([1e-3, 179.9]), st.floats(1e-3, 179.9)))
    aspect = 10.0 ** draw(st.floats(-3.0, 3.0))
    near = 10.0 ** draw(st.floats(-6.0, 0.0))
    reverse_z = draw(st.booleans())
    # far log-uniform in [10 near, 1e9], or inf.
    far = draw(st.one_of(st.just(math.inf),
                         st.floats(0.0, 1.0).map(lambda t: 10.0 * near * (1e8 / near) ** t)))
    # The object distance, log-uniform between 2 near and far / 2 (or 1e9 for far = inf).
    top = min(far / 2.0, 1e9)
    distance = near * 2.0 * (top / (near * 2.0)) ** draw(st.floats(0.0, 1.0))
    return dict(fovy=fovy, aspect=aspect, near=near, far=far, reverse_z=reverse_z), distance


@pytest.fixture
def property_case(stability_case):
    """The one table row of the property test (fixtures run once per test, not per example)."""
    case = stability_case(
        "projection: hypothesis over fovy [1e-3, 179.9], aspect [1e-3, 1e3], near [1e-6, 1], "
        "far [10 near, 1e9] or inf, object distance [2 near, far / 2], reverse-Z on/off",
        "every example: closed-form rectangle, colour and depth; = reference")
    case.examples = 0
    return case


@SETTINGS
@given(camera_distance=cameras())
def test_projection_property(stress, property_case, camera_distance):
    """Random perspective cameras over the whole range, each mapping included."""
    camera, distance = camera_distance
    if not camera["reverse_z"]:
        # Standard depth ~ 1 - n/z: where that rounds into the last steps of 24-bit depth the
        # rectangle is legitimately lost (see the depth-precision study), so not checked here.
        assume(1.0 - window_depth(distance, camera["near"], camera["far"], False) > 4e-6)
    check_rectangle(stress, camera, distance)
    property_case.examples += 1
    property_case.observed = f"{property_case.examples} examples passed"


def test_standard_depth_loses_far_object(stress, stability_case):
    case = stability_case(
        "projection: standard depth, near 1e-6, object at 1e3 (far 1e9)",
        "documented limit: 1 - n/z = 1e-9 rounds to 1 in D24, the object fails LESS against the "
        "cleared 1.0 and is not drawn, on the GPU and in the reference (same D24 depth); depth "
        "stays finite (1.0); reverse-Z draws it on both, = reference")
    scene = rectangle_scene(dict(fovy=45.0, near=1e-6, far=1e9), 1e3)
    for frame in (stress.gpu(scene), stress.reference(scene)):
        assert np.all(frame.color[..., :3] == 0) and np.all(frame.depth == 1.0), frame.gl_renderer
    scene["camera"]["reverse_z"] = True
    shown, ref, report = stress.against_reference(scene)
    assert report.passed, str(report)
    inside, certain = expected_coverage((0.5, 0.4), (0.1, -0.05), stress.width, stress.height)
    for frame in (shown, ref):
        covered = np.any(frame.color[..., :3] != 0, axis=2)
        assert not ((covered != inside) & certain).any(), frame.gl_renderer
    case.observed = ("standard: nothing drawn, depth 1.0, GPU and reference alike; reverse-Z: "
                     f"drawn, vs reference max {max(report.max_abs_error)}")


def test_ortho_reverse_z(stress, stability_case):
    case = stability_case("projection: ortho, reverse-Z, near -1e3, far 1e6",
                          "= reference; closed-form depth (far - z) / (far - near)")
    scene = dict(camera=dict(eye=[0, 0, 0], target=[0, 0, -1], projection="ortho", left=-2.0,
                             right=2.0, bottom=-1.5, top=1.5, near=-1e3, far=1e6, reverse_z=True),
                 lights=[dict(type="directional", direction=[0, 0, -1])],
                 materials=dict(m=dict(ambient=[0, 0, 0], diffuse=list(KD))),
                 objects=[dict(mesh="plane", material="m", rotate=[90, 1, 0, 0], scale=[1, 1, 1],
                               translate=[0, 0, -5e3])])
    gpu, ref, report = stress.against_reference(scene)
    assert report.passed, str(report)
    covered = np.any(gpu.color[..., :3] != 0, axis=2)
    d = gpu.depth[covered].astype(np.float64)
    expected = (1e6 - 5e3) / (1e6 + 1e3)
    assert covered.sum() > 100 and np.abs(d - expected).max() <= 1e-6
    case.observed = f"{int(covered.sum())} px, depth {d.mean():.7f} (closed form {expected:.7f})"


# --------------------------------------------------------------------------- look_at

def _up_at_angle(view: np.ndarray, perp: np.ndarray, epsilon: float) -> list[float]:
    """An up vector at angle ~epsilon (radians) from the view direction, tilted towards perp."""
    return (view + epsilon * perp).tolist()


@pytest.mark.parametrize("epsilon", [1e-6, 1e-9, 1e-11, 2e-12])
def test_look_at_up_nearly_parallel_renders(stress, stability_case, epsilon):
    """Just above the 1e-12 rejection threshold the image equals that of the exact up."""
    case = stability_case(f"look_at: up at {epsilon:g} rad from the view direction",
                          "renders; = image with the perpendicular up (within tolerance); = reference")
    view = np.array([1.0, -2.0, -0.5])
    view /= np.linalg.norm(view)
    perp = np.cross(view, [0.0, 0.0, 1.0])
    perp /= np.linalg.norm(perp)
    eye = np.array([0.3, 2.0, 1.0])

    def scene(up):
        # A cube off-centre towards perp: it must land in the upper half of the image.
        return dict(camera=dict(eye=eye.tolist(), target=(eye + 6.0 * view).tolist(), up=up),
                    lights=[dict(type="point", position=eye.tolist())],
                    objects=[dict(mesh="cube", translate=(eye + 6.0 * view + 0.8 * perp).tolist(),
                                  scale=[0.5, 0.5, 0.5])])

    from renderer.compare import compare
    nearly, _, report = stress.against_reference(scene(_up_at_angle(view, perp, epsilon)))
    assert report.passed, str(report)
    exact = stress.gpu(scene(perp.tolist()))
    same = compare(nearly.color, exact.color, exclude=stress.reference(scene(perp.tolist())).edge_mask)
    assert same.passed, str(same)
    rows = np.nonzero(np.any(nearly.color[..., :3] != 0, axis=2))[0]
    assert rows.mean() < stress.height / 2, "up points the wrong way"
    case.observed = f"max diff to exact-up image {max(same.max_abs_error)}, object in upper half"


@pytest.mark.parametrize("epsilon", [0.0, 1e-13, 1e-12 * (1.0 - 1e-3)])
def test_look_at_up_parallel_is_an_error(stability_case, epsilon):
    case = stability_case(f"look_at: up at {epsilon:g} rad from the view direction (at/below 1e-12)",
                          "SceneError naming camera.up")
    view = np.array([1.0, -2.0, -0.5])
    view /= np.linalg.norm(view)
    perp = np.cross(view, [0.0, 0.0, 1.0])
    perp /= np.linalg.norm(perp)
    with pytest.raises(SceneError, match=r"camera\.up") as error:
        Scene.from_dict(dict(camera=dict(eye=[0, 0, 0], target=(6.0 * view).tolist(),
                                         up=_up_at_angle(view, perp, epsilon))))
    case.observed = str(error.value)[:90]


# --------------------------------------------------------------------------- named errors

BAD_CAMERAS = [
    ("near = 0", dict(near=0.0), "camera.near"),
    ("near < 0", dict(near=-1.0), "camera.near"),
    ("far = near", dict(near=1.0, far=1.0), "camera.far"),
    ("far = nan", dict(far=math.nan), "camera.far"),
    ("far = -inf", dict(far=-math.inf), "camera.far"),
    ("near = inf", dict(near=math.inf), "camera.near"),
    ("ortho with far = inf", dict(projection="ortho", left=-1, right=1, bottom=-1, top=1, far=math.inf),
     "camera.far"),
    ("fovy = 0", dict(fovy=0.0), "camera.fovy"),
    ("fovy = 180", dict(fovy=180.0), "camera.fovy"),
    ("aspect = 0", dict(aspect=0.0), "camera.aspect"),
    ("aspect = inf", dict(aspect=math.inf), "camera.aspect"),
    ("eye = target", dict(eye=[1, 2, 3], target=[1, 2, 3]), "camera.target"),
    ("up = 0", dict(up=[0, 0, 0]), "camera.up"),
    ("eye = 1e308 (target - eye overflows)", dict(eye=[1e308, 0, 0], target=[-1e308, 0, 0]), "camera.target"),
]


@pytest.mark.parametrize("name, camera, field", BAD_CAMERAS, ids=[b[0] for b in BAD_CAMERAS])
def test_invalid_camera_is_named(stability_case, name, camera, field):
    case = stability_case(f"camera error: {name}", f"SceneError naming {field}")
    with pytest.raises(SceneError) as error:
        scene = Scene.from_dict(dict(camera=camera))
        prepare_frame(scene, 64, 48)
    assert field in str(error.value), str(error.value)
    case.observed = str(error.value)[:90]


BEYOND_FLOAT32 = [
    ("fovy = 1e-40 (P beyond float32)", dict(camera=dict(fovy=1e-40)), "camera"),
    ("aspect = 1e-40 (P beyond float32)", dict(camera=dict(aspect=1e-40)), "camera"),
    ("scale = 1e-40 (model-view below float32 normal range)",
     dict(objects=[dict(mesh="sphere", scale=[1e-40] * 3)]), "objects[0]"),
    ("light at 1e39 (beyond float32)",
     dict(lights=[dict(type="point", position=[1e39, 0, 0])]), "lights[0]"),
]


@pytest.mark.parametrize("name, scene, field", BEYOND_FLOAT32, ids=[b[0] for b in BEYOND_FLOAT32])
def test_values_beyond_float32_are_named(stress, stability_case, name, scene, field):
    """Valid float64 scenes whose uniforms cannot be float32: a SceneError, not a bare
    ValueError from the upload or an inf uniform."""
    case = stability_case(f"float32 range: {name}", f"SceneError naming {field}")
    scene = dict(dict(camera=dict(eye=[0, 0, 5]), objects=[dict(mesh="sphere")]), **scene)
    scene["camera"] = dict(dict(eye=[0, 0, 5]), **scene["camera"])
    with pytest.raises(SceneError) as error:
        stress.gpu(scene)
    assert str(error.value).startswith(field), str(error.value)
    case.observed = str(error.value)[:90]

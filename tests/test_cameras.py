"""Cameras for many views: the intrinsics camera against OpenCV's pinhole formula (written out
here, not taken from the renderer), its validation, and orbits around the scene's target."""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

from renderer import transforms
from renderer.errors import SceneError
from renderer.scene import Camera, Scene

WIDTH, HEIGHT = 240, 180
K = dict(fx=210.0, fy=190.0, cx=130.3, cy=77.8)          # non-square pixels, off-centre
EYE, TARGET, UP = (1.5, 2.0, 6.0), (0.2, -0.1, 0.3), (0.1, 1.0, 0.0)


def opencv_project(points, fx, fy, cx, cy, eye, target, up):
    """OpenCV's pinhole model for a camera at eye looking at target: camera x right, y down,
    z forward; u = fx X / Z + cx, v = fy Y / Z + cy, pixel centres at integer (u, v)."""
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    rel = np.asarray(points, float) - eye
    X, Y, Z = rel @ right, rel @ down, rel @ forward
    return np.stack([fx * X / Z + cx, fy * Y / Z + cy], axis=-1)


def intrinsics_camera(**overrides) -> Camera:
    return Camera(**{**dict(eye=EYE, target=TARGET, up=UP, projection="intrinsics", near=0.5, far=50.0,
                            **K), **overrides})


def test_the_matrix_reproduces_opencv_window_coordinates():
    rng = np.random.default_rng(7)
    points = np.array(TARGET) + rng.uniform(-2, 2, (50, 3))
    camera = intrinsics_camera()
    view = transforms.look_at(camera.eye, camera.target, camera.up)
    clip = (transforms.intrinsics(**K, width=WIDTH, height=HEIGHT, near=0.5, far=50.0)
            @ view @ np.c_[points, np.ones(len(points))].T).T
    window = transforms.clip_to_window(clip, WIDTH, HEIGHT)
    uv = opencv_project(points, **K, eye=EYE, target=TARGET, up=UP)
    # OpenCV's pixel (i, j) is centred on (i, j); GL's window pixel i spans [i, i + 1], rows from the bottom.
    np.testing.assert_allclose(window[:, 0], uv[:, 0] + 0.5, atol=1e-9)
    np.testing.assert_allclose(window[:, 1], HEIGHT - (uv[:, 1] + 0.5), atol=1e-9)


def test_the_matrix_is_the_frustum_through_the_pixel_edges():
    n, f = 0.5, 50.0
    fx, fy, cx, cy = K.values()
    expected = transforms.frustum(-n * (cx + 0.5) / fx, n * (WIDTH - cx - 0.5) / fx,
                                  -n * (HEIGHT - cy - 0.5) / fy, n * (cy + 0.5) / fy, n, f)
    np.testing.assert_allclose(transforms.intrinsics(**K, width=WIDTH, height=HEIGHT, near=n, far=f),
                               expected, rtol=1e-12, atol=1e-15)
    for reverse_z in (False, True):
        for far in (f, math.inf):
            P = transforms.intrinsics(**K, width=WIDTH, height=HEIGHT, near=n, far=far, reverse_z=reverse_z)
            np.testing.assert_allclose(transforms.intrinsics_of(P, WIDTH, HEIGHT),
                                       [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], rtol=1e-12)


def test_intrinsics_of_a_perspective_camera_has_its_centre_between_the_middle_pixels():
    K_ = transforms.intrinsics_of(transforms.perspective(90.0, 2.0, 0.1, 10.0), 200, 100)
    np.testing.assert_allclose(K_, [[50, 0, 99.5], [0, 50, 49.5], [0, 0, 1]], rtol=1e-12)
    assert transforms.intrinsics_of(transforms.ortho(-1, 1, -1, 1, 0.1, 10), 200, 100) is None


def _triangle_scene(tmp_path, corners) -> Scene:
    path = tmp_path / "triangle.obj"
    path.write_text("".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in corners.tolist()) + "f 1 2 3\n")
    return Scene.from_dict({
        "background": [0, 0, 0, 1],
        "camera": intrinsics_camera().to_dict(),
        "materials": {"glow": {"ambient": [0, 0, 0], "diffuse": [0, 0, 0], "specular": [0, 0, 0],
                               "emissive": [1, 1, 1]}},
        "objects": [{"mesh": str(path), "material": "glow", "two_sided": True, "shading": "flat"}],
    })


def _edge_offsets(covered: np.ndarray, uv: np.ndarray) -> list[tuple[float, float]]:
    """For each edge of the projected triangle uv (3, 2): the interval of shifts (pixels, towards
    the inside) of that edge that agree with which pixel centres are covered. Pixel (i, j) is
    centred on OpenCV's (u, v) = (i, j); only pixels > 1.5 px inside the other two edges count."""
    j, i = np.mgrid[0:covered.shape[0], 0:covered.shape[1]]
    centres = np.stack([i, j], axis=-1).astype(float)
    inside = []
    for k in range(3):
        a, b, c = uv[k], uv[(k + 1) % 3], uv[(k + 2) % 3]
        normal = np.array([a[1] - b[1], b[0] - a[0]]) / np.linalg.norm(b - a)
        normal *= np.sign((c - a) @ normal)          # pointing into the triangle
        inside.append((centres - a) @ normal)       # signed distance, > 0 inside
    intervals = []
    for k in range(3):
        others = np.minimum(inside[(k + 1) % 3], inside[(k + 2) % 3]) > 1.5
        d_in, d_out = inside[k][others & covered], inside[k][others & ~covered]
        intervals.append((float(d_out.max()), float(d_in.min())))   # shift in [lo, hi)
    return intervals


def test_a_triangle_lands_where_opencv_projects_it(renderer_for, tmp_path):
    # A large emissive triangle seen by the intrinsics camera: each edge's image must lie where
    # OpenCV's formula puts the projected corners, to 0.01 px. Thousands of pixel centres near
    # each edge pin its position: any shift beyond the nearest centres would flip one of them.
    # (The corners are chosen so that on every edge the nearest centres on either side are
    # within 0.0035 px of the exact line: then a shift of 0.01 px cannot go unseen.)
    corners = np.array([[-2.54, -2.16, 0.49], [2.49, -1.13, -0.15], [-0.1, 1.94, 0.6]])
    scene = _triangle_scene(tmp_path, corners)
    uv = opencv_project(corners, **K, eye=EYE, target=TARGET, up=UP)
    assert np.all((uv > 5) & (uv < [WIDTH - 5, HEIGHT - 5])), uv     # wholly inside the image
    for renderer in (renderer_for(WIDTH, HEIGHT), None):
        if renderer is None:
            import renderer as package
            frame = package.render(scene, WIDTH, HEIGHT, backend="reference")
        else:
            frame = renderer.render(scene)
        covered = frame.color[..., 0] > 127
        assert 3000 < covered.sum() < WIDTH * HEIGHT / 2, covered.sum()
        for lo, hi in _edge_offsets(covered, uv):
            assert -0.01 < lo < hi < 0.01, (frame.gl_renderer, lo, hi)


def test_intrinsics_validation():
    good = dict(projection="intrinsics", **K)
    cases = [
        ({**good, "fx": 0}, "camera.fx: must be > 0", "got 0"),
        ({**good, "fy": -2.0}, "camera.fy: must be > 0", "-2.0"),
        ({k: v for k, v in good.items() if k != "cy"}, "camera.cy: required for the intrinsics", "K"),
        ({**good, "cx": math.nan}, "camera.cx: must be finite", "nan"),
        ({**good, "cx": "1"}, "camera.cx: expected a number", "'1'"),
        ({**good, "fovy": 40}, "camera.fovy: only for the perspective", "fx, fy, cx, cy"),
        ({**good, "aspect": 1.5}, "camera.aspect: only for the perspective", "intrinsics takes"),
        ({**good, "left": -1}, "camera.left: only for the frustum and ortho", "intrinsics takes"),
        ({**good, "near": 0}, "camera.near: must be > 0", "got 0"),
        ({"fx": 100.0}, "camera.fx: only for the intrinsics projection", "perspective takes"),
        ({"projection": "ortho", "left": -1, "right": 1, "bottom": -1, "top": 1, "cy": 3},
         "camera.cy: only for the intrinsics projection", "ortho takes"),
    ]
    for table, field_path, shown in cases:
        with pytest.raises(SceneError) as info:
            Scene.from_dict({"camera": table})
        message = str(info.value)
        assert message.startswith(field_path) and shown in message and len(message) <= 300, message


def test_intrinsics_round_trip_and_infinite_far():
    scene = Scene.from_dict({"camera": {"projection": "intrinsics", "far": math.inf, **K}})
    assert Scene.from_dict(scene.to_dict()) == scene
    assert scene.camera.to_dict()["fx"] == 210.0 and "fovy" not in scene.camera.to_dict()


# --- orbits ---------------------------------------------------------------------------------------
from renderer.views import orbit  # noqa: E402


def _scene_with(camera: Camera) -> Scene:
    return Scene(camera=camera)


def test_orbit_starts_at_the_scene_camera_and_steps_evenly_about_up():
    camera = Camera(eye=(3.0, 2.0, 4.0), target=(0.5, 0.25, -1.0), up=(0.0, 1.0, 0.0), fovy=30.0)
    views = orbit(_scene_with(camera), 7)
    assert len(views) == 7 and views[0] is camera
    target = np.array(camera.target)
    offsets = np.array([np.array(v.eye) - target for v in views])
    np.testing.assert_allclose(np.linalg.norm(offsets, axis=1), np.linalg.norm(offsets[0]), rtol=1e-12)
    np.testing.assert_allclose(offsets[:, 1], offsets[0, 1], atol=1e-12)         # same height above target
    flat = offsets[:, [2, 0]]                                                    # (z, x): azimuth about +y
    azimuth = np.degrees(np.arctan2(flat[:, 1], flat[:, 0]))
    steps = np.diff(np.append(azimuth, azimuth[0])) % 360.0
    np.testing.assert_allclose(steps, 360.0 / 7, atol=1e-9)                      # counter-clockwise from above
    for view in views:                       # everything but the eye is the scene's camera
        assert (view.target, view.up, view.fovy, view.near, view.far, view.projection) == \
            (camera.target, camera.up, camera.fovy, camera.near, camera.far, camera.projection)


def test_orbit_about_a_tilted_up_axis_keeps_the_angle_to_it():
    camera = Camera(eye=(1.0, 5.0, 2.0), target=(0.0, 0.0, 0.0), up=(1.0, 1.0, 0.0))
    axis = np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0)
    views = orbit(camera, 5)
    heights = [np.array(v.eye) @ axis for v in views]
    np.testing.assert_allclose(heights, heights[0], rtol=1e-12)
    # one more step after the last view comes back to view 0
    last = np.array(views[-1].eye)
    np.testing.assert_allclose(transforms.rotate(72.0, axis)[:3, :3] @ last, camera.eye, atol=1e-12)


def test_orbit_elevation_and_radius():
    camera = Camera(eye=(0.0, 1.0, 6.0), target=(0.0, 1.0, 0.0))
    views = orbit(camera, 4, elevation=30.0, radius=2.0)
    for view in views:
        offset = np.array(view.eye) - np.array(camera.target)
        assert math.isclose(np.linalg.norm(offset), 2.0, rel_tol=1e-12)
        assert math.isclose(math.degrees(math.asin(offset[1] / 2.0)), 30.0, rel_tol=1e-12)
    np.testing.assert_allclose(views[0].eye, (0.0, 2.0, math.sqrt(3.0)), atol=1e-12)   # its own azimuth
    np.testing.assert_allclose(orbit(camera, 2, radius=3.0)[1].eye, (0.0, 1.0, -3.0), atol=1e-12)


def test_orbit_rejects_bad_arguments():
    camera = Camera(eye=(0.0, 0.0, 5.0))
    cases = [((0,), {}, "n: must be in [1, 100000]"), ((True,), {}, "n: expected a positive integer"),
             ((2.0,), {}, "n: expected a positive integer"), ((100_001,), {}, "MAX_VIEWS"),
             ((4,), {"elevation": 90.0}, "elevation: must be in (-90, 90)"),
             ((4,), {"elevation": math.nan}, "elevation: expected a finite number"),
             ((4,), {"radius": 0.0}, "radius: must be in (0, inf)")]
    for args, kwargs, message in cases:
        with pytest.raises(SceneError, match=re.escape(message)):
            orbit(camera, *args, **kwargs)
    with pytest.raises(SceneError, match=r"camera.eye: .* is along camera.up"):
        orbit(Camera(eye=(0.0, 5.0, 0.0), up=(1e-10, 1.0, 0.0)), 4)

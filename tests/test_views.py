"""Renderer.render_views: one Frame per camera, byte-identical to rendering each view on its own,
on both GL backends and the reference; lights in world space stay put, camera lights follow."""
from __future__ import annotations

import numpy as np
import pytest

import renderer
from renderer.errors import SceneError
from renderer.resources import default_scene_path
from renderer.scene import as_scene
from renderer.views import orbit, with_camera

SIZE = (96, 72)


def _same(a, b) -> None:
    assert np.array_equal(a.color, b.color)
    assert np.array_equal(a.depth, b.depth)


def test_views_equal_renders_one_by_one_on_a_fresh_renderer(backend, gl_factory):
    scene = as_scene(default_scene_path())
    cameras = orbit(scene, 5)
    views = list(gl_factory.renderer(backend, *SIZE).render_views(scene, cameras, outputs=("color", "depth")))
    fresh = gl_factory.new_renderer(backend, *SIZE)
    for camera, frame in zip(cameras, views, strict=True):
        _same(frame, fresh.render(with_camera(scene, camera), outputs=("color", "depth")))
    _same(views[0], fresh.render(scene, outputs=("color", "depth")))         # view 0: the still
    coverage = [np.mean(np.any(f.color != f.color[0, 0], axis=-1)) for f in views]
    assert min(coverage) > 0.05, coverage                                    # the teapot is in every view
    assert len({f.color.tobytes() for f in views}) == 5                      # and seen from five sides


def test_views_on_the_reference_equal_its_single_renders():
    scene = as_scene(default_scene_path())
    cameras = orbit(scene, 3, elevation=10.0)
    with renderer.Renderer(48, 36, backend="reference") as numpy_renderer:
        views = list(numpy_renderer.render_views(scene, cameras, outputs=("color", "depth")))
    for camera, frame in zip(cameras, views, strict=True):
        _same(frame, renderer.render(with_camera(scene, camera), 48, 36, backend="reference",
                                     outputs=("color", "depth")))


def _sphere(space: str) -> dict:
    return {"camera": {"eye": [0.0, 0.8, 3.5], "target": [0.0, 0.0, 0.0], "fovy": 40.0},
            "lights": [{"type": "point", "position": [1.5, 1.0, 2.0], "space": space,
                        "diffuse": [1.0, 1.0, 1.0]}],
            "materials": {"m": {"diffuse": [0.8, 0.5, 0.3], "ambient": [0.0, 0.0, 0.0]}},
            "objects": [{"mesh": "sphere", "segments": 32, "material": "m", "shading": "phong"}]}


def test_camera_lights_move_with_the_camera_and_world_lights_stay(renderer_for):
    # A sphere about the orbit axis looks the same from every azimuth when its light moves with
    # the camera (32 segments: a quarter turn maps the mesh onto itself); lit from a fixed world
    # position, its bright side turns away.
    draw = renderer_for(*SIZE)
    for space in ("camera", "world"):
        scene = as_scene(_sphere(space))
        frames = [f.color.astype(int) for f in draw.render_views(scene, orbit(scene, 4))]
        lit = np.mean(frames[0][..., :3].sum(-1) > 60)
        assert lit > 0.1, (space, lit)
        differences = [np.abs(f - frames[0]).max() for f in frames[1:]]
        if space == "camera":
            assert max(differences) <= 1, differences
        else:
            assert min(differences) > 60, differences


def test_bad_cameras_are_named(renderer_for):
    draw = renderer_for(*SIZE)
    scene = as_scene(_sphere("world"))
    views = draw.render_views(scene, [scene.camera, "front"])
    next(views)
    with pytest.raises(SceneError, match=r"^cameras\[1\]: expected a Camera, got str$"):
        next(views)


def test_many_small_views_equal_single_renders(backend, gl_factory, tmp_path):
    """The benchmark's case: 256 views at 64x64 of a 5,120-triangle icosphere, each the same bytes
    as render() of the scene with that camera on a fresh Renderer."""
    from helpers import icosphere_scene

    scene, faces = icosphere_scene(tmp_path, 4)
    cameras = orbit(scene, 256)
    views = list(gl_factory.new_renderer(backend, 64, 64).render_views(scene, cameras, outputs=("color", "depth")))
    fresh = gl_factory.new_renderer(backend, 64, 64)
    for camera, frame in zip(cameras, views, strict=True):
        _same(frame, fresh.render(with_camera(scene, camera), outputs=("color", "depth")))
    assert faces == 5120 and len({f.color.tobytes() for f in views}) > 200   # the lit side turns


def test_with_camera_equals_a_replaced_scene():
    """with_camera's copy (no second validation) equals dataclasses.replace field for field, and
    owns its materials dict as replace's does."""
    import dataclasses

    scene = as_scene(default_scene_path())
    for camera in orbit(scene, 3)[1:]:
        view, replaced = with_camera(scene, camera), dataclasses.replace(scene, camera=camera)
        assert view == replaced and view.camera is camera and view.source == replaced.source
        assert list(view.__dict__) == list(replaced.__dict__) and list(view.materials) == list(replaced.materials)
        assert view.materials is not scene.materials


def test_renders_between_views_change_no_view(backend, gl_factory):
    """render_views prepares view k + 1 while view k rasterizes; a render() of another scene
    between the yields (on the same Renderer) changes neither that render nor the views."""
    scene = as_scene(default_scene_path())
    other = as_scene(_sphere("world"))
    cameras = orbit(scene, 4)
    shared, fresh = gl_factory.new_renderer(backend, *SIZE), gl_factory.new_renderer(backend, *SIZE)
    expected_other = fresh.render(other, outputs=("color", "depth"))
    for camera, frame in zip(cameras, shared.render_views(scene, cameras, outputs=("color", "depth")), strict=True):
        _same(shared.render(other, outputs=("color", "depth")), expected_other)
        _same(frame, fresh.render(with_camera(scene, camera), outputs=("color", "depth")))

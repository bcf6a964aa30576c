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

"""PLAIN_LENGTHS: where prepare.plain_lengths proves that no length a draw's shaders take can
overflow or underflow float32, they measure vectors with length() instead of the scaled
safe_length. The proof's cases against closed forms; the GPU images of both paths against
each other and the reference; and the scenes that need the scaled path, rendered both ways
(the plain one must fail there, or the guard would be untested)."""
from __future__ import annotations

import numpy as np
import pytest

from helpers import assert_matches_reference
from renderer import prepare as prepare_module
from renderer.culling import box_corners
from renderer.gl import shader_variant
from renderer.prepare import plain_lengths, prepare_frame
from renderer.scene import Scene
from renderer.shading import PLAIN_LENGTH_RANGE

LOW, HIGH = PLAIN_LENGTH_RANGE


def corners(center, half):
    """Eye-space corners of an axis-aligned box (a model-view that is a translation)."""
    center = np.asarray(center, float)
    return box_corners((center - half, center + half))


@pytest.mark.parametrize("eye_corners, reach, near, expected", [
    (corners([0, 0, -5], 1.0), [7.0], 0.0, True),                   # an ordinary scene
    (corners([0, 0, -5], 1.0), [], 0.0, True),                      # directional lights only
    (corners([0, 0, -2e18], 1.0), [7.0], 0.0, False),               # |p| beyond HIGH
    (corners([0, 0, -5e17], 1.0), [7.0], 0.0, True),                # sqrt(3) 5e17 within HIGH
    (corners([0, 0, -6e17], 1.0), [7.0], 0.0, False),               # sqrt(3) 6e17 beyond it
    (corners([0, 0, -5], 1.0), [2e18], 0.0, False),                 # |L| beyond HIGH
    (corners([0, 0, -5], np.inf), [7.0], 0.0, False),               # inf (and NaN) never plain
    (corners([0, 0, -5], 1.0), [0.0], 0.0, True),                   # headlight, object 4 away
    (corners([0, 0, 0], 1.0), [0.0], 0.0, False),                   # headlight inside the object
    (corners([0, 0, 0], 1.0), [0.0], 0.05, True),                   # ... lit per fragment, near 0.1
    (corners([0, 0, 0], 1.0), [1e-13], 1e-13, False),               # everything below LOW
    (corners([0, 0, -2.5e-12], 1e-12), [0.0], 0.0, False),          # ball (radius 1.7e-12) within LOW
    (corners([0, 0, -1e-11], 1e-12), [0.0], 0.0, True),             # ball stays beyond LOW
])
def test_plain_lengths_cases(eye_corners, reach, near, expected):
    assert plain_lengths(eye_corners, float(np.abs(eye_corners).max()), reach, near) is expected


def _sphere_scene(lights, shading="phong", eye=(0.0, 0.5, 3.0), scale=1.0, near=0.5):
    return Scene.from_dict({
        "camera": {"eye": [e * scale for e in eye], "target": [0, 0, 0], "near": near * scale,
                   "far": 20.0 * scale},
        "lights": lights,
        "materials": {"m": {"ambient": [0.1, 0.1, 0.1], "diffuse": [0.8, 0.5, 0.3], "specular": [0.5, 0.5, 0.5],
                            "shininess": 30.0}},
        "objects": [{"mesh": "sphere", "material": "m", "shading": shading, "scale": [scale] * 3}],
    })


POINT = [{"type": "point", "position": [2.0, 3.0, 4.0]}]


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_an_ordinary_scene_is_plain(shading):
    prepared = prepare_frame(_sphere_scene(POINT, shading), 64, 48)
    assert [draw.plain_lengths for draw in prepared.draws] == [True]
    assert shader_variant(prepared, prepared.draws[0], {})["PLAIN_LENGTHS"] is True


def test_a_far_light_is_not_plain():
    prepared = prepare_frame(_sphere_scene([{"type": "point", "position": [0.0, 0.0, 1e20]}]), 64, 48)
    assert not prepared.draws[0].plain_lengths
    assert "PLAIN_LENGTHS" not in shader_variant(prepared, prepared.draws[0], {})


def test_a_headlight_inside_a_vertex_lit_object_is_not_plain():
    """The camera inside the sphere, a light at the eye: Gouraud lights vertices as near the eye
    as the mesh comes (no lower bound), Phong only fragments beyond the near plane."""
    headlight = [{"type": "point", "position": [0.0, 0.0, 0.0], "space": "camera"}]
    inside = dict(eye=(0.0, 0.0, 0.5), near=0.05)
    assert not prepare_frame(_sphere_scene(headlight, "gouraud", **inside), 64, 48).draws[0].plain_lengths
    assert prepare_frame(_sphere_scene(headlight, "phong", **inside), 64, 48).draws[0].plain_lengths


def _render_forced(renderer, scene, plain, monkeypatch):
    """The frame with plain_lengths forced to `plain` for every draw."""
    with monkeypatch.context() as patch:
        patch.setattr(prepare_module, "plain_lengths", lambda *args: plain)
        prepared = prepare_frame(scene, renderer.width, renderer.height)
    assert all(draw.plain_lengths is plain for draw in prepared.draws)
    return renderer.render_prepared(prepared, outputs=("color", "normal")), prepared


LIGHT_SETS = {
    "point": POINT,
    "spot and directional, Blinn": [
        {"type": "spot", "position": [0.5, 2.5, 2.0], "direction": [-0.2, -1.0, -0.8], "cutoff": 35.0,
         "exponent": 8.0, "attenuation": [1.0, 0.1, 0.02]},
        {"type": "directional", "direction": [-1.0, -1.0, -1.0], "diffuse": [0.3, 0.3, 0.3]}],
    "headlight": [{"type": "point", "position": [0.0, 0.0, 0.0], "space": "camera"}],
}


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
@pytest.mark.parametrize("lights", LIGHT_SETS, ids=list(LIGHT_SETS))
def test_plain_and_scaled_lengths_agree(renderer_for, monkeypatch, shading, lights):
    """Where both are valid the two paths differ by rounding only: at most one 8-bit level on a
    few pixels, normals within 4 float32 ulps; each equals the reference."""
    renderer = renderer_for(96, 72)
    scene = _sphere_scene(LIGHT_SETS[lights], shading)
    if lights.endswith("Blinn"):
        scene = Scene.from_dict({**scene.to_dict(), "lighting": "blinn"})
    plain, prepared = _render_forced(renderer, scene, True, monkeypatch)
    scaled, _ = _render_forced(renderer, scene, False, monkeypatch)
    assert (plain.color[..., :3] > 20).any(axis=-1).sum() > 1000       # lit, not black
    difference = np.abs(plain.color.astype(int) - scaled.color)
    assert difference.max() <= 1 and (difference.max(axis=-1) > 0).sum() <= 20
    assert np.abs(plain.normal - scaled.normal).max() <= 4 * np.finfo(np.float32).eps
    assert_matches_reference(plain, prepared)
    assert_matches_reference(scaled, prepared)


def _vertex_at_the_eye() -> Scene:
    """An ortho view (near < 0) of a Gouraud triangle with one vertex 1e-20 from the eye, lit by
    a headlight: that vertex is lit (l = -p / |p|), and its colour reaches most of the triangle
    by interpolation. (In a perspective view a triangle through the eye is seen edge-on.)"""
    from renderer import Mesh

    mesh = Mesh([[1e-20, 0.0, 0.0], [-1.0, -1.0, -0.5], [1.0, -1.0, -0.5]], [[0, 1, 2]],
                normals=[[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    return Scene.from_dict({
        "camera": {"projection": "ortho", "eye": [0.0, 0.0, 0.0], "target": [0.0, 0.0, -1.0],
                   "left": -1.5, "right": 1.5, "bottom": -1.1, "top": 1.1, "near": -2.0, "far": 2.0},
        "lights": [{"type": "point", "position": [0.0, 0.0, 0.0], "space": "camera"}],
        "materials": {"m": {"ambient": [0.1, 0.1, 0.1], "diffuse": [0.8, 0.5, 0.3]}},
        "objects": [{"mesh": mesh, "material": "m", "shading": "gouraud", "two_sided": True}],
    })


@pytest.mark.parametrize("case", ["far light", "huge scene", "vertex at the eye"])
def test_scenes_the_guard_keeps_scaled(renderer_for, monkeypatch, case):
    """Scenes plain_lengths refuses: scaled they equal the reference; forced plain they do not
    (dot(v, v) overflows to inf, or underflows and the light is taken to be at the point)."""
    renderer = renderer_for(96, 72)
    if case == "far light":
        scene = _sphere_scene([{"type": "point", "position": [0.0, 0.0, 1e20]}])
    elif case == "huge scene":
        scene = _sphere_scene([{"type": "point", "position": [2e19, 3e19, 4e19]}], scale=1e19)
    else:
        scene = _vertex_at_the_eye()
    prepared = prepare_frame(scene, renderer.width, renderer.height)
    assert not any(draw.plain_lengths for draw in prepared.draws)
    scaled = renderer.render_prepared(prepared)
    assert (scaled.color[..., :3] > 20).any(axis=-1).sum() > 500
    assert_matches_reference(scaled, prepared)
    forced, _ = _render_forced(renderer, scene, True, monkeypatch)
    assert np.abs(forced.color.astype(int) - scaled.color).max() > 10

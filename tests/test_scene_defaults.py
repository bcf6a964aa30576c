"""A scene that sets no camera is framed and one that sets no lights is lit by the default rig;
`lights = []` means no lights, and a scene nothing lights is a RendererWarning (an error where
strict). Shipped scenes by name and mesh files reach every entry point."""
from __future__ import annotations

import warnings

import numpy as np
import pytest
import trimesh

import renderer
from renderer import framing
from renderer.cli import main
from renderer.errors import RendererWarning, SceneError
from renderer.files import load_png
from renderer.prepare import complete_scene, prepare_frame

SPHERE_ONLY = {"objects": [{"mesh": "sphere"}]}


def covered(frame) -> np.ndarray:
    return frame.object_id > 0


def test_a_scene_without_camera_or_lights_is_framed_and_lit(renderer_for):
    r = renderer_for(64, 48)
    frame = r.render(SPHERE_ONLY, outputs=("color", "object_id"))
    seen = covered(frame)
    # Framed as a mesh file is: the camera looks at the centre of the unit sphere's box, which
    # fills FILL of the shorter side. The sphere itself (closed form) is a disc seen under the
    # half-angle asin(1 / distance), centred in the image.
    camera = r.framed(SPHERE_ONLY).camera
    fill, _ = framing.projected_fill(np.array([[-1.0] * 3, [1.0] * 3]), camera, 64, 48)
    assert abs(fill - framing.FILL) < 1e-3
    distance = np.linalg.norm(camera.eye)
    radius_px = np.tan(np.arcsin(1.0 / distance)) / np.tan(np.radians(camera.fovy) / 2) * 24
    rows, cols = np.nonzero(seen)
    assert abs(seen.sum() - np.pi * radius_px ** 2) < 2 * np.pi * radius_px      # within a pixel's ring
    # The projected box is what is centred: the sphere's centre lands where the camera puts it.
    ndc = framing._ndc(np.zeros((1, 3)), camera, 64, 48)[0]
    assert abs(cols.mean() + 0.5 - (ndc[0] + 1) * 32) < 0.5 and abs(rows.mean() + 0.5 - (1 - ndc[1]) * 24) < 0.5
    levels = frame.color[seen][:, :3].astype(int)
    assert levels.max() > 150 and len(np.unique(levels[:, 0])) > 20     # lit: a range of shades


def test_the_default_rig_is_the_mesh_files_rig():
    scene = renderer.Scene.from_dict(SPHERE_ONLY)
    assert scene.lights is None and scene.camera is None
    assert complete_scene(scene, 64, 48).lights == framing.LIGHTS
    prepared = prepare_frame(scene, 64, 48)
    assert len(prepared.lights) == len(framing.LIGHTS) and prepared.warnings == ()


def test_python_meshes_are_framed_too(renderer_for):
    box = trimesh.creation.box((2.0, 0.5, 0.5))
    box.apply_translation([40.0, 3.0, -7.0])                     # far from the origin
    scene = renderer.Scene(objects=(renderer.scene.SceneObject(mesh=renderer.Mesh(box.vertices, box.faces)),))
    frame = renderer_for(64, 48).render(scene, outputs=("color", "object_id"))
    rows, cols = np.nonzero(covered(frame))
    assert len(rows) > 200 and rows.min() > 0 and cols.min() > 0 and rows.max() < 47 and cols.max() < 63


def test_lights_empty_means_no_lights_and_warns(renderer_for):
    scene = {"lights": [], "objects": [{"mesh": "sphere"}]}
    r = renderer_for(32, 24)
    with pytest.warns(RendererWarning, match=r"lights: nothing lights the 1 object in view: the scene has no lights"):
        frame = r.render(scene, outputs=("color", "object_id"))
    assert covered(frame).sum() > 50 and frame.color[..., :3].max() == 0
    with pytest.raises(SceneError, match="nothing lights"):
        r.render(scene, strict=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")                           # ambient alone lights it: no warning
        r.render({**scene, "ambient": [0.2, 0.2, 0.2]})


def test_a_spot_light_that_misses_every_object_warns(renderer_for):
    scene = {"camera": {"eye": [0, 0, 5]},
             "lights": [{"type": "spot", "position": [0, 0, 3], "direction": [0, 0, 1], "cutoff": 20}],
             "objects": [{"mesh": "sphere"}]}
    with pytest.warns(RendererWarning, match="no light reaches them"):
        renderer_for(32, 24).render(scene)
    scene["lights"][0]["direction"] = [0, 0, -1]                 # now it points at the sphere
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        renderer_for(32, 24).render(scene)


def test_the_command_warns_in_one_line_and_strict_exits_2(tmp_path, capsys, default_backend):
    scene = tmp_path / "dark.toml"
    scene.write_text('lights = []\n[[objects]]\nmesh = "sphere"\n')
    out = tmp_path / "dark.png"
    assert main(["render", str(scene), "-o", str(out), "--width", "16", "--height", "12"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("renderer render: warning: lights: nothing lights") and len(err[0]) <= 300
    out.unlink()
    assert main(["render", str(scene), "-o", str(out), "--width", "16", "--height", "12", "--strict"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("renderer render: error: lights: nothing lights")
    assert list(tmp_path.iterdir()) == [scene]                   # nothing written


def test_shipped_scenes_by_name_from_anywhere(tmp_path, monkeypatch, capsys, default_backend):
    monkeypatch.chdir(tmp_path)                                  # no scenes/ folder here
    assert renderer.scene_path("teapots").name == "teapots.toml"
    with pytest.raises(renderer.errors.RendererError, match="no shipped scene named 'nope'.*teapot"):
        renderer.scene_path("nope")
    by_name = renderer.render("teapots", 48, 27)
    by_path = renderer.render(renderer.scene_path("teapots"), 48, 27)
    assert np.array_equal(by_name.color, by_path.color)
    assert main(["render", "teapots", "-o", "t.png", "--width", "48", "--height", "27"]) == 0
    assert np.array_equal(load_png(tmp_path / "t.png"), by_name.color)


def test_mesh_files_through_the_api_as_through_the_command(tmp_path, renderer_for, backend):
    path = tmp_path / "ball.obj"
    trimesh.creation.icosphere(2).export(path)
    r = renderer_for(40, 30)
    frame = r.render(path)
    assert main(["render", str(path), "-o", str(tmp_path / "ball.png"), "--width", "40", "--height", "30",
                 "--backend", backend]) == 0
    assert np.array_equal(load_png(tmp_path / "ball.png"), frame.color)
    assert np.array_equal(renderer.render(str(path), 40, 30, backend=backend).color, frame.color)
    background = np.round(np.array(framing.BACKGROUND) * 255).astype(np.uint8)
    assert (frame.color != background).any(axis=-1).sum() > 100


def test_orbit_needs_a_camera_and_framed_gives_the_rendered_one(renderer_for):
    with pytest.raises(SceneError, match="camera: the scene sets no camera"):
        renderer.orbit(SPHERE_ONLY, 4)
    r = renderer_for(32, 24)
    scene = r.framed(SPHERE_ONLY)
    assert scene.camera is not None and scene.lights == framing.LIGHTS
    assert np.array_equal(r.render(scene).color, r.render(SPHERE_ONLY).color)
    frames = list(r.render_views(scene, renderer.orbit(scene, 3)))
    assert np.array_equal(frames[0].color, r.render(SPHERE_ONLY).color)


def test_eye_of_a_framed_scene_looks_at_its_objects(renderer_for):
    r = renderer_for(32, 24)
    moved = r.framed(SPHERE_ONLY, eye=(0.0, 0.0, 6.0))
    assert moved.camera.eye == (0.0, 0.0, 6.0) and np.allclose(moved.camera.target, 0.0, atol=1e-12)
    assert moved.camera.near < 5.0 < 7.0 < moved.camera.far
    frame = r.render(moved, outputs=("color", "object_id"))
    rows, cols = np.nonzero(covered(frame))
    assert abs(rows.mean() - 11.5) < 1 and abs(cols.mean() - 15.5) < 1

"""`renderer render model.obj`: a mesh file as the scene, framed from a three-quarter view above
(the projected box centred, filling half to nine tenths of the shorter side), default lights;
--eye, --target and --fovy override the camera of any scene."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from renderer import framing
from renderer.cli import main
from renderer.files import load_png
from renderer.prepare import complete_scene
from renderer.resources import default_scene_path
from renderer.scene import load_scene

BACKGROUND = tuple(round(c * 255) for c in framing.BACKGROUND[:3])


def model(tmp_path, kind: str):
    if kind == "ball":
        tm = trimesh.creation.icosphere(2)
    elif kind == "rod":                       # long, thin and far from the origin
        tm = trimesh.creation.box((10, 0.5, 0.5))
        tm.apply_translation([100, 50, -20])
    elif kind == "plate":
        tm = trimesh.creation.box((4, 0.05, 3))
    else:
        tm = trimesh.creation.cylinder(radius=0.2, height=6.0)
    path = tmp_path / f"{kind}.{'stl' if kind == 'rod' else 'obj'}"
    tm.export(path)
    return path, np.array(tm.bounds)


@pytest.mark.parametrize("size", [(160, 120), (90, 160)])
@pytest.mark.parametrize("kind", ["ball", "rod", "plate", "tower"])
def test_mesh_files_are_framed_centred_filling_the_shorter_side(tmp_path, backend, kind, size):
    path, bounds = model(tmp_path, kind)
    scene = complete_scene(framing.mesh_file_scene(path), *size)
    fill, (dx, dy) = framing.projected_fill(bounds, scene.camera, *size)
    assert 0.5 <= fill <= 0.9 and abs(dx) < 0.01 and abs(dy) < 0.01
    eye = np.array(scene.camera.eye) - bounds.mean(0)
    assert eye[1] > 0.3 * np.linalg.norm(eye) and eye[0] > 0 and eye[2] > 0    # three-quarter, above
    out = tmp_path / "out.png"
    assert main(["render", str(path), "-o", str(out), "--width", str(size[0]), "--height", str(size[1]),
                 "--backend", backend]) == 0
    image = load_png(out)[..., :3]
    drawn = np.argwhere((image != BACKGROUND).any(axis=-1))
    assert len(drawn) > 0.02 * size[0] * size[1]
    (top, left), (bottom, right) = drawn.min(0), drawn.max(0)
    short = min(size)
    # the drawn model lies inside the image, its extent within the projected box's
    assert max(bottom - top + 1, right - left + 1) <= 0.9 * short + 1
    assert top > 0 and left > 0 and bottom < size[1] - 1 and right < size[0] - 1
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 3           # lit: several shades


def test_camera_options_override_a_scene_file(tmp_path, backend, gl_factory):
    scene = load_scene(default_scene_path())
    toml = tmp_path / "moved.toml"
    text = default_scene_path().read_text()
    toml.write_text(text)
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    args = ["--width", "64", "--height", "48", "--backend", backend]
    assert main(["render", str(toml), "-o", str(a), "--eye", "0", "4", "9", "--target", "0", "1", "0",
                 "--fovy", "30"] + args) == 0
    assert main(["render", str(toml), "-o", str(b)] + args) == 0
    assert not np.array_equal(load_png(a), load_png(b))
    # the same camera written into the file draws the same image
    from dataclasses import replace

    moved = replace(scene, camera=replace(scene.camera, eye=(0, 4, 9), target=(0, 1, 0), fovy=30.0))
    with gl_factory.new_renderer(backend, 64, 48) as r:
        np.testing.assert_array_equal(r.render(moved).color, load_png(a))


def test_camera_options_on_a_mesh_file(tmp_path, backend):
    path, bounds = model(tmp_path, "ball")
    out = tmp_path / "side.png"
    assert main(["render", str(path), "-o", str(out), "--eye", "0", "0", "6", "--fovy", "20",
                 "--width", "64", "--height", "64", "--backend", backend]) == 0
    image = load_png(out)[..., :3]
    drawn = np.argwhere((image != BACKGROUND).any(axis=-1))
    # a unit ball 6 away through a 20 degree view: 2 asin(1/6) / 20 deg of the side, centred
    expected = 64 * np.tan(np.arcsin(1 / 6)) / np.tan(np.radians(10))
    assert abs((drawn[:, 1].max() - drawn[:, 1].min() + 1) - expected) <= 2
    assert abs(drawn[:, 1].mean() - 31.5) < 1 and abs(drawn[:, 0].mean() - 31.5) < 1


@pytest.mark.parametrize("options, message", [
    (["--fovy", "180"], "--fovy: must be in (0, 180) degrees"),
    (["--eye", "0", "0", "nan"], "--eye: must be finite"),
    (["--eye", "0", "0", "5", "--target", "0", "0", "5"], "--target: must differ from camera.eye"),
])
def test_bad_camera_options_exit_2_naming_the_option(tmp_path, capsys, options, message):
    out = tmp_path / "x.png"
    assert main(["render", "-o", str(out), *options]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_a_broken_mesh_file_exits_2(tmp_path, capsys):
    path = tmp_path / "broken.stl"
    path.write_bytes(b"solid nothing\nendsolid\n")
    assert main(["render", str(path), "-o", str(tmp_path / "x.png")]) == 2
    assert "scene: " in capsys.readouterr().err


def test_check_takes_a_mesh_file_and_camera_options_too(tmp_path, backend, capsys):
    """`renderer check model.obj` frames the mesh as render does (it parsed the OBJ as TOML)."""
    path, _ = model(tmp_path, "tower")
    assert main(["check", str(path), "--width", "64", "--height", "48", "--backend", backend]) == 0
    assert "result: PASS" in capsys.readouterr().out
    assert main(["check", str(path), "--eye", "3", "2", "4", "--width", "64", "--height", "48",
                 "--backend", backend]) == 0

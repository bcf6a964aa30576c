"""Tests for renderer/scene.py: parsing, defaults, round trips, paths and every kind of bad input.

Expected values are written out by hand (or computed with NumPy where a geometric rule is
checked), never taken from the module under test.
"""
from __future__ import annotations

import copy
import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from renderer.errors import SceneError
from renderer.scene import (
    Camera,
    Light,
    Material,
    Scene,
    SceneObject,
    load_scene,
)

ROOT = Path(__file__).resolve().parents[1]
SCENES = Path(__file__).resolve().parent / "data" / "scenes"

# Every field of the format, with the mesh and Bezier file paths relative to the scene file.
FULL_TOML = """
background = [0.1, 0.2, 0.3, 0.5]
ambient = [0.05, 0.06, 0.07]
lighting = "blinn"

[camera]
eye = [1, 2, 3]
target = [0, 0.5, 0]
up = [0, 1, 0]
projection = "perspective"
fovy = 60
aspect = 1.5
near = 0.5
far = inf
reverse_z = true

[[lights]]
type = "point"
position = [2, 3, 4]
ambient = [0.1, 0.1, 0.1]
diffuse = [1, 0.5, 0.25]
specular = [2, 2, 2]
attenuation = [1, 0.1, 0.01]
space = "world"

[[lights]]
type = "directional"
direction = [0, -1, 0]
diffuse = [0.5, 0.5, 0.5]

[[lights]]
type = "spot"
position = [0, 5, 0]
direction = [0, -2, 0]
cutoff = 20
exponent = 4
space = "camera"

[materials.gold]
ambient = [0.25, 0.2, 0.07]
diffuse = [0.75, 0.6, 0.23]
specular = [0.63, 0.56, 0.37]
emissive = [0.01, 0.02, 0.03]
shininess = 51.2
alpha = 0.75

[[objects]]
mesh = "sphere"
material = "gold"
shading = "gouraud"
two_sided = true
translate = [1, 2, 3]
rotate = [45, 0, 0, 1]
scale = [1, 2, -3]
segments = 16

[[objects]]
mesh = "models/tri.obj"
shading = "flat"

[[objects]]
bezier = "teapot"
subdivisions = 8

[[objects]]
bezier = "patches/p.bpt"
tolerance_px = 0.5
"""


def _full_files(root: Path) -> tuple[Path, Path]:
    """Create the files the full example refers to; return their absolute paths."""
    (root / "models").mkdir(parents=True, exist_ok=True)
    (root / "patches").mkdir(parents=True, exist_ok=True)
    obj = root / "models" / "tri.obj"
    obj.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    bpt = root / "patches" / "p.bpt"
    bpt.write_text("1\n3 3\n" + "0 0 0\n" * 16)
    return obj.resolve(), bpt.resolve()


def _full_dict() -> dict:
    """The same content as FULL_TOML, written as a Python dict by hand."""
    return {
        "background": [0.1, 0.2, 0.3, 0.5],
        "ambient": [0.05, 0.06, 0.07],
        "lighting": "blinn",
        "camera": {"eye": [1, 2, 3], "target": [0, 0.5, 0], "up": [0, 1, 0],
                   "projection": "perspective", "fovy": 60, "aspect": 1.5, "near": 0.5,
                   "far": math.inf, "reverse_z": True},
        "lights": [
            {"type": "point", "position": [2, 3, 4], "ambient": [0.1, 0.1, 0.1],
             "diffuse": [1, 0.5, 0.25], "specular": [2, 2, 2], "attenuation": [1, 0.1, 0.01],
             "space": "world"},
            {"type": "directional", "direction": [0, -1, 0], "diffuse": [0.5, 0.5, 0.5]},
            {"type": "spot", "position": [0, 5, 0], "direction": [0, -2, 0], "cutoff": 20,
             "exponent": 4, "space": "camera"},
        ],
        "materials": {"gold": {"ambient": [0.25, 0.2, 0.07], "diffuse": [0.75, 0.6, 0.23],
                               "specular": [0.63, 0.56, 0.37], "emissive": [0.01, 0.02, 0.03],
                               "shininess": 51.2, "alpha": 0.75}},
        "objects": [
            {"mesh": "sphere", "material": "gold", "shading": "gouraud", "two_sided": True,
             "translate": [1, 2, 3], "rotate": [45, 0, 0, 1], "scale": [1, 2, -3],
             "segments": 16},
            {"mesh": "models/tri.obj", "shading": "flat"},
            {"bezier": "teapot", "subdivisions": 8},
            {"bezier": "patches/p.bpt", "tolerance_px": 0.5},
        ],
    }


@pytest.fixture
def full_scene_file(tmp_path: Path) -> Path:
    _full_files(tmp_path)
    path = tmp_path / "full.toml"
    path.write_text(FULL_TOML)
    return path


def test_full_example_parses_to_expected_dataclasses(full_scene_file: Path) -> None:
    obj, bpt = (full_scene_file.parent / "models" / "tri.obj").resolve(), \
               (full_scene_file.parent / "patches" / "p.bpt").resolve()
    scene = load_scene(full_scene_file)

    assert scene.background == (0.1, 0.2, 0.3, 0.5)
    assert scene.ambient == (0.05, 0.06, 0.07)
    assert scene.lighting == "blinn"
    assert scene.camera == Camera(eye=(1.0, 2.0, 3.0), target=(0.0, 0.5, 0.0), up=(0.0, 1.0, 0.0),
                                  projection="perspective", fovy=60.0, aspect=1.5, near=0.5,
                                  far=math.inf, reverse_z=True)
    assert scene.lights == (
        Light(type="point", position=(2.0, 3.0, 4.0), ambient=(0.1, 0.1, 0.1),
              diffuse=(1.0, 0.5, 0.25), specular=(2.0, 2.0, 2.0),
              attenuation=(1.0, 0.1, 0.01), space="world"),
        Light(type="directional", direction=(0.0, -1.0, 0.0), diffuse=(0.5, 0.5, 0.5)),
        Light(type="spot", position=(0.0, 5.0, 0.0), direction=(0.0, -2.0, 0.0),
              cutoff=20.0, exponent=4.0, space="camera"),
    )
    assert scene.materials == {
        "default": Material(),
        "gold": Material(ambient=(0.25, 0.2, 0.07), diffuse=(0.75, 0.6, 0.23),
                         specular=(0.63, 0.56, 0.37), emissive=(0.01, 0.02, 0.03),
                         shininess=51.2, alpha=0.75),
    }
    assert scene.objects == (
        SceneObject(mesh="sphere", material="gold", shading="gouraud", two_sided=True,
                    translate=(1.0, 2.0, 3.0), rotate=(45.0, 0.0, 0.0, 1.0),
                    scale=(1.0, 2.0, -3.0), segments=16),
        SceneObject(mesh=str(obj), shading="flat"),
        SceneObject(bezier="teapot", subdivisions=8),
        SceneObject(bezier=str(bpt), tolerance_px=0.5),
    )
    assert scene.source == full_scene_file.resolve()


def test_values_are_python_floats_in_tuples(full_scene_file: Path) -> None:
    scene = load_scene(full_scene_file)
    vectors = [scene.background, scene.ambient, scene.camera.eye, scene.camera.up,
               scene.lights[0].position, scene.lights[2].direction, scene.objects[0].rotate,
               scene.materials["gold"].diffuse]
    for v in vectors:
        assert type(v) is tuple and all(type(x) is float for x in v)
    assert type(scene.camera.fovy) is float and type(scene.lights[2].cutoff) is float
    assert type(scene.objects[0].segments) is int
    hash(scene.camera), hash(scene.lights), hash(scene.objects)   # frozen and hashable
    with pytest.raises(dataclasses.FrozenInstanceError):
        scene.camera.near = 1.0  # type: ignore[misc]


def test_from_dict_equals_load_scene(full_scene_file: Path) -> None:
    from_file = load_scene(full_scene_file)
    from_dict = Scene.from_dict(_full_dict(), base_dir=full_scene_file.parent)
    assert from_dict == from_file
    assert from_dict.source is None      # source does not take part in ==


def test_to_dict_round_trip(full_scene_file: Path) -> None:
    scene = load_scene(full_scene_file)
    d = scene.to_dict()
    again = Scene.from_dict(d)
    assert again == scene
    assert again.to_dict() == d
    # The dict is TOML-shaped: only tables, lists, floats, ints, strings and booleans.
    def walk(x):
        if isinstance(x, dict):
            assert all(isinstance(k, str) for k in x)
            for v in x.values():
                walk(v)
        elif isinstance(x, list):
            for v in x:
                walk(v)
        else:
            assert isinstance(x, (float, int, str, bool)), x
    walk(d)
    # Fields with no effect for a variant are left out, so the dict passes the strict checks.
    assert "attenuation" not in d["lights"][1] and "cutoff" not in d["lights"][0]
    assert "left" not in d["camera"]


def test_to_dict_round_trip_frustum_and_ortho() -> None:
    for cam in ({"projection": "frustum", "left": -1, "right": 2, "bottom": -0.5, "top": 0.5,
                 "near": 1, "far": math.inf},
                {"projection": "ortho", "left": -3, "right": 3, "bottom": 2, "top": -2,
                 "near": -10, "far": 10}):
        scene = Scene.from_dict({"camera": cam})
        assert scene.camera.left == float(cam["left"]) and scene.camera.far == cam["far"]
        assert Scene.from_dict(scene.to_dict()) == scene


def test_defaults() -> None:
    scene = Scene.from_dict({})
    assert scene == Scene()
    assert scene.background == (0.0, 0.0, 0.0, 1.0)
    assert scene.ambient == (0.0, 0.0, 0.0)
    assert scene.lighting == "phong"
    assert scene.objects == ()
    # No camera and no lights given: framed and lit by the default rig when rendered.
    assert scene.camera is None and scene.lights is None
    assert Scene.from_dict({"lights": []}).lights == ()
    assert scene.materials == {"default": Material()}
    cam = Camera()
    assert (cam.eye, cam.target, cam.up) == ((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    assert (cam.projection, cam.fovy, cam.aspect, cam.near, cam.far) == \
           ("perspective", 45.0, None, 0.1, 100.0)
    assert (cam.left, cam.right, cam.bottom, cam.top, cam.reverse_z) == (None,) * 4 + (False,)

    m = Material()
    assert (m.ambient, m.diffuse, m.specular, m.emissive, m.shininess, m.alpha) == \
           ((0.2,) * 3, (0.8,) * 3, (0.0,) * 3, (0.0,) * 3, 32.0, 1.0)

    spot = Scene.from_dict({"lights": [{"type": "spot", "position": [0, 1, 0],
                                        "direction": [0, -1, 0]}]}).lights[0]
    assert (spot.ambient, spot.diffuse, spot.specular) == ((0.0,) * 3, (1.0,) * 3, (1.0,) * 3)
    assert (spot.attenuation, spot.cutoff, spot.exponent, spot.space) == \
           ((1.0, 0.0, 0.0), 30.0, 10.0, "world")

    obj = Scene.from_dict({"objects": [{"mesh": "cube"}]}).objects[0]
    # material None: a file's own materials, else the scene's "default" (issue 11)
    assert (obj.material, obj.shading, obj.two_sided) == (None, "phong", False)
    assert (obj.translate, obj.rotate, obj.scale) == \
           ((0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0), (1.0, 1.0, 1.0))
    assert (obj.bezier, obj.segments, obj.subdivisions, obj.tolerance, obj.tolerance_px) == \
           (None,) * 5


def test_user_defined_default_material_replaces_the_builtin() -> None:
    scene = Scene.from_dict({"materials": {"default": {"diffuse": [1, 0, 0]}},
                             "objects": [{"mesh": "cube"}]})
    assert scene.materials == {"default": Material(diffuse=(1.0, 0.0, 0.0))}


def test_infinite_far_plane_from_toml(tmp_path: Path) -> None:
    for projection, extra in (("perspective", ""),
                              ("frustum", "left = -1\nright = 1\nbottom = -1\ntop = 1\n")):
        path = tmp_path / f"{projection}.toml"
        path.write_text(f'[camera]\nprojection = "{projection}"\n{extra}far = inf\n')
        assert load_scene(path).camera.far == math.inf


def test_ortho_allows_near_at_or_behind_the_eye() -> None:
    for near in (0.0, -5.0):
        cam = Camera(projection="ortho", left=-1, right=1, bottom=-1, top=1, near=near, far=1)
        assert cam.near == near


def test_numpy_inputs_are_accepted_and_converted() -> None:
    cam = Camera(eye=np.array([0.0, 0.0, 3.0]), target=np.zeros(3, dtype=np.float32),
                 fovy=np.float32(30.0), near=np.int64(1))
    assert cam.eye == (0.0, 0.0, 3.0) and type(cam.eye[0]) is float
    assert cam.fovy == 30.0 and type(cam.fovy) is float and cam.near == 1.0


def test_closed_ends_of_ranges_are_accepted() -> None:
    spot = Light(type="spot", position=(0, 1, 0), direction=(0, -1, 0), cutoff=90, exponent=0)
    assert (spot.cutoff, spot.exponent) == (90.0, 0.0)
    assert Material(shininess=0, alpha=0).alpha == 0.0 and Material(alpha=1).alpha == 1.0
    assert Material(diffuse=(0, 5, 0)).diffuse == (0.0, 5.0, 0.0)       # above 1: allowed
    assert Scene(background=(1, 1, 1, 0)).background == (1.0, 1.0, 1.0, 0.0)
    assert Camera(fovy=1e-3, near=1e-6, far=1e9, aspect=1e-3).fovy == 1e-3
    assert Camera(fovy=179.9, aspect=1e3).fovy == 179.9
    assert SceneObject(mesh="sphere", segments=3).segments == 3
    assert SceneObject(bezier="teapot", subdivisions=1).subdivisions == 1
    assert SceneObject(mesh="cube", rotate=(0, 0, 0, 0)).rotate == (0.0, 0.0, 0.0, 0.0)
    assert SceneObject(mesh="cube", scale=(-1, 1, 1)).scale == (-1.0, 1.0, 1.0)
    lights = tuple(Light(type="point", position=(0, i, 0)) for i in range(8))
    assert len(Scene(lights=lights).lights) == 8


def test_light_on_the_surface_has_a_positive_denominator() -> None:
    # a > 0, b, c >= 0: at d = 0 the denominator is a, never 0.
    light = Light(type="point", position=(0, 0, 0), attenuation=(0.5, 0, 3))
    a, b, c = light.attenuation
    assert a + b * 0.0 + c * 0.0 ** 2 == 0.5


# --------------------------------------------------------------------------- paths

def test_relative_paths_are_relative_to_the_scene_file(tmp_path: Path, monkeypatch) -> None:
    scene_dir = tmp_path / "scenes"
    (scene_dir / "assets").mkdir(parents=True)
    mesh = scene_dir / "assets" / "m.stl"
    mesh.write_bytes(b"solid x\nendsolid x\n")
    (tmp_path / "shared.bpt").write_text("0\n")
    path = scene_dir / "s.toml"
    path.write_text('[[objects]]\nmesh = "assets/m.stl"\n[[objects]]\nbezier = "../shared.bpt"\n')
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)           # the working directory must not matter
    scene = load_scene(path)
    assert scene.objects[0].mesh == str(mesh.resolve())
    assert scene.objects[1].bezier == str((tmp_path / "shared.bpt").resolve())
    # A relative path to the scene file itself works too.
    assert load_scene(Path("..") / "scenes" / "s.toml") == scene


def test_from_dict_base_dir_and_cwd(tmp_path: Path, monkeypatch) -> None:
    (tmp_path / "a.ply").write_text("ply\n")
    d = {"objects": [{"mesh": "a.ply"}]}
    expected = str((tmp_path / "a.ply").resolve())
    assert Scene.from_dict(d, base_dir=tmp_path).objects[0].mesh == expected
    with pytest.raises(SceneError, match=r"objects\[0\]\.mesh: file not found"):
        Scene.from_dict(d, base_dir=tmp_path / "nowhere")
    monkeypatch.chdir(tmp_path)
    assert Scene.from_dict(d).objects[0].mesh == str((tmp_path / "a.ply").resolve())
    assert SceneObject(mesh="a.ply").mesh == str((tmp_path / "a.ply").resolve())


@pytest.mark.parametrize("ext", [".obj", ".stl", ".ply", ".off", ".glb", ".gltf", ".OBJ"])
def test_every_mesh_extension_is_accepted(tmp_path: Path, ext: str) -> None:
    f = tmp_path / f"m{ext}"
    f.write_text("")
    assert SceneObject(mesh=str(f)).mesh == str(f.resolve())


def test_directory_is_not_a_mesh_file(tmp_path: Path) -> None:
    d = tmp_path / "dir.obj"
    d.mkdir()
    with pytest.raises(SceneError, match="mesh: a directory, not a regular file: .*dir.obj"):
        SceneObject(mesh=str(d))


# --------------------------------------------------------------------------- load_scene errors

def test_syntax_error_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "broken.toml"
    path.write_text("[camera\neye = [0, 0, 5]\n")
    with pytest.raises(SceneError) as info:
        load_scene(path)
    assert str(path) in str(info.value) and "TOML syntax error" in str(info.value)
    assert "line 1" in str(info.value)        # tomllib's own message, with its position


def test_missing_scene_file(tmp_path: Path) -> None:
    with pytest.raises(SceneError, match="none.toml: scene file: file not found"):
        load_scene(tmp_path / "none.toml")


def test_validation_errors_from_a_file_name_file_and_field(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text('[camera]\nnear = -1\n')
    with pytest.raises(SceneError) as info:
        load_scene(path)
    assert str(info.value) == f"{path}: camera.near: must be > 0, got -1"


# --------------------------------------------------------------------------- bad inputs

def _valid() -> dict:
    return {
        "camera": {"eye": [0, 3, 4], "target": [0, 0, 0], "up": [0, 1, 0]},
        "lights": [{"type": "point", "position": [0, 1, 0.5]},
                   {"type": "spot", "position": [0, 4, 0], "direction": [0, -1, 0]},
                   {"type": "directional", "direction": [0, -1, 0]}],
        "materials": {"gold": {"diffuse": [1, 0.8, 0.2]}},
        "objects": [{"mesh": "plane", "material": "gold"}, {"mesh": "sphere"},
                    {"bezier": "teapot"}],
    }


_DELETE = object()


def _edit(d: dict, keys: tuple, value) -> dict:
    d = copy.deepcopy(d)
    node = d
    for k in keys[:-1]:
        node = node[k]
    if value is _DELETE:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value
    return d


NAN, INF = float("nan"), float("inf")
# (keys to set, value, field path the message must contain, value text it must contain)
BAD = [
    # unknown keys at every level
    (("lihgts",), [], "unknown key 'lihgts'", "did you mean 'lights'"),
    (("camera", "fov"), 45, "camera: unknown key 'fov'", "fovy"),
    (("lights", 0, "colour"), [1, 1, 1], "lights[0]: unknown key 'colour'", "diffuse"),
    (("materials", "gold", "shine"), 3, "materials.gold: unknown key 'shine'", "shininess"),
    (("objects", 1, "position"), [0, 0, 0], "objects[1]: unknown key 'position'", "translate"),
    # keys that have no effect for this variant
    (("lights", 2, "attenuation"), [1, 0.1, 0], "lights[2].attenuation", "[1, 0.1, 0]"),
    (("lights", 2, "position"), [0, 1, 0], "lights[2].position", "[0, 1, 0]"),
    (("lights", 0, "direction"), [0, -1, 0], "lights[0].direction", "[0, -1, 0]"),
    (("lights", 0, "cutoff"), 20, "lights[0].cutoff", "20"),
    (("lights", 2, "exponent"), 2, "lights[2].exponent", "2"),
    (("camera", "left"), -1, "camera.left", "-1"),
    (("objects", 0, "segments"), 8, "objects[0].segments", "'plane'"),
    (("objects", 1, "tolerance"), 0.1, "objects[1].tolerance", "0.1"),
    # wrong types; bool is not a number
    (("materials", "gold", "shininess"), "high", "materials.gold.shininess", "'high'"),
    (("camera", "fovy"), True, "camera.fovy", "true"),
    (("camera", "near"), "0.1", "camera.near", "'0.1'"),
    (("lights", 0, "diffuse"), [1, True, 1], "lights[0].diffuse", "[1, true, 1]"),
    (("lights", 0, "diffuse"), "white", "lights[0].diffuse", "'white'"),
    (("lights", 0, "type"), 1, "lights[0].type", "1"),
    (("objects", 0, "two_sided"), 1, "objects[0].two_sided", "got 1"),
    (("camera", "reverse_z"), "yes", "camera.reverse_z", "'yes'"),
    (("objects", 1, "segments"), 16.0, "objects[1].segments", "16.0"),
    (("objects", 2, "subdivisions"), 2.5, "objects[2].subdivisions", "2.5"),
    (("objects", 0, "mesh"), 3, "objects[0].mesh", "got 3"),
    (("objects", 0, "material"), ["gold"], "objects[0].material", "['gold']"),
    (("camera",), [0, 0, 5], "camera", "[0, 0, 5]"),
    (("lights",), {"type": "point"}, "lights", "[[lights]]"),
    (("lights", 1), "spot", "lights[1]", "'spot'"),
    (("materials", "gold"), 3, "materials.gold", "got 3"),
    (("objects",), "sphere", "objects", "'sphere'"),
    # wrong lengths
    (("lights", 0, "diffuse"), [1, 2], "lights[0].diffuse", "[1, 2]"),
    (("background",), [0, 0, 0], "background", "[0, 0, 0]"),
    (("ambient",), [0, 0, 0, 1], "ambient", "[0, 0, 0, 1]"),
    (("camera", "eye"), [0, 0], "camera.eye", "[0, 0]"),
    (("objects", 0, "rotate"), [30, 0, 1], "objects[0].rotate", "[30, 0, 1]"),
    (("objects", 0, "scale"), 2, "objects[0].scale", "got 2"),
    (("lights", 0, "attenuation"), [1, 0], "lights[0].attenuation", "[1, 0]"),
    # unknown material names and enum values
    (("objects", 1, "material"), "silver", "objects[1].material", "'silver'"),
    (("lighting",), "lambert", "lighting", "'lambert'"),
    (("camera", "projection"), "fisheye", "camera.projection", "'fisheye'"),
    (("lights", 1, "type"), "area", "lights[1].type", "'area'"),
    (("lights", 1, "space"), "object", "lights[1].space", "'object'"),
    (("objects", 2, "shading"), "smooth", "objects[2].shading", "'smooth'"),
    (("lights", 0, "type"), _DELETE, "lights[0].type", "missing"),
    # missing or unsupported files
    (("objects", 0, "mesh"), "nope.obj", "objects[0].mesh: file not found", "nope.obj"),
    (("objects", 0, "mesh"), "scene.blend", "objects[0].mesh", "'.blend'"),
    (("objects", 0, "mesh"), "Sphere", "objects[0].mesh", "Sphere"),
    (("objects", 2, "bezier"), "nope.bpt", "objects[2].bezier: file not found", "nope.bpt"),
    (("objects", 2, "bezier"), "utah.obj", "objects[2].bezier", "'.obj'"),
    (("objects", 1, "bezier"), "teapot", "objects[1].mesh", "both"),
    (("objects", 1, "mesh"), _DELETE, "objects[1].mesh", "neither"),
    # non-finite numbers everywhere
    (("background",), [0, 0, NAN, 1], "background", "nan"),
    (("ambient",), [INF, 0, 0], "ambient", "inf"),
    (("camera", "eye"), [0, NAN, 5], "camera.eye", "nan"),
    (("camera", "target"), [0, 0, -INF], "camera.target", "-inf"),
    (("camera", "up"), [0, INF, 0], "camera.up", "inf"),
    (("camera", "fovy"), NAN, "camera.fovy: must be finite", "nan"),
    (("camera", "aspect"), INF, "camera.aspect", "inf"),
    (("camera", "near"), NAN, "camera.near", "nan"),
    (("camera", "far"), NAN, "camera.far", "nan"),
    (("camera", "far"), -INF, "camera.far", "-inf"),
    (("lights", 0, "position"), [NAN, 0, 0], "lights[0].position", "nan"),
    (("lights", 1, "direction"), [0, -INF, 0], "lights[1].direction", "-inf"),
    (("lights", 0, "specular"), [INF, 1, 1], "lights[0].specular", "inf"),
    (("lights", 0, "attenuation"), [1, INF, 0], "lights[0].attenuation", "inf"),
    (("lights", 1, "cutoff"), NAN, "lights[1].cutoff", "nan"),
    (("lights", 1, "exponent"), INF, "lights[1].exponent", "inf"),
    (("materials", "gold", "shininess"), INF, "materials.gold.shininess", "inf"),
    (("materials", "gold", "alpha"), NAN, "materials.gold.alpha", "nan"),
    (("materials", "gold", "emissive"), [0, NAN, 0], "materials.gold.emissive", "nan"),
    (("objects", 0, "translate"), [INF, 0, 0], "objects[0].translate", "inf"),
    (("objects", 0, "rotate"), [NAN, 0, 1, 0], "objects[0].rotate", "nan"),
    (("objects", 0, "scale"), [1, 1, INF], "objects[0].scale", "inf"),
    (("objects", 2, "tolerance"), INF, "objects[2].tolerance", "inf"),
    (("objects", 2, "tolerance_px"), NAN, "objects[2].tolerance_px", "nan"),
    (("camera", "near"), 10 ** 400, "camera.near: must be finite", "1000"),
    # camera checks
    (("camera", "near"), -1, "camera.near: must be > 0", "-1"),
    (("camera", "near"), 0, "camera.near", "got 0"),
    (("camera", "far"), 0.1, "camera.far: must be > near", "0.1"),
    (("camera", "far"), 0.05, "camera.far", "0.05"),
    (("camera", "fovy"), 0, "camera.fovy", "got 0"),
    (("camera", "fovy"), 180, "camera.fovy", "180"),
    (("camera", "fovy"), -30.0, "camera.fovy", "-30.0"),
    (("camera", "aspect"), 0, "camera.aspect: must be in [1e-15, 1e+15]", "got 0"),
    (("camera", "aspect"), -1.5, "camera.aspect", "-1.5"),
    (("camera", "target"), [0, 3, 4], "camera.target: must differ from camera.eye", "[0, 3, 4]"),
    (("camera", "up"), [0, -3, -4], "camera.up: must not be parallel", "[0, -3, -4]"),
    (("camera", "up"), [0, 0, 0], "camera.up: must be non-zero", "[0, 0, 0]"),
    # lights: attenuation, spot cone, direction
    (("lights", 1, "attenuation"), [0, 0, 1], "lights[1].attenuation", "[0, 0, 1]"),
    (("lights", 0, "attenuation"), [0, 0, 0], "lights[0].attenuation", "[0, 0, 0]"),
    (("lights", 0, "attenuation"), [-1, 0, 0], "lights[0].attenuation", "[-1, 0, 0]"),
    (("lights", 0, "attenuation"), [1, -0.5, 0], "lights[0].attenuation", "[1, -0.5, 0]"),
    (("lights", 0, "attenuation"), [1, 0, -1e-9], "lights[0].attenuation", "[1, 0, -1e-09]"),
    (("lights", 1, "cutoff"), 0, "lights[1].cutoff", "got 0"),
    (("lights", 1, "cutoff"), 90.5, "lights[1].cutoff", "90.5"),
    (("lights", 1, "exponent"), -1, "lights[1].exponent", "-1"),
    (("lights", 1, "direction"), [0, 0, 0], "lights[1].direction: must be non-zero", "[0, 0, 0]"),
    (("lights", 2, "direction"), [0, 0, 0], "lights[2].direction: must be non-zero", "[0, 0, 0]"),
    (("lights", 1, "direction"), _DELETE, "lights[1].direction: required", "spot"),
    (("lights", 0, "position"), _DELETE, "lights[0].position: required", "point"),
    (("lights",), [{"type": "point", "position": [0, 1, 0]}] * 9, "lights", "got 9"),
    # colours and material ranges
    (("lights", 0, "diffuse"), [1, -0.1, 1], "lights[0].diffuse", "[1, -0.1, 1]"),
    (("ambient",), [-1, 0, 0], "ambient", "[-1, 0, 0]"),
    (("background",), [0, 0, 0, 1.5], "background", "[0, 0, 0, 1.5]"),
    (("materials", "gold", "specular"), [0, 0, -1], "materials.gold.specular", "[0, 0, -1]"),
    (("materials", "gold", "shininess"), -1, "materials.gold.shininess", "-1"),
    (("materials", "gold", "alpha"), 1.5, "materials.gold.alpha", "1.5"),
    (("materials", "gold", "alpha"), -0.1, "materials.gold.alpha", "-0.1"),
    # object transforms and tessellation options
    (("objects", 0, "rotate"), [30, 0, 0, 0], "objects[0].rotate", "[30, 0, 0, 0]"),
    (("objects", 0, "scale"), [2, 0, 2], "objects[0].scale", "[2, 0, 2]"),
    (("objects", 1, "segments"), 2, "objects[1].segments: must be >= 3", "got 2"),
    (("objects", 2, "subdivisions"), 0, "objects[2].subdivisions: must be >= 1", "got 0"),
    (("objects", 2, "tolerance"), 0, "objects[2].tolerance: must be > 0", "got 0"),
    (("objects", 2, "tolerance_px"), -0.5, "objects[2].tolerance_px", "-0.5"),
]


@pytest.mark.parametrize("keys, value, field_path, shown", BAD,
                         ids=[".".join(map(str, b[0])) + ("=deleted" if b[1] is _DELETE else f"={b[1]!r}"[:40])
                              for b in BAD])
def test_bad_input_names_field_and_value(keys, value, field_path, shown) -> None:
    d = _edit(_valid(), keys, value)
    with pytest.raises(SceneError) as info:
        Scene.from_dict(d)
    message = str(info.value)
    assert field_path in message, message
    assert shown in message, message
    assert isinstance(info.value, ValueError)


def test_the_valid_base_of_the_bad_table_is_valid() -> None:
    # Otherwise every row above could pass for the wrong reason.
    scene = Scene.from_dict(_valid())
    assert len(scene.lights) == 3 and len(scene.objects) == 3


def test_bad_table_variants_in_other_projections() -> None:
    ortho = {"projection": "ortho", "left": -1, "right": 1, "bottom": -1, "top": 1}
    frustum = dict(ortho, projection="frustum")
    cases = [
        (dict(ortho, far=INF), "camera.far: must be finite for the ortho", "inf"),
        (dict(ortho, near=2, far=2), "camera.far: must be > near", "2"),
        (dict(ortho, fovy=45), "camera.fovy: only for the perspective", "45"),
        (dict(ortho, aspect=1.5), "camera.aspect: only for the perspective", "1.5"),
        (dict(frustum, near=0), "camera.near: must be > 0", "got 0"),
        (dict(frustum, right=-1), "camera.right: must differ from left", "-1"),
        (dict(frustum, top=-1), "camera.top: must differ from bottom", "-1"),
        (dict(frustum, top=NAN), "camera.top", "nan"),
        (dict(frustum, left=True), "camera.left", "true"),
        ({k: v for k, v in frustum.items() if k != "bottom"}, "camera.bottom: required", "frustum"),
    ]
    for cam, field_path, shown in cases:
        with pytest.raises(SceneError) as info:
            Scene.from_dict({"camera": cam})
        assert field_path in str(info.value) and shown in str(info.value), str(info.value)


def test_attenuation_zero_message_explains_the_rule() -> None:
    d = _edit(_valid(), ("lights", 1, "attenuation"), [0, 0, 1])
    with pytest.raises(SceneError) as info:
        Scene.from_dict(d)
    assert str(info.value) == ("lights[1].attenuation: a + b*d + c*d^2 must be > 0 for all "
                               "d >= 0; the constant term a must be > 0, got [0, 0, 1]")


def test_direct_construction_validates_too() -> None:
    with pytest.raises(SceneError, match=r"^camera\.near: must be > 0, got -1\.0$"):
        Camera(near=-1.0)
    with pytest.raises(SceneError, match="attenuation: not used by directional"):
        Light(type="directional", direction=(0, -1, 0), attenuation=(1, 0.1, 0))
    with pytest.raises(SceneError, match=r"objects\[0\]\.material: unknown material 'gold'"):
        Scene(objects=(SceneObject(mesh="cube", material="gold"),))
    with pytest.raises(SceneError, match=r"lights\[0\]: expected a Light"):
        Scene(lights=({"type": "point"},))
    with pytest.raises(SceneError, match="camera: expected a Camera"):
        Scene(camera={"eye": [0, 0, 5]})


@pytest.mark.parametrize("scale", [1.0, 1e-150, 1e37])     # eye within float32 (3.4e38)
def test_up_parallel_rule_matches_the_cross_product_formula(scale: float) -> None:
    # eye on +z looking at the origin: dir = (0, 0, -5) * scale. An up vector with a
    # perpendicular part eps is parallel iff |up x dir| <= 1e-12 |up| |dir|.
    eye = (0.0, 0.0, 5.0 * scale)
    for eps, parallel in ((0.0, True), (1e-13, True), (1e-11, False), (1e-3, False)):
        up = (eps, 0.0, 1.0)
        up_n = np.array(up) / np.linalg.norm(up)
        dir_n = np.array([0.0, 0.0, -1.0])
        assert (np.linalg.norm(np.cross(up_n, dir_n)) <= 1e-12) == parallel
        if parallel:
            with pytest.raises(SceneError, match="camera.up: must not be parallel"):
                Camera(eye=eye, up=up)
        else:
            assert Camera(eye=eye, up=up).up == up


# --------------------------------------------------------------------------- fixtures for the CLI

BAD_FILES = sorted(SCENES.glob("bad_*.toml"))


def _expectations(path: Path) -> tuple[str, str]:
    text = path.read_text()
    field_path = re.search(r"^# expect-path: (.+)$", text, re.M).group(1)
    shown = re.search(r"^# expect-value: (.+)$", text, re.M).group(1)
    return field_path, shown


def test_there_are_bad_fixtures() -> None:
    assert len(BAD_FILES) >= 30


@pytest.mark.parametrize("path", BAD_FILES, ids=[p.stem for p in BAD_FILES])
def test_bad_fixture_files(path: Path) -> None:
    field_path, shown = _expectations(path)
    with pytest.raises(SceneError) as info:
        load_scene(path)
    message = str(info.value)
    assert message.startswith(f"{path}: "), message
    assert field_path in message and shown in message, message
    assert "\n" not in message.strip() or "syntax" in message   # one line for the command


def test_minimal_fixture_is_a_lit_plane() -> None:
    scene = load_scene(SCENES / "minimal.toml")
    assert [o.mesh for o in scene.objects] == ["plane"]
    assert [(light.type, light.position) for light in scene.lights] == [("point", (0.0, 1.0, 0.5))]


def test_docs_examples_load(tmp_path: Path) -> None:
    doc = (ROOT / "docs" / "scene-format.md").read_text()
    blocks = re.findall(r"```toml\n(.*?)```", doc, re.S)
    assert len(blocks) >= 3
    for i, block in enumerate(blocks):
        path = tmp_path / f"doc{i}.toml"
        path.write_text(block)
        load_scene(path)
    full = load_scene(tmp_path / "doc0.toml")
    assert len(full.lights) == 3 and len(full.objects) == 4 and full.camera.far == math.inf


# --------------------------------------------------------------------------- property-based

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)
non_negative = st.floats(min_value=0.0, max_value=10.0, allow_nan=False)
vec3 = st.tuples(finite, finite, finite)
colour3 = st.tuples(non_negative, non_negative, non_negative)
non_zero = finite.filter(lambda x: x != 0.0)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(eye=vec3, target=vec3, up=vec3, light_pos=vec3, light_dir=vec3, diffuse=colour3,
       att=st.tuples(st.floats(min_value=1e-6, max_value=10.0), non_negative, non_negative),
       kd=colour3, shininess=st.floats(min_value=0.0, max_value=1e4), alpha=st.floats(0.0, 1.0),
       translate=vec3, rotate=st.tuples(finite, finite, finite, finite),
       scale=st.tuples(non_zero, non_zero, non_zero),
       fovy=st.floats(min_value=1e-3, max_value=179.9), near=st.floats(1e-6, 1e3),
       far_factor=st.floats(1.0001, 1e6))
def test_random_valid_vectors_round_trip(eye, target, up, light_pos, light_dir, diffuse, att, kd,
                                         shininess, alpha, translate, rotate, scale, fovy, near,
                                         far_factor) -> None:
    direction = np.subtract(target, eye)
    # The independent validity rule (NumPy, float64): a camera frame exists.
    assume(np.linalg.norm(direction) > 0 and np.linalg.norm(up) > 0)
    u = np.array(up) / np.linalg.norm(up)
    n = direction / np.linalg.norm(direction)
    assume(np.linalg.norm(np.cross(u, n)) > 1e-9)
    assume(np.linalg.norm(light_dir) > 0)
    assume(rotate[0] == 0.0 or np.linalg.norm(rotate[1:]) > 0)
    sizes = np.abs(scale)          # ranges.SIZE_MIN and SCALE_RATIO_MAX: what float32 normals carry
    assume(sizes.min() >= 1e-15 and sizes.max() <= 1e11 * sizes.min())
    far = near * far_factor
    d = {
        "camera": {"eye": list(eye), "target": list(target), "up": list(up), "fovy": fovy,
                   "near": near, "far": far},
        "lights": [{"type": "spot", "position": list(light_pos), "direction": list(light_dir),
                    "diffuse": list(diffuse), "attenuation": list(att)}],
        "materials": {"m": {"diffuse": list(kd), "shininess": shininess, "alpha": alpha}},
        "objects": [{"mesh": "cube", "material": "m", "translate": list(translate),
                     "rotate": list(rotate), "scale": list(scale)}],
    }
    scene = Scene.from_dict(d)
    # Stored exactly as given (Python floats, no rounding).
    assert scene.camera.eye == eye and scene.camera.target == target and scene.camera.up == up
    assert (scene.camera.fovy, scene.camera.near, scene.camera.far) == (fovy, near, far)
    light = scene.lights[0]
    assert (light.position, light.direction, light.diffuse, light.attenuation) == \
           (light_pos, light_dir, diffuse, att)
    assert scene.materials["m"] == Material(diffuse=kd, shininess=shininess, alpha=alpha)
    obj = scene.objects[0]
    assert (obj.translate, obj.rotate, obj.scale) == (translate, rotate, scale)
    # Round trip through the dict.
    assert Scene.from_dict(scene.to_dict()) == scene


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(values=st.lists(st.one_of(st.booleans(), st.text(max_size=3), st.none()),
                       min_size=3, max_size=3))
def test_non_numbers_in_vectors_are_rejected(values) -> None:
    with pytest.raises(SceneError, match=r"lights\[0\]\.diffuse: expected 3 numbers"):
        Scene.from_dict({"lights": [{"type": "point", "position": [0, 1, 0],
                                     "diffuse": values}]})

"""Every public object pickles and comes back equal: in this process, through a spawned process
(as renderer.batch's workers get their scenes and send their results) and through Ray (slow)."""
from __future__ import annotations

import dataclasses
import multiprocessing
import operator
import pickle
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest

import renderer
from helpers import write_tetra
from renderer import errors
from renderer.dataset import BatchResult
from renderer.framing import mesh_file_scene
from renderer.geometry import FileMaterial, Texture
from renderer.resources import default_scene_path
from renderer.scene import Camera, Light, Material, Scene, SceneObject, as_scene


def public_objects(directory: Path) -> dict[str, object]:
    texture = Texture(np.arange(4 * 3 * 3, dtype=np.uint8).reshape(4, 3, 3))
    material = FileMaterial(ambient=0.3, diffuse=(0.9, 0.5, 0.1), shininess=1e6, alpha=0.5, texture=texture)
    mesh = renderer.Mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 1]], [[0, 1, 2], [1, 3, 2]],
                         normals=[[0, 0, 1]] * 4, colors=np.full((4, 3), 200, np.uint8),
                         uvs=[[0, 0], [1, 0], [0, 1], [1, 1]],
                         groups=[0, 0], materials=(material,))
    size = (6, 4)
    frame = renderer.Frame(color=np.full((*size, 4), 7, np.uint8), depth=np.full(size, 0.5, np.float32),
                           linear_depth=np.full(size, np.inf, np.float32), normal=np.ones((*size, 3), np.float32),
                           object_id=np.arange(24, dtype=np.int32).reshape(size), gl_renderer="llvmpipe",
                           projection=np.diag([1.0, 2.0, 3.0, 1.0]), reverse_z=True,
                           edge_mask=np.eye(6, 4, dtype=bool))
    return {
        "the default scene": as_scene(default_scene_path()),
        "a scene of a renderer.Mesh": Scene(materials={"m": Material(texture=texture)},
                                            objects=(SceneObject(mesh=mesh, material="m"),)),
        "a mesh file's scene": mesh_file_scene(write_tetra(directory)),
        "Mesh": mesh, "Texture": texture, "FileMaterial": material, "FileMaterial()": FileMaterial(),
        "Camera": Camera(projection="intrinsics", fx=30.0, fy=30.0, cx=15.5, cy=11.5, far=float("inf")),
        "Light": Light(type="spot", position=(1.0, 2.0, 3.0), direction=(0.0, -1.0, 0.0), cutoff=30.0),
        "Material": Material(diffuse=(0.1, 0.2, 0.3), texture=texture, texture_wrap="mirror"),
        "SceneObject": SceneObject(mesh="sphere", segments=12, scale=(1.0, 2.0, 1.0)),
        "Frame": frame,
        "BatchResult": BatchResult(out=directory / "out", rendered=3, skipped=2, failed={"a": "a.toml: broken"},
                                   redone={"its PNG does not decode": 1}, seconds=1.5),
        **{name: getattr(errors, name)(f"field: a {name}") for name in
           ("RendererError", "SceneError", "ShaderError", "ContextError", "OutputError", "RendererWarning")},
    }


def assert_same(name: str, back, original) -> None:
    assert type(back) is type(original), name
    if isinstance(original, renderer.Frame):          # arrays: field by field, dtypes too
        for field in dataclasses.fields(original):
            a, b = getattr(original, field.name), getattr(back, field.name)
            if isinstance(a, np.ndarray):
                assert a.dtype == b.dtype and np.array_equal(a, b), (name, field.name)
            else:
                assert a == b, (name, field.name)
    elif isinstance(original, BaseException):
        assert back.args == original.args, name
    else:
        assert back == original, name
    if isinstance(original, renderer.Mesh):           # read-only again, and for good
        assert back.key == original.key and not back.positions.flags.writeable
        with pytest.raises(ValueError):
            back.positions.setflags(write=True)


def test_every_public_object_pickles_and_comes_back_equal(tmp_path):
    objects = public_objects(tmp_path)
    for name, original in objects.items():
        for protocol in (2, pickle.HIGHEST_PROTOCOL):
            assert_same(name, pickle.loads(pickle.dumps(original, protocol)), original)
    # Through a spawned process, there and back (itemgetter(0) returns what it was sent).
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        returned = list(pool.map(operator.itemgetter(0), [(value,) for value in objects.values()]))
    for (name, original), back in zip(objects.items(), returned):
        assert_same(name, back, original)


@pytest.mark.slow
def test_every_public_object_goes_through_ray(tmp_path):
    ray = pytest.importorskip("ray", reason="the ray extra: pip install -e '.[ray]'")
    objects = public_objects(tmp_path)
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        echo = ray.remote(lambda value: value)
        returned = ray.get([echo.remote(value) for value in objects.values()])
    finally:
        ray.shutdown()
    for (name, original), back in zip(objects.items(), returned):
        assert_same(name, back, original)

"""Scenes from what users give (a shipped scene's name, a .toml file, a bare mesh file) and the
defaults of a scene that sets no camera or lights: a camera that frames the objects' bounding box
from a three-quarter view above, and a light rig that moves with the camera.

The projected box is centred and its larger side fills FILL of the image's shorter side
(docs/scene-format.md, "Mesh files as scenes"); overrides of eye, target and fovy keep it lit.
"""
from __future__ import annotations

import math
import os
from dataclasses import replace
from pathlib import Path

import numpy as np

from . import transforms
from .errors import SceneError
from .resources import shipped_scenes
from .formats import is_mesh_file
from .scene import Camera, Light, Material, Scene, SceneObject, as_scene, load_scene

FILL = 0.75                      # the projected box's larger side / the image's shorter side
# From the target towards the eye: 45 degrees around from the front (+z) towards +x, 30 above.
VIEW_DIRECTION = (math.cos(math.radians(30)) * math.sin(math.radians(45)), math.sin(math.radians(30)),
                  math.cos(math.radians(30)) * math.cos(math.radians(45)))
DEFAULT_FOVY = 40.0
BACKGROUND = (0.2, 0.2, 0.22, 1.0)
AMBIENT = (0.1, 0.1, 0.1)
# A key light from above left of the camera and a weaker fill from the right, both moving
# with the camera (space = "camera"), so any view of the model shows its shape.
LIGHTS = (
    Light(type="directional", direction=(-0.4, -0.6, -1.0), diffuse=(0.8, 0.8, 0.8),
          specular=(0.4, 0.4, 0.4), space="camera"),
    Light(type="directional", direction=(0.7, 0.1, -0.5), diffuse=(0.3, 0.3, 0.3),
          specular=(0.0, 0.0, 0.0), space="camera"),
)
MATERIAL = Material(ambient=(0.8, 0.8, 0.8), diffuse=(0.8, 0.8, 0.8), specular=(0.25, 0.25, 0.25),
                    shininess=40.0)


def _ndc(corners: np.ndarray, camera: Camera, width: int, height: int) -> np.ndarray:
    view = transforms.look_at(camera.eye, camera.target, camera.up)
    projection = transforms.perspective(camera.fovy, width / height, camera.near, camera.far)
    clip = np.hstack([corners, np.ones((len(corners), 1))]) @ (projection @ view).T
    return clip[:, :2] / clip[:, 3:4]


def box_corners(bounds: np.ndarray) -> np.ndarray:
    lo, hi = np.asarray(bounds, dtype=np.float64)
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def projected_fill(bounds, camera: Camera, width: int, height: int):
    """(fill, (dx, dy)): the projected box's larger side over the shorter image side, and the
    offset of its centre from the image centre, in units of the shorter side."""
    ndc = _ndc(box_corners(bounds), camera, width, height)
    pixels = (ndc + 1.0) * 0.5 * np.array([width, height])
    low, high = pixels.min(0), pixels.max(0)
    short = min(width, height)
    centre = (low + high) / 2 - np.array([width, height]) / 2
    return float((high - low).max() / short), tuple(centre / short)


def _clip_planes(camera: Camera, centre: np.ndarray, radius: float) -> Camera:
    """near and far around the box's bounding sphere as seen from the eye."""
    distance = float(np.linalg.norm(np.asarray(camera.eye) - centre))
    near = max(distance - 1.5 * radius, distance * 1e-3, 1e-6 * radius)
    far = max(distance + 1.5 * radius, near * 2.0)
    return replace(camera, near=near, far=far)


def framing_camera(bounds, width: int, height: int, fovy: float = DEFAULT_FOVY) -> Camera:
    """A perspective camera looking at the box along VIEW_DIRECTION whose projection of the box
    is centred and fills FILL of the shorter image side (a few fixed-point steps: the projected
    size is nearly inversely proportional to the distance)."""
    bounds = np.asarray(bounds, dtype=np.float64)
    centre = bounds.mean(axis=0)
    radius = float(np.linalg.norm(bounds[1] - bounds[0])) / 2 or 1.0
    direction = np.array(VIEW_DIRECTION)
    half_short = math.radians(fovy) / 2
    if width < height:           # the horizontal field of view is the narrower one
        half_short = math.atan(math.tan(half_short) * width / height)
    distance = radius / math.sin(half_short) * 0.75 / FILL
    target = centre.copy()
    camera = None
    for _ in range(8):
        camera = _clip_planes(Camera(eye=tuple(target + distance * direction), target=tuple(target),
                                     fovy=fovy), centre, radius)
        fill, (dx, dy) = projected_fill(bounds, camera, width, height)
        if abs(fill - FILL) < 1e-3 and max(abs(dx), abs(dy)) < 1e-3:
            break
        # Move the target (and the eye with it) so that the projected centre goes to the middle.
        view = transforms.look_at(camera.eye, camera.target, camera.up)
        right, up = view[0, :3], view[1, :3]
        scale = 2 * distance * math.tan(half_short)           # world size of the shorter side at the target
        target = target + (right * dx + up * dy) * scale
        distance *= fill / FILL
    return camera


def mesh_file_scene(path) -> Scene:
    """The scene `renderer render model.obj` draws: the file's mesh with its own materials and
    vertex colours (MATERIAL where it has none) on BACKGROUND under AMBIENT, with no camera and
    no lights of its own, so it is framed (framing_camera) and lit (LIGHTS) when rendered."""
    return Scene(background=BACKGROUND, ambient=AMBIENT, materials={"default": MATERIAL},
                 objects=(SceneObject(mesh=os.fspath(path)),))


def scene_of(source) -> Scene:
    """What every entry point renders, from what a user gives: a Scene; a dict (Scene.from_dict);
    the name of a shipped scene ("teapot", "teapots": resources.shipped_scenes); a .toml file;
    or a mesh file (mesh_file_scene: framed and lit by default)."""
    if isinstance(source, Scene):                 # every frame of a Renderer's loop: first
        return source
    if isinstance(source, str) and source in shipped_scenes():
        return load_scene(shipped_scenes()[source])
    if is_mesh_file(source):
        return mesh_file_scene(source)
    return as_scene(source)


def moved_camera(camera: Camera, corners: np.ndarray, *, eye=None, target=None, fovy=None) -> Camera:
    """A camera with eye, target and fovy replaced where given. For a framed camera (corners: the
    world corners of what it frames) a new eye without a target looks at the box's centre, and
    near and far follow the eye around the box's bounding sphere."""
    changes = {name: tuple(value) for name, value in (("eye", eye), ("target", target)) if value is not None}
    if fovy is not None:
        if camera.projection != "perspective":
            raise SceneError(f"camera.fovy: only for the perspective projection (the camera's is "
                             f"{camera.projection}), got {fovy!r}")
        changes["fovy"] = fovy
    if corners is None or not len(corners):
        return replace(camera, **changes)
    low, high = corners.min(axis=0), corners.max(axis=0)
    centre = (low + high) / 2
    if eye is not None and target is None:
        changes["target"] = tuple(centre.tolist())
    camera = replace(camera, **changes)
    if eye is None:
        return camera
    radius = float(np.linalg.norm(high - low)) / 2 or 1.0
    return _clip_planes(camera, centre, radius)


# --ground: a white plane that receives shadows under a framed model (GROUND_SIZE times its box's
# larger horizontal side across, at the box's lowest y), so that its shadow has somewhere to fall.
GROUND_SIZE = 4.0
GROUND_MATERIAL = Material(ambient=(1.0, 1.0, 1.0), diffuse=(1.0, 1.0, 1.0), specular=(0.0, 0.0, 0.0))


def with_shadows(scene: Scene) -> Scene:
    """The scene with `shadows = true` on every light (the default rig's where it sets none)."""
    lights = LIGHTS if scene.lights is None else scene.lights
    return replace(scene, lights=tuple(replace(light, shadows=True) for light in lights))


def with_ground(scene: Scene, corners: np.ndarray) -> Scene:
    """A complete scene (camera and lights set) with a ground plane under the objects whose world
    box corners are given; the camera's far plane moved out to hold the whole plane."""
    low, high = corners.min(axis=0), corners.max(axis=0)
    half = GROUND_SIZE / 2 * max(float(high[0] - low[0]), float(high[2] - low[2]), 1e-6)
    centre = ((low[0] + high[0]) / 2, float(low[1]), (low[2] + high[2]) / 2)
    materials = {**scene.materials, "ground": GROUND_MATERIAL}
    # The model's lowest point rests on the plane: the plane casts no shadow (nothing is below it).
    ground = SceneObject(mesh="plane", material="ground", translate=centre, scale=(half, 1.0, half),
                         casts_shadows=False)
    camera = scene.camera
    reach = float(np.linalg.norm(np.asarray(camera.eye) - np.asarray(centre))) + half * math.sqrt(2.0)
    if camera.far != math.inf and camera.far < reach:
        camera = replace(camera, far=reach)
    return replace(scene, camera=camera, materials=materials, objects=scene.objects + (ground,))

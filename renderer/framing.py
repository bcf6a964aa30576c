"""A scene for a bare mesh file (`renderer render model.obj`): the mesh, default lights and a
camera that frames its bounding box from a three-quarter view above.

The projected box is centred and its larger side fills FILL of the image's shorter side
(docs/scene-format.md, "Mesh files as scenes"); overrides of eye, target and fovy keep it lit.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from . import transforms
from .mesh import bounds_of, load_geometry
from .scene import Camera, Light, Material, Scene, SceneObject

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


def mesh_file_scene(path, width: int, height: int, *, eye=None, target=None, fovy=None) -> Scene:
    """The scene `renderer render model.obj` draws: the file's mesh with its own materials and
    vertex colours (MATERIAL where it has none) under LIGHTS, framed by framing_camera; eye, target and fovy override the view
    (near and far follow the eye; a given eye without a target looks at the box's centre)."""
    source = load_geometry(path, "scene")
    bounds = bounds_of(source.positions)
    camera = framing_camera(bounds, width, height, DEFAULT_FOVY if fovy is None else fovy)
    if eye is not None or target is not None:
        # A new eye without a target looks at the box's centre.
        default_target = tuple(bounds.mean(axis=0)) if eye is not None else camera.target
        camera = replace(camera, eye=tuple(eye) if eye is not None else camera.eye,
                         target=tuple(target) if target is not None else default_target)
        radius = float(np.linalg.norm(bounds[1] - bounds[0])) / 2 or 1.0
        camera = _clip_planes(camera, bounds.mean(axis=0), radius)
    return Scene(background=BACKGROUND, ambient=AMBIENT, camera=camera, lights=LIGHTS,
                 materials={"default": MATERIAL}, objects=(SceneObject(mesh=source),))

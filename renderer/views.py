"""Many views of one scene: cameras on an orbit, a scene seen through another camera, and what a
dataset needs to know of each view (OpenCV's K, world-to-camera and camera-to-world matrices).

`orbit` turns the scene's own camera about its up axis through the target; `Renderer.render_views`
(pipeline.py) renders a list of cameras with the Renderer's caches.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
from typing import Any, Iterable

import numpy as np

from . import limits, transforms
from .errors import SceneError
from .prepare import projection_matrix
from .framing import scene_of
from .scene import Camera, Scene

__all__ = ["orbit", "with_camera", "cameras_of", "camera_record", "check_views"]

# |horizontal part of eye - target| below this fraction of |eye - target|: the camera looks
# (almost) along its up axis and has no azimuth to turn from.
_ON_AXIS_TOL = 1e-9


def check_views(n: Any, field: str = "n") -> int:
    """n as an int in [1, MAX_VIEWS], else SceneError naming `field`."""
    if isinstance(n, bool) or not isinstance(n, numbers.Integral):
        raise SceneError(f"{field}: expected a positive integer, got {n!r}")
    if not 1 <= n <= limits.MAX_VIEWS:
        raise SceneError(f"{field}: must be in [1, {limits.MAX_VIEWS}] (MAX_VIEWS), got {n!r}")
    return int(n)


def _number_in(value: Any, field: str, low: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise SceneError(f"{field}: expected a finite number, got {value!r}")
    if not low < value < high:
        raise SceneError(f"{field}: must be in ({low:g}, {high:g}), got {value!r}")
    return float(value)


def orbit(scene: Scene | Camera | Any, n: int, elevation: float | None = None,
          radius: float | None = None) -> list[Camera]:
    """n cameras around the scene's target at equal azimuth steps of 360 / n degrees about the
    camera's up axis (counter-clockwise seen from above it, the right-hand rule), starting at
    the scene's own camera: view 0 IS scene.camera and view n - 1 is one step before it again,
    so a loop through them is seamless. Every other field (projection, up, near, far) is kept.

    scene: a Scene, dict, .toml path or a Camera. elevation: degrees above the plane through the
    target perpendicular to up, in (-90, 90) (None: the camera's own). radius: distance from the
    target, > 0 (None: the camera's own). With either given, view 0 is the scene's camera moved
    to that elevation or radius at its own azimuth.
    """
    camera = scene if isinstance(scene, Camera) else scene_of(scene).camera
    if camera is None:
        raise SceneError("camera: the scene sets no camera (it is framed when rendered, at the image's size); "
                         "orbit needs one: Renderer(w, h).framed(scene) gives the scene as it is rendered")
    n = check_views(n, "n")
    target = np.array(camera.target)
    offset = np.array(camera.eye) - target
    axis = np.array(camera.up) / np.linalg.norm(camera.up)
    distance = float(np.linalg.norm(offset))
    horizontal = offset - (offset @ axis) * axis
    across = float(np.linalg.norm(horizontal))
    if across <= _ON_AXIS_TOL * distance:
        raise SceneError(f"camera.eye: eye - target {offset.tolist()} is along camera.up: no azimuth to orbit")
    if elevation is not None or radius is not None:
        lift = (math.radians(_number_in(elevation, "elevation", -90.0, 90.0)) if elevation is not None
                else math.atan2(float(offset @ axis), across))
        if radius is not None:
            distance = _number_in(radius, "radius", 0.0, math.inf)
        offset = distance * (math.cos(lift) * horizontal / across + math.sin(lift) * axis)
    start = camera if elevation is None and radius is None else None
    cameras = []
    for k in range(n):
        if k == 0 and start is not None:
            cameras.append(start)               # exactly the scene's camera, no rounding
            continue
        turned = transforms.rotate(360.0 * k / n, axis)[:3, :3] @ offset
        cameras.append(dataclasses.replace(camera, eye=tuple((target + turned).tolist())))
    return cameras


def with_camera(scene: Scene, camera: Camera, field: str = "camera") -> Scene:
    """The scene seen through `camera` (everything else, caches' keys included, unchanged)."""
    if not isinstance(camera, Camera):
        raise SceneError(f"{field}: expected a Camera, got {type(camera).__name__}")
    if camera is scene.camera:
        return scene
    if type(scene) is not Scene:
        return dataclasses.replace(scene, camera=camera)
    # A Scene was validated when made, and its validation reads nothing of the camera but its
    # type: the copy skips validating lights, materials and objects again (per view the largest
    # cost of render_views). The materials dict, the one mutable field, is copied as replace does.
    view = object.__new__(Scene)
    view.__dict__.update(scene.__dict__, camera=camera, materials=dict(scene.materials))
    return view


def camera_record(camera: Camera, width: int, height: int) -> dict[str, Any]:
    """What a dataset consumer needs of one view, as plain lists: OpenCV's 3x3 K (None for an
    ortho camera), the 4x4 world-to-camera (the view matrix) and camera-to-world matrices and the
    4x4 OpenGL projection. The camera frame is OpenGL's: x right, y up, looking down -z (OpenCV's
    frame is this one with y and z negated: diag(1, -1, -1) @ world_to_camera)."""
    view = transforms.look_at(camera.eye, camera.target, camera.up)
    projection = projection_matrix(camera, width, height)
    K = transforms.intrinsics_of(projection, width, height)
    # A rigid transform's inverse: R^T, and the eye itself (= -R^T t, without its rounding).
    inverse = np.eye(4)
    inverse[:3, :3] = view[:3, :3].T
    inverse[:3, 3] = camera.eye
    return {"K": None if K is None else K.tolist(), "world_to_camera": view.tolist(),
            "camera_to_world": inverse.tolist(), "projection": projection.tolist()}


def cameras_of(cameras: Iterable[Any]) -> Iterable[Camera]:
    """Each item checked to be a Camera (a SceneError naming cameras[i] otherwise)."""
    for index, camera in enumerate(cameras):
        if not isinstance(camera, Camera):
            raise SceneError(f"cameras[{index}]: expected a Camera, got {type(camera).__name__}")
        yield camera

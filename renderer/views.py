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

__all__ = ["orbit", "with_camera", "cameras_of", "camera_record", "camera_from_record", "check_views"]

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


# How far a record's matrices may be from exact: a rotation from orthonormal, camera_to_world
# from the inverse of world_to_camera, the rebuilt projection from the recorded one (relative to
# its largest entry). JSON carries float64 exactly; rounding in the writer's float64 products
# is about 1e-16.
_RECORD_TOL = 1e-9


def _matrix(record, key: str, shape: tuple[int, int], field: str) -> np.ndarray:
    value = record.get(key)
    rows, columns = shape
    if (isinstance(value, (list, tuple)) and len(value) == rows
            and all(isinstance(row, (list, tuple)) and len(row) == columns for row in value)
            and all(isinstance(x, numbers.Real) and not isinstance(x, bool) for row in value for x in row)):
        matrix = np.array(value, dtype=np.float64)
        if np.isfinite(matrix).all():
            return matrix
    text = repr(value)
    raise SceneError(f"{field}.{key}: expected a {rows}x{columns} matrix of finite numbers, got "
                     f"{text if len(text) <= 60 else text[:57] + '...'}")


def _depth_range(projection: np.ndarray, ortho: bool) -> tuple[float, float, bool]:
    """(near, far, reverse_z) of a projection matrix from transforms.frustum / perspective /
    intrinsics or ortho: the inverse of their depth rows (A, B) = P[2, 2:]."""
    A, B = float(projection[2, 2]), float(projection[2, 3])
    if ortho:
        if A < 0:                                # A = -2 / (f - n), B = -(f + n) / (f - n)
            return (B + 1.0) / A, (B - 1.0) / A, False
        return (B - 1.0) / A, B / A, True        # A = 1 / (f - n), B = f / (f - n)
    if A < 0:                                    # A = -(f + n) / (f - n), B = -2 f n / (f - n)
        return (-B / 2.0, math.inf, False) if A == -1.0 else (B / (A - 1.0), B / (A + 1.0), False)
    return (B, math.inf, True) if A == 0.0 else (B / (1.0 + A), B / A, True)   # A = n / (f - n), B = n f / (f - n)


def camera_from_record(record, width: int, height: int, default: Camera, field: str = "camera") -> Camera:
    """The Camera a camera_record describes, for a width x height image (the inverse of
    camera_record): eye, target and up from world_to_camera (a rigid transform; the eye from
    camera_to_world where given), an "intrinsics" camera from OpenCV's K, an ortho camera from
    projection where K is null. near, far and reverse_z come from projection where given, else
    from `default` (the scene's own camera). The rebuilt projection must match a given one.
    SceneError naming `field` and the key for anything else."""
    world_to_camera = _matrix(record, "world_to_camera", (4, 4), field)
    rotation = world_to_camera[:3, :3]
    if (np.abs(world_to_camera[3] - [0.0, 0.0, 0.0, 1.0]).max() > _RECORD_TOL
            or np.abs(rotation @ rotation.T - np.eye(3)).max() > _RECORD_TOL or np.linalg.det(rotation) < 0):
        raise SceneError(f"{field}.world_to_camera: not a rigid transform (a rotation and a translation, "
                         f"last row 0 0 0 1)")
    if record.get("camera_to_world") is not None:
        camera_to_world = _matrix(record, "camera_to_world", (4, 4), field)
        if np.abs(camera_to_world @ world_to_camera - np.eye(4)).max() > _RECORD_TOL * max(
                1.0, float(np.abs(camera_to_world).max())):
            raise SceneError(f"{field}.camera_to_world: not the inverse of world_to_camera")
        eye = camera_to_world[:3, 3]
    else:
        eye = -rotation.T @ world_to_camera[:3, 3]
    # The camera looks down -z: the target one step along -n (the third row), a step as long as
    # the eye's distance from the origin so that the difference keeps the direction's bits.
    target = eye - rotation[2] * max(1.0, float(np.linalg.norm(eye)))
    pose = dict(eye=tuple(eye.tolist()), target=tuple(target.tolist()), up=tuple(rotation[1].tolist()))

    projection = None
    if record.get("projection") is not None:
        projection = _matrix(record, "projection", (4, 4), field)
    if record.get("K") is None:
        if projection is None or projection[3].tolist() != [0.0, 0.0, 0.0, 1.0]:
            raise SceneError(f"{field}.K: null (an orthographic camera) needs an orthographic projection matrix")
        near, far, reverse_z = _depth_range(projection, ortho=True)
        sx, sy = float(projection[0, 0]), float(projection[1, 1])
        if sx == 0.0 or sy == 0.0:
            raise SceneError(f"{field}.projection: not an orthographic projection (a zero scale)")
        cx, cy = -float(projection[0, 3]) / sx, -float(projection[1, 3]) / sy     # (r + l) / 2, (t + b) / 2
        lens = dict(projection="ortho", left=cx - 1.0 / sx, right=cx + 1.0 / sx, bottom=cy - 1.0 / sy,
                    top=cy + 1.0 / sy)
    else:
        K = _matrix(record, "K", (3, 3), field)
        if K[0, 1] != 0.0 or K[1, 0] != 0.0 or K[2].tolist() != [0.0, 0.0, 1.0] or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise SceneError(f"{field}.K: expected [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0, "
                             f"got {K.tolist()}")
        if projection is not None:
            if projection[3].tolist() != [0.0, 0.0, -1.0, 0.0]:
                raise SceneError(f"{field}.projection: K is a perspective camera's, the projection is not")
            near, far, reverse_z = _depth_range(projection, ortho=False)
        else:
            near, far, reverse_z = default.near, default.far, default.reverse_z
        lens = dict(projection="intrinsics", fx=float(K[0, 0]), fy=float(K[1, 1]), cx=float(K[0, 2]),
                    cy=float(K[1, 2]))
    try:
        camera = Camera(**pose, **lens, near=near, far=far, reverse_z=reverse_z)
        rebuilt = projection_matrix(camera, width, height)
    except (SceneError, ValueError) as error:
        raise SceneError(f"{field}: {error}") from None
    if projection is not None:
        scale = max(1.0, float(np.abs(projection).max()))
        if np.abs(np.nan_to_num(rebuilt - projection)).max() > _RECORD_TOL * scale:
            raise SceneError(f"{field}.projection: does not match K (nor any projection renderer makes)")
    return camera


def cameras_of(cameras: Iterable[Any]) -> Iterable[Camera]:
    """Each item checked to be a Camera (a SceneError naming cameras[i] otherwise)."""
    for index, camera in enumerate(cameras):
        if not isinstance(camera, Camera):
            raise SceneError(f"cameras[{index}]: expected a Camera, got {type(camera).__name__}")
        yield camera

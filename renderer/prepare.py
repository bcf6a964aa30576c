"""The prepared frame: the exact arrays and values both render paths start from.

`prepare_frame(scene, width, height)` turns a validated Scene into matrices (float64),
eye-space lights and materials, and meshes, so the GPU path (gl.py) and the NumPy
reference (reference.py) can never disagree because they were fed different inputs.
"""
from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import mesh as meshes
from . import transforms
from .errors import SceneError
from .shading import LIGHT_DIRECTIONAL, LIGHT_POINT, LIGHT_SPOT, EyeLight, EyeMaterial

SHADINGS = ("flat", "gouraud", "phong")
MAX_LIGHTS = 8
_KINDS = {"point": LIGHT_POINT, "directional": LIGHT_DIRECTIONAL, "spot": LIGHT_SPOT}


@dataclass(frozen=True, eq=False)
class DrawItem:
    """One object ready to draw: its mesh, matrices (float64) and shading state."""
    mesh: meshes.Mesh          # flat shading: already unwelded with face normals
    shading: str               # "flat" | "gouraud" | "phong"
    two_sided: bool
    cull_back: bool            # closed and one-sided: back faces can never be seen
    mirrored: bool             # det(model_view) < 0: the front faces wind clockwise on screen
    material: EyeMaterial
    model_view: np.ndarray     # (4, 4) V @ M; camera-relative, so large world coordinates cancel here
    mvp: np.ndarray            # (4, 4) P @ V @ M
    normal_matrix: np.ndarray  # (3, 3) inverse transpose of model_view[:3, :3]

    @property
    def transparent(self) -> bool:
        return self.material.alpha < 1.0


@dataclass(frozen=True, eq=False)
class PreparedFrame:
    width: int
    height: int
    background: np.ndarray      # (4,) RGBA float
    projection: np.ndarray      # (4, 4)
    view: np.ndarray            # (4, 4)
    lights: tuple[EyeLight, ...]
    global_ambient: np.ndarray  # (3,)
    blinn: bool
    viewer_at_infinity: bool    # ortho camera: the view vector is +z everywhere
    reverse_z: bool
    draws: tuple[DrawItem, ...] # opaque objects first, then transparent ones, each in scene order

    def defines(self, draw: DrawItem) -> dict[str, object]:
        """The shader variant this draw needs: only the features the scene uses are compiled in."""
        defines: dict[str, object] = {f"SHADING_{draw.shading.upper()}": True, "NUM_LIGHTS": len(self.lights)}
        if self.blinn:
            defines["BLINN"] = True
        if any(light.kind == LIGHT_SPOT for light in self.lights):
            defines["HAS_SPOT"] = True
        if any(light.kind != LIGHT_DIRECTIONAL and tuple(light.attenuation) != (1.0, 0.0, 0.0)
               for light in self.lights):
            defines["HAS_ATTENUATION"] = True
        if np.any(draw.material.specular > 0) and any(np.any(light.specular > 0) for light in self.lights):
            defines["HAS_SPECULAR"] = True
        if draw.two_sided:
            defines["TWO_SIDED"] = True
        if self.viewer_at_infinity:
            defines["VIEWER_AT_INFINITY"] = True
        return defines


def outside_frustum(points: np.ndarray, mvp: np.ndarray, reverse_z: bool) -> np.ndarray:
    """True where (..., K, 3) object-space point sets lie wholly outside one clip plane, so nothing
    of their convex hull (a mesh's bounding box, a Bezier patch's control net) can be visible.
    Returns a bool array of shape (...)."""
    points = np.asarray(points, dtype=np.float64)
    clip = points @ mvp[:, :3].T + mvp[:, 3]          # (..., K, 4)
    x, y, z, w = np.moveaxis(clip, -1, 0)
    z_low = 0.0 if reverse_z else -1.0                # the [0, 1] clip range of reverse-Z
    return ((x > w).all(-1) | (x < -w).all(-1) | (y > w).all(-1) | (y < -w).all(-1)
            | (z > w).all(-1) | (z < z_low * w).all(-1))


def box_corners(bounds: np.ndarray) -> np.ndarray:
    """The 8 corners (8, 3) of an axis-aligned box given as (2, 3) min, max."""
    index = np.array([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)])
    return np.where(index == 0, bounds[0], bounds[1])


def projection_matrix(camera, width: int, height: int) -> np.ndarray:
    """The camera's projection (4, 4) float64; aspect defaults to width / height."""
    if camera.projection == "perspective":
        aspect = camera.aspect if camera.aspect is not None else width / height
        return transforms.perspective(camera.fovy, aspect, camera.near, camera.far, reverse_z=camera.reverse_z)
    build = transforms.frustum if camera.projection == "frustum" else transforms.ortho
    return build(camera.left, camera.right, camera.bottom, camera.top, camera.near, camera.far,
                 reverse_z=camera.reverse_z)


def model_matrix(obj) -> np.ndarray:
    """model = T @ R @ S (scale first, then rotate, then translate)."""
    angle, *axis = obj.rotate
    rotation = transforms.rotate(angle, axis) if angle != 0.0 else np.eye(4)
    return transforms.translate(obj.translate) @ rotation @ transforms.scale(obj.scale)


def eye_light(light, view: np.ndarray) -> EyeLight:
    """A scene light moved into eye space (world lights through V; camera lights as given)."""
    to_eye = view if light.space == "world" else np.eye(4)
    kind = _KINDS[light.type]
    position = np.zeros(3)
    axis = np.zeros(3)
    if kind != LIGHT_DIRECTIONAL:
        position = (to_eye @ np.append(light.position, 1.0))[:3]
    if kind != LIGHT_POINT:
        # Divide by the largest component first: squaring 1e-170 would underflow to a zero norm.
        direction = np.asarray(light.direction, dtype=np.float64)
        travel = to_eye[:3, :3] @ (direction / np.max(np.abs(direction)))
        travel = travel / np.linalg.norm(travel)
        if kind == LIGHT_DIRECTIONAL:
            position = -travel          # towards the light
        else:
            axis = travel
    spot = kind == LIGHT_SPOT
    return EyeLight(
        kind=kind, position=position, axis=axis,
        ambient=np.asarray(light.ambient, float), diffuse=np.asarray(light.diffuse, float),
        specular=np.asarray(light.specular, float),
        attenuation=np.asarray(light.attenuation if kind != LIGHT_DIRECTIONAL else (1.0, 0.0, 0.0), float),
        cos_cutoff=float(np.cos(np.radians(light.cutoff))) if spot else -1.0,
        exponent=float(light.exponent) if spot else 0.0,
    )


def eye_material(material) -> EyeMaterial:
    return EyeMaterial(ambient=np.asarray(material.ambient, float), diffuse=np.asarray(material.diffuse, float),
                       specular=np.asarray(material.specular, float), emissive=np.asarray(material.emissive, float),
                       shininess=float(material.shininess), alpha=float(material.alpha))


class MeshCache:
    """Meshes (and patch data) by content key, so a second frame of the same scene builds no
    geometry. Least recently used entries beyond `capacity` are dropped: a camera flight with
    pixel tolerances makes new grids, and memory must not grow with the number of frames."""

    def __init__(self, capacity: int = 64):
        self.capacity = capacity
        self._meshes: OrderedDict[tuple, object] = OrderedDict()

    def get(self, key: tuple, build):
        found = self._meshes.get(key)
        if found is None:
            found = self._meshes[key] = build()
            while len(self._meshes) > self.capacity:
                self._meshes.popitem(last=False)
        else:
            self._meshes.move_to_end(key)
        return found

    def __len__(self) -> int:
        return len(self._meshes)


def object_mesh(obj, index: int, cache: MeshCache, model_view, projection, width, height,
                reverse_z: bool = False) -> meshes.Mesh | None:
    """The object's triangle mesh (built-in, file or tessellated Bezier patches), from the cache;
    None for a Bezier object whose every patch lies outside the view."""
    field = f"objects[{index}]"
    if obj.mesh is not None:
        if obj.mesh == "plane":
            return cache.get(("plane",), meshes.plane)
        if obj.mesh == "cube":
            return cache.get(("cube",), meshes.cube)
        if obj.mesh == "sphere":
            segments = obj.segments or 32
            return cache.get(("sphere", segments), lambda: meshes.sphere(segments))
        path = Path(obj.mesh)
        try:
            stat = path.stat()
        except OSError as error:
            raise SceneError(f"{field}.mesh: file not found: {path}") from error
        return cache.get(("file", str(path), stat.st_mtime_ns, stat.st_size),
                         lambda: meshes.load_mesh_file(path, f"{field}.mesh"))
    from .bezier_objects import bezier_mesh   # tessellation code only for scenes that have patches
    return bezier_mesh(obj, field, cache, model_view, projection, width, height, reverse_z)


_FLOAT32_MAX = float(np.finfo(np.float32).max)


def _check_float32(field: str, what: str, values, hint: str) -> None:
    """The GPU gets every matrix and light as float32: a finite float64 value beyond float32's
    range would be rejected by the upload (to_gl) or silently become inf (light uniforms)."""
    largest = float(np.max(np.abs(values)))
    if largest > _FLOAT32_MAX:
        raise SceneError(f"{field}: {what} has entries beyond float32 range (largest {largest:.3g} > "
                         f"{_FLOAT32_MAX:.3g}); {hint}")


def prepare_frame(scene, width: int, height: int, *, shading: str | None = None,
                  cache: MeshCache | None = None) -> PreparedFrame:
    """Everything a frame needs, in float64, from a validated Scene.

    shading overrides every object's shading ("flat" | "gouraud" | "phong") when given.
    """
    if shading is not None and shading not in SHADINGS:
        raise SceneError(f"shading: expected one of {', '.join(SHADINGS)}, got {shading!r}")
    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{name}: must be a positive integer, got {value!r}")
    cache = cache if cache is not None else MeshCache()
    camera = scene.camera
    try:
        view = transforms.look_at(camera.eye, camera.target, camera.up)
        projection = projection_matrix(camera, width, height)
    except ValueError as error:
        raise SceneError(f"camera: {error}") from error
    _check_float32("camera", "the projection matrix", projection,
                   "check fovy, aspect, near, far (or left, right, bottom, top)")
    lights = tuple(eye_light(light, view) for light in scene.lights)
    for index, light in enumerate(lights):
        _check_float32(f"lights[{index}]", "the eye-space position", light.position, "check position")
    if len(lights) > MAX_LIGHTS:
        raise SceneError(f"lights: at most {MAX_LIGHTS} lights, got {len(lights)}")
    opaque, transparent = [], []
    for index, obj in enumerate(scene.objects):
        model_view = view @ model_matrix(obj)
        try:
            normal_matrix = transforms.normal_matrix(model_view)
        except ValueError as error:
            raise SceneError(f"objects[{index}].scale: {error}") from error
        object_shading = shading or obj.shading
        mvp = projection @ model_view
        for what, matrix in (("the model-view matrix", model_view), ("the normal matrix", normal_matrix),
                             ("the model-view-projection matrix", mvp)):
            _check_float32(f"objects[{index}]", what, matrix, "check scale and translate")
        mesh = object_mesh(obj, index, cache, model_view, projection, width, height, camera.reverse_z)
        if mesh is not None:
            # Vertices transform linearly, so the bounding box's corners bound every vertex on
            # the GPU: a float32 mesh at 1e30 under a scale of 1e10 overflows there, not here.
            corners = box_corners(mesh.bounds)
            for space, matrix in (("eye", model_view), ("clip", mvp)):
                _check_float32(f"objects[{index}]", f"the mesh's {space}-space extent",
                               corners @ matrix[:, :3].T + matrix[:, 3],
                               "check scale, translate and the size of the mesh")
        if mesh is None or bool(outside_frustum(box_corners(mesh.bounds), mvp, camera.reverse_z)):
            continue                      # frustum culling: nothing of this object can be seen
        if object_shading == "flat":
            base = mesh
            mesh = cache.get(("flat", base.key), lambda: meshes.flat_mesh(base))
        draw = DrawItem(mesh=mesh, shading=object_shading, two_sided=obj.two_sided,
                        cull_back=mesh.closed and not obj.two_sided,
                        mirrored=bool(np.linalg.det(model_view[:3, :3]) < 0.0),
                        material=eye_material(scene.materials[obj.material]),
                        model_view=model_view, mvp=mvp, normal_matrix=normal_matrix)
        (transparent if draw.transparent else opaque).append(draw)
    return PreparedFrame(
        width=width, height=height, background=np.asarray(scene.background, float),
        projection=projection, view=view, lights=lights, global_ambient=np.asarray(scene.ambient, float),
        blinn=scene.lighting == "blinn", viewer_at_infinity=camera.projection == "ortho",
        reverse_z=bool(camera.reverse_z), draws=tuple(opaque + transparent),
    )

"""The prepared frame: the exact arrays and values both render paths start from.

`prepare_frame(scene, width, height)` turns a validated Scene into matrices (float64),
eye-space lights and materials, and meshes, so the GPU path (gl.py) and the NumPy
reference (reference.py) can never disagree because they were fed different inputs.
"""
from __future__ import annotations

import math
import os
from collections import OrderedDict
from dataclasses import dataclass, fields
from itertools import chain
from operator import attrgetter
from pathlib import Path
from typing import NamedTuple

import numpy as np

from . import geometry, limits, mesh_files
from . import mesh as meshes
from .bezier_objects import bezier_mesh, control_corners
from . import framing, transforms
from .culling import box_corners, box_outside_clip
from .errors import SceneError
from .lights import LIGHT_DIRECTIONAL, LIGHT_SPOT, EyeLight, eye_light, light_terms
from .ranges import ATTENUATION_MIN_A
from .scene import PBR_TEXTURES, SHADINGS, Camera
from .shading import PLAIN_LENGTH_RANGE, EyeMaterial, output_color



@dataclass(frozen=True, eq=False)
class DrawItem:
    """One object ready to draw: its mesh, matrices (float64) and shading state."""
    mesh: meshes.MeshArrays          # flat shading: already unwelded with face normals
    shading: str               # "flat" | "gouraud" | "phong"
    two_sided: bool
    cull_back: bool            # closed and one-sided: back faces can never be seen
    mirrored: bool             # det(model_view) < 0: the front faces wind clockwise on screen
    material: EyeMaterial
    model_view: np.ndarray     # (4, 4) V @ M; camera-relative, so large world coordinates cancel here
    mvp: np.ndarray            # (4, 4) P @ V @ M
    normal_matrix: np.ndarray  # (3, 3) inverse transpose of model_view[:3, :3]
    object_index: int = 0      # its index k in scene.objects (the object_id output is k + 1)
    # (3, 3) model to world normals: view[:3, :3].T @ normal_matrix. None (hand-made items, whose
    # view is the identity) means normal_matrix itself.
    world_normal_matrix: np.ndarray | None = None
    plain_lengths: bool = False  # the shaders may measure vectors without scaling (plain_lengths)
    receives_shadows: bool = True  # the object's receives_shadows (read only where a light has a map)

    def __post_init__(self):
        if self.world_normal_matrix is None:
            object.__setattr__(self, "world_normal_matrix", self.normal_matrix)

    @property                    # (a cached_property's lock costs more than asking again)
    def transparent(self) -> bool:
        return is_transparent(self.material, self.mesh)


def is_transparent(material, mesh) -> bool:
    """Whether a draw of the material and mesh blends (after the opaque draws) and, by default,
    casts no shadow: for PBR alpha mode "blend" alone, whatever the alphas (glTF); for Phong an
    alpha below 1 in the material, the vertex colours or the texture."""
    if material.model == "pbr":
        return material.alpha_mode == "blend"
    texture = material.texture
    return material.alpha < 1.0 or mesh.translucent or (texture is not None and texture.translucent)


@dataclass(frozen=True, eq=False)
class PreparedFrame:
    """Everything a backend needs to draw one frame, in float64: the camera's matrices, the
    eye-space lights and the draws (prepare_frame makes it; backends see nothing else)."""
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
    # One line each: what could be drawn but not as given (a scene that nothing lights, a mesh
    # file's missing texture); whoever renders the frame warns with them (errors where strict).
    warnings: tuple[str, ...] = ()
    output_encoding: str = "linear"   # the colour output: scene.OUTPUT_ENCODINGS, after the tone map
    tonemap: str = "none"             # scene.TONEMAPS
    environment: object = None        # environment.Environment lighting PBR draws, or None
    prefiltered: object = None        # its environment.Prefiltered (the GPU's split-sum inputs)
    environment_intensity: float = 1.0
    environment_rotation: float = 0.0  # degrees about +y
    environment_samples: int = 0       # 0: the split sum; N: the specular term by N GGX samples a fragment
    environment_background: bool = False   # the environment behind the objects (background then black)

    # Shadows (renderer.shadows): one entry per light, its ShadowMap or None (no shadows, or no
    # caster meets it); empty where no light has shadows, as then are the casters.
    shadows: tuple = ()
    casters: tuple = ()

    def output_background(self) -> np.ndarray:
        """(4,) the background colour as the colour output holds it: tone-mapped and encoded."""
        background = np.array(self.background, dtype=np.float64)
        if self.output_encoding != "linear" or self.tonemap != "none":
            background[:3] = output_color(background[None, :3], self.output_encoding, self.tonemap)[0]
        return background


def projection_matrix(camera, width: int, height: int) -> np.ndarray:
    """The camera's projection (4, 4) float64; aspect defaults to width / height."""
    if camera.projection == "perspective":
        aspect = camera.aspect if camera.aspect is not None else width / height
        return transforms.perspective(camera.fovy, aspect, camera.near, camera.far, reverse_z=camera.reverse_z)
    if camera.projection == "intrinsics":        # K in pixels of this width x height image
        return transforms.intrinsics(camera.fx, camera.fy, camera.cx, camera.cy, width, height,
                                     camera.near, camera.far, reverse_z=camera.reverse_z)
    build = transforms.frustum if camera.projection == "frustum" else transforms.ortho
    return build(camera.left, camera.right, camera.bottom, camera.top, camera.near, camera.far,
                 reverse_z=camera.reverse_z)


def model_matrix(obj) -> np.ndarray:
    """model = T @ R @ S (scale first, then rotate, then translate)."""
    angle, *axis = obj.rotate
    rotation = transforms.rotate(angle, axis) if angle != 0.0 else np.eye(4)
    return transforms.translate(obj.translate) @ rotation @ transforms.scale(obj.scale)


def unit_normal_matrix(model_view: np.ndarray) -> np.ndarray:
    """The normal matrix (3, 3) scaled by a power of two so that its largest entry is within a
    factor sqrt(2) of 1. Normals are only directions, but a huge scale (say 1e12) would shrink
    them below the shaders' MIN_LENGTH and turn them into zero vectors (black); a power of two
    changes no bit of any normalized normal, on the GPU or in the reference."""
    return _power_of_two_scaled(transforms.normal_matrix(model_view))


def _power_of_two_scaled(matrix: np.ndarray, largest: float | None = None) -> np.ndarray:
    """largest: max |entry| of a finite matrix, if known."""
    if largest is None:
        largest = float(np.abs(matrix).max())
    if not 0.0 < largest < math.inf:             # zero, inf or NaN: as NumPy computes it
        return matrix * np.exp2(-np.round(np.log2(largest)))
    exponent = round(math.log2(largest))
    return matrix * 2.0 ** -exponent if exponent else matrix     # times 1.0 changes no bit


def eye_material(material, texture=None, pbr_textures=(None, None, None, None)) -> EyeMaterial:
    """The material as the shaders take it; texture is the loaded geometry.Texture, if any (a PBR
    material's base colour texture), pbr_textures a PBR material's other four (PBR_TEXTURES)."""
    if getattr(material, "model", "phong") == "pbr":
        alpha = material.base_color[3] if material.alpha_mode == "blend" else 1.0
        mr, occlusion, emissive, normal = pbr_textures
        if getattr(material, "unlit", False):      # KHR_materials_unlit: the base colour as it is
            mr = occlusion = emissive = normal = None
        return EyeMaterial(ambient=np.zeros(3), diffuse=np.zeros(3), specular=np.zeros(3),
                           emissive=np.asarray(material.emissive, float), shininess=0.0, alpha=float(alpha),
                           texture=texture, texture_filter=material.texture_filter, texture_wrap=material.texture_wrap,
                           model="pbr", base_color=material.base_color, metallic=float(material.metallic),
                           roughness=float(material.roughness), alpha_mode=material.alpha_mode,
                           alpha_cutoff=float(material.alpha_cutoff), double_sided=material.double_sided,
                           occlusion_strength=float(material.occlusion_strength), metallic_roughness_texture=mr,
                           occlusion_texture=occlusion, emissive_texture=emissive, normal_texture=normal,
                           normal_scale=float(material.normal_scale),
                           unlit=bool(getattr(material, "unlit", False)))
    return EyeMaterial(ambient=np.asarray(material.ambient, float), diffuse=np.asarray(material.diffuse, float),
                       specular=np.asarray(material.specular, float), emissive=np.asarray(material.emissive, float),
                       shininess=float(material.shininess), alpha=float(material.alpha), texture=texture,
                       texture_filter=material.texture_filter, texture_wrap=material.texture_wrap)


def material_texture(material, name: str, cache: "MeshCache", key: str = "texture"):
    """The material's Texture (`key`: texture or one of PBR_TEXTURES): given in Python, or its
    image file read once (cached by path, modification time and size, as mesh files are)."""
    texture = getattr(material, key, None)
    if texture is None or not isinstance(texture, str):
        return texture
    field = f"materials.{name}.{key}"
    try:
        stat = Path(texture).stat()
    except OSError as error:
        raise SceneError(f"{field}: file not found: {texture}") from error
    return cache.get(("texture", texture, stat.st_mtime_ns, stat.st_size),
                     lambda: mesh_files.load_texture(texture, field))


class MeshCache:
    """Meshes (and patch data) by content key, so a second frame of the same scene builds no
    geometry. Least recently used entries beyond `capacity` are dropped: a camera flight with
    pixel tolerances makes new grids, and memory must not grow with the number of frames."""

    def __init__(self, capacity: int = 64):
        self.capacity = capacity
        self._meshes: OrderedDict[tuple, object] = OrderedDict()
        # (path, mtime_ns, size) of a mesh file read -> the files it named, as read (MeshFile.files):
        # the stamps of a scene's files take them in (pipeline.stamps_of); bounded, not evicted with meshes.
        self.named: OrderedDict[tuple, tuple] = OrderedDict()

    def get(self, key: tuple, build, current=None):
        """The entry of `key`, built if missing (or if current(entry) says it is out of date)."""
        found = self._meshes.get(key)
        if found is not None and current is not None and not current(found):
            del self._meshes[key]
            found = None
        if found is None:
            found = self._meshes[key] = build()
            while len(self._meshes) > self.capacity:
                self._meshes.popitem(last=False)
        else:
            self._meshes.move_to_end(key)
        return found

    def __len__(self) -> int:
        return len(self._meshes)


def object_source(obj, index: int, cache: MeshCache):
    """The geometry.Mesh of a mesh file (a mesh_files.MeshFile, read once per path, modification
    time and size, and again when a file it names changed) or from Python; None for built-ins and
    Bezier objects."""
    if isinstance(obj.mesh, geometry.Mesh):
        return obj.mesh
    if obj.mesh is None or obj.mesh in ("plane", "cube", "sphere"):
        return None
    try:
        stat = os.stat(obj.mesh)                 # every frame: a changed file is a new mesh
    except OSError as error:
        raise SceneError(f"objects[{index}].mesh: file not found: {Path(obj.mesh)}") from error
    key = (obj.mesh, stat.st_mtime_ns, stat.st_size)
    loaded = cache.get(("file",) + key, lambda: mesh_files.load_geometry(Path(obj.mesh), f"objects[{index}].mesh"),
                       current=mesh_files.unchanged)
    cache.named[key] = loaded.files[1:]
    cache.named.move_to_end(key)
    if len(cache.named) > 4 * cache.capacity:
        cache.named.popitem(last=False)
    return loaded


def object_mesh(obj, index: int, cache: MeshCache, model_view=None, projection=None, width: int = 0,
                height: int = 0, reverse_z: bool = False, cull: bool = True) -> meshes.MeshArrays | None:
    """The object's triangle mesh (built-in, file or tessellated Bezier patches), from the cache;
    None for a Bezier object whose every patch lies outside the view (only when cull). Only a
    Bezier object needs the camera arguments."""
    field = f"objects[{index}]"
    source = object_source(obj, index, cache)
    if source is not None:                   # files and Python geometry: one path, keyed by content
        options = (obj.crease_angle, obj.fix_winding)
        return cache.get(("data", source.key) + options, lambda: meshes.build_mesh(source, *options))
    if obj.mesh is not None:
        if obj.mesh == "plane":
            return cache.get(("plane",), meshes.plane)
        if obj.mesh == "cube":
            return cache.get(("cube",), meshes.cube)
        segments = obj.segments or 32
        return cache.get(("sphere", segments), lambda: meshes.sphere(segments))
    return bezier_mesh(obj, field, cache, model_view, projection, width, height, reverse_z, cull=cull)


_FLOAT32_MAX = float(np.finfo(np.float32).max)


def _check_float32(field: str, what: str, values, hint: str) -> None:
    """The GPU gets every matrix and light as float32: a finite float64 value beyond float32's
    range would be rejected by the upload (to_gl) or silently become inf (light uniforms)."""
    largest = float(np.abs(values).max())
    if largest > _FLOAT32_MAX:
        raise SceneError(f"{field}: {what} has entries beyond float32 range (largest {largest:.3g} > "
                         f"{_FLOAT32_MAX:.3g}); {hint}")


_FLOAT32_TINY = float(np.finfo(np.float32).tiny)


def _check_float32_scale(field: str, what: str, block, hint: str) -> None:
    """A linear part whose every entry is below float32's smallest normal number (a scale of
    1e-40, say) would reach the GPU as subnormals or zeros: the geometry would be noise."""
    largest = float(np.abs(block).max())
    if largest < _FLOAT32_TINY:
        raise SceneError(f"{field}: {what} has entries below float32's normal range (largest "
                         f"{largest:.3g} < {_FLOAT32_TINY:.3g}); {hint}")


class Piece(NamedTuple):
    """A part of an object drawn with one material."""
    mesh: meshes.MeshArrays
    material: EyeMaterial


@dataclass(frozen=True, eq=False)
class ObjectPlan:
    """What a new camera does not change of one scene object (scene_plan)."""
    model: Model
    shading: str
    mesh: meshes.MeshArrays | None   # None: a Bezier object, tessellated for each camera
    corners: np.ndarray | None # (8, 3) box corners of mesh
    pieces: tuple[Piece, ...] | None   # what it draws; None with mesh None
    material: EyeMaterial | None = None   # a Bezier object's: its one piece is its mesh of the frame
    warnings: tuple[str, ...] = ()        # what its mesh file could not give as it is (PreparedFrame.warnings)


def scene_plan(scene, shading: str | None, cache: MeshCache) -> tuple[ObjectPlan, ...]:
    """Each object's camera-free part: model matrix, mesh, box corners and the pieces it draws
    with their materials (textures loaded, uvs checked; a Bezier object's wait for its mesh).
    A Renderer keeps it while only the camera changes (pipeline); prepare_frame makes it anew
    otherwise. Objects outside the view are planned too: an error does not hang on the camera."""
    plans = []
    for index, obj in enumerate(scene.objects):
        object_shading = shading or obj.shading
        mesh = corners = pieces = material = None
        warnings = ()
        if obj.bezier is None:
            mesh = object_mesh(obj, index, cache)
            corners = _corners(mesh, cache)
            pieces = _pieces(obj, index, mesh, scene, cache, object_shading)
            warnings = tuple(f"objects[{index}].mesh: {line}"
                             for line in getattr(object_source(obj, index, cache), "warnings", ()))
        else:
            material = _bezier_material(obj, index, scene, cache, object_shading)
        plans.append(ObjectPlan(model_of(obj), object_shading, mesh, corners, pieces, material, warnings))
    return tuple(plans)


def _bezier_material(obj, index: int, scene, cache: MeshCache, shading: str) -> EyeMaterial:
    """The EyeMaterial a Bezier object draws with: its named or the default material (its
    tessellated meshes have no texture coordinates, so a texture is refused here, whatever the
    camera)."""
    name = obj.material or "default"
    return _piece_material(index, name, scene.materials[name], False, cache, shading)


def _piece_material(index: int, name: str, material, has_uvs: bool, cache: MeshCache,
                    shading: str = "phong") -> EyeMaterial:
    """The EyeMaterial of a piece, its texture loaded; a texture on a mesh without uvs is refused,
    and so is a PBR material shaded other than per fragment."""
    if getattr(material, "model", "phong") == "pbr" and shading != "phong":
        raise SceneError(f"objects[{index}].shading: {shading!r} with the PBR material {name!r}; PBR materials "
                         f"are shaded per fragment only (shading = 'phong'; a glTF file's as Phong materials with materials = 'phong')")
    pbr = getattr(material, "model", "phong") == "pbr"
    texture = material_texture(material, name, cache, "base_color_texture" if pbr else "texture")
    more = tuple(material_texture(material, name, cache, key) for key in PBR_TEXTURES[1:]) if pbr else (None,) * 4
    if (texture is not None or any(t is not None for t in more)) and not has_uvs:
        raise SceneError(f"objects[{index}].material: {name!r} has a texture, but the object's mesh "
                         f"has no texture coordinates (uvs)")
    return eye_material(material, texture, more)


def _file_model(material, materials: str):
    """A file's material as the object draws it: its metallic-roughness one (FileMaterial.pbr)
    unless the object asks for the Blinn-Phong mapping (materials = "phong") or it has none."""
    pbr = getattr(material, "pbr", None)
    return pbr if pbr is not None and materials == "pbr" else material


def _flat(mesh: meshes.MeshArrays, cache: MeshCache) -> meshes.MeshArrays:
    """The mesh unwelded with face normals (flat shading), from the cache."""
    return cache.get(("flat", mesh.key), lambda: meshes.flat_mesh(mesh))


def _corners(mesh: meshes.MeshArrays, cache: MeshCache) -> np.ndarray:
    return cache.get(("corners", mesh.key), lambda: _read_only(box_corners(mesh.bounds)))


def _pieces(obj, index: int, mesh: meshes.MeshArrays, scene, cache: MeshCache, object_shading: str) -> tuple[Piece, ...]:
    """The pieces the object draws: one per material of its file when the object names no
    material, else the whole mesh with the named (or default) one; flat pieces unwelded,
    textures loaded."""
    source = object_source(obj, index, cache) if obj.material is None else None
    if source is None or not source.materials:
        name = obj.material or "default"
        parts = [(mesh, scene.materials[name], name)]
    else:                                  # faces the file gives no (usable) material: the default
        # keyed by the source too: its groups (an edited material library can merge or split them)
        parts = [(cache.get(("piece", mesh.key, source.key, group), lambda: meshes.select_faces(mesh, source.groups == group)),
                  *((scene.materials["default"], "default") if material is None else
                    (_file_model(material, obj.materials), f"file material {group}")))
                 for group, material in enumerate(source.materials)]
    pieces = []
    for piece, material, name in parts:
        if object_shading == "flat":
            piece = _flat(piece, cache)
        eye = _piece_material(index, name, material, piece.uvs is not None, cache, object_shading)
        if eye.normal_texture is not None:       # a normal map: tangents from the uvs, once per mesh
            piece = cache.get(("tangents", piece.key), lambda piece=piece: meshes.with_tangents(piece))
        pieces.append(Piece(piece, eye))
    return tuple(pieces)


def prepare_frame(scene, width: int, height: int, *, shading: str | None = None,
                  cache: MeshCache | None = None, cull: bool = True,
                  plan: tuple[ObjectPlan, ...] | None = None, projection: np.ndarray | None = None) -> PreparedFrame:
    """Everything a frame needs, in float64, from a validated Scene.

    shading overrides every object's shading ("flat" | "gouraud" | "phong") when given.
    cull=False draws every object and every Bezier patch, even those wholly outside the view
    (the image is the same; the benchmark measures what culling saves).
    What depends on the camera is computed per frame; what does not (model matrices, materials,
    box corners: the scene plan) is given by `plan`, scene_plan(scene, shading, cache) made
    before (the caller vouches that it is this scene's: same objects, materials, files and
    shading), or made here; meshes come from `cache` by content. projection: checked_projection
    of this scene's camera at this size, made before (a camera of the same `lens`), or made here.
    """
    if shading is not None and shading not in SHADINGS:
        raise SceneError(f"shading: expected one of {', '.join(SHADINGS)}, got {shading!r}")
    width, height = limits.check_size(width, height)
    cache = cache if cache is not None else MeshCache()
    if plan is None:
        plan = scene_plan(scene, shading, cache)
    camera = scene.camera if scene.camera is not None else framed_camera(scene, plan, width, height, cache)
    try:
        view = transforms.look_at_finite(camera.eye, camera.target, camera.up)   # a validated Camera
        if projection is None:
            projection = checked_projection(camera, width, height)
    except SceneError:
        raise                             # the projection's float32 check names its field itself
    except ValueError as error:
        raise SceneError(f"camera: {error}") from error
    scene_light_list = scene_lights(scene, plan, cache)
    # A light's camera-free terms by its fields (a sign of zero in a colour lights alike: 0 or -0
    # times a colour adds nothing to a sum that is never -0).
    lights = tuple([eye_light(light, view, cache.get(("light terms", light), lambda light=light: light_terms(light)))
                    for light in scene_light_list])
    positions = [light.position.tolist() for light in lights]
    if not all(_within_float32(position) for position in positions):
        for index, light in enumerate(lights):
            _check_float32(f"lights[{index}]", "the eye-space position", light.position, "check position")
    light_reach = [math.hypot(*position) for position, light in zip(positions, lights)
                   if light.kind != LIGHT_DIRECTIONAL]
    shadowed = any(light.shadows for light in scene_light_list)
    casters: list = []
    receivers: list = []
    opaque, transparent = [], []
    triangles = 0                         # drawn so far this frame (each mesh's size is known before upload)
    for index, (obj, planned) in enumerate(zip(scene.objects, plan, strict=True)):
        field = f"objects[{index}]"
        model = planned.model
        model_view = view @ model.matrix
        # The checks of a new camera's matrices read Python floats: each kind of NumPy call costs
        # tens of us the first time after a frame's wait, a float comparison does not.
        mv = model_view.ravel().tolist()
        if model.regular and all(map(math.isfinite, mv)):
            # The view's rotation keeps the singular values and the sign of the determinant, so
            # the model's own (planned) stand for the product's: no SVD or det per frame.
            inverse = transforms.inverse_regular(model_view[:3, :3])
            normal_matrix = _power_of_two_scaled(inverse.T, max(map(abs, chain.from_iterable(inverse.tolist()))))
            mirrored = model.mirrored
        else:
            try:
                normal_matrix = unit_normal_matrix(model_view)
            except ValueError as error:
                raise SceneError(f"{field}.scale: {error}") from error
            mirrored = bool(np.linalg.det(model_view[:3, :3]) < 0.0)
        object_shading = planned.shading
        mvp = projection @ model_view
        if not (_within_float32(mv) and _within_float32(chain.from_iterable(normal_matrix.tolist()))
                and _within_float32(mvp.ravel().tolist())):
            for what, matrix in (("the model-view matrix", model_view), ("the normal matrix", normal_matrix),
                                 ("the model-view-projection matrix", mvp)):
                _check_float32(field, what, matrix, "check scale and translate")
        if max(map(abs, (*mv[0:3], *mv[4:7], *mv[8:11]))) < _FLOAT32_TINY:      # (with a NaN: it decides)
            _check_float32_scale(field, "the model-view matrix", model_view[:3, :3], "check scale")
        mesh, corners = planned.mesh, planned.corners
        if mesh is None:                  # Bezier: tessellated for this camera
            mesh = object_mesh(obj, index, cache, model_view, projection, width, height, camera.reverse_z, cull)
            if mesh is None and shadowed:   # no patch in view, but it may cast into the view
                mesh = object_mesh(obj, index, cache, model_view, projection, width, height, camera.reverse_z, False)
            if mesh is None:
                continue                  # no patch in view
            # Vertices transform linearly, so the bounding box's corners bound every vertex on
            # the GPU: a float32 mesh at 1e30 under a scale of 1e10 overflows there, not here.
            corners = _corners(mesh, cache)
        eye_corners = corners @ model_view[:, :3].T + model_view[:, 3]
        clip_corners = corners @ mvp[:, :3].T + mvp[:, 3]
        eye_list, clip_list = eye_corners.tolist(), clip_corners.tolist()
        if _within_float32(chain.from_iterable(eye_list)) and _within_float32(chain.from_iterable(clip_list)):
            eye_largest = max(map(abs, chain.from_iterable(eye_list)))
        else:
            eye_largest = float(np.abs(eye_corners).max())         # NaN if one entry is NaN
            for space, extent in (("eye", eye_corners), ("clip", clip_corners)):
                _check_float32(field, f"the mesh's {space}-space extent", extent,
                               "check scale, translate and the size of the mesh")
        if shadowed:
            world = corners @ model.matrix[:3, :3].T + model.matrix[:3, 3]
            _add_casters(obj, index, mesh, planned, world, model.matrix, casters, receivers)
        if mesh.triangle_count == 0 or (cull and box_outside_clip(clip_list, camera.reverse_z)):
            continue                      # frustum culling: nothing of this object can be seen
        triangles += mesh.triangle_count
        limits.check_triangles(field, triangles, "triangles in the frame up to this object")
        # Phong lights fragments, which lie in the view volume: |p| >= near there (half of it
        # for the float32 rounding of the interpolated position).
        plain = plain_lengths(eye_corners, eye_largest, light_reach,
                              max(camera.near, 0.0) / 2 if object_shading == "phong" else 0.0)
        pieces = planned.pieces
        if pieces is None:                # Bezier: this frame's mesh with the planned material
            pieces = (Piece(_flat(mesh, cache) if object_shading == "flat" else mesh, planned.material),)
        for piece, material in pieces:
            draw = DrawItem(mesh=piece, shading=object_shading, two_sided=obj.two_sided or material.double_sided,
                            cull_back=piece.closed and not (obj.two_sided or material.double_sided),
                            mirrored=mirrored,
                            material=material,
                            model_view=model_view, mvp=mvp, normal_matrix=normal_matrix, object_index=index,
                            # the inverse view rotation after the eye-space normal matrix: the world
                            # normal is the shaded normal rotated back (look_at's rotation is orthonormal)
                            world_normal_matrix=view[:3, :3].T @ normal_matrix, plain_lengths=plain,
                            receives_shadows=obj.receives_shadows)
            (transparent if draw.transparent else opaque).append(draw)
    draws = tuple(opaque + transparent)
    global_ambient = np.asarray(scene.ambient, float)
    warnings = tuple(line for planned in plan for line in planned.warnings)
    if not lit(draws, lights, global_ambient, getattr(scene, "environment", None) is not None):
        warnings += (unlit_message(scene, draws),)
    maps = ()
    if shadowed:
        maps, shadow_warnings = _shadow_maps(scene_light_list, lights, view, tuple(casters), receivers)
        warnings += shadow_warnings
    return PreparedFrame(
        width=width, height=height,
        background=np.array([0.0, 0.0, 0.0, 1.0]) if isinstance(scene.background, str) else np.asarray(scene.background, float),
        environment_background=isinstance(scene.background, str),
        projection=projection, view=view, lights=lights, global_ambient=global_ambient,
        blinn=scene.lighting == "blinn", viewer_at_infinity=camera.projection == "ortho",
        reverse_z=bool(camera.reverse_z), draws=draws, warnings=warnings,
        shadows=maps, casters=tuple(casters) if any(maps) else (),
        output_encoding=getattr(scene, "output_encoding", "linear"), tonemap=getattr(scene, "tonemap", "none"),
        **scene_environment(scene, cache),
    )


def scene_environment(scene, cache: MeshCache) -> dict:
    """The PreparedFrame fields of the scene's environment: the map (a file read once per path,
    modification time and size) and its prefiltered inputs (made once per content), from the cache."""
    given = getattr(scene, "environment", None)
    if given is None:
        return {}
    from . import environment as environments

    if isinstance(given, environments.Environment):
        found = given
    else:
        try:
            stat = Path(given).stat()
        except OSError as error:
            raise SceneError(f"environment: file not found: {given}") from error
        found = cache.get(("environment", given, stat.st_mtime_ns, stat.st_size),
                          lambda: environments.load_environment(given))
    return {"environment": found, "prefiltered": cache.get(("prefiltered", found.key),
                                                            lambda: environments.prefilter(found)),
            "environment_intensity": float(scene.environment_intensity),
            "environment_rotation": float(scene.environment_rotation),
            "environment_samples": scene.environment_samples}


def _add_casters(obj, index: int, mesh, planned: ObjectPlan, world: np.ndarray, model: np.ndarray,
                 casters: list, receivers: list) -> None:
    """The object's pieces that cast (renderer.shadows.casts) as Casters, its world box as a
    receiver's if it receives. A Bezier object casts its mesh of this frame."""
    from . import shadows as shadow_maps          # a frame with a shadowed light only

    pieces = planned.pieces if planned.pieces is not None else (Piece(mesh, planned.material),)
    for piece, material in pieces:
        if piece.triangle_count and shadow_maps.casts(obj, is_transparent(material, piece)):
            casters.append(shadow_maps.Caster(piece, model, world, index))
    if obj.receives_shadows:
        receivers.append(world)


def _shadow_maps(scene_light_list, lights, view, casters: tuple, receivers: list):
    """(a ShadowMap or None per light, warnings): a shadowed light with no caster, or nothing
    to receive, gets none and a warning; the maps' bytes are checked against the limit first."""
    from . import shadows as shadow_maps

    for index, light in enumerate(scene_light_list):
        if light.shadows and shadow_maps.map_bytes(light) > shadow_maps.MAX_SHADOW_TEXTURE_BYTES:
            raise SceneError(f"lights[{index}].shadow_map_size: a cube map (6 faces) of {light.shadow_map_size} takes "
                             f"{shadow_maps.map_bytes(light) / 2**20:.0f} MiB, above the "
                             f"{shadow_maps.MAX_SHADOW_TEXTURE_BYTES / 2**20:.0f} MiB one texture may hold "
                             f"(MAX_SHADOW_TEXTURE_BYTES): at most 4096 for point lights and spots wider than "
                             f"{shadow_maps.SPOT_MAP_CUTOFF_MAX:g} degrees, got {light.shadow_map_size}")
    total = sum(shadow_maps.map_bytes(light) for light in scene_light_list if light.shadows)
    if total > shadow_maps.MAX_SHADOW_MAP_BYTES:
        index = max((k for k, light in enumerate(scene_light_list) if light.shadows),
                    key=lambda k: shadow_maps.map_bytes(scene_light_list[k]))
        raise SceneError(f"lights[{index}].shadow_map_size: the frame's shadow maps would take {total / 2**20:.0f} MiB, "
                         f"above the limit of {shadow_maps.MAX_SHADOW_MAP_BYTES / 2**20:.0f} MiB (MAX_SHADOW_MAP_BYTES); "
                         f"use smaller maps")
    maps, warnings = [], []
    for index, (light, eye) in enumerate(zip(scene_light_list, lights)):
        shadow = None
        if light.shadows and casters and receivers:
            shadow = shadow_maps.shadow_map(index, light, eye.kind, view, casters, receivers)
        maps.append(shadow)
    if not casters:
        warnings.append("lights: shadows are on, but no object casts a shadow (casts_shadows, or every object "
                        "transparent): no shadow is drawn")
    return (tuple(maps) if any(maps) else ()), tuple(warnings)


# --- what a scene leaves out: its camera and its lights -----------------------------------------

def scene_lights(scene, plan: tuple[ObjectPlan, ...] | None = None, cache: MeshCache | None = None) -> tuple:
    """The scene's lights. Where it sets none (lights None): the KHR_lights_punctual lights of its
    glTF files (with a plan and cache to find them), else framing.LIGHTS (the default rig)."""
    if scene.lights is not None:
        return scene.lights
    found = file_lights(scene, plan, cache) if plan is not None and cache is not None else ()
    return found if found else framing.LIGHTS


def file_lights(scene, plan: tuple[ObjectPlan, ...], cache: MeshCache) -> tuple:
    """The KHR_lights_punctual lights of the scene's glTF objects as world-space scene Lights
    (at most MAX_LIGHTS): a light of colour c and intensity I is C = I c / pi (so that it gives
    the radiance the glTF sample viewer gives it under docs/materials.md's light convention);
    point and spot lights fall off as 1 / d^2; a spot's cone is its outer cone, with a hard edge."""
    from .lights import MAX_LIGHTS
    from .scene import Light

    lights = []
    for index, (obj, planned) in enumerate(zip(scene.objects, plan)):
        # Only a glTF file carries lights: other objects are not looked up again (a stat a frame).
        if planned.mesh is None or not (isinstance(obj.mesh, str) and obj.mesh.lower().endswith((".gltf", ".glb"))):
            continue
        source = object_source(obj, index, cache)
        model = planned.model.matrix
        for kind, position, direction, colour, outer in getattr(source, "lights", ()):
            world = model[:3, :3] @ np.asarray(position) + model[:3, 3]
            axis = model[:3, :3] @ np.asarray(direction)
            fields = {"type": kind, "diffuse": tuple(c / math.pi for c in colour), "specular": (0.0, 0.0, 0.0)}
            if kind != "directional":
                fields.update(position=tuple(world.tolist()), attenuation=(ATTENUATION_MIN_A, 0.0, 1.0))
            if kind != "point":
                fields["direction"] = tuple(axis.tolist())
            if kind == "spot":
                fields.update(cutoff=min(max(outer, 1e-3), 90.0), exponent=0.0)
            try:
                lights.append(Light(**fields))
            except SceneError as error:
                raise SceneError(f"objects[{index}].mesh: a KHR_lights_punctual light: {error}") from None
    return tuple(lights[:MAX_LIGHTS])


def world_corners(scene, plan: tuple[ObjectPlan, ...], cache: MeshCache) -> np.ndarray:
    """(8 K, 3) world-space corners of every object's box (its mesh's, or its control points'
    for a Bezier object, under its model matrix): each object lies inside its corners' hull."""
    corners = []
    for index, (obj, planned) in enumerate(zip(scene.objects, plan)):
        local = planned.corners if planned.mesh is not None else control_corners(obj, f"objects[{index}]", cache)
        if local is not None and len(local):
            model = planned.model.matrix
            corners.append(local @ model[:3, :3].T + model[:3, 3])
    return np.concatenate(corners) if corners else np.zeros((0, 3))


def framed_camera(scene, plan: tuple[ObjectPlan, ...], width: int, height: int, cache: MeshCache) -> Camera:
    """The camera of a scene that sets none: framing.framing_camera of every object's world box,
    as a bare mesh file is framed (a scene without objects: the default Camera)."""
    corners = world_corners(scene, plan, cache)
    if not len(corners):
        return Camera()
    largest = float(np.abs(corners).max())
    if not largest <= _FLOAT32_MAX / 1e3:         # the camera stands a few box sizes away
        raise SceneError(f"camera: the scene sets none, and its objects are too large to frame (a world-space "
                         f"coordinate of {largest:.3g} beyond +-{_FLOAT32_MAX / 1e3:.3g}); give a camera, or "
                         f"check scale and translate")
    bounds = np.stack([corners.min(axis=0), corners.max(axis=0)])
    size = float(np.linalg.norm(bounds[1] - bounds[0]))
    if size < _FRAMED_SIZE_MIN:                   # the near plane is about the box's size
        what = "a single point" if size == 0.0 else f"{size:.3g} across"
        raise SceneError(f"camera: the scene sets none, and its objects' box is {what}: too small to frame "
                         f"(at least {_FRAMED_SIZE_MIN:g}); give a camera, or check scale")
    return framing.framing_camera(bounds, width, height)


# The smallest box framed_camera frames: its near plane, about a third of the box's size, must be
# at least SIZE_MIN (1e-15, the float32 depth's limit), with a margin.
_FRAMED_SIZE_MIN = 1e-12


def complete_scene(scene, width: int, height: int, cache: MeshCache | None = None, *, shading: str | None = None):
    """The scene with the camera and lights it is rendered with at this size filled in where it
    sets none (framed_camera, scene_lights; the lights of a scene with glTF objects stay to be
    found when it is prepared): what `orbit` and camera overrides start from."""
    if scene.camera is not None and scene.lights is not None:
        return scene
    from dataclasses import replace

    cache = cache if cache is not None else MeshCache()
    camera = scene.camera
    if camera is None:
        camera = framed_camera(scene, scene_plan(scene, shading, cache), *limits.check_size(width, height), cache)
    # A glTF object may carry KHR_lights_punctual lights: left to prepare_frame, which reads its
    # file anyway (here that would read it before its views are rendered).
    gltf = any(isinstance(obj.mesh, str) and obj.mesh.lower().endswith((".gltf", ".glb")) for obj in scene.objects)
    lights = scene.lights if scene.lights is not None or gltf else scene_lights(scene)
    return replace(scene, camera=camera, lights=lights)


def lit(draws: tuple[DrawItem, ...], lights: tuple[EyeLight, ...], global_ambient: np.ndarray,
        environment: bool = False) -> bool:
    """Whether something could light a draw of the frame (or there is none): emission, ambient
    (global or a light's, times ka), or a light whose diffuse or specular product is not zero and
    whose spot cone (if any) meets the draw's bounding sphere. Vertex colours and textures are
    taken as non-zero: this judges the scene's lights and materials, not the images."""
    for draw in draws:
        material = draw.material
        pbr = material.model == "pbr"          # lit by global ambient and lights' diffuse colours (any base)
        ambient, diffuse = (np.ones(3), np.ones(3)) if pbr else (material.ambient, material.diffuse)
        if material.emissive.any() or (global_ambient * ambient).any() or material.unlit or (pbr and environment):
            return True
        for light in lights:
            if not pbr and (light.ambient * ambient).any():
                return True
            if not ((light.diffuse * diffuse).any() or (not pbr and (light.specular * material.specular).any())):
                continue
            if light.kind != LIGHT_SPOT or _cone_meets(light, draw):
                return True
    return not draws


def _cone_meets(light: EyeLight, draw: DrawItem) -> bool:
    """Whether a spot light's cone meets the eye-space bounding sphere of the draw's mesh box."""
    corners = box_corners(draw.mesh.bounds) @ draw.model_view[:3, :3].T + draw.model_view[:3, 3]
    centre = corners.mean(axis=0)
    radius = float(np.linalg.norm(corners - centre, axis=1).max())
    offset = centre - light.position
    distance = float(np.linalg.norm(offset))
    if distance <= radius:
        return True
    angle = math.acos(min(1.0, max(-1.0, float(offset @ light.axis) / distance)))
    return angle - math.asin(radius / distance) <= math.acos(max(-1.0, min(1.0, light.cos_cutoff)))


def unlit_message(scene, draws) -> str:
    count = len({draw.object_index for draw in draws})
    what = "the scene has no lights (lights = [])" if scene.lights == () else \
        "no light reaches them (zero colours, or spot cones that miss them)"
    return (f"lights: nothing lights the {count} object{'s' if count > 1 else ''} in view: {what}, and ambient "
            f"and emissive are zero; the image is black where they are (a scene without a lights key "
            f"gets the default rig)")


def plain_lengths(eye_corners: np.ndarray, eye_largest: float, light_reach: list[float],
                  fragment_near: float) -> bool:
    """Whether the shaders of a draw may take every length as sqrt(dot(v, v)) (PLAIN_LENGTHS)
    and get what safe_length gives, to rounding. They measure the eye-space point p (within the
    hull of the mesh box's eye_corners, whose largest |coordinate| is eye_largest), p's way to
    each light L (|L| in light_reach, directional lights having none) and unit-scale normals (the
    normal matrix's entries are below 2). Overflow: every |p| (at most sqrt(3) eye_largest) and
    |L| within PLAIN_LENGTH_RANGE[1], so no square exceeds 1.2e37.
    Underflow: for each positional light, max(|L|, |p|) >= PLAIN_LENGTH_RANGE[0] wherever it
    lights, so the distance POSITION_REL_EPS of that still counts has a normal square; |p| is
    at least the distance from the eye to the ball around the corners, or fragment_near."""
    low, high = PLAIN_LENGTH_RANGE
    if not (math.sqrt(3.0) * eye_largest <= high and all(r <= high for r in light_reach)):  # NaN, inf: scaled
        return False
    if fragment_near >= low or all(r >= low for r in light_reach):
        return True
    center = eye_corners.mean(axis=0)
    radius = math.sqrt(float(((eye_corners - center) ** 2).sum(axis=1).max()))
    return math.hypot(*center) - radius >= low


# --- what a new camera does not change of an object: its model matrix and whether it is regular ---

def _read_only(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


def _within_float32(values) -> bool:
    """Every |value| at most float32's largest (False for a NaN): floats, compared in C."""
    return all(map(_FLOAT32_MAX.__ge__, map(abs, values)))


# The model's 3x3 counts as regular when its singular values lie far inside the range
# transforms.normal_matrix accepts (a ratio 100 times its limit, a largest one nowhere near
# float64's limits): a rotation on the left changes them by rounding only, so the check of
# the model-view matrix cannot come out otherwise.
_REGULAR_RATIO = 100.0 * transforms._SINGULAR_RTOL
_REGULAR_RANGE = (1e-100, 1e100)


class Model(NamedTuple):
    """An object's model matrix and what a new camera needs to know of it."""
    matrix: np.ndarray         # (4, 4) float64, read-only
    regular: bool              # its 3x3 is well inside the range normal_matrix accepts (above)
    mirrored: bool             # det < 0


def model_of(obj) -> Model:
    """The object's Model: its model_matrix, whether it is regular (one SVD) and whether it mirrors."""
    matrix = _read_only(model_matrix(obj))
    singular = np.linalg.svd(matrix[:3, :3], compute_uv=False)
    regular = bool(_REGULAR_RANGE[0] < singular[0] < _REGULAR_RANGE[1] and singular[-1] >= _REGULAR_RATIO * singular[0])
    return Model(matrix, regular, bool(np.linalg.det(matrix[:3, :3]) < 0.0))


# Every Camera field but where it stands and looks: what projection_matrix reads.
_LENS_VALUES = attrgetter(*(f.name for f in fields(Camera) if f.name not in ("eye", "target", "up")))


def lens(camera) -> tuple:
    """What projection_matrix reads of a camera, with the sign of each zero (-0.0 == 0.0, but a
    projection made of one may differ in a bit from one made of the other)."""
    values = _LENS_VALUES(camera)
    return values, tuple(math.copysign(1.0, v) for v in values if type(v) is float and v == 0.0)


def checked_projection(camera, width: int, height: int) -> np.ndarray:
    """projection_matrix of the camera at this size, read-only, its entries within float32's range
    and its scale factors float32 normals."""
    projection = projection_matrix(camera, width, height)
    hint = "check fovy, aspect, near, far (or left, right, bottom, top; or fx, fy, cx, cy)"
    _check_float32("camera", "the projection matrix", projection, hint)
    # Its scale factors (x, y and depth: the entries the determinant is made of) must stay
    # float32 normals: one that rounds to 0 or a subnormal maps the view onto a line (a blank frame).
    depth = projection[2, 3] if projection[3, 2] != 0.0 else projection[2, 2]
    for entry in (projection[0, 0], projection[1, 1], depth):
        if entry != 0.0 and abs(entry) < _FLOAT32_TINY:
            raise SceneError(f"camera: the projection matrix is singular in float32 (a scale factor of {entry:.3g}, "
                             f"below {_FLOAT32_TINY:.3g}, would be 0 on the GPU); {hint}")
    return _read_only(projection)

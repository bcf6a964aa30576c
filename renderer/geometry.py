"""`renderer.Mesh`: geometry given from Python (NumPy arrays, a trimesh.Trimesh or trimesh.Scene).

The arrays are validated (shapes, dtypes, finite, indices in range, MAX_TRIANGLES) and copied on
entry into read-only arrays, and the mesh is keyed by a hash of that copy: equal arrays share
caches and GPU buffers, and changing the caller's array later cannot make a frame stale.
"""
from __future__ import annotations

import math

import numpy as np

try:
    # hashlib's own blake2b (the same object): importing hashlib also loads its OpenSSL bindings,
    # 4 ms of a cold start for hashes this package never asks for.
    from _blake2 import blake2b
except ImportError:                              # a Python built without it: hashlib's
    from hashlib import blake2b

from . import limits
from .errors import SceneError
from .ranges import COLOUR_MAX, COORD_MAX, EXPONENT_MAX, FLOAT32_MAX, largest_magnitude

__all__ = ["Mesh", "as_mesh", "from_trimesh", "is_mesh_input"]


def _frozen(array: np.ndarray) -> np.ndarray:
    """A read-only copy that cannot be made writeable again (its memory is a bytes object)."""
    array = np.ascontiguousarray(array)
    return np.frombuffer(array.tobytes(), dtype=array.dtype).reshape(array.shape)


def _array(value, name: str, columns: tuple[int, ...], rows: int | None = None) -> np.ndarray:
    try:
        array = np.asarray(value)
    except Exception as error:   # ragged lists and the like: numpy raises several types
        raise SceneError(f"{name}: expected an array, got {type(value).__name__} ({error})") from None
    if array.ndim != 2 or array.shape[1] not in columns:
        shape = " or ".join(f"(N, {c})" for c in columns)
        raise SceneError(f"{name}: expected shape {shape}, got {array.shape}")
    if rows is not None and array.shape[0] != rows:
        raise SceneError(f"{name}: expected {rows} rows (one per position), got {array.shape[0]}")
    return array


def _floats(value, name: str, columns: tuple[int, ...], rows: int | None = None) -> np.ndarray:
    array = _array(value, name, columns, rows)
    if array.dtype.kind not in "fiu":
        raise SceneError(f"{name}: expected numbers, got dtype {array.dtype}")
    array = array.astype(np.float64, copy=False)      # Mesh copies it once, into its frozen array
    if not np.isfinite(array).all():
        bad = int(np.flatnonzero(~np.isfinite(array).all(axis=1))[0])
        raise SceneError(f"{name}: row {bad} is not finite: {array[bad].tolist()}")
    return array


def _within_float32(array: np.ndarray, name: str) -> np.ndarray:
    """The array, if every |component| fits float32 (the GPU's copy); else a SceneError: 1e39
    would become inf there, and a normal of 1e300 a zero vector once normalised."""
    largest = largest_magnitude(array)
    if largest > FLOAT32_MAX:
        raise SceneError(f"{name}: components must be within +-{FLOAT32_MAX:.3g} (the float32 range the GPU "
                         f"carries), got {largest:.3g}")
    return array


class _ContentKeyed:
    """Immutable, equal and hashed by `key`, a digest of the content (the caches' key)."""
    key: str

    def __setattr__(self, name, value):
        raise AttributeError(f"renderer.{type(self).__name__} is immutable: build a new one")

    def __eq__(self, other):
        return type(other) is type(self) and other.key == self.key

    def __hash__(self):
        return hash(self.key)


class Mesh(_ContentKeyed):
    """Triangles from arrays: `renderer.Mesh(positions, faces, normals=None, colors=None, uvs=None)`.

    positions (N, 3) numbers; faces (M, 3) integers indexing positions, counter-clockwise seen
    from the front; normals (N, 3) (None: computed, see docs/scene-format.md `crease_angle`);
    colors (N, 3) or (N, 4), floats in [0, 1] or uint8 (0..255), stored as float RGBA;
    uvs (N, 2) texture coordinates. Arrays are copied on entry and read-only afterwards.
    Two meshes with equal arrays are equal (== and hash compare the content key).
    """

    __slots__ = ("positions", "faces", "normals", "colors", "uvs", "groups", "materials", "key")

    def __init__(self, positions, faces, normals=None, colors=None, uvs=None, *, groups=None, materials=()):
        positions = _floats(positions, "positions", (3,))
        if largest_magnitude(positions) > COORD_MAX:
            raise SceneError(f"positions: coordinates must be within +-{COORD_MAX:g} (the float32 range "
                             f"the GPU carries), got {largest_magnitude(positions):.3g}")
        n = len(positions)
        faces = _array(faces, "faces", (3,))
        if faces.dtype.kind not in "iu":
            raise SceneError(f"faces: expected integers, got dtype {faces.dtype}")
        limits.check_triangles("faces", len(faces))
        if len(faces) and (faces.min() < 0 or faces.max() >= n):
            bad = faces.min() if faces.min() < 0 else faces.max()
            raise SceneError(f"faces: index {int(bad)} out of range for {n} positions")
        faces = faces.astype(np.int64, copy=False)
        if normals is not None:
            normals = _within_float32(_floats(normals, "normals", (3,), n), "normals")
        if colors is not None:
            colors = _colors(colors, n)
        if uvs is not None:
            uvs = _within_float32(_floats(uvs, "uvs", (2,), n), "uvs")
        # A file's materials: piece g is the faces with groups == g, drawn with materials[g]
        # (a FileMaterial, or None: the scene's "default") unless the object names a material.
        materials = tuple(materials)
        if groups is not None:
            groups = np.asarray(groups, dtype=np.int64).reshape(-1)
            if len(groups) != len(faces) or (len(groups) and (groups.min() < 0 or groups.max() >= len(materials))):
                raise SceneError(f"groups: expected one index into materials ({len(materials)}) per face")
        set_ = object.__setattr__
        digest = blake2b(digest_size=16)
        for name, tag, array in (("positions", "p", positions), ("faces", "f", faces), ("normals", "n", normals),
                                 ("colors", "c", colors), ("uvs", "t", uvs), ("groups", "g", groups)):
            frozen = None if array is None else _frozen(array)
            set_(self, name, frozen)
            if frozen is not None:                 # the frozen copy itself is hashed: no copy for the hash
                digest.update(tag.encode() + str(frozen.shape).encode())
                digest.update(frozen)
        for material in materials:
            digest.update(b"default" if material is None else material.key.encode())
        set_(self, "materials", materials)
        set_(self, "key", digest.hexdigest())

    def __reduce__(self):
        # pickle would restore the slots through __setattr__, which refuses: the copy is built
        # through the constructor instead (validated, frozen, the same key).
        return _rebuilt_mesh, (self.positions, self.faces, self.normals, self.colors, self.uvs, self.groups,
                               self.materials)

    def __repr__(self):
        extras = [n for n in ("normals", "colors", "uvs") if getattr(self, n) is not None]
        return (f"Mesh({len(self.positions)} positions, {len(self.faces)} faces"
                + (f", with {', '.join(extras)}" if extras else "") + ")")

    @property
    def triangle_count(self) -> int:
        return int(len(self.faces))


def _rebuilt_mesh(positions, faces, normals, colors, uvs, groups, materials) -> Mesh:
    """Mesh.__reduce__'s constructor call (groups and materials are keyword-only)."""
    return Mesh(positions, faces, normals, colors, uvs, groups=groups, materials=materials)


def _colors(value, n: int) -> np.ndarray:
    array = _array(value, "colors", (3, 4), n)
    if array.dtype == np.uint8:
        array = array.astype(np.float64) / 255.0
    elif array.dtype.kind == "f":
        array = array.astype(np.float64)
        if not np.isfinite(array).all() or array.min(initial=0.0) < 0.0 or array.max(initial=0.0) > 1.0:
            raise SceneError(f"colors: float colours must be finite and in [0, 1], got values in "
                             f"[{np.nanmin(array):g}, {np.nanmax(array):g}]")
    else:
        raise SceneError(f"colors: expected floats in [0, 1] or uint8, got dtype {array.dtype}")
    if array.shape[1] == 3:
        array = np.hstack([array, np.ones((n, 1))])
    return array


def is_mesh_input(value) -> bool:
    """A renderer.Mesh, or a trimesh.Trimesh / trimesh.Scene (checked without importing trimesh)."""
    if isinstance(value, Mesh):
        return True
    module = type(value).__module__ or ""
    return module.startswith("trimesh.") and type(value).__name__ in ("Trimesh", "Scene")


def as_mesh(value, name: str = "mesh") -> Mesh:
    """A renderer.Mesh from a renderer.Mesh (itself), a trimesh.Trimesh or a trimesh.Scene."""
    if isinstance(value, Mesh):
        return value
    try:
        return from_trimesh(value)
    except SceneError as error:
        raise SceneError(f"{name}: {error}") from None


def file_normals(loaded) -> np.ndarray | None:
    """The vertex normals a trimesh.Trimesh was given (by its file or its maker), or None.
    trimesh computes normals lazily, so only those already in its cache are the mesh's own
    (it keeps them only when loading without force="mesh")."""
    stored = loaded._cache.cache.get("vertex_normals")
    if stored is None or len(stored) != len(loaded.vertices):
        return None
    stored = np.asarray(stored, dtype=np.float64)
    length = np.linalg.norm(stored, axis=1, keepdims=True)
    if not np.isfinite(stored).all() or (length == 0).any():
        return None                       # unusable normals: fall back to our own
    return stored / length


def _vertex_colors(loaded) -> np.ndarray | None:
    """Per-vertex colours the Trimesh carries (PLY colours, glTF COLOR_0), or None: trimesh's
    ColorVisuals invents a grey for meshes without any, so only kind "vertex" counts."""
    visual = getattr(loaded, "visual", None)
    if visual is None:
        return None
    if getattr(visual, "kind", None) == "vertex":
        colors = np.asarray(visual.vertex_colors)
    else:
        colors = getattr(visual, "vertex_attributes", {}).get("color")   # glTF COLOR_0 beside a material
        if colors is None:
            return None
        colors = np.asarray(colors)
    if colors.ndim != 2 or len(colors) != len(loaded.vertices):
        return None
    if colors.dtype.kind == "f":
        colors = np.clip(colors, 0.0, 1.0)
    elif colors.dtype != np.uint8:
        colors = colors.astype(np.uint8)
    return colors


def _uvs(loaded) -> np.ndarray | None:
    """The texture coordinates of a Trimesh with TextureVisuals (OBJ vt, glTF TEXCOORD_0;
    trimesh already flips glTF's v to OpenGL's v = 0 at the bottom), or None."""
    uv = getattr(getattr(loaded, "visual", None), "uv", None)
    if uv is None or getattr(loaded.visual, "kind", None) != "texture":
        return None
    uv = np.asarray(uv, dtype=np.float64)
    return uv if uv.shape == (len(loaded.vertices), 2) and np.isfinite(uv).all() else None


def _one(loaded) -> Mesh:
    normals = file_normals(loaded)
    material = file_material(getattr(getattr(loaded, "visual", None), "material", None))
    return Mesh(np.asarray(loaded.vertices), np.asarray(loaded.faces), normals=normals,
                colors=_vertex_colors(loaded), uvs=_uvs(loaded),
                groups=None if material is None else np.zeros(len(loaded.faces), np.int64),
                materials=() if material is None else (material,))


def from_trimesh(loaded) -> Mesh:
    """A renderer.Mesh from a trimesh.Trimesh, or from a trimesh.Scene with each node's transform
    applied (its geometry concatenated in node order). Nodes (MAX_MESH_PARTS) and the triangles
    they draw (MAX_TRIANGLES) are counted from the scene graph before any is transformed; each
    geometry is converted once, however many nodes draw it."""
    import trimesh

    if isinstance(loaded, trimesh.Scene):
        nodes = loaded.graph.nodes_geometry
        limits.check_at_most("the trimesh.Scene's nodes", len(nodes), limits.MAX_MESH_PARTS, "MAX_MESH_PARTS",
                             "nodes with geometry")
        instances = [loaded.graph[node] for node in nodes]          # (transform, geometry name)
        shapes = {name: g for name, g in loaded.geometry.items() if isinstance(g, trimesh.Trimesh) and len(g.faces)}
        instances = [(transform, name) for transform, name in instances if name in shapes]
        if not instances:
            raise SceneError("the trimesh.Scene has no triangle meshes")
        limits.check_triangles("the trimesh.Scene", sum(len(shapes[name].faces) for _, name in instances),
                               "triangles (drawn by its nodes)")
        converted = {name: _one(shapes[name]) for name in dict.fromkeys(name for _, name in instances)}
        pieces = [_moved(converted[name], np.asarray(transform, dtype=np.float64)) for transform, name in instances]
        if len(pieces) == 1 and pieces[0] is converted[instances[0][1]]:
            return pieces[0]
        return _concatenate(pieces)
    if not isinstance(loaded, trimesh.Trimesh):
        raise SceneError(f"expected a trimesh.Trimesh or trimesh.Scene, got {type(loaded).__name__}")
    return _one(loaded)


def _moved(mesh: Mesh, transform: np.ndarray):
    """The mesh under a node's (4, 4) transform: itself for the identity, else a namespace of its
    arrays moved (normals by the inverse transpose, faces turned where the transform mirrors)."""
    if np.array_equal(transform, np.eye(4)):
        return mesh
    from types import SimpleNamespace

    linear = transform[:3, :3]
    with np.errstate(all="ignore"):          # inf or NaN positions are refused by Mesh, as not finite
        determinant = np.linalg.det(linear)
        faces = mesh.faces[:, ::-1] if determinant < 0 else mesh.faces
        normals = None
        if mesh.normals is not None and abs(determinant) > 0:
            normals = mesh.normals @ np.linalg.inv(linear)
            normals = normals if np.isfinite(normals).all() else None     # computed instead
        positions = mesh.positions @ linear.T + transform[:3, 3]
    return SimpleNamespace(positions=positions, faces=faces, normals=normals, colors=mesh.colors, uvs=mesh.uvs,
                           materials=mesh.materials)


def _concatenate(pieces: list) -> Mesh:
    """One Mesh of several: normals only if every piece has them (else all are computed),
    colours white and texture coordinates zero where a piece has none, one group per material
    (None, the scene's default material, for the faces of a piece without one)."""
    offsets = np.cumsum([0] + [len(p.positions) for p in pieces[:-1]])
    faces = np.concatenate([p.faces + o for p, o in zip(pieces, offsets)])
    positions = np.concatenate([p.positions for p in pieces])
    normals = (np.concatenate([p.normals for p in pieces])
               if all(p.normals is not None for p in pieces) else None)
    colors = None
    if any(p.colors is not None for p in pieces):
        colors = np.concatenate([p.colors if p.colors is not None else np.ones((len(p.positions), 4))
                                 for p in pieces])
    uvs = None
    if any(p.uvs is not None for p in pieces):   # zeros where a piece has none (it samples no texture)
        uvs = np.concatenate([p.uvs if p.uvs is not None else np.zeros((len(p.positions), 2)) for p in pieces])
    if not any(p.materials for p in pieces):
        return Mesh(positions, faces, normals=normals, colors=colors, uvs=uvs)
    materials, groups = [], []
    for p in pieces:
        material = p.materials[0] if p.materials else None
        if material not in materials:
            materials.append(material)
        groups.append(np.full(len(p.faces), materials.index(material)))
    limits.check_at_most("the trimesh.Scene's materials", len(materials), limits.MAX_MESH_MATERIALS,
                         "MAX_MESH_MATERIALS")
    return Mesh(positions, faces, normals=normals, colors=colors, uvs=uvs, groups=np.concatenate(groups),
                materials=materials)


MAX_TEXTURE_SIDE = limits.MAX_TEXTURE_SIDE


class Texture(_ContentKeyed):
    """An RGBA8 image for a material's `texture`: from an (H, W, 3|4) uint8 array or a PIL image.

    Row 0 is the top of the image (texture coordinate v = 1); values are used as stored (no
    colour-space conversion). Copied on entry, read-only, keyed by content like Mesh.
    """

    __slots__ = ("rgba", "key")

    def __init__(self, image, name: str = "texture"):
        if type(image).__module__.startswith("PIL."):
            image = np.asarray(image.convert("RGBA"))
        try:
            array = np.asarray(image)
        except Exception as error:   # ragged lists and the like
            raise SceneError(f"{name}: expected an image array, got {type(image).__name__} ({error})") from None
        if array.ndim != 3 or array.shape[2] not in (3, 4):
            raise SceneError(f"{name}: expected an (H, W, 3) or (H, W, 4) array, got shape {array.shape}")
        if array.dtype != np.uint8:
            raise SceneError(f"{name}: expected a uint8 image, got dtype {array.dtype}")
        height, width = array.shape[:2]
        if not (1 <= width <= MAX_TEXTURE_SIDE and 1 <= height <= MAX_TEXTURE_SIDE):
            raise SceneError(f"{name}: {width} x {height} texels; each side must be in [1, {MAX_TEXTURE_SIDE}] "
                             f"(MAX_TEXTURE_SIDE)")
        if array.shape[2] == 3:
            array = np.concatenate([array, np.full((height, width, 1), 255, np.uint8)], axis=2)
        object.__setattr__(self, "rgba", _frozen(array))
        digest = blake2b(str(array.shape).encode() + array.tobytes(), digest_size=16)
        object.__setattr__(self, "key", digest.hexdigest())

    def __reduce__(self):
        return Texture, (self.rgba,)          # as Mesh.__reduce__: through the constructor

    def __repr__(self):
        return f"Texture({self.rgba.shape[1]} x {self.rgba.shape[0]})"

    @property
    def translucent(self) -> bool:
        return bool((self.rgba[..., 3] < 255).any())


def is_image_input(value) -> bool:
    """A Texture, a NumPy array or a PIL image (checked without importing PIL)."""
    return isinstance(value, (Texture, np.ndarray)) or type(value).__module__.startswith("PIL.")


class FileMaterial(_ContentKeyed):
    """A material a mesh file (or a trimesh object) carries, in the renderer's terms: the fields
    of scene.Material (defaults where the file is silent) and an optional Texture. Keyed by content.
    The numbers must lie in the ranges of a scene's materials (ranges.py): colours in
    [0, COLOUR_MAX], shininess in [0, EXPONENT_MAX], alpha in [0, 1]; else a SceneError naming
    the field (a mesh reader then draws the faces with the default material, with a warning)."""

    __slots__ = ("ambient", "diffuse", "specular", "emissive", "shininess", "alpha", "texture", "pbr", "key")
    texture_filter = "mipmap"         # as scene.Material's defaults
    texture_wrap = "repeat"
    model = "phong"

    def __init__(self, ambient=(0.2, 0.2, 0.2), diffuse=(0.8, 0.8, 0.8), specular=(0.0, 0.0, 0.0),
                 emissive=(0.0, 0.0, 0.0), shininess=32.0, alpha=1.0, texture=None, pbr=None):
        values = {}
        for name, value, size, upper in (("ambient", ambient, 3, COLOUR_MAX), ("diffuse", diffuse, 3, COLOUR_MAX),
                                         ("specular", specular, 3, COLOUR_MAX), ("emissive", emissive, 3, COLOUR_MAX),
                                         ("shininess", shininess, 1, EXPONENT_MAX), ("alpha", alpha, 1, 1.0)):
            try:
                array = np.asarray(value, dtype=np.float64).reshape(-1)
            except (TypeError, ValueError):
                array = np.zeros(0)
            if array.size == 1 and size == 3:
                array = np.repeat(array, 3)          # MTL allows one number for a grey
            if array.size != size:
                raise SceneError(f"{name}: expected {size} numbers, got {_shown_numbers(value)}")
            if not (np.isfinite(array).all() and (array >= 0).all() and (array <= upper).all()):
                raise SceneError(f"{name}: must be in [0, {upper:g}], got {_shown_numbers(value)}")
            values[name] = tuple(float(x) for x in array) if size == 3 else float(array[0])
        for name, value in values.items():
            object.__setattr__(self, name, value)
        object.__setattr__(self, "texture", texture)
        object.__setattr__(self, "pbr", pbr)     # the file's metallic-roughness material, if it has one
        text = repr(sorted(values.items())) + (texture.key if texture is not None else "")
        if pbr is not None:
            text += "pbr" + pbr.key
        object.__setattr__(self, "key", blake2b(text.encode(), digest_size=16).hexdigest())

    def __reduce__(self):
        # as Mesh.__reduce__: through the constructor (the stored values are within its ranges)
        return FileMaterial, (self.ambient, self.diffuse, self.specular, self.emissive, self.shininess,
                              self.alpha, self.texture, self.pbr)

    def __repr__(self):
        return f"FileMaterial(diffuse={self.diffuse}, texture={self.texture!r})"


class FilePbrMaterial(_ContentKeyed):
    """A glTF metallic-roughness material as a mesh file carries it, in scene.Material's terms for
    model = "pbr" (its fields and defaults; textures as Texture or None); unlit: KHR_materials_unlit,
    the base colour untouched by light. Keyed by content. Numbers out of range are a SceneError
    naming the field (the reader then draws the faces with the default material, with a warning)."""

    __slots__ = ("base_color", "metallic", "roughness", "emissive", "alpha_mode", "alpha_cutoff", "double_sided",
                 "occlusion_strength", "base_color_texture", "metallic_roughness_texture", "occlusion_texture",
                 "emissive_texture", "unlit", "normal_texture", "normal_scale", "key")
    model = "pbr"
    texture_filter = "mipmap"
    texture_wrap = "repeat"
    ALPHA_MODES = ("opaque", "mask", "blend")

    def __init__(self, base_color=(1.0, 1.0, 1.0, 1.0), metallic=1.0, roughness=1.0, emissive=(0.0, 0.0, 0.0),
                 alpha_mode="opaque", alpha_cutoff=0.5, double_sided=False, occlusion_strength=1.0,
                 base_color_texture=None, metallic_roughness_texture=None, occlusion_texture=None,
                 emissive_texture=None, unlit=False, normal_texture=None, normal_scale=1.0):
        values = {}
        for name, value, size, upper in (("base_color", base_color, 4, 1.0), ("metallic", metallic, 1, 1.0),
                                         ("roughness", roughness, 1, 1.0), ("emissive", emissive, 3, COLOUR_MAX),
                                         ("alpha_cutoff", alpha_cutoff, 1, 1.0),
                                         ("occlusion_strength", occlusion_strength, 1, 1.0)):
            try:
                array = np.asarray(value, dtype=np.float64).reshape(-1)
            except (TypeError, ValueError):
                array = np.zeros(0)
            if array.size != size:
                raise SceneError(f"{name}: expected {size} numbers, got {_shown_numbers(value)}")
            if not (np.isfinite(array).all() and (array >= 0).all() and (array <= upper).all()):
                raise SceneError(f"{name}: must be in [0, {upper:g}], got {_shown_numbers(value)}")
            values[name] = tuple(float(x) for x in array) if size > 1 else float(array[0])
        if alpha_mode not in self.ALPHA_MODES:
            raise SceneError(f"alpha_mode: expected one of {', '.join(self.ALPHA_MODES)}, got {alpha_mode!r}")
        scale = float(normal_scale) if isinstance(normal_scale, (int, float)) else math.nan
        if not abs(scale) <= 100.0:
            raise SceneError(f"normal_scale: must be within +-100, got {_shown_numbers(normal_scale)}")
        values.update(alpha_mode=alpha_mode, double_sided=bool(double_sided), unlit=bool(unlit), normal_scale=scale)
        textures = {"base_color_texture": base_color_texture, "metallic_roughness_texture": metallic_roughness_texture,
                    "occlusion_texture": occlusion_texture, "emissive_texture": emissive_texture,
                    "normal_texture": normal_texture}
        for name, value in {**values, **textures}.items():
            object.__setattr__(self, name, value)
        text = repr(sorted(values.items())) + "".join(t.key if t is not None else "-" for t in textures.values())
        object.__setattr__(self, "key", blake2b(text.encode(), digest_size=16).hexdigest())

    def __reduce__(self):
        return FilePbrMaterial, (self.base_color, self.metallic, self.roughness, self.emissive, self.alpha_mode,
                                 self.alpha_cutoff, self.double_sided, self.occlusion_strength, self.base_color_texture,
                                 self.metallic_roughness_texture, self.occlusion_texture, self.emissive_texture,
                                 self.unlit, self.normal_texture, self.normal_scale)

    def __repr__(self):
        return f"FilePbrMaterial(base_color={self.base_color}, metallic={self.metallic}, roughness={self.roughness})"


def _shown_numbers(value) -> str:
    """A few numbers for a message (%.3g each; at most 40 characters)."""
    try:
        text = ", ".join(f"{float(x):.3g}" for x in np.asarray(value, dtype=np.float64).reshape(-1)[:4])
    except (TypeError, ValueError):
        text = type(value).__name__
    return text[:40]


def _mtl_numbers(kwargs: dict, key: str):
    value = kwargs.get(key)
    if value is None:
        return None
    try:
        return [float(x) for x in (value if isinstance(value, (list, tuple)) else [value])]
    except (TypeError, ValueError):
        return None


def _invented(material) -> bool:
    """Whether a trimesh SimpleMaterial is the one trimesh makes up for texture coordinates without
    a material (trimesh.visual.material.empty_material: no MTL numbers and a 2 x 2 image of
    (100, 100, 100, 255)): drawn as a texture it would darken the model, so it is no material."""
    image = material.image
    if getattr(image, "size", None) != (2, 2):
        return False
    return bool((np.asarray(image.convert("RGBA")) == (100, 100, 100, 255)).all())


def file_material(material) -> FileMaterial | None:
    """A trimesh material as a FileMaterial, or None for none (or trimesh's invented default).

    OBJ/MTL (trimesh's SimpleMaterial keeps the MTL's own numbers in .kwargs): Ka, Kd, Ks, Ns,
    Ke, alpha from d or 1 - Tr, map_Kd. glTF (PBRMaterial): baseColorFactor and baseColorTexture
    into ambient and diffuse (and alpha), emissiveFactor, and metallic-roughness as
    ks = 0.04 (1 - metallic) + baseColor metallic, shininess = 2 / roughness^4 - 2 (at most 1e6).
    Numbers out of range are a SceneError naming the field (FileMaterial)."""
    if material is None:
        return None
    kind = type(material).__name__
    if kind == "SimpleMaterial":
        kwargs = getattr(material, "kwargs", {}) or {}
        image = getattr(material, "image", None)
        if not kwargs and (image is None or _invented(material)):
            return None                   # trimesh's default material: the file named none
        fields = {}
        for key, name in (("ka", "ambient"), ("kd", "diffuse"), ("ks", "specular"), ("ke", "emissive")):
            numbers = _mtl_numbers(kwargs, key)
            if numbers:
                fields[name] = numbers[:3] if len(numbers) >= 3 else numbers[:1]
        shininess = _mtl_numbers(kwargs, "ns")
        if shininess:
            fields["shininess"] = shininess[0]
        d, tr = _mtl_numbers(kwargs, "d"), _mtl_numbers(kwargs, "tr")
        if d:
            fields["alpha"] = d[0]
        elif tr:
            fields["alpha"] = 1.0 - tr[0]
        texture = Texture(image) if image is not None else None
        return FileMaterial(**fields, texture=texture)
    if kind == "PBRMaterial":
        base = np.asarray(material.baseColorFactor if material.baseColorFactor is not None else [255] * 4,
                          dtype=np.float64)
        base = base / 255.0 if base.max() > 1.0 or np.asarray(material.baseColorFactor).dtype == np.uint8 else base
        metallic = float(material.metallicFactor) if material.metallicFactor is not None else 1.0
        roughness = float(material.roughnessFactor) if material.roughnessFactor is not None else 1.0
        emissive = material.emissiveFactor if material.emissiveFactor is not None else (0.0, 0.0, 0.0)
        specular = 0.04 * (1 - metallic) + base[:3] * metallic
        shininess = 2.0 / max(roughness, 1e-3) ** 4 - 2.0
        image = material.baseColorTexture
        texture = Texture(image) if image is not None else None
        pbr_textures = {name: Texture(getattr(material, attribute)) if getattr(material, attribute, None) is not None
                        else None for name, attribute in (("metallic_roughness_texture", "metallicRoughnessTexture"),
                                                           ("occlusion_texture", "occlusionTexture"),
                                                           ("emissive_texture", "emissiveTexture"))}
        alpha_mode = str(getattr(material, "alphaMode", None) or "OPAQUE").lower()
        cutoff = getattr(material, "alphaCutoff", None)
        pbr = FilePbrMaterial(base_color=tuple(base[:4]) + (1.0,) * (4 - len(base[:4])), metallic=metallic,
                              roughness=roughness, emissive=emissive,
                              alpha_mode=alpha_mode if alpha_mode in FilePbrMaterial.ALPHA_MODES else "opaque",
                              alpha_cutoff=0.5 if cutoff is None else float(cutoff),
                              double_sided=bool(getattr(material, "doubleSided", False)),
                              base_color_texture=texture, **pbr_textures)
        return FileMaterial(ambient=base[:3], diffuse=base[:3], specular=specular, emissive=emissive,
                            shininess=min(max(shininess, 0.0), EXPONENT_MAX),
                            alpha=float(base[3]) if len(base) > 3 else 1.0, texture=texture, pbr=pbr)
    return None

"""Mesh arrays: built-in primitives, mesh files through trimesh, vertex and face normals.

A Mesh holds exactly what the GPU uploads (float32 positions and normals, uint32
triangle indices, counter-clockwise front faces); the reference renderer reads the same.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import limits
from .errors import SceneError


@dataclass(frozen=True, eq=False)
class Mesh:
    positions: np.ndarray   # (V, 3) float32, object space
    normals: np.ndarray     # (V, 3) float32, unit
    indices: np.ndarray     # (T, 3) uint32, counter-clockwise seen from the front
    closed: bool = False    # watertight and consistently wound: back faces are never visible
    key: str = field(default="")   # content hash: the GPU buffer cache key
    bounds: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)), repr=False)  # (2, 3) min, max

    def __post_init__(self):
        object.__setattr__(self, "positions", np.ascontiguousarray(self.positions, dtype=np.float32))
        object.__setattr__(self, "normals", np.ascontiguousarray(self.normals, dtype=np.float32))
        object.__setattr__(self, "indices", np.ascontiguousarray(self.indices, dtype=np.uint32).reshape(-1, 3))
        if len(self.positions):
            object.__setattr__(self, "bounds", np.stack([self.positions.min(0), self.positions.max(0)]))
        if not self.key:
            digest = hashlib.blake2b(digest_size=16)
            for array in (self.positions, self.normals, self.indices):
                digest.update(array.tobytes())
            object.__setattr__(self, "key", digest.hexdigest())

    @property
    def triangle_count(self) -> int:
        return int(self.indices.shape[0])


def face_normals(positions: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """Unit normals (T, 3) float64 of CCW triangles, (p1 - p0) x (p2 - p0); zero for zero-area ones."""
    p = np.asarray(positions, dtype=np.float64)[indices]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def vertex_normals(positions: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """Gouraud's rule: the average of the adjacent face normals, weighted by the corner angle.

    Angle weights make the result independent of how a flat region is split into triangles.
    Vertices of only zero-area triangles get +z rather than a zero vector.
    """
    p = np.asarray(positions, dtype=np.float64)
    faces = face_normals(p, indices)
    corners = p[indices]
    weights = np.empty(indices.shape)
    for k in range(3):
        a = corners[:, (k + 1) % 3] - corners[:, k]
        b = corners[:, (k + 2) % 3] - corners[:, k]
        cos = np.einsum("ij,ij->i", a, b) / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-300)
        weights[:, k] = np.arccos(np.clip(cos, -1.0, 1.0))
    accumulated = np.zeros_like(p)
    for k in range(3):
        np.add.at(accumulated, indices[:, k], faces * weights[:, k:k + 1])
    length = np.linalg.norm(accumulated, axis=1, keepdims=True)
    fallback = np.tile([0.0, 0.0, 1.0], (len(p), 1))
    return np.where(length > 0, accumulated / np.where(length > 0, length, 1.0), fallback)


def flat_mesh(mesh: Mesh) -> Mesh:
    """Unwelded copy: three vertices per triangle, each carrying the triangle's face normal."""
    positions = mesh.positions[mesh.indices].reshape(-1, 3)
    normals = np.repeat(face_normals(mesh.positions, mesh.indices), 3, axis=0)
    indices = np.arange(len(positions), dtype=np.uint32).reshape(-1, 3)
    return Mesh(positions, normals, indices, closed=mesh.closed)


def plane() -> Mesh:
    """The square [-1, 1] x [-1, 1] in the xz-plane at y = 0, normal +y, two triangles."""
    positions = np.array([[-1, 0, -1], [1, 0, -1], [1, 0, 1], [-1, 0, 1]], dtype=np.float64)
    normals = np.tile([0.0, 1.0, 0.0], (4, 1))
    return Mesh(positions, normals, np.array([[3, 2, 1], [3, 1, 0]]))


def cube() -> Mesh:
    """[-1, 1]^3 with face normals: 24 vertices, 12 triangles, closed."""
    positions, normals, indices = [], [], []
    for axis in range(3):
        for sign in (1.0, -1.0):
            normal = np.zeros(3)
            normal[axis] = sign
            # two tangent axes ordered so that (t1 x t2) = normal: CCW seen from outside
            t1 = np.roll(normal, 1)
            t2 = np.cross(normal, t1)
            base = len(positions)
            for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                positions.append(normal + a * t1 + b * t2)
                normals.append(normal)
            indices += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    return Mesh(np.array(positions), np.array(normals), np.array(indices), closed=True)


def sphere(segments: int = 32) -> Mesh:
    """Unit sphere, `segments` around the equator and segments // 2 rings, analytic normals n = p."""
    if segments < 3:
        raise ValueError(f"segments: must be >= 3, got {segments}")
    rings = max(2, segments // 2)
    theta = np.linspace(0.0, np.pi, rings + 1)               # polar angle from +y
    phi = np.linspace(0.0, 2.0 * np.pi, segments + 1)        # azimuth; seam column duplicated
    t, f = np.meshgrid(theta, phi, indexing="ij")
    positions = np.stack([np.sin(t) * np.sin(f), np.cos(t), np.sin(t) * np.cos(f)], axis=-1).reshape(-1, 3)
    positions[: segments + 1] = [0.0, 1.0, 0.0]              # exact poles
    positions[-(segments + 1):] = [0.0, -1.0, 0.0]
    idx = np.arange((rings + 1) * (segments + 1)).reshape(rings + 1, segments + 1)
    a, b = idx[:-1, :-1], idx[:-1, 1:]      # ring i: a at phi_j, b at phi_j+1
    c, d = idx[1:, :-1], idx[1:, 1:]        # ring i+1
    top = np.stack([a[0], c[0], d[0]], axis=-1)                        # pole caps: one triangle a quad
    bottom = np.stack([a[-1], c[-1], b[-1]], axis=-1)
    middle = np.concatenate([np.stack([a[1:-1], c[1:-1], d[1:-1]], -1).reshape(-1, 3),
                             np.stack([a[1:-1], d[1:-1], b[1:-1]], -1).reshape(-1, 3)])
    indices = np.concatenate([top, middle, bottom])
    return Mesh(positions, positions.copy(), indices, closed=True)


def _file_normals(loaded) -> np.ndarray | None:
    """The vertex normals the file itself stored, or None. trimesh computes normals lazily, so
    only those already in its cache at load time came from the file (it keeps them only when
    loading without force="mesh")."""
    stored = loaded._cache.cache.get("vertex_normals")
    if stored is None or len(stored) != len(loaded.vertices):
        return None
    stored = np.asarray(stored, dtype=np.float64)
    length = np.linalg.norm(stored, axis=1, keepdims=True)
    if not np.isfinite(stored).all() or (length == 0).any():
        return None                       # a file with unusable normals: fall back to our own
    return stored / length


# Text formats whose bytes we decode ourselves: trimesh would guess other encodings with
# charset_normalizer, an optional package, and report its absence instead of the file's fault.
_TEXT_FORMATS = (".obj", ".off")


def load_mesh_file(path: str | Path, field_path: str = "mesh") -> Mesh:
    """A mesh file through trimesh (imported only here); file normals when present, else vertex_normals.

    The file must be a regular file; the files it names (an OBJ's mtllib and textures, a
    glTF's buffers) are read only from inside its own directory tree (inputs.restricted_resolver).
    Vertices must lie within +-ranges.COORD_MAX.
    """
    import io

    import trimesh

    from .inputs import read_regular, restricted_resolver, show_path
    from .ranges import COORD_MAX, largest_magnitude

    path = Path(path)
    shown = show_path(path)
    data = read_regular(path, field_path, limit=(limits.MAX_MESH_FILE_BYTES, "mesh", "MAX_MESH_FILE_BYTES"))
    suffix = path.suffix.lower()
    if suffix in _TEXT_FORMATS:
        # Undecodable bytes become U+FFFD: harmless in a comment, a parse error in a number.
        data = data.decode("utf-8", errors="replace").encode("utf-8")
    try:
        loaded = trimesh.load(io.BytesIO(data), file_type=suffix.lstrip("."), process=False,
                              resolver=restricted_resolver(path.parent, field_path))
        if isinstance(loaded, trimesh.Scene):       # glTF/GLB and multi-object files
            parts = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)]
            loaded = parts[0] if len(parts) == 1 else trimesh.util.concatenate(parts) if parts else None
    except ModuleNotFoundError as error:
        raise SceneError(f"{field_path}: cannot load mesh {shown!r}: trimesh needs the optional "
                         f"package {error.name!r} for this file") from None
    except RecursionError:
        raise SceneError(f"{field_path}: cannot load mesh {shown!r}: nested too deeply") from None
    except Exception as error:   # trimesh raises many types for unreadable files; report them all the same way
        # Only the exception's type: trimesh's messages can quote the file, which may be any file.
        raise SceneError(f"{field_path}: cannot load mesh {shown!r}: not a readable {suffix} file "
                         f"(trimesh raised {type(error).__name__})") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise SceneError(f"{field_path}: no triangles in mesh file {shown!r}")
    limits.check_triangles(field_path, len(loaded.faces))    # before the normals, the costly part
    positions = np.asarray(loaded.vertices, dtype=np.float64)
    indices = np.asarray(loaded.faces, dtype=np.int64)
    if not np.isfinite(positions).all():
        raise SceneError(f"{field_path}: non-finite vertex positions in {shown!r}")
    largest = largest_magnitude(positions)
    if largest > COORD_MAX:
        raise SceneError(f"{field_path}: vertex coordinates must be within +-{COORD_MAX:g} (the "
                         f"float32 range the GPU carries), got {largest:.3g} in {shown!r}")
    normals = _file_normals(loaded)
    if normals is None:
        normals = vertex_normals(positions, indices)
    closed = bool(loaded.is_watertight and loaded.is_winding_consistent)
    return Mesh(positions, normals, indices, closed=closed)

"""MeshArrays (the GPU-ready triangles of a mesh), built-in primitives, welding, crease-aware
normals.

MeshArrays hold exactly what the GPU uploads (float32 positions, normals and optional RGBA vertex
colours, uint32 triangle indices, counter-clockwise front faces); the reference reads the same.
Geometry from users (files, read by mesh_files; renderer.Mesh, trimesh objects) becomes
MeshArrays through `build_mesh`.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from . import geometry

DEFAULT_CREASE_ANGLE = 30.0   # degrees: docs/scene-format.md, `crease_angle`


@dataclass(frozen=True, eq=False)
class MeshArrays:
    """GPU-ready triangles: float32 positions and unit normals, uint32 indices, optional colours
    and texture coordinates, the bounding box and a content key (the GPU buffer cache's)."""
    positions: np.ndarray   # (V, 3) float32, object space
    normals: np.ndarray     # (V, 3) float32, unit
    indices: np.ndarray     # (T, 3) uint32, counter-clockwise seen from the front
    closed: bool = False    # watertight and consistently wound: back faces are never visible
    colors: np.ndarray | None = None   # (V, 4) float32 RGBA vertex colours c, or None (c = 1)
    uvs: np.ndarray | None = None      # (V, 2) float32 texture coordinates (v = 0 at the image's bottom), or None
    key: str = field(default="")   # content hash (the GPU buffer cache key); build_mesh's derives from its source's
    bounds: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)), repr=False)  # (2, 3) min, max
    # (V, 4) float32 unit tangents (xyz, along increasing u) and handedness w (+-1: the bitangent,
    # along increasing v, is w n x t), for normal maps (with_tangents); or None
    tangents: np.ndarray | None = None

    def __post_init__(self):
        object.__setattr__(self, "positions", np.ascontiguousarray(self.positions, dtype=np.float32))
        object.__setattr__(self, "normals", np.ascontiguousarray(self.normals, dtype=np.float32))
        object.__setattr__(self, "indices", np.ascontiguousarray(self.indices, dtype=np.uint32).reshape(-1, 3))
        if self.colors is not None:
            object.__setattr__(self, "colors", np.ascontiguousarray(self.colors, dtype=np.float32).reshape(-1, 4))
        if self.uvs is not None:
            object.__setattr__(self, "uvs", np.ascontiguousarray(self.uvs, dtype=np.float32).reshape(-1, 2))
        if self.tangents is not None:
            object.__setattr__(self, "tangents", np.ascontiguousarray(self.tangents, dtype=np.float32).reshape(-1, 4))
        if len(self.positions):
            object.__setattr__(self, "bounds", bounds_of(self.positions))
        if not self.key:
            digest = geometry.blake2b(digest_size=16)
            for array in (self.positions, self.normals, self.indices):
                digest.update(array)                 # contiguous arrays, hashed without a bytes copy
            for name in ("colors", "uvs", "tangents"):
                if getattr(self, name) is not None:
                    digest.update(name.encode())
                    digest.update(getattr(self, name))
            object.__setattr__(self, "key", digest.hexdigest())

    @property
    def translucent(self) -> bool:
        """Some vertex colour has alpha < 1: the draw blends like a material with alpha < 1."""
        return self.colors is not None and bool((self.colors[:, 3] < 1.0).any())

    @property
    def triangle_count(self) -> int:
        return int(self.indices.shape[0])


def bounds_of(points: np.ndarray) -> np.ndarray:
    """(2, 3) min and max of (N, 3) points per axis. Reduced along contiguous rows: NumPy's
    reduction over the first axis of an (N, 3) array is some 20 times slower (the same values:
    minimum and maximum round nothing)."""
    rows = np.ascontiguousarray(points.T)
    return np.stack([rows.min(axis=1), rows.max(axis=1)])


def face_normals(positions: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """Unit normals (T, 3) float64 of CCW triangles, (p1 - p0) x (p2 - p0); zero for zero-area ones."""
    p = np.asarray(positions, dtype=np.float64)[indices]
    return _unit_normals(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """np.cross of (N, 3) float64 rows, the same bits (the same products and differences, in the
    same order), by columns: several times faster."""
    a0, a1, a2, b0, b1, b2 = a[:, 0], a[:, 1], a[:, 2], b[:, 0], b[:, 1], b[:, 2]
    n = np.empty((len(a), 3))
    np.subtract(a1 * b2, a2 * b1, out=n[:, 0])
    np.subtract(a2 * b0, a0 * b2, out=n[:, 1])
    np.subtract(a0 * b1, a1 * b0, out=n[:, 2])
    return n


def norms(x: np.ndarray) -> np.ndarray:
    """np.linalg.norm(x, axis=1) of (N, 3) float64 rows, the same bits ((x0^2 + x1^2) + x2^2, then
    the root), by columns: several times faster than a reduction along rows of three."""
    x0, x1, x2 = x[:, 0], x[:, 1], x[:, 2]
    return np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)


def _unit_normals(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    n = cross(a, b)
    length = norms(n)[:, None]
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def _edges(corners: np.ndarray) -> list[np.ndarray]:
    """The three edges e_k = c_(k+1) - c_k of (T, 3, 3) triangle corners, (T, 3) each."""
    return [corners[:, (k + 1) % 3] - corners[:, k] for k in range(3)]


def corner_angles(corners: np.ndarray, edges: list[np.ndarray] | None = None) -> np.ndarray:
    """(T, 3) interior angle at each corner of (T, 3, 3) float64 triangle corners, radians.
    The three edges e_k = c_(k+1) - c_k and their lengths are formed once (or given: _edges): the
    angle at corner k is between e_k and -e_(k-1), whose dot product and lengths are those of the
    edges negated exactly (the same bits as forming each corner's two vectors anew)."""
    weights = np.empty(corners.shape[:2])
    edges = _edges(corners) if edges is None else edges
    lengths = [norms(e) for e in edges]
    for k in range(3):
        a, b = edges[k], -edges[(k + 2) % 3]
        cos = np.einsum("ij,ij->i", a, b) / np.maximum(lengths[k] * lengths[(k + 2) % 3], 1e-300)
        weights[:, k] = np.arccos(np.clip(cos, -1.0, 1.0))
    return weights


def vertex_normals(positions: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """Gouraud's rule: the average of the adjacent face normals, weighted by the corner angle.

    Angle weights make the result independent of how a flat region is split into triangles.
    Vertices of only zero-area triangles get +z rather than a zero vector.
    """
    p = np.asarray(positions, dtype=np.float64)
    faces = face_normals(p, indices)
    corners = p[indices]
    weights = corner_angles(corners)
    accumulated = np.zeros_like(p)
    for k in range(3):
        np.add.at(accumulated, indices[:, k], faces * weights[:, k:k + 1])
    length = np.linalg.norm(accumulated, axis=1, keepdims=True)
    fallback = np.tile([0.0, 0.0, 1.0], (len(p), 1))
    return np.where(length > 0, accumulated / np.where(length > 0, length, 1.0), fallback)


def flat_mesh(mesh: MeshArrays) -> MeshArrays:
    """Unwelded copy: three vertices per triangle, each carrying the triangle's face normal."""
    positions = mesh.positions[mesh.indices].reshape(-1, 3)
    normals = np.repeat(face_normals(mesh.positions, mesh.indices), 3, axis=0)
    indices = np.arange(len(positions), dtype=np.uint32).reshape(-1, 3)
    colors = None if mesh.colors is None else mesh.colors[mesh.indices].reshape(-1, 4)
    uvs = None if mesh.uvs is None else mesh.uvs[mesh.indices].reshape(-1, 2)
    return MeshArrays(positions, normals, indices, closed=mesh.closed, colors=colors, uvs=uvs)


def with_tangents(mesh: MeshArrays) -> MeshArrays:
    """The mesh with per-vertex tangents for normal maps, from its texture coordinates: each
    triangle's dp/du and dp/dv (from the uv derivatives), summed per vertex (so weighted by
    area), the tangent made orthogonal to the vertex normal (Gram-Schmidt) and unit, and the
    handedness w = sign((n x t) . dp/dv) (+1 where it is 0). A vertex whose triangles give no
    direction gets any unit tangent orthogonal to its normal. Computed in float64."""
    p, uv = mesh.positions.astype(np.float64), mesh.uvs.astype(np.float64)
    n = mesh.normals.astype(np.float64)
    i = mesh.indices.astype(np.int64)
    e1, e2 = p[i[:, 1]] - p[i[:, 0]], p[i[:, 2]] - p[i[:, 0]]
    d1, d2 = uv[i[:, 1]] - uv[i[:, 0]], uv[i[:, 2]] - uv[i[:, 0]]
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    inverse = np.where(det != 0.0, 1.0 / np.where(det != 0.0, det, 1.0), 0.0)[:, None]
    along_u = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) * inverse
    along_v = (e2 * d1[:, 0:1] - e1 * d2[:, 0:1]) * inverse
    t, b = np.zeros_like(p), np.zeros_like(p)
    for corner in range(3):
        np.add.at(t, i[:, corner], along_u)
        np.add.at(b, i[:, corner], along_v)
    summed = np.linalg.norm(t, axis=1)
    t -= n * np.einsum("ij,ij->i", n, t)[:, None]
    length = np.linalg.norm(t, axis=1)
    # No direction from the uvs (or only along n): any perpendicular, n x the axis least along n.
    fallback = np.cross(n, np.eye(3)[np.argmin(np.abs(n), axis=1)])
    fallback /= np.maximum(np.linalg.norm(fallback, axis=1), 1e-300)[:, None]
    ok = (length > 1e-9 * summed) & (length > 0.0)
    t = np.where(ok[:, None], t / np.where(ok, length, 1.0)[:, None], fallback)
    w = np.where(np.einsum("ij,ij->i", np.cross(n, t), b) < 0.0, -1.0, 1.0)
    return replace(mesh, key="", tangents=np.column_stack([t, w]))


def plane() -> MeshArrays:
    """The square [-1, 1] x [-1, 1] in the xz-plane at y = 0, normal +y, two triangles."""
    positions = np.array([[-1, 0, -1], [1, 0, -1], [1, 0, 1], [-1, 0, 1]], dtype=np.float64)
    normals = np.tile([0.0, 1.0, 0.0], (4, 1))
    return MeshArrays(positions, normals, np.array([[3, 2, 1], [3, 1, 0]]))


def cube() -> MeshArrays:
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
    return MeshArrays(np.array(positions), np.array(normals), np.array(indices), closed=True)


def sphere(segments: int = 32) -> MeshArrays:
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
    return MeshArrays(positions, positions.copy(), indices, closed=True)


# --------------------------------------------------------------------------- user geometry

def weld(positions: np.ndarray) -> np.ndarray:
    """(V,) id of each vertex's position: vertices at exactly the same position share one.
    STL and polygon soups repeat a position once per triangle, bit for bit. (One sort of a 64-bit
    hash of the coordinates' bit patterns, -0.0 made 0.0, checked for collisions: several times
    faster than a lexsort of the three, and than np.unique(axis=0). The ids are numbered in the
    hash's order; what they are used for depends only on which vertices share one.)"""
    p = np.ascontiguousarray(np.asarray(positions, dtype=np.float64).reshape(-1, 3) + 0.0)
    if len(p) == 0:
        return np.zeros(0, dtype=np.int64)
    bits = p.view(np.int64)
    hashed = _mixed(bits[:, 0])
    for k in (1, 2):
        hashed += bits[:, k].view(np.uint64)
        hashed = _mixed(hashed)
    if len(p) <= 1 << 20:
        # The hash's top _HASH_BITS bits and the index in one sort (some three times faster than
        # argsort): two positions sharing those bits are a collision, found below like any other.
        order, ordered = sorted_with_order((hashed >> np.uint64(64 - _HASH_BITS)).astype(np.int64))
    else:
        order = np.argsort(hashed)
        ordered = hashed[order]
    starts = np.empty(len(p), dtype=bool)
    starts[0] = True
    np.not_equal(ordered[1:], ordered[:-1], out=starts[1:])
    # Neighbours in that order whose bits differ under one hash: a collision (column by column:
    # much faster than NumPy's row gathers and reductions along a row of three).
    collided = np.zeros(len(p) - 1, dtype=bool)
    for k in range(3):
        column = bits[:, k].take(order)
        collided |= column[1:] != column[:-1]
    collided &= ~starts[1:]
    if collided.any():
        order = np.lexsort((bits[:, 2], bits[:, 1], bits[:, 0]))     # sort by the bits themselves
        ordered = bits[order]
        starts[1:] = (ordered[1:] != ordered[:-1]).any(axis=1)
    ids = np.empty(len(p), dtype=np.int64)
    ids[order] = np.cumsum(starts) - 1
    return ids


_HASH_BITS = 42        # of weld's hash, sorted with an index of up to 20 bits (sorted_with_order)


def _mixed(x: np.ndarray) -> np.ndarray:
    """splitmix64's finaliser of (N,) 64-bit patterns, as uint64: every input bit moves every output bit."""
    x = x.view(np.uint64) ^ (x.view(np.uint64) >> np.uint64(30))
    x *= np.uint64(0xBF58476D1CE4E5B9)
    x ^= x >> np.uint64(27)
    x *= np.uint64(0x94D049BB133111EB)
    x ^= x >> np.uint64(31)
    return x


def _edge_pairs(welded: np.ndarray):
    """Half-edges of (T, 3) welded triangles that meet exactly one other: (h1, h2) corner ids
    (corner c = 3 t + k starts the edge from vertex k to vertex k + 1 of triangle t) and
    whether the two run the same way (inconsistent winding). Boundary and non-manifold edges
    (one, or three or more, triangles) join nothing."""
    start = welded.reshape(-1)
    following = np.empty(len(start), dtype=np.int64)   # 3 t + (k + 1) % 3, without int64 division
    firsts = np.arange(0, len(start), 3)
    for k in range(3):
        np.add(firsts, (k + 1) % 3, out=following[k::3])
    end = start[following]
    real = start != end
    if real.all():                                       # no edge from a vertex to itself
        ids, low, high = None, np.minimum(start, end), np.maximum(start, end)
    else:
        ids = np.flatnonzero(real)
        low, high = np.minimum(start, end)[real], np.maximum(start, end)[real]
    if len(low) == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, np.zeros(0, dtype=bool), following
    key = low * (int(start.max()) + 1) + high          # one integer per undirected edge
    # The half-edges in edge order, one sort; the two of an edge met twice in corner order.
    order, ordered = sorted_with_order(key)
    run_starts = np.flatnonzero(np.concatenate([[True], ordered[1:] != ordered[:-1]]))
    counts = np.diff(np.concatenate([run_starts, [len(ordered)]]))
    twice = run_starts[counts == 2]
    first = np.minimum(order[twice], order[twice + 1])
    second = np.maximum(order[twice], order[twice + 1])
    h1, h2 = (first, second) if ids is None else (ids[first], ids[second])
    keep = triangle_of(h1) != triangle_of(h2)          # a triangle folded onto itself joins nothing
    h1, h2 = h1[keep], h2[keep]
    return h1, h2, start[h1] == start[h2], following


def sorted_with_order(key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(order, key[order]) of (N,) int64 keys >= 0, equal keys in ascending index order. Where each
    key and its index fit one int64 together, one plain sort of the two (some three times faster
    than argsort and the gather); else a stable argsort."""
    index_bits = max(int(len(key) - 1).bit_length(), 1)
    if len(key) and int(key.max()) < 1 << (62 - index_bits):
        packed = np.sort((key << index_bits) | np.arange(len(key)))
        return packed & ((1 << index_bits) - 1), packed >> index_bits
    order = np.argsort(key, kind="stable")
    return order, key[order]


def triangle_of(corner: np.ndarray) -> np.ndarray:
    """corner // 3 of (N,) int64 corner ids: for ids below 2^31 (MAX_TRIANGLES keeps them there)
    by a multiply and a shift, exact there and several times faster than int64 division."""
    if len(corner) and int(corner.max()) >= 1 << 31:
        return corner // 3
    return (corner * 0xAAAAAAAB) >> 33


def connected_components(count: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Connected-component label (the smallest member), (count,) int64, of each of `count` nodes
    joined by the pairs (a, b): minimum-label propagation with pointer jumping (no SciPy here)."""
    labels = np.arange(count, dtype=np.int64)
    while True:
        at_a, at_b = labels[a], labels[b]
        # Every pair agreeing, each component carries one label: an index in it, at most its
        # smallest member's (labels only fall), so that member; one more pass would change nothing.
        if np.array_equal(at_a, at_b):
            return labels
        low = np.minimum(at_a, at_b)
        np.minimum.at(labels, a, low)
        np.minimum.at(labels, b, low)
        labels = labels[labels]


def crease_normals(positions: np.ndarray, indices: np.ndarray, crease_angle: float, pairs=None):
    """Normals that are smooth across edges whose dihedral angle is at most crease_angle and
    split at sharper ones: ((T * 3,) smoothing group of each corner, numbered in order of their
    first corners, (G,) those first corners, (G, 3) unit group normals).

    Corners of the same welded vertex on triangles joined by smooth edges form one group, whose
    normal is the corner-angle-weighted average of its faces' normals (as vertex_normals).
    """
    p = np.asarray(positions, dtype=np.float64)
    indices = np.asarray(indices, dtype=np.int64)
    corners = np.take(p, indices, axis=0)           # p[indices], some three times faster
    edges = _edges(corners)
    # face_normals' (p1 - p0) x (p2 - p0): p2 - p0 is -e_2 bit for bit (IEEE subtraction is antisymmetric)
    faces = _unit_normals(edges[0], -edges[2])
    h1, h2, same_way, following = pairs if pairs is not None else _edge_pairs(weld(p)[indices])
    t1, t2 = triangle_of(h1), triangle_of(h2)
    cosine = np.einsum("ij,ij->i", np.take(faces, t1, axis=0), np.take(faces, t2, axis=0))
    # A small slack so that a flat region split into triangles (angle 0 up to rounding) is smooth at 0.
    smooth = cosine >= np.cos(np.radians(crease_angle)) - 1e-12
    if not smooth.all():
        h1, h2, same_way = h1[smooth], h2[smooth], same_way[smooth]
    # Join the corners at each end of a smooth edge: same-way edges pair start with start.
    a = np.concatenate([h1, following[h1]])
    b = np.concatenate([np.where(same_way, h2, following[h2]), np.where(same_way, following[h2], h2)])
    labels = connected_components(3 * len(indices), a, b)
    # Groups numbered in the order of their labels (np.unique's inverse, without its sort); a
    # label is its group's smallest corner, so the labels in order are the groups' first corners.
    present = np.zeros(len(labels), dtype=bool)
    present[labels] = True
    group = (np.cumsum(present) - 1)[labels]
    first = np.flatnonzero(present)
    weights = corner_angles(corners, edges).reshape(-1)
    # bincount adds each group's terms in corner order, as np.add.at does: the same sums, faster.
    accumulated = np.stack([np.bincount(group, np.repeat(faces[:, k], 3) * weights, minlength=len(first))
                            for k in range(3)], axis=1)
    length = norms(accumulated)[:, None]
    normals = np.where(length > 0, accumulated / np.where(length > 0, length, 1.0), [0.0, 0.0, 1.0])
    return group, first, normals


def consistent_winding(positions: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """(T, 3) indices with each edge-connected piece wound one way (the way of its first
    triangle), and closed pieces turned outwards (positive signed volume)."""
    p = np.asarray(positions, dtype=np.float64)
    indices = np.array(indices, dtype=np.int64)
    h1, h2, same_way, _ = _edge_pairs(weld(p)[indices])
    t1, t2 = triangle_of(h1), triangle_of(h2)
    count = len(indices)
    # Depth-first over triangles: a neighbour across a same-way edge is flipped relative to us.
    # Each triangle's neighbours in their own order, so that where a piece cannot be wound one way
    # (a Moebius strip) the result does not depend on the order of the pairs (weld's numbering).
    neighbours, of = np.concatenate([t1, t2]), np.concatenate([t2, t1])
    order = np.lexsort((neighbours, of))
    others, relation = neighbours[order], np.concatenate([same_way, same_way])[order]
    starts = np.searchsorted(of[order], np.arange(count + 1))
    flip = np.zeros(count, dtype=bool)
    seen = np.zeros(count, dtype=bool)
    for root in range(count):
        if seen[root]:
            continue
        seen[root] = True
        queue = [root]
        while queue:
            t = queue.pop()
            for k in range(starts[t], starts[t + 1]):
                u = others[k]
                if not seen[u]:
                    seen[u] = True
                    flip[u] = flip[t] ^ relation[k]
                    queue.append(u)
    indices[flip] = indices[flip][:, [0, 2, 1]]
    piece = connected_components(count, t1, t2)
    welded = weld(p)[indices]
    h1, h2, same_way, _ = _edge_pairs(welded)
    paired_edges = np.bincount(np.concatenate([triangle_of(h1), triangle_of(h2)]), minlength=count)
    open_piece = np.zeros(count, dtype=bool)
    np.logical_or.at(open_piece, piece, paired_edges != 3)
    corners = p[indices]
    volume = np.zeros(count)
    np.add.at(volume, piece, np.einsum("ij,ij->i", corners[:, 0], np.cross(corners[:, 1], corners[:, 2])))
    inside_out = (volume[piece] < 0.0) & ~open_piece[piece]
    indices[inside_out] = indices[inside_out][:, [0, 2, 1]]
    return indices


def is_closed(positions: np.ndarray, indices: np.ndarray, pairs=None) -> bool:
    """Every edge (vertices welded by position) joins exactly two triangles that run it in
    opposite directions: watertight and consistently wound, so back faces are never seen."""
    count = len(indices)
    if count == 0:
        return False
    h1, h2, same_way, _ = pairs if pairs is not None else _edge_pairs(weld(positions)[np.asarray(indices, np.int64)])
    return 2 * len(h1) == 3 * count and not same_way.any()


def build_mesh(source: geometry.Mesh, crease_angle: float | None = None, fix_winding: bool = False) -> MeshArrays:
    """The MeshArrays of user geometry (a file's or a renderer.Mesh, alike).

    Normals the source carries are kept unless crease_angle is given; otherwise (or then)
    they are crease normals (default DEFAULT_CREASE_ANGLE degrees), with vertices welded by
    position and split where a crease or a colour seam needs it.
    """
    positions, indices, colors, uvs = source.positions, source.faces, source.colors, source.uvs
    # The result is a function of the source's content and the options: its key is derived from
    # theirs, without hashing the arrays built.
    key = geometry.blake2b(f"build_mesh {source.key} {crease_angle!r} {fix_winding!r}".encode(),
                           digest_size=16).hexdigest()
    if fix_winding:
        indices = consistent_winding(positions, indices)
    pairs = _edge_pairs(weld(positions)[np.asarray(indices, dtype=np.int64)])   # shared by both uses
    closed = is_closed(positions, indices, pairs)
    if source.normals is not None and crease_angle is None:
        length = np.linalg.norm(source.normals, axis=1, keepdims=True)
        if np.isfinite(source.normals).all() and (length > 0).all():
            return MeshArrays(positions, source.normals / length, indices, closed=closed, colors=colors, uvs=uvs,
                              key=key)
    angle = DEFAULT_CREASE_ANGLE if crease_angle is None else crease_angle
    group, first, normals = crease_normals(positions, indices, angle, pairs)
    corner_vertex = np.asarray(indices, dtype=np.int64).reshape(-1)
    # One output vertex per smoothing group, or per (group, source vertex) where vertices at
    # one position carry different colours (uvs alike).
    if colors is None and uvs is None:
        new_index = group          # np.unique's first occurrences and inverse, without its sort
    else:
        _, first, new_index = np.unique(group * len(positions) + corner_vertex, return_index=True,
                                        return_inverse=True)
    source_vertex = corner_vertex[first]
    return MeshArrays(positions[source_vertex], normals[group[first]], new_index.reshape(-1, 3), closed=closed,
                      colors=None if colors is None else colors[source_vertex],
                      uvs=None if uvs is None else uvs[source_vertex], key=key)


def select_faces(mesh: MeshArrays, chosen: np.ndarray) -> MeshArrays:
    """The triangles `chosen` (a boolean mask) of MeshArrays with only the vertices they use."""
    indices = mesh.indices[chosen].astype(np.int64)
    used, compact = np.unique(indices, return_inverse=True)
    pick = lambda a: None if a is None else a[used]   # noqa: E731
    return MeshArrays(mesh.positions[used], mesh.normals[used], compact.reshape(-1, 3),
                closed=is_closed(mesh.positions[used], compact.reshape(-1, 3)),
                colors=pick(mesh.colors), uvs=pick(mesh.uvs))

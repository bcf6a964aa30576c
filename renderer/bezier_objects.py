"""Bezier scene objects: patch data by name or .bpt file, tessellated into cached MeshArrays.

The grid comes from `subdivisions`, an object-space `tolerance`, or `tolerance_px` (pixels
for this camera and image size; the default, 0.5 px). MeshArrays are cached by (patch data,
grid). A pixel tolerance is rounded down onto a fixed ladder first, so the grid is a function
of the current camera alone and nearby cameras share it (no history, no new mesh).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from . import bezier, geometry, limits, tessellate
from .culling import box_corners, box_inside_clip, visible_patches
from .errors import SceneError
from .mesh import MeshArrays

DEFAULT_TOLERANCE_PX = 0.5
# Rungs of the tolerance ladder per octave: tolerances are rounded down to 2^(k / RUNGS_PER_OCTAVE).
# Two rungs an octave cost at most sqrt(2) (about 1.2 on average) more triangles than needed.
RUNGS_PER_OCTAVE = 2


def _patches(obj, field: str, cache) -> tuple[np.ndarray, str]:
    """The object's (N, 4, 4, 3) control points and a digest of them."""
    if obj.bezier == "teapot":
        key = ("patches", "teapot")
        load = bezier.teapot_patches
    else:
        path = Path(obj.bezier)
        try:
            stat = path.stat()
        except OSError as error:
            raise SceneError(f"{field}.bezier: file not found: {path}") from error
        key = ("patches", str(path), stat.st_mtime_ns, stat.st_size)

        def load():
            try:
                return bezier.load_bpt(path)
            except ValueError as error:
                raise SceneError(f"{field}.bezier: {error}") from error

    def with_digest():
        patches = load()
        return patches, geometry.blake2b(patches.tobytes(), digest_size=16).hexdigest()

    return cache.get(key, with_digest)


def _subset(mesh: MeshArrays, tessellated, visible: np.ndarray) -> MeshArrays:
    """The triangles of the visible patches only, vertices compacted. Grids, seam welding and seam
    normals come from the whole object, so the visible pixels are exactly those of the full mesh."""
    triangles = mesh.indices[visible[tessellated.triangle_patch]]
    used, compact = np.unique(triangles, return_inverse=True)
    return MeshArrays(mesh.positions[used], mesh.normals[used], compact.reshape(-1, 3).astype(np.uint32))


def _box_of(patches: np.ndarray) -> tuple[np.ndarray, list[float], np.ndarray]:
    """What a new camera needs of the control points and does not change: their box's 8 corners
    and largest |coordinate| per axis, and the points as contiguous rows (3, 16 N), read-only."""
    points = patches.reshape(-1, 3)
    bounds = np.stack([points.min(axis=0), points.max(axis=0)])
    return (_read_only(box_corners(bounds)), np.abs(bounds).max(axis=0).tolist(),
            _read_only(np.ascontiguousarray(points.T)))


def _edges_of(patches: np.ndarray) -> tessellate.EdgeClasses:
    edges = tessellate.edge_classes(patches)
    for array in (edges.cls, edges.reversed, edges.degenerate, edges.size):
        _read_only(array)
    return edges


def _read_only(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False            # shared through the cache: no frame may change it
    return array


def control_corners(obj, field: str, cache) -> np.ndarray:
    """(8, 3) corners of the box of a Bezier object's control points (object space): every point
    of the surface lies in their convex hull, so in this box (framing a scene without a camera)."""
    patches, digest = _patches(obj, field, cache)
    return cache.get(("patch box", digest), lambda: _box_of(patches))[0]


def ladder_tolerance(tolerance: np.ndarray) -> np.ndarray:
    """Each tolerance (N,) > 0 rounded down to the ladder 2^(k / RUNGS_PER_OCTAVE), k integer.

    A pixel tolerance changes with every camera move; its rung changes only when a patch's
    tolerance crosses a power of 2^(1/RUNGS_PER_OCTAVE), so a small move keeps the grid (and the
    mesh, and the GPU buffers) while the grid stays a pure function of this frame's camera.
    Rounding down keeps the error bound within the tolerance asked for.
    """
    exponent = np.floor(np.log2(tolerance) * RUNGS_PER_OCTAVE)
    rung = np.exp2(exponent / RUNGS_PER_OCTAVE)
    # exp2 of a non-integer power may round above tolerance; one rung lower is then the answer.
    return np.where(rung <= tolerance, rung, np.exp2((exponent - 1) / RUNGS_PER_OCTAVE))


def bezier_mesh(obj, field: str, cache, model_view, projection, width: int, height: int,
                reverse_z: bool = False, cull: bool = True) -> MeshArrays | None:
    """The tessellated MeshArrays of a Bezier object's visible patches (float32 positions, analytic
    normals), or None when no patch is in view; cull=False keeps every patch."""
    patches, digest = _patches(obj, field, cache)
    corners, extent, points_t = cache.get(("patch box", digest), lambda: _box_of(patches))
    visible = None                          # every patch
    if cull:
        mvp = projection @ model_view
        # A box of the control points well inside the view needs no test of each patch.
        if not box_inside_clip((corners @ mvp[:, :3].T + mvp[:, 3]).tolist(), extent, mvp.tolist(), reverse_z):
            visible = visible_patches(patches, mvp, reverse_z, points_t)
            if not visible.any():
                return None
    option = ("subdivisions" if obj.subdivisions is not None else
              "tolerance" if obj.tolerance is not None else "tolerance_px")
    try:
        if obj.subdivisions is not None:
            grid = np.full((len(patches), 2), int(obj.subdivisions), dtype=np.int32)
        else:
            if obj.tolerance is not None:
                tolerance = obj.tolerance
            else:
                tolerance = float(ladder_tolerance(tessellate.smallest_tolerance_from_pixels(
                    patches, model_view, projection, width, height, obj.tolerance_px or DEFAULT_TOLERANCE_PX,
                    points_t)))
            # The grid is a function of the patches and one tolerance: nearby cameras share the rung.
            grid = cache.get(("grid", digest, tolerance, limits.MAX_PATCH_SEGMENTS),
                             lambda: _read_only(tessellate.grid_for_tolerance(
                                 patches, tolerance, max_segments=limits.MAX_PATCH_SEGMENTS)))
    except ValueError as error:
        raise SceneError(f"{field}.{option}: {error} (MAX_PATCH_SEGMENTS)") from error

    def build():
        # Shared sides take the larger count of their two patches: count after matching, before
        # any vertex is allocated.
        # The sides' classes depend on the patches alone: every grid of them shares one.
        edges = cache.get(("edge classes", digest), lambda: _edges_of(patches))
        matched = tessellate.matched_grid(patches, grid, edges)
        limits.check_triangles(f"{field}.{option}", 2 * int(matched.prod(axis=1, dtype=np.int64).sum()))
        tessellated = tessellate.tessellate(patches, subdivisions=matched, edges=edges)
        # Its content is a function of the patches and the matched grid: they key the GPU
        # buffers, and its arrays need no hashing.
        content = geometry.blake2b(b"bezier" + digest.encode() + matched.astype(np.int64).tobytes(), digest_size=16)
        return tessellated, MeshArrays(tessellated.positions, tessellated.normals, tessellated.indices,
                                 key=f"bezier-{content.hexdigest()}")

    key = ("bezier", digest, grid.tobytes())
    tessellated, whole = cache.get(key, build)
    if visible is None or visible.all():
        return whole
    return cache.get(key + (np.packbits(visible).tobytes(),), lambda: _subset(whole, tessellated, visible))

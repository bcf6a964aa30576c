"""Bezier scene objects: patch data by name or .bpt file, tessellated into cached Meshes.

The grid comes from `subdivisions`, an object-space `tolerance`, or `tolerance_px` (pixels
for this camera and image size; the default, 0.5 px). Meshes are cached by (patch data,
grid), so a camera move that keeps every patch's grid does not tessellate again.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from . import bezier, tessellate
from .errors import SceneError
from .mesh import Mesh

DEFAULT_TOLERANCE_PX = 0.5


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
        return patches, hashlib.blake2b(patches.tobytes(), digest_size=16).hexdigest()

    return cache.get(key, with_digest)


def visible_patches(patches: np.ndarray, mvp: np.ndarray, reverse_z: bool) -> np.ndarray:
    """(N,) bool: patches whose control net is not wholly outside one clip plane (a patch lies in
    the convex hull of its control points, so the others cannot be seen)."""
    from .prepare import outside_frustum

    return ~outside_frustum(patches.reshape(len(patches), 16, 3), mvp, reverse_z)


def _subset(mesh: Mesh, tessellated, visible: np.ndarray) -> Mesh:
    """The triangles of the visible patches only, vertices compacted. Grids, seam welding and seam
    normals come from the whole object, so the visible pixels are exactly those of the full mesh."""
    triangles = mesh.indices[visible[tessellated.triangle_patch]]
    used, compact = np.unique(triangles, return_inverse=True)
    return Mesh(mesh.positions[used], mesh.normals[used], compact.reshape(-1, 3).astype(np.uint32))


def bezier_mesh(obj, field: str, cache, model_view, projection, width: int, height: int,
                reverse_z: bool = False) -> Mesh | None:
    """The tessellated Mesh of a Bezier object's visible patches (float32 positions, analytic
    normals), or None when no patch is in view."""
    patches, digest = _patches(obj, field, cache)
    visible = visible_patches(patches, projection @ model_view, reverse_z)
    if not visible.any():
        return None
    try:
        if obj.subdivisions is not None:
            grid = np.full((len(patches), 2), int(obj.subdivisions), dtype=np.int32)
        else:
            if obj.tolerance is not None:
                tolerance = obj.tolerance
            else:
                tolerance = tessellate.patch_tolerances_from_pixels(
                    patches, model_view, projection, width, height, obj.tolerance_px or DEFAULT_TOLERANCE_PX)
            grid = tessellate.grid_for_tolerance(patches, tolerance)
    except ValueError as error:
        option = "subdivisions" if obj.subdivisions is not None else (
            "tolerance" if obj.tolerance is not None else "tolerance_px")
        raise SceneError(f"{field}.{option}: {error}") from error

    def build():
        tessellated = tessellate.tessellate(patches, subdivisions=grid)
        return tessellated, Mesh(tessellated.positions, tessellated.normals, tessellated.indices)

    key = ("bezier", digest, grid.tobytes())
    tessellated, whole = cache.get(key, build)
    if visible.all():
        return whole
    return cache.get(key + (np.packbits(visible).tobytes(),), lambda: _subset(whole, tessellated, visible))

"""Bezier scene objects: patch data by name or .bpt file, tessellated into cached Meshes.

The grid comes from `subdivisions`, an object-space `tolerance`, or `tolerance_px` (pixels
for this camera and image size; the default, 0.5 px). Meshes are cached by (patch data,
grid); a pixel-tolerance object keeps its last grid while that is fine enough and at most
twice as fine as needed, so a camera move does not tessellate again.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from . import bezier, tessellate
from .errors import SceneError
from .mesh import Mesh

DEFAULT_TOLERANCE_PX = 0.5
HEADROOM = 0.8      # new pixel-tolerance grids are built for 0.8 of the tolerance (_pixel_tolerance_grid)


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


def _pixel_tolerance_grid(cache, digest: str, patches: np.ndarray, tolerance: np.ndarray) -> np.ndarray:
    """A pixel tolerance asks for a new grid whenever the camera moves. The grid last used for
    these patches is kept while its error bound still meets every patch's tolerance and it has at
    most four times the cells needed (twice as fine a side), so a camera move re-uploads only
    uniforms and a large zoom-out still coarsens the mesh. A new grid is built for HEADROOM of the
    tolerance, so that small moves towards the object keep it too."""
    last = cache.get(("bezier-last-grid", digest), dict)   # one mutable slot per patch set
    previous = last.get("grid")
    if previous is not None:
        needed = tessellate.grid_for_tolerance(patches, tolerance)
        fine_enough = np.all(tessellate.error_bound(patches, previous[:, 0], previous[:, 1]) <= tolerance)
        if fine_enough and previous.prod(axis=1).sum() <= 4 * needed.prod(axis=1).sum():
            return previous
    last["grid"] = tessellate.grid_for_tolerance(patches, HEADROOM * tolerance)
    return last["grid"]


def bezier_mesh(obj, field: str, cache, model_view, projection, width: int, height: int,
                reverse_z: bool = False, cull: bool = True) -> Mesh | None:
    """The tessellated Mesh of a Bezier object's visible patches (float32 positions, analytic
    normals), or None when no patch is in view; cull=False keeps every patch."""
    patches, digest = _patches(obj, field, cache)
    visible = (visible_patches(patches, projection @ model_view, reverse_z) if cull
               else np.ones(len(patches), dtype=bool))
    if not visible.any():
        return None
    try:
        if obj.subdivisions is not None:
            grid = np.full((len(patches), 2), int(obj.subdivisions), dtype=np.int32)
        elif obj.tolerance is not None:
            grid = tessellate.grid_for_tolerance(patches, obj.tolerance)
        else:
            tolerance = tessellate.patch_tolerances_from_pixels(
                patches, model_view, projection, width, height, obj.tolerance_px or DEFAULT_TOLERANCE_PX)
            grid = _pixel_tolerance_grid(cache, digest, patches, tolerance)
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

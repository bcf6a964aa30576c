"""Bicubic patches -> indexed triangle meshes: uniform and error-bounded grids, crack-free welds.

Owns the BezierMesh arrays, the second-derivative error bound that picks each patch's grid,
the pixel-to-object tolerance conversion and the measured mesh-to-surface error. Evaluation
lives in renderer/bezier.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from renderer.mesh import connected_components
from renderer.bezier import (
    _check_patches,
    bernstein,
    patch_eval,
    row_lengths,
    scattered_normals,
)

#: Shared patch edges are detected by matching control points to this fraction of the
#: model's extent (the classic teapot's shared boundaries agree exactly).
WELD_REL = 1e-9


@dataclass(frozen=True, eq=False)   # arrays: compared by identity
class BezierMesh:
    """An indexed triangle mesh of bicubic patches, with what is needed to measure its error.

    positions (V, 3) float64, normals (V, 3) float64 unit, indices (T, 3) uint32
    (counter-clockwise seen from the side n = p_u x p_v points to). uv (V, 2) float64 and
    patch (V,) int32: each vertex's parameters in the patch that owns it (a vertex welded
    on a seam belongs to several patches; the lowest-numbered grid point's patch owns it).
    triangle_patch (T,) int32 and triangle_grid (T, 3) int64: each triangle's patch and the
    flat grid ids of its corners (triangle_uv gives their parameters). grid (N, 2) int32:
    segments (n_u, n_v) per patch;
    grid_offset (N + 1,) int64 and grid_vertex (G,) uint32: the mesh vertex of grid point
    (a, b) of patch p is grid_vertex[grid_offset[p] + a * (n_v + 1) + b].
    """

    positions: np.ndarray
    normals: np.ndarray
    indices: np.ndarray
    uv: np.ndarray
    patch: np.ndarray
    triangle_patch: np.ndarray
    triangle_grid: np.ndarray
    grid: np.ndarray
    grid_offset: np.ndarray
    grid_vertex: np.ndarray

    @property
    def triangle_count(self) -> int:
        return int(self.indices.shape[0])

    def grid_uv(self, grid_id) -> np.ndarray:
        """Parameters (K, 2) float64 of grid points given by their flat ids (K,) int."""
        g = np.asarray(grid_id, dtype=np.int64)
        p = np.searchsorted(self.grid_offset, g, side="right") - 1
        nu = self.grid[p, 0].astype(np.int64)
        nv = self.grid[p, 1].astype(np.int64)
        local = g - self.grid_offset[p]
        return np.stack([(local // (nv + 1)) / nu, (local % (nv + 1)) / nv], axis=-1)

    @property
    def triangle_uv(self) -> np.ndarray:
        """Parameters (T, 3, 2) float64 of each triangle's corners in its patch."""
        return self.grid_uv(self.triangle_grid)


# ------------------------------------------------------------------------ the error bound

def second_derivative_bounds(patches) -> np.ndarray:
    """Bounds on |p_uu|, |p_uv|, |p_vv| over each patch from its control net, (N, 3) float64.

    For a cubic, p_uu = 6 sum B^1_k(u) B^3_j(v) (P[k+2,j] - 2 P[k+1,j] + P[k,j]) is a convex
    combination, so |p_uu| <= 6 max |second differences along u|; likewise |p_vv| <= 6 max
    |second differences along v| and, from p_uv = 9 sum B^2_k(u) B^2_l(v) (mixed difference
    P[k+1,l+1] - P[k+1,l] - P[k,l+1] + P[k,l]), |p_uv| <= 9 max |mixed differences|.
    """
    P = _check_patches(patches)
    duu = P[:, 2:] - 2.0 * P[:, 1:-1] + P[:, :-2]
    dvv = P[:, :, 2:] - 2.0 * P[:, :, 1:-1] + P[:, :, :-2]
    duv = P[:, 1:, 1:] - P[:, 1:, :-1] - P[:, :-1, 1:] + P[:, :-1, :-1]

    def mx(d):
        return np.linalg.norm(d, axis=-1).reshape(P.shape[0], -1).max(axis=1)

    return np.stack([6.0 * mx(duu), 9.0 * mx(duv), 6.0 * mx(dvv)], axis=1)


def error_bound(patches, n_u, n_v) -> np.ndarray:
    """Upper bound on the distance between each patch and its n_u x n_v grid triangles, (N,).

    e <= (1/8) (h_u^2 M_uu + 2 h_u h_v M_uv + h_v^2 M_vv) with h = 1/n (Filip, Magedson and
    Markot 1986, for the two triangles of every grid cell), M from second_derivative_bounds.
    n_u, n_v: scalars or (N,) ints >= 1. Units: those of the control points.
    """
    m = second_derivative_bounds(patches)
    hu = 1.0 / np.asarray(n_u, dtype=np.float64)
    hv = 1.0 / np.asarray(n_v, dtype=np.float64)
    return 0.125 * (hu * hu * m[:, 0] + 2.0 * hu * hv * m[:, 1] + hv * hv * m[:, 2])


def grid_for_tolerance(patches, tolerance, max_segments: int = 1024) -> np.ndarray:
    """Smallest grids (n_u, n_v) per patch, fewest cells n_u n_v, whose error bound is <= tolerance,
    (N, 2) int32.

    tolerance: object units, a scalar or (N,) array, > 0. Every n_u from 1 to four times the
    smallest admissible one is tried: for each, the largest h_v with M_vv h_v^2 + 2 M_uv h_u h_v <= 8 tol - M_uu h_u^2 is taken in
    the cancellation-free form rest / (sqrt((M_uv h_u)^2 + M_vv rest) + M_uv h_u), which also holds
    where M_vv = 0 (a ruled, twisted patch). Raises ValueError if a patch would need more than
    max_segments segments in one direction.
    """
    P = _check_patches(patches)
    n = P.shape[0]
    tol = np.broadcast_to(np.asarray(tolerance, dtype=np.float64), (n,))
    if not np.all(np.isfinite(tol)) or np.any(tol <= 0.0):
        raise ValueError(f"tolerance: must be finite and > 0, got {tolerance!r}")
    m = second_derivative_bounds(P)
    a, b, c = (m[:, k:k + 1] for k in range(3))              # (N, 1) each
    # n_u below sqrt(M_uu / (8 tol)) leaves no budget for v; far above it the cells only grow (or,
    # with M_vv = 0, fall by under 7 % beyond 4x): search 1 .. 4x the smallest admissible n_u.
    smallest = np.ceil(np.sqrt(a[:, 0] / (8.0 * tol)))
    count = int(min(max_segments, 4.0 * smallest.max() + 4.0))
    candidates = np.arange(1, count + 1, dtype=np.float64)[None, :]
    hu = 1.0 / candidates                                      # (1, S)
    rest = 8.0 * tol[:, None] - a * hu * hu                    # (N, S)
    with np.errstate(divide="ignore", invalid="ignore"):
        root = np.sqrt((b * hu) ** 2 + c * np.maximum(rest, 0.0)) + b * hu
        hv_max = np.where(root > 0.0, rest / root, np.inf)     # no v curvature nor twist: any h_v
        nv = np.where(rest > 0.0, np.maximum(np.ceil(1.0 / hv_max), 1.0), np.inf)
    # Rounding of the closed form: step n_v up where the bound is still (barely) exceeded.
    finite = np.isfinite(nv)
    for _ in range(4):
        bound = 0.125 * (a * hu * hu + 2.0 * b * hu / np.where(finite, nv, 1.0) + c / np.where(finite, nv, 1.0) ** 2)
        over = finite & (bound > tol[:, None])
        if not over.any():
            break
        nv = np.where(over, nv + 1.0, nv)
    nv = np.where(nv <= max_segments, nv, np.inf)
    cells = candidates * nv
    best = np.argmin(cells, axis=1)                            # first (smallest n_u) on ties
    rows = np.arange(n)
    if not np.all(np.isfinite(cells[rows, best])):
        p = int(np.flatnonzero(~np.isfinite(cells[rows, best]))[0])
        raise ValueError(f"needs more than {max_segments} segments per side on patch {p} "
                         f"(object-space tolerance {float(tol[p]):.3g})")
    return np.stack([best + 1, nv[rows, best]], axis=1).astype(np.int32)


def patch_tolerances_from_pixels(patches, model_view, projection, width: int, height: int,
                                 tolerance_px: float) -> np.ndarray:
    """Object-space tolerances (N,) float64 that keep each patch's error under tolerance_px.

    model_view, projection: (4, 4) float64 (column vectors, clip = projection @ model_view @ p);
    width, height: the image size in pixels. A displacement d in eye space moves the NDC x
    of a visible point (|x_ndc| <= 1) by at most |d| (|P_0| + |P_3|) / w, where P_0, P_3 are
    the first three entries of the projection's rows 0 and 3 and w is the clip w; one pixel
    is 2 / width in NDC. The patch's w is bounded below by the smallest w over its control
    net (the surface lies in its convex hull) and by the near plane. An object-space
    distance e is at most sigma_max(model_view[:3, :3]) e in eye space. Orthographic
    projections (row 3 = [0, 0, 0, 1]) give the same tolerance for every patch.
    """
    P = _check_patches(patches)
    mv = np.asarray(model_view, dtype=np.float64)
    pr = np.asarray(projection, dtype=np.float64)
    if mv.shape != (4, 4):
        raise ValueError(f"model_view: must have shape (4, 4), got {mv.shape}")
    if pr.shape != (4, 4):
        raise ValueError(f"projection: must have shape (4, 4), got {pr.shape}")
    for name, val in (("width", width), ("height", height)):
        if int(val) != val or val < 1:
            raise ValueError(f"{name}: must be an integer >= 1, got {val!r}")
    if not (math.isfinite(tolerance_px) and tolerance_px > 0.0):
        raise ValueError(f"tolerance_px: must be finite and > 0, got {tolerance_px!r}")
    row3 = pr[3, :3]
    gx, gy, near_w = _projection_terms(pr)
    flat = P.reshape(-1, 3)
    eye = flat @ mv[:3, :3].T + mv[:3, 3]
    w = (eye @ row3 + pr[3, 3]).reshape(P.shape[0], 16).min(axis=1)
    if near_w is not None:
        w = np.maximum(w, near_w)
    elif pr[3, 3] <= 0.0:
        raise ValueError(f"projection: orthographic w must be > 0, got {pr[3, 3]}")
    # Eye-space length of one pixel at clip w, in the worse of the two image directions.
    pixel = np.minimum(2.0 * w / (width * gx), 2.0 * w / (height * gy))
    sigma = np.linalg.svd(mv[:3, :3], compute_uv=False)[0]
    if sigma == 0.0:
        raise ValueError("model_view: the 3x3 part must not be singular")
    return tolerance_px * pixel / sigma


def smallest_tolerance_from_pixels(patches: np.ndarray, model_view: np.ndarray, projection: np.ndarray,
                                   width: int, height: int, tolerance_px: float,
                                   points_t: np.ndarray | None = None) -> float:
    """patch_tolerances_from_pixels(...).min() of checked arguments (a prepared frame's), the
    same bits in fewer steps. Each patch's tolerance is a non-decreasing function of its
    smallest clip w (rounded products and quotients by positive numbers, the clamp to the near
    plane and the minimum of the two image directions all keep order), so the smallest
    tolerance is that function of the smallest w over every control point. The eye-space points
    are computed as rows (the same bits as patch_tolerances_from_pixels' (M, 3) product, tested)
    and w from them as there, since the dot with row 3 is BLAS's and its bits depend on the layout.
    points_t: the control points as rows (3, M), contiguous, when kept (camera-free)."""
    pr = projection
    gx, gy, near_w = _projection_terms(pr)
    mv = model_view
    if points_t is None:
        points_t = np.ascontiguousarray(patches.reshape(-1, 3).T)
    eye = np.ascontiguousarray((mv[:3, :3] @ points_t + mv[:3, 3:]).T)
    w = float((eye @ pr[3, :3]).min()) + float(pr[3, 3])
    if near_w is not None:
        w = max(w, near_w) if w == w else w       # np.maximum keeps a NaN
    elif pr[3, 3] <= 0.0:
        raise ValueError(f"projection: orthographic w must be > 0, got {pr[3, 3]}")
    pixel = min(2.0 * w / (width * gx), 2.0 * w / (height * gy)) if w == w else w
    sigma = float(np.linalg.svd(mv[:3, :3], compute_uv=False)[0])
    if sigma == 0.0:
        raise ValueError("model_view: the 3x3 part must not be singular")
    return tolerance_px * pixel / sigma


def _projection_terms(pr: np.ndarray) -> tuple[float, float, float | None]:
    """(gx, gy, near w or None for an orthographic projection) of a (4, 4) projection matrix:
    the per-projection part of patch_tolerances_from_pixels."""
    row3 = pr[3, :3]
    gx = np.linalg.norm(pr[0, :3]) + np.linalg.norm(row3)
    gy = np.linalg.norm(pr[1, :3]) + np.linalg.norm(row3)
    if gx == 0.0 or gy == 0.0:
        raise ValueError("projection: rows 0 and 1 must not vanish")
    return gx, gy, (_near_w(pr) if (row3 != 0.0).any() else None)


def _near_w(pr: np.ndarray) -> float:
    """The clip w of the near plane of a perspective projection (the smaller of the depths
    where z_ndc = +1 or -1, so it works for standard and reverse-Z matrices)."""
    a, b, c, d = pr[2, 2], pr[2, 3], pr[3, 2], pr[3, 3]
    ws = []
    for s in (1.0, -1.0):
        den = a - s * c
        if den != 0.0:
            z = (s * d - b) / den
            w = c * z + d
            if np.isfinite(w) and w > 0.0:
                ws.append(w)
    if not ws:
        raise ValueError("projection: cannot find a near plane with positive w")
    return min(ws)


# ------------------------------------------------------------------ shared-edge detection

# Patch sides: 0: v = 0 (P[:, 0], along u), 1: u = 1 (P[3, :], along v),
#              2: v = 1 (P[:, 3], along u), 3: u = 0 (P[0, :], along v).
def patch_edges(patches) -> np.ndarray:
    """Control points of the four boundary curves of each patch, (N, 4, 4, 3) float64.

    edges[p, s] lists the curve of side s in increasing parameter: s = 0: v = 0, 1: u = 1,
    2: v = 1, 3: u = 0.
    """
    P = _check_patches(patches)
    return np.stack([P[:, :, 0], P[:, 3, :], P[:, :, 3], P[:, 0, :]], axis=1)


@dataclass(frozen=True, eq=False)   # arrays: compared by identity
class EdgeClasses:
    """Patch sides grouped by identical boundary curves: arrays over the 4N sides (p, s)."""

    cls: np.ndarray        # (N, 4) int64: class id of each side
    reversed: np.ndarray   # (N, 4) bool: the side runs against its class's direction
    degenerate: np.ndarray  # (N, 4) bool: the side is collapsed to one point
    size: np.ndarray       # (C,) int64: number of sides in each class


def edge_classes(patches, weld_rel: float = WELD_REL) -> EdgeClasses:
    """Group patch sides whose boundary control points agree (either direction) to
    weld_rel times the model extent; collapsed sides (one point) are flagged degenerate."""
    P = _check_patches(patches)
    n = P.shape[0]
    flat = P.reshape(-1, 3)
    extent = float(np.linalg.norm(flat.max(axis=0) - flat.min(axis=0))) or 1.0
    quantum = weld_rel * extent
    e = patch_edges(P).reshape(4 * n, 4, 3)
    fwd = np.round(e / quantum).astype(np.int64).reshape(4 * n, 12)
    rev = np.round(e[:, ::-1] / quantum).astype(np.int64).reshape(4 * n, 12)
    diff = fwd - rev
    first = np.argmax(diff != 0, axis=1)
    use_rev = diff[np.arange(4 * n), first] > 0
    key = np.where(use_rev[:, None], rev, fwd)
    _, cls, size = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    degenerate = np.all(fwd.reshape(4 * n, 4, 3) == fwd.reshape(4 * n, 4, 3)[:, :1], axis=(1, 2))
    return EdgeClasses(cls.reshape(n, 4), use_rev.reshape(n, 4), degenerate.reshape(n, 4),
                       size)


def _match_segments(grid: np.ndarray, ec: EdgeClasses) -> np.ndarray:
    """Raise segment counts so that every shared (non-degenerate) edge has one count on both
    sides: union-find over (patch, direction) nodes, taking the maximum in each component."""
    n = grid.shape[0]
    side_dir = np.array([0, 1, 0, 1])  # sides 0, 2 carry n_u; sides 1, 3 carry n_v
    node = (2 * np.arange(n)[:, None] + side_dir[None, :]).ravel()
    cls = ec.cls.ravel()
    live = ~ec.degenerate.ravel()
    order = np.argsort(cls[live], kind="stable")
    c_sorted = cls[live][order]
    n_sorted = node[live][order]
    same = c_sorted[1:] == c_sorted[:-1]
    labels = connected_components(2 * n, n_sorted[:-1][same], n_sorted[1:][same])
    counts = grid.reshape(-1).astype(np.int64)
    best = np.zeros(2 * n, dtype=np.int64)
    np.maximum.at(best, labels, counts)
    return best[labels].reshape(n, 2).astype(np.int32)


# ----------------------------------------------------------------------------- tessellation

def matched_grid(patches, grid, edges: EdgeClasses | None = None) -> np.ndarray:
    """The (N, 2) grid tessellate uses for `grid`: every shared side raised to the larger segment
    count of its two patches (so tessellate(P, subdivisions=matched_grid(P, g)) is the same mesh).
    `edges`: edge_classes(patches), where the caller keeps it."""
    P = _check_patches(patches)
    return _match_segments(_grid_from_subdivisions(grid, P.shape[0]), edges if edges is not None else edge_classes(P))


def _grid_from_subdivisions(subdivisions, n_patches: int) -> np.ndarray:
    s = np.asarray(subdivisions)
    if s.dtype.kind not in "iu" and not (s.dtype.kind == "f" and np.all(s == np.round(s))):
        raise ValueError(f"subdivisions: must be integers, got {subdivisions!r}")
    s = s.astype(np.int64)
    if s.ndim == 0:
        grid = np.full((n_patches, 2), int(s))
    elif s.shape == (n_patches,):
        grid = np.stack([s, s], axis=1)
    elif s.shape == (n_patches, 2):
        grid = s.copy()
    else:
        raise ValueError(f"subdivisions: must be a scalar, ({n_patches},) or ({n_patches}, 2), "
                         f"got shape {s.shape}")
    if grid.min() < 1:
        raise ValueError(f"subdivisions: must be >= 1, got {subdivisions!r}")
    return grid.astype(np.int32)


def tessellate(patches, subdivisions=None, tolerance=None, max_segments: int = 1024,
               weld_rel: float = WELD_REL, edges: EdgeClasses | None = None) -> BezierMesh:
    """Tessellate patches (N, 4, 4, 3) into one crack-free indexed triangle mesh.

    Give exactly one of subdivisions (segments per patch side: an int, (N,) or (N, 2) as
    (n_u, n_v)) or tolerance (object units, scalar or (N,), e.g. from
    patch_tolerances_from_pixels; each patch gets the smallest grid whose error bound is
    <= its tolerance). Segment counts are then raised so that every shared boundary has the
    same count on both sides; vertices on shared boundaries are welded into one vertex
    (one position, one normal: the normalised mean of the patches' normals there), points
    of collapsed edges into one, and triangles that degenerate are dropped. `edges`:
    edge_classes(patches, weld_rel), where the caller keeps it (it depends on nothing else).
    """
    P = _check_patches(patches)
    n = P.shape[0]
    if n == 0:
        raise ValueError("patches: must contain at least one patch, got 0")
    if (subdivisions is None) == (tolerance is None):
        raise ValueError("tessellate: give exactly one of subdivisions or tolerance, got "
                         f"subdivisions={subdivisions!r}, tolerance={tolerance!r}")
    if subdivisions is not None:
        grid = _grid_from_subdivisions(subdivisions, n)
    else:
        grid = grid_for_tolerance(P, tolerance, max_segments=max_segments)
    ec = edges if edges is not None else edge_classes(P, weld_rel)
    grid = _match_segments(grid, ec)
    nu = grid[:, 0].astype(np.int64)
    nv = grid[:, 1].astype(np.int64)
    points = _grid_points(P, nu, nv)
    labels = _weld_labels(ec, nu, nv, points.grid_offset, len(points.positions))
    uniq, final, positions, normals = _weld(points, labels)
    final = final.astype(np.uint32)               # the mesh's indices (the limits keep them in range)
    tri, tri_g, tri_patch = _grid_triangles(nu, nv, points.grid_offset, final)
    return BezierMesh(
        positions=positions,
        normals=normals,
        indices=tri,
        uv=np.stack([points.u[uniq], points.v[uniq]], axis=1),
        patch=points.patch[uniq].astype(np.int32),
        triangle_patch=tri_patch.astype(np.int32),
        triangle_grid=tri_g,
        grid=grid,
        grid_offset=points.grid_offset,
        grid_vertex=final,
    )


@dataclass(frozen=True, eq=False)   # arrays: compared by identity
class _GridPoints:
    """Every patch's (n_u + 1) x (n_v + 1) grid points before welding, (G,) rows each."""
    positions: np.ndarray    # (G, 3)
    normals: np.ndarray      # (G, 3) unit
    patch: np.ndarray        # (G,) owning patch
    u: np.ndarray            # (G,) parameters
    v: np.ndarray
    grid_offset: np.ndarray  # (N + 1,) int64: first grid id of each patch


def _grid_points(P: np.ndarray, nu: np.ndarray, nv: np.ndarray) -> _GridPoints:
    """Positions and analytic normals at every grid point, in two dense stages."""
    n = P.shape[0]
    # Stage 1, rows: for every patch and grid u, the v-curve sum_i b_i(u) P[i, :].
    rows_per = nu + 1
    row_patch = np.repeat(np.arange(n), rows_per)
    row_start = np.concatenate([[0], np.cumsum(rows_per)])
    row_a = np.arange(row_start[-1]) - row_start[row_patch]
    row_u = row_a / nu[row_patch]
    Pr = P[row_patch]                                            # (R, 4, 4, 3)
    r0 = np.einsum("ri,rijc->rjc", bernstein(row_u), Pr)        # (R, 4, 3)
    r1 = np.einsum("ri,rijc->rjc", bernstein(row_u, 1), Pr)

    # Stage 2, vertices: every row evaluated at its patch's grid v, one dense product per
    # distinct n_v (a handful of values), so nothing is gathered per vertex.
    verts_per_row = (nv + 1)[row_patch]
    vstart = np.concatenate([[0], np.cumsum(verts_per_row)])
    g_total = int(vstart[-1])
    pos = np.empty((g_total, 3))
    pu = np.empty((g_total, 3))
    pv = np.empty((g_total, 3))
    vert_v = np.empty(g_total)
    row_nv = nv[row_patch]
    # sorted(set()) rather than np.unique, whose masked-array check imports numpy.ma (~10 ms cold)
    for m in sorted(set(row_nv.tolist())):
        rows = np.flatnonzero(row_nv == m)
        vs = np.arange(m + 1) / m
        bv0, bv1 = bernstein(vs), bernstein(vs, 1)
        if rows.size == row_nv.size:
            dest = slice(None)
        else:
            dest = (vstart[rows][:, None] + np.arange(m + 1)[None, :]).ravel()
        pos[dest] = np.matmul(bv0, r0[rows]).reshape(-1, 3)
        pu[dest] = np.matmul(bv0, r1[rows]).reshape(-1, 3)
        pv[dest] = np.matmul(bv1, r0[rows]).reshape(-1, 3)
        vert_v[dest] = np.tile(vs, rows.size)
    vert_row = np.repeat(np.arange(row_start[-1]), verts_per_row)
    vert_patch = row_patch[vert_row]
    vert_u = row_u[vert_row]
    normals = scattered_normals(P, vert_patch, vert_u, vert_v, pu, pv)
    grid_offset = np.concatenate([[0], np.cumsum((nu + 1) * (nv + 1))]).astype(np.int64)
    return _GridPoints(pos, normals, vert_patch, vert_u, vert_v, grid_offset)


def _weld(points: _GridPoints, labels: np.ndarray):
    """Merge grid points with one label into one vertex with the normalised mean normal.
    Returns (uniq grid ids of the roots, final vertex of every grid point, positions, normals)."""
    g_total = len(points.positions)
    # Labels are the smallest grid id of each group, so roots are their own label and a
    # vertex's final index is the rank of its root (no sort needed).
    is_root = labels == np.arange(g_total)
    uniq = np.flatnonzero(is_root)
    final = (np.cumsum(is_root) - 1)[labels]
    positions = points.positions[uniq]
    nrm = points.normals
    summed = np.stack([np.bincount(final, weights=nrm[:, k], minlength=uniq.size)
                       for k in range(3)], axis=1)
    length = row_lengths(summed)
    # Opposite normals on one seam (inconsistently oriented data) would cancel: keep one.
    keep_own = np.flatnonzero(length <= 1e-6 * np.bincount(final, minlength=uniq.size))
    normals = summed / np.where(length > 0.0, length, 1.0)[:, None]
    normals[keep_own] = nrm[uniq[keep_own]]
    return uniq, final, positions, normals


def _grid_triangles(nu: np.ndarray, nv: np.ndarray, grid_offset: np.ndarray, final: np.ndarray):
    """Two triangles per grid cell, (00, 10, 11) and (00, 11, 01): counter-clockwise in (u, v).
    Triangles that welding collapsed are dropped. Returns (vertex indices, grid ids, patch)."""
    n = len(nu)
    quads = nu * nv
    q_patch = np.repeat(np.arange(n), quads)
    q_start = np.concatenate([[0], np.cumsum(quads)])
    q_local = np.arange(q_start[-1]) - q_start[q_patch]
    qa = q_local // nv[q_patch]
    qb = q_local % nv[q_patch]
    stride = nv[q_patch] + 1
    g00 = grid_offset[q_patch] + qa * stride + qb
    # Per cell the two corner triples (g00, g10, g11) and (g00, g11, g01), where g10 = g00 +
    # stride, g11 = g10 + 1, g01 = g00 + 1 (stacked by columns: a broadcast over rows of six is slow).
    g10 = g00 + stride
    g11 = g10 + 1
    tri_g = np.stack([g00, g10, g11, g00, g11, g00 + 1], axis=1).reshape(-1, 3)
    tri_patch = np.repeat(q_patch, 2)
    tri = final[tri_g]
    ok = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])
    if not ok.all():
        tri, tri_g, tri_patch = _rows(tri, ok), _rows(tri_g, ok), tri_patch[ok]
    return tri, tri_g, tri_patch


def _rows(array: np.ndarray, chosen: np.ndarray) -> np.ndarray:
    """array[chosen] of a C-contiguous (N, k) array, each row moved as one record of k items
    (NumPy copies the rows of a 2-D array under a mask item by item, several times slower)."""
    record = np.dtype((np.void, array.itemsize * array.shape[1]))
    return array.view(record).reshape(-1)[chosen].view(array.dtype).reshape(-1, array.shape[1])


def _weld_labels(ec: EdgeClasses, nu, nv, grid_offset, g_total: int) -> np.ndarray:
    n = nu.shape[0]
    p = np.repeat(np.arange(n), 4)
    s = np.tile(np.arange(4), n)
    count = np.where(s % 2 == 0, nu[p], nv[p])           # segments along each side
    side_start = np.concatenate([[0], np.cumsum(count + 1)])
    sp = np.repeat(np.arange(4 * n), count + 1)          # side of each side point
    k = np.arange(side_start[-1]) - side_start[sp]
    ps, ss, cs = p[sp], s[sp], count[sp]
    a = np.select([ss == 0, ss == 1, ss == 2], [k, nu[ps], k], 0)
    b = np.select([ss == 0, ss == 1, ss == 2], [0, k, nv[ps]], k)
    gid = grid_offset[ps] + a * (nv[ps] + 1) + b
    cls = ec.cls.ravel()[sp]
    rev = ec.reversed.ravel()[sp]
    deg = ec.degenerate.ravel()[sp]
    canon = np.where(deg, 0, np.where(rev, cs - k, k))
    key = cls * (int(count.max()) + 1) + canon
    order = np.argsort(key, kind="stable")
    ks, gs = key[order], gid[order]
    same = ks[1:] == ks[:-1]
    return connected_components(g_total, gs[:-1][same], gs[1:][same])


# ------------------------------------------------------------------------- measured error

def _interp_grid(mesh: BezierMesh, patch_index, u, v) -> np.ndarray:
    """Mesh point at parameters (u, v) of a patch: the grid triangle containing (u, v),
    interpolated linearly (also inside triangles dropped as degenerate)."""
    g = mesh.grid.astype(np.int64)[patch_index]
    nu, nv = g[:, 0], g[:, 1]
    fu, fv = u * nu, v * nv
    a = np.minimum(np.floor(fu), nu - 1).astype(np.int64)
    b = np.minimum(np.floor(fv), nv - 1).astype(np.int64)
    s, t = fu - a, fv - b
    base = mesh.grid_offset[patch_index] + a * (nv + 1) + b
    gv = mesh.grid_vertex.astype(np.int64)
    x00 = mesh.positions[gv[base]]
    x10 = mesh.positions[gv[base + nv + 1]]
    x11 = mesh.positions[gv[base + nv + 2]]
    x01 = mesh.positions[gv[base + 1]]
    lower = (s >= t)[:, None]
    s, t = s[:, None], t[:, None]
    # Lower triangle (00, 10, 11): x00 + s (x10 - x00) + t (x11 - x10); upper (00, 11, 01).
    return np.where(lower, x00 + s * (x10 - x00) + t * (x11 - x10),
                    x00 + t * (x01 - x00) + s * (x11 - x01))


def measure_error(mesh: BezierMesh, patches, samples: int = 4, chunk: int = 1 << 16) -> np.ndarray:
    """Measured largest distance between the mesh and the surface, per patch, (N,) float64.

    Both ways: every triangle is sampled on a barycentric lattice of `samples` steps per side
    and each mesh point is compared with the surface point at the same interpolated (u, v);
    and every patch is sampled at the centres of a samples x samples sub-grid of each grid
    cell and each surface point is compared with the mesh point at the same (u, v). This
    parametric distance is an upper bound on the Hausdorff distance. Units: object units.
    """
    P = _check_patches(patches)
    if samples < 1:
        raise ValueError(f"samples: must be >= 1, got {samples}")
    n = P.shape[0]
    worst = np.zeros(n)
    # Mesh -> surface.
    i, j = np.meshgrid(np.arange(samples + 1), np.arange(samples + 1), indexing="ij")
    keep = i + j <= samples
    lam = np.stack([i[keep], j[keep], samples - i[keep] - j[keep]], axis=1) / samples
    tri = mesh.indices.astype(np.int64)
    tri_uv = mesh.triangle_uv
    per_chunk = max(1, chunk // lam.shape[0])
    for start in range(0, tri.shape[0], per_chunk):
        t = slice(start, start + per_chunk)
        x = np.einsum("lk,tkc->tlc", lam, mesh.positions[tri[t]]).reshape(-1, 3)
        uv = np.einsum("lk,tkc->tlc", lam, tri_uv[t]).reshape(-1, 2)
        pid = np.repeat(mesh.triangle_patch[t], lam.shape[0])
        (s,) = patch_eval(P, pid, uv[:, 0], uv[:, 1], order=0)
        np.maximum.at(worst, pid, np.linalg.norm(x - s, axis=1))
    # Surface -> mesh, at sub-cell centres (off the lattice used above).
    g = mesh.grid.astype(np.int64)
    cu, cv = g[:, 0] * samples, g[:, 1] * samples
    per = cu * cv
    pid_all = np.repeat(np.arange(n), per)
    start_all = np.concatenate([[0], np.cumsum(per)])
    local = np.arange(start_all[-1]) - start_all[pid_all]
    for start in range(0, local.size, chunk):
        sl = slice(start, start + chunk)
        pid = pid_all[sl]
        u = (local[sl] // cv[pid] + 0.5) / cu[pid]
        v = (local[sl] % cv[pid] + 0.5) / cv[pid]
        (s,) = patch_eval(P, pid, u, v, order=0)
        x = _interp_grid(mesh, pid, u, v)
        np.maximum.at(worst, pid, np.linalg.norm(x - s, axis=1))
    return worst


def max_error(mesh: BezierMesh, patches, samples: int = 4) -> float:
    """The largest measured mesh-to-surface distance over all patches (see measure_error)."""
    return float(measure_error(mesh, patches, samples).max())

"""Bezier patches at the edges: collapsed edges and corners, coincident control points, flat
and strongly curved patches, huge and tiny coordinates. Each must tessellate to finite unit
normals, a crack-free mesh (every edge inside the patch set shared by exactly two triangles)
and a measured error within the requested tolerance, and render equal to the reference."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from renderer import bezier, tessellate


def grid_patch(z) -> np.ndarray:
    """A patch over [0, 1]^2 with control point heights z (4, 4): P[i, j] = (i/3, j/3, z_ij)."""
    i, j = np.meshgrid(np.arange(4) / 3.0, np.arange(4) / 3.0, indexing="ij")
    return np.stack([i, j, np.asarray(z, dtype=np.float64)], axis=-1)


def collapsed_edge() -> np.ndarray:
    """Side u = 0 collapsed to one point (a cone tip, like the teapot lid), curved both ways."""
    P = grid_patch(np.outer([0.0, 0.3, 0.5, 0.6], [1.0, 0.7, 0.8, 1.2]))
    P[0, :] = P[0, 0]
    return P


def ruled_twisted() -> np.ndarray:
    """Linear in v (no p_vv) but twisted (p_uv != 0): a hyperbolic-paraboloid strip."""
    return grid_patch(np.outer([0.0, 0.3, 0.5, 0.6], [-1.0, -1.0 / 3.0, 1.0 / 3.0, 1.0]))


def collapsed_corner() -> np.ndarray:
    """The corner's two neighbours moved onto it: p_u = p_v = 0 there."""
    P = grid_patch(0.2 * np.sin(np.add.outer(np.arange(4), np.arange(4))))
    P[1, 0] = P[0, 0]
    P[0, 1] = P[0, 0]
    return P


def coincident_interior() -> np.ndarray:
    """The four interior control points at one place."""
    P = grid_patch(np.zeros((4, 4)))
    P[1:3, 1:3] = [0.5, 0.5, 0.8]
    return P


def very_flat() -> np.ndarray:
    return grid_patch(1e-9 * np.arange(16.0).reshape(4, 4))


def very_curved() -> np.ndarray:
    return grid_patch(np.array([[0, 1, -1, 0], [1, -1, 1, -1], [-1, 1, -1, 1], [0, -1, 1, 0]], float))


def split_four(P) -> np.ndarray:
    """One patch as its four de Casteljau quarters: a patch set with shared internal seams."""
    return bezier.split_patch(P[None]).reshape(-1, 4, 4, 3)


CASES = {
    "collapsed edge": collapsed_edge,
    "collapsed corner": collapsed_corner,
    "coincident interior control points": coincident_interior,
    "very flat (heights 1e-9)": very_flat,
    "very curved (heights +-1 on a unit square)": very_curved,
    "ruled and twisted (p_vv = 0, p_uv != 0)": ruled_twisted,
}
# The ruled, twisted patch (M_vv = 0, M_uv > 0) once made grid_for_tolerance ask for ~1e5
# segments; it now searches n_u and takes the cancellation-free h_v. No case is a known bug.
KNOWN_BUG: dict = {}


def case_params(names):
    return [pytest.param(name, marks=KNOWN_BUG.get(name, ()), id=name) for name in names]


SCALES = {"unit": (1.0, 0.0), "tiny (1e-6)": (1e-6, 0.0), "huge (1e6)": (1e6, 0.0),
          "unit at offset 1e6": (1.0, 1e6)}


def interior_open_edges(mesh, original) -> int:
    """Edges used by one triangle that do not lie on the boundary of the original (unsplit)
    patch `original` (4, 4, 3): cracks. Judged in parameter space: the quarter
    (a, b) = divmod(patch, 2) of split_four covers u in [a/2, (a+1)/2], v in [b/2, (b+1)/2]
    of the original. A vertex at a collapsed side's point (one point, many parameters)
    counts as on every side."""
    idx = mesh.indices.astype(np.int64)
    corners = np.array([[0, 1], [1, 2], [2, 0]])
    edges = np.sort(idx[:, corners], axis=2).reshape(-1, 2)               # (3T, 2)
    _, inverse, counts = np.unique(edges, axis=0, return_inverse=True, return_counts=True)
    single = np.flatnonzero(counts[inverse.ravel()] == 1)
    tri, which = np.divmod(single, 3)
    uv = mesh.triangle_uv[tri[:, None], corners[which]]                  # (E, 2 ends, 2)
    a, b = np.divmod(mesh.triangle_patch[tri], 2)
    u = (a[:, None] + uv[..., 0]) / 2.0
    v = (b[:, None] + uv[..., 1]) / 2.0
    sides = tessellate.patch_edges(original[None])[0]                     # (4 sides, 4, 3)
    collapsed = [side[0] for side in sides if np.all(side == side[0])]
    ends = mesh.positions[edges[single]]                                   # (E, 2, 3)
    at_tip = np.zeros(ends.shape[:2], dtype=bool)
    for point in collapsed:
        at_tip |= np.all(ends == point, axis=-1)
    on_boundary = np.zeros(len(single), dtype=bool)
    for w in (u, v):
        for side in (0.0, 1.0):
            on_boundary |= np.all(np.isclose(w, side, atol=1e-12) | at_tip, axis=1)
    return int((~on_boundary).sum())


@pytest.mark.parametrize("scale_name", list(SCALES))
@pytest.mark.parametrize("case_name", case_params(CASES))
def test_patch_tessellation(stability_case, case_name, scale_name):
    case = stability_case(f"bezier: {case_name}, {scale_name}, split into 4 patches",
                          "finite unit normals; open edges only on the outer boundary (no cracks); "
                          "measured error <= tolerance")
    s, offset = SCALES[scale_name]
    original = CASES[case_name]() * s + offset
    patches = split_four(original)
    extent = s * 1.0
    tolerance = 1e-3 * extent
    mesh = tessellate.tessellate(patches, tolerance=tolerance)
    assert np.all(np.isfinite(mesh.positions)) and np.all(np.isfinite(mesh.normals))
    assert np.allclose(np.linalg.norm(mesh.normals, axis=1), 1.0, atol=1e-9)
    # Cracks: an edge with one triangle must lie on the boundary of the original patch; the
    # seams between the quarters must be welded (two triangles on every seam edge).
    cracks = interior_open_edges(mesh, original)
    assert cracks == 0, f"{cracks} open edges inside the patch set (cracks)"
    err = tessellate.max_error(mesh, patches)
    assert err <= tolerance * (1.0 + 1e-9) + 1e-12 * abs(offset), (err, tolerance)
    case.observed = (f"{mesh.triangle_count} triangles, 0 open edges inside, "
                     f"error {err / extent:.1e} x extent (tol 1e-3)")


@pytest.mark.parametrize("case_name", case_params(CASES))
def test_patch_renders_like_reference(stress, stability_case, case_name, tmp_path):
    case = stability_case(f"bezier render: {case_name} (tolerance_px 0.5)",
                          "= reference (2/255 off silhouettes); depth finite")
    path = tmp_path / "patch.bpt"
    bezier.write_bpt(path, split_four(CASES[case_name]()) - [0.5, 0.5, 0.0])
    scene = dict(camera=dict(eye=[0.6, -1.4, 2.2], target=[0.0, 0.0, 0.0], up=[0.0, 0.0, 1.0]),
                 lights=[dict(type="point", position=[1.0, -1.0, 3.0])],
                 materials=dict(m=dict(diffuse=[0.7, 0.6, 0.4], specular=[0.4, 0.4, 0.4])),
                 objects=[dict(bezier=str(path), material="m", two_sided=True, tolerance_px=0.5)])
    frame, _, report = stress.against_reference(scene)
    assert report.passed, str(report)
    assert np.any(frame.color[..., :3] != 0)
    case.observed = f"vs reference max {max(report.max_abs_error)}, coverage diffs {report.n_coverage_diff}"


def test_crack_check_finds_an_unwelded_seam(stability_case):
    """The crack check itself: the four quarters tessellated separately and concatenated (no
    weld) leave every seam edge with one triangle, and the check must count them."""
    case = stability_case("bezier crack check: quarters tessellated separately, not welded",
                          "cracks reported on the seams")
    original = collapsed_corner()
    quarters = split_four(original)
    parts = [tessellate.tessellate(q[None], subdivisions=6) for q in quarters]
    offsets = np.cumsum([0] + [len(m.positions) for m in parts[:-1]])
    fields = {f.name: getattr(parts[0], f.name) for f in dataclasses.fields(parts[0])}
    fields.update(positions=np.concatenate([m.positions for m in parts]),
                  indices=np.concatenate([m.indices + o for m, o in zip(parts, offsets)]).astype(np.uint32),
                  triangle_patch=np.concatenate([np.full(m.triangle_count, k, np.int32)
                                                 for k, m in enumerate(parts)]),
                  triangle_grid=np.concatenate([m.triangle_grid for m in parts]))
    joined = tessellate.BezierMesh(**fields)
    # triangle_uv reads the grid of patch 0 for every triangle: the same 6 x 6 grid for all.
    cracks = interior_open_edges(joined, original)
    # Two seams (u = 1/2, v = 1/2), each 2 quarters x 6 segments long, open on both sides.
    assert cracks == 2 * 2 * 6 * 2, cracks
    case.observed = f"{cracks} seam edges reported"

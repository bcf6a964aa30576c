"""Tests of renderer.tessellate: mesh structure, orientation, welded seams, the error bound
(checked against measured errors and dense derivative samples), h^2 convergence, the
pixel-tolerance conversion (checked by projecting)."""

from pyglm import glm
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from renderer.bezier import patch_eval, patch_points, scattered_normals, teapot_patches
from renderer.tessellate import (
    _interp_grid,
    edge_classes,
    error_bound,
    grid_for_tolerance,
    max_error,
    measure_error,
    patch_tolerances_from_pixels,
    second_derivative_bounds,
    tessellate,
)

TEAPOT = teapot_patches()


def boundary_edges(indices):
    tri = indices.astype(np.int64)
    e = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
    edges, counts = np.unique(e, axis=0, return_counts=True)
    return edges[counts == 1], counts


def open_sides(P):
    ec = edge_classes(P)
    return (ec.size[ec.cls] == 1) & ~ec.degenerate


# ------------------------------------------------------------------------ mesh structure

def test_uniform_teapot_counts_and_dtypes():
    n = 8
    m = tessellate(TEAPOT, subdivisions=n)
    assert m.positions.dtype == np.float64 and m.normals.dtype == np.float64
    assert m.indices.dtype == np.uint32 and m.indices.shape[1] == 3
    # 2 n^2 triangles per patch, minus the n that collapse at each of the 8 pole patches.
    assert m.triangle_count == 32 * 2 * n * n - 8 * n
    np.testing.assert_allclose(np.linalg.norm(m.normals, axis=1), 1.0, atol=1e-12)
    assert np.all(np.isfinite(m.normals))
    assert m.indices.max() < m.positions.shape[0]
    # Every vertex is used and lies on the surface at its own (patch, u, v).
    assert np.unique(m.indices).size == m.positions.shape[0]
    (p,) = patch_eval(TEAPOT, m.patch, m.uv[:, 0], m.uv[:, 1], order=0)
    np.testing.assert_allclose(m.positions, p, atol=1e-12)


def test_uniform_grid_is_the_matrix_form_grid():
    n = 6
    m = tessellate(TEAPOT, subdivisions=n)
    s = np.linspace(0, 1, n + 1)
    want = patch_points(TEAPOT, s, s).p.reshape(-1, 3)
    np.testing.assert_allclose(m.positions[m.grid_vertex], want, atol=1e-12)


def test_teapot_faces_outwards_and_winding_agrees_with_normals():
    m = tessellate(TEAPOT, subdivisions=8)
    x = m.positions[m.indices.astype(np.int64)]
    face = np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
    area = np.linalg.norm(face, axis=1)
    face = face / area[:, None]
    vn = m.normals[m.indices.astype(np.int64)].mean(axis=1)
    assert area.min() > 0.0
    assert np.all(np.sum(face * vn, axis=1) > 0.5)
    # Outwards: the body (patches 4-11) faces away from the axis, the lid top faces up
    # (+z) and the base down (-z).
    body = np.isin(m.patch, np.arange(4, 12))
    radial = m.positions[body] * [1, 1, 0]
    assert np.all(np.sum(m.normals[body] * radial, axis=1) > 0)
    top = np.flatnonzero(np.all(np.abs(m.positions - [0, 0, 3.15]) < 1e-12, axis=1))
    bottom = np.flatnonzero(np.all(np.abs(m.positions) < 1e-12, axis=1))
    assert top.size == 1 and bottom.size == 1  # each pole is one welded vertex
    np.testing.assert_allclose(m.normals[top[0]], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(m.normals[bottom[0]], [0, 0, -1], atol=1e-12)


@pytest.mark.parametrize("kw", [{"subdivisions": 7}, {"tolerance": 5e-3}])
def test_teapot_has_only_its_own_boundary_edges(kw):
    m = tessellate(TEAPOT, **kw)
    edges, counts = boundary_edges(m.indices)
    assert counts.max() == 2  # manifold: no edge is used by three triangles
    op = open_sides(TEAPOT)
    assert op.sum() == 16  # rim, lid edge, handle ends, spout ends (see test_bezier)
    # Boundary edges are exactly the segments of the 16 open patch sides.
    nu, nv = m.grid[:, 0], m.grid[:, 1]
    expected = sum(int((nu if s % 2 == 0 else nv)[p]) for p, s in np.argwhere(op))
    assert edges.shape[0] == expected
    # ... and each one lies on an open side of a triangle's patch.
    tri = m.indices.astype(np.int64)
    uv = m.triangle_uv
    side_of = {}
    for t in range(tri.shape[0]):
        for k in range(3):
            a, b = tri[t, k], tri[t, (k + 1) % 3]
            side_of[(min(a, b), max(a, b))] = (t, k)
    for a, b in edges:
        t, k = side_of[(a, b)]
        pu, pv = uv[t, [k, (k + 1) % 3]].T
        p = m.triangle_patch[t]
        sides = [s for s, ok in enumerate([np.all(pv == 0), np.all(pu == 1),
                                           np.all(pv == 1), np.all(pu == 0)]) if ok]
        assert any(op[p, s] for s in sides)


@pytest.mark.parametrize("kw", [{"subdivisions": 5}, {"tolerance": 2e-2}])
def test_welded_seams_share_vertices_and_normals(kw):
    m = tessellate(TEAPOT, **kw)
    # Identical floats: one vertex per point; the only coincident positions left are the
    # handle's lower end touching the body at (-2, 0, 0.9), which is not a shared boundary.
    pos, counts = np.unique(m.positions, axis=0, return_counts=True)
    np.testing.assert_array_equal(pos[counts > 1], [[-2.0, 0.0, 0.9]])
    assert counts.max() == 2
    # Shared sides got the same segment count, and their grid points the same vertex.
    ec = edge_classes(TEAPOT)
    shared = (ec.size[ec.cls] >= 2) & ~ec.degenerate
    nu, nv = m.grid[:, 0].astype(int), m.grid[:, 1].astype(int)

    def side_vertices(p, s):
        k = np.arange((nu if s % 2 == 0 else nv)[p] + 1)
        a, b = [(k, 0 * k), (0 * k + nu[p], k), (k, 0 * k + nv[p]), (0 * k, k)][s]
        v = m.grid_vertex[m.grid_offset[p] + a * (nv[p] + 1) + b]
        return v[::-1] if ec.reversed[p, s] else v

    for c in np.unique(ec.cls[shared]):
        members = np.argwhere((ec.cls == c) & shared)
        first = side_vertices(*members[0])
        for p, s in members[1:]:
            np.testing.assert_array_equal(side_vertices(p, s), first)
    # Gouraud continuity: the one normal at a seam vertex is the surface normal of every
    # patch meeting there (the classic data is tangent-continuous across its seams).
    g = np.arange(m.grid_vertex.size)
    pid = np.searchsorted(m.grid_offset, g, side="right") - 1
    uv = m.grid_uv(g)
    own = scattered_normals(TEAPOT, pid, uv[:, 0], uv[:, 1])
    cos = np.sum(own * m.normals[m.grid_vertex.astype(np.int64)], axis=1)
    assert np.arccos(np.clip(cos, -1, 1)).max() < 1e-6


# ------------------------------------------------------------------------ error bound

def test_second_derivative_bounds_hold_and_are_attained():
    rng = np.random.default_rng(7)
    P = np.concatenate([rng.uniform(-1, 1, (20, 4, 4, 3)), TEAPOT])
    s = np.linspace(0, 1, 41)
    ev = patch_points(P, s, s, second=True)
    got = np.stack([np.linalg.norm(d, axis=-1).reshape(P.shape[0], -1).max(axis=1)
                    for d in (ev.puu, ev.puv, ev.pvv)], axis=1)
    bound = second_derivative_bounds(P)
    assert np.all(got <= bound * (1 + 1e-12))
    # Constants 6 and 9 are tight: P[i, j] = (i^2, j^2, i j) has constant second
    # differences (2, 2, 1), and p_uu = (12, 0, 0), p_vv = (0, 12, 0), p_uv = (0, 0, 9).
    i, j = np.meshgrid(np.arange(4.0), np.arange(4.0), indexing="ij")
    Q = np.stack([i**2, j**2, i * j], axis=-1)[None]
    np.testing.assert_allclose(second_derivative_bounds(Q), [[12.0, 9.0, 12.0]])
    e = patch_points(Q, s, s, second=True)
    np.testing.assert_allclose(e.puu, np.broadcast_to([12, 0, 0], e.puu.shape), atol=1e-12)
    np.testing.assert_allclose(e.puv, np.broadcast_to([0, 0, 9], e.puv.shape), atol=1e-12)


@pytest.mark.parametrize("tol", [5e-2, 1e-2, 2e-3])
def test_teapot_measured_error_below_tolerance(tol):
    m = tessellate(TEAPOT, tolerance=tol)
    err = measure_error(m, TEAPOT, samples=3)
    assert err.max() < tol
    assert np.all(err <= error_bound(TEAPOT, m.grid[:, 0], m.grid[:, 1]))


def test_per_patch_tolerances():
    tol = np.where(np.arange(32) < 16, 1e-2, 4e-2)
    m = tessellate(TEAPOT, tolerance=tol)
    assert np.all(measure_error(m, TEAPOT, samples=3) < tol)
    # The body gets a finer grid than with the loose tolerance everywhere.
    loose = tessellate(TEAPOT, tolerance=4e-2)
    assert m.triangle_count > loose.triangle_count


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(1e-3, 1e-1), st.integers(1, 3))
def test_random_patches_measured_error_below_tolerance(seed, tol, count):
    rng = np.random.default_rng(seed)
    P = rng.uniform(-1, 1, (count, 4, 4, 3))
    m = tessellate(P, tolerance=tol)
    err = measure_error(m, P, samples=4)
    assert err.max() < tol
    # The grid is the smallest the bound allows in the balanced direction: one fewer
    # segment in both directions would break the bound.
    g = grid_for_tolerance(P, tol)
    smaller = np.maximum(g - 1, 1)
    worse = error_bound(P, smaller[:, 0], smaller[:, 1]) > tol
    assert np.all(worse | (g.max(axis=1) == 1))


def test_uniform_error_falls_as_h_squared():
    errs = [max_error(tessellate(TEAPOT, subdivisions=n), TEAPOT, samples=3)
            for n in (8, 16, 32)]
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all((ratios > 3.5) & (ratios < 4.3)), (errs, ratios)


def test_measure_error_detects_a_displaced_vertex():
    m = tessellate(TEAPOT, subdivisions=16)
    base = max_error(m, TEAPOT)
    assert base < 0.01
    moved = m.positions.copy()
    moved[100] += [0.0, 0.0, 0.05]
    bad = type(m)(**{**m.__dict__, "positions": moved})
    assert max_error(bad, TEAPOT) > 0.049


# ------------------------------------------------------------------------ pixel tolerances

def _project(points, mvp, width, height):
    h = np.c_[points, np.ones(len(points))] @ mvp.T
    ndc = h[:, :3] / h[:, 3:]
    return np.c_[(ndc[:, 0] + 1) * width / 2, (ndc[:, 1] + 1) * height / 2], h[:, 3]


@pytest.mark.parametrize("ortho", [False, True])
def test_pixel_tolerance_holds_on_screen(ortho):
    width, height, tol_px = 320, 240, 0.5
    view = np.array(glm.lookAt(glm.vec3(6, -7, 4), glm.vec3(0, 0, 1.5), glm.vec3(0, 0, 1)))
    model = np.diag([1.5, 1.5, 1.5, 1.0])
    mv = view @ model
    if ortho:
        proj = np.array(glm.ortho(-5, 5, -3.75, 3.75, 0.1, 50))
    else:
        proj = np.array(glm.perspective(np.radians(40), width / height, 0.5, 50))
        assert proj[3, 2] == -1.0  # mathematical order (column vectors), as the project uses
    tol = patch_tolerances_from_pixels(TEAPOT, mv, proj, width, height, tol_px)
    assert tol.shape == (32,) and np.all(tol > 0)
    if ortho:
        np.testing.assert_allclose(tol, tol[0])
        # One pixel is 10 / 320 eye units; the model scales by 1.5.
        # PyGLM builds float32 matrices.
        np.testing.assert_allclose(tol[0], tol_px * (10 / 320) / 1.5, rtol=1e-6)
    m = tessellate(TEAPOT, tolerance=tol)
    rng = np.random.default_rng(3)
    pid = rng.integers(0, 32, 20000)
    u, v = rng.uniform(0, 1, (2, pid.size))
    (surface,) = patch_eval(TEAPOT, pid, u, v, order=0)
    mesh = _interp_grid(m, pid, u, v)
    mvp = proj @ mv
    a, w = _project(surface, mvp, width, height)
    b, _ = _project(mesh, mvp, width, height)
    assert np.all(w > 0)
    assert np.linalg.norm(a - b, axis=1).max() < tol_px


def test_pixel_tolerance_grows_with_distance():
    proj = np.array(glm.perspective(np.radians(45), 1.0, 0.1, 100))
    near = np.array(glm.lookAt(glm.vec3(0, -8, 2), glm.vec3(0, 0, 1.5), glm.vec3(0, 0, 1)))
    far = np.array(glm.lookAt(glm.vec3(0, -40, 2), glm.vec3(0, 0, 1.5), glm.vec3(0, 0, 1)))
    t_near = patch_tolerances_from_pixels(TEAPOT, near, proj, 256, 256, 1.0)
    t_far = patch_tolerances_from_pixels(TEAPOT, far, proj, 256, 256, 1.0)
    assert np.all(t_far > 3 * t_near)


def test_pixel_tolerance_input_errors():
    eye = np.eye(4)
    with pytest.raises(ValueError, match="tolerance_px"):
        patch_tolerances_from_pixels(TEAPOT, eye, eye, 10, 10, 0.0)
    with pytest.raises(ValueError, match="width"):
        patch_tolerances_from_pixels(TEAPOT, eye, eye, 0, 10, 1.0)
    with pytest.raises(ValueError, match="projection"):
        patch_tolerances_from_pixels(TEAPOT, eye, np.eye(3), 10, 10, 1.0)


# ------------------------------------------------------------------------ input errors

def test_tessellate_input_errors():
    with pytest.raises(ValueError, match="exactly one"):
        tessellate(TEAPOT)
    with pytest.raises(ValueError, match="exactly one"):
        tessellate(TEAPOT, subdivisions=4, tolerance=0.1)
    with pytest.raises(ValueError, match="subdivisions"):
        tessellate(TEAPOT, subdivisions=0)
    with pytest.raises(ValueError, match="subdivisions"):
        tessellate(TEAPOT, subdivisions=2.5)
    with pytest.raises(ValueError, match="tolerance"):
        tessellate(TEAPOT, tolerance=-1.0)
    with pytest.raises(ValueError, match="needs more than 64 segments per side"):
        tessellate(TEAPOT, tolerance=1e-9, max_segments=64)
    with pytest.raises(ValueError, match="P: patches"):
        tessellate(np.zeros((4, 4, 3)), subdivisions=2)


def test_row_cross_and_lengths_are_numpy_bits():
    """bezier.row_cross and row_lengths (written out for speed) give np.cross's and
    np.linalg.norm(axis=-1)'s bits, over magnitudes from 1e-150 to 1e150."""
    from renderer.bezier import row_cross, row_lengths

    rng = np.random.default_rng(3)
    a = rng.standard_normal((20000, 3)) * np.exp(rng.uniform(-345, 345, (20000, 1)))
    b = rng.standard_normal((20000, 3)) * np.exp(rng.uniform(-345, 345, (20000, 1)))
    assert row_cross(a, b).tobytes() == np.cross(a, b).tobytes()
    assert row_lengths(a).tobytes() == np.linalg.norm(a, axis=-1).tobytes()

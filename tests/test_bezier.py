"""Tests of renderer.bezier: basis, evaluation, derivatives, normals, subdivision, .bpt files
and the teapot data, each against an independent source (closed forms, de Casteljau,
Bernstein sums with binomials, finite differences, the classic data's own counts)."""

from math import comb

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from renderer.bezier import (
    M_B,
    bernstein,
    curve_points,
    load_bpt,
    patch_eval,
    patch_normals,
    patch_points,
    scattered_normals,
    split_curve,
    split_patch,
    teapot_patches,
    write_bpt,
)
from renderer.errors import SceneError
from renderer.tessellate import edge_classes, patch_edges

EXACT = 1e-12          # float64 evaluations of the same polynomial by different orders
FD_STEP = 1e-5         # central differences: truncation ~h^2, rounding ~1e-16 / h
FD_TOL = 1e-7

rng = np.random.default_rng(1234)


def random_patches(n, rng=rng):
    return rng.uniform(-1.0, 1.0, size=(n, 4, 4, 3))


def de_casteljau(points, t):
    """Point of a Bezier curve by repeated linear interpolation (pure Python loop)."""
    pts = [np.asarray(p, dtype=float) for p in points]
    while len(pts) > 1:
        pts = [(1 - t) * a + t * b for a, b in zip(pts[:-1], pts[1:])]
    return pts[0]


def bernstein_sum(P, u, v):
    return sum(comb(3, i) * u**i * (1 - u) ** (3 - i) * comb(3, j) * v**j * (1 - v) ** (3 - j)
               * P[i, j] for i in range(4) for j in range(4))


# ---------------------------------------------------------------------------------- basis

def test_basis_partition_of_unity_and_endpoints():
    u = np.linspace(0.0, 1.0, 101)
    b = bernstein(u)
    np.testing.assert_allclose(b.sum(axis=-1), 1.0, atol=1e-15)
    assert np.all(b >= -1e-16)
    np.testing.assert_array_equal(bernstein(0.0), [1, 0, 0, 0])
    np.testing.assert_array_equal(bernstein(1.0), [0, 0, 0, 1])
    # Derivatives of a partition of unity sum to zero.
    np.testing.assert_allclose(bernstein(u, 1).sum(axis=-1), 0.0, atol=1e-13)
    np.testing.assert_allclose(bernstein(u, 2).sum(axis=-1), 0.0, atol=1e-13)


def test_basis_equals_closed_form_and_matrix():
    u = rng.uniform(0, 1, 50)
    closed = np.stack([(1 - u) ** 3, 3 * u * (1 - u) ** 2, 3 * u**2 * (1 - u), u**3], axis=1)
    np.testing.assert_allclose(bernstein(u), closed, atol=EXACT)
    # b(u) = M_B^T [1, u, u^2, u^3]
    np.testing.assert_allclose(bernstein(u), (M_B.T @ np.stack([u**0, u, u**2, u**3])).T,
                               atol=EXACT)
    d1 = np.stack([-3 * (1 - u) ** 2, 3 * (1 - u) ** 2 - 6 * u * (1 - u),
                   6 * u * (1 - u) - 3 * u**2, 3 * u**2], axis=1)
    np.testing.assert_allclose(bernstein(u, 1), d1, atol=EXACT)
    d2 = np.stack([6 * (1 - u), -12 + 18 * u, 6 - 18 * u, 6 * u], axis=1)
    np.testing.assert_allclose(bernstein(u, 2), d2, atol=EXACT)


def test_curve_endpoints_and_end_tangents():
    C = rng.uniform(-1, 1, (7, 4, 3))
    ends = curve_points(C, [0.0, 1.0])
    np.testing.assert_array_equal(ends[:, 0], C[:, 0])
    np.testing.assert_array_equal(ends[:, 1], C[:, 3])
    tan = curve_points(C, [0.0, 1.0], derivative=1)
    np.testing.assert_allclose(tan[:, 0], 3 * (C[:, 1] - C[:, 0]), atol=EXACT)
    np.testing.assert_allclose(tan[:, 1], 3 * (C[:, 3] - C[:, 2]), atol=EXACT)


def test_patch_corners_interpolate():
    P = random_patches(5)
    p = patch_points(P, [0.0, 1.0], [0.0, 1.0]).p
    for a, i in ((0, 0), (1, 3)):
        for b, j in ((0, 0), (1, 3)):
            np.testing.assert_array_equal(p[:, a, b], P[:, i, j])


def test_curve_matches_de_casteljau():
    C = rng.uniform(-1, 1, (3, 4, 3))
    u = rng.uniform(0, 1, 20)
    got = curve_points(C, u)
    for c in range(3):
        for m, t in enumerate(u):
            np.testing.assert_allclose(got[c, m], de_casteljau(C[c], t), atol=EXACT)


def test_matrix_form_equals_de_casteljau_equals_bernstein_sums():
    P = random_patches(4)
    u = rng.uniform(0, 1, 6)
    v = rng.uniform(0, 1, 5)
    grid = patch_points(P, u, v).p
    # The literal matrix form u^T M_B P M_B^T v, one coordinate at a time.
    U = np.stack([u**0, u, u**2, u**3], axis=1)
    V = np.stack([v**0, v, v**2, v**3], axis=1)
    for n in range(P.shape[0]):
        for c in range(3):
            np.testing.assert_allclose(grid[n, :, :, c], U @ M_B @ P[n, :, :, c] @ M_B.T @ V.T,
                                       atol=EXACT)
        for a, uu in enumerate(u):
            for b, vv in enumerate(v):
                # de Casteljau in u on each column j, then in v.
                cols = [de_casteljau(P[n, :, j], uu) for j in range(4)]
                np.testing.assert_allclose(grid[n, a, b], de_casteljau(cols, vv), atol=EXACT)
                np.testing.assert_allclose(grid[n, a, b], bernstein_sum(P[n], uu, vv), atol=EXACT)


def test_patch_eval_matches_grid():
    P = random_patches(3)
    u = np.linspace(0, 1, 4)
    v = np.linspace(0, 1, 3)
    ev = patch_points(P, u, v, second=True)
    idx = np.repeat(np.arange(3), 12)
    uu = np.tile(np.repeat(u, 3), 3)
    vv = np.tile(v, 12)
    got = patch_eval(P, idx, uu, vv, order=2)
    for g, ref in zip(got, (ev.p, ev.pu, ev.pv, ev.puu, ev.puv, ev.pvv)):
        np.testing.assert_allclose(g, ref.reshape(-1, 3), atol=EXACT)


def test_derivatives_match_finite_differences():
    P = random_patches(3)
    u = np.array([0.1, 0.37, 0.8])
    v = np.array([0.05, 0.5, 0.93])
    h = FD_STEP
    ev = patch_points(P, u, v, second=True)

    def p(du, dv):
        return patch_points(P, u + du, v + dv).p

    pu = (p(h, 0) - p(-h, 0)) / (2 * h)
    pv = (p(0, h) - p(0, -h)) / (2 * h)
    puu = (p(h, 0) - 2 * p(0, 0) + p(-h, 0)) / h**2
    pvv = (p(0, h) - 2 * p(0, 0) + p(0, -h)) / h**2
    puv = (p(h, h) - p(h, -h) - p(-h, h) + p(-h, -h)) / (4 * h * h)
    np.testing.assert_allclose(ev.pu, pu, atol=FD_TOL)
    np.testing.assert_allclose(ev.pv, pv, atol=FD_TOL)
    # Second differences divide rounding by h^2: ~1e-16 / 1e-10 = 1e-6.
    np.testing.assert_allclose(ev.puu, puu, atol=1e-4)
    np.testing.assert_allclose(ev.pvv, pvv, atol=1e-4)
    np.testing.assert_allclose(ev.puv, puv, atol=1e-4)
    C = P[:, 0]
    cu = (curve_points(C, u + h) - curve_points(C, u - h)) / (2 * h)
    np.testing.assert_allclose(curve_points(C, u, derivative=1), cu, atol=FD_TOL)


# ------------------------------------------------------------------------------ normals

def _angle(a, b):
    return np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0))


def test_normals_are_unit_cross_products():
    P = random_patches(4)
    u = np.linspace(0.1, 0.9, 5)
    ev = patch_points(P, u, u, derivatives=True)
    n = np.cross(ev.pu, ev.pv)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    np.testing.assert_allclose(patch_normals(P, u, u), n, atol=1e-12)


def test_teapot_pole_normals_are_limits_from_inside():
    P = teapot_patches()
    ec = edge_classes(P)
    poles = np.argwhere(ec.degenerate)
    # Lid top (patches 20-23) and bottom centre (28-31), each collapsed along side v = 0.
    assert sorted(poles[:, 0].tolist()) == [20, 21, 22, 23, 28, 29, 30, 31]
    assert set(poles[:, 1].tolist()) == {0}
    t = np.linspace(0.0, 1.0, 17)
    for p, _side in poles:
        idx = np.full(t.size, p)
        on = scattered_normals(P, idx, t, np.zeros_like(t))
        assert np.all(np.isfinite(on))
        np.testing.assert_allclose(np.linalg.norm(on, axis=1), 1.0, atol=1e-12)
        inside = scattered_normals(P, idx, t + 1e-7 * (0.5 - t), np.full_like(t, 1e-7))
        assert _angle(on, inside).max() < 1e-4
        expected = (0, 0, 1) if p < 28 else (0, 0, -1)  # the lid's top faces up, the base down
        assert _angle(on, np.array(expected, dtype=float)).max() < 1e-4


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 3))
def test_collapsed_edge_normals_on_random_patches(seed, side):
    r = np.random.default_rng(seed)
    P = random_patches(1, r)
    point = r.uniform(-1, 1, 3)
    edge = [(slice(None), 0), (3, slice(None)), (slice(None), 3), (0, slice(None))][side]
    P[0][edge] = point
    t = np.linspace(0.0, 1.0, 9)
    uv = [(t, 0 * t), (1 + 0 * t, t), (t, 1 + 0 * t), (0 * t, t)][side]
    u, v = uv
    idx = np.zeros(t.size, dtype=int)
    on = scattered_normals(P, idx, u, v)
    assert np.all(np.isfinite(on))
    np.testing.assert_allclose(np.linalg.norm(on, axis=1), 1.0, atol=1e-12)
    eps = 1e-7
    inside = scattered_normals(P, idx, u + eps * (0.5 - u), v + eps * (0.5 - v))
    # Where the limit is itself tiny relative to the patch (a random patch may fold) the
    # direction is ill-conditioned; the rule is tested where the inside normal is stable.
    farther = scattered_normals(P, idx, u + 2 * eps * (0.5 - u), v + 2 * eps * (0.5 - v))
    stable = _angle(inside, farther) < 1e-6
    assert _angle(on, inside)[stable].max(initial=0.0) < 1e-4


def test_normals_never_nan_on_fully_degenerate_patch():
    P = np.zeros((1, 4, 4, 3))
    n = patch_normals(P, [0, 0.5, 1], [0, 0.5, 1])
    assert np.all(np.isfinite(n))
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0)


# -------------------------------------------------------------------------- subdivision

@settings(max_examples=50, deadline=None)
@given(st.floats(0.01, 0.99))
def test_split_curve_reparametrizes(t):
    C = rng.uniform(-1, 1, (5, 4, 3))
    left, right = split_curve(C, t)
    s = np.linspace(0, 1, 11)
    np.testing.assert_allclose(curve_points(left, s), curve_points(C, t * s), atol=EXACT)
    np.testing.assert_allclose(curve_points(right, s), curve_points(C, t + (1 - t) * s),
                               atol=EXACT)


def test_split_curve_matches_midpoint_form():
    c = rng.uniform(-1, 1, (4, 3))
    # divide_curve's midpoint form, with the middle point (c1 + c2) / 2. The seed's listing
    # takes (l1 + r2) / 2 there, which does not reproduce the curve (see docs/bezier.md).
    l1 = (c[1] + c[0]) / 2
    r2 = (c[2] + c[3]) / 2
    m = (c[1] + c[2]) / 2
    l2 = (m + l1) / 2
    r1 = (m + r2) / 2
    mid = (l2 + r1) / 2
    left, right = split_curve(c)
    np.testing.assert_allclose(left, [c[0], l1, l2, mid], atol=1e-15)
    np.testing.assert_allclose(right, [mid, r1, r2, c[3]], atol=1e-15)


def test_split_patch_sub_patches_equal_parent():
    P = np.concatenate([random_patches(3), teapot_patches()[[0, 20, 28]]])
    sub = split_patch(P)
    assert sub.shape == (6, 2, 2, 4, 4, 3)
    s = np.linspace(0, 1, 7)
    for a in (0, 1):
        for b in (0, 1):
            got = patch_points(sub[:, a, b], s, s).p
            want = patch_points(P, (a + s) / 2, (b + s) / 2).p
            np.testing.assert_allclose(got, want, atol=EXACT)


# ---------------------------------------------------------------------------- .bpt files

def test_bpt_round_trip_is_exact(tmp_path):
    P = random_patches(3) * 1e3
    path = tmp_path / "r.bpt"
    write_bpt(path, P)
    back = load_bpt(path)
    assert back.dtype == np.float64 and back.shape == (3, 4, 4, 3)
    np.testing.assert_array_equal(back, P)


def test_bpt_point_order_u_fastest(tmp_path):
    path = tmp_path / "o.bpt"
    pts = "\n".join(f"{k} {10 + k * k} {20 + k}" for k in range(16))   # not on one line: a patch with area
    path.write_text(f"1\n3 3\n{pts}\n")
    P = load_bpt(path)
    for k in range(16):
        np.testing.assert_array_equal(P[0, k % 4, k // 4], [k, 10 + k * k, 20 + k])


POINT = "0 0 0\n"
MALFORMED = [
    ("", None, "empty"),
    ("two\n", 1, "integer"),
    ("0\n", 1, ">= 1"),
    ("1 2\n", 1, "one patch count"),
    ("1\n3 3\n" + POINT * 15, 17, "declares 1"),
    ("1\n3 3\n" + POINT * 16 + "3 3\n", 19, "unexpected data"),
    ("1\n2 2\n" + POINT * 16, 2, "'3 3'"),
    ("1\n3 3\n" + POINT * 4 + "0 1\n" + POINT * 11, 7, "3 numbers"),
    ("1\n3 3\n" + POINT * 9 + "0 abc 1\n" + POINT * 6, 12, "non-numeric"),
    ("1\n3 3\n" + POINT * 2 + "0 nan 1\n" + POINT * 13, 5, "non-finite"),
]


@pytest.mark.parametrize("text,line,words", MALFORMED)
def test_bpt_malformed_files_name_file_and_line(tmp_path, text, line, words):
    path = tmp_path / "bad.bpt"
    path.write_text(text)
    with pytest.raises(SceneError) as info:
        load_bpt(path)
    msg = str(info.value)
    assert str(path) in msg and words in msg
    if line is not None:
        assert f"{path}:{line}:" in msg


def test_bpt_missing_file_is_scene_error(tmp_path):
    with pytest.raises(SceneError, match="nope.bpt: file not found"):
        load_bpt(tmp_path / "nope.bpt")


def test_bad_shapes_are_value_errors():
    with pytest.raises(ValueError, match="P: patches"):
        patch_points(np.zeros((4, 4, 3)), [0.5], [0.5])
    with pytest.raises(ValueError, match="P: curves"):
        curve_points(np.zeros((3, 3)), 0.5)
    with pytest.raises(ValueError, match="t: must be in"):
        split_curve(np.zeros((4, 3)), 1.0)
    with pytest.raises(ValueError, match="derivative"):
        bernstein(0.5, 3)


# ----------------------------------------------------------------------- the teapot data

def test_teapot_counts_and_bounding_box():
    P = teapot_patches()
    assert P.shape == (32, 4, 4, 3) and P.dtype == np.float64
    # The classic indexed data has 306 points; the patches use 302 of them (the four
    # +-0.002 points beside the lid's pole are unused), of which 290 are distinct.
    assert np.unique(P.reshape(-1, 3), axis=0).shape[0] == 290
    flat = P.reshape(-1, 3)
    np.testing.assert_array_equal(flat.min(axis=0), [-3.0, -2.0, 0.0])
    np.testing.assert_array_equal(flat.max(axis=0), [3.525, 2.0, 3.15])
    s = np.linspace(0, 1, 65)
    surf = patch_points(P, s, s).p.reshape(-1, 3)
    lo, hi = surf.min(axis=0), surf.max(axis=0)
    # z up: bottom centre at z = 0, lid top at z = 3.15 (both are patch corners).
    np.testing.assert_allclose([lo[2], hi[2]], [0.0, 3.15], atol=1e-12)
    np.testing.assert_allclose([lo[1], hi[1]], [-2.0, 2.0], atol=1e-12)
    # Spout towards +x (patches 16-19), handle towards -x (12-15).
    assert surf[:, 0].argmax() // (65 * 65) in range(16, 20)
    assert surf[:, 0].argmin() // (65 * 65) in range(12, 16)
    # The handle's outermost point is a patch corner, (-3, 0, 1.8); the spout's is inside
    # the edge u = 1 of patch 18 (3.43408 from 2049 samples), short of its hull's 3.525.
    assert lo[0] == -3.0
    np.testing.assert_allclose(hi[0], 3.43408, atol=1e-3)


def _boundary_samples(P, m=9):
    """Points along every patch side, (N * 4, m, 3), in increasing parameter."""
    return curve_points(patch_edges(P).reshape(-1, 4, 3), np.linspace(0, 1, m))


def test_teapot_shared_boundaries_coincide():
    P = teapot_patches()
    b = _boundary_samples(P)
    # Geometric matching, independent of the control points: the distance between every
    # pair of sides sampled along the curve (either direction).
    fwd = np.linalg.norm(b[:, None] - b[None, :], axis=-1).max(axis=-1)
    rev = np.linalg.norm(b[:, None] - b[None, ::-1][:, :, ::-1], axis=-1).max(axis=-1)
    d = np.minimum(fwd, rev)
    np.fill_diagonal(d, np.inf)
    collapsed = np.ptp(b, axis=1).max(axis=1) < 1e-12
    nearest = d.min(axis=1)
    shared = nearest < 1e-9
    # Every side is either shared within 1e-9, collapsed to a pole, or clearly open.
    assert np.all(shared | collapsed | (nearest > 1e-2))
    open_sides = sorted(divmod(int(k), 4) for k in np.flatnonzero(~shared & ~collapsed))
    assert open_sides == [(0, 0), (1, 0), (2, 0), (3, 0),          # rim, inner edge r = 1.4
                          (12, 0), (13, 0), (14, 2), (15, 2),      # handle, both ends
                          (16, 0), (17, 0), (18, 2), (19, 2),      # spout, base and tip
                          (24, 2), (25, 2), (26, 2), (27, 2)]      # lid, outer edge r = 1.3
    # The control-point classes found by the tessellator agree with this geometry.
    ec = edge_classes(P)
    cls_shared = (ec.size[ec.cls] >= 2) & ~ec.degenerate
    np.testing.assert_array_equal(cls_shared.ravel(), shared & ~collapsed)
    # Along each shared class, the curves coincide everywhere (C0 across the boundary).
    dense = _boundary_samples(P, 101)
    for c in np.unique(ec.cls[cls_shared]):
        members = np.argwhere((ec.cls == c) & cls_shared)
        curves = [dense[4 * p + s][::-1] if ec.reversed[p, s] else dense[4 * p + s]
                  for p, s in members]
        for other in curves[1:]:
            assert np.abs(other - curves[0]).max() < 1e-9


def test_teapot_loaded_from_scenes_dir():
    from renderer.resources import scenes_dir
    assert (scenes_dir() / "teapot.bpt").is_file()
    np.testing.assert_array_equal(teapot_patches(), load_bpt(scenes_dir() / "teapot.bpt"))

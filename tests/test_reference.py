"""The NumPy reference renderer against closed forms: fill rule, shared edges, near-plane
clipping, perspective-correct interpolation, depth order and the depth formats (D24 rounding,
float32 for reverse-Z), culling and winding, the flat provoking vertex and 8-bit alpha
blending. No GPU is involved here."""
from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from helpers import (F32, J, REVERSE_Z_PAIRS, d24_pair_expectation, depth_pairs_frame, frame, item,
                     light_towards_viewer, material, pair_winners, perspective_setup, quarter_d24,
                     quarter_depth)
import renderer
from renderer import reference

DEPTH = ("color", "depth")   # the outputs of a frame with depth

S = reference.SUBPIXEL


# --- hand-made frames -----------------------------------------------------------------------------
def covered(f, background=(0, 0, 0, 255)) -> np.ndarray:
    """(H, W) bool in GL row order (row 0 = bottom), so tests can speak GL window coordinates."""
    return (f.color != np.array(background, np.uint8)).any(axis=-1)[::-1]


def gl_rows(image: np.ndarray) -> np.ndarray:
    return image[::-1]


def unorm8(x) -> np.ndarray:
    """A UNORM8 store as llvmpipe does it: float32 product with 255, rounded half to even."""
    scaled = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0).astype(np.float32) * np.float32(255.0)
    return np.rint(scaled).astype(int)


def rasterize_window(tris, width, height):
    """Rasterize (N, 3, 2) GL window-space triangles (any winding) with the reference's rules."""
    fixed = reference.snap(np.asarray(tris, dtype=np.float64))
    X, Y = fixed[..., 0].copy(), fixed[..., 1].copy()
    area = (X[:, 1] - X[:, 0]) * (Y[:, 2] - Y[:, 0]) - (X[:, 2] - X[:, 0]) * (Y[:, 1] - Y[:, 0])
    cw = area < 0
    X[cw, 1], X[cw, 2] = X[cw, 2].copy(), X[cw, 1].copy()
    Y[cw, 1], Y[cw, 2] = Y[cw, 2].copy(), Y[cw, 1].copy()
    keep = area != 0
    tri, x, y = reference.rasterize(X[keep], Y[keep], width, height)
    counts = np.zeros((height, width), dtype=int)
    np.add.at(counts, (y, x), 1)
    return counts


# --- fill rule ------------------------------------------------------------------------------------
def test_small_triangle_covers_the_listed_pixels():
    # Legs along the axes, hypotenuse x + y = 4: no pixel centre lies on an edge.
    counts = rasterize_window([[(0, 0), (4, 0), (0, 4)]], 5, 5)
    assert sorted(map(tuple, np.argwhere(counts.T))) == [(0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (2, 0)]
    # Shifted by half a pixel every edge runs through centres: the left (x = 0.5) and the
    # bottom (y = 0.5, interior above) edges are in, the hypotenuse (a right edge) is out.
    counts = rasterize_window([[(0.5, 0.5), (4.5, 0.5), (0.5, 4.5)]], 6, 6)
    expected = [(i, j) for i in range(6) for j in range(6) if i + j <= 3]
    assert sorted(map(tuple, np.argwhere(counts.T))) == expected
    # Flipped upside down: the horizontal edge y = 4.5 has the interior below it (out), the
    # diagonal from (0.5, 0.5) to (4.5, 4.5) is a right edge (out), x = 0.5 a left edge (in).
    counts = rasterize_window([[(0.5, 4.5), (4.5, 4.5), (0.5, 0.5)]], 6, 6)
    expected = [(i, j) for i in range(6) for j in range(6) if i < j <= 3]
    assert sorted(map(tuple, np.argwhere(counts.T))) == expected


@pytest.mark.parametrize("x0, y0, x1, y1", [(2.5, 1.5, 7.5, 5.5), (2.0, 1.0, 7.0, 5.0),
                                            (1.25, 0.75, 6.5, 9.5), (3.5 + 1 / S, 2.5 - 1 / S, 9.5, 4.5)])
@pytest.mark.parametrize("diagonal", [0, 1])
def test_rectangle_is_half_open(x0, y0, x1, y1, diagonal):
    """Two triangles of an axis-aligned rectangle cover exactly x0 <= x < x1, y0 <= y < y1 of the
    pixel centres (GL window): left and bottom edges in, right and top edges out, each pixel once."""
    corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    tris = [[corners[0], corners[1], corners[2]], [corners[0], corners[2], corners[3]]] if diagonal == 0 else \
        [[corners[0], corners[1], corners[3]], [corners[1], corners[2], corners[3]]]
    counts = rasterize_window(tris, 12, 11)
    cx = np.arange(12) + 0.5
    cy = np.arange(11) + 0.5
    expected = ((cx[None, :] >= x0) & (cx[None, :] < x1)) & ((cy[:, None] >= y0) & (cy[:, None] < y1))
    np.testing.assert_array_equal(counts, expected.astype(int))


@pytest.mark.parametrize("seed", range(6))
def test_triangulated_square_draws_each_pixel_exactly_once(seed):
    """A jittered grid (vertices on the 1/256 sub-pixel grid, many on pixel centres) split into
    triangles with random diagonals: additive counting finds no gap and no double coverage."""
    rng = np.random.default_rng(seed)
    n = 7
    g = np.linspace(2.5, 26.5, n)
    gx, gy = np.meshgrid(g, g, indexing="xy")
    # Up to 0.75 px on a 4 px grid: every quad stays convex, so either diagonal tiles it.
    jitter = rng.integers(-3 * S // 4, 3 * S // 4 + 1, size=(n, n, 2)) / S * (rng.random((n, n, 1)) < 0.7)
    jitter[0, :, 1] = jitter[-1, :, 1] = 0.0          # keep the outer boundary straight
    jitter[:, 0, 0] = jitter[:, -1, 0] = 0.0
    jitter = np.round(jitter * 2) / 2 if seed % 2 else jitter   # odd seeds: edges through centres
    p = np.stack([gx, gy], axis=-1) + jitter
    tris = []
    for j in range(n - 1):
        for i in range(n - 1):
            a, b, c, d = p[j, i], p[j, i + 1], p[j + 1, i + 1], p[j + 1, i]
            if rng.random() < 0.5:
                tris += [[a, b, c], [a, c, d]]
            else:
                tris += [[a, b, d], [b, c, d]]
    counts = rasterize_window(np.array(tris), 30, 30)
    centres = np.arange(30) + 0.5
    inside = (centres >= 2.5) & (centres < 26.5)
    np.testing.assert_array_equal(counts, (inside[:, None] & inside[None, :]).astype(int))


def test_fan_around_a_pixel_centre_covers_it_once():
    centre = np.array([8.5, 8.5])
    angles = np.linspace(0.0, 2.0 * np.pi, 13)[:-1]
    rim = np.round((centre + 6.0 * np.stack([np.cos(angles), np.sin(angles)], 1)) * 2) / 2
    tris = [[centre, rim[k], rim[(k + 1) % 12]] for k in range(12)]
    counts = rasterize_window(np.array(tris), 17, 17)
    assert counts.max() == 1
    assert counts[8, 8] == 1


def _exact_inside(tri, px, py) -> bool:
    """The fill rule in exact rational arithmetic on the snapped vertices (GL window, y up)."""
    v = [(Fraction(int(round((x - 0.5) * S)), S) + Fraction(1, 2),
          Fraction(int(round((y - 0.5) * S)), S) + Fraction(1, 2)) for x, y in tri]
    area = (v[1][0] - v[0][0]) * (v[2][1] - v[0][1]) - (v[2][0] - v[0][0]) * (v[1][1] - v[0][1])
    if area == 0:
        return False
    if area < 0:
        v = [v[0], v[2], v[1]]
    p = (Fraction(px) + Fraction(1, 2), Fraction(py) + Fraction(1, 2))
    for k in range(3):
        a, b = v[k], v[(k + 1) % 3]
        e = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
        left = b[1] < a[1]
        top_in_image = b[1] == a[1] and b[0] > a[0]         # horizontal, interior above in GL
        if e < 0 or (e == 0 and not (left or top_in_image)):
            return False
    return True


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 10 * 4), min_size=6, max_size=6))
def test_random_triangles_match_exact_rational_rule(coords):
    # Vertices on a quarter-pixel grid in a 10 x 10 window: edges often pass through centres.
    tri = np.array(coords, dtype=float).reshape(3, 2) / 4.0
    counts = rasterize_window(tri[None], 10, 10)
    expected = np.array([[_exact_inside(tri, x, y) for x in range(10)] for y in range(10)])
    np.testing.assert_array_equal(counts, expected.astype(int))


def test_snap_rounds_to_the_subpixel_grid_half_to_even():
    # 1/512 px is half a step: ties go to even, as SSE's cvtps2dq does in llvmpipe.
    assert reference.snap(np.array([0.5, 0.5 + 1 / 512, 0.5 + 3 / 512, 1.5])).tolist() == [0, 0, 2, 256]


# --- pipeline: clipping, interpolation, depth -----------------------------------------------------
def pixel_rays(width, height, fovy, offset=(0.0, 0.0)):
    """(H, W, 3) eye-space directions through pixel centres (GL rows), z = -1."""
    t = np.tan(np.radians(fovy) / 2.0)
    x = (2.0 * (np.arange(width) + 0.5 + offset[0]) / width - 1.0) * t * width / height
    y = (2.0 * (np.arange(height) + 0.5 + offset[1]) / height - 1.0) * t
    gx, gy = np.meshgrid(x, y, indexing="xy")
    return np.stack([gx, gy, -np.ones_like(gx)], axis=-1)


def floor_hits(rays, height_y, tri_xz, near, far):
    """Closed form: where rays hit the plane y = height_y inside a triangle given in (x, z)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t = height_y / rays[..., 1]
    p = rays * t[..., None]
    a, b, c = (np.array(v, float) for v in tri_xz)

    def side(u, v):
        return (v[0] - u[0]) * (p[..., 2] - u[1]) - (v[1] - u[1]) * (p[..., 0] - u[0])

    s = np.stack([side(a, b), side(b, c), side(c, a)])
    inside = (np.all(s > 0, axis=0) | np.all(s < 0, axis=0)) & (t > 0)
    inside &= (-p[..., 2] >= near) & (-p[..., 2] <= far)
    return inside, p


def test_triangle_crossing_the_near_plane_is_clipped_exactly():
    width, height, fovy, near, far = 64, 48, 60.0, 2.0, 20.0
    P = perspective_setup(width, height, fovy, near, far)
    # A floor triangle at y = -1 with two vertices behind the eye (w < 0 there).
    tri_xz = [(-3.0, 2.0), (3.0, 2.0), (0.0, -15.0)]
    positions = [(x, -1.0, z) for x, z in tri_xz]
    draw = item(positions, [[0, 2, 1]], mvp=P, size=(width, height))   # counter-clockwise seen from above
    f = reference.render_prepared(frame([draw], (width, height), projection=P), outputs=DEPTH)
    got = covered(f)
    # Closed form at the centre and at +-0.02 px: compare only where all five agree.
    samples = [floor_hits(pixel_rays(width, height, fovy, o), -1.0, tri_xz, near, far)[0]
               for o in [(0, 0), (0.02, 0), (-0.02, 0), (0, 0.02), (0, -0.02)]]
    sure = np.all([s == samples[0] for s in samples], axis=0)
    np.testing.assert_array_equal(got[sure], samples[0][sure])
    assert (~sure).sum() < 0.02 * samples[0].sum()
    # The near plane really cut something: without it, more pixels would be covered.
    unclipped = floor_hits(pixel_rays(width, height, fovy), -1.0, tri_xz, 0.0, far)[0]
    assert (unclipped & ~got & sure).sum() > 50
    # Depth: GL window depth of the hit point, (z_ndc + 1) / 2.
    inside, p = floor_hits(pixel_rays(width, height, fovy), -1.0, tri_xz, near, far)
    z = p[..., 2]
    expected = 0.5 * ((P[2, 2] * z + P[2, 3]) / -z) + 0.5
    depth = gl_rows(f.depth)
    ok = sure & inside
    np.testing.assert_allclose(depth[ok], expected[ok].astype(np.float32), rtol=0, atol=2e-7)
    assert np.all(depth[~got] == 1.0)


def test_perspective_correct_interpolation_of_a_receding_quad():
    """Gouraud colour that is linear in eye-space z: each pixel must show the value at the
    surface point its centre sees (1/w interpolation), not the screen-space average."""
    width, height, fovy, near, far = 48, 48, 60.0, 1.0, 40.0
    P = perspective_setup(width, height, fovy, near, far)
    z_near, z_far = -1.5, -30.0
    corners = [(-1.0, -1.0, z_near), (1.0, -1.0, z_near), (1.0, -1.0, z_far), (-1.0, -1.0, z_far)]
    c = [(z - z_far) / (z_near - z_far) for (_, _, z) in corners]   # 1 at the near edge, 0 far
    # With l = +z and diffuse 1, the vertex colour is n.z: pick unit normals with n.z = c.
    normals = [(np.sqrt(1.0 - ci * ci), 0.0, ci) for ci in c]
    draw = item(corners, [[0, 1, 2], [0, 2, 3]], normals=normals, mvp=P, size=(width, height),
                mat=material(diffuse=(1.0, 1.0, 1.0)), shading="gouraud")
    f = reference.render_prepared(frame([draw], (width, height), lights=[light_towards_viewer()],
                                        projection=P))
    tri_xz = [(-1.0, z_near), (1.0, z_near), (1.0, z_far)], [(-1.0, z_near), (1.0, z_far), (-1.0, z_far)]
    rays = pixel_rays(width, height, fovy)
    inside = np.zeros((height, width), bool)
    for t in tri_xz:
        samples = [floor_hits(pixel_rays(width, height, fovy, o), -1.0, t, near, far)[0]
                   for o in [(0.02, 0.02), (-0.02, -0.02), (0.02, -0.02), (-0.02, 0.02)]]
        inside |= np.all(samples, axis=0)
    _, p = floor_hits(rays, -1.0, tri_xz[0], near, far)
    expected = unorm8((p[..., 2] - z_far) / (z_near - z_far))
    got = gl_rows(f.color[..., 0]).astype(int)
    assert inside.sum() > 300
    assert np.abs(got[inside] - expected[inside]).max() <= 1   # rounding of values within 1e-12 of a half
    # The test can tell: screen-space (affine) interpolation would be far off.
    rows = np.flatnonzero(inside.any(axis=1))
    y_ndc = 2.0 * (rows + 0.5) / height - 1.0
    y0 = P[1, 1] * -1.0 / -z_near             # NDC y of the near edge, then the far edge
    y1 = P[1, 1] * -1.0 / -z_far
    affine = unorm8((y_ndc - y1) / (y0 - y1))
    assert np.abs(got[rows, width // 2] - affine).max() > 40


def test_intersecting_triangles_show_the_nearer_surface():
    """Two planes z = a + b x + c y (eye space) crossing along a slanted line: every pixel shows
    the plane whose hit point is nearer, in either draw order; depth is the nearer hit's."""
    width, height, fovy, near, far = 40, 30, 60.0, 1.0, 20.0
    P = perspective_setup(width, height, fovy, near, far)
    planes = {"red": (-5.0, 0.5, 0.3), "blue": (-5.0, -0.5, 0.1)}

    def plane_mesh(a, b, c, emissive):
        xy = [(-20.0, -20.0), (20.0, -20.0), (20.0, 20.0), (-20.0, 20.0)]
        pos = [(x, y, a + b * x + c * y) for x, y in xy]
        return item(pos, [[0, 1, 2], [0, 2, 3]], mvp=P, size=(width, height), mat=material(emissive=emissive))

    red = plane_mesh(*planes["red"], (1.0, 0.0, 0.0))
    blue = plane_mesh(*planes["blue"], (0.0, 0.0, 1.0))
    rays = pixel_rays(width, height, fovy)

    def hit_t(a, b, c):                      # ray p = t d, d_z = -1: -t = a + b t dx + c t dy
        return -a / (1.0 + b * rays[..., 0] + c * rays[..., 1])

    t_red, t_blue = hit_t(*planes["red"]), hit_t(*planes["blue"])
    red_visible = t_red < t_blue
    clear = np.abs(t_red - t_blue) > 1e-6
    for order in ([red, blue], [blue, red]):
        f = reference.render_prepared(frame(order, (width, height), projection=P), outputs=DEPTH)
        img = gl_rows(f.color)
        np.testing.assert_array_equal(img[..., 0][clear] == 255, red_visible[clear])
        np.testing.assert_array_equal(img[..., 2][clear] == 255, ~red_visible[clear])
        z = -np.minimum(t_red, t_blue)
        expected = 0.5 * ((P[2, 2] * z + P[2, 3]) / -z) + 0.5
        np.testing.assert_allclose(gl_rows(f.depth), expected.astype(np.float32), rtol=0, atol=2e-7)
    assert red_visible.any() and (~red_visible).any()


def test_equal_depth_first_drawn_wins_and_reverse_z_keeps_the_nearer():
    size = (12, 12)
    square = [(1, 1, 0.0), (11, 1, 0.0), (11, 11, 0.0), (1, 11, 0.0)]
    quad = [[0, 1, 2], [0, 2, 3]]

    def at(z, emissive):
        return item([(x, y, z) for x, y, _ in square], quad, size=size, mat=material(emissive=emissive))

    f = reference.render_prepared(frame([at(0.25, (1, 0, 0)), at(0.25, (0, 1, 0))], size))
    assert tuple(f.color[6, 6]) == (255, 0, 0, 255)        # LESS: the second, equal fragment fails
    f = reference.render_prepared(frame([at(0.6, (1, 0, 0)), at(0.3, (0, 1, 0))], size), outputs=DEPTH)
    assert tuple(f.color[6, 6]) == (0, 255, 0, 255)        # smaller window depth is nearer
    assert f.depth[6, 6] == np.float32(0.65) and f.depth[0, 0] == 1.0
    f = reference.render_prepared(frame([at(0.6, (1, 0, 0)), at(0.3, (0, 1, 0))], size, reverse_z=True), outputs=DEPTH)
    assert tuple(f.color[6, 6]) == (255, 0, 0, 255)        # reverse-Z: GREATER, depth = z_ndc
    assert f.depth[6, 6] == np.float32(0.6) and f.depth[0, 0] == 0.0
    f = reference.render_prepared(frame([at(0.3, (1, 0, 0)), at(0.3, (0, 1, 0))], size, reverse_z=True))
    assert tuple(f.color[6, 6]) == (255, 0, 0, 255)        # ties: the first drawn stays


# --- depth formats: D24 for standard frames, float32 for reverse-Z -------------------------------
def test_d24_value_is_the_float32_product_rounded_to_even():
    """stored_depth against the closed form over whole ranges of float32 depths."""
    m = np.arange(2 ** 23, 2 ** 24, 97, dtype=np.int64)
    z = m * 2.0 ** -25                                     # every float32 in [0.25, 0.5) is one of these
    np.testing.assert_array_equal(reference.stored_depth(z, False), [quarter_d24(int(k)) for k in m])
    # The float32 product matters: rounding the exact product disagrees for m = 2 mod 4.
    exact = np.rint(z * reference.D24_MAX).astype(np.int64)
    assert np.all((exact != reference.stored_depth(z, False)) == (m % 4 == 2))
    # [0.5, 1]: z = m 2^-24, product m - m 2^-24 with the fraction in (1/2, 1]: D24 = m - 1,
    # and the read-back (d / (2^24 - 1) in float32) gives z back exactly.
    m = np.arange(2 ** 23 + 1, 2 ** 24 + 1, 89, dtype=np.int64)
    z = m * 2.0 ** -24
    np.testing.assert_array_equal(reference.stored_depth(z, False), m - 1)
    np.testing.assert_array_equal(reference.read_back_depth(m - 1, False), z.astype(np.float32))
    assert reference.stored_depth(np.array([0.0, 0.5, 1.0]), False).tolist() == [0, 2 ** 23, 2 ** 24 - 1]
    # Below 0.5 D24 is coarser than float32: the read-back is d / (2^24 - 1) rounded to float32.
    d = np.array([1, 12345, 2 ** 22 + 3, 2 ** 23 - 1])
    exact = np.array([float(Fraction(int(k), 2 ** 24 - 1)) for k in d], dtype=np.float32)  # rounded once
    np.testing.assert_array_equal(reference.read_back_depth(d, False), exact)
    # Depth within float32 rounding of 1 (the far-object limit) is the clear value itself.
    assert reference.stored_depth(np.array([1.0 - 1e-9]), False)[0] == reference.D24_MAX
    # Reverse-Z keeps float32: no quantization beyond it.
    z = np.array([1e-30, 0.3, 1.0 - 1e-9])
    np.testing.assert_array_equal(reference.stored_depth(z, True), z.astype(np.float32))
    assert reference.stored_depth(z, True).dtype == np.float32


def test_depth_test_compares_d24_values():
    """Near-coplanar quads: the nearer one wins only when its D24 value is smaller; the stored
    and read-back depth is the winner's D24 value over 2^24 - 1. Float64 depth would let every
    second quad win (it is nearer in each pair)."""
    pairs, winners = d24_pair_expectation()
    f = reference.render_prepared(depth_pairs_frame(pairs), outputs=DEPTH)
    assert pair_winners(f) == winners
    for i, ((first, second), winner) in enumerate(zip(pairs, winners)):
        d = {"first": first, "second": second, "none": 1.0}[winner]
        d24 = int(reference.stored_depth(np.array([d]), False)[0])
        assert np.all(f.depth[:, 2 * i:2 * i + 2] == F32(d24 / (2 ** 24 - 1))), (i, winner)
    assert winners.count("first") >= 4 and winners.count("second") >= 4 and "none" in winners


def test_reverse_z_compares_float32_depth():
    pairs = [(a, b) for a, b, _ in REVERSE_Z_PAIRS]
    f = reference.render_prepared(depth_pairs_frame(pairs, reverse_z=True), outputs=DEPTH)
    assert pair_winners(f) == [w for _, _, w in REVERSE_Z_PAIRS]
    # The read-back is the float32 depth itself: 0.5 + 2^-24 where the second quad won.
    assert f.depth[0, 6] == F32(0.5 + 2.0 ** -24) and f.depth[0, 0] == F32(0.5)
    assert f.depth[0, 8] == F32(quarter_depth(4 * J + 1))


def test_huge_triangle_outside_the_view_covers_every_pixel_once():
    size = (20, 10)
    draw = item([(-5e4, -5e4, 0.0), (5e4, -5e4, 0.0), (0.0, 5e4, 0.0)], [[0, 1, 2]], size=size,
                mat=material(emissive=(0.5, 0.5, 0.5), alpha=0.5))
    f = reference.render_prepared(frame([draw], size))
    # Blended once over black: 0.5 * 0.5 -> 64; twice would give 96.
    assert np.all(f.color[..., 0] == unorm8(0.25))


def test_triangle_across_the_view_edge_matches_its_half_planes():
    size = (30, 20)
    tri = np.array([(-13.3, 4.1), (41.7, -6.2), (12.9, 33.3)])
    draw = item([(x, y, 0.0) for x, y in tri], [[0, 1, 2]], size=size)
    got = covered(reference.render_prepared(frame([draw], size)))
    cx, cy = np.meshgrid(np.arange(30) + 0.5, np.arange(20) + 0.5, indexing="xy")
    s = [(b[0] - a[0]) * (cy - a[1]) - (b[1] - a[1]) * (cx - a[0]) for a, b in zip(tri, np.roll(tri, -1, 0))]
    lengths = [np.hypot(*(b - a)) for a, b in zip(tri, np.roll(tri, -1, 0))]
    margin = np.min([si / li for si, li in zip(s, lengths)], axis=0)   # signed distance, px
    sure = np.abs(margin) > 0.01
    np.testing.assert_array_equal(got[sure], margin[sure] > 0)


# --- faces, shading modes, blending ---------------------------------------------------------------
def two_triangles(size):
    """A counter-clockwise triangle on the left, a clockwise one on the right (GL window)."""
    return [(1, 1, 0), (7, 1, 0), (1, 7, 0), (9, 1, 0), (9, 7, 0), (15, 1, 0)], [[0, 1, 2], [3, 4, 5]]


@pytest.mark.parametrize("cull_back, mirrored, left, right", [(True, False, True, False), (True, True, False, True),
                                                               (False, False, True, True),
                                                               (False, True, True, True)])
def test_culling_follows_the_winding_and_the_mirror_flag(cull_back, mirrored, left, right):
    size = (16, 8)
    positions, indices = two_triangles(size)
    draw = item(positions, indices, size=size, cull_back=cull_back, mirrored=mirrored)
    got = covered(reference.render_prepared(frame([draw], size)))
    assert got[2, 2] == left and got[2, 10] == right
    assert got[:, :8].any() == left and got[:, 8:].any() == right


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
@pytest.mark.parametrize("mirrored", [False, True])
def test_two_sided_back_faces_are_lit_with_the_flipped_normal(shading, mirrored):
    size = (16, 8)
    positions, indices = two_triangles(size)
    mat = material(ambient=(0.2, 0.2, 0.2), diffuse=(0.5, 0.7, 0.9))
    lights = [light_towards_viewer(ambient=(1.0, 1.0, 1.0))]
    lit = unorm8([0.2 + 0.5, 0.2 + 0.7, 0.2 + 0.9])        # n = +z faces the light
    dark = unorm8([0.2, 0.2, 0.2])                          # -n: only the ambient term
    front_left = not mirrored                               # mirrored: clockwise is the front
    for two_sided in (False, True):
        draw = item(positions, indices, size=size, mat=mat, shading=shading, two_sided=two_sided,
                    mirrored=mirrored)
        img = gl_rows(reference.render_prepared(frame([draw], size, lights=lights)).color)
        left, right = img[2, 2, :3], img[2, 10, :3]
        back = dark if two_sided else lit
        np.testing.assert_array_equal(left, lit if front_left else back)
        np.testing.assert_array_equal(right, back if front_left else lit)


def test_flat_shading_uses_the_last_vertex():
    size = (12, 12)
    # Three different normals, so the three vertex colours differ: n.z = 0.9, 0.6, 0.3.
    nz = [0.9, 0.6, 0.3]
    normals = [(np.sqrt(1 - z * z), 0.0, z) for z in nz]
    positions = [(1, 1, 0), (11, 1, 0), (1, 11, 0)]
    lights = [light_towards_viewer()]
    mat = material(diffuse=(1.0, 1.0, 1.0))
    for rotation in range(3):
        order = np.roll([0, 1, 2], -rotation)
        draw = item(positions, [order], normals=normals, size=size, mat=mat, shading="flat")
        img = gl_rows(reference.render_prepared(frame([draw], size, lights=lights)).color)
        values = img[..., 0][covered(reference.render_prepared(frame([draw], size, lights=lights)))]
        assert values.size > 20
        assert np.all(values == unorm8(nz[order[2]]))
    # Gouraud on the same triangle is not constant (the test can tell the modes apart).
    draw = item(positions, [[0, 1, 2]], normals=normals, size=size, mat=mat, shading="gouraud")
    img = reference.render_prepared(frame([draw], size, lights=lights)).color
    assert len(np.unique(img[..., 0])) > 3


def test_alpha_blending_is_exact_in_8_bits():
    size = (12, 8)
    background = (0.2, 0.4, 0.6, 1.0)
    bg = unorm8(background)
    left = [(1, 1, 0.0), (8, 1, 0.0), (8, 7, 0.0), (1, 7, 0.0)]
    right = [(4, 1, 0.5), (11, 1, 0.5), (11, 7, 0.5), (4, 7, 0.5)]
    quad = [[0, 1, 2], [0, 2, 3]]
    e1, a1 = np.array([1.0, 0.1, 0.0]), 0.5
    e2, a2 = np.array([0.0, 0.9, 0.3]), 0.3
    first = item(left, quad, size=size, mat=material(emissive=e1, alpha=a1))
    second = item(right, quad, size=size, mat=material(emissive=e2, alpha=a2))   # behind the first

    def over(src_rgb, src_a, dst8):
        """llvmpipe's UNORM8 blend, written out: 8-bit source and alpha, each product
        divided by 255 as (p + (p >> 8) + 128) >> 8, saturating sum."""
        s8 = unorm8(np.append(src_rgb, src_a))
        a8 = int(s8[3])
        terms = [s8 * a8, np.asarray(dst8, int) * (255 - a8)]
        out = sum((p + (p >> 8) + 128) >> 8 for p in terms)
        # A faithful rounding of the real-number blend.
        real = (np.append(src_rgb, src_a) * src_a + np.asarray(dst8) / 255.0 * (1.0 - src_a)) * 255.0
        assert np.all(np.abs(out - real) <= 2.0)
        return np.minimum(out, 255)

    img = gl_rows(reference.render_prepared(frame([first, second], size, background=background)).color)
    only1, both, only2 = img[3, 2], img[3, 6], img[3, 10]
    np.testing.assert_array_equal(only1, over(e1, a1, bg))
    np.testing.assert_array_equal(only2, over(e2, a2, bg))
    # No depth write for transparent draws: the second, farther one still blends over the first.
    np.testing.assert_array_equal(both, over(e2, a2, over(e1, a1, bg)))
    # Draw order, not depth order, decides.
    img = gl_rows(reference.render_prepared(frame([second, first], size, background=background)).color)
    np.testing.assert_array_equal(img[3, 6], over(e1, a1, over(e2, a2, bg)))
    assert not np.array_equal(img[3, 6], both)


def test_transparent_behind_opaque_is_hidden_and_triangle_order_counts():
    size = (12, 8)
    quad = [[0, 1, 2], [0, 2, 3]]
    wall = item([(0, 0, 0.0), (6, 0, 0.0), (6, 8, 0.0), (0, 8, 0.0)], quad, size=size,
                mat=material(emissive=(0.0, 0.0, 1.0)))
    # One transparent mesh whose two triangles overlap: blended in index order.
    pos = [(1, 1, 0.5), (11, 1, 0.5), (11, 7, 0.5), (1, 7, 0.5), (1, 1, 0.5), (11, 1, 0.5), (11, 7, 0.5), (1, 7, 0.5)]
    for indices in ([[0, 1, 2], [4, 5, 6]], [[4, 5, 6], [0, 1, 2]]):
        glass = item(pos, indices, size=size, mat=material(emissive=(1.0, 0.0, 0.0), alpha=0.5))
        img = gl_rows(reference.render_prepared(frame([wall, glass], size)).color)
        np.testing.assert_array_equal(img[3, 3], [0, 0, 255, 255])   # behind the opaque wall
        # Two identical triangles over black, s8 = (255, 0, 0, 128), a8 = 128:
        # once: R (255*128 -> 128) + 0 = 128, A 64 + (255*127 -> 127) = 191;
        # twice: R 128 + (128*127 -> 64) = 192, A 64 + (191*127 -> 95) = 159.
        np.testing.assert_array_equal(img[2, 10], [192, 0, 0, 159])


# --- frame, edge mask, scenes ---------------------------------------------------------------------
def test_frame_fields_and_edge_mask():
    size = (20, 16)
    square = item([(4, 4, 0.0), (14, 4, 0.0), (14, 12, 0.0), (4, 12, 0.0)], [[0, 1, 2], [0, 2, 3]], size=size)
    f = reference.render_prepared(frame([square], size))
    assert f.gl_renderer == reference.GL_RENDERER == "reference (NumPy float64)"
    assert f.color.shape == (16, 20, 4) and f.color.dtype == np.uint8 and f.depth is None
    assert f.edge_mask.shape == (16, 20) and f.edge_mask.dtype == bool
    mask = gl_rows(f.edge_mask)
    # Square's border runs along x = 4, 14 and y = 4, 12: pixels 3..4 and 13..14 touch it.
    assert mask[8, 3] and mask[8, 4] and mask[8, 13] and mask[8, 14] and mask[3, 8] and mask[12, 8]
    assert not mask[8, 8] and not mask[8, 0] and not mask[0, 8]
    # The interior diagonal shared by two front-facing triangles is no silhouette.
    assert not mask[6, 8]


def test_render_accepts_a_scene_dict():
    scene = {"camera": {"eye": [0, 2, 4], "target": [0, 0, 0], "up": [0, 1, 0]},
             "lights": [{"type": "point", "position": [1, 3, 2]}],
             "objects": [{"mesh": "sphere", "shading": "phong"}]}
    f = renderer.render(scene, 64, 48, backend="reference", outputs=DEPTH)
    assert f.color.shape == (48, 64, 4) and f.depth.shape == (48, 64)
    assert len(np.unique(f.color.reshape(-1, 4), axis=0)) > 20
    assert f.edge_mask.any() and not f.edge_mask.all()
    flat = renderer.render(scene, 64, 48, backend="reference", shading="flat")
    assert not np.array_equal(flat.color, f.color)


def test_render_prepared_rejects_other_types():
    with pytest.raises(TypeError, match="prepared"):
        reference.render_prepared({"objects": []})

"""Tests of renderer.transforms against PyGLM, pyrr and the seed's closed forms.

PyGLM's double-precision builders (dvec3 arguments give dmat4) are compared to
float64 precision; its projections exist only in float32, so those are compared
to float32 precision with inputs rounded to float32 first (then only glm's own
float32 arithmetic differs). pyrr stores matrices transposed (row vectors).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from pyrr import matrix44

try:  # PyGLM >= 2.8 deprecates the top-level `glm` module name
    from pyglm import glm
except ImportError:  # pragma: no cover - older PyGLM
    import glm

from renderer.transforms import (
    frustum,
    look_at,
    normal_matrix,
    ortho,
    perspective,
    rotate,
    scale,
    to_gl,
    translate,
)

# Tolerances, in one place.
F64 = dict(rtol=1e-12, atol=1e-12)  # float64 vs an independent float64 computation
F32 = dict(rtol=1e-5, atol=0.0)  # vs PyGLM float32 on float32-rounded inputs
NDC_ATOL = 1e-9  # mapped NDC coordinates (|values| <= ~1) after one divide

SETTINGS = settings(max_examples=100, deadline=None)

# ---------------------------------------------------------------------------
# Helpers


def glm_to_np(m) -> np.ndarray:
    """A PyGLM matrix in mathematical order: result[row, col] = m[col][row].

    PyGLM indexes columns first (m[3] is the translation column of a
    translate); indexing explicitly avoids depending on how its buffer
    protocol orders elements.
    """
    ncols = len(m)
    nrows = len(m[0])
    return np.array([[m[c][r] for c in range(ncols)] for r in range(nrows)], dtype=np.float64)


def f32(x: float) -> float:
    """x rounded to float32, returned as a Python float."""
    return float(np.float32(x))


def dvec3(v) -> glm.dvec3:
    return glm.dvec3(*(float(x) for x in v))


def ndc(m: np.ndarray, p) -> tuple[np.ndarray, float]:
    """(NDC xyz, w_clip) of the 3-point p under the (4, 4) matrix m."""
    clip = m @ np.append(np.asarray(p, dtype=np.float64), 1.0)
    return clip[:3] / clip[3], clip[3]


def seed_frustum(l, r, b, t, n, f) -> np.ndarray:
    """The seed's P.6 'final matrix', written out in float64."""
    return np.array(
        [
            [2 * n / (r - l), 0, (r + l) / (r - l), 0],
            [0, 2 * n / (t - b), (t + b) / (t - b), 0],
            [0, 0, -(f + n) / (f - n), -2 * f * n / (f - n)],
            [0, 0, -1, 0],
        ],
        dtype=np.float64,
    )


def seed_look_at(eye, at, up) -> np.ndarray:
    """The seed's camera frame with Angel's sign n = eye - at (rows u, v, n)."""
    eye, at, up = (np.asarray(x, dtype=np.float64) for x in (eye, at, up))
    n = (eye - at) / np.linalg.norm(eye - at)
    u = np.cross(up, n)
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    return np.array(
        [
            [*u, -eye @ u],
            [*v, -eye @ v],
            [*n, -eye @ n],
            [0, 0, 0, 1],
        ]
    )


# Flips [-1, 1]-less [0, 1] depth: row 2 -> row 3 - row 2, so d -> 1 - d.
DEPTH_FLIP = np.array(
    [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, -1, 1], [0, 0, 0, 1]], dtype=np.float64
)

# ---------------------------------------------------------------------------
# Strategies

coord = st.floats(-100.0, 100.0, allow_nan=False, allow_infinity=False)
vec3 = st.tuples(coord, coord, coord).map(np.array)
nonzero_vec3 = vec3.filter(lambda v: np.linalg.norm(v) > 1e-3)
angle = st.floats(-720.0, 720.0, allow_nan=False, allow_infinity=False)
scale_factor = st.floats(0.05, 20.0).flatmap(lambda s: st.sampled_from([s, -s]))


@st.composite
def cameras(draw):
    """(eye, target, up) with |eye - target| > 1e-2 and up >= ~1 deg off the view axis."""
    eye = draw(vec3)
    target = draw(vec3)
    assume(np.linalg.norm(eye - target) > 1e-2)
    up = draw(nonzero_vec3)
    n = (eye - target) / np.linalg.norm(eye - target)
    assume(np.linalg.norm(np.cross(up / np.linalg.norm(up), n)) > 0.02)
    return eye, target, up


@st.composite
def depth_ranges(draw, max_ratio=1e4):
    near = draw(st.floats(1e-3, 10.0))
    far = near * draw(st.floats(1.01, max_ratio))
    return near, far


@st.composite
def windows(draw):
    """(left, right, bottom, top) with a non-degenerate extent, either orientation."""
    l = draw(st.floats(-10.0, 10.0))
    r = l + draw(st.floats(0.01, 20.0)) * draw(st.sampled_from([1.0, -1.0]))
    b = draw(st.floats(-10.0, 10.0))
    t = b + draw(st.floats(0.01, 20.0)) * draw(st.sampled_from([1.0, -1.0]))
    return l, r, b, t


fovy = st.floats(1.0, 170.0)  # glm's float32 tan is ill-conditioned nearer 180
aspect = st.floats(0.1, 10.0)

# ---------------------------------------------------------------------------
# The PyGLM conversion helper itself


def test_glm_to_np_on_known_translation():
    m = glm_to_np(glm.translate(glm.dvec3(1.0, 2.0, 3.0)))
    expected = np.eye(4)
    expected[:3, 3] = [1.0, 2.0, 3.0]
    np.testing.assert_array_equal(m, expected)
    # And a non-square-symmetric case: column 0 of rotate(90 deg, z) is +y.
    r = glm_to_np(glm.rotate(math.pi / 2, glm.dvec3(0, 0, 1)))
    np.testing.assert_allclose(r[:3, 0], [0.0, 1.0, 0.0], atol=1e-15)


# ---------------------------------------------------------------------------
# Model transforms


@SETTINGS
@given(vec3)
def test_translate_matches_glm_and_pyrr(v):
    m = translate(v)
    assert m.shape == (4, 4) and m.dtype == np.float64
    np.testing.assert_allclose(m, glm_to_np(glm.translate(dvec3(v))), **F64)
    np.testing.assert_allclose(m, matrix44.create_from_translation(v, dtype=np.float64).T, **F64)
    np.testing.assert_allclose(m @ np.array([0, 0, 0, 1.0]), [*v, 1.0], **F64)


@SETTINGS
@given(st.tuples(scale_factor, scale_factor, scale_factor).map(np.array))
def test_scale_matches_glm_and_pyrr(v):
    m = scale(v)
    np.testing.assert_allclose(m, glm_to_np(glm.scale(dvec3(v))), **F64)
    np.testing.assert_allclose(m, matrix44.create_from_scale(v, dtype=np.float64).T, **F64)


@SETTINGS
@given(scale_factor)
def test_scale_accepts_scalar(s):
    np.testing.assert_array_equal(scale(s), scale([s, s, s]))
    np.testing.assert_array_equal(scale(s), np.diag([s, s, s, 1.0]))


@SETTINGS
@given(angle, nonzero_vec3)
def test_rotate_matches_glm_and_pyrr(angle_deg, axis):
    m = rotate(angle_deg, axis)
    theta = math.radians(angle_deg)
    np.testing.assert_allclose(m, glm_to_np(glm.rotate(theta, dvec3(axis))), **F64)
    pyrr_m = matrix44.create_from_axis_rotation(axis.astype(np.float64), theta, dtype=np.float64)
    np.testing.assert_allclose(m, pyrr_m.T, **F64)
    # A proper rotation that fixes its axis.
    r3 = m[:3, :3]
    np.testing.assert_allclose(r3 @ r3.T, np.eye(3), **F64)
    assert np.linalg.det(r3) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(r3 @ axis, axis, rtol=1e-12, atol=1e-10)


def test_rotate_is_right_handed():
    # +90 deg about z takes +x to +y; about x takes +y to +z; about y takes +z to +x.
    np.testing.assert_allclose(rotate(90, [0, 0, 1]) @ [1, 0, 0, 1], [0, 1, 0, 1], atol=1e-15)
    np.testing.assert_allclose(rotate(90, [1, 0, 0]) @ [0, 1, 0, 1], [0, 0, 1, 1], atol=1e-15)
    np.testing.assert_allclose(rotate(90, [0, 2, 0]) @ [0, 0, 1, 1], [1, 0, 0, 1], atol=1e-15)


def test_rotate_tiny_axis_is_normalized_without_underflow():
    np.testing.assert_allclose(rotate(30, [0, 0, 1e-300]), rotate(30, [0, 0, 1]), atol=1e-15)


# ---------------------------------------------------------------------------
# look_at


@SETTINGS
@given(cameras())
def test_look_at_matches_glm_pyrr_and_seed(cam):
    eye, target, up = cam
    v = look_at(eye, target, up)
    assert v.shape == (4, 4) and v.dtype == np.float64
    np.testing.assert_allclose(v, glm_to_np(glm.lookAt(dvec3(eye), dvec3(target), dvec3(up))), **F64)
    np.testing.assert_allclose(v, matrix44.create_look_at(eye, target, up, dtype=np.float64).T, **F64)
    np.testing.assert_allclose(v, seed_look_at(eye, target, up), **F64)


@SETTINGS
@given(cameras(), fovy, aspect, st.floats(0.01, 0.9), st.floats(1.1, 100.0))
def test_look_at_target_projects_to_image_centre_in_front(cam, fovy_deg, a, near_frac, far_mult):
    eye, target, up = cam
    dist = float(np.linalg.norm(target - eye))
    v = look_at(eye, target, up)
    # Rigid, orientation-preserving, eye at the origin, target straight down -z.
    np.testing.assert_allclose(v[:3, :3] @ v[:3, :3].T, np.eye(3), **F64)
    assert np.linalg.det(v[:3, :3]) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(v @ [*eye, 1.0], [0, 0, 0, 1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(v @ [*target, 1.0], [0, 0, -dist, 1], rtol=1e-12, atol=1e-11)
    # The image's up (eye-space +y, in world space row 1) leans towards `up`.
    assert v[1, :3] @ up > 0
    p = perspective(fovy_deg, a, near_frac * dist, far_mult * dist)
    xyz, w = ndc(p @ v, target)
    assert w > 0
    # Eye-space x, y of the target are 0 up to ~1e-12 * |coordinates|; the
    # projection scales them by P[0,0] or P[1,1] and divides by w = dist.
    tol = 1e-12 * (np.abs(eye).max() + np.abs(target).max() + 1.0) * max(p[0, 0], p[1, 1]) / dist
    np.testing.assert_allclose(xyz[:2], [0.0, 0.0], atol=max(tol, NDC_ATOL))
    assert -1.0 < xyz[2] < 1.0


def test_seed_slide_sign_would_look_down_plus_z():
    # The slide's literal n = at - eye puts the target at eye z = +dist, where
    # the OpenGL projection clips it (w_clip = -z_e < 0); n = eye - at does not.
    eye, at, up = np.array([1.0, 2.0, 5.0]), np.array([0.0, 0.5, -1.0]), np.array([0.0, 1.0, 0.0])
    dist = np.linalg.norm(at - eye)
    slide = seed_look_at(at, eye, up)  # swapping arguments flips n to at - eye ...
    slide[:3, 3] = -slide[:3, :3] @ eye  # ... with the translation of the real eye
    assert slide[:3, :3] @ at + slide[:3, 3] == pytest.approx([0, 0, dist])
    assert (look_at(eye, at, up) @ [*at, 1.0])[2] == pytest.approx(-dist)


def test_look_at_accepts_up_just_off_parallel():
    v = look_at([0, 0, 0], [0, 1, 0], [1e-6, 1, 0])
    np.testing.assert_allclose(v[:3, :3] @ v[:3, :3].T, np.eye(3), **F64)
    np.testing.assert_allclose(v[2, :3], [0, -1, 0], **F64)


# ---------------------------------------------------------------------------
# Projections


@SETTINGS
@given(windows(), depth_ranges())
def test_frustum_matches_seed_glm_and_pyrr(win, depth):
    l, r, b, t = win
    n, f = depth
    m = frustum(l, r, b, t, n, f)
    assert m.shape == (4, 4) and m.dtype == np.float64
    np.testing.assert_allclose(m, seed_frustum(l, r, b, t, n, f), rtol=1e-14, atol=0)
    np.testing.assert_allclose(
        m, matrix44.create_perspective_projection_from_bounds(l, r, b, t, n, f, dtype=np.float64).T, **F64
    )
    l, r, b, t, n, f = map(f32, (l, r, b, t, n, f))
    assume(l != r and b != t and n < f)
    np.testing.assert_allclose(frustum(l, r, b, t, n, f), glm_to_np(glm.frustum(l, r, b, t, n, f)), **F32)


@SETTINGS
@given(fovy, aspect, depth_ranges())
def test_perspective_matches_seed_glm_and_pyrr(fovy_deg, a, depth):
    n, f = depth
    m = perspective(fovy_deg, a, n, f)
    top = n * math.tan(math.radians(fovy_deg) / 2)
    right = top * a
    np.testing.assert_allclose(m, seed_frustum(-right, right, -top, top, n, f), rtol=1e-14, atol=0)
    np.testing.assert_allclose(
        m, matrix44.create_perspective_projection(fovy_deg, a, n, f, dtype=np.float64).T, **F64
    )
    # glm takes radians in float32; feed ours the same float32 numbers.
    rad32 = f32(math.radians(fovy_deg))
    a, n, f = map(f32, (a, n, f))
    assume(n < f)
    np.testing.assert_allclose(
        perspective(math.degrees(rad32), a, n, f), glm_to_np(glm.perspective(rad32, a, n, f)), **F32
    )


@SETTINGS
@given(fovy, aspect, depth_ranges())
def test_perspective_fov_is_vertical(fovy_deg, a, depth):
    n, f = depth
    m = perspective(fovy_deg, a, n, f)
    half = math.radians(fovy_deg) / 2
    # The top edge of the near plane (y = n tan(fovy/2)) maps to NDC y = 1;
    # the right edge (x = aspect * that) to NDC x = 1.
    xyz, _ = ndc(m, [a * n * math.tan(half), n * math.tan(half), -n])
    np.testing.assert_allclose(xyz, [1.0, 1.0, -1.0], atol=NDC_ATOL)


@SETTINGS
@given(windows(), st.tuples(coord, coord))
def test_ortho_matches_glm_and_pyrr(win, near_far):
    l, r, b, t = win
    n, f = sorted(near_far)
    assume(f - n > 1e-2)
    m = ortho(l, r, b, t, n, f)
    np.testing.assert_allclose(
        m, matrix44.create_orthogonal_projection(l, r, b, t, n, f, dtype=np.float64).T, **F64
    )
    l, r, b, t, n, f = map(f32, (l, r, b, t, n, f))
    np.testing.assert_allclose(ortho(l, r, b, t, n, f), glm_to_np(glm.ortho(l, r, b, t, n, f)), **F32)


@SETTINGS
@given(windows(), depth_ranges(), st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_frustum_near_and_far_planes_map_to_ndc_bounds(win, depth, sx, sy):
    l, r, b, t = win
    n, f = depth
    m = frustum(l, r, b, t, n, f)
    # A point of the near window, and the same ray at the far plane.
    x, y = l + sx * (r - l), b + sy * (t - b)
    near_xyz, near_w = ndc(m, [x, y, -n])
    far_xyz, far_w = ndc(m, [x * f / n, y * f / n, -f])
    expected_xy = [2 * sx - 1, 2 * sy - 1]
    np.testing.assert_allclose(near_xyz, [*expected_xy, -1.0], atol=NDC_ATOL)
    np.testing.assert_allclose(far_xyz, [*expected_xy, 1.0], atol=1e-8)
    assert near_w == pytest.approx(n) and far_w == pytest.approx(f)


@SETTINGS
@given(windows(), st.tuples(coord, coord), st.floats(0.0, 1.0))
def test_ortho_near_and_far_planes_map_to_ndc_bounds(win, near_far, sz):
    l, r, b, t = win
    n, f = sorted(near_far)
    assume(f - n > 1e-2)
    m = ortho(l, r, b, t, n, f)
    np.testing.assert_allclose(ndc(m, [l, b, -n])[0], [-1, -1, -1], atol=NDC_ATOL)
    np.testing.assert_allclose(ndc(m, [r, t, -f])[0], [1, 1, 1], atol=NDC_ATOL)
    # Depth is affine in z_e for ortho.
    z = -(n + sz * (f - n))
    assert ndc(m, [0, 0, z])[0][2] == pytest.approx(2 * sz - 1, abs=NDC_ATOL)
    rz = ortho(l, r, b, t, n, f, reverse_z=True)
    assert ndc(rz, [0, 0, -n])[0][2] == pytest.approx(1.0, abs=NDC_ATOL)
    assert ndc(rz, [0, 0, -f])[0][2] == pytest.approx(0.0, abs=NDC_ATOL)
    assert ndc(rz, [0, 0, z])[0][2] == pytest.approx(1 - sz, abs=NDC_ATOL)
    glm_zo = glm_to_np(glm.orthoRH_ZO(*map(f32, (l, r, b, t, n, f))))
    np.testing.assert_allclose(
        ortho(*map(f32, (l, r, b, t, n, f)), reverse_z=True), DEPTH_FLIP @ glm_zo, rtol=1e-5, atol=1e-6
    )


@SETTINGS
@given(windows(), st.floats(1e-3, 10.0))
def test_infinite_far_is_limit_of_finite(win, n):
    l, r, b, t = win
    inf_m = frustum(l, r, b, t, n, math.inf)
    expected_row2 = [0.0, 0.0, -1.0, -2.0 * n]
    np.testing.assert_array_equal(inf_m[2], expected_row2)
    np.testing.assert_array_equal(inf_m[[0, 1, 3]], frustum(l, r, b, t, n, 2 * n)[[0, 1, 3]])
    inf_rz = frustum(l, r, b, t, n, math.inf, reverse_z=True)
    np.testing.assert_array_equal(inf_rz[2], [0.0, 0.0, 0.0, n])
    prev, prev_rz = math.inf, math.inf
    for ratio in (1e2, 1e4, 1e6, 1e9, 1e12):
        f = n * ratio
        err = np.max(np.abs(frustum(l, r, b, t, n, f) - inf_m))
        err_rz = np.max(np.abs(frustum(l, r, b, t, n, f, reverse_z=True) - inf_rz))
        # Closed-form differences: 2n/(f-n) and 2n^2/(f-n); n/(f-n) and n^2/(f-n).
        # Plus a few ulps of rounding in the finite matrix's entries.
        bound = 2 * n * max(1.0, n) / (f - n) * (1 + 1e-9) + 8 * np.finfo(float).eps * max(1.0, 2 * n)
        assert err <= bound and err_rz <= bound
        assert err < prev and err_rz < prev_rz
        prev, prev_rz = err, err_rz


@SETTINGS
@given(fovy, aspect, st.floats(1e-3, 10.0), st.floats(1.0, 1e8))
def test_infinite_perspective_matches_glm_and_maps_depth(fovy_deg, a, n, dist_ratio):
    m = perspective(fovy_deg, a, n, math.inf)
    assert np.all(np.isfinite(m))
    rad32 = f32(math.radians(fovy_deg))
    a32, n32 = f32(a), f32(n)
    np.testing.assert_allclose(
        perspective(math.degrees(rad32), a32, n32, math.inf),
        glm_to_np(glm.infinitePerspective(rad32, a32, n32)),
        **F32,
    )
    assert ndc(m, [0, 0, -n])[0][2] == pytest.approx(-1.0, abs=NDC_ATOL)
    z_e = -n * dist_ratio
    # d = (-z_e - 2n) / -z_e = 1 - 2n / -z_e: in [-1, 1), tending to 1.
    assert ndc(m, [0, 0, z_e])[0][2] == pytest.approx(1 - 2 * n / -z_e, abs=1e-12)
    assert ndc(m, [0, 0, z_e])[0][2] < 1.0


@SETTINGS
@given(windows(), depth_ranges(), st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_reverse_z_near_to_one_far_to_zero(win, depth, s1, s2):
    l, r, b, t = win
    n, f = depth
    m = frustum(l, r, b, t, n, f, reverse_z=True)
    np.testing.assert_allclose(m[2], [0, 0, n / (f - n), n * f / (f - n)], rtol=1e-15, atol=0)
    assert ndc(m, [l, b, -n])[0][2] == pytest.approx(1.0, abs=NDC_ATOL)
    assert ndc(m, [r * f / n, t * f / n, -f])[0][2] == pytest.approx(0.0, abs=NDC_ATOL)
    # x and y are unchanged by reverse-Z.
    np.testing.assert_array_equal(m[[0, 1, 3]], frustum(l, r, b, t, n, f)[[0, 1, 3]])
    # Depth falls monotonically with distance (depth test GREATER).
    z1, z2 = sorted([-(n + s1 * (f - n)), -(n + s2 * (f - n))])  # z1 farther
    assert ndc(m, [0, 0, z1])[0][2] <= ndc(m, [0, 0, z2])[0][2]
    # Independent check: glm's [0, 1] frustum with its depth flipped (d -> 1 - d).
    l, r, b, t, n, f = map(f32, (l, r, b, t, n, f))
    assume(l != r and b != t and n < f)
    np.testing.assert_allclose(
        frustum(l, r, b, t, n, f, reverse_z=True),
        DEPTH_FLIP @ glm_to_np(glm.frustumRH_ZO(l, r, b, t, n, f)),
        rtol=1e-5,
        atol=1e-6,
    )


@SETTINGS
@given(fovy, aspect, depth_ranges(), st.floats(1.0, 1e8))
def test_reverse_z_perspective_finite_and_infinite(fovy_deg, a, depth, dist_ratio):
    n, f = depth
    m = perspective(fovy_deg, a, n, f, reverse_z=True)
    assert ndc(m, [0, 0, -n])[0][2] == pytest.approx(1.0, abs=NDC_ATOL)
    assert ndc(m, [0, 0, -f])[0][2] == pytest.approx(0.0, abs=NDC_ATOL)
    rad32 = f32(math.radians(fovy_deg))
    a32, n32, f32_ = f32(a), f32(n), f32(f)
    assume(n32 < f32_)
    np.testing.assert_allclose(
        perspective(math.degrees(rad32), a32, n32, f32_, reverse_z=True),
        DEPTH_FLIP @ glm_to_np(glm.perspectiveRH_ZO(rad32, a32, n32, f32_)),
        rtol=1e-5,
        atol=1e-6,
    )
    inf_m = perspective(fovy_deg, a, n, math.inf, reverse_z=True)
    z_e = -n * dist_ratio
    d = ndc(inf_m, [0, 0, z_e])[0][2]
    assert d == pytest.approx(n / -z_e, rel=1e-14)
    assert ndc(inf_m, [0, 0, -n])[0][2] == 1.0


# ---------------------------------------------------------------------------
# Composition, normal matrix, upload


@SETTINGS
@given(vec3, angle, nonzero_vec3, st.tuples(scale_factor, scale_factor, scale_factor), cameras(), vec3)
def test_mvp_equals_chained_application_and_glm(t, angle_deg, axis, s, cam, p):
    eye, target, up = cam
    m = translate(t) @ rotate(angle_deg, axis) @ scale(s)
    v = look_at(eye, target, up)
    proj = perspective(60.0, 1.5, 0.1, 100.0)
    p4 = np.append(p, 1.0)
    chained = proj @ (v @ (translate(t) @ (rotate(angle_deg, axis) @ (scale(s) @ p4))))
    mvp = proj @ v @ m
    scale_ref = np.max(np.abs(chained)) + 1.0
    np.testing.assert_allclose(mvp @ p4, chained, rtol=1e-12, atol=1e-12 * scale_ref)
    # glm composes the same way (P * V * M * p, column vectors).
    g = (
        glm.dmat4(glm.perspective(math.radians(60.0), 1.5, 0.1, 100.0))
        * glm.lookAt(dvec3(eye), dvec3(target), dvec3(up))
        * glm.translate(dvec3(t))
        * glm.rotate(math.radians(angle_deg), dvec3(axis))
        * glm.scale(dvec3(s))
        * glm.dvec4(*p, 1.0)
    )
    np.testing.assert_allclose(mvp @ p4, np.array(list(g)), rtol=1e-5, atol=1e-5 * scale_ref)


@SETTINGS
@given(angle, nonzero_vec3, st.tuples(scale_factor, scale_factor, scale_factor), cameras(), vec3)
def test_normal_matrix_matches_glm_and_keeps_normals_perpendicular(angle_deg, axis, s, cam, t):
    eye, target, up = cam
    mv = look_at(eye, target, up) @ translate(t) @ rotate(angle_deg, axis) @ scale(s)
    nm = normal_matrix(mv)
    assert nm.shape == (3, 3) and nm.dtype == np.float64
    g_mv = (
        glm.lookAt(dvec3(eye), dvec3(target), dvec3(up))
        * glm.translate(dvec3(t))
        * glm.rotate(math.radians(angle_deg), dvec3(axis))
        * glm.scale(dvec3(s))
    )
    np.testing.assert_allclose(nm, glm_to_np(glm.inverseTranspose(glm.dmat3(g_mv))), rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(
        nm, glm_to_np(glm.transpose(glm.inverse(glm.dmat3(g_mv)))), rtol=1e-10, atol=1e-10
    )
    np.testing.assert_allclose(normal_matrix(mv[:3, :3]), nm, rtol=0, atol=0)
    # A surface normal stays perpendicular to the transformed tangent plane.
    normal = np.array([0.0, 0.0, 1.0])
    for tangent in ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]):
        assert (nm @ normal) @ (mv[:3, :3] @ tangent) == pytest.approx(0.0, abs=1e-9)


@SETTINGS
@given(windows(), depth_ranges(), cameras())
def test_to_gl_is_column_major_float32(win, depth, cam):
    for m in (frustum(*win, *depth), look_at(*cam)):
        b = to_gl(m)
        assert isinstance(b, bytes) and len(b) == 64
        decoded = np.frombuffer(b, dtype=np.float32).reshape(4, 4)
        np.testing.assert_array_equal(decoded, m.T.astype(np.float32))
        # Read back column-major, the decoded bytes are M itself.
        np.testing.assert_array_equal(decoded.T, m.astype(np.float32))
    nm = normal_matrix(look_at(*cam))
    b3 = to_gl(nm)
    assert len(b3) == 36
    np.testing.assert_array_equal(np.frombuffer(b3, np.float32).reshape(3, 3), nm.T.astype(np.float32))


def test_to_gl_bytes_equal_glm_bytes_for_known_matrices():
    # glm stores column-major float32: the GLSL uniform layout.
    assert to_gl(translate([1.0, 2.0, 3.0])) == glm.translate(glm.vec3(1.0, 2.0, 3.0)).to_bytes()
    floats = np.frombuffer(to_gl(translate([1.0, 2.0, 3.0])), np.float32)
    np.testing.assert_array_equal(floats[12:15], [1.0, 2.0, 3.0])  # column 3
    rad = f32(math.radians(45.0))
    ours = np.frombuffer(to_gl(perspective(math.degrees(rad), 1.5, 0.5, 50.0)), np.float32)
    theirs = np.frombuffer(glm.perspective(rad, 1.5, 0.5, 50.0).to_bytes(), np.float32)
    np.testing.assert_allclose(ours, theirs, rtol=1e-6, atol=0)
    assert to_gl(np.eye(3) * 2).__len__() == 36


# ---------------------------------------------------------------------------
# Validation: every bad parameter names itself and its value


def test_error_message_forms():
    with pytest.raises(ValueError) as exc:
        perspective(45.0, 1.0, -1.0, 10.0)
    assert str(exc.value) == "perspective: near must be > 0, got -1.0"
    with pytest.raises(ValueError) as exc:
        look_at([0, 0, 0], [0, 1, 0], [0, 1, 0])
    assert str(exc.value) == (
        "look_at: up is parallel to the view direction (up=[0, 1, 0], view=[0, 1, 0])"
    )


NAN, INF = math.nan, math.inf
P_OK = dict(fovy_deg=45.0, aspect=1.5, near=0.1, far=100.0)
F_OK = dict(left=-1.0, right=1.0, bottom=-0.5, top=0.5, near=0.1, far=100.0)
O_OK = dict(left=-1.0, right=1.0, bottom=-0.5, top=0.5, near=-1.0, far=1.0)
L_OK = dict(eye=[0.0, 0.0, 5.0], target=[0.0, 0.0, 0.0], up=[0.0, 1.0, 0.0])


def _with(base, **kw):
    d = dict(base)
    d.update(kw)
    return d


INVALID = [
    # perspective
    (perspective, _with(P_OK, near=-1.0), ["near", "-1.0"]),
    (perspective, _with(P_OK, near=0.0), ["near", "0.0"]),
    (perspective, _with(P_OK, far=0.05), ["far", "0.05"]),
    (perspective, _with(P_OK, far=0.1), ["far", "0.1"]),
    (perspective, _with(P_OK, far=-INF), ["far", "-inf"]),
    (perspective, _with(P_OK, far=NAN), ["far", "nan"]),
    (perspective, _with(P_OK, fovy_deg=0.0), ["fovy_deg", "0.0"]),
    (perspective, _with(P_OK, fovy_deg=180.0), ["fovy_deg", "180.0"]),
    (perspective, _with(P_OK, fovy_deg=-30.0), ["fovy_deg", "-30.0"]),
    (perspective, _with(P_OK, fovy_deg=NAN), ["fovy_deg", "nan"]),
    (perspective, _with(P_OK, fovy_deg=INF), ["fovy_deg", "inf"]),
    (perspective, _with(P_OK, aspect=0.0), ["aspect", "0.0"]),
    (perspective, _with(P_OK, aspect=-1.5), ["aspect", "-1.5"]),
    (perspective, _with(P_OK, aspect=INF), ["aspect", "inf"]),
    (perspective, _with(P_OK, near=NAN), ["near", "nan"]),
    (perspective, _with(P_OK, near=INF), ["near", "inf"]),
    # frustum
    (frustum, _with(F_OK, left=1.0), ["left", "right", "1.0"]),
    (frustum, _with(F_OK, bottom=0.5), ["bottom", "top", "0.5"]),
    (frustum, _with(F_OK, near=-0.1), ["near", "-0.1"]),
    (frustum, _with(F_OK, near=0.0), ["near", "0.0"]),
    (frustum, _with(F_OK, far=0.01), ["far", "0.01"]),
    (frustum, _with(F_OK, far=-INF), ["far", "-inf"]),
    (frustum, _with(F_OK, left=NAN), ["left", "nan"]),
    (frustum, _with(F_OK, right=INF), ["right", "inf"]),
    (frustum, _with(F_OK, bottom=-INF), ["bottom", "-inf"]),
    (frustum, _with(F_OK, top=NAN), ["top", "nan"]),
    (frustum, _with(F_OK, near=INF), ["near", "inf"]),
    (frustum, _with(F_OK, far=NAN), ["far", "nan"]),
    # ortho
    (ortho, _with(O_OK, right=-1.0), ["left", "right", "-1.0"]),
    (ortho, _with(O_OK, top=-0.5), ["bottom", "top", "-0.5"]),
    (ortho, _with(O_OK, far=-1.0), ["far", "-1.0"]),
    (ortho, _with(O_OK, far=-2.0), ["far", "-2.0"]),
    (ortho, _with(O_OK, far=INF), ["far", "inf"]),
    (ortho, _with(O_OK, near=NAN), ["near", "nan"]),
    (ortho, _with(O_OK, left=INF), ["left", "inf"]),
    # look_at
    (look_at, _with(L_OK, target=[0.0, 0.0, 5.0]), ["eye", "target", "[0, 0, 5]"]),
    (look_at, _with(L_OK, up=[0.0, 0.0, 2.0]), ["up", "[0, 0, 2]", "view=[0, 0, -5]"]),
    (look_at, _with(L_OK, up=[1e-13, 0.0, -1.0]), ["up", "1e-13"]),
    (look_at, _with(L_OK, up=[0.0, 0.0, 0.0]), ["up", "[0, 0, 0]"]),
    (look_at, _with(L_OK, eye=[NAN, 0.0, 5.0]), ["eye", "nan"]),
    (look_at, _with(L_OK, target=[0.0, INF, 0.0]), ["target", "inf"]),
    (look_at, _with(L_OK, up=[0.0, 1.0, -INF]), ["up", "-inf"]),
    (look_at, _with(L_OK, eye=[0.0, 5.0]), ["eye", "(2,)"]),
    (look_at, _with(L_OK, up=[[0.0, 1.0, 0.0]]), ["up", "(1, 3)"]),
    # model transforms
    (translate, dict(v=[1.0, 2.0]), ["v", "(2,)"]),
    (translate, dict(v=[1.0, NAN, 2.0]), ["v", "nan"]),
    (scale, dict(v=INF), ["v", "inf"]),
    (scale, dict(v=[1.0, 2.0, 3.0, 4.0]), ["v", "(4,)"]),
    (scale, dict(v=[1.0, NAN, 1.0]), ["v", "nan"]),
    (rotate, dict(angle_deg=30.0, axis=[0.0, 0.0, 0.0]), ["axis", "[0, 0, 0]"]),
    (rotate, dict(angle_deg=NAN, axis=[0.0, 0.0, 1.0]), ["angle_deg", "nan"]),
    (rotate, dict(angle_deg=30.0, axis=[0.0, INF, 1.0]), ["axis", "inf"]),
    (rotate, dict(angle_deg=30.0, axis=[0.0, 1.0]), ["axis", "(2,)"]),
    # normal matrix and upload
    (normal_matrix, dict(model_view=np.diag([0.0, 1.0, 1.0, 1.0])), ["model_view", "singular"]),
    (normal_matrix, dict(model_view=np.eye(2)), ["model_view", "(2, 2)"]),
    (normal_matrix, dict(model_view=np.full((4, 4), NAN)), ["model_view", "nan"]),
    (to_gl, dict(matrix=np.eye(4)[:, :3]), ["matrix", "(4, 3)"]),
    (to_gl, dict(matrix=np.full((4, 4), INF)), ["matrix", "inf"]),
    (to_gl, dict(matrix=np.eye(4) * 1e39), ["matrix", "float32"]),
]


@pytest.mark.parametrize(
    "func, kwargs, needles",
    INVALID,
    ids=[f"{f.__name__}-{i}" for i, (f, _, _) in enumerate(INVALID)],
)
def test_invalid_parameters_raise_value_error_naming_them(func, kwargs, needles):
    with pytest.raises(ValueError) as exc:
        func(**kwargs)
    msg = str(exc.value)
    assert msg.startswith(func.__name__ + ": ")
    for needle in needles:
        assert needle in msg, f"{needle!r} not in {msg!r}"


@pytest.mark.parametrize("value", ["1.0", b"1", None, [1.0]])
def test_non_numeric_scalar_raises_type_error_or_value_error(value):
    with pytest.raises((TypeError, ValueError)) as exc:
        perspective(value, 1.0, 0.1, 10.0)
    assert "fovy_deg" in str(exc.value)


def test_valid_edge_cases_are_accepted():
    # Mirrored windows are valid (glFrustum/glOrtho only reject equal bounds).
    assert frustum(1, -1, -1, 1, 0.1, 10)[0, 0] < 0
    assert ortho(-1, 1, 1, -1, 0, 10)[1, 1] < 0
    # ortho allows near <= 0.
    assert np.all(np.isfinite(ortho(-1, 1, -1, 1, -5, 5)))
    # Integer inputs are fine and give float64.
    assert translate([1, 2, 3]).dtype == np.float64
    assert scale(2).dtype == np.float64

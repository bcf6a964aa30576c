"""4x4 transform and projection matrices (float64 NumPy) with glm's meanings.

Right-handed world, camera looks down -z, column vectors (clip = P @ V @ M @ p),
NDC z in [-1, 1] (reverse-Z, when asked for, maps to [0, 1] with glClipControl),
counter-clockwise front faces, depth test LESS, colours linear floats in [0, 1]
until the final round(clip(c) * 255), images (H, W, 4) uint8 with row 0 at the
top. NumPy matrices are float64 in mathematical order everywhere; they are
transposed and cast to float32 in exactly one place, the uniform upload (see
`to_gl` and `to_gl_each`).

This module owns the model, view and projection matrix builders, the normal
matrix and the float32 column-major conversion for uniforms (`to_gl`).
"""

from __future__ import annotations

import math
import struct

import numpy as np

__all__ = [
    "translate",
    "scale",
    "rotate",
    "look_at",
    "frustum",
    "perspective",
    "ortho",
    "intrinsics",
    "intrinsics_of",
    "normal_matrix",
    "to_gl",
]

# |up x n| below this (with both unit length) means up gives no usable
# horizontal axis: u = normalize(up x n) would be dominated by rounding.
_PARALLEL_TOL = 1e-12
# Smallest/largest singular value ratio below which a 3x3 block counts as
# singular: its inverse would carry no correct digits in float64.
_SINGULAR_RTOL = 1e-12
_FLOAT32_MAX = float(np.finfo(np.float32).max)


# --------------------------------------------------------------------------
# Input checking. Every public function names itself and the parameter.


def _fmt_num(x: float) -> str:
    """A float as in messages: integral values without '.0' inside vectors."""
    if math.isfinite(x) and float(x).is_integer() and abs(x) < 1e16:
        return str(int(x))
    return repr(float(x))


def _fmt_vec(v: np.ndarray) -> str:
    return "[" + ", ".join(_fmt_num(float(x)) for x in np.ravel(v)) + "]"


def _scalar(func: str, name: str, value, *, allow_inf: bool = False) -> float:
    """`value` as a finite Python float (or +inf where `allow_inf`)."""
    if isinstance(value, (str, bytes)) or np.ndim(value) != 0:
        raise TypeError(f"{func}: {name} must be a real number, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise TypeError(
            f"{func}: {name} must be a real number, got {value!r}"
        ) from None
    if math.isnan(x) or (math.isinf(x) and not (allow_inf and x > 0)):
        expected = "finite or math.inf" if allow_inf else "finite"
        raise ValueError(f"{func}: {name} must be {expected}, got {x!r}")
    return x


def _array(func: str, name: str, value, shape: tuple[int, ...]) -> np.ndarray:
    """`value` as a finite float64 array of exactly `shape` (a copy)."""
    if isinstance(value, (str, bytes)):
        raise TypeError(f"{func}: {name} must be numeric, got {value!r}")
    try:
        a = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{func}: {name} must be numeric, got {value!r}") from None
    if a.shape != shape:
        raise ValueError(
            f"{func}: {name} must have shape {shape}, got shape {a.shape} "
            f"({value!r})"
        )
    if not np.isfinite(a).all():
        raise ValueError(f"{func}: {name} must be finite, got {_fmt_vec(a)}")
    return a


def _unit(v: np.ndarray) -> tuple[np.ndarray, float]:
    """(v / |v|, |v|) of a finite 3-vector; scaled by max|v_i| first so tiny vectors do not
    underflow. (Python's max and math.sqrt give NumPy's bits here, with fewer calls.)"""
    m = max(abs(x) for x in v.tolist())
    if m == 0.0:
        return v.copy(), 0.0
    w = v / m
    n = math.sqrt(float(w @ w))
    return w / n, n * m


def _check_result(func: str, m: np.ndarray) -> np.ndarray:
    # Finite inputs can still overflow (e.g. near * far beyond 1e308).
    if not np.isfinite(m).all():
        raise ValueError(f"{func}: parameters give a non-finite matrix:\n{m!r}")
    return m


# --------------------------------------------------------------------------
# Model transforms.


def translate(v) -> np.ndarray:
    """Translation by v, a 3-vector (world units), as glm.translate(I, v).

    Returns a (4, 4) float64 matrix with v in column 3.
    """
    t = _array("translate", "v", v, (3,))
    m = np.eye(4)
    m[:3, 3] = t
    return m


def scale(v) -> np.ndarray:
    """Axis-aligned scale by v (a 3-vector, or a scalar for uniform scale).

    As glm.scale(I, v). Returns a (4, 4) float64 diagonal matrix
    diag(vx, vy, vz, 1). Zero factors are allowed (the matrix is singular).
    """
    if np.ndim(v) == 0:
        s = _scalar("scale", "v", v)
        f = np.array([s, s, s])
    else:
        f = _array("scale", "v", v, (3,))
    return np.diag([f[0], f[1], f[2], 1.0])


def rotate(angle_deg, axis) -> np.ndarray:
    """Right-handed rotation by angle_deg (degrees) about axis (a 3-vector).

    The axis is normalized first; positive angles turn counter-clockwise when
    looking from the tip of the axis towards the origin. Equals
    glm.rotate(I, radians(angle_deg), axis). Returns a (4, 4) float64 matrix.
    Raises ValueError for an axis of zero length.
    """
    a = _scalar("rotate", "angle_deg", angle_deg)
    ax = _array("rotate", "axis", axis, (3,))
    k, length = _unit(ax)
    if length == 0.0:
        raise ValueError(f"rotate: axis must have nonzero length, got {_fmt_vec(ax)}")
    theta = math.radians(a)
    c, s = math.cos(theta), math.sin(theta)
    # Rodrigues: R = c I + s [k]x + (1 - c) k k^T, the same terms glm sums.
    kx = np.array(
        [
            [0.0, -k[2], k[1]],
            [k[2], 0.0, -k[0]],
            [-k[1], k[0], 0.0],
        ]
    )
    m = np.eye(4)
    m[:3, :3] = c * np.eye(3) + s * kx + (1.0 - c) * np.outer(k, k)
    return m


# --------------------------------------------------------------------------
# View transform.


def look_at(eye, target, up) -> np.ndarray:
    """World-to-eye matrix of a camera at eye looking at target (3-vectors).

    Camera frame: n = normalize(eye - target) (the camera looks down -n, i.e.
    down -z in eye space), u = normalize(up x n) (right), v = n x u (true up).
    The rows of the upper 3x3 block are u, v, n and the translation column is
    (-eye.u, -eye.v, -eye.n). Equals glm.lookAt / gluLookAt. Returns a (4, 4)
    float64 rigid transform. Raises ValueError if eye == target, up is zero or
    (nearly, |up x n| < 1e-12 |up|) parallel to the view direction.
    """
    e = _array("look_at", "eye", eye, (3,))
    t = _array("look_at", "target", target, (3,))
    up_v = _array("look_at", "up", up, (3,))
    return _look_at(e.tolist(), t.tolist(), up_v.tolist())


def look_at_finite(eye, target, up) -> np.ndarray:
    """look_at of finite 3-vectors already checked (a validated Camera's, every frame)."""
    return _look_at([float(x) for x in eye], [float(x) for x in target], [float(x) for x in up])


def _look_at(e: list[float], t: list[float], up_v: list[float]) -> np.ndarray:
    # The seed slide writes n = at - eye; with rows u, v, n that frame looks
    # down +z, behind OpenGL's projection (which keeps points with z_e < 0).
    # Angel's text and gluLookAt use n = normalize(eye - at): the camera then
    # looks down -z as the projections below expect.
    # Per frame, so in Python floats where they give NumPy's bits (differences, divisions,
    # products, the cross products) and in NumPy where they would not: the dot products and
    # the matrix-vector product (NumPy's BLAS may fuse multiply and add).
    n, dist = _unit3([a - b for a, b in zip(e, t)])
    if dist == 0.0:
        raise ValueError(
            f"look_at: eye and target must differ, got eye={_fmt_vec(np.array(e))}, "
            f"target={_fmt_vec(np.array(t))}"
        )
    up_hat, up_len = _unit3(up_v)
    if up_len == 0.0:
        raise ValueError(f"look_at: up must be nonzero, got up={_fmt_vec(np.array(up_v))}")
    u_raw = _cross3(up_hat, n)
    u, u_length = _unit3(u_raw)
    if u_length < _PARALLEL_TOL:
        raise ValueError(
            "look_at: up is parallel to the view direction "
            f"(up={_fmt_vec(np.array(up_v))}, view={_fmt_vec(np.array(t) - np.array(e))})"
        )
    v = _cross3(n, u)
    # The rotation times the eye in NumPy (its bits), negated in floats, and one array built.
    x, y, z = (np.array([u, v, n]) @ np.array(e)).tolist()
    return np.array([[*u, -x], [*v, -y], [*n, -z], [0.0, 0.0, 0.0, 1.0]])


def _dot3(w: list[float]) -> float:
    """w . w as NumPy's `w @ w` computes it (bit for bit)."""
    array = np.array(w)
    return float(array @ array)


def _unit3(v: list[float]) -> tuple[list[float], float]:
    """_unit of a finite 3-vector given as floats, the same bits."""
    m = max(abs(x) for x in v)
    if m == 0.0:
        return list(v), 0.0
    w = [x / m for x in v]
    n = math.sqrt(_dot3(w))
    return [x / n for x in w], n * m


def _cross3(a: list[float], b: list[float]) -> list[float]:
    """np.cross of two 3-vectors given as floats: term for term the same products and
    differences, so the same bits."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return [a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0]


# --------------------------------------------------------------------------
# Projections.


def _check_depth_range(func: str, near: float, far: float) -> None:
    if near <= 0.0:
        raise ValueError(f"{func}: near must be > 0, got {near!r}")
    if far <= near:
        raise ValueError(f"{func}: far must be > near ({near!r}), got {far!r}")


def _check_extent(func: str, lo_name: str, lo: float, hi_name: str, hi: float) -> None:
    if lo == hi:
        raise ValueError(
            f"{func}: {lo_name} and {hi_name} must differ, got "
            f"{lo_name}={lo!r}, {hi_name}={hi!r}"
        )


def _frustum_matrix(
    l: float, r: float, b: float, t: float, n: float, f: float, reverse_z: bool
) -> np.ndarray:
    m = np.zeros((4, 4))
    m[0, 0] = 2.0 * n / (r - l)
    m[0, 2] = (r + l) / (r - l)
    m[1, 1] = 2.0 * n / (t - b)
    m[1, 2] = (t + b) / (t - b)
    m[3, 2] = -1.0  # w_clip = -z_e: distance in front of the camera
    # Row 2 [0, 0, A, B] gives window depth d = (A z_e + B) / -z_e.
    if not reverse_z:
        # d(-n) = -1, d(-f) = +1 (the seed's P.6 final matrix).
        if math.isinf(f):
            # Limit F -> inf of -(F+N)/(F-N) and -2FN/(F-N); the finite
            # formula would evaluate inf/inf = NaN.
            m[2, 2], m[2, 3] = -1.0, -2.0 * n
        else:
            m[2, 2] = -(f + n) / (f - n)
            m[2, 3] = -2.0 * f * n / (f - n)
    else:
        # d(-n) = 1, d(-f) = 0 in the [0, 1] clip range of
        # glClipControl(GL_LOWER_LEFT, GL_ZERO_TO_ONE):
        #   (-A n + B) / n = 1 and (-A f + B) / f = 0
        #   => B = A f, A (f - n) = n => A = n / (f - n), B = n f / (f - n).
        # As f -> inf: A -> 0, B -> n, so d = n / -z_e.
        if math.isinf(f):
            m[2, 2], m[2, 3] = 0.0, n
        else:
            m[2, 2] = n / (f - n)
            m[2, 3] = n * f / (f - n)
    return m


def frustum(left, right, bottom, top, near, far, *, reverse_z: bool = False) -> np.ndarray:
    """Perspective projection of the view volume given by the near-plane window.

    left, right, bottom, top are eye-space x and y on the near plane; near and
    far are distances (> 0) in front of the camera, far may be math.inf. As
    glFrustum / glm.frustum: eye z = -near maps to NDC z -1, -far to +1. With
    reverse_z=True the depth d = z_clip / w_clip is 1 at near and 0 at far (for
    a [0, 1] clip range, glClipControl ZERO_TO_ONE; use depth test GREATER).
    Returns a (4, 4) float64 matrix.
    """
    func = "frustum"
    l = _scalar(func, "left", left)
    r = _scalar(func, "right", right)
    b = _scalar(func, "bottom", bottom)
    t = _scalar(func, "top", top)
    n = _scalar(func, "near", near)
    f = _scalar(func, "far", far, allow_inf=True)
    _check_extent(func, "left", l, "right", r)
    _check_extent(func, "bottom", b, "top", t)
    _check_depth_range(func, n, f)
    return _check_result(func, _frustum_matrix(l, r, b, t, n, f, bool(reverse_z)))


def perspective(fovy_deg, aspect, near, far, *, reverse_z: bool = False) -> np.ndarray:
    """Symmetric perspective projection, as gluPerspective / glm.perspective.

    fovy_deg is the VERTICAL field of view in degrees, in (0, 180); aspect is
    width / height (> 0); near, far as in `frustum` (far may be math.inf).
    Equals frustum(-r, r, -t, t, near, far) with t = near tan(fovy / 2),
    r = t aspect. Returns a (4, 4) float64 matrix.
    """
    # The seed's tutorial comment calls glm::perspective's first argument the
    # horizontal field of view; in OpenGL and glm it is the vertical one.
    func = "perspective"
    fovy = _scalar(func, "fovy_deg", fovy_deg)
    a = _scalar(func, "aspect", aspect)
    n = _scalar(func, "near", near)
    f = _scalar(func, "far", far, allow_inf=True)
    if not 0.0 < fovy < 180.0:
        raise ValueError(f"{func}: fovy_deg must be in (0, 180), got {fovy!r}")
    if a <= 0.0:
        raise ValueError(f"{func}: aspect must be > 0, got {a!r}")
    _check_depth_range(func, n, f)
    t = n * math.tan(math.radians(fovy) / 2.0)
    r = t * a
    return _check_result(func, _frustum_matrix(-r, r, -t, t, n, f, bool(reverse_z)))


def ortho(left, right, bottom, top, near, far, *, reverse_z: bool = False) -> np.ndarray:
    """Orthographic projection, as glOrtho / glm.ortho.

    The box [left, right] x [bottom, top] x [-far, -near] in eye space maps to
    the NDC cube; eye z = -near maps to NDC z -1 and -far to +1. near may be
    zero or negative (glOrtho allows it) but far must be finite and > near.
    With reverse_z=True, depth is 1 at near and 0 at far in [0, 1].
    Returns a (4, 4) float64 matrix.
    """
    func = "ortho"
    l = _scalar(func, "left", left)
    r = _scalar(func, "right", right)
    b = _scalar(func, "bottom", bottom)
    t = _scalar(func, "top", top)
    n = _scalar(func, "near", near)
    # No infinite far plane for ortho: depth is affine in z_e, so every
    # finite point would map to the near end.
    f = _scalar(func, "far", far)
    _check_extent(func, "left", l, "right", r)
    _check_extent(func, "bottom", b, "top", t)
    if f <= n:
        raise ValueError(f"{func}: far must be > near ({n!r}), got {f!r}")
    m = np.eye(4)
    m[0, 0] = 2.0 / (r - l)
    m[0, 3] = -(r + l) / (r - l)
    m[1, 1] = 2.0 / (t - b)
    m[1, 3] = -(t + b) / (t - b)
    if not reverse_z:
        m[2, 2] = -2.0 / (f - n)
        m[2, 3] = -(f + n) / (f - n)
    else:
        # d = A z_e + B with d(-n) = 1, d(-f) = 0 => A = 1/(f-n), B = f/(f-n).
        m[2, 2] = 1.0 / (f - n)
        m[2, 3] = f / (f - n)
    return _check_result(func, m)


def intrinsics(fx, fy, cx, cy, width, height, near, far, *, reverse_z: bool = False) -> np.ndarray:
    """Perspective projection of a pinhole camera given by OpenCV's intrinsics K, for a
    width x height image.

    fx, fy are focal lengths and (cx, cy) the principal point, all in pixels, in OpenCV's
    convention: pixel centres at integer coordinates (pixel (0, 0) covers [-0.5, 0.5]^2), x to
    the right, y DOWN, camera looking down +z, so a camera-space point (X, Y, Z) lands at
    u = fx X / Z + cx, v = fy Y / Z + cy. The OpenGL eye frame of this module has y up and looks
    down -z (X = x_e, Y = -y_e, Z = -z_e), and GL's pixel i spans [i, i + 1] with rows counted
    from the bottom, so window x = u + 0.5 and window y = height - (v + 0.5). That is
    frustum(l, r, b, t, near, far) with l = -near (cx + 0.5) / fx, r = near (width - cx - 0.5)
    / fx, t = near (cy + 0.5) / fy, b = -near (height - cy - 0.5) / fy; the x and y rows are
    written here without the round trip through the near plane. near, far and reverse_z as in
    `frustum` (far may be math.inf). Returns a (4, 4) float64 matrix.
    """
    func = "intrinsics"
    fx_, fy_ = _scalar(func, "fx", fx), _scalar(func, "fy", fy)
    cx_, cy_ = _scalar(func, "cx", cx), _scalar(func, "cy", cy)
    w, h = _scalar(func, "width", width), _scalar(func, "height", height)
    n = _scalar(func, "near", near)
    f = _scalar(func, "far", far, allow_inf=True)
    for name, value in (("fx", fx_), ("fy", fy_), ("width", w), ("height", h)):
        if value <= 0.0:
            raise ValueError(f"{func}: {name} must be > 0, got {value!r}")
    _check_depth_range(func, n, f)
    m = _frustum_matrix(-1.0, 1.0, -1.0, 1.0, n, f, bool(reverse_z))   # the depth rows
    # x_ndc = 2 (u + 0.5) / w - 1 and y_ndc = 1 - 2 (v + 0.5) / h, times w_clip = -z_e.
    m[0, 0] = 2.0 * fx_ / w
    m[0, 2] = (w - 2.0 * cx_ - 1.0) / w
    m[1, 1] = 2.0 * fy_ / h
    m[1, 2] = (2.0 * cy_ + 1.0 - h) / h
    return _check_result(func, m)


def intrinsics_of(projection, width: int, height: int) -> np.ndarray | None:
    """OpenCV's 3x3 K (pixels; pixel centres at integers, y down) of a perspective projection
    matrix (from `perspective`, `frustum` or `intrinsics`) for a width x height image: the
    inverse of `intrinsics`. None for an orthographic projection (it has no focal length)."""
    P = _array("intrinsics_of", "projection", projection, (4, 4))
    if P[3, 2] != -1.0 or P[3, 3] != 0.0:
        return None
    fx, fy = P[0, 0] * width / 2.0, P[1, 1] * height / 2.0
    cx = (width * (1.0 - P[0, 2]) - 1.0) / 2.0
    cy = (height * (1.0 + P[1, 2]) - 1.0) / 2.0
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


# --------------------------------------------------------------------------
# Derived matrices and upload.


def normal_matrix(model_view) -> np.ndarray:
    """(3, 3) float64 inverse transpose of the upper-left 3x3 of model_view.

    model_view is (4, 4) (or already (3, 3)). Normals transformed by it stay
    perpendicular to surfaces under non-uniform scale; renormalize after use.
    Raises ValueError if the block is singular (smallest / largest singular
    value < 1e-12).
    """
    func = "normal_matrix"
    if np.shape(model_view) == (3, 3):
        a = _array(func, "model_view", model_view, (3, 3))
    else:
        a = _array(func, "model_view", model_view, (4, 4))[:3, :3]
    sv = np.linalg.svd(a, compute_uv=False)
    if sv[0] == 0.0 or sv[-1] < _SINGULAR_RTOL * sv[0]:
        raise ValueError(
            f"{func}: upper-left 3x3 of model_view is singular "
            f"(singular values {_fmt_vec(sv)}), got\n{a!r}"
        )
    return np.linalg.inv(a).T


try:
    # The gufunc np.linalg.inv calls after its checks and error state: the same LAPACK routine,
    # so the same bits (tests/test_frame_caches.py checks), at a third of its cost after a frame's
    # wait. Private to NumPy, so the public function stands in where it is missing.
    from numpy.linalg import _umath_linalg as _linalg_gufuncs
except ImportError:                                  # pragma: no cover - a NumPy without it
    _linalg_gufuncs = None


def inverse_regular(a: np.ndarray) -> np.ndarray:
    """np.linalg.inv of a float64 square matrix known to be far from singular (a per-frame
    normal matrix): nothing to check, so the gufunc alone."""
    if _linalg_gufuncs is None:
        return np.linalg.inv(a)
    return _linalg_gufuncs.inv(a, signature="d->d")


def clip_to_window(clip, width: int, height: int) -> np.ndarray:
    """(..., 2) window x, y from (..., 4) clip coordinates with w > 0: GL's viewport transform of
    a width x height viewport at the origin (origin bottom-left, pixel i spans [i, i + 1]).
    Computed in the dtype of `clip` (float32 input gives the GPU's float32 arithmetic)."""
    clip = np.asarray(clip)
    half = np.array([0.5 * width, 0.5 * height], dtype=clip.dtype)
    return (clip[..., :2] / clip[..., 3:4] + clip.dtype.type(1.0)) * half


def to_gl_each(matrices: list) -> list[bytes]:
    """[to_gl(m) for m in matrices], the same bytes, in one range test and one float32
    conversion (a new camera uploads three or four matrices per draw). Python floats and
    struct's float32 (C's double -> float cast, as NumPy's astype): each kind of NumPy call
    costs tens of us the first time after a frame's wait."""
    if not matrices:
        return []
    if all(type(m) is np.ndarray and m.dtype == np.float64 and m.shape in ((4, 4), (3, 3)) for m in matrices):
        columns = [value for m in matrices for column in m.T.tolist() for value in column]   # column-major
        if all(map(_FLOAT32_MAX.__ge__, map(abs, columns))):       # False for a NaN
            data, start, each = struct.pack(f"{len(columns)}f", *columns), 0, []
            for m in matrices:
                each.append(data[start:start + 4 * m.size])
                start += 4 * m.size
            return each
    return [to_gl(m) for m in matrices]          # raises to_gl's error for the one that fails


def to_gl(matrix) -> bytes:
    """Bytes for ModernGL's uniform.write: float32, column-major (GLSL order).

    matrix is a (4, 4) or (3, 3) array in mathematical order (p' = M @ p).
    This and to_gl_each (several at once) are the only places a matrix is transposed and cast
    to float32.
    """
    func = "to_gl"
    if type(matrix) is np.ndarray and matrix.dtype == np.float64 and matrix.shape in ((4, 4), (3, 3)):
        # The per-frame path: one range test stands for the checks below (NaN fails it too).
        if float(np.abs(matrix).max()) <= _FLOAT32_MAX:
            return np.ascontiguousarray(matrix.T, dtype=np.float32).tobytes()
    shape = np.shape(matrix)
    if shape not in ((4, 4), (3, 3)):
        raise ValueError(f"{func}: matrix must have shape (4, 4) or (3, 3), got shape {shape}")
    m = _array(func, "matrix", matrix, shape)
    if np.any(np.abs(m) > np.finfo(np.float32).max):
        raise ValueError(f"{func}: matrix has entries beyond float32 range, got\n{m!r}")
    return np.ascontiguousarray(m.T, dtype=np.float32).tobytes()

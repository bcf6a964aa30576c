"""Bicubic Bezier curves and patches: basis, evaluation, derivatives, normals, subdivision.

Also owns the .bpt patch file format (load_bpt, write_bpt) and the built-in Utah teapot.
Everything is float64 NumPy, vectorized over patches and parameters (no Python loop over
patches or parameter values). Tessellation into triangles lives in renderer/tessellate.py.

Conventions: a patch is P of shape (4, 4, 3); P[i, j] is the control point of
b_i(u) b_j(v), so p(u, v) = sum_ij b_i(u) b_j(v) P[i, j] = u^T M_B P M_B^T v, with
u, v in [0, 1]. Normals are n = normalize(p_u x p_v). In a .bpt file the 16 points of a
patch are listed with u running fastest (the glMap2 / Newell order): point k of a patch is
P[k % 4, k // 4]. With that reading the classic teapot data has p_u x p_v pointing outwards.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from renderer import limits
from renderer.errors import SceneError
from renderer.resources import teapot_path

#: The cubic Bezier basis matrix: b(u) = M_B^T [1, u, u^2, u^3].
M_B = np.array(
    [[1.0, 0.0, 0.0, 0.0],
     [-3.0, 3.0, 0.0, 0.0],
     [3.0, -6.0, 3.0, 0.0],
     [-1.0, 3.0, -3.0, 1.0]],
    dtype=np.float64,
)

# Relative size (to the squared control-net extent) under which |p_u x p_v| counts as zero.
# At a collapsed edge the cross product is rounding noise (~1e-16 L^2); one step inside a
# 4096-segment grid it is still ~1e-4 L^2, so the threshold separates the two cleanly.
_DEGENERATE_REL = 1e-11


def _as_params(t, name: str) -> np.ndarray:
    t = np.asarray(t, dtype=np.float64)
    if t.ndim > 1:
        raise ValueError(f"{name}: must be a scalar or 1-D array, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{name}: must be finite, got {t}")
    return np.atleast_1d(t)


def bernstein(u, derivative: int = 0) -> np.ndarray:
    """Cubic Bernstein basis b(u) = M_B^T [1, u, u^2, u^3] or its first/second derivative.

    u: scalar or array of any shape, float. Returns shape u.shape + (4,), float64.
    """
    u = np.asarray(u, dtype=np.float64)
    one = np.ones_like(u)
    zero = np.zeros_like(u)
    if derivative == 0:
        powers = np.stack([one, u, u * u, u * u * u], axis=-1)
    elif derivative == 1:
        powers = np.stack([zero, one, 2.0 * u, 3.0 * u * u], axis=-1)
    elif derivative == 2:
        powers = np.stack([zero, zero, 2.0 * one, 6.0 * u], axis=-1)
    else:
        raise ValueError(f"derivative: must be 0, 1 or 2, got {derivative!r}")
    return powers @ M_B


def _check_curves(P) -> np.ndarray:
    P = np.asarray(P, dtype=np.float64)
    if P.ndim < 2 or P.shape[-2:] != (4, 3):
        raise ValueError(f"P: curves must have shape (..., 4, 3), got {P.shape}")
    return P


def _check_patches(P) -> np.ndarray:
    P = np.asarray(P, dtype=np.float64)
    if P.ndim != 4 or P.shape[1:] != (4, 4, 3):
        raise ValueError(f"P: patches must have shape (N, 4, 4, 3), got {P.shape}")
    return P


def curve_points(P, u, derivative: int = 0) -> np.ndarray:
    """Points (or first/second derivatives) of cubic Bezier curves.

    P: (..., 4, 3) control points. u: scalar or (M,) parameters in [0, 1].
    Returns (..., M, 3) float64: sum_k b_k^(derivative)(u) P[..., k, :].
    """
    P = _check_curves(P)
    b = bernstein(_as_params(u, "u"), derivative)  # (M, 4)
    return np.einsum("mk,...kc->...mc", b, P)


@dataclass(frozen=True, eq=False)   # arrays: compared by identity
class PatchEval:
    """Patch evaluation on a grid: each array (N, len(u), len(v), 3) float64, or None."""

    p: np.ndarray
    pu: np.ndarray | None = None
    pv: np.ndarray | None = None
    puu: np.ndarray | None = None
    puv: np.ndarray | None = None
    pvv: np.ndarray | None = None


def patch_points(P, u, v, derivatives: bool = False, second: bool = False) -> PatchEval:
    """Evaluate all patches on the grid u x v in the matrix form u^T M_B P M_B^T v.

    P: (N, 4, 4, 3). u: (A,), v: (B,) parameters in [0, 1]. derivatives: also p_u, p_v;
    second: also p_uu, p_uv, p_vv. Returns PatchEval with arrays (N, A, B, 3) float64.
    """
    P = _check_patches(P)
    u = _as_params(u, "u")
    v = _as_params(v, "v")
    bu = [bernstein(u, k) for k in range(3 if second else 2 if derivatives else 1)]
    bv = [bernstein(v, k) for k in range(3 if second else 2 if derivatives else 1)]
    # Contract over i first (one (A, 4) x (4, 4*3) product per patch), then over j.
    rows = [np.einsum("ai,nijc->najc", b, P) for b in bu]

    def grid(du: int, dv: int) -> np.ndarray:
        return np.einsum("najc,bj->nabc", rows[du], bv[dv])

    p = grid(0, 0)
    if not (derivatives or second):
        return PatchEval(p)
    pu, pv = grid(1, 0), grid(0, 1)
    if not second:
        return PatchEval(p, pu, pv)
    return PatchEval(p, pu, pv, grid(2, 0), grid(1, 1), grid(0, 2))


def patch_eval(P, patch_index, u, v, order: int = 1) -> tuple[np.ndarray, ...]:
    """Evaluate patches at scattered parameters: point k is patch patch_index[k] at (u[k], v[k]).

    P: (N, 4, 4, 3); patch_index: (K,) int; u, v: (K,) in [0, 1]. order 0 returns (p,),
    1 returns (p, p_u, p_v), 2 returns (p, p_u, p_v, p_uu, p_uv, p_vv); each (K, 3) float64.
    """
    P = _check_patches(P)
    idx = np.asarray(patch_index, dtype=np.intp).ravel()
    u = np.asarray(u, dtype=np.float64).ravel()
    v = np.asarray(v, dtype=np.float64).ravel()
    if not (idx.shape == u.shape == v.shape):
        raise ValueError(
            f"patch_index, u, v: must have the same length, got {idx.shape}, {u.shape}, {v.shape}")
    if order not in (0, 1, 2):
        raise ValueError(f"order: must be 0, 1 or 2, got {order!r}")
    if idx.size and (idx.min() < 0 or idx.max() >= P.shape[0]):
        raise ValueError(f"patch_index: must be in [0, {P.shape[0]}), got range "
                         f"[{idx.min()}, {idx.max()}]")
    bu = [bernstein(u, k) for k in range(order + 1)]
    bv = [bernstein(v, k) for k in range(order + 1)]
    Pk = P[idx]  # (K, 4, 4, 3)
    rows = [np.einsum("ki,kijc->kjc", b, Pk) for b in bu]

    def ev(du: int, dv: int) -> np.ndarray:
        return np.einsum("kjc,kj->kc", rows[du], bv[dv])

    out = [ev(0, 0)]
    if order >= 1:
        out += [ev(1, 0), ev(0, 1)]
    if order >= 2:
        out += [ev(2, 0), ev(1, 1), ev(0, 2)]
    return tuple(out)


def patch_scale(P) -> np.ndarray:
    """Extent of each control net (bounding-box diagonal), (N,) float64; 1.0 where zero."""
    P = _check_patches(P)
    flat = P.reshape(P.shape[0], 16, 3)
    ext = np.linalg.norm(flat.max(axis=1) - flat.min(axis=1), axis=1)
    return np.where(ext > 0.0, ext, 1.0)


def _normalize(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    length = row_lengths(n)
    safe = np.where(length > 0.0, length, 1.0)
    return n / safe[..., None], length


# Row-wise cross products and lengths of (K, 3) arrays, written out: the same operations in the
# same order as np.cross and np.linalg.norm(axis=-1), so the same bits, at a fraction of their
# cost on the vertex counts a tessellation has (tests/test_tessellate.py compares them).
def row_cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def row_lengths(x: np.ndarray) -> np.ndarray:
    x0, x1, x2 = x[..., 0], x[..., 1], x[..., 2]
    return np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)


def scattered_normals(P, patch_index, u, v, pu=None, pv=None) -> np.ndarray:
    """Unit normals normalize(p_u x p_v) at scattered parameters, with the degenerate rule.

    P: (N, 4, 4, 3); patch_index, u, v: (K,). pu, pv: optional precomputed (K, 3)
    partials. Where p_u x p_v vanishes (a collapsed edge, e.g. the teapot's lid top and
    bottom centre) the limit of the normal approached from inside the patch is used: the
    first-order term of p_u x p_v along the direction d = (0.5, 0.5) - (u, v) towards the
    patch centre, (p_uu d_u + p_uv d_v) x p_v + p_u x (p_uv d_u + p_vv d_v). If that also
    vanishes, the normal at successively larger steps towards the centre is used; a patch
    that is degenerate everywhere gets +z. Never NaN, never zero. Returns (K, 3) float64.
    """
    P = _check_patches(P)
    idx = np.asarray(patch_index, dtype=np.intp).ravel()
    u = np.asarray(u, dtype=np.float64).ravel()
    v = np.asarray(v, dtype=np.float64).ravel()
    if pu is None or pv is None:
        _, pu, pv = patch_eval(P, idx, u, v, order=1)
    n, length = _normalize(row_cross(pu, pv))
    thresh = _DEGENERATE_REL * patch_scale(P)[idx] ** 2
    bad = np.flatnonzero(length <= thresh)
    if bad.size == 0:
        return n
    bi, bu, bv = idx[bad], u[bad], v[bad]
    _, qu, qv, quu, quv, qvv = patch_eval(P, bi, bu, bv, order=2)
    du = (0.5 - bu)[:, None]
    dv = (0.5 - bv)[:, None]
    limit = row_cross(quu * du + quv * dv, qv) + row_cross(qu, quv * du + qvv * dv)
    ln, llen = _normalize(limit)
    # The first-order term is of size |d| |second derivatives| |first derivatives|.
    ok = llen > thresh[bad]
    n[bad[ok]] = ln[ok]
    still = bad[~ok]
    for step in (1e-6, 1e-4, 1e-2, 0.25, 0.5):
        if still.size == 0:
            break
        su = u[still] + step * (0.5 - u[still])
        sv = v[still] + step * (0.5 - v[still])
        _, su_, sv_ = patch_eval(P, idx[still], su, sv, order=1)
        sn, slen = _normalize(row_cross(su_, sv_))
        ok = slen > thresh[still]
        n[still[ok]] = sn[ok]
        still = still[~ok]
    if still.size:
        n[still] = (0.0, 0.0, 1.0)
    return n


def patch_normals(P, u, v) -> np.ndarray:
    """Unit normals of all patches on the grid u x v, with the degenerate-point rule.

    P: (N, 4, 4, 3); u: (A,), v: (B,). Returns (N, A, B, 3) float64, never NaN or zero;
    see scattered_normals for the rule at points where p_u x p_v = 0.
    """
    P = _check_patches(P)
    u = _as_params(u, "u")
    v = _as_params(v, "v")
    ev = patch_points(P, u, v, derivatives=True)
    N, A, B = P.shape[0], u.size, v.size
    idx = np.repeat(np.arange(N), A * B)
    uu = np.tile(np.repeat(u, B), N)
    vv = np.tile(v, N * A)
    n = scattered_normals(P, idx, uu, vv, ev.pu.reshape(-1, 3), ev.pv.reshape(-1, 3))
    return n.reshape(N, A, B, 3)


def split_curve(P, t: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """de Casteljau split of cubic curves at t (the seed's divide_curve, for any t).

    P: (..., 4, 3). Returns (left, right), each (..., 4, 3) float64: left(s) = P(t s),
    right(s) = P(t + (1 - t) s).
    """
    P = _check_curves(P)
    t = float(t)
    if not (0.0 < t < 1.0):
        raise ValueError(f"t: must be in (0, 1), got {t}")
    p0, p1, p2, p3 = P[..., 0, :], P[..., 1, :], P[..., 2, :], P[..., 3, :]
    s = 1.0 - t
    a = s * p0 + t * p1
    b = s * p1 + t * p2
    c = s * p2 + t * p3
    d = s * a + t * b
    e = s * b + t * c
    f = s * d + t * e
    left = np.stack([p0, a, d, f], axis=-2)
    right = np.stack([f, e, c, p3], axis=-2)
    return left, right


def split_patch(P) -> np.ndarray:
    """Split every patch into four at u = v = 1/2 (the seed's divide_patch, one level).

    P: (N, 4, 4, 3). Returns (N, 2, 2, 4, 4, 3) float64: sub[n, a, b] covers
    u in [a/2, (a+1)/2], v in [b/2, (b+1)/2], i.e. sub[n, a, b](s, t) = P[n]((a+s)/2, (b+t)/2).
    As in the seed: divide the curves along one direction, transpose, divide again.
    """
    P = _check_patches(P)
    # Rows P[n, i, :] are curves in v: halve them in v ...
    v_lo, v_hi = split_curve(P)                      # (N, 4, 4, 3) each, v halves
    halves = np.stack([v_lo, v_hi], axis=1)          # (N, 2[b], 4[i], 4[j], 3)
    # ... transpose so that the columns (curves in u) become rows, and halve those in u.
    u_lo, u_hi = split_curve(halves.swapaxes(2, 3))  # (N, 2[b], 4[j], 4[i], 3)
    quads = np.stack([u_lo, u_hi], axis=1)           # (N, 2[a], 2[b], 4[j], 4[i], 3)
    return np.ascontiguousarray(quads.swapaxes(3, 4))


# ----------------------------------------------------------------------------- .bpt files

def _bpt_error(path, line_no: int, message: str) -> SceneError:
    from .inputs import show_path

    return SceneError(f"{show_path(path)}:{line_no}: {message}")


# Second / first singular value of a patch's centred control points below which the 16
# points lie on one line (or one point): the patch has no area in float32 and tessellates
# to no triangles. float32 keeps 24 bits, so 2^-20 leaves a margin of 16 ulps.
_FLAT_REL = 2.0 ** -20


def _words(fields: list[str]) -> str:
    """A line for a message: quoted when it is a few short numbers, else only its word count.

    A .bpt path can name any file, and that file's text has no place in a message."""
    def numeric(word: str) -> bool:
        try:
            float(word)
        except ValueError:
            return False
        return len(word) <= 24

    if 0 < len(fields) <= 3 and all(numeric(w) for w in fields):
        return repr(" ".join(fields))
    return f"a line of {len(fields)} word{'s' if len(fields) != 1 else ''}"


def _bpt_points(path: Path, lines: list, count: int, coord_max: float) -> np.ndarray:
    """(count, 16, 3) control points of the patch lines after the count. The whole file is
    converted at once (a cold start reads the teapot's 512 points); a file that fails is walked
    line by line, which names the first bad line."""
    points = [lines[2 + 17 * p + k][1] for p in range(count) for k in range(16)]
    if (all(lines[1 + 17 * p][1] == ["3", "3"] for p in range(count))
            and all(len(fields) == 3 for fields in points)):
        try:
            out = np.array([float(f) for fields in points for f in fields]).reshape(count, 16, 3)
        except ValueError:
            out = None
        if out is not None and np.isfinite(out).all() and not np.abs(out).max() > coord_max:
            return out
    out = np.empty((count, 16, 3), dtype=np.float64)
    for p in range(count):
        no, fields = lines[1 + 17 * p]
        if fields != ["3", "3"]:
            raise _bpt_error(path, no, f"patch {p}: degrees must be '3 3' (bicubic), "
                                       f"got {_words(fields)}")
        for k in range(16):
            no, fields = lines[2 + 17 * p + k]
            if len(fields) != 3:
                raise _bpt_error(path, no, f"patch {p} point {k}: expected 3 numbers "
                                           f"'x y z', got {_words(fields)}")
            try:
                xyz = [float(f) for f in fields]
            except ValueError:
                raise _bpt_error(path, no, f"patch {p} point {k}: non-numeric value") from None
            if not all(np.isfinite(xyz)):
                raise _bpt_error(path, no, f"patch {p} point {k}: non-finite value")
            if max(abs(x) for x in xyz) > coord_max:
                raise _bpt_error(path, no, f"patch {p} point {k}: coordinates must be within "
                                           f"+-{coord_max:g} (the float32 range the GPU carries), "
                                           f"got {max(abs(x) for x in xyz):.3g}")
            out[p, k] = xyz
    return out                        # (reached only if the walk finds nothing the bulk refused)


def load_bpt(path) -> np.ndarray:
    """Read a .bpt Bezier patch file: a patch count, then per patch "3 3" and 16 "x y z" lines.

    Blank lines are ignored. Point k of a patch becomes P[k % 4, k // 4] (u runs fastest).
    Returns (N, 4, 4, 3) float64. Raises SceneError (a ValueError) naming the file and
    line for a file that is not a regular file, a wrong count, non-numeric values, values
    beyond +-ranges.COORD_MAX, degrees other than "3 3", or a patch whose control points all
    lie on one line (no area). Messages never quote the file's text.
    """
    from .inputs import read_regular, show_path
    from .ranges import COORD_MAX, SIZE_MIN

    path = Path(path)
    data = read_regular(path, show_path(path), named=True,
                        limit=(limits.MAX_BPT_FILE_BYTES, "Bezier patch", "MAX_BPT_FILE_BYTES"))
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise SceneError(f"{show_path(path)}: not a text file (byte {exc.start} is not UTF-8)") from None
    lines = [(no, ln.split()) for no, ln in enumerate(text.splitlines(), start=1) if ln.strip()]
    if not lines:
        raise SceneError(f"{show_path(path)}: empty Bezier patch file (expected a patch count)")
    no, fields = lines[0]
    if len(fields) != 1:
        raise _bpt_error(path, no, f"not a .bpt file: expected one patch count, got {_words(fields)}")
    try:
        count = int(fields[0])
    except ValueError:
        raise _bpt_error(path, no, "not a .bpt file: the patch count is not an integer") from None
    if count < 1:
        raise _bpt_error(path, no, f"patch count must be >= 1, got {count}")
    needed = 1 + 17 * count
    if len(lines) < needed:
        patch, within = divmod(len(lines) - 1, 17)
        raise _bpt_error(path, lines[-1][0],
                         f"file ends inside patch {patch} ({max(within - 1, 0)} of 16 points "
                         f"read); the header declares {count} patches")
    if len(lines) > needed:
        raise _bpt_error(path, lines[needed][0],
                         f"unexpected data after the {count} declared patches")
    out = _bpt_points(path, lines, count, COORD_MAX)
    # The patch's width (second singular value of its centred points) must survive float32:
    # against its own length and position (24-bit mantissa) and against underflow (SIZE_MIN).
    centred = out - out.mean(axis=1, keepdims=True)
    sv = np.linalg.svd(centred, compute_uv=False)           # (count, 3), descending
    reach = np.maximum(sv[:, 0], np.abs(out).max(axis=(1, 2)))
    flat = ~((sv[:, 1] > _FLAT_REL * reach) & (sv[:, 1] >= SIZE_MIN))
    if flat.any():
        p = int(np.flatnonzero(flat)[0])
        raise _bpt_error(path, lines[1 + 17 * p][0],
                         f"patch {p}: its 16 control points lie on one line or one point (width "
                         f"{sv[p, 1]:.3g} for extent {reach[p]:.3g} in float32), so it has no area")
    # Point k = 4 j + i holds P[i, j]: u (index i) runs fastest.
    return np.ascontiguousarray(out.reshape(count, 4, 4, 3).swapaxes(1, 2))


def write_bpt(path, patches) -> None:
    """Write patches (N, 4, 4, 3) to a .bpt file that load_bpt reads back bit for bit."""
    P = _check_patches(patches)
    if P.shape[0] < 1:
        raise ValueError("patches: must contain at least one patch, got 0")
    if not np.all(np.isfinite(P)):
        raise ValueError("patches: must be finite")
    lines = [str(P.shape[0])]
    for patch in P.swapaxes(1, 2).reshape(-1, 16, 3):
        lines.append("3 3")
        # repr() of a Python float is the shortest string that parses back to it exactly.
        lines.extend(" ".join(repr(float(c)) for c in point) for point in patch)
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def teapot_patches() -> np.ndarray:
    """Newell's Utah teapot: 32 bicubic patches, (32, 4, 4, 3) float64, z up, spout at +x.

    Read from scenes/teapot.bpt (the classic data: 306 indexed control points, 290
    distinct among the 302 the patches use); p_u x p_v points out of the teapot.
    """
    return load_bpt(teapot_path())

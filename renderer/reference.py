"""The NumPy reference renderer: the GPU pipeline of gl.py re-done in float64.

Owns clipping, viewport, sub-pixel snapping, rasterization with llvmpipe's fill rule,
the depth test in the GPU's depth formats (24-bit UNORM, or float32 for reverse-Z),
perspective-correct interpolation, 8-bit output and blending, and the silhouette edge mask.
Geometry is float64 up to the window depth. Lighting only through renderer.shading.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import limits
from .frame import Frame, linear_depth_from
from .masks import dilate3x3, label_changes
from .outputs import attachments, resolve as outputs_of
from .prepare import DrawItem, PreparedFrame
from . import sampling
from .environment import integrate
from .shading import (dot3, light_vector, output_color, pbr_alpha, pbr_surface, perturbed_normal, safe_normalize, shade,
                      shade_parts, shade_pbr, to_unorm8, view_vectors)
from .shadows import Visibility
from .transforms import clip_to_window

GL_RENDERER = "reference (NumPy float64)"

# llvmpipe snaps window positions to 1/2^FIXED_ORDER of a pixel (FIXED_ORDER = 8) before
# it evaluates its integer edge functions; coverage only matches when we snap the same way.
SUBPIXEL_BITS = 8
SUBPIXEL = 1 << SUBPIXEL_BITS

# gl.py's depth renderbuffers: GL_DEPTH_COMPONENT24 (standard) and GL_DEPTH_COMPONENT32F (reverse-Z).
D24_BITS = 24
D24_MAX = (1 << D24_BITS) - 1          # the UNORM value of depth 1.0, the standard clear value

# Two opaque fragments of different triangles whose stored depths are this close (D24 steps, or
# float32 ulps for reverse-Z) are a depth tie: the GPU interpolates depth in float32 and may
# order them either way (coplanar, opposite-facing quads of a coarse teapot), so such pixels
# join the comparison's exclusion mask. Measured: such ties are exact (0 steps) in the
# reference, and the GPU's depth is within one step of the reference's.
DEPTH_TIE_STEPS = 2

# Coverage ties: a pixel centre this close (in pixels) to an edge across which the shading jumps
# (flat shading, vertices split at creases and seams) may be covered by either triangle on the
# GPU. Both sides snap vertices to 1/SUBPIXEL of a pixel, but the GPU's float32 window position
# can round to the neighbouring step, which moves the edge by up to sqrt(2) / (2 SUBPIXEL)
# (0.0028 px) near that vertex; two steps leave a margin.
COVERAGE_TIE_PX = 2.0 / SUBPIXEL

# Nearest-filter ties: a texel coordinate u * size within this many float32 ulps of the texture's
# largest |u| (times size) of an integer may fall in either texel on the GPU, which interpolates
# uv in float32 (the reference in float64).
TEXEL_TIE_ULPS = 16

# Pixels tested per vectorized rasterization chunk (bounds the temporary arrays).
_CHUNK_PIXELS = 1 << 20

# Edge-mask sampling step along a silhouette segment, in pixels (< 1 so no pixel is skipped).
_EDGE_STEP = 0.25


# --- clip space -----------------------------------------------------------------------------------
def clip_coordinates(draw: DrawItem) -> np.ndarray:
    """(V, 4) float64 clip coordinates: draw.mvp @ [p, 1], the float32 positions cast to float64."""
    p = draw.mesh.positions.astype(np.float64)
    return np.hstack([p, np.ones((len(p), 1))]) @ draw.mvp.T


def clip_planes(reverse_z: bool) -> np.ndarray:
    """(6, 4) planes h with h . c >= 0 inside the view volume (GL's -w <= x, y <= w, and z).

    For reverse_z the depth range is glClipControl's ZERO_TO_ONE: 0 <= z <= w.
    """
    near = [0.0, 0.0, 1.0, 0.0] if reverse_z else [0.0, 0.0, 1.0, 1.0]
    return np.array([[1.0, 0.0, 0.0, 1.0], [-1.0, 0.0, 0.0, 1.0],
                     [0.0, 1.0, 0.0, 1.0], [0.0, -1.0, 0.0, 1.0],
                     near, [0.0, 0.0, -1.0, 1.0]])


def clip_polygon(polygon: np.ndarray, planes: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman clipping of an (n, 4) clip-space polygon against each plane in turn.

    Returns the (m, 4) clipped polygon (m may be 0). GL clips in homogeneous clip space, so
    the part of a triangle behind the eye (w <= 0) can never reach the rasterizer.
    """
    for plane in planes:
        if len(polygon) == 0:
            break
        d = polygon @ plane
        out = []
        for i in range(len(polygon)):
            j = (i + 1) % len(polygon)
            if d[i] >= 0.0:
                out.append(polygon[i])
            if (d[i] >= 0.0) != (d[j] >= 0.0):
                t = d[i] / (d[i] - d[j])
                out.append(polygon[i] + t * (polygon[j] - polygon[i]))
        polygon = np.array(out).reshape(-1, 4)
    return polygon


def snap(window: np.ndarray) -> np.ndarray:
    """Window coordinates to llvmpipe's fixed point: round((x - 0.5) * 256), ties to even (SSE cvtps).

    Subtracting the pixel-centre offset first puts pixel i's centre at the integer i * 256.
    """
    return np.rint((window - 0.5) * SUBPIXEL).astype(np.int64)


# --- rasterization --------------------------------------------------------------------------------
def _next_pow2(n: np.ndarray) -> np.ndarray:
    return np.left_shift(1, np.ceil(np.log2(np.maximum(n, 1))).astype(np.int64))


def rasterize(X: np.ndarray, Y: np.ndarray, width: int, height: int):
    """Pixels whose centres a set of snapped triangles cover, by integer edge functions.

    X, Y: (N, 3) int64 fixed-point vertex coordinates from `snap`, counter-clockwise in GL's
    y-up window space (positive area). Fill rule (llvmpipe's for framebuffer objects, measured:
    "top-left" in the returned image, whose row 0 is GL's top): a centre exactly on an edge is
    inside only when the edge is a left edge (going down in GL's y-up window) or a horizontal
    edge with the interior above it in GL's window (the image's top edge), so a pixel on an
    edge shared by two triangles is drawn exactly once.
    Returns (tri, x, y): (F,) int64 triangle index and pixel column / GL row of each fragment.
    """
    X = np.asarray(X, dtype=np.int64)
    Y = np.asarray(Y, dtype=np.int64)
    # Bounding box of covered centres: centre i is at i * SUBPIXEL.
    x0 = np.maximum(-(-X.min(axis=1) // SUBPIXEL), 0)
    x1 = np.minimum(X.max(axis=1) // SUBPIXEL, width - 1)
    y0 = np.maximum(-(-Y.min(axis=1) // SUBPIXEL), 0)
    y1 = np.minimum(Y.max(axis=1) // SUBPIXEL, height - 1)
    live = np.flatnonzero((x1 >= x0) & (y1 >= y0))
    if live.size == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty
    # Edge k goes from vertex k to k+1 (interior on its left); a left edge (dy < 0) or an edge
    # with the interior above it (dy == 0, dx > 0) gets a bias of 1 so that E == 0 passes.
    dx = np.roll(X, -1, axis=1) - X
    dy = np.roll(Y, -1, axis=1) - Y
    bias = ((dy < 0) | ((dy == 0) & (dx > 0))).astype(np.int64)
    bw = _next_pow2(x1[live] - x0[live] + 1)
    bh = _next_pow2(y1[live] - y0[live] + 1)
    tris, xs, ys = [], [], []
    # Bucket triangles by bounding-box size class so each chunk is one dense (n, bh, bw) array.
    classes = bw * (1 << 32) + bh
    order = np.argsort(classes, kind="stable")
    bounds = np.flatnonzero(np.diff(classes[order])) + 1
    for group in np.split(order, bounds):
        cw, ch = int(bw[group[0]]), int(bh[group[0]])
        per_chunk = max(1, _CHUNK_PIXELS // (cw * ch))
        ox = np.arange(cw, dtype=np.int64)[None, None, :]
        oy = np.arange(ch, dtype=np.int64)[None, :, None]
        for start in range(0, len(group), per_chunk):
            t = live[group[start:start + per_chunk]]
            px = x0[t][:, None, None] + ox
            py = y0[t][:, None, None] + oy
            inside = (px <= x1[t][:, None, None]) & (py <= y1[t][:, None, None])
            sx = px * SUBPIXEL
            sy = py * SUBPIXEL
            for k in range(3):
                e = (dx[t, k][:, None, None] * (sy - Y[t, k][:, None, None])
                     - dy[t, k][:, None, None] * (sx - X[t, k][:, None, None]))
                inside &= (e + bias[t, k][:, None, None]) > 0
            n, j, i = np.nonzero(inside)
            tris.append(t[n])
            xs.append(x0[t][n] + i)
            ys.append(y0[t][n] + j)
    return np.concatenate(tris), np.concatenate(xs), np.concatenate(ys)


# --- one draw's geometry --------------------------------------------------------------------------
@dataclass
class _DrawGeometry:
    """Clip coordinates and the window-space triangles a draw hands to the rasterizer."""
    clip: np.ndarray        # (V, 4) float64
    X: np.ndarray           # (N, 3) int64 snapped, counter-clockwise
    Y: np.ndarray           # (N, 3)
    parent: np.ndarray      # (N,) triangle index in draw.mesh.indices
    front: np.ndarray       # (N,) bool: gl_FrontFacing


def _draw_geometry(draw: DrawItem, prepared: PreparedFrame) -> _DrawGeometry:
    """Clip (only the triangles that cross a plane), snap, orient and cull one draw's triangles."""
    width, height = prepared.width, prepared.height
    clip = clip_coordinates(draw)
    indices = draw.mesh.indices.astype(np.int64)
    planes = clip_planes(prepared.reverse_z)
    outside = (clip @ planes.T) < 0.0                      # (V, 6)
    tri_out = outside[indices]                             # (T, 3, 6)
    culled_whole = tri_out.all(axis=1).any(axis=1)         # all three beyond one plane
    needs_clip = tri_out.any(axis=(1, 2)) & ~culled_whole
    simple = np.flatnonzero(~tri_out.any(axis=(1, 2)))
    windows = [clip_to_window(clip[indices[simple]], width, height)]   # (n, 3, 2)
    parents = [simple]
    for t in np.flatnonzero(needs_clip):
        polygon = clip_polygon(clip[indices[t]], planes)
        if len(polygon) < 3:
            continue
        wxy = clip_to_window(polygon, width, height)
        # Fan (v0, v_i, v_i+1), as Mesa's clipper emits a clipped polygon.
        fan = np.stack([np.zeros(len(wxy) - 2, dtype=np.int64),
                        np.arange(1, len(wxy) - 1), np.arange(2, len(wxy))], axis=1)
        windows.append(wxy[fan])
        parents.append(np.full(len(fan), t, dtype=np.int64))
    window = np.concatenate(windows).reshape(-1, 3, 2)
    parent = np.concatenate(parents).astype(np.int64)
    fixed = snap(window)
    X, Y = fixed[..., 0], fixed[..., 1]
    area = (X[:, 1] - X[:, 0]) * (Y[:, 2] - Y[:, 0]) - (X[:, 2] - X[:, 0]) * (Y[:, 1] - Y[:, 0])
    ccw = area > 0
    front = ccw != draw.mirrored                           # glFrontFace(GL_CW) for mirrored draws
    keep = area != 0                                       # zero-area triangles produce no fragments
    if draw.cull_back:
        keep &= front
    X, Y, parent, front, ccw = X[keep], Y[keep], parent[keep], front[keep], ccw[keep]
    # The rasterizer wants counter-clockwise: swap vertices 1 and 2 of the clockwise ones.
    cw = ~ccw
    X[cw, 1], X[cw, 2] = X[cw, 2].copy(), X[cw, 1].copy()
    Y[cw, 1], Y[cw, 2] = Y[cw, 2].copy(), Y[cw, 1].copy()
    return _DrawGeometry(clip=clip, X=X, Y=Y, parent=parent, front=front)


def discontinuous_edges(indices: np.ndarray) -> np.ndarray:
    """(T, 3) bool: edge k of triangle t (vertex k to k + 1) is shared, by vertex index, with no
    or more than one other triangle, so the interpolated attributes may jump across it (flat
    meshes, vertices split at creases and seams) or it is a boundary."""
    indices = np.asarray(indices, dtype=np.int64)
    low = np.minimum(indices, np.roll(indices, -1, axis=1)).reshape(-1)
    high = np.maximum(indices, np.roll(indices, -1, axis=1)).reshape(-1)
    _, inverse, counts = np.unique(low * (int(indices.max(initial=0)) + 1) + high, return_inverse=True,
                                   return_counts=True)
    return (counts[inverse.reshape(-1)] != 2).reshape(-1, 3)


def coverage_ties(clip: np.ndarray, indices: np.ndarray, jumps: np.ndarray, tri: np.ndarray, x: np.ndarray,
                  y: np.ndarray, width: int, height: int) -> np.ndarray:
    """(F,) bool: the pixel centre of each fragment lies within COVERAGE_TIE_PX of an edge of its
    triangle across which the shading jumps (`jumps`, from discontinuous_edges), measured to the
    unsnapped window-space edge. Triangles with a vertex at or behind the eye plane (w <= 0)
    have no window-space edges and are left out."""
    near = np.zeros(len(tri), dtype=bool)
    corners = clip[indices[tri]]                           # (F, 3, 4)
    ahead = (corners[..., 3] > 0.0).all(axis=1) & jumps[tri].any(axis=1)
    if not ahead.any():
        return near
    f = np.flatnonzero(ahead)
    window = clip_to_window(corners[f], width, height)     # (n, 3, 2) GL window coordinates
    centre = np.stack([x[f] + 0.5, y[f] + 0.5], axis=1)[:, None, :]
    start, edge = window, np.roll(window, -1, axis=1) - window
    to_centre = centre - start
    length = np.linalg.norm(edge, axis=2)
    distance = np.abs(edge[..., 0] * to_centre[..., 1] - edge[..., 1] * to_centre[..., 0]) / np.where(
        length > 0, length, 1.0)
    distance = np.where(jumps[tri[f]] & (length > 0), distance, np.inf)
    near[f] = distance.min(axis=1) <= COVERAGE_TIE_PX
    return near


def _barycentrics(clip: np.ndarray, indices: np.ndarray, tri: np.ndarray, x: np.ndarray, y: np.ndarray,
                  width: int, height: int) -> np.ndarray:
    """(F, 3) perspective-correct barycentrics of pixel centres in their (unclipped) triangles.

    Homogeneous form: the surface point seen through NDC (x, y) is sum b_i c_i with
    b proportional to adj([x_i y_i w_i]) @ (x, y, 1). This equals clipping first and then
    interpolating with 1/w, and holds for vertices behind the eye. Computed from the
    unsnapped positions, as GL's attribute interpolation is.
    """
    c = clip[indices[tri]][..., [0, 1, 3]]               # (F, 3 vertices, 3)
    q = np.stack([(2.0 * (x + 0.5) / width - 1.0), (2.0 * (y + 0.5) / height - 1.0),
                  np.ones(len(x))], axis=1)
    lam = np.stack([np.einsum("fi,fi->f", np.cross(c[:, 1], c[:, 2]), q),
                    np.einsum("fi,fi->f", np.cross(c[:, 2], c[:, 0]), q),
                    np.einsum("fi,fi->f", np.cross(c[:, 0], c[:, 1]), q)], axis=1)
    total = lam.sum(axis=1)
    return lam / np.where(total != 0.0, total, 1.0)[:, None]


def _window_depth(clip: np.ndarray, indices: np.ndarray, tri: np.ndarray, b: np.ndarray,
                  reverse_z: bool) -> np.ndarray:
    """(F,) window depth: z_ndc of the surface point (linear in window space, as GL's depth is)."""
    c = clip[indices[tri]]                                 # (F, 3, 4)
    z = np.einsum("fk,fk->f", b, c[..., 2])
    w = np.einsum("fk,fk->f", b, c[..., 3])
    z_ndc = z / w
    depth = z_ndc if reverse_z else 0.5 * z_ndc + 0.5
    return np.clip(depth, 0.0, 1.0)                        # GL clamps to the depth range


def stored_depth(window_depth: np.ndarray, reverse_z: bool) -> np.ndarray:
    """The values the depth test compares and the depth buffer holds, from window depth in [0, 1].

    Standard frames, D24: llvmpipe's lp_build_clamped_float_to_unsigned_norm for 24 bits
    (= float32's mantissa + 1): the float32 depth times 16777215 in float32, rounded to the
    nearest integer, ties to even (cvtps2dq). Measured bit-exact on Mesa 22.3 (EGL and OSMesa)
    for 2^20 depths, a fifth of them at or next to float32 product ties; rounding the float64
    product got 7 % of those wrong, truncation 24 %. Returns int64 in [0, D24_MAX], same shape.
    Reverse-Z frames, D32F: the window depth as float32. Either way a depth within float32
    rounding of 1 becomes 1.0, which for D24 is the cleared value (LESS fails).
    """
    z32 = np.asarray(window_depth, dtype=np.float64).astype(np.float32)
    if reverse_z:
        return z32
    return np.rint(z32 * np.float32(D24_MAX)).astype(np.int64)


def read_back_depth(stored: np.ndarray, reverse_z: bool) -> np.ndarray:
    """float32 depth, same shape, as glReadPixels(GL_DEPTH_COMPONENT, GL_FLOAT) returns `stored_depth`.

    D24: Mesa's unpack of Z24 to float, (float)(d / 16777215.0) in double: measured bit-exact
    for every d in [0, 2^24) reached from a float32 depth; it inverts stored_depth exactly.
    D32F: the stored float32 itself.
    """
    stored = np.asarray(stored)
    if reverse_z:
        return stored.astype(np.float32)
    return (stored.astype(np.float64) / D24_MAX).astype(np.float32)


# --- shading --------------------------------------------------------------------------------------
class _DrawShader:
    """Vertex-stage values of one draw (eye positions, normals, lit vertex colours), made once."""

    def __init__(self, draw: DrawItem, prepared: PreparedFrame, visibility: "Visibility | None" = None):
        self.draw = draw
        self.prepared = prepared
        # Exact shadows (renderer.shadows.Visibility) where the draw receives them; what the
        # shadow band of the exclusion mask needs of each shaded fragment is kept in `shadow_band`.
        self.visibility = visibility if draw.receives_shadows else None
        self.shadow_band: list[tuple] = []
        self._vertex_shadows: dict[bool, list] = {}
        p = draw.mesh.positions.astype(np.float64)
        self.eye_position = p @ draw.model_view[:3, :3].T + draw.model_view[:3, 3]
        self.eye_normal = draw.mesh.normals.astype(np.float64) @ draw.normal_matrix.T
        self.indices = draw.mesh.indices.astype(np.int64)
        # Vertex colours c as the GPU reads them (float32), or None (c = 1).
        self.base = None if draw.mesh.colors is None else draw.mesh.colors.astype(np.float64)
        self._colors: dict[tuple, np.ndarray] = {}
        material = draw.material
        self.texture = material.texture
        self.ties: list[np.ndarray] = []     # pixels whose nearest texel is a float32 tie (texels)
        self.pbr_textures = material.pbr_textures() if material.model == "pbr" else (self.texture,)
        if any(t is not None for t in self.pbr_textures):
            self.uvs = draw.mesh.uvs.astype(np.float64)
            self.clip = clip_coordinates(draw)
        if draw.mesh.tangents is not None:          # eye space, the handedness flipped by a mirroring model-view
            tangents = draw.mesh.tangents.astype(np.float64)
            self.tangents = np.column_stack([tangents[:, :3] @ draw.model_view[:3, :3].T,
                                             tangents[:, 3] * (-1.0 if draw.mirrored else 1.0)])
        self.chains = {t.key: sampling.mipmaps(t.rgba) for t in self.pbr_textures
                       if t is not None and material.texture_filter == "mipmap"}

    def _uv(self, tri: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        b = _barycentrics(self.clip, self.indices, tri, x, y, self.prepared.width, self.prepared.height)
        return np.einsum("fk,fkc->fc", b, self.uvs[self.indices[tri]])

    def texels(self, tri: np.ndarray, b: np.ndarray, pixel: np.ndarray, texture=None) -> np.ndarray:
        """(F, 4) texture colours t: uv interpolated perspective-correctly; for mipmaps the
        squared footprint rho2 from differences across the fragment's 2 x 2 quad (its lower-left
        pixel to the right and up, as llvmpipe takes one rho per quad), left squared as
        llvmpipe leaves it for its log2 (sampling.level_of_detail)."""
        material = self.draw.material
        texture = self.texture if texture is None else texture      # the base colour's, or another of its
        uv = np.einsum("fk,fkc->fc", b, self.uvs[self.indices[tri]])
        rho2 = None
        if material.texture_filter == "mipmap":
            width = self.prepared.width
            x, y = (pixel % width) & ~1, (pixel // width) & ~1
            origin = self._uv(tri, x, y)
            d_x, d_y = self._uv(tri, x + 1, y) - origin, self._uv(tri, x, y + 1) - origin
            size = np.array(texture.rgba.shape[1::-1], dtype=np.float64)   # (W, H)
            rho2 = np.maximum(((d_x * size) ** 2).sum(axis=1), ((d_y * size) ** 2).sum(axis=1))
        if material.texture_filter == "nearest":
            self.ties.append(pixel[self._texel_ties(uv, texture)])
        return sampling.sample(texture.rgba, uv, material.texture_filter, material.texture_wrap,
                               rho2, self.chains.get(texture.key))

    def _texel_ties(self, uv: np.ndarray, texture=None) -> np.ndarray:
        """(F,) bool: u * width or v * height within TEXEL_TIE_ULPS float32 ulps (of the mesh's
        largest |u| or |v| times the size) of a texel boundary: nearest filtering may pick either
        texel there on the GPU."""
        texture = self.texture if texture is None else texture
        size = np.array(texture.rgba.shape[1::-1], dtype=np.float64)        # (W, H)
        texel = uv * size
        largest = np.abs(self.uvs).max(axis=0) * size if len(self.uvs) else size
        slack = TEXEL_TIE_ULPS * np.spacing(np.maximum(largest, 1.0).astype(np.float32)).astype(np.float64)
        return (np.abs(texel - np.rint(texel)) <= slack).any(axis=1)

    def _lit(self, position: np.ndarray) -> list | None:
        """Per light, the exact visibility (1 lit, 0 shadowed) of eye-space points; None without shadows."""
        if self.visibility is None:
            return None
        to_world = self.visibility.to_world
        world = position @ to_world[:3, :3].T + to_world[:3, 3]
        return [self.visibility.lit(k, world) for k in range(len(self.prepared.lights))]

    def _shade(self, position, normal, base=None, parts: bool = False, shadows=None):
        prepared = self.prepared
        light = shade_parts if parts else shade
        return light(position, normal, view_vectors(position, prepared.viewer_at_infinity),
                     self.draw.material, prepared.lights, prepared.global_ambient, prepared.blinn, base,
                     shadows=shadows)

    def _record_band(self, pixel, position, normal, shadows, mixed=None) -> None:
        """For the shadow band (render_prepared): each fragment's visibility per light (0.5 where
        a Gouraud or flat triangle's vertices disagree) and its band half-width in pixels."""
        if shadows is None:
            return
        visibility, prepared = self.visibility, self.prepared
        to_world = visibility.to_world
        world = position @ to_world[:3, :3].T + to_world[:3, 3]
        clip_w = position @ prepared.projection[3, :3] + prepared.projection[3, 3]
        pixel_size = 2.0 * np.abs(clip_w) / (abs(prepared.projection[1, 1]) * prepared.height)
        n = safe_normalize(normal)
        values, widths = [], []
        for k, light in enumerate(prepared.lights):
            if shadows[k] is None:
                values.append(np.ones(len(pixel)))
                widths.append(np.zeros(len(pixel)))
                continue
            l, _ = light_vector(light, position)
            cos = np.maximum(np.abs(dot3(l, n)), 0.2)
            texel = visibility.texel_at(k, world)
            values.append(np.where(mixed[k], 0.5, shadows[k]) if mixed is not None else shadows[k])
            widths.append(1.0 + np.ceil(texel / (pixel_size * cos)))
        self.shadow_band.append((pixel, np.stack(values, axis=1), np.stack(widths, axis=1)))

    def _vertex_colors(self, kind: str, which: np.ndarray, back: bool) -> np.ndarray:
        """Colours the vertex shader computes for vertices `which` (back: with -normal), cached by kind."""
        key = (kind, back)
        found = self._colors.get(key)
        if found is None:
            sign = -1.0 if back else 1.0
            base = None if self.base is None else self.base[which]
            shadows = self._lit(self.eye_position[which])
            self._vertex_shadows[kind] = shadows
            found = self._shade(self.eye_position[which], sign * self.eye_normal[which], base,
                                parts=self.texture is not None, shadows=shadows)
            if self.texture is not None:          # Gouraud and flat: modulated and added terms side by side
                found = np.concatenate(found, axis=-1)
            self._colors[key] = found
        return found

    def colors(self, tri: np.ndarray, b: np.ndarray, front: np.ndarray, pixel: np.ndarray) -> np.ndarray:
        """(F, 4) float RGBA fragment colours as the colour output takes them (output_color)."""
        rgba = self._colors_of(tri, b, front, pixel)
        prepared = self.prepared
        if prepared.output_encoding != "linear" or prepared.tonemap != "none":
            rgba[:, :3] = output_color(rgba[:, :3], prepared.output_encoding, prepared.tonemap)
        return rgba

    def _colors_of(self, tri: np.ndarray, b: np.ndarray, front: np.ndarray, pixel: np.ndarray) -> np.ndarray:
        """(F, 4) float RGBA fragment colours for fragments of triangles tri with barycentrics b
        at pixels (flat index in GL rows)."""
        draw = self.draw
        idx = self.indices[tri]                            # (F, 3)
        back = ~front if draw.two_sided else np.zeros(len(tri), dtype=bool)
        if draw.material.model == "pbr":                    # per fragment only (prepare refuses the others)
            return self._pbr_colors(tri, b, back, pixel)
        t = None if self.texture is None else self.texels(tri, b, pixel)
        if draw.shading == "phong":
            position = np.einsum("fk,fki->fi", b, self.eye_position[idx])
            normal = np.einsum("fk,fki->fi", b, self.eye_normal[idx])
            normal[back] *= -1.0
            base = None if self.base is None else np.einsum("fk,fkc->fc", b, self.base[idx])
            if t is not None:
                base = t if base is None else base * t
            shadows = self._lit(position)
            self._record_band(pixel, position, normal, shadows)
            return self._shade(position, normal, base, shadows=shadows)
        out = np.empty((len(tri), 7 if t is not None else 4))
        all_vertices = np.arange(len(self.eye_position))
        for is_back in (False, True):
            sel = back == is_back
            if not sel.any():
                continue
            if draw.shading == "flat":
                # The provoking (last) vertex's colour, lit with the face normal it carries.
                provoking = self.indices[:, 2]
                out[sel] = self._vertex_colors("provoking", provoking, is_back)[tri[sel]]
            else:                                          # gouraud: interpolate clamped vertex colours
                vertex = self._vertex_colors("all", all_vertices, is_back)
                out[sel] = np.einsum("fk,fkc->fc", b[sel], vertex[idx[sel]])
        if self.visibility is not None:
            position = np.einsum("fk,fki->fi", b, self.eye_position[idx])
            normal = np.einsum("fk,fki->fi", b, self.eye_normal[idx])
            per_vertex = self._vertex_shadows["provoking" if draw.shading == "flat" else "all"]
            mixed = [None if v is None or draw.shading == "flat" else (v[idx].min(axis=1) != v[idx].max(axis=1))
                     for v in per_vertex]
            mixed = [np.zeros(len(tri), bool) if m is None else m for m in mixed]
            self._record_band(pixel, position, normal, self._lit(position), mixed)
        if t is None:
            return out
        modulated, added = out[:, :4], out[:, 4:]
        return np.concatenate([np.clip(modulated[:, :3] * t[:, :3] + added, 0.0, 1.0),
                               modulated[:, 3:4] * t[:, 3:4]], axis=1)


    def _pbr_colors(self, tri: np.ndarray, b: np.ndarray, back: np.ndarray, pixel: np.ndarray) -> np.ndarray:
        """(F, 4) a PBR draw's fragments: pbr_fragment of mesh.frag."""
        idx, prepared, material = self.indices[tri], self.prepared, self.draw.material
        position = np.einsum("fk,fki->fi", b, self.eye_position[idx])
        normal = np.einsum("fk,fki->fi", b, self.eye_normal[idx])
        normal[back] *= -1.0
        color = None if self.base is None else np.einsum("fk,fkc->fc", b, self.base[idx])
        texels = tuple(None if t is None else self.texels(tri, b, pixel, t) for t in self.pbr_textures)
        base, metallic, roughness, occlusion, emissive = pbr_surface(material, len(tri), color, texels)
        if texels[4] is not None:                          # the normal map (mesh.frag's perturbed_normal)
            tangent = np.einsum("fk,fkc->fc", b, self.tangents[idx])
            tangent[back, :3] *= -1.0
            normal = perturbed_normal(normal, tangent, texels[4], material.normal_scale)
        rgba = np.empty((len(tri), 4))
        if material.unlit:                                 # KHR_materials_unlit: untouched by light
            rgba[:, :3] = np.clip(base[:, :3], 0.0, 1.0)
        else:
            view = view_vectors(position, prepared.viewer_at_infinity)
            shadows = self._lit(position)
            self._record_band(pixel, position, normal, shadows)
            rgb = shade_pbr(position, normal, view, prepared.lights, prepared.global_ambient, base, metallic,
                            roughness, occlusion, emissive, clamp=False, shadows=shadows)
            if prepared.environment is not None:          # integrated, not split-summed
                rgb += occlusion[:, None] * integrate(prepared.environment, safe_normalize(normal),
                                                      safe_normalize(view), base, metallic, roughness,
                                                      prepared.view[:3, :3].T, prepared.environment_rotation,
                                                      prepared.environment_intensity)
            rgba[:, :3] = np.clip(rgb, 0.0, 1.0) if prepared.tonemap == "none" else rgb
        rgba[:, 3] = pbr_alpha(material, base[:, 3])
        return rgba


# --- blending -------------------------------------------------------------------------------------
def _mul_unorm8(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a * b / 255 for 8-bit integers, as llvmpipe's lp_build_mul_norm: (ab + (ab >> 8) + 128) >> 8."""
    ab = a * b
    return (ab + (ab >> 8) + 128) >> 8


def blend_unorm8(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """glBlendFunc(SRC_ALPHA, ONE_MINUS_SRC_ALPHA) onto an RGBA8 target, (N, 4) float src, (N, 4) uint8 dst.

    llvmpipe blends a UNORM8 target in 8-bit integers: the fragment colour and its alpha are
    first stored as 8 bits (to_unorm8), then s*a and d*(255 - a) are each divided by 255 with
    its rounding and added with saturation. Measured bit-exact on Mesa 22.3 (16k random cases);
    it stays within 2 levels of the real-number blend (s a + d/255 (1 - a)) * 255.
    Returns (N, 4) uint8.
    """
    s8 = to_unorm8(src).astype(np.int64)
    a8 = s8[:, 3:4]
    d8 = np.asarray(dst).astype(np.int64)
    return np.minimum(_mul_unorm8(s8, a8) + _mul_unorm8(d8, 255 - a8), 255).astype(np.uint8)


# --- edge mask ------------------------------------------------------------------------------------
def _gather(fragments, draws: list[int]):
    """The fragments of the given draws as flat arrays: draw id, parent triangle, pixel,
    barycentrics, stored depth, front-facing, coverage tie."""
    draw_id = np.concatenate([np.full(len(fragments[d][0]), d) for d in draws])
    return (draw_id,) + tuple(np.concatenate([fragments[d][k] for d in draws]) for k in range(6))


def _depth_ties(order: np.ndarray, first: np.ndarray, pixel: np.ndarray, z: np.ndarray,
                reverse_z: bool) -> np.ndarray:
    """Pixels (flat, GL rows) whose nearest two opaque fragments are within DEPTH_TIE_STEPS of
    each other in stored depth. `order` sorts the fragments by pixel, then depth (nearest
    first); `first` marks each pixel's nearest fragment in that order."""
    nearest = np.flatnonzero(first)
    nearest = nearest[nearest + 1 < len(order)]
    nearest = nearest[pixel[order[nearest + 1]] == pixel[order[nearest]]]
    a, b = z[order[nearest]], z[order[nearest + 1]]
    if reverse_z:
        step = np.spacing(np.maximum(np.abs(a), np.abs(b)).astype(np.float32)).astype(np.float64)
        gap = np.abs(a.astype(np.float64) - b.astype(np.float64)) / step
    else:
        gap = np.abs(a - b)
    return pixel[order[nearest[gap <= DEPTH_TIE_STEPS]]]


def silhouette_edges(draw: DrawItem, clip: np.ndarray) -> np.ndarray:
    """(E, 2, 4) clip coordinates of a draw's silhouette edges.

    An edge (vertices welded by position, so seams and flat meshes count as joined)
    is a silhouette when it has one triangle (mesh boundary), more than two (non-manifold),
    or joins a front-facing and a back-facing (or edge-on) triangle. Facing is the sign of
    det[x y w] of the clip coordinates: the window-space orientation of the visible part,
    valid even for triangles that cross the near plane. Hidden silhouettes are included.
    """
    indices = draw.mesh.indices.astype(np.int64)
    # Weld on a grid of 1e-6 of the mesh size: a seam's duplicated vertices agree only to rounding.
    positions = draw.mesh.positions.astype(np.float64)
    extent = float(np.ptp(positions, axis=0).max()) if len(positions) else 0.0
    grid = np.round(positions / max(extent * 1e-6, 1e-30))
    _, weld = np.unique(grid, axis=0, return_inverse=True)
    weld = weld.reshape(-1)
    c = clip[indices][..., [0, 1, 3]]
    facing = np.sign(np.einsum("ti,ti->t", np.cross(c[:, 0], c[:, 1]), c[:, 2]))
    a = weld[indices]
    edges = np.concatenate([a[:, [0, 1]], a[:, [1, 2]], a[:, [2, 0]]])
    corner = np.concatenate([indices[:, [0, 1]], indices[:, [1, 2]], indices[:, [2, 0]]])
    edge_facing = np.tile(facing, 3)
    key = np.sort(edges, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    fmin = np.full(len(counts), 2.0)
    fmax = np.full(len(counts), -2.0)
    np.minimum.at(fmin, inverse, edge_facing)
    np.maximum.at(fmax, inverse, edge_facing)
    silhouette = (counts != 2) | (fmin != fmax) | (fmin == 0)
    chosen = silhouette[inverse] & (key[:, 0] != key[:, 1])
    # One representative per unique edge is enough; duplicates just mark the same pixels.
    _, first = np.unique(inverse[chosen], return_index=True)
    pick = np.flatnonzero(chosen)[first]
    return clip[corner[pick]]


def _mark_segments(segments: np.ndarray, prepared: PreparedFrame, mask: np.ndarray) -> None:
    """Set mask (GL rows) at every pixel a clip-space segment (E, 2, 4) passes through."""
    if len(segments) == 0:
        return
    a, b = segments[:, 0], segments[:, 1]
    t0 = np.zeros(len(a))
    t1 = np.ones(len(a))
    for plane in clip_planes(prepared.reverse_z):      # Liang-Barsky in clip space
        da, db = a @ plane, b @ plane
        entering = (da < 0) & (db >= 0)
        leaving = (da >= 0) & (db < 0)
        t = da / np.where(da != db, da - db, 1.0)
        t0 = np.where(entering, np.maximum(t0, t), t0)
        t1 = np.where(leaving, np.minimum(t1, t), t1)
        t1 = np.where((da < 0) & (db < 0), -1.0, t1)
    keep = t1 >= t0
    a, b, t0, t1 = a[keep], b[keep], t0[keep], t1[keep]
    pa = clip_to_window(a + t0[:, None] * (b - a), prepared.width, prepared.height)
    pb = clip_to_window(a + t1[:, None] * (b - a), prepared.width, prepared.height)
    steps = np.ceil(np.linalg.norm(pb - pa, axis=1) / _EDGE_STEP).astype(np.int64) + 1
    seg = np.repeat(np.arange(len(pa)), steps)
    offsets = np.arange(steps.sum()) - np.repeat(np.cumsum(steps) - steps, steps)
    s = offsets / np.maximum(steps - 1, 1)[seg]
    p = pa[seg] + s[:, None] * (pb - pa)[seg]
    ix = np.floor(p[:, 0]).astype(np.int64)
    iy = np.floor(p[:, 1]).astype(np.int64)
    ok = (ix >= 0) & (ix < prepared.width) & (iy >= 0) & (iy < prepared.height)
    mask[iy[ok], ix[ok]] = True


# --- the frame ------------------------------------------------------------------------------------
@dataclass
class _Target:
    """The reference's framebuffer, flat in GL rows (row 0 at the bottom), in the GPU's formats:
    RGBA8 colour, D24 (int64 steps) or D32F (reverse-Z) depth, plus what the exclusion mask needs:
    the draw visible at each pixel (opaque, and topmost transparent; -1 for none) and the pixels
    whose nearest fragments tie in depth. `surface` is the fragment written last at each pixel
    (the normal and object_id outputs are its draw's), kept only for those outputs."""
    color: np.ndarray
    depth: np.ndarray
    opaque_label: np.ndarray
    transparent_label: np.ndarray
    tied: np.ndarray
    surface: "_Surface | None"

    @classmethod
    def cleared(cls, prepared: PreparedFrame, surface: bool = False) -> "_Target":
        # D32F is cleared to 0 for reverse-Z, D24 to 1.0 (D24_MAX) otherwise.
        n_pixels = prepared.width * prepared.height
        color = np.empty((n_pixels, 4), dtype=np.uint8)
        if prepared.environment_background:            # the environment behind the objects
            from .environment import background_colors

            rgb = output_color(background_colors(prepared), prepared.output_encoding, prepared.tonemap)
            color[:] = to_unorm8(np.column_stack([np.clip(rgb, 0.0, 1.0), np.ones(n_pixels)]))
        else:
            color[:] = to_unorm8(prepared.output_background())
        depth = (np.zeros(n_pixels, dtype=np.float32) if prepared.reverse_z
                 else np.full(n_pixels, D24_MAX, dtype=np.int64))
        none = np.full(n_pixels, -1, dtype=np.int64)
        return cls(color, depth, none, none.copy(), np.zeros(0, dtype=np.int64),
                   _Surface.cleared(n_pixels) if surface else None)


@dataclass
class _Surface:
    """Per pixel (flat, GL rows), the fragment the colour buffer got last: draw index (-1: none),
    parent triangle, barycentrics and facing. The GPU writes normal and object ID with the
    colour, unblended, so they are this fragment's."""
    draw: np.ndarray
    parent: np.ndarray
    b: np.ndarray
    front: np.ndarray

    @classmethod
    def cleared(cls, n_pixels: int) -> "_Surface":
        return cls(np.full(n_pixels, -1, dtype=np.int64), np.zeros(n_pixels, dtype=np.int64),
                   np.zeros((n_pixels, 3)), np.ones(n_pixels, dtype=bool))

    def write(self, pixel, draw, parent, b, front) -> None:
        self.draw[pixel], self.parent[pixel], self.b[pixel], self.front[pixel] = draw, parent, b, front


def _rasterize_draws(prepared: PreparedFrame):
    """Every draw's geometry and fragments (parent triangle, pixel, barycentrics, stored depth,
    front-facing)."""
    width, height = prepared.width, prepared.height
    fragments, geometries = [], []
    for draw in prepared.draws:
        geometry = _draw_geometry(draw, prepared)
        geometries.append(geometry)
        tri, x, y = rasterize(geometry.X, geometry.Y, width, height)
        parent = geometry.parent[tri]
        indices = draw.mesh.indices.astype(np.int64)
        b = _barycentrics(geometry.clip, indices, parent, x, y, width, height)
        z = stored_depth(_window_depth(geometry.clip, indices, parent, b, prepared.reverse_z),
                         prepared.reverse_z)
        near = coverage_ties(geometry.clip, indices, discontinuous_edges(indices), parent, x, y, width, height)
        fragments.append((parent, y * width + x, b, z, geometry.front[tri], near))
    return fragments, geometries


def _unmasked(fragments, shader: _DrawShader):
    """A draw's fragments less those alpha mode "mask" discards (alpha below the cutoff): the
    GPU's discard, before the depth test."""
    if shader.draw.material.alpha_mode != "mask" or not len(fragments[0]):
        return fragments
    parent, pixel, b, _, front, _ = fragments
    kept = shader.colors(parent, b, front, pixel)[:, 3] > 0.0
    return tuple(a[kept] for a in fragments)


def _resolve_opaque(target: _Target, fragments, shaders, opaque: list[int], reverse_z: bool) -> None:
    """Depth test and write, no blending. The surviving fragment of a pixel is the first drawn
    among those of least stored depth (LESS; GREATER for reverse-Z), so resolve all at once and
    shade each pixel once (deferred), which gives the same image as drawing in order. Stored
    depth, not float64 depth: fragments that round to one D24 (or float32) value tie."""
    draw_id, parent, pixel, b, z, front, near = _gather(fragments, opaque)
    passes = z > target.depth[pixel] if reverse_z else z < target.depth[pixel]
    draw_id, parent, pixel, b, z, front, near = (a[passes] for a in (draw_id, parent, pixel, b, z, front, near))
    order = np.lexsort((parent, draw_id, -z if reverse_z else z, pixel))
    first = np.ones(len(order), dtype=bool)
    first[1:] = pixel[order][1:] != pixel[order][:-1]
    win = order[first]
    target.tied = np.concatenate([_depth_ties(order, first, pixel, z, reverse_z), pixel[win[near[win]]]])
    target.depth[pixel[win]] = z[win]
    target.opaque_label[pixel[win]] = draw_id[win]
    if target.surface is not None:
        target.surface.write(pixel[win], draw_id[win], parent[win], b[win], front[win])
    for d in opaque:
        sel = win[draw_id[win] == d]
        if sel.size:
            target.color[pixel[sel]] = to_unorm8(shaders[d].colors(parent[sel], b[sel], front[sel], pixel[sel]))


def _blend_transparent(target: _Target, fragments, shaders, transparent: list[int], reverse_z: bool) -> None:
    """Depth test against the opaque depth, no depth write, blending (SRC_ALPHA,
    ONE_MINUS_SRC_ALPHA) onto the 8-bit target in draw and triangle order (`blend_unorm8`),
    one layer of fragments per pixel at a time."""
    draw_id, parent, pixel, b, z, front, near = _gather(fragments, transparent)
    stored = target.depth[pixel]
    passes = z > stored if reverse_z else z < stored
    draw_id, parent, pixel, b, front, near = (a[passes] for a in (draw_id, parent, pixel, b, front, near))
    target.tied = np.concatenate([target.tied, pixel[near]])
    src = np.empty((len(pixel), 4))
    for d in transparent:
        sel = draw_id == d
        if sel.any():
            src[sel] = shaders[d].colors(parent[sel], b[sel], front[sel], pixel[sel])
    order = np.lexsort((parent, draw_id, pixel))
    sorted_pixel = pixel[order]
    starts = np.ones(len(order), dtype=bool)
    starts[1:] = sorted_pixel[1:] != sorted_pixel[:-1]
    group_start = np.maximum.accumulate(np.where(starts, np.arange(len(order)), 0))
    layer = np.arange(len(order)) - group_start
    np.maximum.at(target.transparent_label, pixel, draw_id)
    for k in range(int(layer.max()) + 1 if len(layer) else 0):
        sel = order[layer == k]                        # at most one fragment per pixel
        target.color[pixel[sel]] = blend_unorm8(src[sel], target.color[pixel[sel]])
        if target.surface is not None:                 # later layers win
            target.surface.write(pixel[sel], draw_id[sel], parent[sel], b[sel], front[sel])


def _exclusion_mask(prepared: PreparedFrame, geometries, target: _Target) -> np.ndarray:
    """(H, W) bool in GL rows: silhouettes (dilated by one pixel), depth ties, and pixels next to
    a change of visible object (see render_prepared)."""
    height, width = prepared.height, prepared.width
    edges = np.zeros((height, width), dtype=bool)
    for draw, geometry in zip(prepared.draws, geometries):
        _mark_segments(silhouette_edges(draw, geometry.clip), prepared, edges)
    edges = dilate3x3(edges)
    edges.reshape(-1)[target.tied] = True
    edges |= label_changes(target.opaque_label.reshape(height, width))
    edges |= label_changes(target.transparent_label.reshape(height, width))
    return edges


# The widest shadow band marked, in pixels each side of a boundary (a map far coarser than the
# image's pixels has no say at this size anyway).
SHADOW_BAND_MAX_PX = 64


def shadow_band(prepared: PreparedFrame, shaders) -> np.ndarray:
    """(H, W) bool in GL rows: the pixels a shadow map of the frame's sizes cannot decide. For
    each shadowed light, the pixels next to a change of exact visibility (lit, shadowed, or a
    Gouraud or flat triangle whose vertices disagree), widened by the largest half-width among
    them: 1 + ceil(T / (S max(|n.l|, 0.2))) pixels, where T is the map's texel footprint at the
    point times (1 + its normal offset in texels), S a pixel's size there (docs/shadows.md)."""
    height, width = prepared.height, prepared.width
    band = np.zeros((height, width), dtype=bool)
    for k in range(len(prepared.lights)):
        values = np.full(height * width, 1.0)
        widths = np.zeros(height * width)
        for shader in shaders:
            for pixel, value, half in shader.shadow_band:
                values[pixel], widths[pixel] = value[:, k], half[:, k]
        changes = label_changes(np.rint(values * 1024).astype(np.int64).reshape(height, width))
        if not changes.any():
            continue
        reach = int(min(widths.reshape(height, width)[changes].max(), SHADOW_BAND_MAX_PX))
        for _ in range(reach):
            changes = dilate3x3(changes)
        band |= changes
    return band


# How the reference makes each output of renderer.outputs (the GPU reads them in gl.py).
def _color_image(prepared: PreparedFrame, target: _Target) -> np.ndarray:
    return target.color.reshape(prepared.height, prepared.width, 4)[::-1].copy()


def _depth_image(prepared: PreparedFrame, target: _Target) -> np.ndarray:
    return read_back_depth(target.depth.reshape(prepared.height, prepared.width)[::-1], prepared.reverse_z)


def _linear_depth_image(prepared: PreparedFrame, target: _Target) -> np.ndarray:
    """From the read-back depth, as the GPU path derives it (frame.linear_depth_from)."""
    return linear_depth_from(_depth_image(prepared, target), prepared.projection, prepared.reverse_z)


def _object_id_image(prepared: PreparedFrame, target: _Target) -> np.ndarray:
    """k + 1 for the scene object k whose fragment was written last, 0 on background."""
    ids = np.array([draw.object_index + 1 for draw in prepared.draws] + [0], dtype=np.int32)
    return ids[target.surface.draw].reshape(prepared.height, prepared.width)[::-1].copy()


def world_normals(draw: DrawItem, parent: np.ndarray, b: np.ndarray, front: np.ndarray) -> np.ndarray:
    """(F, 3) world-space unit normals of fragments as shaded: the model normals through the world
    normal matrix, interpolated (Phong, Gouraud) or the provoking vertex's face normal (flat),
    normalized (safe_normalize), negated on back faces of two-sided draws."""
    indices = draw.mesh.indices.astype(np.int64)[parent]
    world = draw.mesh.normals.astype(np.float64) @ draw.world_normal_matrix.T
    if draw.shading == "flat":
        normal = world[indices[:, 2]]
    else:
        normal = np.einsum("fk,fki->fi", b, world[indices])
    normal = safe_normalize(normal)
    if draw.two_sided:
        normal[~front] *= -1.0
    return normal


def _normal_image(prepared: PreparedFrame, target: _Target) -> np.ndarray:
    surface = target.surface
    normal = np.zeros((len(surface.draw), 3))
    for d, draw in enumerate(prepared.draws):
        sel = np.flatnonzero(surface.draw == d)
        if sel.size:
            normal[sel] = world_normals(draw, surface.parent[sel], surface.b[sel], surface.front[sel])
    return normal.reshape(prepared.height, prepared.width, 3)[::-1].astype(np.float32)


_PRODUCERS = {"color": _color_image, "depth": _depth_image, "linear_depth": _linear_depth_image,
              "normal": _normal_image, "object_id": _object_id_image}


def render_prepared(prepared: PreparedFrame, outputs=None) -> Frame:
    """Render a PreparedFrame exactly as gl.py's GPU path does, in float64. Returns a Frame with
    the named outputs (renderer.outputs; default: colour).

    Frame.color (H, W, 4) uint8 row 0 at the top; Frame.depth (H, W) float32, the depth buffer
    as the GPU reads it back (`read_back_depth`: D24 / 16777215, or D32F);
    Frame.edge_mask (H, W) bool, the pixels to leave out of a comparison: a pixel is marked
    when (a) its 3x3 neighbourhood holds a different visible opaque object (or background) or
    a different topmost transparent object, (b) it is within one pixel (3x3) of a pixel
    crossed by a silhouette edge of any draw (`silhouette_edges`, clipped to the view
    volume), (c) its nearest two opaque fragments are a depth tie (`DEPTH_TIE_STEPS`), (d) its
    visible fragment's centre is a coverage tie, within `COVERAGE_TIE_PX` of an edge across which
    the shading jumps (`coverage_ties`), or (e) its nearest-filtered texel is a tie, a texel
    coordinate within `TEXEL_TIE_ULPS` float32 ulps of a texel boundary.
    """
    if not isinstance(prepared, PreparedFrame):
        raise TypeError(f"prepared: expected a PreparedFrame, got {type(prepared).__name__}")
    names = outputs_of(outputs)
    limits.check_reference_size(prepared.width, prepared.height)   # before any per-pixel array
    target = _Target.cleared(prepared, surface=bool(attachments(names)))   # normal, object_id
    fragments, geometries = _rasterize_draws(prepared)
    visibility = Visibility(prepared.shadows, prepared.casters, prepared.view) if prepared.shadows else None
    shaders = [_DrawShader(draw, prepared, visibility) for draw in prepared.draws]
    fragments = [_unmasked(f, shader) for f, shader in zip(fragments, shaders)]
    opaque = [d for d, draw in enumerate(prepared.draws) if not draw.transparent]
    transparent = [d for d, draw in enumerate(prepared.draws) if draw.transparent]
    if opaque:
        _resolve_opaque(target, fragments, shaders, opaque, prepared.reverse_z)
    if transparent:
        _blend_transparent(target, fragments, shaders, transparent, prepared.reverse_z)
    target.tied = np.concatenate([target.tied, *[tie for shader in shaders for tie in shader.ties]])
    edges = _exclusion_mask(prepared, geometries, target)
    if visibility is not None:
        edges |= shadow_band(prepared, shaders)
    arrays = {name: _PRODUCERS[name](prepared, target) for name in names}
    return Frame(**arrays, gl_renderer=GL_RENDERER, projection=prepared.projection,
                 reverse_z=prepared.reverse_z, edge_mask=edges[::-1].copy())


class ReferenceBackend:
    """The "reference" backend (renderer.backends): render_prepared at a fixed size."""
    name = "reference"
    renderer_name = GL_RENDERER
    samples = 1

    def __init__(self, width: int, height: int):
        self.width, self.height = limits.check_size(width, height)
        limits.check_reference_size(self.width, self.height)

    def render_prepared(self, prepared: PreparedFrame, outputs=None, meanwhile=None) -> Frame:
        if (prepared.width, prepared.height) != (self.width, self.height):
            raise ValueError(f"prepared frame is {prepared.width}x{prepared.height}, "
                             f"renderer is {self.width}x{self.height}")
        frame = render_prepared(prepared, outputs)
        if meanwhile is not None:           # nothing to overlap: the NumPy work is this thread's
            meanwhile()
        return frame

    def close(self) -> None:
        """Nothing to release: the reference holds no resources between frames."""

    def __enter__(self) -> "ReferenceBackend":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

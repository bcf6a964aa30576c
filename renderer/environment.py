"""Image-based lighting: an equirectangular environment (linear radiance, row 0 at +y) and what
the GPU's split-sum approximation takes from it, made once per environment: the diffuse
irradiance map, the GGX-prefiltered radiance at PREFILTER_ROUGHNESS and the BRDF table
(docs/materials.md, "Image-based lighting"). The reference integrates the environment itself
(`integrate`), so the approximation's error is measured, not assumed.

Directions are world space: d = (sin(theta) sin(phi), cos(theta), -sin(theta) cos(phi)) at
u = phi / 2 pi, v = theta / pi (u = 0 looks down -z, u = 0.25 along +x, v = 0 up +y); the
scene's environment_rotation turns the environment about +y, right-handed (the map's -z is along
-x after 90 degrees): a direction d is looked up at R_y(-rotation) d.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from hashlib import blake2b

import numpy as np

from .errors import SceneError
from .hdr import read_hdr
from .shading import BRDF_LUT_SIZE, PBR_DIELECTRIC_F0, PBR_MIN_ALPHA, PREFILTER_LAYERS, smith_visibility

SOURCE_SIZE = (64, 32)          # the environment as the precomputation reads it (area-averaged)
IRRADIANCE_SIZE = (32, 16)
PREFILTER_SIZE = (64, 32)
PREFILTER_ROUGHNESS = tuple(k / (PREFILTER_LAYERS - 1) for k in range(PREFILTER_LAYERS))   # the texture array's layers
LUT_SIZE = BRDF_LUT_SIZE         # the BRDF table: n.v (columns) by roughness (rows), 0 to 1 inclusive
LUT_SAMPLES = 1024
REFERENCE_SAMPLES = 2048         # per fragment and lobe in the reference (stratified, fixed seed)


@dataclass(frozen=True, eq=False)
class Environment:
    """An environment map: (H, W, 3) float32 linear radiance, 2:1, finite and >= 0; `key` is
    its content."""
    radiance: np.ndarray
    name: str = "environment"
    key: str = field(init=False)

    def __post_init__(self):
        radiance = np.ascontiguousarray(self.radiance, dtype=np.float32)
        shown = self.name
        if radiance.ndim != 3 or radiance.shape[2] != 3 or radiance.shape[1] != 2 * radiance.shape[0]:
            size = (f"{radiance.shape[1]} x {radiance.shape[0]} with {radiance.shape[2]} channels"
                    if radiance.ndim == 3 else f"an array of shape {radiance.shape}")
            raise SceneError(f"environment: {shown}: expected a 2:1 equirectangular RGB image (width = 2 x "
                             f"height, 3 channels), got {size}")
        if not np.isfinite(radiance).all():
            raise SceneError(f"environment: {shown}: has texels that are not finite (NaN or inf)")
        if (radiance < 0).any():
            raise SceneError(f"environment: {shown}: has negative texels")
        radiance.flags.writeable = False
        object.__setattr__(self, "radiance", radiance)
        object.__setattr__(self, "key", blake2b(str(radiance.shape).encode() + radiance.tobytes(),
                                                digest_size=16).hexdigest())


def load_environment(path: str) -> Environment:
    """The environment of a Radiance .hdr file (hdr.read_hdr's errors name the file)."""
    return Environment(read_hdr(path, "environment"), name=repr(str(path)))


def directions(width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """(H * W, 3) unit directions of the texel centres of a W x H map (row 0 at the top) and their solid angles."""
    theta = (np.arange(height) + 0.5) / height * math.pi
    phi = (np.arange(width) + 0.5) / width * 2.0 * math.pi
    t, p = np.meshgrid(theta, phi, indexing="ij")
    d = np.stack([np.sin(t) * np.sin(p), np.cos(t), -np.sin(t) * np.cos(p)], -1).reshape(-1, 3)
    solid = (np.sin(t) * (math.pi / height) * (2.0 * math.pi / width)).reshape(-1)
    return d, solid


def sky(height: int = 64, sun: float = 4.0) -> np.ndarray:
    """A procedural sky, (height, 2 height, 3) float64 linear radiance for an Environment where no
    .hdr file is at hand: blue brightening towards +y, a brown ground below the horizon, and a sun
    of peak radiance `sun` above +x +z (exp((cos - 1) / 0.02) about its direction). The figures of
    docs/materials.md are lit by it."""
    if isinstance(height, bool) or not isinstance(height, int) or not 1 <= height <= 8192:
        raise SceneError(f"sky: height: expected an integer from 1 to 8192, got {height!r}")
    if isinstance(sun, bool) or not isinstance(sun, (int, float)) or not 0.0 <= sun <= 1e6:
        raise SceneError(f"sky: sun: expected a number from 0 to 1e6, got {sun!r}")
    d = directions(2 * height, height)[0].reshape(height, 2 * height, 3)
    radiance = (0.15 + 0.6 * np.clip(d[..., 1], 0, 1))[..., None] * np.array([0.6, 0.75, 1.0])
    radiance += (d[..., 1] < 0)[..., None] * np.array([0.25, 0.2, 0.15])
    towards = np.array([0.5, 0.6, 0.62]) / np.linalg.norm([0.5, 0.6, 0.62])
    return radiance + sun * np.exp((d @ towards - 1.0) / 0.02)[..., None]


def to_uv(d: np.ndarray) -> np.ndarray:
    """(N, 2) equirectangular (u, v) of (N, 3) unit directions, v = 0 at the top (+y)."""
    u = np.arctan2(d[:, 0], -d[:, 2]) / (2.0 * math.pi)
    return np.column_stack([u - np.floor(u), np.arccos(np.clip(d[:, 1], -1.0, 1.0)) / math.pi])


def _area_average(radiance: np.ndarray, width: int, height: int) -> np.ndarray:
    """The map box-filtered to width x height (each side divides the source's, or it is resampled nearest first)."""
    h, w = radiance.shape[:2]
    if h % height or w % width:
        rows = (np.arange(height * max(1, -(-h // height))) * h // (height * max(1, -(-h // height))))
        cols = (np.arange(width * max(1, -(-w // width))) * w // (width * max(1, -(-w // width))))
        radiance = radiance[rows][:, cols]
        h, w = radiance.shape[:2]
    return radiance.astype(np.float64).reshape(height, h // height, width, w // width, 3).mean(axis=(1, 3))


@dataclass(frozen=True)
class Prefiltered:
    """What the GPU samples: irradiance E(n) (H, W, 3), prefiltered radiance (layers, H, W, 3)
    and the BRDF table (LUT_SIZE, LUT_SIZE, 3): A, B (specular = prefiltered (f0 A + B)) and the
    diffuse Fresnel term G (diffuse = c_diff (1 - f0) (1 - G) E / pi), float32; the maps' row 0
    is their top (+y), the table's row 0 its lowest roughness."""
    irradiance: np.ndarray
    specular: np.ndarray
    lut: np.ndarray


def prefilter(environment: Environment) -> Prefiltered:
    """The split-sum inputs of an environment, by quadrature over its SOURCE_SIZE average."""
    source = _area_average(environment.radiance, *SOURCE_SIZE).reshape(-1, 3)
    s, solid = directions(*SOURCE_SIZE)
    weighted = source * solid[:, None]
    n, _ = directions(*IRRADIANCE_SIZE)
    irradiance = np.maximum(n @ s.T, 0.0) @ weighted
    r, _ = directions(*PREFILTER_SIZE)
    layers = [_area_average(environment.radiance, *PREFILTER_SIZE).reshape(-1, 3)]
    cos = (r @ s.T).astype(np.float32)                    # n = v = r: h halves r and l
    n_dot_h2 = np.clip((1.0 + cos) * 0.5, 0.0, 1.0)
    lit = np.maximum(cos, 0.0) * solid.astype(np.float32)
    for roughness in PREFILTER_ROUGHNESS[1:]:
        alpha = max(roughness * roughness, PBR_MIN_ALPHA)
        a2 = np.float32(alpha * alpha)
        k = n_dot_h2 * (a2 - 1) + 1                       # GGX's D but for a2 / pi, which cancels
        n_dot_l = np.maximum(cos, 0.0)                     # and V at n = v (n.v = 1): 0.5 / (n.l + sqrt(...))
        visibility = 1.0 / (n_dot_l + np.sqrt(n_dot_l * n_dot_l * (1 - a2) + a2))
        w = lit * visibility / (k * k)
        layers.append((w @ source.astype(np.float32)) / w.sum(axis=1, keepdims=True))
    w_i, h_i = IRRADIANCE_SIZE
    w_p, h_p = PREFILTER_SIZE
    return Prefiltered(irradiance.reshape(h_i, w_i, 3).astype(np.float32),
                       np.stack(layers).reshape(len(layers), h_p, w_p, 3).astype(np.float32), brdf_lut())


def _hammersley(count: int) -> np.ndarray:
    bits = np.arange(count, dtype=np.uint32)
    bits = ((bits << 16) | (bits >> 16)).astype(np.uint32)
    bits = (((bits & 0x55555555) << 1) | ((bits & 0xAAAAAAAA) >> 1)).astype(np.uint32)
    bits = (((bits & 0x33333333) << 2) | ((bits & 0xCCCCCCCC) >> 2)).astype(np.uint32)
    bits = (((bits & 0x0F0F0F0F) << 4) | ((bits & 0xF0F0F0F0) >> 4)).astype(np.uint32)
    bits = (((bits & 0x00FF00FF) << 8) | ((bits & 0xFF00FF00) >> 8)).astype(np.uint32)
    return np.column_stack([(np.arange(count) + 0.5) / count, bits * 2.3283064365386963e-10])


_LUT: list = []


def brdf_lut() -> np.ndarray:
    """(LUT_SIZE, LUT_SIZE, 3): at n.v = i / (LUT_SIZE - 1) (columns; 1e-4 for 0) and roughness
    j / (LUT_SIZE - 1) (rows), A = int (1 - x^5) D V n.l, B = int x^5 D V n.l (x = 1 - v.h, by
    GGX importance sampling) and G = int x^5 n.l / pi (cosine sampling). A table of constants
    alone (no input), made once per process."""
    if _LUT:
        return _LUT[0]
    xi = _hammersley(LUT_SAMPLES)
    centres = np.maximum(np.linspace(0.0, 1.0, LUT_SIZE), 1e-4)
    lut = np.zeros((LUT_SIZE, LUT_SIZE, 3))
    for j, roughness in enumerate(centres):
        alpha = max(roughness * roughness, PBR_MIN_ALPHA)
        a2 = alpha * alpha
        for i, n_dot_v in enumerate(centres):
            v = np.array([math.sqrt(1 - n_dot_v * n_dot_v), 0.0, n_dot_v])
            h, l = _ggx_samples(xi, a2, v)
            n_dot_l, n_dot_h, v_dot_h = l[:, 2], h[:, 2], np.clip(h @ v, 0.0, 1.0)
            ok = n_dot_l > 0
            # estimator of int f n.l: D V n.l / pdf, pdf = D n.h / (4 v.h)
            weight = np.where(ok, smith_visibility(a2, np.clip(n_dot_l, 0, 1), n_dot_v) * n_dot_l * 4 * v_dot_h
                              / np.maximum(n_dot_h, 1e-12), 0.0)
            x5 = (1.0 - v_dot_h) ** 5
            lut[j, i, 0] = np.mean(weight * (1 - x5))
            lut[j, i, 1] = np.mean(weight * x5)
            l = _cosine_samples(xi)
            h = l + v
            h /= np.linalg.norm(h, axis=1, keepdims=True)
            lut[j, i, 2] = np.mean((1.0 - np.clip(h @ v, 0.0, 1.0)) ** 5)
    _LUT.append(lut.astype(np.float32))
    return _LUT[0]


def _ggx_samples(xi: np.ndarray, alpha2: float, v: np.ndarray):
    """Half vectors h of GGX (about +z) for (N, 2) xi, and l = reflect(-v, h)."""
    cos_h = np.sqrt((1 - xi[:, 0]) / (1 + (alpha2 - 1) * xi[:, 0]))
    sin_h = np.sqrt(1 - cos_h * cos_h)
    phi = 2 * math.pi * xi[:, 1]
    h = np.column_stack([sin_h * np.cos(phi), sin_h * np.sin(phi), cos_h])
    l = 2 * (h @ v)[:, None] * h - v
    return h, l


def _cosine_samples(xi: np.ndarray) -> np.ndarray:
    r, phi = np.sqrt(xi[:, 0]), 2 * math.pi * xi[:, 1]
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(1 - xi[:, 0])])


def _frame(n: np.ndarray):
    """(N, 3, 3) orthonormal frames with +z along each unit n (rows: t, b, n)."""
    up = np.where(np.abs(n[:, 2:3]) < 0.999, np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]))
    t = np.cross(up, n)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    return np.stack([t, np.cross(n, t), n], axis=1)


def lookup(radiance: np.ndarray, d: np.ndarray) -> np.ndarray:
    """(N, 3) bilinear radiance of the map (repeat in u, clamp in v) in world directions d."""
    h, w = radiance.shape[:2]
    uv = to_uv(d) * [w, h] - 0.5
    x0, y0 = np.floor(uv[:, 0]).astype(np.int64), np.floor(uv[:, 1]).astype(np.int64)
    fx, fy = (uv[:, 0] - x0)[:, None], (uv[:, 1] - y0)[:, None]
    xs = [x0 % w, (x0 + 1) % w]
    ys = [np.clip(y0, 0, h - 1), np.clip(y0 + 1, 0, h - 1)]
    return ((radiance[ys[0], xs[0]] * (1 - fx) + radiance[ys[0], xs[1]] * fx) * (1 - fy)
            + (radiance[ys[1], xs[0]] * (1 - fx) + radiance[ys[1], xs[1]] * fx) * fy)


def integrate(environment: Environment, n: np.ndarray, v: np.ndarray, base: np.ndarray, metallic: np.ndarray,
              roughness: np.ndarray, to_world: np.ndarray, rotation_deg: float, intensity: float) -> np.ndarray:
    """(N, 3) the glTF BRDF integrated against the environment at each fragment (eye-space unit
    n and v, the BRDF inputs of pbr_surface): the diffuse lobe by cosine sampling and the
    specular by GGX sampling, REFERENCE_SAMPLES each, stratified (Hammersley, rotated per
    fragment by a fixed-seed random offset), the environment read bilinearly."""
    radiance = environment.radiance.astype(np.float64)
    xi_all = _hammersley(REFERENCE_SAMPLES)
    offsets = np.random.default_rng(31).random((len(n), 2))
    c_diff = base[:, :3] * (1 - metallic)[:, None]
    f0 = PBR_DIELECTRIC_F0 * (1 - metallic)[:, None] + base[:, :3] * metallic[:, None]
    angle = math.radians(rotation_deg)
    turn = np.array([[math.cos(angle), 0.0, -math.sin(angle)], [0.0, 1.0, 0.0], [math.sin(angle), 0.0, math.cos(angle)]])
    world = turn @ to_world                             # eye to the environment's own directions
    out = np.zeros((len(n), 3))
    for k in range(len(n)):
        xi = (xi_all + offsets[k]) % 1.0
        frame = _frame(n[k:k + 1])[0]                     # rows t, b, n
        local_v = frame @ v[k]
        n_dot_v = min(max(local_v[2], 0.0), 1.0)
        alpha = max(roughness[k] ** 2, PBR_MIN_ALPHA)
        a2 = alpha * alpha
        # diffuse: int (1 - F) c_diff / pi L n.l = E_cos[(1 - F) c_diff L]
        l = _cosine_samples(xi)
        h = l + local_v
        h /= np.maximum(np.linalg.norm(h, axis=1, keepdims=True), 1e-300)
        x5 = (1.0 - np.clip(h @ local_v, 0.0, 1.0))[:, None] ** 5
        fresnel = f0[k] + (1 - f0[k]) * x5
        light = lookup(radiance, (l @ frame) @ world.T)
        diffuse = np.mean((1 - fresnel) * c_diff[k] * light, axis=0)
        # specular: int F D V n.l L = E_ggx[F V n.l 4 v.h / n.h L]
        h, l = _ggx_samples(xi, a2, local_v)
        n_dot_l, n_dot_h, v_dot_h = l[:, 2], h[:, 2], np.clip(h @ local_v, 0.0, 1.0)
        ok = n_dot_l > 0
        weight = np.where(ok, smith_visibility(a2, np.clip(n_dot_l, 0, 1), n_dot_v) * n_dot_l * 4 * v_dot_h
                          / np.maximum(n_dot_h, 1e-12), 0.0)[:, None]
        fresnel = f0[k] + (1 - f0[k]) * ((1.0 - v_dot_h) ** 5)[:, None]
        light = lookup(radiance, (l @ frame) @ world.T)
        out[k] = diffuse + np.mean(fresnel * weight * light, axis=0)
    return out * intensity


def background_colors(prepared) -> np.ndarray:
    """(H * W, 3) background = "environment" (shaders/background.frag's twin): each pixel
    centre's eye ray, in GL's row order (row 0 at the bottom), through the near plane of the
    inverse projection (-z for an ortho camera), looked up bilinearly in the environment, times its
    intensity; linear, unclamped (the colour output's steps follow)."""
    width, height = prepared.width, prepared.height
    x = (np.arange(width) + 0.5) / width * 2.0 - 1.0
    y = (np.arange(height) + 0.5) / height * 2.0 - 1.0
    ndc_x, ndc_y = (a.reshape(-1) for a in np.meshgrid(x, y))
    if prepared.viewer_at_infinity:
        eye = np.broadcast_to([0.0, 0.0, -1.0], (len(ndc_x), 3))
    else:
        near = np.column_stack([ndc_x, ndc_y, np.full(len(ndc_x), 1.0 if prepared.reverse_z else -1.0),
                                np.ones(len(ndc_x))]) @ np.linalg.inv(prepared.projection).T
        eye = near[:, :3] / near[:, 3:4]
    eye = eye / np.linalg.norm(eye, axis=1, keepdims=True)
    angle = math.radians(prepared.environment_rotation)
    turn = np.array([[math.cos(angle), 0.0, -math.sin(angle)], [0.0, 1.0, 0.0], [math.sin(angle), 0.0, math.cos(angle)]])
    world = eye @ (turn @ prepared.view[:3, :3].T).T
    return lookup(prepared.environment.radiance.astype(np.float64), world) * prepared.environment_intensity

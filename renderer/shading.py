"""NumPy twins of the GLSL lighting functions in shaders/lighting.glsl (float64).

Same names, same formulas, same guards: the reference renderer and the tests
shade with these, the GPU with the GLSL. docs/lighting.md states the formula.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .lights import LIGHT_DIRECTIONAL, LIGHT_KINDS, LIGHT_POINT, LIGHT_SPOT, EyeLight  # noqa: F401 (LIGHT_POINT re-exported)

# Vectors shorter than this are treated as zero (normalize would divide by ~0).
MIN_LENGTH = 1e-12             # safe_normalize compares lengths (safe_length cannot overflow)
# A light nearer to the surface point than this fraction of their distance from the eye is AT
# the point (l = 0): on the GPU the float32 rounding of the two eye-space positions (~1e-7 of
# it) would otherwise give l a random direction where it is undefined.
POSITION_REL_EPS = 1e-6

# Where the shaders may take |v| as sqrt(dot(v, v)) (PLAIN_LENGTHS, about 10% of a Phong
# fragment on llvmpipe) instead of safe_length's scaled m |v / m|: a draw qualifies when every
# eye-space point it lights is within PLAIN_LENGTH_RANGE[1] of the eye (so no square overflows
# float32) and every distance d it compares with POSITION_REL_EPS max(|L|, |p|) has that bound
# at least PLAIN_LENGTH_RANGE[0] (so a d the comparison keeps is far above float32's underflow).
# prepare.plain_lengths decides; the reference always uses the exact float64 length.
PLAIN_LENGTH_RANGE = (1e-12, 1e18)

# The constants lighting.glsl uses, injected into every shader as #defines (gl.py), so the GLSL
# and these NumPy twins cannot drift apart: the light kind numbers and the two guards above.
# PBR materials: GGX's alpha = roughness^2 is taken at least this (alpha 0 is a Dirac highlight,
# 0 / 0 at its centre); docs/materials.md.
PBR_MIN_ALPHA = 1e-3
# Schlick's Fresnel reflectance at normal incidence of every dielectric (glTF: IOR 1.5).
PBR_DIELECTRIC_F0 = 0.04

# Image-based lighting: the environment's radiance prefiltered at this many roughnesses, evenly
# from 0 to 1 (renderer/environment.py), layers of one texture array.
PREFILTER_LAYERS = 6
# ...and the BRDF table's side: n.v and roughness at i / (BRDF_LUT_SIZE - 1), 0 to 1 inclusive.
BRDF_LUT_SIZE = 32
# The scene's environment_samples (the specular term by GGX importance sampling, docs/materials.md):
# at most this many a fragment. Each is a texture read and a few dozen operations per fragment, so
# a frame's cost grows with N (docs/benchmarks.md times 128); 1024 is 8 x the 128 that brings
# image-based lighting within 3/255 of the reference (docs/materials.md).
ENVIRONMENT_SAMPLES_MAX = 1024
# Filtered importance sampling reads each sample at mip level 0.5 log2(omega_s / omega_p) + this:
# 0 was best on docs/materials.md's grid at 64 and 128 samples (+-0.25 to 1 more blur or more aliasing).
ENVIRONMENT_LOD_BIAS = 0.0

GLSL_CONSTANTS = {**{f"LIGHT_{kind.name.upper()}": kind.number for kind in LIGHT_KINDS.values()},
                  "MIN_LENGTH": MIN_LENGTH, "POSITION_REL_EPS": POSITION_REL_EPS,
                  "PBR_MIN_ALPHA": PBR_MIN_ALPHA, "PBR_DIELECTRIC_F0": PBR_DIELECTRIC_F0,
                  "PREFILTER_LAYERS": PREFILTER_LAYERS, "BRDF_LUT_SIZE": BRDF_LUT_SIZE,
                  "ENVIRONMENT_LOD_BIAS": ENVIRONMENT_LOD_BIAS}


@dataclass(frozen=True, eq=False)
class EyeMaterial:
    """A material's numbers as the shaders and their NumPy twins take them (read-only arrays);
    `key` stands for all of them (the exact bits, the texture's content and options)."""
    ambient: np.ndarray        # (3,) ka
    diffuse: np.ndarray        # (3,) kd
    specular: np.ndarray       # (3,) ks
    emissive: np.ndarray       # (3,) ke
    shininess: float
    alpha: float
    texture: object = None          # geometry.Texture (RGBA8, row 0 at the top) or None
    texture_filter: str = "mipmap"  # "mipmap" | "linear" | "nearest"
    texture_wrap: str = "repeat"    # "repeat" | "clamp" | "mirror"
    # model "pbr" (glTF metallic-roughness, shade_pbr): these, emissive and alpha (base_color's
    # fourth where alpha_mode is "blend", else 1); the Phong numbers above are unused there.
    model: str = "phong"
    base_color: tuple = (1.0, 1.0, 1.0, 1.0)
    metallic: float = 1.0
    roughness: float = 1.0
    alpha_mode: str = "opaque"          # "opaque" | "mask" (discard below alpha_cutoff) | "blend"
    alpha_cutoff: float = 0.5
    double_sided: bool = False          # lit on both sides, as an object's two_sided
    occlusion_strength: float = 1.0
    # geometry.Texture or None each, sampled with texture_filter and texture_wrap; `texture` is the
    # base colour's. Base colour and emissive are sRGB-encoded (srgb_to_linear), the others data.
    metallic_roughness_texture: object = None
    occlusion_texture: object = None
    emissive_texture: object = None
    normal_texture: object = None       # tangent-space normals (RGB: x, y, z mapped to [0, 1]), linear
    normal_scale: float = 1.0
    unlit: bool = False                 # KHR_materials_unlit: the base colour, untouched by light
    key: tuple = field(init=False, repr=False)

    def __post_init__(self):
        for name in ("ambient", "diffuse", "specular", "emissive"):    # copies, read-only: the key stays true
            array = np.array(getattr(self, name), dtype=np.float64)
            array.flags.writeable = False
            object.__setattr__(self, name, array)
        numbers = np.concatenate([self.ambient, self.diffuse, self.specular, self.emissive,
                                  (self.shininess, self.alpha)]).tobytes()
        texture = None if self.texture is None else (self.texture.key, self.texture_filter, self.texture_wrap)
        object.__setattr__(self, "base_color", tuple(float(c) for c in self.base_color))
        if self.model == "pbr":
            numbers += np.array([*self.base_color, self.metallic, self.roughness, self.alpha_cutoff,
                                 self.occlusion_strength, self.normal_scale]).tobytes()
            # Every texture is sampled with the material's filter and wrap, so they are part of the
            # key whenever any texture is (not only the base colour's).
            textures = tuple(None if t is None else t.key for t in self.pbr_textures()[1:])
            sampling = (self.texture_filter, self.texture_wrap) if any(self.pbr_textures()) else None
            object.__setattr__(self, "key", (numbers, texture, self.model, self.alpha_mode, self.double_sided,
                                             textures, sampling, self.unlit))
        else:
            object.__setattr__(self, "key", (numbers, texture))

    def pbr_textures(self) -> tuple:
        """(base colour, metallic-roughness, occlusion, emissive, normal) textures, None where
        absent: texture units 0 to 4 on the GPU."""
        return (self.texture, self.metallic_roughness_texture, self.occlusion_texture, self.emissive_texture,
                self.normal_texture)


def dot3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", a, b)


def safe_length(v: np.ndarray) -> np.ndarray:
    """|v| for (..., 3) arrays, scaled by the largest component so the square cannot overflow
    or underflow (as in GLSL, where dot(v, v) overflows float32 once |v| > 1.8e19)."""
    v = np.asarray(v, dtype=np.float64)
    m = np.max(np.abs(v), axis=-1)
    scaled = v / np.where(m > 0.0, m, 1.0)[..., None]
    return m * np.sqrt(dot3(scaled, scaled))


def safe_normalize(v: np.ndarray) -> np.ndarray:
    """v / |v| for (..., 3) arrays; the zero vector where |v| <= MIN_LENGTH (never NaN)."""
    v = np.asarray(v, dtype=np.float64)
    length = safe_length(v)
    ok = length > MIN_LENGTH
    scale = np.where(ok, 1.0 / np.where(ok, length, 1.0), 0.0)
    return v * scale[..., None]


def safe_pow(x: np.ndarray, e: float) -> np.ndarray:
    """x**e for x > 0; for x <= 0 the limit from above: 1 if e == 0 else 0 (GLSL pow is undefined there)."""
    x = np.asarray(x, dtype=np.float64)
    positive = x > 0.0
    powered = np.power(np.where(positive, x, 1.0), e)
    return np.where(positive, powered, 1.0 if e == 0.0 else 0.0)


def light_vector(light: EyeLight, position: np.ndarray):
    """Unit vector l from the surface towards the light, and the distance d, for (N, 3) eye positions."""
    if light.kind == LIGHT_DIRECTIONAL:
        l = np.broadcast_to(light.position, position.shape)
        return l, np.zeros(position.shape[:-1])
    to_light = light.position - position
    distance = safe_length(to_light)
    resolution = POSITION_REL_EPS * np.maximum(safe_length(light.position), safe_length(position))
    apart = distance > resolution
    l = np.where(apart[..., None], to_light / np.where(apart, distance, 1.0)[..., None], 0.0)
    return l, distance


def attenuation_factor(light: EyeLight, distance: np.ndarray) -> np.ndarray:
    """1 / (a + b d + c d^2); scene validation guarantees a > 0, b, c >= 0, so never a division by 0."""
    if light.kind == LIGHT_DIRECTIONAL:
        return np.ones_like(distance)
    a, b, c = light.attenuation
    return 1.0 / (a + distance * (b + c * distance))


def spot_factor(light: EyeLight, l: np.ndarray) -> np.ndarray:
    """max(-l.axis, 0)^exponent inside the cone (-l.axis >= cos cutoff), 0 outside; 1 for other lights."""
    if light.kind != LIGHT_SPOT:
        return np.ones(l.shape[:-1])
    cos_angle = -dot3(l, light.axis)
    return np.where(cos_angle >= light.cos_cutoff, safe_pow(cos_angle, light.exponent), 0.0)


def specular_term(n, l, v, shininess: float, blinn: bool) -> np.ndarray:
    """S = max(r.v, 0)^shininess (Phong) or max(n.h, 0)^shininess (Blinn); 0 where l.n <= 0."""
    l_dot_n = dot3(l, n)
    if blinn:
        cos_spec = dot3(n, safe_normalize(l + v))
    else:
        r = 2.0 * l_dot_n[..., None] * n - l
        cos_spec = dot3(r, v)
    s = safe_pow(np.maximum(cos_spec, 0.0), shininess)
    return np.where(l_dot_n > 0.0, s, 0.0)


def _surface(position, normal, view, material: EyeMaterial, color):
    """The point in float64, unit n and v, and ka', kd', alpha' with the vertex colour applied."""
    ka, kd, alpha = material.ambient, material.diffuse, material.alpha
    if color is not None:
        color = np.asarray(color, dtype=np.float64)
        ka, kd, alpha = ka * color[..., :3], kd * color[..., :3], alpha * color[..., 3]
    return (np.asarray(position, dtype=np.float64), safe_normalize(normal), safe_normalize(view),
            ka, kd, alpha)


def shade(position, normal, view, material: EyeMaterial, lights, global_ambient, blinn: bool,
          color: np.ndarray | None = None, shadows=None) -> np.ndarray:
    """The lighting formula of docs/lighting.md at (N, 3) eye-space points; returns (N, 4) RGBA in [0, 1].

    normal: (N, 3), need not be unit (it is normalized here, as per fragment in GLSL);
    view: (N, 3) vectors towards the eye (normalized here); color: (N, 4) vertex colours c
    (None: 1), so that ka' = ka c, kd' = kd c and alpha' = alpha c_a; shadows: None, or per
    light None or (N,) the share of it that reaches each point (lighting.glsl's shadow_factor),
    which multiplies the light's f (attenuation times spot factor).
    """
    position, n, v, ka, kd, alpha = _surface(position, normal, view, material, color)
    rgb = np.broadcast_to(material.emissive + ka * np.asarray(global_ambient), position.shape).copy()
    for index, light in enumerate(lights):
        l, distance = light_vector(light, position)
        f = _shadowed(attenuation_factor(light, distance) * spot_factor(light, l), shadows, index)
        diffuse = np.maximum(dot3(l, n), 0.0)
        specular = specular_term(n, l, v, material.shininess, blinn)
        rgb += ka * light.ambient
        rgb += f[..., None] * (kd * light.diffuse * diffuse[..., None]
                               + material.specular * light.specular * specular[..., None])
    rgba = np.empty(position.shape[:-1] + (4,))
    rgba[..., :3] = np.clip(rgb, 0.0, 1.0)
    rgba[..., 3] = alpha
    return rgba


def _shadowed(f: np.ndarray, shadows, index: int) -> np.ndarray:
    """f times light `index`'s shadow factor, where there is one."""
    if shadows is None or shadows[index] is None:
        return f
    return f * shadows[index]


def shade_parts(position, normal, view, material: EyeMaterial, lights, global_ambient, blinn: bool,
                color: np.ndarray | None = None, shadows=None):
    """Gouraud and flat with a texture (lighting.glsl's shade_parts): ((N, 4) the terms the
    texture modulates, ka' Ga + sum(ka' La + f kd' Ld max(l.n, 0)), clamped, with alpha;
    (N, 3) those it does not, ke + sum(f ks Ls S), clamped). The fragment stage draws
    clamp(modulated t + added), alpha times t's."""
    position, n, v, ka, kd, alpha = _surface(position, normal, view, material, color)
    modulated = np.broadcast_to(ka * np.asarray(global_ambient), position.shape).copy()
    added = np.broadcast_to(material.emissive, position.shape).copy()
    for index, light in enumerate(lights):
        l, distance = light_vector(light, position)
        f = _shadowed(attenuation_factor(light, distance) * spot_factor(light, l), shadows, index)
        diffuse = np.maximum(dot3(l, n), 0.0)
        specular = specular_term(n, l, v, material.shininess, blinn)
        modulated += ka * light.ambient + f[..., None] * kd * light.diffuse * diffuse[..., None]
        added += f[..., None] * material.specular * light.specular * specular[..., None]
    rgba = np.empty(position.shape[:-1] + (4,))
    rgba[..., :3] = np.clip(modulated, 0.0, 1.0)
    rgba[..., 3] = alpha
    return rgba, np.clip(added, 0.0, 1.0)


def fresnel_schlick(f0: np.ndarray, v_dot_h: np.ndarray) -> np.ndarray:
    """F = f0 + (1 - f0) (1 - v.h)^5, (N, 3) from (N, 3) f0 and (N,) v.h in [0, 1]."""
    x = 1.0 - v_dot_h
    x2 = x * x
    return f0 + (1.0 - f0) * (x2 * x2 * x)[..., None]


def ggx_times_pi(alpha2: np.ndarray, n_dot_h: np.ndarray, n_cross_h: np.ndarray) -> np.ndarray:
    """pi D: GGX's alpha^2 / (pi ((n.h)^2 (alpha^2 - 1) + 1)^2) times pi, the denominator written
    alpha^2 (n.h)^2 + |n x h|^2 (the same number; no cancellation near n.h = 1). 0 where h = 0."""
    k = alpha2 * n_dot_h * n_dot_h + dot3(n_cross_h, n_cross_h)
    positive = k > 0.0
    return np.where(positive, alpha2 / np.where(positive, k * k, 1.0), 0.0)


def smith_visibility(alpha2: np.ndarray, n_dot_l: np.ndarray, n_dot_v: np.ndarray) -> np.ndarray:
    """The height-correlated Smith-GGX V = G / (4 n.l n.v), 0.5 / (n.l sqrt((n.v)^2 (1 - a2) + a2)
    + n.v sqrt((n.l)^2 (1 - a2) + a2)); positive where n.l > 0 (a2 > 0)."""
    ggx_v = n_dot_l * np.sqrt(n_dot_v * n_dot_v * (1.0 - alpha2) + alpha2)
    ggx_l = n_dot_v * np.sqrt(n_dot_l * n_dot_l * (1.0 - alpha2) + alpha2)
    total = ggx_v + ggx_l
    return np.where(total > 0.0, 0.5 / np.where(total > 0.0, total, 1.0), 0.0)


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """The sRGB transfer function's inverse (IEC 61966-2-1), per channel of values in [0, 1]."""
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, np.power((np.maximum(c, 0.04045) + 0.055) / 1.055, 2.4))


def perturbed_normal(normal: np.ndarray, tangent: np.ndarray, texel: np.ndarray, scale: float) -> np.ndarray:
    """(N, 3) the normal a normal map gives (glTF's): n unit, t made orthogonal to it and unit
    (Gram-Schmidt), b = w n x t; the texel's (2 rgb - 1) scaled by (scale, scale, 1) in the
    frame (t, b, n), unit. tangent: (N, 4) eye-space xyz and handedness w."""
    n = safe_normalize(normal)
    t = safe_normalize(tangent[:, :3] - n * dot3(n, tangent[:, :3])[:, None])
    b = np.cross(n, t) * tangent[:, 3:4]
    m = np.asarray(texel, dtype=np.float64)[:, :3] * 2.0 - 1.0
    return safe_normalize(t * (m[:, 0:1] * scale) + b * (m[:, 1:2] * scale) + n * m[:, 2:3])


def pbr_surface(material: EyeMaterial, count: int, color=None, texels=(None, None, None, None, None)):
    """Per point (count of them) the BRDF's inputs: (N, 4) base colour (the material's times the
    vertex colour `color` and the decoded base colour texel), (N,) metallic, roughness and
    occlusion, (N, 3) emissive; texels: the (N, 4) samples of pbr_textures(), None where absent."""
    base = np.broadcast_to(np.asarray(material.base_color, dtype=np.float64), (count, 4)).copy()
    metallic, roughness = np.full(count, material.metallic), np.full(count, material.roughness)
    occlusion, emissive = np.ones(count), np.broadcast_to(material.emissive, (count, 3)).copy()
    if color is not None:
        base *= np.asarray(color, dtype=np.float64)
    base_texel, mr_texel, occlusion_texel, emissive_texel = texels[:4]
    if base_texel is not None:
        base[:, :3] *= srgb_to_linear(base_texel[:, :3])
        base[:, 3] *= base_texel[:, 3]
    if mr_texel is not None:                   # glTF: roughness in G, metallic in B
        roughness, metallic = roughness * mr_texel[:, 1], metallic * mr_texel[:, 2]
    if occlusion_texel is not None:            # 1 + strength (R - 1)
        occlusion = 1.0 + material.occlusion_strength * (occlusion_texel[:, 0] - 1.0)
    if emissive_texel is not None:
        emissive *= srgb_to_linear(emissive_texel[:, :3])
    return base, metallic, roughness, occlusion, emissive


def shade_pbr(position, normal, view, lights, global_ambient, base, metallic, roughness, occlusion,
              emissive, clamp: bool = True, shadows=None) -> np.ndarray:
    """glTF 2.0's metallic-roughness BRDF (its Appendix B; docs/materials.md) at (N, 3) eye-space
    points, per light (f_diffuse + f_specular) pi C max(n.l, 0) f, plus Ga c_diff occlusion and
    emissive; returns (N, 3) RGB in [0, 1] (unclamped with clamp False: a tone map follows).
    The per-point inputs are pbr_surface's; shadows as shade's (each light's factor times f)."""
    position = np.asarray(position, dtype=np.float64)
    n, v = safe_normalize(normal), safe_normalize(view)
    c_diff = base[:, :3] * (1.0 - metallic)[:, None]
    f0 = PBR_DIELECTRIC_F0 * (1.0 - metallic)[:, None] + base[:, :3] * metallic[:, None]   # mix(0.04, base, m)
    alpha = np.maximum(roughness * roughness, PBR_MIN_ALPHA)
    alpha2 = alpha * alpha
    rgb = emissive + np.asarray(global_ambient) * c_diff * occlusion[:, None]
    n_dot_v = np.clip(dot3(n, v), 0.0, 1.0)
    for index, light in enumerate(lights):
        l, distance = light_vector(light, position)
        f = _shadowed(attenuation_factor(light, distance) * spot_factor(light, l), shadows, index)
        n_dot_l = dot3(n, l)
        lit = n_dot_l > 0.0
        n_dot_l = np.clip(n_dot_l, 0.0, 1.0)
        h = safe_normalize(l + v)
        fresnel = fresnel_schlick(f0, np.clip(dot3(v, h), 0.0, 1.0))
        specular = ggx_times_pi(alpha2, dot3(n, h), np.cross(n, h)) * smith_visibility(alpha2, n_dot_l, n_dot_v)
        brdf = (1.0 - fresnel) * c_diff + fresnel * specular[..., None]      # pi (f_diffuse + f_specular)
        rgb += np.where(lit, f, 0.0)[..., None] * (brdf * light.diffuse * n_dot_l[..., None])
    return np.clip(rgb, 0.0, 1.0) if clamp else rgb      # a tone map takes the unclamped colour


def pbr_alpha(material: EyeMaterial, alpha: np.ndarray) -> np.ndarray:
    """The fragment alpha by alpha_mode: blend keeps it, opaque 1, mask 1 at or above the cutoff
    and 0 below (the fragment discarded)."""
    if material.alpha_mode == "blend":
        return alpha
    if material.alpha_mode == "mask":
        return np.where(alpha >= material.alpha_cutoff, 1.0, 0.0)
    return np.ones_like(alpha)


def linear_to_srgb(c: np.ndarray) -> np.ndarray:
    """The sRGB transfer function (IEC 61966-2-1) of linear values, clamped to [0, 1] first."""
    c = np.clip(np.asarray(c, dtype=np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(np.maximum(c, 0.0031308), 1.0 / 2.4) - 0.055)


def tonemap_pbr_neutral(color: np.ndarray) -> np.ndarray:
    """Khronos PBR Neutral (the Khronos 3D Commerce tone mapper), (N, 3) linear to (N, 3) in [0, 1]."""
    color = np.maximum(np.asarray(color, dtype=np.float64), 0.0)
    start, desaturation = 0.8 - 0.04, 0.15
    x = color.min(axis=-1)
    offset = np.where(x < 0.08, x - 6.25 * x * x, 0.04)
    color = color - offset[..., None]
    peak = color.max(axis=-1)
    d = 1.0 - start
    new_peak = 1.0 - d * d / (peak + d - start)
    compressed = peak >= start
    scaled = color * np.where(compressed, new_peak / np.where(compressed, peak, 1.0), 1.0)[..., None]
    g = 1.0 - 1.0 / (desaturation * (peak - new_peak) + 1.0)
    mixed = scaled + (new_peak[..., None] - scaled) * g[..., None]
    return np.where(compressed[..., None], mixed, color)


# Stephen Hill's fit of the ACES RRT and ODT (sRGB primaries in and out), as the glTF sample
# viewer's "ACES Hill": rows of the input and output matrices.
ACES_INPUT = np.array([[0.59719, 0.35458, 0.04823], [0.07600, 0.90834, 0.01566], [0.02840, 0.13383, 0.83777]])
ACES_OUTPUT = np.array([[1.60475, -0.53108, -0.07367], [-0.10208, 1.10813, -0.00605], [-0.00327, -0.07276, 1.07602]])


def tonemap_aces(color: np.ndarray) -> np.ndarray:
    """ACES (Hill's fit), (N, 3) linear to (N, 3) in [0, 1]."""
    color = np.asarray(color, dtype=np.float64) @ ACES_INPUT.T
    color = (color * (color + 0.0245786) - 0.000090537) / (color * (0.983729 * color + 0.4329510) + 0.238081)
    return np.clip(color @ ACES_OUTPUT.T, 0.0, 1.0)


TONEMAPPERS = {"khronos-pbr-neutral": tonemap_pbr_neutral, "aces": tonemap_aces}
# The shaders' switch of each: output_color in lighting.glsl.
OUTPUT_DEFINES = {"srgb": "OUTPUT_SRGB", "khronos-pbr-neutral": "TONEMAP_NEUTRAL", "aces": "TONEMAP_ACES"}


def output_color(rgb: np.ndarray, encoding: str, tonemap: str) -> np.ndarray:
    """(N, 3) fragment (or background) colours as the colour output takes them: the tone map,
    if any, then the encoding ("linear": as they are)."""
    if tonemap != "none":
        rgb = TONEMAPPERS[tonemap](rgb)
    return linear_to_srgb(rgb) if encoding == "srgb" else rgb


def view_vectors(position: np.ndarray, viewer_at_infinity: bool) -> np.ndarray:
    """Vector towards the eye: -p for a perspective camera, +z for ortho (the eye is at infinity)."""
    if viewer_at_infinity:
        return np.broadcast_to(np.array([0.0, 0.0, 1.0]), np.shape(position))
    return -np.asarray(position, dtype=np.float64)


def to_unorm8(color: np.ndarray) -> np.ndarray:
    """Float colour in [0, 1] to 8 bits as llvmpipe stores it in a UNORM8 target.

    round(clip(c) * 255) with the product taken in float32 and ties to even (GL allows
    either tie rule; llvmpipe clears 0.3 to 76, not 77, and this matches it exactly).
    """
    scaled = np.clip(np.asarray(color, dtype=np.float32), 0.0, 1.0) * np.float32(255.0)
    return np.rint(scaled).astype(np.uint8)

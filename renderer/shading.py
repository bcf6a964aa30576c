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
GLSL_CONSTANTS = {**{f"LIGHT_{kind.name.upper()}": kind.number for kind in LIGHT_KINDS.values()},
                  "MIN_LENGTH": MIN_LENGTH, "POSITION_REL_EPS": POSITION_REL_EPS}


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
    key: tuple = field(init=False, repr=False)

    def __post_init__(self):
        for name in ("ambient", "diffuse", "specular", "emissive"):    # copies, read-only: the key stays true
            array = np.array(getattr(self, name), dtype=np.float64)
            array.flags.writeable = False
            object.__setattr__(self, name, array)
        numbers = np.concatenate([self.ambient, self.diffuse, self.specular, self.emissive,
                                  (self.shininess, self.alpha)]).tobytes()
        texture = None if self.texture is None else (self.texture.key, self.texture_filter, self.texture_wrap)
        object.__setattr__(self, "key", (numbers, texture))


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

"""Each light kind once: its number in the shaders, the fields it takes, how it moves into eye
space and the shader feature it needs. Scene validation (scene.py), the prepared frame
(prepare.py) and the shader variants (gl.py) all read this table.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

MAX_LIGHTS = 8          # the shaders' light arrays hold at most this many

# A light's shadow settings (scene.Light; renderer.shadows makes the maps, imported only for a frame
# with a shadowed light).
SHADOW_FILTERS = ("hard", "pcf")
DEFAULT_MAP_SIZE = 2048
MAP_SIZE_RANGE = (256, 16384)        # powers of two; the GPU's GL_MAX_TEXTURE_SIZE may be lower
# shadow_bias: the receiving point moves along its normal (towards the light's side) by
# shadow_bias x (1 + pcf radius) texel footprints before the look-up. A hard look-up reads the
# nearest texel, off by up to half a texel, which on a surface at angle theta to the light is
# tan(theta) / 2 texels of depth; the offset separates the point from its own surface by
# bias / cos(theta) texels along the ray, so any bias above 1/2 clears it at every angle (docs/shadows.md).
DEFAULT_SHADOW_BIAS = 1.0
SHADOW_BIAS_MAX = 64.0
DEFAULT_PCF_RADIUS = 1
PCF_RADIUS_MAX = 8
# Beyond the normal offset, a stored depth must be below the point's by this much (D24 steps:
# the map's depth buffer) to shadow it: the float32 rounding of the two depths.
DEPTH_SLACK = 4.0 / (2 ** 24 - 1)


@dataclass(frozen=True)
class LightKind:
    """One kind of light: its scene name, shader number, fields and shader define."""
    name: str                     # the scene's `type`
    number: int                   # LIGHT_<NAME> in the shaders (injected as a define)
    fields: tuple[str, ...]       # the kind's own fields (besides type, colours and space)
    required: tuple[str, ...]     # those of them without a default
    define: str | None = None     # shader feature compiled in when a frame has a light of this kind


# Fields some kinds take; a kind that does not take one rejects it (a typo-like mistake).
KIND_FIELDS = ("position", "direction", "attenuation", "cutoff", "exponent")

LIGHT_KINDS: dict[str, LightKind] = {kind.name: kind for kind in (
    LightKind("point", 0, ("position", "attenuation"), ("position",)),
    LightKind("directional", 1, ("direction",), ("direction",), define="HAS_DIRECTIONAL"),
    LightKind("spot", 2, ("position", "direction", "attenuation", "cutoff", "exponent"),
              ("position", "direction"), define="HAS_SPOT"),
)}
LIGHT_POINT, LIGHT_DIRECTIONAL, LIGHT_SPOT = (LIGHT_KINDS[k].number for k in ("point", "directional", "spot"))
NO_ATTENUATION = (1.0, 0.0, 0.0)


@dataclass(frozen=True, eq=False)
class EyeLight:
    """One light as the shaders take it: eye-space position/axis, colours, attenuation, spot terms."""
    kind: int                  # LightKind.number
    position: np.ndarray       # (3,) eye space; for directional: unit vector *towards* the light
    axis: np.ndarray           # (3,) eye space unit spot axis (the way the light points); zeros otherwise
    ambient: np.ndarray        # (3,) La
    diffuse: np.ndarray        # (3,) Ld
    specular: np.ndarray       # (3,) Ls
    attenuation: np.ndarray    # (3,) a, b, c of 1 / (a + b d + c d^2); (1, 0, 0) for directional
    cos_cutoff: float          # cos of the spot half-angle; -1 for non-spot lights
    exponent: float            # spot falloff exponent; 0 for non-spot lights
    # What stands for all but the position and axis, by their exact bits: eye_light's, or one made
    # here from the arrays.
    key: tuple | None = field(default=None, repr=False)

    def __post_init__(self):
        if self.key is None:
            numbers = np.concatenate([self.ambient, self.diffuse, self.specular, self.attenuation,
                                      (self.cos_cutoff, self.exponent)]).tobytes()
            object.__setattr__(self, "key", (self.kind, numbers))


def unit_direction(direction, to_eye: np.ndarray) -> np.ndarray:
    """to_eye[:3, :3] @ direction, normalized; the direction is divided by its largest component
    first, so that components of 1e-170 cannot underflow to a zero norm when squared."""
    d = np.asarray(direction, dtype=np.float64)
    moved = to_eye[:3, :3] @ (d / np.max(np.abs(d)))
    return moved / np.linalg.norm(moved)


_ZERO = np.zeros(3)                    # the position or axis a kind has not (shared: read-only)
_IDENTITY = np.eye(4)                  # camera-space lights are in eye space already
_ZERO.flags.writeable = _IDENTITY.flags.writeable = False


class LightTerms(NamedTuple):
    """What a scene light gives the shaders whatever the camera: EyeLight's fields but the
    position and the axis."""
    kind: int
    ambient: np.ndarray
    diffuse: np.ndarray
    specular: np.ndarray
    attenuation: np.ndarray
    cos_cutoff: float
    exponent: float
    key: tuple


def light_terms(light) -> LightTerms:
    """The camera-free half of eye_light: the colours, attenuation and spot terms, read-only."""
    kind = LIGHT_KINDS[light.type]
    attenuation = light.attenuation if "attenuation" in kind.fields else NO_ATTENUATION
    spot = kind.number == LIGHT_SPOT
    numbers = (*light.ambient, *light.diffuse, *light.specular, *attenuation,
               *((light.cutoff, light.exponent) if spot else ()))
    ambient, diffuse, specular, attenuation = _read_only(np.array(numbers[:12], float).reshape(4, 3))
    return LightTerms(kind.number, ambient, diffuse, specular, attenuation,
                      float(np.cos(np.radians(light.cutoff))) if spot else -1.0,
                      float(light.exponent) if spot else 0.0,
                      (kind.number, struct.pack(f"{len(numbers)}d", *numbers)))   # the scene light's numbers


def eye_light(light, view: np.ndarray, terms: LightTerms) -> EyeLight:
    """A scene light moved into eye space (world lights through V; camera lights as given):
    a position moves as a point, a direction as a vector. terms: its light_terms (kept by the caller)."""
    kind = LIGHT_KINDS[light.type]
    to_eye = view if light.space == "world" else _IDENTITY
    position = axis = _ZERO
    if "position" in kind.fields:
        position = (to_eye @ np.array((*light.position, 1.0)))[:3]
    if "direction" in kind.fields:
        travel = unit_direction(light.direction, to_eye)
        if kind.number == LIGHT_DIRECTIONAL:
            position = -travel          # the shaders want the way towards the light
        else:
            axis = travel
    return EyeLight(terms.kind, position, axis, *terms[1:])


def _read_only(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array

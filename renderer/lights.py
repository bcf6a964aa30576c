"""Each light kind once: its number in the shaders, the fields it takes, how it moves into eye
space, the shader feature it needs and the uniforms it fills. Scene validation (scene.py), the
prepared frame (prepare.py), the shader defines and the uniform upload (gl.py) all read this table.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

MAX_LIGHTS = 8          # the shaders' uniform arrays hold this many lights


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


@dataclass(frozen=True)
class EyeLight:
    """One light as uploaded: eye-space position/axis, colours, attenuation, spot terms."""
    kind: int                  # LightKind.number
    position: np.ndarray       # (3,) eye space; for directional: unit vector *towards* the light
    axis: np.ndarray           # (3,) eye space unit spot axis (the way the light points); zeros otherwise
    ambient: np.ndarray        # (3,) La
    diffuse: np.ndarray        # (3,) Ld
    specular: np.ndarray       # (3,) Ls
    attenuation: np.ndarray    # (3,) a, b, c of 1 / (a + b d + c d^2); (1, 0, 0) for directional
    cos_cutoff: float          # cos of the spot half-angle; -1 for non-spot lights
    exponent: float            # spot falloff exponent; 0 for non-spot lights


def unit_direction(direction, to_eye: np.ndarray) -> np.ndarray:
    """to_eye[:3, :3] @ direction, normalized; the direction is divided by its largest component
    first, so that components of 1e-170 cannot underflow to a zero norm when squared."""
    d = np.asarray(direction, dtype=np.float64)
    moved = to_eye[:3, :3] @ (d / np.max(np.abs(d)))
    return moved / np.linalg.norm(moved)


_ZERO = np.zeros(3)                    # the position or axis a kind has not (shared: read-only)
_IDENTITY = np.eye(4)                  # camera-space lights are in eye space already
_ZERO.flags.writeable = _IDENTITY.flags.writeable = False


def eye_light(light, view: np.ndarray) -> EyeLight:
    """A scene light moved into eye space (world lights through V; camera lights as given):
    a position moves as a point, a direction as a vector."""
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
    ambient, diffuse, specular, attenuation, cos_cutoff, exponent = _camera_free_part(light, kind)
    return EyeLight(kind=kind.number, position=position, axis=axis, ambient=ambient, diffuse=diffuse,
                    specular=specular, attenuation=attenuation, cos_cutoff=cos_cutoff, exponent=exponent)


def _camera_free_part(light, kind: LightKind) -> tuple:
    """(ambient, diffuse, specular, attenuation, cos_cutoff, exponent) of a scene light, the
    arrays read-only and the same objects for the same numbers (their bits: -0.0 is not 0.0),
    so that a new camera builds none of them and the GPU backend knows them again."""
    found = _FREE_PARTS.get(id(light))
    if found is not None and found[0] is light:  # the scene's own Light again (frozen: the same numbers)
        return found[1]
    attenuation = light.attenuation if "attenuation" in kind.fields else NO_ATTENUATION
    cutoff = (light.cutoff,) if "cutoff" in kind.fields else ()
    exponent = (light.exponent,) if "exponent" in kind.fields else ()
    numbers = (*light.ambient, *light.diffuse, *light.specular, *attenuation, *cutoff, *exponent)
    part = _camera_free_of(_Numbers(kind.number, struct.pack(f"{len(numbers)}d", *numbers), numbers))
    if len(_FREE_PARTS) >= 64:
        _FREE_PARTS.clear()
    _FREE_PARTS[id(light)] = (light, part)      # the entry holds the Light, so its id stays its own
    return part


# id(Light) -> (the Light, its _camera_free_part): a new camera over the same scene's lights.
_FREE_PARTS: dict[int, tuple] = {}


class _Numbers:
    """A cache argument: a light kind and its numbers, compared by their exact bits."""
    __slots__ = ("kind", "bits", "values")

    def __init__(self, kind: int, bits: bytes, values: tuple):
        self.kind, self.bits, self.values = kind, bits, values

    def __hash__(self) -> int:
        return hash((self.kind, self.bits))

    def __eq__(self, other) -> bool:
        return self.kind == other.kind and self.bits == other.bits


@lru_cache(maxsize=256)
def _camera_free_of(numbers: _Numbers) -> tuple:
    values = numbers.values
    arrays = [np.asarray(values[start:start + 3], float) for start in (0, 3, 6, 9)]
    for array in arrays:
        array.flags.writeable = False
    spot = numbers.kind == LIGHT_SPOT
    cos_cutoff = float(np.cos(np.radians(values[12]))) if spot else -1.0
    exponent = float(values[13]) if spot else 0.0
    return (*arrays, cos_cutoff, exponent)


def light_defines(lights: tuple[EyeLight, ...]) -> dict[str, object]:
    """The shader features these lights need: NUM_LIGHTS, each kind's define, HAS_ATTENUATION."""
    defines: dict[str, object] = {"NUM_LIGHTS": len(lights)}
    numbers = {light.kind for light in lights}
    for kind in LIGHT_KINDS.values():
        if kind.define and kind.number in numbers:
            defines[kind.define] = True
    if any(tuple(light.attenuation) != NO_ATTENUATION for light in lights):
        defines["HAS_ATTENUATION"] = True
    return defines


# The per-light uniform arrays: (GLSL name, dtype, EyeLight field).
LIGHT_UNIFORMS = (
    ("u_light_kind", "i4", "kind"),
    ("u_light_position", "f4", "position"),
    ("u_light_ambient", "f4", "ambient"),
    ("u_light_diffuse", "f4", "diffuse"),
    ("u_light_attenuation", "f4", "attenuation"),
    ("u_light_axis", "f4", "axis"),
    ("u_light_cos_cutoff", "f4", "cos_cutoff"),
    ("u_light_exponent", "f4", "exponent"),
)


def light_uniforms(lights: tuple[EyeLight, ...], wanted: frozenset | None = None) -> list[tuple[str, bytes]]:
    """(uniform name, bytes) of every per-light array, float32 or int32, in light order; only
    the names in `wanted` when given (those a program has). Packed by struct from Python
    numbers: the same bytes as NumPy's float32 and int32 arrays, without a NumPy call per array
    (a new camera's frame converts the eye-space positions and axes)."""
    if not lights:
        return []
    uniforms = []
    for name, dtype, field in LIGHT_UNIFORMS:
        if wanted is None or name in wanted:
            values = [getattr(light, field) for light in lights]
            if isinstance(values[0], np.ndarray):              # the (3,) arrays; else numbers
                values = [x for array in values for x in array.tolist()]
            uniforms.append((name, struct.pack(f"{len(values)}{_STRUCT_CODES[dtype]}", *values)))
    return uniforms


_STRUCT_CODES = {"f4": "f", "i4": "i"}

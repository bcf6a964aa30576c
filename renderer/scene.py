"""The scene model: validated, GL-free dataclasses for what one frame shows.

Owns Camera, Light, Material, SceneObject and Scene, their validation (every
error is a SceneError naming the field path and the bad value), the dict round
trip ``Scene.from_dict`` / ``Scene.to_dict`` and the TOML loader ``load_scene``.
"""
from __future__ import annotations

import math
import numbers
import os
from contextlib import contextmanager
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Iterator, Mapping

import numpy as np

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10 needs the backport
    import tomli as tomllib  # type: ignore[no-redef]

from renderer import geometry, limits
from renderer.errors import SceneError
from renderer.formats import BEZIER_EXTENSIONS, MESH_EXTENSIONS
from renderer.inputs import check_regular, read_regular, show_path
from renderer.lights import (DEFAULT_MAP_SIZE, DEFAULT_PCF_RADIUS, DEFAULT_SHADOW_BIAS, KIND_FIELDS, LIGHT_KINDS,
                             MAP_SIZE_RANGE, MAX_LIGHTS, NO_ATTENUATION, PCF_RADIUS_MAX, SHADOW_BIAS_MAX,
                             SHADOW_FILTERS)
from renderer.shading import ENVIRONMENT_SAMPLES_MAX
from renderer.ranges import (ATTENUATION_MIN_A, COLOUR_MAX, EXPONENT_MAX, FLOAT32_MAX, SCALE_RATIO_MAX,
                             SIZE_MIN)

__all__ = [
    "Camera",
    "Light",
    "Material",
    "SceneObject",
    "Scene",
    "load_scene",
    "as_scene",
    "MAX_LIGHTS",
    "BUILTIN_MESHES",
    "BUILTIN_BEZIERS",
    "MESH_EXTENSIONS",
    "BEZIER_EXTENSIONS",
]

BUILTIN_MESHES = ("sphere", "cube", "plane")
BUILTIN_BEZIERS = ("teapot",)
PROJECTIONS = ("perspective", "frustum", "ortho", "intrinsics")
LIGHT_TYPES = tuple(LIGHT_KINDS)
LIGHT_SPACES = ("world", "camera")
SHADINGS = ("flat", "gouraud", "phong")
TEXTURE_FILTERS = ("mipmap", "linear", "nearest")
TEXTURE_WRAPS = ("repeat", "clamp", "mirror")
LIGHTING_MODELS = ("phong", "blinn")
MATERIAL_MODELS = ("phong", "pbr")
# The colour output: linear as shaded (the default), or sRGB-encoded; a tone map first, if any
# (renderer/shading.py, docs/materials.md).
OUTPUT_ENCODINGS = ("linear", "srgb")
TONEMAPS = ("none", "khronos-pbr-neutral", "aces")
# How an object draws its file's metallic-roughness (glTF) materials: as they are, or mapped onto
# Blinn-Phong (ks = 0.04 (1 - m) + base m, shininess = 2 / r^4 - 2), the mapping before PBR.
OBJECT_MATERIALS = ("pbr", "phong")
ALPHA_MODES = ("opaque", "mask", "blend")
# Each material model's own fields (emissive is both's): a field of the other model, given with
# a value other than its default, is an error, like a typo.
# texture_filter and texture_wrap are both's: they sample every texture of the material.
PHONG_FIELDS = ("ambient", "diffuse", "specular", "shininess", "alpha", "texture")
# The PBR textures, glTF's: base colour and emissive sRGB-encoded RGB(A), the others linear data
# (metallic in B, roughness in G; occlusion in R).
PBR_TEXTURES = ("base_color_texture", "metallic_roughness_texture", "occlusion_texture", "emissive_texture",
                "normal_texture")
PBR_FIELDS = ("base_color", "metallic", "roughness", "alpha_mode", "alpha_cutoff", "double_sided",
              "occlusion_strength", "normal_scale") + PBR_TEXTURES
NORMAL_SCALE_MAX = 100.0          # |normal_scale|: glTF sets no bound; beyond this it is surely a mistake

# |up x dir| <= _PARALLEL_TOL * |up| |dir| counts as parallel: look_at would divide by ~0.
_PARALLEL_TOL = 1e-12
_SHOW_LIMIT = 80                                 # longest value shown in a message
_KEY_LIMIT = 40                                  # longest key shown in a field path
_SHOW_DEPTH = 3                                  # nesting shown in a message; deeper is "[...]"


# --------------------------------------------------------------------------- messages

def _show(value: Any, depth: int = 0) -> str:
    """The value as the user wrote it: lists in TOML style, floats by repr, bools as TOML.

    At most _SHOW_LIMIT characters and _SHOW_DEPTH levels: a 10 MB string or a list
    nested 400 deep is shown by its start, and is never formatted whole.
    """
    if isinstance(value, np.ndarray):
        value = value.ravel()[:_SHOW_LIMIT].tolist()      # never the whole of a huge array
    elif isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, (list, tuple, Mapping)):
        if depth >= _SHOW_DEPTH:
            return "{...}" if isinstance(value, Mapping) else "[...]"
        items = value.items() if isinstance(value, Mapping) else value
        parts, length = [], 0
        for item in items:
            part = (f"{_key(item[0])}: {_show(item[1], depth + 1)}" if isinstance(value, Mapping)
                    else _show(item, depth + 1))
            parts.append(part)
            length += len(part) + 2
            if length > _SHOW_LIMIT:
                break
        text = ", ".join(parts)
        text = f"a table {{{text}}}" if isinstance(value, Mapping) else f"[{text}]"
    elif isinstance(value, str):
        text = repr(value[: _SHOW_LIMIT])
    else:
        text = repr(value)
    if len(text) > _SHOW_LIMIT:
        text = text[: _SHOW_LIMIT - 3] + "..."
    return text


def _cut(text: str) -> str:
    return text if len(text) <= _SHOW_LIMIT else text[: _SHOW_LIMIT - 3] + "..."


def _key(name: Any) -> str:
    """A table key for a field path, cut to _KEY_LIMIT characters."""
    text = name if isinstance(name, str) else _show(name)
    return text if len(text) <= _KEY_LIMIT else text[: _KEY_LIMIT - 3] + "..."


def _err(field_path: str, message: str) -> SceneError:
    return SceneError(f"{field_path}: {message}" if field_path else message)


@contextmanager
def _within(prefix: str) -> Iterator[None]:
    """Prefix the field path of any SceneError raised inside (``near`` -> ``camera.near``)."""
    try:
        yield
    except SceneError as err:
        raise SceneError(f"{prefix}.{err}") from None


# --------------------------------------------------------------------------- value checks

def _is_number(value: Any) -> bool:
    # bool is an int subclass in Python, but `fovy = true` is a mistake, not 1.0
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _to_float(value: Any, name: str, shown: Any) -> float:
    try:
        return float(value)
    except OverflowError:  # a TOML integer too large for a double
        raise _err(name, f"must be finite, got {_show(shown)}") from None


def _number(value: Any, name: str, *, allow_inf: bool = False) -> float:
    """A finite Python float (or +-inf where allowed); bools and strings are rejected."""
    if not _is_number(value):
        raise _err(name, f"expected a number, got {_show(value)}")
    x = _to_float(value, name, value)
    if math.isnan(x) or (math.isinf(x) and not allow_inf):
        raise _err(name, f"must be finite, got {_show(value)}")
    return x


def _bounded(value: Any, name: str, limit: float) -> float:
    """A finite number with |x| <= limit (what the float32 pipeline carries, ranges.py)."""
    x = _number(value, name)
    if abs(x) > limit:
        raise _err(name, f"must be within +-{limit:g} (the float32 range the GPU carries), "
                         f"got {_show(value)}")
    return x


def _vector(value: Any, n: int, name: str, limit: float = math.inf) -> tuple[float, ...]:
    """A tuple of n finite Python floats with |x| <= limit from a list, tuple or 1-D array.

    Positions need no limit here: prepare_frame checks every matrix and eye-space light
    position against float32's range, where the whole transform is known."""
    if isinstance(value, np.ndarray):
        items = value.tolist() if value.ndim == 1 else None
    elif isinstance(value, (list, tuple)):
        items = list(value)
    else:
        items = None
    if items is None or len(items) != n or not all(_is_number(v) for v in items):
        raise _err(name, f"expected {n} numbers, got {_show(value)}")
    xs = tuple(_to_float(v, name, value) for v in items)
    if not all(math.isfinite(x) for x in xs):
        raise _err(name, f"must be finite, got {_show(value)}")
    if any(abs(x) > limit for x in xs):
        raise _err(name, f"components must be within +-{limit:g} (the float32 range the GPU "
                         f"carries), got {_show(value)}")
    return xs


def _colour(value: Any, n: int, name: str, *, upper: float | None = None) -> tuple[float, ...]:
    xs = _vector(value, n, name, limit=math.inf)
    if any(x < 0.0 for x in xs):
        raise _err(name, f"colour components must be >= 0, got {_show(value)}")
    upper = COLOUR_MAX if upper is None else upper
    if any(x > upper for x in xs):
        raise _err(name, f"colour components must be in [0, {upper:g}], got {_show(value)}")
    return xs


def _choice(value: Any, allowed: tuple[str, ...], name: str) -> str:
    if not isinstance(value, str):
        raise _err(name, f"expected a string, got {_show(value)}")
    if value not in allowed:
        raise _err(name, f"unknown value {_show(value)} (allowed: {', '.join(allowed)})")
    return value


def _flag(value: Any, name: str) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise _err(name, f"expected true or false, got {_show(value)}")
    return bool(value)


def _integer(value: Any, name: str, minimum: int) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise _err(name, f"expected an integer, got {_show(value)}")
    k = int(value)
    if k < minimum:
        raise _err(name, f"must be >= {minimum}, got {_show(value)}")
    return k


def _same(value: Any, default: Any) -> bool:
    """value is the field's default (a list or array equal to a default tuple counts)."""
    if isinstance(default, tuple):
        return isinstance(value, (list, tuple, np.ndarray)) and len(value) == len(default) and \
            all(_is_number(v) and v == d for v, d in zip(value, default))
    if default is None:
        return value is None
    if isinstance(default, bool):
        return value is default
    if isinstance(default, float):
        return _is_number(value) and value == default
    return isinstance(value, type(default)) and value == default


def _norm(v: tuple[float, ...]) -> float:
    return math.hypot(*v)      # hypot neither overflows nor underflows on the way


def _cross(a: tuple[float, ...], b: tuple[float, ...]) -> tuple[float, float, float]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _file_source(value: Any, name: str, builtins: tuple[str, ...],
                 extensions: tuple[str, ...], kind: str) -> str:
    """A built-in name unchanged, or an existing file with a known extension as an absolute path."""
    if isinstance(value, os.PathLike):
        value = os.fspath(value)
    if not isinstance(value, str) or not value:
        raise _err(name, f"expected a built-in {kind} name ({', '.join(builtins)}) "
                         f"or a file path, got {_show(value)}")
    if value in builtins:
        return value
    if "\x00" in value:
        raise _err(name, f"the path contains a NUL byte, got {_show(value)}")
    path = _expand(value, name)
    if not path.is_absolute():        # direct construction: relative to the working directory
        path = Path.cwd() / path
    if path.suffix.lower() not in extensions:
        raise _err(name, f"unsupported {kind} file extension {_show(path.suffix)} "
                         f"(allowed: {', '.join(extensions)}; or a built-in: "
                         f"{', '.join(builtins)}), got {show_path(path)!r}")
    check_regular(path, name)         # missing, a symlink loop, a directory, a FIFO: one line each
    try:
        return str(path.resolve(strict=True))
    except (OSError, RuntimeError) as exc:   # replaced between the check and here
        raise _err(name, f"cannot resolve {show_path(path)} ({exc})") from None


def _image_file(value: Any, name: str) -> str:
    """An existing regular file (any image Pillow reads) as an absolute path."""
    if isinstance(value, os.PathLike):
        value = os.fspath(value)
    if not isinstance(value, str) or not value:
        raise _err(name, f"expected an image file path (or, in Python, a uint8 array or PIL image), "
                         f"got {_show(value)}")
    if "\x00" in value:
        raise _err(name, f"the path contains a NUL byte, got {_show(value)}")
    path = _expand(value, name)
    if not path.is_absolute():
        path = Path.cwd() / path
    check_regular(path, name)
    return str(path.resolve())


def _expand(value: str | os.PathLike, name: str) -> Path:
    """Path(value) with ~ expanded; an unknown ~user (or no home directory) is named, not a RuntimeError."""
    try:
        return Path(value).expanduser()
    except RuntimeError:
        raise _err(name, f"cannot expand '~' (no such user or home directory) in "
                         f"{show_path(value)!r}") from None


def _set(obj: Any, name: str, value: Any) -> None:
    object.__setattr__(obj, name, value)     # frozen dataclasses normalise in __post_init__


# --------------------------------------------------------------------------- dataclasses

@dataclass(frozen=True)
class Camera:
    """Viewer and projection. Vectors are world-space (x, y, z); angles in degrees.

    perspective uses fovy (vertical, degrees) and aspect (None: width / height of
    the render); frustum and ortho use left/right/bottom/top on the near plane;
    intrinsics uses fx, fy, cx, cy in pixels of the render (OpenCV's K: pixel
    centres at integer coordinates, x right, y down; transforms.intrinsics).
    far may be math.inf for every projection but ortho (the infinite far plane).
    """
    eye: tuple[float, float, float] = (0.0, 0.0, 5.0)
    target: tuple[float, float, float] = (0.0, 0.0, 0.0)
    up: tuple[float, float, float] = (0.0, 1.0, 0.0)
    projection: str = "perspective"
    fovy: float = 45.0
    aspect: float | None = None
    near: float = 0.1
    far: float = 100.0
    left: float | None = None
    right: float | None = None
    bottom: float | None = None
    top: float | None = None
    fx: float | None = None
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None
    reverse_z: bool = False

    def __post_init__(self) -> None:
        p = "camera."
        raw = {f.name: getattr(self, f.name) for f in fields(self)}   # as given, for messages
        projection = _choice(self.projection, PROJECTIONS, p + "projection")
        _set(self, "projection", projection)
        eye = _vector(self.eye, 3, p + "eye")
        target = _vector(self.target, 3, p + "target")
        up = _vector(self.up, 3, p + "up")
        _set(self, "eye", eye)
        _set(self, "target", target)
        _set(self, "up", up)

        fovy = _number(self.fovy, p + "fovy")
        if not 0.0 < fovy < 180.0:
            raise _err(p + "fovy", f"must be in (0, 180) degrees, got {_show(self.fovy)}")
        _set(self, "fovy", fovy)
        if self.aspect is not None:
            if projection != "perspective":
                takes = ("intrinsics takes fx, fy, cx, cy" if projection == "intrinsics"
                         else "frustum and ortho take left/right/bottom/top")
                raise _err(p + "aspect", f"only for the perspective projection ({takes}), "
                                         f"got {_show(self.aspect)}")
            aspect = _number(self.aspect, p + "aspect")
            if not SIZE_MIN <= aspect <= 1.0 / SIZE_MIN:
                raise _err(p + "aspect", f"must be in [{SIZE_MIN:g}, {1.0 / SIZE_MIN:g}], "
                                         f"got {_show(self.aspect)}")
            _set(self, "aspect", aspect)

        near = _number(self.near, p + "near")
        far = _number(self.far, p + "far", allow_inf=True)
        if far == -math.inf:
            raise _err(p + "far", f"must be finite or inf, got {_show(self.far)}")
        if far == math.inf and projection == "ortho":
            raise _err(p + "far", f"must be finite for the ortho projection (inf is only for "
                                  f"perspective, frustum and intrinsics), got {_show(self.far)}")
        if projection != "ortho" and near <= 0.0:
            raise _err(p + "near", f"must be > 0, got {_show(self.near)}")
        if projection != "ortho" and near < SIZE_MIN:
            raise _err(p + "near", f"must be >= {SIZE_MIN:g} (smaller is lost in float32 depth), "
                                   f"got {_show(self.near)}")
        if far <= near:
            raise _err(p + "far", f"must be > near = {near!r}, got {_show(self.far)}")
        _set(self, "near", near)
        _set(self, "far", far)

        bounds = ("left", "right", "bottom", "top")
        takes = {"perspective": "fovy and aspect", "intrinsics": "fx, fy, cx and cy"}
        for b in bounds:
            value = getattr(self, b)
            if projection in takes:
                if value is not None:
                    raise _err(p + b, f"only for the frustum and ortho projections "
                                      f"({projection} takes {takes[projection]}), got {_show(value)}")
            elif value is None:
                raise _err(p + b, f"required for the {projection} projection")
            else:
                _set(self, b, _number(value, p + b))
        self._check_intrinsics(takes)
        if projection not in takes:
            if self.left == self.right:
                raise _err(p + "right", f"must differ from left = {_show(raw['left'])}, "
                                        f"got {_show(raw['right'])}")
            if self.bottom == self.top:
                raise _err(p + "top", f"must differ from bottom = {_show(raw['bottom'])}, "
                                      f"got {_show(raw['top'])}")

        _set(self, "reverse_z", _flag(self.reverse_z, p + "reverse_z"))

        direction = tuple(t - e for t, e in zip(target, eye))
        if not all(math.isfinite(x) for x in direction):
            raise _err(p + "target", f"target - eye overflows, got target {_show(raw['target'])} "
                                     f"and eye {_show(raw['eye'])}")
        dir_len = _norm(direction)
        if dir_len == 0.0:
            raise _err(p + "target", f"must differ from camera.eye, got {_show(raw['target'])}")
        up_len = _norm(up)
        if up_len == 0.0:
            raise _err(p + "up", f"must be non-zero, got {_show(raw['up'])}")
        # Normalise first so the cross product cannot overflow for huge vectors.
        u = tuple(x / up_len for x in up)
        d = tuple(x / dir_len for x in direction)
        if _norm(_cross(u, d)) <= _PARALLEL_TOL:
            raise _err(p + "up", f"must not be parallel to the view direction target - eye = "
                                 f"{_show(list(direction))}, got {_show(raw['up'])}")
        # The view matrix carries eye (and every light and object is moved by it): name the
        # camera here rather than the first light or object whose eye-space values overflow.
        for name, point in (("eye", eye), ("target", target)):
            if max(abs(x) for x in point) > FLOAT32_MAX:
                raise _err(p + name, f"components must be within +-{FLOAT32_MAX:.4g} (float32, "
                                     f"which the GPU computes in), got {_show(raw[name])}")

    def _check_intrinsics(self, takes: dict[str, str]) -> None:
        """fx, fy (focal lengths, > 0) and cx, cy (principal point, anywhere): all four for the
        intrinsics projection, none for the others."""
        p = "camera."
        for name in ("fx", "fy", "cx", "cy"):
            value = getattr(self, name)
            if self.projection != "intrinsics":
                if value is not None:
                    others = f"{self.projection} takes {takes.get(self.projection, 'left/right/bottom/top')}"
                    raise _err(p + name, f"only for the intrinsics projection ({others}), got {_show(value)}")
                continue
            if value is None:
                raise _err(p + name, "required for the intrinsics projection (pixels, as in OpenCV's K)")
            number = _number(value, p + name)
            if name in ("fx", "fy") and number <= 0.0:
                raise _err(p + name, f"must be > 0 (a focal length in pixels), got {_show(value)}")
            _set(self, name, number)

    def to_dict(self) -> dict[str, Any]:
        """The TOML-shaped table; only the fields that this projection uses."""
        d: dict[str, Any] = {"eye": list(self.eye), "target": list(self.target),
                             "up": list(self.up), "projection": self.projection}
        if self.projection == "perspective":
            d["fovy"] = self.fovy
            if self.aspect is not None:
                d["aspect"] = self.aspect
        elif self.projection == "intrinsics":
            d.update(fx=self.fx, fy=self.fy, cx=self.cx, cy=self.cy)
        else:
            d.update(left=self.left, right=self.right, bottom=self.bottom, top=self.top)
        d.update(near=self.near, far=self.far, reverse_z=self.reverse_z)
        return d


@dataclass(frozen=True)
class Light:
    """One light. Colours are linear RGB >= 0; angles in degrees.

    point: position; directional: direction (the way the light travels);
    spot: position, direction (its axis), cutoff (cone half-angle in (0, 90])
    and exponent (falloff cos^exponent, >= 0). attenuation (a, b, c) gives
    1 / (a + b d + c d^2) for point and spot lights. space "camera" means the
    position and direction are in eye space (the light moves with the camera).
    shadows: whether the light casts shadows (docs/shadows.md), from a shadow map of
    shadow_map_size texels a side (a power of two in [256, 16384]) on the GPU, compared with a
    normal offset of shadow_bias texels (>= 0) per texel of filter radius; shadow_filter "hard"
    (one texel) or "pcf" (the lit share of (2 r + 1)^2 texels, r = shadow_pcf_radius).
    """
    type: str
    position: tuple[float, float, float] | None = None
    direction: tuple[float, float, float] | None = None
    ambient: tuple[float, float, float] = (0.0, 0.0, 0.0)
    diffuse: tuple[float, float, float] = (1.0, 1.0, 1.0)
    specular: tuple[float, float, float] = (1.0, 1.0, 1.0)
    attenuation: tuple[float, float, float] = (1.0, 0.0, 0.0)
    cutoff: float = 30.0
    exponent: float = 10.0
    space: str = "world"
    shadows: bool = False
    shadow_map_size: int = DEFAULT_MAP_SIZE
    shadow_bias: float = DEFAULT_SHADOW_BIAS
    shadow_filter: str = "hard"
    shadow_pcf_radius: int = DEFAULT_PCF_RADIUS

    def __post_init__(self) -> None:
        kind = _choice(self.type, LIGHT_TYPES, "type")
        _set(self, "type", kind)
        takes = LIGHT_KINDS[kind].fields
        given_direction = self.direction                   # as written, for the message
        for name in ("position", "direction"):            # no defaults: given exactly when taken
            value = getattr(self, name)
            if name not in takes:
                if value is not None:
                    raise _err(name, f"not used by {kind} lights (only {_light_users(name)}), got {_show(value)}")
            elif value is None:
                raise _err(name, f"required for {kind} lights")
            else:
                _set(self, name, _vector(value, 3, name))
        if self.direction is not None and _norm(self.direction) == 0.0:
            raise _err("direction", f"must be non-zero, got {_show(given_direction)}")

        for name in ("ambient", "diffuse", "specular"):
            _set(self, name, _colour(getattr(self, name), 3, name))

        att = _vector(self.attenuation, 3, "attenuation")
        a, b, c = att
        if "attenuation" not in takes and att != NO_ATTENUATION:
            raise _err("attenuation", f"not used by {kind} lights (only {_light_users('attenuation')}), "
                                      f"got {_show(self.attenuation)}")
        # The denominator must stay positive for every d >= 0, d = 0 included
        # (a light exactly on the surface), so a > 0 and b, c >= 0.
        if a <= 0.0:
            raise _err("attenuation", f"a + b*d + c*d^2 must be > 0 for all d >= 0; the constant "
                                      f"term a must be > 0, got {_show(self.attenuation)}")
        if a < ATTENUATION_MIN_A:
            raise _err("attenuation", f"the constant term a must be >= {ATTENUATION_MIN_A:g} "
                                      f"(1 / a must fit float32 lighting), got {_show(self.attenuation)}")
        if b < 0.0 or c < 0.0:
            raise _err("attenuation", f"a + b*d + c*d^2 must be > 0 for all d >= 0; the "
                                      f"coefficients b and c must be >= 0, "
                                      f"got {_show(self.attenuation)}")
        _set(self, "attenuation", att)

        cutoff = _number(self.cutoff, "cutoff")
        if not 0.0 < cutoff <= 90.0:
            raise _err("cutoff", f"must be in (0, 90] degrees, got {_show(self.cutoff)}")
        _set(self, "cutoff", cutoff)
        exponent = _bounded(self.exponent, "exponent", EXPONENT_MAX)
        if exponent < 0.0:
            raise _err("exponent", f"must be >= 0, got {_show(self.exponent)}")
        _set(self, "exponent", exponent)
        _set(self, "space", _choice(self.space, LIGHT_SPACES, "space"))
        self._check_shadow_fields()

    def _check_shadow_fields(self) -> None:
        _set(self, "shadows", _flag(self.shadows, "shadows"))
        size = _integer(self.shadow_map_size, "shadow_map_size", 1)
        low, high = MAP_SIZE_RANGE
        if not (low <= size <= high and size & (size - 1) == 0):
            raise _err("shadow_map_size", f"must be a power of two in [{low}, {high}], got {_show(self.shadow_map_size)}")
        _set(self, "shadow_map_size", size)
        bias = _number(self.shadow_bias, "shadow_bias")
        if not 0.0 <= bias <= SHADOW_BIAS_MAX:
            raise _err("shadow_bias", f"must be in [0, {SHADOW_BIAS_MAX:g}] (texels of normal offset), "
                                      f"got {_show(self.shadow_bias)}")
        _set(self, "shadow_bias", bias)
        _set(self, "shadow_filter", _choice(self.shadow_filter, SHADOW_FILTERS, "shadow_filter"))
        radius = _integer(self.shadow_pcf_radius, "shadow_pcf_radius", 1)
        limits.check_at_most("shadow_pcf_radius", radius, PCF_RADIUS_MAX, "PCF_RADIUS_MAX", "texels of filter radius")
        if radius != DEFAULT_PCF_RADIUS and self.shadow_filter != "pcf":
            raise _err("shadow_pcf_radius", f"only with shadow_filter = \"pcf\" (the filter is "
                                            f"{self.shadow_filter!r}), got {_show(self.shadow_pcf_radius)}")
        _set(self, "shadow_pcf_radius", radius)

    def shadow_dict(self) -> dict[str, Any]:
        """The shadow fields that differ from their defaults (to_dict writes only those)."""
        return {f.name: getattr(self, f.name) for f in fields(self)
                if f.name.startswith("shadow") and getattr(self, f.name) != f.default}

    def to_dict(self) -> dict[str, Any]:
        """The TOML-shaped table; only the fields that this light type uses."""
        d: dict[str, Any] = {"type": self.type}
        if self.position is not None:
            d["position"] = list(self.position)
        if self.direction is not None:
            d["direction"] = list(self.direction)
        d.update(ambient=list(self.ambient), diffuse=list(self.diffuse),
                 specular=list(self.specular))
        if self.type != "directional":
            d["attenuation"] = list(self.attenuation)
        if self.type == "spot":
            d.update(cutoff=self.cutoff, exponent=self.exponent)
        d["space"] = self.space
        d.update(self.shadow_dict())
        return d


@dataclass(frozen=True)
class Material:
    """Surface reflectances (linear RGB, each >= 0; above 1 allowed, the shader clamps).

    shininess is the specular exponent (>= 0); alpha in [0, 1] (< 1 blends).
    texture: an image file path, or in Python an (H, W, 3|4) uint8 array, a PIL image or a
    geometry.Texture; it multiplies ambient, diffuse and alpha (docs/lighting.md), sampled with
    texture_filter ("mipmap" | "linear" | "nearest") and texture_wrap ("repeat" | "clamp" | "mirror").

    model = "pbr" is glTF's metallic-roughness model instead (docs/materials.md): base_color
    (linear RGB or RGBA in [0, 1]), metallic and roughness in [0, 1] (glTF's defaults: 1, 1, 1),
    emissive, alpha_mode ("opaque" | "mask" | "blend"; the alpha is base_color's fourth),
    alpha_cutoff (mask) and double_sided, and the textures PBR_TEXTURES (image files or images,
    as texture) with occlusion_strength; the Phong fields are not used there.
    """
    ambient: tuple[float, float, float] = (0.2, 0.2, 0.2)
    diffuse: tuple[float, float, float] = (0.8, 0.8, 0.8)
    specular: tuple[float, float, float] = (0.0, 0.0, 0.0)
    emissive: tuple[float, float, float] = (0.0, 0.0, 0.0)
    shininess: float = 32.0
    alpha: float = 1.0
    texture: Any = None
    texture_filter: str = "mipmap"
    texture_wrap: str = "repeat"
    model: str = "phong"
    base_color: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)
    metallic: float = 1.0
    roughness: float = 1.0
    alpha_mode: str = "opaque"
    alpha_cutoff: float = 0.5
    double_sided: bool = False
    occlusion_strength: float = 1.0
    base_color_texture: Any = None
    metallic_roughness_texture: Any = None
    occlusion_texture: Any = None
    emissive_texture: Any = None
    normal_texture: Any = None
    normal_scale: float = 1.0

    def __post_init__(self) -> None:
        _set(self, "model", _choice(self.model, MATERIAL_MODELS, "model"))
        self._check_model_fields()
        base = self.base_color
        if not isinstance(base, (list, tuple, np.ndarray)) or np.ndim(base) != 1 or len(base) not in (3, 4):
            raise _err("base_color", f"expected 3 or 4 numbers (RGB or RGBA), got {_show(base)}")
        n = len(base)
        base = _colour(base, n, "base_color", upper=1.0)
        _set(self, "base_color", base + (1.0,) * (4 - n))
        for name in ("metallic", "roughness", "alpha_cutoff", "occlusion_strength"):
            x = _number(getattr(self, name), name)
            if not 0.0 <= x <= 1.0:
                raise _err(name, f"must be in [0, 1], got {_show(getattr(self, name))}")
            _set(self, name, x)
        _set(self, "normal_scale", _bounded(self.normal_scale, "normal_scale", NORMAL_SCALE_MAX))
        _set(self, "alpha_mode", _choice(self.alpha_mode, ALPHA_MODES, "alpha_mode"))
        _set(self, "double_sided", _flag(self.double_sided, "double_sided"))
        for name in ("ambient", "diffuse", "specular", "emissive"):
            _set(self, name, _colour(getattr(self, name), 3, name))
        shininess = _bounded(self.shininess, "shininess", EXPONENT_MAX)
        if shininess < 0.0:
            raise _err("shininess", f"must be >= 0, got {_show(self.shininess)}")
        _set(self, "shininess", shininess)
        alpha = _number(self.alpha, "alpha")
        if not 0.0 <= alpha <= 1.0:
            raise _err("alpha", f"must be in [0, 1], got {_show(self.alpha)}")
        _set(self, "alpha", alpha)
        for name in ("texture",) + PBR_TEXTURES:
            value = getattr(self, name)
            if value is None:
                continue
            if geometry.is_image_input(value):
                if not isinstance(value, geometry.Texture):
                    _set(self, name, geometry.Texture(value, name))
            else:
                _set(self, name, _image_file(value, name))
        _set(self, "texture_filter", _choice(self.texture_filter, TEXTURE_FILTERS, "texture_filter"))
        _set(self, "texture_wrap", _choice(self.texture_wrap, TEXTURE_WRAPS, "texture_wrap"))
        if all(getattr(self, name) is None for name in ("texture",) + PBR_TEXTURES):
            for name, default in (("texture_filter", "mipmap"), ("texture_wrap", "repeat")):
                if getattr(self, name) != default:
                    raise _err(name, f"only with a texture (the material has none), got {_show(getattr(self, name))}")

    def _check_model_fields(self) -> None:
        """The other model's fields keep their defaults (given, they would have no effect)."""
        unused = PBR_FIELDS if self.model == "phong" else PHONG_FIELDS
        for f in fields(self):
            if f.name in unused and not _same(getattr(self, f.name), f.default):
                raise _err(f.name, f"not used by {self.model} materials (only {'pbr' if self.model == 'phong' else 'phong'}), "
                                   f"got {_show(getattr(self, f.name))}")

    def to_dict(self) -> dict[str, Any]:
        if self.model == "pbr":
            d = {"model": "pbr", "base_color": list(self.base_color), "metallic": self.metallic,
                 "roughness": self.roughness, "emissive": list(self.emissive), "alpha_mode": self.alpha_mode,
                 "alpha_cutoff": self.alpha_cutoff, "double_sided": self.double_sided,
                 "occlusion_strength": self.occlusion_strength, "normal_scale": self.normal_scale}
            textures = {name: getattr(self, name) for name in PBR_TEXTURES if getattr(self, name) is not None}
            if textures:
                d.update(textures, texture_filter=self.texture_filter, texture_wrap=self.texture_wrap)
            return d
        d = {"ambient": list(self.ambient), "diffuse": list(self.diffuse),
             "specular": list(self.specular), "emissive": list(self.emissive),
             "shininess": self.shininess, "alpha": self.alpha}
        if self.texture is not None:
            d.update(texture=self.texture, texture_filter=self.texture_filter, texture_wrap=self.texture_wrap)
        return d


@dataclass(frozen=True)
class SceneObject:
    """One drawable: a mesh (built-in, file or geometry from Python) or a Bezier surface, its
    material and pose.

    mesh may also be a renderer.Mesh, a trimesh.Trimesh or a trimesh.Scene: those are copied
    into a renderer.Mesh on entry (a later change to the caller's arrays is not seen).
    model = T @ R @ S with translate (x, y, z), rotate (angle_deg, ax, ay, az)
    and scale (sx, sy, sz). File paths are stored absolute. segments is for the
    built-in sphere; subdivisions / tolerance (world units) / tolerance_px
    (pixels) choose how a Bezier surface is tessellated, at most one of them.
    crease_angle (degrees, 0..180; None: 30 where the mesh has no normals of its own) and
    fix_winding are for mesh files and meshes from Python. material None (the default) draws
    each piece of a mesh file (or trimesh.Scene) with its own material, and anything else with
    the scene's "default" material; a name overrides the file's materials. materials = "phong"
    draws a file's metallic-roughness materials mapped onto Blinn-Phong ("pbr", the default: as they are).
    casts_shadows (None: true for an opaque object, false for a transparent one; true makes a
    transparent object cast as if opaque) and receives_shadows (default true) choose how the
    object takes part in the shadows of lights with `shadows`.
    """
    mesh: Any = None
    bezier: str | None = None
    material: str | None = None
    shading: str = "phong"
    two_sided: bool = False
    translate: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotate: tuple[float, float, float, float] = (0.0, 1.0, 0.0, 0.0)
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    segments: int | None = None
    subdivisions: int | None = None
    tolerance: float | None = None
    tolerance_px: float | None = None
    crease_angle: float | None = None
    fix_winding: bool = False
    casts_shadows: bool | None = None
    receives_shadows: bool = True
    materials: str = "pbr"

    def __post_init__(self) -> None:
        if (self.mesh is None) == (self.bezier is None):
            got = ("neither" if self.mesh is None else
                   f"both (mesh = {_show(self.mesh)}, bezier = {_show(self.bezier)})")
            raise _err("mesh", f"give exactly one of mesh and bezier, got {got}")
        if self.mesh is not None and geometry.is_mesh_input(self.mesh):
            _set(self, "mesh", geometry.as_mesh(self.mesh, "mesh"))
        elif self.mesh is not None:
            _set(self, "mesh", _file_source(self.mesh, "mesh", BUILTIN_MESHES,
                                            MESH_EXTENSIONS, "mesh"))
        else:
            _set(self, "bezier", _file_source(self.bezier, "bezier", BUILTIN_BEZIERS,
                                              BEZIER_EXTENSIONS, "bezier"))
        if self.material is not None and (not isinstance(self.material, str) or not self.material):
            raise _err("material", f"expected a material name, got {_show(self.material)}")
        _set(self, "shading", _choice(self.shading, SHADINGS, "shading"))
        _set(self, "two_sided", _flag(self.two_sided, "two_sided"))

        _set(self, "translate", _vector(self.translate, 3, "translate"))
        rotate = _vector(self.rotate, 4, "rotate")
        if rotate[0] != 0.0 and _norm(rotate[1:]) == 0.0:
            raise _err("rotate", f"the axis (ax, ay, az) must be non-zero when the angle is "
                                 f"not 0, got {_show(self.rotate)}")
        _set(self, "rotate", rotate)
        scale = _vector(self.scale, 3, "scale")
        if any(s == 0.0 for s in scale):
            raise _err("scale", f"each factor must be non-zero, got {_show(self.scale)}")
        sizes = [abs(s) for s in scale]
        if min(sizes) < SIZE_MIN:
            raise _err("scale", f"each factor must be at least {SIZE_MIN:g} in size (float32 "
                                f"normals carry 1 / scale), got {_show(self.scale)}")
        if max(sizes) > SCALE_RATIO_MAX * min(sizes):
            raise _err("scale", f"the factors may differ by at most a ratio of {SCALE_RATIO_MAX:g} "
                                f"(the normal matrix would be singular), got {_show(self.scale)}")
        _set(self, "scale", scale)

        if self.segments is not None:
            if self.mesh != "sphere":
                raise _err("segments", f"only for mesh = 'sphere', got {_show(self.segments)} "
                                       f"for {self._source_text()}")
            _set(self, "segments", _integer(self.segments, "segments", 3))
            limits.check_at_most("segments", self.segments, limits.MAX_SPHERE_SEGMENTS, "MAX_SPHERE_SEGMENTS",
                                 "segments around the sphere")
        given = [n for n in ("subdivisions", "tolerance", "tolerance_px")
                 if getattr(self, n) is not None]
        for name in given:
            if self.bezier is None:
                raise _err(name, f"only for bezier objects, got {_show(getattr(self, name))} "
                                 f"for {self._source_text()}")
        if len(given) > 1:
            shown = " and ".join(f"{n} = {_show(getattr(self, n))}" for n in given)
            raise _err(given[1], f"give at most one of subdivisions, tolerance and "
                                 f"tolerance_px, got {shown}")
        if self.subdivisions is not None:
            _set(self, "subdivisions", _integer(self.subdivisions, "subdivisions", 1))
            limits.check_at_most("subdivisions", self.subdivisions, limits.MAX_PATCH_SEGMENTS,
                                 "MAX_PATCH_SEGMENTS", "segments per patch side")
        for name in ("tolerance", "tolerance_px"):
            value = getattr(self, name)
            if value is not None:
                x = _number(value, name)
                if x <= 0.0:
                    raise _err(name, f"must be > 0, got {_show(value)}")
                _set(self, name, x)
        user_mesh = self.mesh is not None and not (isinstance(self.mesh, str) and self.mesh in BUILTIN_MESHES)
        if self.crease_angle is not None:
            if not user_mesh:
                raise _err("crease_angle", f"only for mesh files and meshes from Python, got "
                                           f"{_show(self.crease_angle)} for {self._source_text()}")
            angle = _number(self.crease_angle, "crease_angle")
            if not 0.0 <= angle <= 180.0:
                raise _err("crease_angle", f"must be in [0, 180] degrees, got {_show(self.crease_angle)}")
            _set(self, "crease_angle", angle)
        _set(self, "fix_winding", _flag(self.fix_winding, "fix_winding"))
        if self.casts_shadows is not None:
            _set(self, "casts_shadows", _flag(self.casts_shadows, "casts_shadows"))
        _set(self, "receives_shadows", _flag(self.receives_shadows, "receives_shadows"))
        _set(self, "materials", _choice(self.materials, OBJECT_MATERIALS, "materials"))
        if self.materials != "pbr" and not user_mesh:
            raise _err("materials", f"only for mesh files and meshes from Python, got {_show(self.materials)} for "
                                    f"{self._source_text()}")
        if self.fix_winding and not user_mesh:
            raise _err("fix_winding", f"only for mesh files and meshes from Python, got true for "
                                      f"{self._source_text()}")

    def _source_text(self) -> str:
        source = self.mesh if self.mesh is not None else self.bezier
        return f"{'mesh' if self.mesh is not None else 'bezier'} {show_path(source)!r}"

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = ({"mesh": self.mesh} if self.mesh is not None
                             else {"bezier": self.bezier})
        if self.material is not None:
            d["material"] = self.material
        d.update(shading=self.shading, two_sided=self.two_sided,
                 translate=list(self.translate), rotate=list(self.rotate),
                 scale=list(self.scale))
        for name in ("segments", "subdivisions", "tolerance", "tolerance_px", "crease_angle"):
            value = getattr(self, name)
            if value is not None:
                d[name] = value
        if self.fix_winding:
            d["fix_winding"] = True
        if self.casts_shadows is not None:
            d["casts_shadows"] = self.casts_shadows
        if not self.receives_shadows:
            d["receives_shadows"] = False
        if self.materials != "pbr":
            d["materials"] = self.materials
        return d


def _default_materials() -> dict[str, Material]:
    return {"default": Material()}


@dataclass(frozen=True)
class Scene:
    """Everything one frame needs: background (RGBA in [0, 1]), global ambient (RGB >= 0),
    the lighting model, camera, up to MAX_LIGHTS lights, named materials and objects.

    ``materials`` always holds "default" (Material() unless the scene defines it).
    ``camera`` None (not given) frames the objects when the scene is rendered, as a bare mesh
    file is framed (renderer.framing); ``lights`` None (not given) lights it with the default
    rig (framing.LIGHTS), while ``lights=()`` (``lights = []``) means no lights.
    ``source`` is the file the scene came from; it does not take part in ==. output_encoding
    ("linear" | "srgb") and tonemap ("none" | "khronos-pbr-neutral" | "aces") shape the colour
    output: the tone map first, then the encoding, per fragment and for the background.
    environment: an equirectangular Radiance .hdr (or in Python an environment.Environment) that
    lights PBR materials, scaled by environment_intensity and turned environment_rotation degrees
    about +y; background = "environment" shows it behind the objects. environment_samples 0 lights
    them by the split sum; N in 1..ENVIRONMENT_SAMPLES_MAX, the specular term by N GGX samples of
    the environment per fragment (filtered importance sampling; docs/materials.md).
    """
    background: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    ambient: tuple[float, float, float] = (0.0, 0.0, 0.0)
    lighting: str = "phong"
    camera: Camera | None = None
    lights: tuple[Light, ...] | None = None
    materials: dict[str, Material] = field(default_factory=_default_materials)
    objects: tuple[SceneObject, ...] = ()
    source: Path | None = field(default=None, compare=False)
    output_encoding: str = "linear"
    tonemap: str = "none"
    environment: Any = None
    environment_intensity: float = 1.0
    environment_rotation: float = 0.0
    environment_samples: int = 0

    def __post_init__(self) -> None:
        if not (isinstance(self.background, str) and self.background == "environment"):
            _set(self, "background", _colour(self.background, 4, "background", upper=1.0))
        elif self.environment is None:
            raise _err("background", "'environment' only with an environment (the scene has none)")
        _set(self, "ambient", _colour(self.ambient, 3, "ambient"))
        _set(self, "lighting", _choice(self.lighting, LIGHTING_MODELS, "lighting"))
        _set(self, "output_encoding", _choice(self.output_encoding, OUTPUT_ENCODINGS, "output_encoding"))
        _set(self, "tonemap", _choice(self.tonemap, TONEMAPS, "tonemap"))
        if self.environment is not None and type(self.environment).__name__ != "Environment":
            if isinstance(self.environment, (str, os.PathLike)):
                _set(self, "environment", _image_file(self.environment, "environment"))
            else:
                raise _err("environment", f"expected a Radiance .hdr file path, got {_show(self.environment)}")
        intensity = _bounded(self.environment_intensity, "environment_intensity", COLOUR_MAX)
        if intensity < 0.0:
            raise _err("environment_intensity", f"must be >= 0, got {_show(self.environment_intensity)}")
        _set(self, "environment_intensity", intensity)
        _set(self, "environment_rotation", _bounded(self.environment_rotation, "environment_rotation", 1e6))
        samples = _integer(self.environment_samples, "environment_samples", 0)
        limits.check_at_most("environment_samples", samples, ENVIRONMENT_SAMPLES_MAX, "ENVIRONMENT_SAMPLES_MAX",
                             "samples")
        _set(self, "environment_samples", samples)
        if self.environment is None:
            for name, default in (("environment_intensity", 1.0), ("environment_rotation", 0.0),
                                  ("environment_samples", 0)):
                if getattr(self, name) != default:
                    raise _err(name, f"only with an environment (the scene has none), got {_show(getattr(self, name))}")
        if self.camera is not None and not isinstance(self.camera, Camera):
            raise _err("camera", f"expected a Camera (or None: framed when rendered), got {_show(self.camera)}")

        if self.lights is not None:
            lights = self._sequence(self.lights, "lights", Light)
            if len(lights) > MAX_LIGHTS:
                raise _err("lights", f"at most {MAX_LIGHTS} lights are supported (the shader's "
                                     f"limit), got {len(lights)}")
            _set(self, "lights", lights)

        if not isinstance(self.materials, Mapping):
            raise _err("materials", f"expected a table of materials, got {_show(self.materials)}")
        materials = {"default": Material()}
        for name, material in self.materials.items():
            if not isinstance(name, str) or not name:
                raise _err("materials", f"names must be non-empty strings, got {_show(name)}")
            if not isinstance(material, Material):
                raise _err(f"materials.{_key(name)}", f"expected a Material, got {_show(material)}")
            materials[name] = material
        _set(self, "materials", materials)

        objects = self._sequence(self.objects, "objects", SceneObject)
        limits.check_at_most("objects", len(objects), limits.MAX_OBJECTS, "MAX_OBJECTS", "objects")
        for i, obj in enumerate(objects):
            if obj.material is not None and obj.material not in materials:
                raise _err(f"objects[{i}].material",
                           f"unknown material {_show(obj.material)} "
                           f"(defined: {_cut(', '.join(_key(m) for m in sorted(materials)))})")
        _set(self, "objects", objects)
        if self.source is not None:
            _set(self, "source", Path(self.source))

    @staticmethod
    def _sequence(value: Any, name: str, kind: type) -> tuple:
        if not isinstance(value, (list, tuple)):
            raise _err(name, f"expected a list of {kind.__name__}, got {_show(value)}")
        for i, item in enumerate(value):
            if not isinstance(item, kind):
                raise _err(f"{name}[{i}]", f"expected a {kind.__name__}, got {_show(item)}")
        return tuple(value)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], base_dir: str | os.PathLike | None = None) -> Scene:
        """Build and validate a Scene from the TOML-shaped dict (see docs/scene-format.md).

        Relative mesh and bezier paths are resolved against base_dir (the
        working directory if None). Raises SceneError naming the field path.
        """
        return _scene_from_dict(d, base_dir, source=None)

    def to_dict(self) -> dict[str, Any]:
        """The TOML-shaped dict; ``Scene.from_dict(s.to_dict()) == s``."""
        background = self.background if isinstance(self.background, str) else list(self.background)
        d: dict[str, Any] = {"background": background, "ambient": list(self.ambient),
                             "lighting": self.lighting}
        if self.output_encoding != "linear":
            d["output_encoding"] = self.output_encoding
        if self.tonemap != "none":
            d["tonemap"] = self.tonemap
        if self.environment is not None:
            d.update(environment=self.environment, environment_intensity=self.environment_intensity,
                     environment_rotation=self.environment_rotation)
            if self.environment_samples:
                d["environment_samples"] = self.environment_samples
        if self.camera is not None:             # absent: framed when rendered
            d["camera"] = self.camera.to_dict()
        if self.lights is not None:             # absent: the default rig; [] is no lights
            d["lights"] = [light.to_dict() for light in self.lights]
        d["materials"] = {name: m.to_dict() for name, m in self.materials.items()}
        d["objects"] = [obj.to_dict() for obj in self.objects]
        return d


# --------------------------------------------------------------------------- dict parsing

_SCENE_KEYS = ("background", "ambient", "lighting", "camera", "lights", "materials", "objects", "output_encoding",
               "tonemap", "environment", "environment_intensity", "environment_rotation", "environment_samples")
_CAMERA_KEYS = tuple(f.name for f in fields(Camera))
_LIGHT_KEYS = tuple(f.name for f in fields(Light))
_MATERIAL_KEYS = tuple(f.name for f in fields(Material))
_OBJECT_KEYS = tuple(f.name for f in fields(SceneObject))
# Keys that are valid for some variants but have no effect on others: an error, like a typo.
_LIGHT_UNUSED = {name: tuple(f for f in KIND_FIELDS if f not in kind.fields) for name, kind in LIGHT_KINDS.items()}


def _light_users(field_name: str) -> str:
    """The light types that take `field_name`, for messages: "point and spot"."""
    return " and ".join(name for name, kind in LIGHT_KINDS.items() if field_name in kind.fields)


def _table(value: Any, path: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise _err(path, f"expected a table, got {_show(value)}")
    return value


def _check_keys(table: Mapping[str, Any], allowed: tuple[str, ...], path: str) -> None:
    for key in table:
        if not isinstance(key, str):
            raise _err(path, f"keys must be strings, got {_show(key)}")
        if key not in allowed:
            import difflib                      # only for the error message (cold start)

            hint = difflib.get_close_matches(key[:_KEY_LIMIT], allowed, n=1)
            message = f"unknown key {_show(key)} (allowed: {', '.join(allowed)})"
            if hint:
                message += f"; did you mean {hint[0]!r}?"
            raise _err(path, message)


def _array_of_tables(value: Any, name: str) -> list[Mapping[str, Any]]:
    if isinstance(value, Mapping):
        raise _err(name, f"expected an array of tables ([[{name}]]), got a single table")
    if not isinstance(value, (list, tuple)):
        raise _err(name, f"expected an array of tables ([[{name}]]), got {_show(value)}")
    return [_table(item, f"{name}[{i}]") for i, item in enumerate(value)]


def _resolve(value: Any, builtins: tuple[str, ...], base_dir: Path) -> Any:
    """Make a relative file path absolute against base_dir; anything else passes through."""
    if isinstance(value, os.PathLike):
        value = os.fspath(value)
    if not isinstance(value, str) or not value or value in builtins or "\x00" in value:
        return value
    try:
        path = Path(value).expanduser()
    except RuntimeError:              # an unknown ~user: SceneObject reports it, naming the field
        return value
    # Only joined here: SceneObject checks the file and resolves symlinks (loops included).
    return os.path.abspath(path if path.is_absolute() else base_dir / path)


def _camera_from_dict(value: Any) -> Camera:
    table = _table(value, "camera")
    _check_keys(table, _CAMERA_KEYS, "camera")
    projection = table.get("projection", "perspective")
    if projection in ("frustum", "ortho", "intrinsics") and "fovy" in table:
        takes = "fx, fy, cx, cy" if projection == "intrinsics" else "left/right/bottom/top"
        raise _err("camera.fovy", f"only for the perspective projection ({projection} takes "
                                  f"{takes}), got {_show(table['fovy'])}")
    return Camera(**table)         # Camera's messages already start with "camera."


def _light_from_dict(table: Mapping[str, Any], path: str) -> Light:
    _check_keys(table, _LIGHT_KEYS, path)
    if "type" not in table:
        raise _err(path + ".type", f"missing (one of {', '.join(LIGHT_TYPES)})")
    kind = _choice(table["type"], LIGHT_TYPES, path + ".type")
    for key in _LIGHT_UNUSED[kind]:
        if key in table:
            raise _err(f"{path}.{key}", f"not used by {kind} lights (only "
                                        f"{_light_users(key)}), got {_show(table[key])}")
    if "shadow_pcf_radius" in table and table.get("shadow_filter") != "pcf":   # given, even as the default
        raise _err(f"{path}.shadow_pcf_radius", f"only with shadow_filter = \"pcf\", got "
                                                f"{_show(table['shadow_pcf_radius'])}")
    with _within(path):
        return Light(**table)


def _scene_from_dict(d: Any, base_dir: str | os.PathLike | None, source: Path | None) -> Scene:
    base = _expand(base_dir, "base_dir").resolve() if base_dir is not None else Path.cwd()
    top = _table(d, "scene")
    _check_keys(top, _SCENE_KEYS, "")

    kwargs: dict[str, Any] = {k: top[k] for k in ("background", "ambient", "lighting", "output_encoding", "tonemap",
                                                  "environment_intensity", "environment_rotation",
                                                  "environment_samples") if k in top}
    if "environment" in top:                 # relative to the scene file, as mesh paths are
        kwargs["environment"] = _resolve(top["environment"], (), base)
    if "camera" in top:
        kwargs["camera"] = _camera_from_dict(top["camera"])
    if "lights" in top:
        kwargs["lights"] = tuple(_light_from_dict(t, f"lights[{i}]")
                                 for i, t in enumerate(_array_of_tables(top["lights"], "lights")))
    if "materials" in top:
        materials = {}
        for name, table in _table(top["materials"], "materials").items():
            path = f"materials.{_key(name)}"
            table = _table(table, path)
            _check_keys(table, _MATERIAL_KEYS, path)
            model = table.get("model", "phong")
            for key in (PBR_FIELDS if model == "phong" else PHONG_FIELDS if model == "pbr" else ()):
                if key in table:                 # given, even as the default: it would have no effect
                    raise _err(f"{path}.{key}", f"not used by {model} materials (only "
                                                f"{'pbr' if model == 'phong' else 'phong'}), got {_show(table[key])}")
            for key in ("texture",) + PBR_TEXTURES:   # relative to the scene file, as mesh paths are
                if key in table:
                    table = {**table, key: _resolve(table[key], (), base)}
            with _within(path):
                materials[name] = Material(**table)
            for key in ("texture_filter", "texture_wrap"):   # given, even as the default, without a texture
                if key in table and not any(name in table for name in ("texture",) + PBR_TEXTURES):
                    raise _err(f"{path}.{key}", f"only with a texture (the material has none), got {_show(table[key])}")
        kwargs["materials"] = materials
    if "objects" in top:
        objects = []
        tables = _array_of_tables(top["objects"], "objects")
        limits.check_at_most("objects", len(tables), limits.MAX_OBJECTS, "MAX_OBJECTS", "objects")
        for i, table in enumerate(tables):
            path = f"objects[{i}]"
            _check_keys(table, _OBJECT_KEYS, path)
            table = dict(table)
            if "mesh" in table:
                table["mesh"] = _resolve(table["mesh"], BUILTIN_MESHES, base)
            if "bezier" in table:
                table["bezier"] = _resolve(table["bezier"], BUILTIN_BEZIERS, base)
            with _within(path):
                objects.append(SceneObject(**table))
        kwargs["objects"] = tuple(objects)
    return Scene(**kwargs, source=source)


def load_scene(path: str | os.PathLike) -> Scene:
    """Read and validate a TOML scene file; relative paths in it are relative to the file.

    Every error is a SceneError whose message starts with the file name, then the
    field path and value (or tomllib's message for a syntax error).
    """
    path = _expand(path, "scene file")
    shown = show_path(path)
    data = read_regular(path, f"{shown}: scene file", named=True,
                        limit=(limits.MAX_SCENE_FILE_BYTES, "scene", "MAX_SCENE_FILE_BYTES"))
    try:
        # utf-8-sig: a byte-order mark that some editors write is not part of the TOML text
        d = tomllib.loads(data.decode("utf-8-sig"))
    except UnicodeDecodeError as err:
        raise SceneError(f"{shown}: not UTF-8 text (byte {err.start}: {err.reason})") from None
    except tomllib.TOMLDecodeError as err:
        raise SceneError(f"{shown}: TOML syntax error: {err}") from None
    except RecursionError:
        raise SceneError(f"{shown}: TOML nested too deeply for the parser") from None
    source = path.resolve()
    try:
        return _scene_from_dict(d, source.parent, source=source)
    except SceneError as err:
        raise SceneError(f"{shown}: {err}") from None


def as_scene(scene: Scene | Mapping[str, Any] | str | os.PathLike) -> Scene:
    """A validated Scene from a Scene, a dict (Scene.from_dict) or a path to a .toml file (load_scene)."""
    if isinstance(scene, Scene):
        return scene
    if isinstance(scene, Mapping):
        return Scene.from_dict(scene)
    if isinstance(scene, (str, os.PathLike)):
        return load_scene(Path(scene))
    raise TypeError(f"scene: expected a Scene, dict or path, got {type(scene).__name__}")

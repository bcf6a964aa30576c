"""Shadows, GL-free: each shadowed light's map (its light-space matrices, texel footprint and the
casters each face draws) made from world-space boxes, and the exact visibility the reference
shades with (float64 rays against every caster's triangles, renderer.raycast).

A map depends on the light and the casters and receivers alone, never on the camera, so a new
camera keeps it (gl.py renders a map once per `ShadowMap.key`). docs/shadows.md has the method.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import raycast, transforms
from .culling import box_outside_clip
from .lights import (DEFAULT_MAP_SIZE, DEFAULT_PCF_RADIUS, DEFAULT_SHADOW_BIAS, DEPTH_SLACK,  # noqa: F401
                     LIGHT_DIRECTIONAL, LIGHT_POINT, LIGHT_SPOT, MAP_SIZE_RANGE, PCF_RADIUS_MAX, SHADOW_BIAS_MAX,
                     SHADOW_FILTERS, unit_direction)

# Spot lights with a cone wider than this (half-angle, degrees) take a cube map like a point
# light: a perspective map of more than 160 degrees would spread its texels thin at the rim.
SPOT_MAP_CUTOFF_MAX = 80.0
# The six faces of a cube map in GL's order (+X, -X, +Y, -Y, +Z, -Z): where each looks and its up.
CUBE_FACES = (((1, 0, 0), (0, -1, 0)), ((-1, 0, 0), (0, -1, 0)), ((0, 1, 0), (0, 0, 1)),
              ((0, -1, 0), (0, 0, -1)), ((0, 0, 1), (0, -1, 0)), ((0, 0, -1), (0, -1, 0)))
# Shadow maps of one frame hold at most this many bytes (4 per texel, 6 faces for a cube map),
# and one map at most MAX_SHADOW_TEXTURE_BYTES: llvmpipe's largest texture (a 16384 2D map; a cube
# map of 8192 a side, 1.5 GiB, fails to allocate there), so cube maps go up to 4096.
MAX_SHADOW_MAP_BYTES = 2 ** 31
MAX_SHADOW_TEXTURE_BYTES = 2 ** 30


@dataclass(frozen=True, eq=False)
class Caster:
    """One object's triangles as a shadow caster: its mesh and world matrix."""
    mesh: object               # mesh.MeshArrays
    model: np.ndarray          # (4, 4) float64 model matrix (world space)
    corners: np.ndarray        # (8, 3) world-space box corners
    object_index: int


@dataclass(frozen=True, eq=False)
class ShadowMap:
    """One light's shadow map. `faces`: (world -> light clip matrix, indices of the casters
    whose box meets that face's view volume), one face (directional, spot) or six (cube)."""
    light_index: int
    kind: int                  # the light's kind number
    cube: bool                 # six faces, sampled by direction (point lights, wide spots)
    size: int
    pcf_radius: int            # 0 for the hard filter
    bias: float
    position: np.ndarray       # (3,) world light position; zeros for directional
    direction: np.ndarray      # (3,) world unit direction the light travels (directional, spot)
    texel: float               # world size of a texel: directional absolute, else per unit of distance
    near: float
    far: float
    faces: tuple
    key: tuple = field(repr=False, default=())

    @property
    def offset(self) -> float:
        """The normal offset in texels."""
        return self.bias * (1 + self.pcf_radius)


def casts(obj, transparent: bool) -> bool:
    """Whether a scene object casts: casts_shadows as given, else opaque objects only."""
    return (not transparent) if obj.casts_shadows is None else obj.casts_shadows


def world_light(light, view: np.ndarray):
    """(position, unit travel direction) of a scene light in world space (camera-space lights
    through the inverse view)."""
    to_world = np.linalg.inv(view) if light.space == "camera" else np.eye(4)
    position = np.zeros(3)
    direction = np.zeros(3)
    if light.position is not None:
        position = (to_world @ np.array((*light.position, 1.0)))[:3]
    if light.direction is not None:
        direction = unit_direction(light.direction, to_world)
    return position, direction


def _any_up(direction: np.ndarray) -> tuple:
    return (0.0, 1.0, 0.0) if abs(direction[1]) < 0.9 else (1.0, 0.0, 0.0)


def _to_light(matrix: np.ndarray, corners: np.ndarray) -> np.ndarray:
    return corners @ matrix[:3, :3].T + matrix[:3, 3]


def _box_distance(point: np.ndarray, corners: np.ndarray) -> tuple[float, float]:
    """(nearest, farthest) distance from a point to an axis-aligned box given by its corners."""
    low, high = corners.min(axis=0), corners.max(axis=0)
    gap = np.maximum(np.maximum(low - point, point - high), 0.0)
    return float(np.linalg.norm(gap)), float(np.linalg.norm(corners - point, axis=1).max())


def shadow_map(light_index: int, light, kind: int, view: np.ndarray, casters: tuple[Caster, ...],
               receivers: list[np.ndarray]) -> ShadowMap | None:
    """The map of a shadowed light over the casters and the receivers' world box corners; None
    where no caster meets it (no pass is needed: every point is lit)."""
    position, direction = world_light(light, view)
    boxes = [c.corners for c in casters] + list(receivers)
    everything = np.concatenate(boxes)
    size = light.shadow_map_size
    pcf = light.shadow_pcf_radius if light.shadow_filter == "pcf" else 0
    cube = kind == LIGHT_POINT or (kind == LIGHT_SPOT and light.cutoff > SPOT_MAP_CUTOFF_MAX)
    if kind == LIGHT_DIRECTIONAL:
        centre = (everything.min(axis=0) + everything.max(axis=0)) / 2
        radius = float(np.linalg.norm(everything - centre, axis=1).max()) or 1.0
        look = transforms.look_at(centre - 2.0 * radius * direction, centre, _any_up(direction))
        seen = _to_light(look, np.concatenate(receivers))
        low, high = seen.min(axis=0), seen.max(axis=0)
        pad = (high[:2] - low[:2]).max() * 1e-3 + radius * 1e-6
        left, bottom = low[:2] - pad
        right, top = high[:2] + pad
        depths = -_to_light(look, everything)[:, 2]
        near, far = max(depths.min() - radius * 0.01, radius * 1e-3), depths.max() + radius * 0.01
        projections = [transforms.ortho(left, right, bottom, top, near, far) @ look]
        texel = max(right - left, top - bottom) / size
    else:
        distances = [_box_distance(position, corners) for corners in boxes]
        far = max(d[1] for d in distances) * 1.01
        near = max(min(d[0] for d in distances) * 0.9, far * 1e-3)
        if cube:
            face = transforms.perspective(90.0, 1.0, near, far)
            projections = [face @ transforms.look_at(position, position + np.array(look), up)
                           for look, up in CUBE_FACES]
            texel = 2.0 / size
        else:
            fovy = 2.0 * light.cutoff + 2.0
            projections = [transforms.perspective(fovy, 1.0, near, far)
                           @ transforms.look_at(position, position + direction, _any_up(direction))]
            texel = 2.0 * math.tan(math.radians(fovy / 2)) / size
    faces = []
    for matrix in projections:
        meeting = tuple(k for k, c in enumerate(casters)
                        if not box_outside_clip((c.corners @ matrix[:, :3].T + matrix[:, 3]).tolist(), False))
        faces.append((matrix, meeting))
    if not any(meeting for _, meeting in faces):
        return None
    key = (kind, cube, size, pcf, np.concatenate([m.ravel() for m, _ in faces]).tobytes(),
           tuple(tuple((casters[k].mesh.key, casters[k].model.tobytes()) for k in meeting) for _, meeting in faces))
    return ShadowMap(light_index, kind, cube, size, pcf, float(light.shadow_bias), position, direction,
                     float(texel), float(near), float(far), tuple(faces), key)


def map_bytes(light) -> int:
    """Bytes the light's map takes on the GPU (4 per texel; six faces for a cube map)."""
    cube = light.type == "point" or (light.type == "spot" and light.cutoff > SPOT_MAP_CUTOFF_MAX)
    return 4 * light.shadow_map_size ** 2 * (6 if cube else 1)


# --- the reference's exact visibility ------------------------------------------------------------

class Visibility:
    """Exact hard shadows for the reference: one BVH over every caster's world triangles; for
    each shadowed light, whether a float64 ray from a world point to the light (its position, or
    along -direction to infinity) meets a caster."""

    def __init__(self, maps: tuple, casters: tuple[Caster, ...], view: np.ndarray):
        self.maps = maps
        self.to_world = np.linalg.inv(view)   # the shaders' eye-space points to world space
        corners = [c.mesh.positions.astype(np.float64)[c.mesh.indices.astype(np.int64)] @ c.model[:3, :3].T
                   + c.model[:3, 3] for c in casters]
        self.tree = raycast.build(np.concatenate(corners)) if corners else None
        everything = np.concatenate([c.corners for c in casters]) if casters else np.zeros((1, 3))
        self.scale = float(np.abs(everything).max()) + float(np.ptp(everything, axis=0).max())
        self.scale = self.scale or 1.0

    def lit(self, index: int, world: np.ndarray) -> np.ndarray | None:
        """(N,) float 1.0 (lit) or 0.0 for world points by light `index`; None for a light
        without a shadow map (no shadows, or no caster meets it)."""
        shadow = self.maps[index] if index < len(self.maps) else None
        if shadow is None:
            return None
        if self.tree is None:
            return np.ones(len(world))
        eps = 1e-9 * self.scale
        if shadow.kind == LIGHT_DIRECTIONAL:
            direction = np.broadcast_to(-shadow.direction, world.shape)
            t_max = np.inf
            t_min = eps
        else:
            direction = shadow.position - world
            t_max = 1.0 - 1e-9
            t_min = eps / np.maximum(np.linalg.norm(direction, axis=1), eps)
        return (~raycast.blocked(self.tree, world, direction, t_min, t_max)).astype(np.float64)

    def texel_at(self, index: int, world: np.ndarray) -> np.ndarray:
        """(N,) world size of light `index`'s map texel at the points, times its normal offset."""
        shadow = self.maps[index]
        scale = 1.0 if shadow.kind == LIGHT_DIRECTIONAL else np.linalg.norm(world - shadow.position, axis=1)
        return shadow.texel * scale * (1.0 + shadow.offset)

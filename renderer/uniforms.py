"""The uniform blocks of shaders/blocks.glsl as bytes: std140 layouts and their values from a
prepared frame. GL-free, so that the bytes can be checked without a context.

Each block is two parts, the camera's first: what a new camera changes (the Frame block's
projection, view rotation and the lights' eye-space positions and axes; a Draw block's matrices)
and what it does not (light colours and terms, materials, the colour products), packed once per
compiled frame. Matrices go through transforms.to_gl_each, the one float64 -> float32 place;
light numbers are packed by struct (C's double -> float cast, NumPy's astype), material colours
and their products in NumPy float32, each product rounded once as the shaders would round it.
"""
from __future__ import annotations

import math
import struct
from typing import NamedTuple

import numpy as np

from .transforms import to_gl_each

# std140 (GLSL 4.6 spec, 7.6.2.2): per type, its struct code and base alignment. Matrices come as
# to_gl's column-major bytes; a mat3's three columns are each padded to a vec4.
_TYPES = {"int": ("i", 4), "float": ("f", 4), "vec3": ("3f", 16), "vec4": ("4f", 16), "mat3": ("12s4x12s4x12s4x", 16),
          "mat4": ("64s", 16)}

# (GLSL name, type, array of one element per light?) in block order: the camera part, then the rest.
FRAME_CAMERA = (("u_projection", "mat4", False), ("u_view_rotation", "mat3", False),
                ("u_light_position", "vec3", True), ("u_light_axis", "vec3", True))
FRAME_REST = (("u_light_kind", "int", True), ("u_light_ambient", "vec3", True), ("u_light_diffuse", "vec3", True),
              ("u_light_attenuation", "vec3", True), ("u_light_cos_cutoff", "float", True),
              ("u_light_exponent", "float", True), ("u_global_ambient", "vec3", False), ("u_environment", "vec4", False))
DRAW_CAMERA = (("u_mvp", "mat4", False), ("u_model_view", "mat4", False), ("u_normal_matrix", "mat3", False),
               ("u_world_normal_matrix", "mat3", False))
DRAW_REST = (("u_ka", "vec3", False), ("u_shininess", "float", False), ("u_kd", "vec3", False),
             ("u_alpha", "float", False), ("u_ke", "vec3", False), ("u_object_id", "int", False),
             ("u_ambient_emissive", "vec3", False), ("u_base_color", "vec4", False), ("u_metallic", "float", False),
             ("u_roughness", "float", False), ("u_alpha_cutoff", "float", False), ("u_occlusion_strength", "float", False),
             ("u_normal_scale", "float", False), ("u_diffuse_product", "vec3", True),
             ("u_specular_product", "vec3", True))

# The Shadows block (only in variants with HAS_SHADOWS): per light, eye space to its map (the
# camera's part), then its map's numbers.
SHADOW_CAMERA = (("u_shadow_matrix", "mat4", True),)
SHADOW_REST = (("u_shadow_map", "vec4", True), ("u_shadow_depth", "vec4", True))


class Layout(NamedTuple):
    """A std140 block part: its packer and each member's offset from the part's start."""
    struct: struct.Struct
    offsets: dict[str, int]


def layout(members, lights: int) -> Layout:
    """The std140 layout of `members` with `lights` elements in each array (none: left out, as
    the shaders' `#if NUM_LIGHTS > 0`). Every part starts and ends on 16 bytes, so parts join."""
    codes, offsets, offset = ["="], {}, 0
    for name, kind, array in members:
        code, alignment = _TYPES[kind]
        count = lights if array else 1
        if count == 0:
            continue
        size = struct.calcsize("=" + code)
        stride = size + (-size % 16) if array else size          # array elements: vec4 strides
        pad = -offset % (16 if array else alignment)
        codes.append(f"{pad}x" + (code + f"{stride - size}x") * count)
        offsets[name] = offset + pad
        offset += pad + stride * count
    codes.append(f"{-offset % 16}x")
    return Layout(struct.Struct("".join(codes)), offsets)


def _mat3(data: bytes) -> tuple[bytes, bytes, bytes]:
    return data[:12], data[12:24], data[24:]


def _flat(vectors) -> list[float]:
    return [x for vector in vectors for x in vector.tolist()]


def frame_camera(prepared, part: Layout) -> bytes:
    """The Frame block's camera part: P, V's rotation, each light's eye-space position and axis."""
    projection, rotation = to_gl_each([prepared.projection, prepared.view[:3, :3]])
    lights = prepared.lights
    return part.struct.pack(projection, *_mat3(rotation), *_flat(light.position for light in lights),
                            *_flat(light.axis for light in lights))


def frame_rest(prepared, part: Layout) -> bytes:
    """The Frame block's camera-free part: the lights' kinds, colours and terms, the ambient."""
    lights = prepared.lights
    return part.struct.pack(*[light.kind for light in lights], *_flat(light.ambient for light in lights),
                            *_flat(light.diffuse for light in lights), *_flat(light.attenuation for light in lights),
                            *[light.cos_cutoff for light in lights], *[light.exponent for light in lights],
                            *prepared.global_ambient.tolist(), *environment_numbers(prepared))


def environment_numbers(prepared) -> tuple:
    """u_environment: cos and sin of the environment's rotation about +y, its intensity, 0."""
    angle = math.radians(getattr(prepared, "environment_rotation", 0.0))
    return math.cos(angle), math.sin(angle), getattr(prepared, "environment_intensity", 1.0), 0.0


def draw_camera(draw, part: Layout) -> bytes:
    """A Draw block's camera part: its four matrices."""
    mvp, model_view, normal, world = to_gl_each([draw.mvp, draw.model_view, draw.normal_matrix,
                                                 draw.world_normal_matrix])
    return part.struct.pack(mvp, model_view, *_mat3(normal), *_mat3(world))


def draw_rest(prepared, draw, part: Layout) -> bytes:
    """A Draw block's camera-free part: the material, the object ID and the colour products
    lighting.glsl takes ready-made, ke + ka Ga and per light kd Ld and ks Ls, each a float32
    operation on float32 operands (NumPy fuses none), as the shader would round it."""
    material, lights = draw.material, prepared.lights
    ambient, ka, kd, ks, ke = np.concatenate([prepared.global_ambient, material.ambient, material.diffuse,
                                              material.specular, material.emissive]).astype("f4").reshape(5, 3)
    diffuse = np.array([light.diffuse for light in lights], dtype="f4").reshape(-1, 3)
    specular = np.array([light.specular for light in lights], dtype="f4").reshape(-1, 3)
    return part.struct.pack(*ka.tolist(), material.shininess, *kd.tolist(), material.alpha, *ke.tolist(),
                            draw.object_index + 1, *(ke + ka * ambient).tolist(), *material.base_color,
                            material.metallic, material.roughness, material.alpha_cutoff, material.occlusion_strength,
                            material.normal_scale, *(kd * diffuse).ravel().tolist(),
                            *(ks * specular).ravel().tolist())


def _texture_space(slack: float) -> np.ndarray:
    """Clip space to a 2D map's texture space, [-1, 1] to [0, 1] in x, y and depth, the depth
    less `slack` (x' = (x + w) / 2, ..., z' = z / 2 + (1/2 - slack) w): a projective look-up's
    coordinates."""
    return np.array([[0.5, 0.0, 0.0, 0.5], [0.0, 0.5, 0.0, 0.5], [0.0, 0.0, 0.5, 0.5 - slack], [0.0, 0.0, 0.0, 1.0]])


def shadow_matrices(prepared, slack: float = 0.0) -> list[np.ndarray]:
    """Per light, eye space to its map, float64: to the map's texture space, its depth less
    `slack` (one face), or to world space less the light's position (a cube map, sampled by
    direction); the identity for a light without a map."""
    to_world = np.linalg.inv(prepared.view)
    matrices = []
    for shadow in prepared.shadows:
        if shadow is None:
            matrices.append(np.eye(4))
        elif shadow.cube:
            relative = to_world.copy()
            relative[:3, 3] -= shadow.position
            matrices.append(relative)
        else:
            matrices.append(_texture_space(slack) @ shadow.faces[0][0] @ to_world)
    return matrices


def shadow_camera(prepared, part: Layout, slack: float) -> bytes:
    """The Shadows block's camera part: each light's eye-to-map matrix."""
    return part.struct.pack(*to_gl_each(shadow_matrices(prepared, slack)))


def shadow_rest(prepared, part: Layout, slack: float) -> bytes:
    """The Shadows block's camera-free part: per light (map size, 0 for none; texel footprint;
    filter radius; normal offset in texels) and (near, far, depth slack, 1 for a cube map)."""
    numbers, depths = [], []
    for shadow in prepared.shadows:
        if shadow is None:
            numbers += [0.0, 0.0, 0.0, 0.0]
            depths += [1.0, 2.0, 0.0, 0.0]
        else:
            numbers += [float(shadow.size), shadow.texel, float(shadow.pcf_radius), shadow.offset]
            depths += [shadow.near, shadow.far, slack, 1.0 if shadow.cube else 0.0]
    return part.struct.pack(*numbers, *depths)

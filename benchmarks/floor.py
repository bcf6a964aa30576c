"""The floor: a plain ModernGL program with none of the renderer's code in it (its own context,
GLSL and matrices), drawing triangle arrays handed to it once (FloorSpec); per frame only what
any program must do is left."""
from __future__ import annotations

import math
from dataclasses import dataclass

import moderngl
import numpy as np

VERTEX = """#version 330 core
in vec3 in_position, in_normal;
uniform mat4 u_mvp, u_model_view;
uniform mat3 u_normal_matrix;
out vec3 v_position, v_normal;
void main() {
    v_position = (u_model_view * vec4(in_position, 1.0)).xyz;
    v_normal = u_normal_matrix * in_normal;
    gl_Position = u_mvp * vec4(in_position, 1.0);
}
"""

FRAGMENT = """#version 330 core
in vec3 v_position, v_normal;
uniform vec3 u_light_position;      // eye space
uniform vec3 u_light_ambient, u_light_diffuse, u_light_specular;
uniform vec3 u_global_ambient;
uniform vec3 u_ka, u_kd, u_ks, u_ke;
uniform float u_shininess;
out vec4 f_color;
void main() {
    vec3 n = normalize(v_normal);
    vec3 v = normalize(-v_position);
    vec3 l = normalize(u_light_position - v_position);
    float l_dot_n = dot(l, n);
    vec3 lit = u_kd * u_light_diffuse * max(l_dot_n, 0.0);
    float cos_spec = dot(2.0 * l_dot_n * n - l, v);
    float s = l_dot_n > 0.0 ? pow(max(cos_spec, 0.0), u_shininess) : 0.0;
    lit += u_ks * u_light_specular * s;
    vec3 rgb = u_ke + u_ka * u_global_ambient + (u_ka * u_light_ambient + lit);
    f_color = vec4(clamp(rgb, 0.0, 1.0), 1.0);
}
"""


@dataclass(frozen=True)
class FloorSpec:
    """Plain numbers and arrays: what the floor draws (taken from a scene once, untimed)."""
    positions: np.ndarray        # (V, 3) float32
    normals: np.ndarray          # (V, 3) float32
    indices: np.ndarray          # (T, 3) uint32
    cull_back: bool
    model: np.ndarray            # (4, 4) float64 object -> world
    camera: tuple                # eye, target, up, fovy, near, far
    background: tuple            # RGBA
    light_position: tuple        # world space
    constants: dict              # the fragment shader's other uniforms: name -> value (colours, u_shininess)


def look_at(eye, target, up) -> np.ndarray:
    eye, target, up = (np.asarray(x, dtype=np.float64) for x in (eye, target, up))
    n = eye - target
    n /= np.linalg.norm(n)
    u = np.cross(up, n)
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    view = np.eye(4)
    view[:3, :3] = u, v, n
    view[:3, 3] = -view[:3, :3] @ eye
    return view


def perspective(fovy: float, aspect: float, near: float, far: float) -> np.ndarray:
    top = near * math.tan(math.radians(fovy) / 2.0)
    return np.array([[near / (top * aspect), 0.0, 0.0, 0.0], [0.0, near / top, 0.0, 0.0],
                     [0.0, 0.0, -(far + near) / (far - near), -2.0 * far * near / (far - near)], [0.0, 0.0, -1.0, 0.0]])


def _gl(matrix: np.ndarray) -> bytes:
    return np.ascontiguousarray(matrix.T, dtype="f4").tobytes()      # GLSL reads column-major


class Floor:
    """`Floor(spec, width, height).frame()` -> (H, W, 4) uint8, rows bottom first (GL's order)."""

    def __init__(self, spec: FloorSpec, width: int, height: int, samples: int = 1):
        self.spec = spec
        self.ctx = ctx = moderngl.create_context(standalone=True, backend="egl", require=330)
        self.program = program = ctx.program(vertex_shader=VERTEX, fragment_shader=FRAGMENT)
        for name, value in spec.constants.items():
            program[name].write(np.asarray(value, dtype="f4").tobytes())
        vertices = np.hstack([spec.positions, spec.normals]).astype("f4")
        self.vao = ctx.vertex_array(program, [(ctx.buffer(vertices.tobytes()), "3f 3f", "in_position", "in_normal")],
                                    index_buffer=ctx.buffer(spec.indices.astype("u4").tobytes()),
                                    index_element_size=4)
        size, s = (width, height), (samples if samples > 1 else 0)
        self.fbo = ctx.framebuffer([ctx.renderbuffer(size, 4, samples=s)], ctx.depth_renderbuffer(size, samples=s))
        self.resolve = ctx.framebuffer([ctx.renderbuffer(size, 4)]) if s else None
        self.projection = perspective(spec.camera[3], width / height, *spec.camera[4:])
        self.out = np.empty((height, width, 4), np.uint8)
        self.camera(spec.camera[0])

    def camera(self, eye) -> None:
        """Build and upload the matrices and the eye-space light for a camera at `eye`."""
        spec = self.spec
        view = look_at(eye, *spec.camera[1:3])
        model_view = view @ spec.model
        self.program["u_mvp"].write(_gl(self.projection @ model_view))
        self.program["u_model_view"].write(_gl(model_view))
        self.program["u_normal_matrix"].write(_gl(np.linalg.inv(model_view[:3, :3]).T))
        light = view @ np.append(spec.light_position, 1.0)
        self.program["u_light_position"].write(light[:3].astype("f4").tobytes())

    def frame(self, eye=None) -> np.ndarray:
        """One frame (with a new camera at `eye` first, if given)."""
        ctx = self.ctx
        ctx.__enter__()                      # make this context current (the renderer's is another)
        if eye is not None:
            self.camera(eye)
        self.fbo.use()
        self.fbo.clear(*self.spec.background, depth=1.0)
        ctx.enable_only(ctx.DEPTH_TEST | (ctx.CULL_FACE if self.spec.cull_back else 0))
        self.vao.render()
        if self.resolve is not None:
            ctx.copy_framebuffer(self.resolve, self.fbo)
        (self.fbo if self.resolve is None else self.resolve).read_into(self.out, components=4, alignment=1)
        return self.out

    def close(self) -> None:
        self.ctx.release()

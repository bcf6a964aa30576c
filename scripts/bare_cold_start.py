"""The cold-start floor of benchmarks/run.py: the least a script can do to put one lit mesh in a PNG.

Imports numpy, moderngl and PIL (to write the PNG, as `renderer render` does), creates a
headless EGL context, draws a UV sphere (64 x 32 segments) with per-fragment Phong lighting
into a 640 x 480 framebuffer and writes it. Usage: python scripts/bare_cold_start.py OUT.png
"""
import sys

import moderngl
import numpy as np
from PIL import Image

WIDTH, HEIGHT = 640, 480

VERTEX = """#version 330 core
in vec3 in_position;
uniform mat4 u_mvp;
out vec3 v_normal;
out vec3 v_position;
void main() {
    v_normal = in_position;           // unit sphere: the normal is the position
    v_position = in_position;
    gl_Position = u_mvp * vec4(in_position, 1.0);
}
"""
FRAGMENT = """#version 330 core
in vec3 v_normal;
in vec3 v_position;
uniform vec3 u_light;
uniform vec3 u_eye;
out vec4 f_color;
void main() {
    vec3 n = normalize(v_normal);
    vec3 l = normalize(u_light - v_position);
    vec3 v = normalize(u_eye - v_position);
    vec3 r = reflect(-l, n);
    float diffuse = max(dot(n, l), 0.0);
    float specular = diffuse > 0.0 ? pow(max(dot(r, v), 0.0), 60.0) : 0.0;
    f_color = vec4(vec3(0.05) + vec3(0.8, 0.22, 0.16) * diffuse + vec3(0.9) * specular, 1.0);
}
"""


def sphere(segments=64, rings=32):
    theta = np.linspace(0.0, np.pi, rings + 1)
    phi = np.linspace(0.0, 2.0 * np.pi, segments + 1)
    t, f = np.meshgrid(theta, phi, indexing="ij")
    positions = np.stack([np.sin(t) * np.sin(f), np.cos(t), np.sin(t) * np.cos(f)], -1).reshape(-1, 3)
    idx = np.arange((rings + 1) * (segments + 1)).reshape(rings + 1, segments + 1)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    indices = np.concatenate([np.stack([a, c, d], -1).reshape(-1, 3), np.stack([a, d, b], -1).reshape(-1, 3)])
    return positions.astype("f4"), indices.astype("u4")


def mvp(eye):
    forward = -eye / np.linalg.norm(eye)
    side = np.cross(forward, [0.0, 1.0, 0.0])
    side /= np.linalg.norm(side)
    up = np.cross(side, forward)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = side, up, -forward
    view[:3, 3] = -view[:3, :3] @ eye
    near, far, f = 0.5, 20.0, 1.0 / np.tan(np.radians(40.0) / 2.0)
    projection = np.zeros((4, 4))
    projection[0, 0], projection[1, 1] = f * HEIGHT / WIDTH, f
    projection[2, 2], projection[2, 3] = (far + near) / (near - far), 2.0 * far * near / (near - far)
    projection[3, 2] = -1.0
    return (projection @ view).T.astype("f4")        # GLSL reads column-major


def main(path):
    ctx = moderngl.create_standalone_context(backend="egl", require=330)
    program = ctx.program(vertex_shader=VERTEX, fragment_shader=FRAGMENT)
    eye = np.array([0.0, 1.0, 4.0])
    program["u_mvp"].write(mvp(eye).tobytes())
    program["u_light"].value = (4.0, 5.0, 6.0)
    program["u_eye"].value = tuple(eye)
    positions, indices = sphere()
    vao = ctx.vertex_array(program, [(ctx.buffer(positions.tobytes()), "3f", "in_position")],
                           index_buffer=ctx.buffer(indices.tobytes()), index_element_size=4)
    fbo = ctx.framebuffer([ctx.renderbuffer((WIDTH, HEIGHT))], ctx.depth_renderbuffer((WIDTH, HEIGHT)))
    fbo.use()
    ctx.enable(ctx.DEPTH_TEST)
    fbo.clear(0.08, 0.09, 0.11, 1.0)
    vao.render()
    image = np.frombuffer(fbo.read(components=4), np.uint8).reshape(HEIGHT, WIDTH, 4)[::-1]
    Image.fromarray(np.ascontiguousarray(image), "RGBA").save(path)


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python scripts/bare_cold_start.py OUT.png")
    main(sys.argv[1])

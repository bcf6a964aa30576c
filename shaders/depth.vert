#version 330 core
// Depth only: the draw's own Draw block (u_mvp) and positions, no lighting. Depth passes of the
// same draw commands use it (the pixel centres' depth under MSAA; shadow maps).
#include "blocks.glsl"

in vec3 in_position;

void main() {
    gl_Position = u_mvp * vec4(in_position, 1.0);
}

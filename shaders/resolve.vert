#version 330 core
// The multisample resolve of the outputs that must not blend (renderer/gl.py): one triangle
// that covers the viewport, made from gl_VertexID alone (no vertex buffer).
void main() {
    vec2 corner = vec2(float((gl_VertexID & 1) << 2), float((gl_VertexID & 2) << 1)) - 1.0;
    gl_Position = vec4(corner, 0.0, 1.0);
}

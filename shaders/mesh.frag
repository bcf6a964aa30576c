#version 330 core
// Fragment stage of every shading variant: Phong lights here with the interpolated
// (renormalized) normal; Gouraud and flat pick the front or back vertex colour.
// HAS_TEXTURE: t = texture(u_texture, v_uv) multiplies ka, kd and alpha (Phong: in shade();
// Gouraud and flat: the modulated terms of the vertex stage, plus the added ones, clamped).
#include "lighting.glsl"

#ifdef HAS_TEXTURE
uniform sampler2D u_texture;
in vec2 v_uv;
#if !defined(SHADING_PHONG)
#ifdef SHADING_FLAT
#define ADDED_IN flat in
#else
#define ADDED_IN in
#endif
ADDED_IN vec3 v_added_front;
#ifdef TWO_SIDED
ADDED_IN vec3 v_added_back;
#endif
#endif
#endif

#if defined(SHADING_PHONG)
in vec3 v_position;
in vec3 v_normal;
#ifdef HAS_VERTEX_COLOR
in vec4 v_vertex_color;   // perspective-correct interpolation of the vertex colours
#endif
#elif defined(SHADING_GOURAUD)
in vec4 v_color_front;
#ifdef TWO_SIDED
in vec4 v_color_back;
#endif
#else
flat in vec4 v_color_front;
#ifdef TWO_SIDED
flat in vec4 v_color_back;
#endif
#endif

out vec4 f_color;

void main() {
#if defined(SHADING_PHONG)
    vec3 normal = v_normal;
#ifdef TWO_SIDED
    if (!gl_FrontFacing) normal = -normal;
#endif
#ifdef HAS_VERTEX_COLOR
    vec4 base = v_vertex_color;
#else
    vec4 base = vec4(1.0);
#endif
#ifdef HAS_TEXTURE
    base *= texture(u_texture, v_uv);
#endif
    f_color = shade(v_position, normal, view_vector(v_position), base);
#else
#ifdef TWO_SIDED
    f_color = gl_FrontFacing ? v_color_front : v_color_back;
#else
    f_color = v_color_front;
#endif
#ifdef HAS_TEXTURE
#ifdef TWO_SIDED
    vec3 added = gl_FrontFacing ? v_added_front : v_added_back;
#else
    vec3 added = v_added_front;
#endif
    vec4 t = texture(u_texture, v_uv);
    f_color = vec4(clamp(f_color.rgb * t.rgb + added, 0.0, 1.0), f_color.a * t.a);
#endif
#endif
}

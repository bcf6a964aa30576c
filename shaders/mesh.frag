#version 330 core
// Fragment stage of every shading variant: Phong lights here with the interpolated
// (renormalized) normal; Gouraud and flat pick the front or back vertex colour.
#include "lighting.glsl"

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
    f_color = shade(v_position, normal, view_vector(v_position), base);
#else
#ifdef TWO_SIDED
    f_color = gl_FrontFacing ? v_color_front : v_color_back;
#else
    f_color = v_color_front;
#endif
#endif
}

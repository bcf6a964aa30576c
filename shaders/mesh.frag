#version 330 core
#ifdef HAS_SHADOWS
#extension GL_ARB_gpu_shader5 : require
#endif
// Fragment stage of every shading variant: Phong lights here with the interpolated
// (renormalized) normal; Gouraud and flat pick the front or back vertex colour.
// HAS_TEXTURE: t = texture(u_texture, v_uv) multiplies ka, kd and alpha (Phong: in shade();
// Gouraud and flat: the modulated terms of the vertex stage, plus the added ones, clamped).
#include "blocks.glsl"
#if defined(SHADING_PHONG) && defined(HAS_SHADOWS) && NUM_LIGHTS > 0
#define SHADOWS_FROM_VERTEX     // the map coordinates come interpolated from the vertex stage
#endif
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

#if defined(OUT_NORMAL) || defined(OUT_OBJECT_ID)
// More outputs from the same draw (renderer/outputs.py): each define's value is its location,
// the index of its colour attachment.
layout(location = 0) out vec4 f_color;
#else
out vec4 f_color;
#endif
#ifdef OUT_NORMAL
#ifdef SHADING_FLAT
flat in vec3 v_world_normal;
#else
in vec3 v_world_normal;
#endif
layout(location = OUT_NORMAL) out vec4 f_normal;
#endif
#ifdef OUT_OBJECT_ID
layout(location = OUT_OBJECT_ID) out int f_object_id;
#endif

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
#ifndef HAS_VERTEX_COLOR
    // Without vertex colours the alpha is the material's, the same at every vertex: taken here,
    // as interpolating it can come out an ulp off (0.49999997 for 0.5). Mesa's varying linker did
    // this while u_alpha was a plain uniform (it replaces a varying that is a direct uniform load,
    // not a uniform block's).
    f_color.a = u_alpha;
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
#ifdef OUT_NORMAL
    vec3 world_normal = safe_normalize(v_world_normal);
#ifdef TWO_SIDED
    if (!gl_FrontFacing) world_normal = -world_normal;
#endif
    // Alpha 1: a transparent draw's blend (SRC_ALPHA, ONE_MINUS_SRC_ALPHA) replaces the normal
    // of the surface behind it instead of mixing the two (integer IDs never blend).
    f_normal = vec4(world_normal, 1.0);
#endif
#ifdef OUT_OBJECT_ID
    f_object_id = u_object_id;
#endif
}

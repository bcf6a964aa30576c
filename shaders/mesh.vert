#version 330 core
#ifdef HAS_SHADOWS
#extension GL_ARB_gpu_shader5 : require
#endif
// One vertex shader for every shading variant (SHADING_FLAT | SHADING_GOURAUD | SHADING_PHONG).
// Gouraud and flat light here, per vertex; Phong passes eye-space position and normal on.
// HAS_VERTEX_COLOR: each vertex carries an RGBA colour c (Gouraud and flat light with it here,
// Phong interpolates it for the fragment stage). HAS_TEXTURE: texture coordinates go on to the
// fragment stage; Gouraud and flat then pass the modulated and the added terms apart (shade_parts).
#include "blocks.glsl"
#include "lighting.glsl"

in vec3 in_position;
in vec3 in_normal;
#ifdef HAS_VERTEX_COLOR
in vec4 in_color;
#endif
#if defined(HAS_TEXTURE) || defined(PBR_TEXTURES)
in vec2 in_uv;
out vec2 v_uv;
#endif
#ifdef HAS_NORMAL_TEXTURE
in vec4 in_tangent;
out vec4 v_tangent;            // eye space (the model-view's 3 x 3: a surface direction), w the handedness
#endif

#ifdef OUT_NORMAL
// The normal output: world space, the shaded normal rotated back by the inverse view rotation.
#ifdef SHADING_FLAT
flat out vec3 v_world_normal;  // the provoking vertex's face normal, as flat shading lights with
#else
out vec3 v_world_normal;
#endif
#endif

#if defined(SHADING_PHONG)
out vec3 v_position;
out vec3 v_normal;
#if defined(HAS_SHADOWS) && NUM_LIGHTS > 0
out vec4 v_shadow[NUM_LIGHTS];   // each light's map coordinates (lighting.glsl shadow_coordinates)
#endif
#ifdef HAS_VERTEX_COLOR
out vec4 v_vertex_color;
#endif
#elif defined(SHADING_GOURAUD)
out vec4 v_color_front;
#ifdef TWO_SIDED
out vec4 v_color_back;
#endif
#else
// Flat: the colour of the provoking (last) vertex, lit with the face normal the mesh carries.
flat out vec4 v_color_front;
#ifdef TWO_SIDED
flat out vec4 v_color_back;
#endif
#endif
#if defined(HAS_TEXTURE) && !defined(SHADING_PHONG)
#ifdef SHADING_FLAT
#define ADDED_OUT flat out
#else
#define ADDED_OUT out
#endif
ADDED_OUT vec3 v_added_front;   // emissive + specular: the terms the texture does not modulate
#ifdef TWO_SIDED
ADDED_OUT vec3 v_added_back;
#endif
#endif

void main() {
    vec3 position = (u_model_view * vec4(in_position, 1.0)).xyz;
    vec3 normal = u_normal_matrix * in_normal;
    gl_Position = u_mvp * vec4(in_position, 1.0);
#ifdef OUT_NORMAL
    v_world_normal = u_world_normal_matrix * in_normal;
#endif
#if defined(HAS_TEXTURE) || defined(PBR_TEXTURES)
    v_uv = in_uv;
#endif
#ifdef HAS_NORMAL_TEXTURE
    mat3 linear = mat3(u_model_view);
    // A mirroring model-view turns the frame: the bitangent n x t flips, so the handedness does too.
    v_tangent = vec4(linear * in_tangent.xyz, determinant(linear) < 0.0 ? -in_tangent.w : in_tangent.w);
#endif
#ifdef HAS_VERTEX_COLOR
    vec4 base = in_color;
#else
    vec4 base = vec4(1.0);
#endif
#if defined(SHADING_PHONG)
    v_position = position;
    v_normal = normal;
#if defined(HAS_SHADOWS) && NUM_LIGHTS > 0
    vec3 n = safe_normalize(normal);
    float position_length = safe_length(position);
    for (int i = 0; i < NUM_LIGHTS; ++i) {
        float f;
        v_shadow[i] = shadow_coordinates(i, position, n, light_vector(i, position, position_length, f));
    }
#endif
#ifdef HAS_VERTEX_COLOR
    v_vertex_color = base;
#endif
#else
    vec3 view = view_vector(position);
#ifdef HAS_TEXTURE
    v_color_front = shade_parts(position, normal, view, base, v_added_front);
#ifdef TWO_SIDED
    v_color_back = shade_parts(position, -normal, view, base, v_added_back);
#endif
#else
    v_color_front = shade(position, normal, view, base);
#ifdef TWO_SIDED
    v_color_back = shade(position, -normal, view, base);
#endif
#endif
#endif
}

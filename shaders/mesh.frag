#version 330 core
#ifdef HAS_SHADOWS
#extension GL_ARB_gpu_shader5 : require
#endif
// Fragment stage of every shading variant: Phong lights here with the interpolated
// (renormalized) normal; Gouraud and flat pick the front or back vertex colour. PBR (Phong
// shading only): glTF's metallic-roughness BRDF instead (shade_pbr), the alpha by ALPHA_MASK
// (discard below u_alpha_cutoff) or ALPHA_BLEND (the base colour's), else 1.
// HAS_TEXTURE: t = texture(u_texture, v_uv) multiplies ka, kd and alpha (Phong: in shade();
// Gouraud and flat: the modulated terms of the vertex stage, plus the added ones, clamped).
#include "blocks.glsl"
#if defined(SHADING_PHONG) && defined(HAS_SHADOWS) && NUM_LIGHTS > 0
#define SHADOWS_FROM_VERTEX     // the map coordinates come interpolated from the vertex stage
#endif
#include "lighting.glsl"

#if defined(HAS_TEXTURE) || defined(PBR_TEXTURES)
in vec2 v_uv;
#endif
#ifdef HAS_TEXTURE
uniform sampler2D u_texture;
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

#ifdef PBR
#ifdef HAS_MR_TEXTURE
uniform sampler2D u_metallic_roughness_texture;   // unit PBR_UNIT (gl.py): roughness in G, metallic in B
#endif
#ifdef HAS_OCCLUSION_TEXTURE
uniform sampler2D u_occlusion_texture;            // PBR_UNIT + 1: occlusion in R
#endif
#ifdef HAS_EMISSIVE_TEXTURE
uniform sampler2D u_emissive_texture;             // PBR_UNIT + 2: sRGB
#endif
#ifdef HAS_NORMAL_TEXTURE
uniform sampler2D u_normal_texture;               // PBR_UNIT + 3: tangent-space normals
in vec4 v_tangent;

// glTF's normal map: the texel (2 rgb - 1, x and y times u_normal_scale) in the frame of the
// tangent (made orthogonal to n), b = w n x t and n; on a back face of a two-sided draw (n
// already flipped) the tangent flips too, so the whole frame is the front's turned over.
vec3 perturbed_normal(vec3 normal) {
    vec3 n = safe_normalize(normal);
    vec3 tangent = v_tangent.xyz;
#ifdef TWO_SIDED
    if (!gl_FrontFacing) tangent = -tangent;
#endif
    vec3 t = safe_normalize(tangent - n * dot(n, tangent));
    vec3 b = cross(n, t) * v_tangent.w;
    vec3 m = texture(u_normal_texture, v_uv).rgb * 2.0 - 1.0;
    return safe_normalize(t * (m.x * u_normal_scale) + b * (m.y * u_normal_scale) + n * m.z);
}
#endif
// The PBR inputs at this fragment (textures sampled, sRGB ones decoded after filtering), shaded,
// with the alpha of alpha_mode; base is the vertex colour (1 without).
vec4 pbr_fragment(vec3 normal, vec4 base) {
    vec4 color = u_base_color * base;
    float metallic = u_metallic, roughness = u_roughness, occlusion = 1.0;
    vec3 emissive = u_ke;
#ifdef HAS_TEXTURE
    vec4 t = texture(u_texture, v_uv);
    color *= vec4(srgb_to_linear(t.rgb), t.a);
#endif
#ifdef HAS_MR_TEXTURE
    vec4 mr = texture(u_metallic_roughness_texture, v_uv);
    roughness *= mr.g;
    metallic *= mr.b;
#endif
#ifdef HAS_OCCLUSION_TEXTURE
    occlusion = 1.0 + u_occlusion_strength * (texture(u_occlusion_texture, v_uv).r - 1.0);
#endif
#ifdef HAS_EMISSIVE_TEXTURE
    emissive *= srgb_to_linear(texture(u_emissive_texture, v_uv).rgb);
#endif
#ifdef UNLIT
    vec3 rgb = clamp(color.rgb, 0.0, 1.0);         // KHR_materials_unlit: untouched by light
#else
#ifdef HAS_NORMAL_TEXTURE
    normal = perturbed_normal(normal);
#endif
    vec3 rgb = shade_pbr(v_position, normal, view_vector(v_position), color.rgb, metallic, roughness, occlusion,
                         emissive);
#endif
#if defined(ALPHA_MASK)
    if (color.a < u_alpha_cutoff) discard;
    return vec4(rgb, 1.0);
#elif defined(ALPHA_BLEND)
    return vec4(rgb, color.a);
#else
    return vec4(rgb, 1.0);
#endif
}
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
#ifdef PBR
    f_color = pbr_fragment(normal, base);
#else
#ifdef HAS_TEXTURE
    base *= texture(u_texture, v_uv);
#endif
    f_color = shade(v_position, normal, view_vector(v_position), base);
#endif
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
#if defined(OUTPUT_SRGB) || defined(TONEMAP_NEUTRAL) || defined(TONEMAP_ACES)
    f_color.rgb = output_color(f_color.rgb);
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

#version 330 core
// background = "environment": each pixel centre's eye ray (through the near plane: the inverse
// projection; +-z towards the scene for an ortho camera) looked up bilinearly in the environment
// at its full size (unit 0), times its intensity, through the colour output (output_color).
// The reference's twin: renderer/environment.py background_colors.
#include "blocks.glsl"
#include "lighting.glsl"

uniform sampler2D u_environment_map;
uniform vec2 u_size;                     // the viewport in pixels

#if defined(OUT_NORMAL) || defined(OUT_OBJECT_ID)
layout(location = 0) out vec4 f_color;
#else
out vec4 f_color;
#endif
#ifdef OUT_NORMAL
layout(location = OUT_NORMAL) out vec4 f_normal;
#endif
#ifdef OUT_OBJECT_ID
layout(location = OUT_OBJECT_ID) out int f_object_id;
#endif

void main() {
    vec2 ndc = gl_FragCoord.xy / u_size * 2.0 - 1.0;
#ifdef VIEWER_AT_INFINITY
    vec3 eye = vec3(0.0, 0.0, -1.0);
#else
#ifdef REVERSE_Z
    vec4 near = inverse(u_projection) * vec4(ndc, 1.0, 1.0);
#else
    vec4 near = inverse(u_projection) * vec4(ndc, -1.0, 1.0);
#endif
    vec3 eye = near.xyz / near.w;
#endif
    vec3 rgb = texture(u_environment_map, environment_st(eye)).rgb * u_environment.z;
#if defined(OUTPUT_SRGB) || defined(TONEMAP_NEUTRAL) || defined(TONEMAP_ACES)
    rgb = output_color(rgb);
#endif
    f_color = vec4(clamp(rgb, 0.0, 1.0), 1.0);
#ifdef OUT_NORMAL
    f_normal = vec4(0.0);                // as cleared: no surface here
#endif
#ifdef OUT_OBJECT_ID
    f_object_id = 0;
#endif
}

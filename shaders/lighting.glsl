// Lighting shared by every shading variant; NumPy twins in renderer/shading.py
// (same names, same guards). The formula is written out in docs/lighting.md.
// Defines: NUM_LIGHTS (0..8), BLINN, HAS_SPOT, HAS_ATTENUATION, HAS_SPECULAR, VIEWER_AT_INFINITY.
// Constants, injected from Python (renderer/shading.py GLSL_CONSTANTS, the light kind table in
// renderer/lights.py) so that GLSL and NumPy cannot drift: LIGHT_POINT, LIGHT_DIRECTIONAL,
// LIGHT_SPOT, MIN_LENGTH (shorter vectors count as zero) and POSITION_REL_EPS (a light nearer
// to the point than this fraction of their distance from the eye is AT the point).

#if NUM_LIGHTS > 0
uniform int u_light_kind[NUM_LIGHTS];
uniform vec3 u_light_position[NUM_LIGHTS];    // eye space; directional: unit vector towards the light
uniform vec3 u_light_ambient[NUM_LIGHTS];
uniform vec3 u_light_diffuse[NUM_LIGHTS];
uniform vec3 u_light_specular[NUM_LIGHTS];
#ifdef HAS_ATTENUATION
uniform vec3 u_light_attenuation[NUM_LIGHTS]; // a, b, c; validation guarantees a > 0, b, c >= 0
#endif
#ifdef HAS_SPOT
uniform vec3 u_light_axis[NUM_LIGHTS];        // eye space unit spot axis
uniform float u_light_cos_cutoff[NUM_LIGHTS];
uniform float u_light_exponent[NUM_LIGHTS];
#endif
#endif

uniform vec3 u_global_ambient;
uniform vec3 u_ka;
uniform vec3 u_kd;
uniform vec3 u_ks;
uniform vec3 u_ke;
uniform float u_shininess;
uniform float u_alpha;

// |v| without overflow or underflow in the square: dot(v, v) is inf in float32 once
// |v| > 1.8e19 (a far light), which made normalize give 0 and the attenuation NaN.
float safe_length(vec3 v) {
    float m = max(max(abs(v.x), abs(v.y)), abs(v.z));
    return m > 0.0 ? m * length(v / m) : 0.0;
}

// normalize() of a zero vector is undefined in GLSL: return zero instead
// (|v| <= MIN_LENGTH).
vec3 safe_normalize(vec3 v) {
    float len = safe_length(v);
    return len > MIN_LENGTH ? v / len : vec3(0.0);
}

// pow(x, e) is undefined for x <= 0 (Mesa and NumPy disagree): use the limit from above.
float safe_pow(float x, float e) {
    return x > 0.0 ? pow(x, e) : (e == 0.0 ? 1.0 : 0.0);
}

vec3 view_vector(vec3 position) {
#ifdef VIEWER_AT_INFINITY
    return vec3(0.0, 0.0, 1.0);
#else
    return -position;
#endif
}

// The lighting formula at an eye-space point; n and view need not be unit. base is the vertex
// colour c (vec4(1.0) without one, which the compiler folds away): ka' = ka c, kd' = kd c, alpha c.a.
vec4 shade(vec3 position, vec3 normal, vec3 view, vec4 base) {
    vec3 n = safe_normalize(normal);
    vec3 v = safe_normalize(view);
    vec3 ka = u_ka * base.rgb;
    vec3 kd = u_kd * base.rgb;
    vec3 rgb = u_ke + ka * u_global_ambient;
#if NUM_LIGHTS > 0
    for (int i = 0; i < NUM_LIGHTS; ++i) {
        vec3 l;
        float f = 1.0;
        if (u_light_kind[i] == LIGHT_DIRECTIONAL) {
            l = u_light_position[i];
        } else {
            vec3 to_light = u_light_position[i] - position;
            float d = safe_length(to_light);
            float resolution = POSITION_REL_EPS * max(safe_length(u_light_position[i]), safe_length(position));
            l = d > resolution ? to_light / d : vec3(0.0);   // d is the length: no second normalize
#ifdef HAS_ATTENUATION
            vec3 abc = u_light_attenuation[i];
            f = 1.0 / (abc.x + d * (abc.y + abc.z * d));
#endif
#ifdef HAS_SPOT
            if (u_light_kind[i] == LIGHT_SPOT) {
                float cos_angle = -dot(l, u_light_axis[i]);
                f *= cos_angle >= u_light_cos_cutoff[i] ? safe_pow(cos_angle, u_light_exponent[i]) : 0.0;
            }
#endif
        }
        float l_dot_n = dot(l, n);
        vec3 lit = kd * u_light_diffuse[i] * max(l_dot_n, 0.0);
#ifdef HAS_SPECULAR
#ifdef BLINN
        float cos_spec = dot(n, safe_normalize(l + v));
#else
        float cos_spec = dot(2.0 * l_dot_n * n - l, v);
#endif
        float s = l_dot_n > 0.0 ? safe_pow(max(cos_spec, 0.0), u_shininess) : 0.0;
        lit += u_ks * u_light_specular[i] * s;
#endif
        rgb += ka * u_light_ambient[i] + f * lit;
    }
#endif
    return vec4(clamp(rgb, 0.0, 1.0), u_alpha * base.a);
}

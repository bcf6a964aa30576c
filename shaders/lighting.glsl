// Lighting shared by every shading variant; NumPy twins in renderer/shading.py
// (same names, same guards). The formula is written out in docs/lighting.md.
// Defines: NUM_LIGHTS (0..8), BLINN, HAS_DIRECTIONAL, HAS_SPOT, HAS_ATTENUATION, HAS_SPECULAR, VIEWER_AT_INFINITY,
// HAS_TEXTURE (shade_parts for Gouraud and flat), HAS_SHADOWS (shadow_factor: the draw receives the
// shadows of lights with maps; the vertex and fragment stages enable GL_ARB_gpu_shader5 for the
// maps' sampler arrays, indexed by the light's index), PLAIN_LENGTHS (prepare.plain_lengths proved
// that no length this draw takes can overflow or underflow: safe_length is length()).
// Constants, injected from Python (renderer/shading.py GLSL_CONSTANTS, the light kind table in
// renderer/lights.py) so that GLSL and NumPy cannot drift: LIGHT_POINT, LIGHT_DIRECTIONAL,
// LIGHT_SPOT, MIN_LENGTH (shorter vectors count as zero) and POSITION_REL_EPS (a light nearer
// to the point than this fraction of their distance from the eye is AT the point).

// The uniforms are the blocks of blocks.glsl, which every stage includes first. The colour
// products (renderer/uniforms.py) give the bits the shader's own operations would
// (tests/test_colour_products.py), without them per fragment. ks Ls serves every draw; ke + ka Ga
// and kd Ld only where the base colour is constant (BASE_IS_ONE: no vertex colours, no texture),
// as ka and kd are multiplied by it first. ka La stays in the shader: formed apart it changed the
// last bit of some sums it enters (a compiler may fuse a product into an addition).
#if !defined(HAS_VERTEX_COLOR) && !defined(HAS_TEXTURE)
#define BASE_IS_ONE
#endif

// |v| without overflow or underflow in the square: dot(v, v) is inf in float32 once
// |v| > 1.8e19 (a far light), which made normalize give 0 and the attenuation NaN. Where the
// draw's numbers rule that out (PLAIN_LENGTHS) the plain length is as exact and cheaper.
float safe_length(vec3 v) {
#ifdef PLAIN_LENGTHS
    return length(v);
#else
    float m = max(max(abs(v.x), abs(v.y)), abs(v.z));
    return m > 0.0 ? m * length(v / m) : 0.0;
#endif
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

// safe_normalize(view) for view = view_vector(position), given safe_length(position): |-p| is
// |p| bit for bit, so the one length serves the view vector and every light.
vec3 unit_view(vec3 view, float position_length) {
#ifdef VIEWER_AT_INFINITY
    return view;
#else
    return position_length > MIN_LENGTH ? view / position_length : vec3(0.0);
#endif
}

#if NUM_LIGHTS > 0
// Unit vector from the point towards light i (zero when the light is at the point) and, in f,
// its attenuation times its spot factor; position_length is safe_length(position).
vec3 light_vector(int i, vec3 position, float position_length, out float f) {
    f = 1.0;
#ifdef HAS_DIRECTIONAL
    // Compiled in only where a light is directional: SIMD shaders (llvmpipe) run both sides.
    if (u_light_kind[i] == LIGHT_DIRECTIONAL) return u_light_position[i];
#endif
    vec3 to_light = u_light_position[i] - position;
    float d = safe_length(to_light);
    float resolution = POSITION_REL_EPS * max(safe_length(u_light_position[i]), position_length);
    vec3 l = d > resolution ? to_light / d : vec3(0.0);   // d is the length: no second normalize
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
    return l;
}

#ifdef HAS_SHADOWS
// The share of light i's map that sees the point: 1 lit, 0 in shadow, between for PCF; 1 for a
// light without a map and outside its map. The point first moves along its normal n (unit,
// turned to the light's side) by the normal offset; it is in shadow where a texel's stored depth
// is below its own less the slack (a shadow sampler's LEQUAL comparison, nearest texel). renderer/shadows.py Visibility is the exact twin the reference
// shades with (docs/shadows.md). Only the kinds of map the frame has are compiled in
// (HAS_SHADOW_2D, HAS_SHADOW_CUBE), and the filter loop only where a light filters (SHADOW_PCF):
// SIMD shaders run both sides of a branch.
#ifdef SHADOW_PCF
#define SHADOW_RADIUS int(map.z)
#else
#define SHADOW_RADIUS 0
#endif

#ifdef HAS_SHADOW_2D
// A 2D map (directional: orthographic; spot: perspective): `moved` is already in the map's
// texture space, its depth less the slack (uniforms.shadow_matrices folds both into the matrix),
// so a projective look-up of a shadow sampler (LEQUAL, nearest texel, clamped to the edge) is the
// hard comparison; PCF adds the texels around it. Points outside the map need no test: a
// directional map holds every receiver, and outside a spot's map lies outside its cone (f = 0).
float map_visibility(int i, vec4 moved, vec4 map) {
#ifdef SHADOW_PCF
    vec3 at = moved.xyz / moved.w;
    int radius = SHADOW_RADIUS;
    float spacing = 1.0 / map.x;
    float lit = 0.0;
    for (int u = -radius; u <= radius; ++u)
        for (int v = -radius; v <= radius; ++v)
            lit += texture(u_shadow_maps[i], at + vec3(spacing * vec2(u, v), 0.0));
    float taps = float(2 * radius + 1);
    return lit / (taps * taps);
#else
    return textureProj(u_shadow_maps[i], moved);
#endif
}
#endif

#ifdef HAS_SHADOW_CUBE
// A cube map (point lights, wide spots) of light-relative world directions d: the face is the
// largest component's, the stored depth that face's perspective depth of that component.
float cube_visibility(int i, vec3 d, vec4 map, vec4 depth) {
    vec3 a = abs(d);
    float major = max(max(a.x, a.y), a.z);
    float near = depth.x, far = depth.y;
    float own = 0.5 * ((far + near) / (far - near) - 2.0 * far * near / ((far - near) * major)) + 0.5 - depth.z;
#ifdef SHADOW_PCF
    // Texel steps across the face, along the two axes other than the major one.
    vec3 s = vec3(0.0, 1.0, 0.0), t = vec3(0.0, 0.0, 1.0);
    if (a.y >= a.x && a.y >= a.z) s = vec3(1.0, 0.0, 0.0);
    else if (a.z >= a.x) { s = vec3(1.0, 0.0, 0.0); t = vec3(0.0, 1.0, 0.0); }
    float spacing = 2.0 * major / map.x;
    int radius = SHADOW_RADIUS;
    float lit = 0.0;
    for (int u = -radius; u <= radius; ++u)
        for (int v = -radius; v <= radius; ++v)
            lit += texture(u_shadow_cubes[i], vec4(d + spacing * (float(u) * s + float(v) * t), own));
    float taps = float(2 * radius + 1);
    lit /= taps * taps;
#else
    float lit = texture(u_shadow_cubes[i], vec4(d, own));
#endif
    return own < 1.0 ? lit : 1.0;
}
#endif

// Where the point falls in light i's map: its eye-space position moved along the normal (unit,
// turned to the light's side) by the normal offset, through the eye-to-map matrix. Affine in the
// position, so Phong's vertex stage computes it and the fragment stage reads it interpolated
// (SHADOWS_FROM_VERTEX: perspective-correct interpolation is exact for it on a triangle but for the
// offset, which varies smoothly); Gouraud and flat light at vertices anyway.
vec4 shadow_coordinates(int i, vec3 position, vec3 n, vec3 l) {
    vec4 map = u_shadow_map[i];
    float texel = map.y;
#ifdef HAS_SHADOW_POSITIONAL
#ifdef HAS_DIRECTIONAL
    if (u_light_kind[i] != LIGHT_DIRECTIONAL)
#endif
        texel *= length(u_light_position[i] - position);
#endif
    vec3 p = position + (dot(n, l) < 0.0 ? -n : n) * (map.w * texel);
    return u_shadow_matrix[i] * vec4(p, 1.0);
}

// The visibility at map coordinates `moved` (shadow_coordinates).
float shadow_lookup(int i, vec4 moved) {
    vec4 map = u_shadow_map[i];
    if (map.x == 0.0) return 1.0;
    vec4 depth = u_shadow_depth[i];
#if defined(HAS_SHADOW_CUBE) && defined(HAS_SHADOW_2D)
    return depth.w > 0.0 ? cube_visibility(i, moved.xyz, map, depth) : map_visibility(i, moved, map);
#elif defined(HAS_SHADOW_CUBE)
    return cube_visibility(i, moved.xyz, map, depth);
#else
    return map_visibility(i, moved, map);
#endif
}

#ifdef SHADOWS_FROM_VERTEX
in vec4 v_shadow[NUM_LIGHTS];
#define shadow_factor(i, position, n, l) shadow_lookup(i, v_shadow[i])
#else
float shadow_factor(int i, vec3 position, vec3 n, vec3 l) {
    return shadow_lookup(i, shadow_coordinates(i, position, n, l));
}
#endif
#endif

#ifdef HAS_SPECULAR
// S: max(r.v, 0)^shininess (max(n.h, 0)^shininess for BLINN), 0 where l.n <= 0.
float specular_factor(vec3 n, vec3 l, vec3 v, float l_dot_n) {
#ifdef BLINN
    float cos_spec = dot(n, safe_normalize(l + v));
#else
    float cos_spec = dot(2.0 * l_dot_n * n - l, v);
#endif
    return l_dot_n > 0.0 ? safe_pow(max(cos_spec, 0.0), u_shininess) : 0.0;
}
#endif
#endif

// The lighting formula at an eye-space point; n need not be unit, view is view_vector(position). base is the vertex
// colour c times the texture colour t (vec4(1.0) without either, which the compiler folds away):
// ka' = ka base, kd' = kd base, alpha base.a.
vec4 shade(vec3 position, vec3 normal, vec3 view, vec4 base) {
    vec3 n = safe_normalize(normal);
    float position_length = safe_length(position);
    vec3 v = unit_view(view, position_length);
    vec3 ka = u_ka * base.rgb;
#ifdef BASE_IS_ONE
    vec3 rgb = u_ambient_emissive;
#else
    vec3 kd = u_kd * base.rgb;
    vec3 rgb = u_ke + ka * u_global_ambient;
#endif
#if NUM_LIGHTS > 0
    for (int i = 0; i < NUM_LIGHTS; ++i) {
        float f;
        vec3 l = light_vector(i, position, position_length, f);
        float l_dot_n = dot(l, n);
#ifdef HAS_SHADOWS
        f *= shadow_factor(i, position, n, l);
#endif
#ifdef BASE_IS_ONE
        vec3 lit = u_diffuse_product[i] * max(l_dot_n, 0.0);
#else
        vec3 lit = kd * u_light_diffuse[i] * max(l_dot_n, 0.0);
#endif
#ifdef HAS_SPECULAR
        lit += u_specular_product[i] * specular_factor(n, l, v, l_dot_n);
#endif
        rgb += ka * u_light_ambient[i] + f * lit;
    }
#endif
    return vec4(clamp(rgb, 0.0, 1.0), u_alpha * base.a);
}

#ifdef HAS_TEXTURE
// Gouraud and flat with a texture: the vertex stage splits the formula into the terms the
// texture modulates, ka' Ga + sum(ka' La + f kd' Ld max(l.n, 0)) (returned, clamped, with
// alpha), and those it does not, ke + sum(f ks Ls S) (`added`, clamped); the fragment stage
// draws clamp(modulated t + added) with alpha times t.a.
vec4 shade_parts(vec3 position, vec3 normal, vec3 view, vec4 base, out vec3 added) {
    vec3 n = safe_normalize(normal);
    float position_length = safe_length(position);
    vec3 v = unit_view(view, position_length);
    vec3 ka = u_ka * base.rgb;
    vec3 kd = u_kd * base.rgb;
    vec3 modulated = ka * u_global_ambient;
    added = u_ke;
#if NUM_LIGHTS > 0
    for (int i = 0; i < NUM_LIGHTS; ++i) {
        float f;
        vec3 l = light_vector(i, position, position_length, f);
        float l_dot_n = dot(l, n);
#ifdef HAS_SHADOWS
        f *= shadow_factor(i, position, n, l);
#endif
        modulated += ka * u_light_ambient[i] + f * (kd * u_light_diffuse[i] * max(l_dot_n, 0.0));
#ifdef HAS_SPECULAR
        added += f * (u_specular_product[i] * specular_factor(n, l, v, l_dot_n));
#endif
    }
#endif
    added = clamp(added, 0.0, 1.0);
    return vec4(clamp(modulated, 0.0, 1.0), u_alpha * base.a);
}
#endif

#if defined(HAS_ENVIRONMENT) || defined(ENVIRONMENT_BACKGROUND)
// (s, t) of a world-space direction in the environment's maps: turned by the environment's
// rotation about +y, then u = atan2(x, -z) / 2 pi, v = acos(y) / pi with t = 1 - v (the rows went
// up reversed).
vec2 environment_world_st(vec3 d) {
    vec3 e = safe_normalize(vec3(u_environment.x * d.x - u_environment.y * d.z, d.y,
                                 u_environment.y * d.x + u_environment.x * d.z));
    float u = atan(e.x, -e.z) * (0.5 / 3.14159265358979);
    return vec2(u - floor(u), 1.0 - acos(clamp(e.y, -1.0, 1.0)) / 3.14159265358979);
}

// The same of an eye-space direction: to world first (the inverse view rotation).
vec2 environment_st(vec3 eye) {
    return environment_world_st(transpose(u_view_rotation) * eye);
}
#endif

#ifdef PBR
// glTF 2.0's metallic-roughness BRDF (the specification's Appendix B; docs/materials.md), per
// fragment only; NumPy twins in renderer/shading.py (shade_pbr and the functions before it).
// F = f0 + (1 - f0) (1 - v.h)^5
vec3 fresnel_schlick(vec3 f0, float v_dot_h) {
    float x = 1.0 - v_dot_h;
    float x2 = x * x;
    return f0 + (1.0 - f0) * (x2 * x2 * x);
}

// pi D: GGX's alpha^2 / (pi ((n.h)^2 (alpha^2 - 1) + 1)^2) times pi, the denominator written
// alpha^2 (n.h)^2 + |n x h|^2 (no cancellation near n.h = 1 in float32); 0 where h = 0.
float ggx_times_pi(float alpha2, float n_dot_h, vec3 n_cross_h) {
    float k = alpha2 * n_dot_h * n_dot_h + dot(n_cross_h, n_cross_h);
    return k > 0.0 ? alpha2 / (k * k) : 0.0;
}

// The height-correlated Smith-GGX visibility V = G / (4 n.l n.v).
float smith_visibility(float alpha2, float n_dot_l, float n_dot_v) {
    float ggx_v = n_dot_l * sqrt(n_dot_v * n_dot_v * (1.0 - alpha2) + alpha2);
    float ggx_l = n_dot_v * sqrt(n_dot_l * n_dot_l * (1.0 - alpha2) + alpha2);
    float total = ggx_v + ggx_l;
    return total > 0.0 ? 0.5 / total : 0.0;
}


#ifdef HAS_ENVIRONMENT
// Image-based lighting by the split-sum approximation (renderer/environment.py makes the maps;
// the reference integrates the environment instead, measuring this).
uniform sampler2D u_irradiance;          // E(n), equirectangular (units from PBR_UNIT: gl.py)
uniform sampler2DArray u_prefiltered;    // GGX-prefiltered radiance, PREFILTER_LAYERS roughnesses 0..1
uniform sampler2D u_brdf_lut;            // A, B, G by (n.v, roughness)

#ifdef ENVIRONMENT_SAMPLES
uniform sampler2D u_environment_mipmaps;     // the radiance at its full size, mipmapped (trilinear)

// Hammersley's point i of ENVIRONMENT_SAMPLES: ((i + 0.5) / N, the radical inverse of i in base
// 2), renderer/environment.py's _hammersley; the same set at every fragment.
vec2 hammersley(int i) {
    uint bits = uint(i);
    bits = (bits << 16u) | (bits >> 16u);
    bits = ((bits & 0x55555555u) << 1u) | ((bits & 0xAAAAAAAAu) >> 1u);
    bits = ((bits & 0x33333333u) << 2u) | ((bits & 0xCCCCCCCCu) >> 2u);
    bits = ((bits & 0x0F0F0F0Fu) << 4u) | ((bits & 0xF0F0F0F0u) >> 4u);
    bits = ((bits & 0x00FF00FFu) << 8u) | ((bits & 0xFF00FF00u) >> 8u);
    return vec2((float(i) + 0.5) / float(ENVIRONMENT_SAMPLES), float(bits) * 2.3283064365386963e-10);
}

// The specular int F D V n.l L by GGX importance sampling with filtered importance sampling
// (Krivanek and Colbert, GPU Gems 3, ch. 20), over ENVIRONMENT_SAMPLES half vectors h of pdf
// D n.h (l = reflect(-v, h): pdf D n.h / (4 v.h)), each sample's radiance L read at mip level
// 0.5 log2(omega_s / omega_p) + ENVIRONMENT_LOD_BIAS (at least 0), omega_s = 1 / (N pdf) its solid
// angle and omega_p = (2 pi / W) (pi / H) sin(theta) a level-0 texel's at l's latitude. With
// w = F V n.l 4 v.h / n.h, sum(w L) / N estimates the integral and sum(w) / N the lobe's albedo,
// which the BRDF table holds exactly (`albedo`, f0 A + B): the estimate is albedo sum(w L) / sum(w),
// so the fixed sample set's error in the lobe's energy (grazing angles, where samples fall below
// the horizon) cancels, and a uniform environment is exact at any N. World space (the
// environment's y is the world's), so the latitude is l.y.
vec3 environment_specular(vec3 n, vec3 v, vec3 f0, float roughness, vec3 albedo) {
    mat3 to_world = transpose(u_view_rotation);
    vec3 nw = to_world * n, vw = to_world * v;
    vec3 up = abs(nw.z) < 0.999 ? vec3(0.0, 0.0, 1.0) : vec3(1.0, 0.0, 0.0);
    vec3 t = safe_normalize(cross(up, nw));
    vec3 b = cross(nw, t);
    float n_dot_v = clamp(dot(nw, vw), 0.0, 1.0);
    float alpha = max(roughness * roughness, PBR_MIN_ALPHA);
    float alpha2 = alpha * alpha;
    vec2 size = vec2(textureSize(u_environment_mipmaps, 0));
    float texel = (2.0 * 3.14159265358979 / size.x) * (3.14159265358979 / size.y);
    float pole = sin(0.5 * 3.14159265358979 / size.y);          // the polar rows' centres
    vec3 sum = vec3(0.0), wsum = vec3(0.0);
    for (int i = 0; i < ENVIRONMENT_SAMPLES; ++i) {
        vec2 xi = hammersley(i);
        float cos_h = sqrt((1.0 - xi.x) / (1.0 + (alpha2 - 1.0) * xi.x));
        float sin_h = sqrt(max(1.0 - cos_h * cos_h, 0.0));
        float phi = 2.0 * 3.14159265358979 * xi.y;
        vec3 h = t * (sin_h * cos(phi)) + b * (sin_h * sin(phi)) + nw * cos_h;
        float v_dot_h = dot(vw, h);
        vec3 l = 2.0 * v_dot_h * h - vw;
        float n_dot_l = dot(nw, l);
        if (n_dot_l > 0.0) {
            n_dot_l = min(n_dot_l, 1.0);
            v_dot_h = clamp(v_dot_h, 0.0, 1.0);
            float k = alpha2 * cos_h * cos_h + sin_h * sin_h;
            float d = alpha2 / (3.14159265358979 * k * k);
            float omega_s = 4.0 * v_dot_h / (float(ENVIRONMENT_SAMPLES) * d * cos_h);
            float omega_p = texel * max(sqrt(max(1.0 - l.y * l.y, 0.0)), pole);
            float lod = max(0.5 * log2(max(omega_s / omega_p, 1e-30)) + ENVIRONMENT_LOD_BIAS, 0.0);
            vec3 radiance = textureLod(u_environment_mipmaps, environment_world_st(l), lod).rgb;
            vec3 w = fresnel_schlick(f0, v_dot_h)
                     * (smith_visibility(alpha2, n_dot_l, n_dot_v) * n_dot_l * 4.0 * v_dot_h / cos_h);
            sum += w * radiance;
            wsum += w;
        }
    }
    return albedo * (sum / max(wsum, vec3(1e-30)));
}
#endif

// Diffuse c_diff (1 - f0) (1 - G) E / pi plus specular prefiltered(r, roughness) (f0 A + B)
// (with ENVIRONMENT_SAMPLES: environment_specular), times the intensity and the occlusion.
vec3 environment_light(vec3 n, vec3 v, vec3 c_diff, vec3 f0, float roughness, float occlusion) {
    float n_dot_v = clamp(dot(n, v), 0.0, 1.0);
    // the table's samples at i / (BRDF_LUT_SIZE - 1): texel centres
    vec2 at = (vec2(n_dot_v, clamp(roughness, 0.0, 1.0)) * float(BRDF_LUT_SIZE - 1) + 0.5) / float(BRDF_LUT_SIZE);
    vec3 lut = texture(u_brdf_lut, at).rgb;
    vec3 irradiance = texture(u_irradiance, environment_st(n)).rgb;
#ifdef ENVIRONMENT_SAMPLES
    vec3 diffuse = c_diff * (1.0 - f0) * (1.0 - lut.b) * irradiance * (1.0 / 3.14159265358979);
    return (diffuse + environment_specular(n, v, f0, roughness, f0 * lut.r + lut.g)) * (u_environment.z * occlusion);
#else
    // The lobe's dominant direction: towards n as it widens (Frostbite's fit, for GGX with Smith)
    float a = roughness * roughness;
    float smooth_ = 1.0 - a;
    vec2 st = environment_st(mix(n, 2.0 * dot(n, v) * n - v, smooth_ * (sqrt(smooth_) + a)));
    float layer = clamp(roughness, 0.0, 1.0) * float(PREFILTER_LAYERS - 1);
    float below = min(floor(layer), float(PREFILTER_LAYERS - 2));
    vec3 prefiltered = mix(texture(u_prefiltered, vec3(st, below)).rgb, texture(u_prefiltered, vec3(st, below + 1.0)).rgb,
                           layer - below);
    vec3 diffuse = c_diff * (1.0 - f0) * (1.0 - lut.b) * irradiance * (1.0 / 3.14159265358979);
    return (diffuse + prefiltered * (f0 * lut.r + lut.g)) * (u_environment.z * occlusion);
#endif
}
#endif

// Per light (f_diffuse + f_specular) pi C max(n.l, 0) f, C the light's diffuse colour and f its
// attenuation times spot factor; plus Ga c_diff occlusion, the environment's light (if any) and
// the emissive. base is the base colour (the material's times the vertex colour and texel); the
// alpha is the caller's (alpha_mode).
vec3 shade_pbr(vec3 position, vec3 normal, vec3 view, vec3 base, float metallic, float roughness,
               float occlusion, vec3 emissive) {
    vec3 n = safe_normalize(normal);
    float position_length = safe_length(position);
    vec3 v = unit_view(view, position_length);
    vec3 c_diff = base * (1.0 - metallic);
    vec3 f0 = PBR_DIELECTRIC_F0 * (1.0 - metallic) + base * metallic;
    float alpha = max(roughness * roughness, PBR_MIN_ALPHA);
    float alpha2 = alpha * alpha;
    vec3 rgb = emissive + u_global_ambient * c_diff * occlusion;
#ifdef HAS_ENVIRONMENT
    rgb += environment_light(n, v, c_diff, f0, roughness, occlusion);
#endif
#if NUM_LIGHTS > 0
    float n_dot_v = clamp(dot(n, v), 0.0, 1.0);
    for (int i = 0; i < NUM_LIGHTS; ++i) {
        float f;
        vec3 l = light_vector(i, position, position_length, f);
        float n_dot_l = dot(n, l);
#ifdef HAS_SHADOWS
        f *= shadow_factor(i, position, n, l);
#endif
        if (n_dot_l > 0.0) {
            n_dot_l = min(n_dot_l, 1.0);
            vec3 h = safe_normalize(l + v);
            vec3 fresnel = fresnel_schlick(f0, clamp(dot(v, h), 0.0, 1.0));
            float specular = ggx_times_pi(alpha2, dot(n, h), cross(n, h)) * smith_visibility(alpha2, n_dot_l, n_dot_v);
            vec3 brdf = (1.0 - fresnel) * c_diff + fresnel * specular;    // pi (f_diffuse + f_specular)
            rgb += f * (brdf * u_light_diffuse[i] * n_dot_l);
        }
    }
#endif
#if defined(TONEMAP_NEUTRAL) || defined(TONEMAP_ACES)
    return rgb;                                  // the tone map takes the unclamped colour
#else
    return clamp(rgb, 0.0, 1.0);
#endif
}

// The sRGB transfer function's inverse (IEC 61966-2-1): glTF's base colour and emissive texels.
vec3 srgb_to_linear(vec3 c) {
    vec3 high = pow((max(c, vec3(0.04045)) + 0.055) / 1.055, vec3(2.4));
    return mix(high, c / 12.92, lessThanEqual(c, vec3(0.04045)));
}
#endif

#if defined(OUTPUT_SRGB) || defined(TONEMAP_NEUTRAL) || defined(TONEMAP_ACES)
// The colour output (scene output_encoding and tonemap; NumPy twins in renderer/shading.py,
// output_color): the tone map, then the sRGB encoding.
#ifdef TONEMAP_NEUTRAL
vec3 tonemap(vec3 color) {                       // Khronos PBR Neutral
    color = max(color, 0.0);
    const float start = 0.8 - 0.04;
    const float desaturation = 0.15;
    float x = min(color.r, min(color.g, color.b));
    float offset = x < 0.08 ? x - 6.25 * x * x : 0.04;
    color -= offset;
    float peak = max(color.r, max(color.g, color.b));
    if (peak < start) return color;
    const float d = 1.0 - start;
    float new_peak = 1.0 - d * d / (peak + d - start);
    color *= new_peak / peak;
    float g = 1.0 - 1.0 / (desaturation * (peak - new_peak) + 1.0);
    return mix(color, vec3(new_peak), g);
}
#endif
#ifdef TONEMAP_ACES
vec3 tonemap(vec3 color) {                       // ACES, Stephen Hill's fit (columns below)
    const mat3 aces_input = mat3(0.59719, 0.07600, 0.02840, 0.35458, 0.90834, 0.13383, 0.04823, 0.01566, 0.83777);
    const mat3 aces_output = mat3(1.60475, -0.10208, -0.00327, -0.53108, 1.10813, -0.07276, -0.07367, -0.00605,
                                  1.07602);
    color = aces_input * color;
    color = (color * (color + 0.0245786) - 0.000090537) / (color * (0.983729 * color + 0.4329510) + 0.238081);
    return clamp(aces_output * color, 0.0, 1.0);
}
#endif

vec3 output_color(vec3 rgb) {
#if defined(TONEMAP_NEUTRAL) || defined(TONEMAP_ACES)
    rgb = tonemap(rgb);
#endif
#ifdef OUTPUT_SRGB
    vec3 c = clamp(rgb, 0.0, 1.0);
    vec3 high = 1.055 * pow(max(c, vec3(0.0031308)), vec3(1.0 / 2.4)) - 0.055;
    rgb = mix(high, 12.92 * c, lessThanEqual(c, vec3(0.0031308)));
#endif
    return rgb;
}
#endif

// The uniform blocks every stage reads, std140; renderer/uniforms.py packs them in this order
// (FRAME_BLOCK, DRAW_BLOCK: a test checks each offset against the driver's). Each block holds
// first what a new camera changes, then the rest. Every member is declared in every variant, so
// a block's layout depends on NUM_LIGHTS alone.

// One per frame: the camera and the lights.
layout(std140) uniform Frame {
    mat4 u_projection;                        // P
    mat3 u_view_rotation;                     // V's rotation: world to eye directions
#if NUM_LIGHTS > 0
    vec3 u_light_position[NUM_LIGHTS];        // eye space; directional: unit vector towards the light
    vec3 u_light_axis[NUM_LIGHTS];            // eye space unit spot axis
    int u_light_kind[NUM_LIGHTS];
    vec3 u_light_ambient[NUM_LIGHTS];
    vec3 u_light_diffuse[NUM_LIGHTS];
    vec3 u_light_attenuation[NUM_LIGHTS];     // a, b, c; validation guarantees a > 0, b, c >= 0
    float u_light_cos_cutoff[NUM_LIGHTS];
    float u_light_exponent[NUM_LIGHTS];
#endif
    vec3 u_global_ambient;
    vec4 u_environment;                       // cos, sin of its rotation about +y; its intensity; 0
};

// One per draw: its matrices (built in float64, uploaded once as float32), its material and the
// products of material and light colours, formed once per draw on the CPU in float32 (the seed's
// DiffuseProduct and SpecularProduct).
layout(std140) uniform Draw {
    mat4 u_mvp;                               // P @ V @ M
    mat4 u_model_view;                        // V @ M (camera-relative: the eye is subtracted in float64)
    mat3 u_normal_matrix;                     // inverse transpose of the model-view's upper 3x3
    mat3 u_world_normal_matrix;               // model to world normals (the normal output)
    vec3 u_ka;
    float u_shininess;
    vec3 u_kd;
    float u_alpha;
    vec3 u_ke;
    int u_object_id;                          // k + 1 for scene.objects[k]
    vec3 u_ambient_emissive;                  // ke + ka Ga
    vec4 u_base_color;                        // PBR materials (the Phong numbers above unused there)
    float u_metallic;
    float u_roughness;
    float u_alpha_cutoff;
    float u_occlusion_strength;
    float u_normal_scale;
#if NUM_LIGHTS > 0
    vec3 u_diffuse_product[NUM_LIGHTS];       // kd Ld
    vec3 u_specular_product[NUM_LIGHTS];      // ks Ls
#endif
};

#if defined(HAS_SHADOWS) && NUM_LIGHTS > 0
// Only where the draw receives shadows (renderer/uniforms.py SHADOW_CAMERA, SHADOW_REST): per
// light, eye space to its map (a cube map: to world space less the light's position), then
// (map size, 0 for none; texel footprint, world units, per unit of distance for a positional
// light; filter radius in texels, 0 for hard; normal offset in texels) and (near, far, depth
// slack, 1 for a cube map).
layout(std140) uniform Shadows {
    mat4 u_shadow_matrix[NUM_LIGHTS];
    vec4 u_shadow_map[NUM_LIGHTS];
    vec4 u_shadow_depth[NUM_LIGHTS];
};
// Compared (LEQUAL) by the sampler. Light i's map on texture unit 1 + i (a 2D map) or 1 + MAX_LIGHTS + i (a cube map).
uniform sampler2DShadow u_shadow_maps[NUM_LIGHTS];
uniform samplerCubeShadow u_shadow_cubes[NUM_LIGHTS];
#endif

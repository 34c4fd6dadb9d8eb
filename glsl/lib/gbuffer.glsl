// The G-buffer as every pass reads it (the prepass writes it: glsl/prepass.glsl): one
// accessor per quantity, so that its storage is decided here and in mgl_gi/buffers.py (the
// NumPy twin: pack/unpack for tests, oracle inputs, AOVs, EXR) and nowhere else. A pass
// declares what it reads in reflect() by these names (position, normal, depth, albedo,
// material, motion, object_id); the dispatcher binds what they are stored in.
//
// Stored (28 bytes a pixel, 12 more with meshes: geo_normal, material_id):
//   normal     rgba32f  world normal facing the camera (xyz), w = the view depth signed by the
//                       face hit: +depth front face, -depth back; 0 0 0 0 on the sky (a hit's
//                       depth is > 0). gbuffer_normal4 gives w = sign (+1 / -1, 0 on the sky),
//                       gbuffer_depth |w|: one fetch for a tap reading both. (Octahedral in
//                       rg32f would save 8 bytes but its decoding costs 9% of SVGF's a-trous
//                       filter, whose taps read it: docs/architecture.md)
//   object_id  r32f     object index; -1 on the sky
//   motion     rg32f    pixels, current minus previous position
// With meshes (HAS_MESH):
//   geo_normal   rgba16f  the geometric normal (read by the path tracer itself)
//   material_id  r32f     the hit's material (a mesh part's, or the object's); -1 on the sky
// With textures (HAS_TEXTURES):
//   albedo       rgba32f  the base colour with its texture
// Computed (mgl_gi/buffers.py ViewSpec; no storage):
//   depth      view-space z, positive in front; 0 on the sky: |normal.w|
//   position   the camera + depth * the film point's ray (pixel centre + jitter) scaled to unit view depth
//              (lib/camera.glsl: camera_plane_ray); needs this frame's camera uniforms
//   material, and albedo without textures: the scene's tables (lib/scene.glsl) at the
//              hit's material (material_id with meshes, else the object's)
#include "lib/common.glsl"
#include "lib/camera.glsl"
#include "lib/scene.glsl"

uniform sampler2D u_normal;
uniform sampler2D u_motion;
uniform sampler2D u_object_id;
#ifdef HAS_MESH
uniform sampler2D u_material_id;
#endif
#ifdef HAS_TEXTURES
uniform sampler2D u_albedo;
#endif

// View-space z, positive in front; 0 on the sky.
float gbuffer_depth(ivec2 pixel) { return abs(texelFetch(u_normal, pixel, 0).w); }

// World position, w = 1 on a hit and 0 on the sky: on the pixel's primary ray (film_point) (the
// prepass's camera_ray before it is normalised), at the stored view depth. (A cheaper ray,
// its per-pixel divisions taken out, put the points 1e-6 m off that ray and moved the path
// tracer's oracle comparison by 3e-3: the points must lie on the rays that found them.)
vec4 gbuffer_position4(ivec2 pixel) {
    float z = gbuffer_depth(pixel);
    return z > 0.0 ? vec4(u_cam_pos + z * camera_plane_ray(film_point(pixel)), 1.0) : vec4(0.0);
}

// World normal facing the camera, w = +1 where the front face was hit, -1 the back; 0 on the sky.
vec4 gbuffer_normal4(ivec2 pixel) {
    vec4 n = texelFetch(u_normal, pixel, 0);
    return vec4(n.xyz, sign(n.w));
}

// Object index (a float holding an integer); -1 on the sky.
float gbuffer_object_id(ivec2 pixel) { return texelFetch(u_object_id, pixel, 0).r; }

// Index of the material seen (materials[] of lib/scene.glsl); -1 on the sky. The tables are read
// through lib/scene.glsl's accessors: a pass compiled with SCENE_TABLES gets the scene's constants
// (a varying-index buffer read is a gather per lane on llvmpipe: rnlm_spatial's, 0.8x its time).
int gbuffer_material_index(ivec2 pixel) {
#ifdef HAS_MESH
    return int(texelFetch(u_material_id, pixel, 0).r);
#else
    float id = gbuffer_object_id(pixel);
    return id >= 0.0 ? object_material(int(id)) : -1;
#endif
}

// Base colour of the surface seen, its texture applied (0 on the sky).
vec3 gbuffer_albedo(ivec2 pixel) {
#ifdef HAS_TEXTURES
    return texelFetch(u_albedo, pixel, 0).rgb;
#else
    int m = gbuffer_material_index(pixel);
    return m >= 0 ? material_at(m).albedo_roughness.rgb : vec3(0.0);
#endif
}

// roughness, metallic, specular (F0 of dielectrics), glossy flag (0 on the sky).
vec4 gbuffer_material(ivec2 pixel) {
    int i = gbuffer_material_index(pixel);
    if (i < 0) return vec4(0.0);
    Material m = material_at(i);
    return vec4(m.albedo_roughness.a, m.emission_metallic.a, m.specular_glossy.xy);
}

// The surface seen, as the shading code takes it (albedo, roughness, metallic, specular; no
// emission): one lookup of the scene's tables where gbuffer_albedo and gbuffer_material
// would make two. Only on a hit (gbuffer_object_id >= 0).
Surface gbuffer_surface(ivec2 pixel) {
    Material m = material_at(gbuffer_material_index(pixel));
    Surface s = Surface(m.albedo_roughness.rgb, m.albedo_roughness.a, m.emission_metallic.a, m.specular_glossy.x,
                        vec3(0.0));
#ifdef HAS_TEXTURES
    s.albedo = gbuffer_albedo(pixel);
#endif
    return s;
}

// The direction from the surface seen at a pixel towards the camera (the primary ray's
// reverse, through the film point the prepass traced: no depth needed).
vec3 gbuffer_view_direction(ivec2 pixel) { return -camera_ray(film_point(pixel)); }

// Pixels, current minus previous position of the surface seen.
vec2 gbuffer_motion(ivec2 pixel) { return texelFetch(u_motion, pixel, 0).xy; }

// The G-buffer as every pass reads it (the prepass writes it: glsl/prepass.glsl): one
// accessor per quantity, so that its storage is decided here and in mgl_gi/buffers.py (the
// NumPy twin: pack/unpack for tests, oracle inputs, AOVs, EXR) and nowhere else. A pass
// declares the buffers it reads in reflect() by these names (position, normal, depth,
// albedo, material, motion, object_id); the dispatcher binds what they are stored in.
#include "lib/common.glsl"

uniform sampler2D u_position;
uniform sampler2D u_normal;
uniform sampler2D u_depth;
uniform sampler2D u_albedo;
uniform sampler2D u_material;
uniform sampler2D u_motion;
uniform sampler2D u_object_id;

// World position, w = 1 on a hit and 0 on the sky.
vec4 gbuffer_position4(ivec2 pixel) { return texelFetch(u_position, pixel, 0); }
// World normal facing the camera, w = +1 where the front face was hit, -1 the back.
vec4 gbuffer_normal4(ivec2 pixel) { return texelFetch(u_normal, pixel, 0); }
// View-space z, positive in front; 0 on the sky.
float gbuffer_depth(ivec2 pixel) { return texelFetch(u_depth, pixel, 0).r; }
// Base colour of the surface seen (0 on the sky).
vec3 gbuffer_albedo(ivec2 pixel) { return texelFetch(u_albedo, pixel, 0).rgb; }
// roughness, metallic, specular (F0 of dielectrics), glossy flag (0 on the sky).
vec4 gbuffer_material(ivec2 pixel) { return texelFetch(u_material, pixel, 0); }
// Pixels, current minus previous position of the surface seen.
vec2 gbuffer_motion(ivec2 pixel) { return texelFetch(u_motion, pixel, 0).xy; }
// Object index (a float holding an integer); -1 on the sky.
float gbuffer_object_id(ivec2 pixel) { return texelFetch(u_object_id, pixel, 0).r; }

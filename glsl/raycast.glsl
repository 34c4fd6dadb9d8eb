// Not a pipeline stage: traces a list of arbitrary rays through the scene (lib/intersect.glsl)
// for tests and tools (mgl_gi/gl/raycast.py). Ray i is texel (i % width, i / width) of
// u_ray_origin (xyz, w = tmax) and u_ray_dir (xyz); the hit goes to the same texel of
// img_hit (t or -1, object or -1), img_hit_normal (geometric) and img_hit_shading.
#include "lib/intersect.glsl"

uniform sampler2D u_ray_origin;
uniform sampler2D u_ray_dir;
uniform int u_num_rays;
uniform int u_any_hit;

layout(rgba32f) uniform writeonly image2D img_hit;
layout(rgba32f) uniform writeonly image2D img_hit_normal;
layout(rgba32f) uniform writeonly image2D img_hit_shading;

void shade(ivec2 pixel) {
    if (pixel.y * u_size.x + pixel.x >= u_num_rays) return;
    vec4 o = texelFetch(u_ray_origin, pixel, 0);
    vec3 d = texelFetch(u_ray_dir, pixel, 0).xyz;
    Hit h = trace_scene(o.xyz, d, o.w, u_any_hit != 0);
    bool found = h.object >= 0;
    imageStore(img_hit, pixel, vec4(found ? h.t : -1.0, float(h.object), 0.0, 0.0));
    imageStore(img_hit_normal, pixel, vec4(h.normal, 0.0));
    imageStore(img_hit_shading, pixel, vec4(h.shading_normal, 0.0));
}

#include "lib/entry.glsl"

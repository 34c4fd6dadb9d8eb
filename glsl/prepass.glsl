// Stage 1, prepass: primary visibility into the G-buffer, one ray through each pixel centre.
// Writes: position (xyz, w = 1 on a hit), normal (world, facing the camera; w = +1 if the
// front face was hit, -1 the back), depth (view-space z, 0 where nothing is hit), albedo,
// material (roughness, metallic, specular, glossy flag), motion (pixels, current minus
// previous), object_id (-1 where nothing is hit).
#include "lib/intersect.glsl"
#include "lib/camera.glsl"

layout(rgba32f) uniform writeonly image2D img_position;
layout(rgba32f) uniform writeonly image2D img_normal;
layout(r32f) uniform writeonly image2D img_depth;
layout(rgba32f) uniform writeonly image2D img_albedo;
layout(rgba32f) uniform writeonly image2D img_material;
layout(rg32f) uniform writeonly image2D img_motion;
layout(r32f) uniform writeonly image2D img_object_id;

void shade(ivec2 pixel) {
    vec2 centre = vec2(pixel) + 0.5;
    vec3 rd = camera_ray(centre);
    Hit h = trace_scene(u_cam_pos, rd, INF, false);
    if (h.object < 0) {
        imageStore(img_position, pixel, vec4(0.0));
        imageStore(img_normal, pixel, vec4(0.0));
        imageStore(img_depth, pixel, vec4(0.0));
        imageStore(img_albedo, pixel, vec4(0.0));
        imageStore(img_material, pixel, vec4(0.0));
        imageStore(img_motion, pixel, vec4(centre - project_previous(rd), 0.0, 0.0));  // the sky is at infinity
        imageStore(img_object_id, pixel, vec4(-1.0));
        return;
    }
    vec3 p = u_cam_pos + h.t * rd;
    bool front = dot(rd, h.normal) < 0.0;
    vec3 n = front ? h.normal : -h.normal;
    Material m = materials[objects[h.object].info.y];
    vec3 previous = p - objects[h.object].velocity.xyz;
    imageStore(img_position, pixel, vec4(p, 1.0));
    imageStore(img_normal, pixel, vec4(n, front ? 1.0 : -1.0));
    imageStore(img_depth, pixel, vec4(dot(p - u_cam_pos, u_cam_forward)));
    imageStore(img_albedo, pixel, vec4(m.albedo_roughness.rgb, 1.0));
    imageStore(img_material, pixel, vec4(m.albedo_roughness.a, m.emission_metallic.a, m.specular_glossy.xy));
    imageStore(img_motion, pixel, vec4(centre - project_previous(previous - u_prev_cam_pos), 0.0, 0.0));
    imageStore(img_object_id, pixel, vec4(float(h.object)));
}

#include "lib/entry.glsl"

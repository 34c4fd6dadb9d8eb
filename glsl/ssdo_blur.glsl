// Stage 6, SSDO, second dispatch (mgl_gi/passes/ssdo.py runs it after ssdo.glsl; oracle:
// mgl_gi/oracle/ssdo.py, blur): the 3x3 geometry-aware box over do_raw -> `do`. Matte
// pixels and the sky get 0.
#include "lib/screen.glsl"

uniform sampler2D u_position;
uniform sampler2D u_normal;
uniform sampler2D u_material;
uniform sampler2D u_do_raw;
layout(rgba32f) uniform writeonly image2D img_do;

void shade(ivec2 pixel) {
    vec4 pos = texelFetch(u_position, pixel, 0);
    if (pos.w <= 0.0 || texelFetch(u_material, pixel, 0).w <= 0.5) {
        imageStore(img_do, pixel, vec4(0.0));
        return;
    }
    vec3 n = texelFetch(u_normal, pixel, 0).xyz;
    float fp = pixel_footprint(view_depth(pos.xyz));
    vec4 sum = texelFetch(u_do_raw, pixel, 0);
    float wsum = 1.0;
    for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
            ivec2 q = pixel + ivec2(dx, dy);
            if ((dx == 0 && dy == 0) || !on_screen(q)) continue;
            vec4 pq = texelFetch(u_position, q, 0);
            if (pq.w <= 0.0 || texelFetch(u_material, q, 0).w <= 0.5) continue;
            float w = surface_weight(n, pos.xyz, fp, texelFetch(u_normal, q, 0).xyz, pq.xyz);
            sum += w * texelFetch(u_do_raw, q, 0);
            wsum += w;
        }
    imageStore(img_do, pixel, sum / wsum);
}

#include "lib/entry.glsl"

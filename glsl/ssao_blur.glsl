// Stage 5, SSAO, second dispatch (mgl_gi/passes/ssao.py runs it after ssao.glsl; oracle:
// mgl_gi/oracle/ssao.py, blur): the 3x3 geometry-aware box that removes the interleave
// pattern of ao_raw -> `ao`. Glossy pixels (SSDO's) and the sky get ao = 1.
#include "lib/screen.glsl"

uniform sampler2D u_position;
uniform sampler2D u_normal;
uniform sampler2D u_material;
uniform sampler2D u_ao_raw;
layout(r32f) uniform writeonly image2D img_ao;

void shade(ivec2 pixel) {
    vec4 pos = texelFetch(u_position, pixel, 0);
    if (pos.w <= 0.0 || texelFetch(u_material, pixel, 0).w > 0.5) {
        imageStore(img_ao, pixel, vec4(1.0));
        return;
    }
    vec3 n = texelFetch(u_normal, pixel, 0).xyz;
    float fp = pixel_footprint(view_depth(pos.xyz));
    float sum = texelFetch(u_ao_raw, pixel, 0).r, wsum = 1.0;
    for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
            ivec2 q = pixel + ivec2(dx, dy);
            if ((dx == 0 && dy == 0) || !on_screen(q)) continue;
            vec4 pq = texelFetch(u_position, q, 0);
            if (pq.w <= 0.0 || texelFetch(u_material, q, 0).w > 0.5) continue;
            float w = surface_weight(n, pos.xyz, fp, texelFetch(u_normal, q, 0).xyz, pq.xyz);
            sum += w * texelFetch(u_ao_raw, q, 0).r;
            wsum += w;
        }
    imageStore(img_ao, pixel, vec4(sum / wsum));
}

#include "lib/entry.glsl"

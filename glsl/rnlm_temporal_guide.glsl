// Stage 4, temporal RNLM, second dispatch (mgl_gi/passes/rnlm_temporal.py runs it after
// rnlm_temporal.glsl; oracle: mgl_gi/oracle/rnlm_temporal.py, guide): the block means of the
// new history's luminance over the pixel's own surface, and the variance of those means
// -> rnlm_guide (d, var, s, var). rnlm_spatial reads it this frame; the radiance test of
// rnlm_temporal.glsl reads it next frame as u_rnlm_guide_prev. Three fetches a texel: the
// luminance and variance rnlm_temporal.glsl left in rnlm_lum, and the G-buffer's object id
// and normal (this frame's: the history is made at this frame's samples).
#include "lib/screen.glsl"
#include "lib/gbuffer.glsl"
#include "lib/outputs.glsl"

#ifndef BLOCK_RADIUS
#define BLOCK_RADIUS 1
#endif

uniform sampler2D u_rnlm_lum;   // lum(e_d), var_d, lum(e_s), var_s
OUTPUT(rgba16f, rnlm_guide)

// The block is the part of the 3x3 on the pixel's own surface (same object, normals within
// ~37 degrees): a block mean across a silhouette would make an edge pixel unlike its own
// surface and leave it unfiltered.
void shade(ivec2 pixel) {
    float id = gbuffer_object_id(pixel);
    vec3 n0 = gbuffer_normal4(pixel).xyz;
    vec4 sum = vec4(0.0);
    float count = 0.0;
    for (int dy = -BLOCK_RADIUS; dy <= BLOCK_RADIUS; ++dy)
        for (int dx = -BLOCK_RADIUS; dx <= BLOCK_RADIUS; ++dx) {
            ivec2 q = pixel + ivec2(dx, dy);
            if (!on_screen(q)) continue;
            if (abs(gbuffer_object_id(q) - id) > 0.5) continue;
            if ((dx != 0 || dy != 0) && dot(gbuffer_normal4(q).xyz, n0) < 0.8) continue;
            sum += texelFetch(u_rnlm_lum, q, 0);
            count += 1.0;
        }
    // Block mean, and the variance of that mean (independent pixels).
    STORE(rnlm_guide, pixel, half_round(vec4(sum.x / count, sum.y / (count * count), sum.z / count,
                                             sum.w / (count * count))));
}

#include "lib/entry.glsl"

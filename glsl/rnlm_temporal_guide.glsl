// Stage 4, temporal RNLM, second dispatch (mgl_gi/passes/rnlm_temporal.py runs it after
// rnlm_temporal.glsl; oracle: mgl_gi/oracle/rnlm_temporal.py, guide): the block means of the
// new history's luminance over the pixel's own surface, and the variance of those means
// -> rnlm_guide (d, var, s, var). rnlm_spatial reads it this frame; the block matching of
// rnlm_temporal.glsl reads it next frame as u_rnlm_guide_prev.
#include "lib/screen.glsl"
#include "lib/outputs.glsl"

#ifndef BLOCK_RADIUS
#define BLOCK_RADIUS 1
#endif

uniform sampler2D u_history_diffuse;
uniform sampler2D u_history_specular;
uniform sampler2D u_variance;
uniform sampler2D u_history_geometry;   // this frame's, just written by rnlm_temporal.glsl
uniform sampler2D u_history_normal;
OUTPUT(rgba32f, rnlm_guide)

// The block is the part of the 3x3 on the pixel's own surface (same object, normals within
// ~37 degrees): a block mean across a silhouette would make an edge pixel unlike its own
// surface and leave it unfiltered.
void shade(ivec2 pixel) {
    vec4 g0 = texelFetch(u_history_geometry, pixel, 0);
    vec3 n0 = texelFetch(u_history_normal, pixel, 0).xyz;
    float sd = 0.0, ss = 0.0, vd = 0.0, vs = 0.0, count = 0.0;
    for (int dy = -BLOCK_RADIUS; dy <= BLOCK_RADIUS; ++dy)
        for (int dx = -BLOCK_RADIUS; dx <= BLOCK_RADIUS; ++dx) {
            ivec2 q = pixel + ivec2(dx, dy);
            if (!on_screen(q)) continue;
            if (abs(texelFetch(u_history_geometry, q, 0).w - g0.w) > 0.5) continue;
            if ((dx != 0 || dy != 0) && dot(texelFetch(u_history_normal, q, 0).xyz, n0) < 0.8) continue;
            sd += luminance(texelFetch(u_history_diffuse, q, 0).rgb);
            ss += luminance(texelFetch(u_history_specular, q, 0).rgb);
            vec2 v = texelFetch(u_variance, q, 0).xy;
            vd += v.x;
            vs += v.y;
            count += 1.0;
        }
    // Block mean, and the variance of that mean (independent pixels).
    STORE(rnlm_guide, pixel, vec4(sd / count, vd / (count * count), ss / count, vs / (count * count)));
}

#include "lib/entry.glsl"

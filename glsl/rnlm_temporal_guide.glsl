// Stage 4, temporal RNLM, second dispatch (mgl_gi/passes/rnlm_temporal.py runs it after
// rnlm_temporal.glsl; oracle: mgl_gi/oracle/rnlm_temporal.py, guide): the block means of the
// new history's luminance over the pixel's own surface, and the variance of those means
// -> rnlm_guide (d, var, s, var), packed with the pixel's geometry sample (lib/packed.glsl).
// rnlm_spatial reads it this frame; rnlm_temporal.glsl reads it next frame as
// u_rnlm_guide_prev (the radiance test the guide, the reprojection test the geometry). Two
// fetches a texel: the luminance and variance rnlm_temporal.glsl left in rnlm_lum, and the
// object id and normal of this frame's sample it left in history_geometry.
// The contact flag (rnlm_guide's depth sign, lib/packed.glsl packed_contact): the pixel is next
// to an occluder, a 3x3 neighbour whose point lies u_contact_plane_min..u_contact_plane_max pixel
// footprints in front of the pixel's tangent plane (an object standing on the surface, a wall
// meeting the floor). Its radiance falls off over about the distance to that occluder (a contact
// shadow), so rnlm_spatial takes its taps 1 pixel apart there, not 2 or 3 (its wide window for
// short histories): taps 2-6 pixels away average the lit surface into the shadow.
// The shadow code (SHADOW_STOP: this pixel's, the path tracer's diffuse.w, lib/shadow.glsl) in the
// guide halves' sign bits (lib/packed.glsl pack_guide_geometry): rnlm_spatial's and rnlm_young's
// taps read it from the texel they fetch for the guide.
#include "lib/screen.glsl"
#include "lib/outputs.glsl"
#include "lib/packed.glsl"

#ifndef BLOCK_RADIUS
#define BLOCK_RADIUS 1
#endif

uniform sampler2D u_rnlm_lum;          // lum(e_d), var_d, lum(e_s), var_s
uniform sampler2D u_history_geometry;  // this frame's samples: octahedral normal, view depth, object id
#ifdef SHADOW_STOP
uniform sampler2D u_diffuse;           // .w: this frame's shadow code (lib/shadow.glsl), packed with the guide
#endif
OUTPUT_UINT(rgba32ui, rnlm_guide)
uniform float u_contact_plane_min;    // a neighbour this many footprints in front of the pixel's plane ...
uniform float u_contact_plane_max;    // ... and fewer than this is an occluder at contact


// Whether the normals n and n0 are within the block's cone, n.n0 >= 0.8 |n| |n0|, squared
// (len2 = 0.64 |n0|^2): no square root and division a tap (8% of this dispatch at 720p).
bool normals_within(vec3 n, vec3 n0, float len2) {
    float c = dot(n, n0);
    return c >= 0.0 && c * c >= len2 * dot(n, n);
}

// The block is the part of the 3x3 on the pixel's own surface (same object, normals within
// ~37 degrees): a block mean across a silhouette would make an edge pixel unlike its own
// surface and leave it unfiltered.
void shade(ivec2 pixel) {
    vec4 g0 = texelFetch(u_history_geometry, pixel, 0);
    vec3 n0 = oct_decode_unnormalized(g0.xy);
    float n0_len2 = 0.64 * dot(n0, n0);
    vec4 sum = vec4(0.0);
    float count = 0.0;
    // The neighbours' plane distances in footprints (lib/screen.glsl tap_plane: one multiply-add
    // a neighbour), the pixel's point rebuilt from its sample's depth along its film point's ray.
    bool surface = g0.w >= 0.0;
    vec3 p0 = u_cam_pos + (max(g0.z, 1e-6) * u_depth_unit) * camera_plane_ray(film_point(pixel));
    TapPlane tp = tap_plane(pixel, p0, normalize(n0), 1, 1.0);
    bool contact = false;
    // Branch-free (selects, fetches clamped to the screen): llvmpipe runs every branch.
    for (int dy = -BLOCK_RADIUS; dy <= BLOCK_RADIUS; ++dy)
        for (int dx = -BLOCK_RADIUS; dx <= BLOCK_RADIUS; ++dx) {
            ivec2 q0 = pixel + ivec2(dx, dy);
            ivec2 q = clamp(q0, ivec2(0), u_size - 1);
            vec4 g = texelFetch(u_history_geometry, q, 0);
            bool in_block = on_screen(q0) && abs(g.w - g0.w) <= 0.5
                            && ((dx == 0 && dy == 0) || normals_within(oct_decode_unnormalized(g.xy), n0, n0_len2));
            float plane = tap_plane_distance(tp, g.z, ivec2(dx, dy));
            contact = contact || (on_screen(q0) && g.w >= 0.0 && plane > u_contact_plane_min && plane < u_contact_plane_max);
            vec4 v = texelFetch(u_rnlm_lum, q, 0);
            sum += in_block ? v : vec4(0.0);
            count += in_block ? 1.0 : 0.0;
        }
    // Block mean, and the variance of that mean (independent pixels); count >= 1 (the centre).
    float inv = 1.0 / count;
    g0.z = surface && contact ? -g0.z : g0.z;      // the flag in the depth's sign (a depth is > 0)
#ifdef SHADOW_STOP
    float code = texelFetch(u_diffuse, pixel, 0).w;
#else
    float code = 0.0;
#endif
    STORE(rnlm_guide, pixel, pack_guide_geometry(g0, half_round(sum * vec4(inv, inv * inv, inv, inv * inv)), code));
}

#include "lib/entry.glsl"

// Stage 3a, the young-history filter (issue 13): a-trous levels (Dammertz et al. 2010; SVGF's
// cascade, Schied et al. 2017) over the temporal RNLM's new history where it is short, for
// rnlm_spatial to read in its place. Oracle: mgl_gi/oracle/rnlm_young.py. The pass runs only on
// the frames whose history is short everywhere (passes/rnlm_young.py `cold`: frame 0, a reset,
// a camera cut); within them, per pixel:
//
// For a pixel whose history holds n < 1 + u_young_frames frames (the diffuse lobe's length), each
// lobe becomes
//   y'_i = (y_i + a sum_j h(j) w(i,j) y_j) / (1 + a sum_j h(j) w(i,j)),
// over 12 taps of the 5 x 5 window u_step pixels apart, the 3x3 ring and the outer ring's
// edge centres (h: the B3 spline's 1/16, 1/4, 3/8 over its centre's 3/8, per axis: 1/6, 2/3, 1;
// the 8 taps between the edge centres and the corners, 1/9 each, left out: the same errors, 2/3
// the taps; the corners, 1/36, too (issue 13's stop 23): 0.79x the pass's time at 1280x720,
// tools/probe_pass_variants.py, and relMSE / FLIP within 0.4% on the sweep's four scenes,
// tools/compare_error.py, 2 seeds), a = 1 - (n - 1) / u_young_frames (1 on the first frame of a
// history, handing over to it), and
//   w = exp(-plane^2) max(n_i.n_j, 0)^16 exp(-|u_i - u_j| / (sigma_l sqrt(v_i + v_j + eps))),
// sigma_l = u_sigma_l for a history of one frame, u_sigma_l_old from two frames on (mixed by
// n - 1 between): v is rnlm_temporal's variance, sigma^2 (n + r) / (n + 1)^2, which takes the
// history as n independent samples, but its first frame was an in-frame sum of variance ratio
// r < 1 (and the reprojection resamples it over 2 x 2 texels), so from the second frame on v
// over-states the noise (the per-pixel variance over 24 seeds, moving_object 160x90: right at
// n = 1, 2.1x at n = 2, 2.3-2.7x at n = 3-5),
// plane the plane distance in u_plane_sigma pixel footprints, u the lobe's 3x3 block mean of
// the history's luminance and v that mean's variance (rnlm_guide). The edge-stopping compares
// block means, not the pixels' own values: at 1 spp a pixel's value is mostly noise, and
// stopping on it kept neighbours whose noise resembled the centre's (blotches, which FLIP sees:
// cornell_sphere_light's FLIP 0.0582 -> 0.0590 with the pixels' luminance and SVGF's sigma, ->
// 0.0582 with the block means; tools/compare_error.py's protocol). Specular: the same object,
// w scaled by roughness / rough_ref (a mirror is not filtered). SHADOW_STOP: a tap on the other
// side of a delta light's shadow edge weighs 0 (lib/shadow.glsl; its code from the guide texel).
// Elsewhere (a longer history, the sky) y' = y. Not fed back: the recursion's state stays
// unfiltered (a still view keeps converging).
#include "lib/screen.glsl"
#include "lib/gbuffer.glsl"
#include "lib/outputs.glsl"
#include "lib/packed.glsl"
#include "lib/shadow.glsl"

const float EPS_V = 1e-8;    // keeps the block means' noise sigma above 0 (black regions)

// history_lobes' layout (lib/packed.glsl): the diffuse lobe's (e, n) in the low half, the
// specular's in the high half, as half floats
uniform usampler2D u_src_lobes;   // history_lobes or the previous level's (a: the history length)
uniform usampler2D u_rnlm_guide;  // this frame's geometry samples (octahedral normal, view depth, object id) and
                                  // the block means of the history's luminance, their variance (d, var, s, var)

OUTPUT_UINT(rgba32ui, dst_lobes)

uniform float u_young_frames;   // histories shorter than 1 + this are filtered, fading with their length
uniform float u_sigma_l;        // edge-stopping on the block means, in their noise sigmas (a 1-frame history)
uniform float u_sigma_l_old;    // ... for a history of 2 frames or more (between: mixed by n - 1)
uniform float u_plane_sigma;    // plane distance scale, pixel footprints
uniform float u_rough_ref;      // roughness at which the specular gets the full filter
uniform int u_step;             // the a-trous step, pixels

// The pixel's state for its taps (what does not depend on the neighbour), and the sums.
vec3 c_n;
float c_shadow;        // the pixel's delta-light visibility code (SHADOW_STOP)
vec4 c_g0, c_gi;
TapPlane c_plane;      // a tap's plane distance (lib/screen.glsl tap_plane)
float c_a, c_spec, c_inv_sl;
vec3 sum_d, sum_s;
float w_d, w_s;

// One tap at offset o (steps) with spline weight h, branch-free (off the screen, the sky or
// facing away: weight 0, the fetches clamped to the screen).
void young_tap(ivec2 pixel, ivec2 o, float h) {
    ivec2 q0 = pixel + u_step * o;
    ivec2 q = clamp(q0, ivec2(0), u_size - 1);
    uvec4 tq = texelFetch(u_rnlm_guide, q, 0);
    vec4 gq = packed_geometry(tq);
    float plane = tap_plane_distance(c_plane, gq.z, o);
    float gn = normal_weight(dot(c_n, oct_decode(gq.xy)), 16.0);
    bool ok = on_screen(q0) && gq.w >= 0.0 && gn > 0.0;
#ifdef SHADOW_STOP
    ok = ok && !across_shadow_edge(c_shadow, packed_shadow_code(tq));   // the other side of a hard shadow's edge
#endif
    float g = ok ? h * gn : 0.0;
    vec4 gj = packed_guide(tq);
    // |u_i - u_j| / (sigma_l sqrt(v_i + v_j + eps)) and the plane's exponent: one exp a lobe
    vec2 e = abs(c_gi.xz - gj.xz) * inversesqrt(c_gi.yw + gj.yw + EPS_V) * c_inv_sl + plane * plane;
    float wd = c_a * g * exp(-e.x);
    float ws = abs(gq.w - c_g0.w) <= 0.5 ? c_spec * g * exp(-e.y) : 0.0;
    uvec4 lq = texelFetch(u_src_lobes, q, 0);
    sum_d += wd * unpack_lo(lq).rgb;
    sum_s += ws * unpack_hi(lq).rgb;
    w_d += wd;
    w_s += ws;
}

void shade(ivec2 pixel) {
    uvec4 l0 = texelFetch(u_src_lobes, pixel, 0), t0 = texelFetch(u_rnlm_guide, pixel, 0);
    vec4 hd = unpack_lo(l0), hs = unpack_hi(l0);
    c_g0 = packed_geometry(t0);
    float n_len = hd.a;
    bool young = c_g0.w >= 0.0 && n_len < 1.0 + u_young_frames;
    sum_d = hd.rgb; sum_s = hs.rgb;
    w_d = 1.0; w_s = 1.0;
    // An if, not a loop of 0 or 1 trips: the pass runs on cold frames only, where nearly every
    // pixel is young, so a loop could not skip work, and its form cost more on llvmpipe (frame 0
    // at 1280x720: the two levels 3.1-4.6x rnlm_spatial's time as a loop, 2.0-2.7x as an if).
    if (young) {
        c_a = clamp(1.0 - (n_len - 1.0) / u_young_frames, 0.0, 1.0);
        c_n = oct_decode(c_g0.xy);
#ifdef SHADOW_STOP
        c_shadow = packed_shadow_code(t0);
#endif
        vec3 p = u_cam_pos + c_g0.z * u_depth_unit * camera_plane_ray(film_point(pixel));
        c_plane = tap_plane(pixel, p, c_n, u_step, u_plane_sigma);   // lib/screen.glsl: a tap's plane distance
        c_gi = packed_guide(t0);
        c_inv_sl = 1.0 / mix(u_sigma_l, u_sigma_l_old, clamp(n_len - 1.0, 0.0, 1.0));
        c_spec = c_a * clamp(gbuffer_material(pixel).x / u_rough_ref, 0.0, 1.0);
        // 12 taps: the 3x3 ring (B3 weights 2/3 x 1, 2/3 x 2/3) and the outer ring's edge
        // centres (1/6)
        const float E = 2.0 / 3.0, D = 4.0 / 9.0, C = 1.0 / 6.0;
        young_tap(pixel, ivec2(-1, -1), D); young_tap(pixel, ivec2(0, -1), E);
        young_tap(pixel, ivec2(1, -1), D);  young_tap(pixel, ivec2(-1, 0), E);
        young_tap(pixel, ivec2(1, 0), E);   young_tap(pixel, ivec2(-1, 1), D);
        young_tap(pixel, ivec2(0, 1), E);   young_tap(pixel, ivec2(1, 1), D);
        young_tap(pixel, ivec2(0, -2), C);  young_tap(pixel, ivec2(-2, 0), C);
        young_tap(pixel, ivec2(2, 0), C);   young_tap(pixel, ivec2(0, 2), C);
    }
    // rounded to half floats first (lib/common.glsl half_round), as rnlm_temporal stores the
    // history: pack_halves takes halves (lib/packed.glsl; the oracle rounds the same way)
    STORE(dst_lobes, pixel, pack_halves(half_round(vec4(sum_d / w_d, hd.a)), half_round(vec4(sum_s / w_s, hs.a))));
}

#include "lib/entry.glsl"

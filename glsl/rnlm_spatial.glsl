// Stage 3, spatial non-local means over the temporal RNLM's output, for display (it is not
// fed back: the recursion's state stays the unfiltered running estimate, so a static view
// keeps converging). Oracle: mgl_gi/oracle/rnlm_spatial.py.
//
// For every pixel i, a (2 RADIUS + 1)^2 search window (SPARSE: 12 of the 5 x 5's taps, the 3 x 3
// ring and the outer ring's edge centres; OUTER_CORNERS adds its corners), its taps 1 pixel
// apart, or 2 and 3 where the history is shorter than u_wide_frames and half of it (the first
// frame, disocclusions: a wider window where the history is short), but 1 at a contact
// (NARROW_AT_CONTACTS: the guide's contact flag, glsl/rnlm_temporal_guide.glsl: an occluder
// next to the pixel, whose shadow falls off within a few pixels); neighbour j gets
//   w(i,j) = G(i,j) exp(-max(0, d2(i,j))),
//   G = exp(-(plane distance / (plane_sigma footprint))^2) max(n_i.n_j, 0)^normal_power,
//   d2 = ((u_i - u_j)^2 - (v_i + min(v_i, v_j))) / (eps + k^2 (v_i + v_j))
// (Rousselle, Knaus & Zwicker 2012's variance-cancelling patch distance), where u is the
// 3x3 block mean of the history's luminance and v its variance (rnlm_guide), times
// fade / (fade + n) for a history of n frames. This is the
// "fast approximated" NLM: the patch distance between two blocks is taken between their
// means (one fetch per neighbour instead of one per block texel). Since v is the variance
// of the *estimate*, the filter is strong where the history is short or was rejected (the
// first frame, disocclusions: low confidence). The explicit fade is needed because this
// distance's bias scales like k^2 times the variance, i.e. like the history's own error:
// on a long static view the filter without it *added* error (tools/eval_paper_claim.py: its
// static-view claim, with the ablation variant no_fade).
// Specular: the footprint follows roughness (a Gaussian of sigma RADIUS * roughness /
// rough_ref pixels of the tap's offset; a mirror is not filtered) and neighbours must be on the
// same object (its material). A neighbour's geometry and guide are one fetch: the temporal
// pass's rnlm_guide of this frame, its guide packed with its geometry sample (lib/packed.glsl:
// octahedral normal, view depth: its point rebuilt along its film point's ray; object id).
// USE_AO / USE_DO: a neighbour's value is rescaled by ao_i / ao_j (diffuse; where both have
// an estimate: ssao.glsl computes it only where the history is short, -1 elsewhere) or
// lum(do_i) / lum(do_j) (glossy specular), clamped to [1/ratio_max, ratio_max] and raised to
// 1 / (1 + n / guide_history) (n: the pixel's history length), so the screen-space estimate
// shapes the result only where the temporal confidence is low: the filter then averages
// radiance relative to the occlusion estimate, so contact shadows and occluded reflections
// are not blurred away (SSAO / SSDO as guides). GUIDE_WEIGHT instead uses them as
// edge-stopping features of the weights.
// Occluder tilt (diffuse): a tap whose point lies 2..8 plane footprints in front of the
// pixel's tangent plane (occluder_plane_min / _max: near, above the surface, as an object standing
// on it) is an occluder; o_c, the sum of the occluders' offsets, points towards them. A
// contact shadow darkens towards its occluder, and the occluder's own taps weigh ~0 (the plane
// term), so the window is cut on the dark side and its surviving taps average brighter than
// the pixel (measured, tools/error_breakdown.py: the floor's contact shadows too bright after
// this pass, not before it). Each diffuse tap's weight is then scaled by 1 + t o.dir(o_c) / (RADIUS
// sqrt 2) (t = occluder_tilt in [0, 1]: within [0, 2]), giving the occluder's side the weight the
// cut took from it; linear in o, it needs only the window's first moments (sum w o, sum w o v),
// applied once at the end. No occluder (or a symmetric ring of them): no tilt.
// SHADOW_STOP: a tap on the other side of a delta light's shadow edge weighs 0 (lib/shadow.glsl:
// the path tracer's shadow codes, the tap's from the guide texel's sign bits, lib/packed.glsl),
// where the pixel's history is shorter than u_shadow_frames (every history with the frame jitter:
// passes/base.py shadow_frames_for). The occluder tilt's occluders are counted before the stop.
// COMPOSE (mgl_gi/pipeline.py select_passes folds compose into this pass where it remodulates
// this pass's output): the pixel's colour is composed here (lib/remodulate.glsl) instead of in
// a pass of its own, which read back the two lobes this one wrote; they are still written
// where something reads them (WRITE_DENOISED_DIFFUSE / _SPECULAR: AOVs).
#include "lib/screen.glsl"
#include "lib/gbuffer.glsl"
#include "lib/outputs.glsl"
#include "lib/packed.glsl"
#include "lib/shadow.glsl"
#ifdef COMPOSE
#include "lib/remodulate.glsl"
#endif

#ifndef NORMAL_POWER
#define NORMAL_POWER 16.0   // exponent of n_i.n_j in the NLM weights (the pass's normal_power)
#endif

#ifndef RADIUS
#define RADIUS 2
#endif

const float EPS_VAR = 1e-6;

// this frame's history (after the swap), both lobes (lib/packed.glsl), a: history length; on a
// cold frame rnlm_young's output in the same layout (passes/rnlm_spatial.py binds it instead)
uniform usampler2D u_history_lobes;
uniform usampler2D u_rnlm_guide;        // this frame's geometry samples and guide (lib/packed.glsl)
#ifdef USE_AO
uniform sampler2D u_ao;
#endif
#ifdef USE_DO
uniform sampler2D u_do;
#endif

#if !defined(COMPOSE) || defined(WRITE_DENOISED_DIFFUSE)
OUTPUT(rgba32f, denoised_diffuse)
#endif
#if !defined(COMPOSE) || defined(WRITE_DENOISED_SPECULAR)
OUTPUT(rgba32f, denoised_specular)
#endif

uniform float u_k;
uniform float u_occluder_plane_min;   // a tap this many plane footprints in front of the pixel's plane ...
uniform float u_occluder_plane_max;   // ... and fewer than this is an occluder
uniform float u_occluder_tilt;        // the diffuse weights' tilt towards the occluders, in [0, 1]
uniform float u_plane_sigma;
uniform float u_rough_ref;
uniform float u_ratio_max;

uniform float u_guide_sigma;     // GUIDE_WEIGHT: AO difference scale; DO relative difference scale
uniform float u_guide_history;   // the guides' strength is 1 / (1 + n / u_guide_history), n the history length
uniform float u_fade_frames;     // neighbour weights x fade / (fade + n): the filter hands over to the history
uniform float u_shadow_frames;   // SHADOW_STOP: histories shorter than this stop at shadow edges (frame jitter: 1e30)
uniform float u_wide_frames;     // histories shorter than this (half of it) take taps 2 (3) pixels apart

// The ratio, raised to the strength: the guides act where the history is short (low confidence).
float guide_ratio(float ai, float aj, float strength) {
    return pow(clamp(ai / max(aj, 1e-4), 1.0 / u_ratio_max, u_ratio_max), strength);
}

// GUIDE_WEIGHT: the guides stop the filter instead of rescaling (an edge-stopping feature).
float guide_weight(float ai, float aj, bool relative) {
    float d = (ai - aj) / (u_guide_sigma * (relative ? max(max(ai, aj), 1e-4) : 1.0));
    return exp(-d * d);
}

// The pixel's state for its taps (per invocation), everything of a tap's arithmetic that does
// not depend on the neighbour taken out of it (measured: 0.9x the pass's time at 1280x720):
// its normal, geometry sample and guide, the lobes' NLM denominators' own parts, guide
// strengths, the specular footprint's 1 / (2 sigma^2) in steps, the step, the sums.
vec3 c_n;
float c_shadow;        // the pixel's delta-light visibility code (SHADOW_STOP)
bool c_stop;           // ... and whether its history is young enough for this frame's code to describe it
float c_ao, c_do;
// The plane distance in pixel footprints of a neighbour at offset o (steps): lib/screen.glsl
// tap_plane. An off-screen tap weighs 0, so its offset need not be the clamped one.
TapPlane c_plane;
vec4 c_gi, c_g0;
vec2 c_den;            // EPS_VAR + k^2 v_i of each lobe: the NLM distance's denominator less k^2 v_j
float c_k2, c_inv2s2;  // k^2; step^2 / (2 sigma_s^2) (a mirror's sigma 0: ~1e30, its weights 0)
vec2 c_strength;
int c_step;
vec3 sum_d, sum_s;
vec2 c_occ;           // the occluder taps' offsets, summed (steps)
vec2 m_d;             // sum of w o (diffuse), and of w o.x v, w o.y v: the window's first moments
vec3 sx_d, sy_d;
float w_d, w_s;        // the sums of the neighbours' weights without the lobes' fades (applied once, at the end)

// The exponent of the NLM weight (exp(-distance) is the weight; the exponents of one
// neighbour are summed and exponentiated once).
float nlm_distance(float ui, float vi, float uj, float vj, float den_i) {
    float du = ui - uj;
    return max((du * du - (vi + min(vi, vj))) / (den_i + c_k2 * vj), 0.0);
}

// One neighbour tap (offset o in steps of c_step pixels), branch-free: on llvmpipe a `continue`
// costs what the whole body does (both sides of a branch run), so a tap off the screen, on the
// sky or facing away weighs 0 instead (its fetches clamped to the screen).
void spatial_tap(ivec2 pixel, ivec2 o) {
    ivec2 q0 = pixel + c_step * o;
    ivec2 q = clamp(q0, ivec2(0), u_size - 1);
    uvec4 tq = texelFetch(u_rnlm_guide, q, 0);          // one fetch: the neighbour's sample and guide
    vec4 hq = packed_geometry(tq);
    float plane = tap_plane_distance(c_plane, hq.z, o);
    float gn = normal_weight(dot(c_n, oct_decode(hq.xy)), NORMAL_POWER);
    bool ok = on_screen(q0) && hq.w >= 0.0 && gn > 0.0;
#ifdef SHADOW_STOP
    ok = ok && !(c_stop && across_shadow_edge(c_shadow, packed_shadow_code(tq)));
#endif
    vec4 gj = packed_guide(tq);
    float plane2 = plane * plane;
    vec2 of = vec2(o);
    c_occ += (on_screen(q0) && hq.w >= 0.0 && plane > u_occluder_plane_min && plane < u_occluder_plane_max) ? of : vec2(0.0);
    float wd = ok ? gn * exp(-plane2 - nlm_distance(c_gi.x, c_gi.y, gj.x, gj.y, c_den.x)) : 0.0;
    uvec4 lq = texelFetch(u_history_lobes, q, 0);      // one fetch: both lobes
    vec3 vd = unpack_lo(lq).rgb;
#ifdef USE_AO
    float ao_q = texelFetch(u_ao, q, 0).r;
    bool ao_ok = c_ao >= 0.0 && ao_q >= 0.0;          // both have an estimate (ssao.glsl: -1 none)
#ifdef GUIDE_WEIGHT
    wd *= ao_ok ? guide_weight(c_ao, ao_q, false) : 1.0;
#else
    vd *= ao_ok ? guide_ratio(c_ao, ao_q, c_strength.x) : 1.0;
#endif
#endif
    sum_d += wd * vd;
    w_d += wd;
    m_d += wd * of;
    sx_d += (wd * of.x) * vd;
    sy_d += (wd * of.y) * vd;
#ifdef HAS_SPECULAR
    bool ok_s = ok && abs(hq.w - c_g0.w) <= 0.5;     // specular: the same object (its material)
    float ws = ok_s ? gn * exp(-plane2 - nlm_distance(c_gi.z, c_gi.w, gj.z, gj.w, c_den.y)
                               - float(o.x * o.x + o.y * o.y) * c_inv2s2)
                    : 0.0;
    vec3 vs = unpack_hi(lq).rgb;
#ifdef USE_DO
    float do_q = luminance(texelFetch(u_do, q, 0).rgb);
    bool do_ok = c_do > 0.0 && do_q > 0.0;
#ifdef GUIDE_WEIGHT
    ws *= do_ok ? guide_weight(c_do, do_q, true) : 1.0;
#else
    vs *= do_ok ? guide_ratio(c_do, do_q, c_strength.y) : 1.0;
#endif
#endif
    sum_s += ws * vs;
    w_s += ws;
#endif
}

// The pass's outputs (once per path through shade()).
void store_lobes(ivec2 pixel, vec3 d, vec3 s) {
#if !defined(COMPOSE) || defined(WRITE_DENOISED_DIFFUSE)
    STORE(denoised_diffuse, pixel, vec4(d, 1.0));
#endif
#if !defined(COMPOSE) || defined(WRITE_DENOISED_SPECULAR)
    STORE(denoised_specular, pixel, vec4(s, 1.0));
#endif
#ifdef COMPOSE
    store_colour(pixel, remodulated(pixel, d, s));
#endif
}

void shade(ivec2 pixel) {
    vec4 geo = gbuffer_position4(pixel);
    uvec4 l0 = texelFetch(u_history_lobes, pixel, 0);
    vec4 hd = unpack_lo(l0), hs = unpack_hi(l0);
    vec3 yd = hd.rgb, ys = hs.rgb;
    vec3 out_d = yd, out_s = ys;         // the sky: unfiltered
    // One exit (no return on the sky): on llvmpipe both sides of a branch run, and the outputs
    // (compose's colour, where folded in) would be computed on both.
    if (geo.w > 0.0) {
        vec3 p = geo.xyz;
        uvec4 t0 = texelFetch(u_rnlm_guide, pixel, 0);
        c_g0 = packed_geometry(t0);
        c_n = oct_decode(c_g0.xy);
#ifdef SHADOW_STOP
        c_shadow = packed_shadow_code(t0);
        c_stop = hd.a < u_shadow_frames;
#endif
        float rough = gbuffer_material(pixel).x;
        c_step = 1 + (hd.a < u_wide_frames ? 1 : 0) + (hd.a < 0.5 * u_wide_frames ? 1 : 0);
#ifdef NARROW_AT_CONTACTS
        c_step = packed_contact(t0) ? 1 : c_step;       // next to an occluder: taps 1 pixel apart
#endif
        c_plane = tap_plane(pixel, p, c_n, c_step, u_plane_sigma);
        c_gi = packed_guide(t0);
        c_k2 = u_k * u_k;
        c_den = EPS_VAR + c_k2 * c_gi.yw;
#ifdef USE_AO
        c_ao = texelFetch(u_ao, pixel, 0).r;
#endif
#ifdef USE_DO
        c_do = luminance(texelFetch(u_do, pixel, 0).rgb);
#endif
        float sig_s = float(RADIUS) * clamp(rough / u_rough_ref, 0.0, 1.0);
        c_inv2s2 = float(c_step * c_step) / (2.0 * max(sig_s * sig_s, 1e-30));
        vec2 len = vec2(hd.a, hs.a);
        c_strength = 1.0 / (1.0 + len / u_guide_history);
        vec2 fade = u_fade_frames / (u_fade_frames + len);
        sum_d = vec3(0.0); sum_s = vec3(0.0);
        w_d = 0.0; w_s = 0.0;
        c_occ = vec2(0.0); m_d = vec2(0.0); sx_d = vec3(0.0); sy_d = vec3(0.0);
#ifdef SPARSE
        // The sparse window: the 3 x 3 ring and the 5 x 5's edge centres (12 taps), and with
        // OUTER_CORNERS its corners (16; passes/rnlm_spatial.py outer_corners: what they cost
        // and change).
        spatial_tap(pixel, ivec2(-1, -1)); spatial_tap(pixel, ivec2(0, -1));
        spatial_tap(pixel, ivec2(1, -1));  spatial_tap(pixel, ivec2(-1, 0));
        spatial_tap(pixel, ivec2(1, 0));   spatial_tap(pixel, ivec2(-1, 1));
        spatial_tap(pixel, ivec2(0, 1));   spatial_tap(pixel, ivec2(1, 1));
        spatial_tap(pixel, ivec2(0, -2));  spatial_tap(pixel, ivec2(-2, 0));
        spatial_tap(pixel, ivec2(2, 0));   spatial_tap(pixel, ivec2(0, 2));
#ifdef OUTER_CORNERS
        spatial_tap(pixel, ivec2(-2, -2)); spatial_tap(pixel, ivec2(2, -2));
        spatial_tap(pixel, ivec2(-2, 2));  spatial_tap(pixel, ivec2(2, 2));
#endif
#else
        for (int dy = -RADIUS; dy <= RADIUS; ++dy)
            for (int dx = -RADIUS; dx <= RADIUS; ++dx)
                if (dx != 0 || dy != 0) spatial_tap(pixel, ivec2(dx, dy));
#endif
        // The centre weighs 1, each neighbour its weight times the lobe's fade.
        // The diffuse taps' weights times 1 + lam.o (the occluder tilt; lam 0 without occluders).
        float occ_len = length(c_occ);
        vec2 lam = occ_len > 0.0 ? c_occ * (u_occluder_tilt / (float(RADIUS) * 1.41421356 * occ_len)) : vec2(0.0);
        out_d = (yd + fade.x * (sum_d + lam.x * sx_d + lam.y * sy_d)) / (1.0 + fade.x * (w_d + dot(lam, m_d)));
        out_s = (ys + fade.y * sum_s) / (1.0 + fade.y * w_s);
        if (!all_finite(out_d)) out_d = yd;      // cannot happen with finite inputs; never propagate
        if (!all_finite(out_s)) out_s = ys;
    }
    store_lobes(pixel, out_d, out_s);
}

#include "lib/entry.glsl"

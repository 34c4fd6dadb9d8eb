// Stage 4, temporal recursive non-local means (eq. 2; Ali & Hardie 2017), for the demodulated
// diffuse and specular radiance separately. Oracle: mgl_gi/oracle/rnlm_temporal.py (fuse).
//
//   e_k(i) = ( w_e e_{k-1}(p_k(i)) + sum_{j in eps(i)} w_y(i,j) y_k(j) ) / W
//
// y_k is this frame's raw 1 spp input (taken through the frame's jittered film point when the
// frame jitter is on), e_{k-1} the previous *output* (the history), kept per pixel centre: over
// frames a pixel averages the samples its area received, a box filter (mgl_gi/jitter.py).
//
// p_k(i), the reprojection: the history is resampled at the pixel centre minus the motion
// (reverse reprojection: A-SVGF, NRD's ReLAX), over the 2 x 2 texels around that point, each
// weighted by its bilinear weight times its geometric confidence (ReLAX's "custom weights"):
// a texel counts when it shows the same object (its id), a normal within the cone
// (u_normal_tol) and, rebuilt from its stored depth and last frame's camera and jitter, a
// point on this pixel's plane (within 3 u_plane_tol footprints, full confidence inside one).
// Texels of another surface drop out and the others are renormalised, so a silhouette keeps
// the history of its own side; the summed weight is the footprint's confidence (1: all four
// texels on this surface), times footprint_quality (last frame's pixel on the surface no more
// than MAX_MAGNIFICATION times this one's area) and seen last frame from within a cone
// (u_view_tol) of this frame's view of it (a history from another side holds other footprints
// and another view of the lobes). Reflections (the specular lobe of glossy surfaces) also try a
// virtual motion (NRD's ReBLUR/ReLAX): the reflected point, at the reflection distance that
// the path tracer leaves in specular.w, seen behind the surface, reprojected with last frame's
// camera; the one texel it lands in (nearest, not a 2 x 2 footprint: that one cost 7% of this
// pass at 720p for sweep errors within 0.2%, tools/compare_error.py) is tested for object and
// normal only (a curved mirror shows a reflection's history elsewhere on itself), and it
// replaces the surface motion's where it is the more confident; the surface motion's specular
// then fades as the view turns by about its lobe (specular_view_confidence).
// Confidence (per lobe) is then the footprint's, times a radiance test: the block mean of the
// history's luminance there (rnlm_guide, written by rnlm_temporal_guide.glsl last frame,
// resampled over the footprint like the history) against this frame's block mean of y_k, a
// squared z-score in units of their noise, fading above u_reject_z2 (moving shadows and
// highlights, changed lighting; for the specular lobe of glossy surfaces u_reject_z2_spec,
// growing to u_reject_z2 at u_rough_ref: highlights move over them). The noise of this frame's
// block mean is, for the diffuse lobe, the history's (the per-sample variance its block has
// measured over time, once it holds 3 frames) instead of the 3x3's sample variance, which at a
// shadow's edge measures the edge (a moving shadow kept its lit history along its front).
// Without a history (disocclusion, off
// screen, u_reset) the pixel restarts from the in-frame estimate. The radiance test was the
// block matching's cost term before (its search over candidates is replaced by the resampling).
//
// The in-frame sum eps(i): the centre's four edge neighbours (the 3 x 3's cross), NLM weights of
// each neighbour's sample against the centre's 3 x 3 block mean with Rousselle et al.'s
// variance-cancelling distance (a patch of one pixel against a block), times G-buffer weights
// (plane distance, normals). The cross, not all eight: 7% of this pass at 720p cheaper, and the
// sweep's error lower on all four scenes (tools/compare_error.py, 160x90, 16 frames: relMSE
// paper_room -3%, moving_object -1.5%, cornell_sphere_light -4%, corridor_lamps -10%; about what
// halving lambda with all eight gives, so the diagonals' weight was too much in-frame smoothing).
//
// SHADOW_STOP: a neighbour on the other side of a delta light's shadow edge (lib/shadow.glsl: the
// path tracer's shadow codes in diffuse.w) weighs 0 while the history is shorter than
// u_shadow_frames (every history with the frame jitter); the guide dispatch packs the pixel's
// code into rnlm_guide's sign bits for the spatial filters.
//
// Weights: the recursive weight is w_e = n W_y, n = the history length at p_k(i) times the
// confidence, so e_k = (n e_{k-1} + S_k) / (n + 1) with S_k the normalised in-frame
// estimate, whose neighbour weights shrink as lambda / (1 + n). The first frame (n = 0) is
// single-frame NLM, as in Ali & Hardie; a long history is a running mean of the input, and
// the display filter (rnlm_spatial) runs after this pass and is not fed back, so a static
// view keeps converging. Under motion n is capped (u_n_max; u_n_max_spec for the specular
// of a mirror, growing to u_n_max at u_rough_ref). STATIC (no motion in the scene): the
// history is the pixel's own texel (no resampling), tested for the surface all the same
// (with the frame jitter a silhouette pixel sees either side), no cap: progressive
// accumulation (and no radiance test: static lighting).
//
// Robustness: NaN/Inf samples are dropped, negative channels clamped to 0, luminance clamped
// to a cap (fireflies): without history, k_ring times a robust mean of the 3x3 block (its
// ring_drop largest values left out); with one, at least mean + k_hist sigma sqrt(n + 1), which
// grows with n so that a long accumulation is (nearly) unclamped. The luminance mean and
// standard deviation of the clamped input are carried in history_moments; the variance of
// the estimate itself is sigma^2 (n + r) / (n + 1)^2 (the history taken as the mean of n
// independent samples, r the in-frame sum's variance ratio). All-zero weights keep the history.
//
// Storage (every history buffer half floats, rounded to nearest: lib/common.glsl half_round):
// history_lobes = (e, n) of the diffuse and the specular lobe (lib/packed.glsl: two halves a
// channel, one fetch for both; read as history_diffuse / history_specular), history_moments =
// (mean, sigma) of both lobes' input luminance, history_geometry = (octahedral normal, view
// depth, object id) of this frame's sample (half floats: the depth in u_depth_unit
// (lib/camera.glsl) to 2^-11 relative, 0.17 pixel footprints at 720 rows, at any scene scale;
// ids exact to 2048), a frame buffer: the guide dispatch packs it into rnlm_guide, where the
// next frame's tests read it (u_rnlm_guide_prev's geometry halves).
// rnlm_lum (lum(e), its variance, for both lobes) feeds the guide. The second dispatch,
// glsl/rnlm_temporal_guide.glsl, writes the block means of the new history with the geometry
// (rnlm_guide), read by rnlm_spatial this frame and by the radiance test next frame. WRITE_<AOV>: the optional
// outputs confidence, history_length and variance (kept as AOVs).
//
// Layout: shade() runs the steps in order; what differs between the diffuse and the
// specular lobe lives in a Lobe each, and every per-lobe step is one function called for
// both, as in the oracle.
#include "lib/screen.glsl"
#include "lib/scene.glsl"
#include "lib/gbuffer.glsl"
#include "lib/outputs.glsl"
#include "lib/packed.glsl"
#include "lib/shadow.glsl"

#ifndef NORMAL_POWER
#define NORMAL_POWER 16.0   // exponent of n_i.n_j in the NLM weights (the pass's normal_power)
#endif

const float EPS_VAR = 1e-6;    // keeps the noise-normalised distances finite on black regions
const float CAP_FLOOR = 1e-3;  // the smallest firefly cap (luminance)
const float MIN_FOOTPRINT = 0.01;   // the least summed texel weight that counts as a history (SVGF's)
const float MAX_MAGNIFICATION = 2.0;   // history texel area over this pixel's, on the surface, at full confidence

uniform sampler2D u_diffuse;
uniform sampler2D u_specular;
uniform usampler2D u_history_lobes_prev;    // last frame's (e, n) of both lobes (lib/packed.glsl)
uniform sampler2D u_history_moments_prev;
uniform usampler2D u_rnlm_guide_prev;       // last frame's geometry sample and guide (lib/packed.glsl)

OUTPUT_UINT(rgba32ui, history_lobes)
OUTPUT(rgba16f, history_moments)
OUTPUT(rgba16f, history_geometry)
OUTPUT(rgba32f, rnlm_lum)
#ifdef WRITE_CONFIDENCE
OUTPUT(rg32f, confidence)
#endif
#ifdef WRITE_HISTORY_LENGTH
OUTPUT(rg32f, history_length)
#endif
#ifdef WRITE_VARIANCE
OUTPUT(rg32f, variance)
#endif

uniform int u_reset;             // 1: the history is not this camera's previous frame
uniform float u_n_max;           // longest history under motion, frames
uniform float u_n_max_spec;      // ... for the specular of a surface with roughness 0
uniform float u_rough_ref;       // roughness at and above which specular gets the full cap / footprint
uniform float u_lambda;          // in-frame neighbour strength at history length 0
uniform float u_k_inframe;       // NLM bandwidth k of the in-frame weights
uniform float u_plane_sigma;     // plane distance scale of the in-frame weights, pixel footprints
uniform float u_plane_tol;       // reprojection: plane distance tolerance, pixel footprints
uniform float u_normal_tol;      // reprojection: smallest cosine between normals
uniform float u_virtual_normal_tol;   // ... for the virtual motion of reflections
uniform float u_view_tol;        // reprojection: smallest cosine between last frame's and this frame's view of the point
uniform float u_spec_view_lobes; // specular history fades as the view turns by this many GGX alphas (the pass's spec_view_lobes)
uniform float u_spec_view_min_alpha;  // ... alphas of at least this (the pass's spec_view_min_alpha)
uniform float u_reject_z2;       // squared z-score of the block distance above which history fades
uniform float u_reject_z2_spec;  // ... for the specular of a surface with roughness 0 (grows to u_reject_z2 at u_rough_ref)
uniform float u_k_ring;          // firefly cap without history: k_n x robust 3x3 mean
uniform int u_ring_drop;         // ... the mean without this many of the largest values (1..3)
uniform float u_shadow_frames;   // SHADOW_STOP: histories shorter than this stop at shadow edges (frame jitter: 1e30)
uniform float u_k_hist;          // firefly cap with history: mean + k_h sigma sqrt(n + 1)

// The 3 x 3 raw tile around the pixel: values, their luminance (computed once), validity (0/1).
vec3 tile_d[9];
vec3 tile_s[9];
float lum_d[9];
float lum_s[9];
float tile_w[9];
float tile_v[9];     // the first vertex's delta-light visibility codes (diffuse.w, lib/shadow.glsl)

int tidx(int dx, int dy) { return (dy + 1) * 3 + (dx + 1); }

// clamp_luminance with the luminance already known.
vec3 clamp_luminance_known(vec3 v, float l, float cap) { return l > cap ? v * (cap / l) : v; }

void write_empty(ivec2 pixel) {
    STORE(history_lobes, pixel, uvec4(0u));
    STORE(history_moments, pixel, vec4(0.0));
    STORE(history_geometry, pixel, vec4(0.0, 0.0, 0.0, -1.0));
    STORE(rnlm_lum, pixel, vec4(0.0));
#ifdef WRITE_CONFIDENCE
    STORE(confidence, pixel, vec4(0.0));
#endif
#ifdef WRITE_HISTORY_LENGTH
    STORE(history_length, pixel, vec4(0.0));
#endif
#ifdef WRITE_VARIANCE
    STORE(variance, pixel, vec4(0.0));
#endif
}

// One lobe (the demodulated diffuse or specular radiance) through shade(): what the two
// lobes do not share. Made by new_lobe, filled step by step.
struct Lobe {
    float cap;       // firefly cap of this frame's luminance (step 1, raised in step 3)
    float yb;        // 3x3 block mean of this frame's luminance under the ring cap (the radiance test's)
    float var_yb;    // its noise: the uncapped 3x3 sample variance over the block's size (diffuse: mixed with the history's, shade())
    float conf;      // reprojection confidence, 0..1 (step 2)
    vec3 h;          // the previous output at p_k(i)
    vec2 mom;        // its input luminance moments E[l], E[l^2]
    float n;         // its history length, after confidence and the motion cap
    float yc;        // mean of the 3x3 under the final cap (step 3)
    float sv;        // sample variance of the capped 3x3 (step 3)
    vec3 sum;        // the in-frame sum of eq. 2 (step 4): sum w y, sum w, sum w^2
    float w;
    float w2;
};

Lobe new_lobe(float cap) {
    return Lobe(cap, 0.0, 0.0, 0.0, vec3(0.0), vec2(0.0), 0.0, 0.0, 0.0, vec3(0.0), 0.0, 0.0);
}

// The lobe's values after the recursion (step 5).
struct LobeOut {
    vec3 e;          // e_k, the new history
    vec2 mom;        // E[l], E[l^2]
    float var;       // the variance of e_k's luminance
    float len;
};

// 1. This frame's raw input around the pixel, sanitised, and its luminance; returns the
// reflection distance of the tile (the harmonic mean of the specular.w the path tracer left
// where its first bounce was glossy; 0: none).
float load_tile(ivec2 pixel) {
    float inv_t = 0.0, count_t = 0.0;
    for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
            int k = tidx(dx, dy);
            ivec2 q0 = pixel + ivec2(dx, dy);
            ivec2 q = clamp(q0, ivec2(0), u_size - 1);      // branch-free: off the screen weighs 0
            bool on = on_screen(q0), okd = false, oks = true;
            vec4 dq = texelFetch(u_diffuse, q, 0);
            tile_v[k] = dq.w;
            tile_d[k] = sanitize(dq.rgb, okd);
#ifdef HAS_SPECULAR
            vec4 sp = texelFetch(u_specular, q, 0);
            tile_s[k] = sanitize(sp.rgb, oks);
            bool has_t = on && sp.w > 0.0 && sp.w < INF;
            inv_t += has_t ? 1.0 / sp.w : 0.0;
            count_t += has_t ? 1.0 : 0.0;
#else
            tile_s[k] = vec3(0.0);
#endif
            tile_w[k] = (on && okd && oks) ? 1.0 : 0.0;
            tile_d[k] = on ? tile_d[k] : vec3(0.0);
            tile_s[k] = on ? tile_s[k] : vec3(0.0);
            lum_d[k] = luminance(tile_d[k]);
            lum_s[k] = luminance(tile_s[k]);
        }
    return inv_t > 0.0 ? count_t / inv_t : 0.0;
}

// Robust firefly cap from the 3x3 block: k times its mean without its u_ring_drop largest
// values (so up to that many fireflies around a pixel, itself included, do not raise the cap;
// fewer than 2 u_ring_drop valid values: without the largest).
float ring_cap(bool spec) {
    // The three largest are kept apart and everything else summed in `rest`, so that no
    // large value is ever subtracted (float32 cancellation next to a 1e6 firefly).
    // Branch-free: each value enters the top three through min/max, what falls out joins
    // `rest`; an invalid one counts as 0 (luminances are >= 0, so a 0 changes no sum).
    float rest = 0.0, m1 = 0.0, m2 = 0.0, m3 = 0.0, c = 0.0;
    for (int k = 0; k < 9; ++k) {
        float l = tile_w[k] > 0.0 ? (spec ? lum_s[k] : lum_d[k]) : 0.0;
        c += tile_w[k];
        float l1 = min(m1, l); m1 = max(m1, l);
        float l2 = min(m2, l1); m2 = max(m2, l1);
        rest += min(m3, l2); m3 = max(m3, l2);
    }
    float drop = float(u_ring_drop);
    float kept = rest + (u_ring_drop < 3 ? m3 : 0.0) + (u_ring_drop < 2 ? m2 : 0.0);   // the top `drop` left out
    float robust = c >= 2.0 * drop ? kept / (c - drop) : (c > 1.0 ? (rest + m2 + m3) / (c - 1.0) : m1);
    return u_k_ring * robust + CAP_FLOOR;
}

// The valid count c of the 3x3 and the reciprocals of its statistics, 1 / c and 1 / (c - 1)
// (0 where there is no mean / variance), once a pixel (tile_stats runs six times).
float tile_count;
vec2 tile_inv_count;

void count_tile() {
    float c = 0.0;
    for (int k = 0; k < 9; ++k) c += tile_w[k];
    tile_count = c;
    tile_inv_count = vec2(c > 0.0 ? 1.0 / c : 0.0, c > 1.0 ? 1.0 / (c - 1.0) : 0.0);
}

// Mean and sample variance of min(lum, cap) over the valid 3x3 (the spatial estimate).
vec2 tile_stats(bool spec, float cap) {
    float s = 0.0, s2 = 0.0;
    for (int k = 0; k < 9; ++k) {
        float l = min(spec ? lum_s[k] : lum_d[k], cap);
        s += tile_w[k] * l;
        s2 += tile_w[k] * l * l;
    }
    return vec2(s * tile_inv_count.x, max(s2 - s * s * tile_inv_count.x, 0.0) * tile_inv_count.y);
}

float valid_count() { return max(tile_count, 1.0); }

// The block distance of one lobe as a squared z-score: the history's block mean and its
// variance (rnlm_guide) against this frame's block mean and its noise.
float block_z2(float guide_mean, float guide_var, Lobe l) {
    return (guide_mean - l.yb) * (guide_mean - l.yb) / (guide_var + l.var_yb + EPS_VAR);
}

// The radiance test's factor: 1 up to `reject`, fading beyond (a confidence c < 1 every
// frame would cap the history at c / (1 - c) frames).
float radiance_confidence(float z2, float reject) {
    return exp(-max(z2 - reject, 0.0) / reject);
}

// The plane test of a footprint's texels as one multiply-add each. Last frame's sample of
// history texel q was at its stored view depth z_q along the ray through its film point (last
// frame's camera and jitter) scaled to unit view depth (lib/camera.glsl
// previous_camera_plane_ray), which is linear in q: with q = base + o,
//   n.(p_q - p_before) = n.(prev_cam - p_before) + z_q (ray_n + o.x step_n.x + o.y step_n.y),
// in units of the tolerance u_plane_tol fp. (A ray normalised and a position rebuilt per
// texel cost two divisions and a square root each.)
struct PlaneFit {
    float offset_n;  // n.(prev_cam - p_before), over the tolerance
    float ray_n;     // n . the ray through texel `base`, over the tolerance (z_q in u_depth_unit)
    vec2 step_n;     // its change per texel in x and y
};

PlaneFit plane_fit(ivec2 base, vec3 p_before, vec3 n, float fp) {
    float inv_tol = 1.0 / (u_plane_tol * fp);
    float aspect = float(u_size.x) / float(u_size.y);
    float unit = u_depth_unit * inv_tol;
    PlaneFit f;
    f.offset_n = dot(n, u_prev_cam_pos - p_before) * inv_tol;
    f.ray_n = dot(n, previous_camera_plane_ray(vec2(base) + 0.5 + u_prev_jitter)) * unit;
    f.step_n = vec2(dot(n, u_prev_cam_right) * 2.0 * u_prev_tan_half_fov * aspect / float(u_size.x),
                    -dot(n, u_prev_cam_up) * 2.0 * u_prev_tan_half_fov / float(u_size.y)) * unit;
    return f;
}

// A cosine's confidence against a cone of tolerance tol: smoothstep(tol, (1 + tol) / 2, cosine),
// its division a multiplication (0 outside the cone, 1 within half of it).
float cone_confidence(float cosine, float tol) {
    float t = clamp((cosine - tol) * (2.0 / (1.0 - tol)), 0.0, 1.0);
    return t * t * (3.0 - 2.0 * t);
}

// The geometric confidence of history texel base + o for this pixel's surface (its normal,
// object id; `plane_test`: its plane where it was last frame, `pf`): 0 for another object, a
// normal beyond the cone `normal_tol` or a point beyond 3 tolerances of the plane; 1 inside
// the tolerances (plane within one, normals within half the cone).
float texel_confidence(ivec2 base, ivec2 o, uvec4 texel, vec3 n, float id, PlaneFit pf, float normal_tol, bool plane_test) {
    // Branch-free (selects, the fetch clamped to the screen): llvmpipe runs every branch.
    ivec2 q = base + o;
    vec4 g = packed_geometry(texel);
    vec3 nq = oct_decode_unnormalized(g.xy);
    float nd = dot(n, nq) * inversesqrt(dot(nq, nq));      // the cosine: one reciprocal square root
    float c = cone_confidence(nd, normal_tol);
    bool ok = on_screen(q) && abs(g.w - id) <= 0.5 && nd >= normal_tol;
    if (plane_test) {      // a constant at each call: no branch is left
        float plane = abs(pf.offset_n + g.z * (pf.ray_n + float(o.x) * pf.step_n.x + float(o.y) * pf.step_n.y));
        ok = ok && plane <= 3.0;
        c *= clamp(1.5 - 0.5 * plane, 0.0, 1.0);
    }
    return ok ? c : 0.0;
}

// How well last frame's sampling resolves this pixel: its pixel's area on the surface (view
// depth squared over the cosine to the view) over this frame's, at full confidence up to
// MAX_MAGNIFICATION, falling as MAX_MAGNIFICATION / ratio beyond. Under a camera cut a surface seen far or grazing last
// frame left a history that is a blur at this pixel's scale (moving_object's floor after its
// cut at frame 8, issue 13); along a smooth path the ratio stays near 1. Times the view test:
// the point seen last frame from a direction within the cone u_view_tol of this frame's
// (cone_confidence, as the normal test), else the history
// holds other footprints and another view of the lobes (the pass's view_tol).
float footprint_quality(vec3 p, vec3 p_before, vec3 n, float view_cos) {
    vec3 to_prev = u_prev_cam_pos - p_before, to_now = u_cam_pos - p;
    float z_prev = max(-dot(to_prev, u_prev_cam_forward), 1e-6), z_now = max(view_depth(p), 1e-6);
    float cos_prev = max(abs(dot(n, normalize(to_prev))), 1e-3), cos_now = max(abs(dot(n, normalize(to_now))), 1e-3);
    return min(1.0, MAX_MAGNIFICATION * (z_now * z_now * cos_prev) / (z_prev * z_prev * cos_now))
           * cone_confidence(view_cos, u_view_tol);
}

// The cosine between the directions from which the point is seen this frame and was seen last
// frame (p_before: where it was).
float view_cosine(vec3 p, vec3 p_before) {
    return dot(normalize(u_prev_cam_pos - p_before), normalize(u_cam_pos - p));
}

// The specular history's view test: a reflection moves with the view, its direction turning
// by the angle theta between the views (the point and its normal fixed), and a GGX lobe of
// alpha = roughness^2 spans about 2 alpha of reflected directions (alpha in half-vector angle),
// so the history of the surface motion fades as exp(-theta^2 / (u_spec_view_lobes alpha)^2),
// theta^2 ~ 2 (1 - cos). 1 for a still view. Alpha is taken as at least u_spec_view_min_alpha:
// a lobe narrower than that blurs less than the reflected scene's own detail, which then sets
// how fast the reflection changes, and such a surface keeps its short cap (u_n_max_spec) and
// its virtual motion (with alpha itself, glossy.toml's mirror lost its history: relMSE +35%).
float specular_view_confidence(float view_cos, float rough) {
    float lobe = u_spec_view_lobes * max(rough * rough, u_spec_view_min_alpha);
    return exp(-2.0 * max(1.0 - view_cos, 0.0) / max(lobe * lobe, 1e-12));
}

// The 2 x 2 texels around a point of the previous frame's image (pixels), with their
// bilinear weights times their confidence.
struct Footprint {
    ivec2 texel[4];
    uvec4 guide[4];  // the texels of u_rnlm_guide_prev (geometry for the test, guide for resample_guide)
    float w[4];
    float total;     // summed weight: the footprint's confidence
};

Footprint footprint(vec2 P, vec3 p_before, vec3 n, float id, float fp, float normal_tol, bool plane_test) {
    Footprint f;
    vec2 c = P - 0.5;
    ivec2 base = ivec2(floor(c));
    vec2 t = c - vec2(base);
    f.total = 0.0;
    PlaneFit pf = PlaneFit(0.0, 0.0, vec2(0.0));
    if (plane_test) pf = plane_fit(base, p_before, n, fp);     // a constant at each call
    for (int k = 0; k < 4; ++k) {
        ivec2 o = ivec2(k & 1, k >> 1);
        f.texel[k] = base + o;
        f.guide[k] = texelFetch(u_rnlm_guide_prev, clamp(f.texel[k], ivec2(0), u_size - 1), 0);
        float b = (o.x == 1 ? t.x : 1.0 - t.x) * (o.y == 1 ? t.y : 1.0 - t.y);
        f.w[k] = b * texel_confidence(base, o, f.guide[k], n, id, pf, normal_tol, plane_test);
        f.total += f.w[k];
    }
    return f;
}

// A history buffer resampled over a footprint (its weights renormalised).
vec4 resample(sampler2D history, Footprint f) {
    vec4 v = vec4(0.0);
    for (int k = 0; k < 4; ++k) v += f.w[k] * texelFetch(history, clamp(f.texel[k], ivec2(0), u_size - 1), 0);
    return v / max(f.total, 1e-20);
}

// Last frame's state of both lobes resampled over `f` (resample's sums, one fetch a texel).
void resample_lobes(Footprint f, out vec4 d, out vec4 s) {
    d = vec4(0.0);
    s = vec4(0.0);
    for (int k = 0; k < 4; ++k) {
        uvec4 t = texelFetch(u_history_lobes_prev, clamp(f.texel[k], ivec2(0), u_size - 1), 0);
        d += f.w[k] * unpack_lo(t);
        s += f.w[k] * unpack_hi(t);
    }
    d /= max(f.total, 1e-20);
    s /= max(f.total, 1e-20);
}

// Last frame's guide resampled over `f` (resample's sum, of rnlm_guide's guide halves): the
// texels the geometric test fetched (not left to the compiler to merge the same fetches).
vec4 resample_guide(Footprint f) {
    vec4 v = vec4(0.0);
    for (int k = 0; k < 4; ++k)
        v += f.w[k] * packed_guide(f.guide[k]);
    return v / max(f.total, 1e-20);
}

// The previous output of one lobe resampled over `f`: value, moments (from mean and sigma),
// and the history length; a poisoned history (it should never be) is dropped.
void take_history(inout Lobe l, vec4 value, vec2 mean_sigma) {
    l.h = value.rgb;
    l.n = value.a;
    l.mom = vec2(mean_sigma.x, mean_sigma.y * mean_sigma.y + mean_sigma.x * mean_sigma.x);
    bool ok = all_finite(vec3(l.h)) && all_finite(vec3(l.n, l.mom));
    l.n = ok ? l.n : 0.0;
    l.h = ok ? l.h : vec3(0.0);
    l.mom = ok ? l.mom : vec2(0.0);
    l.conf = ok ? l.conf : 0.0;
}

// The history length after confidence, capped at n_cap under motion.
void confident_length(inout Lobe l, float n_cap) {
    l.n *= l.conf;
#ifndef STATIC
    l.n = min(l.n, n_cap);
#endif
}

// 3. The ring's firefly cap, raised by what the history has seen.
void raise_cap(inout Lobe l) {
    if (l.n > 0.0) l.cap = max(l.cap, l.mom.x + u_k_hist * sqrt(max(l.mom.y - l.mom.x * l.mom.x, 0.0)) * sqrt(l.n + 1.0));
}

// 4. One neighbour's NLM weight: the variance-cancelling distance of its sample from the
// centre's block mean (block_diff) over their noise v (one sample's plus the block mean's;
// inv_den = 1 / (eps + k^2 v)), times the G-buffer weight (its normal weight gn, exp(-plane2))
// and the lobe's strength lam: one exponential for both exponents.
float inframe_weight(float lam, float gn, float plane2, float block_diff, float v, float inv_den) {
    float dist = (block_diff * block_diff - v) * inv_den;
    return lam * gn * exp(-plane2 - max(dist, 0.0));
}

// What the in-frame sum's neighbours share (per pixel): the lobes' strengths, noise and
// reciprocal denominators, and the plane distance as one multiply-add per neighbour
// (lib/screen.glsl tap_plane, as the spatial filters' taps; a position rebuilt per neighbour
// cost two divisions and a ray each).
struct Inframe {
    vec4 lam_v;      // lambda_d, lambda_s, v_d, v_s
    vec2 inv_den;    // 1 / (eps + k^2 v) of each lobe
    TapPlane plane;  // a neighbour's plane distance in u_plane_sigma footprints (lib/screen.glsl)
};

void accumulate(inout Lobe l, float w, vec3 v) {
    l.sum += w * v;
    l.w += w;
    l.w2 += w * w;
}

// 4. One neighbour's term of the in-frame sum (o its offset, k its tile index), branch-free: on
// llvmpipe the loop with `continue`s cost 21% of this pass at 720p (both sides of a branch run);
// a neighbour off the screen or on the sky weighs 0 (its fetch clamped to the screen).
void inframe_neighbour(ivec2 pixel, ivec2 o, int k, vec3 n, Inframe c, inout Lobe d, inout Lobe s) {
    vec3 vd = clamp_luminance_known(tile_d[k], lum_d[k], d.cap);
    vec3 vs = clamp_luminance_known(tile_s[k], lum_s[k], s.cap);
    ivec2 q = clamp(pixel + o, ivec2(0), u_size - 1);
    float zq = gbuffer_depth(q);          // one fetch with the normal (the G-buffer's normal.w)
    bool ok = tile_w[k] > 0.0 && zq > 0.0;
#ifdef SHADOW_STOP
    // the other side of a hard shadow's edge, while the history is young (lib/shadow.glsl)
    ok = ok && !(d.n < u_shadow_frames && across_shadow_edge(tile_v[tidx(0, 0)], tile_v[k]));
#endif
    // the clamped offset: the neighbour's own film point; its depth in u_depth_unit, as stored
    float plane = tap_plane_distance(c.plane, zq / u_depth_unit, q - pixel);
    float gn = normal_weight(dot(n, gbuffer_normal4(q).xyz), NORMAL_POWER);
    // the luminance of a sample clamped to the cap is min(lum, cap)
    float wd = inframe_weight(c.lam_v.x, gn, plane * plane, min(lum_d[k], d.cap) - d.yc, c.lam_v.z, c.inv_den.x);
    float ws = inframe_weight(c.lam_v.y, gn, plane * plane, min(lum_s[k], s.cap) - s.yc, c.lam_v.w, c.inv_den.y);
    accumulate(d, ok ? wd : 0.0, vd);
    accumulate(s, ok ? ws : 0.0, vs);
}

// 4. The in-frame sum of eq. 2 for both lobes: NLM weights on the neighbours' samples against
// the centre's block mean, guided by the G-buffer (shared by the lobes); the centre has weight 1
// (0 if its sample was not finite). Without INFRAME_NEIGHBOURS (lambda 0) the centre alone.
void inframe_sum(ivec2 pixel, vec3 p, vec3 n, float nb, float rough_t, inout Lobe d, inout Lobe s) {
    int kc = tidx(0, 0);
    accumulate(d, tile_w[kc], clamp_luminance_known(tile_d[kc], lum_d[kc], d.cap));
    accumulate(s, tile_w[kc], clamp_luminance_known(tile_s[kc], lum_s[kc], s.cap));
#ifdef INFRAME_NEIGHBOURS
    Inframe c;
    c.lam_v = vec4(u_lambda / (1.0 + d.n), u_lambda / (1.0 + s.n) * rough_t,
                   d.sv * (1.0 + 1.0 / nb), s.sv * (1.0 + 1.0 / nb));
    c.inv_den = 1.0 / (EPS_VAR + u_k_inframe * u_k_inframe * c.lam_v.zw);
    c.plane = tap_plane(pixel, p, n, 1, u_plane_sigma);
    inframe_neighbour(pixel, ivec2(0, -1), tidx(0, -1), n, c, d, s);      // the cross
    inframe_neighbour(pixel, ivec2(-1, 0), tidx(-1, 0), n, c, d, s);
    inframe_neighbour(pixel, ivec2(1, 0), tidx(1, 0), n, c, d, s);
    inframe_neighbour(pixel, ivec2(0, 1), tidx(0, 1), n, c, d, s);
#endif
}

// 5. The recursion of one lobe, e_k = (n e_{k-1} + S_k) / (n + 1) with S_k the normalised
// in-frame estimate, and the moments and variance that go with it. All-zero weights (a NaN
// centre with no usable neighbour) keep the history. ratio: the in-frame estimate's
// variance over one sample's, sum w^2 / (sum w)^2, as (w^2 / w) / w so that it cannot overflow,
// and 1 where tiny weights underflow (w^2 flushed to 0).
LobeOut recurse(Lobe l, bool center_ok, float center_lum) {
    vec2 m = l.mom;
    LobeOut o = LobeOut(l.h, m, max(m.y - m.x * m.x, 0.0) / max(l.n, 1.0), l.n);
    if (l.w > 0.0) {
        // two reciprocals, no division per channel (llvmpipe runs this for every pixel)
        float inv_w = 1.0 / l.w, inv_n1 = 1.0 / (l.n + 1.0);
        vec3 S = l.sum * inv_w;
        float lum = center_ok ? min(center_lum, l.cap) : luminance(S);
        o.e = (l.n * l.h + S) * inv_n1;
        o.mom = (l.n * l.mom + vec2(lum, lum * lum)) * inv_n1;
        float sigma2 = mix(l.sv, max(o.mom.y - o.mom.x * o.mom.x, 0.0), min(1.0, (l.n + 1.0) * 0.25));
        float ratio = l.w2 > 0.0 ? clamp(l.w2 * inv_w * inv_w, 0.0, 1.0) : 1.0;     // sum w^2 / (sum w)^2, 1 where w^2 underflows
        o.var = sigma2 * (l.n + ratio) * inv_n1 * inv_n1;
        o.len = l.n + 1.0;
    }
    return o;
}

float sigma_of(vec2 mom) { return sqrt(max(mom.y - mom.x * mom.x, 0.0)); }

void shade(ivec2 pixel) {
    vec4 pos = gbuffer_position4(pixel);
    if (pos.w <= 0.0) { write_empty(pixel); return; }     // the sky: nothing to filter
    vec3 p = pos.xyz;
    vec3 n = gbuffer_normal4(pixel).xyz;
    float rough = gbuffer_material(pixel).x;
    float id = gbuffer_object_id(pixel);
    // The history holds object ids as half floats (history_geometry, rnlm_guide: exact up to 2048);
    // its object test compares this frame's id rounded the same way, so that an object past 2048
    // keeps its history (objects whose ids round alike are then one object to the test).
    float id_h = half_round(id);
    float fp = pixel_footprint(view_depth(p));
    float rough_t = clamp(rough / u_rough_ref, 0.0, 1.0);

    // 1. The input, the ring caps and the block means of the radiance test.
    float reflection_t = load_tile(pixel);
    Lobe d = new_lobe(ring_cap(false)), s = new_lobe(ring_cap(true));
    count_tile();
    float nb = valid_count();
    d.yb = tile_stats(false, d.cap).x;
    s.yb = tile_stats(true, s.cap).x;
    d.var_yb = tile_stats(false, INF).y / nb;
    s.var_yb = tile_stats(true, INF).y / nb;

    // 2. The previous output at p_k(i): resampled over the surface motion's footprint ...
#ifdef STATIC
    vec2 P = vec2(pixel) + 0.5;            // the pixel's own texel
    vec3 p_before = p;
#else
    vec2 P = vec2(pixel) + 0.5 - gbuffer_motion(pixel);    // last frame's position of the pixel centre
    vec3 velocity = object_velocity(int(id + 0.5));
    vec3 p_before = p - velocity;          // where this point was
#endif
    Footprint f = footprint(P, p_before, n, id_h, fp, u_normal_tol, true);
    float reject_spec = mix(u_reject_z2_spec, u_reject_z2, rough_t);   // highlights move over glossy surfaces
    bool found = u_reset == 0 && f.total >= MIN_FOOTPRINT;
    // Branch-free: everything is fetched and computed, `found` selects (llvmpipe runs both
    // sides of a branch); without a history the lobes keep new_lobe's zeros.
    vec4 g = resample_guide(f);
    vec4 mom = found ? resample(u_history_moments_prev, f) : vec4(0.0);
    vec4 lobe_d, lobe_s;
    resample_lobes(f, lobe_d, lobe_s);
    vec4 hist_d = found ? lobe_d : vec4(0.0);
    float c = found ? min(f.total, 1.0) : 0.0;
#ifndef STATIC
    float view_cos = view_cosine(p, p_before);
    c *= footprint_quality(p, p_before, n, view_cos);
#endif
#ifdef STATIC
    d.conf = s.conf = c;                // static lighting: no radiance test (exact accumulation)
#else
    // The noise of this frame's diffuse block mean under "nothing changed": the history block's
    // per-sample variance over the block, g.y (the variance of its block mean) times its length
    // n (the estimate's variance is about sigma^2 / n), taken in over its first 3 frames as
    // `recurse` takes the temporal variance in (moving_object.toml, issue 13).
    d.var_yb = mix(d.var_yb, g.y * hist_d.a, min(1.0, (hist_d.a + 1.0) / 4.0));
    d.conf = c * radiance_confidence(block_z2(g.x, g.y, d), u_reject_z2);
    s.conf = c * radiance_confidence(block_z2(g.z, g.w, s), reject_spec);
#endif
    vec4 hist_s = lobe_s;
#if defined(HAS_SPECULAR) && !defined(STATIC)
    // ... and, for reflections, at the virtual motion's texel, where that is the more confident.
    vec3 virtual_point = p + normalize(p - u_cam_pos) * reflection_t - velocity;
    ivec2 qv = ivec2(floor(project_previous(virtual_point - u_prev_cam_pos) - u_jitter));   // the texel it lands in
    uvec4 tv = texelFetch(u_rnlm_guide_prev, clamp(qv, ivec2(0), u_size - 1), 0);
    float cv = texel_confidence(qv, ivec2(0), tv, n, id_h, PlaneFit(0.0, 0.0, vec2(0.0)), u_virtual_normal_tol, false);
    vec4 gv = packed_guide(tv);
    float conf_v = cv >= MIN_FOOTPRINT ? min(cv, 1.0) * radiance_confidence(block_z2(gv.z, gv.w, s), reject_spec)
                                            : 0.0;
    bool use_virtual = found && rough_t < 1.0 && conf_v > s.conf;
    // The surface motion's specular history times its view test, after the choice: the test
    // is just under 1 on a slow path, and the virtual texel (nearest, not resampled) would then
    // win wherever it is fully confident (moving_object relMSE +9% when the test came first).
    s.conf = use_virtual ? conf_v : s.conf * specular_view_confidence(view_cos, rough);
    hist_s = use_virtual ? unpack_hi(texelFetch(u_history_lobes_prev, clamp(qv, ivec2(0), u_size - 1), 0)) : hist_s;
#endif
    take_history(d, hist_d, mom.xy);
    take_history(s, found ? hist_s : vec4(0.0), mom.zw);
    confident_length(d, u_n_max);
    confident_length(s, mix(u_n_max_spec, u_n_max, rough_t));   // mirrors: shorter

    // 3. Firefly caps raised by the history, the capped spatial variance.
    raise_cap(d);
    raise_cap(s);
    vec2 st_d = tile_stats(false, d.cap), st_s = tile_stats(true, s.cap);
    d.yc = st_d.x; d.sv = st_d.y;
    s.yc = st_s.x; s.sv = st_s.y;

    // 4. The in-frame sum of eq. 2.
    inframe_sum(pixel, p, n, nb, rough_t, d, s);

    // 5. The recursion.
    int kc = tidx(0, 0);
    bool center_ok = tile_w[kc] > 0.0;
    LobeOut od = recurse(d, center_ok, lum_d[kc]), os = recurse(s, center_ok, lum_s[kc]);

    STORE(history_lobes, pixel, pack_halves(half_round(vec4(od.e, od.len)), half_round(vec4(os.e, os.len))));
    STORE(history_moments, pixel, half_round(vec4(od.mom.x, sigma_of(od.mom), os.mom.x, sigma_of(os.mom))));
    STORE(history_geometry, pixel, half_round(vec4(oct_encode(n), view_depth(p) / u_depth_unit, id)));
    STORE(rnlm_lum, pixel, vec4(luminance(od.e), od.var, luminance(os.e), os.var));
#ifdef WRITE_CONFIDENCE
    STORE(confidence, pixel, vec4(found ? d.conf : 0.0, found ? s.conf : 0.0, 0.0, 0.0));
#endif
#ifdef WRITE_HISTORY_LENGTH
    STORE(history_length, pixel, vec4(od.len, os.len, 0.0, 0.0));
#endif
#ifdef WRITE_VARIANCE
    STORE(variance, pixel, vec4(od.var, os.var, 0.0, 0.0));
#endif
}

#include "lib/entry.glsl"

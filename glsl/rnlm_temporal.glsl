// Stage 4, temporal recursive non-local means (eq. 2; Ali & Hardie 2017), for the demodulated
// diffuse and specular radiance separately. Oracle: mgl_gi/oracle/rnlm_temporal.py.
//
//   e_k(i) = ( w_e e_{k-1}(p_k(i)) + sum_{j in eps(i)} w_y(i,j) y_k(j) ) / W
//
// y_k is this frame's raw 1 spp input, e_{k-1} the previous *output* (the history).
//
// p_k(i), block matching (BMA): the candidates are the (2 SEARCH_RADIUS + 1)^2 pixels of the
// previous frame around the reverse-reprojected position (motion vectors). A candidate must
// show the same object with a consistent plane and normal (the previous G-buffer is kept in
// history_geometry / history_normal). Its cost adds the plane distance, the normal angle,
// the distance to the reprojected point and the block distance: the block mean of e_{k-1}
// there (rnlm_guide, written by rnlm_temporal_guide.glsl last frame) against this frame's block
// mean of y_k, in units of their noise. Without the block distance the reconstruction's
// error is far higher on paper_room (moving highlights ghost, or get rejected; measured by
// tools/eval_paper_claim.py --ablation, variant no_radiance_bma).
// Confidence (per buffer): 1 inside the geometric tolerances and while the block distance
// (a squared z-score) stays below u_reject_z2, fading beyond; 0 without a candidate
// (disocclusion, off screen): the pixel restarts from the in-frame estimate.
//
// The in-frame sum eps(i): a (2 INFRAME_RADIUS + 1)^2 window, NLM weights on the
// (2 BLOCK_RADIUS + 1)^2 block means of y_k with Rousselle et al.'s variance-cancelling
// distance, times G-buffer weights (plane distance, normals).
//
// Weights: the recursive weight is w_e = n W_y, n = the history length at p_k(i) times the
// confidence, so e_k = (n e_{k-1} + S_k) / (n + 1) with S_k the normalised in-frame
// estimate, whose neighbour weights shrink as lambda / (1 + n). The first frame (n = 0) is
// single-frame NLM, as in Ali & Hardie; a long history is a running mean of the input, and
// the display filter (rnlm_spatial) runs after this pass and is not fed back, so a static
// view keeps converging. Under motion n is capped (u_n_max; u_n_max_spec for the specular
// of a mirror, growing to u_n_max at u_rough_ref, since reflections do not follow the
// surface's motion). STATIC (no motion in the scene): no search, p_k(i) = i, no cap:
// progressive accumulation.
//
// Robustness: NaN/Inf samples are dropped, negative channels clamped to 0, luminance clamped
// to a cap (fireflies): without history, k_ring times a robust mean of the 3x3 block (its
// three largest values left out); with one, at least mean + k_hist sigma sqrt(n + 1), which
// grows with n so that a long accumulation is (nearly) unclamped. The luminance moments of
// the clamped input give the per-sample variance; `variance` is the variance of the
// estimate itself, carried through the recursion. All-zero weights keep the history.
//
// The pass's second dispatch, glsl/rnlm_temporal_guide.glsl, writes the block means of the
// new history (rnlm_guide), read by rnlm_spatial this frame and by the BMA next frame.
//
// Layout: shade() runs the steps in order; what differs between the diffuse and the
// specular lobe lives in a Lobe each, and every per-lobe step is one function called for
// both (fetch_history, raise_cap, inframe_weight, accumulate, recurse), as in the oracle.
#include "lib/screen.glsl"
#include "lib/scene.glsl"
#include "lib/gbuffer.glsl"
#include "lib/outputs.glsl"

#ifndef INFRAME_RADIUS
#define INFRAME_RADIUS 1
#endif
#ifndef BLOCK_RADIUS
#define BLOCK_RADIUS 1
#endif
#ifndef SEARCH_RADIUS
#define SEARCH_RADIUS 1
#endif

const float EPS_VAR = 1e-6;    // keeps the noise-normalised distances finite on black regions
const float CAP_FLOOR = 1e-3;  // the smallest firefly cap (luminance)


uniform sampler2D u_diffuse;
uniform sampler2D u_specular;
uniform sampler2D u_history_diffuse_prev;
uniform sampler2D u_history_specular_prev;
uniform sampler2D u_history_moments_prev;
uniform sampler2D u_history_length_prev;
uniform sampler2D u_history_geometry_prev;
uniform sampler2D u_history_normal_prev;
uniform sampler2D u_variance_prev;
uniform sampler2D u_rnlm_guide_prev;

OUTPUT(rgba32f, history_diffuse)
OUTPUT(rgba32f, history_specular)
OUTPUT(rgba32f, history_moments)
OUTPUT(rg32f, history_length)
OUTPUT(rgba32f, history_geometry)
OUTPUT(rgba16f, history_normal)
OUTPUT(rg32f, variance)
OUTPUT(rg32f, confidence)

uniform int u_reset;             // 1: the history is not this camera's previous frame
uniform float u_n_max;           // longest history under motion, frames
uniform float u_n_max_spec;      // ... for the specular of a surface with roughness 0
uniform float u_rough_ref;       // roughness at and above which specular gets the full cap / footprint
uniform float u_lambda;          // in-frame neighbour strength at history length 0
uniform float u_k_inframe;       // NLM bandwidth k of the in-frame weights
uniform float u_plane_sigma;     // plane distance scale of the in-frame weights, pixel footprints
uniform float u_normal_power;    // exponent of n_i.n_j in the in-frame weights
uniform float u_plane_tol;       // reprojection: plane distance tolerance, pixel footprints
uniform float u_normal_tol;      // reprojection: smallest cosine between normals
uniform float u_subpixel_weight; // BMA cost of a candidate's distance to the reprojected point, per px^2
uniform float u_radiance_weight; // BMA cost per unit of the noise-normalised block distance
uniform float u_reject_z2;       // squared z-score of the block distance above which history fades
uniform float u_k_ring;          // firefly cap without history: k_n x robust 3x3 mean
uniform float u_k_hist;          // firefly cap with history: mean + k_h sigma sqrt(n + 1)

const int T = INFRAME_RADIUS + BLOCK_RADIUS;   // half size of the raw tile
const int TS = 2 * T + 1;
const int WS = 2 * INFRAME_RADIUS + 1;         // the in-frame window
const int BS = 2 * BLOCK_RADIUS + 1;

// The raw tile around the pixel: values, their luminance (computed once), validity (0/1).
vec3 tile_d[TS * TS];
vec3 tile_s[TS * TS];
float lum_d[TS * TS];
float lum_s[TS * TS];
float tile_w[TS * TS];
// Block means of the (capped) luminance at the in-frame window's positions.
float bm_d[WS * WS];
float bm_s[WS * WS];

int tidx(int dx, int dy) { return (dy + T) * TS + (dx + T); }

// Separable box sums of min(lum, cap) over the blocks centred on the in-frame window.
void block_means(float cap_d, float cap_s) {
    float row_d[TS * WS], row_s[TS * WS], row_c[TS * WS];
    for (int y = 0; y < TS; ++y)
        for (int x = 0; x < WS; ++x) {
            float sd = 0.0, ss = 0.0, c = 0.0;
            for (int t = 0; t < BS; ++t) {
                int k = y * TS + x + t;
                sd += tile_w[k] * min(lum_d[k], cap_d);
                ss += tile_w[k] * min(lum_s[k], cap_s);
                c += tile_w[k];
            }
            row_d[y * WS + x] = sd;
            row_s[y * WS + x] = ss;
            row_c[y * WS + x] = c;
        }
    for (int y = 0; y < WS; ++y)
        for (int x = 0; x < WS; ++x) {
            float sd = 0.0, ss = 0.0, c = 0.0;
            for (int t = 0; t < BS; ++t) {
                int k = (y + t) * WS + x;
                sd += row_d[k];
                ss += row_s[k];
                c += row_c[k];
            }
            bm_d[y * WS + x] = c > 0.0 ? sd / c : 0.0;
            bm_s[y * WS + x] = c > 0.0 ? ss / c : 0.0;
        }
}

// Robust firefly cap from the 3x3 block: k times its mean without its three largest values
// (so up to three fireflies around a pixel, itself included, do not raise the cap).
float ring_cap(bool spec) {
    // The three largest are kept apart and everything else summed in `rest`, so that no
    // large value is ever subtracted (float32 cancellation next to a 1e6 firefly).
    float rest = 0.0, m1 = 0.0, m2 = 0.0, m3 = 0.0, c = 0.0;
    for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
            int k = tidx(dx, dy);
            if (tile_w[k] == 0.0) continue;
            float l = spec ? lum_s[k] : lum_d[k];
            c += 1.0;
            if (l > m1) { rest += m3; m3 = m2; m2 = m1; m1 = l; }
            else if (l > m2) { rest += m3; m3 = m2; m2 = l; }
            else if (l > m3) { rest += m3; m3 = l; }
            else rest += l;
        }
    float robust = c >= 6.0 ? rest / (c - 3.0) : (c > 1.0 ? (rest + m2 + m3) / (c - 1.0) : m1);
    return u_k_ring * robust + CAP_FLOOR;
}

// Sample variance of min(lum, cap) over the 3x3 around the centre (the spatial estimate).
float spatial_variance(bool spec, float cap) {
    float s = 0.0, s2 = 0.0, c = 0.0;
    for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
            int k = tidx(dx, dy);
            float l = min(spec ? lum_s[k] : lum_d[k], cap);
            s += tile_w[k] * l;
            s2 += tile_w[k] * l * l;
            c += tile_w[k];
        }
    return c > 1.0 ? max(s2 - s * s / c, 0.0) / (c - 1.0) : 0.0;
}

// clamp_luminance with the luminance already known.
vec3 clamp_luminance_known(vec3 v, float l, float cap) { return l > cap ? v * (cap / l) : v; }

float var_ratio(float w, float w2) { return w2 > 0.0 ? clamp((w2 / w) / w, 0.0, 1.0) : 1.0; }

void write_empty(ivec2 pixel) {
    STORE(history_diffuse, pixel, vec4(0.0));
    STORE(history_specular, pixel, vec4(0.0));
    STORE(history_moments, pixel, vec4(0.0));
    STORE(history_length, pixel, vec4(0.0));
    STORE(history_geometry, pixel, vec4(0.0, 0.0, 0.0, -1.0));
    STORE(history_normal, pixel, vec4(0.0));
    STORE(variance, pixel, vec4(0.0));
    STORE(confidence, pixel, vec4(0.0));
}

// One lobe (the demodulated diffuse or specular radiance) through shade(): what the two
// lobes do not share. Made by new_lobe, filled step by step.
struct Lobe {
    float cap;       // firefly cap of this frame's luminance (step 1, raised in step 3)
    float yb;        // block mean of this frame's capped luminance (the BMA's)
    float conf;      // reprojection confidence, 0..1 (step 2)
    vec3 h;          // the previous output at p_k(i)
    vec2 mom;        // its input luminance moments E[l], E[l^2]
    float var;       // the variance of its estimate
    float n;         // its history length, after confidence and the motion cap
    float sv;        // sample variance of the capped 3x3 (step 3)
    vec3 sum;        // the in-frame sum of eq. 2 (step 4): sum w y, sum w, sum w^2
    float w;
    float w2;
};

Lobe new_lobe(float cap) {
    return Lobe(cap, 0.0, 0.0, vec3(0.0), vec2(0.0), 0.0, 0.0, 0.0, vec3(0.0), 0.0, 0.0);
}

// The lobe's values after the recursion (step 5).
struct LobeOut {
    vec3 e;          // e_k, the new history
    vec2 mom;
    float var;
    float len;
};

// 1. This frame's raw input around the pixel, sanitised, and its luminance.
void load_tile(ivec2 pixel) {
    for (int dy = -T; dy <= T; ++dy)
        for (int dx = -T; dx <= T; ++dx) {
            int k = tidx(dx, dy);
            ivec2 q = pixel + ivec2(dx, dy);
            bool okd = false, oks = false;
            tile_d[k] = vec3(0.0);
            tile_s[k] = vec3(0.0);
            if (on_screen(q)) {
                tile_d[k] = sanitize(texelFetch(u_diffuse, q, 0).rgb, okd);
#ifdef HAS_SPECULAR
                tile_s[k] = sanitize(texelFetch(u_specular, q, 0).rgb, oks);
#else
                oks = true;
#endif
            }
            tile_w[k] = (okd && oks) ? 1.0 : 0.0;
            lum_d[k] = luminance(tile_d[k]);
            lum_s[k] = luminance(tile_s[k]);
        }
}

// Block means of the luminance under the ring cap alone, for the block matching; returns the
// number of samples in the block (at least 1).
float bma_block_means(inout Lobe d, inout Lobe s) {
    float yb_d = 0.0, yb_s = 0.0, c = 0.0;
    for (int by = -BLOCK_RADIUS; by <= BLOCK_RADIUS; ++by)
        for (int bx = -BLOCK_RADIUS; bx <= BLOCK_RADIUS; ++bx) {
            int k = tidx(bx, by);
            yb_d += tile_w[k] * min(lum_d[k], d.cap);
            yb_s += tile_w[k] * min(lum_s[k], s.cap);
            c += tile_w[k];
        }
    d.yb = c > 0.0 ? yb_d / c : 0.0;
    s.yb = c > 0.0 ? yb_s / c : 0.0;
    return max(c, 1.0);
}

// The block distance of one lobe as a squared z-score: the history's block mean and its
// variance (rnlm_guide) against this frame's block mean and its noise.
float block_z2(float guide_mean, float guide_var, float yb, float var_y) {
    return (guide_mean - yb) * (guide_mean - yb) / (guide_var + var_y + EPS_VAR);
}

// Full confidence inside the tolerances (cg = 1), fading with the block distance beyond
// u_reject_z2: a confidence c < 1 every frame would cap the history at c / (1 - c) frames.
float reprojection_confidence(float cg, float z2) {
    return cg * exp(-max(z2 - u_reject_z2, 0.0) / u_reject_z2);
}

#ifndef STATIC
// 2. Block matching: the candidate of least cost around the reverse-reprojected position, or
// none (false: disocclusion, off screen). Sets `best` and each lobe's confidence.
bool block_match(ivec2 pixel, vec3 p, vec3 n, float id, float fp, float nb, inout Lobe d, inout Lobe s,
                 out ivec2 best) {
    best = pixel;
    bool found = false;
    vec2 prev = vec2(pixel) + 0.5 - gbuffer_motion(pixel);
    ivec2 base = ivec2(floor(prev));
    vec3 p_expected = p - objects[int(id + 0.5)].velocity.xyz;   // where this point was
    // The noise of this frame's block mean: the 3x3 sample variance over the block size. (The
    // history's variance is steadier but includes moving highlights, which the test must
    // reject: measured, it made glossy reflections ghost.)
    float var_yd = spatial_variance(false, INF) / nb, var_ys = spatial_variance(true, INF) / nb;
    float best_cost = INF;
    for (int dy = -SEARCH_RADIUS; dy <= SEARCH_RADIUS; ++dy)
        for (int dx = -SEARCH_RADIUS; dx <= SEARCH_RADIUS; ++dx) {
            ivec2 q = base + ivec2(dx, dy);
            if (!on_screen(q)) continue;
            vec4 hg = texelFetch(u_history_geometry_prev, q, 0);
            if (abs(hg.w - id) > 0.5) continue;                  // another object, or the sky
            float nd = dot(n, texelFetch(u_history_normal_prev, q, 0).xyz);
            if (nd < u_normal_tol) continue;
            float plane = abs(dot(n, hg.xyz - p_expected)) / (u_plane_tol * fp);
            if (plane > 3.0) continue;
            vec4 g = texelFetch(u_rnlm_guide_prev, q, 0);
            float zd = block_z2(g.x, g.y, d.yb, var_yd), zs = block_z2(g.z, g.w, s.yb, var_ys);
            vec2 off = vec2(q) + 0.5 - prev;
            float cost = plane * plane + (1.0 - nd) / (1.0 - u_normal_tol)
                       + u_subpixel_weight * dot(off, off) + u_radiance_weight * (zd + zs);
            if (cost < best_cost) {
                best_cost = cost;
                best = q;
                // Inside the tolerances: plane <= 1, normals within half the cone.
                float cg = clamp(1.5 - 0.5 * plane, 0.0, 1.0)
                         * smoothstep(u_normal_tol, 0.5 * (1.0 + u_normal_tol), nd);
                d.conf = reprojection_confidence(cg, zd);
                s.conf = reprojection_confidence(cg, zs);
                found = true;
            }
        }
    return found;
}
#endif

// The previous output of one lobe at p_k(i): value, moments, variance, and the history
// length times the confidence, capped at n_cap under motion. A poisoned history (it should
// never be) is dropped rather than propagated.
void fetch_history(inout Lobe l, bool spec, ivec2 best, float n_cap) {
    l.h = spec ? texelFetch(u_history_specular_prev, best, 0).rgb : texelFetch(u_history_diffuse_prev, best, 0).rgb;
    vec4 mom = texelFetch(u_history_moments_prev, best, 0);
    vec2 var = texelFetch(u_variance_prev, best, 0).xy;
    vec2 len = texelFetch(u_history_length_prev, best, 0).xy;
    l.mom = spec ? mom.zw : mom.xy;
    l.var = spec ? var.y : var.x;
    l.n = (spec ? len.y : len.x) * l.conf;
#ifndef STATIC
    l.n = min(l.n, n_cap);
#endif
    if (!all_finite(l.h) || !all_finite(vec3(l.mom, l.var))) {
        l.n = 0.0; l.h = vec3(0.0); l.mom = vec2(0.0); l.var = 0.0;
    }
}

// 3. The ring's firefly cap, raised by what the history has seen.
void raise_cap(inout Lobe l) {
    if (l.n > 0.0) l.cap = max(l.cap, l.mom.x + u_k_hist * sqrt(max(l.mom.y - l.mom.x * l.mom.x, 0.0)) * sqrt(l.n + 1.0));
}

// 4. One neighbour's NLM weight: the variance-cancelling block distance (Rousselle et al.)
// over the noise of the block means (inv = 1 / (eps + 2 k^2 vb)), times the G-buffer weight g
// and the lobe's strength lam.
float inframe_weight(float lam, float g, float block_diff, float vb, float inv) {
    float dist = (block_diff * block_diff - 2.0 * vb) * inv;
    return lam * g * exp(-max(dist, 0.0));
}

void accumulate(inout Lobe l, float w, vec3 v) {
    l.sum += w * v;
    l.w += w;
    l.w2 += w * w;
}

// 4. The in-frame sum of eq. 2 for both lobes: NLM weights on block means, guided by the
// G-buffer (shared by the lobes); the centre has weight 1.
void inframe_sum(ivec2 pixel, vec3 p, vec3 n, float fp, float nb, float rough_t, inout Lobe d, inout Lobe s) {
    float yc_d = bm_d[INFRAME_RADIUS * WS + INFRAME_RADIUS], yc_s = bm_s[INFRAME_RADIUS * WS + INFRAME_RADIUS];
    float lam_d = u_lambda / (1.0 + d.n), lam_s = u_lambda / (1.0 + s.n) * rough_t;
    float vb_d = d.sv / nb, vb_s = s.sv / nb;
    float inv_d = 1.0 / (EPS_VAR + u_k_inframe * u_k_inframe * 2.0 * vb_d);
    float inv_s = 1.0 / (EPS_VAR + u_k_inframe * u_k_inframe * 2.0 * vb_s);
    for (int dy = -INFRAME_RADIUS; dy <= INFRAME_RADIUS; ++dy)
        for (int dx = -INFRAME_RADIUS; dx <= INFRAME_RADIUS; ++dx) {
            int k = tidx(dx, dy);
            if (tile_w[k] == 0.0) continue;
            float wd, ws;
            if (dx == 0 && dy == 0) {
                wd = ws = 1.0;
            } else {
                ivec2 q = pixel + ivec2(dx, dy);
                vec4 pq = gbuffer_position4(q);
                if (pq.w <= 0.0) continue;
                float plane = abs(dot(n, pq.xyz - p)) / (u_plane_sigma * fp);
                float g = exp(-plane * plane) * pow(max(dot(n, gbuffer_normal4(q).xyz), 0.0), u_normal_power);
                int b = (dy + INFRAME_RADIUS) * WS + dx + INFRAME_RADIUS;
                wd = inframe_weight(lam_d, g, bm_d[b] - yc_d, vb_d, inv_d);
                ws = inframe_weight(lam_s, g, bm_s[b] - yc_s, vb_s, inv_s);
            }
            accumulate(d, wd, clamp_luminance_known(tile_d[k], lum_d[k], d.cap));
            accumulate(s, ws, clamp_luminance_known(tile_s[k], lum_s[k], s.cap));
        }
}

// 5. The recursion of one lobe, e_k = (n e_{k-1} + S_k) / (n + 1) with S_k the normalised
// in-frame estimate, and the moments and variance that go with it. All-zero weights (a NaN
// centre with no usable neighbour) keep the history. var_ratio: the in-frame estimate's
// variance over one sample's, sum w^2 / (sum w)^2, in a form that cannot overflow, and 1
// where tiny weights underflow (w^2 flushed to 0).
LobeOut recurse(Lobe l, bool center_ok, float center_lum) {
    LobeOut o = LobeOut(l.h, l.mom, l.var, l.n);
    if (l.w > 0.0) {
        vec3 S = l.sum / l.w;
        float lum = center_ok ? min(center_lum, l.cap) : luminance(S);
        o.e = (l.n * l.h + S) / (l.n + 1.0);
        o.mom = (l.n * l.mom + vec2(lum, lum * lum)) / (l.n + 1.0);
        float sigma2 = mix(l.sv, max(o.mom.y - o.mom.x * o.mom.x, 0.0), min(1.0, (l.n + 1.0) / 4.0));
        o.var = (l.n * l.n * l.var + sigma2 * var_ratio(l.w, l.w2)) / ((l.n + 1.0) * (l.n + 1.0));
        o.len = l.n + 1.0;
    }
    return o;
}

void shade(ivec2 pixel) {
    vec4 pos = gbuffer_position4(pixel);
    if (pos.w <= 0.0) { write_empty(pixel); return; }     // the sky: nothing to filter
    vec3 p = pos.xyz;
    vec3 n = gbuffer_normal4(pixel).xyz;
    float rough = gbuffer_material(pixel).x;
    float id = gbuffer_object_id(pixel);
    float fp = pixel_footprint(view_depth(p));
    float rough_t = clamp(rough / u_rough_ref, 0.0, 1.0);

    // 1. The input, the ring caps and the block means for the block matching.
    load_tile(pixel);
    Lobe d = new_lobe(ring_cap(false)), s = new_lobe(ring_cap(true));
    float nb = bma_block_means(d, s);

    // 2. The previous output at p_k(i).
    bool found = false;
    ivec2 best = pixel;
    if (u_reset == 0) {
#ifdef STATIC
        found = true;
        d.conf = s.conf = 1.0;
#else
        found = block_match(pixel, p, n, id, fp, nb, d, s, best);
#endif
    }
    if (found) {
        fetch_history(d, false, best, u_n_max);
        fetch_history(s, true, best, mix(u_n_max_spec, u_n_max, rough_t));   // mirrors: shorter
    }

    // 3. Firefly caps raised by the history, the capped spatial variance and block means.
    raise_cap(d);
    raise_cap(s);
    d.sv = spatial_variance(false, d.cap);
    s.sv = spatial_variance(true, s.cap);
    block_means(d.cap, s.cap);

    // 4. The in-frame sum of eq. 2.
    inframe_sum(pixel, p, n, fp, nb, rough_t, d, s);

    // 5. The recursion.
    int kc = tidx(0, 0);
    bool center_ok = tile_w[kc] > 0.0;
    LobeOut od = recurse(d, center_ok, lum_d[kc]), os = recurse(s, center_ok, lum_s[kc]);

    STORE(history_diffuse, pixel, vec4(od.e, 1.0));
    STORE(history_specular, pixel, vec4(os.e, 1.0));
    STORE(history_moments, pixel, vec4(od.mom, os.mom));
    STORE(history_length, pixel, vec4(od.len, os.len, 0.0, 0.0));
    STORE(history_geometry, pixel, vec4(p, id));
    STORE(history_normal, pixel, vec4(n, rough));
    STORE(variance, pixel, vec4(od.var, os.var, 0.0, 0.0));
    STORE(confidence, pixel, vec4(found ? d.conf : 0.0, found ? s.conf : 0.0, 0.0, 0.0));
}

#include "lib/entry.glsl"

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
// there (rnlm_guide, written by the GUIDE variant last frame) against this frame's block
// mean of y_k, in units of their noise. Measured on paper_room: without the block distance
// the reconstruction's relMSE doubles (moving highlights ghost, or get rejected).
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
// Variant GUIDE: the block means of the new history over the pixel's own surface and their
// variance -> rnlm_guide, read by rnlm_spatial this frame and by the BMA next frame.
#include "lib/screen.glsl"
#include "lib/scene.glsl"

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

#ifdef GUIDE
uniform sampler2D u_history_diffuse;
uniform sampler2D u_history_specular;
uniform sampler2D u_variance;
uniform sampler2D u_history_geometry;   // this frame's (after the swap)
uniform sampler2D u_history_normal;
layout(rgba32f) uniform writeonly image2D img_rnlm_guide;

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
    imageStore(img_rnlm_guide, pixel, vec4(sd / count, vd / (count * count), ss / count, vs / (count * count)));
}

#else

uniform sampler2D u_position;
uniform sampler2D u_normal;
uniform sampler2D u_material;
uniform sampler2D u_motion;
uniform sampler2D u_object_id;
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

layout(rgba32f) uniform writeonly image2D img_history_diffuse;
layout(rgba32f) uniform writeonly image2D img_history_specular;
layout(rgba32f) uniform writeonly image2D img_history_moments;
layout(rg32f) uniform writeonly image2D img_history_length;
layout(rgba32f) uniform writeonly image2D img_history_geometry;
layout(rgba16f) uniform writeonly image2D img_history_normal;
layout(rg32f) uniform writeonly image2D img_variance;
layout(rg32f) uniform writeonly image2D img_confidence;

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
    imageStore(img_history_diffuse, pixel, vec4(0.0));
    imageStore(img_history_specular, pixel, vec4(0.0));
    imageStore(img_history_moments, pixel, vec4(0.0));
    imageStore(img_history_length, pixel, vec4(0.0));
    imageStore(img_history_geometry, pixel, vec4(0.0, 0.0, 0.0, -1.0));
    imageStore(img_history_normal, pixel, vec4(0.0));
    imageStore(img_variance, pixel, vec4(0.0));
    imageStore(img_confidence, pixel, vec4(0.0));
}

void shade(ivec2 pixel) {
    vec4 pos = texelFetch(u_position, pixel, 0);
    if (pos.w <= 0.0) { write_empty(pixel); return; }     // the sky: nothing to filter
    vec3 p = pos.xyz;
    vec3 n = texelFetch(u_normal, pixel, 0).xyz;
    float rough = texelFetch(u_material, pixel, 0).x;
    float id = texelFetch(u_object_id, pixel, 0).r;
    float fp = pixel_footprint(view_depth(p));
    float rough_t = clamp(rough / u_rough_ref, 0.0, 1.0);

    // 1. This frame's raw input around the pixel, sanitised.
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
    float cap_d = ring_cap(false), cap_s = ring_cap(true);
    // Block means and noise for the block matching, with the ring cap alone.
    float yb_d = 0.0, yb_s = 0.0, c = 0.0;
    for (int by = -BLOCK_RADIUS; by <= BLOCK_RADIUS; ++by)
        for (int bx = -BLOCK_RADIUS; bx <= BLOCK_RADIUS; ++bx) {
            int k = tidx(bx, by);
            yb_d += tile_w[k] * min(lum_d[k], cap_d);
            yb_s += tile_w[k] * min(lum_s[k], cap_s);
            c += tile_w[k];
        }
    yb_d = c > 0.0 ? yb_d / c : 0.0;
    yb_s = c > 0.0 ? yb_s / c : 0.0;
    float nb = max(c, 1.0);

    // 2. The previous output at p_k(i).
    bool found = false;
    ivec2 best = pixel;
    float conf_d = 0.0, conf_s = 0.0;
    if (u_reset == 0) {
#ifdef STATIC
        found = true;
        conf_d = conf_s = 1.0;
#else
        vec2 prev = vec2(pixel) + 0.5 - texelFetch(u_motion, pixel, 0).xy;
        ivec2 base = ivec2(floor(prev));
        vec3 p_expected = p - objects[int(id + 0.5)].velocity.xyz;   // where this point was
        float sv_yd = spatial_variance(false, INF), sv_ys = spatial_variance(true, INF);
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
                // The noise of this frame's block mean: the 3x3 sample variance over the block
                // size. (The history's variance is steadier but includes moving highlights, which
                // the test must reject: measured, it made glossy reflections ghost.)
                float var_yd = sv_yd / nb, var_ys = sv_ys / nb;
                float zd = (g.x - yb_d) * (g.x - yb_d) / (g.y + var_yd + EPS_VAR);
                float zs = (g.z - yb_s) * (g.z - yb_s) / (g.w + var_ys + EPS_VAR);
                vec2 off = vec2(q) + 0.5 - prev;
                float cost = plane * plane + (1.0 - nd) / (1.0 - u_normal_tol)
                           + u_subpixel_weight * dot(off, off) + u_radiance_weight * (zd + zs);
                if (cost < best_cost) {
                    best_cost = cost;
                    best = q;
                    // Full confidence inside the tolerances (plane <= 1, normals within half the
                    // cone), fading to 0 at the limits: a confidence c < 1 every frame would
                    // cap the history at c / (1 - c) frames.
                    float cg = clamp(1.5 - 0.5 * plane, 0.0, 1.0)
                             * smoothstep(u_normal_tol, 0.5 * (1.0 + u_normal_tol), nd);
                    conf_d = cg * exp(-max(zd - u_reject_z2, 0.0) / u_reject_z2);
                    conf_s = cg * exp(-max(zs - u_reject_z2, 0.0) / u_reject_z2);
                    found = true;
                }
            }
#endif
    }
    vec3 h_d = vec3(0.0), h_s = vec3(0.0);
    vec4 mom = vec4(0.0);
    vec2 var_prev = vec2(0.0);
    float n_d = 0.0, n_s = 0.0;
    if (found) {
        h_d = texelFetch(u_history_diffuse_prev, best, 0).rgb;
        h_s = texelFetch(u_history_specular_prev, best, 0).rgb;
        mom = texelFetch(u_history_moments_prev, best, 0);
        var_prev = texelFetch(u_variance_prev, best, 0).xy;
        vec2 len = texelFetch(u_history_length_prev, best, 0).xy;
        n_d = len.x * conf_d;
        n_s = len.y * conf_s;
#ifndef STATIC
        n_d = min(n_d, u_n_max);
        n_s = min(n_s, mix(u_n_max_spec, u_n_max, rough_t));
#endif
        // A poisoned history (it should never be) is dropped rather than propagated.
        if (!all_finite(h_d) || !all_finite(vec3(mom.xy, var_prev.x))) {
            n_d = 0.0; h_d = vec3(0.0); mom.xy = vec2(0.0); var_prev.x = 0.0;
        }
        if (!all_finite(h_s) || !all_finite(vec3(mom.zw, var_prev.y))) {
            n_s = 0.0; h_s = vec3(0.0); mom.zw = vec2(0.0); var_prev.y = 0.0;
        }
    }

    // 3. Firefly caps: the ring's, raised by what the history has seen.
    if (n_d > 0.0) cap_d = max(cap_d, mom.x + u_k_hist * sqrt(max(mom.y - mom.x * mom.x, 0.0)) * sqrt(n_d + 1.0));
    if (n_s > 0.0) cap_s = max(cap_s, mom.z + u_k_hist * sqrt(max(mom.w - mom.z * mom.z, 0.0)) * sqrt(n_s + 1.0));
    float sv_d = spatial_variance(false, cap_d), sv_s = spatial_variance(true, cap_s);
    float vb_d = sv_d / nb, vb_s = sv_s / nb;
    block_means(cap_d, cap_s);

    // 4. The in-frame sum of eq. 2: NLM weights on block means, guided by the G-buffer.
    float yc_d = bm_d[INFRAME_RADIUS * WS + INFRAME_RADIUS], yc_s = bm_s[INFRAME_RADIUS * WS + INFRAME_RADIUS];
    float lam_d = u_lambda / (1.0 + n_d), lam_s = u_lambda / (1.0 + n_s) * rough_t;
    float inv_d = 1.0 / (EPS_VAR + u_k_inframe * u_k_inframe * 2.0 * vb_d);
    float inv_s = 1.0 / (EPS_VAR + u_k_inframe * u_k_inframe * 2.0 * vb_s);
    vec3 sum_d = vec3(0.0), sum_s = vec3(0.0);
    float w_d = 0.0, w2_d = 0.0, w_s = 0.0, w2_s = 0.0;
    for (int dy = -INFRAME_RADIUS; dy <= INFRAME_RADIUS; ++dy)
        for (int dx = -INFRAME_RADIUS; dx <= INFRAME_RADIUS; ++dx) {
            int k = tidx(dx, dy);
            if (tile_w[k] == 0.0) continue;
            float wd, ws;
            if (dx == 0 && dy == 0) {
                wd = ws = 1.0;
            } else {
                ivec2 q = pixel + ivec2(dx, dy);
                vec4 pq = texelFetch(u_position, q, 0);
                if (pq.w <= 0.0) continue;
                float plane = abs(dot(n, pq.xyz - p)) / (u_plane_sigma * fp);
                float g = exp(-plane * plane) * pow(max(dot(n, texelFetch(u_normal, q, 0).xyz), 0.0), u_normal_power);
                int b = (dy + INFRAME_RADIUS) * WS + dx + INFRAME_RADIUS;
                float bd = bm_d[b] - yc_d, bs = bm_s[b] - yc_s;
                float dd = (bd * bd - 2.0 * vb_d) * inv_d;
                float ds = (bs * bs - 2.0 * vb_s) * inv_s;
                wd = lam_d * g * exp(-max(dd, 0.0));
                ws = lam_s * g * exp(-max(ds, 0.0));
            }
            vec3 vd = clamp_luminance_known(tile_d[k], lum_d[k], cap_d);
            vec3 vs = clamp_luminance_known(tile_s[k], lum_s[k], cap_s);
            sum_d += wd * vd;
            w_d += wd;
            w2_d += wd * wd;
            sum_s += ws * vs;
            w_s += ws;
            w2_s += ws * ws;
        }

    // 5. The recursion. All-zero weights (a NaN centre with no usable neighbour) keep the history.
    // var_ratio: the in-frame estimate's variance over one sample's, sum w^2 / (sum w)^2, in a
    // form that cannot overflow, and 1 where tiny weights underflow (w^2 flushed to 0).
    int kc = tidx(0, 0);
    bool center_ok = tile_w[kc] > 0.0;
    vec3 e_d = h_d, e_s = h_s;
    vec4 mom_new = mom;
    vec2 len_new = vec2(n_d, n_s);
    vec2 var_new = var_prev;
    if (w_d > 0.0) {
        vec3 S = sum_d / w_d;
        float l = center_ok ? min(lum_d[kc], cap_d) : luminance(S);
        e_d = (n_d * h_d + S) / (n_d + 1.0);
        mom_new.xy = (n_d * mom.xy + vec2(l, l * l)) / (n_d + 1.0);
        float sigma2 = mix(sv_d, max(mom_new.y - mom_new.x * mom_new.x, 0.0), min(1.0, (n_d + 1.0) / 4.0));
        var_new.x = (n_d * n_d * var_prev.x + sigma2 * var_ratio(w_d, w2_d)) / ((n_d + 1.0) * (n_d + 1.0));
        len_new.x = n_d + 1.0;
    }
    if (w_s > 0.0) {
        vec3 S = sum_s / w_s;
        float l = center_ok ? min(lum_s[kc], cap_s) : luminance(S);
        e_s = (n_s * h_s + S) / (n_s + 1.0);
        mom_new.zw = (n_s * mom.zw + vec2(l, l * l)) / (n_s + 1.0);
        float sigma2 = mix(sv_s, max(mom_new.w - mom_new.z * mom_new.z, 0.0), min(1.0, (n_s + 1.0) / 4.0));
        var_new.y = (n_s * n_s * var_prev.y + sigma2 * var_ratio(w_s, w2_s)) / ((n_s + 1.0) * (n_s + 1.0));
        len_new.y = n_s + 1.0;
    }

    imageStore(img_history_diffuse, pixel, vec4(e_d, 1.0));
    imageStore(img_history_specular, pixel, vec4(e_s, 1.0));
    imageStore(img_history_moments, pixel, mom_new);
    imageStore(img_history_length, pixel, vec4(len_new, 0.0, 0.0));
    imageStore(img_history_geometry, pixel, vec4(p, id));
    imageStore(img_history_normal, pixel, vec4(n, rough));
    imageStore(img_variance, pixel, vec4(var_new, 0.0, 0.0));
    imageStore(img_confidence, pixel, vec4(found ? conf_d : 0.0, found ? conf_s : 0.0, 0.0, 0.0));
}
#endif

#include "lib/entry.glsl"

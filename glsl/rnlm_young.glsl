// Stage 3a, the young-history filter (issue 13): an a-trous level (Dammertz et al. 2010, SVGF's
// edge-stopping: Schied et al. 2017) over the temporal RNLM's new history, run only where that
// history is short (the first frame, after a cut, disocclusions), for rnlm_spatial to read in
// its place. Oracle: mgl_gi/oracle/rnlm_young.py.
//
// For a pixel whose history holds n < 1 + u_young_frames frames (diffuse length), its lobes become
//   y'_i = (y_i + a sum_j h(j) w(i,j) y_j) / (1 + a sum_j h(j) w(i,j)),
// over the 5 x 5 window with taps u_step pixels apart (h: the B3 spline's 1/16, 1/4, 3/8 over
// its centre's 3/8, per axis: 1/6, 2/3, 1), a = 1 - (n - 1) / u_young_frames (1 on the first
// frame, handing over to the history), and
//   w = exp(-plane^2) max(n_i.n_j, 0)^16 exp(-|l_i - l_j| / (sigma_l sqrt(v_i) + eps)),
// plane the plane distance in u_plane_sigma pixel footprints, l the lobe's luminance and v its
// per-pixel variance: on the first level the guide's block mean of the estimate's variance
// (rnlm_guide's variance of the block mean times the 3x3's nine: SVGF's prefiltered variance),
// on later ones the previous level's sum w^2 v_j / (sum w)^2 (its .a; FROM_LEVEL). Specular:
// the same object, w scaled by roughness / rough_ref (a mirror is not filtered). Elsewhere (a
// long history, the sky) y' = y: the loop over the taps runs 0 times (llvmpipe leaves a loop
// once no lane is in it, so a long history costs the centre's fetches and the outputs). Not fed
// back: the recursion's state stays unfiltered (a still view keeps converging).
#include "lib/screen.glsl"
#include "lib/gbuffer.glsl"
#include "lib/outputs.glsl"

const float EPS_L = 1e-4;

uniform sampler2D u_src_diffuse;     // history_diffuse (a: history length), or the previous level's (a: variance)
uniform sampler2D u_src_specular;
#ifdef FROM_LEVEL
uniform sampler2D u_history_diffuse;    // a: the history length
uniform sampler2D u_history_specular;
#endif
uniform sampler2D u_history_geometry;   // octahedral normal, view depth, object id
uniform sampler2D u_rnlm_guide;

OUTPUT(rgba32f, dst_diffuse)
OUTPUT(rgba32f, dst_specular)

uniform float u_young_frames;   // histories shorter than 1 + this are filtered, fading with their length
uniform float u_sigma_l;        // luminance edge-stopping, in the pixel's noise sigmas
uniform float u_plane_sigma;    // plane distance scale, pixel footprints
uniform float u_rough_ref;      // roughness at which the specular gets the full filter
uniform int u_step;             // the a-trous step, pixels
// FROM_LEVEL: the source is a previous level's output (a: its variance), else the history (the
// guide's variance); LAST: the last level (a: the history length), else a: the result's variance.

void shade(ivec2 pixel) {
    vec4 hd = texelFetch(u_src_diffuse, pixel, 0), hs = texelFetch(u_src_specular, pixel, 0);
    vec4 g0 = texelFetch(u_history_geometry, pixel, 0);
#ifdef FROM_LEVEL
    vec2 lens = vec2(texelFetch(u_history_diffuse, pixel, 0).a, texelFetch(u_history_specular, pixel, 0).a);
#else
    vec2 lens = vec2(hd.a, hs.a);
#endif
    float n_len = lens.x;
    bool young = g0.w >= 0.0 && n_len < 1.0 + u_young_frames;
    vec3 sum_d = hd.rgb, sum_s = hs.rgb;
    float w_d = 1.0, w_s = 1.0;
    // The per-pixel variance of each lobe's luminance: the guide's block mean of the estimate's
    // variance (its variance of the mean times nine), or what the previous level left in .a.
    // A single level (the history in, LAST) needs it for its young pixels only.
#ifdef FROM_LEVEL
    vec2 vi = vec2(hd.a, hs.a);
#elif !defined(LAST)
    vec2 vi = 9.0 * texelFetch(u_rnlm_guide, pixel, 0).yw;
#else
    vec2 vi = vec2(0.0);
#endif
    vec2 v_sum = vi;          // sum w^2 v_j (the centre's weight 1)
    // 0 trips for a long history or the sky: the taps cost nothing there.
    for (int it = 0; it < (young ? 1 : 0); ++it) {
        float a = clamp(1.0 - (n_len - 1.0) / u_young_frames, 0.0, 1.0);
#if defined(LAST) && !defined(FROM_LEVEL)
        vi = 9.0 * texelFetch(u_rnlm_guide, pixel, 0).yw;
#endif
        vec3 n = oct_decode(g0.xy);
        vec3 p = u_cam_pos + g0.z * u_depth_unit * camera_plane_ray(film_point(pixel));
        float inv_plane = 1.0 / (u_plane_sigma * pixel_footprint(view_depth(p)));
        float li_d = luminance(hd.rgb), li_s = luminance(hs.rgb);
        vec2 inv_sl = 1.0 / (u_sigma_l * sqrt(max(vi, 0.0)) + EPS_L);
        float spec = a * clamp(gbuffer_material(pixel).x / u_rough_ref, 0.0, 1.0);
        for (int dy = -2; dy <= 2; ++dy)
            for (int dx = -2; dx <= 2; ++dx) {
                if (dx == 0 && dy == 0) continue;
                ivec2 q0 = pixel + u_step * ivec2(dx, dy);
                ivec2 q = clamp(q0, ivec2(0), u_size - 1);
                vec4 gq = texelFetch(u_history_geometry, q, 0);
                vec3 pq = u_cam_pos + gq.z * u_depth_unit * camera_plane_ray(film_point(q));
                float plane = dot(n, pq - p) * inv_plane;
                float gn = normal_weight(dot(n, oct_decode(gq.xy)), 16.0);
                bool ok = on_screen(q0) && gq.w >= 0.0 && gn > 0.0;
                float hx = (dx == 0 ? 1.0 : (abs(dx) == 1 ? 2.0 / 3.0 : 1.0 / 6.0));
                float hy = (dy == 0 ? 1.0 : (abs(dy) == 1 ? 2.0 / 3.0 : 1.0 / 6.0));
                float g = ok ? hx * hy * gn * exp(-plane * plane) : 0.0;
                vec4 sd = texelFetch(u_src_diffuse, q, 0), ss = texelFetch(u_src_specular, q, 0);
                vec3 vd = sd.rgb, vs = ss.rgb;
#ifdef FROM_LEVEL
                vec2 vj = vec2(sd.a, ss.a);
#else
                vec2 vj = 9.0 * texelFetch(u_rnlm_guide, q, 0).yw;
#endif
                float wd = a * g * exp(-abs(li_d - luminance(vd)) * inv_sl.x);
                float ws = abs(gq.w - g0.w) <= 0.5 ? spec * g * exp(-abs(li_s - luminance(vs)) * inv_sl.y) : 0.0;
                sum_d += wd * vd; w_d += wd;
                sum_s += ws * vs; w_s += ws;
                v_sum += vec2(wd * wd, ws * ws) * vj;
            }
    }
#ifdef LAST
    vec2 alpha = lens;
#else
    vec2 alpha = v_sum / vec2(w_d * w_d, w_s * w_s);
#endif
    STORE(dst_diffuse, pixel, vec4(sum_d / w_d, alpha.x));
    STORE(dst_specular, pixel, vec4(sum_s / w_s, alpha.y));
}

#include "lib/entry.glsl"

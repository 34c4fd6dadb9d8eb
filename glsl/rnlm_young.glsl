// Stage 3a, the young-history filter (issue 13): a-trous levels (Dammertz et al. 2010; SVGF's
// cascade, Schied et al. 2017) over the temporal RNLM's new history where it is short, for
// rnlm_spatial to read in its place. Oracle: mgl_gi/oracle/rnlm_young.py. The pass runs only on
// the frames whose history is short everywhere (passes/rnlm_young.py `cold`: frame 0, a reset,
// a camera cut); within them, per pixel:
//
// For a pixel whose history holds n < 1 + u_young_frames frames (the diffuse lobe's length), each
// lobe becomes
//   y'_i = (y_i + a sum_j h(j) w(i,j) y_j) / (1 + a sum_j h(j) w(i,j)),
// over the 5 x 5 window with taps u_step pixels apart (h: the B3 spline's 1/16, 1/4, 3/8 over
// its centre's 3/8, per axis: 1/6, 2/3, 1), a = 1 - (n - 1) / u_young_frames (1 on the first
// frame of a history, handing over to it), and
//   w = exp(-plane^2) max(n_i.n_j, 0)^16 exp(-|u_i - u_j| / (sigma_l sqrt(v_i + v_j) + eps)),
// plane the plane distance in u_plane_sigma pixel footprints, u the lobe's 3x3 block mean of
// the history's luminance and v that mean's variance (rnlm_guide). The edge-stopping compares
// block means, not the pixels' own values: at 1 spp a pixel's value is mostly noise, and
// stopping on it kept neighbours whose noise resembled the centre's (blotches, which FLIP sees:
// cornell_sphere_light's FLIP 0.0582 -> 0.0590 with the pixels' luminance and SVGF's sigma, ->
// 0.0582 with the block means; tools/compare_error.py's protocol). Specular: the same object,
// w scaled by roughness / rough_ref (a mirror is not filtered). Elsewhere (a longer history, the
// sky) y' = y: the loop over the taps runs 0 times (llvmpipe leaves a loop once no lane is in
// it). Not fed back: the recursion's state stays unfiltered (a still view keeps converging).
#include "lib/screen.glsl"
#include "lib/gbuffer.glsl"
#include "lib/outputs.glsl"

const float EPS_L = 1e-4;

uniform sampler2D u_src_diffuse;     // history_diffuse or the previous level's (a: the history length)
uniform sampler2D u_src_specular;
uniform sampler2D u_history_geometry;   // octahedral normal, view depth, object id
uniform sampler2D u_rnlm_guide;         // block means of the history's luminance, their variance (d, var, s, var)

OUTPUT(rgba32f, dst_diffuse)
OUTPUT(rgba32f, dst_specular)

uniform float u_young_frames;   // histories shorter than 1 + this are filtered, fading with their length
uniform float u_sigma_l;        // edge-stopping on the block means, in their noise sigmas
uniform float u_plane_sigma;    // plane distance scale, pixel footprints
uniform float u_rough_ref;      // roughness at which the specular gets the full filter
uniform int u_step;             // the a-trous step, pixels

// The B3 spline's weight at offset d (0, 1, 2) over its centre's.
float b3(int d) { return d == 0 ? 1.0 : (d == 1 ? 2.0 / 3.0 : 1.0 / 6.0); }

void shade(ivec2 pixel) {
    vec4 hd = texelFetch(u_src_diffuse, pixel, 0), hs = texelFetch(u_src_specular, pixel, 0);
    vec4 g0 = texelFetch(u_history_geometry, pixel, 0);
    float n_len = hd.a;
    bool young = g0.w >= 0.0 && n_len < 1.0 + u_young_frames;
    vec3 sum_d = hd.rgb, sum_s = hs.rgb;
    float w_d = 1.0, w_s = 1.0;
    // 0 trips for a longer history or the sky: the taps cost nothing there.
    for (int it = 0; it < (young ? 1 : 0); ++it) {
        float a = clamp(1.0 - (n_len - 1.0) / u_young_frames, 0.0, 1.0);
        vec3 n = oct_decode(g0.xy);
        vec3 p = u_cam_pos + g0.z * u_depth_unit * camera_plane_ray(film_point(pixel));
        float inv_plane = 1.0 / (u_plane_sigma * pixel_footprint(view_depth(p)));
        vec4 gi = texelFetch(u_rnlm_guide, pixel, 0);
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
                float g = ok ? b3(abs(dx)) * b3(abs(dy)) * gn * exp(-plane * plane) : 0.0;
                vec4 gj = texelFetch(u_rnlm_guide, q, 0);
                vec2 inv_sl = 1.0 / (u_sigma_l * sqrt(max(gi.yw + gj.yw, 0.0)) + EPS_L);
                float wd = a * g * exp(-abs(gi.x - gj.x) * inv_sl.x);
                float ws = abs(gq.w - g0.w) <= 0.5 ? spec * g * exp(-abs(gi.z - gj.z) * inv_sl.y) : 0.0;
                sum_d += wd * texelFetch(u_src_diffuse, q, 0).rgb;
                sum_s += ws * texelFetch(u_src_specular, q, 0).rgb;
                w_d += wd;
                w_s += ws;
            }
    }
    STORE(dst_diffuse, pixel, vec4(sum_d / w_d, hd.a));
    STORE(dst_specular, pixel, vec4(sum_s / w_s, hs.a));
}

#include "lib/entry.glsl"

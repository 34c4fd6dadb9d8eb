// SVGF stage 3, one edge-avoiding a-trous wavelet iteration (Schied et al. 2017, sec. 4.3;
// Dammertz et al. 2010; Falcor SVGFAtrous). Run u_iterations times with step 2^i.
// A 5x5 B3-spline kernel (1, 2/3, 1/6 per axis) with the taps u_step pixels apart, weighted by
//   w_z = exp(-|z_p - z_q| / (sigma_z |grad z(p) . (p - q)| + eps z_p))
//   w_n = max(0, n_p . n_q)^sigma_n
//   w_l = exp(-|l_p - l_q| / (sigma_l sqrt(g3x3(Var(l_p))) + eps))
// (Var prefiltered by a 3x3 Gaussian); colour is normalised by sum w, variance by (sum w)^2.
// The output of iteration `feedback_tap` is also written to the colour history (WRITE_HISTORY).
// Oracle: mgl_gi/oracle/svgf_atrous.py.
#include "lib/svgf.glsl"
#include "lib/gbuffer.glsl"
#include "lib/outputs.glsl"

uniform sampler2D u_src_diffuse;      // rgb colour, a variance (a ping-pong buffer)
uniform sampler2D u_src_specular;
uniform sampler2D u_svgf_depth_grad;

uniform int u_step;                   // 1, 2, 4, 8, 16
uniform float u_sigma_z;
uniform float u_sigma_n;
uniform float u_sigma_l;

OUTPUT(RADIANCE_FORMAT, dst_diffuse)
#ifdef WRITE_HISTORY
OUTPUT(RADIANCE_FORMAT, svgf_history_diffuse)
#endif
#ifdef HAS_SPECULAR
OUTPUT(RADIANCE_FORMAT, dst_specular)
#ifdef WRITE_HISTORY
OUTPUT(RADIANCE_FORMAT, svgf_history_specular)
#endif
#endif

bool usable(ivec2 q) {
    return all(greaterThanEqual(q, ivec2(0))) && all(lessThan(q, u_size)) && gbuffer_object_id(q) >= 0.0;
}

// The variance of the centre, blurred by a 3x3 Gaussian (1/4, 1/8, 1/16) over usable pixels.
vec2 centre_variance(ivec2 pixel) {
    vec2 sum = vec2(0.0);
    float wsum = 0.0;
    for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
            ivec2 q = pixel + ivec2(dx, dy);
            if (!usable(q)) continue;
            float k = (dx == 0 ? 0.5 : 0.25) * (dy == 0 ? 0.5 : 0.25);
            sum.x += k * texelFetch(u_src_diffuse, q, 0).a;
#ifdef HAS_SPECULAR
            sum.y += k * texelFetch(u_src_specular, q, 0).a;
#endif
            wsum += k;
        }
    return sum / wsum;
}

void store(ivec2 pixel, vec4 d, vec4 s) {
    STORE(dst_diffuse, pixel, d);
#ifdef WRITE_HISTORY
    STORE(svgf_history_diffuse, pixel, d);
#endif
#ifdef HAS_SPECULAR
    STORE(dst_specular, pixel, s);
#ifdef WRITE_HISTORY
    STORE(svgf_history_specular, pixel, s);
#endif
#endif
}

void shade(ivec2 pixel) {
    vec4 cd = texelFetch(u_src_diffuse, pixel, 0);
#ifdef HAS_SPECULAR
    vec4 cs = texelFetch(u_src_specular, pixel, 0);
#else
    vec4 cs = vec4(0.0);
#endif
    if (gbuffer_object_id(pixel) < 0.0) {   // the sky is not filtered
        store(pixel, cd, cs);
        return;
    }
    const float kernel[3] = float[3](1.0, 2.0 / 3.0, 1.0 / 6.0);
    float z = gbuffer_depth(pixel);
    vec3 n = gbuffer_normal4(pixel).xyz;
    vec2 grad = texelFetch(u_svgf_depth_grad, pixel, 0).xy;
    vec2 var = centre_variance(pixel);
    vec2 phi_l = u_sigma_l * sqrt(max(var, vec2(0.0)) + SVGF_VARIANCE_EPS);
    float ld = luminance(cd.rgb), ls = luminance(cs.rgb);
    float wsum_d = 1.0, wsum_s = 1.0;
    vec4 sum_d = cd, sum_s = cs;      // the centre, with weight 1
    for (int dy = -2; dy <= 2; ++dy)
        for (int dx = -2; dx <= 2; ++dx) {
            if (dx == 0 && dy == 0) continue;
            ivec2 q = pixel + u_step * ivec2(dx, dy);
            if (!usable(q)) continue;
            float h = kernel[abs(dx)] * kernel[abs(dy)];
            float zq = gbuffer_depth(q);
            vec3 nq = gbuffer_normal4(q).xyz;
            float phi_z = svgf_phi_depth(u_sigma_z, grad, vec2(u_step * ivec2(dx, dy)), z);
            vec4 dq = texelFetch(u_src_diffuse, q, 0);
            float wd = h * svgf_weight(z, zq, phi_z, n, nq, u_sigma_n, ld, luminance(dq.rgb), phi_l.x);
            wsum_d += wd;
            sum_d += vec4(wd, wd, wd, wd * wd) * dq;
#ifdef HAS_SPECULAR
            vec4 sq = texelFetch(u_src_specular, q, 0);
            float ws = h * svgf_weight(z, zq, phi_z, n, nq, u_sigma_n, ls, luminance(sq.rgb), phi_l.y);
            wsum_s += ws;
            sum_s += vec4(ws, ws, ws, ws * ws) * sq;
#endif
        }
    store(pixel, sum_d / vec4(wsum_d, wsum_d, wsum_d, wsum_d * wsum_d),
          sum_s / vec4(wsum_s, wsum_s, wsum_s, wsum_s * wsum_s));
}

#include "lib/entry.glsl"

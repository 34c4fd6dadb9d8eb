// SVGF stage 2, variance estimation (Schied et al. 2017, sec. 4.2; Falcor SVGFFilterMoments).
// Where the temporal history is shorter than u_min_history frames the temporal variance is
// unreliable: estimate it (and the colour) spatially instead, from the moments of a 7x7
// neighbourhood weighted by the edge-stopping functions (luminance with phi = sigma_l, no
// variance yet), boosted by u_min_history / history length for the first frames.
// Elsewhere the temporal estimate passes through.
// Oracle: mgl_gi/oracle/svgf_variance.py.
#include "lib/svgf.glsl"
#include "lib/gbuffer.glsl"
#include "lib/outputs.glsl"

uniform sampler2D u_svgf_diffuse;
uniform sampler2D u_svgf_specular;
uniform sampler2D u_svgf_moments;
uniform sampler2D u_svgf_history_len;
uniform sampler2D u_svgf_depth_grad;

uniform float u_min_history;       // 4 in the paper
uniform int u_radius;              // 3: a 7x7 neighbourhood
uniform float u_sigma_z;
uniform float u_sigma_n;
uniform float u_sigma_l;

OUTPUT(RADIANCE_FORMAT, svgf_diffuse_b)
#ifdef HAS_SPECULAR
OUTPUT(RADIANCE_FORMAT, svgf_specular_b)
#endif

void shade(ivec2 pixel) {
    vec4 cd = texelFetch(u_svgf_diffuse, pixel, 0);
#ifdef HAS_SPECULAR
    vec4 cs = texelFetch(u_svgf_specular, pixel, 0);
#endif
    float len = texelFetch(u_svgf_history_len, pixel, 0).r;
    if (gbuffer_object_id(pixel) < 0.0 || len >= u_min_history) {
        STORE(svgf_diffuse_b, pixel, cd);
#ifdef HAS_SPECULAR
        STORE(svgf_specular_b, pixel, cs);
#endif
        return;
    }
    float z = gbuffer_depth(pixel);
    vec3 n = gbuffer_normal4(pixel).xyz;
    vec2 grad = texelFetch(u_svgf_depth_grad, pixel, 0).xy;
    float ld = luminance(cd.rgb);
    vec3 sum_d = vec3(0.0);
    vec2 mom_d = vec2(0.0);
    float wsum_d = 0.0;
#ifdef HAS_SPECULAR
    float ls = luminance(cs.rgb);
    vec3 sum_s = vec3(0.0);
    vec2 mom_s = vec2(0.0);
    float wsum_s = 0.0;
#endif
    for (int dy = -u_radius; dy <= u_radius; ++dy)
        for (int dx = -u_radius; dx <= u_radius; ++dx) {
            ivec2 q = pixel + ivec2(dx, dy);
            if (any(lessThan(q, ivec2(0))) || any(greaterThanEqual(q, u_size))) continue;
            if (gbuffer_object_id(q) < 0.0) continue;
            float zq = gbuffer_depth(q);
            vec3 nq = gbuffer_normal4(q).xyz;
            float phi_z = svgf_phi_depth(u_sigma_z, grad, vec2(dx, dy), z);
            vec4 mq = texelFetch(u_svgf_moments, q, 0);
            vec3 dq = texelFetch(u_svgf_diffuse, q, 0).rgb;
            float w = svgf_weight(z, zq, phi_z, n, nq, u_sigma_n, ld, luminance(dq), u_sigma_l);
            sum_d += w * dq; mom_d += w * mq.xy; wsum_d += w;
#ifdef HAS_SPECULAR
            vec3 sq = texelFetch(u_svgf_specular, q, 0).rgb;
            float ws = svgf_weight(z, zq, phi_z, n, nq, u_sigma_n, ls, luminance(sq), u_sigma_l);
            sum_s += ws * sq; mom_s += ws * mq.zw; wsum_s += ws;
#endif
        }
    float boost = u_min_history / max(len, 1.0);
    wsum_d = max(wsum_d, 1e-6);
    sum_d /= wsum_d; mom_d /= wsum_d;
    STORE(svgf_diffuse_b, pixel, vec4(sum_d, svgf_sanitize((mom_d.y - mom_d.x * mom_d.x) * boost)));
#ifdef HAS_SPECULAR
    wsum_s = max(wsum_s, 1e-6);
    sum_s /= wsum_s; mom_s /= wsum_s;
    STORE(svgf_specular_b, pixel, vec4(sum_s, svgf_sanitize((mom_s.y - mom_s.x * mom_s.x) * boost)));
#endif
}

#include "lib/entry.glsl"

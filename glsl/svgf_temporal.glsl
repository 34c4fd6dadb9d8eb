// SVGF stage 1, temporal accumulation (Schied et al. 2017, sec. 4.1; Falcor SVGFReproject).
// For the demodulated `diffuse` and `specular` buffers at once:
//   - reproject the pixel with `motion` into the previous frame; a bilinear tap is valid when
//     it is on screen, on the same object, at a similar depth and with a similar normal; when
//     none is, a 3x3 box of valid taps around the nearest previous pixel is tried;
//   - integrate colour and the first two moments of its luminance with an exponential
//     moving average: alpha = max(u_alpha, 1 / history length), 1 when there is no history;
//   - store the variance max(0, m2 - m1^2) in the colour's alpha.
// The colour history is the first a-trous iteration's output (written by svgf_atrous).
// Also writes this frame's packed G-buffer (read as the previous one next frame) and the
// screen-space depth gradient the edge-stopping functions use.
// Oracle: mgl_gi/oracle/svgf_temporal.py.
#include "lib/svgf.glsl"
#include "lib/gbuffer.glsl"
#include "lib/outputs.glsl"

uniform sampler2D u_diffuse;
uniform sampler2D u_specular;
uniform sampler2D u_svgf_history_diffuse_prev;
uniform sampler2D u_svgf_history_specular_prev;
uniform sampler2D u_svgf_moments_prev;
uniform sampler2D u_svgf_history_len_prev;
uniform sampler2D u_svgf_gbuffer_prev;

uniform int u_has_history;         // 0 on the first frame, or after a jump in frames
uniform float u_alpha;             // colour: 0.2 in the paper
uniform float u_moments_alpha;     // moments: 0.2
uniform float u_max_history;       // history length cap (32 in Falcor)
uniform float u_depth_tolerance;   // |z_prev - z| <= tol (|dz/dx| + |dz/dy| + 0.01 z)
uniform float u_normal_tolerance;  // n_prev . n >= this

OUTPUT(RADIANCE_FORMAT, svgf_diffuse)
#ifdef HAS_SPECULAR
OUTPUT(RADIANCE_FORMAT, svgf_specular)
#endif
OUTPUT(rgba32f, svgf_moments)
OUTPUT(r32f, svgf_history_len)
OUTPUT(rgba32f, svgf_gbuffer)
OUTPUT(rg32f, svgf_depth_grad)

bool inside(ivec2 q) { return all(greaterThanEqual(q, ivec2(0))) && all(lessThan(q, u_size)); }

// The smaller of the forward and backward depth differences along one axis (the one on
// the same surface, at a silhouette); sky and off-screen neighbours are skipped.
float depth_slope(ivec2 pixel, ivec2 axis, float z) {
    float best = 0.0;
    bool found = false;
    for (int s = 1; s >= -1; s -= 2) {
        ivec2 q = pixel + s * axis;
        if (!inside(q) || gbuffer_object_id(q) < 0.0) continue;
        float d = float(s) * (gbuffer_depth(q) - z);
        if (!found || abs(d) < abs(best)) { best = d; found = true; }
    }
    return best;
}

bool tap_valid(ivec2 q, float id, float z, float z_tol, vec3 n) {
    if (!inside(q)) return false;
    vec4 g = texelFetch(u_svgf_gbuffer_prev, q, 0);
    return g.w == id && abs(g.z - z) <= z_tol && dot(oct_decode(g.xy), n) >= u_normal_tolerance;
}

void shade(ivec2 pixel) {
    float id = gbuffer_object_id(pixel);
    if (id < 0.0) {                    // the sky: nothing to filter, no history
        STORE(svgf_diffuse, pixel, vec4(0.0));
#ifdef HAS_SPECULAR
        STORE(svgf_specular, pixel, vec4(0.0));
#endif
        STORE(svgf_moments, pixel, vec4(0.0));
        STORE(svgf_history_len, pixel, vec4(0.0));
        STORE(svgf_gbuffer, pixel, vec4(0.0, 0.0, 0.0, -1.0));
        STORE(svgf_depth_grad, pixel, vec4(0.0));
        return;
    }
    float z = gbuffer_depth(pixel);
    vec3 n = gbuffer_normal4(pixel).xyz;
    vec2 grad = vec2(depth_slope(pixel, ivec2(1, 0), z), depth_slope(pixel, ivec2(0, 1), z));
    vec3 cd = svgf_sanitize(texelFetch(u_diffuse, pixel, 0).rgb);
#ifdef HAS_SPECULAR
    vec3 cs = svgf_sanitize(texelFetch(u_specular, pixel, 0).rgb);
#else
    vec3 cs = vec3(0.0);
#endif

    vec3 prev_d = vec3(0.0), prev_s = vec3(0.0);
    vec4 prev_m = vec4(0.0);
    float prev_len = 0.0;
    bool success = false;
    if (u_has_history != 0) {
        vec2 motion = gbuffer_motion(pixel);
        float z_tol = u_depth_tolerance * (abs(grad.x) + abs(grad.y) + 0.01 * z);
        // Previous position of the pixel centre, in pixels; -0.5: texel centres for bilinear taps.
        vec2 pos = vec2(pixel) - motion;
        if (all_finite(vec3(pos, 0.0)) && all(lessThan(abs(pos), vec2(1e7)))) {
            ivec2 base = ivec2(floor(pos));
            vec2 f = pos - vec2(base);
            float w[4] = float[4]((1.0 - f.x) * (1.0 - f.y), f.x * (1.0 - f.y), (1.0 - f.x) * f.y, f.x * f.y);
            ivec2 offs[4] = ivec2[4](ivec2(0, 0), ivec2(1, 0), ivec2(0, 1), ivec2(1, 1));
            float sumw = 0.0;
            for (int i = 0; i < 4; ++i) {
                ivec2 q = base + offs[i];
                if (!tap_valid(q, id, z, z_tol, n)) continue;
                prev_d += w[i] * texelFetch(u_svgf_history_diffuse_prev, q, 0).rgb;
                prev_s += w[i] * texelFetch(u_svgf_history_specular_prev, q, 0).rgb;
                prev_m += w[i] * texelFetch(u_svgf_moments_prev, q, 0);
                prev_len += w[i] * texelFetch(u_svgf_history_len_prev, q, 0).r;
                sumw += w[i];
            }
            success = sumw >= 0.01;
            if (success) {
                prev_d /= sumw; prev_s /= sumw; prev_m /= sumw; prev_len /= sumw;
            } else {
                // No usable bilinear tap: the valid ones of a 3x3 box around the nearest pixel.
                prev_d = vec3(0.0); prev_s = vec3(0.0); prev_m = vec4(0.0); prev_len = 0.0;
                ivec2 centre = ivec2(floor(pos + 0.5));
                float count = 0.0;
                for (int dy = -1; dy <= 1; ++dy)
                    for (int dx = -1; dx <= 1; ++dx) {
                        ivec2 q = centre + ivec2(dx, dy);
                        if (!tap_valid(q, id, z, z_tol, n)) continue;
                        prev_d += texelFetch(u_svgf_history_diffuse_prev, q, 0).rgb;
                        prev_s += texelFetch(u_svgf_history_specular_prev, q, 0).rgb;
                        prev_m += texelFetch(u_svgf_moments_prev, q, 0);
                        prev_len += texelFetch(u_svgf_history_len_prev, q, 0).r;
                        count += 1.0;
                    }
                success = count > 0.0;
                if (success) { prev_d /= count; prev_s /= count; prev_m /= count; prev_len /= count; }
            }
        }
    }
    float len = success ? min(u_max_history, prev_len + 1.0) : 1.0;
    float a = success ? max(u_alpha, 1.0 / len) : 1.0;
    float am = success ? max(u_moments_alpha, 1.0 / len) : 1.0;
    float ld = luminance(cd), ls = luminance(cs);
    vec4 m = mix(prev_m, vec4(ld, ld * ld, ls, ls * ls), am);
    vec3 od = mix(prev_d, cd, a);
    vec3 os = mix(prev_s, cs, a);

    STORE(svgf_diffuse, pixel, vec4(od, svgf_sanitize(m.y - m.x * m.x)));
#ifdef HAS_SPECULAR
    STORE(svgf_specular, pixel, vec4(os, svgf_sanitize(m.w - m.z * m.z)));
#endif
    STORE(svgf_moments, pixel, m);
    STORE(svgf_history_len, pixel, vec4(len));
    STORE(svgf_gbuffer, pixel, vec4(oct_encode(n), z, id));
    STORE(svgf_depth_grad, pixel, vec4(grad, 0.0, 0.0));
}

#include "lib/entry.glsl"

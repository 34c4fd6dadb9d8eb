// Helpers shared by the SVGF stages (svgf_temporal, svgf_variance, svgf_atrous), after
// Schied et al. 2017, "Spatiotemporal Variance-Guided Filtering", and Falcor's SVGFPass.
// The NumPy twins are in mgl_gi/oracle/svgf_common.py: keep both in step.
#include "lib/common.glsl"

// Colour and variance are clamped to this before they enter the filter: a firefly of
// 1e30 must not become an infinite moment (its square) or overflow an rgba16f buffer.
const float SVGF_MAX_VALUE = 6.0e4;
// The depth test allows |z_p - z_q| of sigma_z |grad z . (p - q)| plus this fraction of z:
// relative, so a scene at 1e-3 or 1e5 metres is filtered the same way.
const float SVGF_DEPTH_EPS = 1e-3;
const float SVGF_VARIANCE_EPS = 1e-10;

vec3 svgf_sanitize(vec3 c) { return all_finite(c) ? clamp(c, vec3(0.0), vec3(SVGF_MAX_VALUE)) : vec3(0.0); }
float svgf_sanitize(float v) { return (isnan(v) || isinf(v)) ? 0.0 : clamp(v, 0.0, SVGF_MAX_VALUE); }

// The edge-stopping weight of eq. (3)-(5) of the paper, in Falcor's combined form:
// w = exp(-|l_p - l_q| / phi_l - |z_p - z_q| / phi_z) * max(0, n_p . n_q)^sigma_n.
float svgf_weight(float z_p, float z_q, float phi_z, vec3 n_p, vec3 n_q, float sigma_n,
                  float l_p, float l_q, float phi_l) {
    float wn = pow(clamp(dot(n_p, n_q), 0.0, 1.0), sigma_n);
    float wz = abs(z_p - z_q) / phi_z;
    float wl = abs(l_p - l_q) / phi_l;
    return exp(-wl - wz) * wn;
}

// phi_z of the paper: sigma_z |grad z(p) . (p - q)| + eps z(p), for an offset in pixels.
float svgf_phi_depth(float sigma_z, vec2 grad, vec2 offset, float z_p) {
    return sigma_z * abs(dot(grad, offset)) + SVGF_DEPTH_EPS * z_p;
}

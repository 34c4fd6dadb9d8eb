// Constants and small helpers every stage uses.
const float PI = 3.14159265358979323846;
const float INF = 1e30;

uniform ivec2 u_size;          // image size in pixels (set by the dispatcher)

float luminance(vec3 c) { return dot(c, vec3(0.2126, 0.7152, 0.0722)); }
float max3(vec3 v) { return max(v.x, max(v.y, v.z)); }
bool all_finite(vec3 v) { return !any(isnan(v)) && !any(isinf(v)); }

// Octahedral normal encoding (Cigolle et al. 2014): a unit vector in two floats (SVGF's and
// the temporal RNLM's stored normals; oracles: svgf_common.oct_encode / oct_decode).
vec2 oct_wrap(vec2 v) {
    return (1.0 - abs(v.yx)) * vec2(v.x >= 0.0 ? 1.0 : -1.0, v.y >= 0.0 ? 1.0 : -1.0);
}
vec2 oct_encode(vec3 n) {
    n /= max(abs(n.x) + abs(n.y) + abs(n.z), 1e-20);
    return n.z >= 0.0 ? n.xy : oct_wrap(n.xy);
}
// The decoded direction before its normalisation (for tests that need only its direction
// against a cone: n.m >= c |n| |m| without the square root).
vec3 oct_decode_unnormalized(vec2 e) {
    vec3 n = vec3(e, 1.0 - abs(e.x) - abs(e.y));
    n.xy = n.z < 0.0 ? oct_wrap(n.xy) : n.xy;
    return n;
}
vec3 oct_decode(vec2 e) { return normalize(oct_decode_unnormalized(e)); }

// Orthonormal basis around a unit vector (Duff et al. 2017, "Building an
// Orthonormal Basis, Revisited"). The oracle uses the very same formula: the
// sampled directions, and so the per-pixel comparison, depend on it.
void make_basis(vec3 n, out vec3 t, out vec3 b) {
    float s = n.z >= 0.0 ? 1.0 : -1.0;
    float a = -1.0 / (s + n.z);
    float c = n.x * n.y * a;
    t = vec3(1.0 + s * n.x * n.x * a, s * c, -s * n.x);
    b = vec3(c, s + n.y * n.y * a, -n.y);
}

// Image format of the radiance and filter buffers: rgba16f when the pipeline runs
// with precision="half" (mgl_gi/buffers.py, BufferPool.format_defines), else rgba32f.
#ifndef RADIANCE_FORMAT
#define RADIANCE_FORMAT rgba32f
#endif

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

// v rounded to the nearest half float (ties to even), as float32 values that any conversion to
// half floats keeps exactly: what a half-float history is written through. llvmpipe converts
// by truncation toward zero (measured: 98% of values land below), which biased a running mean
// stored in half floats by half an ulp every frame (a static view lost 3% of its light in 256
// frames); a GPU rounds to nearest. Normal halves keep 11 significant bits; below 2^-14 the
// step stays 2^-24 (subnormals); beyond 65504 the value is clamped; NaN and Inf pass through.
// On the bits (normal halves: the float32 mantissa's low 13 bits rounded off, ties to even, a
// carry moving into the exponent; below 2^-14: a multiple of 2^-24, exact in float32): bit for
// bit what frexp / ldexp / roundEven gave (checked on 8M values, ties included, and against
// NumPy's float16), at a fraction of the cost (those 20 a pixel were 8% of rnlm_temporal at 720p).
float half_round(float x) {
    uint u = floatBitsToUint(x);
    float r = uintBitsToFloat((u + 0x0FFFu + ((u >> 13) & 1u)) & 0xFFFFE000u);
    r = (u & 0x7FFFFFFFu) < 0x38800000u ? roundEven(x * 16777216.0) * (1.0 / 16777216.0) : r;
    return (isnan(x) || isinf(x)) ? x : clamp(r, -65504.0, 65504.0);
}
vec3 half_round(vec3 v) { return vec3(half_round(v.x), half_round(v.y), half_round(v.z)); }
vec4 half_round(vec4 v) { return vec4(half_round(v.x), half_round(v.y), half_round(v.z), half_round(v.w)); }

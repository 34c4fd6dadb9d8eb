// Half floats packed two a channel into rgba32ui texels (the first in the low 16 bits;
// mgl_gi/buffers.py pack_halves, their NumPy twin), so that one fetch gives what two rgba16f
// textures held: the values are half floats already (stored rounded to nearest, lib/
// common.glsl half_round), so packing and unpacking them are exact.
//
// The conversions are bit arithmetic, not packHalf2x16 / unpackHalf2x16: on llvmpipe the
// built-ins made rnlm_spatial (its taps' unpacking) 1.09x slower at 720p, the same bits out
// (tools/probe_pass_variants.py; rnlm_temporal the same either way), and a value that is a
// half already needs no rounding, only its exponent rebiased (127 -> 15) and its mantissa
// shifted (23 -> 10 bits). Subnormal halves (below 2^-14) are multiples of
// 2^-24 and go through an integer conversion, not a float32 denormal (which a flush-to-zero
// mode would lose).
// A finite value above 65504 (never a half_round's) packs to inf, NaN to a NaN.
float half_bits_to_float(uint h) {
    uint sign = (h & 0x8000u) << 16, e = h & 0x7C00u;
    uint normal = ((h & 0x7FFFu) << 13) + (e == 0x7C00u ? 0x70000000u : 0x38000000u);   // inf, NaN: exponent 255
    uint subnormal = floatBitsToUint(float(h & 0x3FFu) * (1.0 / 16777216.0));
    return uintBitsToFloat((e == 0u ? subnormal : normal) | sign);
}
uint float_to_half_bits(float x) {
    uint u = floatBitsToUint(x);
    uint a = u & 0x7FFFFFFFu;
    uint h = a < 0x38800000u ? uint(uintBitsToFloat(a) * 16777216.0) : min((a - 0x38000000u) >> 13, 0x7C00u);
    return (a > 0x7F800000u ? 0x7E00u : h) | ((u >> 16) & 0x8000u);
}
vec2 unpack_half2(uint v) { return vec2(half_bits_to_float(v & 0xFFFFu), half_bits_to_float(v >> 16)); }
uint pack_half2(vec2 v) { return float_to_half_bits(v.x) | (float_to_half_bits(v.y) << 16); }
vec4 unpack_lo(uvec4 t) { return vec4(unpack_half2(t.x), unpack_half2(t.y)); }
vec4 unpack_hi(uvec4 t) { return vec4(unpack_half2(t.z), unpack_half2(t.w)); }
uvec4 pack_halves(vec4 lo, vec4 hi) {
    return uvec4(pack_half2(lo.xy), pack_half2(lo.zw), pack_half2(hi.xy), pack_half2(hi.zw));
}

// history_lobes (the temporal RNLM's state): the diffuse lobe's (e, n) in the low half (x, y),
// the specular lobe's in the high half (z, w).
//
// rnlm_guide's texel (rgba32ui; mgl_gi/buffers.py "guide_geometry", its NumPy twin): two half
// floats a channel, the first in the low 16 bits (pack_halves), this frame's geometry sample
// (history_geometry: octahedral normal, view depth in u_depth_unit, object id) in x, y and the
// guide (rnlm_temporal_guide.glsl: block means of the history's luminance and their variance,
// d, var, s, var) in z, w. One fetch of it gives rnlm_spatial's taps both (four halves each
// were a fetch of their own), and next frame's rnlm_temporal last frame's geometry and guide.
// The geometry's depth carries the contact flag in its sign (rnlm_temporal_guide.glsl): the
// depth is its magnitude, the flag its sign bit (bit 15 of .y, the depth's half).
// The guide's four halves are luminance block means and variances, all >= 0: their sign bits
// carry the pixel's shadow code (lib/shadow.glsl, from the path tracer's diffuse.w) for the
// spatial filters' taps, which fetch this texel anyway (the code's own fetch a tap cost 0.82x
// rnlm_spatial's time at 1280x720): bit 15 of .z whether the light lights the pixel, bits 31
// of .z and 15, 31 of .w its index + 1 (0..7; the path tracer gives codes to lights 0..6 only).
vec4 packed_geometry(uvec4 t) { vec4 g = unpack_lo(t); return vec4(g.xy, abs(g.z), g.w); }
bool packed_contact(uvec4 t) { return (t.y & 0x8000u) != 0u; }
vec4 packed_guide(uvec4 t) { return unpack_hi(uvec4(t.xy, t.zw & 0x7FFF7FFFu)); }
float packed_shadow_code(uvec4 t) {
    uint index = ((t.z >> 31) & 1u) | (((t.w >> 15) & 1u) << 1) | ((t.w >> 31) << 2);
    return (t.z & 0x8000u) != 0u ? float(index) : -float(index);
}
uvec4 pack_guide_geometry(vec4 geometry, vec4 guide, float shadow_code) {
    uvec4 t = pack_halves(geometry, guide);
    uint index = uint(abs(shadow_code));
    t.z |= (shadow_code > 0.0 ? 0x8000u : 0u) | ((index & 1u) << 31);
    t.w |= (((index >> 1) & 1u) << 15) | (((index >> 2) & 1u) << 31);
    return t;
}

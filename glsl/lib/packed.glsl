// Half floats packed two a channel into rgba32ui texels (packHalf2x16: the first in the low 16
// bits; mgl_gi/buffers.py pack_halves, their NumPy twin), so that one fetch gives what two
// rgba16f textures held: the values are half floats already (stored rounded to nearest, lib/
// common.glsl half_round), so packing and unpacking them are exact.
vec4 unpack_lo(uvec4 t) { return vec4(unpackHalf2x16(t.x), unpackHalf2x16(t.y)); }
vec4 unpack_hi(uvec4 t) { return vec4(unpackHalf2x16(t.z), unpackHalf2x16(t.w)); }
uvec4 pack_halves(vec4 lo, vec4 hi) {
    return uvec4(packHalf2x16(lo.xy), packHalf2x16(lo.zw), packHalf2x16(hi.xy), packHalf2x16(hi.zw));
}

// history_lobes (the temporal RNLM's state): the diffuse lobe's (e, n) in the low half (x, y),
// the specular lobe's in the high half (z, w).
//
// rnlm_guide's texel (rgba32ui; mgl_gi/buffers.py "guide_geometry", its NumPy twin): two half
// floats a channel, the first in the low 16 bits (packHalf2x16), this frame's geometry sample
// (history_geometry: octahedral normal, view depth in u_depth_unit, object id) in x, y and the
// guide (rnlm_temporal_guide.glsl: block means of the history's luminance and their variance,
// d, var, s, var) in z, w. One fetch of it gives rnlm_spatial's taps both (four halves each
// were a fetch of their own), and next frame's rnlm_temporal last frame's geometry and guide.
// The geometry's depth carries the contact flag in its sign (rnlm_temporal_guide.glsl): the
// depth is its magnitude, the flag its sign bit (bit 15 of .y, the depth's half).
vec4 packed_geometry(uvec4 t) { vec4 g = unpack_lo(t); return vec4(g.xy, abs(g.z), g.w); }
bool packed_contact(uvec4 t) { return (t.y & 0x8000u) != 0u; }
vec4 packed_guide(uvec4 t) { return unpack_hi(t); }
uvec4 pack_guide_geometry(vec4 geometry, vec4 guide) { return pack_halves(geometry, guide); }

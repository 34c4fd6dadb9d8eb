// rnlm_guide's texel (rgba32ui; mgl_gi/buffers.py "guide_geometry", its NumPy twin): two half
// floats a channel, the first in the low 16 bits (packHalf2x16), this frame's geometry sample
// (history_geometry: octahedral normal, view depth in u_depth_unit, object id) in x, y and the
// guide (rnlm_temporal_guide.glsl: block means of the history's luminance and their variance,
// d, var, s, var) in z, w. One fetch of it gives rnlm_spatial's taps both (four halves each
// were a fetch of their own), and next frame's rnlm_temporal last frame's geometry and guide.
// The values are half floats already (history_geometry's storage, lib/screen.glsl half_round),
// so packing and unpacking them are exact: the same values as two rgba16f textures.
vec4 packed_geometry(uvec4 t) { return vec4(unpackHalf2x16(t.x), unpackHalf2x16(t.y)); }
vec4 packed_guide(uvec4 t) { return vec4(unpackHalf2x16(t.z), unpackHalf2x16(t.w)); }
uvec4 pack_guide_geometry(vec4 geometry, vec4 guide) {
    return uvec4(packHalf2x16(geometry.xy), packHalf2x16(geometry.zw), packHalf2x16(guide.xy), packHalf2x16(guide.zw));
}

// The first vertex's delta-light visibility (glsl/pathtrace.glsl writes it to diffuse.w; its
// oracle twin is mgl_gi/oracle/lib/shadow.py): where NEE at the primary hit sampled a delta
// light (a point light, a sun of angle 0) with index i, i + 1 if that light reaches the point
// and -(i + 1) if it does not (occluded, or the surface faces away from it); 0 where it sampled
// an area light, none, or the pixel sees the sky.
//
// A delta light's visibility at a point is exact, not noisy: one shadow ray gives it. So two
// pixels whose codes are the same light with opposite signs lie on the two sides of that light's
// shadow edge, and their radiance differs by its direct light however alike their noisy block
// means look. The reconstruction's filters (rnlm_temporal's in-frame sum, rnlm_young,
// rnlm_spatial; SHADOW_STOP) give such a neighbour weight 0: at 1 spp their NLM distances, in
// units of the noise, let a tap across a hard shadow's edge keep much of its weight (~0.6 by
// rnlm_spatial's formula for an edge of 60% contrast in a 4-frame history), which averaged the
// lit floor into the shadow (scenes/moving_object.toml: the floor's pixels at edges held 56% of
// the bias^2, too bright). Codes of different lights, or of area lights, say nothing about each
// other and do not stop a tap.
// Codes go to the first MAX_SHADOW_CODE lights of the light table (lib/packed.glsl carries an
// index + 1 of 3 bits with the guide); a sample of a later delta light gets 0, as an area light's.
const int MAX_SHADOW_CODE = 7;

bool across_shadow_edge(float code_a, float code_b) {
    return code_a == -code_b && code_a != 0.0;
}

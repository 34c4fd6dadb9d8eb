// Counter-based random numbers: a hash of (pixel, frame ^ seed, sample, stream).
// pcg4d from Jarzynski & Olano 2020, "Hash Functions for GPU Rendering".
// Being counter-based, any sample can be recomputed alone: the NumPy oracle
// (mgl_gi/oracle/lib/rng.py) draws exactly the same numbers for each pixel.
//
// Streams: 0 = primary jitter; 1 + 2k = light sample at scattering event k;
// 2 + 2k = BSDF sample at scattering event k; 33 + k = the extra light sample at event k
// (alias-table coins: light selection by power, a mesh emitter's triangle), drawn only where
// those are compiled in. 64 streams per sample (k < 16, the most bounces a scene may ask for).
// BLUE_NOISE (the path tracer's sampler "blue_noise"): blue_noise_2d replaces the first BSDF
// sample's direction numbers (stream 2's .y, .z); the protocol is mgl_gi/blue_noise.py's.

uniform uint u_frame;
uniform uint u_seed_hash;      // seed * 0x9E3779B9, computed on the CPU

uvec4 pcg4d(uvec4 v) {
    v = v * 1664525u + 1013904223u;
    v.x += v.y * v.w; v.y += v.z * v.x; v.z += v.x * v.y; v.w += v.y * v.z;
    v ^= v >> 16u;
    v.x += v.y * v.w; v.y += v.z * v.x; v.z += v.x * v.y; v.w += v.y * v.z;
    return v;
}

// Four uniform numbers in [0, 1) with 24 bits each (exact in float32).
vec4 rand4(ivec2 pixel, uint sample_index, uint stream) {
    uvec4 h = pcg4d(uvec4(uint(pixel.x), uint(pixel.y), u_frame ^ u_seed_hash, sample_index * 64u + stream));
    return vec4(h >> 8u) * (1.0 / 16777216.0);
}

#ifdef BLUE_NOISE
// The blue-noise dithered pair of mgl_gi/blue_noise.py, in 32-bit fixed point (bit for bit the
// oracle's): the masks' ranks at the pixel (toroidally offset by the seed), as fractions of
// 2^32, plus the seed's shift and the R2 sequence's t-th point (t: blue_noise_index).
uniform usampler2D u_blue_noise;     // MASK_SIZE^2 ranks, two channels (rg16ui)
const int BLUE_NOISE_MASK = 63;      // MASK_SIZE - 1
const uint BLUE_NOISE_SEED_TAG = 0x626Eu;
const uvec2 R2_STEPS = uvec2(3242174889u, 2447445414u);

// The pixel's index t in the R2 sequence for sample `sample_index` of `frame`: frame - sample,
// mod 2^32. At 1 spp each frame takes the next point; a still frame's warm-up renders (their
// samples from k spp on) take the points before frame 0's, so none repeats a later frame's; a
// frame's samples are a run of the sequence; and it depends on the sample index alone, as rand4
// does (a 2-spp render is two 1-spp renders' samples).
uint blue_noise_index(uint frame, uint sample_index) {
    return frame - sample_index;
}

vec2 blue_noise_2d(ivec2 pixel, uint t) {
    uvec4 h = pcg4d(uvec4(u_seed_hash, BLUE_NOISE_SEED_TAG, 0u, 0u));   // the same for every pixel
    ivec2 q = (pixel + ivec2(h.zw >> 26u)) & BLUE_NOISE_MASK;
    uvec2 rank = texelFetch(u_blue_noise, q, 0).xy;
    uvec2 v = (rank << 20u) + (1u << 19u) + h.xy + t * R2_STEPS;
    return vec2(v >> 8u) * (1.0 / 16777216.0);
}
#endif

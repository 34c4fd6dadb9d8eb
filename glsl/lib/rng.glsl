// Counter-based random numbers: a hash of (pixel, frame ^ seed, sample, stream).
// pcg4d from Jarzynski & Olano 2020, "Hash Functions for GPU Rendering".
// Being counter-based, any sample can be recomputed alone: the NumPy oracle
// (mgl_gi/oracle/lib/rng.py) draws exactly the same numbers for each pixel.
//
// Streams: 0 = primary jitter; 1 + 2k = light sample at scattering event k;
// 2 + 2k = BSDF sample at scattering event k; 33 + k = the extra light sample at event k
// (alias-table coins: light selection by power, a mesh emitter's triangle), drawn only where
// those are compiled in. 64 streams per sample (k < 16, the most bounces a scene may ask for).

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

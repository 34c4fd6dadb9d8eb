"""Counter-based random numbers, bit for bit those of glsl/lib/rng.glsl.

pcg4d (Jarzynski & Olano 2020, "Hash Functions for GPU Rendering") on uint32
lanes with wrap-around arithmetic. A sample's four numbers are

    h = pcg4d(x, y, frame ^ (seed * 0x9E3779B9 mod 2^32), sample * 64 + stream)
    u = (h >> 8) / 2^24               (24 bits each: exact in float32 and float64)

Streams (the shared protocol of oracle/pathtrace.py and glsl/pathtrace.glsl):
0 = the primary jitter (u.xy), 1 + 2k = the light sample of scattering event k,
2 + 2k = the BSDF sample of scattering event k, 33 + k = the extra light sample of
scattering event k (alias-table coins); 64 streams per sample (k < 16).

With the blue-noise sampler, the first BSDF sample's direction numbers (stream 2's .y,
.z) are `blue_noise_2d`'s instead: mgl_gi/blue_noise.py's protocol, in uint32 fixed point.
"""
from __future__ import annotations

import numpy as np

GOLDEN = 0x9E3779B9
STREAMS_PER_SAMPLE = 64
STREAM_JITTER = 0


def stream_light(k: int) -> int:
    """The stream of the light sample at scattering event k (0-based)."""
    return 1 + 2 * k


def stream_bsdf(k: int) -> int:
    """The stream of the BSDF sample at scattering event k (0-based)."""
    return 2 + 2 * k


def stream_light_extra(k: int) -> int:
    """The stream of the extra light sample (alias coins) at scattering event k (0-based)."""
    return 33 + k


def seed_hash(seed: int) -> int:
    """The seed as it is mixed into the hash: seed * golden ratio, mod 2^32."""
    return (int(seed) * GOLDEN) & 0xFFFFFFFF


def pcg4d(v: np.ndarray) -> np.ndarray:
    """pcg4d over an (..., 4) array of uint32 (a copy is returned)."""
    v = np.array(v, dtype=np.uint32, copy=True)
    with np.errstate(over="ignore"):
        v = v * np.uint32(1664525) + np.uint32(1013904223)
        x, y, z, w = (v[..., i] for i in range(4))
        x += y * w; y += z * x; z += x * y; w += y * z
        v = np.stack([x, y, z, w], axis=-1)
        v ^= v >> np.uint32(16)
        x, y, z, w = (v[..., i] for i in range(4))
        x += y * w; y += z * x; z += x * y; w += y * z
    return np.stack([x, y, z, w], axis=-1)


def rand4(px, py, sample: int, stream: int, frame: int = 0, seed: int = 0) -> np.ndarray:
    """Four uniform numbers in [0, 1) per pixel: an (N, 4) float64 array for pixel arrays px, py."""
    px = np.asarray(px, dtype=np.int64).astype(np.uint32)
    py = np.asarray(py, dtype=np.int64).astype(np.uint32)
    v = np.empty(px.shape + (4,), dtype=np.uint32)
    v[..., 0] = px
    v[..., 1] = py
    v[..., 2] = np.uint32((int(frame) & 0xFFFFFFFF) ^ seed_hash(seed))
    v[..., 3] = np.uint32((int(sample) * STREAMS_PER_SAMPLE + int(stream)) & 0xFFFFFFFF)
    h = pcg4d(v)
    return (h >> np.uint32(8)).astype(np.float64) * (1.0 / 16777216.0)


BLUE_NOISE_SEED_TAG = 0x626E
R2_STEPS = (3242174889, 2447445414)     # 2^32 / g, 2^32 / g^2 (g: the plastic number), to the nearest


def blue_noise_index(frame: int, sample: int) -> int:
    """The pixel's index t in the R2 sequence for sample `sample` of `frame`: frame - sample, mod
    2^32 (a still frame's warm-up renders, samples from k spp on, take the points before frame
    0's; like rand4 it depends on the sample index alone)."""
    return (int(frame) - int(sample)) & 0xFFFFFFFF


def blue_noise_2d(px, py, t: int, seed: int, ranks: np.ndarray) -> np.ndarray:
    """The blue-noise dithered pair of mgl_gi/blue_noise.py per pixel, (N, 2) float64 in [0, 1):

        u_c = ((rank_c(q) << 20) + 2^19 + shift_c + t * R2_c  mod 2^32) >> 8, / 2^24

    with (shift, offset) from h = pcg4d(seed_hash, BLUE_NOISE_SEED_TAG, 0, 0): shift = h.xy,
    offset = h.zw >> 26, q = (pixel + offset) mod the mask's size; t from blue_noise_index.
    `ranks`: size x size x 2 (row y, column x), a power-of-two size (mgl_gi.blue_noise.masks())."""
    size = ranks.shape[0]
    h = pcg4d(np.array([seed_hash(seed), BLUE_NOISE_SEED_TAG, 0, 0], dtype=np.uint32))
    qx = (np.asarray(px, dtype=np.int64) + int(h[2] >> np.uint32(26))) % size
    qy = (np.asarray(py, dtype=np.int64) + int(h[3] >> np.uint32(26))) % size
    t = int(t) & 0xFFFFFFFF
    out = np.empty(np.shape(qx) + (2,), dtype=np.float64)
    for c in range(2):
        v = (ranks[qy, qx, c].astype(np.uint64) << np.uint64(20)) + (1 << 19) + int(h[c]) + t * R2_STEPS[c]
        v &= np.uint64(0xFFFFFFFF)
        out[..., c] = (v >> np.uint64(8)).astype(np.float64) * (1.0 / 16777216.0)
    return out

"""Blue-noise dithered sampling of the first bounce (the path tracer's `sampler = "blue_noise"`).

At 1 spp a pixel's error is mostly its first scattering direction: which part of the scene
(a wall, the sky through an opening) that one ray found. With independent random numbers
neighbouring pixels pick their directions independently, so their errors are white noise,
with as much energy at low spatial frequencies as at high ones, and a spatial filter's
average over a window keeps that low-frequency part (the blotches of a denoised 1-spp
frame). Georgiev & Fajardo (2016, "Blue-noise dithered sampling") give each pixel the
same sample set shifted by a value of a blue-noise mask: neighbours then take directions
that are spread over the square, their errors cancel within small windows, and what is
left is high-frequency noise that a filter removes (Heitz & Belcour 2019 make the same
point for any denoiser).

The protocol (glsl/lib/rng.glsl `blue_noise_2d`; its oracle twin is
mgl_gi/oracle/lib/rng.py `blue_noise_2d`), in 32-bit fixed point so that both sides draw
the same numbers bit for bit: for a pixel, a sample of frame f and the render's seed, the two
numbers of the first BSDF sample's direction (stream 2's .y, .z) are

    u_c = ((rank_c(q) << 20) + 2^19 + shift_c + t * A_c  mod 2^32) >> 8,  / 2^24,   c = 0, 1

- rank_c: two independent 64 x 64 void-and-cluster masks (`void_and_cluster`, shipped as
  mgl_gi/data/blue_noise_64.npy; tools/make_blue_noise.py writes it), each a permutation of
  0 .. 4095; (rank + 1/2) / 4096 is the mask's value, 2^20 = 2^32 / 4096.
- q = (pixel + offset) mod 64, offset and shift from the seed: h = pcg4d(seed_hash, 0x626E,
  0, 0) (lib/rng's hash; 0x626E, "bn", tells it from rand4's inputs), shift = h.xy, offset =
  (h.z >> 26, h.w >> 26). A random toroidal shift (Cranley & Patterson's rotation) makes every
  sample uniform over [0, 1)^2 across seeds, so the estimator stays unbiased; only the pixels'
  errors are correlated.
- t = f - s (mod 2^32), s the sample's index (glsl/lib/rng.glsl blue_noise_index): at 1 spp
  each frame takes the next point of the sequence; the k-th warm-up render of a still frame 0
  (samples from k spp on) takes points before frame 0's, so none repeats a later frame's; a
  frame's samples are one run of it; and, like rand4, it depends on the sample index alone.
  A = the R2 sequence's constants (Roberts 2018; the plastic number's 1 / g, 1 / g^2) in 32-bit
  fixed point, to the nearest: 3242174889, 2447445414. Over frames (and over a reference's
  samples) a pixel's own directions follow a 2D low-discrepancy sequence, so its temporal
  average converges faster than independent samples' too, and every frame's values are the
  mask shifted by one constant (still blue noise). (At spp > 1 consecutive frames share
  spp - 1 points: the temporal filters run at 1 spp.)

Everything else (the lobe choice, the light samples, later bounces) stays independent: a
dithered lobe choice measured no better (moving_object relMSE -1.5%, paper_room +0.5%), the
light sample's point no different (cornell_sphere_light, corridor_lamps within 0.5%).
"""
from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

MASK_SIZE = 64                  # pixels: a power of two (the shader wraps with & 63)
MASK_CHANNELS = 2               # the direction's two numbers
MASK_FILE = Path(__file__).resolve().parent / "data" / f"blue_noise_{MASK_SIZE}.npy"
# The Gaussian energy filter's sigma, pixels (Ulichney's 1.5 makes the tightest masks; 1.9 cancels
# more of the 1-spp error in 4 x 4 blocks, on a floor-and-ball scene like tests/test_blue_noise.py's:
# 0.535 / 0.554 / 0.637 of independent numbers' at 1.9 / 1.5 / 2.5, and lowered the sweep's relMSE
# 1-2% against 1.5:
# tools/compare_error.py --seeds 4, moving_object 0.00599 -> 0.00587, paper_room 0.00595 -> 0.00590,
# cornell_sphere_light 0.00285 -> 0.00279)
VOID_CLUSTER_SIGMA = 1.9


def void_and_cluster(size: int = MASK_SIZE, sigma: float = VOID_CLUSTER_SIGMA, seed: int = 0,
                     initial_fraction: float = 0.1) -> np.ndarray:
    """A size x size blue-noise dither array (Ulichney 1993, "The void-and-cluster method"):
    the rank 0 .. size^2 - 1 of each pixel, on a torus (it tiles). Deterministic for a seed."""
    if size < 4 or initial_fraction <= 0.0 or initial_fraction >= 0.5:
        raise ValueError("void_and_cluster: size >= 4 and 0 < initial_fraction < 0.5")
    rng = np.random.default_rng(seed)
    n = size * size
    d = np.minimum(np.arange(size), size - np.arange(size))
    kernel = np.exp(-(d[:, None] ** 2 + d[None, :] ** 2) / (2.0 * sigma * sigma))   # centred at (0, 0)
    kernel_f = np.fft.rfft2(kernel)

    def energy(points):
        return np.fft.irfft2(np.fft.rfft2(points.astype(np.float64)) * kernel_f, s=(size, size))

    def splat(e, index, sign):
        y, x = divmod(int(index), size)
        e += sign * np.roll(kernel, (y, x), axis=(0, 1))

    # The initial binary pattern, relaxed: the tightest cluster's point moves to the largest
    # void until that is the point itself.
    on = np.zeros((size, size), bool)
    on.flat[rng.choice(n, max(1, int(n * initial_fraction)), replace=False)] = True
    e = energy(on)
    while True:
        c = int(np.argmax(np.where(on, e, -np.inf)))
        on.flat[c] = False
        splat(e, c, -1.0)
        v = int(np.argmin(np.where(on, np.inf, e)))
        on.flat[v] = True
        splat(e, v, 1.0)
        if v == c:
            break
    prototype = on.copy()
    ones = int(on.sum())
    rank = np.zeros(n, np.int64)
    # Phase 1: the prototype's points ranked by removing the tightest cluster first.
    e = energy(prototype)
    for r in range(ones - 1, -1, -1):
        c = int(np.argmax(np.where(on, e, -np.inf)))
        on.flat[c] = False
        splat(e, c, -1.0)
        rank[c] = r
    # Phases 2 and 3: the rest ranked by filling the largest void first.
    on = prototype.copy()
    e = energy(on)
    for r in range(ones, n):
        v = int(np.argmin(np.where(on, np.inf, e)))
        on.flat[v] = True
        splat(e, v, 1.0)
        rank[v] = r
    return rank.reshape(size, size)


def make_masks(size: int = MASK_SIZE, seeds=(1, 2)) -> np.ndarray:
    """The masks' ranks, size x size x len(seeds), uint16: one void-and-cluster array per seed."""
    return np.stack([void_and_cluster(size, seed=s) for s in seeds], axis=-1).astype(np.uint16)


@lru_cache(maxsize=1)
def masks() -> np.ndarray:
    """The shipped masks' ranks (MASK_SIZE x MASK_SIZE x MASK_CHANNELS, uint16; row y, column
    x), read once."""
    try:
        data = np.load(MASK_FILE, allow_pickle=False)
    except FileNotFoundError:
        raise FileNotFoundError(f"mgl_gi: the blue-noise mask {MASK_FILE} is missing (tools/make_blue_noise.py "
                                f"writes it)") from None
    if data.shape != (MASK_SIZE, MASK_SIZE, MASK_CHANNELS) or data.dtype != np.uint16:
        raise ValueError(f"{MASK_FILE}: expected {MASK_SIZE} x {MASK_SIZE} x {MASK_CHANNELS} uint16 ranks, "
                         f"got {data.shape} {data.dtype}")
    data.setflags(write=False)
    return data

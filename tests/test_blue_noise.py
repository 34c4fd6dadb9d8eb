"""The blue-noise dithered sampler (mgl_gi/blue_noise.py; Pathtrace.Params.sampler).

The masks are checked as data (permutations, blue, independent channels); the sampler as what
it is for: at 1 spp the errors of neighbouring pixels cancel (small blocks' means closer to the
truth than with independent numbers), a pixel's own samples over frames converge faster, and
the image stays unbiased. Its bit-exactness against the oracle is tests/test_pathtrace.py's.
"""
from __future__ import annotations

import numpy as np
import pytest

import mgl_gi
from mgl_gi import blue_noise
from mgl_gi.passes.pathtrace import Pathtrace

from scenes import sky_plane

# A Lambert floor under a uniform sky with a ball resting on it: at one bounce a floor pixel's
# value is albedo x sky x the visible fraction of its hemisphere, which the ball cuts by a
# different amount at every pixel around it (a one-sample estimate is 0 or the sky's).
W, H = 96, 64


def _low_frequency_power(values: np.ndarray, radius: float = 0.125) -> float:
    """Mean power below `radius` cycles a pixel (the DC term left out) over white noise's (1)."""
    v = values - values.mean()
    power = np.abs(np.fft.fft2(v)) ** 2 / v.size
    fy, fx = np.meshgrid(np.fft.fftfreq(v.shape[0]), np.fft.fftfreq(v.shape[1]), indexing="ij")
    r = np.hypot(fx, fy)
    return float(power[(r > 0) & (r < radius)].mean() / v.var())


def test_01_shipped_masks_are_permutations():
    ranks = blue_noise.masks()
    assert ranks.shape == (blue_noise.MASK_SIZE, blue_noise.MASK_SIZE, blue_noise.MASK_CHANNELS)
    n = blue_noise.MASK_SIZE ** 2
    for c in range(ranks.shape[-1]):
        assert np.array_equal(np.sort(ranks[..., c].ravel()), np.arange(n)), f"channel {c} is not a permutation"


def test_02_shipped_masks_are_blue_and_independent():
    """Low-frequency power (below 1/8 cycle a pixel) under 1% of white noise's: the shipped
    masks measure 0.02% (tools/make_blue_noise.py), white noise ~100%, so the bound fails for
    anything not blue. The two channels are uncorrelated within 3 standard errors of white
    noise's (1 / 64 for 4096 values)."""
    ranks = blue_noise.masks().astype(np.float64)
    rng = np.random.default_rng(0)
    assert _low_frequency_power(rng.random((64, 64))) > 0.5        # the measure tells white from blue
    for c in range(ranks.shape[-1]):
        assert _low_frequency_power(ranks[..., c]) < 0.01
    r = np.corrcoef(ranks[..., 0].ravel(), ranks[..., 1].ravel())[0, 1]
    assert abs(r) < 3.0 / 64.0


def test_03_void_and_cluster_makes_a_blue_permutation():
    """The generator itself, on a small tile: a permutation, blue (under 5% low-frequency power
    at 32 x 32, where the band holds fewer frequencies), and deterministic for a seed."""
    a = blue_noise.void_and_cluster(32, seed=5)
    assert np.array_equal(np.sort(a.ravel()), np.arange(32 * 32))
    assert _low_frequency_power(a.astype(np.float64)) < 0.05
    assert np.array_equal(a, blue_noise.void_and_cluster(32, seed=5))
    with pytest.raises(ValueError):
        blue_noise.void_and_cluster(2)


def _render(ctx, sampler: str, spp: int, seed: int, frame: int = 0) -> np.ndarray:
    with mgl_gi.Renderer(sky_plane(ball=True), width=W, height=H, spp=spp, bounces=1, seed=seed, denoise="none",
                         ctx=ctx, pass_params={"pathtrace": Pathtrace.Params(sampler=sampler)}) as r:
        r.render(frame, aovs=())
        return r.pipeline.read("radiance")[..., 0].astype(np.float64)


def _blocks(img: np.ndarray, b: int) -> np.ndarray:
    h, w = img.shape[0] // b * b, img.shape[1] // b * b
    return img[:h, :w].reshape(h // b, b, w // b, b).mean(axis=(1, 3))


@pytest.fixture(scope="module")
def truth(gl_ctx):
    """The floor's expected value per pixel: 2048 independent samples (noise ~1% of the 1-spp
    error's standard deviation)."""
    return _render(gl_ctx, "independent", 2048, seed=99)


def test_04_neighbours_errors_cancel_at_one_spp(gl_ctx, truth):
    """At 1 spp, 4 x 4 blocks' means: with blue noise their squared error against the truth is
    under 0.75x that of independent numbers (measured 0.58x over 4 seeds; independent against
    itself ~1 +- 0.05 over these 1536 blocks), while each pixel's own error stays that of one
    sample (the per-pixel squared error within 25%: measured 0.99x)."""
    mse_block, mse_pixel = {}, {}
    for sampler in ("independent", "blue_noise"):
        imgs = [_render(gl_ctx, sampler, 1, seed) for seed in range(4)]
        mse_block[sampler] = np.mean([np.mean((_blocks(i, 4) - _blocks(truth, 4)) ** 2) for i in imgs])
        mse_pixel[sampler] = np.mean([np.mean((i - truth) ** 2) for i in imgs])
    print("4x4 block MSE blue / independent", mse_block["blue_noise"] / mse_block["independent"],
          "pixel MSE", mse_pixel["blue_noise"] / mse_pixel["independent"])
    assert mse_block["blue_noise"] < 0.75 * mse_block["independent"]
    assert 0.75 < mse_pixel["blue_noise"] / mse_pixel["independent"] < 1.25


def test_05_a_pixels_samples_converge_faster_and_unbiased(gl_ctx, truth):
    """64 samples of a pixel (sample indices 0..63: the R2 sequence's first 64 points, dithered)
    against the truth: the per-pixel squared error under half that of 64 independent samples
    (measured 0.28x: a low-discrepancy sequence), and the image mean within 0.5% of the truth's
    (unbiased; 64 x 6144 samples hold it to ~0.1%)."""
    ind = _render(gl_ctx, "independent", 64, seed=3)
    bn = _render(gl_ctx, "blue_noise", 64, seed=3)
    ratio = np.mean((bn - truth) ** 2) / np.mean((ind - truth) ** 2)
    print("64-spp pixel MSE blue / independent", ratio)
    assert ratio < 0.5
    assert abs(bn.mean() - truth.mean()) < 5e-3 * truth.mean()


def test_06_unbiased_over_seeds(gl_ctx, truth):
    """The seed's toroidal shift makes every sample uniform: 1-spp frames of 32 seeds average to
    the truth per 8 x 8 block (the blocks' RMS error under 1.5x that of 32 independent frames'
    average: measured 0.63x; a bias of ~1.5% of the plane's value would exceed it), and the
    image mean within 1%."""
    bn = np.mean([_render(gl_ctx, "blue_noise", 1, seed) for seed in range(32)], axis=0)
    ind = np.mean([_render(gl_ctx, "independent", 1, seed) for seed in range(100, 132)], axis=0)
    err_bn = np.sqrt(np.mean((_blocks(bn, 8) - _blocks(truth, 8)) ** 2))
    err_ind = np.sqrt(np.mean((_blocks(ind, 8) - _blocks(truth, 8)) ** 2))
    print("32-seed 8x8 block RMS error blue", err_bn, "independent", err_ind)
    assert err_bn < 1.5 * err_ind
    assert abs(bn.mean() - truth.mean()) < 1e-2 * truth.mean()


def test_07_warm_up_renders_do_not_repeat_later_frames():
    """A still frame 0's warm-up renders (sample passes k = 1..16, samples from k spp) and the
    frames after it (0..40, pass 0) take distinct places in the R2 sequence at 1 spp, the frames
    one unbroken run from 0; at 4 spp no warm-up point is a frame's (the index mirrors
    glsl/lib/rng.glsl's blue_noise_index, bit for bit: tests/test_pathtrace.py
    test_blue_noise_matches_glsl). With t = frame + sample, warm-up repeat k drew the
    directions of frame k again."""
    from mgl_gi.oracle.lib.rng import blue_noise_index
    for spp in (1, 4):
        warm = [blue_noise_index(0, k * spp + j) for k in range(1, 17) for j in range(spp)]
        frames = [blue_noise_index(f, j) for f in range(41) for j in range(spp)]
        assert len(set(warm)) == len(warm) and not set(warm) & set(frames), spp
        if spp == 1:
            assert frames == list(range(41))

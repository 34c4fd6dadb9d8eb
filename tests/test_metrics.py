"""Tests for mgl_gi.metrics on small analytic cases with closed-form answers."""

import math

import numpy as np
import pytest

from mgl_gi import metrics as M
from mgl_gi.io import srgb_encode

from conftest import needs

H, W = 8, 9  # tiny; >= 7 so SSIM uses its full 7x7 window


def _rng():
    return np.random.default_rng(42)


def const(v, shape=(H, W, 3)):
    return np.full(shape, v, dtype=np.float64)


# ------------------------------------------------------------- relMSE ------

def test_relmse_identical_is_zero():
    y = _rng().random((H, W, 3)) * 5
    assert M.relmse(y, y) == 0.0  # exact: every term is 0/(y^2+eps)


@pytest.mark.parametrize("yv", [0.05, 0.5, 2.0, 30.0])
def test_relmse_double_closed_form(yv):
    # x = 2y on a constant image: (2y - y)^2 / (y^2 + 0.01) = y^2 / (y^2 + 0.01).
    y = const(yv)
    expected = yv * yv / (yv * yv + 0.01)
    # Tolerance 1e-12 relative: float64 mean of identical terms.
    assert M.relmse(2 * y, y) == pytest.approx(expected, rel=1e-12)
    # eps is used as given
    assert M.relmse(2 * y, y, eps=1.0) == pytest.approx(yv * yv / (yv * yv + 1.0), rel=1e-12)


def test_relmse_is_asymmetric_reference_in_denominator():
    x, y = const(1.0), const(0.0)
    assert M.relmse(x, y) == pytest.approx(1.0 / 0.01, rel=1e-12)  # y = 0: 1 / eps
    assert M.relmse(y, x) == pytest.approx(1.0 / 1.01, rel=1e-12)


# ------------------------------------------------------------ MSE/RMSE -----

def test_mse_rmse_closed_form():
    y = const(1.0)
    x = y.copy()
    x[: H // 2] += 0.5  # half of the rows (4 of 8) off by 0.5
    frac = (H // 2) / H
    assert M.mse(x, y) == pytest.approx(0.25 * frac, rel=1e-12)
    assert M.rmse(x, y) == pytest.approx(math.sqrt(0.25 * frac), rel=1e-12)


# --------------------------------------------------------------- PSNR ------

def test_psnr_identical_is_inf():
    y = _rng().random((H, W, 3))
    assert M.psnr(y, y) == math.inf
    assert M.psnr(y, y, hdr=True) == math.inf


def test_psnr_known_mse_ldr():
    # Reference black, test white on a quarter of the values: after the
    # metrics tone map (clamp + sRGB) 0 -> 0 and 1 -> 1 exactly, so the
    # tone-mapped MSE is 1/4 and PSNR = 10 log10(1 / 0.25) = 6.0206 dB.
    y = const(0.0, (4, 4, 3))
    x = y.copy()
    x[:2, :2] = 1.0
    # Tolerance 1e-9 dB: float64 log of an exact ratio.
    assert M.psnr(x, y) == pytest.approx(10 * math.log10(4.0), abs=1e-9)
    # Values above 1 are clamped first: same answer.
    x[:2, :2] = 7.0
    assert M.psnr(x, y) == pytest.approx(10 * math.log10(4.0), abs=1e-9)


def test_psnr_known_mse_ldr_through_srgb():
    # A constant linear 0.5 vs 0.25: the error is measured in sRGB space.
    a, b = float(srgb_encode(np.array(0.5))), float(srgb_encode(np.array(0.25)))
    expected = -20 * math.log10(abs(a - b))
    assert M.psnr(const(0.5), const(0.25)) == pytest.approx(expected, abs=1e-9)


def test_psnr_known_mse_hdr():
    # Linear: reference max 2 (one pixel), test off by 0.1 everywhere:
    # MSE 0.01, PSNR = 10 log10(2^2 / 0.01) = 26.0206 dB.
    y = const(1.0)
    y[0, 0, 0] = 2.0
    x = y + 0.1
    assert M.psnr(x, y, hdr=True) == pytest.approx(10 * math.log10(4 / 0.01), abs=1e-9)
    # Explicit peak overrides the reference max.
    assert M.psnr(x, y, hdr=True, peak=10.0) == pytest.approx(10 * math.log10(100 / 0.01), abs=1e-9)


# --------------------------------------------------------------- SSIM ------

def test_ssim_identical_is_one():
    y = _rng().random((H, W, 3))
    # Tolerance 1e-12: SSIM of identical inputs is (A)(B)/(A)(B) per window.
    assert M.ssim(y, y) == pytest.approx(1.0, abs=1e-12)
    assert M.ssim(const(0.3), const(0.3)) == pytest.approx(1.0, abs=1e-12)  # flat too


def test_ssim_noise_below_one():
    rng = _rng()
    y = const(0.4)
    x = np.clip(y + rng.normal(0, 0.1, y.shape), 0, None)
    s = M.ssim(x, y)
    # Noise of sigma 0.1 on a flat 0.4 image: clearly dissimilar; 0.9 leaves
    # wide margin (observed 0.17 here) yet fails if ssim ignored the noise.
    assert s < 0.9


@pytest.mark.parametrize("size,finite", [(3, True), (4, True), (6, True), (2, False), (1, False)],
                         ids=["3px", "4px", "6px", "2px", "1px"])
def test_ssim_small_images(size, finite):
    rng = _rng()
    y = rng.random((size, size + 2, 3))
    s = M.ssim(y, y)
    if finite:
        assert s == pytest.approx(1.0, abs=1e-12)  # smaller odd window used
    else:
        assert math.isnan(s)  # no window >= 3 fits: nan, no crash


# -------------------------------------------------------------- SMAPE ------

@pytest.mark.parametrize("yv", [0.1, 1.0, 10.0])
def test_smape_closed_form(yv):
    # x = 2y, constant: |2y - y| / (2y + y + eps) = y / (3y + 0.01).
    y = const(yv)
    assert M.smape(2 * y, y) == pytest.approx(yv / (3 * yv + 0.01), rel=1e-12)
    assert M.smape(y, y) == 0.0


# --------------------------------------------------------------- FLIP ------

# not in CI (CI=true installs the [test] extras: there it fails)
needs_flip = needs(M.FLIP_AVAILABLE, f"flip_evaluator not installed: {M.FLIP_UNAVAILABLE_REASON}")


@needs_flip
def test_flip_identical_is_zero_and_different_is_not():
    y = _rng().random((H, W, 3))
    assert M.flip(y, y) == 0.0  # exact: FLIP's colour and feature differences are 0
    d = M.flip(np.zeros_like(y), const(1.0))
    # Black vs white is a large error; 0.5 is a wide margin (observed 0.97).
    assert 0.5 < d <= 1.0


@needs_flip
def test_flip_reference_order_and_contiguity():
    rng = _rng()
    y = rng.random((H, W, 3))
    x = np.clip(y + 0.2, 0, 1)
    # A non-contiguous view must give the same result as a copy.
    yt = np.transpose(rng.random((W, H, 3)), (1, 0, 2))
    assert M.flip(yt, yt) == 0.0
    assert M.flip(x[:, ::-1], y[:, ::-1]) == pytest.approx(
        M.flip(np.ascontiguousarray(x[:, ::-1]), np.ascontiguousarray(y[:, ::-1])), abs=1e-7)


@needs_flip
def test_hdr_flip():
    y = _rng().random((H, W, 3)) * 4
    assert M.hdr_flip(y, y) == 0.0
    assert M.hdr_flip(y * 0.5, y) > 0.1  # darker by a stop: observed 0.39; 0.1 is a wide margin
    # A black reference would make the library exit the process; we return nan.
    assert math.isnan(M.hdr_flip(y, np.zeros_like(y)))


def test_flip_nan_when_unavailable(monkeypatch):
    monkeypatch.setattr(M, "FLIP_AVAILABLE", False)
    y = const(0.5)
    assert math.isnan(M.flip(y, y)) and math.isnan(M.hdr_flip(y, y))


# ---------------------------------------------------- compare / errors -----

def test_compare_counts_nonfinite_and_stays_finite():
    y = const(0.5)
    x = y.copy()
    x[0, 0, 0] = np.nan
    x[1, 2, 1] = np.inf
    x[3, 3, 2] = -np.inf
    r = M.compare(x, y)
    assert set(r) == {"relmse", "rmse", "psnr", "ssim", "smape", "flip", "nonfinite"}
    assert r["nonfinite"] == 3
    for k in ("relmse", "rmse", "psnr", "ssim", "smape"):
        assert math.isfinite(r[k]), k
        assert isinstance(r[k], float), k
    # Non-finite values are scored as 0: 3 values of error 0.5.
    n = y.size
    assert r["rmse"] == pytest.approx(math.sqrt(3 * 0.25 / n), rel=1e-12)
    assert r["relmse"] == pytest.approx(3 * 0.25 / (0.25 + 0.01) / n, rel=1e-12)
    if M.FLIP_AVAILABLE:
        assert math.isfinite(r["flip"]) and r["flip"] > 0.0


def test_compare_identical():
    y = _rng().random((H, W, 3))
    r = M.compare(y, y)
    assert r["nonfinite"] == 0
    assert r["relmse"] == 0.0 and r["rmse"] == 0.0 and r["smape"] == 0.0
    assert r["psnr"] == math.inf and r["ssim"] == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("fn", [M.relmse, M.rmse, M.mse, M.psnr, M.ssim, M.smape,
                                M.flip, M.hdr_flip, M.compare],
                         ids=lambda f: f.__name__)
def test_shape_mismatch_raises(fn):
    with pytest.raises(ValueError) as ei:
        fn(np.zeros((4, 5, 3)), np.zeros((5, 4, 3)))
    msg = str(ei.value)
    assert "(4, 5, 3)" in msg and "(5, 4, 3)" in msg  # both shapes named


# ----------------------------------------------------------- flicker -------

def test_temporal_flicker():
    rng = _rng()
    ref = [rng.random((4, 4, 3)) for _ in range(4)]
    # A constant offset in every frame: the differences match up to float64
    # rounding of (r + 0.3) (~1e-16 per value, squared -> ~1e-32): abs 1e-24.
    assert M.temporal_flicker([r + 0.3 for r in ref], ref) == pytest.approx(0.0, abs=1e-24)
    assert M.temporal_flicker(ref, ref) == 0.0  # identical: exactly 0
    # Static reference (differences 0) and a test alternating between +-d:
    # each difference is +-2d, relMSE = (2d)^2 / (0 + eps), averaged over pairs.
    stat = [const(0.5, (4, 4, 3))] * 3
    d = 0.05
    test = [s + (d if k % 2 else -d) for k, s in enumerate(stat)]
    assert M.temporal_flicker(test, stat) == pytest.approx((2 * d) ** 2 / 0.01, rel=1e-9)
    assert math.isnan(M.temporal_flicker(ref[:1], ref[:1]))  # needs 2 frames
    with pytest.raises(ValueError, match="frame count"):
        M.temporal_flicker(ref[:3], ref)

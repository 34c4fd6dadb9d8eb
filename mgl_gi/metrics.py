"""Image-quality metrics for the benchmarks (DESIGN.md, "Benchmarks").

Every metric takes a *test* image ``x`` and a *reference* image ``y`` of the
same shape (H x W x 3 linear radiance), returns a Python float, and raises
ValueError when the shapes differ.  Non-finite values (NaN, +-Inf) are set
to 0 before anything is computed, in both images, so a broken frame never
crashes a benchmark; :func:`compare` reports how many non-finite values the
test image held (``"nonfinite"``) so they are counted as errors, not hidden.

Metrics on "tone-mapped" images use :func:`tonemap_for_metrics`: clamp the
linear values to [0, 1], then sRGB-encode (no exposure, no filmic curve).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .io import srgb_encode

__all__ = [
    "FLIP_AVAILABLE",
    "FLIP_UNAVAILABLE_REASON",
    "tonemap_for_metrics",
    "mse",
    "rmse",
    "relmse",
    "psnr",
    "ssim",
    "smape",
    "flip",
    "hdr_flip",
    "compare",
    "temporal_flicker",
]

try:  # NVIDIA's FLIP (pip install flip-evaluator)
    import flip_evaluator as _flip

    FLIP_AVAILABLE = True
    FLIP_UNAVAILABLE_REASON: str | None = None
except Exception as _exc:  # ImportError, or a missing shared library (OSError)
    _flip = None
    FLIP_AVAILABLE = False
    FLIP_UNAVAILABLE_REASON = (
        f"flip_evaluator is not importable ({type(_exc).__name__}: {_exc}); "
        "pip install flip-evaluator; flip() and hdr_flip() return NaN")


def _prepare(x, y) -> tuple[np.ndarray, np.ndarray, int]:
    """float64 copies of x and y with non-finite values set to 0, and the
    number of non-finite values in x.  Raises ValueError on a shape mismatch
    or empty images."""
    xa = np.asarray(x, dtype=np.float64)
    ya = np.asarray(y, dtype=np.float64)
    if xa.shape != ya.shape:
        raise ValueError(f"shape mismatch: test {xa.shape} vs reference {ya.shape}")
    if xa.size == 0:
        raise ValueError(f"empty images (shape {xa.shape})")
    bad = ~np.isfinite(xa)
    n_bad = int(np.count_nonzero(bad))
    if n_bad:
        xa = np.where(bad, 0.0, xa)
    if not np.all(np.isfinite(ya)):
        ya = np.nan_to_num(ya, nan=0.0, posinf=0.0, neginf=0.0)
    return xa, ya, n_bad


def tonemap_for_metrics(img) -> np.ndarray:
    """The display encoding the LDR metrics use: clamp to [0, 1], sRGB-encode.

    Non-finite values become 0.  Returns float64 in [0, 1].
    """
    a = np.asarray(img, dtype=np.float64)
    a = np.nan_to_num(a, nan=0.0, posinf=0.0, neginf=0.0)
    return srgb_encode(np.clip(a, 0.0, 1.0))


def mse(x, y) -> float:
    """Mean squared error over all pixels and channels (linear values)."""
    xa, ya, _ = _prepare(x, y)
    return float(np.mean((xa - ya) ** 2))


def rmse(x, y) -> float:
    """Root mean squared error over all pixels and channels (linear values)."""
    return math.sqrt(mse(x, y))


def relmse(x, y, eps: float = 0.01) -> float:
    """Relative MSE: mean over all pixels and channels of (x - y)^2 / (y^2 + eps).

    The definition used in the Monte Carlo denoising literature (e.g.
    Rousselle et al. 2011, Bako et al. 2017); DESIGN.md uses eps = 0.01.
    Linear values; y is the reference.
    """
    xa, ya, _ = _prepare(x, y)
    return float(np.mean((xa - ya) ** 2 / (ya * ya + eps)))


def _psnr_from_mse(m: float, peak: float) -> float:
    if m == 0.0:
        return math.inf
    if not peak > 0.0:
        return math.nan
    return 10.0 * math.log10(peak * peak / m)


def psnr(x, y, peak: float | None = None, hdr: bool = False) -> float:
    """Peak signal-to-noise ratio in dB, 10 log10(peak^2 / MSE).

    Default (``hdr=False``): on tone-mapped images (both through
    :func:`tonemap_for_metrics`) with peak 1 (or *peak* if given).
    ``hdr=True``: on the linear values, with peak = max of the reference
    unless *peak* is given.  Identical images give ``inf``; a peak <= 0
    with a non-zero MSE gives ``nan``.
    """
    xa, ya, _ = _prepare(x, y)
    if hdr:
        p = float(np.max(ya)) if peak is None else float(peak)
        return _psnr_from_mse(float(np.mean((xa - ya) ** 2)), p)
    tx, ty = tonemap_for_metrics(xa), tonemap_for_metrics(ya)
    p = 1.0 if peak is None else float(peak)
    return _psnr_from_mse(float(np.mean((tx - ty) ** 2)), p)


def ssim(x, y) -> float:
    """Structural similarity (Wang et al. 2004) of the tone-mapped images.

    scikit-image ``structural_similarity`` on :func:`tonemap_for_metrics`
    of both images, ``data_range=1``, ``channel_axis=-1`` for H x W x C
    (a 2-D image is treated as one channel), 7x7 uniform window.  Images
    smaller than 7 pixels on a side use the largest odd window >= 3 that
    fits; smaller than 3 returns ``nan``.
    """
    from skimage.metrics import structural_similarity

    xa, ya, _ = _prepare(x, y)
    if xa.ndim not in (2, 3):
        raise ValueError(f"ssim needs H x W or H x W x C images, got shape {xa.shape}")
    win = min(7, xa.shape[0], xa.shape[1])
    if win % 2 == 0:
        win -= 1
    if win < 3:
        return math.nan
    tx, ty = tonemap_for_metrics(xa), tonemap_for_metrics(ya)
    channel_axis = -1 if xa.ndim == 3 else None
    return float(structural_similarity(tx, ty, win_size=win, data_range=1.0,
                                       channel_axis=channel_axis))


def smape(x, y, eps: float = 1e-2) -> float:
    """Symmetric mean absolute percentage error: mean of |x - y| / (|x| + |y| + eps).

    Linear values, over all pixels and channels; in [0, 1).
    """
    xa, ya, _ = _prepare(x, y)
    return float(np.mean(np.abs(xa - ya) / (np.abs(xa) + np.abs(ya) + eps)))


def _flip_rgb(a: np.ndarray) -> np.ndarray:
    """float32, C-contiguous, H x W x 3: what flip_evaluator's binding accepts."""
    if a.ndim == 2:
        a = a[:, :, None]
    if a.ndim != 3 or a.shape[2] not in (1, 3, 4):
        raise ValueError(f"flip needs H x W x 3 images (or H x W, x1, x4), got shape {a.shape}")
    if a.shape[2] == 1:
        a = np.repeat(a, 3, axis=2)
    elif a.shape[2] == 4:
        a = a[:, :, :3]
    return np.ascontiguousarray(a, dtype=np.float32)


def _flip_call(ref: np.ndarray, test: np.ndarray, mode: str, parameters: dict | None) -> float:
    try:
        errmap, _mean, _params = _flip.evaluate(
            ref, test, mode, applyMagma=False, computeMeanError=False,
            parameters=dict(parameters or {}))
    except SystemExit as exc:  # flip_evaluator's Python layer calls sys.exit on bad arguments
        raise ValueError(f"flip_evaluator rejected its arguments (parameters={parameters!r})") from exc
    # Mean of the returned map in float64 (the library's own mean is a float32 sum).
    return float(np.mean(errmap, dtype=np.float64))


def flip(x, y, parameters: dict | None = None) -> float:
    """Mean LDR-FLIP error (Andersson et al. 2020) of the tone-mapped images.

    Both images go through :func:`tonemap_for_metrics` (clamp + sRGB), then
    ``flip_evaluator.evaluate(reference, test, "LDR")`` (reference first;
    sRGB input; default 67 pixels per degree unless *parameters* gives
    ``ppd`` or ``vc``).  0 means identical, 1 the largest error.  Returns
    ``nan`` when flip_evaluator is not installed (see
    :data:`FLIP_UNAVAILABLE_REASON`).
    """
    xa, ya, _ = _prepare(x, y)
    if not FLIP_AVAILABLE:
        return math.nan
    ref = _flip_rgb(tonemap_for_metrics(ya))
    test = _flip_rgb(tonemap_for_metrics(xa))
    return _flip_call(ref, test, "LDR", parameters)


# Below this reference luminance HDR-FLIP's automatic exposure range is
# reversed (its median is clamped to float32 epsilon ~1.2e-7) and the C++
# library calls std::exit(-1), killing the Python process.  Guarded with a
# margin for float32 rounding.
_HDR_FLIP_MIN_LUMINANCE = 1e-6


def hdr_flip(x, y, parameters: dict | None = None) -> float:
    """Mean HDR-FLIP error (Andersson et al. 2021) of the linear images.

    Negative values are clamped to 0.  flip_evaluator picks the exposure
    range from the reference (ACES tone mapper) unless *parameters* sets
    ``startExposure`` / ``stopExposure``.  Returns ``nan`` when the
    reference is black (max luminance below 1e-6) and no exposures are
    given, because HDR-FLIP is undefined there (the library would exit the
    process), and ``nan`` when flip_evaluator is not installed.
    A start exposure above the stop exposure raises ValueError.
    """
    xa, ya, _ = _prepare(x, y)
    if not FLIP_AVAILABLE:
        return math.nan
    ref = _flip_rgb(np.maximum(ya, 0.0))
    test = _flip_rgb(np.maximum(xa, 0.0))
    params = dict(parameters or {})
    start = params.get("startExposure")
    stop = params.get("stopExposure")
    if start is not None and stop is not None and float(start) > float(stop):
        raise ValueError(f"hdr_flip: startExposure {start} > stopExposure {stop}")
    if start is None or stop is None:
        lum = (0.2126 * ref[..., 0].astype(np.float64) + 0.7152 * ref[..., 1]
               + 0.0722 * ref[..., 2])
        if float(np.max(lum)) < _HDR_FLIP_MIN_LUMINANCE:
            return math.nan
    return _flip_call(ref, test, "HDR", params)


def compare(x, y) -> dict:
    """All metrics of test *x* against reference *y*.

    Returns ``{"relmse", "rmse", "psnr", "ssim", "smape", "flip"}`` as floats
    (psnr/ssim/flip on tone-mapped images, the rest on linear values; see
    each function) and ``"nonfinite"``: the number of NaN/Inf values in the
    test image (int), which were set to 0 for the other metrics.
    """
    xa, ya, n_bad = _prepare(x, y)
    return {
        "relmse": relmse(xa, ya),
        "rmse": rmse(xa, ya),
        "psnr": psnr(xa, ya),
        "ssim": ssim(xa, ya),
        "smape": smape(xa, ya),
        "flip": flip(xa, ya),
        "nonfinite": n_bad,
    }


def temporal_flicker(frames_test: Sequence, frames_ref: Sequence, eps: float = 0.01) -> float:
    """Temporal flicker: relMSE of the frame-to-frame differences.

    With test frames t_0..t_{N-1} and reference frames r_0..r_{N-1},

        flicker = 1/(N-1) * sum_{k=1}^{N-1} relmse(t_k - t_{k-1}, r_k - r_{k-1}, eps)

    i.e. how far the test sequence's change between consecutive frames is
    from the reference's change, relative to the reference's change
    (relmse's denominator is (r_k - r_{k-1})^2 + eps).  A method that is
    wrong by the same amount in every frame has no flicker; one whose error
    changes from frame to frame does.  Non-finite values are set to 0.
    Needs the same number of frames in both sequences (ValueError
    otherwise); fewer than 2 frames gives ``nan``.
    """
    if len(frames_test) != len(frames_ref):
        raise ValueError(
            f"frame count mismatch: test {len(frames_test)} vs reference {len(frames_ref)}")
    n = len(frames_test)
    if n < 2:
        return math.nan
    prev_t = prev_r = None
    total = 0.0
    for k in range(n):
        t, r, _ = _prepare(frames_test[k], frames_ref[k])
        if prev_t is not None:
            if t.shape != prev_t.shape:
                raise ValueError(f"frame {k} has shape {t.shape}, frame {k - 1} has {prev_t.shape}")
            total += relmse(t - prev_t, r - prev_r, eps)
        prev_t, prev_r = t, r
    return total / (n - 1)

"""NumPy twins of glsl/lib/svgf.glsl, shared by the SVGF oracles (float32, like the shaders).

Arrays are H x W (x C) with row 0 at the top, as mgl_gi.buffers.BufferPool reads them;
pixel (x, y) of a shader is array[y, x].
"""
from __future__ import annotations

import numpy as np

F32 = np.float32
SVGF_MAX_VALUE = F32(6.0e4)
SVGF_DEPTH_EPS = F32(1e-3)
SVGF_VARIANCE_EPS = F32(1e-10)
LUMINANCE = np.array([0.2126, 0.7152, 0.0722], dtype=F32)


def f32(a) -> np.ndarray:
    return np.asarray(a, dtype=F32)


def luminance(c: np.ndarray) -> np.ndarray:
    """Rec. 709 luminance of the last axis's first three channels."""
    c = f32(c)
    return (c[..., 0] * LUMINANCE[0] + c[..., 1] * LUMINANCE[1] + c[..., 2] * LUMINANCE[2]).astype(F32)


def sanitize(c: np.ndarray) -> np.ndarray:
    """Non-finite values (per pixel, any channel) to 0, the rest clamped to [0, SVGF_MAX_VALUE]."""
    c = f32(c)
    if c.ndim == 3:
        bad = ~np.all(np.isfinite(c), axis=-1, keepdims=True)
    else:
        bad = ~np.isfinite(c)
    with np.errstate(invalid="ignore"):
        out = np.clip(c, F32(0.0), SVGF_MAX_VALUE)
    return np.where(bad, F32(0.0), out).astype(F32)


def oct_wrap(v: np.ndarray) -> np.ndarray:
    sign = np.where(v >= 0.0, F32(1.0), F32(-1.0))
    return ((F32(1.0) - np.abs(v[..., ::-1])) * sign).astype(F32)


def oct_encode(n: np.ndarray) -> np.ndarray:
    """H x W x 3 unit vectors -> H x W x 2 (Cigolle et al. 2014)."""
    n = f32(n)
    n = n / np.maximum(np.abs(n).sum(axis=-1, keepdims=True), F32(1e-20))
    return np.where(n[..., 2:3] >= 0.0, n[..., :2], oct_wrap(n[..., :2])).astype(F32)


def oct_decode(e: np.ndarray) -> np.ndarray:
    e = f32(e)
    z = F32(1.0) - np.abs(e[..., 0]) - np.abs(e[..., 1])
    xy = np.where(z[..., None] < 0.0, oct_wrap(e), e)
    n = np.concatenate([xy, z[..., None]], axis=-1)
    return (n / np.linalg.norm(n, axis=-1, keepdims=True)).astype(F32)


def weight(z_p, z_q, phi_z, n_p, n_q, sigma_n, l_p, l_q, phi_l) -> np.ndarray:
    """exp(-|l_p - l_q| / phi_l - |z_p - z_q| / phi_z) * max(0, n_p . n_q)^sigma_n."""
    wn = np.power(np.clip((f32(n_p) * f32(n_q)).sum(axis=-1), 0.0, 1.0), F32(sigma_n))
    wz = np.abs(z_p - z_q) / phi_z
    wl = np.abs(l_p - l_q) / phi_l
    return (np.exp(-wl - wz) * wn).astype(F32)


def phi_depth(sigma_z, grad: np.ndarray, dx: float, dy: float, z_p: np.ndarray) -> np.ndarray:
    """sigma_z |grad z . (dx, dy)| + eps z_p."""
    return (F32(sigma_z) * np.abs(grad[..., 0] * F32(dx) + grad[..., 1] * F32(dy)) + SVGF_DEPTH_EPS * z_p).astype(F32)


def shifted(a: np.ndarray, dx: int, dy: int, fill=0.0) -> tuple[np.ndarray, np.ndarray]:
    """b[y, x] = a[y + dy, x + dx] where that is inside the image (else `fill`), and the inside mask."""
    h, w = a.shape[:2]
    out = np.full_like(a, fill)
    mask = np.zeros((h, w), dtype=bool)
    ys, yd = slice(max(dy, 0), h + min(dy, 0)), slice(max(-dy, 0), h + min(-dy, 0))
    xs, xd = slice(max(dx, 0), w + min(dx, 0)), slice(max(-dx, 0), w + min(-dx, 0))
    if ys.start < ys.stop and xs.start < xs.stop:
        out[yd, xd] = a[ys, xs]
        mask[yd, xd] = True
    return out, mask


def gather(a: np.ndarray, qx: np.ndarray, qy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """a[qy, qx] per pixel for integer index maps, and the inside mask (outside: zeros)."""
    h, w = a.shape[:2]
    inside = (qx >= 0) & (qx < w) & (qy >= 0) & (qy < h)
    vals = a[np.clip(qy, 0, h - 1), np.clip(qx, 0, w - 1)]
    zero = np.zeros_like(vals)
    m = inside if vals.ndim == 2 else inside[..., None]
    return np.where(m, vals, zero), inside

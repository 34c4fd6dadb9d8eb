"""NumPy oracle of glsl/svgf_atrous.glsl: SVGF's edge-avoiding a-trous wavelet filter.

    d, s = atrous_iteration(src_diffuse, src_specular, step, svgf_depth_grad, depth, normal, object_id, ...)
    out = svgf_atrous(src_diffuse, src_specular, ..., iterations=5, feedback_tap=0)
        -> {"diffuse", "specular", "svgf_history_diffuse", "svgf_history_specular"} (H x W x 4)
"""
from __future__ import annotations

import numpy as np

from .svgf_common import F32, SVGF_VARIANCE_EPS, f32, luminance, phi_depth, shifted, weight

KERNEL = (F32(1.0), F32(2.0 / 3.0), F32(1.0 / 6.0))


def centre_variance(var: np.ndarray, usable: np.ndarray) -> np.ndarray:
    """3x3 Gaussian (1/4, 1/8, 1/16) of `var` over usable pixels, renormalised."""
    s = np.zeros_like(var)
    wsum = np.zeros_like(var)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            k = F32((0.5 if dx == 0 else 0.25) * (0.5 if dy == 0 else 0.25))
            vq, _ = shifted(var, dx, dy)
            uq, _ = shifted(usable, dx, dy, fill=False)
            s += np.where(uq, k * vq, 0.0).astype(F32)
            wsum += np.where(uq, k, 0.0).astype(F32)
    return (s / np.where(wsum > 0, wsum, 1.0)).astype(F32)


def atrous_iteration(src_diffuse, src_specular, step, svgf_depth_grad, depth, normal, object_id, *, sigma_z=1.0,
                     sigma_n=128.0, sigma_l=4.0, has_specular=True) -> tuple[np.ndarray, np.ndarray]:
    cd, cs = f32(src_diffuse), f32(src_specular)
    z, n, oid, grad = f32(depth), f32(normal)[..., :3], f32(object_id), f32(svgf_depth_grad)
    usable = oid >= 0.0
    outs = []
    for c in ((cd, cs) if has_specular else (cd,)):
        var = centre_variance(c[..., 3], usable)
        phi_l = (F32(sigma_l) * np.sqrt(np.maximum(var, 0.0) + SVGF_VARIANCE_EPS)).astype(F32)
        l = luminance(c)
        wsum = np.ones(z.shape, F32)
        acc = c.copy()
        for dy in range(-2, 3):
            for dx in range(-2, 3):
                if dx == 0 and dy == 0:
                    continue
                ox, oy = step * dx, step * dy
                uq, _ = shifted(usable, ox, oy, fill=False)
                zq, _ = shifted(z, ox, oy)
                nq, _ = shifted(n, ox, oy)
                cq, _ = shifted(c, ox, oy)
                hk = KERNEL[abs(dx)] * KERNEL[abs(dy)]
                phi_z = phi_depth(sigma_z, grad, ox, oy, z)
                with np.errstate(divide="ignore", invalid="ignore"):
                    wt = hk * weight(z, zq, phi_z, n, nq, sigma_n, l, luminance(cq), phi_l)
                wt = np.where(uq, wt, 0.0).astype(F32)
                wsum += wt
                acc += np.concatenate([wt[..., None] * cq[..., :3], (wt * wt * cq[..., 3])[..., None]], axis=-1)
        out = np.concatenate([acc[..., :3] / wsum[..., None], (acc[..., 3] / (wsum * wsum))[..., None]], axis=-1)
        outs.append(np.where(usable[..., None], out, c).astype(F32))
    if not has_specular:
        outs.append(cs)
    return outs[0], outs[1]


def svgf_atrous(src_diffuse, src_specular, svgf_depth_grad, depth, normal, object_id, *, iterations=5,
                feedback_tap=0, sigma_z=1.0, sigma_n=128.0, sigma_l=4.0, has_specular=True) -> dict:
    d, s = f32(src_diffuse), f32(src_specular)
    out = {}
    for i in range(iterations):
        d, s = atrous_iteration(d, s, 1 << i, svgf_depth_grad, depth, normal, object_id, sigma_z=sigma_z,
                                sigma_n=sigma_n, sigma_l=sigma_l, has_specular=has_specular)
        if i == feedback_tap:
            out["svgf_history_diffuse"], out["svgf_history_specular"] = d, s
    out["diffuse"], out["specular"] = d, s
    return out

"""NumPy oracle of glsl/svgf_variance.glsl: spatial variance estimate where the history is short.

    d, s = svgf_variance(svgf_diffuse, svgf_specular, svgf_moments, svgf_history_len,
                         svgf_depth_grad, depth, normal, object_id, ...)

returns the H x W x 4 (colour, variance) buffers the pass writes (svgf_diffuse_b, svgf_specular_b).
"""
from __future__ import annotations

import numpy as np

from .svgf_common import F32, f32, luminance, phi_depth, sanitize, shifted, weight


def svgf_variance(svgf_diffuse, svgf_specular, svgf_moments, svgf_history_len, svgf_depth_grad, depth, normal,
                  object_id, *, min_history=4.0, radius=3, sigma_z=1.0, sigma_n=128.0, sigma_l=4.0,
                  has_specular=True) -> tuple[np.ndarray, np.ndarray]:
    cd, cs, mom = f32(svgf_diffuse), f32(svgf_specular), f32(svgf_moments)
    length, grad = f32(svgf_history_len), f32(svgf_depth_grad)
    z, n, oid = f32(depth), f32(normal)[..., :3], f32(object_id)
    h, w = z.shape
    passthrough = (oid < 0.0) | (length >= F32(min_history))
    ld, ls = luminance(cd), luminance(cs)
    acc = {k: np.zeros((h, w, 3), F32) for k in ("cd", "cs")}
    macc = {k: np.zeros((h, w, 2), F32) for k in ("d", "s")}
    wsum = {k: np.zeros((h, w), F32) for k in ("d", "s")}
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            oq, inside = shifted(oid, dx, dy, fill=-1.0)
            ok = inside & (oq >= 0.0)
            zq, _ = shifted(z, dx, dy)
            nq, _ = shifted(n, dx, dy)
            mq, _ = shifted(mom, dx, dy)
            phi_z = phi_depth(sigma_z, grad, dx, dy, z)
            with np.errstate(divide="ignore", invalid="ignore"):
                for key, c, l, msl in (("d", cd, ld, slice(0, 2)), ("s", cs, ls, slice(2, 4))):
                    if key == "s" and not has_specular:
                        continue
                    cq, _ = shifted(c[..., :3], dx, dy)
                    wt = weight(z, zq, phi_z, n, nq, sigma_n, l, luminance(cq), F32(sigma_l))
                    wt = np.where(ok, wt, 0.0).astype(F32)
                    acc["c" + key] += wt[..., None] * cq
                    macc[key] += wt[..., None] * mq[..., msl]
                    wsum[key] += wt
    boost = (F32(min_history) / np.maximum(length, F32(1.0))).astype(F32)
    outs = []
    for key, c in (("d", cd), ("s", cs)):
        ws = np.maximum(wsum[key], F32(1e-6))
        col = acc["c" + key] / ws[..., None]
        m = macc[key] / ws[..., None]
        var = sanitize(((m[..., 1] - m[..., 0] * m[..., 0]) * boost).astype(F32))
        est = np.concatenate([col, var[..., None]], axis=-1).astype(F32)
        outs.append(np.where(passthrough[..., None], c, est).astype(F32))
    if not has_specular:
        outs[1] = cs
    return outs[0], outs[1]

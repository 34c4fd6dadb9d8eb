"""NumPy oracle of glsl/svgf_temporal.glsl: SVGF's reprojection and temporal accumulation.

    out = svgf_temporal(diffuse, specular, motion, depth, normal, object_id, history=None, ...)

`history` (None on the first frame) holds the previous frame's `svgf_history_diffuse`,
`svgf_history_specular` (H x W x 3+), `svgf_moments` (H x W x 4), `svgf_history_len`
(H x W) and `svgf_gbuffer` (H x W x 4). Returns the buffers the pass writes:
svgf_diffuse, svgf_specular (H x W x 4: colour, variance), svgf_moments, svgf_history_len,
svgf_gbuffer, svgf_depth_grad (H x W x 2).
"""
from __future__ import annotations

import numpy as np

from .svgf_common import F32, f32, gather, luminance, oct_decode, oct_encode, sanitize, shifted


def depth_gradient(depth: np.ndarray, object_id: np.ndarray) -> np.ndarray:
    """Per axis the smaller one-sided depth difference over non-sky neighbours (forward first)."""
    z = f32(depth)
    grad = np.zeros(z.shape + (2,), dtype=F32)
    for axis, (ax, ay) in enumerate(((1, 0), (0, 1))):
        best = np.zeros_like(z)
        found = np.zeros(z.shape, dtype=bool)
        for s in (1, -1):
            zq, inside = shifted(z, s * ax, s * ay)
            idq, _ = shifted(f32(object_id), s * ax, s * ay, fill=-1.0)
            ok = inside & (idq >= 0.0)
            d = (F32(s) * (zq - z)).astype(F32)
            take = ok & (~found | (np.abs(d) < np.abs(best)))
            best = np.where(take, d, best)
            found |= ok
        grad[..., axis] = best
    return grad


def svgf_temporal(diffuse, specular, motion, depth, normal, object_id, history=None, *, alpha=0.2,
                  moments_alpha=0.2, max_history=32.0, depth_tolerance=10.0, normal_tolerance=0.9,
                  has_specular=True) -> dict:
    h, w = depth.shape[:2]
    z, n, oid = f32(depth), f32(normal)[..., :3], f32(object_id)
    sky = oid < 0.0
    grad = depth_gradient(z, oid)
    cd = sanitize(f32(diffuse)[..., :3])
    cs = sanitize(f32(specular)[..., :3]) if has_specular else np.zeros((h, w, 3), F32)

    prev_d = np.zeros((h, w, 3), F32)
    prev_s = np.zeros((h, w, 3), F32)
    prev_m = np.zeros((h, w, 4), F32)
    prev_len = np.zeros((h, w), F32)
    success = np.zeros((h, w), dtype=bool)
    if history is not None:
        hist = {"d": f32(history["svgf_history_diffuse"])[..., :3], "s": f32(history["svgf_history_specular"])[..., :3],
                "m": f32(history["svgf_moments"]), "len": f32(history["svgf_history_len"])}
        g_prev = f32(history["svgf_gbuffer"])
        n_prev = oct_decode(g_prev[..., :2])
        z_tol = (F32(depth_tolerance) * (np.abs(grad[..., 0]) + np.abs(grad[..., 1]) + F32(0.01) * z)).astype(F32)
        ys, xs = np.mgrid[0:h, 0:w].astype(F32)
        mo = f32(motion)
        px, py = (xs - mo[..., 0]).astype(F32), (ys - mo[..., 1]).astype(F32)
        usable = np.isfinite(px) & np.isfinite(py) & (np.abs(px) < 1e7) & (np.abs(py) < 1e7)
        px, py = np.where(usable, px, 0.0).astype(F32), np.where(usable, py, 0.0).astype(F32)

        def valid(qx, qy):
            g, inside = gather(g_prev, qx, qy)
            nq, _ = gather(n_prev, qx, qy)
            return (inside & (g[..., 3] == oid) & (np.abs(g[..., 2] - z) <= z_tol)
                    & ((nq * n).sum(axis=-1) >= F32(normal_tolerance)))

        def add(acc, qx, qy, wt):
            for key in ("d", "s", "m", "len"):
                v, _ = gather(hist[key], qx, qy)
                acc[key] = acc[key] + (wt[..., None] * v if v.ndim == 3 else wt * v)

        bx, by = np.floor(px).astype(np.int64), np.floor(py).astype(np.int64)
        fx, fy = (px - bx).astype(F32), (py - by).astype(F32)
        one = F32(1.0)
        taps = (((0, 0), (one - fx) * (one - fy)), ((1, 0), fx * (one - fy)), ((0, 1), (one - fx) * fy), ((1, 1), fx * fy))
        acc = {"d": prev_d, "s": prev_s, "m": prev_m, "len": prev_len}
        sumw = np.zeros((h, w), F32)
        for (ox, oy), wt in taps:
            ok = valid(bx + ox, by + oy) & usable
            wt = np.where(ok, wt, 0.0).astype(F32)
            add(acc, bx + ox, by + oy, wt)
            sumw += wt
        bil = sumw >= F32(0.01)
        safe = np.where(bil, sumw, 1.0).astype(F32)
        for key in acc:
            acc[key] = acc[key] / (safe[..., None] if acc[key].ndim == 3 else safe)

        # Fallback: the valid taps of the 3x3 box around the nearest previous pixel.
        cx, cy = np.floor(px + F32(0.5)).astype(np.int64), np.floor(py + F32(0.5)).astype(np.int64)
        box = {"d": np.zeros_like(prev_d), "s": np.zeros_like(prev_s), "m": np.zeros_like(prev_m),
               "len": np.zeros_like(prev_len)}
        count = np.zeros((h, w), F32)
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                ok = (valid(cx + dx, cy + dy) & usable).astype(F32)
                add(box, cx + dx, cy + dy, ok)
                count += ok
        fb = ~bil & (count > 0)
        safe_c = np.where(count > 0, count, 1.0).astype(F32)
        for key in acc:
            c = safe_c[..., None] if acc[key].ndim == 3 else safe_c
            b = (fb[..., None] if acc[key].ndim == 3 else fb)
            bb = (bil[..., None] if acc[key].ndim == 3 else bil)
            acc[key] = np.where(bb, acc[key], np.where(b, box[key] / c, 0.0)).astype(F32)
        prev_d, prev_s, prev_m, prev_len = acc["d"], acc["s"], acc["m"], acc["len"]
        success = (bil | fb) & usable

    length = np.where(success, np.minimum(F32(max_history), prev_len + F32(1.0)), F32(1.0)).astype(F32)
    a = np.where(success, np.maximum(F32(alpha), F32(1.0) / length), F32(1.0)).astype(F32)
    am = np.where(success, np.maximum(F32(moments_alpha), F32(1.0) / length), F32(1.0)).astype(F32)
    ld, ls = luminance(cd), luminance(cs)
    cur_m = np.stack([ld, ld * ld, ls, ls * ls], axis=-1).astype(F32)
    m = (prev_m * (F32(1.0) - am[..., None]) + cur_m * am[..., None]).astype(F32)
    od = (prev_d * (F32(1.0) - a[..., None]) + cd * a[..., None]).astype(F32)
    os_ = (prev_s * (F32(1.0) - a[..., None]) + cs * a[..., None]).astype(F32)
    var_d = sanitize((m[..., 1] - m[..., 0] * m[..., 0]).astype(F32))
    var_s = sanitize((m[..., 3] - m[..., 2] * m[..., 2]).astype(F32))

    skyc = sky[..., None]
    out = {
        "svgf_diffuse": np.where(skyc, 0.0, np.concatenate([od, var_d[..., None]], axis=-1)).astype(F32),
        "svgf_specular": np.where(skyc, 0.0, np.concatenate([os_, var_s[..., None]], axis=-1)).astype(F32),
        "svgf_moments": np.where(skyc, 0.0, m).astype(F32),
        "svgf_history_len": np.where(sky, 0.0, length).astype(F32),
        "svgf_gbuffer": np.where(skyc, np.array([0, 0, 0, -1], F32),
                                 np.concatenate([oct_encode(n), z[..., None], oid[..., None]], axis=-1)).astype(F32),
        "svgf_depth_grad": np.where(skyc, 0.0, grad).astype(F32),
    }
    return out

"""Oracle of stage 4, temporal recursive NLM (glsl/rnlm_temporal.glsl; eq. 2, Ali & Hardie 2017).

`fuse` is the main dispatch (block matching against the previous output, the in-frame NLM
sum, the recursion); `guide` the second one (block means of the new history). Inputs are
dicts of buffer name -> H x W x C arrays as mgl_gi.buffers.BufferPool.read returns them;
`params` is the pass's Params, `camera` the camera uniforms, `velocities` the objects'
velocities (N x 3) indexed by object id.
"""
from __future__ import annotations

import numpy as np

from .screen import (clamp_luminance, gather, luminance, pixel_footprint, sanitize, shift, view_depth)

EPS_VAR = 1e-6
CAP_FLOOR = 1e-3


def guide(history_diffuse, history_specular, variance, history_geometry, history_normal,
          block_radius: int = 1) -> np.ndarray:
    """H x W x 4: block mean of lum(diffuse), its variance, the same for specular; the block is
    the part of the (2r+1)^2 on the pixel's surface (same object id, n.n' >= 0.8)."""
    h, w = history_diffuse.shape[:2]
    ld, ls = luminance(history_diffuse), luminance(history_specular)
    oid = history_geometry[..., 3]
    n = history_normal[..., :3]
    acc = np.zeros((h, w, 4))
    count = np.zeros((h, w))
    for dy in range(-block_radius, block_radius + 1):
        for dx in range(-block_radius, block_radius + 1):
            sd, m = shift(ld, dx, dy)
            ss, _ = shift(ls, dx, dy)
            v, _ = shift(variance[..., :2], dx, dy)
            oq, _ = shift(oid, dx, dy)
            nq, _ = shift(n, dx, dy)
            m = m & (np.abs(oq - oid) <= 0.5)
            if dx or dy:
                m = m & (np.sum(nq * n, -1) >= 0.8)
            acc += np.stack([sd, v[..., 0], ss, v[..., 1]], axis=-1) * m[..., None]
            count += m
    out = acc.copy()
    out[..., 0] /= count
    out[..., 2] /= count
    out[..., 1] /= count * count
    out[..., 3] /= count * count
    return out


def _ring_cap(lum, ok, k_ring):
    """k times the mean of the valid 3x3 values without the three largest (fewer than 6: the largest)."""
    vals = []
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            l, m = shift(lum, dx, dy)
            o, _ = shift(ok, dx, dy, False)
            vals.append(np.where(m & o, l, np.nan))
    v = np.stack(vals, -1)
    c = np.sum(~np.isnan(v), -1)
    s = np.nansum(v, -1)
    top = -np.sort(-np.nan_to_num(v, nan=0.0), axis=-1)        # descending, missing as 0
    robust = np.where(c >= 6, (s - top[..., 0] - top[..., 1] - top[..., 2]) / np.maximum(c - 3, 1),
                      np.where(c > 1, (s - top[..., 0]) / np.maximum(c - 1, 1), s))
    return k_ring * robust + CAP_FLOOR


def _box_stats(lum, ok, radius):
    """Sum, sum of squares and count of valid values in a (2r+1)^2 box."""
    s = np.zeros(lum.shape[:2])
    s2 = np.zeros(lum.shape[:2])
    c = np.zeros(lum.shape[:2])
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            l, m = shift(lum, dx, dy)
            o, _ = shift(ok, dx, dy, False)
            m = m & o
            s += np.where(m, l, 0.0)
            s2 += np.where(m, l * l, 0.0)
            c += m
    return s, s2, c


def _spatial_variance(lum, ok):
    s, s2, c = _box_stats(lum, ok, 1)
    return np.where(c > 1.0, np.maximum(s2 - s * s / np.maximum(c, 1.0), 0.0) / np.maximum(c - 1.0, 1.0), 0.0)


def fuse(inp: dict, params, camera: dict, velocities: np.ndarray, reset: bool, static: bool,
         has_specular: bool = True) -> dict:
    """The outputs of the main dispatch: history_*_next, variance_next, confidence.

    `reset`: the history is not used (no valid previous frame, or params.reuse_history off:
    the pass then restarts every frame, which is all that flag does).
    """
    P = params
    pos = inp["position"].astype(np.float64)
    h, w = pos.shape[:2]
    hit = pos[..., 3] > 0.0
    p = pos[..., :3]
    n = inp["normal"][..., :3].astype(np.float64)
    rough = inp["material"][..., 0].astype(np.float64)
    oid = inp["object_id"][..., 0].astype(np.float64)
    fp = pixel_footprint(view_depth(p, camera), camera, h)
    rough_t = np.clip(rough / P.rough_ref, 0.0, 1.0)

    yd, okd = sanitize(inp["diffuse"].astype(np.float64))
    if has_specular:
        ys, oks = sanitize(inp["specular"].astype(np.float64))
    else:
        ys, oks = np.zeros_like(yd), np.ones((h, w), bool)
    ok = okd & oks
    ld, ls = luminance(yd), luminance(ys)
    cap_d, cap_s = _ring_cap(ld, ok, P.k_ring), _ring_cap(ls, ok, P.k_ring)

    b = P.block_radius
    # Block means for the block matching; every value capped with the *centre* pixel's cap.
    sb_d = np.zeros((h, w))
    sb_s = np.zeros((h, w))
    cb = np.zeros((h, w))
    for dy in range(-b, b + 1):
        for dx in range(-b, b + 1):
            l1, m = shift(ld, dx, dy)
            l2, _ = shift(ls, dx, dy)
            o, _ = shift(ok, dx, dy, False)
            m = m & o
            sb_d += np.where(m, np.minimum(l1, cap_d), 0.0)
            sb_s += np.where(m, np.minimum(l2, cap_s), 0.0)
            cb += m
    yb_d = np.where(cb > 0, sb_d / np.maximum(cb, 1.0), 0.0)
    yb_s = np.where(cb > 0, sb_s / np.maximum(cb, 1.0), 0.0)
    nb = np.maximum(cb, 1.0)

    # Block matching.
    found = np.zeros((h, w), bool)
    bx = np.tile(np.arange(w), (h, 1))
    by = np.tile(np.arange(h)[:, None], (1, w))
    conf_d = np.zeros((h, w))
    conf_s = np.zeros((h, w))
    if not reset:
        if static:
            found[:] = True
            conf_d[:] = conf_s[:] = 1.0
        else:
            ix = np.tile(np.arange(w), (h, 1)) + 0.5
            iy = np.tile(np.arange(h)[:, None], (1, w)) + 0.5
            prev = np.stack([ix, iy], -1) - inp["motion"][..., :2].astype(np.float64)
            base = np.floor(prev).astype(np.int64)
            vel = np.asarray(velocities, dtype=np.float64)[np.clip((oid + 0.5).astype(np.int64), 0, len(velocities) - 1)]
            p_exp = p - vel
            # spatial variance of the *uncapped* tile values (the GLSL computes it before capping)
            sv_yd, sv_ys = _spatial_variance(ld, ok), _spatial_variance(ls, ok)
            best_cost = np.full((h, w), np.inf)
            R = P.search_radius
            for dy in range(-R, R + 1):
                for dx in range(-R, R + 1):
                    qx, qy = base[..., 0] + dx, base[..., 1] + dy
                    hg, on = gather(inp["history_geometry"].astype(np.float64), qx, qy)
                    hn, _ = gather(inp["history_normal"].astype(np.float64), qx, qy)
                    g, _ = gather(inp["rnlm_guide"].astype(np.float64), qx, qy)
                    var_yd, var_ys = sv_yd / nb, sv_ys / nb
                    nd = np.sum(n * hn[..., :3], -1)
                    plane = np.abs(np.sum(n * (hg[..., :3] - p_exp), -1)) / (P.plane_tol * fp)
                    valid = on & hit & (np.abs(hg[..., 3] - oid) <= 0.5) & (nd >= P.normal_tol) & (plane <= 3.0)
                    zd = (g[..., 0] - yb_d) ** 2 / (g[..., 1] + var_yd + EPS_VAR)
                    zs = (g[..., 2] - yb_s) ** 2 / (g[..., 3] + var_ys + EPS_VAR)
                    ox, oy = qx + 0.5 - prev[..., 0], qy + 0.5 - prev[..., 1]
                    cost = (plane ** 2 + (1.0 - nd) / (1.0 - P.normal_tol) + P.subpixel_weight * (ox * ox + oy * oy)
                            + P.radiance_weight * (zd + zs))
                    better = valid & (cost < best_cost)
                    best_cost = np.where(better, cost, best_cost)
                    bx = np.where(better, qx, bx)
                    by = np.where(better, qy, by)
                    t = np.clip((nd - P.normal_tol) / (0.5 * (1.0 + P.normal_tol) - P.normal_tol), 0.0, 1.0)
                    cg = np.clip(1.5 - 0.5 * plane, 0.0, 1.0) * t * t * (3.0 - 2.0 * t)
                    conf_d = np.where(better, cg * np.exp(-np.maximum(zd - P.reject_z2, 0.0) / P.reject_z2), conf_d)
                    conf_s = np.where(better, cg * np.exp(-np.maximum(zs - P.reject_z2, 0.0) / P.reject_z2), conf_s)
                    found |= better

    h_d, _ = gather(inp["history_diffuse"][..., :3].astype(np.float64), bx, by)
    h_s, _ = gather(inp["history_specular"][..., :3].astype(np.float64), bx, by)
    mom, _ = gather(inp["history_moments"].astype(np.float64), bx, by)
    var_prev, _ = gather(inp["variance"][..., :2].astype(np.float64), bx, by)
    length, _ = gather(inp["history_length"][..., :2].astype(np.float64), bx, by)
    f = found[..., None]
    h_d, h_s, mom, var_prev = np.where(f, h_d, 0.0), np.where(f, h_s, 0.0), np.where(f, mom, 0.0), np.where(f, var_prev, 0.0)
    n_d = np.where(found, length[..., 0] * conf_d, 0.0)
    n_s = np.where(found, length[..., 1] * conf_s, 0.0)
    if not static:
        n_d = np.minimum(n_d, P.n_max)
        n_s = np.minimum(n_s, P.n_max_spec + (P.n_max - P.n_max_spec) * rough_t)
    bad_d = ~(np.all(np.isfinite(h_d), -1) & np.isfinite(mom[..., 0]) & np.isfinite(mom[..., 1]) & np.isfinite(var_prev[..., 0]))
    bad_s = ~(np.all(np.isfinite(h_s), -1) & np.isfinite(mom[..., 2]) & np.isfinite(mom[..., 3]) & np.isfinite(var_prev[..., 1]))
    n_d, n_s = np.where(bad_d, 0.0, n_d), np.where(bad_s, 0.0, n_s)
    h_d, h_s = np.where(bad_d[..., None], 0.0, h_d), np.where(bad_s[..., None], 0.0, h_s)
    mom[..., 0:2] = np.where(bad_d[..., None], 0.0, mom[..., 0:2])
    mom[..., 2:4] = np.where(bad_s[..., None], 0.0, mom[..., 2:4])
    var_prev[..., 0] = np.where(bad_d, 0.0, var_prev[..., 0])
    var_prev[..., 1] = np.where(bad_s, 0.0, var_prev[..., 1])

    # Firefly caps, raised by the history.
    sig_d = np.sqrt(np.maximum(mom[..., 1] - mom[..., 0] ** 2, 0.0))
    sig_s = np.sqrt(np.maximum(mom[..., 3] - mom[..., 2] ** 2, 0.0))
    cap_d = np.where(n_d > 0, np.maximum(cap_d, mom[..., 0] + P.k_hist * sig_d * np.sqrt(n_d + 1.0)), cap_d)
    cap_s = np.where(n_s > 0, np.maximum(cap_s, mom[..., 2] + P.k_hist * sig_s * np.sqrt(n_s + 1.0)), cap_s)

    # The tile: every value capped with its *centre* pixel's cap. Build the shifted, capped views.
    r_in = P.inframe_radius
    T = r_in + b
    tiles = {}
    for dy in range(-T, T + 1):
        for dx in range(-T, T + 1):
            vd, m = shift(yd, dx, dy)
            vs, _ = shift(ys, dx, dy)
            o, _ = shift(ok, dx, dy, False)
            tiles[dx, dy] = (clamp_luminance(vd, cap_d), clamp_luminance(vs, cap_s), m & o)

    def tile_block_mean(cx, cy, spec):
        s = np.zeros((h, w))
        c = np.zeros((h, w))
        for yy in range(-b, b + 1):
            for xx in range(-b, b + 1):
                vd, vs, m = tiles[cx + xx, cy + yy]
                s += np.where(m, luminance(vs if spec else vd), 0.0)
                c += m
        return np.where(c > 0, s / np.maximum(c, 1.0), 0.0)

    def tile_spatial_variance(spec):
        s = np.zeros((h, w))
        s2 = np.zeros((h, w))
        c = np.zeros((h, w))
        for yy in (-1, 0, 1):
            for xx in (-1, 0, 1):
                vd, vs, m = tiles[xx, yy]
                l = luminance(vs if spec else vd)
                s += np.where(m, l, 0.0)
                s2 += np.where(m, l * l, 0.0)
                c += m
        return np.where(c > 1.0, np.maximum(s2 - s * s / np.maximum(c, 1.0), 0.0) / np.maximum(c - 1.0, 1.0), 0.0)

    sv_d, sv_s = tile_spatial_variance(False), tile_spatial_variance(True)
    vb_d, vb_s = sv_d / nb, sv_s / nb
    yc_d, yc_s = tile_block_mean(0, 0, False), tile_block_mean(0, 0, True)
    lam_d = P.lam / (1.0 + n_d)
    lam_s = P.lam / (1.0 + n_s) * rough_t
    sum_d = np.zeros((h, w, 3))
    sum_s = np.zeros((h, w, 3))
    w_d = np.zeros((h, w))
    w2_d = np.zeros((h, w))
    w_s = np.zeros((h, w))
    w2_s = np.zeros((h, w))
    k2 = P.k_inframe ** 2
    for dy in range(-r_in, r_in + 1):
        for dx in range(-r_in, r_in + 1):
            vd, vs, m = tiles[dx, dy]
            if dx == 0 and dy == 0:
                wd = np.where(m, 1.0, 0.0)
                ws = wd.copy()
            else:
                pq, _ = shift(pos, dx, dy)
                nq, _ = shift(inp["normal"][..., :3].astype(np.float64), dx, dy)
                m = m & (pq[..., 3] > 0.0)
                plane = np.abs(np.sum(n * (pq[..., :3] - p), -1)) / (P.plane_sigma * fp)
                g = np.exp(-plane ** 2) * np.maximum(np.sum(n * nq, -1), 0.0) ** P.normal_power
                bd = tile_block_mean(dx, dy, False) - yc_d
                bs = tile_block_mean(dx, dy, True) - yc_s
                dd = (bd * bd - 2.0 * vb_d) / (EPS_VAR + k2 * 2.0 * vb_d)
                ds = (bs * bs - 2.0 * vb_s) / (EPS_VAR + k2 * 2.0 * vb_s)
                wd = np.where(m, lam_d * g * np.exp(-np.maximum(dd, 0.0)), 0.0)
                ws = np.where(m, lam_s * g * np.exp(-np.maximum(ds, 0.0)), 0.0)
            sum_d += wd[..., None] * vd
            w_d += wd
            w2_d += wd * wd
            sum_s += ws[..., None] * vs
            w_s += ws
            w2_s += ws * ws

    vc_d, vc_s, center_ok = tiles[0, 0]
    out = {}
    res = {}
    for key, S_sum, W, W2, hh, nn, cen, sv, mslice, vi in (
            ("d", sum_d, w_d, w2_d, h_d, n_d, vc_d, sv_d, slice(0, 2), 0),
            ("s", sum_s, w_s, w2_s, h_s, n_s, vc_s, sv_s, slice(2, 4), 1)):
        has = W > 0
        S = S_sum / np.where(has, W, 1.0)[..., None]
        l = luminance(np.where(center_ok[..., None], cen, S))
        e = np.where(has[..., None], (nn[..., None] * hh + S) / (nn[..., None] + 1.0), hh)
        m_old = mom[..., mslice]
        m_new = np.where(has[..., None], (nn[..., None] * m_old + np.stack([l, l * l], -1)) / (nn[..., None] + 1.0), m_old)
        sigma2 = sv + (np.maximum(m_new[..., 1] - m_new[..., 0] ** 2, 0.0) - sv) * np.minimum(1.0, (nn + 1.0) / 4.0)
        Ws = np.where(has, W, 1.0)
        ratio = np.where(W2 > 0, np.clip((W2 / Ws) / Ws, 0.0, 1.0), 1.0)
        v_new = np.where(has, (nn * nn * var_prev[..., vi] + sigma2 * ratio) / (nn + 1.0) ** 2, var_prev[..., vi])
        len_new = np.where(has, nn + 1.0, nn)
        res[key] = (e, m_new, v_new, len_new)

    z = np.zeros((h, w))
    hit3 = hit[..., None]
    out["history_diffuse_next"] = np.where(hit3, np.concatenate([res["d"][0], np.ones((h, w, 1))], -1), 0.0)
    out["history_specular_next"] = np.where(hit3, np.concatenate([res["s"][0], np.ones((h, w, 1))], -1), 0.0)
    out["history_moments_next"] = np.where(hit3, np.concatenate([res["d"][1], res["s"][1]], -1), 0.0)
    out["history_length_next"] = np.where(hit3, np.stack([res["d"][3], res["s"][3]], -1), 0.0)
    out["variance_next"] = np.where(hit3, np.stack([res["d"][2], res["s"][2]], -1), 0.0)
    out["confidence"] = np.where(hit3, np.stack([np.where(found, conf_d, z), np.where(found, conf_s, z)], -1), 0.0)
    geo = np.concatenate([p, oid[..., None]], -1)
    out["history_geometry_next"] = np.where(hit3, geo, np.array([0.0, 0.0, 0.0, -1.0]))
    out["history_normal_next"] = np.where(hit3, np.concatenate([n, rough[..., None]], -1), 0.0)
    return out

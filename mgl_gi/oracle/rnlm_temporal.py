"""Oracle of stage 4, temporal recursive NLM (eq. 2, Ali & Hardie 2017).

`fuse` is the main dispatch (glsl/rnlm_temporal.glsl: block matching against the previous
output, the in-frame NLM sum, the recursion); `guide` the second one
(glsl/rnlm_temporal_guide.glsl: block means of the new history). `fuse` follows the
shader's steps and its split: what the diffuse and specular lobes do not share is a
`Lobe` each, and each per-lobe step is one function called for both. Inputs are dicts of
buffer name -> H x W x C arrays as mgl_gi.buffers.BufferPool.read returns them (the
history buffers: last frame's halves); `params` is the pass's Params, `camera` the camera
uniforms, `velocities` the objects' velocities (N x 3) indexed by object id.
"""
from __future__ import annotations

from dataclasses import dataclass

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


@dataclass
class Lobe:
    """One lobe (diffuse or specular) through `fuse`, H x W arrays: the shader's Lobe."""
    y: np.ndarray                 # this frame's sanitized input, H x W x 3
    lum: np.ndarray               # its luminance
    cap: np.ndarray               # firefly cap (ring, then raised by the history)
    yb: np.ndarray = None         # block mean of the capped luminance (the BMA's)
    conf: np.ndarray = None       # reprojection confidence
    h: np.ndarray = None          # the previous output at p_k(i), H x W x 3
    mom: np.ndarray = None        # its luminance moments, H x W x 2
    var: np.ndarray = None        # the variance of its estimate
    n: np.ndarray = None          # history length after confidence and the motion cap
    tiles: dict = None            # (dx, dy) -> this frame's input there, capped with the centre's cap
    sv: np.ndarray = None         # sample variance of the capped 3x3
    sum: np.ndarray = None        # the in-frame sum: sum w y (H x W x 3), sum w, sum w^2
    w: np.ndarray = None
    w2: np.ndarray = None


def _bma_block_means(d: Lobe, s: Lobe, ok, b: int) -> np.ndarray:
    """Each lobe's block mean under the ring cap (every value capped with the centre pixel's
    cap); returns the block's sample count, at least 1."""
    h, w = ok.shape
    sb_d, sb_s, cb = np.zeros((h, w)), np.zeros((h, w)), np.zeros((h, w))
    for dy in range(-b, b + 1):
        for dx in range(-b, b + 1):
            l1, m = shift(d.lum, dx, dy)
            l2, _ = shift(s.lum, dx, dy)
            o, _ = shift(ok, dx, dy, False)
            m = m & o
            sb_d += np.where(m, np.minimum(l1, d.cap), 0.0)
            sb_s += np.where(m, np.minimum(l2, s.cap), 0.0)
            cb += m
    d.yb = np.where(cb > 0, sb_d / np.maximum(cb, 1.0), 0.0)
    s.yb = np.where(cb > 0, sb_s / np.maximum(cb, 1.0), 0.0)
    return np.maximum(cb, 1.0)


def _block_z2(guide_mean, guide_var, yb, var_y):
    """A lobe's block distance as a squared z-score (the guide against this frame's block mean)."""
    return (guide_mean - yb) ** 2 / (guide_var + var_y + EPS_VAR)


def _reprojection_confidence(cg, z2, reject_z2):
    return cg * np.exp(-np.maximum(z2 - reject_z2, 0.0) / reject_z2)


def _block_match(inp, P, geo, velocities, d: Lobe, s: Lobe, ok, nb):
    """The least-cost candidate around the reverse-reprojected position: (found, bx, by); sets
    each lobe's confidence."""
    p, n, hit, oid, fp = geo["p"], geo["n"], geo["hit"], geo["oid"], geo["fp"]
    h, w = hit.shape
    found = np.zeros((h, w), bool)
    bx, by = np.tile(np.arange(w), (h, 1)), np.tile(np.arange(h)[:, None], (1, w))
    ix = np.tile(np.arange(w), (h, 1)) + 0.5
    iy = np.tile(np.arange(h)[:, None], (1, w)) + 0.5
    prev = np.stack([ix, iy], -1) - inp["motion"][..., :2].astype(np.float64)
    base = np.floor(prev).astype(np.int64)
    vel = np.asarray(velocities, dtype=np.float64)[np.clip((oid + 0.5).astype(np.int64), 0, len(velocities) - 1)]
    p_exp = p - vel
    # the noise of the block means: the spatial variance of the *uncapped* tile values over the block size
    var_yd, var_ys = _spatial_variance(d.lum, ok) / nb, _spatial_variance(s.lum, ok) / nb
    best_cost = np.full((h, w), np.inf)
    R = P.search_radius
    for dy in range(-R, R + 1):
        for dx in range(-R, R + 1):
            qx, qy = base[..., 0] + dx, base[..., 1] + dy
            hg, on = gather(inp["history_geometry"].astype(np.float64), qx, qy)
            hn, _ = gather(inp["history_normal"].astype(np.float64), qx, qy)
            g, _ = gather(inp["rnlm_guide"].astype(np.float64), qx, qy)
            nd = np.sum(n * hn[..., :3], -1)
            plane = np.abs(np.sum(n * (hg[..., :3] - p_exp), -1)) / (P.plane_tol * fp)
            valid = on & hit & (np.abs(hg[..., 3] - oid) <= 0.5) & (nd >= P.normal_tol) & (plane <= 3.0)
            zd, zs = _block_z2(g[..., 0], g[..., 1], d.yb, var_yd), _block_z2(g[..., 2], g[..., 3], s.yb, var_ys)
            ox, oy = qx + 0.5 - prev[..., 0], qy + 0.5 - prev[..., 1]
            cost = (plane ** 2 + (1.0 - nd) / (1.0 - P.normal_tol) + P.subpixel_weight * (ox * ox + oy * oy)
                    + P.radiance_weight * (zd + zs))
            better = valid & (cost < best_cost)
            best_cost = np.where(better, cost, best_cost)
            bx, by = np.where(better, qx, bx), np.where(better, qy, by)
            t = np.clip((nd - P.normal_tol) / (0.5 * (1.0 + P.normal_tol) - P.normal_tol), 0.0, 1.0)
            cg = np.clip(1.5 - 0.5 * plane, 0.0, 1.0) * t * t * (3.0 - 2.0 * t)
            d.conf = np.where(better, _reprojection_confidence(cg, zd, P.reject_z2), d.conf)
            s.conf = np.where(better, _reprojection_confidence(cg, zs, P.reject_z2), s.conf)
            found |= better
    return found, bx, by


def _fetch_history(l: Lobe, inp, value: str, channel: int, found, bx, by, n_cap):
    """The lobe's previous output at (bx, by): value, moments, variance, and history length
    times confidence, capped at n_cap (None: no cap); a poisoned history is dropped."""
    f = found[..., None]
    hv, _ = gather(inp[value][..., :3].astype(np.float64), bx, by)
    mom, _ = gather(inp["history_moments"][..., 2 * channel:2 * channel + 2].astype(np.float64), bx, by)
    var, _ = gather(inp["variance"][..., channel].astype(np.float64), bx, by)
    length, _ = gather(inp["history_length"][..., channel].astype(np.float64), bx, by)
    l.h, l.mom, l.var = np.where(f, hv, 0.0), np.where(f, mom, 0.0), np.where(found, var, 0.0)
    l.n = np.where(found, length * l.conf, 0.0)
    if n_cap is not None:
        l.n = np.minimum(l.n, n_cap)
    bad = ~(np.all(np.isfinite(l.h), -1) & np.all(np.isfinite(l.mom), -1) & np.isfinite(l.var))
    l.n, l.var = np.where(bad, 0.0, l.n), np.where(bad, 0.0, l.var)
    l.h, l.mom = np.where(bad[..., None], 0.0, l.h), np.where(bad[..., None], 0.0, l.mom)


def _raise_cap(l: Lobe, k_hist: float):
    """The ring's firefly cap, raised by what the history has seen: mean + k sigma sqrt(n + 1)."""
    sig = np.sqrt(np.maximum(l.mom[..., 1] - l.mom[..., 0] ** 2, 0.0))
    l.cap = np.where(l.n > 0, np.maximum(l.cap, l.mom[..., 0] + k_hist * sig * np.sqrt(l.n + 1.0)), l.cap)


def _capped_tiles(l: Lobe, T: int):
    """The lobe's input at every tile offset, capped with the centre pixel's cap."""
    l.tiles = {(dx, dy): clamp_luminance(shift(l.y, dx, dy)[0], l.cap)
               for dy in range(-T, T + 1) for dx in range(-T, T + 1)}


def _tile_block_mean(l: Lobe, masks, cx, cy, b):
    h, w = l.cap.shape
    s, c = np.zeros((h, w)), np.zeros((h, w))
    for yy in range(-b, b + 1):
        for xx in range(-b, b + 1):
            m = masks[cx + xx, cy + yy]
            s += np.where(m, luminance(l.tiles[cx + xx, cy + yy]), 0.0)
            c += m
    return np.where(c > 0, s / np.maximum(c, 1.0), 0.0)


def _tile_spatial_variance(l: Lobe, masks):
    h, w = l.cap.shape
    s, s2, c = np.zeros((h, w)), np.zeros((h, w)), np.zeros((h, w))
    for yy in (-1, 0, 1):
        for xx in (-1, 0, 1):
            m = masks[xx, yy]
            v = luminance(l.tiles[xx, yy])
            s += np.where(m, v, 0.0)
            s2 += np.where(m, v * v, 0.0)
            c += m
    return np.where(c > 1.0, np.maximum(s2 - s * s / np.maximum(c, 1.0), 0.0) / np.maximum(c - 1.0, 1.0), 0.0)


def _inframe_weight(lam, g, block_diff, vb, k2):
    """One neighbour's NLM weight (variance-cancelling block distance over the block means' noise)."""
    dist = (block_diff * block_diff - 2.0 * vb) / (EPS_VAR + k2 * 2.0 * vb)
    return lam * g * np.exp(-np.maximum(dist, 0.0))


def _accumulate(l: Lobe, w, v):
    l.sum += w[..., None] * v
    l.w += w
    l.w2 += w * w


def _inframe_sum(inp, P, geo, masks, nb, d: Lobe, s: Lobe):
    """The in-frame sum of eq. 2 for both lobes; the G-buffer weight is shared, the centre weighs 1."""
    pos, p, n, fp = geo["pos"], geo["p"], geo["n"], geo["fp"]
    h, w = fp.shape
    b, r_in = P.block_radius, P.inframe_radius
    vb_d, vb_s = d.sv / nb, s.sv / nb
    yc_d, yc_s = _tile_block_mean(d, masks, 0, 0, b), _tile_block_mean(s, masks, 0, 0, b)
    lam_d, lam_s = P.lam / (1.0 + d.n), P.lam / (1.0 + s.n) * geo["rough_t"]
    k2 = P.k_inframe ** 2
    for l in (d, s):
        l.sum, l.w, l.w2 = np.zeros((h, w, 3)), np.zeros((h, w)), np.zeros((h, w))
    for dy in range(-r_in, r_in + 1):
        for dx in range(-r_in, r_in + 1):
            m = masks[dx, dy]
            if dx == 0 and dy == 0:
                wd = np.where(m, 1.0, 0.0)
                ws = wd.copy()
            else:
                pq, _ = shift(pos, dx, dy)
                nq, _ = shift(inp["normal"][..., :3].astype(np.float64), dx, dy)
                m = m & (pq[..., 3] > 0.0)
                plane = np.abs(np.sum(n * (pq[..., :3] - p), -1)) / (P.plane_sigma * fp)
                g = np.exp(-plane ** 2) * np.maximum(np.sum(n * nq, -1), 0.0) ** P.normal_power
                wd = np.where(m, _inframe_weight(lam_d, g, _tile_block_mean(d, masks, dx, dy, b) - yc_d, vb_d, k2), 0.0)
                ws = np.where(m, _inframe_weight(lam_s, g, _tile_block_mean(s, masks, dx, dy, b) - yc_s, vb_s, k2), 0.0)
            _accumulate(d, wd, d.tiles[dx, dy])
            _accumulate(s, ws, s.tiles[dx, dy])


def _recurse(l: Lobe, center_ok):
    """e_k = (n e_{k-1} + S_k) / (n + 1) and its moments, variance and length; all-zero weights
    keep the history. Returns (e, moments, variance, length)."""
    nn = l.n
    has = l.w > 0
    S = l.sum / np.where(has, l.w, 1.0)[..., None]
    lum = luminance(np.where(center_ok[..., None], l.tiles[0, 0], S))
    e = np.where(has[..., None], (nn[..., None] * l.h + S) / (nn[..., None] + 1.0), l.h)
    m_new = np.where(has[..., None], (nn[..., None] * l.mom + np.stack([lum, lum * lum], -1)) / (nn[..., None] + 1.0),
                     l.mom)
    sigma2 = l.sv + (np.maximum(m_new[..., 1] - m_new[..., 0] ** 2, 0.0) - l.sv) * np.minimum(1.0, (nn + 1.0) / 4.0)
    Ws = np.where(has, l.w, 1.0)
    ratio = np.where(l.w2 > 0, np.clip((l.w2 / Ws) / Ws, 0.0, 1.0), 1.0)
    v_new = np.where(has, (nn * nn * l.var + sigma2 * ratio) / (nn + 1.0) ** 2, l.var)
    return e, m_new, v_new, np.where(has, nn + 1.0, nn)


def fuse(inp: dict, params, camera: dict, velocities: np.ndarray, reset: bool, static: bool,
         has_specular: bool = True) -> dict:
    """The outputs of the main dispatch, by buffer name: this frame's history_* and variance
    (the halves it writes) and confidence.

    `reset`: the history is not used (no valid previous frame, or params.reuse_history off:
    the pass then restarts every frame, which is all that flag does).
    """
    P = params
    pos = inp["position"].astype(np.float64)
    h, w = pos.shape[:2]
    p = pos[..., :3]
    geo = {"pos": pos, "p": p, "hit": pos[..., 3] > 0.0, "n": inp["normal"][..., :3].astype(np.float64),
           "oid": inp["object_id"][..., 0].astype(np.float64), "fp": pixel_footprint(view_depth(p, camera), camera, h)}
    rough = inp["material"][..., 0].astype(np.float64)
    geo["rough_t"] = np.clip(rough / P.rough_ref, 0.0, 1.0)

    # 1. The input, the ring caps and the block means for the block matching.
    yd, okd = sanitize(inp["diffuse"].astype(np.float64))
    if has_specular:
        ys, oks = sanitize(inp["specular"].astype(np.float64))
    else:
        ys, oks = np.zeros_like(yd), np.ones((h, w), bool)
    ok = okd & oks
    d, s = (Lobe(y, luminance(y), None) for y in (yd, ys))
    d.cap, s.cap = _ring_cap(d.lum, ok, P.k_ring), _ring_cap(s.lum, ok, P.k_ring)
    nb = _bma_block_means(d, s, ok, P.block_radius)

    # 2. The previous output at p_k(i).
    d.conf, s.conf = np.zeros((h, w)), np.zeros((h, w))
    found = np.zeros((h, w), bool)
    bx, by = np.tile(np.arange(w), (h, 1)), np.tile(np.arange(h)[:, None], (1, w))
    if not reset:
        if static:
            found[:] = True
            d.conf[:] = s.conf[:] = 1.0
        else:
            found, bx, by = _block_match(inp, P, geo, velocities, d, s, ok, nb)
    _fetch_history(d, inp, "history_diffuse", 0, found, bx, by, None if static else P.n_max)
    _fetch_history(s, inp, "history_specular", 1, found, bx, by,
                   None if static else P.n_max_spec + (P.n_max - P.n_max_spec) * geo["rough_t"])

    # 3. Firefly caps raised by the history; the tile capped with them, its spatial variance.
    T = P.inframe_radius + P.block_radius
    masks = {(dx, dy): shift(ok, dx, dy, False)[0] & shift(ok, dx, dy)[1]
             for dy in range(-T, T + 1) for dx in range(-T, T + 1)}
    for l in (d, s):
        _raise_cap(l, P.k_hist)
        _capped_tiles(l, T)
        l.sv = _tile_spatial_variance(l, masks)

    # 4. The in-frame sum of eq. 2.
    _inframe_sum(inp, P, geo, masks, nb, d, s)

    # 5. The recursion.
    center_ok = masks[0, 0]
    (e_d, m_d, v_d, len_d), (e_s, m_s, v_s, len_s) = _recurse(d, center_ok), _recurse(s, center_ok)

    hit3 = geo["hit"][..., None]
    one = np.ones((h, w, 1))
    zero = np.zeros((h, w))
    return {
        "history_diffuse": np.where(hit3, np.concatenate([e_d, one], -1), 0.0),
        "history_specular": np.where(hit3, np.concatenate([e_s, one], -1), 0.0),
        "history_moments": np.where(hit3, np.concatenate([m_d, m_s], -1), 0.0),
        "history_length": np.where(hit3, np.stack([len_d, len_s], -1), 0.0),
        "variance": np.where(hit3, np.stack([v_d, v_s], -1), 0.0),
        "confidence": np.where(hit3, np.stack([np.where(found, d.conf, zero), np.where(found, s.conf, zero)], -1), 0.0),
        "history_geometry": np.where(hit3, np.concatenate([p, geo["oid"][..., None]], -1), np.array([0.0, 0.0, 0.0, -1.0])),
        "history_normal": np.where(hit3, np.concatenate([geo["n"], rough[..., None]], -1), 0.0),
    }

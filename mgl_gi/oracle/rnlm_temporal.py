"""Oracle of stage 4, temporal recursive NLM (eq. 2, Ali & Hardie 2017).

`fuse` is the main dispatch (glsl/rnlm_temporal.glsl: the history resampled over the
reprojected footprint with per-texel confidence, a virtual motion for reflections, the
radiance test, the in-frame NLM sum, the recursion); `guide` the second one
(glsl/rnlm_temporal_guide.glsl: block means of the new history), with `contact` its contact
flag. `fuse` follows the
shader's steps and its split: what the diffuse and specular lobes do not share is a
`Lobe` each, and each per-lobe step is one function called for both. Inputs are dicts of
buffer name -> H x W x C arrays as mgl_gi.buffers.BufferPool.read returns them (the
history buffers: last frame's halves); `params` is the pass's Params, `camera` the camera
uniforms (this frame's and the previous frame's camera and jitter), `velocities` the
objects' velocities (N x 3) indexed by object id. Written from the maths, float64.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .lib.shadow import across_shadow_edge, codes_of, stops
from .screen import (camera_ray, clamp_luminance, gather, luminance, pixel_footprint, project, sample_points,
                     sanitize, shift, view_depth)

EPS_VAR = 1e-6
CAP_FLOOR = 1e-3
MIN_FOOTPRINT = 0.01
MAX_MAGNIFICATION = 2.0
INF = 1e30


def oct_encode(n: np.ndarray) -> np.ndarray:
    """Unit vectors (... x 3) -> octahedral coordinates (... x 2), Cigolle et al. 2014."""
    n = n / np.maximum(np.abs(n).sum(-1, keepdims=True), 1e-20)
    wrap = (1.0 - np.abs(n[..., 1::-1])) * np.where(n[..., :2] >= 0.0, 1.0, -1.0)
    return np.where(n[..., 2:3] >= 0.0, n[..., :2], wrap)


def oct_decode(e: np.ndarray) -> np.ndarray:
    z = 1.0 - np.abs(e[..., 0]) - np.abs(e[..., 1])
    wrap = (1.0 - np.abs(e[..., ::-1])) * np.where(e >= 0.0, 1.0, -1.0)
    xy = np.where(z[..., None] < 0.0, wrap, e)
    v = np.concatenate([xy, z[..., None]], -1)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _smoothstep(e0, e1, x):
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def guide(rnlm_lum, history_geometry, block_radius: int = 1) -> np.ndarray:
    """H x W x 4: block mean of lum(diffuse), its variance, the same for specular, from the
    (lum, var) pairs of `rnlm_lum`; the block is the part of the (2r+1)^2 on the pixel's
    surface (same object id, n.n' >= 0.8, both from this frame's history_geometry)."""
    h, w = rnlm_lum.shape[:2]
    oid = history_geometry[..., 3].astype(np.float64)
    n = oct_decode(history_geometry[..., :2].astype(np.float64))
    acc = np.zeros((h, w, 4))
    count = np.zeros((h, w))
    for dy in range(-block_radius, block_radius + 1):
        for dx in range(-block_radius, block_radius + 1):
            v, m = shift(rnlm_lum[..., :4].astype(np.float64), dx, dy)
            oq, _ = shift(oid, dx, dy)
            nq, _ = shift(n, dx, dy)
            m = m & (np.abs(oq - oid) <= 0.5)
            if dx or dy:
                m = m & (np.sum(nq * n, -1) >= 0.8)
            acc += v * m[..., None]
            count += m
    return np.stack([acc[..., 0] / count, acc[..., 1] / count ** 2, acc[..., 2] / count, acc[..., 3] / count ** 2], -1)


def contact(history_geometry, camera: dict, plane_min: float, plane_max: float) -> np.ndarray:
    """H x W bool, the guide's contact flag: a surface pixel with a 3x3 neighbour (not the sky)
    whose point lies between plane_min and plane_max pixel footprints in front of the pixel's
    tangent plane, both points rebuilt from their samples' view depths (sample_points)."""
    h = history_geometry.shape[0]
    g = history_geometry.astype(np.float64)
    oid = g[..., 3]
    n = oct_decode(g[..., :2])
    p = sample_points(g, camera)
    fp = pixel_footprint(view_depth(p, camera), camera, h)
    flag = np.zeros(oid.shape, bool)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dx == 0 and dy == 0:
                continue
            pq, m = shift(p, dx, dy)
            oq, _ = shift(oid, dx, dy, fill=-1.0)
            signed = np.sum(n * (pq - p), -1) / np.maximum(fp, 1e-30)     # fp 0: the sky, masked
            flag |= m & (oq >= 0.0) & (signed > plane_min) & (signed < plane_max)
    return flag & (oid >= 0.0)


def _ring_cap(lum, ok, k_ring, drop):
    """k times the mean of the valid 3x3 values without the `drop` largest (fewer than 2 drop
    valid values: without the largest)."""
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
    robust = np.where(c >= 2 * drop, (s - top[..., :drop].sum(-1)) / np.maximum(c - drop, 1),
                      np.where(c > 1, (s - top[..., 0]) / np.maximum(c - 1, 1), s))
    return k_ring * robust + CAP_FLOOR


def _tile_stats(lum, masks, cap):
    """Mean and sample variance of min(lum, the centre pixel's cap) over the valid 3x3."""
    h, w = lum.shape
    s, s2, c = np.zeros((h, w)), np.zeros((h, w)), np.zeros((h, w))
    for (dx, dy), m in masks.items():
        l = np.minimum(shift(lum, dx, dy)[0], cap)
        s += np.where(m, l, 0.0)
        s2 += np.where(m, l * l, 0.0)
        c += m
    mean = np.where(c > 0, s / np.maximum(c, 1.0), 0.0)
    var = np.where(c > 1, np.maximum(s2 - s * s / np.maximum(c, 1.0), 0.0) / np.maximum(c - 1.0, 1.0), 0.0)
    return mean, var


@dataclass
class Lobe:
    """One lobe (diffuse or specular) through `fuse`, H x W arrays: the shader's Lobe."""
    y: np.ndarray                 # this frame's sanitized input, H x W x 3
    lum: np.ndarray               # its luminance
    cap: np.ndarray               # firefly cap (ring, then raised by the history)
    yb: np.ndarray = None         # 3x3 mean under the ring cap (the radiance test's)
    var_yb: np.ndarray = None     # its noise
    conf: np.ndarray = None       # reprojection confidence
    h: np.ndarray = None          # the previous output at p_k(i), H x W x 3
    mom: np.ndarray = None        # its luminance moments E[l], E[l^2], H x W x 2
    n: np.ndarray = None          # history length after confidence and the motion cap
    yc: np.ndarray = None         # 3x3 mean under the final cap
    sv: np.ndarray = None         # 3x3 sample variance under the final cap
    sum: np.ndarray = None        # the in-frame sum: sum w y (H x W x 3), sum w, sum w^2
    w: np.ndarray = None
    w2: np.ndarray = None


def _block_z2(guide_mean, guide_var, l: Lobe):
    return (guide_mean - l.yb) ** 2 / (guide_var + l.var_yb + EPS_VAR)


def _radiance_confidence(z2, reject_z2):
    return np.exp(-np.maximum(z2 - reject_z2, 0.0) / reject_z2)


def _previous_position(qx, qy, depth, camera, w, h):
    """Last frame's sample point of history texel (qx, qy): its view depth along the ray through
    its film point (the previous camera and jitter)."""
    jx, jy = camera.get("u_prev_jitter", (0.0, 0.0))
    d = camera_ray(np.stack([qx + 0.5 + jx, qy + 0.5 + jy], -1).astype(np.float64), camera, w, h, "u_prev_cam")
    fwd = np.asarray(camera["u_prev_cam_forward"], np.float64)
    return np.asarray(camera["u_prev_cam_pos"], np.float64) + d * (depth / (d @ fwd))[..., None]


def _footprint(P, p_before, n, oid, fp, hist_geo, normal_tol, plane_test, plane_tol, camera):
    """The 2 x 2 texels around the points P (H x W x 2, pixels) of last frame's image: their
    coordinates, bilinear weights times geometric confidence, and the summed weight."""
    h, w = oid.shape
    c = P - 0.5
    base = np.floor(c).astype(np.int64)
    t = c - base
    texels, weights = [], []
    for k in range(4):
        ox, oy = k & 1, k >> 1
        qx, qy = base[..., 0] + ox, base[..., 1] + oy
        b = (t[..., 0] if ox else 1.0 - t[..., 0]) * (t[..., 1] if oy else 1.0 - t[..., 1])
        g, on = gather(hist_geo, qx, qy)
        nd = np.sum(n * oct_decode(g[..., :2]), -1)
        conf = _smoothstep(normal_tol, 0.5 * (1.0 + normal_tol), nd)
        valid = on & (np.abs(g[..., 3] - oid) <= 0.5) & (nd >= normal_tol)
        if plane_test:
            pp = _previous_position(qx, qy, g[..., 2] * camera.get("u_depth_unit", 1.0), camera, w, h)
            plane = np.abs(np.sum(n * (pp - p_before), -1)) / (plane_tol * fp)
            valid &= plane <= 3.0
            conf = conf * np.clip(1.5 - 0.5 * plane, 0.0, 1.0)
        wk = np.where(valid, b * conf, 0.0)
        texels.append((np.clip(qx, 0, w - 1), np.clip(qy, 0, h - 1)))
        weights.append(wk)
    return texels, weights, sum(weights)


def _unit(d):
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def _view_cosine(p, p_before, camera):
    """The cosine between the directions towards this frame's camera and last frame's."""
    return np.sum(_unit(np.asarray(camera["u_prev_cam_pos"], np.float64) - p_before)
                  * _unit(np.asarray(camera["u_cam_pos"], np.float64) - p), -1)


def _specular_view_confidence(view_cos, rough, lobes, min_alpha):
    """exp(-theta^2 / (lobes alpha)^2), alpha = max(roughness^2, min_alpha), theta^2 taken as
    2 (1 - cos): the reflection turns with the view, over a GGX lobe about 2 alpha wide."""
    lobe = lobes * np.maximum(rough * rough, min_alpha)
    return np.exp(-2.0 * np.maximum(1.0 - view_cos, 0.0) / np.maximum(lobe * lobe, 1e-12))


def _footprint_quality(p, p_before, n, camera, view_cos, view_tol):
    """min(1, MAX_MAGNIFICATION x this frame's pixel area on the surface / last frame's): view
    depth squared over the cosine between the normal and the direction to the camera; times
    the view test, a smoothstep of view_cos (_view_cosine) from view_tol to (1 + view_tol) / 2."""
    to_prev = np.asarray(camera["u_prev_cam_pos"], np.float64) - p_before
    to_now = np.asarray(camera["u_cam_pos"], np.float64) - p
    z_prev = np.maximum(-(to_prev @ np.asarray(camera["u_prev_cam_forward"], np.float64)), 1e-6)
    z_now = np.maximum(view_depth(p, camera), 1e-6)
    cos = lambda d: np.maximum(np.abs(np.sum(n * _unit(d), -1)), 1e-3)  # noqa: E731
    area = np.minimum(1.0, MAX_MAGNIFICATION * (z_now ** 2 * cos(to_prev)) / (z_prev ** 2 * cos(to_now)))
    return area * _smoothstep(view_tol, 0.5 * (1.0 + view_tol), view_cos)


def _resample(history, texels, weights, total):
    out = sum(wk[..., None] * history[qy, qx] for (qx, qy), wk in zip(texels, weights))
    return out / np.maximum(total, 1e-20)[..., None]


def _take_history(l: Lobe, use, value, mean_sigma):
    """Where `use`: the resampled previous output, its length, and moments from mean and sigma;
    a poisoned history is dropped (confidence 0)."""
    mom = np.stack([mean_sigma[..., 0], mean_sigma[..., 1] ** 2 + mean_sigma[..., 0] ** 2], -1)
    bad = ~(np.all(np.isfinite(value), -1) & np.all(np.isfinite(mom), -1))
    take = use & ~bad
    l.h = np.where(take[..., None], value[..., :3], np.where(use[..., None], 0.0, l.h))
    l.n = np.where(take, value[..., 3], np.where(use, 0.0, l.n))
    l.mom = np.where(take[..., None], mom, np.where(use[..., None], 0.0, l.mom))
    l.conf = np.where(use & bad, 0.0, l.conf)


def _raise_cap(l: Lobe, k_hist: float):
    """The ring's firefly cap, raised by what the history has seen: mean + k sigma sqrt(n + 1)."""
    sig = np.sqrt(np.maximum(l.mom[..., 1] - l.mom[..., 0] ** 2, 0.0))
    l.cap = np.where(l.n > 0, np.maximum(l.cap, l.mom[..., 0] + k_hist * sig * np.sqrt(l.n + 1.0)), l.cap)


def _inframe_weight(lam, g, diff, v, k2):
    """One neighbour's NLM weight: its sample's variance-cancelling distance from the centre's block mean."""
    dist = (diff * diff - v) / (EPS_VAR + k2 * v)
    return lam * g * np.exp(-np.maximum(dist, 0.0))


def _inframe_sum(inp, P, geo, masks, nb, d: Lobe, s: Lobe, frame_jitter: bool = False):
    """The in-frame sum of eq. 2 for both lobes over the centre and its four edge neighbours (the
    3x3's cross); the G-buffer weight is shared, the centre weighs 1."""
    pos, p, n, fp = geo["pos"], geo["p"], geo["n"], geo["fp"]
    h, w = fp.shape
    lam_d, lam_s = P.lam / (1.0 + d.n), P.lam / (1.0 + s.n) * geo["rough_t"]
    v_d, v_s = d.sv * (1.0 + 1.0 / nb), s.sv * (1.0 + 1.0 / nb)
    k2 = P.k_inframe ** 2
    for l in (d, s):
        l.sum, l.w, l.w2 = np.zeros((h, w, 3)), np.zeros((h, w)), np.zeros((h, w))
    codes = codes_of(inp) if P.shadow_stop else None
    young = stops(d.n, P.shadow_frames, frame_jitter)
    for (dx, dy), m in masks.items():
        if dx and dy:
            continue                  # the diagonals are not in eps(i)
        vd = clamp_luminance(shift(d.y, dx, dy)[0], d.cap)
        vs = clamp_luminance(shift(s.y, dx, dy)[0], s.cap)
        if dx == 0 and dy == 0:
            wd = np.where(m, 1.0, 0.0)
            ws = wd.copy()
        else:
            pq, _ = shift(pos, dx, dy)
            nq, _ = shift(inp["normal"][..., :3].astype(np.float64), dx, dy)
            m = m & (pq[..., 3] > 0.0)
            if codes is not None:     # the other side of a delta light's shadow edge (lib/shadow.py)
                m = m & ~(young & across_shadow_edge(codes, shift(codes, dx, dy)[0]))
            plane = np.abs(np.sum(n * (pq[..., :3] - p), -1)) / (P.plane_sigma * fp)
            g = np.exp(-plane ** 2) * np.maximum(np.sum(n * nq, -1), 0.0) ** P.normal_power
            wd = np.where(m, _inframe_weight(lam_d, g, luminance(vd) - d.yc, v_d, k2), 0.0)
            ws = np.where(m, _inframe_weight(lam_s, g, luminance(vs) - s.yc, v_s, k2), 0.0)
        for l, wl, v in ((d, wd, vd), (s, ws, vs)):
            l.sum += wl[..., None] * v
            l.w += wl
            l.w2 += wl * wl


def _recurse(l: Lobe, center_ok):
    """e_k = (n e_{k-1} + S_k) / (n + 1), its moments, the variance of its estimate and its
    length; all-zero weights keep the history. Returns (e, moments, variance, length)."""
    nn = l.n
    has = l.w > 0
    S = l.sum / np.where(has, l.w, 1.0)[..., None]
    lum = np.where(center_ok, np.minimum(l.lum, l.cap), luminance(S))
    e = np.where(has[..., None], (nn[..., None] * l.h + S) / (nn[..., None] + 1.0), l.h)
    m_new = np.where(has[..., None], (nn[..., None] * l.mom + np.stack([lum, lum * lum], -1)) / (nn[..., None] + 1.0),
                     l.mom)
    sigma2 = l.sv + (np.maximum(m_new[..., 1] - m_new[..., 0] ** 2, 0.0) - l.sv) * np.minimum(1.0, (nn + 1.0) / 4.0)
    Ws = np.where(has, l.w, 1.0)
    ratio = np.where(l.w2 > 0, np.clip((l.w2 / Ws) / Ws, 0.0, 1.0), 1.0)
    v_keep = np.maximum(l.mom[..., 1] - l.mom[..., 0] ** 2, 0.0) / np.maximum(nn, 1.0)
    v_new = np.where(has, sigma2 * (nn + ratio) / (nn + 1.0) ** 2, v_keep)
    return e, m_new, v_new, np.where(has, nn + 1.0, nn)


def fuse(inp: dict, params, camera: dict, velocities: np.ndarray, reset: bool, static: bool,
         has_specular: bool = True, frame_jitter: bool = False) -> dict:
    """The outputs of the main dispatch, by buffer name: this frame's history_* (the halves it
    writes), rnlm_lum, and the AOVs confidence, history_length and variance.

    `reset`: the history is not used (no valid previous frame, or params.reuse_history off:
    the pass then restarts every frame, which is all that flag does). `frame_jitter`: the shadow
    stop holds for every history length, not only below params.shadow_frames.
    """
    P = params
    pos = inp["position"].astype(np.float64)
    h, w = pos.shape[:2]
    p = pos[..., :3]
    geo = {"pos": pos, "p": p, "hit": pos[..., 3] > 0.0, "n": inp["normal"][..., :3].astype(np.float64),
           "oid": inp["object_id"][..., 0].astype(np.float64), "fp": pixel_footprint(view_depth(p, camera), camera, h)}
    rough = inp["material"][..., 0].astype(np.float64)
    geo["rough_t"] = np.clip(rough / P.rough_ref, 0.0, 1.0)
    n, oid, fp = geo["n"], geo["oid"], geo["fp"]

    # 1. The input, the ring caps and the block means of the radiance test; the reflection distance.
    spec_in = inp["specular"].astype(np.float64)
    yd, okd = sanitize(inp["diffuse"].astype(np.float64))
    if has_specular:
        ys, oks = sanitize(spec_in)
    else:
        ys, oks = np.zeros_like(yd), np.ones((h, w), bool)
    ok = okd & oks
    masks = {(dx, dy): shift(ok, dx, dy, False)[0] & shift(ok, dx, dy)[1] for dy in (-1, 0, 1) for dx in (-1, 0, 1)}
    inv_t, count_t = np.zeros((h, w)), np.zeros((h, w))
    if has_specular:
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                t, on = shift(spec_in[..., 3], dx, dy)
                use = on & (t > 0.0) & (t < INF)
                inv_t += np.where(use, 1.0 / np.where(use, t, 1.0), 0.0)
                count_t += use
    reflection_t = np.where(inv_t > 0, count_t / np.where(inv_t > 0, inv_t, 1.0), 0.0)
    d, s = (Lobe(y, luminance(y), None) for y in (yd, ys))
    nb = np.maximum(sum(m.astype(np.float64) for m in masks.values()), 1.0)
    for l in (d, s):
        l.cap = _ring_cap(l.lum, ok, P.k_ring, P.ring_drop)
        l.yb = _tile_stats(l.lum, masks, l.cap)[0]
        l.var_yb = _tile_stats(l.lum, masks, INF)[1] / nb
        l.conf, l.n = np.zeros((h, w)), np.zeros((h, w))
        l.h, l.mom = np.zeros((h, w, 3)), np.zeros((h, w, 2))

    # 2. The previous output at p_k(i): the surface motion's footprint ...
    ys_, xs_ = np.mgrid[0:h, 0:w].astype(np.float64)
    centre = np.stack([xs_ + 0.5, ys_ + 0.5], -1)
    vel = np.asarray(velocities, dtype=np.float64)[np.clip((oid + 0.5).astype(np.int64), 0, len(velocities) - 1)]
    if static:
        Pk, p_before = centre, p
    else:
        Pk, p_before = centre - inp["motion"][..., :2].astype(np.float64), p - vel
    hist_geo = inp["history_geometry"].astype(np.float64)
    # the history's ids are half floats: its object test takes this frame's id rounded alike
    oid_h = oid.astype(np.float16).astype(np.float64)
    texels, weights, total = _footprint(Pk, p_before, n, oid_h, fp, hist_geo, P.normal_tol, True, P.plane_tol,
                                              camera)
    found = geo["hit"] & (not reset) & (total >= MIN_FOOTPRINT)
    # The history's block means resampled over the footprint, like the history itself.
    g = _resample(inp["rnlm_guide"].astype(np.float64), texels, weights, total)
    mom = _resample(inp["history_moments"].astype(np.float64), texels, weights, total)
    hist_d = _resample(inp["history_diffuse"].astype(np.float64), texels, weights, total)
    c = np.minimum(total, 1.0)
    if not static:
        view_cos = _view_cosine(p, p_before, camera)
        c = c * _footprint_quality(p, p_before, n, camera, view_cos, P.view_tol)
    reject_spec = P.reject_z2_spec + (P.reject_z2 - P.reject_z2_spec) * geo["rough_t"]
    if static:
        d.conf = np.where(found, c, 0.0)
        s.conf = d.conf.copy()
    else:
        # The diffuse block mean's noise: the history block's per-sample variance (the variance
        # of its block mean times its length), taken in over the history's first 3 frames.
        n_hist = np.where(found, hist_d[..., 3], 0.0)
        t = np.minimum(1.0, (n_hist + 1.0) / 4.0)
        d.var_yb = d.var_yb + (np.where(found, g[..., 1], 0.0) * n_hist - d.var_yb) * t
        d.conf = np.where(found, c * _radiance_confidence(_block_z2(g[..., 0], g[..., 1], d), P.reject_z2), 0.0)
        s.conf = np.where(found, c * _radiance_confidence(_block_z2(g[..., 2], g[..., 3], s), reject_spec), 0.0)
    _take_history(d, found, hist_d, mom[..., :2])
    _take_history(s, found, _resample(inp["history_specular"].astype(np.float64), texels, weights, total),
                  mom[..., 2:])
    if has_specular and not static:
        # ... and for reflections the virtual motion's, where it is the more confident.
        view = p - np.asarray(camera["u_cam_pos"], np.float64)
        virtual = p + view / np.linalg.norm(view, axis=-1, keepdims=True) * reflection_t[..., None] - vel
        Pv = project(virtual, camera, w, h, "u_prev_cam") - np.asarray(camera.get("u_jitter", (0.0, 0.0)))
        qv = np.floor(Pv).astype(np.int64)                 # the one texel it lands in
        gq, on = gather(hist_geo, qv[..., 0], qv[..., 1])
        nd = np.sum(n * oct_decode(gq[..., :2]), -1)
        tol = P.virtual_normal_tol
        conf_q = np.where(on & (np.abs(gq[..., 3] - oid_h) <= 0.5) & (nd >= tol), _smoothstep(tol, 0.5 * (1.0 + tol), nd), 0.0)
        gv, _ = gather(inp["rnlm_guide"].astype(np.float64), qv[..., 0], qv[..., 1])
        conf_v = np.where(conf_q >= MIN_FOOTPRINT, np.minimum(conf_q, 1.0)
                          * _radiance_confidence(_block_z2(gv[..., 2], gv[..., 3], s), reject_spec), 0.0)
        use = found & (geo["rough_t"] < 1.0) & (conf_v > s.conf)
        # the surface motion's specular times its view test, after the choice (as the shader)
        s.conf = np.where(use, conf_v, s.conf * _specular_view_confidence(view_cos, rough, P.spec_view_lobes,
                                                                                  P.spec_view_min_alpha))
        hv, _ = gather(inp["history_specular"].astype(np.float64), qv[..., 0], qv[..., 1])
        _take_history(s, use, hv, mom[..., 2:])
    for l, cap in ((d, P.n_max), (s, P.n_max_spec + (P.n_max - P.n_max_spec) * geo["rough_t"])):
        l.n = l.n * l.conf
        if not static:
            l.n = np.minimum(l.n, cap)

    # 3. Firefly caps raised by the history; the 3x3 mean and variance under them.
    for l in (d, s):
        _raise_cap(l, P.k_hist)
        l.yc, l.sv = _tile_stats(l.lum, masks, l.cap)

    # 4. The in-frame sum of eq. 2.
    _inframe_sum(inp, P, geo, masks, nb, d, s, frame_jitter)

    # 5. The recursion.
    center_ok = masks[0, 0]
    (e_d, m_d, v_d, len_d), (e_s, m_s, v_s, len_s) = _recurse(d, center_ok), _recurse(s, center_ok)

    hit = geo["hit"]
    hit3 = hit[..., None]
    sig = lambda m: np.sqrt(np.maximum(m[..., 1] - m[..., 0] ** 2, 0.0))      # noqa: E731
    conf = np.stack([np.where(found, d.conf, 0.0), np.where(found, s.conf, 0.0)], -1)
    return {
        "history_diffuse": np.where(hit3, np.concatenate([e_d, len_d[..., None]], -1), 0.0),
        "history_specular": np.where(hit3, np.concatenate([e_s, len_s[..., None]], -1), 0.0),
        "history_moments": np.where(hit3, np.stack([m_d[..., 0], sig(m_d), m_s[..., 0], sig(m_s)], -1), 0.0),
        "history_geometry": np.where(hit3, np.concatenate([oct_encode(n), (view_depth(p, camera) / camera.get("u_depth_unit", 1.0))[..., None],
                                                           oid[..., None]], -1), np.array([0.0, 0.0, 0.0, -1.0])),
        "rnlm_lum": np.where(hit3, np.stack([luminance(e_d), v_d, luminance(e_s), v_s], -1), 0.0),
        "confidence": np.where(hit3, conf, 0.0),
        "history_length": np.where(hit3, np.stack([len_d, len_s], -1), 0.0),
        "variance": np.where(hit3, np.stack([v_d, v_s], -1), 0.0),
    }

"""Oracle of stage 3, spatial NLM for display (glsl/rnlm_spatial.glsl)."""
from __future__ import annotations

import numpy as np

from .lib.shadow import across_shadow_edge, codes_of, stops
from .rnlm_temporal import oct_decode
from .screen import gather, luminance, pixel_footprint, sample_points, view_depth

EPS_VAR = 1e-6
# The sparse window: the 3x3 ring and the 5x5 ring's edge centres (12 taps instead of 24), and
# with outer_corners that ring's corners (16, SPARSE16_TAPS); rnlm_young's window is SPARSE_TAPS too.
RING_TAPS = [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)]
EDGE_CENTRE_TAPS = [(0, -2), (-2, 0), (2, 0), (0, 2)]
CORNER_TAPS = [(-2, -2), (2, -2), (-2, 2), (2, 2)]
SPARSE_TAPS = RING_TAPS + EDGE_CENTRE_TAPS
SPARSE16_TAPS = SPARSE_TAPS + CORNER_TAPS


def taps(radius: int, sparse: bool, outer_corners: bool = False) -> list[tuple[int, int]]:
    """The window's offsets in steps: every pixel of the (2r+1)^2 but the centre, or (radius 2,
    sparse) SPARSE_TAPS, SPARSE16_TAPS with outer_corners."""
    if sparse and radius == 2:
        return SPARSE16_TAPS if outer_corners else SPARSE_TAPS
    return [(dx, dy) for dy in range(-radius, radius + 1) for dx in range(-radius, radius + 1) if dx or dy]


def _nlm(ui, vi, uj, vj, k):
    d2 = ((ui - uj) ** 2 - (vi + np.minimum(vi, vj))) / (EPS_VAR + k * k * (vi + vj))
    return np.exp(-np.maximum(d2, 0.0))


def _ratio(ai, aj, rmax, strength):
    return np.clip(ai / np.maximum(aj, 1e-4), 1.0 / rmax, rmax) ** strength


def _guide_weight(ai, aj, sigma, relative):
    scale = sigma * (np.maximum(np.maximum(ai, aj), 1e-4) if relative else 1.0)
    return np.exp(-((ai - aj) / scale) ** 2)


def filter(inp: dict, params, camera: dict, has_specular: bool = True, use_ao: bool = False,
           use_do: bool = False, frame_jitter: bool = False) -> dict:
    """denoised_diffuse, denoised_specular (H x W x 4) from the temporal output (its .a the history
    length), the geometry of its samples (history_geometry: octahedral normal, view depth, object
    id), its guide and contact flag (`contact`, H x W bool), the G-buffer's position and material
    (the centre's). The neighbours' fade
    hands over after params.fade_frames, or fade_frames_jitter with the frame jitter."""
    P = params
    pos = inp["position"].astype(np.float64)
    h, w = pos.shape[:2]
    sky = pos[..., 3] <= 0.0
    p = pos[..., :3]
    hg = inp["history_geometry"].astype(np.float64)
    n = oct_decode(hg[..., :2])
    rough = inp["material"][..., 0].astype(np.float64)
    # Each sample's point rebuilt from its view depth along its film point's ray (the jitter's).
    geo = np.concatenate([sample_points(hg, camera), hg[..., 3:4]], -1)   # point, object id (-1: the sky)
    ys_, xs_ = np.mgrid[0:h, 0:w]
    nr = np.concatenate([oct_decode(hg[..., :2]), hg[..., 3:4]], -1)
    fp = pixel_footprint(view_depth(p, camera), camera, h)
    gi = inp["rnlm_guide"].astype(np.float64)
    yd = inp["history_diffuse"][..., :3].astype(np.float64)
    ys = inp["history_specular"][..., :3].astype(np.float64)
    ao = inp["ao"][..., 0].astype(np.float64) if use_ao else None
    do = luminance(inp["do"].astype(np.float64)) if use_do else None
    sig_s = P.radius * np.clip(rough / P.rough_ref, 0.0, 1.0)
    length = np.stack([inp["history_diffuse"][..., 3], inp["history_specular"][..., 3]], -1).astype(np.float64)
    strength = 1.0 / (1.0 + length / P.guide_history)
    fade_n = P.fade_frames_jitter if frame_jitter else P.fade_frames
    fade = fade_n / (fade_n + length)
    sum_d, sum_s = yd.copy(), ys.copy()
    w_d, w_s = np.ones((h, w)), np.ones((h, w))
    # The step between taps: 1, or 2 / 3 pixels for histories shorter than wide_frames / half of it.
    step = 1 + (length[..., 0] < P.wide_frames) + (length[..., 0] < 0.5 * P.wide_frames)
    if P.narrow_at_contacts:     # 1 next to an occluder (the guide's contact flag)
        step = np.where(inp["contact"], 1, step)

    # The occluder tilt (diffuse): occluder taps' offsets summed, the window's first moments.
    occ = np.zeros((h, w, 2))
    m_d = np.zeros((h, w, 2))
    sx_d, sy_d = np.zeros((h, w, 3)), np.zeros((h, w, 3))
    tilt = P.occluder_tilt

    def at(a, dx, dy):
        return gather(a, xs_ + step * dx, ys_ + step * dy)

    codes = codes_of(inp) if P.shadow_stop else None
    young = stops(length[..., 0], P.shadow_frames, frame_jitter)
    for dx, dy in taps(P.radius, P.sparse, P.outer_corners):
        gq, m = at(geo, dx, dy)
        m = m & (gq[..., 3] >= 0.0)
        nq, _ = at(nr, dx, dy)
        signed = np.sum(n * (gq[..., :3] - p), -1) / (P.plane_sigma * fp)
        plane = np.abs(signed)
        is_occ = m & (signed > P.occluder_plane_min) & (signed < P.occluder_plane_max)
        occ += np.where(is_occ[..., None], np.array([dx, dy], np.float64), 0.0)
        if codes is not None:         # across a delta light's shadow edge (lib/shadow.py; occluders counted above)
            m = m & ~(young & across_shadow_edge(codes, at(codes, dx, dy)[0]))
        g = np.exp(-plane ** 2) * np.maximum(np.sum(n * nq[..., :3], -1), 0.0) ** P.normal_power
        m = m & (np.maximum(np.sum(n * nq[..., :3], -1), 0.0) > 0.0)
        gj, _ = at(gi, dx, dy)
        wd = np.where(m, fade[..., 0] * g * _nlm(gi[..., 0], gi[..., 1], gj[..., 0], gj[..., 1], P.k), 0.0)
        vd, _ = at(yd, dx, dy)
        if use_ao:
            aq, _ = at(ao, dx, dy)
            both = (ao >= 0.0) & (aq >= 0.0)          # both have an estimate (ssao: -1 none)
            if P.guide_mode == "weight":
                wd = wd * np.where(both, _guide_weight(ao, aq, P.guide_sigma, False), 1.0)
            else:
                vd = vd * np.where(both, _ratio(ao, aq, P.ratio_max, strength[..., 0]), 1.0)[..., None]
        sum_d += wd[..., None] * vd
        w_d += wd
        m_d += wd[..., None] * np.array([dx, dy], np.float64)
        sx_d += (wd * dx)[..., None] * vd
        sy_d += (wd * dy)[..., None] * vd
        if has_specular:
            spec = m & (sig_s > 0.0) & (np.abs(nq[..., 3] - hg[..., 3]) <= 0.5)     # the same object
            ss = np.where(sig_s > 0, sig_s, 1.0)
            ws = np.where(spec, fade[..., 1] * g * _nlm(gi[..., 2], gi[..., 3], gj[..., 2], gj[..., 3], P.k)
                          * np.exp(-(step * step * (dx * dx + dy * dy)) / (2.0 * ss * ss)), 0.0)
            vs, _ = at(ys, dx, dy)
            if use_do:
                dq, _ = at(do, dx, dy)
                both = (do > 0.0) & (dq > 0.0)
                if P.guide_mode == "weight":
                    ws = ws * np.where(both, _guide_weight(do, dq, P.guide_sigma, True), 1.0)
                else:
                    vs = vs * np.where(both, _ratio(do, dq, P.ratio_max, strength[..., 1]), 1.0)[..., None]
            sum_s += ws[..., None] * vs
            w_s += ws
    # Diffuse weights x (1 + lam.o), lam towards the occluders (0 without).
    occ_len = np.sqrt(np.sum(occ * occ, -1))
    lam = np.where((occ_len > 0.0)[..., None],
                   occ * (tilt / (P.radius * np.sqrt(2.0) * np.maximum(occ_len, 1e-30)))[..., None], 0.0)
    out_d = (sum_d + lam[..., 0:1] * sx_d + lam[..., 1:2] * sy_d) / (w_d + np.sum(lam * m_d, -1))[..., None]
    out_s = sum_s / w_s[..., None]
    out_d = np.where(sky[..., None], yd, out_d)
    out_s = np.where(sky[..., None], ys, out_s)
    one = np.ones((h, w, 1))
    return {"denoised_diffuse": np.concatenate([out_d, one], -1),
            "denoised_specular": np.concatenate([out_s, one], -1)}

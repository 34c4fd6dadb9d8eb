"""Oracle of stage 3a, the young-history filter (glsl/rnlm_young.glsl)."""
from __future__ import annotations

import numpy as np

from .rnlm_temporal import oct_decode
from .lib.shadow import across_shadow_edge, codes_of
from .rnlm_spatial import SPARSE_TAPS
from .screen import camera_axes, gather, pixel_footprint, sample_points

EPS_V = 1e-8
# The B3 spline's 1/16, 1/4, 3/8 per axis over its centre's 3/8, at offsets 0, +-1, +-2.
B3 = {0: 1.0, 1: 2.0 / 3.0, 2: 1.0 / 6.0}


def level(src_d, src_s, inp: dict, params, camera: dict, step: int):
    """One a-trous level with taps `step` pixels apart: (diffuse, specular), H x W x 4, .a the
    history length, from src_* (the history or the previous level's output)."""
    P = params
    hg = inp["history_geometry"].astype(np.float64)
    h, w = hg.shape[:2]
    n = oct_decode(hg[..., :2])
    p = sample_points(hg, camera)
    cam, fwd, _, _, _ = camera_axes(camera)
    sky = hg[..., 3] < 0.0
    fp = np.where(sky, 1.0, pixel_footprint((p - cam) @ fwd, camera, h))
    src_d, src_s = src_d.astype(np.float64), src_s.astype(np.float64)
    n_len = src_d[..., 3]
    young = ~sky & (n_len < 1.0 + P.young_frames)
    a = np.where(young, np.clip(1.0 - (n_len - 1.0) / P.young_frames, 0.0, 1.0), 0.0)
    gi = inp["rnlm_guide"].astype(np.float64)
    # the edge-stopping's sigmas: sigma_l for a 1-frame history, sigma_l_old from 2 frames on
    sigma_l = P.sigma_l + (P.sigma_l_old - P.sigma_l) * np.clip(n_len - 1.0, 0.0, 1.0)
    spec = a * np.clip(inp["material"][..., 0].astype(np.float64) / P.rough_ref, 0.0, 1.0)
    sum_d, sum_s = src_d[..., :3].copy(), src_s[..., :3].copy()
    w_d, w_s = np.ones((h, w)), np.ones((h, w))
    ys, xs = np.mgrid[0:h, 0:w]
    codes = codes_of(inp) if P.shadow_stop else np.zeros((h, w))
    per_tap = np.concatenate([p, hg, gi, src_d[..., :3], src_s[..., :3], codes[..., None]], -1)
    for dx, dy in SPARSE_TAPS:      # 12 taps: the 3x3 ring and the outer ring's edge centres
        t, on = gather(per_tap, xs + step * dx, ys + step * dy)
        pq, gq, gj, vd, vs = t[..., 0:3], t[..., 3:7], t[..., 7:11], t[..., 11:14], t[..., 14:17]
        plane = np.sum(n * (pq - p), -1) / (P.plane_sigma * fp)
        gn = np.maximum(np.sum(n * oct_decode(gq[..., :2]), -1), 0.0) ** 16
        ok = on & (gq[..., 3] >= 0.0) & (gn > 0.0) & ~across_shadow_edge(codes, t[..., 17])   # lib/shadow.py
        g = np.where(ok, B3[abs(dx)] * B3[abs(dy)] * gn * np.exp(-np.minimum(plane ** 2, 1e30)), 0.0)
        sl = sigma_l[..., None] * np.sqrt(gi[..., [1, 3]] + gj[..., [1, 3]] + EPS_V)
        wd = a * g * np.exp(-np.abs(gi[..., 0] - gj[..., 0]) / sl[..., 0])
        same = np.abs(gq[..., 3] - hg[..., 3]) <= 0.5
        ws = np.where(same, spec * g * np.exp(-np.abs(gi[..., 2] - gj[..., 2]) / sl[..., 1]), 0.0)
        sum_d += wd[..., None] * vd
        sum_s += ws[..., None] * vs
        w_d += wd
        w_s += ws
    # stored as half floats rounded to nearest (the history's layout), what the next level reads
    return (_half(np.concatenate([sum_d / w_d[..., None], src_d[..., 3:4]], -1)),
            _half(np.concatenate([sum_s / w_s[..., None], src_s[..., 3:4]], -1)))


def _half(x: np.ndarray) -> np.ndarray:
    """x rounded to the nearest half float (ties to even), as float64."""
    return np.asarray(x, np.float64).astype(np.float16).astype(np.float64)


def filter(inp: dict, params, camera: dict, levels: int | None = None) -> dict:
    """young_diffuse, young_specular (H x W x 4, .a the history length; the pass stores them
    together as young_lobes) from the temporal output (history_diffuse / _specular, .a its
    length), history_geometry (this frame's geometry samples), rnlm_guide (the guide) and the
    G-buffer's material: `levels` (default params.levels) levels, steps 1, 2, 4, ... (the pass's
    schedule; RnlmYoung.frame_levels: params.later_levels after a restart's or a cut's first frame)."""
    d, s = inp["history_diffuse"], inp["history_specular"]
    for i in range(params.levels if levels is None else levels):
        d, s = level(d, s, inp, params, camera, 1 << i)
    return {"young_diffuse": d, "young_specular": s}

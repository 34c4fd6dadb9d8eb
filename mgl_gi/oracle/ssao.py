"""Oracle of stage 5, SSAO on matte surfaces (glsl/ssao.glsl)."""
from __future__ import annotations

import math

import numpy as np

from .screen import interleave_angle, make_basis, pixel_footprint, project, shift, view_depth

GOLDEN_ANGLE = 2.39996323


def _smoothstep(e0, e1, x):
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def raw(inp: dict, params, camera: dict) -> np.ndarray:
    """ao_raw, H x W: 1 - occluded fraction of the hemisphere samples; -1 (no estimate) off
    matte surfaces (glossy, the sky) and where the diffuse history (inp["history_length"]) is
    params.max_history frames or longer."""
    P = params
    pos = inp["position"].astype(np.float64)
    h, w = pos.shape[:2]
    matte = (pos[..., 3] > 0.0) & (inp["material"][..., 3] <= 0.5) & (inp["history_length"] < P.max_history)
    p, n = pos[..., :3], inp["normal"][..., :3].astype(np.float64)
    t, b = make_basis(n)
    zp = view_depth(p, camera)
    depth = inp["depth"][..., 0].astype(np.float64)
    phi0 = interleave_angle(h, w)
    occ = np.zeros((h, w))
    for k in range(P.samples):
        u = (k + 0.5) / P.samples
        r, phi = math.sqrt(u), k * GOLDEN_ANGLE + phi0
        dx, dy, dz = r * np.cos(phi), r * np.sin(phi), math.sqrt(1.0 - u)
        s = p + P.radius * (0.2 + 0.8 * u) * (t * dx[..., None] + b * dy[..., None] + n * dz)
        q = np.floor(project(s, camera, w, h)).astype(np.int64)
        on = (q[..., 0] >= 0) & (q[..., 1] >= 0) & (q[..., 0] < w) & (q[..., 1] < h)
        dq = depth[np.clip(q[..., 1], 0, h - 1), np.clip(q[..., 0], 0, w - 1)]
        qx, qy = np.clip(q[..., 0], 0, w - 1), np.clip(q[..., 1], 0, h - 1)
        below = np.sum(n[qy, qx] * (s - p[qy, qx]), -1) < 0.0
        hit = on & (dq > 0.0) & (dq < view_depth(s, camera) - P.bias * P.radius) & below
        occ += np.where(hit, _smoothstep(0.0, 1.0, P.radius / np.maximum(np.abs(zp - dq), 1e-6)), 0.0)
    return np.where(matte, 1.0 - occ / P.samples, -1.0)


def blur(inp: dict, ao_raw: np.ndarray, camera: dict) -> np.ndarray:
    """ao, H x W: the 3x3 geometry-aware box over ao_raw's estimates (ao_raw >= 0); -1 where
    the pixel has none."""
    pos = inp["position"].astype(np.float64)
    h = pos.shape[0]
    matte = ao_raw >= 0.0
    n = inp["normal"][..., :3].astype(np.float64)
    fp = pixel_footprint(view_depth(pos[..., :3], camera), camera, h)
    s, wsum = ao_raw.astype(np.float64).copy(), np.ones(ao_raw.shape)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dx == 0 and dy == 0:
                continue
            pq, m = shift(pos, dx, dy)
            mq, _ = shift(matte, dx, dy, False)
            nq, _ = shift(n, dx, dy)
            aq, _ = shift(ao_raw.astype(np.float64), dx, dy)
            plane = np.abs(np.sum(n * (pq[..., :3] - pos[..., :3]), -1)) / fp
            wq = np.where(m & mq, np.exp(-plane ** 2) * np.maximum(np.sum(n * nq, -1), 0.0) ** 16.0, 0.0)
            s += wq * aq
            wsum += wq
    return np.where(matte, s / wsum, -1.0)

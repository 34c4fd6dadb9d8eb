"""Oracle of stage 6, SSDO along the specular lobe (glsl/ssdo.glsl)."""
from __future__ import annotations

import math

import numpy as np

from .screen import interleave_angle, make_basis, pixel_footprint, project, shift, view_depth


def raw(inp: dict, params, camera: dict, velocities: np.ndarray, env_radiance, have_prev: bool) -> np.ndarray:
    """do_raw, H x W x 4: mean incoming radiance over the lobe samples, unoccluded fraction."""
    P = params
    pos = inp["position"].astype(np.float64)
    h, w = pos.shape[:2]
    mat = inp["material"].astype(np.float64)
    glossy = (pos[..., 3] > 0.0) & (mat[..., 3] > 0.5) & have_prev
    p, n = pos[..., :3], inp["normal"][..., :3].astype(np.float64)
    wo = np.asarray(camera["u_cam_pos"]) - p
    wo /= np.maximum(np.linalg.norm(wo, axis=-1, keepdims=True), 1e-30)
    t, b = make_basis(n)
    a = np.maximum(mat[..., 0] ** 2, 1e-3)
    phi0 = interleave_angle(h, w)
    origin = p + n * (P.bias * P.radius)
    depth = inp["depth"][..., 0].astype(np.float64)
    oid = inp["object_id"][..., 0].astype(np.float64)
    color = inp["color"][..., :3].astype(np.float64)
    vel = np.asarray(velocities, dtype=np.float64)
    env = np.asarray(env_radiance, dtype=np.float64)

    def occluder_radiance(qx, qy):
        ids = np.clip((oid[qy, qx] + 0.5).astype(np.int64), 0, len(vel) - 1)
        wpt = pos[qy, qx, :3] - vel[ids]
        pp = np.floor(project(wpt, camera, w, h, prefix="u_prev_cam")).astype(np.int64)
        on = (pp[..., 0] >= 0) & (pp[..., 1] >= 0) & (pp[..., 0] < w) & (pp[..., 1] < h)
        c = color[np.clip(pp[..., 1], 0, h - 1), np.clip(pp[..., 0], 0, w - 1)]
        return np.where(on[..., None], c, 0.0)

    total = np.zeros((h, w, 3))
    count = np.zeros((h, w))
    opened = np.zeros((h, w))
    for k in range(P.samples):
        u1 = math.fmod((k + 0.5) * 0.61803398875, 1.0)
        u2 = (k + 0.5) / P.samples
        phi = 2.0 * math.pi * u1 + phi0
        cos2 = (1.0 - u2) / (1.0 + (a * a - 1.0) * u2)
        cos_t, sin_t = np.sqrt(cos2), np.sqrt(np.maximum(0.0, 1.0 - cos2))
        hv = t * (sin_t * np.cos(phi))[..., None] + b * (sin_t * np.sin(phi))[..., None] + n * cos_t[..., None]
        wi = 2.0 * np.sum(wo * hv, -1, keepdims=True) * hv - wo
        valid = glossy & (np.sum(wi * n, -1) > 0.0)
        L = np.broadcast_to(env, (h, w, 3)).copy()
        done = ~valid                       # marching ended (hit, off screen) or never started
        hit = np.zeros((h, w), bool)
        for s in range(1, P.steps + 1):
            f = s / P.steps
            x = origin + wi * (P.radius * f * f)
            q = np.floor(project(x, camera, w, h)).astype(np.int64)
            on = (q[..., 0] >= 0) & (q[..., 1] >= 0) & (q[..., 0] < w) & (q[..., 1] < h)
            qx, qy = np.clip(q[..., 0], 0, w - 1), np.clip(q[..., 1], 0, h - 1)
            done |= ~on
            dq = depth[qy, qx]
            zx = view_depth(x, camera)
            below = np.sum(n[qy, qx] * (x - p[qy, qx]), -1) < 0.0
            new_hit = ~done & (dq > 0.0) & (zx > dq) & (zx - dq < P.thickness) & below
            if np.any(new_hit):
                L = np.where(new_hit[..., None], occluder_radiance(qx, qy), L)
            hit |= new_hit
            done |= new_hit
        total += np.where(valid[..., None], L, 0.0)
        count += valid
        opened += valid & ~hit
    safe = np.maximum(count, 1.0)
    out = np.concatenate([total / safe[..., None], (opened / safe)[..., None]], -1)
    return np.where((count > 0)[..., None], out, 0.0)


def blur(inp: dict, do_raw: np.ndarray, camera: dict) -> np.ndarray:
    """do, H x W x 4: the 3x3 geometry-aware box over do_raw (glossy pixels only)."""
    pos = inp["position"].astype(np.float64)
    h = pos.shape[0]
    glossy = (pos[..., 3] > 0.0) & (inp["material"][..., 3] > 0.5)
    n = inp["normal"][..., :3].astype(np.float64)
    fp = pixel_footprint(view_depth(pos[..., :3], camera), camera, h)
    d = do_raw.astype(np.float64)
    s, wsum = d.copy(), np.ones(d.shape[:2])
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dx == 0 and dy == 0:
                continue
            pq, m = shift(pos, dx, dy)
            gq, _ = shift(glossy, dx, dy, False)
            nq, _ = shift(n, dx, dy)
            dq, _ = shift(d, dx, dy)
            plane = np.abs(np.sum(n * (pq[..., :3] - pos[..., :3]), -1)) / fp
            wq = np.where(m & gq, np.exp(-plane ** 2) * np.maximum(np.sum(n * nq, -1), 0.0) ** 16.0, 0.0)
            s += wq[..., None] * dq
            wsum += wq
    return np.where(glossy[..., None], s / wsum[..., None], 0.0)

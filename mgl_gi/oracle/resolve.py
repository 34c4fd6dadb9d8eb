"""Oracle of the antialiasing after compose (glsl/resolve.glsl), float64, from the maths.

`coverage`: four rotated-grid subsample rays per pixel (traced here, through the scene's
shapes: oracle/lib/shapes.py) say which object covers each quarter of the pixel; a quarter on
the pixel's own object takes the pixel's composed colour, one on another object the colour of
the nearest of the 8 neighbours (by distance from the subsample point, their order computed
here) whose sample saw that object (none: the pixel's own); the pixel is their mean.

`temporal`: temporal antialiasing of jittered frames. Moving: only where the pixel's 3x3 holds
another object than its own (a silhouette may cross it; elsewhere the pixel is this frame's
colour): this frame's colour is the coverage-weighted one (`coverage`), and the 3x3's
neighbours that count are those whose sample is on an object covering the pixel (its own, or
one a subsample ray hit). The previous resolved colour at the pixel centre minus the motion,
Catmull-Rom over 4 x 4 texels where the 2 x 2 nearest all hold a sample depth within the
counted neighbours' range of last-frame depths (widened by depth_tol), else bilinear over
those of the 2 x 2 that do (renormalised), none: no history; clipped towards the counted
neighbours' mean onto mean +- gamma sigma in YCoCg; blended with alpha = max(1 / frames,
alpha) (1 without a history), each side also weighted by 1 / (1 + its displayed luminance)
(Karis 2014: a bright history left behind an emitter fades). Static: the pixel's own texel,
no clipping, alpha at least alpha_static. Returns the colour and the new history (colour,
view depth; 65504 on the sky).

`display`: the tone-mapped sRGB of the resolved colour, as compose's (oracle/compose.py).
"""
from __future__ import annotations

import numpy as np

from ..scene import model as m
from .compose import display  # noqa: F401  (resolve writes its display as compose does)
from .lib.camera import make_view, pixel_grid, ray_directions
from .lib.shapes import trace
from .lib.world import build_world
from .screen import gather, luminance, view_depth

SUBSAMPLES = ((-0.125, -0.375), (0.375, -0.125), (0.125, 0.375), (-0.375, 0.125))   # x right, y down
SKY_DEPTH = 65504.0
NEIGHBOURS = [(dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dx or dy]


def subsample_ids(scene: m.Scene, width: int, height: int, frame: int = 0) -> np.ndarray:
    """H x W x 4: the object each subsample ray of each pixel hits (-1: the sky)."""
    world = build_world(scene, frame)
    view = make_view(scene.camera.at(frame), width, height)
    px, py = pixel_grid(width, height)
    out = []
    for ox, oy in SUBSAMPLES:
        rd = ray_directions(view, np.stack([px + 0.5 + ox, py + 0.5 + oy], axis=1).astype(np.float64))
        _, obj, _ = trace(world, np.tile(view.position, (len(rd), 1)), rd)
        out.append(obj.reshape(height, width))
    return np.stack(out, -1).astype(np.float64)


def coverage(composed: np.ndarray, object_id: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """H x W x 3: the coverage-weighted colour (module doc) from the composed colours, the
    pixels' object ids and the subsample ids (H x W x 4)."""
    h, w = object_id.shape
    c = composed[..., :3].astype(np.float64)
    ys, xs = np.mgrid[0:h, 0:w]
    near = {}
    for dx, dy in NEIGHBOURS:                   # neighbours clamped to the image, as texel fetches are
        qx, qy = np.clip(xs + dx, 0, w - 1), np.clip(ys + dy, 0, h - 1)
        near[dx, dy] = (object_id[qy, qx], c[qy, qx])
    total = np.zeros_like(c)
    for s, (ox, oy) in enumerate(SUBSAMPLES):
        sid = ids[..., s]
        col = np.where((np.abs(sid - object_id) <= 0.5)[..., None], c, np.nan)
        for dx, dy in sorted(NEIGHBOURS, key=lambda d: (d[0] - ox) ** 2 + (d[1] - oy) ** 2):
            nid, ncol = near[dx, dy]
            take = np.isnan(col[..., 0]) & (np.abs(nid - sid) <= 0.5)
            col = np.where(take[..., None], ncol, col)
        total += np.where(np.isnan(col), c, col)
    return total / len(SUBSAMPLES)


def _catmull_rom(t):
    t2, t3 = t * t, t * t * t
    return (-0.5 * t3 + t2 - 0.5 * t, 1.5 * t3 - 2.5 * t2 + 1.0, -1.5 * t3 + 2.0 * t2 + 0.5 * t, 0.5 * t3 - 0.5 * t2)


def _ycocg(c):
    return np.stack([0.25 * c[..., 0] + 0.5 * c[..., 1] + 0.25 * c[..., 2], 0.5 * c[..., 0] - 0.5 * c[..., 2],
                     -0.25 * c[..., 0] + 0.5 * c[..., 1] - 0.25 * c[..., 2]], -1)


def _rgb(y):
    return np.stack([y[..., 0] + y[..., 1] - y[..., 2], y[..., 0] + y[..., 2], y[..., 0] - y[..., 1] - y[..., 2]], -1)


def temporal(inp: dict, params, camera: dict, velocities, frames: int, static: bool, exposure: float = 0.0,
             ids: np.ndarray | None = None):
    """(resolved colour H x W x 3, new history H x W x 4) from `inp`: composed, motion, position,
    object_id (this frame's) and taa_history (last frame's); `exposure` in stops (the blend's
    luminance weights under motion are the displayed luminance's); `ids`: the subsample rays'
    objects (`subsample_ids` of this frame; needed unless static)."""
    P = params
    c = inp["composed"][..., :3].astype(np.float64)
    pos = inp["position"].astype(np.float64)
    hist = inp["taa_history"].astype(np.float64)
    h, w = c.shape[:2]
    ys, xs = np.mgrid[0:h, 0:w]
    if static:
        history = hist[..., :3]
        found = np.full((h, w), frames > 1)
        alpha_min = P.alpha_static
    else:
        oid = inp["object_id"][..., 0] if inp["object_id"].ndim == 3 else inp["object_id"]
        oid = oid.astype(np.float64)
        # Where the 3x3 (clamped to the image) holds another object: the coverage colour, and the
        # neighbours on an object covering the pixel count (the centre's, or a subsample's).
        near = [oid[np.clip(ys + dy, 0, h - 1), np.clip(xs + dx, 0, w - 1)] for dx, dy in NEIGHBOURS]
        mixed = np.any([np.abs(n - oid) > 0.5 for n in near], axis=0)
        sub = np.where(mixed[..., None], np.asarray(ids, np.float64), oid[..., None])
        composed = c                        # the 3x3's statistics: the composed colours
        c = coverage(composed, oid, sub)
        vel = np.asarray(velocities, np.float64)[np.clip((oid + 0.5).astype(np.int64), 0, len(velocities) - 1)]
        before = pos[..., :3] - vel
        z = np.where(pos[..., 3] > 0, (before - np.asarray(camera["u_prev_cam_pos"])) @
                     np.asarray(camera["u_prev_cam_forward"]), SKY_DEPTH)
        m1, m2, cnt = np.zeros((h, w, 3)), np.zeros((h, w, 3)), np.zeros((h, w))
        zlo, zhi = np.full((h, w), np.inf), np.zeros((h, w))
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                yq, on = gather(_ycocg(composed), xs + dx, ys + dy)
                zq, _ = gather(z, xs + dx, ys + dy)
                idq = oid[np.clip(ys + dy, 0, h - 1), np.clip(xs + dx, 0, w - 1)]
                on = on & ((np.abs(idq - oid) <= 0.5) | np.any(np.abs(sub - idq[..., None]) <= 0.5, -1))
                m1 += np.where(on[..., None], yq, 0.0)
                m2 += np.where(on[..., None], yq * yq, 0.0)
                cnt += on
                zlo, zhi = np.where(on, np.minimum(zlo, zq), zlo), np.where(on, np.maximum(zhi, zq), zhi)
        m1 /= cnt[..., None]
        sigma = np.sqrt(np.maximum(m2 / cnt[..., None] - m1 * m1, 0.0))
        zlo, zhi = zlo * (1.0 - P.depth_tol), zhi * (1.0 + P.depth_tol)
        Pk = np.stack([xs + 0.5, ys + 0.5], -1) - inp["motion"][..., :2].astype(np.float64)
        cc = Pk - 0.5
        base = np.floor(cc).astype(np.int64)
        t = cc - base
        wx, wy = _catmull_rom(t[..., 0]), _catmull_rom(t[..., 1])
        cubic, linear = np.zeros((h, w, 3)), np.zeros((h, w, 3))
        w_lin, matched = np.zeros((h, w)), np.zeros((h, w))
        for j in range(4):
            for i in range(4):
                qx, qy = np.clip(base[..., 0] + i - 1, 0, w - 1), np.clip(base[..., 1] + j - 1, 0, h - 1)
                hq = hist[qy, qx]
                cubic += (wx[i] * wy[j])[..., None] * hq[..., :3]
                if 1 <= i <= 2 and 1 <= j <= 2:
                    mq = (hq[..., 3] >= zlo) & (hq[..., 3] <= zhi)
                    b = (t[..., 0] if i == 2 else 1.0 - t[..., 0]) * (t[..., 1] if j == 2 else 1.0 - t[..., 1]) * mq
                    linear += b[..., None] * hq[..., :3]
                    w_lin += b
                    matched += mq
        history = np.maximum(np.where((matched == 4)[..., None], cubic, linear / np.maximum(w_lin, 1e-20)[..., None]),
                             0.0)
        inside = (Pk[..., 0] >= 0) & (Pk[..., 1] >= 0) & (Pk[..., 0] < w) & (Pk[..., 1] < h)
        found = (frames > 1) & (w_lin > 1e-4) & inside
        alpha_min = np.where(mixed, P.alpha, 1.0)
        yh = _ycocg(history)
        d = yh - m1
        r = np.abs(d) / np.maximum(P.gamma * sigma, 1e-7)
        mx = r.max(-1, keepdims=True)
        history = np.maximum(_rgb(np.where(mx > 1.0, m1 + d / np.maximum(mx, 1.0), yh)), 0.0)
    ok = found & np.all(np.isfinite(history), -1)
    alpha = np.where(ok, np.maximum(1.0 / frames, alpha_min), 1.0)[..., None]
    history = np.nan_to_num(history)
    if static:
        resolved = (1.0 - alpha) * history + alpha * c
    else:       # each side also weighs 1 / (1 + its displayed luminance) (Karis 2014)
        expose = 2.0 ** exposure
        w_h = (1.0 - alpha) / (1.0 + expose * luminance(history))[..., None]
        w_c = alpha / (1.0 + expose * luminance(c))[..., None]
        resolved = (w_h * history + w_c * c) / (w_h + w_c)
    depth = np.where(pos[..., 3] > 0, view_depth(pos[..., :3], camera), SKY_DEPTH)
    return resolved, np.concatenate([resolved, depth[..., None]], -1)



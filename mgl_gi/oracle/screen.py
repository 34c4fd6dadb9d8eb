"""Screen-space helpers of the reconstruction oracles (the NumPy side of glsl/lib/screen.glsl).

Images are H x W (x C) arrays, row 0 at the top. `camera` is the dict of uniforms that
mgl_gi.scene.gpu.camera_uniforms returns (u_cam_pos, u_cam_forward, ...).
"""
from __future__ import annotations

import math

import numpy as np

LUMA = np.array([0.2126, 0.7152, 0.0722])


def luminance(c: np.ndarray) -> np.ndarray:
    return c[..., :3] @ LUMA


def shift(a: np.ndarray, dx: int, dy: int, fill=0.0):
    """a at (x + dx, y + dy) for every pixel, and the mask of where that is on screen."""
    h, w = a.shape[:2]
    out = np.full_like(a, fill)
    mask = np.zeros((h, w), dtype=bool)
    ys, yd = slice(max(dy, 0), h + min(dy, 0)), slice(max(-dy, 0), h + min(-dy, 0))
    xs, xd = slice(max(dx, 0), w + min(dx, 0)), slice(max(-dx, 0), w + min(-dx, 0))
    out[yd, xd] = a[ys, xs]
    mask[yd, xd] = True
    return out, mask


def gather(a: np.ndarray, qx: np.ndarray, qy: np.ndarray, fill=0.0):
    """a at integer pixels (qx, qy) (per-pixel arrays), and the on-screen mask."""
    h, w = a.shape[:2]
    ok = (qx >= 0) & (qy >= 0) & (qx < w) & (qy < h)
    out = a[np.clip(qy, 0, h - 1), np.clip(qx, 0, w - 1)].copy()
    out[~ok] = fill
    return out, ok


def camera_axes(camera: dict, prefix: str = "u_cam"):
    tan_key = "u_tan_half_fov" if prefix == "u_cam" else "u_prev_tan_half_fov"
    return (np.asarray(camera[f"{prefix}_pos"]), np.asarray(camera[f"{prefix}_forward"]),
            np.asarray(camera[f"{prefix}_right"]), np.asarray(camera[f"{prefix}_up"]), camera[tan_key])


def project(world: np.ndarray, camera: dict, width: int, height: int, prefix: str = "u_cam") -> np.ndarray:
    """Pixel coordinates (x, y) of world points in the current (or "u_prev_cam") camera;
    -1e6 behind it (glsl: project_current / project_previous)."""
    pos, fwd, right, up, tan = camera_axes(camera, prefix)
    d = world - pos
    z = d @ fwd
    aspect = width / height
    safe = np.where(z > 1e-6, z, 1.0)
    sx = (d @ right) / (safe * tan * aspect)
    sy = (d @ up) / (safe * tan)
    out = np.stack([(sx + 1.0) * 0.5 * width, (1.0 - sy) * 0.5 * height], axis=-1)
    out[z <= 1e-6] = -1e6
    return out


def camera_ray(film: np.ndarray, camera: dict, width: int, height: int, prefix: str = "u_cam") -> np.ndarray:
    """Unit directions (... x 3) through points of the image (... x 2, pixels) of the current
    (or "u_prev_cam") camera (glsl: camera_ray / previous_camera_plane_ray, normalised)."""
    _, fwd, right, up, tan = camera_axes(camera, prefix)
    aspect = width / height
    sx = (2.0 * film[..., 0] / width - 1.0) * tan * aspect
    sy = (1.0 - 2.0 * film[..., 1] / height) * tan
    d = fwd + sx[..., None] * right + sy[..., None] * up
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def sample_points(geometry: np.ndarray, camera: dict) -> np.ndarray:
    """H x W x 3: each pixel's sample point rebuilt from a geometry sample's view depth (its
    z, in u_depth_unit) along its film point's ray (the pixel centre plus the frame's jitter)."""
    h, w = geometry.shape[:2]
    ys, xs = np.mgrid[0:h, 0:w]
    jx, jy = camera.get("u_jitter", (0.0, 0.0))
    ray = camera_ray(np.stack([xs + 0.5 + jx, ys + 0.5 + jy], -1).astype(np.float64), camera, w, h)
    depth = geometry[..., 2] * camera.get("u_depth_unit", 1.0)
    return np.asarray(camera["u_cam_pos"]) + ray * (depth / (ray @ np.asarray(camera["u_cam_forward"])))[..., None]


def view_depth(world: np.ndarray, camera: dict) -> np.ndarray:
    pos, fwd, _, _, _ = camera_axes(camera)
    return (world - pos) @ fwd


def pixel_footprint(z: np.ndarray, camera: dict, height: int) -> np.ndarray:
    return 2.0 * z * camera["u_tan_half_fov"] / height


def sanitize(v: np.ndarray):
    """(value, ok): NaN/Inf pixels dropped (ok False, value 0), negative channels clamped to 0."""
    ok = np.all(np.isfinite(v[..., :3]), axis=-1)
    out = np.where(ok[..., None], np.maximum(np.nan_to_num(v[..., :3], nan=0.0, posinf=0.0, neginf=0.0), 0.0), 0.0)
    return out, ok


def clamp_luminance(v: np.ndarray, cap) -> np.ndarray:
    lum = luminance(v)
    cap = np.broadcast_to(cap, lum.shape)
    scale = np.where(lum > cap, cap / np.where(lum > 0, lum, 1.0), 1.0)
    return v * scale[..., None]


def interleave_angle(height: int, width: int) -> np.ndarray:
    """The 3x3 interleaved rotation angle of every pixel (glsl: interleave_angle)."""
    y, x = np.mgrid[0:height, 0:width]
    k = (x % 3) + 3 * (y % 3)
    return 2.0 * math.pi * (k + 0.5) / 9.0


def make_basis(n: np.ndarray):
    """Duff et al. 2017's orthonormal basis around unit vectors n (... x 3), like lib/common.glsl."""
    s = np.where(n[..., 2] >= 0.0, 1.0, -1.0)
    a = -1.0 / (s + n[..., 2])
    c = n[..., 0] * n[..., 1] * a
    t = np.stack([1.0 + s * n[..., 0] ** 2 * a, s * c, -s * n[..., 0]], axis=-1)
    b = np.stack([c, s + n[..., 1] ** 2 * a, -n[..., 1]], axis=-1)
    return t, b

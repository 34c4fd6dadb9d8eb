"""The pinhole camera of glsl/lib/camera.glsl, in float64.

Basis: forward = normalize(look_at - position); if forward is (anti)parallel to
`up` (|f.up| > 0.999999) `up` becomes +Z, or +X when |forward.z| >= 0.9;
right = normalize(forward x up); up' = right x forward.
A film point (x, y) in pixels (x right, y down, pixel centres at +0.5, row 0
at the top) maps to the direction

    normalize(forward + sx right + sy up'),
    sx = (2 x / W - 1) tan(fov_y / 2) W / H,   sy = (1 - 2 y / H) tan(fov_y / 2).

`project` is its inverse, used for motion vectors against the previous camera.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


@dataclass(frozen=True)
class View:
    """One camera state at one image size."""
    position: np.ndarray
    forward: np.ndarray
    right: np.ndarray
    up: np.ndarray
    tan_half_fov: float
    width: int
    height: int

    @property
    def aspect(self) -> float:
        return self.width / self.height


def make_view(state, width: int, height: int) -> View:
    """The View of a mgl_gi.scene.model.CameraState."""
    pos = np.asarray(state.position, dtype=np.float64)
    forward = _unit(np.asarray(state.look_at, dtype=np.float64) - pos)
    up = _unit(state.up)
    if abs(float(forward @ up)) > 0.999999:
        up = np.array([0.0, 0.0, 1.0]) if abs(forward[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    right = _unit(np.cross(forward, up))
    return View(pos, forward, right, np.cross(right, forward), math.tan(math.radians(state.fov_y) / 2.0),
                int(width), int(height))


def pixel_grid(width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Integer pixel coordinates (x, y) of every pixel, row-major from the top row: two (H*W,) arrays."""
    y, x = np.mgrid[0:height, 0:width]
    return x.ravel(), y.ravel()


def ray_directions(view: View, film: np.ndarray) -> np.ndarray:
    """Unit directions through film points (N, 2) given in pixels."""
    sx = (2.0 * film[:, 0] / view.width - 1.0) * view.tan_half_fov * view.aspect
    sy = (1.0 - 2.0 * film[:, 1] / view.height) * view.tan_half_fov
    d = view.forward[None, :] + sx[:, None] * view.right[None, :] + sy[:, None] * view.up[None, :]
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def project(view: View, d: np.ndarray) -> np.ndarray:
    """Film position (N, 2) in pixels of camera-relative offsets d (N, 3); points at or behind
    the camera plane (z <= 1e-6) land far off screen, at (-1e6, -1e6)."""
    z = d @ view.forward
    ok = z > 1e-6
    zs = np.where(ok, z, 1.0)
    sx = (d @ view.right) / (zs * view.tan_half_fov * view.aspect)
    sy = (d @ view.up) / (zs * view.tan_half_fov)
    out = np.stack([(sx + 1.0) * 0.5 * view.width, (1.0 - sy) * 0.5 * view.height], axis=1)
    out[~ok] = -1e6
    return out

"""Oracle of stage 7 (glsl/compose.glsl): remodulate, add emission, expose, tone map, sRGB.

- Without remodulation (no denoiser ran) the colour is the path tracer's `radiance`.
- With it, colour = emission + kd * diffuse + ks * specular on G-buffer hits
  (position.w > 0), emission alone on the sky; kd, ks are the demodulation factors
  (eq. 7, 8; oracle/lib/brdf.py) of the G-buffer's albedo, material and normal with
  wo = normalize(camera - position); ks only with the specular lobe compiled in.
- A non-finite colour becomes 0; negative channels are clamped to 0: `color`.
- display = sRGB(tonemap(min(color * 2^exposure, 1e6))) (the clamp keeps every tone map
  finite, as in mgl_gi.io.to_display_u8), tone maps: clamp (to [0, 1]), reinhard
  (x / (1 + x)), aces (Narkowicz's fit (x (2.51 x + 0.03)) / (x (2.43 x + 0.59) + 0.14),
  clamped); sRGB: 12.92 c below 0.0031308, else 1.055 c^(1/2.4) - 0.055, of c clamped
  to [0, 1]; 8 bits by rounding c * 255.
"""
from __future__ import annotations

import numpy as np

from ..scene import model as m
from ..scene.features import scene_features
from ..tonemap import TONEMAP_NAMES as TONEMAPS    # the names; the curves are written below
from .lib.brdf import Surfaces, demodulation_factors, normalize


def tonemap(x: np.ndarray, name: str) -> np.ndarray:
    if name not in TONEMAPS:
        raise ValueError(f"unknown tone map '{name}' (choose from {', '.join(TONEMAPS)})")
    if name == "reinhard":
        return x / (1.0 + x)
    if name == "aces":
        return np.clip((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14), 0.0, 1.0)
    if name == "clamp":
        return np.clip(x, 0.0, 1.0)
    raise NotImplementedError(f"the oracle has no curve for the tone map '{name}'")


def srgb_encode(c: np.ndarray) -> np.ndarray:
    c = np.clip(c, 0.0, 1.0)
    return np.where(c >= 0.0031308, 1.055 * np.power(c, 1.0 / 2.4) - 0.055, 12.92 * c)


def remodulate(buffers: dict, camera_position, has_specular: bool = True) -> np.ndarray:
    """emission + kd diffuse + ks specular (H x W x 3) from demodulated buffers and the G-buffer."""
    pos = np.asarray(buffers["position"], np.float64)
    H, W = pos.shape[:2]
    flat = lambda name, c=3: np.asarray(buffers[name], np.float64).reshape(H * W, -1)[:, :c]
    color = flat("emission").copy()
    hit = flat("position", 4)[:, 3] > 0.0
    i = np.nonzero(hit)[0]
    mat = flat("material", 4)[i]
    s = Surfaces(flat("albedo")[i], mat[:, 0], mat[:, 1], mat[:, 2], np.zeros((len(i), 3)))
    wo = normalize(np.asarray(camera_position, np.float64)[None, :] - flat("position")[i])
    kd, ks = demodulation_factors(s, flat("normal")[i], wo, has_specular)
    color[i] += kd * flat("diffuse")[i]
    if has_specular:
        color[i] += ks * flat("specular")[i]
    return color.reshape(H, W, 3)


def compose(buffers: dict, scene: m.Scene, frame: int = 0, denoise: str = "none", exposure: float = 0.0,
            tonemap_name: str = "clamp", remodulated: bool | None = None) -> dict[str, np.ndarray]:
    """color (H x W x 3 float64, linear) and display (H x W x 3 uint8, sRGB) from the frame's buffers.

    `remodulated` defaults to `denoise != "none"` (as the pipeline decides)."""
    if remodulated is None:
        remodulated = denoise != "none"
    if remodulated:
        color = remodulate(buffers, scene.camera.at(frame).position, scene_features(scene).has_specular)
    else:
        color = np.asarray(buffers["radiance"], np.float64)[..., :3].copy()
    color = np.where(np.all(np.isfinite(color), axis=-1, keepdims=True), color, 0.0)
    color = np.maximum(color, 0.0)
    return {"color": color, "display": display(color, exposure, tonemap_name)}


def display(color: np.ndarray, exposure: float = 0.0, tonemap_name: str = "clamp") -> np.ndarray:
    """H x W x 3 uint8: sRGB(tonemap(min(color 2^exposure, 1e6))) (lib/tonemap.glsl display_value;
    resolve writes its display the same way)."""
    exposed = np.minimum(color * 2.0 ** exposure, 1e6)
    return np.rint(srgb_encode(tonemap(exposed, tonemap_name)) * 255.0).astype(np.uint8)

"""Stage 7: remodulate, add emission, expose, tone map (glsl/compose.glsl; oracle: oracle/compose.py)."""
from __future__ import annotations

from .base import FrameContext, RenderPass

TONEMAPS = {"clamp": 0, "reinhard": 1, "aces": 2}


class Compose(RenderPass):
    name = "compose"
    reads = ("radiance", "emission", "diffuse", "specular", "position", "normal", "albedo", "material")
    writes = ("color", "display")

    def defines(self, features, settings) -> dict:
        d = {"TONEMAP": TONEMAPS[settings.tonemap]}
        if settings.denoise not in ("none", "oidn"):   # oidn denoises `radiance` itself
            d["REMODULATE"] = 1        # the filtered, demodulated buffers are multiplied back
        return d

    def run(self, fc: FrameContext) -> None:
        s = fc.settings
        self.program(fc).call().read(fc.buffers, *self.reads).write(fc.buffers, *self.writes).uniforms(
            u_exposure=float(s.exposure), **fc.camera_uniforms).dispatch(s.width, s.height)

"""Stage 7: remodulate, add emission, expose, tone map (glsl/compose.glsl; oracle: oracle/compose.py)."""
from __future__ import annotations

from ..tonemap import TONEMAPS, tonemap
from .base import FrameContext, RenderPass

__all__ = ["Compose", "TONEMAPS"]


class Compose(RenderPass):
    name = "compose"
    reads = ("radiance", "emission", "diffuse", "specular", "position", "normal", "albedo", "material")
    writes = ("color", "display")

    def defines(self, features, settings) -> dict:
        d = {"TONEMAP": tonemap(settings.tonemap).id}
        if settings.denoise not in ("none", "oidn"):   # oidn denoises `radiance` itself
            d["REMODULATE"] = 1        # the filtered, demodulated buffers are multiplied back
        return d

    def run(self, fc: FrameContext) -> None:
        s = fc.settings
        call = self.program(fc).call()
        reads = self.reads
        if s.denoise == "rnlm":
            # The reconstruction's output stands in for the raw demodulated buffers (AO and DO
            # have already entered it as guides of the spatial filter: nothing else changes here).
            call.read_as("u_diffuse", fc.buffers["denoised_diffuse"])
            if fc.features.has_specular:
                call.read_as("u_specular", fc.buffers["denoised_specular"])
            reads = tuple(r for r in reads if r not in ("diffuse", "specular"))
        call.read(fc.buffers, *reads).write(fc.buffers, *self.writes).uniforms(
            u_exposure=float(s.exposure), **fc.camera_uniforms).dispatch(s.width, s.height)
        fc.state["compose_frame"] = fc.frame      # `color` now holds this frame (SSDO's bounce source)

"""Stage 7: remodulate, add emission, expose, tone map (glsl/compose.glsl; oracle: oracle/compose.py)."""
from __future__ import annotations

from ..buffers import BufferSpec
from ..graph import Reflection
from ..tonemap import TONEMAPS, tonemap
from .base import FrameContext, RenderPass

__all__ = ["Compose", "TONEMAPS", "COLOR", "DISPLAY"]

COLOR = BufferSpec("color", "rgba32f", "final linear colour")
DISPLAY = BufferSpec("display", "rgba8", "tone-mapped sRGB, 8 bit")
GBUFFER_INPUTS = ("depth", "normal", "albedo", "material")   # the demodulation factors' inputs (depth: hit or sky)


class Compose(RenderPass):
    name = "compose"
    # The scene's tables as constants (SCENE_TABLES) where it has them: the demodulation factors'
    # material per pixel without a per-lane buffer read (mgl_gi/scene/codegen.py)
    scene_code = True
    scene_tables = True

    def __init__(self, params=None):
        super().__init__(params)
        # Set by the pipeline when the antialiasing (passes/resolve.py) follows: the colour
        # then goes to `composed`, and that pass writes `color` and `display`.
        self.to_resolve = False

    def remodulates(self, settings) -> bool:
        """Whether the filtered, demodulated buffers are multiplied back (every denoiser but
        OIDN, which denoises `radiance` itself); else `radiance` is shown as it is."""
        return settings.denoise not in ("none", "oidn")

    def sources(self, settings) -> tuple[str, str]:
        """The (diffuse, specular) buffers remodulated: the reconstruction's output with rnlm
        (AO and DO have already entered it as guides of the spatial filter), else the raw ones."""
        return ("denoised_diffuse", "denoised_specular") if settings.denoise == "rnlm" else ("diffuse", "specular")

    def defines(self, features, settings) -> dict:
        d = {"TONEMAP": tonemap(settings.tonemap).id}
        if self.remodulates(settings):
            d["REMODULATE"] = 1
        if self.to_resolve:
            d["TO_RESOLVE"] = 1
        return d

    def outputs(self) -> tuple[BufferSpec, ...]:
        """What this pass writes (or rnlm_spatial, where it is folded in): `composed` when the
        antialiasing follows, else `color` and `display`."""
        if self.to_resolve:
            from .resolve import COMPOSED
            return (COMPOSED,)
        return (COLOR, DISPLAY)

    def reflect(self, features, settings) -> Reflection:
        r = Reflection(self.name)
        if self.remodulates(settings):
            r.read("emission", *self.sources(settings), *GBUFFER_INPUTS)
        else:
            r.read("radiance")
        return r.write(*self.outputs())

    def run(self, fc: FrameContext) -> None:
        s = fc.settings
        call = self.call(fc)
        if self.remodulates(s):
            diffuse, specular = self.sources(s)
            call.read_as("u_diffuse", diffuse).read_as("u_specular", specular).read("emission", *GBUFFER_INPUTS)
        else:
            call.read("radiance")
        call.write(*(b.name for b in self.outputs())) \
            .uniforms(u_exposure=float(s.exposure)).dispatch()     # (call() sets the camera's)

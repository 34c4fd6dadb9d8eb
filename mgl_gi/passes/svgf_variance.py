"""SVGF 2/3: variance estimation, spatial where the history is short (glsl/svgf_variance.glsl;
oracle: oracle/svgf_variance.py). See passes/svgf_temporal.py for the whole filter."""
from __future__ import annotations

from dataclasses import dataclass

from ..buffers import BufferSpec
from ..graph import Reflection
from .base import FrameContext, RenderPass
from .params import PassParams, at_least, integer, param, positive


# The other half of the a-trous filter's ping-pong within a frame (svgf_atrous).
SVGF_COLOR_B = (BufferSpec("svgf_diffuse_b", "rgba32f", "SVGF: the other half of the diffuse ping-pong pair",
                           half_ok=True),
                BufferSpec("svgf_specular_b", "rgba32f", "SVGF: the other half of the specular ping-pong pair",
                           half_ok=True))
INPUTS = ("svgf_diffuse", "svgf_specular", "svgf_moments", "svgf_history_len", "svgf_depth_grad",
          "depth", "normal", "object_id")


class SvgfVariance(RenderPass):
    name = "svgf_variance"

    @dataclass(frozen=True)
    class Params(PassParams):
        # below this many frames the variance is estimated spatially
        min_history: float = param(4.0, at_least(0.0), uniform=True)
        radius: int = param(3, integer(0, 16), uniform=True)     # 3: a 7x7 neighbourhood
        sigma_z: float = param(1.0, positive, uniform=True)      # depth weight scale
        sigma_n: float = param(128.0, positive, uniform=True)    # normal weight exponent
        sigma_l: float = param(4.0, positive, uniform=True)      # luminance phi here is sigma_l itself (no variance yet)

    def reflect(self, features, settings) -> Reflection:
        return Reflection(self.name).read(*INPUTS).write(*SVGF_COLOR_B)

    def run(self, fc: FrameContext) -> None:
        self.call(fc).read(*INPUTS).write("svgf_diffuse_b", "svgf_specular_b").uniforms(
            **self.params.uniforms()).dispatch()

"""SVGF 2/3: variance estimation, spatial where the history is short (glsl/svgf_variance.glsl;
oracle: oracle/svgf_variance.py). See passes/svgf_temporal.py for the whole filter."""
from __future__ import annotations

from dataclasses import dataclass

from .base import FrameContext, RenderPass
from .params import PassParams, at_least, integer, param, positive
from . import svgf_temporal  # noqa: F401  (registers the SVGF buffers)


class SvgfVariance(RenderPass):
    name = "svgf_variance"
    reads = ("svgf_diffuse", "svgf_specular", "svgf_moments", "svgf_history_len", "svgf_depth_grad",
             "depth", "normal", "object_id")
    writes = ("svgf_diffuse_b", "svgf_specular_b")

    @dataclass(frozen=True)
    class Params(PassParams):
        # below this many frames the variance is estimated spatially
        min_history: float = param(4.0, at_least(0.0), uniform=True)
        radius: int = param(3, integer(0, 16), uniform=True)     # 3: a 7x7 neighbourhood
        sigma_z: float = param(1.0, positive, uniform=True)      # depth weight scale
        sigma_n: float = param(128.0, positive, uniform=True)    # normal weight exponent
        sigma_l: float = param(4.0, positive, uniform=True)      # luminance phi here is sigma_l itself (no variance yet)

    def run(self, fc: FrameContext) -> None:
        s, p = fc.settings, self.params
        self.program(fc).call().read(fc.buffers, *self.reads).write(fc.buffers, *self.writes).uniforms(
            **p.uniforms()).dispatch(s.width, s.height)

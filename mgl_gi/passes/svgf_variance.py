"""SVGF 2/3: variance estimation, spatial where the history is short (glsl/svgf_variance.glsl;
oracle: oracle/svgf_variance.py). See passes/svgf_temporal.py for the whole filter."""
from __future__ import annotations

from dataclasses import dataclass

from .base import FrameContext, RenderPass
from . import svgf_temporal  # noqa: F401  (registers the SVGF buffers)


class SvgfVariance(RenderPass):
    name = "svgf_variance"
    reads = ("svgf_diffuse", "svgf_specular", "svgf_moments", "svgf_history_len", "svgf_depth_grad",
             "depth", "normal", "object_id")
    writes = ("svgf_diffuse_b", "svgf_specular_b")

    @dataclass(frozen=True)
    class Params:
        min_history: float = 4.0       # below this many frames the variance is estimated spatially
        radius: int = 3                # 7x7 neighbourhood
        sigma_z: float = 1.0
        sigma_n: float = 128.0
        sigma_l: float = 4.0           # luminance phi here is sigma_l itself (no variance yet)

    def run(self, fc: FrameContext) -> None:
        s, p = fc.settings, self.params
        self.program(fc).call().read(fc.buffers, *self.reads).write(fc.buffers, *self.writes).uniforms(
            u_min_history=float(p.min_history), u_radius=int(p.radius), u_sigma_z=float(p.sigma_z),
            u_sigma_n=float(p.sigma_n), u_sigma_l=float(p.sigma_l)).dispatch(s.width, s.height)

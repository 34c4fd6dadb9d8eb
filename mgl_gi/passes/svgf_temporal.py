"""SVGF 1/3: temporal accumulation of colour and luminance moments (glsl/svgf_temporal.glsl;
oracle: oracle/svgf_temporal.py).

The SVGF baseline (Schied et al. 2017) is three passes, run in this order by the pipeline:
svgf_temporal -> svgf_variance -> svgf_atrous. They filter the demodulated `diffuse` and
`specular` buffers in one set of dispatches and leave the filtered result in them, for
compose to remodulate. History kept across frames: the colour history (the first a-trous
iteration's output, a buffer svgf_atrous rewrites after this pass has read it), and the
moments, the history length and a packed G-buffer, each a history pair (graph.History)
flipped at the start of a frame.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..buffers import BufferSpec
from ..graph import Reflection
from .base import FrameContext, RenderPass
from .params import PassParams, at_least, in_range, param

SVGF_COLOR = (
    BufferSpec("svgf_diffuse", "rgba32f", "SVGF: demodulated diffuse being filtered (rgb), its luminance variance (a)",
               half_ok=True),
    BufferSpec("svgf_specular", "rgba32f", "SVGF: demodulated specular being filtered (rgb), its luminance variance "
               "(a)", half_ok=True),
)
# History pairs: this frame's written, last frame's read as u_<name>_prev. Moments are
# squares of luminance: kept 32-bit even with precision="half" (65504 is too small).
SVGF_HISTORY = (
    BufferSpec("svgf_moments", "rgba32f", "SVGF: luminance moments m1, m2 of diffuse, then of specular", history=True),
    BufferSpec("svgf_history_len", "r32f", "SVGF: frames integrated (1..max_history)", history=True),
    BufferSpec("svgf_gbuffer", "rgba32f", "SVGF: octahedral normal (xy), depth, object id (next frame's previous "
               "G-buffer)", history=True),
)
SVGF_HISTORY_BUFFERS = tuple(b.name for b in SVGF_HISTORY)
DEPTH_GRAD = BufferSpec("svgf_depth_grad", "rg32f", "SVGF: screen-space depth gradient dz/dx, dz/dy")
INPUTS = ("diffuse", "specular", "motion", "depth", "normal", "object_id")
# Last frame's colour history: written by svgf_atrous (its feedback tap) after this pass.
COLOR_HISTORY = ("svgf_history_diffuse", "svgf_history_specular")


class SvgfTemporal(RenderPass):
    name = "svgf_temporal"

    @dataclass(frozen=True)
    class Params(PassParams):
        alpha: float = param(0.2, in_range(0.0, 1.0), uniform=True)            # colour blend (the paper's alpha)
        moments_alpha: float = param(0.2, in_range(0.0, 1.0), uniform=True)    # moments blend
        max_history: float = param(32.0, at_least(1.0), uniform=True)          # history length cap (Falcor)
        # |z_prev - z| <= tol (|dz/dx| + |dz/dy| + 0.01 z)
        depth_tolerance: float = param(10.0, at_least(0.0), uniform=True)
        normal_tolerance: float = param(0.9, in_range(-1.0, 1.0), uniform=True)   # n_prev . n >= this (about 26 degrees)

    def reflect(self, features, settings) -> Reflection:
        return (Reflection(self.name).read(*INPUTS).read_previous(*COLOR_HISTORY, *SVGF_HISTORY_BUFFERS)
                .write(*SVGF_COLOR, *SVGF_HISTORY, DEPTH_GRAD))

    def run(self, fc: FrameContext) -> None:
        h = self.history(fc)
        # Reprojection needs the frame just before: under motion a jump starts a new history,
        # unless it repeats the last frame with nothing moved (fc.repeat: the warm-up of frame 0
        # of a camera path); a scene with no motion at all takes any frame as the next (as rnlm's
        # static variant does: a still frame's warm-up renders frame 0 again, Renderer.warmup_plan).
        has_history = h.continues(fc)
        h.begin(fc.frame)                  # last frame's outputs become the previous halves
        if not has_history:
            h.restart()
        self.call(fc).read(*INPUTS).read_previous(*COLOR_HISTORY, *SVGF_HISTORY_BUFFERS) \
            .write("svgf_diffuse", "svgf_specular", *SVGF_HISTORY_BUFFERS, "svgf_depth_grad") \
            .uniforms(u_has_history=int(has_history), **self.params.uniforms()).dispatch()

"""SVGF 1/3: temporal accumulation of colour and luminance moments (glsl/svgf_temporal.glsl;
oracle: oracle/svgf_temporal.py).

The SVGF baseline (Schied et al. 2017) is three passes, run in this order by the pipeline:
svgf_temporal -> svgf_variance -> svgf_atrous. They filter the demodulated `diffuse` and
`specular` buffers in one set of dispatches and leave the filtered result in them, for
compose to remodulate. History kept across frames: the colour history (the first a-trous
iteration's output), the moments, the history length and a packed G-buffer, each in a
pair of buffers swapped at the start of a frame.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..buffers import BufferSpec, register_buffer
from .base import FrameContext, RenderPass
from .params import PassParams, at_least, in_range, param


def _rgba(name: str, doc: str, half_ok: bool = True) -> BufferSpec:
    return BufferSpec(name, 4, "f4", "rgba32f", doc, half_ok=half_ok)


for _spec in (
    _rgba("svgf_diffuse", "SVGF: demodulated diffuse being filtered (rgb), its luminance variance (a)"),
    _rgba("svgf_specular", "SVGF: demodulated specular being filtered (rgb), its luminance variance (a)"),
    _rgba("svgf_diffuse_b", "SVGF: the other half of the diffuse ping-pong pair"),
    _rgba("svgf_specular_b", "SVGF: the other half of the specular ping-pong pair"),
    _rgba("svgf_history_diffuse", "SVGF: colour history, the first a-trous iteration's diffuse"),
    _rgba("svgf_history_specular", "SVGF: colour history, the first a-trous iteration's specular"),
    # Moments are squares of luminance: kept 32-bit even with precision="half" (65504 is too small).
    _rgba("svgf_moments", "SVGF: luminance moments m1, m2 of diffuse, then of specular", half_ok=False),
    _rgba("svgf_moments_prev", "SVGF: the previous frame's moments", half_ok=False),
    BufferSpec("svgf_history_len", 1, "f4", "r32f", "SVGF: frames integrated (1..max_history)"),
    BufferSpec("svgf_history_len_prev", 1, "f4", "r32f", "SVGF: the previous frame's history length"),
    _rgba("svgf_gbuffer", "SVGF: octahedral normal (xy), depth, object id: next frame's previous G-buffer",
          half_ok=False),
    _rgba("svgf_gbuffer_prev", "SVGF: the previous frame's packed G-buffer", half_ok=False),
    BufferSpec("svgf_depth_grad", 2, "f4", "rg32f", "SVGF: screen-space depth gradient dz/dx, dz/dy"),
):
    register_buffer(_spec)

# Buffers that hold one frame for the next: (written this frame, read next frame).
HISTORY_PAIRS = (("svgf_moments", "svgf_moments_prev"), ("svgf_history_len", "svgf_history_len_prev"),
                 ("svgf_gbuffer", "svgf_gbuffer_prev"))


class SvgfTemporal(RenderPass):
    name = "svgf_temporal"
    reads = ("diffuse", "specular", "motion", "depth", "normal", "object_id", "svgf_history_diffuse",
             "svgf_history_specular", "svgf_moments_prev", "svgf_history_len_prev", "svgf_gbuffer_prev")
    writes = ("svgf_diffuse", "svgf_specular", "svgf_moments", "svgf_history_len", "svgf_gbuffer",
              "svgf_depth_grad")

    @dataclass(frozen=True)
    class Params(PassParams):
        alpha: float = param(0.2, in_range(0.0, 1.0), uniform=True)            # colour blend (the paper's alpha)
        moments_alpha: float = param(0.2, in_range(0.0, 1.0), uniform=True)    # moments blend
        max_history: float = param(32.0, at_least(1.0), uniform=True)          # history length cap (Falcor)
        # |z_prev - z| <= tol (|dz/dx| + |dz/dy| + 0.01 z)
        depth_tolerance: float = param(10.0, at_least(0.0), uniform=True)
        normal_tolerance: float = param(0.9, in_range(-1.0, 1.0), uniform=True)   # n_prev . n >= this (about 26 degrees)

    def run(self, fc: FrameContext) -> None:
        s, p = fc.settings, self.params
        last = fc.state.get("svgf_last_frame")
        if last is not None:           # last frame's outputs become this frame's history
            for current, previous in HISTORY_PAIRS:
                fc.buffers.swap(current, previous)
        # Reprojection needs the frame just before: a jump (or a repeat) starts a new history.
        has_history = last is not None and last == fc.frame - 1
        self.program(fc).call().read(fc.buffers, *self.reads).write(fc.buffers, *self.writes).uniforms(
            u_has_history=int(has_history), **p.uniforms()).dispatch(s.width, s.height)
        fc.state["svgf_last_frame"] = fc.frame

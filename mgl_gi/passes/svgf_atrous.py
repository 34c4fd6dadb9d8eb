"""SVGF 3/3: the edge-avoiding a-trous wavelet filter, `iterations` dispatches with steps
1, 2, 4, ... (glsl/svgf_atrous.glsl; oracle: oracle/svgf_atrous.py).

Ping-pongs between svgf_diffuse_b / svgf_diffuse (and specular); iteration
`feedback_tap` also writes the colour history; the last iteration writes the
filtered result into `diffuse` and `specular`. See passes/svgf_temporal.py.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..buffers import BufferSpec
from ..graph import Reflection
from .base import FrameContext, RenderPass
from .params import PassParams, integer, param, positive

# The colour history: written at the feedback tap, read by the next frame's svgf_temporal.
COLOR_HISTORY = (
    BufferSpec("svgf_history_diffuse", "rgba32f", "SVGF: colour history, the feedback tap's diffuse", half_ok=True),
    BufferSpec("svgf_history_specular", "rgba32f", "SVGF: colour history, the feedback tap's specular", half_ok=True),
)
GUIDES = ("svgf_depth_grad", "depth", "normal", "object_id")
# The ping-pong names: 'b' and '' alternate within the frame, 'out' is the last iteration's.
PING_PONG = {"b": ("svgf_diffuse_b", "svgf_specular_b"), "": ("svgf_diffuse", "svgf_specular"),
             "out": ("diffuse", "specular")}


class SvgfAtrous(RenderPass):
    name = "svgf_atrous"

    @dataclass(frozen=True)
    class Params(PassParams):
        iterations: int = param(5, integer(1, 12))               # steps 1, 2, 4, ... 2^(iterations - 1)
        # the iteration whose output is the colour history (paper: the first)
        feedback_tap: int = param(0, integer(0))
        sigma_z: float = param(1.0, positive, uniform=True)      # depth weight scale
        sigma_n: float = param(128.0, positive, uniform=True)    # normal weight exponent
        sigma_l: float = param(4.0, positive, uniform=True)      # luminance weight scale, in standard deviations

        def check(self):
            if self.feedback_tap >= self.iterations:
                self.fail("feedback_tap", f"an iteration in [0, iterations) = [0, {self.iterations})")

    def schedule(self) -> list[tuple[int, str, str]]:
        """(step, source suffix, destination suffix) per iteration: 'b' / '' ping-pong, 'out' the last."""
        out, src = [], "b"
        for i in range(self.params.iterations):
            dst = "out" if i == self.params.iterations - 1 else ("" if src == "b" else "b")
            out.append((1 << i, src, dst))
            src = dst
        return out

    def reflect(self, features, settings) -> Reflection:
        return (Reflection(self.name).read(*PING_PONG["b"], *PING_PONG[""], *GUIDES)
                .write(*PING_PONG[""], *PING_PONG["b"], *COLOR_HISTORY, *PING_PONG["out"]))

    def run(self, fc: FrameContext) -> None:
        p = self.params
        for i, (step, src, dst) in enumerate(self.schedule()):
            (sd, ss), (dd, ds) = PING_PONG[src], PING_PONG[dst]
            tap = i == p.feedback_tap         # this iteration also writes the colour history
            self.call(fc, extra={"WRITE_HISTORY": 1} if tap else None) \
                .read_as("u_src_diffuse", sd).read_as("u_src_specular", ss).read(*GUIDES) \
                .write_as("img_dst_diffuse", dd).write_as("img_dst_specular", ds) \
                .write("svgf_history_diffuse", "svgf_history_specular") \
                .uniforms(u_step=step, **p.uniforms()).dispatch()

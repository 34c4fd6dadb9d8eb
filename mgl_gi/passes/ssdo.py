"""Stage 6: SSDO on glossy surfaces, along the specular lobe (oracle: oracle/ssdo.py).

Two dispatches: glsl/ssdo.glsl marches the lobe's directions into `do_raw` (oracle `raw`),
and glsl/ssdo_blur.glsl filters it with a 3x3 geometry-aware box into `do` (oracle `blur`).

How it enters the estimate: as a guide of the spatial RNLM's specular filter (rnlm_spatial,
use_do): a glossy neighbour's specular is rescaled by (lum(do_i) / lum(do_j))^s,
s = 1 / (1 + n), so where the history is short the filter averages reflected radiance
relative to what the screen says is reflected there. Its one-bounce radiance comes from the
previous frame's `color`, so it runs before compose; without a previous frame it gives no
estimate (sky visibility alone, measured, raised the first frame's error).

It is an option, off by default, because it does not earn its cost (README, results: "SSAO
and SSDO"): on the four sweep scenes (tools/compare_error.py --set ssdo.enabled=true, 160x90,
16 frames) it changes relMSE and FLIP in no 5th digit, alone or with SSAO (moving_object,
whose copper and glossy spheres it shades, 0.00712 / 0.0680 either way: ~850 pixels a frame
change, by at most 0.002), for its own dispatches (378 / 592 ms at 1280x720 on paper_room,
more than the path trace) and the guide's share of rnlm_spatial: the frame 1.86x / 1.92x
with both options against 1.33x / 1.34x with SSAO alone (tools/bench_frame.py, two runs).
"""
from __future__ import annotations

from dataclasses import dataclass

from ..buffers import BufferSpec
from ..graph import Reflection, continues
from .base import FrameContext, RenderPass
from .params import PassParams, at_least, boolean, integer, param, positive

DO_RAW = BufferSpec("do_raw", "rgba32f", "SSDO before its 3x3 filter")
DO = BufferSpec("do", "rgba32f", "SSDO: mean incoming radiance along the specular lobe, unoccluded fraction")
INPUTS = ("position", "normal", "material", "depth", "object_id")


class Ssdo(RenderPass):
    name = "ssdo"
    more_glsl = ("ssdo_blur.glsl",)
    # the scene's tables as constants (its material and its samples' object velocities per pixel:
    # buffer reads at per-pixel indices are gathers per lane on llvmpipe)
    scene_code = True
    scene_tables = True

    @dataclass(frozen=True)
    class Params(PassParams):
        # an option: measured, it does not lower the error for its cost (module doc)
        enabled: bool = param(False, boolean)
        samples: int = param(8, integer(1, 64))                  # lobe directions per pixel (x9: 3x3 interleave)
        steps: int = param(6, integer(1, 32))                    # screen-space march steps per direction
        radius: float = param(1.0, positive, uniform=True)       # metres
        thickness: float = param(0.3, positive, uniform=True)    # metres
        bias: float = param(0.02, at_least(0.0), uniform=True)   # start offset along the normal, fraction of the radius

    def needed(self, features, settings) -> bool:
        return settings.denoise == "rnlm" and self.params.enabled and features.has_glossy and features.has_specular

    def defines(self, features, settings) -> dict:
        return {"SAMPLES": self.params.samples, "STEPS": self.params.steps}

    def reflect(self, features, settings) -> Reflection:
        return (Reflection(self.name).read(*INPUTS).read_previous("color").write(DO_RAW)
                .read("do_raw").write(DO))           # the 3x3 filter: a second dispatch

    def has_previous_color(self, fc: FrameContext) -> bool:
        """Whether `color` holds the previous frame (graph.continues: a still scene, any earlier
        frame; a repeat, the same frame)."""
        return continues(fc.buffers.written_frame("color"), fc)

    def run(self, fc: FrameContext) -> None:
        self.call(fc).read(*INPUTS).read_previous("color").write("do_raw").uniforms(
            u_have_prev=int(self.has_previous_color(fc)), **self.params.uniforms()).dispatch()
        self.call(fc, self.more_glsl[0]).read("position", "normal", "material", "do_raw").write("do") \
            .uniforms(**fc.camera_uniforms).dispatch()

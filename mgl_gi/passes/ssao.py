"""Stage 5: SSAO on matte surfaces, 3x3 filtered (oracle: oracle/ssao.py).

Two dispatches: glsl/ssao.glsl samples the hemisphere into `ao_raw` (oracle `raw`), and
glsl/ssao_blur.glsl filters it with a 3x3 geometry-aware box into `ao` (oracle `blur`).

How it enters the estimate: as a guide of the spatial RNLM (rnlm_spatial, use_ao), which
averages a neighbour's diffuse radiance rescaled by (ao_i / ao_j)^s, s = 1 / (1 + n) for a
history of n frames: the occlusion estimate shapes the result only where the temporal
confidence is low (the paper's suggestion), so contact shadows are not blurred away there.

It is an option, off by default, because it does not earn its cost (README, results: "SSAO
and SSDO"). Measured where the paper says it matters (tools/compare_error.py --set
ssao.enabled=true, 160x90, 16 frames, 1024-spp references; relMSE off -> on): the
disocclusion-heavy moving_object 0.00712 -> 0.00687 (-3.5%), but the ball's trail, the
disocclusions themselves, 0.01994 -> 0.02054 (+3.0%); paper_room 0.00640 -> 0.00633
(-1.1%, FLIP 0.0688 -> 0.0690); cornell_sphere_light and corridor_lamps -0.7%; a fast camera
(paper_room's path in 16 frames, cornell_sphere_light orbiting 90 degrees) -0.6% and -1.0%.
moving_object stays above OIDN's 0.00593 with it. The cost at 1280x720 (tools/bench_frame.py
--set ssao.enabled=true, paper_room, interleaved, two runs): the frame 1.33x / 1.34x, the
filter passes 1.50x / 1.51x; this pass alone costs about the path trace (212.8 against 208.7
ms) and rnlm_spatial's per-tap guide 1.27-1.35x of that pass. Applied at full strength (no confidence weighting), or as an edge-stopping
feature instead of a ratio (guide_mode="weight"), it raised the error (the same ablation
tool, variant guides_as_weights): hence the confidence-weighted ratio.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..buffers import BufferSpec
from ..graph import Reflection
from .base import FrameContext, RenderPass
from .params import PassParams, at_least, boolean, integer, param, positive

AO_RAW = BufferSpec("ao_raw", "r32f", "SSAO before its 3x3 filter")
AO = BufferSpec("ao", "r32f", "screen-space ambient occlusion, 1 open .. 0 closed (matte surfaces with a short history; -1: none)")


class Ssao(RenderPass):
    name = "ssao"
    more_glsl = ("ssao_blur.glsl",)
    # The scene's tables as constants (SCENE_TABLES) in ssao.glsl, where the scene has them: its
    # matte test reads the material of the pixel's object (a varying-index buffer read is a
    # gather per lane on llvmpipe).
    scene_code = True
    scene_tables = True

    @dataclass(frozen=True)
    class Params(PassParams):
        # an option, kept off: -3.5% relMSE on moving_object, -1.1% on paper_room, for 1.5x the
        # filter passes' time at 1280x720 (module doc)
        enabled: bool = param(False, boolean)
        samples: int = param(8, integer(1, 64))                  # hemisphere samples per pixel (x9: 3x3 interleave)
        radius: float = param(0.5, positive, uniform=True)       # metres
        bias: float = param(0.05, at_least(0.0), uniform=True)   # depth bias, fraction of the radius
        # no estimate where the diffuse history is this many frames or longer: rnlm_spatial's AO
        # ratio has the strength 1 / (1 + n / guide_history), 1/9 there at guide_history 1.
        # Against the estimate everywhere: relMSE the same to 1e-5 on the four sweep scenes
        # (moving_object 0.00687 / 0.00686, paper_room 0.00633 / 0.00633), this pass 0.75x on
        # a still view, 0.99x along paper_room's path (glsl/ssao.glsl)
        max_history: float = param(8.0, positive, uniform=True)

    def needed(self, features, settings) -> bool:
        return settings.denoise == "rnlm" and self.params.enabled and features.has_matte

    def defines(self, features, settings) -> dict:
        return {"SAMPLES": self.params.samples}

    def reflect(self, features, settings) -> Reflection:
        return (Reflection(self.name).read("position", "normal", "material", "depth", "history_lobes").write(AO_RAW)
                .read("ao_raw").write(AO))           # the 3x3 filter: a second dispatch

    def run(self, fc: FrameContext) -> None:
        cam = fc.camera_uniforms
        self.call(fc).read("position", "normal", "material", "depth", "history_lobes").write("ao_raw") \
            .uniforms(**cam, **self.params.uniforms()).dispatch()
        self.call(fc, self.more_glsl[0]).read("position", "normal", "ao_raw").write("ao") \
            .uniforms(**cam).dispatch()

"""Stage 3: spatial non-local means for display (glsl/rnlm_spatial.glsl; oracle: oracle/rnlm_spatial.py).

Runs after the temporal RNLM on its output; its result (denoised_diffuse/specular) goes to
compose and is never fed back. Its strength comes from the estimate's variance, so it
works hardest where the history is short (first frame, disocclusions, rejected
reprojection) and fades as a static view converges.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..buffers import BufferSpec, register_buffer
from .base import FrameContext, RenderPass
from .params import PassParams, at_least, boolean, integer, one_of, param, positive

register_buffer(BufferSpec("denoised_diffuse", 4, "f4", "rgba32f", "RNLM output, demodulated diffuse"))
register_buffer(BufferSpec("denoised_specular", 4, "f4", "rgba32f", "RNLM output, demodulated specular"))


class RnlmSpatial(RenderPass):
    name = "rnlm_spatial"
    reads = ("history_diffuse", "history_specular", "rnlm_guide", "history_geometry", "history_normal",
             "history_length", "ao", "do")
    writes = ("denoised_diffuse", "denoised_specular")

    @dataclass(frozen=True)
    class Params(PassParams):
        # search window (2r+1)^2 (3: lower error for twice the cost; tools/eval_paper_claim.py --ablation)
        radius: int = param(2, integer(0, 6))
        fade_frames: float = param(32.0, positive, uniform=True)  # neighbour weights x fade / (fade + n), n = history length
        k: float = param(4.0, positive, uniform=True)             # NLM bandwidth (Rousselle et al. 2012's k); tuned on paper_room
        plane_sigma: float = param(1.0, positive, uniform=True)   # plane distance scale, pixel footprints
        normal_power: float = param(16.0, positive, uniform=True) # normal weight exponent
        rough_ref: float = param(0.5, positive, uniform=True)     # roughness at which the specular footprint is the whole window
        rough_sigma: float = param(0.1, positive, uniform=True)   # roughness difference scale of the specular weights
        ratio_max: float = param(4.0, at_least(1.0), uniform=True)   # clamp of the AO / DO guide ratios
        # "ratio": rescale neighbours; "weight": AO/DO as edge-stopping features
        guide_mode: str = param("ratio", one_of("ratio", "weight"))
        guide_sigma: float = param(0.1, positive, uniform=True)   # "weight": AO difference scale, DO relative difference scale
        guide_history: float = param(1.0, positive, uniform=True) # "ratio": strength 1 / (1 + n / guide_history), n = history length
        use_ao: bool = param(True, boolean)   # rescale neighbours by the SSAO ratio (when the ssao pass runs)
        use_do: bool = param(True, boolean)   # rescale glossy neighbours by the SSDO ratio (when ssdo runs)

    def needed(self, features, settings) -> bool:
        return settings.denoise == "rnlm"

    def guides(self, fc: FrameContext) -> tuple[bool, bool]:
        """Which screen-space guides this frame has (their passes ran before this one)."""
        return (self.params.use_ao and fc.state.get("ssao_frame") == fc.frame,
                self.params.use_do and fc.state.get("ssdo_frame") == fc.frame)

    def defines(self, features, settings) -> dict:
        return {"RADIUS": self.params.radius}

    def run(self, fc: FrameContext) -> None:
        s, p = fc.settings, self.params
        d = dict(fc.defines)
        d.update(self.defines(fc.features, fc.settings))
        use_ao, use_do = self.guides(fc)
        if use_ao:
            d["USE_AO"] = 1
        if use_do:
            d["USE_DO"] = 1
        if p.guide_mode == "weight":
            d["GUIDE_WEIGHT"] = 1
        fc.shaders.get(self.glsl_file, d).call().read(fc.buffers, *self.reads).write(fc.buffers, *self.writes) \
            .uniforms(**fc.camera_uniforms, **p.uniforms()) \
            .dispatch(s.width, s.height)

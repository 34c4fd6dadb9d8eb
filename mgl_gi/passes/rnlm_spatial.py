"""Stage 3: spatial non-local means for display (glsl/rnlm_spatial.glsl; oracle: oracle/rnlm_spatial.py).

Runs after the temporal RNLM on its output; its result (denoised_diffuse/specular) goes to
compose and is never fed back. Its strength comes from the estimate's variance, so it
works hardest where the history is short (first frame, disocclusions, rejected
reprojection) and fades as a static view converges.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..buffers import BufferSpec, register_buffer
from ..errors import MglGiError
from .base import FrameContext, RenderPass

register_buffer(BufferSpec("denoised_diffuse", 4, "f4", "rgba32f", "RNLM output, demodulated diffuse"))
register_buffer(BufferSpec("denoised_specular", 4, "f4", "rgba32f", "RNLM output, demodulated specular"))


class RnlmSpatial(RenderPass):
    name = "rnlm_spatial"
    reads = ("history_diffuse", "history_specular", "rnlm_guide", "history_geometry", "history_normal",
             "history_length", "ao", "do")
    writes = ("denoised_diffuse", "denoised_specular")

    @dataclass(frozen=True)
    class Params:
        radius: int = 2               # search window (2r+1)^2 (3: -2% relMSE for 2x the cost, measured)
        fade_frames: float = 32.0     # neighbour weights x fade / (fade + n), n = history length
        k: float = 4.0                # NLM bandwidth (Rousselle et al. 2012's k); tuned on paper_room
        plane_sigma: float = 1.0      # plane distance scale, pixel footprints
        normal_power: float = 16.0    # normal weight exponent
        rough_ref: float = 0.5        # roughness at which the specular footprint is the whole window
        rough_sigma: float = 0.1      # roughness difference scale of the specular weights
        ratio_max: float = 4.0        # clamp of the AO / DO guide ratios
        guide_mode: str = "ratio"     # "ratio": rescale neighbours; "weight": AO/DO as edge-stopping features
        guide_sigma: float = 0.1      # "weight": AO difference scale, DO relative difference scale
        guide_history: float = 1.0    # "ratio": strength 1 / (1 + n / guide_history), n = history length
        use_ao: bool = True           # rescale neighbours by the SSAO ratio (when the ssao pass runs)
        use_do: bool = True           # rescale glossy neighbours by the SSDO ratio (when ssdo runs)

        def __post_init__(self):
            if not (isinstance(self.radius, int) and 0 <= self.radius <= 6):
                raise MglGiError(f"rnlm_spatial.radius: expected an integer in 0..6, got {self.radius!r}")
            for f in ("k", "fade_frames", "plane_sigma", "normal_power", "rough_ref", "rough_sigma"):
                if not getattr(self, f) > 0:
                    raise MglGiError(f"rnlm_spatial.{f}: expected a number > 0, got {getattr(self, f)!r}")
            if self.guide_mode not in ("ratio", "weight"):
                raise MglGiError(f"rnlm_spatial.guide_mode: expected 'ratio' or 'weight', got {self.guide_mode!r}")
            if not self.guide_history > 0:
                raise MglGiError(f"rnlm_spatial.guide_history: expected a number > 0, got {self.guide_history!r}")
            if not self.guide_sigma > 0:
                raise MglGiError(f"rnlm_spatial.guide_sigma: expected a number > 0, got {self.guide_sigma!r}")
            if not self.ratio_max >= 1.0:
                raise MglGiError(f"rnlm_spatial.ratio_max: expected a number >= 1, got {self.ratio_max!r}")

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
            .uniforms(**fc.camera_uniforms, u_k=p.k, u_plane_sigma=p.plane_sigma, u_normal_power=p.normal_power,
                      u_rough_ref=p.rough_ref, u_rough_sigma=p.rough_sigma, u_ratio_max=p.ratio_max,
                      u_guide_sigma=p.guide_sigma, u_guide_history=p.guide_history,
                      u_fade_frames=p.fade_frames) \
            .dispatch(s.width, s.height)

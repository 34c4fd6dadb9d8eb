"""Stage 4: temporal recursive non-local means, eq. 2 (oracle: oracle/rnlm_temporal.py).

Two dispatches: glsl/rnlm_temporal.glsl fuses this frame's input with the previous output
(block matching, the in-frame NLM sum, the recursion: oracle `fuse`) into the new history;
glsl/rnlm_temporal_guide.glsl then writes that history's block means (`rnlm_guide`,
oracle `guide`) for this frame's spatial filter and the next frame's block matching.

Design (measured in tools/eval_paper_claim.py, written down in the shader's header):
the recursion's state is e_k = (n e_{k-1}(p_k(i)) + S_k(i)) / (n + 1), the previous output at
the block-matched position fused with this frame's in-frame NLM estimate S_k. It runs
*before* the spatial filter and its output is what is fed back, so no display-filter bias
is baked into the history; a static scene (features.has_motion False) compiles the STATIC
variant: no reprojection search, progressive accumulation.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..buffers import BufferSpec
from ..graph import Reflection
from .base import FrameContext, RenderPass
from .params import PassParams, at_least, boolean, in_range, integer, param, positive

# The recursion's state: ping-pong pairs (this frame's written, last frame's read as u_<name>_prev).
HISTORY = (
    BufferSpec("history_diffuse", "rgba32f", "temporal RNLM output, demodulated diffuse (the recursion's state)",
               history=True),
    BufferSpec("history_specular", "rgba32f", "temporal RNLM output, demodulated specular", history=True),
    BufferSpec("history_moments", "rgba32f", "running luminance moments of the input: E[l_d], E[l_d^2], E[l_s], "
               "E[l_s^2]", history=True),
    BufferSpec("history_length", "rg32f", "frames in the history (diffuse, specular), after confidence", history=True),
    BufferSpec("history_geometry", "rgba32f", "world position and object id the history was made at (-1: sky)",
               history=True),
    BufferSpec("history_normal", "rgba16f", "normal and roughness the history was made at", history=True),
    BufferSpec("variance", "rg32f", "variance of the temporal estimate's luminance (diffuse, specular)", history=True),
)
HISTORY_BUFFERS = tuple(b.name for b in HISTORY)
CONFIDENCE = BufferSpec("confidence", "rg32f", "how well the reprojection matched, 0..1 (diffuse, specular)")
# Written by the second dispatch from the new history; read by rnlm_spatial this frame and,
# as last frame's, by the block matching of the next frame.
GUIDE = BufferSpec("rnlm_guide", "rgba32f", "3x3 block means of the history's luminance and their variance "
                   "(d, var, s, var)")
INPUTS = ("position", "normal", "material", "motion", "object_id", "diffuse", "specular")
GUIDE_INPUTS = ("history_diffuse", "history_specular", "variance", "history_geometry", "history_normal")


class RnlmTemporal(RenderPass):
    name = "rnlm_temporal"
    more_glsl = ("rnlm_temporal_guide.glsl",)      # the second dispatch

    @dataclass(frozen=True)
    class Params(PassParams):
        inframe_radius: int = param(1, integer(0, 3))   # eq. 2's in-frame window eps(i): (2r+1)^2
        block_radius: int = param(1, integer(0, 3))     # NLM blocks (and the guide's): (2r+1)^2
        search_radius: int = param(1, integer(0, 3))    # block matching window in the previous frame: (2r+1)^2
        n_max: float = param(32.0, positive, uniform=True)       # longest history under motion, frames
        n_max_spec: float = param(4.0, positive, uniform=True)   # ... for the specular of a mirror (grows to n_max at rough_ref)
        rough_ref: float = param(0.5, positive, uniform=True)    # roughness from which specular is reused/filtered like diffuse
        lam: float = param(2.0, at_least(0.0), uniform="u_lambda")   # in-frame neighbour strength at history length 0
        k_inframe: float = param(1.0, positive, uniform=True)    # NLM bandwidth of the in-frame weights
        plane_sigma: float = param(1.0, positive, uniform=True)  # in-frame plane distance scale, pixel footprints
        normal_power: float = param(16.0, positive, uniform=True)   # in-frame normal weight exponent
        plane_tol: float = param(1.0, positive, uniform=True)    # reprojection plane distance tolerance, pixel footprints
        normal_tol: float = param(0.9, in_range(0.0, 1.0, closed=False), uniform=True)   # reprojection: smallest cosine between normals
        subpixel_weight: float = param(1.0, at_least(0.0), uniform=True)   # BMA cost per px^2 away from the reprojected point
        radiance_weight: float = param(0.1, at_least(0.0), uniform=True)   # BMA cost per unit of noise-normalised block distance
        reject_z2: float = param(16.0, positive, uniform=True)   # block distance (squared z-score) above which history fades
        k_ring: float = param(8.0, positive, uniform=True)       # firefly cap without history: k x robust mean of the 3x3 block
        k_hist: float = param(4.0, positive, uniform=True)       # firefly cap with history: mean + k sigma sqrt(n + 1)
        # False: every frame restarts the history (the no-temporal ablation: eq. 2's in-frame NLM
        # alone, then the spatial filter)
        reuse_history: bool = param(True, boolean)

    def needed(self, features, settings) -> bool:
        return settings.denoise == "rnlm"

    def defines(self, features, settings) -> dict:
        p = self.params
        d = {"INFRAME_RADIUS": p.inframe_radius, "BLOCK_RADIUS": p.block_radius, "SEARCH_RADIUS": p.search_radius}
        if not features.has_motion:
            d["STATIC"] = 1          # progressive accumulation, no reprojection search
        return d

    def reflect(self, features, settings) -> Reflection:
        return (Reflection(self.name).read(*INPUTS).read_previous(*HISTORY_BUFFERS, "rnlm_guide")
                .write(*HISTORY, CONFIDENCE)
                .read(*GUIDE_INPUTS).write(GUIDE))          # the guide: a second dispatch

    def history_valid(self, fc: FrameContext) -> bool:
        """Whether the buffers hold this camera's previous frame (else the history restarts).

        A static scene accumulates whatever frames come; a moving one needs frame - 1.
        """
        h = self.history(fc)
        if h.last_frame is None:
            return False
        return (not fc.features.has_motion) or h.follows(fc.frame)

    def restarts(self, fc: FrameContext) -> bool:
        """Whether this frame starts the history afresh: no valid history, or reuse is off."""
        return not (self.params.reuse_history and self.history_valid(fc))

    def run(self, fc: FrameContext) -> None:
        reset = self.restarts(fc)
        h = self.history(fc)
        h.begin(fc.frame)                 # last frame's history becomes the previous halves
        if reset:
            h.restart()
        self.scene_call(fc).read(*INPUTS).read_previous(*HISTORY_BUFFERS, "rnlm_guide") \
            .write(*HISTORY_BUFFERS, "confidence").uniforms(u_reset=int(reset), **self.params.uniforms()).dispatch()
        # The block means of the new history: this frame's spatial filter and next frame's BMA.
        self.call(fc, self.more_glsl[0]).read(*GUIDE_INPUTS).write("rnlm_guide").dispatch()

"""Stage 3: spatial non-local means for display (glsl/rnlm_spatial.glsl; oracle: oracle/rnlm_spatial.py).

Runs after the temporal RNLM on its output; its result (denoised_diffuse/specular) goes to
compose and is never fed back. Its strength comes from the estimate's variance, so it
works hardest where the history is short (first frame, disocclusions, rejected
reprojection) and fades as a static view converges.

Compose folded in (`fuse_compose`, the default): where compose would remodulate this pass's
output, the pipeline (select_passes) hands the Compose pass to this one (`self.compose`) and
leaves it out of the frame; this pass then writes compose's output (`composed`, or `color` and
`display`) from its filtered lobes in the same dispatch (glsl/lib/remodulate.glsl, the same
maths as compose.glsl), and the lobes themselves only where something reads them (AOVs).
Compose's own dispatch read back both lobes and the G-buffer; folded, the two passes cost 0.93x
their CPU time at 1280x720 on paper_room, and 0.78x with the scene's tables as constants for
the material (SCENE_TABLES; one interleaved run of the checkouts, process CPU time per pass).
"""
from __future__ import annotations

from dataclasses import dataclass

from ..buffers import BufferSpec
from ..graph import Reflection
from ..scene.codegen import SCENE_TABLES_FILE
from .base import FrameContext, RenderPass
from .compose import COLOR, DISPLAY, GBUFFER_INPUTS
from .params import PassParams, at_least, boolean, integer, one_of, param, positive

DENOISED = (BufferSpec("denoised_diffuse", "rgba32f", "RNLM output, demodulated diffuse"),
            BufferSpec("denoised_specular", "rgba32f", "RNLM output, demodulated specular"))
# The temporal RNLM's new history (this frame's, after its dispatch; a: its length), the geometry
# of the samples it was made at (history_geometry: one fetch a neighbour), its block means, and
# the centre's position and roughness from the G-buffer.
INPUTS = ("history_diffuse", "history_specular", "history_geometry", "rnlm_guide", "position", "material")


class RnlmSpatial(RenderPass):
    name = "rnlm_spatial"
    # The scene's tables as constants (SCENE_TABLES: the material of each pixel's object, for the
    # specular footprint and compose's factors), where the scene has them (mgl_gi/scene/codegen.py)
    scene_code = True

    @dataclass(frozen=True)
    class Params(PassParams):
        # search window (2r+1)^2 (3: lower error for twice the cost; tools/eval_paper_claim.py --ablation)
        radius: int = param(2, integer(0, 6))
        # histories shorter than this (half of it) take their taps 2 (3) pixels apart: a wider
        # window where the history is short (the first frame, disocclusions; paper_room path:
        # frame 0's relMSE 0.0194 -> 0.0159, the mean over 16 frames -2.5%, tools/sweep.py).
        # 6, not 3, since the in-frame sum's bandwidth went to 3 (rnlm_temporal k_inframe):
        # relMSE paper_room -4%, moving_object -2%, the held-out scenes -2..-3%.
        wide_frames: float = param(6.0, at_least(0.0), uniform=True)
        # radius 2: 16 taps (the 3x3 ring, every other pixel of the 5x5 ring) instead of 24:
        # 0.6x the pass's time at 640x360 for +2% relMSE on the paper_room path (one run)
        sparse: bool = param(True, boolean)
        fade_frames: float = param(32.0, positive, uniform=True)  # neighbour weights x fade / (fade + n), n = history length
        k: float = param(4.0, positive, uniform=True)             # NLM bandwidth (Rousselle et al. 2012's k); tuned on paper_room
        plane_sigma: float = param(1.0, positive, uniform=True)   # plane distance scale, pixel footprints
        normal_power: float = param(16.0, positive) # normal weight exponent
        rough_ref: float = param(0.5, positive, uniform=True)     # roughness at which the specular footprint is the whole window
        ratio_max: float = param(4.0, at_least(1.0), uniform=True)   # clamp of the AO / DO guide ratios
        # "ratio": rescale neighbours; "weight": AO/DO as edge-stopping features
        guide_mode: str = param("ratio", one_of("ratio", "weight"))
        guide_sigma: float = param(0.1, positive, uniform=True)   # "weight": AO difference scale, DO relative difference scale
        guide_history: float = param(1.0, positive, uniform=True) # "ratio": strength 1 / (1 + n / guide_history), n = history length
        use_ao: bool = param(True, boolean)   # rescale neighbours by the SSAO ratio (when the ssao pass runs)
        use_do: bool = param(True, boolean)   # rescale glossy neighbours by the SSDO ratio (when ssdo runs)
        # write compose's output in this dispatch (the pipeline then runs no compose pass)
        fuse_compose: bool = param(True, boolean)

    def __init__(self, params=None):
        super().__init__(params)
        # Set by the pipeline (select_passes) when compose is folded into this pass: the Compose
        # pass whose output this one writes (its tone map, exposure and destination), else None.
        self.compose = None

    def needed(self, features, settings) -> bool:
        return settings.denoise == "rnlm"

    def outputs(self) -> tuple[str, ...]:
        """compose's outputs where it is folded in (`composed` before the antialiasing)."""
        if self.compose is None:
            return ()
        return ("composed",) if self.compose.to_resolve else (COLOR.name, DISPLAY.name)

    def program(self, fc: FrameContext, glsl_file: str | None = None, extra: dict | None = None):
        if fc.scene_code and SCENE_TABLES_FILE in fc.scene_code:
            extra = {**(extra or {}), "SCENE_TABLES": 1}
        return super().program(fc, glsl_file, extra)

    def reflect(self, features, settings) -> Reflection:
        # The guides exist only with the SSAO / SSDO options.
        r = Reflection(self.name).read(*INPUTS).read_optional("ao", "do")
        if self.compose is None:
            return r.write(*DENOISED)
        from .resolve import COMPOSED
        r.read("emission", *GBUFFER_INPUTS)
        r.write(*((COMPOSED,) if self.compose.to_resolve else (COLOR, DISPLAY)))
        return r.write_if_read(*DENOISED)

    def guides(self, fc: FrameContext) -> tuple[bool, bool]:
        """Which screen-space guides this frame has (their passes ran before this one)."""
        return self.params.use_ao and fc.has_run("ssao"), self.params.use_do and fc.has_run("ssdo")

    def defines(self, features, settings) -> dict:
        d = {"RADIUS": self.params.radius}
        d["NORMAL_POWER"] = repr(float(self.params.normal_power))   # a constant: 16 is four squarings
        if self.params.normal_power == 16.0:
            d["NORMAL_POWER_16"] = 1
        if self.params.sparse and self.params.radius == 2:
            d["SPARSE"] = 1
        if self.compose is not None:
            d.update(self.compose.defines(features, settings))     # its tone map, TO_RESOLVE
            d["COMPOSE"] = 1
        return d

    def run(self, fc: FrameContext) -> None:
        p = self.params
        use_ao, use_do = self.guides(fc)
        d = {}
        if use_ao:
            d["USE_AO"] = 1
        if use_do:
            d["USE_DO"] = 1
        if p.guide_mode == "weight":
            d["GUIDE_WEIGHT"] = 1
        guides = ("ao",) * use_ao + ("do",) * use_do
        writes: tuple = tuple(b.name for b in DENOISED)
        uniforms = {}
        if self.compose is not None:
            lobes = tuple(n for n in writes if n in fc.buffers)       # the lobes: where read
            d.update({f"WRITE_{n.upper()}": 1 for n in lobes})
            writes = self.outputs() + lobes
            guides += ("emission",) + GBUFFER_INPUTS
            uniforms["u_exposure"] = float(fc.settings.exposure)
        self.call(fc, extra=d).read(*INPUTS, *guides).write(*writes) \
            .uniforms(**fc.camera_uniforms, **p.uniforms(), **uniforms).dispatch()

"""Stage 3: spatial non-local means for display (glsl/rnlm_spatial.glsl; oracle: oracle/rnlm_spatial.py).

Runs after the temporal RNLM on its output (on a cold frame on the young-history filter's,
rnlm_young, in the history's place); its result (denoised_diffuse/specular) goes to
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
from .base import FrameContext, RenderPass, shadow_frames_for, shadow_stop_on
from .compose import GBUFFER_INPUTS
from .params import PassParams, at_least, boolean, in_range, integer, one_of, param, positive

DENOISED = (BufferSpec("denoised_diffuse", "rgba32f", "RNLM output, demodulated diffuse"),
            BufferSpec("denoised_specular", "rgba32f", "RNLM output, demodulated specular"))
# The temporal RNLM's new history (this frame's, after its dispatch; both lobes in one texel,
# a: their lengths), its block means packed with the geometry of the samples it was made at
# (rnlm_guide: one fetch a neighbour for both), and the centre's position and roughness from
# the G-buffer.
INPUTS = ("history_lobes", "rnlm_guide", "position", "material")
# The young-history filter's output (rnlm_young, history_lobes' layout), read in place of the
# history where that pass ran.
YOUNG = "young_lobes"


class RnlmSpatial(RenderPass):
    name = "rnlm_spatial"
    # The scene's tables as constants (SCENE_TABLES: the material of each pixel's object, for the
    # specular footprint and compose's factors), where the scene has them (mgl_gi/scene/codegen.py)
    scene_code = True
    scene_tables = True

    @dataclass(frozen=True)
    class Params(PassParams):
        # search window (2r+1)^2 (3: lower error for twice the cost; tools/eval_paper_claim.py --ablation)
        radius: int = param(2, integer(0, 6))
        # histories shorter than this (half of it) take their taps 2 (3) pixels apart: a wider
        # window where the history is short (the first frame, disocclusions; paper_room path:
        # frame 0's relMSE 0.0194 -> 0.0159, the mean over 16 frames -2.5%, tools/sweep.py).
        # 6, not 3, since the in-frame sum's bandwidth went to 3 (rnlm_temporal k_inframe):
        # relMSE paper_room -4%, moving_object -2%, the held-out scenes -2..-3%.
        # 10, not 6 (issue 13): each frame's in-frame sum is a 3x3 estimate and stays in the
        # running mean, so neighbouring pixels' young histories share samples and taps 1 pixel
        # apart add little; tools/sweep.py's protocol (160x90, 16 frames, 1024-spp box
        # references), relMSE / FLIP with k 3, wide_frames 6 -> 10: paper_room 0.00673 / 0.0714
        # -> 0.00660 / 0.0697, moving_object 0.00723 / 0.0722 -> 0.00723 / 0.0701,
        # cornell_sphere_light 0.00299 / 0.0598 -> 0.00294 / 0.0591, corridor_lamps 0.00227 /
        # 0.0285 -> 0.00223 / 0.0285 (8: 0.00666, 0.00721, 0.00295, 0.00223; 12: 0.00657,
        # 0.00726, 0.00293, 0.00223; 16: 0.00658, 0.00731, 0.00294, 0.00223).
        wide_frames: float = param(10.0, at_least(0.0), uniform=True)
        # radius 2: 12 taps (the 3x3 ring and the 5x5 ring's edge centres; outer_corners: and its
        # corners, 16) instead of 24: the 16 cost 0.6x the pass's time at 640x360 for +2% relMSE
        # on the paper_room path (one run)
        sparse: bool = param(True, boolean)
        # The sparse window's 4 outer corners, (+-2, +-2) steps (16 taps, the default before issue
        # 13's stop 23). Off: 12 taps, 0.83x this pass's time at 1280x720 (tools/probe_pass_variants.py,
        # paper_room, 11 rounds: 130.4 -> 108.5 ms). tools/compare_error.py (160x90, 16 frames,
        # 1024-spp box references; 4 seeds, glossy and --path-speed 4 2 seeds), relMSE / FLIP,
        # corners on -> off: paper_room 0.00527 / 0.0633 -> 0.00531 / 0.0641, moving_object
        # 0.00441 / 0.0576 -> 0.00443 / 0.0590, cornell_sphere_light 0.00264 / 0.0558 -> 0.00257 /
        # 0.0553, corridor_lamps 0.00398 / 0.0488 -> 0.00393 / 0.0485, glossy.toml 0.01027 /
        # 0.0631 -> 0.01022 / 0.0640, paper_room at 4x speed 0.00887 / 0.0727 -> 0.00894 / 0.0738,
        # moving_object at 4x 0.00453 / 0.0567 -> 0.00457 / 0.0581: relMSE within +-1% except on
        # the held-out rooms (-2.7%, -1.3%; a guess: on a young history, taps 2-3 pixels apart, a
        # corner is 6-8 pixels off), FLIP +1-2.5% except there (a guess: fewer taps, more
        # noise left). The ring alone (8 taps, 0.62x) cost +3.5-5% relMSE, the ring and the
        # corners without the edge centres +2-6%; k 4 with the 12 did not win the FLIP back
        # (0.0589 on moving_object).
        outer_corners: bool = param(False, boolean)
        # Taps 1 pixel apart where the guide flags a contact (rnlm_temporal's contact_plane_min /
        # _max: an occluder in the pixel's 3x3), whatever the history length: a contact shadow
        # falls off over about the distance to its occluder, and taps 2-3 pixels apart averaged
        # the lit surface into it (tools/error_breakdown.py: the floor's pixels next to objects
        # too bright by 5% on moving_object's warm frames, unbiased before this pass).
        narrow_at_contacts: bool = param(True, boolean)
        # Neighbour weights x fade / (fade + n), n = history length: the display filter hands
        # over to the history, at a rate that depends on what the history is. Without the frame
        # jitter (the default) each history is its pixel centre's radiance, and the box-filtered
        # image is that radiance averaged over the pixel: the filter's edge-aware blur over
        # neighbours of the same surface moves the centre towards that average as well as
        # removing noise, so it should hand over slowly: 128. The still view (paper_room held,
        # 160x90, against an 8192-spp box reference), relMSE at 64 / 128 / 256 frames: fade 16
        # 0.00171 / 0.00175 / 0.00185 (rising after 64), 32 0.00166 / 0.00163 / 0.00169, 64
        # 0.00166 / 0.00158 / 0.00159, 128 0.00168 / 0.00157 / 0.00154 (falling all the way),
        # 256 0.00170 / 0.00158 / 0.00153, no fade 0.00172 / 0.00161 / 0.00156. With the frame
        # jitter the history already averages the pixel's area, and the same blur only adds
        # bias: fade_frames_jitter.
        fade_frames: float = param(128.0, positive)
        # fade_frames with the frame jitter (FrameSettings.frame_jitter). 16, not 32 (issue 13): with
        # k 3, in-frame lam 1 and wide_frames 10 the still view (paper_room held, 64x36, frame
        # jitter, against a 512-spp box reference: tests/test_resolve.py) reached its least
        # error at 16 frames and rose by 5-10% to 48 (relMSE at 16 / 32 / 64 frames, seed 0:
        # 0.01114 / 0.01168 / 0.01051; main 0.01373 / 0.01280 / 0.01102): the filter's bias,
        # like k^2 times the estimate's variance, outweighed the variance it removes. fade 16:
        # 0.01075 / 0.01009 / 0.00790, falling all the way (seed 1: 0.00969 / 0.00907 /
        # 0.00720); 8: 0.01023 / 0.00850 / 0.00618; 4: 0.00964 / 0.00731 / 0.00534. On the
        # sweep's moving paths (16 frames, 1024-spp box references) 32 -> 16 changes relMSE by
        # at most 0.2% (paper_room 0.00660 -> 0.00659, moving_object 0.00723 -> 0.00723,
        # cornell_sphere_light 0.00294 -> 0.00293, corridor_lamps 0.00223 -> 0.00223; fade 4:
        # moving_object 0.00729, FLIP 0.0701 -> 0.0707), so the still view with the jitter decides.
        fade_frames_jitter: float = param(16.0, positive)
        # NLM bandwidth (Rousselle et al. 2012's k). 3, not 4 (issue 13: the radiance test's new
        # noise and in-frame lam 1 in rnlm_temporal leave sharper, less biased histories):
        # relMSE / FLIP, k 4 -> 3 (wide_frames 6): paper_room 0.00685 / 0.0712 -> 0.00673 /
        # 0.0714, moving_object 0.00750 / 0.0719 -> 0.00723 / 0.0722 (contact shadows under the
        # spheres: less of the lit floor), cornell_sphere_light 0.00297 / 0.0598 -> 0.00299 /
        # 0.0598, corridor_lamps 0.00228 / 0.0286 -> 0.00227 / 0.0285; with wide_frames 10,
        # k 2.5 / 3 / 3.5 / 4: paper_room 0.00670 / 0.00660 / 0.00660 / 0.00668, moving_object
        # 0.00730 / 0.00723 / 0.00731 / 0.00753, cornell 0.00301 / 0.00294 / 0.00293 / 0.00295.
        # 3.5 (measured with one fade of 16 for both, before fade_frames 128), not 3: the same relMSE but moving_object's (0.00723 ->
        # 0.00731), less flicker and higher SSIM on all four (tools/sweep.py's flicker / SSIM, k 3
        # -> 3.5: paper_room 0.0629 / 0.8864 -> 0.0613 / 0.8881, moving_object 0.0462 / 0.9249 ->
        # 0.0447 / 0.9274, cornell 0.0493 / 0.9582 -> 0.0492 / 0.9591, corridor 0.0180 / 0.9775 ->
        # 0.0179 / 0.9787; main: 0.0567 / 0.8886, 0.0418 / 0.9290, 0.0475 / 0.9590, 0.0175 /
        # 0.9808); relMSE / FLIP at 3.5: 0.00658 / 0.0695, 0.00731 / 0.0699, 0.00292 / 0.0591,
        # 0.00222 / 0.0285.
        k: float = param(3.5, positive, uniform=True)
        plane_sigma: float = param(1.0, positive, uniform=True)   # plane distance scale, pixel footprints
        # The occluder tilt (glsl/rnlm_spatial.glsl): a tap 2..8 plane footprints in front of the
        # pixel's plane is an occluder, the diffuse weights x (1 + tilt o.dir(occluders) / (radius
        # sqrt 2)). Issue 13 (tools/compare_error.py, 160x90, 16 frames, relMSE / FLIP, tilt 0 -> 1):
        # paper_room 0.00645 / 0.0689 -> 0.00640 / 0.0688, moving_object 0.00734 / 0.0683 ->
        # 0.00712 / 0.0680, cornell_sphere_light 0.00292 / 0.0582 -> 0.00288 / 0.0579,
        # corridor_lamps 0.00208 / 0.0278 -> 0.00205 / 0.0276; band (2, 6) / (2, 12): moving_object
        # 0.00715 / 0.00708, (2, 4) 0.00729, no upper bound 0.00709 but paper_room's FLIP 0.0693
        # (far foreground surfaces taken as occluders; with tilt 0.5 0.00718 / 0.0690). Flicker
        # (tools/sweep.py): 0.0621 -> 0.0629, 0.0468 -> 0.0470, 0.0499 -> 0.0500, 0.0180 -> 0.0181.
        # Only the 3x3 ring's taps tilted: moving_object 0.00719, paper_room's FLIP 0.0690.
        occluder_plane_min: float = param(2.0, at_least(0.0), uniform=True)
        occluder_plane_max: float = param(8.0, at_least(0.0), uniform=True)
        occluder_tilt: float = param(1.0, in_range(0.0, 1.0), uniform=True)   # 0: off (above 1 a weight could go negative)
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
        # Taps on the other side of a delta light's shadow edge weigh 0 (SHADOW_STOP, glsl/lib/
        # shadow.glsl: the path tracer's exact first-vertex visibility codes, carried in the
        # guide's sign bits; scenes with a point light or a sun of angle 0). The same stop in
        # rnlm_young and rnlm_temporal's in-frame sum. tools/compare_error.py --seeds 4 (160x90,
        # 16 frames, 1024-spp box references), relMSE / FLIP, all three off -> on: moving_object
        # 0.00582 / 0.0601 -> 0.00441 / 0.0576, paper_room 0.00586 / 0.0647 -> 0.00527 / 0.0633
        # (this pass's stop alone: 0.00462, 0.00529 over 8 / 4 seeds); scenes lit by area
        # emitters alone have no codes and are unchanged.
        shadow_stop: bool = param(True, boolean)
        # ... for histories shorter than this on pixel centres, every history with the frame
        # jitter (passes/base.py shadow_frames_for: why, with the still view's numbers). 10 with
        # rnlm_temporal's: the sweep's paths (relMSE, 4 seeds) paper_room 0.00527 (every length:
        # 0.00516), moving_object 0.00441 (the same); the still view (paper_room held, 160x90,
        # against a 4096-spp box reference, 2 seeds) at 1 / 16 / 64 / 256 frames 0.00586 / 0.00229
        # / 0.00175 / 0.00169 (every length: 0.00586 / 0.00269 / 0.00215 / 0.00192; no stop:
        # 0.00723 / 0.00241 / 0.00172 / 0.00167; 4: 0.00586 / 0.00232 / 0.00173 / 0.00168).
        shadow_frames: float = param(10.0, at_least(0.0))

    def __init__(self, params=None):
        super().__init__(params)
        # Set by the pipeline (select_passes) when compose is folded into this pass: the Compose
        # pass whose output this one writes (its tone map, exposure and destination), else None.
        self.compose = None

    def needed(self, features, settings) -> bool:
        return settings.denoise == "rnlm"

    def compose_output_names(self) -> tuple[str, ...]:
        """The names of compose's outputs where it is folded in (`composed` before the
        antialiasing), else ()."""
        if self.compose is None:
            return ()
        return tuple(b.name for b in self.compose.outputs())

    def reflect(self, features, settings) -> Reflection:
        # The guides exist only with the SSAO / SSDO options.
        r = Reflection(self.name).read(*INPUTS).read_optional("ao", "do", YOUNG)
        if self.compose is None:
            return r.write(*DENOISED)
        r.read("emission", *GBUFFER_INPUTS)
        r.write(*self.compose.outputs())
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
            if self.params.outer_corners:
                d["OUTER_CORNERS"] = 1
        if self.params.narrow_at_contacts:
            d["NARROW_AT_CONTACTS"] = 1
        if shadow_stop_on(self.params.shadow_stop, features):
            d["SHADOW_STOP"] = 1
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
            writes = self.compose_output_names() + lobes
            guides += ("emission",) + GBUFFER_INPUTS
            uniforms["u_exposure"] = float(fc.settings.exposure)
        uniforms["u_fade_frames"] = self.fade_frames(fc.settings.frame_jitter)     # one of the two fades
        uniforms["u_shadow_frames"] = shadow_frames_for(p.shadow_frames, fc.settings.frame_jitter)   # (SHADOW_STOP)
        call = self.call(fc, extra=d)
        if fc.has_run("rnlm_young"):     # bound first: read() below skips a sampler already bound
            call.read_as("u_history_lobes", YOUNG)
        call.read(*INPUTS, *guides).write(*writes) \
            .uniforms(**p.uniforms(), **uniforms).dispatch()     # (call() sets the camera's)

    def fade_frames(self, frame_jitter: bool) -> float:
        """The hand-over's frame count: `fade_frames`, or `fade_frames_jitter` with the frame jitter."""
        return float(self.params.fade_frames_jitter if frame_jitter else self.params.fade_frames)

"""Stage 4: temporal recursive non-local means, eq. 2 (oracle: oracle/rnlm_temporal.py).

Two dispatches: glsl/rnlm_temporal.glsl fuses this frame's input with the previous output
(the history resampled over the reprojected footprint, each texel weighted by its geometric
confidence; a virtual motion for reflections; a radiance test; the in-frame NLM sum; the
recursion: oracle `fuse`) into the new history; glsl/rnlm_temporal_guide.glsl then writes
that history's block means (`rnlm_guide`, oracle `guide`) for this frame's spatial filter
and the next frame's radiance test.

Design (measured with tools/sweep.py and tools/eval_paper_claim.py, written down in the
shader's header): the recursion's state is e_k = (n e_{k-1}(p_k(i)) + S_k(i)) / (n + 1), the
previous output resampled at the pixel's reprojected centre fused with this frame's in-frame
NLM estimate S_k. It runs *before* the spatial filter and its output is what is fed back, so
no display-filter bias is baked into the history; a static scene (features.has_motion False)
compiles the STATIC variant: the pixel's own texel, progressive accumulation. The history is
kept in half floats (72 bytes a pixel with the guide, both halves of each pair counted).
"""
from __future__ import annotations

from dataclasses import dataclass

from ..buffers import BufferSpec, ViewSpec
from ..graph import Reflection
from .base import FrameContext, RenderPass, shadow_frames_for, shadow_stop_on
from .params import PassParams, at_least, boolean, in_range, integer, param, positive

# The recursion's state: ping-pong pairs (this frame's written, last frame's read as u_<name>_prev),
# half floats (the oracle tests hold the shader to float64 within half-float rounding).
# Both lobes' (e, n) in one texel (two halves a channel, glsl/lib/packed.glsl: one fetch a tap in
# rnlm_spatial and a footprint texel here, 32 bytes a pixel as two rgba16f pairs took), read as
# history_diffuse and history_specular (LOBE_VIEWS: channel ranges of it, buffers.part_view).
HISTORY = (
    BufferSpec("history_lobes", "rgba32ui", "temporal RNLM output, the recursion's state (halves): demodulated "
               "diffuse (x, y: rgb, history length), demodulated specular (z, w)", history=True, packing="halves"),
    BufferSpec("history_moments", "rgba16f", "mean and standard deviation of the input luminance: diffuse, then "
               "specular", history=True),
)
HISTORY_BUFFERS = tuple(b.name for b in HISTORY)
LOBE_VIEWS = (ViewSpec("history_diffuse", ("history_lobes",), 4, "temporal RNLM output, demodulated diffuse "
                       "(the recursion's state); a: history length (history_lobes' x, y)", part=(0, 4)),
              ViewSpec("history_specular", ("history_lobes",), 4, "temporal RNLM output, demodulated specular; "
                       "a: history length (history_lobes' z, w)", part=(4, 8)))
# This frame's sample, for the guide's blocks (transient): the guide dispatch packs it into
# rnlm_guide, where rnlm_spatial reads it this frame and the reprojection test next frame.
GEOMETRY = BufferSpec("history_geometry", "rgba16f", "the sample the history is made at: octahedral normal (xy), "
                      "view depth (in u_depth_unit: the scene extent), object id (-1: sky)")
# Luminance and variance of the new history, for the guide (transient).
LUMINANCE = BufferSpec("rnlm_lum", "rgba32f", "luminance of the new history and the variance of its estimate "
                       "(d, var, s, var)")
# AOVs, written only where kept (Renderer(aovs=...), --aov, the viewer).
AOVS = (
    BufferSpec("confidence", "rg32f", "how well the reprojection matched, 0..1 (diffuse, specular)"),
    BufferSpec("history_length", "rg32f", "frames in the history (diffuse, specular), after confidence"),
    BufferSpec("variance", "rg32f", "variance of the temporal estimate's luminance (diffuse, specular)"),
)
# Written by the second dispatch from the new history; read by rnlm_spatial this frame and,
# as last frame's, by the radiance test of the next frame.
# Packed with this frame's history_geometry (glsl/lib/packed.glsl; BufferPool.read gives the
# guide, buffers.unpack_guide_geometry both): one fetch for both in rnlm_spatial's taps, and
# 24 bytes a pixel as the rgba16f guide and history_geometry's pair took before.
GUIDE = BufferSpec("rnlm_guide", "rgba32ui", "3x3 block means of the history's luminance and their variance "
                   "(d, var, s, var), with this frame's history_geometry (halves)", packing="guide_geometry")
INPUTS = ("position", "normal", "material", "motion", "object_id", "diffuse", "specular")
GUIDE_INPUTS = ("rnlm_lum", "history_geometry", "diffuse")   # diffuse: its .w, the shadow codes (SHADOW_STOP)


class RnlmTemporal(RenderPass):
    name = "rnlm_temporal"
    more_glsl = ("rnlm_temporal_guide.glsl",)      # the second dispatch
    # The scene's tables as constants (SCENE_TABLES: the material of each pixel's object, for its
    # roughness), where the scene has them (mgl_gi/scene/codegen.py; rnlm_spatial's way): a
    # varying-index buffer read is a gather per lane on llvmpipe.
    scene_code = True
    scene_tables = True

    @dataclass(frozen=True)
    class Params(PassParams):
        n_max: float = param(32.0, positive, uniform=True)       # longest history under motion, frames
        n_max_spec: float = param(4.0, positive, uniform=True)   # ... for the specular of a mirror (grows to n_max at rough_ref)
        rough_ref: float = param(0.5, positive, uniform=True)    # roughness from which specular is reused/filtered like diffuse
        # In-frame neighbour strength at history length 0. The in-frame sum S_k enters the
        # running mean with weight 1 / (n + 1) and its spatial bias stays there for the
        # history's life (moving_object: the thin contact shadows under the spheres filled from
        # the lit floor around them); the display filter (rnlm_spatial, not fed back) does the
        # rest. Over the 3x3's 8 neighbours 1 was best (tools/sweep.py's protocol, 160x90, 16
        # frames, 1024-spp box references, relMSE / FLIP, lam 2 -> 1: paper_room 0.00678 /
        # 0.0725 -> 0.00659 / 0.0720, moving_object 0.00808 / 0.0740 -> 0.00792 / 0.0736,
        # cornell_sphere_light 0.00371 / 0.0765 -> 0.00360 / 0.0748, corridor_lamps 0.00237 /
        # 0.0314 -> 0.00227 / 0.0307; lam 0, no in-frame sum: moving_object 0.0113). Over the
        # cross (its 4 edge neighbours, rnlm_temporal.glsl), about the same total weight needs
        # 2: with the radiance test's history noise and rnlm_spatial's k 3.5 / wide_frames 10 /
        # fade_frames 16, relMSE / flicker at lam 1 / 2 / 3 / 4: paper_room 0.00664 / 0.00661 /
        # 0.00666 / 0.00670 (flicker 0.0660 / 0.0641 / 0.0637 / 0.0639), moving_object 0.00772 /
        # 0.00757 / 0.00761 / 0.00767 (0.0527 / 0.0493 / 0.0488 / 0.0488), cornell 0.00298 /
        # 0.00295 / 0.00297 / 0.00299, corridor 0.00204 / 0.00207 / 0.00210 / 0.00212.
        lam: float = param(2.0, at_least(0.0), uniform="u_lambda")
        # NLM bandwidth of the in-frame weights, in noise sigmas: 3, not 1 (a 3x3's variance at
        # 1 spp is itself noisy, and k = 1 turned most neighbours away). tools/sweep.py, 160x90,
        # 16 frames, 1024-spp box references, relMSE / FLIP, k 1 -> 3 (with rnlm_spatial
        # wide_frames 3 -> 6): paper_room 0.00744 / 0.0859 -> 0.00678 / 0.0725, moving_object
        # 0.00923 / 0.0960 -> 0.00808 / 0.0740, and on two scenes not tuned on,
        # cornell_sphere_light 0.00645 / 0.104 -> 0.00371 / 0.0765, corridor_lamps
        # 0.00343 / 0.0507 -> 0.00237 / 0.0314.
        k_inframe: float = param(3.0, positive, uniform=True)
        plane_sigma: float = param(1.0, positive, uniform=True)  # in-frame plane distance scale, pixel footprints
        normal_power: float = param(16.0, positive)   # in-frame normal weight exponent
        plane_tol: float = param(1.0, positive, uniform=True)    # reprojection plane distance tolerance, pixel footprints
        normal_tol: float = param(0.9, in_range(0.0, 1.0, closed=False), uniform=True)   # reprojection: smallest cosine between normals
        # ... of the virtual motion of reflections (a curved mirror shows them elsewhere on itself)
        virtual_normal_tol: float = param(0.8, in_range(-1.0, 1.0, closed=False), uniform=True)
        # Reprojection: the smallest cosine between the directions from which the point was
        # seen last frame and is seen now (full confidence within half the cone, as normal_tol).
        # A history gathered from another side is the radiance of other pixel footprints (their
        # in-frame sums, their anisotropy on the surface) and another view of the lobes: across
        # moving_object's cut (frame 8, the view turned ~56 degrees) the footprint and radiance
        # tests kept the history on 52% of the pixels, the floor 2.2% too bright in the
        # temporal output and 3.0% after the spatial filter (tools/error_breakdown.py --only 8),
        # and the bias stayed in the frames after. Per pixel, not per frame: a fast pan keeps
        # its history (tests/test_reconstruction.py, the paper_room path 10x faster: ~10
        # degrees a frame), where restarting on a camera cut (rnlm_young's camera_cut, which
        # the 10x pan passes for) discarded it. tools/compare_error.py (160x90, 16 frames,
        # 1024-spp box references), relMSE / FLIP, without the test -> 0.9: moving_object
        # 0.00666 / 0.0675 -> 0.00641 / 0.0661 (-3.7%; the restart at cuts: 0.00642); paper_room,
        # cornell_sphere_light and corridor_lamps the same to all digits (smooth paths: a few
        # degrees a frame); the test on the specular lobe alone: moving_object 0.00662 (the
        # diffuse history carried the bias too). 0.97: 0.00642.
        view_tol: float = param(0.9, in_range(-1.0, 1.0, closed=False), uniform=True)
        # The specular history of the surface motion fades as the view turns by about the GGX
        # lobe: exp(-theta^2 / (spec_view_lobes alpha)^2), theta the angle between the views of
        # the point, alpha = roughness^2 (a reflection turns with the view; a lobe of alpha in
        # half-vector angle spans ~2 alpha of reflected directions). Along a fast camera the
        # glossy gold sphere of paper_room kept 6-12 frames of a reflection that had moved
        # (tools/error_breakdown.py, the path 10x faster, frames 4-5: the sphere 11% of the
        # pixels, 75% of the error, relMSE 0.15, twice the cold frame's).
        spec_view_lobes: float = param(2.0, positive, uniform=True)
        # ... alpha taken as at least this: a narrower lobe blurs less than the reflected scene's
        # own detail, which then sets how fast the reflection changes, and such a surface keeps
        # its short cap (n_max_spec) and its virtual motion. With alpha itself, glossy.toml (a
        # scene not tuned on: a mirror, roughness 0.15 / 0.35 / 0.6 / 0.8) orbiting 20 degrees
        # lost its mirror's history, relMSE 0.01091 -> 0.01478, and with that mirror at roughness
        # 0.06 0.01102 -> 0.01141.
        # tools/compare_error.py (160x90, 16 frames, 1024-spp box references), relMSE, without
        # the test -> lobes 2 with min_alpha 0 / 0.02 / 0.04 / 0.06 / 0.08: glossy.toml 0.01091 ->
        # 0.01478 / 0.01094 / 0.01093 / 0.01092 / 0.01092, orbiting 90 degrees 0.01688 -> 0.01865 /
        # 0.01864 / 0.01726 / 0.01642 / 0.01631, its mirror at 0.06 0.01102 -> 0.01141 / 0.01062 /
        # 0.01088 / 0.01085 / 0.01096 (orbiting 90: 0.01707 -> 0.01586 at 0.04, 0.01597 at 0.06);
        # paper_room's path 4x faster (--path-speed 4) 0.01382 -> 0.00840 at 0.04, 0.00914 at
        # 0.06, 0.01001 at 0.08; 10x faster (then held) 0.01015 -> 0.00713 / 0.00707
        # (OIDN 0.00786). 0.06: no scene measured above its error without the test by more than
        # 0.2%. With it: moving_object 4x / 10x 0.00625 / 0.0644 -> 0.00617 / 0.0653 and 0.00646
        # / 0.0645 -> 0.00638 / 0.0657 (relMSE / FLIP); the sweep's paths paper_room 0.00619 ->
        # 0.00620, moving_object, cornell_sphere_light (also orbiting 90 degrees), corridor_lamps
        # and mesh_cornell the same to all digits.
        spec_view_min_alpha: float = param(0.06, at_least(0.0), uniform=True)
        block_radius: int = param(1, integer(0, 3))     # the guide's blocks: (2r+1)^2
        # The guide's contact flag (glsl/rnlm_temporal_guide.glsl; rnlm_spatial's taps 1 pixel
        # apart there): a 3x3 neighbour this many pixel footprints in front of the pixel's
        # tangent plane, and fewer than the max, is an occluder at contact (rnlm_spatial's
        # occluder band, occluder_plane_min / _max).
        contact_plane_min: float = param(2.0, at_least(0.0))
        contact_plane_max: float = param(8.0, at_least(0.0))
        # Block distance (squared z-score) above which history fades. 4 (2 sigma), not 16: a
        # moving shadow (scenes/moving_object.toml, the ball's) left a lagging bright trail at
        # 16; tools/sweep.py, 160x90, 16 frames, box references: moving_object relMSE 0.0171 ->
        # 0.0092, FLIP 0.104 -> 0.096; paper_room 0.00757 -> 0.00744, FLIP 0.0839 -> 0.0855.
        reject_z2: float = param(4.0, positive, uniform=True)
        reject_z2_spec: float = param(2.0, positive, uniform=True)   # ... for the specular of a mirror (grows to reject_z2)
        k_ring: float = param(8.0, positive, uniform=True)       # firefly cap without history: k x robust mean of the 3x3 block
        # ... that mean without this many of the block's largest values (up to that many
        # fireflies around a pixel leave the cap where it was). 2, not 3: a signal carried by a
        # few samples in each block (a small bright emitter hit by BSDF rays, a glossy lobe
        # picked with a low probability) has its largest values in the top three, and with
        # blue-noise dithered samples every block holds its share of them, so without three the
        # mean is near 0 and the cap clipped the signal itself: on cold frames the temporal
        # output's specular was 4-18% low (moving_object frame 0, 8 seeds: copper -3.6%, floor
        # -5.9%, the ball -17.7%; with 2: -2.8%, -5.6%, -12.0%, the rest the in-frame weights'
        # and the cap's at 2), and cornell_sphere_light's FLIP rose with the blue noise.
        # tools/compare_error.py --seeds 4 (160x90, 16 frames, 1024-spp box references),
        # relMSE / FLIP at 3 / 2 / 1: moving_object 0.00587 / 0.0612, 0.00582 / 0.0601,
        # 0.00596 / 0.0601; paper_room 0.00590 / 0.0655, 0.00586 / 0.0647, 0.00602 / 0.0645;
        # cornell_sphere_light 0.00279 / 0.0599, 0.00264 / 0.0558, 0.00259 / 0.0515;
        # corridor_lamps 0.00394 / 0.0487, 0.00398 / 0.0488, 0.00398 / 0.0489 (k_ring 12 with 3:
        # cornell 0.0553, moving_object and paper_room relMSE +3-4%). 3 -> 2 paired over 6 seeds:
        # relMSE / FLIP moving_object -0.5% +- 0.6% / -1.7%, paper_room -0.5% / -1.2%, cornell
        # -5.9% / -6.9%, corridor +0.9% / +0.2%; scenes not tuned on (2 seeds): glossy.toml
        # -3.1% / -2.6% (its 90-degree orbit, one seed: -12.6% / -8.4%), mesh_cornell -2.0% /
        # -2.9%; but the 4x faster paths (2 seeds), where more pixels start without a history:
        # paper_room +4.2% / -1.6%, moving_object +1.1% / -0.8% (more of a firefly gets through).
        ring_drop: int = param(2, integer(1, 3), uniform=True)
        k_hist: float = param(4.0, positive, uniform=True)       # firefly cap with history: mean + k sigma sqrt(n + 1)
        # The in-frame sum's neighbours on the other side of a delta light's shadow edge weigh 0
        # (SHADOW_STOP, glsl/lib/shadow.glsl; rnlm_spatial's, with its numbers). The codes are in
        # the diffuse input's .w, fetched with it; the guide dispatch packs this pixel's into
        # rnlm_guide's sign bits for the spatial filters' taps. With rnlm_young's: moving_object
        # 0.00462 -> 0.00441, paper_room 0.00529 -> 0.00516 after rnlm_spatial's (8 / 4 seeds).
        shadow_stop: bool = param(True, boolean)
        # ... for histories shorter than this on pixel centres, every one with the frame jitter
        # (rnlm_spatial's shadow_frames)
        shadow_frames: float = param(10.0, at_least(0.0))
        # False: every frame restarts the history (the no-temporal ablation: eq. 2's in-frame NLM
        # alone, then the spatial filter)
        reuse_history: bool = param(True, boolean)

    def needed(self, features, settings) -> bool:
        return settings.denoise == "rnlm"

    def defines(self, features, settings) -> dict:
        d = {"BLOCK_RADIUS": self.params.block_radius}
        d["NORMAL_POWER"] = repr(float(self.params.normal_power))   # a constant: 16 is four squarings
        if self.params.normal_power == 16.0:
            d["NORMAL_POWER_16"] = 1
        if self.params.lam > 0.0:
            d["INFRAME_NEIGHBOURS"] = 1   # lam 0: the in-frame sum is the centre alone, its neighbours not fetched
        if shadow_stop_on(self.params.shadow_stop, features):
            d["SHADOW_STOP"] = 1
        if not features.has_motion:
            d["STATIC"] = 1          # progressive accumulation, no resampling
        return d

    def reflect(self, features, settings) -> Reflection:
        return (Reflection(self.name).read(*INPUTS).read_previous(*HISTORY_BUFFERS, "rnlm_guide")
                .write(*HISTORY, GEOMETRY, LUMINANCE).write_if_read(*AOVS)
                .read(*GUIDE_INPUTS).write(GUIDE)           # the guide: a second dispatch
                .view(*LOBE_VIEWS))

    def history_valid(self, fc: FrameContext) -> bool:
        """Whether the buffers hold this camera's previous frame (else the history restarts).

        A static scene accumulates whatever frames come; a moving one needs frame - 1, or a
        repeat of the last frame with nothing moved (`fc.repeat`: a warm-up of frame 0).
        """
        return self.history(fc).continues(fc)

    def restarts(self, fc: FrameContext) -> bool:
        """Whether this frame starts the history afresh: no valid history, or reuse is off."""
        return not (self.params.reuse_history and self.history_valid(fc))

    def run(self, fc: FrameContext) -> None:
        reset = self.restarts(fc)
        h = self.history(fc)
        h.begin(fc.frame)                 # last frame's history becomes the previous halves
        if reset:
            h.restart()
        aovs = [b.name for b in AOVS if b.name in fc.buffers]
        extra = {f"WRITE_{n.upper()}": 1 for n in aovs}
        self.call(fc, extra=extra).read(*INPUTS).read_previous(*HISTORY_BUFFERS, "rnlm_guide") \
            .write(*HISTORY_BUFFERS, GEOMETRY.name, LUMINANCE.name, *aovs) \
            .uniforms(u_reset=int(reset), u_shadow_frames=shadow_frames_for(self.params.shadow_frames,
                                                                             fc.settings.frame_jitter),
                      **self.params.uniforms()).dispatch()
        # The block means of the new history: this frame's spatial filter and next frame's radiance test.
        self.call(fc, self.more_glsl[0]).read(*GUIDE_INPUTS).write("rnlm_guide") \
            .uniforms(u_contact_plane_min=self.params.contact_plane_min,
                      u_contact_plane_max=self.params.contact_plane_max).dispatch()

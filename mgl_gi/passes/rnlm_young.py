"""Stage 3a: the young-history filter (glsl/rnlm_young.glsl; oracle: oracle/rnlm_young.py).

Between the temporal RNLM and the spatial one (issue 13: the cold frames held ~2/3 of rnlm's
gap to OIDN on moving_object): a-trous levels (steps 1, 2; the B3 spline, edge-stopping on the
plane distance, normals and the guide's block means in their noise sigmas) over the new
history where it is short, on the frames whose history is short everywhere (`cold`: the first
young_frames frames from frame 0, a reset, a camera cut; all levels on the first, later_levels on
the others). The spatial filter reads the result (`young_lobes`: history_lobes'
layout, both lobes as half floats, .a the history length) in place of the history on those frames; it is
never fed back, so a still view keeps converging (tools/eval_paper_claim.py claim 2: relMSE
at 1 / 4 / 16 / 64 / 256 frames 0.01325 / 0.00455 / 0.00269 / 0.00183 / 0.00170 ->
0.00999 / the same).

Measured (tools/compare_error.py's protocol: 160x90, 16 frames, 1024-spp box references;
relMSE / FLIP, baseline main 1e040ed -> this): paper_room 0.00665 / 0.0692 -> 0.00645 / 0.0689,
moving_object 0.00759 / 0.0689 -> 0.00734 / 0.0683 (frame 0 0.0111 -> 0.0091, the cut's frame
8 0.0117 -> 0.0097), cornell_sphere_light 0.00297 / 0.0582 -> 0.00292 / 0.0582,
corridor_lamps 0.00208 / 0.0278 -> 0.00208 / 0.0278. Cost: 0 in steady state (the pass does
not dispatch); on a cold frame at 1280x720 about rnlm_spatial's time per level (its two levels
2.0-2.7x rnlm_spatial's, glsl/rnlm_young.glsl). Memory: young_lobes and, for a second level,
young_lobes_b, 16 bytes per pixel each (rgba32ui: no frame buffer of that format to share
storage with; the pool 192 bytes per pixel against 160 without the pass).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..buffers import BufferSpec
from ..graph import Reflection
from .base import FrameContext, RenderPass, shadow_stop_on
from .params import PassParams, at_least, boolean, integer, param, positive

# history_lobes' layout (rgba32ui, lib/packed.glsl: both lobes' (e, n) as half floats): one
# fetch a tap for both lobes, and rnlm_spatial reads it as it reads the history.
OUT = BufferSpec("young_lobes", "rgba32ui", "young-history filter output: demodulated diffuse (x, y: rgb, history "
                 "length) and specular (z, w), halves", packing="halves")
# A second level's ping-pong buffer (levels >= 2).
MID = BufferSpec("young_lobes_b", "rgba32ui", "young-history filter, an intermediate level (halves)", packing="halves")
SOURCE = "history_lobes"
GUIDES = ("rnlm_guide", "material")      # rnlm_guide: this frame's geometry samples with the guide


def camera_cut(camera: dict, turn: float = 0.5, jump: float = 0.1, zoom: float = 2.0) -> bool:
    """Whether the camera jumped from the previous frame (a cut: little of this view was seen):
    its forward turned by more than `turn` times the vertical field of view, it moved more than
    `jump` times the scene's extent (u_depth_unit; tools/sweep.py's camera_cuts in the scene's
    own measure), or its field of view changed by more than `zoom` times (rnlm_temporal's
    footprint test, MAX_MAGNIFICATION 2, then rejects the history almost everywhere). A fast
    free flight (the viewer's, shift held, on slow frames) can pass for cuts: the pass then runs
    on those frames too, at its cost; the images stay right (its per-pixel test filters only
    short histories)."""
    f0, f1 = np.asarray(camera["u_prev_cam_forward"]), np.asarray(camera["u_cam_forward"])
    cos = float(np.dot(f0, f1) / (np.linalg.norm(f0) * np.linalg.norm(f1)))
    fov = 2.0 * math.atan(camera["u_tan_half_fov"])
    moved = float(np.linalg.norm(np.subtract(camera["u_cam_pos"], camera["u_prev_cam_pos"])))
    scale = camera["u_tan_half_fov"] / camera.get("u_prev_tan_half_fov", camera["u_tan_half_fov"])
    return (cos < math.cos(turn * fov) or moved > jump * camera.get("u_depth_unit", 1.0)
            or not 1.0 / zoom < scale < zoom)


class RnlmYoung(RenderPass):
    name = "rnlm_young"
    # The scene's tables as constants (SCENE_TABLES: the material of each pixel's object, for the
    # specular's roughness), as rnlm_spatial reads it
    scene_code = True
    scene_tables = True

    def __init__(self, params=None):
        super().__init__(params)
        self._cut = None        # the frame of the last camera cut seen

    @dataclass(frozen=True)
    class Params(PassParams):
        # a-trous levels, steps 1, 2, 4, ... (0: the pass is left out). 2: relMSE moving_object
        # 0.00739 at 1 (frame 0 0.0094), 0.00734 at 2 (0.0091), 0.00738 at 3; paper_room 0.00650 /
        # 0.00645 / 0.00645; at 1 a cold frame costs half as much.
        levels: int = param(2, integer(0, 4))
        # Histories shorter than 1 + this are filtered, the neighbours' weight a = 1 - (n - 1) /
        # young_frames, and the pass runs on the first young_frames frames after a restart or a
        # cut. 1: 2 alone helped the frame after (moving_object's frames 1 / 9: 0.0086 / 0.0089
        # -> 0.0084 / 0.0083, mean 0.00730) but corridor_lamps went 0.00208 / 0.0278 -> 0.00210 /
        # 0.0279 (its frame 1 0.0049 -> 0.0051). 6, with sigma_l_old 0.7 and later_levels 1 (frame
        # 1, 2 samples, was barely better than frame 0, 1 sample with this filter: 0.0080 / 0.0087
        # on moving_object): tools/compare_error.py (160x90, 16 frames, 1024-spp box references),
        # relMSE / FLIP, main 5db93e7 (young_frames 1) -> this: moving_object 0.006963 / 0.0679 ->
        # 0.006662 / 0.0675 (frames 1-5 0.0080 0.0074 0.0068 0.0066 0.0057 -> 0.0074 0.0069 0.0063
        # 0.0061 0.0055, 9-13 likewise), paper_room 0.006353 / 0.0689 -> 0.006193 / 0.0687,
        # cornell_sphere_light 0.002879 / 0.0579 -> 0.002819 / 0.0580, corridor_lamps 0.004048 /
        # 0.0495 -> 0.004041 / 0.0494; flicker (mgl_gi.metrics.temporal_flicker) 0.0469 -> 0.0418,
        # 0.0632 -> 0.0596, 0.0501 -> 0.0496, 0.0408 -> 0.0406. The still view (paper_room's
        # camera held, against its frame-0 reference) frames 2-6 lower (frame 2 0.0075 -> 0.0067),
        # the same from 7 on (not fed back). young_frames 4 / 8 / 10 (sigma_l_old 1 / 0.7 / 0.7):
        # moving_object 0.00675 / 0.00658 / 0.00656, paper_room 0.00624 / 0.00615 / 0.00611,
        # cornell 0.00284 / 0.00279 / 0.00276, corridor 0.00405 / 0.00404 / 0.00405 (longer: more
        # frames with the pass's cost after each cut).
        # Cost: one level (later_levels) on frames 1-5 after a restart or a cut, 111 ms at 1280x720,
        # 0.87x rnlm_spatial's 127 (tools/bench_frame.py --baseline 5db93e7, moving_object frames
        # 1-13, medians: the frame 567 vs 446 ms); none in steady state (the pass does not
        # dispatch: paper_room frames 8-16, 426.5 vs 428.1 ms).
        young_frames: float = param(6.0, positive, uniform=True)
        # Edge-stopping on the block means, in their noise sigmas: 1 / 2 / 4 gave moving_object
        # 0.00740 / 0.00738 / 0.00737 and paper_room 0.00652 / 0.00649 / 0.00648 (one level of 24 taps,
        # before the default's two levels of 16), cornell_sphere_light's FLIP 0.0582 at all three.
        sigma_l: float = param(2.0, positive, uniform=True)
        # ... for a history of 2 frames or more (mixed by n - 1 between): the guide's variance,
        # rnlm_temporal's sigma^2 (n + r) / (n + 1)^2, takes the history as n independent samples,
        # but its first frame was an in-frame sum of variance ratio r < 1, so it over-states the
        # noise of a young history, and the reprojection resamples it over 2 x 2 texels (over 24
        # seeds, moving_object 160x90: the reported variance right at n = 1, 2.1x the per-pixel
        # variance at n = 2, 2.3-2.7x at n = 3-5), so sigma_l's stop lets too much through.
        # A smaller variance in rnlm_temporal itself (n - 0.6 for n: corrected for the first
        # frame) also feeds its radiance test, which then rejected more: paper_room 0.00635 ->
        # 0.00653, cornell 0.00288 -> 0.00295. Measured (tools/compare_error.py's protocol:
        # 160x90, 16 frames, 1024-spp box references, relMSE; young_frames 6, later_levels 1),
        # sigma_l_old 2 (= sigma_l) / 1.4 / 1 / 0.7 / 0.5: corridor_lamps 0.00409 / 0.00407 /
        # 0.00405 / 0.00404 / 0.00403, moving_object 0.00668 / 0.00665 / 0.00665 / 0.00666 /
        # 0.00668, paper_room 0.00620 / 0.00619 / 0.00619 / 0.00619 / 0.00620, cornell_sphere_light
        # 0.00282 at all; on corridor_lamps' still view (camera held) 1 left frames 1-5 0.7-2% above main,
        # 0.7 within 0.2% (frame 1 0.004352 -> 0.004360, the others lower), 0.5 lower on all but
        # paper_room's still view 1% above 0.7's.
        sigma_l_old: float = param(0.7, positive, uniform=True)
        # a-trous levels on the cold frames after the first of a restart or a cut (their
        # histories hold 2 frames or more but where disoccluded): the step-2 level spread
        # corridor_lamps' lamp-lit walls. young_frames 6, later_levels 2 / 1: corridor_lamps
        # 0.00408 / 0.00405, moving_object 0.00662 / 0.00665, paper_room 0.00613 / 0.00619,
        # cornell_sphere_light 0.00283 / 0.00282 (and 1 costs one level on those frames, not two).
        later_levels: int = param(1, integer(0, 4))
        plane_sigma: float = param(1.0, positive, uniform=True)    # plane distance scale, pixel footprints
        rough_ref: float = param(0.5, positive, uniform=True)      # roughness at which specular is filtered fully
        # taps across a delta light's shadow edge weigh 0 (SHADOW_STOP, glsl/lib/shadow.glsl;
        # rnlm_spatial's, with its numbers; the codes from the guide texels the taps fetch)
        shadow_stop: bool = param(True, boolean)

    def defines(self, features, settings) -> dict:
        d = {"NORMAL_POWER_16": 1}     # lib/screen.glsl normal_weight: n.n^16 as four squarings, not pow
        if shadow_stop_on(self.params.shadow_stop, features):
            d["SHADOW_STOP"] = 1
        return d


    def needed(self, features, settings) -> bool:
        return settings.denoise == "rnlm" and self.params.levels > 0

    def schedule(self, levels: int | None = None) -> list[tuple[int, str, str]]:
        """(step, source, destination) per level (`levels`, default params.levels): the history
        into MID / OUT alternately, OUT last."""
        out, src = [], SOURCE
        n = self.params.levels if levels is None else levels
        for i in range(n):
            # the last level writes OUT; before it, levels alternate so that the last-but-one is MID
            dst = OUT.name if (n - 1 - i) % 2 == 0 else MID.name
            out.append((1 << i, src, dst))
            src = dst
        return out

    def reflect(self, features, settings) -> Reflection:
        r = Reflection(self.name).read(SOURCE, *GUIDES).write(OUT)
        if self.params.levels >= 2:     # a level reads the one before it
            r.write(MID).read(MID.name)
        if self.params.levels >= 3:
            r.read(OUT.name)
        return r

    def cold(self, fc: FrameContext) -> bool:
        """Whether this frame's history is short everywhere, the only frames the pass runs on: one
        of the first young_frames frames of the temporal history (frame 0, a reset: History.age
        counts them, this one included), or one of the young_frames frames from a camera cut
        (`camera_cut`: the history is rejected almost everywhere though it continues). In steady
        state the pass then costs nothing: a per-pixel test alone left its taps running in 10-35%
        of llvmpipe's 4x4 blocks along paper_room's path, where scattered pixels' confidence-
        weighted histories are short (183 ms of a 1460 ms frame at 1280x720, tools/bench_frame.py);
        disocclusions are left to rnlm_spatial's wide taps. (A query: the cut it counts from is
        the one run() recorded, `note_cut`, this frame's included.)"""
        age = self.age(fc)
        return age is not None and age < 1.0 + self.params.young_frames

    def age(self, fc: FrameContext):
        """Frames since the history restarted or the camera cut, this one included (1: the first;
        None without a temporal history)."""
        h = fc.histories.get("rnlm_temporal")
        if h is None:
            return None
        since_cut = fc.frame - self._cut + 1 if self._cut is not None and fc.frame >= self._cut else None
        return min(h.age, since_cut or h.age)

    def frame_levels(self, fc: FrameContext) -> int:
        """The levels this cold frame takes: `levels` on the first of a restart or a cut,
        `later_levels` (at most `levels`) on the ones after."""
        age = self.age(fc)
        p = self.params
        return p.levels if age is None or age <= 1 else min(p.later_levels, p.levels)

    def note_cut(self, fc: FrameContext) -> None:
        """Remembers this frame if the camera cut to it, for the young_frames frames after; a
        restarted history (age 1: frame 0, a jump, Pipeline.reset_history) forgets an earlier cut,
        which it supersedes."""
        h = fc.histories.get("rnlm_temporal")
        if h is not None and h.age <= 1:
            self._cut = None
        if camera_cut(fc.camera_uniforms):
            self._cut = fc.frame

    def run(self, fc: FrameContext) -> None:
        self.note_cut(fc)
        if self.cold(fc) and self.frame_levels(fc) > 0:
            self.dispatch(fc, self.frame_levels(fc))   # else rnlm_spatial reads the history (fc.has_run)

    def dispatch(self, fc: FrameContext, levels: int | None = None) -> None:
        """The levels' dispatches (`levels`, default params.levels; whether or not the frame is
        cold: the tests' way in)."""
        for step, src, dst in self.schedule(levels):
            self.call(fc).read_as("u_src_lobes", src).read(*GUIDES).write_as("img_dst_lobes", dst) \
                .uniforms(u_step=step, **self.params.uniforms()).dispatch()

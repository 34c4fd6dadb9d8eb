"""Stage 3a: the young-history filter (glsl/rnlm_young.glsl; oracle: oracle/rnlm_young.py).

Between the temporal RNLM and the spatial one: a-trous levels (steps 1, 2, ...; SVGF's
edge-stopping on plane distance, normals and variance-normalised luminance) over the new
history, only where it is short (the first frame, after a cut, disocclusions: issue 13); a
long history passes through (the shader's loop over the taps runs 0 times there). The spatial
filter reads the result (`young_diffuse`, `young_specular`; .a the history length) in place
of the history; it is never fed back, so a still view keeps converging.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..buffers import BufferSpec
from ..graph import Reflection
from .base import FrameContext, RenderPass
from .params import PassParams, at_least, integer, param, positive

# rgba32f: as half floats (the history's format) they took 192 B/px against 176 (1280x720, the
# pool's sharing: tools/bench_frame.py's B/px; the baseline's 160).
OUT = (BufferSpec("young_diffuse", "rgba32f", "young-history filter output, demodulated diffuse; a: history length"),
       BufferSpec("young_specular", "rgba32f", "young-history filter output, demodulated specular; a: history length"))
# A second level's ping-pong pair (levels >= 2).
MID = (BufferSpec("young_diffuse_b", "rgba32f", "young-history filter, an intermediate level (diffuse)"),
       BufferSpec("young_specular_b", "rgba32f", "young-history filter, an intermediate level (specular)"))
SOURCE = ("history_diffuse", "history_specular")
GUIDES = ("history_geometry", "rnlm_guide", "material")


def camera_cut(camera: dict, turn: float = 0.5, jump: float = 0.1) -> bool:
    """Whether the camera jumped from the previous frame (a cut: little of this view was seen):
    its forward turned by more than `turn` times the vertical field of view, or it moved more
    than `jump` times the scene's extent (u_depth_unit; tools/sweep.py's camera_cuts in the
    scene's own measure)."""
    f0, f1 = np.asarray(camera["u_prev_cam_forward"]), np.asarray(camera["u_cam_forward"])
    cos = float(np.dot(f0, f1) / (np.linalg.norm(f0) * np.linalg.norm(f1)))
    fov = 2.0 * math.atan(camera["u_tan_half_fov"])
    moved = float(np.linalg.norm(np.subtract(camera["u_cam_pos"], camera["u_prev_cam_pos"])))
    return cos < math.cos(turn * fov) or moved > jump * camera.get("u_depth_unit", 1.0)


class RnlmYoung(RenderPass):
    name = "rnlm_young"

    def __init__(self, params=None):
        super().__init__(params)
        self._cut = None        # the frame of the last camera cut seen

    @dataclass(frozen=True)
    class Params(PassParams):
        levels: int = param(2, integer(0, 4))      # a-trous levels, steps 1, 2, 4, ... (0: the pass is left out)
        young_frames: float = param(1.0, positive, uniform=True)   # histories shorter than 1 + this are filtered
        sigma_l: float = param(2.0, positive, uniform=True)        # luminance edge-stopping, noise sigmas (SVGF's 4)
        plane_sigma: float = param(1.0, positive, uniform=True)    # plane distance scale, pixel footprints
        rough_ref: float = param(0.5, positive, uniform=True)      # roughness at which specular is filtered fully

    def needed(self, features, settings) -> bool:
        return settings.denoise == "rnlm" and self.params.levels > 0

    def schedule(self) -> list[tuple[int, tuple, tuple]]:
        """(step, sources, destinations) per level: the history into MID / OUT alternately, OUT last."""
        out, src = [], SOURCE
        names_out, names_mid = tuple(b.name for b in OUT), tuple(b.name for b in MID)
        n = self.params.levels
        for i in range(n):
            # the last level writes OUT; before it, levels alternate so that the last-but-one is MID
            dst = names_out if (n - 1 - i) % 2 == 0 else names_mid
            out.append((1 << i, src, dst))
            src = dst
        return out

    def reflect(self, features, settings) -> Reflection:
        r = Reflection(self.name).read(*SOURCE, *GUIDES).write(*OUT)
        if self.params.levels >= 2:     # a level reads the one before it
            r.write(*MID).read(*(b.name for b in MID))
        if self.params.levels >= 3:
            r.read(*(b.name for b in OUT))
        return r

    def cold(self, fc: FrameContext) -> bool:
        """Whether this frame's history is short everywhere, the only frames the pass runs on: one
        of the first young_frames frames of the temporal history (frame 0, a reset: History.age
        counts them, this one included), or one of the young_frames frames from a camera cut
        (`camera_cut`: the history is rejected almost everywhere though it continues). In steady
        state the pass then costs nothing: a per-pixel test alone left its taps running in 10-35%
        of llvmpipe's 4x4 blocks along paper_room's path, where scattered pixels' confidence-
        weighted histories are short (183 ms of a 1460 ms frame at 1280x720, tools/bench_frame.py);
        disocclusions are left to rnlm_spatial's wide taps."""
        h = fc.histories.get("rnlm_temporal")
        if h is None:
            return False
        if camera_cut(fc.camera_uniforms):
            self._cut = fc.frame
        since_cut = fc.frame - self._cut + 1 if self._cut is not None and fc.frame >= self._cut else None
        return min(h.age, since_cut or h.age) < 1.0 + self.params.young_frames

    def run(self, fc: FrameContext) -> None:
        if self.cold(fc):
            self.dispatch(fc)   # else rnlm_spatial reads the history (fc.has_run)

    def dispatch(self, fc: FrameContext) -> None:
        """The levels' dispatches (whether or not the frame is cold: the tests' way in)."""
        for step, (sd, ss), (dd, ds) in self.schedule():
            self.call(fc).read_as("u_src_diffuse", sd).read_as("u_src_specular", ss).read(*GUIDES) \
                .write_as("img_dst_diffuse", dd).write_as("img_dst_specular", ds) \
                .uniforms(u_step=step, **self.params.uniforms()).dispatch()

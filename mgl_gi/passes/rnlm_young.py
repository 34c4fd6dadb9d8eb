"""Stage 3a: the young-history filter (glsl/rnlm_young.glsl; oracle: oracle/rnlm_young.py).

Between the temporal RNLM and the spatial one: a-trous levels (steps 1, 2, ...; SVGF's
edge-stopping on plane distance, normals and variance-normalised luminance) over the new
history, only where it is short (the first frame, after a cut, disocclusions: issue 13); a
long history passes through (the shader's loop over the taps runs 0 times there). The spatial
filter reads the result (`young_diffuse`, `young_specular`; .a the history length) in place
of the history; it is never fed back, so a still view keeps converging.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..buffers import BufferSpec
from ..graph import Reflection
from .base import FrameContext, RenderPass
from .params import PassParams, at_least, integer, param, positive

OUT = (BufferSpec("young_diffuse", "rgba32f", "young-history filter output, demodulated diffuse; a: history length"),
       BufferSpec("young_specular", "rgba32f", "young-history filter output, demodulated specular; a: history length"))
# A second level's ping-pong pair (levels >= 2).
MID = (BufferSpec("young_diffuse_b", "rgba32f", "young-history filter, an intermediate level (diffuse)"),
       BufferSpec("young_specular_b", "rgba32f", "young-history filter, an intermediate level (specular)"))
SOURCE = ("history_diffuse", "history_specular")
GUIDES = ("history_geometry", "rnlm_guide", "material")


class RnlmYoung(RenderPass):
    name = "rnlm_young"

    @dataclass(frozen=True)
    class Params(PassParams):
        levels: int = param(1, integer(0, 4))      # a-trous levels, steps 1, 2, 4, ... (0: the pass is left out)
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
        if self.params.levels >= 2:
            r.write(*MID).read(*(b.name for b in MID), *(b.name for b in OUT))
        return r

    def run(self, fc: FrameContext) -> None:
        last = len(self.schedule()) - 1
        for i, (step, (sd, ss), (dd, ds)) in enumerate(self.schedule()):
            extra = {"LAST": 1} if i == last else {}
            if i > 0:
                extra["FROM_LEVEL"] = 1
            self.call(fc, extra=extra).read(*SOURCE).read_as("u_src_diffuse", sd).read_as("u_src_specular", ss).read(*GUIDES) \
                .write_as("img_dst_diffuse", dd).write_as("img_dst_specular", ds) \
                .uniforms(u_step=step, **self.params.uniforms()).dispatch()

"""The reconstruction's antialiasing, after compose (glsl/resolve.glsl; oracle: oracle/resolve.py).

Compose writes `composed` for it, and this pass writes the frame's `color` and `display`: a
box-filtered pixel (what covers its area) instead of its centre's surface. Without the frame
jitter (the default under motion) it is geometric: four rotated-grid subsample rays per
pixel find the surfaces covering it, and the colour of a neighbour's sample stands in for
each surface that is not the pixel's own (COVERAGE). With the frame jitter
(FrameSettings.frame_jitter, mgl_gi/jitter.py: the default in a still scene) it is temporal:
the jittered samples accumulate into the box-filtered image (TEMPORAL: Karis 2014, Salvi's
variance clipping; one rgba16f history pair, 16 bytes a pixel); under motion only where a
silhouette may cross the pixel, with COVERAGE's rays deciding which neighbours count. Why
both, and which where (README, Results): in a still view the temporal one converges to the
box-filtered image; along the sweep's camera paths the jittered frames still measure worse
than the geometric antialiasing of pixel centres (the denoiser's histories of jittered
samples are noisier at edges), so under motion the default is without the jitter.

It follows the temporal denoisers rnlm and svgf (their histories keep each surface apart,
so only the colour can be mixed across a silhouette; SVGF's paper ends with TAA too).
"""
from __future__ import annotations

from dataclasses import dataclass

from ..buffers import BufferSpec
from ..graph import Reflection
from ..tonemap import tonemap
from .base import FrameContext, RenderPass
from .compose import COLOR, DISPLAY
from .params import PassParams, boolean, in_range, param, positive

TAA_HISTORY = BufferSpec("taa_history", "rgba16f", "temporal antialiasing: the resolved colour (rgb) and the "
                         "view depth of its sample (a; 65504 on the sky)", history=True)
COMPOSED = BufferSpec("composed", "rgba32f", "compose's linear colour, before the antialiasing")
RESOLVING_DENOISERS = ("rnlm", "svgf")
TEMPORAL_INPUTS = ("composed", "motion", "position", "object_id")
COVERAGE_INPUTS = ("composed", "object_id")


class Resolve(RenderPass):
    name = "resolve"
    scene_code = True          # the subsample rays go through the scene's generated intersection code
    scene_tables = True        # ... and the objects' velocities are constants (the frame jitter's history)

    @dataclass(frozen=True)
    class Params(PassParams):
        # False: each frame is shown as compose made it (the ablation)
        enabled: bool = param(True, boolean)
        alpha: float = param(0.1, in_range(0.0, 1.0, closed=False), uniform=True)   # least weight of a frame, motion
        alpha_static: float = param(1.0 / 16.0, in_range(0.0, 1.0, closed=False), uniform=True)   # ... still scene
        gamma: float = param(1.0, positive, uniform=True)   # variance clipping box: mean +- gamma sigma
        depth_tol: float = param(0.05, positive, uniform=True)  # widening of the counted neighbours' depth range (temporal)

    def needed(self, features, settings) -> bool:
        return self.params.enabled and settings.denoise in RESOLVING_DENOISERS

    def temporal(self, settings) -> bool:
        """Temporal antialiasing (the frame jitter), else geometric (coverage)."""
        return settings.frame_jitter

    def defines(self, features, settings) -> dict:
        d = {"TONEMAP": tonemap(settings.tonemap).id}
        d["TEMPORAL" if self.temporal(settings) else "COVERAGE"] = 1
        if not features.has_motion:
            d["STATIC"] = 1
        return d

    def reflect(self, features, settings) -> Reflection:
        if self.temporal(settings):
            return (Reflection(self.name).read(*TEMPORAL_INPUTS).read_previous(TAA_HISTORY.name)
                    .write(TAA_HISTORY, COLOR, DISPLAY))
        return Reflection(self.name).read(*COVERAGE_INPUTS).write(COLOR, DISPLAY)

    def run(self, fc: FrameContext) -> None:
        uniforms = {"u_exposure": float(fc.settings.exposure)}
        if self.temporal(fc.settings):
            h = self.history(fc)
            # A moving view needs the frame just before (or a repeat); a still one accumulates any frames.
            has_history = h.continues(fc)
            h.begin(fc.frame)
            if not has_history:
                h.restart()
            self.call(fc).read(*TEMPORAL_INPUTS).read_previous(TAA_HISTORY.name) \
                .write(TAA_HISTORY.name, COLOR.name, DISPLAY.name) \
                .uniforms(u_frames=float(h.age), **uniforms, **self.params.uniforms()).dispatch()
        else:
            self.call(fc).read(*COVERAGE_INPUTS).write(COLOR.name, DISPLAY.name).uniforms(**uniforms).dispatch()

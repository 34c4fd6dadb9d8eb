"""Stage 1: primary visibility into the G-buffer (glsl/prepass.glsl; oracle: oracle/prepass.py)."""
from __future__ import annotations

from .base import FrameContext, RenderPass


class Prepass(RenderPass):
    name = "prepass"
    reads = ()
    writes = ("position", "normal", "depth", "albedo", "material", "motion", "object_id")

    def run(self, fc: FrameContext) -> None:
        s = fc.settings
        self.scene_call(fc).write(fc.buffers, *self.writes).dispatch(s.width, s.height)

"""Stage 1: primary visibility into the G-buffer (glsl/prepass.glsl; oracle: oracle/prepass.py)."""
from __future__ import annotations

from dataclasses import dataclass

from .base import FrameContext, RenderPass, SdfParams


class Prepass(RenderPass):
    name = "prepass"
    reads = ()
    writes = ("position", "normal", "depth", "albedo", "material", "motion", "object_id")

    @dataclass(frozen=True)
    class Params(SdfParams):
        pass

    def run(self, fc: FrameContext) -> None:
        s = fc.settings
        self.scene_call(fc).write(fc.buffers, *self.writes).uniforms(
            **self.params.sdf_uniforms()).dispatch(s.width, s.height)

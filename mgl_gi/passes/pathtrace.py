"""Stage 2: 1 spp path tracing per dispatch (glsl/pathtrace.glsl; oracle: oracle/pathtrace.py)."""
from __future__ import annotations

from dataclasses import dataclass

from .base import FrameContext, RenderPass, SdfParams

GOLDEN = 0x9E3779B9


def seed_hash(seed: int) -> int:
    """The seed as the shaders and the oracle mix it into the RNG (seed * golden ratio, mod 2^32)."""
    return (seed * GOLDEN) & 0xFFFFFFFF


class Pathtrace(RenderPass):
    name = "pathtrace"
    reads = ("position", "normal", "object_id", "geo_normal")   # geo_normal: meshes only
    writes = ("diffuse", "specular", "emission", "radiance")

    @dataclass(frozen=True)
    class Params(SdfParams):
        pass

    def defines(self, features, settings) -> dict:
        # Jittered samples trace their own primary rays; otherwise the G-buffer is the first hit.
        return {"JITTER": 1} if settings.jitter else {"PRIMARY_FROM_GBUFFER": 1}

    def run(self, fc: FrameContext) -> None:
        s = fc.settings
        for sample in range(s.spp):
            self.scene_call(fc).read(fc.buffers, *self.reads).write(fc.buffers, *self.writes).uniforms(
                u_bounces=s.bounces, u_sample=sample, u_frame=fc.frame & 0xFFFFFFFF,
                u_seed_hash=seed_hash(s.seed), **self.params.uniforms()).dispatch(s.width, s.height)
            if fc.progress is not None:
                fc.ctx.finish()
                fc.progress()

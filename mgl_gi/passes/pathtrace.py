"""Stage 2: 1 spp path tracing per dispatch (glsl/pathtrace.glsl; oracle: oracle/pathtrace.py)."""
from __future__ import annotations

from dataclasses import dataclass

from ..scene.light_selection import resolve_light_selection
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
        # How NEE picks a light (mgl_gi/scene/light_selection.py): auto, uniform, power, importance.
        light_selection: str = "auto"

        def __post_init__(self):
            resolve_light_selection(self.light_selection, 0)      # an unknown name fails here

    def defines(self, features, settings) -> dict:
        # Jittered samples trace their own primary rays; otherwise the G-buffer is the first hit.
        d = {"JITTER": 1} if settings.jitter else {"PRIMARY_FROM_GBUFFER": 1}
        mode = resolve_light_selection(self.params.light_selection, features.num_lights)
        d[f"LIGHT_SELECT_{mode.upper()}"] = 1
        if mode == "importance":
            d["LIGHT_COUNT"] = features.num_lights      # the selection loop's bound, as a constant
        return d

    def run(self, fc: FrameContext) -> None:
        s = fc.settings
        for sample in range(s.spp):
            self.scene_call(fc).read(fc.buffers, *self.reads).write(fc.buffers, *self.writes).uniforms(
                u_bounces=s.bounces, u_sample=sample, u_frame=fc.frame & 0xFFFFFFFF,
                u_seed_hash=seed_hash(s.seed), **self.params.sdf_uniforms()).dispatch(s.width, s.height)
            if fc.progress is not None:
                fc.ctx.finish()
                fc.progress()

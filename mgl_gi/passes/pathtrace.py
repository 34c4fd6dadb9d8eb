"""Stage 2: path tracing, up to SAMPLES_PER_DISPATCH samples per pixel per dispatch (glsl/pathtrace.glsl;
oracle: oracle/pathtrace.py)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import blue_noise
from ..buffers import BufferSpec
from ..graph import Reflection
from ..scene.light_selection import LIGHT_SELECTIONS, resolve_light_selection
from .base import FrameContext, RenderPass, SdfParams
from .params import boolean, one_of, param

# The path tracer's outputs, averaged over the frame's samples (DESIGN.md's AOV names).
RADIANCE = (
    BufferSpec("diffuse", "rgba32f", "demodulated matte radiance (eq. 7)", half_ok=True),
    BufferSpec("specular", "rgba32f", "demodulated glossy radiance (eq. 8)", half_ok=True),
    # rgba16f in any precision: read once, by compose, and added to the colour (half's 2^-11
    # relative rounding; clamped at 65504, a sun disc seen directly may be brighter)
    BufferSpec("emission", "rgba16f", "emitted radiance at the primary hit, or the sky (half; at most 65504)"),
)
# Written only where something reads it (compose without remodulation, OIDN, an AOV, the viewer).
FULL_ESTIMATE = BufferSpec("radiance", "rgba32f", "the path tracer's full estimate", half_ok=True)

GOLDEN = 0x9E3779B9
SAMPLERS = ("blue_noise", "independent")
# Samples one dispatch loops over (the shader averages them and writes once). More samples take
# more dispatches, each blending its mean into the buffers: a read-modify-write per 16 samples
# instead of per sample (an imageStore costs ~6x a colour attachment on llvmpipe), and short
# enough dispatches for a GPU's watchdog and for the progress bar (called per dispatch).
SAMPLES_PER_DISPATCH = 16


def seed_hash(seed: int) -> int:
    """The seed as the shaders and the oracle mix it into the RNG (seed * golden ratio, mod 2^32)."""
    return (seed * GOLDEN) & 0xFFFFFFFF


class Pathtrace(RenderPass):
    name = "pathtrace"
    scene_tables = True        # with scene_code: the materials and lights as constants

    @dataclass(frozen=True)
    class Params(SdfParams):
        # How NEE picks a light (mgl_gi/scene/light_selection.py): a #define, not a uniform.
        light_selection: str = param("auto", one_of(*LIGHT_SELECTIONS))
        # Every ray (primary, NEE, BSDF) through the scene's generated code (mgl_gi/scene/codegen.py)
        # rather than the generic loop over the object buffer: the same tests, the same images.
        scene_code: bool = param(True, boolean)
        # The random numbers of the first BSDF sample's direction (mgl_gi/blue_noise.py):
        # "blue_noise" dithers them across pixels with blue-noise masks (and along frames by the
        # R2 sequence), "independent" draws them as every other number (lib/rng.glsl rand4).
        # Unbiased either way; what differs is how the errors are spread. tools/compare_error.py
        # --seeds 4 (160x90, 16 frames, 1024-spp box references), relMSE of the default RNLM,
        # independent -> blue_noise: moving_object 0.00664 -> 0.00587, paper_room 0.00627 ->
        # 0.00590, cornell_sphere_light 0.00286 -> 0.00279 (its FLIP 0.0579 -> 0.0599, the one
        # number that rose), corridor_lamps 0.00407 -> 0.00394; OIDN gains as much (README's
        # "Blue-noise dithered sampling"). The path trace 0.97x at 1280x720.
        sampler: str = param("blue_noise", one_of(*SAMPLERS))

    def __init__(self, params=None):
        super().__init__(params)
        self.scene_code = self.params.scene_code
        self._blue_noise = None        # (context, texture) of the masks, made on first use

    def blue_noise_texture(self, ctx):
        """The blue-noise masks (mgl_gi/blue_noise.py) as an rg16ui texture of `ctx`, uploaded once."""
        if self._blue_noise is None or self._blue_noise[0] is not ctx:
            ranks = blue_noise.masks()
            tex = ctx.texture((ranks.shape[1], ranks.shape[0]), ranks.shape[2], np.ascontiguousarray(ranks).tobytes(),
                              dtype="u2")
            tex.filter = (ctx.NEAREST, ctx.NEAREST)        # an integer texture must not filter
            self._blue_noise = (ctx, tex)
        return self._blue_noise[1]

    def release(self) -> None:
        if self._blue_noise is not None:
            self._blue_noise[1].release()
            self._blue_noise = None

    def defines(self, features, settings) -> dict:
        # Jittered samples trace their own primary rays; otherwise the G-buffer is the first hit.
        d = {"JITTER": 1} if settings.jitter else {"PRIMARY_FROM_GBUFFER": 1}
        if self.params.sampler == "blue_noise":
            d["BLUE_NOISE"] = 1
        mode = resolve_light_selection(self.params.light_selection, features.num_lights)
        d[f"LIGHT_SELECT_{mode.upper()}"] = 1
        if mode == "importance":
            d["LIGHT_COUNT"] = features.num_lights      # the selection loop's bound, as a constant
        return d

    def reflect(self, features, settings) -> Reflection:
        r = Reflection(self.name)
        if not settings.jitter:           # the G-buffer is the first hit (geo_normal, material_id: meshes only;
            mesh = ("geo_normal", "material_id") if features.has_mesh else ()      # albedo: the textured one)
            r.read("position", "normal", "object_id", *mesh, *(("albedo",) if features.num_textures else ()))
        return r.write(*RADIANCE).write_if_read(FULL_ESTIMATE)   # accumulated over the frame's samples

    def run(self, fc: FrameContext) -> None:
        s = fc.settings
        r = self.reflection(fc)
        writes = [n for n in r.writes if n in fc.buffers]
        done = 0
        while done < s.spp:           # the first dispatch writes, a later one blends in (read back)
            n = min(SAMPLES_PER_DISPATCH, s.spp - done)
            extra = {"ACCUMULATE": 1} if done else {}
            if n > 1:
                extra["SAMPLE_LOOP"] = 1
            if FULL_ESTIMATE.name in writes:
                extra["WRITE_RADIANCE"] = 1
            call = self.call(fc, extra=extra)
            if self.params.sampler == "blue_noise":
                call.read_texture("u_blue_noise", self.blue_noise_texture(fc.ctx))
            call.read(*r.reads).write(*writes).uniforms(
                u_bounces=s.bounces, u_sample=done, u_samples=n, u_sample_offset=fc.sample_offset,
                u_frame=fc.frame & 0xFFFFFFFF, u_seed_hash=seed_hash(s.seed), **self.params.uniforms()).dispatch()
            done += n
            if fc.progress is not None:
                fc.ctx.finish()
                for _ in range(n):
                    fc.progress()

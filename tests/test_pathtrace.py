"""Stage 2 (path tracing) on the GL side against its NumPy oracle, pixel by pixel.

Both draw the same random numbers (the counter-based pcg4d of glsl/lib/rng.glsl and
oracle/lib/rng.py) and follow the same sampling protocol (oracle/pathtrace.py's
docstring), so one GL sample and one oracle sample of a pixel follow the same path
until float32 and float64 disagree about a discrete event: a ray grazing an edge, a
light's border, a sphere-traced fractal. Where the paths agree, the values agree to
float32 precision; where they part, the two values are unrelated samples.

The rule, per case: a pixel agrees when every channel has |gl - oracle| <= 1e-3 |oracle| +
1e-4 (float32 along a path of up to 4 scattering events with Schlick, GGX and 1 / pdf
factors: ~1e-5 relative typically, 1e-4 near grazing; 1e-4 absolute for near-black
pixels). At least `frac` of the pixels must agree (99% for analytic scenes: measured
>= 99.9% in every buffer, 100% for radiance), and the image means of radiance, diffuse and
specular must agree within `mean` relative (1e-3 for analytic scenes: a few parted paths
move a 2304-pixel mean by ~1e-4; measured <= 1.7e-4).

Without jitter the primary vertex is the G-buffer: the oracle is given the GL's own
G-buffer (the same inputs to both, as for every stage), so this checks stage 2 alone;
case 23 runs the oracle's own prepass too (end to end).
"""
from __future__ import annotations

import dataclasses
import os
import tempfile
from pathlib import Path

import numpy as np
import pytest

from mgl_gi.gl.preprocess import preprocess
from mgl_gi.resources import glsl_dir
from mgl_gi.oracle.lib.rng import rand4
from mgl_gi.oracle.pathtrace import pathtrace
from mgl_gi.passes.pathtrace import Pathtrace
from mgl_gi.scene import model as m

from gl_backends import on_both_backends
from oracle_support import close_fraction, rel_mean_error, render_gl, scene, with_lights, with_sky

W, H = 64, 36
REL, ABS = 1e-3, 1e-4

SUN0 = m.SunLight((0.3, 1.0, 0.2), (2.0, 2.0, 2.0), 0.0)    # a delta sun
SUN5 = m.SunLight((0.3, 1.0, 0.2), (2.0, 2.0, 2.0), 5.0)    # a disc: sampled, and hit by BSDF rays (MIS)
SUN10 = m.SunLight((-0.5, 0.8, 0.4), (1.0, 1.0, 1.0), 10.0)


def variant(name: str) -> m.Scene:
    """The scenes of the cases. shapes: Lambert floor, plastic sphere, rough-metal box, mirror
    quad (roughness 0: the delta lobe), an emissive ball (no light); its lights are swapped."""
    if name in ("cornell", "torus", "mandelbulb"):
        return scene(name)
    base = scene("shapes")
    quad, point = base.lights
    dark = with_sky(base, (0.0, 0.0, 0.0))
    return {
        "shapes-quad": with_lights(dark, quad),
        "shapes-point": with_lights(dark, point),
        "shapes-sun0": with_lights(dark, SUN0),
        "shapes-sun5": with_lights(dark, SUN5),
        "shapes-sky": with_lights(base),
        "shapes-all": with_lights(base, quad, point, SUN10),
    }[name]


@dataclasses.dataclass(frozen=True)
class Case:
    id: str
    scene: str
    bounces: int
    jitter: bool = False
    spp: int = 1
    seed: int = 7
    frame: int = 0
    frac: float = 0.99
    mean: float = 1e-3
    own_gbuffer: bool = False    # the oracle traces its own G-buffer (end to end)


CASES = [
    Case("01-cornell-b0", "cornell", 0),
    Case("02-cornell-b1", "cornell", 1),
    Case("03-cornell-b2", "cornell", 2),
    Case("04-cornell-b4", "cornell", 4),
    Case("05-cornell-b4-jitter", "cornell", 4, jitter=True),
    Case("06-all-b0", "shapes-all", 0),
    Case("07-all-b1", "shapes-all", 1),
    Case("08-all-b2-jitter", "shapes-all", 2, jitter=True),
    Case("09-all-b4", "shapes-all", 4),
    Case("10-all-b4-jitter", "shapes-all", 4, jitter=True),
    Case("11-quad-b2", "shapes-quad", 2),
    Case("12-point-b2", "shapes-point", 2),
    Case("13-sun0-b2-jitter", "shapes-sun0", 2, jitter=True),
    Case("14-sun5-b2", "shapes-sun5", 2),
    Case("15-sun5-b4-jitter", "shapes-sun5", 4, jitter=True),
    Case("16-sky-b1", "shapes-sky", 1),
    Case("17-sky-b4-jitter", "shapes-sky", 4, jitter=True),
    Case("18-all-b4-jitter-spp3-seed11-frame5", "shapes-all", 4, jitter=True, spp=3, seed=11, frame=5),
    Case("19-torus-b1", "torus", 1),
    Case("20-torus-b4-jitter", "torus", 4, jitter=True),
    # The Mandelbulb: secondary rays march a fractal whose float32 and float64 distance
    # estimates part in its crevices, so more paths part, shadow rays included (measured
    # 99.5% agree at 1 bounce, 94-95% at 2). The parted paths' values are unrelated samples,
    # so the means differ by their noise: over seeds 7, 8, 9 the diffuse means within 0.25 /
    # 0.41% at 1 bounce (independent / blue-noise sampler) and 0.73 / 1.11% at 2.
    Case("21-mandelbulb-b1", "mandelbulb", 1, mean=1e-2),
    Case("22-mandelbulb-b2", "mandelbulb", 2, frac=0.90, mean=2e-2),
    # End to end: the oracle's own G-buffer. Pixel centres exactly on the Cornell box's
    # corner edges (16 of 2304) pick the other wall on float rounding (test_prepass), and
    # their paths part: 98%. Those are unrelated 1-spp samples, and they move the means: over
    # seeds 7-11 by up to 0.34% (independent sampler) / 0.65% (blue noise).
    Case("23-cornell-b4-own-gbuffer", "cornell", 4, frac=0.98, mean=1e-2, own_gbuffer=True),
    # More samples than one dispatch takes (passes/pathtrace.SAMPLES_PER_DISPATCH = 16): the second
    # dispatch blends its 4 samples' mean into the first one's 16 (ACCUMULATE).
    Case("24-cornell-b2-jitter-spp20", "cornell", 2, jitter=True, spp=20),
]


# The stage's two variants (Pathtrace.Params.scene_code): the scene's generated code (the
# default: every ray, its materials and lights as constants; mgl_gi/scene/codegen.py) and the
# generic loops over the scene's buffers. Both are held to the same oracle and tolerances.
# The sampler (Pathtrace.Params.sampler): blue-noise dithered first directions (the default)
# or independent numbers throughout; the oracle is told the same.
SPECIALIZED = {"pathtrace": Pathtrace.Params(scene_code=True)}
GENERIC = {"pathtrace": Pathtrace.Params(scene_code=False)}
INDEPENDENT = {"pathtrace": Pathtrace.Params(scene_code=True, sampler="independent")}


def _run(gl_ctx, c: Case, pass_params=None):
    s = variant(c.scene)
    pass_params = pass_params or SPECIALIZED
    _, gl = render_gl(gl_ctx, s, W, H, bounces=c.bounces, seed=c.seed, spp=c.spp, jitter=c.jitter, frame=c.frame,
                      pass_params=pass_params)
    gbuffer = None if (c.jitter or c.own_gbuffer) else gl
    ref = pathtrace(s, W, H, c.bounces, c.seed, frame=c.frame, spp=c.spp, jitter=c.jitter, gbuffer=gbuffer,
                    sampler=pass_params["pathtrace"].sampler)
    return s, gl, ref


def _check(c: Case, gl, ref):
    for k in ("radiance", "diffuse", "specular", "emission"):
        a = gl[k][..., :3]
        frac = close_fraction(a, ref[k], REL, ABS)
        assert frac >= c.frac, f"{c.id}: {k} agrees on {frac:.4f} of the pixels (need {c.frac})"
        if k != "emission":
            err = rel_mean_error(a, ref[k])
            assert err <= c.mean, f"{c.id}: {k} means differ by {err:.2e} (tolerance {c.mean})"
    assert np.isfinite(gl["radiance"]).all()
    # The first sample's delta-light visibility codes (diffuse.w, glsl/lib/shadow.glsl), exactly:
    # the same light and shadow ray on both sides wherever the primary vertex agrees.
    same = float(np.mean(gl["diffuse"][..., 3] == ref["shadow_codes"]))
    assert same >= c.frac, f"{c.id}: shadow codes agree on {same:.4f} of the pixels (need {c.frac})"


@on_both_backends
@pytest.mark.parametrize("c", CASES, ids=[c.id for c in CASES])
def test_radiance_matches_oracle(gl_ctx, c):
    """The specialized variant (the default) on both backends."""
    s, gl, ref = _run(gl_ctx, c)
    _check(c, gl, ref)


@pytest.mark.parametrize("c", CASES, ids=[c.id for c in CASES])
def test_generic_variant_matches_oracle(gl_ctx, c):
    """The generic variant (the scene's buffers, for what is not specialized) on the default backend."""
    s, gl, ref = _run(gl_ctx, c, GENERIC)
    _check(c, gl, ref)


@pytest.mark.parametrize("c", CASES, ids=[c.id for c in CASES])
def test_independent_sampler_matches_oracle(gl_ctx, c):
    """The independent sampler (every number from rand4) on the default backend."""
    s, gl, ref = _run(gl_ctx, c, INDEPENDENT)
    _check(c, gl, ref)


def test_every_material_agrees(gl_ctx):
    """Not only on average: each object of the shapes scene (Lambert plane, plastic sphere,
    rough-metal box, mirror quad, emissive ball) agrees on 98% of its own pixels at 4 bounces
    (the rule above; 98% as an object fills only 11-1000 pixels here)."""
    s = variant("shapes-all")
    _, gl = render_gl(gl_ctx, s, W, H, bounces=4, seed=3)
    ref = pathtrace(s, W, H, 4, 3, gbuffer=gl)
    ids = gl["object_id"]
    for i, o in enumerate(s.objects):
        mine = ids == i
        assert mine.sum() >= 10, f"object {i} ({o.material}) fills only {mine.sum()} pixels"
        frac = close_fraction(gl["radiance"][mine, :3], ref["radiance"][mine], REL, ABS)
        assert frac >= 0.98, f"object {i} ({o.material}): {frac:.4f} of its pixels agree"


class _RngProbe:
    """A compute shader that stores one lib/rng.glsl function's values per pixel into a w x h
    float texture (`body`: the shade() body's expression, a vec4), run per set of uniforms."""

    def __init__(self, gl_ctx, body: str, w: int, h: int, defines: str = "", uniforms: str = ""):
        probe = f"""
#include "lib/common.glsl"
{defines}
#include "lib/rng.glsl"
{uniforms}
layout(rgba32f) uniform writeonly image2D img_out;
void shade(ivec2 pixel) {{ imageStore(img_out, pixel, {body}); }}
#include "lib/entry.glsl"
"""
        with tempfile.TemporaryDirectory() as tmp:
            os.symlink(glsl_dir() / "lib", Path(tmp) / "lib")
            (Path(tmp) / "rng_probe.glsl").write_text(probe)
            src, _ = preprocess("rng_probe.glsl", {"ENTRY_COMPUTE": 1, "LOCAL_SIZE": 8}, root=Path(tmp))
        self.ctx, self.w, self.h = gl_ctx, w, h
        self.prog = gl_ctx.compute_shader(src)
        self.tex = gl_ctx.texture((w, h), 4, dtype="f4")

    def run(self, frame: int, seed: int, **uniforms) -> np.ndarray:
        """H x W x 4 float32 values for this frame and seed (and the probe's own uniforms)."""
        self.tex.bind_to_image(0, read=False, write=True)
        seed_hash = (seed * 0x9E3779B9) & 0xFFFFFFFF
        for name, v in (("u_size", (self.w, self.h)), ("u_frame", frame), ("u_seed_hash", seed_hash),
                        ("img_out", 0), *uniforms.items()):
            self.prog[name].value = v
        self.prog.run((self.w + 7) // 8, (self.h + 7) // 8, 1)
        self.ctx.finish()
        return np.frombuffer(self.tex.read(), dtype=np.float32).reshape(self.h, self.w, 4)

    def release(self):
        self.tex.release()
        self.prog.release()


def test_rng_matches_glsl(gl_ctx):
    """rand4 of the oracle is bit for bit the GLSL's (glsl/lib/rng.glsl), for several pixels,
    samples, streams, frames and seeds: exact equality (24-bit values are exact in float32)."""
    w, h = 37, 11
    probe = _RngProbe(gl_ctx, "rand4(pixel, u_sample, u_stream)", w, h,
                      uniforms="uniform uint u_sample;\nuniform uint u_stream;")
    px, py = np.meshgrid(np.arange(w), np.arange(h))
    for frame, seed, sample, stream in [(0, 0, 0, 0), (0, 7, 0, 1), (5, 11, 2, 6), (123456, 2**32 - 1, 9, 63)]:
        got = probe.run(frame, seed, u_sample=sample, u_stream=stream)
        want = rand4(px.ravel(), py.ravel(), sample, stream, frame, seed).reshape(h, w, 4)
        assert np.array_equal(got.astype(np.float64), want), (frame, seed, sample, stream)
    probe.release()


def test_blue_noise_matches_glsl(gl_ctx):
    """blue_noise_2d and blue_noise_index of the oracle are bit for bit the GLSL's
    (glsl/lib/rng.glsl), over more than one mask tile, for several samples, frames and seeds
    (the wrap of t and of t * R2 included): exact equality."""
    from mgl_gi.blue_noise import masks
    from mgl_gi.oracle.lib.rng import blue_noise_2d, blue_noise_index
    w, h = 150, 70
    probe = _RngProbe(gl_ctx, "vec4(blue_noise_2d(pixel, blue_noise_index(u_frame, u_sample)), 0.0, 0.0)", w, h,
                      defines="#define BLUE_NOISE 1", uniforms="uniform uint u_sample;")
    mask = Pathtrace().blue_noise_texture(gl_ctx)
    mask.use(1)
    px, py = np.meshgrid(np.arange(w), np.arange(h))
    for frame, seed, sample in [(0, 0, 0), (1, 7, 0), (5, 11, 2), (0, 2, 3), (123456, 2**32 - 1, 9), (2**32 - 1, 3, 5)]:
        got = probe.run(frame, seed, u_sample=sample, u_blue_noise=1)[..., :2]
        want = blue_noise_2d(px.ravel(), py.ravel(), blue_noise_index(frame, sample), seed, masks()).reshape(h, w, 2)
        assert np.array_equal(got.astype(np.float64), want), (frame, seed, sample)
    mask.release()
    probe.release()


def test_tiny_sun_is_a_delta_sun(gl_ctx):
    """A sun narrower than float32 can resolve (0.01 degrees: cos of the half angle rounds to 1)
    lights like a delta sun of the same irradiance: image means within 1e-4 (the disc's
    spread changes a few penumbra samples at most). Regression: it used to be packed as a
    disc whose radiance (irradiance / (pi sin^2), x 4e7) the shader took as irradiance."""
    base = with_sky(scene("shapes"), (0.0, 0.0, 0.0))
    tiny = dataclasses.replace(SUN0, angle=0.01)
    _, a = render_gl(gl_ctx, with_lights(base, SUN0), 32, 18, bounces=1)
    _, b = render_gl(gl_ctx, with_lights(base, tiny), 32, 18, bounces=1)
    assert rel_mean_error(b["radiance"][..., :3], a["radiance"][..., :3]) <= 1e-4


def test_emission_is_stored_in_half_and_clamped_to_its_largest_value(gl_ctx):
    """The emission buffer is rgba16f: the sky seen directly is its radiance rounded to half
    (to nearest: within 2^-11 relative, on llvmpipe, whose conversion truncates, too),
    and a sky brighter than half's largest value (65504) is stored as 65504, not inf, so the
    composed colour stays finite."""
    from scenes import sky_plane
    import mgl_gi
    sky = np.array([0.3, 0.6, 0.9])      # truncated to half, 0.3 and 0.6 would be 6.5e-4 low
    for radiance, want in ((sky, sky), (1e5 * sky, np.minimum(1e5 * sky, 65504.0))):
        s = with_sky(sky_plane(), radiance)
        _, gl = render_gl(gl_ctx, s, 32, 18, bounces=1)
        miss = gl["object_id"] < 0
        assert miss.sum() > 20
        np.testing.assert_allclose(gl["emission"][miss][:, :3], np.broadcast_to(want, (miss.sum(), 3)),
                                   rtol=2.0 ** -11, atol=0)
        with mgl_gi.Renderer(s, width=32, height=18, ctx=gl_ctx, aovs=()) as r:
            assert np.all(np.isfinite(r.render(0)["color"]))

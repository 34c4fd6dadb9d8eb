"""Stage 7 (compose) on the GL side against its NumPy oracle: tone maps, exposure, sRGB,
bad inputs, and remodulation of the demodulated buffers (eq. 7, 8).

The oracle is given the very buffers the GL pass read (the same inputs to both).
"""
from __future__ import annotations

import numpy as np
import pytest

from mgl_gi import io as gio
from mgl_gi.oracle.compose import compose, remodulate, srgb_encode, tonemap
from mgl_gi.oracle.pathtrace import pathtrace
from mgl_gi.oracle.prepass import prepass
from mgl_gi.passes.compose import Compose
from mgl_gi.resources import glsl_dir
from mgl_gi.tonemap import TONEMAP_NAMES, TONEMAPS

from gl_backends import on_both_backends
from oracle_support import render_gl, scene, with_lights

W, H = 32, 18
INPUTS = ("radiance", "emission", "diffuse", "specular", "position", "normal", "albedo", "material")


def _shapes():
    s = scene("shapes")
    return with_lights(s, *s.lights)            # quad + point light, sky; glossy materials


class RemodulatingCompose(Compose):
    """Compose as it runs behind a denoiser: the demodulated buffers multiplied back."""

    def remodulates(self, settings) -> bool:
        return True


def _run_compose(renderer, pass_=None, frame: int = 0):
    """Runs compose alone again on what is now in the renderer's buffers (of `frame`); returns
    color, display."""
    pl = renderer.pipeline
    (pass_ or next(p for p in pl.passes if p.name == "compose")).run(pl.frame_context(frame))
    return pl.read("color")[..., :3], pl.read("display")[..., :3]


CASES = [("01-clamp-ev0", "clamp", 0.0), ("02-clamp-ev+1.5", "clamp", 1.5), ("03-reinhard-ev0", "reinhard", 0.0),
         ("04-reinhard-ev-1", "reinhard", -1.0), ("05-aces-ev0", "aces", 0.0), ("06-aces-ev+2", "aces", 2.0)]


@on_both_backends
@pytest.mark.parametrize("case,tm,ev", CASES, ids=[c[0] for c in CASES])
def test_tonemap_exposure_srgb_match_oracle(gl_ctx, case, tm, ev):
    """color equals the path tracer's radiance (no denoiser: nothing to remodulate), to float32
    rounding (1e-6 relative); display is the oracle's to 1 step of 8 bits on every pixel (the
    GPU's pow and its float -> unorm8 rounding), and exactly equal on 95% of them."""
    s = _shapes()
    r, gl = render_gl(gl_ctx, s, W, H, bounces=2, tonemap=tm, exposure=ev)
    ref = compose({k: gl[k] for k in INPUTS}, s, exposure=ev, tonemap_name=tm)
    rad = gl["radiance"][..., :3]
    assert np.allclose(gl["color"][..., :3], ref["color"], rtol=1e-6, atol=0.0)
    assert np.array_equal(gl["color"][..., :3], np.maximum(rad, 0.0))
    d = np.abs(gl["display"][..., :3].astype(int) - ref["display"].astype(int))
    assert d.max() <= 1, f"{case}: display differs by {d.max()} steps"
    assert np.mean(d == 0) >= 0.95, f"{case}: display exact on {np.mean(d == 0):.3f}"
    assert (ref["display"] == 255).any() or tm != "clamp" or ev <= 0, "the case should clip something"


def test_bad_and_huge_inputs(gl_ctx):
    """A pixel with a NaN or an infinity becomes black (all three channels: its estimate is
    lost, not a colour shift); negative channels clamp to 0; huge finite values (up to 3e38)
    show white under every tone map (they used to overflow ACES to NaN: black). Oracle alike."""
    s = scene("cornell")
    vals = np.array([[0, 0, 0], [np.nan, 1, 1], [np.inf, 0.5, 0.5], [-1, 0.5, 2], [1e30, 1e30, 1e30],
                     [1e19, 1e19, 1e19], [3e38, 3e38, 3e38], [0.5, 0.25, 0.0031308]], np.float32)
    rad = np.zeros((2, 8, 4), np.float32)
    rad[0, :, :3], rad[1, :, :3] = vals, vals * 0.5
    for tm in ("clamp", "reinhard", "aces"):
        for ev in (0.0, 3.0):
            r, _ = render_gl(gl_ctx, s, 8, 2, bounces=0, tonemap=tm, exposure=ev)
            r.pipeline.buffers.write("radiance", rad)
            color, display = _run_compose(r)
            ref = compose({"radiance": rad}, s, exposure=ev, tonemap_name=tm)
            for c, dsp in ((color, display), (ref["color"], ref["display"])):
                assert np.all(c[:, 1:3] == 0.0), "NaN / inf pixels must be black"
                assert np.all(c[0, 3] == [0.0, 0.5, 2.0]) and np.all(c[1, 3] == [0.0, 0.25, 1.0])
                assert np.all(dsp[:, 4:7] == 255), (tm, ev, dsp[:, 4:7])
                assert np.isfinite(c).all()
            assert np.abs(display.astype(int) - ref["display"].astype(int)).max() <= 1


def test_every_tone_map_of_the_table_is_rendered_and_numbered_alike_in_glsl():
    """The one table (mgl_gi/tonemap.py) against the one GLSL definition: each name has its
    TONEMAP_<NAME> constant with the table's number, and the GL-vs-oracle cases above cover
    every name (a tone map added to the table without a curve in GLSL or the oracle fails)."""
    import re
    text = (glsl_dir() / "lib" / "tonemap.glsl").read_text()
    consts = {m.group(1).lower(): int(m.group(2)) for m in re.finditer(r"const int TONEMAP_(\w+) = (\d+);", text)}
    assert consts == {name: t.id for name, t in TONEMAPS.items()}
    assert {c[1] for c in CASES} == set(TONEMAP_NAMES)
    for name in ("compose.glsl", "blit.glsl"):
        assert '#include "lib/tonemap.glsl"' in (glsl_dir() / name).read_text(), name


def test_srgb_and_tonemaps_known_values():
    """The oracle's curves at known points, and against mgl_gi.io's independent CPU versions
    (1e-12: the same formulas in float64)."""
    x = np.array([0.0, 0.0031308, 0.04, 0.18, 0.5, 1.0, 2.0])
    assert abs(srgb_encode(np.array([0.0031308]))[0] - 0.04045) < 1e-5     # the two pieces meet
    assert abs(srgb_encode(np.array([0.5]))[0] - 0.735357) < 1e-6
    assert srgb_encode(np.array([2.0]))[0] == pytest.approx(1.0)
    assert np.allclose(srgb_encode(x), gio.srgb_encode(x), atol=1e-12)
    for tm in TONEMAP_NAMES:
        assert np.allclose(tonemap(x, tm), gio.apply_tonemap(x, tm), atol=1e-12), tm
    assert tonemap(np.array([1.0]), "reinhard")[0] == 0.5
    assert tonemap(np.array([7.3]), "aces")[0] == 1.0                  # ACES reaches 1 at x ~ 7.24


@pytest.mark.parametrize("frame_jitter", [False, True], ids=["centre", "frame-jitter"])
def test_remodulation_reproduces_radiance_gl(gl_ctx, frame_jitter):
    """Behind a denoiser, compose rebuilds the colour as emission + kd diffuse + ks specular
    (eq. 7, 8). With nothing filtered in between, that is the path tracer's radiance again:
    per pixel within 1e-5 relative + 1e-6 (float32: the demodulation divides by kd, ks and
    compose multiplies by its own float32 kd, ks, recomputed from the G-buffer), plus the
    emission's rounding to half (stored rgba16f, where radiance holds it in float32: up to
    2^-11 of it: the path tracer rounds to nearest). And the GL and the oracle's
    remodulation agree on the same buffers to 1e-5. With the frame jitter (frame 1: a
    non-zero offset) compose's view direction goes through the same film point as the path
    tracer's primary ray (the pixel centre's put kd, ks 1e-3 off at glancing pixels)."""
    s = _shapes()
    frame = 1 if frame_jitter else 0
    r, gl = render_gl(gl_ctx, s, W, H, bounces=4, frame_jitter=frame_jitter, frame=frame)
    color, _ = _run_compose(r, RemodulatingCompose(), frame)
    rad = np.maximum(gl["radiance"][..., :3], 0.0)
    half_rounding = 2.0 ** -11 * np.abs(gl["emission"][..., :3])
    assert np.all(np.abs(color - rad) <= 1e-5 * np.abs(rad) + 1e-6 + half_rounding), np.abs(color - rad).max()
    assert np.any(half_rounding > 1e-5 * np.abs(rad) + 1e-6)        # the emitters are seen
    ref = remodulate({k: gl[k] for k in INPUTS}, s.camera.position, True)
    assert np.allclose(color, np.maximum(ref, 0.0), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("name", ["cornell", "shapes", "torus"])
def test_remodulation_reproduces_radiance_oracle(name):
    """The same identity inside the oracle (float64): emission + kd diffuse + ks specular equals
    radiance to 1e-9 relative; kd and ks come from the G-buffer in compose and from the path's
    own primary vertex in pathtrace, so this also checks that the two agree."""
    s = scene(name)
    g = prepass(s, W, H)
    pt = pathtrace(s, W, H, 4, 5, gbuffer=g)
    col = remodulate({**g, **pt}, s.camera.position, True)
    assert np.allclose(col, pt["radiance"], rtol=1e-9, atol=1e-12)

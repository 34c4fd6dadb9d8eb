"""The shadow stop (glsl/lib/shadow.glsl): the path tracer's first-vertex delta-light visibility
codes, and the filters that give a tap across a hard shadow's edge weight 0.

The scene: a floor plane under a sun straight overhead (angle 0: a delta light) with a ball
(radius 0.5, centre 1 m up) above it, seen from above at an angle. Its shadow on the floor is
the disc x^2 + z^2 < 0.25, exactly; the ball's upper half is lit and its lower half faces away.
"""
from __future__ import annotations

import numpy as np
import pytest

import mgl_gi
from mgl_gi.passes.base import FrameSettings
from mgl_gi.passes.rnlm_spatial import RnlmSpatial
from mgl_gi.passes.rnlm_temporal import RnlmTemporal
from mgl_gi.passes.rnlm_young import RnlmYoung
from mgl_gi.scene.features import scene_features
from scenes import QUAD_ABOVE, hovering_ball, point_light, sun_overhead

W, H = 64, 48

def render_raw(ctx, scene, spp=1, seed=0):
    """The path tracer's buffers (no filter): diffuse (its .w the codes), position, object id."""
    with mgl_gi.Renderer(scene, width=W, height=H, spp=spp, bounces=2, seed=seed, denoise="none", ctx=ctx) as r:
        r.render(0, aovs=())
        return {n: r.pipeline.read(n).astype(np.float64) for n in ("diffuse", "position", "normal", "object_id")}


def test_01_a_delta_suns_codes_are_its_shadow(gl_ctx):
    """Codes +1 where the sun lights the point, -1 in the ball's shadow on the floor (the disc
    x^2 + z^2 < r^2) and on the ball's lower half (facing away), 0 on any sky; exactly, but for
    floor pixels within 0.02 m of the shadow's rim (a pixel there is ~0.05 m wide: its centre
    may fall either side of the rim in float32)."""
    b = render_raw(gl_ctx, hovering_ball())
    codes, pos, nrm = b["diffuse"][..., 3], b["position"], b["normal"]
    oid = np.rint(b["object_id"]).reshape(H, W)
    sky, floor, ball = oid < 0, oid == 0, oid == 1
    assert floor.mean() > 0.3 and ball.mean() > 0.05
    r = np.hypot(pos[..., 0], pos[..., 2])
    clear = floor & (np.abs(r - 0.5) > 0.02)
    want_floor = np.where(r < 0.5, -1.0, 1.0)
    np.testing.assert_array_equal(codes[clear], want_floor[clear])
    assert (codes[floor] == -1.0).sum() > 20 and (codes[floor] == 1.0).sum() > 200   # both sides are there
    side = ball & (np.abs(nrm[..., 1]) > 0.05)       # off the terminator
    np.testing.assert_array_equal(codes[side], np.where(nrm[..., 1] > 0.0, 1.0, -1.0)[side])
    np.testing.assert_array_equal(codes[sky], 0.0)      # (this view sees little or no sky)


@pytest.mark.parametrize("lights", [sun_overhead(5.0), QUAD_ABOVE], ids=["sun_disc", "quad_light"])
def test_02_area_lights_leave_no_codes(gl_ctx, lights):
    """A sun disc or a quad light is sampled at a random point: its visibility is noise, not an
    edge, and every code is 0 (nothing for the filters to stop at); such a scene has no delta
    light, so the filters do not compile the stop (SHADOW_STOP)."""
    scene = hovering_ball(lights)
    b = render_raw(gl_ctx, scene)
    np.testing.assert_array_equal(b["diffuse"][..., 3], 0.0)
    features = scene_features(scene)
    assert not features.has_delta_light
    settings = FrameSettings(W, H, 1, 2, 0, False, "rnlm")
    for p in (RnlmSpatial(), RnlmYoung(), RnlmTemporal()):
        assert "SHADOW_STOP" not in p.defines(features, settings), p.name


def test_03_codes_name_their_light(gl_ctx):
    """Two point lights (indices 0 and 1, one picked per pixel): a code is +-1 or +-2, the light
    it sampled, so codes of different lights never stop a tap (lib/shadow.glsl); both lights and
    both signs appear (the ball shadows each light's own disc). 0 where neither light can reach
    the point (the importance selection picks none: under the ball)."""
    scene = hovering_ball(point_light(-0.3) + point_light(0.3))
    b = render_raw(gl_ctx, scene)
    codes = b["diffuse"][..., 3]
    hit = np.rint(b["object_id"]).reshape(H, W) >= 0
    found = set(np.unique(codes[hit]))
    assert {-2.0, -1.0, 1.0, 2.0} <= found <= {-2.0, -1.0, 0.0, 1.0, 2.0}, found
    assert scene_features(scene).has_delta_light
    settings = FrameSettings(W, H, 1, 2, 0, False, "rnlm")
    for p in (RnlmSpatial(), RnlmYoung(), RnlmTemporal()):
        assert "SHADOW_STOP" in p.defines(scene_features(scene), settings), p.name
        off = type(p)(type(p).Params(shadow_stop=False))
        assert "SHADOW_STOP" not in off.defines(scene_features(scene), settings), p.name


def _edge_band(pos, oid):
    """Floor pixels inside the ball's shadow within 0.15 m of its rim, and outside it likewise."""
    r = np.hypot(pos[..., 0], pos[..., 2])
    floor = np.rint(oid).reshape(H, W) == 0
    return floor & (r < 0.48) & (r > 0.33), floor & (r > 0.52) & (r < 0.67)


@pytest.fixture(scope="module")
def reference(gl_ctx):
    """The scene's radiance at 1024 spp, the pixels' centres (the filters' own target): its noise
    is ~1/32 of one sample's, far below the biases measured below."""
    with mgl_gi.Renderer(hovering_ball(), width=W, height=H, spp=1024, bounces=2, seed=9, denoise="none",
                         ctx=gl_ctx) as r:
        out = r.render(0, aovs=())
        return {"color": out["color"][..., :3].astype(np.float64), "position": r.pipeline.read("position"),
                "object_id": r.pipeline.read("object_id")}


def _denoised_bias(ctx, stop: bool, reference, seeds=4):
    """The default RNLM's first frame (every filter at its strongest: no history), the mean
    relative error of the shadow's inner band and of the lit band around it, over `seeds`."""
    params = {"rnlm_spatial": RnlmSpatial.Params(shadow_stop=stop), "rnlm_young": RnlmYoung.Params(shadow_stop=stop),
              "rnlm_temporal": RnlmTemporal.Params(shadow_stop=stop)}
    inner, outer = _edge_band(reference["position"], reference["object_id"])
    ref = reference["color"]
    biases = []
    for seed in range(seeds):
        with mgl_gi.Renderer(hovering_ball(), width=W, height=H, bounces=2, seed=seed, ctx=ctx,
                             pass_params=params) as r:
            img = r.render(0, aovs=())["color"][..., :3].astype(np.float64)
        biases.append([img[band].mean() / ref[band].mean() - 1.0 for band in (inner, outer)])
    return np.mean(biases, axis=0)


def test_04_the_filters_keep_a_hard_shadow_dark(gl_ctx, reference):
    """On the first frame the filters' taps reach 2-6 pixels; without the stop, the lit floor
    next to the shadow brightens its inner band (the sky and the sun against the sky alone: the
    lit floor is ~10x brighter) and the lit band darkens. With it, the inner band's bias is at
    most a third of what it was, and under 10% (measured, 4 seeds: +26% without, -2% with; the
    lit band -3% without, +1% with)."""
    off = _denoised_bias(gl_ctx, False, reference)
    on = _denoised_bias(gl_ctx, True, reference)
    print("inner / outer band bias, stop off", off, "on", on)
    assert off[0] > 0.1, off                     # the case is a test: without the stop, the shadow fills in
    assert abs(on[0]) < abs(off[0]) / 3.0 and abs(on[0]) < 0.1, (on, off)
    assert abs(on[1]) <= abs(off[1]) + 0.01, (on, off)     # and the lit side loses nothing


def test_05_the_guide_carries_the_codes_in_its_sign_bits(gl_ctx):
    """rnlm_spatial and rnlm_young read a tap's code from the guide texel they fetch anyway
    (glsl/lib/packed.glsl: the guide halves' sign bits; buffers.guide_shadow_code its twin): it is
    the path tracer's code of that pixel, exactly, and the guide's values read back unsigned."""
    from mgl_gi.buffers import guide_shadow_code, unpack_guide_geometry
    from recon_util import make_pipeline, render
    scene = hovering_ball(sun_overhead(0.0) + point_light(0.3))      # two delta lights: indices 0, 1
    pipe = make_pipeline(scene, gl_ctx, W, H)
    render(pipe, 0)
    stored = pipe.buffers.read_stored("rnlm_guide")
    codes = pipe.read("diffuse")[..., 3]
    assert set(np.unique(codes)) >= {-2.0, -1.0, 1.0, 2.0}
    np.testing.assert_array_equal(guide_shadow_code(stored), codes)
    guide, _ = unpack_guide_geometry(stored)
    assert (guide >= 0.0).all() and np.array_equal(guide, pipe.read("rnlm_guide"))


def test_06_codes_go_to_the_first_seven_lights(gl_ctx):
    """The guide carries a light's index + 1 in 3 bits: of 9 point lights, samples of lights 7
    and 8 get code 0 (no stop), the others theirs."""
    lights = "".join(point_light(-0.8 + 0.2 * i) for i in range(9))
    codes = render_raw(gl_ctx, hovering_ball(lights))["diffuse"][..., 3]
    assert np.abs(codes).max() == 7.0 and set(np.abs(np.unique(codes))) == {0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0}

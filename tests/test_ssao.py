"""SSAO on matte surfaces: GL against the oracle, and geometry with known answers."""
from __future__ import annotations

import numpy as np
import pytest

import mgl_gi
from mgl_gi.oracle import ssao as oracle
from mgl_gi.scene import model as m

from conftest import SCENES
from mgl_gi.passes.ssao import Ssao
from gl_backends import on_both_backends
from recon_util import close_fraction, make_pipeline, render, run_until, snapshot

ON = {"ssao": Ssao.Params(enabled=True)}     # an option, off by default

WHITE = m.Material("white", albedo=(0.7, 0.7, 0.7), roughness=1.0, specular=0.04)
GLOSSY = m.Material("glossy", albedo=(0.9, 0.9, 0.9), roughness=0.1, metallic=1.0)


def scene_of(objects, materials=(WHITE,), position=(0.0, 1.0, 3.0), look_at=(0.0, 0.3, 0.0)):
    return m.Scene(render=m.RenderSettings(64, 36, 1, 2, 0),
                   camera=m.Camera(position=position, look_at=look_at, fov_y=50.0),
                   environment=m.Environment((0.5, 0.6, 0.8)),
                   materials={x.name: x for x in materials}, objects=tuple(objects))


FLOOR = m.Quad("white", (-3.0, 0.0, -3.0), (0.0, 0.0, 6.0), (6.0, 0.0, 0.0))
WALL = m.Quad("white", (-3.0, 0.0, -0.5), (6.0, 0.0, 0.0), (0.0, 3.0, 0.0))


# (scene, frame, frames rendered before it, ssao params): a fresh history (every matte pixel
# has an estimate), and a moving object after 4 frames with the cut at 3 frames (the
# disocclusions short, the rest long: both sides of the cut in one frame)
ORACLE_CASES = [("paper_room.toml", 0, 0, ON["ssao"]), ("cornell.toml", 0, 0, ON["ssao"]),
                ("moving_object.toml", 4, 4, Ssao.Params(enabled=True, max_history=3.0))]


@on_both_backends
@pytest.mark.parametrize("scene_file,frame,before,params", ORACLE_CASES, ids=[f"{c[0]}-{c[1]}" for c in ORACLE_CASES])
def test_ssao_matches_oracle(gl_ctx, scene_file, frame, before, params):
    scene = mgl_gi.load_scene(SCENES / scene_file)
    pipe = make_pipeline(scene, gl_ctx, params={"ssao": params})
    for f in range(frame - before, frame):
        render(pipe, f)
    fc, ssao = run_until(pipe, frame, "ssao")
    inp = snapshot(pipe, ("position", "normal", "material", "depth"))
    inp["history_length"] = pipe.read("history_diffuse")[..., 3].astype(np.float64)   # this frame's (after rnlm_temporal)
    matte = (inp["position"][..., 3] > 0) & (inp["material"][..., 3] <= 0.5)
    short = matte & (inp["history_length"] < params.max_history)
    assert short.sum() > 50 and (before == 0 or (matte & ~short).sum() > 50)
    ssao.run(fc)
    raw = oracle.raw(inp, ssao.params, fc.camera_uniforms)
    # A sample's occlusion is a depth comparison at a projected pixel: float32 projection can
    # land one pixel over on an edge, so 2% of the pixels may differ by one sample (1/8);
    # the rest agree to float32 rounding (1e-5).
    assert close_fraction(pipe.read("ao_raw")[..., 0], raw, 1e-5, 1e-5) >= 0.98
    assert np.max(np.abs(pipe.read("ao_raw")[..., 0] - raw)) <= 2.0 / ssao.params.samples + 1e-5
    # The blur from the GL raw AO: only weights, 1e-5.
    blurred = oracle.blur(inp, pipe.read("ao_raw")[..., 0], fc.camera_uniforms)
    np.testing.assert_allclose(pipe.read("ao")[..., 0], blurred, rtol=1e-5, atol=1e-5)


def test_open_floor_is_unoccluded(gl_ctx):
    """A plane alone occludes nothing: ao = 1 (the bias keeps it from occluding itself)."""
    pipe = make_pipeline(scene_of([FLOOR]), gl_ctx, params=ON)
    render(pipe, 0)
    hit = pipe.read("position")[..., 3] > 0
    assert hit.sum() > 500
    np.testing.assert_allclose(pipe.read("ao")[..., 0][hit], 1.0, atol=1e-6)


def test_corner_is_occluded_and_fades_with_distance(gl_ctx):
    """Floor meeting a wall: the floor next to the wall is occluded, a radius away it is not."""
    pipe = make_pipeline(scene_of([FLOOR, WALL]), gl_ctx, params=ON)
    render(pipe, 0)
    pos, ao = pipe.read("position"), pipe.read("ao")[..., 0]
    floor = (pos[..., 3] > 0) & (np.abs(pos[..., 1]) < 1e-4)
    dist = pos[..., 2] + 0.5                      # distance from the wall, metres
    near, far = floor & (dist < 0.25), floor & (dist > 0.6)   # pixels are ~0.1 m here
    assert near.sum() >= 3 and far.sum() > 50
    assert ao[near].mean() < 0.95                 # part of the hemisphere is closed next to a corner
    np.testing.assert_allclose(ao[far], 1.0, atol=1e-6)   # beyond the 0.5 m radius: open


def test_glossy_pixels_get_no_ao(gl_ctx):
    """Glossy pixels (SSDO's) have no estimate: -1 (rnlm_spatial applies no AO ratio there)."""
    sphere = m.Sphere("glossy", (0.0, 0.5, 0.0), 0.5)
    pipe = make_pipeline(scene_of([FLOOR, sphere], (WHITE, GLOSSY)), gl_ctx, params=ON)
    render(pipe, 0)
    glossy = pipe.read("material")[..., 3] > 0.5
    assert glossy.sum() > 20
    np.testing.assert_array_equal(pipe.read("ao")[..., 0][glossy], -1.0)


@pytest.mark.parametrize("max_history", [3.0, 8.0])
def test_ao_only_where_the_history_is_short(gl_ctx, max_history):
    """The estimate is made only where rnlm_spatial would use it: a diffuse history shorter
    than max_history frames (this frame's, after rnlm_temporal), -1 elsewhere. On a still view
    every history grows past the cut, so frame 0 has an estimate on every matte pixel, a frame
    past the cut none; in between the GL pass still follows the oracle (test_ssao_matches_oracle's
    tolerances) with the cut applied."""
    on = {"ssao": Ssao.Params(enabled=True, max_history=max_history)}
    pipe = make_pipeline(scene_of([FLOOR, WALL]), gl_ctx, params=on)
    n_frames = int(max_history) + 1
    for f in range(n_frames + 1):
        fc, ssao = run_until(pipe, f, "ssao")
        inp = snapshot(pipe, ("position", "normal", "material", "depth"))
        inp["history_length"] = pipe.read("history_diffuse")[..., 3].astype(np.float64)
        ssao.run(fc)
        for p in pipe.passes[pipe.passes.index(ssao) + 1:]:
            p.run(fc)
        ao_raw, ao = pipe.read("ao_raw")[..., 0], pipe.read("ao")[..., 0]
        hit = inp["position"][..., 3] > 0
        short = hit & (inp["history_length"] < max_history)
        np.testing.assert_array_equal(ao_raw[~short], -1.0)
        np.testing.assert_array_equal(ao[~short], -1.0)
        assert np.all(ao_raw[short] >= 0.0) and np.all(ao[short] >= 0.0)
        if f == 0:
            assert short.sum() == hit.sum() > 500
        if f == n_frames:
            assert short.sum() == 0
        raw = oracle.raw(inp, ssao.params, fc.camera_uniforms)
        assert close_fraction(ao_raw, raw, 1e-5, 1e-5) >= 0.98
        np.testing.assert_allclose(ao, oracle.blur(inp, ao_raw, fc.camera_uniforms), rtol=1e-5, atol=1e-5)

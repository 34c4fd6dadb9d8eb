"""SSDO along the specular lobe: GL against the oracle, and configurations with known answers."""
from __future__ import annotations

import numpy as np
import pytest

import mgl_gi
from mgl_gi.oracle import ssdo as oracle
from mgl_gi.scene import model as m

from conftest import SCENES
from mgl_gi.passes.ssdo import Ssdo
from gl_backends import on_both_backends
from recon_util import close_fraction, make_pipeline, render, run_until, snapshot, velocities

ON = {"ssdo": Ssdo.Params(enabled=True)}     # an option, off by default
from test_ssao import FLOOR, WALL, scene_of

SKY = (0.5, 0.6, 0.8)


def glossy(roughness):
    return m.Material("shiny", albedo=(0.9, 0.9, 0.9), roughness=roughness, metallic=1.0)


@on_both_backends
@pytest.mark.parametrize("frames", [[0], [0, 1, 2]], ids=["first_frame", "with_previous_colour"])
def test_ssdo_matches_oracle(gl_ctx, frames):
    scene = mgl_gi.load_scene(SCENES / "paper_room.toml")
    pipe = make_pipeline(scene, gl_ctx, params=ON)
    for f in frames[:-1]:
        render(pipe, f)
    fc, ssdo = run_until(pipe, frames[-1], "ssdo")
    inp = snapshot(pipe, ("position", "normal", "material", "depth", "object_id", "color"))
    have_prev = len(frames) > 1
    ssdo.run(fc)
    raw = oracle.raw(inp, ssdo.params, fc.camera_uniforms, velocities(scene, frames[-1]),
                     scene.environment.radiance, have_prev)
    got = pipe.read("do_raw")
    glossy_px = inp["material"][..., 3] > 0.5
    assert glossy_px.sum() > 30
    if not have_prev:                               # no previous colour: no estimate at all
        np.testing.assert_array_equal(got, 0.0)
        np.testing.assert_array_equal(raw, 0.0)
        return
    assert np.abs(raw).max() > 0
    # March steps are depth comparisons at projected pixels; float32 may move one of them by a
    # pixel at an occluder's edge, changing one of the 8 samples: 3% of the glossy pixels may
    # differ, the rest agree to float32 rounding.
    assert close_fraction(got[glossy_px], raw[glossy_px], 1e-4, 1e-5) >= 0.97
    np.testing.assert_array_equal(got[~glossy_px], 0.0)
    blurred = oracle.blur(inp, got, fc.camera_uniforms)
    np.testing.assert_allclose(pipe.read("do"), blurred, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("roughness", [0.0, 0.05, 0.3])
def test_open_glossy_floor_sees_the_sky(gl_ctx, roughness):
    """Nothing above a glossy floor: every lobe direction escapes, do = sky radiance, a = 1.
    Roughness 0 (a mirror) must not divide by zero."""
    floor = m.Quad("shiny", FLOOR.corner, FLOOR.edge1, FLOOR.edge2)
    scene = scene_of([floor], (glossy(roughness),))
    scene = mgl_gi.scene.model.Scene(**{**scene.__dict__, "environment": m.Environment(SKY)})
    pipe = make_pipeline(scene, gl_ctx, params=ON)
    render(pipe, 0)
    render(pipe, 1)                         # SSDO needs a previous frame
    hit = pipe.read("position")[..., 3] > 0
    do = pipe.read("do")
    assert np.all(np.isfinite(do))
    np.testing.assert_allclose(do[hit][:, :3], np.broadcast_to(SKY, (hit.sum(), 3)), rtol=1e-5)
    np.testing.assert_allclose(do[hit][:, 3], 1.0, atol=1e-6)


def test_wall_in_front_of_a_glossy_floor_is_reflected(gl_ctx):
    """A wall standing on a glossy floor: next to it the lobe hits the wall (closed, bringing the
    wall's last-frame colour, not the sky); nothing else is in the scene to occlude."""
    floor = m.Quad("shiny", FLOOR.corner, FLOOR.edge1, FLOOR.edge2)
    red = m.Material("red", albedo=(0.8, 0.1, 0.05), roughness=1.0, specular=0.0)
    wall = m.Quad("red", WALL.corner, WALL.edge1, WALL.edge2)
    scene = scene_of([floor, wall], (glossy(0.2), red))
    scene = mgl_gi.scene.model.Scene(**{**scene.__dict__, "environment": m.Environment(SKY)})
    pipe = make_pipeline(scene, gl_ctx, params=ON)
    render(pipe, 0)
    render(pipe, 1)                         # frame 1 has frame 0's colour to reflect
    pos, do = pipe.read("position"), pipe.read("do")
    floor_px = (pos[..., 3] > 0) & (np.abs(pos[..., 1]) < 1e-4)
    near = floor_px & (pos[..., 2] + 0.5 < 0.5)       # within 0.5 m of the wall (radius 1 m)
    assert near.sum() > 20
    assert do[near][:, 3].mean() < 0.3
    wall_colour = pipe.read("color")[..., :3][(pos[..., 3] > 0) & (np.abs(pos[..., 2] + 0.5) < 1e-4)].mean(0)
    # The reflected radiance is the red wall's, not the blue sky's.
    got = do[near][:, :3].mean(0)
    assert abs(got[2] / got[0] - wall_colour[2] / wall_colour[0]) < abs(got[2] / got[0] - SKY[2] / SKY[0])

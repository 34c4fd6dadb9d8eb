"""The young-history filter (rnlm_young): GL against its oracle, what it leaves alone, what it must do."""
from __future__ import annotations

import numpy as np
import pytest

import mgl_gi
from mgl_gi.buffers import unpack_guide_geometry
from mgl_gi.metrics import relmse
from mgl_gi.oracle import rnlm_young as oracle
from mgl_gi.passes.rnlm_young import RnlmYoung, camera_cut

from conftest import SCENES
from gl_backends import on_both_backends
from recon_util import close_fraction, make_pipeline, render, run_until, snapshot

INPUTS = ("history_diffuse", "history_specular", "rnlm_guide", "material", "diffuse")   # diffuse: shadow codes (.w)


def young_inputs(pipe) -> dict:
    """The pass's inputs as the oracle takes them: the lobes (views of history_lobes), the
    guide, the material, and this frame's geometry samples (packed in rnlm_guide)."""
    inp = snapshot(pipe, INPUTS)
    inp["history_geometry"] = unpack_guide_geometry(pipe.buffers.read_stored("rnlm_guide"))[1].astype(np.float64)
    return inp


def young_output(pipe) -> dict:
    """young_lobes as the two lobes (H x W x 4 each, .a the history length)."""
    lobes = pipe.read("young_lobes")
    return {"young_diffuse": lobes[..., 0:4], "young_specular": lobes[..., 4:8]}

# (id, scene file, pass params, frames before): the first frame (every pixel young), a moving
# scene three frames on (young and long histories side by side, longer young histories: a fade
# 0 < a < 1), one and three levels (the second reads the first's output).
CASES = [
    ("first_frame", "paper_room.toml", RnlmYoung.Params(), []),
    ("moving", "moving_object.toml", RnlmYoung.Params(young_frames=4.0), [0, 1, 2]),
    ("one_level", "moving_object.toml", RnlmYoung.Params(levels=1, young_frames=4.0), [0, 1]),
    ("three_levels_first_frame", "paper_room.toml", RnlmYoung.Params(levels=3), []),
]

# float32 against float64: per level a sum of 16 terms whose weights are exponentials of
# block-mean differences over their noise sigmas and of squared plane distances (agreement ~1e-6
# relative before the output was stored as half floats), then each level's output rounded to a
# half float on both sides: a value near a rounding boundary lands one half step apart, up to
# 2^-10 relative (measured worst 9.3e-4 over these cases and jittered ones, every pixel within
# 1e-3), so 1e-3, with 0.1% of the pixels allowed beyond it.
RTOL, ATOL, MIN_FRACTION = 1e-3, 1e-6, 0.999


@on_both_backends
@pytest.mark.parametrize("case,scene_file,params,before", CASES, ids=[c[0] for c in CASES])
def test_young_matches_oracle(gl_ctx, case, scene_file, params, before):
    scene = mgl_gi.load_scene(SCENES / scene_file)
    pipe = make_pipeline(scene, gl_ctx, params={"rnlm_young": params})
    for f in before:
        render(pipe, f)
    fc, yp = run_until(pipe, len(before), "rnlm_young")
    inp = young_inputs(pipe)
    yp.dispatch(fc)         # on any frame (the pass itself runs on the cold ones: test below)
    want = oracle.filter(inp, yp.params, fc.camera_uniforms)
    out = young_output(pipe)
    young = (inp["history_diffuse"][..., 3] < 1.0 + params.young_frames) & (inp["history_geometry"][..., 3] >= 0.0)
    assert young.mean() > 0.05, f"{case}: too few young pixels to test ({young.mean():.1%})"
    for name in ("young_diffuse", "young_specular"):
        got = out[name]
        frac = close_fraction(got, want[name], RTOL, ATOL)
        assert frac >= MIN_FRACTION, f"{case}: {name} agrees on {frac:.3%} of the pixels"
        # and it did filter: the young pixels moved (else the test would pass on a copy)
        moved = np.abs(got[..., :3] - inp[name.replace("young", "history")][..., :3]).max(-1) > 1e-4
        if name == "young_diffuse":
            assert moved[young].mean() > 0.5, f"{case}: only {moved[young].mean():.1%} of the young pixels changed"


def test_a_long_history_passes_through(gl_ctx):
    """Where the history holds young_frames + 1 frames or more, the output is the history itself
    (exactly: the taps are not taken, and the history's halves are stored as they were), its
    length kept in .a."""
    scene = mgl_gi.load_scene(SCENES / "moving_object.toml")
    pipe = make_pipeline(scene, gl_ctx, params={"rnlm_young": RnlmYoung.Params(young_frames=1.0)})
    for f in range(4):
        render(pipe, f)
    fc, yp = run_until(pipe, 4, "rnlm_young")
    inp = young_inputs(pipe)
    yp.dispatch(fc)
    old = inp["history_diffuse"][..., 3] >= 2.0
    assert old.mean() > 0.5
    out = young_output(pipe)
    for name in ("diffuse", "specular"):
        np.testing.assert_array_equal(out[f"young_{name}"][old], inp[f"history_{name}"][old].astype(np.float32))


def test_it_runs_on_the_cold_frames_only(gl_ctx):
    """moving_object: the young_frames (6) frames from frame 0 and from the camera cut at frame 8
    (RnlmYoung.cold), not the frames between, where it would cost its taps wherever scattered
    histories are short; all its levels on the first of each, later_levels (1) on the others."""
    scene = mgl_gi.load_scene(SCENES / "moving_object.toml")
    pipe = make_pipeline(scene, gl_ctx, width=32, height=18)
    yp = next(p for p in pipe.passes if p.name == "rnlm_young")
    assert (yp.params.young_frames, yp.params.levels, yp.params.later_levels) == (6.0, 2, 1)
    ran = {}
    for f in range(16):
        fc = pipe.frame_context(f)
        for p in pipe.passes:
            p.run(fc)
        if fc.has_run("rnlm_young"):
            ran[f] = yp.frame_levels(fc)
    assert ran == {0: 2, 1: 1, 2: 1, 3: 1, 4: 1, 5: 1, 8: 2, 9: 1, 10: 1, 11: 1, 12: 1, 13: 1}


def test_older_histories_take_sigma_l_old(gl_ctx):
    """A history of 2 frames or more is edge-stopped with sigma_l_old, not sigma_l: GL agrees
    with the oracle, and not with the oracle given sigma_l_old = sigma_l (the stop of before),
    on the young pixels whose history holds 2 frames or more (moving_object's frame 2)."""
    scene = mgl_gi.load_scene(SCENES / "moving_object.toml")
    params = RnlmYoung.Params(young_frames=4.0, levels=1, sigma_l=2.0, sigma_l_old=1.0)
    pipe = make_pipeline(scene, gl_ctx, params={"rnlm_young": params})
    for f in (0, 1):
        render(pipe, f)
    fc, yp = run_until(pipe, 2, "rnlm_young")
    inp = young_inputs(pipe)
    yp.dispatch(fc, 1)
    got = young_output(pipe)["young_diffuse"]
    older = (inp["history_diffuse"][..., 3] >= 2.0) & (inp["history_diffuse"][..., 3] < 5.0) \
        & (inp["history_geometry"][..., 3] >= 0.0)
    assert older.mean() > 0.3, older.mean()
    want = oracle.filter(inp, params, fc.camera_uniforms, 1)["young_diffuse"]
    same_sigma = oracle.filter(inp, RnlmYoung.Params(young_frames=4.0, levels=1, sigma_l=2.0, sigma_l_old=2.0),
                               fc.camera_uniforms, 1)["young_diffuse"]
    assert close_fraction(got[older], want[older], RTOL, ATOL) >= MIN_FRACTION
    # the two stops differ on most of these pixels, by more than the tolerance
    assert close_fraction(got[older], same_sigma[older], RTOL, ATOL) < 0.5


@pytest.mark.parametrize("young_frames, order, want", [
    (2.0, range(11), [0, 1, 8, 9]),                     # the frame after each too: the cut remembered
    (1.0, [0, 1, 2, 8, 9, 3, 4, 9, 10], [0, 8, 3, 9]),  # out of order: each jump restarts the history
])
def test_cold_frames_follow_the_history(gl_ctx, young_frames, order, want):
    """RnlmYoung.cold against the frames a pipeline is asked for: young_frames frames from a
    restart or a cut (moving_object cuts at frame 8), whatever order they come in."""
    scene = mgl_gi.load_scene(SCENES / "moving_object.toml")
    pipe = make_pipeline(scene, gl_ctx, width=32, height=18,
                         params={"rnlm_young": RnlmYoung.Params(young_frames=young_frames)})
    ran = []
    for f in order:
        fc = pipe.frame_context(f)
        for p in pipe.passes:
            p.run(fc)
        if fc.has_run("rnlm_young"):
            ran.append(f)
    assert ran == want


def test_camera_cut():
    cam = {"u_prev_cam_forward": (0.0, 0.0, -1.0), "u_cam_forward": (0.0, 0.0, -1.0), "u_tan_half_fov": 0.5,
           "u_prev_cam_pos": (0.0, 0.0, 0.0), "u_cam_pos": (0.05, 0.0, 0.0), "u_depth_unit": 1.0}
    assert not camera_cut(cam)
    assert camera_cut({**cam, "u_cam_pos": (0.2, 0.0, 0.0)})               # moved a fifth of the extent
    assert camera_cut({**cam, "u_cam_forward": (0.6, 0.0, -0.8)})          # turned 37 degrees, fov 53
    assert not camera_cut({**cam, "u_cam_forward": (0.1, 0.0, -1.0)})      # 6 degrees
    assert camera_cut({**cam, "u_prev_tan_half_fov": 0.5, "u_tan_half_fov": 0.2})   # zoomed in 2.5x
    assert not camera_cut({**cam, "u_prev_tan_half_fov": 0.5, "u_tan_half_fov": 0.4})


def test_levels_0_leaves_the_pass_out(gl_ctx):
    scene = mgl_gi.load_scene(SCENES / "paper_room.toml")
    r = mgl_gi.Renderer(scene, width=32, height=18, ctx=gl_ctx, pass_params={"rnlm_young": RnlmYoung.Params(levels=0)})
    assert "rnlm_young" not in r.pipeline.pass_names
    assert "rnlm_young" in mgl_gi.Renderer(scene, width=32, height=18, ctx=gl_ctx).pipeline.pass_names


def test_the_first_frame_comes_nearer_the_reference(gl_ctx):
    """Issue 13: the first frame (and the one after a cut) is where the history is 1 frame; the
    filter lowers its error against a converged render (moving_object at the sweep's 160x90, a
    256-spp jittered (box) reference, the default rnlm against levels 0; measured with seeds
    0 / 1 / 2: 0.84x / 0.86x / 0.90x, so 0.95 leaves room for the seed's noise; at 64x36 the
    same window is a larger part of the scene and the gain ~2%)."""
    scene = mgl_gi.load_scene(SCENES / "moving_object.toml")
    W, H = 160, 90
    ref = mgl_gi.Renderer(scene, width=W, height=H, spp=256, jitter=True, denoise="none", ctx=gl_ctx).render(0)["color"]
    err = {}
    for levels in (0, 2):
        r = mgl_gi.Renderer(scene, width=W, height=H, ctx=gl_ctx, pass_params={"rnlm_young": RnlmYoung.Params(levels=levels)})
        err[levels] = relmse(r.render(0)["color"], ref)
    assert err[2] < 0.95 * err[0], err

"""The antialiasing after compose (resolve): GL against its oracle, and what it must do."""
from __future__ import annotations


import numpy as np
import pytest

import mgl_gi
from mgl_gi.metrics import relmse
from mgl_gi.oracle import resolve as oracle
from mgl_gi.passes.resolve import Resolve

from conftest import SCENES
from gl_backends import on_both_backends
from recon_util import close_fraction, make_pipeline, render, run_until, snapshot, velocities

W, H = 64, 36


@pytest.fixture(scope="module")
def room():
    return mgl_gi.load_scene(SCENES / "paper_room.toml")


def jittered_pipeline(scene, ctx, params=None):
    from mgl_gi.passes.base import FrameSettings
    from mgl_gi.pipeline import Pipeline
    settings = FrameSettings(W, H, 1, scene.render.bounces, 0, False, "rnlm", frame_jitter=True)
    return Pipeline(scene, settings, ctx, params)


@on_both_backends
@pytest.mark.parametrize("frame", [0, 5])
def test_coverage_matches_oracle(gl_ctx, room, frame):
    """Geometric antialiasing: the oracle traces the four subsample rays itself. Tolerance: the
    colours are the composed ones, averaged (float32: 1e-6 relative); a subsample ray that grazes
    a silhouette may hit the other surface in float32 than in float64: 0.5% of the pixels."""
    pipe = make_pipeline(room, gl_ctx)
    for f in range(frame):
        render(pipe, f)
    fc, rs = run_until(pipe, frame, "resolve")
    assert not rs.temporal(fc.settings)
    inp = snapshot(pipe, ("composed", "object_id"))
    rs.run(fc)
    ids = oracle.subsample_ids(room, W, H, frame)
    want = oracle.coverage(inp["composed"], inp["object_id"][..., 0], ids)
    frac = close_fraction(pipe.read("color")[..., :3], want, 1e-6, 1e-7)
    assert frac >= 0.995, f"colour agrees on {frac:.3%}"
    # Silhouettes were mixed: some pixels changed, and only where a subsample saw another object.
    changed = np.any(np.abs(pipe.read("color")[..., :3] - inp["composed"][..., :3]) > 1e-6, -1)
    other = np.any(np.abs(ids - inp["object_id"][..., :1]) > 0.5, -1)
    assert changed.sum() > 20 and not np.any(changed & ~other)
    # The 8-bit display of the same colour: GL's pow and unorm conversion in float32 against
    # float64 rint can land one level apart at a rounding boundary (as test_compose allows).
    d = np.abs(pipe.read("display")[..., :3].astype(int) - oracle.display(pipe.read("color")[..., :3]).astype(int))
    assert d.max() <= 1 and (d > 0).mean() < 1e-3, (d.max(), (d > 0).mean())


@on_both_backends
@pytest.mark.parametrize("variant", ["moving", "static"])
def test_temporal_matches_oracle(gl_ctx, room, variant):
    """Temporal antialiasing of the jittered frames, frame 4 after 0..3. Tolerances: the history is
    half floats (2^-11); Catmull-Rom and YCoCg in float32 against float64: 2e-3 relative on 99.5%
    of the pixels (a texel's depth test can flip at its bound)."""
    scene = room if variant == "moving" else room.with_camera_held()
    pipe = jittered_pipeline(scene, gl_ctx)
    for f in range(4):
        render(pipe, f)
    fc, rs = run_until(pipe, 4, "resolve")
    assert rs.temporal(fc.settings)
    inp = snapshot(pipe, ("composed", "motion", "position", "object_id", "taa_history"))
    rs.run(fc)
    ids = None if variant == "static" else oracle.subsample_ids(scene, W, H, 4)
    color, history = oracle.temporal(inp, rs.params, fc.camera_uniforms, velocities(scene, 4),
                                     rs.history(fc).age, static=variant == "static", exposure=fc.settings.exposure,
                                     ids=ids)
    assert close_fraction(pipe.read("color")[..., :3], color, 2e-3, 1e-5) >= 0.995
    assert close_fraction(pipe.read("taa_history"), history, 2e-3, 1e-5) >= 0.995


def test_temporal_under_motion_does_not_drift_from_the_box_filtered_image(gl_ctx, monkeypatch):
    """Along tools/sweep.py's orbit of the paper room (the camera moving), the frame jitter's
    temporal antialiasing stays about as close to a box-filtered reference as the geometric one
    on pixel centres. Measured at 128x72, frame 11, relMSE jittered / centres: 1.04 (0.00980 vs
    0.00944); 1.81 when the whole 3x3 spanned the clip box and every pixel was resampled (the
    floor beside the cube took the cube's colour and kept it: 0.01134 at frame 3 -> 0.01712).
    Bound 1.25: between the two, above the reference's own noise (256 spp)."""
    from conftest import ROOT
    monkeypatch.syspath_prepend(str(ROOT / "tools"))
    import sweep
    w, h = 128, 72
    scene = sweep.load_path_scene({"scene": str(SCENES / "paper_room.toml"), "frames": 16, "orbit": 20.0})
    with mgl_gi.Renderer(scene, width=w, height=h, spp=256, jitter=True, denoise="none", ctx=gl_ctx) as r:
        ref = r.render(11)["color"]
    err = {}
    for jitter in (False, True):
        with mgl_gi.Renderer(scene, width=w, height=h, ctx=gl_ctx, frame_jitter=jitter) as r:
            for f in range(12):
                img = r.render(f)["color"]
            assert ("resolve" in r.pipeline.pass_names) and r.pipeline.settings.frame_jitter == jitter
        err[jitter] = relmse(img, ref)
    assert err[True] < 1.25 * err[False], err


def test_temporal_static_view_converges_to_the_box_filtered_image(gl_ctx, room):
    """A still view with the frame jitter: the resolved image keeps approaching a jittered (box
    filtered) reference. At 160x90 (measured 0.00504 / 0.00328 / 0.00281 at 4 / 16 / 32 frames;
    on 160x90 it goes on to 256 frames and ends below the geometric antialiasing, README's
    Results). Not at 64x36: there the error rises from 16 to 32 frames (0.0058 -> 0.0068; 96x54
    0.0047 -> 0.0049), a small image's share of shadow-edge pixels, whose spatial filter takes
    the taps of the side this frame's jittered sample fell on (SHADOW_STOP with the frame
    jitter), while the history mixes both sides; before the stop 0.0091 -> 0.0087."""
    scene = room.with_camera_held()
    w, h = 160, 90
    ref = mgl_gi.Renderer(scene, width=w, height=h, spp=512, jitter=True, denoise="none", ctx=gl_ctx).render(0)["color"]
    err = {}
    r = mgl_gi.Renderer(scene, width=w, height=h, ctx=gl_ctx, frame_jitter=True)
    for f in range(32):
        img = r.render(f)["color"]
        if f + 1 in (4, 16, 32):
            err[f + 1] = relmse(img, ref)
    r.release()
    assert err[32] < err[16] < 0.9 * err[4], err
    assert err[32] < 0.7 * err[4], err


def test_coverage_lowers_the_error_against_a_box_filtered_reference(gl_ctx, room):
    """On pixel centres, the geometric antialiasing brings silhouettes nearer to a box-filtered
    reference than showing each pixel's centre surface (the ablation enabled=False)."""
    ref = mgl_gi.Renderer(room, width=W, height=H, spp=256, jitter=True, denoise="none", ctx=gl_ctx).render(6)["color"]
    err = {}
    for on in (True, False):
        r = mgl_gi.Renderer(room, width=W, height=H, ctx=gl_ctx, pass_params={"resolve": Resolve.Params(enabled=on)})
        for f in range(7):
            img = r.render(f)["color"]
        err[on] = relmse(img, ref)
        assert ("resolve" in r.pipeline.pass_names) == on
    assert err[True] < 0.9 * err[False], err


def test_without_a_temporal_filter_there_is_nothing_to_resolve(gl_ctx, room):
    for denoise in ("none", "oidn"):
        passes = mgl_gi.pipeline.build_passes(denoise)
        assert "resolve" not in [p.name for p in passes]

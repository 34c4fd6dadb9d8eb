"""The still-frame warm-up: where frame 0 is a still moment (no object moves; the camera held before
frame 0, as a camera path is), `--warmup` renders frame 0 again with other random numbers (sample
passes 1..16 under auto) before it, so one frame at 1 spp carries the history of a sequence
(Renderer.still_repeats, warmup_plan; the path tracer's sample offset; FrameContext.repeat)."""
from __future__ import annotations

import json

import numpy as np
import pytest

import mgl_gi
from mgl_gi.cli import main
from mgl_gi.metrics import relmse
from mgl_gi.resources import builtin_scene

CORNELL = str(builtin_scene("cornell"))
MOTION = "tests/scenes/motion.toml"


@pytest.fixture(autouse=True)
def _repo_root(monkeypatch, request):
    monkeypatch.chdir(request.config.rootpath)


def test_the_still_repeat_rule(gl_ctx):
    """auto: 16 repeats of frame 0 where the warm-up reaches frame 0 in a still scene (rnlm: from
    any START; svgf: START <= 32, its reach); N: what the frames before START lack of N; none in a
    moving scene or without a temporal filter. The plan puts the repeats first."""
    still_box = mgl_gi.load_scene(CORNELL).with_render(width=8, height=8)
    moving = mgl_gi.load_scene(MOTION).with_render(width=8, height=8)          # objects move
    path = mgl_gi.load_scene(builtin_scene("paper_room")).with_render(width=8, height=8)   # the camera alone
    cases = [(still_box, "rnlm", {0: 16, 40: 16}), (still_box, "svgf", {0: 16, 32: 16, 33: 0}),
             (moving, "rnlm", {0: 0, 40: 0}), (moving, "svgf", {0: 0}), (still_box, "none", {0: 0}),
             (path, "rnlm", {0: 16, 32: 16, 33: 0}), (path, "svgf", {0: 16, 33: 0})]
    for scene, denoise, expected in cases:
        r = mgl_gi.Renderer(scene, ctx=gl_ctx, denoise=denoise)
        for start, n in expected.items():
            assert r.still_repeats(start) == n, (denoise, start)
        if denoise == "rnlm" and scene is still_box:
            assert r.still_repeats(2, 5) == 3 and r.still_repeats(10, 5) == 0 and r.still_repeats(0, 0) == 0
            assert r.warmup_plan(2, 5) == [(0, 1), (0, 2), (0, 3), (0, 0), (1, 0)]
            assert r.warmup_plan(0) == [(0, k) for k in range(1, 17)]
        r.release()


def test_a_sample_pass_takes_the_next_sample_indices(gl_ctx):
    """sample_pass k at spp uses the frame's sample indices k*spp .. (k+1)*spp - 1: at 2 spp, pass
    1 is the mean of 1-spp passes 2 and 3 (pass 0: of 0 and 1); and no two passes share random
    numbers: the raw 1-spp estimates of passes 0..4 all differ. Tolerance: float32 rounding of a
    mean of two (one dispatch sums both; here NumPy adds two stored means), 1e-5 relative."""
    scene = mgl_gi.load_scene(builtin_scene("paper_room")).with_render(width=24, height=16)

    def raw(spp, sample_pass):
        r = mgl_gi.Renderer(scene.with_render(spp=spp), ctx=gl_ctx, denoise="none", jitter=False)
        r.render(0, sample_pass=sample_pass)
        out = np.concatenate([r.pipeline.read(n)[..., :3] for n in ("diffuse", "specular")], axis=-1)
        r.release()
        return out

    one = [raw(1, k) for k in range(5)]
    for i in range(5):
        for j in range(i):
            assert not np.array_equal(one[i], one[j]), (i, j)
    for k in (0, 1):
        np.testing.assert_allclose(raw(2, k), (one[2 * k] + one[2 * k + 1]) / 2, rtol=1e-5, atol=1e-6)


def test_sample_pass_out_of_range_is_one_line(gl_ctx):
    r = mgl_gi.Renderer(mgl_gi.load_scene(CORNELL).with_render(width=8, height=8, spp=2 ** 20), ctx=gl_ctx,
                        denoise="none")
    for bad in (-1, 64, 1.5, True):
        with pytest.raises(mgl_gi.MglGiError, match="sample_pass: expected an integer in 0..63"):
            r.render(0, sample_pass=bad)
    r.release()


@pytest.mark.parametrize("denoise, most", [("rnlm", 0.85), ("svgf", 0.9)])
def test_the_warmup_brings_a_still_frame_0_closer_to_converged(gl_ctx, denoise, most):
    """paper_room made still, 64x36, 1 spp: frame 0 after the 16 repeats is closer to a 256-spp
    box-filtered reference (what the reconstruction aims at, its silhouettes antialiased) than
    frame 0 cold. The warmed frame's history averages 17 independent frames (rnlm's static
    variant: a progressive mean; svgf: its alpha-0.2 moving average, about 9 frames' worth), so
    its noise variance falls by that much; but the cold frame's error is mostly the in-frame
    filter's bias (its smoothing of a 1-spp frame), not noise, and that shrinks only as the
    history's weight grows, so the ratio is far above 1/17. Measured (relMSE): rnlm 0.0142 ->
    0.0077 (0.54; before the shadow stop 0.0248 -> 0.0083: the stop lowered the cold frame
    most), svgf 0.0977 -> 0.0740 (0.76). The bounds leave room for other machines' rounding,
    and a warm-up that did nothing (ratio 1) fails them."""
    scene = mgl_gi.load_scene(builtin_scene("paper_room")).with_camera_held().with_render(width=64, height=36,
                                                                                          spp=1)
    ref_r = mgl_gi.Renderer(scene.with_render(spp=256), ctx=gl_ctx, denoise="none", jitter=True)
    ref = ref_r.render(0, aovs=())["color"]
    ref_r.release()
    errs = {}
    for warmup in (0, "auto"):
        r = mgl_gi.Renderer(scene, ctx=gl_ctx, denoise=denoise)
        for frame, sample_pass in r.warmup_plan(0, warmup):
            r.render(frame, aovs=(), sample_pass=sample_pass)
        errs[warmup] = relmse(r.render(0, aovs=())["color"], ref)
        r.release()
    assert errs["auto"] < most * errs[0], errs


@pytest.mark.parametrize("denoise", ["rnlm", "svgf"])
def test_a_camera_path_takes_the_repeats_of_frame_0_as_history(gl_ctx, denoise):
    """paper_room as it is (its camera moves, nothing else; the camera is held before frame 0):
    the moving-scene filters take a repeat of frame 0 (FrameContext.repeat) as history, so the
    warmed frame 0 is closer to a 256-spp box-filtered reference, by about what the still scene
    gets (the same view and filter settings but the moving variants: rnlm's motion cap of 32
    frames is not reached; measured rnlm 0.0142 -> 0.0080, svgf 0.0977 -> 0.0740). A history
    that restarted at each repeat would give the cold frame itself: the bound 0.9 fails it. And
    frame 1 continues the warmed history (closer than frame 1 after a cold frame 0: rnlm 0.0084
    against 0.0113)."""
    scene = mgl_gi.load_scene(builtin_scene("paper_room")).with_render(width=64, height=36, spp=1)
    refs = []
    for f in (0, 1):
        ref_r = mgl_gi.Renderer(scene.with_render(spp=256), ctx=gl_ctx, denoise="none", jitter=True)
        refs.append(ref_r.render(f, aovs=())["color"])
        ref_r.release()
    errs = {}
    for warmup in (0, "auto"):
        r = mgl_gi.Renderer(scene, ctx=gl_ctx, denoise=denoise)
        assert len(r.warmup_plan(0, warmup)) == (16 if warmup == "auto" else 0)
        for frame, sample_pass in r.warmup_plan(0, warmup):
            r.render(frame, aovs=(), sample_pass=sample_pass)
        errs[warmup] = [relmse(r.render(f, aovs=())["color"], refs[f]) for f in (0, 1)]
        r.release()
    assert errs["auto"][0] < 0.9 * errs[0][0] and errs["auto"][1] < errs[0][1], errs


def test_a_repeat_is_history_only_when_nothing_moved(gl_ctx):
    """FrameContext.repeat: the same frame again with another sample pass, the same camera, no
    moving object. In a scene whose objects move it is never a repeat (their motion vectors would
    say they moved); rendering the same sample pass again is not one either (the same random numbers)."""
    def repeats(scene, second_pass):
        r = mgl_gi.Renderer(scene, ctx=gl_ctx)
        r.render(0, aovs=())
        fc = r.pipeline.frame_context(0, scene.camera.at(0), scene.camera.at(0), sample_pass=second_pass)
        r.release()
        return fc.repeat
    path = mgl_gi.load_scene(builtin_scene("paper_room")).with_render(width=8, height=8)
    moving = mgl_gi.load_scene(MOTION).with_render(width=8, height=8)
    assert repeats(path, 1) and not repeats(path, 0) and not repeats(moving, 1)


def test_warmup_0_stays_cold_and_auto_warms_up(tmp_path, gl_ctx):
    """--warmup 0 of a still frame 0 is today's cold frame bit for bit (a fresh Renderer's first
    frame); the default (auto) is another image, and --stats marks its 16 repeats."""
    size = ["--width", "24", "--height", "16"]
    stats = tmp_path / "s.json"
    assert main(["render", CORNELL, *size, "--warmup", "0", "--out", str(tmp_path / "cold.npy"), "-q"]) == 0
    assert main(["render", CORNELL, *size, "--out", str(tmp_path / "warm.npy"), "--stats", str(stats), "-q"]) == 0
    r = mgl_gi.Renderer(mgl_gi.load_scene(CORNELL).with_render(width=24, height=16), ctx=gl_ctx)
    np.testing.assert_array_equal(np.load(tmp_path / "cold.npy"), r.render(0, aovs=())["color"])
    r.release()
    assert not np.array_equal(np.load(tmp_path / "cold.npy"), np.load(tmp_path / "warm.npy"))
    doc = json.loads(stats.read_text())
    assert doc["warmup_repeats"] == 16 and doc["warmup_frames"] == []
    assert [(f["frame"], f.get("sample_pass", 0), f.get("warmup", False)) for f in doc["frames"]] == \
        [(0, k, True) for k in range(1, 17)] + [(0, 0, False)]


def test_a_repeat_has_no_motion_and_the_same_frame_again_keeps_its_own(gl_ctx):
    """paper_room's camera moves between frames 0 and 1. Frame 1 rendered again with the same
    samples keeps its motion along the path (the motion AOV equal to the first time's); frame 1
    repeated with other random numbers (a warm-up repeat) shows the same view as the render
    before it: no motion (the previous camera is the current one; what is left is float32 rounding
    of a point projected back through the same camera, ~1e-6 px: bound 1e-4 px, against the
    path's motion of over 0.1 px)."""
    scene = mgl_gi.load_scene(builtin_scene("paper_room")).with_render(width=32, height=18)
    r = mgl_gi.Renderer(scene, ctx=gl_ctx)
    r.render(0, aovs=())
    first = r.render(1, aovs=("motion",))["motion"]
    again = r.render(1, aovs=("motion",))["motion"]
    repeat = r.render(1, aovs=("motion",), sample_pass=1)["motion"]
    r.release()
    assert np.abs(first).max() > 0.1                     # the camera moved between frames 0 and 1
    np.testing.assert_array_equal(again, first)
    assert np.abs(repeat).max() < 1e-4


def test_a_repeat_rebuilds_the_previous_rays_with_its_own_jitter(gl_ctx):
    """With the frame jitter, a repeat of frame 0 follows a render of frame 0: the previous
    jitter (u_prev_jitter, with which the temporal filters rebuild last frame's rays) is frame
    0's own, not frame -1's; a following frame keeps the previous frame's."""
    scene = mgl_gi.load_scene(builtin_scene("paper_room")).with_render(width=8, height=8)
    r = mgl_gi.Renderer(scene, ctx=gl_ctx, frame_jitter=True)
    r.render(0, aovs=())
    cam0, cam1 = scene.camera.at(0), scene.camera.at(1)
    repeat = r.pipeline.frame_context(0, cam0, cam0, sample_pass=1).camera_uniforms
    follow = r.pipeline.frame_context(1, cam1, cam0).camera_uniforms
    r.release()
    assert repeat["u_prev_jitter"] == repeat["u_jitter"] and follow["u_prev_jitter"] == repeat["u_jitter"]

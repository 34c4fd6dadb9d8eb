"""`mgl-gi render --frames START:STOP`: a range of the camera path, the files numbered by frame,
the denoiser's history warmed up by the frames before START (--warmup), and the warm-up rule."""
from __future__ import annotations

import json

import numpy as np
import pytest

import mgl_gi
from mgl_gi import io
from mgl_gi.cli import main
from mgl_gi.passes.rnlm_temporal import RnlmTemporal
from mgl_gi.resources import builtin_scene

MOTION = "tests/scenes/motion.toml"
SIZE = ["--width", "24", "--height", "16"]


@pytest.fixture(autouse=True)
def _repo_root(monkeypatch, request):
    monkeypatch.chdir(request.config.rootpath)


@pytest.mark.parametrize("scene, first, stop, other", [(MOTION, 3, 5, "0"), (str(builtin_scene("cornell")), 2, 4, "3")],
                         ids=["moving", "still"])
def test_a_range_equals_the_same_frames_of_a_full_run(tmp_path, scene, first, stop, other):
    """--frames FIRST:STOP writes those frames only, and with the automatic warm-up they equal
    the same frames of --frames STOP bit for bit. moving (objects move): the warm-up is frames
    0..FIRST-1 (fewer than the 32 the history reaches); --warmup 0 (cold) is another image.
    still (Cornell box, nothing moves): both runs start with the 16 repeats of frame 0
    (tests/test_still_warmup.py); --warmup 3 (1 repeat and frames 0-1) is another image."""
    assert main(["render", scene, *SIZE, "--frames", str(stop), "--out", str(tmp_path / "full_{frame:04d}.npy"),
                 "-q"]) == 0
    assert main(["render", scene, *SIZE, "--frames", f"{first}:{stop}", "--out", str(tmp_path / "part.npy"), "-q"]) == 0
    assert sorted(p.name for p in tmp_path.glob("part*")) == [f"part_{f:04d}.npy" for f in range(first, stop)]
    for f in range(first, stop):
        np.testing.assert_array_equal(np.load(tmp_path / f"part_{f:04d}.npy"), np.load(tmp_path / f"full_{f:04d}.npy"))
    assert main(["render", scene, *SIZE, "--frames", f"{first}:{first + 1}", "--warmup", other, "--out",
                 str(tmp_path / "other_{frame}.npy"), "-q"]) == 0
    assert not np.array_equal(np.load(tmp_path / f"other_{first}.npy"), np.load(tmp_path / f"full_{first:04d}.npy"))


def test_stats_mark_the_warmup_frames(tmp_path):
    stats = tmp_path / "s.json"
    assert main(["render", MOTION, *SIZE, "--frames", "4:6", "--warmup", "2", "--out", str(tmp_path / "a.png"),
                 "--stats", str(stats), "-q"]) == 0
    doc = json.loads(stats.read_text())
    assert doc["warmup_frames"] == [2, 3]
    assert [(f["frame"], f.get("warmup", False)) for f in doc["frames"]] == [(2, True), (3, True), (4, False),
                                                                             (5, False)]
    assert sorted(p.name for p in tmp_path.glob("a_*.png")) == ["a_0004.png", "a_0005.png"]


def test_the_exr_header_names_the_frame(tmp_path):
    assert main(["render", MOTION, *SIZE, "--frames", "7:8", "--out", str(tmp_path / "f.exr"), "-q"]) == 0
    assert io.read_exr_header(tmp_path / "f.exr")["mgl_gi:frame"] == 7


@pytest.mark.parametrize("text, message", [("5:3", "STOP > START"), ("a:b", "START:STOP"), (":5", "START:STOP"),
                                           ("0", "an integer >= 1"), ("-2:4", "frames in 0..")])
def test_bad_ranges_are_one_line(text, message, capsys):
    assert main(["render", MOTION, f"--frames={text}"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err


def test_the_warmup_rule(gl_ctx):
    """auto: the frames the history reaches back: rnlm and svgf 32 under motion, every frame from
    0 for rnlm in a still scene (a progressive average), none for filters without history;
    an integer is taken as given (at most START)."""
    moving = mgl_gi.load_scene(MOTION).with_render(width=8, height=8)
    still = mgl_gi.load_scene(builtin_scene("cornell")).with_render(width=8, height=8)
    cases = [(moving, "rnlm", range(8, 40)), (moving, "svgf", range(8, 40)), (still, "rnlm", range(0, 40)),
             (moving, "none", range(40, 40)), (still, "none", range(40, 40))]
    for scene, denoise, expected in cases:
        r = mgl_gi.Renderer(scene, ctx=gl_ctx, denoise=denoise)
        assert r.warmup_frames(40) == expected, (denoise, scene.path)
        assert r.warmup_frames(5) == (range(0, 5) if len(expected) else range(5, 5))   # at most START frames
        assert r.warmup_frames(40, 3) == range(37, 40) and r.warmup_frames(2, 3) == range(0, 2)
        r.release()
    ablation = mgl_gi.Renderer(moving, ctx=gl_ctx, pass_params={"rnlm_temporal": RnlmTemporal.Params(reuse_history=False)})
    assert ablation.warmup_frames(40) == range(40, 40)         # no history kept: nothing to warm up
    ablation.release()
    with pytest.raises(mgl_gi.MglGiError, match="warmup: expected"):
        mgl_gi.Renderer(moving, ctx=gl_ctx).warmup_frames(4, -1)

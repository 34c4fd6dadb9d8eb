"""The interactive viewer: its pipeline hook, its fly camera, and the window itself under Xvfb.

The window tests run `python -m mgl_gi.viewer` in a subprocess on an Xvfb server that this
module starts (one per test session, on a display number Xvfb picks itself), and compare
its screenshot with the headless renderer's image of the same frame. Without Xvfb they skip
with the reason, except in CI (CI=true), where Xvfb must be installed (apt-get install xvfb).
"""
from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mgl_gi import io
from mgl_gi.pipeline import Pipeline, Renderer
from mgl_gi.scene import load_scene
from mgl_gi.scene.model import CameraState
from mgl_gi.viewer import VIEWS, FlyCamera, camera_key_toml, view_buffer

from conftest import missing

ROOT = Path(__file__).resolve().parent.parent
W, H = 64, 36              # small: every frame is path traced on llvmpipe
FRAMES = 3                 # enough for the previous camera to differ from the current one

# A path through the Cornell box: dolly in while panning right, so the motion vectors are non-zero.
PATH_KEYS = """
[[camera.keys]]
frame = 0
position = [0.0, 1.0, 3.9]
look_at = [0.0, 1.0, 0.0]

[[camera.keys]]
frame = 4
position = [0.3, 1.1, 3.3]
look_at = [0.1, 0.9, 0.0]
"""


@pytest.fixture(scope="module")
def path_scene(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("viewer") / "cornell_path.toml"
    path.write_text((ROOT / "scenes" / "cornell.toml").read_text() + PATH_KEYS)
    return path


def _headless(gl_ctx, scene_path, frames, **kw):
    """The headless renderer's outputs for the last of frames 0..frames-1 (history included)."""
    kw.setdefault("denoise", "none")
    r = Renderer(load_scene(scene_path), width=W, height=H, bounces=2, ctx=gl_ctx, **kw)
    for f in range(frames):
        out = r.render(f, aovs=("normal", "motion"))
    out["radiance"] = r.pipeline.read("radiance")[..., :3]
    r.release()
    return out


# ------------------------------------------------------------------------------------------
# The pipeline hook: render_frame(frame, camera=, previous_camera=)
# ------------------------------------------------------------------------------------------

def test_explicit_cameras_reproduce_the_scene_path(gl_ctx, path_scene):
    """Driving the camera by hand along the scene's own keys gives the scene's frames bit for bit,
    also from a copy of the scene without keys (the file's camera is then unused)."""
    scene = load_scene(path_scene).with_render(width=W, height=H, bounces=2)
    still = load_scene(ROOT / "scenes" / "cornell.toml").with_render(width=W, height=H, bounces=2)
    ref = Renderer(scene, ctx=gl_ctx).pipeline
    driven = Pipeline(still, ref.settings, gl_ctx, free_camera=True)
    cam = scene.camera
    for f in range(FRAMES):
        ref.render_frame(f)
        driven.render_frame(f, camera=cam.at(f), previous_camera=cam.at(f - 1))
    assert np.abs(ref.read("motion")).max() > 0.5, "the path must move the image"
    for name in ("motion", "color", "display"):
        np.testing.assert_array_equal(driven.read(name), ref.read(name), err_msg=name)
    ref.release()
    driven.release()


def test_previous_camera_defaults_to_the_current_one(gl_ctx, path_scene):
    """camera= alone means the camera did not move: every motion vector is zero (objects are still)."""
    scene = load_scene(path_scene).with_render(width=W, height=H, bounces=1)
    p = Renderer(scene, ctx=gl_ctx).pipeline
    p.render_frame(2, camera=scene.camera.at(2))
    assert np.abs(p.read("motion")).max() < 1e-3     # float rounding of reprojecting the same camera
    p.release()


@pytest.mark.parametrize("free_camera, expected", [(False, False), (True, True)])
def test_free_camera_counts_as_motion(gl_ctx, free_camera, expected):
    """A still scene file in the viewer still moves: the reprojecting passes must be selected."""
    scene = load_scene(ROOT / "scenes" / "cornell.toml").with_render(width=W, height=H)
    p = Pipeline(scene, Renderer(scene, ctx=gl_ctx).settings, gl_ctx, free_camera=free_camera)
    assert p.features.has_motion is expected
    p.release()


# ------------------------------------------------------------------------------------------
# The fly camera and the saved keys (no window needed)
# ------------------------------------------------------------------------------------------

START = CameraState((0.0, 1.0, 3.9), (0.0, 1.0, 0.0), (0.0, 1.0, 0.0), 40.0)


def test_fly_camera_starts_at_the_scene_camera():
    s = FlyCamera(START, speed=1.0).state()
    np.testing.assert_allclose(s.position, START.position, atol=1e-12)
    np.testing.assert_allclose(s.look_at, START.look_at, atol=1e-12)
    assert s.up == START.up and s.fov_y == START.fov_y


@pytest.mark.parametrize("case, motion, expected_position", [
    (0, (1, 0, 0), (0.0, 1.0, 1.9)),     # W for 1 s at 2 m/s: 2 m along -z (the view direction)
    (1, (0, 1, 0), (2.0, 1.0, 3.9)),     # D: to the right, +x
    (2, (0, 0, -1), (0.0, -1.0, 3.9)),   # Q: down the scene's up axis
])
def test_fly_camera_moves_in_the_view_frame(case, motion, expected_position):
    c = FlyCamera(START, speed=2.0)
    c.move(*motion, seconds=1.0)
    np.testing.assert_allclose(c.state().position, expected_position, atol=1e-12)


def test_fly_camera_looks_and_clamps_pitch():
    c = FlyCamera(START, speed=1.0)
    c.look(math.radians(90.0), 0.0)                  # drag right: face +x
    np.testing.assert_allclose(c.forward, (1.0, 0.0, 0.0), atol=1e-12)
    c.look(0.0, math.radians(200.0))                 # far past straight up: held at 89 degrees
    assert math.isclose(math.degrees(c.pitch), 89.0)
    s = c.state()
    assert np.linalg.norm(np.subtract(s.look_at, s.position)) == pytest.approx(3.9)


def test_saved_camera_key_loads_back(tmp_path):
    """The C key's [[camera.keys]] text, pasted into a scene file, gives back the same camera."""
    c = FlyCamera(START, speed=1.0)
    c.look(0.3, -0.2)
    c.move(0.5, 0.25, 0.1, seconds=1.0)
    state = c.state()
    path = tmp_path / "saved.toml"
    path.write_text((ROOT / "scenes" / "cornell.toml").read_text() + "\n" + camera_key_toml(state, 7))
    back = load_scene(path).camera.at(7)
    # camera_key_toml writes 6 significant digits: 1e-5 m on a scene of a few metres.
    np.testing.assert_allclose(back.position, state.position, atol=1e-5)
    np.testing.assert_allclose(back.look_at, state.look_at, atol=1e-5)


# ------------------------------------------------------------------------------------------
# The window, under Xvfb
# ------------------------------------------------------------------------------------------

@pytest.fixture(scope="session")
def xvfb_display():
    """An Xvfb server for this session; its display name (':N')."""
    exe = shutil.which("Xvfb")
    if exe is None:
        missing("Xvfb is not installed (apt-get install xvfb); the viewer window is untested")
    read_fd, write_fd = os.pipe()
    proc = subprocess.Popen([exe, "-displayfd", str(write_fd), "-screen", "0", "640x480x24", "-nolisten", "tcp"],
                            pass_fds=(write_fd,), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    os.close(write_fd)
    with os.fdopen(read_fd) as f:
        number = f.readline().strip()          # Xvfb writes its display number once it is ready
    if not number:
        proc.kill()
        pytest.fail(f"Xvfb did not start: {proc.stderr.read().decode(errors='replace')[-500:]}")
    yield f":{number}"
    proc.terminate()
    proc.wait(timeout=10)


def _viewer(args, display, env_extra=None, timeout=180):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    if display:
        env["DISPLAY"] = display
    env.update(env_extra or {})
    return subprocess.run([sys.executable, "-m", "mgl_gi.viewer", *map(str, args)], env=env, cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


def _read_png(path) -> np.ndarray:
    from PIL import Image
    return np.asarray(Image.open(path).convert("RGB")).astype(np.int32)


@pytest.mark.parametrize("denoise", ["none", "rnlm"])
@pytest.mark.parametrize("entry", ["compute", "fragment"])
def test_scripted_flight_matches_the_headless_renderer(gl_ctx, xvfb_display, path_scene, tmp_path, entry, denoise):
    """The window's frame 2 of the path is the headless renderer's frame 2.

    The same shaders run on the same Mesa in both, the seed is the frame's, and the beauty is
    copied 8-bit texel to 8-bit pixel: equality is expected; 1 level of 255 is allowed for a
    driver that rounds the unorm -> float -> unorm copy differently. The EXR's linear beauty is
    the same float buffer read back: exact. Both shader entries (compute, fragment) are run,
    since the fragment one shares the window's GL context with the blit.
    """
    shot = tmp_path / "shot.png"
    stats = tmp_path / "stats.json"
    r = _viewer([path_scene, "--width", W, "--height", H, "--bounces", 2, "--denoise", denoise,
                 "--frames", FRAMES, "--screenshot", shot, "--stats-json", stats], xvfb_display,
                {"MGL_GI_ENTRY": entry})
    assert r.returncode == 0, r.stderr
    ref = _headless(gl_ctx, path_scene, FRAMES, denoise=denoise)  # MGL_GI_ENTRY not set here: the default
    png = _read_png(shot)
    assert png.shape == (H, W, 3)
    assert np.abs(png - ref["display"].astype(np.int32)).max() <= 1
    exr = io.read_exr(tmp_path / "shot.exr")
    np.testing.assert_array_equal(exr["beauty"], ref["color"])
    np.testing.assert_array_equal(exr["motion"], ref["motion"])
    import json
    data = json.loads(stats.read_text())
    assert [f["frame"] for f in data["frames"]] == list(range(FRAMES))
    assert all(f["loop_ms"] > 0 and set(f["passes"]) == set(data["passes"]) for f in data["frames"])


@pytest.mark.parametrize("view", ["raw", "normal"])
def test_buffer_views_are_mapped_like_the_docs_say(gl_ctx, xvfb_display, path_scene, tmp_path, view):
    """raw: the linear radiance exposed, clamped and sRGB-encoded as io.to_display_u8 does;
    normal: n / 2 + 1/2. 1 level of 255: GLSL's pow and float32 against NumPy's float64 may round
    a value on the other side of a half level."""
    shot = tmp_path / "view.png"
    r = _viewer([path_scene, "--width", W, "--height", H, "--bounces", 2, "--denoise", "none",
                 "--frames", FRAMES, "--screenshot", shot, "--show", view], xvfb_display)
    assert r.returncode == 0, r.stderr
    ref = _headless(gl_ctx, path_scene, FRAMES)
    if view == "raw":
        expected = io.to_display_u8(ref["radiance"])
    else:
        expected = np.floor((ref["normal"] * 0.5 + 0.5) * 255.0 + 0.5)
    assert np.abs(_read_png(shot) - expected.astype(np.int32)).max() <= 1


@pytest.mark.parametrize("view", [v.name.replace(" ", "_") for v in VIEWS])
def test_every_view_can_be_shown(gl_ctx, xvfb_display, path_scene, tmp_path, view):
    """Each view gives a screenshot; one whose buffers this pipeline lacks (ao, do, confidence,
    history length before the reconstruction passes exist) says so and shows the beauty."""
    v = next(v for v in VIEWS if v.name.replace(" ", "_") == view)
    p = Renderer(load_scene(path_scene), width=W, height=H, bounces=1, denoise="none", ctx=gl_ctx).pipeline
    made = set(p.buffers.names())          # the buffers its passes declare
    p.release()
    shot = tmp_path / "view.png"
    r = _viewer([path_scene, "--width", W, "--height", H, "--bounces", 1, "--denoise", "none", "--frames", 1,
                 "--screenshot", shot, "--show", view], xvfb_display)
    assert r.returncode == 0, r.stderr
    assert _read_png(shot).shape == (H, W, 3)
    assert (f"no '{v.name}' buffer" in r.stdout) == (not set(v.buffers) & made)


def test_view_lookup_takes_the_first_buffer_present():
    history = next(v for v in VIEWS if v.name == "history length")
    assert view_buffer(history, {"history_len", "history_count"}) == "history_len"
    assert view_buffer(history, {"color"}) is None


# ------------------------------------------------------------------------------------------
# Without a display, and bad arguments: one line, exit code 2, no traceback
# ------------------------------------------------------------------------------------------

def test_no_display_says_how_to_run_it():
    r = _viewer([], display=None, timeout=60)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr
    assert "display" in lines[0] and "xvfb-run" in lines[0]


@pytest.mark.parametrize("case, args, words", [
    (0, ["--screenshot", "x.png"], "--frames"),
    (1, ["--frames", "0"], "expected an integer >= 1, found 0"),   # the limit render and the scene file use
])
def test_bad_arguments_are_one_line(case, args, words):
    r = _viewer(args, display=None, timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and words in r.stderr


# ------------------------------------------------------------------------------------------
# The interactive loop, driven by synthetic key presses (in a child process, on Xvfb)
# ------------------------------------------------------------------------------------------

_DRIVE = r"""
import json, sys
from pathlib import Path
import glfw
from mgl_gi.scene import load_scene
from mgl_gi.viewer import Viewer
out = Path(sys.argv[2])
scene = load_scene(sys.argv[1]).with_render(width=48, height=27, bounces=1)
v = Viewer(scene, "none", 0.0, "clamp", output_dir=out, quiet=True)
press = lambda key, mods=0: v._on_key(v.window, key, 0, glfw.PRESS, mods)
log = {}
real_render, frames = v.render, []
def render(camera, previous):              # the loop's frames: record the cameras, stop after 4
    real_render(camera, previous)
    frames.append((camera.position, previous.position, v.pipeline.read("motion")[..., :2].__abs__().max()))
    v.camera.move(1.0, 0.0, 0.0, 0.1)      # as if W were held: the next frame moves
    if len(frames) == 4:
        glfw.set_window_should_close(v.window, True)
v.render = render
log["rc"] = v.run_interactive()
log["positions_advance"] = all(f[1] == p[0] for p, f in zip(frames, frames[1:]))
log["first_previous_is_current"] = frames[0][0] == frames[0][1]
log["motion_after_moving"] = float(frames[-1][2])
log["frame"] = v.frame
log["title"] = v.title()
press(glfw.KEY_RIGHT_BRACKET); press(glfw.KEY_EQUAL); log["bounces_spp"] = [v.settings.bounces, v.settings.spp, v.settings.jitter]
press(glfw.KEY_LEFT_BRACKET); press(glfw.KEY_MINUS); log["bounces_spp_back"] = [v.settings.bounces, v.settings.spp, v.settings.jitter]
press(glfw.KEY_PERIOD); log["exposure"] = v.settings.exposure
press(glfw.KEY_N); log["denoise"] = v.settings.denoise
press(glfw.KEY_4); log["view"] = v.view.name
press(glfw.KEY_TAB); log["tab"] = v.view.name
press(glfw.KEY_TAB, glfw.MOD_SHIFT); log["shift_tab"] = v.view.name
real_render(v.camera.state(), v.camera.state())
press(glfw.KEY_P); press(glfw.KEY_C); press(glfw.KEY_C)
log["files"] = sorted(p.name for p in out.iterdir())
log["keys_text"] = (out / "camera_keys.toml").read_text()
v._drag, yaw, speed = (10.0, 10.0), v.camera.yaw, v.camera.speed      # a drag 10 pixels right
v._on_cursor(v.window, 20.0, 10.0); log["drag_turns_right"] = v.camera.yaw < yaw
v._on_scroll(v.window, 0.0, 1.0); log["scroll_speed"] = v.camera.speed / speed
press(glfw.KEY_ESCAPE); log["closing"] = bool(glfw.window_should_close(v.window))
v.close()
print(json.dumps(log))
"""


def test_interactive_keys_and_loop(xvfb_display, path_scene, tmp_path):
    """The loop hands each frame's camera and the last frame's to the pipeline; the keys change
    bounces, spp (jittered above 1, like Renderer), exposure, the denoiser, the view; P writes a
    PNG and an EXR; C appends [[camera.keys]] that load back; Esc closes the window."""
    import json
    from mgl_gi.pipeline import DENOISERS
    env = {k: v for k, v in os.environ.items() if k not in ("WAYLAND_DISPLAY",)}
    env.update(DISPLAY=xvfb_display, PYTHONPATH=str(ROOT) + os.pathsep + env.get("PYTHONPATH", ""))
    r = subprocess.run([sys.executable, "-c", _DRIVE, str(path_scene), str(tmp_path)], env=env, cwd=ROOT,
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr
    log = json.loads(r.stdout.strip().splitlines()[-1])
    assert log["rc"] == 0 and log["frame"] == 4
    assert "ms/frame" in log["title"] and all(f"{p} " in log["title"] for p in ("prepass", "pathtrace", "compose"))
    assert log["positions_advance"] and log["first_previous_is_current"]
    assert log["motion_after_moving"] > 0.1          # a 0.2 m/s dolly for 0.1 s moves some pixels
    assert log["bounces_spp"] == [2, 2, True] and log["bounces_spp_back"] == [1, 1, False]
    assert log["exposure"] == 0.5 and log["closing"]
    assert log["drag_turns_right"] and log["scroll_speed"] == pytest.approx(1.25)
    assert log["denoise"] == DENOISERS[(DENOISERS.index("none") + 1) % len(DENOISERS)]
    assert log["view"] == "normal" and log["tab"] == "depth" and log["shift_tab"] == "normal"
    assert log["files"] == ["camera_keys.toml", "cornell_path_00004.exr", "cornell_path_00004.png"]
    keys = tmp_path / "keys.toml"
    keys.write_text((ROOT / "scenes" / "cornell.toml").read_text() + "\n" + log["keys_text"])
    # Two saves at frame 4: the second key goes one frame later, so the file stays loadable.
    assert [k.frame for k in load_scene(keys).camera.keys] == [4, 5]


def test_add_parser_wires_the_view_subcommand():
    """What the lead's mgl_gi/cli.py calls: `view` parses to run() with the viewer's options."""
    import argparse
    from mgl_gi import viewer
    parser = argparse.ArgumentParser(prog="mgl-gi")
    viewer.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["view", "cornell", "--frames", "2", "--screenshot", "s.png", "--show", "history_length"])
    assert args.func is viewer.run and args.frames == 2 and args.screenshot == Path("s.png")
    assert args.scene == "cornell" and args.show == "history_length"


def test_the_key_table_is_the_one_definition_of_the_keys():
    """window/keys.py: each binding calls a Viewer method, no key does two things (bindings,
    view keys, held movement keys), and the help is made from the same table."""
    from mgl_gi import viewer
    from mgl_gi.window.keys import BINDINGS, FAST_KEYS, MOVE_KEYS
    names = [k for b in BINDINGS for k in b.keys] + [v.key for v in VIEWS] + list(MOVE_KEYS) + list(FAST_KEYS)
    assert len(names) == len(set(names)), sorted(n for n in names if names.count(n) > 1)
    for b in BINDINGS:
        assert callable(getattr(viewer.Viewer, b.action, None)), b.action
        assert f"{b.label:<14} {b.help}" in viewer.HELP
    flat = " ".join(viewer.HELP.split())
    assert all(f"{v.key} {v.name}" in flat for v in VIEWS)


def test_the_frame_jitter_option_reaches_the_viewer_and_outlives_its_keys(monkeypatch, path_scene):
    """`mgl-gi view --frame-jitter` gives the Viewer the explicit choice, and changing spp or
    the denoiser (the = and N keys) keeps an explicit choice; left out, the rule decides (no
    window is opened: the Viewer is recorded, and change_settings runs on a stand-in)."""
    import types
    from mgl_gi import viewer as viewer_mod
    seen, real = {}, viewer_mod.Viewer

    class Recorder:
        def __init__(self, *a, **kw):
            seen.update(kw)
            raise SystemExit(0)
    monkeypatch.setattr(viewer_mod, "Viewer", Recorder)
    monkeypatch.setattr(viewer_mod, "has_display", lambda: True)
    with pytest.raises(SystemExit):
        viewer_mod.main([str(path_scene), "--frame-jitter", "--frames", "1"])
    assert seen["frame_jitter"] is True
    for choice, expected in ((True, True), (None, False)):      # the rule: off (settings.FRAME_JITTER_DENOISERS)
        stub = types.SimpleNamespace(jitter_choice=None, frame_jitter_choice=choice, _say=print,
                                     _build_pipeline=lambda: None,
                                     settings=viewer_mod._settings(load_scene(path_scene), "rnlm", 0.0, "clamp",
                                                                   frame_jitter=choice))
        real.change_settings(stub, denoise="svgf")
        assert stub.settings.frame_jitter is expected and stub.settings.denoise == "svgf", choice

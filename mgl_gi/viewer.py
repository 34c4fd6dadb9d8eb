"""`mgl-gi view`: a glfw window that flies through a scene with the live pipeline.

The window's OpenGL 4.3 core context is handed to the same `Pipeline` the headless
renderer uses (`ctx=`), so every pass runs unchanged; the viewer only drives the
camera, picks which buffer to show and blits it to the window with a small
full-screen-triangle program.

    mgl-gi view scenes/cornell.toml                      # interactive
    mgl-gi view scenes/cornell.toml --frames 30 --screenshot out/shot.png   # scripted

Interactive camera: WASD move, Q/E down/up, Shift faster, left mouse drag to look,
scroll to change the speed. The camera of this frame and of the last one go to
`Pipeline.render_frame(frame, camera=, previous_camera=)`, so the motion vectors and
the temporal filter's reprojection follow the flight. Press H for all keys.

Scripted mode (`--frames N`) flies the scene's own camera path (its `[[camera.keys]]`,
or its still camera when it has none) for frames 0..N-1, saves the screenshot of the
last frame and exits; the frames are the headless renderer's frames exactly.

Without a display it says, in one line, how to get one (Xvfb on a server).
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from .errors import MglGiError
from .window.blit import Blitter
from .window.display import NO_DISPLAY, DisplayError, has_display, open_window
from .window.fly_camera import FlyCamera, camera_key_toml  # noqa: F401  (camera_key_toml: the viewer's API)
from .window.keys import FAST, FAST_KEYS, MOVE_KEYS, help_text, key_table
from .window.views import VIEW_NAMES, VIEWS, View, view_buffer, view_by_name

# --------------------------------------------------------------------------------------------
# The viewer
# --------------------------------------------------------------------------------------------

HELP = help_text()         # window/keys.py: the key table


def _settings(scene, denoise: str | None, exposure: float, tonemap: str, jitter: bool | None = None,
              frame_jitter: bool | None = None):
    """FrameSettings as `Renderer` makes them (settings.frame_settings: the same rules and checks)."""
    from .settings import frame_settings
    return frame_settings(scene.render, denoise=denoise, jitter=jitter, exposure=exposure, tonemap=tonemap,
                          frame_jitter=frame_jitter)


class Viewer:
    """The live pipeline in a window: camera, buffer choice, settings, stats, screenshots."""

    def __init__(self, scene, denoise: str, exposure: float, tonemap: str, view: str = "beauty",
                 scale: float = 1.0, free_camera: bool = True, visible: bool = True, vsync: bool = False,
                 output_dir: Path = Path("."), camera_file: Path | None = None, quiet: bool = False,
                 jitter: bool | None = None, frame_jitter: bool | None = None):
        from .gl.dispatch import ShaderCache
        from .scene.gpu import scene_extent
        self.scene = scene
        self.free_camera = free_camera
        self.quiet = quiet
        self.output_dir = Path(output_dir)
        self.camera_file = Path(camera_file) if camera_file else self.output_dir / "camera_keys.toml"
        self.extent = scene_extent(scene)
        self.depth_scale = 0.5 * self.extent
        self.jitter_choice = jitter          # None: the rule (settings.default_jitter) as spp changes
        self.frame_jitter_choice = frame_jitter   # None: the rule (settings.default_frame_jitter)
        self.settings = _settings(scene, denoise, exposure, tonemap, jitter, frame_jitter)
        r = scene.render
        self.glfw, self.window, self.ctx = open_window(max(1, round(r.width * scale)), max(1, round(r.height * scale)),
                                                       "mgl-gi view", visible=visible, vsync=vsync)
        self.pipeline = self.shaders = None
        try:
            self.shaders = ShaderCache(self.ctx)   # the viewer's: every pipeline it builds shares it
            self.blitter = Blitter(self.ctx)
            self._build_pipeline()
        except BaseException:
            self.close()
            raise
        self.view = view_by_name(view)
        self.camera = FlyCamera(scene.camera.at(0), speed=0.25 * self.extent)
        self.previous = None                 # last frame's CameraState
        self.frame = 0
        self.stats = None
        self.history: list[dict] = []        # per frame: loop ms, render ms, present ms, pass ms
        self._title_time = 0.0
        self._drag = None
        self._install_callbacks()

    # -- pipeline and settings ------------------------------------------------------------
    def _build_pipeline(self):
        from .pipeline import Pipeline
        old = self.pipeline
        # same context: the compiled programs are kept (the viewer's ShaderCache)
        # keep=None (the default): every buffer its own, as any of them may be shown
        new = Pipeline(self.scene, self.settings, self.ctx, free_camera=self.free_camera, shaders=self.shaders)
        if old is not None:
            old.release()
        self.pipeline = new

    def change_settings(self, **changes):
        from .settings import check_frame_settings, default_frame_jitter, default_jitter
        if "spp" in changes and self.jitter_choice is None:
            changes["jitter"] = default_jitter(changes["spp"])
        if ("spp" in changes or "denoise" in changes) and self.frame_jitter_choice is None:   # its rule
            changes["frame_jitter"] = default_frame_jitter(changes.get("spp", self.settings.spp),
                                                           changes.get("denoise", self.settings.denoise))
        new = replace(self.settings, **changes)
        try:
            check_frame_settings(new)        # the limits every other way in uses
        except MglGiError as e:
            self._say(f"{e}; settings unchanged")
            return
        rebuild = any(getattr(new, k) != getattr(self.settings, k) for k in ("spp", "bounces", "denoise", "jitter",
                                                                             "frame_jitter"))
        self.settings = new
        if rebuild:
            self._build_pipeline()           # passes are chosen per settings; history restarts
        else:
            self.pipeline.settings = new     # exposure and tone map only change the compose pass
        self._say(f"denoise {new.denoise}, {new.bounces} bounces, {new.spp} spp, exposure {new.exposure:+.1f}")

    def _say(self, text: str):
        if not self.quiet:
            print(f"mgl-gi view: {text}", flush=True)

    # -- input ---------------------------------------------------------------------------
    def _install_callbacks(self):
        g = self.glfw
        self._keys = key_table(g)
        self._view_keys = {getattr(g, f"KEY_{v.key}"): v for v in VIEWS}
        g.set_key_callback(self.window, self._on_key)
        g.set_mouse_button_callback(self.window, self._on_mouse_button)
        g.set_cursor_pos_callback(self.window, self._on_cursor)
        g.set_scroll_callback(self.window, self._on_scroll)

    def _on_key(self, window, key, scancode, action, mods):
        """A press: the view of that key, or the key table's action (window/keys.py)."""
        g = self.glfw
        if action != g.PRESS:
            return
        view = self._view_keys.get(key)
        if view is not None:
            self.show(view)
            return
        b = self._keys.get(key)
        if b is not None:
            shift = bool(mods & g.MOD_SHIFT)
            getattr(self, b.action)(*(b.shift_args if shift and b.shift_args is not None else b.args))

    # -- the key table's actions ------------------------------------------------------------
    def quit(self):
        self.glfw.set_window_should_close(self.window, True)

    def next_denoiser(self):
        from .pipeline import DENOISERS
        d = self.settings.denoise
        i = DENOISERS.index(d) if d in DENOISERS else -1
        self.change_settings(denoise=DENOISERS[(i + 1) % len(DENOISERS)])

    def step_bounces(self, step: int):
        self.change_settings(bounces=min(16, max(0, self.settings.bounces + step)))

    def scale_spp(self, factor: float):
        spp = self.settings.spp
        self.change_settings(spp=min(1024, spp * 2) if factor > 1 else max(1, spp // 2))

    def step_exposure(self, stops: float):
        self.change_settings(exposure=self.settings.exposure + stops)

    def save_screenshot(self):
        name = Path(self.scene.path).stem if self.scene.path else "scene"
        self._file_action(lambda: self.screenshot(self.output_dir / f"{name}_{self.frame:05d}"))

    def save_camera_key(self):
        self._file_action(self.save_camera)

    def _file_action(self, write):
        try:                                 # a file that cannot be written must not end the session
            write()
        except (MglGiError, OSError) as e:
            print(f"mgl-gi view: error: {e}", file=sys.stderr, flush=True)

    def reset_camera(self):
        self.camera = FlyCamera(self.scene.camera.at(0), speed=self.camera.speed)

    def print_help(self):
        print(HELP, flush=True)

    def _on_mouse_button(self, window, button, action, mods):
        g = self.glfw
        if button == g.MOUSE_BUTTON_LEFT:
            self._drag = g.get_cursor_pos(window) if action == g.PRESS else None

    def _on_cursor(self, window, x, y):
        if self._drag is None:
            return
        px, py = self._drag
        self._drag = (x, y)
        _, h = self.glfw.get_window_size(window)
        radians_per_pixel = math.radians(self.scene.camera.fov_y) / max(1, h)   # drag = the image follows the cursor
        self.camera.look((x - px) * radians_per_pixel, -(y - py) * radians_per_pixel)

    def _on_scroll(self, window, dx, dy):
        self.camera.scale_speed(dy)
        self._say(f"speed {self.camera.speed:.3g} m/s")

    def _move_camera(self, seconds: float):
        g, w = self.glfw, self.window
        down = lambda name: g.get_key(w, getattr(g, f"KEY_{name}")) == g.PRESS
        f = r = u = 0
        for name, (df, dr, du) in MOVE_KEYS.items():
            if down(name):
                f, r, u = f + df, r + dr, u + du
        if f or r or u:
            fast = FAST if any(down(k) for k in FAST_KEYS) else 1.0
            self.camera.move(f, r, u, seconds * fast)

    # -- views ---------------------------------------------------------------------------
    def _pool_known(self) -> bool:
        """Whether the pool holds this pipeline's buffers yet (not before its first frame)."""
        return bool(self.pipeline.buffers.names())

    def available_views(self) -> list[View]:
        """The views whose buffers this pipeline has; all of them before its first frame."""
        if not self._pool_known():
            return list(VIEWS)
        return [v for v in VIEWS if view_buffer(v, self.pipeline.buffers)]

    def show(self, view: View):
        if self._pool_known() and view_buffer(view, self.pipeline.buffers) is None:
            self._say(f"no '{view.name}' buffer in this pipeline (passes: {', '.join(self.pipeline.pass_names)})")
            return
        self.view = view                     # before the first frame: checked when it is drawn
        self._say(f"showing {view.name}")

    def cycle_view(self, step: int):
        views = self.available_views()
        names = [v.name for v in views]
        i = names.index(self.view.name) if self.view.name in names else 0
        self.show(views[(i + step) % len(views)])

    def _shown_texture(self):
        name = view_buffer(self.view, self.pipeline.buffers)
        if name is None:                     # not made by this pipeline's passes: back to the beauty
            self._say(f"no '{self.view.name}' buffer in this pipeline (passes: "
                      f"{', '.join(self.pipeline.pass_names)}); showing beauty")
            self.view = VIEWS[0]
            name = "display"
        pool = self.pipeline.buffers
        if pool.stored_as_read(name):
            return pool[name]
        # packed (BufferSpec.packing) or computed (albedo: the scene's tables): unpacked on the
        # CPU and uploaded (a debugging view; the beauty and the plain buffers are drawn directly)
        data = np.ascontiguousarray(pool.read(name), np.float32)
        tex = getattr(self, "_unpacked", None)
        if tex is None or tex.size != (data.shape[1], data.shape[0]) or tex.components != data.shape[2]:
            if tex is not None:
                tex.release()
            tex = self._unpacked = self.ctx.texture((data.shape[1], data.shape[0]), data.shape[2], dtype="f4")
            tex.filter = (self.ctx.NEAREST, self.ctx.NEAREST)
        tex.write(data.tobytes())
        return tex

    # -- one frame -----------------------------------------------------------------------
    def render(self, camera, previous) -> None:
        """Renders frame `self.frame` with these cameras and presents the shown buffer."""
        t0 = time.perf_counter()
        self.stats = self.pipeline.render_frame(self.frame, camera=camera, previous_camera=previous)
        t1 = time.perf_counter()
        self.ctx.screen.use()
        self.blitter.draw(self._shown_texture(), self.view, self.glfw.get_framebuffer_size(self.window),
                          self.settings, self.depth_scale)
        self.glfw.swap_buffers(self.window)
        t2 = time.perf_counter()
        self.history.append({"frame": self.frame, "render_ms": (t1 - t0) * 1e3, "present_ms": (t2 - t1) * 1e3,
                             "pipeline_wall_ms": self.stats.wall_ms, "passes": dict(self.stats.passes)})

    def title(self) -> str:
        """The window title: ms per frame (median of the last 10 frames) and per pass (last frame)."""
        recent = self.history[-10:]
        ms = float(np.median([h["loop_ms"] for h in recent if "loop_ms" in h] or [h["render_ms"] for h in recent]))
        passes = "  ".join(f"{k} {v:.1f}" for k, v in self.stats.passes.items())
        present = float(np.median([h["present_ms"] for h in recent]))
        s = self.settings
        return (f"mgl-gi view | {self.view.name} | {ms:.1f} ms/frame ({1000.0 / max(ms, 1e-6):.1f} fps) | "
                f"{passes}  present {present:.1f} ms | {s.denoise}, {s.bounces} bounces, {s.spp} spp | "
                f"frame {self.frame}")

    def _update_title(self):
        now = time.perf_counter()
        if now - self._title_time >= 0.25:   # a few times a second: readable, and costs nothing
            self._title_time = now
            self.glfw.set_window_title(self.window, self.title())

    def run_interactive(self) -> int:
        g = self.glfw
        self._say("press H in the window for the keys")
        last = time.perf_counter()
        while not g.window_should_close(self.window):
            g.poll_events()
            now = time.perf_counter()
            loop_ms, last = (now - last) * 1e3, now
            self._move_camera(min(loop_ms * 1e-3, 0.25))   # a slow frame must not jump the camera
            state = self.camera.state()
            self.render(state, self.previous if self.previous is not None else state)
            self.history[-1]["loop_ms"] = loop_ms
            self._update_title()
            self.previous = state
            self.frame += 1
            del self.history[:-200]
        return 0

    def run_scripted(self, frames: int, screenshot: Path | None, stats_json: Path | None) -> int:
        """Flies frames 0..frames-1 of the scene's camera path, then saves and exits."""
        g = self.glfw
        cam = self.scene.camera
        last = time.perf_counter()
        for f in range(frames):
            g.poll_events()
            if g.window_should_close(self.window):
                self._say(f"closed at frame {f}")
                break
            self.frame = f
            self.render(cam.at(f), cam.at(f - 1))
            now = time.perf_counter()
            self.history[-1]["loop_ms"] = (now - last) * 1e3
            last = now
            self._update_title()
        if screenshot is not None:
            self.screenshot(screenshot)
        if stats_json is not None:
            from .io import write_json
            data = {"device": self.ctx.info.get("GL_RENDERER", "?"), "width": self.settings.width,
                    "height": self.settings.height, "passes": self.pipeline.pass_names, "frames": self.history}
            write_json(stats_json, data)
        if self.history:
            loop = np.median([h["loop_ms"] for h in self.history])
            self._say(f"{len(self.history)} frames, median {loop:.1f} ms/frame "
                      f"(passes: {', '.join(self.pipeline.pass_names)})")
        return 0

    # -- files ---------------------------------------------------------------------------
    def screenshot(self, path) -> tuple[Path, Path]:
        """Writes STEM.png (the shown view, at the render size) and STEM.exr (the linear beauty
        as R,G,B and every buffer this pipeline has as a layer)."""
        from .io import LAYER_CHANNELS, write_exr, write_png
        png, exr = _screenshot_paths(Path(path))
        png.parent.mkdir(parents=True, exist_ok=True)
        rgb = self.blitter.capture(self._shown_texture(), self.view, self.settings, self.depth_scale)
        self.ctx.screen.use()
        write_png(png, rgb)
        layers = {}
        for name in self.pipeline.buffers.names():
            if name in ("color", "display"):
                continue
            arr = self.pipeline.read(name)
            known = LAYER_CHANNELS.get(name)
            if known is not None:            # DESIGN.md's AOV layers: their own channels (normal.XYZ ...)
                arr = arr[..., :len(known)]
            elif arr.shape[-1] == 2 or arr.shape[-1] > 4:   # io has no channel names for other 2-channel
                continue                     # buffers; the halves-packed ones (history_lobes, young_lobes):
                                             # 8 values (history_lobes' are its views' layers)
            layers[name] = arr[..., 0] if arr.shape[-1] == 1 else arr
        write_exr(exr, self.pipeline.read("color")[..., :3], layers)
        self._say(f"wrote {png} and {exr}")
        return png, exr

    def save_camera(self) -> str:
        """Appends the camera as a `[[camera.keys]]` table to the camera file (and prints it).

        The key's frame is the viewer's frame, or one past the file's last key, so the
        keys stay distinct (the scene loader requires it) and in the order they were saved.
        """
        frame = self.frame
        if self.camera_file.exists():
            try:
                import tomllib
            except ImportError:              # Python 3.10
                import tomli as tomllib
            try:
                keys = tomllib.loads(self.camera_file.read_text()).get("camera", {}).get("keys", [])
                frame = max([frame] + [int(k["frame"]) + 1 for k in keys if "frame" in k])
            except (tomllib.TOMLDecodeError, TypeError, ValueError) as e:
                raise MglGiError(f"{self.camera_file}: not a file of [[camera.keys]] tables ({e})") from None
        text = camera_key_toml(self.camera.state(), frame)
        self.camera_file.parent.mkdir(parents=True, exist_ok=True)
        with open(self.camera_file, "a") as f:
            f.write(("\n" if self.camera_file.stat().st_size else "") + text)
        self._say(f"appended to {self.camera_file}:\n{text}")
        return text

    def close(self):
        if self.pipeline is not None:
            self.pipeline.release()
        if self.shaders is not None:
            self.shaders.release()
        self.glfw.terminate()


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------

DEFAULT_SCENE = "cornell"


def _configure(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The view-only options (the scene, size, sampling and display options are
    options.shared_options, the same as `mgl-gi render`'s)."""
    from .options import limit_help, limited
    p.add_argument("--show", default="beauty", metavar="VIEW",
                   help=f"buffer shown first ({', '.join(n.replace(' ', '_') for n in VIEW_NAMES)})")
    p.add_argument("--scale", type=limited("scale"),
                   help=limit_help("scale", "window size / render size; screenshots are at the render size",
                                   "2 up to 640 pixels wide, else 1"))
    p.add_argument("--vsync", action="store_true", help="wait for the display's refresh (off: frame time is the renderer's)")
    p.add_argument("--frames", type=limited("frames"),
                   help=limit_help("frames", "scripted: fly the scene's camera path for N frames, then exit",
                                   "interactive"))
    p.add_argument("--screenshot", type=Path, metavar="PATH",
                   help="scripted: save the last frame as PATH (.png and .exr, same stem)")
    p.add_argument("--stats-json", type=Path, metavar="PATH.json", help="scripted: per-frame timings as JSON")
    p.add_argument("--output-dir", type=Path, default=Path("."), help="where the P key saves screenshots")
    p.add_argument("--camera-file", type=Path, metavar="PATH.toml",
                   help="where the C key appends camera keys (default OUTPUT_DIR/camera_keys.toml)")
    p.add_argument("--hidden", action="store_true", help="scripted: do not show the window")
    return p


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Adds `view` to the `mgl-gi` command's subparsers; `run` is its handler (set as `func`)."""
    from .options import shared_options
    p = subparsers.add_parser("view", help="fly through a scene in a window with the live pipeline",
                              description=__doc__.split("\n\n")[0] + " It draws with the window's own OpenGL "
                              "context (glfw), so the headless backends (mgl-gi render/info --backend, "
                              "MGL_GI_BACKEND: EGL, OSMesa) do not apply to it.", epilog=HELP,
                              parents=[shared_options(DEFAULT_SCENE)],
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    _configure(p)
    p.set_defaults(func=run)
    return p


def _screenshot_paths(path: Path) -> tuple[Path, Path]:
    """STEM.png and STEM.exr for a screenshot PATH (with or without .png/.exr)."""
    stem = path.with_suffix("") if path.suffix.lower() in (".png", ".exr") else path
    return stem.with_name(stem.name + ".png"), stem.with_name(stem.name + ".exr")


def _check_outputs(args, scene) -> None:
    """Every file the viewer may write, checked before a window opens (io.check_outputs)."""
    from .io import check_outputs
    from .options import scene_inputs
    outputs = []
    if args.screenshot is not None:
        png, exr = _screenshot_paths(args.screenshot)
        outputs += [("--screenshot", png, (".png",)), ("--screenshot", exr, (".exr",))]
    if args.stats_json is not None:
        outputs.append(("--stats-json", args.stats_json, (".json",)))
    camera_file = args.camera_file or args.output_dir / "camera_keys.toml"
    if args.output_dir.exists() and not args.output_dir.is_dir():
        raise MglGiError(f"--output-dir {args.output_dir}: is a file, not a folder")
    outputs.append(("--camera-file", camera_file, ()))       # appended to, never the scene
    check_outputs(outputs, scene_inputs(scene))


def run(args) -> int:
    """Runs the viewer for parsed arguments; returns the exit code (2 with one line on errors)."""
    from .options import run_guarded
    return run_guarded(_run, args, "mgl-gi view")


def _run(args) -> int:
    from .options import frame_settings_arg, load_scene_arg, print_scene_warnings
    viewer = None
    try:
        if args.screenshot is not None and args.frames is None:
            raise MglGiError("--screenshot needs --frames N (interactively, press P)")
        view_by_name(args.show)
        scene = load_scene_arg(args, DEFAULT_SCENE)
        settings = frame_settings_arg(scene, args)        # the checks `mgl-gi render` and Renderer make
        _check_outputs(args, scene)
        if not has_display():                # the arguments are fine; the machine lacks a screen
            raise DisplayError(NO_DISPLAY)
        print_scene_warnings(scene, "mgl-gi view")
        scripted = args.frames is not None
        scale = args.scale if args.scale is not None else (2.0 if scene.render.width <= 640 else 1.0)
        viewer = Viewer(scene, settings.denoise, args.exposure, args.tonemap, view=args.show, scale=scale,
                        free_camera=not scripted,   # scripted: the scene's own path, as the headless renderer
                        visible=not args.hidden, vsync=args.vsync, output_dir=args.output_dir,
                        camera_file=args.camera_file, quiet=args.quiet, jitter=args.jitter,
                        frame_jitter=args.frame_jitter)
        if scripted:
            return viewer.run_scripted(args.frames, args.screenshot, args.stats_json)
        return viewer.run_interactive()
    finally:
        if viewer is not None:
            viewer.close()


def main(argv=None) -> int:
    from .options import OneLineParser, shared_options
    p = _configure(OneLineParser(prog="mgl-gi view", description=__doc__.split("\n\n")[0], epilog=HELP,
                                 parents=[shared_options(DEFAULT_SCENE)],
                                 formatter_class=argparse.RawDescriptionHelpFormatter))
    return run(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())

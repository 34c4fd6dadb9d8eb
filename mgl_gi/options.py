"""The options `mgl-gi render` and `mgl-gi view` share: one argparse parent, one validation.

`shared_options(default_scene)` is the parent parser of both commands: the scene (a file
or a built-in scene's name), the size and sampling options checked against the limits the
scene file uses (mgl_gi.settings.LIMITS), the denoiser, jitters, exposure and tone map.
`load_scene_arg` and `frame_settings_arg` turn the parsed options into a Scene and its
FrameSettings through the same functions the Python API uses. `run_guarded` runs a
command: an error a user can fix is one line (exit 2), an unexpected one is one line too
(exit 1) unless `--debug` or MGL_GI_DEBUG=1 asks for the traceback.
"""
from __future__ import annotations

import argparse
import os
import sys
import traceback
from pathlib import Path

from .errors import MglGiError, SceneError
from .settings import DENOISERS, LIMITS

DEBUG_ENV = "MGL_GI_DEBUG"


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (argparse prints the whole usage first)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def limited(name: str):
    """An argparse `type` for setting `name`: parses it and checks its limit (settings.LIMITS)."""
    limit = LIMITS[name]

    def parse(text: str):
        try:
            value = limit.kind(text)
        except ValueError:
            kind = "an integer" if limit.kind is int else "a number"
            raise argparse.ArgumentTypeError(f"expected {kind} ({limit.range_text()}), found {text!r}") from None
        expected = limit.problem(value)
        if expected is not None:
            raise argparse.ArgumentTypeError(f"expected {expected}, found {text}")
        return value

    parse.__name__ = name
    parse.limit = limit
    return parse


def image_size(text: str) -> tuple[int, int]:
    """An argparse `type` for a WIDTHxHEIGHT size ("1280x720"): (width, height), both positive.
    (A size list, "320x180,1280x720" or several words, is `image_sizes`.)"""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT (e.g. 1280x720), found {text!r}") from None
    if w < 1 or h < 1:
        raise argparse.ArgumentTypeError(f"expected a positive WIDTHxHEIGHT, found {text!r}")
    return w, h


def image_sizes(texts) -> list[tuple[int, int]]:
    """WIDTHxHEIGHT sizes from one string or a list of them, each comma or space separated
    (for an option taken with nargs="+" or as one comma-separated word)."""
    if isinstance(texts, str):
        texts = [texts]
    return [image_size(t) for chunk in texts for t in chunk.replace(",", " ").split()]


def frame_range(text: str) -> range:
    """An argparse `type` for --frames: "K" is frames 0..K-1, "A:B" frames A..B-1 (Python's
    range: 40:60 is the 20 frames 40..59). Checked against the `frame` and `frames` limits."""
    frame, count = LIMITS["frame"], LIMITS["frames"]
    parts = text.split(":")
    try:
        if len(parts) == 1:
            start, stop = 0, int(parts[0])
        elif len(parts) == 2 and parts[0].strip() and parts[1].strip():
            start, stop = int(parts[0]), int(parts[1])
        else:
            raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected K (frames 0..K-1) or START:STOP (frames START..STOP-1), "
                                         f"found {text!r}") from None
    if len(parts) == 1:
        expected = count.problem(stop)
        if expected is not None:
            raise argparse.ArgumentTypeError(f"expected {expected}, found {text}")
        return range(0, stop)
    for value in (start, stop - 1):
        expected = frame.problem(value)
        if expected is not None:
            raise argparse.ArgumentTypeError(f"expected frames in {frame.range_text()}, found {text}")
    if stop <= start:
        raise argparse.ArgumentTypeError(f"expected START:STOP with STOP > START (frames START..STOP-1), found {text}")
    expected = count.problem(stop - start)
    if expected is not None:
        raise argparse.ArgumentTypeError(f"expected at most {_num_text(count.maximum)} frames, found {text}")
    return range(start, stop)


frame_range.__name__ = "frames"


def _num_text(x) -> str:
    return str(int(x)) if float(x).is_integer() else str(x)


def warmup_arg(text: str):
    """An argparse `type` for --warmup: "auto" or a number of frames >= 0."""
    if text == "auto":
        return "auto"
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected auto or a number of frames >= 0, found {text!r}")
    return value


warmup_arg.__name__ = "warmup"


def limit_help(name: str, text: str, default: str) -> str:
    """Help text that states the option's range and default."""
    return f"{text} ({LIMITS[name].range_text()}; default {default})"


def builtin_scene_names() -> list[str]:
    from .resources import scenes_dir
    try:
        return sorted(p.stem for p in scenes_dir().glob("*.toml"))
    except (FileNotFoundError, OSError):
        return []


def shared_options(default_scene: str) -> argparse.ArgumentParser:
    """The parent parser of `render` and `view` (argparse `parents=[...]`)."""
    from .scene.model import RenderSettings
    from .tonemap import DEFAULT_TONEMAP, TONEMAP_NAMES
    d = RenderSettings()
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("scene", nargs="?", default=None,
                   help=f"scene file, or the name of a built-in scene ({', '.join(builtin_scene_names())}); "
                        f"default: {default_scene}")
    g = p.add_argument_group("image and sampling (override the scene file's [render] table)")
    g.add_argument("--width", type=limited("width"),
                   help=limit_help("width", "image width in pixels; a GL driver may allow less",
                                   f"the scene's [render], else {d.width}"))
    g.add_argument("--height", type=limited("height"),
                   help=limit_help("height", "image height in pixels; a GL driver may allow less",
                                   f"the scene's [render], else {d.height}"))
    g.add_argument("--spp", type=limited("spp"),
                   help=limit_help("spp", "samples per pixel averaged inside each frame (references: 4096)",
                                   f"the scene's [render], else {d.spp}"))
    g.add_argument("--bounces", type=limited("bounces"),
                   help=limit_help("bounces", "scattering events: 0 = emission only, 1 = direct light, "
                                   "2 = one indirect bounce ...", f"the scene's [render], else {d.bounces}"))
    g.add_argument("--seed", type=limited("seed"),
                   help=limit_help("seed", "random seed (a frame is reproducible from it)",
                                   f"the scene's [render], else {d.seed}"))
    g.add_argument("--denoise", choices=DENOISERS, default=None,
                   help="reconstruction: rnlm (the paper's: recursive non-local means, temporal and spatial), "
                        "none (the raw path-traced estimate), svgf (Schied et al. 2017), oidn (Intel Open Image "
                        "Denoise, needs pyoidn); default rnlm at 1 spp, none when spp > 1")
    g.add_argument("--jitter", action=argparse.BooleanOptionalAction, default=None,
                   help="random point in the pixel per sample, a box filter (default: on when spp > 1)")
    g.add_argument("--frame-jitter", action=argparse.BooleanOptionalAction, default=None,
                   help="the frame's Halton(2,3) subpixel offset for the G-buffer and its 1 spp sample, which the "
                        "temporal filters accumulate into a box-filtered, antialiased image (default off: "
                        "along a moving camera the geometric antialiasing measures better; a still view of 64 "
                        "frames or more converges further with it)")
    g.add_argument("--exposure", type=limited("exposure"), default=0.0,
                   help=limit_help("exposure", "exposure in stops of the displayed image", "0"))
    g.add_argument("--tonemap", choices=TONEMAP_NAMES, default=DEFAULT_TONEMAP,
                   help=f"tone map of the displayed image (default {DEFAULT_TONEMAP})")
    p.add_argument("--quiet", "-q", action="store_true",
                   help="print only errors and warnings (no progress bar, no summary)")
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help=f"show the traceback of an error (also: {DEBUG_ENV}=1)")
    return p


def resolve_scene(arg: str | None, default_scene: str) -> Path:
    """The scene file: `arg` as a path, else the built-in scene of that name, else the default."""
    from .resources import builtin_scene
    from .scene.load import file_problem
    if arg is None:
        return builtin_scene(default_scene)
    path = Path(arg)
    problem = file_problem(path)
    if problem is None:
        return path
    if os.sep not in arg and "/" not in arg and not path.suffix and arg in builtin_scene_names():
        return builtin_scene(arg)
    if problem == "<no such file>":
        names = builtin_scene_names()
        raise SceneError(path, "<file>", "an existing scene file or a built-in scene's name"
                         + (f" ({', '.join(names)})" if names else ""), problem)
    raise SceneError(path, "<file>", "an existing scene file", problem)


def load_scene_arg(args, default_scene: str):
    """The scene named by the options, with --width/--height/--spp/--bounces/--seed applied."""
    from .scene import load_scene
    scene = load_scene(resolve_scene(args.scene, default_scene))
    return scene.with_render(width=args.width, height=args.height, spp=args.spp, bounces=args.bounces,
                             seed=args.seed)


def frame_settings_arg(scene, args):
    """FrameSettings from the options, by the rules the Python API uses (settings.frame_settings)."""
    from .settings import frame_settings
    return frame_settings(scene.render, denoise=args.denoise, jitter=args.jitter, frame_jitter=args.frame_jitter,
                          exposure=args.exposure, tonemap=args.tonemap)


def scene_inputs(scene) -> list[tuple[str, str]]:
    """The files a scene reads (the scene file, its meshes): no output may overwrite them."""
    out = [("the scene file", str(scene.path))] if scene.path else []
    for i, obj in enumerate(scene.objects):
        file = getattr(obj, "file", None)
        if file:
            out.append((f"the mesh file of objects[{i}]", str(file)))
    return out


def print_scene_warnings(scene, prog: str) -> None:
    """What the scene lacks (scene.load.scene_warnings), one line each; --quiet does not hide them."""
    from .scene.load import scene_warnings
    for text in scene_warnings(scene):
        print(f"{prog}: warning: {text}", file=sys.stderr)


def debugging(args=None) -> bool:
    return bool(getattr(args, "debug", False)) or os.environ.get(DEBUG_ENV, "") not in ("", "0")


def one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def run_guarded(func, args, prog: str = "mgl-gi") -> int:
    """Runs a command's function. MglGiError: one line, exit 2. Ctrl-C: exit 130. Anything
    else: one line naming the exception, exit 1. With --debug or MGL_GI_DEBUG=1 the traceback
    is printed too."""
    try:
        return int(func(args) or 0)
    except MglGiError as e:
        if debugging(args):
            traceback.print_exc()
        print(f"{prog}: error: {one_line(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:         # the CLI's Interrupted says which frames were written
        print(f"{prog}: interrupted" + (f": {one_line(e)}" if str(e) else ""), file=sys.stderr)
        return 130
    except Exception as e:                 # a bug or an unforeseen failure: still one line
        if debugging(args):
            traceback.print_exc()
        print(f"{prog}: error: unexpected {type(e).__name__}: {one_line(e)} (run with --debug or "
              f"{DEBUG_ENV}=1 for the traceback)", file=sys.stderr)
        return 1

"""The `mgl-gi` command: render scenes headless, print GL info (and more subcommands).

Every error a user can fix is printed as one line and exits with code 2; anything
unexpected is one line too (exit 1), with the traceback under --debug or MGL_GI_DEBUG=1.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

from .errors import MglGiError

DEFAULT_SCENE = "paper_room"


def _add_backend(p):
    from .gl.context import BACKENDS
    p.add_argument("--backend", choices=BACKENDS, default=None,
                   help="headless OpenGL context: auto (EGL, and OSMesa when EGL gives none), egl, osmesa "
                        "(Mesa's libOSMesa: no libEGL, display or GPU needed), default (glcontext's platform "
                        "default, e.g. GLX); default: $MGL_GI_BACKEND, else auto")


def _add_render(sub):
    from .options import frame_range, shared_options, warmup_arg
    from .pipeline import EXTRA_AOVS
    p = sub.add_parser(
        "render", help="render a scene to EXR/PNG/NPY", parents=[shared_options(DEFAULT_SCENE)],
        description="Render SCENE (a TOML scene file or a built-in scene's name; the built-in paper scene "
                    "when omitted) headless. Flags override the scene file's [render] table. Every output path "
                    "is checked before rendering: none may be a folder, an input (the scene, its meshes) or "
                    "another output.",
        epilog="examples:\n  mgl-gi render --out render.png\n"
               "  mgl-gi render cornell --spp 4096 --out ref.exr\n"
               "  mgl-gi render scenes/paper_room.toml --frames 60 --out 'frames/f_{frame:04d}.png' --stats stats.json",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", "-o", default="render.png",
                   help="output file; .exr (beauty + AOV layers), .png (tone-mapped sRGB) or .npy; "
                        "'{frame}' (Python format syntax, e.g. out_{frame:04d}.exr; '{{' for a literal brace) "
                        "numbers a sequence; several frames without '{frame}' get the automatic suffix _0000, "
                        "_0001, ... before the extension (default: render.png)")
    p.add_argument("--frames", type=frame_range, default=range(0, 1), metavar="K|START:STOP",
                   help="render frames 0..K-1, or START..STOP-1 (Python's range: 40:60 is the 20 frames 40..59), "
                        "along the camera keys; files are numbered by frame (default 1)")
    p.add_argument("--warmup", type=warmup_arg, default="auto", metavar="auto|N",
                   help="frames rendered, and not written, before START so that the denoiser's history at "
                        "START is what a run from frame 0 gives it: auto (the filter's history reach: rnlm and "
                        "svgf 32 frames under motion, every frame from 0 for rnlm in a still scene, none "
                        "without a temporal filter), N frames, or 0 (start cold, as at a cut); default auto. "
                        "Where frame 0 is still (no object moves; the camera still or held before its first "
                        "key, as a camera path is) with rnlm or svgf the warm-up also renders frame 0 again "
                        "with other random numbers before it: 16 times under auto (so a "
                        "single frame 0 looks like frame 16 of a sequence), or what the frames before START "
                        "lack of N")
    p.add_argument("--ssao", action="store_true",
                   help="with rnlm: add SSAO on matte surfaces (an option, off by default: relMSE -3.5%% on "
                        "moving_object, -1.1%% on paper_room, for 1.5x the filter's time at 1280x720)")
    p.add_argument("--ssdo", action="store_true",
                   help="with rnlm: add SSDO along the specular lobe of glossy surfaces (an option, off by default: "
                        "it changed no measured error, for more than the path trace's time)")
    p.add_argument("--sampler", choices=("blue_noise", "independent"), default="blue_noise",
                   help="random numbers of the first bounce's direction: blue_noise (dithered across pixels and "
                        "along frames, so that neighbouring pixels' errors cancel: the denoised error is lower at "
                        "the same cost; README 'Blue-noise dithered sampling') or independent; both unbiased "
                        "(default blue_noise)")
    p.add_argument("--aov", action="store_true",
                   help="also write the reconstruction's intermediate buffers (" + ", ".join(EXTRA_AOVS or ("none yet",)) +
                        ") into the EXR (docs/exr-layers.md lists every layer)")
    p.add_argument("--half", action="store_true",
                   help="EXR: store channels as half floats (16 bit; finite values clamped to 65504); "
                        "position, depth and object_id stay float32 (default: every channel float32)")
    p.add_argument("--stats", metavar="PATH.json", help="write settings and per-pass GL timings as JSON")
    _add_backend(p)
    p.set_defaults(func=_render)


def _add_info(sub):
    p = sub.add_parser("info", help="print the OpenGL renderer, version, limits and backend",
                       description="Create the headless OpenGL context mgl_gi uses and print what it offers.")
    p.add_argument("--json", action="store_true", help="print JSON")
    _add_backend(p)
    p.set_defaults(func=_info)


def _progress(total: int, desc: str, quiet: bool):
    if quiet or total <= 1:
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, desc=desc, unit="spp" if desc == "samples" else "frame", file=sys.stderr,
                leave=False, dynamic_ncols=True)


class Interrupted(KeyboardInterrupt):
    """Ctrl-C during a render: the message says which frames were written."""


def _written(paths: list[str], total: int, first: int = 0) -> str:
    if not paths:
        return f"no frame of {total} was written"
    shown = paths[0] if len(paths) == 1 else f"{paths[0]} .. {paths[-1]}"
    frames = f"frame {first}" if len(paths) == 1 else f"frames {first}..{first + len(paths) - 1}"
    return f"{frames} of {total} written ({shown})"


def _render(args) -> int:
    import warnings

    from . import io
    from .errors import SceneWarning
    from .options import frame_settings_arg, load_scene_arg, print_scene_warnings, scene_inputs
    from .pipeline import Renderer
    scene = load_scene_arg(args, DEFAULT_SCENE)
    frame_settings_arg(scene, args)           # every setting checked before any output is
    paths = io.sequence_paths(args.out, args.frames)
    outputs = [("--out", p, io.SUPPORTED_WRITE_EXTENSIONS) for p in paths]
    if args.stats:
        outputs.append(("--stats", args.stats, (".json",)))
    io.check_outputs(outputs, scene_inputs(scene))   # every path checked before any work
    print_scene_warnings(scene, "mgl-gi")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SceneWarning)  # printed above, as one line each
        renderer = Renderer(scene, denoise=args.denoise, jitter=args.jitter, frame_jitter=args.frame_jitter,
                            pass_params=_pass_params(args),
                            exposure=args.exposure, tonemap=args.tonemap, backend=args.backend,
                            aovs=_aovs(args, paths))
    try:
        return _render_frames(args, renderer, scene, paths)
    finally:
        renderer.release()


def _aovs(args, paths: list[str]) -> tuple[str, ...]:
    """The buffers the outputs hold besides the beauty: EXR layers (PNG and NPY hold the beauty alone)."""
    from . import io
    from .output import EXR_BUFFERS
    from .pipeline import EXTRA_AOVS
    if not any(io._ext(p) == ".exr" for p in paths):
        return ()
    return EXR_BUFFERS + (tuple(EXTRA_AOVS) if args.aov else ())


def _render_frames(args, renderer, scene, paths: list[str]) -> int:
    from . import io
    from .pipeline import EXTRA_AOVS
    st = renderer.settings
    frames = args.frames
    warmup = renderer.warmup_plan(frames.start, args.warmup)   # (frame, sample_pass) pairs, in order
    frames_bar = _progress(len(warmup) + len(frames), "frames", args.quiet)
    samples_bar = _progress(st.spp, "samples", args.quiet) if len(frames) == 1 and not warmup and st.spp >= 16 \
        else None
    if samples_bar is not None:
        renderer.on_sample = lambda: samples_bar.update(1)
    from .output import EXR_BUFFERS, write_frame
    extra = tuple(EXTRA_AOVS) if args.aov else ()
    written: list[str] = []
    t0 = time.perf_counter()
    try:
        for frame, sample_pass in warmup:        # the history's warm-up: rendered, not written
            renderer.render(frame, aovs=(), sample_pass=sample_pass)
            if frames_bar is not None:
                frames_bar.update(1)
        for frame, path in zip(frames, paths):
            exr = io._ext(path) == ".exr"
            out = renderer.render(frame, aovs=(EXR_BUFFERS + extra) if exr else ())
            write_frame(path, renderer, out, half=args.half, extra_aovs=extra)
            written.append(path)
            if frames_bar is not None:
                frames_bar.update(1)
    except KeyboardInterrupt:
        raise Interrupted(_written(written, len(paths), frames.start)) from None
    except MglGiError as e:
        if len(paths) > 1:
            raise MglGiError(f"{e} ({_written(written, len(paths), frames.start)})") from e
        raise
    finally:
        for bar in (frames_bar, samples_bar):
            if bar is not None:
                bar.close()
    if args.stats:
        _write_stats(args.stats, renderer, scene, len(warmup))
    elapsed = time.perf_counter() - t0
    if not args.quiet:
        shown = written[0] if len(written) == 1 else f"{written[0]} .. {written[-1]}"
        print(f"mgl-gi: wrote {shown} ({len(written)} frame{'s' * (len(written) != 1)}, "
              f"{st.width}x{st.height}, {st.spp} spp, {st.bounces} bounces, {elapsed:.2f} s)", file=sys.stderr)
    return 0


def _pass_params(args) -> dict:
    """Pass parameters chosen on the command line (SSAO and SSDO are off unless asked)."""
    from .passes.pathtrace import Pathtrace
    from .passes.ssao import Ssao
    from .passes.ssdo import Ssdo
    params = {}
    if args.sampler != "blue_noise":
        params["pathtrace"] = Pathtrace.Params(sampler=args.sampler)
    if args.ssao:
        params["ssao"] = Ssao.Params(enabled=True)
    if args.ssdo:
        params["ssdo"] = Ssdo.Params(enabled=True)
    return params


def _write_stats(path: str, renderer, scene, warmup: int = 0) -> None:
    """The settings and per-frame timings; the first `warmup` renders were the warm-up (not
    written): marked "warmup", a still frame's repeats also with their "sample_pass"."""
    from dataclasses import asdict
    from .io import write_json
    info = renderer.ctx.info
    doc = {
        "settings": {**asdict(renderer.settings), "scene": str(scene.path) if scene.path else None},
        "renderer": f"{info.get('GL_RENDERER', '?')} ({info.get('GL_VERSION', '?')})",
        "backend": getattr(renderer.ctx, "mgl_gi_backend", "?"),
        "timing": renderer.pipeline.timer.method,
        "passes_run": renderer.pipeline.pass_names,
        "warmup_frames": sorted({s.frame for s in renderer.stats[:warmup] if not s.sample_pass}),
        "warmup_repeats": sum(1 for s in renderer.stats[:warmup] if s.sample_pass),
        "frames": [{"frame": s.frame, "passes": {k: round(v, 4) for k, v in s.passes.items()},
                    "total_ms": round(s.total_ms, 4), **({"warmup": True} if i < warmup else {}),
                    **({"sample_pass": s.sample_pass} if s.sample_pass else {})}
                   for i, s in enumerate(renderer.stats)],
    }
    write_json(path, doc)


def _info(args) -> int:
    from .gl.context import context_info, create_context, release_context
    ctx = create_context(backend=args.backend)
    info = context_info(ctx)
    if args.json:
        print(json.dumps(info, indent=2, default=str))
    else:
        width = max(len(k) for k in info)
        for k, v in info.items():
            print(f"{k:<{width}}  {v}")
    release_context(ctx)
    return 0


def build_parser() -> argparse.ArgumentParser:
    from .options import DEBUG_ENV, OneLineParser
    parser = OneLineParser(
        prog="mgl-gi",
        description="mgl_gi: real-time approximate global illumination (1 spp path tracing + recursive "
                    "non-local means, SSAO, SSDO) on headless OpenGL.")
    from . import __version__
    parser.add_argument("--version", action="version", version=f"mgl_gi {__version__}")
    parser.add_argument("--debug", action="store_true", help=f"show the traceback of an error (also: {DEBUG_ENV}=1)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    _add_render(sub)
    _add_info(sub)
    for module in ("compare", "viewer"):          # optional faces, each in its own module
        try:
            mod = __import__(f"mgl_gi.{module}", fromlist=["add_parser"])
        except ImportError:
            continue
        mod.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """`mgl-gi`: one line and exit code 2 for an error a user can fix, 130 for Ctrl-C, 1 (one
    line) for anything unexpected; --debug or MGL_GI_DEBUG=1 adds the traceback."""
    from .options import run_guarded
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:           # --help, --version, or a bad argument (one line already printed)
        return int(e.code or 0) if not isinstance(e.code, str) else 2
    return run_guarded(args.func, args, "mgl-gi")


if __name__ == "__main__":
    sys.exit(main())

"""The `mgl-gi` command: render scenes headless, print GL info (and more subcommands).

Every error a user can fix is printed as one line and exits with code 2.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from .errors import MglGiError

DEFAULT_SCENE = "paper_room"


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, found {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a number >= 1, found {v}")
    return v


def _nonnegative_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, found {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, found {v}")
    return v


def _add_render(sub):
    from .pipeline import DEFAULT_DENOISER, DENOISERS, EXTRA_AOVS
    from .tonemap import DEFAULT_TONEMAP, TONEMAP_NAMES
    p = sub.add_parser(
        "render", help="render a scene to EXR/PNG/NPY",
        description="Render SCENE (a TOML scene file; the built-in paper scene when omitted) headless. "
                    "Flags override the scene file's [render] table.",
        epilog="examples:\n  mgl-gi render --out render.png\n"
               "  mgl-gi render scenes/cornell.toml --spp 4096 --out ref.exr\n"
               "  mgl-gi render scenes/paper_room.toml --frames 60 --out 'frames/f_{frame:04d}.png' --stats stats.json",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scene", nargs="?", help=f"scene file (default: the built-in {DEFAULT_SCENE}.toml)")
    p.add_argument("--out", "-o", default="render.png",
                   help="output file; .exr (beauty + AOV layers), .png (tone-mapped sRGB) or .npy; "
                        "'{frame}' (Python format syntax, e.g. out_{frame:04d}.exr) numbers a sequence "
                        "(default: render.png)")
    p.add_argument("--width", type=_positive_int, help="image width in pixels")
    p.add_argument("--height", type=_positive_int, help="image height in pixels")
    p.add_argument("--spp", type=_positive_int, help="samples per pixel averaged inside each frame (references: 4096)")
    p.add_argument("--bounces", type=_nonnegative_int,
                   help="scattering events: 0 = emission only, 1 = direct light, 2 = one indirect bounce ...")
    p.add_argument("--frames", type=_positive_int, default=1, help="render frames 0..K-1 along the camera keys")
    p.add_argument("--seed", type=_nonnegative_int, help="random seed (a frame is reproducible from it)")
    p.add_argument("--denoise", choices=DENOISERS, default=None,
                   help="reconstruction: rnlm (the paper's: recursive non-local means, temporal and spatial), "
                        "none (the raw path-traced estimate), svgf (Schied et al. 2017), oidn (Intel Open Image "
                        f"Denoise, needs pyoidn); default {DEFAULT_DENOISER}, or none when --spp > 1")
    p.add_argument("--ssao", action="store_true",
                   help="with rnlm: add SSAO on matte surfaces (an option: it lowered the paper scene's error "
                        "by under 1%% for its cost, so it is off by default)")
    p.add_argument("--ssdo", action="store_true",
                   help="with rnlm: add SSDO along the specular lobe of glossy surfaces (an option, like --ssao)")
    p.add_argument("--aov", action="store_true",
                   help="also write the reconstruction's intermediate buffers (" + ", ".join(EXTRA_AOVS or ("none yet",)) +
                        ") into the EXR")
    p.add_argument("--jitter", action=argparse.BooleanOptionalAction, default=None,
                   help="random point in the pixel per sample, a box filter (default: on when spp > 1)")
    p.add_argument("--exposure", type=float, default=0.0, help="exposure in stops for PNG output (default 0)")
    p.add_argument("--tonemap", choices=TONEMAP_NAMES, default=DEFAULT_TONEMAP,
                   help="tone map for PNG output (default clamp)")
    p.add_argument("--stats", metavar="PATH.json", help="write settings and per-pass GL timings as JSON")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    p.set_defaults(func=_render)


def _add_info(sub):
    p = sub.add_parser("info", help="print the OpenGL renderer, version, limits and backend",
                       description="Create the headless OpenGL context mgl_gi uses and print what it offers.")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_info)


def _resolve_scene(arg: str | None) -> Path:
    from .resources import builtin_scene
    if arg is None:
        return builtin_scene(DEFAULT_SCENE)
    return Path(arg)


def _progress(total: int, desc: str, quiet: bool):
    if quiet or total <= 1:
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, desc=desc, unit="spp" if desc == "samples" else "frame", file=sys.stderr,
                leave=False, dynamic_ncols=True)


def _render(args) -> int:
    from . import io
    from .pipeline import EXTRA_AOVS, Renderer
    from .scene import load_scene
    scene = load_scene(_resolve_scene(args.scene))
    out_template = args.out
    suffix = Path(out_template.replace("{", "").replace("}", "")).suffix.lower()
    if suffix not in io.SUPPORTED_WRITE_EXTENSIONS:
        raise io.OutputError(f"{out_template}: cannot tell the format from the extension "
                             f"'{suffix or '(none)'}' (use one of {', '.join(io.SUPPORTED_WRITE_EXTENSIONS)})")
    if args.frames > 1 and "{" not in out_template:
        p = Path(out_template)
        out_template = str(p.with_name(p.stem + "_{frame:04d}" + p.suffix))
    io.format_frame_path(out_template, 0)        # a bad template fails before any rendering
    renderer = Renderer(scene, width=args.width, height=args.height, spp=args.spp, bounces=args.bounces,
                        seed=args.seed, denoise=args.denoise, jitter=args.jitter, pass_params=_pass_params(args),
                        exposure=args.exposure, tonemap=args.tonemap)
    st = renderer.settings
    frames_bar = _progress(args.frames, "frames", args.quiet)
    samples_bar = _progress(st.spp, "samples", args.quiet) if args.frames == 1 and st.spp >= 16 else None
    if samples_bar is not None:
        renderer.on_sample = lambda: samples_bar.update(1)
    aovs = ("albedo", "normal", "depth", "motion", "diffuse", "specular") + (tuple(EXTRA_AOVS) if args.aov else ())
    written = []
    t0 = time.perf_counter()
    for frame in range(args.frames):
        out = renderer.render(frame, aovs=aovs)
        path = io.format_frame_path(out_template, frame)
        layers = _exr_layers(out, aovs, pairs=EXTRA_AOVS)
        if suffix == ".png":
            io.write_png(path, out["display"])
        else:
            io.write_image(path, out["color"], layers=layers)
        written.append(path)
        if frames_bar is not None:
            frames_bar.update(1)
    for bar in (frames_bar, samples_bar):
        if bar is not None:
            bar.close()
    if args.stats:
        _write_stats(args.stats, renderer, scene)
    elapsed = time.perf_counter() - t0
    if not args.quiet:
        shown = written[0] if len(written) == 1 else f"{written[0]} .. {written[-1]}"
        print(f"mgl-gi: wrote {shown} ({len(written)} frame{'s' * (len(written) != 1)}, "
              f"{st.width}x{st.height}, {st.spp} spp, {st.bounces} bounces, {elapsed:.2f} s)", file=sys.stderr)
    renderer.release()
    return 0


def _pass_params(args) -> dict:
    """Pass parameters chosen on the command line (SSAO and SSDO are off unless asked)."""
    from .passes.ssao import Ssao
    from .passes.ssdo import Ssdo
    params = {}
    if args.ssao:
        params["ssao"] = Ssao.Params(enabled=True)
    if args.ssdo:
        params["ssdo"] = Ssdo.Params(enabled=True)
    return params


def _exr_layers(out: dict, aovs, pairs=()) -> dict:
    """The AOVs as EXR layers. The reconstruction's two-channel buffers (confidence,
    history_length, variance) hold a (diffuse, specular) pair: each becomes two one-channel
    layers, `<name>_diffuse.Y` and `<name>_specular.Y`."""
    layers = {}
    for name in aovs:
        if name not in out:
            continue
        v = out[name]
        if name in pairs and v.ndim == 3 and v.shape[-1] == 2:
            layers[f"{name}_diffuse"], layers[f"{name}_specular"] = v[..., 0], v[..., 1]
        else:
            layers[name] = v
    return layers


def _write_stats(path: str, renderer, scene) -> None:
    from dataclasses import asdict
    from .io import atomic_write
    info = renderer.ctx.info
    doc = {
        "settings": {**asdict(renderer.settings), "scene": str(scene.path) if scene.path else None},
        "renderer": f"{info.get('GL_RENDERER', '?')} ({info.get('GL_VERSION', '?')})",
        "timing": renderer.pipeline.timer.method,
        "passes_run": renderer.pipeline.pass_names,
        "frames": [{"frame": s.frame, "passes": {k: round(v, 4) for k, v in s.passes.items()},
                    "total_ms": round(s.total_ms, 4)} for s in renderer.stats],
    }

    def write(tmp):
        with open(tmp, "w") as f:
            json.dump(doc, f, indent=2)
            f.write("\n")
    atomic_write(path, write)


def _info(args) -> int:
    from .gl.context import context_info, create_context
    ctx = create_context()
    info = context_info(ctx)
    if args.json:
        print(json.dumps(info, indent=2, default=str))
    else:
        width = max(len(k) for k in info)
        for k, v in info.items():
            print(f"{k:<{width}}  {v}")
    ctx.release()
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mgl-gi",
        description="mgl_gi: real-time approximate global illumination (1 spp path tracing + recursive "
                    "non-local means, SSAO, SSDO) on headless OpenGL.")
    from . import __version__
    parser.add_argument("--version", action="version", version=f"mgl_gi {__version__}")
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
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except MglGiError as e:
        print(f"mgl-gi: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mgl-gi: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

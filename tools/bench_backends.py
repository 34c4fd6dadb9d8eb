#!/usr/bin/env python
"""A frame on EGL against the same frame on OSMesa, interleaved in one run.

    PYTHONPATH=. python tools/bench_backends.py [--scene scenes/paper_room.toml] [--sizes 160x90 320x180]
        [--denoise none rnlm] [--frames 21] [--out out/bench_backends]

For each size and denoiser, one Renderer per backend (each on its own context, both alive
in this process) renders frames 0..--frames+1 in turn, frame by frame, the order of the two
swapped every frame (so neither always runs first), the first 2 frames a warm-up. Reports
the median wall ms per frame (Renderer.render: the passes, the glFinish and the read-back
of `color` and `display`), the median GL-timed ms of the passes, OSMesa over EGL, and
whether the two backends' last frames are equal bit for bit. Also the median ms to create
and release a context of each backend (11 of each, interleaved). Writes results.json and
results.md.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
for _p in (ROOT, ROOT / "tools"):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

import mgl_gi  # noqa: E402
from mgl_gi.gl.context import context_info, create_context, release_context  # noqa: E402
from mgl_gi.pipeline import DENOISERS  # noqa: E402
from mgl_gi.options import image_sizes  # noqa: E402  (WIDTHxHEIGHT, space or comma separated)

BACKENDS = ("egl", "osmesa")


def time_backends(scene, size, denoise: str, frames: int, ctxs: dict, warmup: int = 2) -> dict:
    """Median wall and GL-timed ms per frame on each backend, interleaved, and whether the last frames agree."""
    renderers = {b: mgl_gi.Renderer(scene, width=size[0], height=size[1], spp=1, denoise=denoise, ctx=c)
                 for b, c in ctxs.items()}
    wall = {b: [] for b in renderers}
    last = {}
    for f in range(warmup + frames):
        order = list(renderers) if f % 2 == 0 else list(reversed(renderers))
        for b in order:
            t0 = time.perf_counter()
            last[b] = renderers[b].render(f, aovs=())["color"]
            if f >= warmup:
                wall[b].append((time.perf_counter() - t0) * 1e3)
    row = {}
    for b, r in renderers.items():
        stats = r.stats[warmup:]
        row[b] = {"wall_ms": statistics.median(wall[b]), "gl_ms": statistics.median(s.total_ms for s in stats),
                  "timing": r.pipeline.timer.method}
        r.release()
    row["osmesa_over_egl"] = row["osmesa"]["wall_ms"] / row["egl"]["wall_ms"]
    row["bit_for_bit"] = bool(np.array_equal(last["egl"], last["osmesa"], equal_nan=True))
    return row


def time_creation(rounds: int = 11) -> dict:
    """Median ms to create a context and release it, per backend, interleaved."""
    ms = {b: [] for b in BACKENDS}
    for i in range(rounds):
        for b in (BACKENDS if i % 2 == 0 else BACKENDS[::-1]):
            t0 = time.perf_counter()
            release_context(create_context(backend=b))
            ms[b].append((time.perf_counter() - t0) * 1e3)
    return {b: statistics.median(v) for b, v in ms.items()}


def markdown(args, infos: dict, rows: dict, creation: dict) -> str:
    lines = [f"{Path(args.scene).stem}, 1 spp, medians of {args.frames} frames (after 2 warm-up frames), "
             "EGL and OSMesa interleaved frame by frame.", ""]
    for b, i in infos.items():
        lines.append(f"- {b}: {i.get('GL_RENDERER', '?')}, {i.get('GL_VERSION', '?')}")
    lines += ["", "| size | denoise | EGL ms/frame | OSMesa ms/frame | OSMesa / EGL | EGL pass ms | OSMesa pass ms "
              "| last frame bit for bit |", "|---|---|---:|---:|---:|---:|---:|---|"]
    for (size, d), r in rows.items():
        lines.append(f"| {size} | {d} | {r['egl']['wall_ms']:.2f} | {r['osmesa']['wall_ms']:.2f} | "
                     f"{r['osmesa_over_egl']:.3f} | {r['egl']['gl_ms']:.2f} | {r['osmesa']['gl_ms']:.2f} | "
                     f"{'yes' if r['bit_for_bit'] else 'no'} |")
    lines += ["", "Create and release a context: " +
              ", ".join(f"{b} {v:.1f} ms" for b, v in creation.items()) + " (medians of 11, interleaved)."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default=str(ROOT / "scenes" / "paper_room.toml"))
    ap.add_argument("--sizes", nargs="+", default=["160x90", "320x180"])
    ap.add_argument("--denoise", nargs="+", default=["none", "rnlm"], choices=DENOISERS)
    ap.add_argument("--frames", type=int, default=21)
    ap.add_argument("--out", default=str(ROOT / "out" / "bench_backends"))
    args = ap.parse_args(argv)
    if args.frames < 1:
        ap.error("--frames must be positive")
    try:
        sizes = image_sizes(args.sizes)
    except argparse.ArgumentTypeError as e:
        ap.error(f"--sizes: {e}")
    try:
        scene = mgl_gi.load_scene(args.scene)
        ctxs = {b: create_context(backend=b) for b in BACKENDS}
    except mgl_gi.MglGiError as e:
        print(f"bench_backends: {e}", file=sys.stderr)
        return 2
    infos = {b: context_info(c) for b, c in ctxs.items()}
    rows = {}
    for size in sizes:
        for d in args.denoise:
            rows[(f"{size[0]}x{size[1]}", d)] = time_backends(scene, size, d, args.frames, ctxs)
    for c in ctxs.values():
        release_context(c)
    creation = time_creation()
    md = markdown(args, infos, rows, creation)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    result = {"scene": args.scene, "frames": args.frames,
              "renderers": {b: {"GL_RENDERER": i.get("GL_RENDERER"), "GL_VERSION": i.get("GL_VERSION")}
                            for b, i in infos.items()},
              "rows": [{"size": s, "denoise": d, **r} for (s, d), r in rows.items()],
              "create_release_ms": creation}
    (out / "results.json").write_text(json.dumps(result, indent=1))
    (out / "results.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())

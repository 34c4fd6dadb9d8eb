#!/usr/bin/env python
"""Time against bounce count (the paper's Figure 3) and ms per stage (its Table II).

    PYTHONPATH=. python tools/bench_bounces.py [--scene scenes/cornell.toml] [--size 320x180]
        [--bounces 1 2 3 4 5 6 7 8] [--stage-sizes 320x180 640x360] [--denoise none svgf oidn]
        [--frames 21] [--out out/bench_bounces]

Figure 3: for each bounce count, the median over --frames frames (after 2 warm-up frames)
of the GL-timed ms per frame of 1-spp path tracing (denoise none) and of each --denoise,
as a table and a plot. Table II: for each size and denoiser, the median ms of every pass
(the pipeline's own per-pass timings: GL timer queries on a GPU, CPU time between two
glFinish calls on llvmpipe). One process, one context, one job at a time: timings from a
Dask sweep would share the cores. Writes results.json, results.md and figure3.png.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import mgl_gi  # noqa: E402
from mgl_gi.gl.context import context_info, create_context  # noqa: E402


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, got {text!r}") from None
    return w, h


def time_frames(scene, size, frames: int, ctx, warmup: int = 2, **kw) -> dict:
    """Median total and per-pass ms over `frames` consecutive frames."""
    w, h = size
    r = mgl_gi.Renderer(scene, width=w, height=h, ctx=ctx, **kw)
    for f in range(warmup + frames):
        r.render(f, aovs=())
    stats = r.stats[warmup:]
    r.release()
    passes = {}
    for st in stats:
        for k, v in st.passes.items():
            passes.setdefault(k, []).append(v)
    return {"ms": statistics.median(s.total_ms for s in stats),
            "wall_ms": statistics.median(s.wall_ms for s in stats),
            "passes": {k: statistics.median(v) for k, v in passes.items()}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default=str(ROOT / "scenes" / "cornell.toml"))
    ap.add_argument("--size", type=_size, default=(320, 180), help="size of the bounce sweep")
    ap.add_argument("--bounces", type=int, nargs="+", default=list(range(1, 9)))
    ap.add_argument("--stage-sizes", type=_size, nargs="*", default=[(320, 180), (640, 360)])
    ap.add_argument("--denoise", nargs="*", default=["none", "svgf"])
    ap.add_argument("--frames", type=int, default=21)
    ap.add_argument("--out", default=str(ROOT / "out" / "bench_bounces"))
    args = ap.parse_args(argv)
    try:
        scene = mgl_gi.load_scene(args.scene)
        ctx = create_context()
    except mgl_gi.MglGiError as e:
        print(f"bench_bounces: {e}", file=sys.stderr)
        return 2
    renderer = context_info(ctx).get("GL_RENDERER", "?")
    denoisers = list(dict.fromkeys(["none"] + args.denoise))

    fig3 = {d: {} for d in denoisers}
    for b in args.bounces:
        for d in denoisers:
            fig3[d][b] = time_frames(scene, args.size, args.frames, ctx, bounces=b, denoise=d)
    table2 = {}
    for size in args.stage_sizes:
        for d in denoisers:
            table2[(f"{size[0]}x{size[1]}", d)] = time_frames(scene, size, args.frames, ctx, denoise=d)

    lines = [f"{Path(args.scene).stem}, {renderer}, medians of {args.frames} frames.", "",
             f"Figure 3: ms per frame against bounces at {args.size[0]}x{args.size[1]}", "",
             "| bounces | " + " | ".join(f"{d} ms" for d in denoisers) + " | pathtrace ms |",
             "|---:" * (len(denoisers) + 2) + "|"]
    for b in args.bounces:
        lines.append(f"| {b} | " + " | ".join(f"{fig3[d][b]['ms']:.2f}" for d in denoisers) +
                     f" | {fig3['none'][b]['passes'].get('pathtrace', float('nan')):.2f} |")
    stages = list(dict.fromkeys(k for v in table2.values() for k in v["passes"]))
    lines += ["", "Table II: ms per stage (default bounces)", "",
              "| size | denoise | " + " | ".join(stages) + " | total |", "|---" * (len(stages) + 3) + "|"]
    for (size, d), v in table2.items():
        cells = [f"{v['passes'][s]:.2f}" if s in v["passes"] else "-" for s in stages]
        lines.append(f"| {size} | {d} | " + " | ".join(cells) + f" | {v['ms']:.2f} |")
    md = "\n".join(lines) + "\n"

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(
        {"renderer": renderer, "scene": args.scene, "size": list(args.size), "frames": args.frames,
         "figure3": {d: {str(b): v for b, v in fig3[d].items()} for d in denoisers},
         "table2": [{"size": s, "denoise": d, **v} for (s, d), v in table2.items()]}, indent=1))
    (out / "results.md").write_text(md)
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(6.0, 4.0))
        for d in denoisers:
            ax.plot(args.bounces, [fig3[d][b]["ms"] for b in args.bounces], "o-", label=f"denoise={d}")
        ax.set_xlabel("bounces")
        ax.set_ylabel("ms per frame (median)")
        ax.set_title(f"time against bounces, {args.size[0]}x{args.size[1]}")
        ax.grid(True, alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / "figure3.png", dpi=110)
        plt.close(fig)
    except ImportError:
        print("bench_bounces: matplotlib is not installed; no figure3.png", file=sys.stderr)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())

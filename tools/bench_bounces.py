#!/usr/bin/env python
"""Time against bounce count (the paper's Figure 3), ms per stage (its Table II), and the
compute against the fragment entry point of the same passes.

    PYTHONPATH=. python tools/bench_bounces.py [--scene scenes/paper_room.toml] [--size 320x180]
        [--bounces 1 2 3 4 5 6 7 8] [--sizes 320x180 1280x720] [--denoise rnlm rnlm+ao/do svgf oidn]
        [--frames 21] [--entries] [--out out/bench_bounces]

Figure 3: for each bounce count, the median over --frames frames (after 2 warm-up frames)
of the GL-timed ms per frame of 1-spp path tracing (denoise none, always included) and of
each --denoise, at --size, as a table and a plot. The methods of one bounce count (or one
size) render in turn, one frame each, so that the machine's load hits all alike and their
ratios come from the same run. --denoise takes a denoiser of
mgl_gi.pipeline.DENOISERS or a method of tools/sweep.py's METHODS table (e.g. rnlm+ao/do:
RNLM with SSAO and SSDO, the paper's Table II stages). Table II: for each of --sizes and
each method, the median ms of every pass at the scene's bounces (the pipeline's own
per-pass timings: GL timer queries on a GPU, CPU time between two glFinish calls on
llvmpipe; the output says which). --entries: the same frames with the compute and with the
fragment entry point (mgl_gi/gl/dispatch.py chooses one per renderer), interleaved frame
by frame at --size. Each frame is a new
camera position along the scene's keys. One process, one context, one job at a time:
timings from a Dask sweep would share the cores. Writes results.json, results.md and
figure3.png.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
for _p in (ROOT, ROOT / "tools"):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

import mgl_gi  # noqa: E402
from mgl_gi.gl.context import context_info, create_context  # noqa: E402
from mgl_gi.gl.dispatch import ENTRY_COMPUTE, ENTRY_FRAGMENT  # noqa: E402
from mgl_gi.options import image_size, image_sizes  # noqa: E402
from mgl_gi.pipeline import DENOISERS  # noqa: E402
from sweep import METHODS, method_settings, renderer_arguments  # noqa: E402  (the method table)


def method_kwargs(name: str) -> dict:
    """Renderer keyword arguments of a --denoise name (1 spp)."""
    if name in METHODS:
        kw = renderer_arguments(method_settings(name))
        kw.pop("spp", None)
        return kw
    if name in DENOISERS:
        return {"denoise": name}
    raise SystemExit(f"bench_bounces: unknown --denoise '{name}' (choose from "
                     f"{', '.join(dict.fromkeys(list(DENOISERS) + list(METHODS)))})")


def _renderer(scene, size, ctx, entry: str | None = None, **kw):
    if entry:
        os.environ["MGL_GI_ENTRY"] = entry        # read once, when the renderer's shader cache is made
    try:
        return mgl_gi.Renderer(scene, width=size[0], height=size[1], spp=1, ctx=ctx, **kw)
    finally:
        os.environ.pop("MGL_GI_ENTRY", None)


def time_interleaved(scene, size, frames: int, ctx, configs: dict[str, dict], warmup: int = 2) -> dict:
    """Median total and per-pass ms of each configuration (Renderer keyword arguments, plus
    `entry`) over `frames` consecutive frames after `warmup` frames. The configurations render
    in turn, one frame each, so the load of a shared machine hits all of them alike."""
    renderers = {name: _renderer(scene, size, ctx, **kw) for name, kw in configs.items()}
    for f in range(warmup + frames):
        for r in renderers.values():
            r.render(f, aovs=())
    out = {}
    for name, r in renderers.items():
        stats = r.stats[warmup:]
        passes = {}
        for st in stats:
            for k, v in st.passes.items():
                passes.setdefault(k, []).append(v)
        out[name] = {"ms": statistics.median(s.total_ms for s in stats),
                     "wall_ms": statistics.median(s.wall_ms for s in stats),
                     "passes": {k: statistics.median(v) for k, v in passes.items()},
                     "timing": r.pipeline.timer.method, "entry": r.pipeline.shaders.entry}
        r.release()
    return out


def compare_entries(scene, size, frames: int, ctx, methods: list[str]) -> dict:
    """Median ms per pass of each method with the compute and with the fragment entry point, interleaved."""
    out = {}
    for d in methods:
        row = time_interleaved(scene, size, frames, ctx, {e: {"entry": e, **method_kwargs(d)}
                                                          for e in (ENTRY_COMPUTE, ENTRY_FRAGMENT)})
        row["fragment_over_compute"] = row[ENTRY_FRAGMENT]["ms"] / row[ENTRY_COMPUTE]["ms"]
        out[d] = row
    return out


def markdown(args, renderer: str, timing: str, fig3: dict, table2: dict, entries: dict | None) -> str:
    denoisers = list(fig3)
    lines = [f"{Path(args.scene).stem}, {renderer}, medians of {args.frames} frames, pass times by {timing}.", "",
             f"Figure 3: ms per frame against bounces at {args.size[0]}x{args.size[1]}", "",
             "| bounces | " + " | ".join(f"{d} ms" for d in denoisers) + " | pathtrace ms |",
             "|---:" * (len(denoisers) + 2) + "|"]
    for b in args.bounces:
        lines.append(f"| {b} | " + " | ".join(f"{fig3[d][b]['ms']:.2f}" for d in denoisers) +
                     f" | {fig3['none'][b]['passes'].get('pathtrace', float('nan')):.2f} |")
    stages = list(dict.fromkeys(k for v in table2.values() for k in v["passes"]))
    lines += ["", "Table II: ms per stage (the scene's bounces)", "",
              "| size | denoise | " + " | ".join(stages) + " | total |", "|---" * (len(stages) + 3) + "|"]
    for (size, d), v in table2.items():
        cells = [f"{v['passes'][s]:.2f}" if s in v["passes"] else "-" for s in stages]
        lines.append(f"| {size} | {d} | " + " | ".join(cells) + f" | {v['ms']:.2f} |")
    if entries:
        lines += ["", f"Compute against fragment entry at {args.size[0]}x{args.size[1]} (interleaved)", "",
                  "| denoise | entry | " + " | ".join(stages) + " | total | fragment / compute |",
                  "|---" * (len(stages) + 4) + "|"]
        for d, row in entries.items():
            for entry in (ENTRY_COMPUTE, ENTRY_FRAGMENT):
                cells = [f"{row[entry]['passes'][s]:.2f}" if s in row[entry]["passes"] else "-" for s in stages]
                ratio = f"{row['fragment_over_compute']:.3f}" if entry == ENTRY_FRAGMENT else ""
                lines.append(f"| {d} | {entry} | " + " | ".join(cells) + f" | {row[entry]['ms']:.2f} | {ratio} |")
    return "\n".join(lines) + "\n"


def plot(args, fig3: dict, out: Path) -> None:
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("bench_bounces: matplotlib is not installed; no figure3.png", file=sys.stderr)
        return
    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    for d in fig3:
        ax.plot(args.bounces, [fig3[d][b]["ms"] for b in args.bounces], "o-", label=f"denoise={d}")
    ax.set_xlabel("bounces")
    ax.set_ylabel("ms per frame (median)")
    ax.set_title(f"time against bounces, {args.size[0]}x{args.size[1]}")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "figure3.png", dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default=str(ROOT / "scenes" / "paper_room.toml"))
    ap.add_argument("--size", type=image_size, default="320x180", help="size of the bounce sweep and of --entries")
    ap.add_argument("--bounces", type=int, nargs="+", default=list(range(1, 9)))
    ap.add_argument("--sizes", nargs="*", default=["320x180", "1280x720"], help="sizes of Table II")
    ap.add_argument("--denoise", nargs="*", default=["rnlm", "rnlm+ao/do", "svgf"],
                    help="denoisers or sweep methods besides none")
    ap.add_argument("--frames", type=int, default=21)
    ap.add_argument("--entries", action="store_true", help="also compare the compute and fragment entry points")
    ap.add_argument("--out", default=str(ROOT / "out" / "bench_bounces"))
    args = ap.parse_args(argv)
    try:
        args.sizes = image_sizes(args.sizes)
    except argparse.ArgumentTypeError as e:
        ap.error(f"--sizes: {e}")
    if args.frames < 1 or min(args.bounces) < 0:
        ap.error("--frames must be positive and --bounces not negative")
    denoisers = list(dict.fromkeys(["none"] + args.denoise))
    for d in denoisers:
        method_kwargs(d)                            # an unknown name fails before any rendering
    try:
        scene = mgl_gi.load_scene(args.scene)
        ctx = create_context()
    except mgl_gi.MglGiError as e:
        print(f"bench_bounces: {e}", file=sys.stderr)
        return 2
    renderer = context_info(ctx).get("GL_RENDERER", "?")

    fig3 = {d: {} for d in denoisers}
    for b in args.bounces:
        times = time_interleaved(scene, args.size, args.frames, ctx,
                                 {d: {"bounces": b, **method_kwargs(d)} for d in denoisers})
        for d in denoisers:
            fig3[d][b] = times[d]
    table2 = {}
    for size in args.sizes:
        times = time_interleaved(scene, size, args.frames, ctx, {d: method_kwargs(d) for d in denoisers})
        for d in denoisers:
            table2[(f"{size[0]}x{size[1]}", d)] = times[d]
    entries = compare_entries(scene, args.size, args.frames, ctx, denoisers) if args.entries else None
    timing = next(iter(fig3["none"].values()))["timing"]
    md = markdown(args, renderer, timing, fig3, table2, entries)

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    result = {"renderer": renderer, "timing": timing, "scene": args.scene, "size": list(args.size),
              "frames": args.frames,
              "figure3": {d: {str(b): v for b, v in fig3[d].items()} for d in denoisers},
              "table2": [{"size": s, "denoise": d, **v} for (s, d), v in table2.items()]}
    if entries is not None:
        result["entries"] = {"size": list(args.size), "rows": entries}
    (out / "results.json").write_text(json.dumps(result, indent=1))
    (out / "results.md").write_text(md)
    plot(args, fig3, out)
    print(md)
    ctx.release()
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Per-pass timings of the frame, its growth with resolution and bounces (the paper's Fig. 3).

    python tools/bench_passes.py [--scene scenes/paper_room.toml] [--runs 21]
        [--sizes 320x180,1280x720] [--bounce-sweep 1-8] [--sweep-size 320x180] [--entries]

Medians over --runs frames after two warm-up frames, each frame a new camera position
along the scene's keys. --entries also times the compute and the fragment entry points
of the same passes, interleaved in one run (the choice lives in mgl_gi/gl/dispatch.py).
Timings are GL timer queries on a GPU and CPU time around glFinish on llvmpipe (stated
in the output). Writes JSON with --json and prints Markdown tables.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import mgl_gi  # noqa: E402
from mgl_gi.gl.context import create_context  # noqa: E402


def parse_size(text: str) -> tuple[int, int]:
    w, h = text.lower().split("x")
    return int(w), int(h)


def time_frames(scene, ctx, size, bounces, runs, denoise=None, entry=None):
    """Median ms per pass and of the total over `runs` frames (after 2 warm-up frames)."""
    if entry:
        os.environ["MGL_GI_ENTRY"] = entry
    try:
        kwargs = {} if denoise is None else {"denoise": denoise}
        r = mgl_gi.Renderer(scene, width=size[0], height=size[1], spp=1, bounces=bounces, ctx=ctx, **kwargs)
    finally:
        os.environ.pop("MGL_GI_ENTRY", None)
    per_pass: dict[str, list[float]] = {}
    totals = []
    for i in range(runs + 2):
        st = r.pipeline.render_frame(i)
        if i < 2:
            continue
        totals.append(st.total_ms)
        for k, v in st.passes.items():
            per_pass.setdefault(k, []).append(v)
    out = {k: statistics.median(v) for k, v in per_pass.items()}
    out["total"] = statistics.median(totals)
    method = r.pipeline.timer.method
    r.release()
    return out, method


def table(rows: list[dict], columns: list[str]) -> str:
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for row in rows:
        lines.append("| " + " | ".join(f"{row[c]:.2f}" if isinstance(row.get(c), float) else str(row.get(c, ""))
                                       for c in columns) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", default=str(Path(__file__).resolve().parent.parent / "scenes" / "paper_room.toml"))
    ap.add_argument("--runs", type=int, default=21)
    ap.add_argument("--sizes", default="320x180,1280x720")
    ap.add_argument("--bounces", type=int, default=4)
    ap.add_argument("--bounce-sweep", default="1-8", help="range of bounce counts, e.g. 1-8; empty to skip")
    ap.add_argument("--sweep-size", default="320x180")
    ap.add_argument("--entries", action="store_true", help="also compare compute and fragment entry points")
    ap.add_argument("--denoise", default=None, help="denoiser to include (default: the renderer's default)")
    ap.add_argument("--json", help="write all results as JSON")
    args = ap.parse_args(argv)
    scene = mgl_gi.load_scene(args.scene)
    ctx = create_context()
    results: dict = {"scene": args.scene, "renderer": ctx.info["GL_RENDERER"], "runs": args.runs}

    rows = []
    for size_text in args.sizes.split(","):
        size = parse_size(size_text)
        t, method = time_frames(scene, ctx, size, args.bounces, args.runs, args.denoise)
        results["timing"] = method
        rows.append({"size": size_text, **t})
    results["per_pass"] = rows
    cols = ["size"] + sorted({k for r in rows for k in r if k not in ("size", "total")}) + ["total"]
    print(f"## Median ms per pass ({args.runs} frames, {args.bounces} bounces, {results['renderer']}, {results['timing']})\n")
    print(table(rows, cols) + "\n")

    if args.bounce_sweep:
        lo, hi = map(int, args.bounce_sweep.split("-"))
        size = parse_size(args.sweep_size)
        sweep = []
        for b in range(lo, hi + 1):
            t, _ = time_frames(scene, ctx, size, b, args.runs, args.denoise)
            sweep.append({"bounces": b, "pathtrace": t.get("pathtrace", 0.0), "total": t["total"]})
        results["bounce_sweep"] = {"size": args.sweep_size, "rows": sweep}
        print(f"## Time against bounces at {args.sweep_size} (the paper's Figure 3)\n")
        print(table(sweep, ["bounces", "pathtrace", "total"]) + "\n")

    if args.entries:
        size = parse_size(args.sweep_size)
        rounds = {"compute": [], "fragment": []}
        for _ in range(3):                        # interleaved: the machine's load hits both alike
            for entry in rounds:
                t, _ = time_frames(scene, ctx, size, args.bounces, max(7, args.runs // 3), args.denoise, entry)
                rounds[entry].append(t)
        erows = []
        for entry, ts in rounds.items():
            keys = ts[0].keys()
            erows.append({"entry": entry, **{k: statistics.median(t[k] for t in ts) for k in keys}})
        ratio = erows[1]["total"] / erows[0]["total"]
        results["entries"] = {"size": args.sweep_size, "rows": erows, "fragment_over_compute": ratio}
        print(f"## Compute vs fragment entry at {args.sweep_size} (fragment / compute total = {ratio:.3f})\n")
        print(table(erows, ["entry"] + [k for k in erows[0] if k != "entry"]) + "\n")

    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    ctx.release()
    return 0


if __name__ == "__main__":
    sys.exit(main())

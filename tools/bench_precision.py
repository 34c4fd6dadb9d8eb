#!/usr/bin/env python
"""Half-float intermediate buffers against float32: speed and error (the paper's proposed speed-up).

    PYTHONPATH=. python tools/bench_precision.py [--scene scenes/cornell.toml] [--size 320x180]
        [--frames 21] [--denoise none svgf] [--out out/bench_precision]

For each denoiser, a float32 and a half-float renderer (precision="half": the radiance and
filter buffers as rgba16f, see mgl_gi/buffers.py) render the same frames with the same
random numbers, interleaved frame by frame so that drifts in machine load hit both alike.
Reports the median GL-timed ms per frame and per pass over >= 21 frames (after 3 warm-up
frames), their ratio, and the error of the half-float image against the float32 image of
the same frame (relMSE, PSNR, max |difference|), next to the float32 image's own error
against a many-spp reference (so the half-float error can be read against the noise).
Writes results.json and results.md under --out.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import mgl_gi  # noqa: E402
from mgl_gi import metrics  # noqa: E402
from mgl_gi.gl.context import context_info, create_context  # noqa: E402
from mgl_gi.options import image_size  # noqa: E402


def bench(scene, size, frames: int, denoise: str, ref_spp: int, ctx, warmup: int = 3) -> dict:
    w, h = size
    renderers = {p: mgl_gi.Renderer(scene, width=w, height=h, denoise=denoise, precision=p, ctx=ctx)
                 for p in ("full", "half")}
    times = {p: [] for p in renderers}
    per_pass = {p: {} for p in renderers}
    errs = []
    ref_errs = []
    last = warmup + frames - 1
    ref = mgl_gi.Renderer(scene, width=w, height=h, spp=ref_spp, jitter=False, denoise="none",
                         ctx=ctx).render(last)["color"]
    for frame in range(warmup + frames):
        out = {}
        for p, r in renderers.items():
            out[p] = r.render(frame)["color"]
            if frame >= warmup:
                st = r.stats[-1]
                times[p].append(st.total_ms)
                for name, ms in st.passes.items():
                    per_pass[p].setdefault(name, []).append(ms)
        if frame >= warmup:
            errs.append((metrics.relmse(out["half"], out["full"]), metrics.psnr(out["half"], out["full"]),
                         float(np.max(np.abs(out["half"] - out["full"])))))
        if frame == last:
            ref_errs = [metrics.relmse(out["full"], ref), metrics.relmse(out["half"], ref)]
    for r in renderers.values():
        r.release()
    med = {p: statistics.median(t) for p, t in times.items()}
    return {
        "denoise": denoise, "frames": frames,
        "ms_full": med["full"], "ms_half": med["half"], "speedup_half": med["full"] / med["half"],
        "pass_ms_full": {k: statistics.median(v) for k, v in per_pass["full"].items()},
        "pass_ms_half": {k: statistics.median(v) for k, v in per_pass["half"].items()},
        "relmse_half_vs_full": statistics.median(e[0] for e in errs),
        "psnr_half_vs_full": statistics.median(e[1] for e in errs),
        "maxabs_half_vs_full": max(e[2] for e in errs),
        "relmse_full_vs_ref": ref_errs[0], "relmse_half_vs_ref": ref_errs[1], "ref_spp": ref_spp,
    }


def markdown(rows: list[dict], meta: dict) -> str:
    lines = [f"Precision benchmark: {meta['scene']} at {meta['size']}, {meta['renderer']}, "
             f"median of {rows[0]['frames']} frames.", "",
             "| denoise | ms/frame f32 | ms/frame f16 | f32/f16 | relMSE f16 vs f32 | PSNR f16 vs f32 (dB) "
             "| max abs diff | relMSE f32 vs ref | relMSE f16 vs ref |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['denoise']} | {r['ms_full']:.2f} | {r['ms_half']:.2f} | {r['speedup_half']:.3f} | "
                     f"{r['relmse_half_vs_full']:.3g} | {r['psnr_half_vs_full']:.1f} | {r['maxabs_half_vs_full']:.3g} | "
                     f"{r['relmse_full_vs_ref']:.4g} | {r['relmse_half_vs_ref']:.4g} |")
    lines += ["", "Per pass (median ms, f32 / f16):", ""]
    for r in rows:
        parts = [f"{k} {r['pass_ms_full'][k]:.2f} / {r['pass_ms_half'].get(k, float('nan')):.2f}"
                 for k in r["pass_ms_full"]]
        lines.append(f"- {r['denoise']}: " + ", ".join(parts))
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default=str(ROOT / "scenes" / "cornell.toml"))
    ap.add_argument("--size", type=image_size, default="320x180")
    ap.add_argument("--frames", type=int, default=21, help="timed frames (>= 21 for a claim)")
    ap.add_argument("--denoise", nargs="+", default=["none", "svgf"])
    ap.add_argument("--ref-spp", type=int, default=256)
    ap.add_argument("--out", default=str(ROOT / "out" / "bench_precision"))
    args = ap.parse_args(argv)
    try:
        scene = mgl_gi.load_scene(args.scene)
        ctx = create_context()
    except mgl_gi.MglGiError as e:
        print(f"bench_precision: {e}", file=sys.stderr)
        return 2
    info = context_info(ctx)
    meta = {"scene": args.scene, "size": f"{args.size[0]}x{args.size[1]}", "renderer": info.get("GL_RENDERER", "?")}
    rows = [bench(scene, args.size, args.frames, d, args.ref_spp, ctx) for d in args.denoise]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=2))
    md = markdown(rows, meta)
    (out / "results.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Milliseconds per pass of the reconstruction, like the paper's Table II.

Renders paper_room's camera path (consecutive frames, so the temporal passes reuse history
as they would interactively) at each size, after a few warm-up frames that compile the
shaders, and reports the median of each pass over the timed frames. On a GPU the pipeline
times passes with GL timer queries; on llvmpipe with glFinish around each pass (see
mgl_gi/gl/timing.py). Ratios (filters / path trace) come from the same run.

    PYTHONPATH=. python tools/bench_reconstruction.py                  # 320x180 and 1280x720, 21 runs
    PYTHONPATH=. python tools/bench_reconstruction.py --sizes 320x180 --runs 31
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import mgl_gi  # noqa: E402
from mgl_gi.options import image_sizes  # noqa: E402
from mgl_gi.passes.ssao import Ssao  # noqa: E402
from mgl_gi.passes.ssdo import Ssdo  # noqa: E402

FILTERS = ("rnlm_temporal", "rnlm_spatial", "ssao", "ssdo")
TABLE_II = {"Spatio-temporal filter (matte & glossy)": ("rnlm_temporal", "rnlm_spatial"),
            "SSAO (matte surfaces)": ("ssao",), "SSDO (glossy surfaces)": ("ssdo",)}
CONFIGS = {"default": None,   # SSAO and SSDO are options, off by default
           "all_stages": {"ssao": Ssao.Params(enabled=True), "ssdo": Ssdo.Params(enabled=True)}}
PAPER_MS = {"Spatio-temporal filter (matte & glossy)": 45.0, "SSAO (matte surfaces)": 5.0, "SSDO (glossy surfaces)": 15.0}


def bench(scene, width, height, runs, warmup, ctx, params=None):
    r = mgl_gi.Renderer(scene, width=width, height=height, spp=1, denoise="rnlm", ctx=ctx, pass_params=params)
    for f in range(warmup):
        r.render(f, aovs=())
    r.stats.clear()
    for f in range(warmup, warmup + runs):
        r.render(f, aovs=())
    names = r.pipeline.pass_names
    med = {n: float(np.median([s.passes.get(n, 0.0) for s in r.stats])) for n in names}
    total = float(np.median([s.total_ms for s in r.stats]))
    wall = float(np.median([s.wall_ms for s in r.stats]))
    method = r.pipeline.timer.method
    r.release()
    return {"size": [width, height], "runs": runs, "passes": med, "total_ms": total, "wall_ms": wall,
            "timing": method}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default=str(ROOT / "scenes" / "paper_room.toml"))
    ap.add_argument("--sizes", type=image_sizes, default="320x180,1280x720")
    ap.add_argument("--runs", type=int, default=21, help="timed frames per size (>= 21 for a claim)")
    ap.add_argument("--runs-large", type=int, default=None, help="timed frames at sizes over 640 px wide")
    ap.add_argument("--warmup", type=int, default=3)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    scene = mgl_gi.load_scene(args.scene)
    ctx = mgl_gi.Renderer(scene, width=8, height=8, denoise="none").ctx
    print(f"{Path(args.scene).name} on {ctx.info['GL_RENDERER']}")
    results = []
    for w, h in args.sizes:
        runs = args.runs_large if (args.runs_large and w > 640) else args.runs
        for config, params in CONFIGS.items():
            res = bench(scene, w, h, runs, args.warmup, ctx, params)
            res["config"] = config
            results.append(res)
            p = res["passes"]
            filt = sum(p.get(n, 0.0) for n in FILTERS)
            print(f"\n{w}x{h}, {config}: median of {runs} frames (timing: {res['timing']})")
            print("| pass | ms |\n|---|---|")
            for n, ms in p.items():
                print(f"| {n} | {ms:.2f} |")
            print(f"| total (sum of passes) | {res['total_ms']:.2f} |")
            print(f"filters ({' + '.join(n for n in FILTERS if n in p)}): {filt:.2f} ms = "
                  f"{filt / max(p.get('pathtrace', 1e-9), 1e-9):.2f} x the path trace ({p.get('pathtrace', 0.0):.2f} ms)")
            print("Table II grouping: " + "; ".join(
                f"{k}: {sum(p.get(n, 0.0) for n in v):.2f} ms (paper ~{PAPER_MS[k]:.0f})" for k, v in TABLE_II.items()))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"renderer": ctx.info["GL_RENDERER"], "results": results}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

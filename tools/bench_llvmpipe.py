#!/usr/bin/env python
"""Which of llvmpipe's knobs matter for mgl_gi's frames: threads, SIMD width, entry point, workgroup.

    PYTHONPATH=. python tools/bench_llvmpipe.py [--scene scenes/paper_room.toml] [--size 320x180]
        [--denoise rnlm] [--frames 21] [--json out/bench_llvmpipe.json]

Each configuration is a worker process (tools/bench_frame.py's) with its own environment,
rendering the same frames as the others, interleaved frame by frame; the table gives the
median ms per pass and per frame and the ratio to the default configuration:
  default            what mgl_gi does on llvmpipe (the fragment entry, LP_NUM_THREADS unset:
                     one rasterizer thread per core)
  LP_NUM_THREADS=N   llvmpipe's rasterizer/shader threads (1, and twice the cores)
  LP_NATIVE_VECTOR_WIDTH=128   SSE-width SIMD instead of the AVX2 256 bits
  compute, local L   MGL_GI_ENTRY=compute with L x L workgroups (MGL_GI_LOCAL_SIZE)
llvmpipe's fragment path has no runtime tile-size knob (64 x 64 tiles are compiled in), so the
fragment entry's one knob is the thread count.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))

from bench_frame import Side, measure  # noqa: E402

CONFIGS = {
    "default": {},
    "LP_NUM_THREADS=1": {"LP_NUM_THREADS": "1"},
    "LP_NUM_THREADS=2x cores": {"LP_NUM_THREADS": str(2 * (os.cpu_count() or 1))},
    "LP_NATIVE_VECTOR_WIDTH=128": {"LP_NATIVE_VECTOR_WIDTH": "128"},
    "compute, local 4": {"MGL_GI_ENTRY": "compute", "MGL_GI_LOCAL_SIZE": "4"},
    "compute, local 8": {"MGL_GI_ENTRY": "compute", "MGL_GI_LOCAL_SIZE": "8"},
    "compute, local 16": {"MGL_GI_ENTRY": "compute", "MGL_GI_LOCAL_SIZE": "16"},
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default=str(ROOT / "scenes" / "paper_room.toml"))
    ap.add_argument("--size", default="320x180")
    ap.add_argument("--denoise", default="rnlm")
    ap.add_argument("--frames", type=int, default=21)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--configs", nargs="+", default=list(CONFIGS), help="a subset of the configurations")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    size = tuple(int(v) for v in args.size.lower().split("x"))
    unknown = [c for c in args.configs if c not in CONFIGS]
    if unknown:
        ap.error(f"unknown --configs {unknown} (choose from {list(CONFIGS)})")
    sides = [Side(name, ROOT, env=CONFIGS[name]) for name in args.configs]
    try:
        result = measure(sides, str(Path(args.scene).resolve()), size, args.denoise, args.frames, args.warmup)
    finally:
        for s in sides:
            s.close()
    base = result[args.configs[0]]
    passes = list(base["passes"])
    print(f"{Path(args.scene).stem}, denoise={args.denoise}, {size[0]}x{size[1]}, medians of {args.frames} frames, "
          f"configurations interleaved frame by frame; ratio = ms / ms of {args.configs[0]}\n")
    print("| configuration | " + " | ".join(passes) + " | frame | ratio |")
    print("|---" * (len(passes) + 3) + "|")
    for name, r in result.items():
        cells = [f"{r['passes'].get(p, float('nan')):.1f}" for p in passes]
        print(f"| {name} | " + " | ".join(cells) + f" | {r['frame']:.1f} | {r['frame'] / base['frame']:.2f} |")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"size": size, "denoise": args.denoise, "results": result}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

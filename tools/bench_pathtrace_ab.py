"""Path-trace pass time of this checkout against another (e.g. a worktree of main), interleaved.

    git worktree add /tmp/main_base main
    python tools/bench_pathtrace_ab.py --baseline /tmp/main_base [--scenes scenes/paper_room.toml ...]
        [--size 320x180] [--frames 8] [--rounds 7] [--bounces 4]

Each round runs one short process per checkout in turn (A, B, A, B, ...: the load of a shared
machine hits both alike), each importing mgl_gi from its own checkout, rendering --frames
frames of the scene's camera path at 1 spp after one warm-up frame (shader compilation), and
reporting the median milliseconds of the `pathtrace` pass (Pipeline timings: GPU timer queries,
or glFinish-bracketed CPU time on llvmpipe). Prints per scene the median of each side and the
median of the per-round ratios (this checkout / baseline); --light-selection times this
checkout once per strategy in the same rounds.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def worker(args) -> int:
    sys.path.insert(0, args.root)
    import mgl_gi
    scene = mgl_gi.load_scene(args.scene)
    w, h = map(int, args.size.lower().split("x"))
    kw = {}
    if args.light_selection:               # this checkout only: the baseline may not have the parameter
        from mgl_gi.passes.pathtrace import Pathtrace
        kw["pass_params"] = {"pathtrace": Pathtrace.Params(light_selection=args.light_selection[0])}
    r = mgl_gi.Renderer(scene, width=w, height=h, spp=1, bounces=args.bounces, denoise="none", **kw)
    r.pipeline.render_frame(0)
    ms = [r.pipeline.render_frame(f).passes["pathtrace"] for f in range(1, args.frames + 1)]
    r.release()
    print(json.dumps({"root": str(Path(mgl_gi.__file__).resolve().parent.parent), "ms": ms}))
    return 0


def run_side(root: str, scene: str, args, light_selection: str | None = None) -> float:
    env = dict(os.environ, PYTHONPATH=root)
    extra = ["--light-selection", light_selection] if light_selection else []
    out = subprocess.run([sys.executable, __file__, "--worker", "--root", root, "--scene", scene,
                          "--size", args.size, "--frames", str(args.frames), "--bounces", str(args.bounces)] + extra,
                         env=env, capture_output=True, text=True, check=True, cwd=root)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    if Path(res["root"]) != Path(root).resolve():
        raise SystemExit(f"the worker imported mgl_gi from {res['root']}, not {root}")
    return float(np.median(res["ms"]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--baseline", help="the other checkout's root (required unless --worker)")
    ap.add_argument("--scenes", nargs="+", default=["scenes/paper_room.toml", "scenes/cornell_sphere_light.toml",
                                                    "scenes/cornell.toml"])
    ap.add_argument("--size", default="320x180")
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--bounces", type=int, default=4)
    ap.add_argument("--light-selection", nargs="+", default=None,
                    help="this checkout's strategies to time (each against the baseline); default its auto")
    ap.add_argument("--json", help="write the figures as JSON")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--root", help=argparse.SUPPRESS)
    ap.add_argument("--scene", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        return worker(args)
    if not args.baseline:
        ap.error("--baseline is required")
    here, base = str(ROOT), str(Path(args.baseline).resolve())
    results = []
    print(f"path-trace pass, {args.size}, {args.bounces} bounces, 1 spp, median of {args.frames} frames per run, "
          f"{args.rounds} interleaved rounds")
    modes = args.light_selection or [None]
    print(f"{'scene':<36}{'selection':>11}{'this ms':>10}{'baseline ms':>13}{'ratio':>8}{'ratio range':>16}")
    for scene in args.scenes:
        sc = str(Path(scene).resolve())
        if not Path(sc).is_file():
            raise SystemExit(f"{scene}: not found")
        mine = {m: [] for m in modes}
        theirs = []
        for k in range(args.rounds):
            sides = [(base, None, theirs)] + [(here, m, mine[m]) for m in modes]
            for root, mode, acc in (sides if k % 2 == 0 else sides[::-1]):
                acc.append(run_side(root, sc, args, mode))
        for mode in modes:
            ratios = np.array(mine[mode]) / np.array(theirs)
            row = {"scene": scene, "light_selection": mode or "auto", "ms": float(np.median(mine[mode])),
                   "baseline_ms": float(np.median(theirs)), "ratio": float(np.median(ratios)),
                   "ratio_min": float(ratios.min()), "ratio_max": float(ratios.max())}
            results.append(row)
            print(f"{scene:<36}{row['light_selection']:>11}{row['ms']:>10.2f}{row['baseline_ms']:>13.2f}"
                  f"{row['ratio']:>8.3f}{row['ratio_min']:>8.3f}-{row['ratio_max']:.3f}")
    if args.json:
        Path(args.json).write_text(json.dumps({"size": args.size, "rounds": args.rounds, "rows": results}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

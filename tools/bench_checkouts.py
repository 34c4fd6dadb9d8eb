"""Frame time of two checkouts of mgl_gi side by side (e.g. this branch against main, to see
what a change costs), in alternating rounds so that the machine's load hits both alike.

Each round runs, for each checkout in turn, a fresh Python process that imports mgl_gi from
that checkout, renders `--frames` frames of each scene after 2 warm-up frames and prints the
median GL-timed milliseconds per frame (the sum of the passes) and per pass. Reports the
median over rounds per checkout and the ratio B / A, per scene.

    git worktree add /tmp/main_wt main
    python tools/bench_checkouts.py /tmp/main_wt . --scenes paper_room mesh_cornell --size 160x90
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

CHILD = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
import numpy as np, mgl_gi
assert mgl_gi.__file__.startswith(sys.argv[1]), (mgl_gi.__file__, sys.argv[1])
from mgl_gi.options import resolve_scene
w, h = (int(x) for x in sys.argv[3].split("x"))
frames, denoise = int(sys.argv[4]), sys.argv[5]
out = {}
for name in sys.argv[2].split(","):
    scene = mgl_gi.load_scene(resolve_scene(name, "paper_room")).with_render(width=w, height=h, spp=1)
    r = mgl_gi.Renderer(scene, denoise=denoise)
    for f in range(frames + 2):
        r.render(f, aovs=())
    stats = r.stats[2:]
    out[name] = {"total": float(np.median([s.total_ms for s in stats])),
                 "passes": {k: float(np.median([s.passes[k] for s in stats])) for k in stats[0].passes}}
    r.release()
print(json.dumps(out))
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("a", help="checkout A (the baseline)")
    ap.add_argument("b", help="checkout B")
    ap.add_argument("--scenes", nargs="+", default=["paper_room", "mesh_cornell"])
    ap.add_argument("--size", default="160x90")
    ap.add_argument("--frames", type=int, default=21)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--denoise", default="none")
    args = ap.parse_args()
    for side in (args.a, args.b):
        if not (Path(side) / "mgl_gi" / "__init__.py").is_file():
            print(f"{side}: not a checkout of mgl_gi (no mgl_gi/__init__.py)", file=sys.stderr)
            return 2
    runs = {"a": [], "b": []}
    for r in range(args.rounds):
        for side in (("a", "b") if r % 2 == 0 else ("b", "a")):
            path = str(Path(getattr(args, side)).resolve())
            res = subprocess.run([sys.executable, "-c", CHILD, path, ",".join(args.scenes), args.size,
                                  str(args.frames), args.denoise], capture_output=True, text=True)
            if res.returncode != 0:
                print(res.stderr, file=sys.stderr)
                return 1
            runs[side].append(json.loads(res.stdout.strip().splitlines()[-1]))
    print(f"{args.size}, 1 spp, denoise {args.denoise}, medians of {args.frames} frames, {args.rounds} rounds "
          f"alternating; A = {args.a}, B = {args.b}")
    print("| scene | pass | A ms | B ms | B / A |")
    print("|---|---|---:|---:|---:|")
    for name in args.scenes:
        for key in ["total"] + list(runs["a"][0][name]["passes"]):
            def med(side):
                vals = [run[name]["total"] if key == "total" else run[name]["passes"].get(key, np.nan)
                        for run in runs[side]]
                return float(np.median(vals))
            a, b = med("a"), med("b")
            print(f"| {name} | {key} | {a:.2f} | {b:.2f} | {b / a:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

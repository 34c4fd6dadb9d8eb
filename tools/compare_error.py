#!/usr/bin/env python
"""Error against references, this checkout beside an earlier one, in one run.

    PYTHONPATH=. python tools/compare_error.py [--baseline /tmp/base_checkout]
        [--scene scenes/paper_room.toml scenes/moving_object.toml] [--size 160x90] [--frames 16]
        [--denoise rnlm] [--orbit 20] [--path-speed 1] [--seeds 1] [--ref-spp 1024] [--cache .cache/sweep]
        [--out out/compare_error]
        [--set ssao.enabled=true ...] [--baseline-set ssao.enabled=true ...]

Both checkouts render the same camera paths (tools/sweep.py's: the scene's own keys, or a
20-degree orbit for a scene without them) at 1 spp with the same denoiser, each in a process
of its own with its own mgl_gi on PYTHONPATH, frames 0..N-1 in order as `mgl_gi.Renderer`
gives them (no warm-up: the sweep's protocol). Every frame is compared with the same
box-filtered reference (tools/sweep.py's `reference_job`: its cache, rendered by this
checkout where missing), and the means over the frames are reported per scene and side:
relMSE and FLIP, the sweep's metrics, printed and written to --out/results.json. Timing is
tools/bench_frame.py's job, not this one's. --set PASS.PARAM=VALUE changes a pass parameter of
this checkout's side, --baseline-set of the baseline's (bench_frame's syntax); without
--baseline the baseline is this checkout: an option on against off on the same frames.
--seeds N renders each side with seeds 0..N-1 and reports the mean over them and its standard
error: one seed's 16 frames move relMSE by a few percent (cornell_sphere_light, blue-noise
sampler against independent: +3.9% on the default seed, -0.3% over 4 seeds).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

import sweep  # noqa: E402  (the camera paths and the references)
import bench_frame  # noqa: E402  (--set's syntax)

# Runs in a child process whose PYTHONPATH is one checkout (its mgl_gi) and this tools folder
# (sweep.load_path_scene: the same camera path for both).
WORKER = r"""
import json, sys
import numpy as np
spec, out = json.loads(sys.argv[1]), sys.argv[2]
sys.path.insert(1, spec.pop("tools"))
import mgl_gi, sweep
assert mgl_gi.__file__.startswith(spec["checkout"]), (mgl_gi.__file__, spec["checkout"])
w, h = spec["size"]
runs = []
for seed in spec.get("seeds") or [None]:       # None: the renderer's default seed
    r = mgl_gi.Renderer(sweep.load_path_scene(spec), width=w, height=h, spp=1, seed=seed,
                        **sweep.renderer_arguments({"denoise": spec["denoise"], "pass_params": spec.get("pass_params")}))
    runs.append(np.stack([r.render(f, aovs=())["color"][..., :3] for f in range(spec["frames"])]).astype(np.float32))
    r.release()
np.save(out, np.stack(runs))
"""


def render_side(checkout: Path, spec: dict, out: Path, pass_params: dict | None = None) -> np.ndarray:
    """Frames 0..N-1 of `spec` rendered by `checkout`'s mgl_gi, once per seed of spec["seeds"]
    (S x N x H x W x 3; S = 1 and the renderer's default seed without it), with `pass_params`
    ({pass: {param: value}}) where given."""
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    child = {**spec, "tools": str(ROOT / "tools"), "checkout": str(checkout), "pass_params": pass_params}
    # cwd: `python -c` puts the working folder first on sys.path, which must be the checkout
    proc = subprocess.run([sys.executable, "-c", WORKER, json.dumps(child), str(out)], env=env, cwd=checkout,
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(f"compare_error: {checkout} failed:\n{proc.stderr[-2000:]}")
    return np.load(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--baseline", type=Path, default=ROOT, help="a checkout of earlier code (git worktree); default: this one")
    ap.add_argument("--scene", nargs="+", default=[str(ROOT / "scenes" / n) for n in sweep.DEFAULT_SCENES])
    ap.add_argument("--size", type=sweep._size, default=(160, 90))
    ap.add_argument("--frames", type=int, default=16)
    ap.add_argument("--denoise", default="rnlm")
    ap.add_argument("--orbit", type=float, default=20.0,
                    help="degrees of the orbit over the frames, for a scene without camera keys (a fast camera: 90)")
    ap.add_argument("--path-speed", type=float, default=1.0,
                    help="the scene's camera keys this many times faster (a fast camera: 4)")
    ap.add_argument("--seeds", type=int, default=1,
                    help="render each side with seeds 0..N-1 and report the mean over them with its standard "
                         "error (one seed's 16 frames move relMSE by a few percent between seeds; default 1: "
                         "the renderer's default seed)")
    ap.add_argument("--ref-spp", type=int, default=1024)
    ap.add_argument("--cache", default=str(ROOT / ".cache" / "sweep"))
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "compare_error", help="results.json goes here")
    ap.add_argument("--set", type=bench_frame._set, action="append", default=[], metavar="PASS.PARAM=VALUE",
                    help="a pass parameter of this checkout's side")
    ap.add_argument("--baseline-set", type=bench_frame._set, action="append", default=[], metavar="PASS.PARAM=VALUE",
                    help="a pass parameter of the baseline's side")
    args = ap.parse_args(argv)
    from mgl_gi import metrics
    sides = {"this": (ROOT, bench_frame._params(args.set)),
             "baseline": (args.baseline.resolve(), bench_frame._params(args.baseline_set))}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for scene in args.scene:
            spec = {"scene": str(Path(scene).resolve()), "size": list(args.size), "frames": args.frames,
                    "orbit": args.orbit, "bounces": None, "reference": "box", "denoise": args.denoise,
                    "path_speed": args.path_speed, "seeds": sweep.seed_list(args.seeds)}
            refs = [np.load(sweep.reference_job(spec, f, args.ref_spp, args.cache)["path"])[..., :3]
                    for f in range(args.frames)]
            for side, (checkout, params) in sides.items():
                runs = render_side(checkout, spec, Path(tmp) / f"{side}.npy", params)
                # per seed: the mean over the frames
                rel = [float(np.mean([metrics.relmse(i, r) for i, r in zip(imgs, refs)])) for imgs in runs]
                flip = [float(np.mean([metrics.flip(i, r) for i, r in zip(imgs, refs)])) for imgs in runs]
                row = {"scene": Path(scene).stem, "side": side, "relmse": float(np.mean(rel)), "flip": float(np.mean(flip))}
                text = f"{row['scene']:<16} {side:<9} relMSE {row['relmse']:.5f}  FLIP {row['flip']:.4f}"
                if len(runs) > 1:
                    row.update(seeds=len(runs), relmse_se=float(np.std(rel, ddof=1) / np.sqrt(len(rel))),
                               flip_se=float(np.std(flip, ddof=1) / np.sqrt(len(flip))), relmse_seeds=rel, flip_seeds=flip)
                    text = (f"{row['scene']:<16} {side:<9} relMSE {row['relmse']:.5f} +- {row['relmse_se']:.5f}  "
                            f"FLIP {row['flip']:.4f} +- {row['flip_se']:.4f}  ({len(runs)} seeds)")
                rows.append(row)
                print(text, flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(json.dumps({"denoise": args.denoise, "size": list(args.size), "frames": args.frames,
                                          "orbit": args.orbit, "path_speed": args.path_speed, "seeds": args.seeds,
                                          "ref_spp": args.ref_spp, "baseline": str(args.baseline),
                                          "set": bench_frame._params(args.set), "baseline_set": bench_frame._params(args.baseline_set),
                                          "rows": rows},
                                         indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

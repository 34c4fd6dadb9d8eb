"""Frame time of the viewer's window against the headless renderer, same scene, same size.

    PYTHONPATH=. python tools/bench_viewer.py [SCENE] --width 320 --height 180 --frames 25 --rounds 3

Each round runs both, one after the other, in fresh processes (the order alternates, so a
change in the machine's load between rounds hits both sides alike):
  headless  Pipeline.render_frame on a standalone EGL context (the renderer's frame: every pass,
            ending in glFinish; no read-back), frames 0..N-1 of the scene's camera path;
  viewer    `python -m mgl_gi.viewer --frames N`: the whole loop per frame (events, the same
            render_frame, the blit to the window, swap), frame to frame.
The first `--warmup` frames of each run (shader compilation, first allocations) are dropped;
the medians are over the rest of all rounds (>= 21 frames each side by default), and the
ratio is also given as the median of the rounds' own ratios (paired, robust to a machine
shared with other work). The
viewer's own render_frame time is reported too: it shows whether the passes run slower in
the window's context, apart from what the window adds (blit + swap).

Without a display the script re-runs itself under xvfb-run when that is installed.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def child_headless(args) -> None:
    """Times the headless pipeline; prints one JSON object."""
    sys.path.insert(0, str(ROOT))
    from mgl_gi.pipeline import Renderer
    from mgl_gi.scene import load_scene
    kw = {"spp": args.spp, "bounces": args.bounces} if args.spp else {"bounces": args.bounces}
    r = Renderer(load_scene(args.scene), width=args.width, height=args.height, denoise=args.denoise, **kw)
    frames = []
    for f in range(args.frames):
        t0 = time.perf_counter()
        st = r.pipeline.render_frame(f)
        frames.append({"frame": f, "ms": (time.perf_counter() - t0) * 1e3, "passes": st.passes})
    print(json.dumps({"device": r.ctx.info.get("GL_RENDERER", "?"), "passes": r.pipeline.pass_names,
                      "frames": frames}))


def run_headless(args) -> dict:
    cmd = [sys.executable, __file__, args.scene, "--child", "headless", "--width", str(args.width),
           "--height", str(args.height), "--frames", str(args.frames), "--bounces", str(args.bounces),
           "--denoise", args.denoise] + (["--spp", str(args.spp)] if args.spp else [])
    out = subprocess.run(cmd, env=_env(), capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def run_viewer(args) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        stats = Path(tmp) / "stats.json"
        cmd = [sys.executable, "-m", "mgl_gi.viewer", args.scene, "--width", str(args.width),
               "--height", str(args.height), "--frames", str(args.frames), "--bounces", str(args.bounces),
               "--denoise", args.denoise, "--stats-json", str(stats), "--quiet", "--scale", "1"]
        cmd += ["--spp", str(args.spp)] if args.spp else []
        r = subprocess.run(cmd, env=_env(), capture_output=True, text=True, cwd=ROOT)
        if r.returncode != 0:
            sys.exit(f"bench_viewer: the viewer failed: {r.stderr.strip()}")
        return json.loads(stats.read_text())


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("scene", nargs="?", default=str(ROOT / "scenes" / "cornell.toml"))
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=180)
    p.add_argument("--frames", type=int, default=8, help="frames per run (default 8)")
    p.add_argument("--warmup", type=int, default=3, help="frames dropped at the start of each run")
    p.add_argument("--rounds", type=int, default=7, help="headless/viewer pairs (default 7)")
    p.add_argument("--bounces", type=int, default=4)
    p.add_argument("--spp", type=int)
    p.add_argument("--denoise", default="none")
    p.add_argument("--json", type=Path, help="also write the numbers here")
    p.add_argument("--child", choices=["headless"], help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child == "headless":
        child_headless(args)
        return 0
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        xvfb = shutil.which("xvfb-run")
        if xvfb is None:
            sys.exit('bench_viewer: needs a display or Xvfb (apt-get install xvfb; xvfb-run -a python tools/bench_viewer.py)')
        screen = f"-screen 0 {max(640, args.width)}x{max(480, args.height)}x24"
        return subprocess.call([xvfb, "-a", "-s", screen, sys.executable, __file__, *(argv or sys.argv[1:])])

    headless, viewer, viewer_render, present = [], [], [], []
    pass_ms: dict[str, dict[str, list]] = {"headless": {}, "viewer": {}}
    device = "?"
    round_ratios = []
    for i in range(args.rounds):
        if i % 2 == 0:
            h = run_headless(args)
            v = run_viewer(args)
        else:
            v = run_viewer(args)
            h = run_headless(args)
        device = h["device"]
        round_ratios.append(float(np.median([f["loop_ms"] for f in v["frames"][args.warmup:]])
                                  / np.median([f["ms"] for f in h["frames"][args.warmup:]])))
        for fr in h["frames"][args.warmup:]:
            headless.append(fr["ms"])
            for k, ms in fr["passes"].items():
                pass_ms["headless"].setdefault(k, []).append(ms)
        for fr in v["frames"][args.warmup:]:
            viewer.append(fr["loop_ms"])
            viewer_render.append(fr["render_ms"])
            present.append(fr["present_ms"])
            for k, ms in fr["passes"].items():
                pass_ms["viewer"].setdefault(k, []).append(ms)
    med = {"headless_ms": float(np.median(headless)), "viewer_loop_ms": float(np.median(viewer)),
           "viewer_render_frame_ms": float(np.median(viewer_render)), "viewer_present_ms": float(np.median(present))}
    med["ratio_viewer_to_headless"] = med["viewer_loop_ms"] / med["headless_ms"]
    med["ratio_median_of_rounds"] = float(np.median(round_ratios))
    med["round_ratios"] = round_ratios
    result = {"scene": args.scene, "size": [args.width, args.height], "device": device, "bounces": args.bounces,
              "spp": args.spp, "denoise": args.denoise, "samples_per_side": len(headless), **med,
              "passes_median_ms": {side: {k: float(np.median(x)) for k, x in d.items()} for side, d in pass_ms.items()}}
    print(f"{Path(args.scene).name} {args.width}x{args.height}, {device}, {len(headless)} frames per side "
          f"({args.rounds} rounds x {args.frames - args.warmup})")
    print(f"  headless renderer  {med['headless_ms']:8.2f} ms/frame (median)")
    print(f"  viewer, whole loop {med['viewer_loop_ms']:8.2f} ms/frame  ratio {med['ratio_viewer_to_headless']:.3f}, "
          f"median of the rounds' ratios {med['ratio_median_of_rounds']:.3f} "
          f"({', '.join(f'{r:.2f}' for r in round_ratios)})")
    print(f"    of which render_frame {med['viewer_render_frame_ms']:.2f} ms, blit + swap {med['viewer_present_ms']:.2f} ms")
    for side, d in result["passes_median_ms"].items():
        print(f"  {side:8s} passes: " + ", ".join(f"{k} {v:.2f}" for k, v in d.items()))
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python
"""Per-pass cost of whole frames at two sizes, and against an earlier checkout in the same run.

    PYTHONPATH=. python tools/bench_frame.py [--scene scenes/paper_room.toml]
        [--sizes 320x180 1280x720] [--denoise rnlm svgf oidn none] [--frames 21] [--warmup 2]
        [--baseline /tmp/base_checkout] [--variants] [--json out/bench_frame.json]
        [--set ssao.enabled=true ...] [--baseline-set ssao.enabled=true ...]

For each --denoise and size, one Renderer per checkout (1 spp, the scene's bounces, the
default precision, `aovs=()`: the beauty alone, as the CLI's PNG output) renders frames
warmup .. warmup + frames - 1 of the scene's camera path,
and the table gives the median over those frames of each pass's ms (the pipeline's own
timings: CPU time between two glFinish calls on llvmpipe, GL timer queries on a GPU), of
their sum (`frame`), and the pool's bytes per pixel. Then, per pass, the cost ratio of the
largest size to the smallest beside the pixel ratio (16 for 320x180 -> 1280x720: a pass that
scales worse than its pixels has a fixed cost or a cache problem).

--baseline PATH (a `git worktree add PATH <commit>` of earlier code): that checkout renders
the same frames in its own process, interleaved with this one frame by frame (who goes first
alternates), so the machine's load hits both alike; the table adds the baseline's ms and the
speed-up (baseline / this) per pass and for the frame. --variants also times this checkout
with the prepass's generic loop instead of the scene's generated code (Prepass.Params
scene_code=False) as a third interleaved side. --set PASS.PARAM=VALUE changes a pass parameter of
this checkout's side; --baseline-set adds a side, the baseline with those parameters (e.g.
an option's cost before and after a change, in one run). Every side is its own process (one GL context
each, its own mgl_gi and glsl/ on the path, this interpreter's packages).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# A worker: renders on command, one JSON line in, one out. argv = checkout.
_WORKER = r"""
import json, sys, time
tree = sys.argv[1]
sys.path.insert(0, tree)
import mgl_gi
sys.path.insert(1, "@TOOLS@")
import sweep            # this checkout's tools: renderer_arguments (plain pass parameters -> Params)
assert mgl_gi.__file__.startswith(tree), (mgl_gi.__file__, tree)
renderers = {}
for line in sys.stdin:
    cmd = json.loads(line)
    if cmd.get("quit"):
        break
    key = json.dumps([cmd["scene"], cmd["size"], cmd["denoise"], cmd.get("pass_params")], sort_keys=True)
    r = renderers.get(key)
    if r is None:
        kw = dict(width=cmd["size"][0], height=cmd["size"][1], spp=1,
                  **sweep.renderer_arguments({"denoise": cmd["denoise"], "pass_params": cmd.get("pass_params")}))
        scene = mgl_gi.load_scene(cmd["scene"])
        try:            # the beauty alone: shared storage (a checkout from before Renderer(aovs=) has none)
            r = mgl_gi.Renderer(scene, aovs=(), **kw)
        except TypeError:
            r = mgl_gi.Renderer(scene, **kw)
        renderers[key] = r
    st = r.pipeline.render_frame(cmd["frame"])
    pool = r.pipeline.buffers
    try:                # the allocated textures' bytes (older checkouts' pools count given names)
        bpp = pool.bytes_per_pixel()[0]
    except TypeError:
        bpp = pool.bytes_per_pixel(pool.names())[0]
    except AttributeError:  # a checkout from before the pool counted its bytes: its textures' sizes
        bpp = sum(pool[n].components * {"f1": 1, "f2": 2, "f4": 4, "u4": 4, "i4": 4}[pool[n].dtype] for n in pool.names())
    print(json.dumps({"passes": st.passes, "total_ms": st.total_ms, "wall_ms": st.wall_ms,
                      "bytes_per_pixel": bpp, "buffers": len(r.pipeline.buffers.names())}), flush=True)
    if cmd.get("last"):
        r.release()
        del renderers[key]
""".replace("@TOOLS@", str(ROOT / "tools"))


class Side:
    """One checkout's worker process (in the checkout's folder, without PYTHONPATH: its own
    mgl_gi), a JSON command a line in and a JSON result a line out. `worker` and `argv` are
    the worker's source and arguments after the checkout (tools/bench_pathtrace.py's own)."""

    def __init__(self, name: str, tree: Path, pass_params: dict | None = None, env: dict | None = None,
                 worker: str = _WORKER, argv: tuple[str, ...] = (), tool: str = "bench_frame"):
        self.name, self.tree, self.pass_params, self.tool = name, tree, pass_params, tool
        env = {**os.environ, **(env or {})}
        env.pop("PYTHONPATH", None)
        self.proc = subprocess.Popen([sys.executable, "-c", worker, *argv, str(tree)], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True, env=env, cwd=str(tree))

    def request(self, cmd: dict) -> dict:
        """Sends one command (with this side's pass parameters), returns the worker's answer."""
        self.proc.stdin.write(json.dumps({**cmd, "pass_params": self.pass_params}) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise SystemExit(f"{self.tool}: the {self.name} worker ({self.tree}) stopped (see its error above)")
        return json.loads(line)

    def render(self, scene: str, size, denoise: str, frame: int, last: bool) -> dict:
        return self.request({"scene": scene, "size": list(size), "denoise": denoise, "frame": frame, "last": last})

    def close(self, timeout: float = 120):
        try:
            self.proc.stdin.write(json.dumps({"quit": True}) + "\n")
            self.proc.stdin.close()
        except (BrokenPipeError, ValueError):
            pass
        self.proc.wait(timeout=timeout)


def _sizes(texts):
    # Not mgl_gi.options.image_sizes: this parent process never imports mgl_gi (each side's
    # worker runs its own checkout's); a ValueError becomes main's one-line usage error.
    out = []
    for t in texts:
        w, h = (int(v) for v in t.lower().split("x"))
        out.append((w, h))
    return out


def _set(text: str) -> tuple[str, str, object]:
    """'pass.param=value' -> (pass, param, value); the value as JSON where it parses (numbers, true)."""
    key, eq, value = text.partition("=")
    name, dot, param = key.partition(".")
    if not (eq and dot and name and param):
        raise argparse.ArgumentTypeError(f"expected pass.param=value, got {text!r}")
    try:
        value = json.loads(value)
    except json.JSONDecodeError:
        pass
    return name, param, value


def _params(sets) -> dict | None:
    out: dict = {}
    for name, param, value in sets:
        out.setdefault(name, {})[param] = value
    return out or None


def measure(sides: list[Side], scene: str, size, denoise: str, frames: int, warmup: int) -> dict:
    """{side: {"passes": {pass: median ms}, "frame": median ms, "bytes_per_pixel": n, ...}}, interleaved."""
    runs = {s.name: [] for s in sides}
    total = warmup + frames
    for f in range(total):
        order = sides if f % 2 == 0 else sides[::-1]
        for s in order:
            out = s.render(scene, size, denoise, f, last=f == total - 1)
            if f >= warmup:
                runs[s.name].append(out)
    result = {}
    for name, rs in runs.items():
        passes = list(dict.fromkeys(k for r in rs for k in r["passes"]))
        result[name] = {"passes": {p: statistics.median(r["passes"].get(p, 0.0) for r in rs) for p in passes},
                        "frame": statistics.median(r["total_ms"] for r in rs),
                        "wall": statistics.median(r["wall_ms"] for r in rs),
                        "bytes_per_pixel": rs[-1]["bytes_per_pixel"], "buffers": rs[-1]["buffers"]}
    return result


def markdown(args, results: dict, sides: list[str]) -> str:
    lines = []
    sizes = [f"{w}x{h}" for w, h in args.sizes]
    small, large = sizes[0], sizes[-1]
    pixel_ratio = (args.sizes[-1][0] * args.sizes[-1][1]) / (args.sizes[0][0] * args.sizes[0][1])
    this = sides[0]
    for d in args.denoise:
        passes = list(dict.fromkeys(p for s in sizes for side in sides for p in results[d][s][side]["passes"]))
        lines += [f"### denoise={d}", ""]
        head = "| size | side | " + " | ".join(passes) + " | frame | B/px | buffers |"
        lines += [head, "|---" * (len(passes) + 5) + "|"]
        for s in sizes:
            for side in sides:
                r = results[d][s][side]
                cells = [f"{r['passes'][p]:.1f}" if p in r["passes"] else "-" for p in passes]
                lines.append(f"| {s} | {side} | " + " | ".join(cells) +
                             f" | {r['frame']:.1f} | {r['bytes_per_pixel']} | {r['buffers']} |")
            for side in sides[1:]:
                a, b = results[d][s][side], results[d][s][this]
                cells = [f"{a['passes'][p] / b['passes'][p]:.2f}x" if p in a["passes"] and p in b["passes"]
                         and b["passes"][p] > 0 else "-" for p in passes]
                lines.append(f"| {s} | speed-up vs {side} | " + " | ".join(cells) +
                             f" | **{a['frame'] / b['frame']:.2f}x** | {a['bytes_per_pixel'] / b['bytes_per_pixel']:.2f}x | |")
        if len(sizes) > 1:
            for side in sides:
                a, b = results[d][large][side], results[d][small][side]
                cells = [f"{a['passes'][p] / b['passes'][p]:.1f}" if p in a["passes"] and p in b["passes"]
                         and b["passes"][p] > 0 else "-" for p in passes]
                lines.append(f"| {small} -> {large} (pixels {pixel_ratio:.0f}x) | {side} | " + " | ".join(cells) +
                             f" | {a['frame'] / b['frame']:.1f} | | |")
        lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default=str(ROOT / "scenes" / "paper_room.toml"))
    ap.add_argument("--sizes", nargs="+", default=["320x180", "1280x720"])
    ap.add_argument("--denoise", nargs="+", default=["rnlm"])
    ap.add_argument("--frames", type=int, default=21)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--baseline", type=Path, help="an earlier checkout, rendered interleaved in the same run")
    ap.add_argument("--variants", action="store_true", help="also this checkout with the prepass's generic loop")
    ap.add_argument("--set", type=_set, action="append", default=[], metavar="PASS.PARAM=VALUE",
                    help="a pass parameter of this checkout's side")
    ap.add_argument("--baseline-set", type=_set, action="append", default=[], metavar="PASS.PARAM=VALUE",
                    help="adds a side: the baseline with these pass parameters")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    if args.baseline_set and not args.baseline:
        ap.error("--baseline-set needs --baseline")
    try:
        args.sizes = _sizes(args.sizes)
    except ValueError:
        ap.error("--sizes take WIDTHxHEIGHT")
    if args.frames < 1 or args.warmup < 0:
        ap.error("--frames must be positive, --warmup not negative")
    scene = str(Path(args.scene).resolve())
    sides = [Side("this", ROOT, _params(args.set))]
    if args.baseline:
        if not (args.baseline / "mgl_gi").is_dir():
            ap.error(f"--baseline {args.baseline}: not a checkout of mgl_gi")
        sides.append(Side("baseline", args.baseline.resolve()))
        if args.baseline_set:
            sides.append(Side("baseline+set", args.baseline.resolve(), _params(args.baseline_set)))
    if args.variants:
        sides.append(Side("generic prepass", ROOT, {"prepass": {"scene_code": False}}))
    results: dict = {}
    try:
        for d in args.denoise:
            results[d] = {}
            for size in args.sizes:
                results[d][f"{size[0]}x{size[1]}"] = measure(sides, scene, size, d, args.frames, args.warmup)
                print(f"bench_frame: {d} {size[0]}x{size[1]} done", file=sys.stderr)
    finally:
        for s in sides:
            s.close()
    names = [s.name for s in sides]
    md = (f"{Path(scene).stem}, medians of {args.frames} frames (after {args.warmup}), "
          f"sides interleaved frame by frame: {', '.join(names)}\n\n" + markdown(args, results, names))
    print(md)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"scene": scene, "frames": args.frames, "sides": names,
                                         "sizes": [list(s) for s in args.sizes], "results": results}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

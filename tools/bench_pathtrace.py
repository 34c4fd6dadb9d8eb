#!/usr/bin/env python
"""Path-trace throughput (issue 10's aim): mgl_gi's path-trace pass against Mitsuba 3's LLVM
backend, and against an earlier checkout, in one run.

    export DRJIT_LIBLLVM_PATH=.../libLLVM.so.19.1          # Mitsuba's llvm_ad_rgb (else: no Mitsuba side)
    git worktree add /tmp/pt_base <commit>
    PYTHONPATH=. python tools/bench_pathtrace.py [--scenes scenes/cornell.toml scenes/paper_room.toml]
        [--sizes 320x180 1280x720] [--spp 1] [--bounces 4] [--frames 21] [--warmup 2]
        [--baseline /tmp/pt_base] [--variants] [--no-mitsuba] [--out out/bench_pathtrace]

Every side is its own process (one GL context or one Mitsuba each): this checkout, --baseline
(an earlier checkout), with --variants this checkout's generic variant (Pathtrace.Params
scene_code=False), and Mitsuba 3 (`llvm_ad_rgb`; the scene converted by mgl_gi/reference.py: the
same camera, materials and lights, `path` with max_depth = bounces + 1, i.e. the same scattering
events, `spp` samples per pixel). They and the sizes take turns frame by frame (who goes first
alternates), so the load of a shared machine hits every cell alike. Per frame, mgl_gi's number
is the `pathtrace` pass's ms (the pipeline's own timing: glFinish-bracketed CPU time on
llvmpipe, timer queries on a GPU; a Renderer at `spp`, denoise none, `aovs=()`: the beauty
alone) and Mitsuba's the `mi.render` call alone (evaluated and synchronized), after --warmup
frames (shader compilation, JIT; Mesa's shader disk cache is off in the workers, so the first
frame compiles for real). Every side renders frame 0's camera, every frame. Reported: medians
over --frames, paths per second (pixels x spp / time), mgl_gi / Mitsuba, this / baseline, the
same per CPU second (the process's CPU time over the pass or the render call: all their threads'
work, steadier than wall time on a shared machine, where a side gets 1 or 2 cores as the others'
jobs come and go), and the cost ratio of the largest size to the smallest beside the pixel
ratio. Writes results.json and results.md.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))

import bench_frame  # noqa: E402  (its worker Side)

# A worker: one JSON command per line in, one result line out. argv: kind (mgl_gi or mitsuba), checkout.
_WORKER = r"""
import json, resource, sys, time
def cpu_ms():
    r = resource.getrusage(resource.RUSAGE_SELF)
    return (r.ru_utime + r.ru_stime) * 1e3
kind, tree = sys.argv[1], sys.argv[2]
sys.path.insert(0, tree)
import mgl_gi
if kind != "mitsuba":             # the pass's CPU time (every llvmpipe thread is in this process)
    from mgl_gi.passes.pathtrace import Pathtrace
    _run = Pathtrace.run
    def _timed_run(self, fc):
        fc.ctx.finish()
        c0 = cpu_ms()
        _run(self, fc)
        fc.ctx.finish()
        self.cpu_ms = cpu_ms() - c0
    Pathtrace.run = _timed_run
cache = {}
for line in sys.stdin:
    cmd = json.loads(line)
    if cmd.get("quit"):
        break
    key = json.dumps([cmd["scene"], cmd["size"], cmd["spp"], cmd["bounces"]])
    w, h = cmd["size"]
    if kind == "mitsuba":
        ms = cache.get(key)
        if ms is None:
            import drjit as dr
            from mgl_gi.reference import _mitsuba, to_mitsuba_dict
            mi = _mitsuba()
            ms = cache[key] = mi.load_dict(to_mitsuba_dict(mgl_gi.load_scene(cmd["scene"]), w, h, cmd["spp"],
                                                          cmd["bounces"], 0, 0))
        import drjit as dr
        import mitsuba as mi
        t0, c0 = time.perf_counter(), cpu_ms()
        img = mi.render(ms, seed=cmd["round"], spp=cmd["spp"])
        dr.eval(img)
        dr.sync_thread()
        out = {"ms": (time.perf_counter() - t0) * 1e3, "variant": mi.variant(), "cpu_ms": cpu_ms() - c0}
    else:
        r = cache.get(key)
        if r is None:
            kw = dict(width=w, height=h, spp=cmd["spp"], bounces=cmd["bounces"], denoise="none")
            if cmd.get("pass_params"):
                from mgl_gi.passes.pathtrace import Pathtrace
                kw["pass_params"] = {"pathtrace": Pathtrace.Params(**cmd["pass_params"])}
            scene = mgl_gi.load_scene(cmd["scene"])
            t0 = time.perf_counter()
            try:                     # the beauty alone (a checkout from before Renderer(aovs=) has none)
                r = mgl_gi.Renderer(scene, aovs=(), **kw)
            except TypeError:
                r = mgl_gi.Renderer(scene, **kw)
            st = r.pipeline.render_frame(0)
            r.first_frame_ms = (time.perf_counter() - t0) * 1e3
            r.first_pass_ms = st.passes["pathtrace"]       # its programs compiled (GLSL, then llvmpipe's JIT)
            cache[key] = r
        st = r.pipeline.render_frame(0)
        pt = next(p for p in r.pipeline.passes if p.name == "pathtrace")
        out = {"ms": st.passes["pathtrace"], "first_frame_ms": r.first_frame_ms, "first_pass_ms": r.first_pass_ms,
               "cpu_ms": pt.cpu_ms}
    if cmd.get("last"):
        r = cache.pop(key)
        if kind != "mitsuba":
            r.release()
    print(json.dumps(out), flush=True)
"""

MITSUBA_ENV = "DRJIT_LIBLLVM_PATH"


class Side(bench_frame.Side):
    """One worker process (bench_frame's, with this tool's worker): a checkout of mgl_gi (with
    pass parameters), or Mitsuba."""

    def __init__(self, name: str, kind: str, tree: Path, pass_params: dict | None = None):
        # compile times without Mesa's disk cache of earlier runs
        super().__init__(name, tree, pass_params, env={"MESA_SHADER_CACHE_DISABLE": "true"}, worker=_WORKER,
                         argv=(kind,), tool="bench_pathtrace")
        self.kind = kind

    def render(self, cmd: dict) -> dict:
        return self.request(cmd)


def measure(sides: list[Side], scene: str, sizes, spp: int, bounces: int, frames: int, warmup: int) -> dict:
    """{size: {side: {"ms": median, "paths_per_s": ..., "runs": [...]}}}: the sides and the sizes
    interleaved frame by frame (so the load of the moment hits every cell of the table alike)."""
    cells = [(size, s) for size in sizes for s in sides]
    runs = {(size, s.name): [] for size, s in cells}
    cpu = {(size, s.name): [] for size, s in cells}
    extra = {}
    total = warmup + frames
    for f in range(total):
        for size, s in (cells if f % 2 == 0 else cells[::-1]):
            out = s.render({"scene": scene, "size": list(size), "spp": spp, "bounces": bounces, "round": f,
                            "last": f == total - 1})
            if f >= warmup:
                runs[size, s.name].append(out["ms"])
                cpu[size, s.name].append(out["cpu_ms"])
            extra.setdefault((size, s.name), {k: v for k, v in out.items() if k not in ("ms", "cpu_ms")})
    result: dict = {}
    for (size, name), ms in runs.items():
        pixels = size[0] * size[1] * spp
        result.setdefault(f"{size[0]}x{size[1]}", {})[name] = {
            "ms": statistics.median(ms), "paths_per_s": pixels / (statistics.median(ms) / 1e3), "runs": ms,
            "cpu_ms": statistics.median(cpu[size, name]),
            "paths_per_cpu_s": pixels / (max(statistics.median(cpu[size, name]), 1e-3) / 1e3), **extra[size, name]}
    return result


def _rate_table(results: dict, names: list[str], rate: str, ms: str, bold: bool) -> list[str]:
    """Rows of M paths per second (`rate`) with their ms (`ms`) per side, and the ratios."""
    mgl = [n for n in names if n != "mitsuba"]
    ratios = [f"{n} / mitsuba" for n in mgl if "mitsuba" in names] + (["this / baseline"] if "baseline" in names else [])
    mark = "**" if bold else ""
    lines = ["| scene | size | " + " | ".join(names + ratios) + " |", "|---|---|" + "---:|" * (len(names) + len(ratios))]
    for scene, by_size in results.items():
        for size, r in by_size.items():
            cells = [f"{r[n][rate] / 1e6:.2f} ({r[n][ms]:.0f})" for n in names]
            if "mitsuba" in names:
                cells += [f"{mark}{r[n][rate] / r['mitsuba'][rate]:.2f}x{mark}" for n in mgl]
            if "baseline" in names:
                cells.append(f"{r['this'][rate] / r['baseline'][rate]:.2f}x")
            lines.append(f"| {scene} | {size} | " + " | ".join(cells) + " |")
    return lines


def markdown(args, results: dict, names: list[str]) -> str:
    mgl = [n for n in names if n != "mitsuba"]
    lines = [f"Path-trace pass, {args.spp} spp, {args.bounces} bounces, medians of {args.frames} frames (after "
             f"{args.warmup}), sides interleaved frame by frame; M paths/s (ms)", ""]
    lines += _rate_table(results, names, "paths_per_s", "ms", bold=True)
    if len(args.sizes) > 1:
        (w0, h0), (w1, h1) = args.sizes[0], args.sizes[-1]
        small, large = f"{w0}x{h0}", f"{w1}x{h1}"
        lines += ["", f"Cost ratio {small} -> {large} (pixels {w1 * h1 / (w0 * h0):.0f}x)", "",
                  "| scene | " + " | ".join(names) + " |", "|---|" + "---:|" * len(names)]
        for scene, by_size in results.items():
            lines.append(f"| {scene} | " + " | ".join(f"{by_size[large][n]['ms'] / by_size[small][n]['ms']:.1f}"
                                                     for n in names) + " |")
    lines += ["", "The same per CPU second (the pass's or the render call's CPU time, all threads: the work, "
              "less sensitive than wall time to what else runs on a shared machine); M paths per CPU-s (CPU ms)", ""]
    lines += _rate_table(results, names, "paths_per_cpu_s", "cpu_ms", bold=False)
    if mgl:
        lines += ["", "Compile time: the first frame's path-trace pass (its program compiled: GLSL, then "
                  "llvmpipe's JIT at the first draw) less the median pass, ms; the whole first frame in brackets: " +
                  ", ".join(f"{scene} {size} {n} {r[n]['first_pass_ms'] - r[n]['ms']:.0f} "
                            f"({r[n]['first_frame_ms']:.0f})" for scene, by_size in results.items()
                            for size, r in by_size.items() for n in mgl if r[n].get("first_pass_ms") is not None)]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", nargs="+", default=[str(ROOT / "scenes" / "cornell.toml"),
                                                     str(ROOT / "scenes" / "paper_room.toml")])
    ap.add_argument("--sizes", nargs="+", default=["1280x720"])
    ap.add_argument("--spp", type=int, default=1)
    ap.add_argument("--bounces", type=int, default=4)
    ap.add_argument("--frames", type=int, default=21)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--baseline", type=Path, help="an earlier checkout, timed in the same run")
    ap.add_argument("--variants", action="store_true", help="also this checkout's generic variant (scene_code off)")
    ap.add_argument("--no-mitsuba", action="store_true")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "bench_pathtrace")
    args = ap.parse_args(argv)
    try:
        args.sizes = [tuple(int(v) for v in s.lower().split("x")) for s in args.sizes]
    except ValueError:
        ap.error("--sizes take WIDTHxHEIGHT")
    if args.frames < 1 or args.warmup < 0 or args.spp < 1 or args.bounces < 0:
        ap.error("--frames and --spp must be positive, --warmup and --bounces not negative")
    sides = [Side("this", "mgl_gi", ROOT)]
    if args.variants:
        sides.append(Side("generic", "mgl_gi", ROOT, {"scene_code": False}))
    if args.baseline:
        if not (args.baseline / "mgl_gi").is_dir():
            ap.error(f"--baseline {args.baseline}: not a checkout of mgl_gi")
        sides.append(Side("baseline", "mgl_gi", args.baseline.resolve()))
    if not args.no_mitsuba:
        if not os.environ.get(MITSUBA_ENV):
            print(f"bench_pathtrace: {MITSUBA_ENV} is not set: no Mitsuba side (its LLVM backend needs it)",
                  file=sys.stderr)
        else:
            sides.append(Side("mitsuba", "mitsuba", ROOT))
    names = [s.name for s in sides]
    results: dict = {}
    try:
        for scene in args.scenes:
            name = Path(scene).stem
            results[name] = measure(sides, str(Path(scene).resolve()), args.sizes, args.spp, args.bounces,
                                    args.frames, args.warmup)
            print(f"bench_pathtrace: {name} done", file=sys.stderr)
    finally:
        for s in sides:
            s.close()
    md = markdown(args, results, names)
    print(md)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.md").write_text(md)
    (args.out / "results.json").write_text(json.dumps({
        "spp": args.spp, "bounces": args.bounces, "frames": args.frames, "warmup": args.warmup, "sides": names,
        "baseline": str(args.baseline) if args.baseline else None, "results": results}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

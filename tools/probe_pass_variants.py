#!/usr/bin/env python
"""One pass's shader against variants of it, on a real frame, in the same process (issue 13).

    PYTHONPATH=. python tools/probe_pass_variants.py --pass rnlm_spatial \
        [--variant NAME=STAGE:FILE ...] [--scene scenes/paper_room.toml] [--size 1280x720]
        [--frames 3] [--rounds 9] [--read composed] [--set ssao.enabled=true ...]

Per run, renders --frames frames from a fresh history (the default pipeline, 1 spp, `aovs=()`),
the last one's passes up to the one pass untimed and the one pass timed; --rounds runs per
variant, the variants in turn (the machine's load hits all alike): CPU ms between two glFinish
calls, the median per variant and its ratio to the first (the checkout's own shaders, `base`).
A variant replaces a stage file by another file of glsl/ (`rnlm_spatial.glsl:_try_spatial.glsl`;
several for one variant with `,`), in every frame of its runs. After each run the --read
buffers (default: what the pass writes) are compared with the base's: the largest absolute
difference and the count of differing values (an identical variant: 0). --set PASS.PARAM=VALUE
(tools/bench_frame.py's syntax) changes a pass parameter for every variant (an option's pass:
ssao.enabled=true).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

import mgl_gi  # noqa: E402
import bench_frame  # noqa: E402  (--set's syntax; tools/ is this script's folder on the path)
import sweep  # noqa: E402  (renderer_arguments: plain pass parameters -> Params)
from mgl_gi.options import image_size  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pass", dest="pass_name", required=True)
    ap.add_argument("--variant", action="append", default=[])
    ap.add_argument("--scene", default=str(ROOT / "scenes" / "paper_room.toml"))
    ap.add_argument("--size", type=image_size, default="1280x720")
    ap.add_argument("--frames", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--read", nargs="+", default=[])
    ap.add_argument("--denoise", default="rnlm")
    ap.add_argument("--set", type=bench_frame._set, action="append", default=[], metavar="PASS.PARAM=VALUE")
    args = ap.parse_args(argv)
    w, h = args.size
    if args.frames < 1:
        ap.error("--frames must be positive")
    try:
        scene = mgl_gi.load_scene(args.scene)
    except mgl_gi.MglGiError as e:
        ap.error(str(e))
    r = mgl_gi.Renderer(scene, width=w, height=h, spp=1, aovs=(),
                        **sweep.renderer_arguments({"denoise": args.denoise, "pass_params": bench_frame._params(args.set)}))
    pipe = r.pipeline
    target = next((p for p in pipe.passes if p.name == args.pass_name), None)
    if target is None:
        ap.error(f"--pass: {args.pass_name!r} is not in this pipeline ({', '.join(pipe.pass_names)})")
    shaders = pipe.shaders
    get = shaders.get
    mapping: dict = {}
    shaders.get = lambda stage, defines=None, files=None: get(mapping.get(stage, stage), defines, files)
    variants = [("base", {})]
    for v in args.variant:
        try:
            name, spec = v.split("=", 1)
            variants.append((name, dict(pair.split(":") for pair in spec.split(","))))
        except ValueError:
            ap.error(f"--variant: expected NAME=STAGE.glsl:FILE.glsl[,...], found {v!r}")
    before = pipe.passes[:pipe.passes.index(target)]
    last = args.frames - 1

    def run(m):
        """The frames again from a fresh history with the variant's shaders (so a run's own
        output never becomes the next run's history), the last one up to the pass (untimed) and
        the pass (timed)."""
        mapping.clear()
        mapping.update(m)
        pipe.reset_history()
        for f in range(last):
            pipe.render_frame(f)
        fc = pipe.frame_context(last)
        for p in before:
            p.run(fc)
        pipe.ctx.finish()
        t0 = time.perf_counter()
        target.run(fc)
        pipe.ctx.finish()
        return (time.perf_counter() - t0) * 1e3

    # what the pass writes (its own outputs, not an input written before it)
    reads = args.read or [b for b in target.reflect(pipe.features, pipe.settings).writes if b in pipe.buffers.names()]

    for _, m in variants:             # compile
        run(m)
    times = {n: [] for n, _ in variants}
    diffs = {n: (0.0, 0) for n, _ in variants}
    for _ in range(args.rounds):
        ref = None
        for n, m in variants:
            times[n].append(run(m))
            out = [pipe.buffers.read(b).astype(np.float64) for b in reads]
            if ref is None:
                ref = out
            else:
                d = max(float(np.nanmax(np.abs(a - b))) for a, b in zip(out, ref))
                c = sum(int(np.count_nonzero(a != b)) for a, b in zip(out, ref))
                diffs[n] = (max(diffs[n][0], d), max(diffs[n][1], c))
    base = statistics.median(times["base"])
    print(f"{args.pass_name}, {Path(args.scene).stem} {w}x{h}, frame {args.frames - 1}, medians of {args.rounds}; read {reads}")
    print("| variant | ms | / base | max |diff| | values differing |\n|---|---:|---:|---:|---:|")
    for n, _ in variants:
        med = statistics.median(times[n])
        print(f"| {n} | {med:.1f} | {med / base:.3f} | {diffs[n][0]:.3g} | {diffs[n][1]} |")
    r.release()
    return 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python
"""One pass's shader against variants of it, on a real frame, in the same process (issue 13).

    PYTHONPATH=. python tools/probe_pass_variants.py --pass rnlm_spatial \
        [--variant NAME=STAGE:FILE ...] [--scene scenes/paper_room.toml] [--size 1280x720]
        [--frames 3] [--rounds 9] [--read composed]

Renders --frames frames (the default pipeline, 1 spp, `aovs=()`), then on the last frame's
state re-runs the frame's passes up to the one pass (untimed: a later pass may have overwritten
an input's texture, shared storage) and the one pass (timed), --rounds times per variant, in turn (the machine's load hits all
alike): CPU ms between two glFinish calls, the median per variant and its ratio to the
first (the checkout's own shaders, `base`). A variant replaces a stage file by another file
of glsl/ (`rnlm_spatial.glsl:_try_spatial.glsl`; several for one variant with `,`). The passes
must be re-runnable on the same frame (they read last frame's buffers and write this frame's), and after each run the --read buffers are compared
with the base's: the largest absolute difference and the count of differing values.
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pass", dest="pass_name", required=True)
    ap.add_argument("--variant", action="append", default=[])
    ap.add_argument("--scene", default=str(ROOT / "scenes" / "paper_room.toml"))
    ap.add_argument("--size", default="1280x720")
    ap.add_argument("--frames", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--read", nargs="+", default=[])
    ap.add_argument("--denoise", default="rnlm")
    args = ap.parse_args(argv)
    w, h = (int(v) for v in args.size.split("x"))
    r = mgl_gi.Renderer(mgl_gi.load_scene(args.scene), width=w, height=h, spp=1, denoise=args.denoise, aovs=())
    pipe = r.pipeline
    captured = {}
    make_fc = pipe.frame_context

    def capture(*a, **k):
        captured["fc"] = fc = make_fc(*a, **k)
        return fc
    pipe.frame_context = capture
    for f in range(args.frames):
        pipe.render_frame(f)
    fc = captured["fc"]
    target = next(p for p in pipe.passes if p.name == args.pass_name)
    shaders = fc.shaders
    get = shaders.get
    mapping: dict = {}
    shaders.get = lambda stage, defines=None, files=None: get(mapping.get(stage, stage), defines, files)
    variants = [("base", {})]
    for v in args.variant:
        name, spec = v.split("=", 1)
        variants.append((name, dict(pair.split(":") for pair in spec.split(","))))
    reads = args.read or [b for b in ("composed", "color") if b in pipe.buffers.names()][:1]

    before = pipe.passes[:pipe.passes.index(target)]

    def run(m):
        mapping.clear()
        mapping.update(m)
        for p in before:              # the frame again up to the pass: later passes may have
            p.run(fc)                 # overwritten its inputs' textures (shared storage)
        pipe.ctx.finish()
        t0 = time.perf_counter()
        target.run(fc)
        pipe.ctx.finish()
        return (time.perf_counter() - t0) * 1e3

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

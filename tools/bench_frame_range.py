"""How close a range of frames rendered on its own (`mgl-gi render --frames START:STOP`) comes
to the same frames of a run from frame 0, for each number of warm-up frames.

The temporal filters carry a history from frame to frame; a range that starts cold at START
gives its first frames a short history. `--warmup auto` renders the frames the history reaches
back (rnlm and svgf: 32 under motion) before START. For each warm-up W this renders frames
START..START+K-1 after W warm-up frames and reports the relMSE of each against the full run's
frame (and, for scale, the full run's and the range's relMSE against a many-spp reference of
that frame). Same machine, same process; no timing.

    python tools/bench_frame_range.py --scene paper_room --size 80x45 --start 40 --frames 4
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import mgl_gi  # noqa: E402
from mgl_gi.gl.context import create_context, release_context  # noqa: E402
from mgl_gi.metrics import relmse  # noqa: E402
from mgl_gi.options import image_size, resolve_scene  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default="paper_room")
    ap.add_argument("--size", type=image_size, default="80x45")
    ap.add_argument("--start", type=int, default=40)
    ap.add_argument("--frames", type=int, default=4)
    ap.add_argument("--denoise", default="rnlm")
    ap.add_argument("--warmups", default="0,4,8,16,32,all")
    ap.add_argument("--ref-spp", type=int, default=256)
    args = ap.parse_args()
    w, h = args.size
    scene = mgl_gi.load_scene(resolve_scene(args.scene, "paper_room")).with_render(width=w, height=h, spp=1)
    ctx = create_context()
    frames = range(args.start, args.start + args.frames)
    full_r = mgl_gi.Renderer(scene, ctx=ctx, denoise=args.denoise)
    full = {}
    for f in range(frames.stop):
        img = full_r.render(f, aovs=())["color"]
        if f in frames:
            full[f] = img
    auto = full_r.warmup_frames(args.start)
    full_r.release()
    ref_r = mgl_gi.Renderer(scene.with_render(spp=args.ref_spp), ctx=ctx, denoise="none", jitter=False)
    ref = {f: ref_r.render(f, aovs=())["color"] for f in frames}
    ref_r.release()
    print(f"{args.scene} {w}x{h}, {args.denoise}, frames {frames.start}..{frames.stop - 1}; "
          f"auto warm-up: {len(auto)} frames; reference {args.ref_spp} spp")
    print("warm-up | relMSE(range, full run) per frame | mean relMSE(range, ref) | mean relMSE(full, ref)")
    err_full = np.mean([relmse(full[f], ref[f]) for f in frames])
    for text in args.warmups.split(","):
        n = args.start if text == "all" else int(text)
        r = mgl_gi.Renderer(scene, ctx=ctx, denoise=args.denoise)
        for f in r.warmup_frames(args.start, n):
            r.render(f, aovs=())
        imgs = {f: r.render(f, aovs=())["color"] for f in frames}
        r.release()
        diffs = [relmse(imgs[f], full[f]) for f in frames]
        err = np.mean([relmse(imgs[f], ref[f]) for f in frames])
        print(f"{text:>7} | {' '.join(f'{d:.3g}' for d in diffs)} | {err:.4g} | {err_full:.4g}")
    release_context(ctx)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""What the still-frame warm-up buys: frame 0 of a scene made still (the camera held at its frame-0
key, no moving object), rendered cold (`--warmup 0`) and after N renders of frame 0 with other
random numbers (`--warmup auto`: 16; Renderer.warmup_plan), against a converged reference.

For each denoiser and warm-up N it reports the relMSE and FLIP of frame 0 against the reference
and the wall time of the whole render (warm-up included), the median over --repeats runs,
cold and warmed interleaved in one process (this machine is shared: ratios, not absolute ms).

    python tools/bench_still_warmup.py --size 160x90 --warmups 0,4,16,32 --ref-spp 1024
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import mgl_gi  # noqa: E402
from mgl_gi.gl.context import create_context, release_context  # noqa: E402
from mgl_gi.metrics import flip, relmse  # noqa: E402
from mgl_gi.options import image_size, resolve_scene  # noqa: E402


def render_frame0(scene, ctx, denoise: str, warmup):
    r = mgl_gi.Renderer(scene, ctx=ctx, denoise=denoise)
    t0 = time.perf_counter()
    for frame, sample_pass in r.warmup_plan(0, warmup):
        r.render(frame, aovs=(), sample_pass=sample_pass)
    img = r.render(0, aovs=())["color"]
    ms = (time.perf_counter() - t0) * 1e3
    r.release()
    return img, ms


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default="paper_room")
    ap.add_argument("--size", type=image_size, default="160x90")
    ap.add_argument("--denoisers", default="rnlm,svgf")
    ap.add_argument("--warmups", default="0,4,16,32")
    ap.add_argument("--ref-spp", type=int, default=1024)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    w, h = args.size
    scene = mgl_gi.load_scene(resolve_scene(args.scene, "paper_room")).with_camera_held()   # objects keep moving
    scene = scene.with_render(width=w, height=h)
    ctx = create_context()
    ref_r = mgl_gi.Renderer(scene.with_render(spp=args.ref_spp), ctx=ctx, denoise="none", jitter=False)
    ref = ref_r.render(0, aovs=())["color"]
    ref_r.release()
    warmups = [int(x) for x in args.warmups.split(",")]
    print(f"{args.scene} made still, {w}x{h}, {scene.render.spp} spp, frame 0 against a {args.ref_spp}-spp "
          f"pixel-centre reference; wall ms: median of {args.repeats}, interleaved")
    print("denoise | warm-up | relMSE | FLIP | wall ms (warm-up included) | x cold")
    for denoise in args.denoisers.split(","):
        times = {n: [] for n in warmups}
        imgs = {}
        for _ in range(args.repeats):
            for n in warmups:
                imgs[n], ms = render_frame0(scene, ctx, denoise, n)
                times[n].append(ms)
        cold = statistics.median(times[warmups[0]])
        for n in warmups:
            ms = statistics.median(times[n])
            print(f"{denoise} | {n} | {relmse(imgs[n], ref):.5f} | {flip(imgs[n], ref):.4f} | {ms:.1f} | "
                  f"{ms / cold:.2f}")
    release_context(ctx)
    return 0


if __name__ == "__main__":
    sys.exit(main())

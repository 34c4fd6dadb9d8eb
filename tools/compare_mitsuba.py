"""Checks that mgl_gi's path tracer converges to Mitsuba 3's (an independent unbiased tracer).

    python tools/compare_mitsuba.py [--scene scenes/cornell.toml] [--size 160x90] [--spp 4096]

Renders the scene with both at the same spp (box filter, max_depth = bounces + 1),
reports the ratio of the per-channel means (aim: within 1%), and looks for structure in
the difference: 8x8-pixel block means of (mgl_gi - Mitsuba) against the same statistic
between two independent mgl_gi renders (seeds 0 and 1), i.e. against pure noise. A ratio
near 1 says the difference is noise; a bias shows as a ratio well above 1. Writes a PNG
of both images and the difference next to --out.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import mgl_gi  # noqa: E402
from mgl_gi import io  # noqa: E402
from mgl_gi.options import image_size  # noqa: E402
from mgl_gi.reference import render_mitsuba  # noqa: E402


def block_means(img: np.ndarray, b: int = 8) -> np.ndarray:
    h, w = (img.shape[0] // b) * b, (img.shape[1] // b) * b
    return img[:h, :w].reshape(h // b, b, w // b, b, -1).mean(axis=(1, 3))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", default="scenes/cornell.toml")
    ap.add_argument("--size", type=image_size, default="160x90")
    ap.add_argument("--spp", type=int, default=4096)
    ap.add_argument("--bounces", type=int, default=4)
    ap.add_argument("--out", default="out/mitsuba_compare.png")
    ap.add_argument("--json", help="write the figures as JSON")
    args = ap.parse_args(argv)
    w, h = args.size
    scene = mgl_gi.load_scene(args.scene)

    t0 = time.perf_counter()
    ref = render_mitsuba(scene, w, h, args.spp, args.bounces, seed=0)
    t_ref = time.perf_counter() - t0
    r = mgl_gi.Renderer(scene, width=w, height=h, spp=args.spp, bounces=args.bounces, seed=0, jitter=True,
                        denoise="none")
    t0 = time.perf_counter()
    ours = r.render()["color"]
    t_ours = time.perf_counter() - t0
    r2 = mgl_gi.Renderer(scene, width=w, height=h, spp=args.spp, bounces=args.bounces, seed=1, jitter=True,
                         denoise="none", ctx=r.ctx)
    ours_b = r2.render()["color"]

    ratio = ours.mean(axis=(0, 1)) / ref.mean(axis=(0, 1))
    ratio_b = ours_b.mean(axis=(0, 1)) / ref.mean(axis=(0, 1))
    d_ref = block_means(ours - ref)
    d_noise = block_means(ours - ours_b)
    structure = float(np.sqrt(np.mean(d_ref ** 2)) / max(np.sqrt(np.mean(d_noise ** 2)) / np.sqrt(2.0), 1e-12))
    # ours - ref has one mgl_gi's noise plus Mitsuba's; ours - ours_b two mgl_gi's. If both tracers are
    # equally noisy and unbiased, the two RMS values match after the sqrt(2) for the two noises: ratio ~ 1.
    figures = {"scene": args.scene, "size": [w, h], "spp": args.spp, "bounces": args.bounces,
               "mean_ratio_rgb": ratio.round(5).tolist(), "mean_ratio_rgb_seed1": ratio_b.round(5).tolist(),
               "block_rms_difference_vs_noise": round(structure, 3),
               "seconds_mgl_gi": round(t_ours, 2), "seconds_mitsuba": round(t_ref, 2)}
    print(json.dumps(figures, indent=2))
    out = Path(args.out)
    diff = np.abs(ours - ref).mean(axis=-1, keepdims=True) * 8.0
    io.write_png(out, np.concatenate([ref, ours, np.repeat(diff, 3, axis=-1)], axis=1))
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2) + "\n")
    ok = bool(np.all(np.abs(ratio - 1.0) < 0.01))
    print("PASS" if ok else "FAIL", "mean per channel within 1%")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

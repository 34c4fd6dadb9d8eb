"""The paper's claims on its study case, measured (issue 3, "What must hold").

1. Along paper_room's camera path: a denoised 1 spp frame after 10 frames of history has a
   lower relMSE than a raw 32 spp frame, and far lower than raw 1 spp, against a 4096 spp
   reference of the same frame. Each evaluated frame f starts a fresh denoiser at f - 10
   and renders f - 10 .. f in order; raw and reference frames are box-filtered (each sample
   through a random point of its pixel: what the default output, antialiased by the resolve
   pass, estimates; --reference centre for pixel-centre samples, the protocol before the
   resolve pass, against which the antialiased output keeps a floor of ~0.011 relMSE).
2. On a static view (the path's first camera, held) the denoised output keeps converging:
   after 256 frames its relMSE is within 2x of a raw 256 spp frame's.
3. --ablation: the same table without SSAO, without SSDO, without both, and with other
   variants of the reconstruction (each must earn its place).

References are cached as .npy under --cache (gitignored). Usage:

    PYTHONPATH=. python tools/eval_paper_claim.py                 # claims 1 and 2
    PYTHONPATH=. python tools/eval_paper_claim.py --ablation      # and the ablations
"""
from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import mgl_gi  # noqa: E402
from mgl_gi.metrics import psnr, relmse  # noqa: E402
from mgl_gi.passes.rnlm_spatial import RnlmSpatial  # noqa: E402
from mgl_gi.passes.rnlm_temporal import RnlmTemporal  # noqa: E402
from mgl_gi.passes.rnlm_young import RnlmYoung  # noqa: E402
from mgl_gi.passes.ssao import Ssao  # noqa: E402
from mgl_gi.passes.ssdo import Ssdo  # noqa: E402

# The default (SSAO and SSDO are options, off) and the ablations: each stage's error with and
# without it, all else equal.
VARIANTS = {
    "rnlm": {},
    "with_ssao": {"ssao": Ssao.Params(enabled=True)},
    "with_ssdo": {"ssdo": Ssdo.Params(enabled=True)},
    "with_ssao_ssdo": {"ssao": Ssao.Params(enabled=True), "ssdo": Ssdo.Params(enabled=True)},
    "guides_as_weights": {"ssao": Ssao.Params(enabled=True), "ssdo": Ssdo.Params(enabled=True),
                          "rnlm_spatial": RnlmSpatial.Params(guide_mode="weight")},
    "no_inframe": {"rnlm_temporal": RnlmTemporal.Params(lam=0.0)},     # the in-frame sum: the centre alone
    # the radiance test off (a block distance that never fades the history)
    "no_radiance_test": {"rnlm_temporal": RnlmTemporal.Params(reject_z2=1e30, reject_z2_spec=1e30)},
    "no_spatial": {"rnlm_spatial": RnlmSpatial.Params(radius=0), "rnlm_young": RnlmYoung.Params(levels=0)},
    "spatial_radius3": {"rnlm_spatial": RnlmSpatial.Params(radius=3, k=3.0)},
    "no_fade": {"rnlm_spatial": RnlmSpatial.Params(fade_frames=1e9, fade_frames_jitter=1e9)},
    # taps across delta lights' shadow edges (glsl/lib/shadow.glsl) in all three filters
    "no_shadow_stop": {"rnlm_temporal": RnlmTemporal.Params(shadow_stop=False),
                       "rnlm_young": RnlmYoung.Params(shadow_stop=False),
                       "rnlm_spatial": RnlmSpatial.Params(shadow_stop=False)},
}


def scene_key(scene, *extra) -> str:
    """A stable digest of what the image depends on (Python's hash() of str is salted per process)."""
    text = repr((scene.camera, scene.environment, tuple(scene.materials.items()), scene.objects, scene.lights,
                 scene.glossy_threshold, scene.render.bounces, scene.render.seed, extra))
    return hashlib.sha1(text.encode()).hexdigest()[:12]


# "box": each sample through a random point of its pixel (what other renderers show, and what
# the default pipeline's antialiased output estimates: tools/sweep.py's references); "centre":
# through the pixel centres (before the resolve pass, the denoised frames were centre samples).
BOX = {"box": True, "centre": False}


def reference(scene, frame: int, w: int, h: int, spp: int, cache: Path, ctx, tag: str, kind: str = "box") -> np.ndarray:
    """The many-spp reference of one frame, box-filtered or pixel-centre (`kind`; cached)."""
    path = cache / f"ref_{tag}_{kind}_{scene_key(scene, w, h, spp)}_{w}x{h}_{spp}spp_f{frame:03d}.npy"
    if path.exists():
        return np.load(path)
    t0 = time.perf_counter()
    r = mgl_gi.Renderer(scene, width=w, height=h, spp=spp, jitter=BOX[kind], denoise="none", ctx=ctx)
    img = r.render(frame, aovs=())["color"]
    r.release()
    cache.mkdir(parents=True, exist_ok=True)
    np.save(path, img)
    print(f"  reference frame {frame}: {spp} spp in {time.perf_counter() - t0:.0f} s -> {path.name}", flush=True)
    return img


def raw(scene, frame, w, h, spp, ctx, kind: str = "box") -> np.ndarray:
    """N spp, sampled as the reference is (`kind`)."""
    r = mgl_gi.Renderer(scene, width=w, height=h, spp=spp, jitter=BOX[kind], denoise="none", ctx=ctx)
    img = r.render(frame, aovs=())["color"]
    r.release()
    return img


def denoised(scene, frame, w, h, history, ctx, params=None) -> tuple[np.ndarray, float]:
    """The denoised 1 spp frame after `history` frames; and the median ms per frame."""
    r = mgl_gi.Renderer(scene, width=w, height=h, spp=1, denoise="rnlm", ctx=ctx, pass_params=params)
    for f in range(max(frame - history, 0), frame + 1):
        out = r.render(f, aovs=())
    ms = float(np.median([s.wall_ms for s in r.stats[1:]])) if len(r.stats) > 1 else r.stats[0].wall_ms
    r.release()
    return out["color"], ms


def claim_path(scene, args, ctx, variants) -> dict:
    rows = []
    for f in args.frames:
        ref = reference(scene, f, args.width, args.height, args.ref_spp, args.cache, ctx, "path", args.reference)
        row = {"frame": f,
               "raw_1spp": relmse(raw(scene, f, args.width, args.height, 1, ctx, args.reference), ref),
               "raw_32spp": relmse(raw(scene, f, args.width, args.height, 32, ctx, args.reference), ref)}
        for name in variants:
            img, ms = denoised(scene, f, args.width, args.height, args.history, ctx, VARIANTS[name])
            row[name] = relmse(img, ref)
            row[name + "_psnr"] = psnr(img, ref)
            row[name + "_ms"] = ms
        rows.append(row)
        print("  " + "  ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()), flush=True)
    return {"rows": rows}


def claim_static(scene, args, ctx, variant="rnlm") -> dict:
    static = scene.with_camera_held(0)
    n = args.static_frames
    ref = reference(static, 0, args.width, args.height, args.ref_spp, args.cache, ctx, "static", args.reference)
    r = mgl_gi.Renderer(static, width=args.width, height=args.height, spp=1, denoise="rnlm", ctx=ctx,
                        pass_params=VARIANTS[variant])
    checkpoints = {1, 4, 16, 64, n}
    curve = []
    for f in range(n):
        out = r.render(f, aovs=())
        if f + 1 in checkpoints:
            raw_n = raw(static, 0, args.width, args.height, f + 1, ctx, args.reference)
            curve.append({"frames": f + 1, "denoised": relmse(out["color"], ref), "raw_same_spp": relmse(raw_n, ref)})
            print(f"  static ({variant}): {curve[-1]}", flush=True)
    r.release()
    last = curve[-1]
    ratio = last["denoised"] / last["raw_same_spp"] if last["raw_same_spp"] > 0 else float("inf")
    return {"curve": curve, "ratio_at_end": ratio}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default=str(ROOT / "scenes" / "paper_room.toml"))
    ap.add_argument("--width", type=int, default=160)
    ap.add_argument("--height", type=int, default=90)
    ap.add_argument("--frames", type=lambda s: [int(x) for x in s.split(",")], default=[10, 20, 30, 40, 50])
    ap.add_argument("--history", type=int, default=10)
    ap.add_argument("--ref-spp", type=int, default=4096)
    ap.add_argument("--static-frames", type=int, default=256)
    ap.add_argument("--reference", choices=tuple(BOX), default="box",
                    help="box: references and raw N spp through random points of each pixel (the default output "
                         "is antialiased); centre: through the pixel centres")
    ap.add_argument("--cache", type=Path, default=ROOT / ".cache" / "eval")
    ap.add_argument("--ablation", action="store_true", help="also run the variants with SSAO/SSDO, without parts ...")
    ap.add_argument("--variants", default=None, help="comma-separated subset of: " + ", ".join(VARIANTS))
    ap.add_argument("--skip-static", action="store_true")
    ap.add_argument("--skip-path", action="store_true")
    ap.add_argument("--static-variants", default="rnlm", help="comma-separated variants for the static check")
    ap.add_argument("--json", type=Path, default=None, help="write the results here")
    args = ap.parse_args(argv)

    scene = mgl_gi.load_scene(args.scene)
    variants = args.variants.split(",") if args.variants else (list(VARIANTS) if args.ablation else ["rnlm"])
    ctx = mgl_gi.Renderer(scene, width=8, height=8, denoise="none").ctx
    print(f"{Path(args.scene).name} at {args.width}x{args.height}, {ctx.info['GL_RENDERER']}", flush=True)
    results = {"scene": Path(args.scene).name, "size": [args.width, args.height], "ref_spp": args.ref_spp,
               "history": args.history, "renderer": ctx.info["GL_RENDERER"]}
    ok = True
    if not args.skip_path:
        results["path"] = claim_path(scene, args, ctx, variants)
        print("\nrelMSE along the path (denoised: 1 spp after %d frames of history)" % args.history)
        cols = ["raw_1spp", "raw_32spp"] + variants
        print("| frame | " + " | ".join(cols) + " |")
        print("|---|" + "---|" * len(cols))
        for row in results["path"]["rows"]:
            print(f"| {row['frame']} | " + " | ".join(f"{row[c]:.5f}" for c in cols) + " |")
            ok &= row["rnlm"] < row["raw_32spp"] if "rnlm" in row else True
        print("claim 1 (denoised < raw 32 spp on every frame):", "holds" if ok else "FAILS")
    if not args.skip_static:
        results["static"] = {}
        for v in args.static_variants.split(","):
            res = results["static"][v] = claim_static(scene, args, ctx, v)
            ratio = res["ratio_at_end"]
            print(f"claim 2 ({v}, static view, {args.static_frames} frames): denoised / raw relMSE = {ratio:.3f}",
                  "holds" if ratio <= 2.0 else "FAILS")
            print("| frames | denoised | raw, same spp |\n|---|---|---|")
            for c in res["curve"]:
                print(f"| {c['frames']} | {c['denoised']:.5f} | {c['raw_same_spp']:.5f} |")
            if v == "rnlm":
                ok &= ratio <= 2.0
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2))
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())

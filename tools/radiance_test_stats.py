#!/usr/bin/env python
"""How rnlm_temporal's diffuse radiance test decides: false rejections and a moving shadow's front.

    PYTHONPATH=. python tools/radiance_test_stats.py [--scene scenes/moving_object.toml ...]
        [--size 160x90] [--frames 16] [--ref-spp 1024] [--cache .cache/sweep]
        [--set rnlm_temporal.reject_z2=3 ...] [--json out/radiance_test_stats.json]

Renders the camera path as tools/sweep.py does (frames 0..N-1 in order at 1 spp, the default
RNLM, its box-filtered references from the sweep's cache), twice: as set, and with the radiance
test off (rnlm_temporal reject_z2 1e9: the diffuse confidence is then the reprojection's alone,
which does not depend on the history). A pixel counts where last frame's pixel under its motion
vector (nearest) shows the same object and the reprojection's confidence is over 0.5; of those,

  still lit: the reference within 5% of last frame's there, and the 5 x 5 around the pixel on its
    object (no silhouette in the test's blocks). `rejected`: the share whose diffuse confidence the
    test lowered (below 0.99 times the reprojection's); a calibrated test at reject_z2 4 rejects
    chi^2_1's 4.6%.
  front: the reference below 0.6 of last frame's there (and that one > 0.05): the pixels a moving
    shadow entered this frame (a scene with still lighting has a few from the references' own
    noise and edges). `kept`: the weight the history kept in the new estimate, (len - 1) / len of
    the history_length AOV, its mean and the share above 0.1.

`-`: no pixel of the kind.

Issue 13 used it (the radiance test's calibration; scenes/moving_object.toml's ball shadow).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

import sweep  # noqa: E402  (the camera paths, the references and the pass parameters)
from error_breakdown import _set, check_inputs, path_references  # noqa: E402  (--set, the inputs' checks, the references)

LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
STILL, FRONT = 0.05, 0.6        # the reference's relative change of a still-lit pixel; a front's ratio


def render(spec: dict, pass_params: dict) -> list[dict]:
    import mgl_gi
    w, h = spec["size"]
    kw = sweep.renderer_arguments({"denoise": "rnlm", "pass_params": pass_params})
    r = mgl_gi.Renderer(sweep.load_path_scene(spec), width=w, height=h, spp=1,
                        aovs=("confidence", "history_length", "object_id", "motion"), **kw)
    outs = [r.render(f) for f in range(spec["frames"])]
    r.release()
    return outs


def frame_stats(ref_prev, ref, on, off, prev_on) -> dict:
    """One frame's counts (see the module docstring) from both renders' AOVs and the references' luminance."""
    h, w = ref.shape
    ys, xs = np.mgrid[0:h, 0:w]
    oid = np.rint(np.asarray(on["object_id"]).reshape(h, w))
    oid_prev = np.rint(np.asarray(prev_on["object_id"]).reshape(h, w))
    mv = on["motion"][..., :2]
    px = np.clip(np.floor(xs + 0.5 - mv[..., 0]).astype(int), 0, w - 1)
    py = np.clip(np.floor(ys + 0.5 - mv[..., 1]).astype(int), 0, h - 1)
    conf, c0 = on["confidence"][..., 0], off["confidence"][..., 0]
    same = (oid_prev[py, px] == oid) & (c0 > 0.5)
    before = ref_prev[py, px]
    ratio = (ref + 1e-3) / (before + 1e-3)
    inner = np.ones((h, w), bool)        # the 5x5 on the pixel's object (clamped at the border)
    padded = np.pad(oid, 2, mode="edge")
    for dy in range(-2, 3):
        for dx in range(-2, 3):
            inner &= padded[2 + dy:2 + dy + h, 2 + dx:2 + dx + w] == oid
    still = same & inner & (np.abs(ratio - 1.0) < STILL)
    front = same & (ratio < FRONT) & (before > 0.05)
    length = on["history_length"][..., 0]
    kept = np.clip((length - 1.0) / np.maximum(length, 1.0), 0.0, 1.0)[front]
    return {"still": int(still.sum()), "rejected": int(((conf < 0.99 * c0) & still).sum()),
            "front": int(front.sum()), "kept_sum": float(kept.sum()), "kept_over_0.1": int((kept > 0.1).sum())}


def summary(rows: list[dict]) -> dict:
    still, front = sum(r["still"] for r in rows), sum(r["front"] for r in rows)
    return {"rejected": sum(r["rejected"] for r in rows) / still if still else None, "front": front,
            "kept": sum(r["kept_sum"] for r in rows) / max(front, 1),
            "kept_over_0.1": sum(r["kept_over_0.1"] for r in rows) / max(front, 1)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", nargs="+", default=[str(ROOT / "scenes" / n) for n in
                                                   ("moving_object.toml", "paper_room.toml", "corridor_lamps.toml")])
    ap.add_argument("--size", type=sweep._size, default=(160, 90))
    ap.add_argument("--frames", type=int, default=16)
    ap.add_argument("--ref-spp", type=int, default=1024)
    ap.add_argument("--cache", default=str(ROOT / ".cache" / "sweep"))
    ap.add_argument("--set", type=_set, action="append", default=[], metavar="PASS.PARAM=VALUE")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    params: dict = {}
    for name, param, value in args.set:
        params.setdefault(name, {})[param] = value
    off = {**params, "rnlm_temporal": {**params.get("rnlm_temporal", {}), "reject_z2": 1e9}}
    check_inputs(ap, args.scene, params, off)
    results = {}
    for scene in args.scene:
        spec, ref = path_references(scene, args.size, args.frames, args.ref_spp, args.cache)
        ref = ref @ LUMINANCE
        on, no_test = render(spec, params), render(spec, off)
        rows = [frame_stats(ref[k - 1], ref[k], on[k], no_test[k], on[k - 1]) for k in range(1, args.frames)]
        name = Path(scene).stem
        # rows[k - 1] is frame k: early frames (a short history), the last three, all
        results[name] = {"per_frame": rows, f"frames 4-{min(6, args.frames - 1)}": summary(rows[3:6]),
                         f"frames {args.frames - 3}-{args.frames - 1}": summary(rows[-3:]), "all": summary(rows)}
        print(f"{name} {params or ''}")
        print("  frame      " + " ".join(f"{k:5d}" for k in range(1, args.frames)))
        print("  rejected % " + " ".join(f"{100 * r['rejected'] / r['still']:5.1f}" if r["still"] else "    -" for r in rows))
        print("  front      " + " ".join(f"{r['front']:5d}" for r in rows))
        print("  kept       " + " ".join(f"{r['kept_sum'] / r['front']:5.2f}" if r["front"] else "    -" for r in rows))
        for key in (f"frames 4-{min(6, args.frames - 1)}", f"frames {args.frames - 3}-{args.frames - 1}", "all"):
            s = results[name][key]
            rejected = f"{100 * s['rejected']:5.1f}%" if s["rejected"] is not None else "    -"
            print(f"  {key:<13} rejected {rejected}   front {s['front']:5d}  kept {s['kept']:.3f}, "
                  f"> 0.1 on {100 * s['kept_over_0.1']:5.1f}%")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"size": list(args.size), "params": params, "scenes": results}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python
"""Where the default denoiser's error is: relMSE split by region, with its sign.

    PYTHONPATH=. python tools/error_breakdown.py [--scene scenes/moving_object.toml ...]
        [--size 160x90] [--frames 16] [--ref-spp 1024] [--cache .cache/sweep]
        [--only 2 3 4 5 6 7 10 11 12 13 14 15] [--set rnlm_temporal.reject_z2=4 ...]
        [--json out/error_breakdown.json]

Renders the camera path as tools/sweep.py does (frames 0..N-1 in order at 1 spp, the same
box-filtered references from its cache) with the default RNLM, keeping the confidence,
history_length and object_id AOVs, and once more with the spatial filter off (rnlm_spatial
radius 0: the temporal pass's output as it is fed back). Over the frames of --only (default:
all), each pixel's relMSE ((x - y)^2 / (y^2 + 0.01), channels averaged) is split by object id,
by the reference's luminance, by the diffuse history length and by the diffuse confidence
(both after this frame's tests). Per region: its share of the pixels, its share of the mean
relMSE, its relMSE, and the mean signed relative error (x - y) / sqrt(y^2 + 0.01) (> 0: too
bright; bias shows here, noise averages out), for the full filter and the temporal output.
Issue 13 used it: the floor's shadows on scenes/moving_object.toml, too bright after the
spatial filter and unbiased before it. --set changes a pass parameter of both runs.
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

EPS = 0.01            # relMSE's (mgl_gi.metrics.relmse)
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
BANDS = {
    "reference luminance": (0.0, 0.05, 0.1, 0.2, 0.4, np.inf),
    "history length (diffuse)": (0.0, 1.5, 3.0, 6.0, 12.0, np.inf),
    "confidence (diffuse)": (0.0, 0.01, 0.2, 0.6, 0.95, np.inf),
}


def check_inputs(ap: argparse.ArgumentParser, scenes, *param_sets: dict) -> None:
    """One usage line, before any reference is rendered, for a scene that does not load or a
    --set the passes do not take (its pass, its parameter, its value)."""
    import mgl_gi
    for scene in scenes:
        try:
            mgl_gi.load_scene(scene)
        except (mgl_gi.MglGiError, OSError) as e:
            ap.error(f"--scene: {e}")
    for params in param_sets:
        try:
            sweep.renderer_arguments({"denoise": "rnlm", "pass_params": params})
        except KeyError as e:
            ap.error(f"--set: no pass {e} in the rnlm pipeline")
        except (TypeError, ValueError, mgl_gi.MglGiError) as e:
            ap.error(f"--set: {e}")


def path_references(scene: str, size, frames: int, ref_spp: int, cache: str) -> tuple[dict, np.ndarray]:
    """The sweep's job spec of a scene's camera path (orbit 20 degrees where it has no keys)
    and its box-filtered references, F x H x W x 3 (rendered into the sweep's cache if missing)."""
    spec = {"scene": str(Path(scene).resolve()), "size": list(size), "frames": frames, "orbit": 20.0,
            "bounces": None, "reference": "box", "denoise": "rnlm"}
    ref = np.stack([np.load(sweep.reference_job(spec, f, ref_spp, cache)["path"])[..., :3]
                    for f in range(frames)]).astype(np.float64)
    return spec, ref


def _set(text: str) -> tuple[str, str, object]:
    """'pass.param=value' -> (pass, param, value); the value as JSON where it parses (numbers, true)."""
    key, _, value = text.partition("=")
    name, _, param = key.partition(".")
    if not (name and param and value):
        raise argparse.ArgumentTypeError(f"--set: expected pass.param=value, got {text!r}")
    try:
        return name, param, json.loads(value)
    except json.JSONDecodeError:
        return name, param, value


def render(spec: dict, pass_params: dict) -> dict[str, np.ndarray]:
    """The frames of `spec` with RNLM and `pass_params` (plain values): colour and the AOVs, F x H x W (x 3)."""
    import mgl_gi
    w, h = spec["size"]
    kw = sweep.renderer_arguments({"denoise": "rnlm", "pass_params": pass_params})
    r = mgl_gi.Renderer(sweep.load_path_scene(spec), width=w, height=h, spp=1,
                        aovs=("confidence", "history_length", "object_id"), **kw)
    outs = [r.render(f) for f in range(spec["frames"])]
    r.release()
    return {"color": np.stack([o["color"] for o in outs]).astype(np.float64),
            "confidence": np.stack([o["confidence"][..., 0] for o in outs]),
            "history_length": np.stack([o["history_length"][..., 0] for o in outs]),
            "object_id": np.rint(np.stack([o["object_id"] for o in outs])).astype(np.int64)}


def breakdown(ref: np.ndarray, full: dict, temporal: dict, frames: list[int]) -> dict:
    """The tables (the module docstring's), over `frames`, as {table: [row, ...]}."""
    def per_pixel(img):
        d = img[frames] - ref[frames]
        return np.mean(d * d / (ref[frames] ** 2 + EPS), -1), np.mean(d / np.sqrt(ref[frames] ** 2 + EPS), -1)

    err, signed = per_pixel(full["color"])
    err_t, signed_t = per_pixel(temporal["color"])
    regions = {"object id": {f"id {i}": full["object_id"][frames] == i for i in np.unique(full["object_id"][frames])}}
    values = {"reference luminance": ref[frames] @ LUMINANCE, "history length (diffuse)": full["history_length"][frames],
              "confidence (diffuse)": full["confidence"][frames]}
    for table, edges in BANDS.items():
        regions[table] = {f"[{lo:g}, {hi:g})": (values[table] >= lo) & (values[table] < hi)
                          for lo, hi in zip(edges[:-1], edges[1:])}
    out = {}
    for table, masks in regions.items():
        rows = []
        for name, m in masks.items():
            if not m.any():
                continue
            rows.append({"region": name, "pixels": float(m.mean()), "share": float(err[m].sum() / err.sum()),
                         "relmse": float(err[m].mean()), "signed": float(signed[m].mean()),
                         "temporal_share": float(err_t[m].sum() / err_t.sum()), "temporal_relmse": float(err_t[m].mean()),
                         "temporal_signed": float(signed_t[m].mean())})
        out[table] = rows
    out["relmse"] = float(err.mean())
    out["temporal_relmse"] = float(err_t.mean())
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", nargs="+", default=[str(ROOT / "scenes" / "moving_object.toml")])
    ap.add_argument("--size", type=sweep._size, default=(160, 90))
    ap.add_argument("--frames", type=int, default=16)
    ap.add_argument("--ref-spp", type=int, default=1024)
    ap.add_argument("--cache", default=str(ROOT / ".cache" / "sweep"))
    ap.add_argument("--only", type=int, nargs="+", default=None, help="the frames the tables cover (default: all)")
    ap.add_argument("--set", type=_set, action="append", default=[], metavar="PASS.PARAM=VALUE")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    frames = args.only if args.only is not None else list(range(args.frames))
    if not frames or min(frames) < 0 or max(frames) >= args.frames:
        ap.error(f"--only: frames in 0..{args.frames - 1}")
    params: dict = {}
    for name, param, value in args.set:
        params.setdefault(name, {})[param] = value
    # the temporal output: the spatial filter the identity, the cold frames' young-history filter left out
    no_spatial = {**params, "rnlm_spatial": {**params.get("rnlm_spatial", {}), "radius": 0},
                  "rnlm_young": {**params.get("rnlm_young", {}), "levels": 0}}
    check_inputs(ap, args.scene, params, no_spatial)
    results = {}
    for scene in args.scene:
        spec, ref = path_references(scene, args.size, args.frames, args.ref_spp, args.cache)
        res = breakdown(ref, render(spec, params), render(spec, no_spatial), frames)
        results[Path(scene).stem] = res
        print(f"{Path(scene).stem}: relMSE {res['relmse']:.5f} (temporal output {res['temporal_relmse']:.5f}) "
              f"over frames {frames}")
        for table in ("object id", *BANDS):
            print(f"  {table:<26} pixels  share  relMSE  signed | temporal: share  relMSE  signed")
            for r in res[table]:
                print(f"    {r['region']:<24} {100 * r['pixels']:5.1f}% {100 * r['share']:5.1f}% {r['relmse']:.4f} "
                      f"{r['signed']:+.3f} |          {100 * r['temporal_share']:5.1f}% {r['temporal_relmse']:.4f} "
                      f"{r['temporal_signed']:+.3f}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"frames": frames, "size": list(args.size), "params": params,
                                         "scenes": results}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

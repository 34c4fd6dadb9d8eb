#!/usr/bin/env python
"""Are two checkouts' images bit-identical? Renders the same cases with each and compares.

    python tools/compare_trees.py --base /tmp/main_checkout [--tree .] [--cases quick|all]

For a refactor that must not change behaviour: `git worktree add /tmp/base <commit>` of the
code before it, then this. Each checkout renders in its own process (its own mgl_gi and
glsl/ on the path, this interpreter's packages); every case renders its frames in order and
keeps `color`, `display` and every buffer the pipeline holds after each frame (both halves of
a history pair: `<name>@previous` is the other half, an older checkout's `<name>_next` or
`<name>_prev`). The report
says, per case and buffer, whether the two are equal byte for byte (NaNs compared as bytes)
and else the largest difference. Buffers only one side has (renamed or new) are listed.
Exit code 0 when every buffer both sides have is identical, 1 otherwise.

    python tools/compare_trees.py --base /tmp/main_checkout --time [--rounds 5] [--cases ...]

times the cases instead: the two checkouts run alternately, round after round, the first
of each pair alternating too (so the machine's load hits both alike), each run rendering the case's frames and then --frames
more (frame 0 compiles and is left out); per case the median over every timed frame of the
GL-timed pass sum, per side, and their ratio.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent

# name -> (scene, Renderer kwargs, frames, pass params as {pass: {field: value}}, environment)
CASES = {
    "paper_rnlm": ("scenes/paper_room.toml", {"width": 64, "height": 36}, [0, 1, 2, 3], {}, {}),
    "paper_rnlm_ao_do": ("scenes/paper_room.toml", {"width": 64, "height": 36}, [0, 1, 2],
                         {"ssao": {"enabled": True}, "ssdo": {"enabled": True}}, {}),
    "paper_rnlm_no_temporal": ("scenes/paper_room.toml", {"width": 48, "height": 27}, [0, 1, 2],
                               {"rnlm_temporal": {"reuse_history": False}}, {}),
    "paper_rnlm_no_spatial_jump": ("scenes/paper_room.toml", {"width": 48, "height": 27}, [0, 1, 5, 6],
                                   {"rnlm_spatial": {"radius": 0}}, {}),
    "paper_guides_weight": ("scenes/paper_room.toml", {"width": 48, "height": 27}, [0, 1],
                            {"ssao": {"enabled": True}, "ssdo": {"enabled": True},
                             "rnlm_spatial": {"guide_mode": "weight"}}, {}),
    "cornell_static_rnlm_ao_do": ("scenes/cornell.toml", {"width": 48, "height": 48}, [0, 1, 2],
                                  {"ssao": {"enabled": True}, "ssdo": {"enabled": True}}, {}),
    "glossy_svgf": ("scenes/glossy.toml", {"width": 48, "height": 32}, [0, 1, 2, 3], {}, {}),
    "paper_svgf_half": ("scenes/paper_room.toml", {"width": 48, "height": 27, "denoise": "svgf",
                                                   "precision": "half"}, [0, 1, 2], {}, {}),
    "cornell_ref_reinhard": ("scenes/cornell.toml", {"width": 40, "height": 40, "spp": 8, "exposure": 1.0,
                                                     "tonemap": "reinhard"}, [0], {}, {}),
    "glossy_aces_none": ("scenes/glossy.toml", {"width": 40, "height": 24, "denoise": "none",
                                                "tonemap": "aces", "exposure": -0.5}, [0, 1], {}, {}),
    "mesh_cornell_rnlm": ("scenes/mesh_cornell.toml", {"width": 40, "height": 40}, [0, 1], {}, {}),
    "mesh_cornell_ray": ("scenes/mesh_cornell.toml", {"width": 32, "height": 32, "denoise": "none"}, [0],
                         {"prepass": {"mesh_primary": "ray"}}, {}),
    "mandelbulb_none": ("scenes/mandelbulb.toml", {"width": 40, "height": 40, "denoise": "none"}, [0], {}, {}),
    "paper_rnlm_compute": ("scenes/paper_room.toml", {"width": 48, "height": 27}, [0, 1],
                           {"ssao": {"enabled": True}, "ssdo": {"enabled": True}}, {"MGL_GI_ENTRY": "compute"}),
    "glossy_svgf_compute": ("scenes/glossy.toml", {"width": 40, "height": 24, "denoise": "svgf"}, [0, 1], {},
                            {"MGL_GI_ENTRY": "compute"}),
    "cornell_oidn": ("scenes/cornell.toml", {"width": 32, "height": 32, "denoise": "oidn"}, [0], {}, {}),
    # a moving object (its velocity in the motion vectors, the reprojection, SSDO's samples) and,
    # with the frame jitter, in the temporal antialiasing's history
    "moving_rnlm_ao_do": ("scenes/moving_object.toml", {"width": 48, "height": 27}, [0, 1, 2, 9],
                          {"ssao": {"enabled": True}, "ssdo": {"enabled": True}}, {}),
    "moving_rnlm_jitter": ("scenes/moving_object.toml", {"width": 48, "height": 27, "frame_jitter": True},
                           [0, 1, 2, 3], {}, {}),
}
QUICK = ("paper_rnlm", "paper_rnlm_ao_do", "glossy_svgf", "cornell_ref_reinhard", "mesh_cornell_rnlm",
         "moving_rnlm_ao_do", "moving_rnlm_jitter")

# Runs inside the checkout under test: argv = checkout, case name, case JSON, output .npz.
_RENDER = r"""
import json, sys
import numpy as np
tree, name, spec, out = sys.argv[1:5]
sys.path.insert(0, tree)
import mgl_gi
from mgl_gi.pipeline import build_passes
scene_path, kwargs, frames, params = json.loads(spec)
classes = {p.name: type(p) for p in build_passes(kwargs.get("denoise") or "rnlm")}
if kwargs.get("denoise") != "oidn":
    classes.update({p.name: type(p) for p in build_passes("svgf")})
pass_params = {k: classes[k].Params(**v) for k, v in params.items()}
r = mgl_gi.Renderer(mgl_gi.load_scene(f"{tree}/{scene_path}"), pass_params=pass_params, **kwargs)
arrays = {}
for f in frames:
    r.render(f)
    pool = r.pipeline.buffers
    names = pool.names()
    for b in names:
        stem = b[:-5] if b.endswith(("_next", "_prev")) else None
        if stem in names:           # an older checkout's other half of a history pair
            arrays[f"{f}/{stem}@previous"] = r.pipeline.read(b)
            continue
        arrays[f"{f}/{b}"] = r.pipeline.read(b)
        if getattr(pool, "is_view", lambda n: False)(b):     # computed from other buffers: no storage
            continue
        spec = pool.spec(b)
        if getattr(spec, "history", False):
            arrays[f"{f}/{b}@previous"] = pool.read(b, previous=True)
np.savez(out, **arrays)
r.release()
"""


# Runs inside the checkout under test: argv = checkout, case JSON, frames to time; prints JSON ms.
_TIME = r"""
import json, sys
tree, spec, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
sys.path.insert(0, tree)
import mgl_gi
from mgl_gi.pipeline import build_passes
scene_path, kwargs, frames, params = json.loads(spec)
classes = {p.name: type(p) for p in build_passes(kwargs.get("denoise") or "rnlm")}
pass_params = {k: classes[k].Params(**v) for k, v in params.items()}
r = mgl_gi.Renderer(mgl_gi.load_scene(f"{tree}/{scene_path}"), pass_params=pass_params, **kwargs)
for f in range(n + 1):
    r.render(f)
print(json.dumps([s.total_ms for s in r.stats[1:]]))
r.release()
"""


def time_trees(base: Path, tree: Path, names, rounds: int, frames: int, size=None) -> dict:
    """{case: {"base": ms, "tree": ms, "ratio": tree / base}}, medians of interleaved runs."""
    import statistics
    samples = {n: {"base": [], "tree": []} for n in names}
    for i in range(rounds):
        for name in names:
            scene, kwargs, _frames, params, env = CASES[name]
            if size:
                kwargs = {**kwargs, "width": size[0], "height": size[1]}
            order = (("base", base), ("tree", tree))
            for side, root in (order if i % 2 == 0 else order[::-1]):     # who goes first alternates
                proc = subprocess.run([sys.executable, "-c", _TIME, str(root), json.dumps([scene, kwargs, [], params]),
                                       str(frames)], env={**os.environ, **env, "PYTHONPATH": str(root)},
                                      capture_output=True, text=True)
                if proc.returncode != 0:
                    raise SystemExit(f"{root}: timing {name} failed:\n{proc.stderr[-3000:]}")
                samples[name][side] += json.loads(proc.stdout.strip().splitlines()[-1])
    out = {}
    for name, s in samples.items():
        b, t = statistics.median(s["base"]), statistics.median(s["tree"])
        out[name] = {"base_ms": b, "tree_ms": t, "ratio": t / b, "frames_each": len(s["base"])}
    return out


def render_tree(tree: Path, names, out_dir: Path) -> dict[str, Path]:
    paths = {}
    for name in names:
        scene, kwargs, frames, params, env = CASES[name]
        out = out_dir / f"{name}.npz"
        proc = subprocess.run([sys.executable, "-c", _RENDER, str(tree), name,
                               json.dumps([scene, kwargs, frames, params]), str(out)],
                              env={**os.environ, **env, "PYTHONPATH": str(tree)}, capture_output=True, text=True)
        if proc.returncode != 0:
            raise SystemExit(f"{tree}: case {name} failed:\n{proc.stderr[-3000:]}")
        paths[name] = out
    return paths


def compare(a: Path, b: Path) -> tuple[list[str], list[str], list[str]]:
    """(identical buffers, lines about differing ones, names only one side has)."""
    za, zb = np.load(a), np.load(b)
    same, diff = [], []
    for key in sorted(set(za.files) & set(zb.files)):
        x, y = za[key], zb[key]
        if x.shape == y.shape and x.dtype == y.dtype and x.tobytes() == y.tobytes():
            same.append(key)
        else:
            d = np.nanmax(np.abs(x.astype(np.float64) - y.astype(np.float64))) if x.shape == y.shape else None
            diff.append(f"{key}: shapes {x.shape} {y.shape}, max |diff| {d}")
    only = [f"base only: {k}" for k in sorted(set(za.files) - set(zb.files))] + \
           [f"tree only: {k}" for k in sorted(set(zb.files) - set(za.files))]
    return same, diff, only


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", type=Path, required=True, help="the checkout before the change")
    ap.add_argument("--tree", type=Path, default=ROOT, help="the checkout after it (default: this one)")
    ap.add_argument("--cases", default="all", help="quick, all, or a comma-separated list of case names")
    ap.add_argument("--json", type=Path, help="also write the report as JSON")
    ap.add_argument("--time", action="store_true", help="time the cases (interleaved) instead of comparing images")
    ap.add_argument("--rounds", type=int, default=5, help="--time: alternations of the two checkouts (default 5)")
    ap.add_argument("--frames", type=int, default=8, help="--time: timed frames per run (default 8)")
    ap.add_argument("--size", help="--time: render at WxH instead of the cases' own sizes")
    args = ap.parse_args(argv)
    names = list(CASES) if args.cases == "all" else list(QUICK) if args.cases == "quick" else args.cases.split(",")
    unknown = [n for n in names if n not in CASES]
    if unknown:
        raise SystemExit(f"unknown case(s) {', '.join(unknown)} (cases: {', '.join(CASES)})")
    if args.time:
        size = tuple(int(v) for v in args.size.lower().split("x")) if args.size else None
        report = time_trees(args.base.resolve(), args.tree.resolve(), names, args.rounds, args.frames, size)
        print(f"{'case':30s} {'base ms':>9s} {'tree ms':>9s} {'tree/base':>9s}  (median GL ms per frame, "
              f"{args.rounds} interleaved rounds x {args.frames} frames)")
        for name, r in report.items():
            print(f"{name:30s} {r['base_ms']:9.2f} {r['tree_ms']:9.2f} {r['ratio']:9.3f}")
        if args.json:
            args.json.write_text(json.dumps(report, indent=1))
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "base").mkdir()
        (tmp / "tree").mkdir()
        base = render_tree(args.base.resolve(), names, tmp / "base")
        tree = render_tree(args.tree.resolve(), names, tmp / "tree")
        report, ok = {}, True
        for name in names:
            same, diff, only = compare(base[name], tree[name])
            ok &= not diff and bool(same)
            report[name] = {"identical": len(same), "different": diff, "one_side": only}
            status = "IDENTICAL" if not diff and same else "DIFFERENT"
            print(f"{name:30s} {status}: {len(same)} buffer-frames equal byte for byte, {len(diff)} differ"
                  + (f"; {len(only)} on one side only" if only else ""))
            for line in diff[:10] + only[:12]:
                print(f"    {line}")
    if args.json:
        args.json.write_text(json.dumps(report, indent=1))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

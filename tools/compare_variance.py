"""Noise of mgl_gi's raw path tracer against Mitsuba 3's at equal samples per pixel.

    python tools/compare_variance.py [--scene scenes/paper_room.toml] [--frames 10-23]
        [--size 160x90] [--spp 4 32] [--ref-spp 4096] [--light-selection auto uniform power importance]

For every frame: one high-spp Mitsuba reference (cached under --cache by scene content, frame,
size, spp and bounces), then mgl_gi and Mitsuba each at every --spp (box filter, max_depth =
bounces + 1, mgl_gi's raw estimate: jittered, denoise none), both scored against that reference:
relMSE ((x - y)^2 / (y^2 + 0.01), mgl_gi.metrics) and MSE, averaged over the frames. Prints per
spp the relMSE of each, their ratio (mgl_gi / Mitsuba: the aim is <= 1.2) and the MSE (variance)
ratio, and per channel the ratio of mgl_gi's image mean at --mean-spp to the reference's (all
frames pooled; aim: within 0.5%). --light-selection renders mgl_gi once per strategy
(mgl_gi/scene/light_selection.py), so they are compared on the same references.

A still scene (no camera path, nothing moving) has one reference for all frames, and its frames
are independent repetitions (the frame number enters the random numbers): a single frame's
relMSE ratio at 4 spp varies by ~10% from seed to seed, so give such scenes several frames.

--reference mgl_gi compares the strategies alone, against mgl_gi's own high-spp estimate, for
scenes Mitsuba cannot take (mirrors, SDF shapes, sun discs).

Mitsuba's variant: llvm_ad_rgb when DRJIT_LIBLLVM_PATH points at a usable libLLVM (see
/work/wt/notes/COMMON.md), else scalar_rgb (much slower with non-Lambert materials, whose
BSDF is a Python plugin: mgl_gi/reference.py). Times are of the render calls alone (mgl_gi:
Renderer.render; Mitsuba: mi.render after a warm-up render of the same scene).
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
from mgl_gi import metrics  # noqa: E402
from mgl_gi.io import atomic_write  # noqa: E402
from mgl_gi.passes.pathtrace import Pathtrace  # noqa: E402
from mgl_gi.reference import _mitsuba, to_mitsuba_dict  # noqa: E402
from mgl_gi.scene.features import scene_features  # noqa: E402
from mgl_gi.scene.light_selection import LIGHT_SELECTIONS  # noqa: E402


def frame_list(text: str) -> list[int]:
    """'10-23' or '10,12,14' or '5'."""
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b) + 1)) if b else [int(a)]
    return out


class MitsubaScene:
    """A loaded Mitsuba scene per frame (loading is the slow part: kept while rendering its spps)."""

    def __init__(self, scene, w, h, bounces):
        self.mi = _mitsuba()
        self.scene, self.w, self.h, self.bounces = scene, w, h, bounces
        self.frame, self.loaded = None, None

    def render(self, frame: int, spp: int, seed: int) -> tuple[np.ndarray, float]:
        mi = self.mi
        if self.frame != frame:
            self.loaded = mi.load_dict(to_mitsuba_dict(self.scene, self.w, self.h, 1, self.bounces, 0, frame))
            self.frame = frame
            np.asarray(mi.render(self.loaded, seed=0, spp=1))           # warm-up (JIT compilation)
        t0 = time.perf_counter()
        img = np.asarray(mi.render(self.loaded, seed=seed, spp=spp), dtype=np.float32)[..., :3]
        return img, time.perf_counter() - t0


class MglGiScene:
    """mgl_gi's own high-spp estimate as the reference (--reference mgl_gi: scenes Mitsuba cannot
    take, e.g. mirrors or SDF shapes), per-point importance selection, its own seed."""

    def __init__(self, scene, w, h, bounces):
        self.scene, self.w, self.h, self.bounces = scene, w, h, bounces

    def render(self, frame: int, spp: int, seed: int) -> tuple[np.ndarray, float]:
        r = mgl_gi.Renderer(self.scene, width=self.w, height=self.h, spp=spp, bounces=self.bounces, seed=seed,
                            jitter=True, denoise="none",
                            pass_params={"pathtrace": Pathtrace.Params(light_selection="importance")})
        t0 = time.perf_counter()
        img = r.render(frame, aovs=())["color"]
        seconds = time.perf_counter() - t0
        r.release()
        return img, seconds


def reference(ref, args, frame: int) -> np.ndarray:
    if not scene_features(ref.scene).has_motion:
        frame = 0                                   # every frame is the same image
    key = hashlib.sha1(Path(args.scene).read_bytes() + json.dumps(
        [args.size, args.bounces, args.ref_spp, frame, 1] + ([] if args.reference == "mitsuba" else ["mgl_gi"])
    ).encode()).hexdigest()[:12]
    path = Path(args.cache) / f"{Path(args.scene).stem}_{key}.npy"
    if path.is_file():
        return np.load(path)
    img, _ = ref.render(frame, args.ref_spp, seed=1_000_003)

    def save(tmp):
        with open(tmp, "wb") as f:
            np.save(f, img, allow_pickle=False)

    atomic_write(path, save)
    return img


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", default="scenes/paper_room.toml")
    ap.add_argument("--frames", default="10-23", help="e.g. 10-23 or 0,5,10")
    ap.add_argument("--size", default="160x90")
    ap.add_argument("--spp", type=int, nargs="+", default=[4, 32])
    ap.add_argument("--ref-spp", type=int, default=4096)
    ap.add_argument("--mean-spp", type=int, default=256, help="mgl_gi's spp for the mean ratio")
    ap.add_argument("--bounces", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--light-selection", nargs="+", default=["auto"], choices=LIGHT_SELECTIONS)
    ap.add_argument("--reference", choices=("mitsuba", "mgl_gi"), default="mitsuba",
                    help="who renders the reference; with mgl_gi, Mitsuba is not run at all")
    ap.add_argument("--cache", default=str(ROOT / ".cache" / "mitsuba_refs"))
    ap.add_argument("--json", help="write the figures as JSON")
    args = ap.parse_args(argv)
    w, h = map(int, args.size.lower().split("x"))
    frames = frame_list(args.frames)
    scene = mgl_gi.load_scene(args.scene)
    with_mitsuba = args.reference == "mitsuba"
    ms = MitsubaScene(scene, w, h, args.bounces) if with_mitsuba else None
    renderers = {}
    t_ref = time.perf_counter()
    refs = {f: reference(ms or MglGiScene(scene, w, h, args.bounces), args, f) for f in frames}
    t_ref = time.perf_counter() - t_ref
    rows = {("mitsuba", spp): [] for spp in args.spp}
    times = {}
    sums = {mode: [np.zeros(3), 0.0] for mode in args.light_selection}
    for frame in frames:
        for spp in args.spp:
            if with_mitsuba:
                img, sec = ms.render(frame, spp, seed=args.seed + 7919 * frame + 1)
                rows[("mitsuba", spp)].append((metrics.relmse(img, refs[frame]), metrics.mse(img, refs[frame])))
                times.setdefault(("mitsuba", spp), []).append(sec)
            for mode in args.light_selection:
                r = renderers.get((mode, spp))
                if r is None:
                    r = mgl_gi.Renderer(scene, width=w, height=h, spp=spp, bounces=args.bounces, seed=args.seed,
                                        jitter=True, denoise="none",
                                        pass_params={"pathtrace": Pathtrace.Params(light_selection=mode)},
                                        ctx=next(iter(renderers.values())).ctx if renderers else None)
                    r.render(frame, aovs=())                   # compiles the shaders
                    renderers[(mode, spp)] = r
                t0 = time.perf_counter()
                ours = r.render(frame, aovs=())["color"]
                times.setdefault((mode, spp), []).append(time.perf_counter() - t0)
                rows.setdefault((mode, spp), []).append((metrics.relmse(ours, refs[frame]),
                                                         metrics.mse(ours, refs[frame])))
        for mode in args.light_selection:
            r = renderers[(mode, args.spp[0])]
            r_mean = mgl_gi.Renderer(scene, width=w, height=h, spp=args.mean_spp, bounces=args.bounces,
                                     seed=args.seed + 1, jitter=True, denoise="none",
                                     pass_params={"pathtrace": Pathtrace.Params(light_selection=mode)},
                                     ctx=r.ctx)
            sums[mode][0] += r_mean.render(frame, aovs=())["color"].mean(axis=(0, 1))
            sums[mode][1] += 1
            r_mean.release()
    ref_mean = np.mean([refs[f].mean(axis=(0, 1)) for f in frames], axis=0)
    who = f"Mitsuba {ms.mi.variant()}" if with_mitsuba else "mgl_gi, importance selection"
    figures = {"scene": args.scene, "frames": args.frames, "size": [w, h], "bounces": args.bounces,
               "reference_spp": args.ref_spp, "reference": who, "reference_seconds": round(t_ref, 1), "rows": []}
    print(f"{args.scene}, frames {args.frames}, {w}x{h}, {args.bounces} bounces, reference {args.ref_spp} spp ({who})")
    print(f"{'light selection':<16}{'spp':>5}{'relMSE mgl_gi':>15}{'relMSE Mitsuba':>16}{'ratio':>8}"
          f"{'MSE ratio':>11}{'s/frame ours':>14}{'s/frame Mitsuba':>17}")
    nan = float("nan")
    for mode in args.light_selection:
        mean_ratio = (sums[mode][0] / sums[mode][1]) / ref_mean
        for spp in args.spp:
            ours = np.mean(rows[(mode, spp)], axis=0)
            theirs = np.mean(rows[("mitsuba", spp)], axis=0) if with_mitsuba else np.array([nan, nan])
            row = {"light_selection": mode, "spp": spp, "relmse_mgl_gi": float(ours[0]),
                   "relmse_mitsuba": float(theirs[0]), "relmse_ratio": float(ours[0] / theirs[0]),
                   "mse_ratio": float(ours[1] / theirs[1]), "mean_ratio_rgb": mean_ratio.round(5).tolist(),
                   "seconds_mgl_gi": float(np.median(times[(mode, spp)])),
                   "seconds_mitsuba": float(np.median(times[("mitsuba", spp)])) if with_mitsuba else nan}
            figures["rows"].append(row)
            print(f"{mode:<16}{spp:>5}{ours[0]:>15.4g}{theirs[0]:>16.4g}{row['relmse_ratio']:>8.3f}"
                  f"{row['mse_ratio']:>11.3f}{row['seconds_mgl_gi']:>14.3f}{row['seconds_mitsuba']:>17.3f}")
        print(f"{mode:<16} mean / reference per channel: {' '.join(f'{x:.4f}' for x in mean_ratio)}")
    for r in reversed(list(renderers.values())):     # the first made the context: released last
        r.release()
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(figures, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

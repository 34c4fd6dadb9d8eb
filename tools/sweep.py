#!/usr/bin/env python
"""The benchmark sweep: error against time for every method along a scene's camera path.

    PYTHONPATH=. python tools/sweep.py [--scene scenes/paper_room.toml ...] [--size 160x90]
        [--frames 16] [--orbit 20] [--path-speed 1] [--spp 1 2 4 8 16 32 64] [--methods rnlm svgf oidn ...]
        [--ref-spp 1024] [--reference box|centre] [--seeds 1] [--timing-rounds 21]
        [--workers 1 | --scheduler ADDRESS] [--out out/sweep] [--cache .cache/sweep]
    PYTHONPATH=. python tools/sweep.py --seeds 4 --out docs/results   # the README's results
    PYTHONPATH=. python tools/sweep.py --smoke --out /tmp/sweep     # tiny; what CI runs

The default scenes are the paper's study case (scenes/paper_room.toml) and a ball rolling
across a room with a camera cut (scenes/moving_object.toml). For each scene, each frame of its
camera path (frames 0 .. --frames - 1; an orbit for a scene without camera keys) gets a
many-spp reference: box-filtered (`--reference box`, the default: each sample through a
random point of its pixel, what Mitsuba, Cycles or a jittered renderer shows) or through the
pixel centres (`--reference centre`); no denoiser; cached under --cache by scene content,
reference kind, size, bounces, frame and spp. Each method renders the whole path in order
(temporal filters need their history) and every frame is compared with its reference: raw N
spp for each --spp (the equal-time curve, jittered for N > 1), and every method of METHODS:
RNLM as shipped, its ablations, SVGF and OIDN (when pyoidn imports), each on the same 1 spp
frames (pixel centres unless the method's settings say otherwise). Reported per method: median
ms per frame (the GL-timed sum of the passes, OIDN's CPU time included, timed apart from the
quality run: all methods interleaved frame by frame on one context for --timing-rounds
rounds, the compiling frame excluded; and the filter's share, without prepass, pathtrace and
compose), mean relMSE, PSNR, SSIM, FLIP over the frames, the temporal flicker
(mgl_gi.metrics.temporal_flicker) and, where the scene has them, the ghosting measures:
`trail_relmse`, the relMSE over the pixels a moving object uncovered in the last 3 frames
(their history is short or wrong), and `recover_frames`, the frames after a camera cut until
the error is back within 1.2x of its level before the cut. --seeds N renders each method's
path with seeds 0..N-1 and reports the means over them (each row keeps every seed's mean
relMSE and FLIP): one seed's numbers move by a few percent. Writes results.json,
results.md, and per scene error_vs_time_<scene>.png and error_per_frame_<scene>.png.

Jobs (references, then one per scene x method) are independent and run through Dask: a
LocalCluster by default, or the cluster at --scheduler ADDRESS (its workers need this
checkout on PYTHONPATH and --cache on a shared file system); each worker keeps its own
EGL context. The default is one local worker: on a small machine two workers would share
the cores and distort the times they measure. `--scheduler synchronous` runs the jobs in
this process, without Dask. Methods name their pass parameters as plain values (converted
in the job), so the sweep also runs on an older checkout that has some of them.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

METRICS = ("relmse", "psnr", "ssim", "flip")

# The filtered methods: name -> (denoiser, {pass: {parameter: value}}, Renderer keyword
# arguments), all on 1 spp frames. Raw N spp ("raw<N>", from --spp) is ("none", {}) at N spp.
# The RNLM ablations switch one stage off and change nothing else: SSAO and SSDO are options
# (off by default), radius 0 makes the spatial filter the identity (and levels 0 leaves out the
# young-history filter of the cold frames, a spatial filter too), reuse_history=False
# restarts the temporal recursion every frame (eq. 2's in-frame NLM alone), resolve off shows
# each pixel's centre surface (no antialiasing), -no-shadow-stop lets the filters' taps cross
# delta lights' shadow edges (glsl/lib/shadow.glsl), +corners gives the spatial filter's sparse
# window its outer ring's corners back (16 taps, the default before issue 13's stop 23; 12 now),
# and +jitter takes the frames through the frame jitter (Halton subpixel offsets) with the
# temporal antialiasing.
SHADOW_STOP_PASSES = ("rnlm_temporal", "rnlm_young", "rnlm_spatial")    # the filters with a shadow_stop
METHODS = {
    "rnlm": ("rnlm", {}, {}),
    "rnlm+ao/do": ("rnlm", {"ssao": {"enabled": True}, "ssdo": {"enabled": True}}, {}),
    "rnlm-no-spatial": ("rnlm", {"rnlm_spatial": {"radius": 0}, "rnlm_young": {"levels": 0}}, {}),
    "rnlm-no-temporal": ("rnlm", {"rnlm_temporal": {"reuse_history": False}}, {}),
    "rnlm-no-aa": ("rnlm", {"resolve": {"enabled": False}}, {}),
    "rnlm-no-shadow-stop": ("rnlm", {p: {"shadow_stop": False} for p in SHADOW_STOP_PASSES}, {}),
    "rnlm+corners": ("rnlm", {"rnlm_spatial": {"outer_corners": True}}, {}),
    "rnlm+jitter": ("rnlm", {}, {"frame_jitter": True}),
    "svgf": ("svgf", {}, {}),
    "oidn": ("oidn", {}, {}),
    "oidn+jitter": ("oidn", {}, {"frame_jitter": True}),
}
DEFAULT_SCENES = ("paper_room.toml", "moving_object.toml")
# Part of the reference cache's key: bump it when the way references are made changes
# (2: references are the raw estimate, denoise="none"; before, the default denoiser ran).
REFERENCE_VERSION = 2
REFERENCES = ("box", "centre")


# ------------------------------------------------------------------ scenes ------

def faster_keys(keys, speed: float):
    """Camera keys `speed` times faster: key frame f at round(f / speed), each after the one before."""
    out = []
    for k in keys:
        frame = int(round(k.frame / speed))
        out.append(replace(k, frame=max(frame, out[-1].frame + 1) if out else frame))
    return tuple(out)


def load_path_scene(spec: dict):
    """The scene of a job: the file, with an orbit camera path when it has none of its own, its
    camera keys `path_speed` times faster where that is given (a fast camera)."""
    import mgl_gi
    from mgl_gi.scene import model as m
    scene = mgl_gi.load_scene(spec["scene"])
    if spec.get("bounces") is not None:
        scene = scene.with_render(bounces=spec["bounces"])
    orbit = spec.get("orbit") or 0.0
    if orbit and not scene.camera.keys:
        cam = scene.camera
        keys = []
        for frame, deg in ((0, 0.0), (max(spec["frames"] - 1, 1), orbit)):
            a = math.radians(deg)
            d = np.subtract(cam.position, cam.look_at)
            rot = (d[0] * math.cos(a) + d[2] * math.sin(a), d[1], -d[0] * math.sin(a) + d[2] * math.cos(a))
            pos = tuple(float(c + r) for c, r in zip(cam.look_at, rot))
            keys.append(m.CameraKey(frame, pos, cam.look_at))
        scene = replace(scene, camera=replace(cam, keys=tuple(keys)))
    speed = spec.get("path_speed") or 1.0
    if speed != 1.0 and scene.camera.keys:
        scene = replace(scene, camera=replace(scene.camera, keys=faster_keys(scene.camera.keys, speed)))
    return scene


def scene_key(spec: dict) -> str:
    """Stem and a hash of what changes the images: file content, orbit, bounces, frames (orbit
    speed), path speed, the reference kind (a box-filtered one keeps the key it always had, and
    so does the path at its own speed)."""
    text = Path(spec["scene"]).read_bytes()
    parts = [spec.get("orbit") or 0.0, spec.get("bounces"), spec["frames"] if spec.get("orbit") else 0,
             REFERENCE_VERSION]
    if spec.get("reference", "box") != "box":
        parts.append(spec["reference"])
    if (spec.get("path_speed") or 1.0) != 1.0:
        parts.append(["path_speed", spec["path_speed"]])
    extra = json.dumps(parts)
    digest = hashlib.sha1(text + extra.encode()).hexdigest()[:10]
    return f"{Path(spec['scene']).stem}-{digest}"


# ---------------------------------------------------------- worker side ------

_LOCAL_CTX = None


def worker_context():
    """This worker's own GL context, created on its first job and kept on the Dask worker."""
    global _LOCAL_CTX
    try:
        from distributed import get_worker
        holder = get_worker()
    except Exception:                   # not in a Dask worker (synchronous runs)
        holder = None
    ctx = getattr(holder, "_mgl_gi_ctx", None) if holder is not None else _LOCAL_CTX
    if ctx is None:
        from mgl_gi.gl.context import create_context
        ctx = create_context()
        if holder is not None:
            holder._mgl_gi_ctx = ctx
        else:
            _LOCAL_CTX = ctx
    return ctx


def reference_job(spec: dict, frame: int, spp: int, cache: str) -> dict:
    """Renders (or finds in the cache) the many-spp reference of one frame."""
    import mgl_gi
    from mgl_gi.io import atomic_write
    w, h = spec["size"]
    path = Path(cache) / f"{scene_key(spec)}_{w}x{h}_f{frame}_s{spp}.npy"
    if path.is_file():
        return {"frame": frame, "path": str(path), "cached": True, "seconds": 0.0}
    t0 = time.perf_counter()
    r = mgl_gi.Renderer(load_path_scene(spec), width=w, height=h, spp=spp, jitter=spec.get("reference", "box") == "box",
                        denoise="none", ctx=worker_context())
    img = r.render(frame, aovs=())["color"]
    r.release()

    def save(tmp):
        with open(tmp, "wb") as f:
            np.save(f, img.astype(np.float32), allow_pickle=False)

    atomic_write(path, save)            # a killed job leaves no half-written reference
    return {"frame": frame, "path": str(path), "cached": False, "seconds": time.perf_counter() - t0}


def seed_list(seeds: int) -> list[int] | None:
    """The seeds of --seeds N as a job spec holds them: 0..N-1, or None for one run with the
    renderer's default seed (N = 1)."""
    return list(range(seeds)) if seeds > 1 else None


def method_settings(method: str) -> dict:
    """Renderer keyword arguments of a method name: raw<N> (N spp, no denoiser) or a METHODS name
    (pass parameters as plain values: `renderer_arguments` makes them Params)."""
    if method.startswith("raw") and method[3:].isdigit():
        return {"spp": int(method[3:]), "denoise": "none"}
    if method not in METHODS:
        raise KeyError(f"unknown method '{method}' (choose from raw<N>, {', '.join(METHODS)})")
    denoise, params, extra = METHODS[method]
    return {"spp": 1, "denoise": denoise, "pass_params": {k: dict(v) for k, v in params.items()}, **extra}


def renderer_arguments(settings: dict) -> dict:
    """`settings` with its plain pass parameters made into each pass's Params (of this checkout)."""
    kw = dict(settings)
    plain = kw.pop("pass_params", None) or {}
    if plain:
        from mgl_gi.pipeline import build_passes
        classes = {p.name: type(p) for p in build_passes(kw.get("denoise", "rnlm"))}
        kw["pass_params"] = {name: classes[name].Params(**values) for name, values in plain.items()}
    return kw


def method_job(spec: dict, method: str, settings: dict, refs: list[str]) -> dict:
    """Renders the camera path with one method (Renderer keyword arguments `settings`), once
    per seed of spec["seeds"] (one run with the renderer's default seed without it); per-frame
    metrics against the references, averaged over the seeds (the flicker and the trail too; the
    frames to recover from the seeds' mean per-frame relMSE). Its times are in timing_job."""
    import mgl_gi
    from mgl_gi import metrics
    w, h = spec["size"]
    frames = spec["frames"]
    scene = load_path_scene(spec)
    refs_img = [np.load(p) for p in refs]
    seeds = spec.get("seeds") or [None]
    runs = []
    for seed in seeds:
        r = mgl_gi.Renderer(scene, width=w, height=h, seed=seed, ctx=worker_context(), **renderer_arguments(settings))
        pass_names = r.pipeline.pass_names
        images = [r.render(frame, aovs=())["color"] for frame in range(frames)]
        r.release()
        per_frame = []
        for frame, (img, ref) in enumerate(zip(images, refs_img)):
            vals = metrics.compare(img, ref)
            per_frame.append({"frame": frame, **{k: vals[k] for k in METRICS}, "nonfinite": vals["nonfinite"]})
        flicker = metrics.temporal_flicker(images, refs_img) if frames > 1 else math.nan
        motion = motion_measures(spec, scene, images, refs_img, [f["relmse"] for f in per_frame])
        runs.append((per_frame, flicker, motion))
    per_frame = [{"frame": f, **{k: _mean([run[0][f][k] for run in runs]) for k in METRICS},
                  "nonfinite": sum(run[0][f]["nonfinite"] for run in runs)} for f in range(frames)]
    motion = runs[0][2]
    if len(runs) > 1:
        motion = motion_measures(spec, scene, None, refs_img, [f["relmse"] for f in per_frame])
        trails = [run[2]["trail_relmse"] for run in runs if run[2]["trail_relmse"] is not None]
        motion["trail_relmse"] = _mean(trails) if trails else None
        motion["trail_pixels"] = runs[0][2]["trail_pixels"]
    row = {"scene": Path(spec["scene"]).stem, "method": method, "frames": frames, "passes": pass_names,
           **{k: _mean([f[k] for f in per_frame]) for k in METRICS},
           "flicker": _mean([run[1] for run in runs]), "nonfinite": sum(f["nonfinite"] for f in per_frame), **motion,
           "per_frame": per_frame}
    if len(runs) > 1:          # each seed's mean over the frames, for their spread
        row["seeds"] = len(runs)
        row["relmse_seeds"] = [_mean([f["relmse"] for f in run[0]]) for run in runs]
        row["flip_seeds"] = [_mean([f["flip"] for f in run[0]]) for run in runs]
    return row


def camera_cuts(scene, frames: int, jump: float = 0.5, turn_deg: float = 20.0) -> list[int]:
    """The frames whose camera jumped from the frame before: moved more than `jump` metres or
    turned more than `turn_deg` degrees (a cut: no history is valid anywhere)."""
    cuts = []
    for f in range(1, frames):
        a, b = scene.camera.at(f - 1), scene.camera.at(f)
        da = np.subtract(a.look_at, a.position)
        db = np.subtract(b.look_at, b.position)
        cos = float(np.dot(da, db) / (np.linalg.norm(da) * np.linalg.norm(db)))
        if np.linalg.norm(np.subtract(a.position, b.position)) > jump or cos < math.cos(math.radians(turn_deg)):
            cuts.append(f)
    return cuts


def motion_measures(spec: dict, scene, images: list | None, refs: list, per_frame_relmse: list,
                    window: int = 3) -> dict:
    """Ghosting and lag: `trail_relmse`, the mean relMSE over the pixels that show a static object
    but showed a moving one (velocity != 0) in one of the `window` frames before, over the frames
    with no cut among those (None without a moving object, or without `images`: the cuts and
    frames to recover alone); `recover_frames` (per cut): frames after the cut until the frame's
    relMSE is within 1.2x of the frame's before the cut (None: not within the path)."""
    import mgl_gi
    moving = {i for i, o in enumerate(scene.objects) if any(getattr(o, "velocity", (0, 0, 0)))}
    cuts = camera_cuts(scene, len(per_frame_relmse))
    out = {"cuts": cuts, "trail_relmse": None, "trail_pixels": 0,
           "recover_frames": [None] * len(cuts)}
    for k, c in enumerate(cuts):
        before = per_frame_relmse[c - 1]
        after = [f for f in range(c, len(per_frame_relmse)) if per_frame_relmse[f] <= 1.2 * before]
        out["recover_frames"][k] = after[0] - c if after else None
    if not moving or images is None:
        return out
    w, h = spec["size"]
    r = mgl_gi.Renderer(scene, width=w, height=h, denoise="none", ctx=worker_context())
    ids = [r.render(f, aovs=("object_id",))["object_id"] for f in range(len(images))]
    r.release()
    num, count = 0.0, 0
    for f in range(window, len(images)):
        if any(f - window < c <= f for c in cuts):
            continue
        was = np.zeros(ids[f].shape, bool)
        for g in range(f - window, f):
            was |= np.isin(ids[g], list(moving))
        trail = was & ~np.isin(ids[f], list(moving))
        if trail.any():
            e = ((images[f].astype(np.float64) - refs[f]) ** 2 / (refs[f].astype(np.float64) ** 2 + 0.01)).mean(-1)
            num += float(e[trail].sum())
            count += int(trail.sum())
    out["trail_relmse"] = num / count if count else None
    out["trail_pixels"] = count
    return out


# Passes that every method runs (the frame's G-buffer, samples and display); the rest is the filter.
FRAME_PASSES = ("prepass", "pathtrace", "compose")


def timing_job(spec: dict, settings: dict[str, dict], rounds: int) -> dict:
    """Times every method on one context, interleaved: each round renders the next frame of
    the path with each method in turn, so the load of a shared machine hits all of them alike
    and their ratios come from the same run. One renderer per method keeps its own history;
    the path repeats (its first frame then restarts the temporal filters, for every method).
    Frame 0 (compiling the shaders) is not timed."""
    import mgl_gi
    w, h = spec["size"]
    frames = spec["frames"]
    scene = load_path_scene(spec)
    renderers = {m: mgl_gi.Renderer(scene, width=w, height=h, ctx=worker_context(), **renderer_arguments(kw))
                 for m, kw in settings.items()}
    for r in renderers.values():
        r.render(0, aovs=())
    for k in range(rounds):
        frame = (k + 1) % frames
        for r in renderers.values():
            r.render(frame, aovs=())
    out = {}
    for m, r in renderers.items():
        stats = r.stats[1:] or r.stats      # a single frame: its time, compile included
        passes = {}
        for st in stats:
            for name, v in st.passes.items():
                passes.setdefault(name, []).append(v)
        pass_ms = {name: statistics.median(v) for name, v in passes.items()}
        out[m] = {"ms_per_frame": statistics.median(st.total_ms for st in stats),
                  "wall_ms_per_frame": statistics.median(st.wall_ms for st in stats),
                  "filter_ms": statistics.median(sum(v for n, v in st.passes.items() if n not in FRAME_PASSES)
                                                 for st in stats),
                  "timing_samples": len(stats), "pass_ms": pass_ms}
        r.release()
    return out


def _mean(values):
    vals = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    if any(math.isinf(v) for v in vals):
        finite = [v for v in vals if not math.isinf(v)]
        return statistics.fmean(finite) if finite else math.inf
    return statistics.fmean(vals) if vals else math.nan


# ---------------------------------------------------------- driver side ------

class Synchronous:
    """Runs jobs in this process with the subset of dask.distributed.Client that the sweep uses."""

    class _Done:
        def __init__(self, value):
            self.value = value

        def result(self):
            return self.value

    def submit(self, fn, *args, **kwargs):
        kwargs.pop("pure", None)
        return self._Done(fn(*args, **kwargs))

    def gather(self, futures):
        return [f.result() for f in futures]

    def close(self):
        pass


def make_client(args):
    if args.scheduler == "synchronous":
        return Synchronous(), None
    try:
        from distributed import Client, LocalCluster
    except ImportError as e:
        raise SystemExit(f"sweep: dask.distributed is not installed ({e}); pip install 'dask[distributed]' "
                         f"or use --scheduler synchronous")
    if args.scheduler:
        return Client(args.scheduler), None
    # Spawned workers import mgl_gi from this checkout.
    os.environ["PYTHONPATH"] = os.pathsep.join([str(ROOT), str(ROOT / "tools")] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])
    cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=None,
                           host="127.0.0.1")
    return Client(cluster), cluster


def methods_for(args) -> tuple[list[str], dict]:
    """The method names, and {skipped method: reason}."""
    skipped = {}
    methods = [f"raw{n}" for n in args.spp]
    for name in (list(METHODS) if args.methods is None else args.methods):
        if name not in METHODS:
            raise SystemExit(f"sweep: unknown method '{name}' (choose from {', '.join(METHODS)})")
        if METHODS[name][0] == "oidn":
            from mgl_gi.passes.oidn import oidn_available
            ok, why = oidn_available()
            if not ok:
                skipped[name] = why
                continue
        methods.append(name)
    return methods, skipped


def run_sweep(args) -> dict:
    methods, skipped = methods_for(args)
    specs = [{"scene": str(Path(s).resolve()), "size": list(args.size), "frames": args.frames, "orbit": args.orbit,
              "bounces": args.bounces, "reference": args.reference, "path_speed": args.path_speed,
              "seeds": seed_list(args.seeds)} for s in args.scene]
    for spec in specs:                  # fail here, with one line, before any job starts
        load_path_scene(spec)
    client, cluster = make_client(args)
    t0 = time.perf_counter()
    try:
        ref_futures = {(i, f): client.submit(reference_job, spec, f, args.ref_spp, args.cache, pure=False)
                       for i, spec in enumerate(specs) for f in range(spec["frames"])}
        refs = {k: fut.result() for k, fut in ref_futures.items()}
        futures = [client.submit(method_job, spec, m, method_settings(m),
                                 [refs[(i, f)]["path"] for f in range(spec["frames"])], pure=False)
                   for i, spec in enumerate(specs) for m in methods]
        rows = client.gather(futures)
        # Times last, one scene at a time, on one worker with nothing else running.
        for i, spec in enumerate(specs):
            times = client.submit(timing_job, spec, {m: method_settings(m) for m in methods},
                                  args.timing_rounds, pure=False).result()
            for row in rows[i * len(methods):(i + 1) * len(methods)]:
                row.update(times[row["method"]])
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    from mgl_gi.gl.context import context_info
    info = context_info(worker_context())
    return {"meta": {"size": f"{args.size[0]}x{args.size[1]}", "frames": args.frames, "orbit": args.orbit,
                     "path_speed": args.path_speed, "seeds": args.seeds, "ref_spp": args.ref_spp,
                     "reference": args.reference, "timing_rounds": args.timing_rounds,
                     "renderer": info.get("GL_RENDERER", "?"),
                     "scheduler": args.scheduler or f"LocalCluster({args.workers} worker)",
                     "seconds": time.perf_counter() - t0,
                     "references_rendered": sum(not r["cached"] for r in refs.values()),
                     "references_cached": sum(r["cached"] for r in refs.values()), "skipped": skipped},
            "rows": rows}


def _fmt(v, spec=".4g"):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    if isinstance(v, float) and math.isinf(v):
        return "inf"
    return format(v, spec)


def markdown(result: dict) -> str:
    meta, rows = result["meta"], result["rows"]
    lines = [f"Sweep: {meta['size']}, {meta['frames']} frames, orbit {meta['orbit']} deg, reference {meta['ref_spp']} spp "
             f"({meta.get('reference', 'box')}), "
             + (f"camera keys {meta['path_speed']:g}x faster, " if meta.get("path_speed", 1.0) != 1.0 else "")
             + f"{meta['renderer']}. ms per frame: median of the GL-timed pass sums over {meta['timing_rounds']} "
             f"interleaved rounds; filter ms: its passes alone (no prepass, pathtrace, compose); errors: means over "
             f"the frames" + (f" and over seeds 0-{meta['seeds'] - 1}" if meta.get("seeds", 1) > 1 else "") + ".", ""]
    for scene in sorted({r["scene"] for r in rows}):
        sub = [r for r in rows if r["scene"] == scene]
        oidn = next((r["ms_per_frame"] for r in sub if r["method"] == "oidn"), None)
        ghosts = any(r.get("trail_relmse") is not None or r.get("cuts") for r in sub)
        head = ("| method | ms/frame | filter ms | relMSE | PSNR (dB) | SSIM | FLIP | flicker |" +
                (" ms / OIDN ms |" if oidn else "") + (" trail relMSE | frames to recover |" if ghosts else ""))
        lines += [f"### {scene}", "", head, "|---" * (head.count("|") - 1) + "|"]
        for r in sub:
            cells = [r["method"], _fmt(r["ms_per_frame"], ".2f"), _fmt(r["filter_ms"], ".2f"), _fmt(r["relmse"]),
                     _fmt(r["psnr"], ".2f"),
                     _fmt(r["ssim"], ".4f"), _fmt(r["flip"], ".4f"), _fmt(r["flicker"])]
            if oidn:
                cells.append(_fmt(r["ms_per_frame"] / oidn, ".3f"))
            if ghosts:
                rec = r.get("recover_frames") or []
                cells += [_fmt(r.get("trail_relmse")),
                          ", ".join("> path" if x is None else str(x) for x in rec) or "n/a"]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
        lines += aims(sub)
    if meta["skipped"]:
        lines += ["Skipped: " + "; ".join(f"{k}: {v}" for k, v in meta["skipped"].items()), ""]
    return "\n".join(lines)


def raw_at(rows: list[dict], ms: float, key: str = "relmse") -> float:
    """The raw N spp curve's error at `ms` per frame (log-log interpolation; nan outside it)."""
    raw = sorted((r for r in rows if r["method"].startswith("raw")), key=lambda r: r["ms_per_frame"])
    for a, b in zip(raw, raw[1:]):
        if a["ms_per_frame"] <= ms <= b["ms_per_frame"] and a[key] > 0 and b[key] > 0:
            t = math.log(ms / a["ms_per_frame"]) / math.log(b["ms_per_frame"] / a["ms_per_frame"])
            return math.exp(math.log(a[key]) + t * (math.log(b[key]) - math.log(a[key])))
    return math.nan


def aims(rows: list[dict]) -> list[str]:
    """The aims, stated from the rows: the default reconstruction's relMSE and FLIP below OIDN's
    (the better of OIDN on pixel centres and on the jittered frames), its filter at most the
    path trace's time and a third of OIDN's; against SVGF at equal cost; the raw N spp curve's
    relMSE at each one's cost."""
    by = {r["method"]: r for r in rows}
    rnlm = by.get("rnlm")
    if rnlm is None:
        return []
    out = []
    peers = [by[m] for m in ("oidn", "oidn+jitter") if m in by]
    if peers:
        best = min(peers, key=lambda r: r["relmse"])
        oidn = by.get("oidn", best)
        below = rnlm["relmse"] < best["relmse"] and rnlm["flip"] < min(p["flip"] for p in peers)
        out.append(f"- RNLM against OIDN ({best['method']}, the lower relMSE of its runs): relMSE "
                   f"{_fmt(rnlm['relmse'])} vs {_fmt(best['relmse'])}, FLIP {_fmt(rnlm['flip'], '.4f')} vs "
                   f"{_fmt(min(p['flip'] for p in peers), '.4f')} (both below: {'holds' if below else 'does not hold'}).")
        trace = rnlm.get("pass_ms", {}).get("pathtrace")
        third = rnlm["filter_ms"] <= oidn["filter_ms"] / 3.0
        cheap = trace is not None and rnlm["filter_ms"] <= trace
        out.append(f"- RNLM's filter {rnlm['filter_ms']:.2f} ms: {rnlm['filter_ms'] / oidn['filter_ms']:.3f} of OIDN's "
                   f"{oidn['filter_ms']:.2f} ms (aim <= 1/3: {'holds' if third else 'does not hold'}), "
                   + (f"{rnlm['filter_ms'] / trace:.3f} of the path trace's {trace:.2f} ms (aim <= 1: "
                      f"{'holds' if cheap else 'does not hold'})." if trace else "path trace not timed."))
    if "svgf" in by:
        sv = by["svgf"]
        better = rnlm["relmse"] < sv["relmse"]
        cheaper = rnlm["ms_per_frame"] <= sv["ms_per_frame"]
        verdict = ("holds" if better and cheaper else
                   "not shown: RNLM has the lower error but costs more" if better else "does not hold")
        out.append(f"- RNLM against SVGF: relMSE {_fmt(rnlm['relmse'])} vs {_fmt(sv['relmse'])}, "
                   f"FLIP {_fmt(rnlm['flip'], '.4f')} vs {_fmt(sv['flip'], '.4f')}, at {rnlm['ms_per_frame']:.2f} vs "
                   f"{sv['ms_per_frame']:.2f} ms per frame (better at no more cost: {verdict}).")
    for name in ("rnlm", "svgf"):
        if name in by:
            out.append(f"- raw N spp at {name}'s cost ({by[name]['ms_per_frame']:.2f} ms): relMSE "
                       f"{_fmt(raw_at(rows, by[name]['ms_per_frame']))} (interpolated on the raw curve).")
    return out + [""] if out else []


def _finish_plot(plt, fig, ax, path: Path, title: str, xlabel: str, ylabel: str) -> str:
    """Log-scale y, labels, grid and legend; saves the figure and returns its path."""
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


def plots(result: dict, out: Path) -> list[str]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    written = []
    rows = result["rows"]
    for scene in sorted({r["scene"] for r in rows}):
        sub = [r for r in rows if r["scene"] == scene]
        raw = sorted((r for r in sub if r["method"].startswith("raw")), key=lambda r: int(r["method"][3:]))
        filtered = [r["method"] for r in sub if not r["method"].startswith("raw")]
        colour = {"raw1": "0.4", **{m: f"C{i}" for i, m in enumerate(filtered)}}   # the same in both plots
        fig, ax = plt.subplots(figsize=(6.4, 4.4))
        if raw:
            ax.plot([r["ms_per_frame"] for r in raw], [r["relmse"] for r in raw], "o-", color="0.4",
                    label="raw N spp (equal time)")
            for r in raw:
                ax.annotate(r["method"][3:], (r["ms_per_frame"], r["relmse"]), textcoords="offset points",
                            xytext=(3, 3), fontsize=7, color="0.3")
        for r in sub:
            if not r["method"].startswith("raw"):
                ax.plot([r["ms_per_frame"]], [r["relmse"]], "s", markersize=8, color=colour[r["method"]],
                        label=r["method"])
        ax.set_xscale("log")
        written.append(_finish_plot(plt, fig, ax, out / f"error_vs_time_{scene}.png", f"{scene}: error against time",
                                    "ms per frame (median)", "relMSE (mean over frames)"))

        fig, ax = plt.subplots(figsize=(6.4, 4.4))
        for r in sub:
            if r["method"] in ("raw1",) or not r["method"].startswith("raw"):
                ax.plot([f["frame"] for f in r["per_frame"]], [f["relmse"] for f in r["per_frame"]], ".-",
                        color=colour[r["method"]], label=r["method"])
        written.append(_finish_plot(plt, fig, ax, out / f"error_per_frame_{scene}.png",
                                    f"{scene}: error per frame along the path", "frame", "relMSE"))
    return written


def _json_safe(obj):
    if isinstance(obj, float) and not math.isfinite(obj):
        return None if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    return obj


def _size(text: str) -> tuple[int, int]:
    # Not mgl_gi.options.image_size: tools/compare_error.py runs this module beside earlier
    # checkouts' mgl_gi, which may not have it.
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, got {text!r}") from None
    return w, h


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", nargs="+", default=[str(ROOT / "scenes" / name) for name in DEFAULT_SCENES])
    ap.add_argument("--size", type=_size, default=(160, 90))
    ap.add_argument("--frames", type=int, default=16)
    ap.add_argument("--orbit", type=float, default=20.0,
                    help="degrees the camera orbits its look_at over the frames, for scenes without camera keys")
    ap.add_argument("--path-speed", type=float, default=1.0,
                    help="the scene's camera keys this many times faster (key frame f at f / N): a fast camera")
    ap.add_argument("--bounces", type=int, default=None, help="override the scene's bounces")
    ap.add_argument("--spp", type=int, nargs="+", default=[1, 2, 4, 8, 16, 32, 64], help="raw N spp methods")
    ap.add_argument("--methods", nargs="*", default=None, help=f"default: all of {', '.join(METHODS)}")
    ap.add_argument("--ref-spp", type=int, default=1024)
    ap.add_argument("--seeds", type=int, default=1,
                    help="render every method's path with seeds 0..N-1 and average the errors over them (one "
                         "seed's 16 frames move relMSE by a few percent; default 1: the renderer's default seed)")
    ap.add_argument("--reference", choices=REFERENCES, default="box",
                    help="box: each reference sample through a random point of its pixel (a box filter, "
                         "the default); centre: through the pixel centres")
    ap.add_argument("--timing-rounds", type=int, default=21, help="timed frames per method (interleaved)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--scheduler", default=None, help="a Dask scheduler ADDRESS, or 'synchronous'")
    ap.add_argument("--out", default=str(ROOT / "out" / "sweep"))
    ap.add_argument("--cache", default=str(ROOT / ".cache" / "sweep"))
    ap.add_argument("--smoke", action="store_true",
                    help="the fastest setting (CI): 32x18, 2 frames, raw 1 and 2 spp, every method, "
                         "16-spp references")
    ap.add_argument("--no-plots", action="store_true")
    args = ap.parse_args(argv)
    if args.smoke:
        args.size, args.frames, args.spp, args.ref_spp, args.timing_rounds = (32, 18), 2, [1, 2], 16, 1
    if args.frames < 1 or min(args.size) < 1 or args.ref_spp < 1 or min(args.spp) < 1 or args.timing_rounds < 1 \
            or args.seeds < 1:
        ap.error("--frames, --size, --ref-spp, --spp, --seeds and --timing-rounds must be positive")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    from mgl_gi.errors import MglGiError
    try:
        result = run_sweep(args)
    except MglGiError as e:
        print(f"sweep: {e}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(_json_safe(result), indent=1))
    md = markdown(result)
    (out / "results.md").write_text(md)
    if not args.no_plots:
        result["meta"]["plots"] = plots(result, out)
    print(md)
    print(f"wrote {out / 'results.json'}, {out / 'results.md'}" + ("" if args.no_plots else ", plots") +
          f" in {result['meta']['seconds']:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())

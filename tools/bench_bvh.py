"""Benchmark of the triangle-mesh path: BVH build, ray cost against triangle count, raster vs
ray-traced primary visibility, and one full frame of a million-triangle scene.

    PYTHONPATH=. python tools/bench_bvh.py                 # 1k and 1M triangles, 320x180, 21 runs
    PYTHONPATH=. python tools/bench_bvh.py --small 1024 --large 65536 --runs 5 --width 160 --height 90

The same torus (trimesh.creation.torus) is tessellated twice, written as binary PLY with
vertex normals, and placed in the same scene (floor, sun, fixed camera). For each size:

- load (scene file + trimesh read), build (placement + binned-SAH BVH), pack (std430) times;
  peak memory of the build (tracemalloc: NumPy's allocations) and the GPU bytes per triangle;
- per-ray time of primary rays through the BVH (the prepass with mesh_primary="ray",
  time / pixels) and of incoherent rays (the raycast kernel, random rays from points around
  the torus), medians of --runs runs;
- the prepass with mesh_primary="raster" against "ray" (the hybrid against all rays);
- one full frame (prepass with the default mesh_primary "auto", 1 spp path trace with
  4 bounces, compose) at each size.

Ratios (large / small) are taken within the same run. Timings on llvmpipe count CPU time
between glFinish calls; the machine may be shared, so only the ratios are meaningful.
"""
from __future__ import annotations

import argparse
import json
import resource
import statistics
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

SCENE = """
[render]
width = {w}
height = {h}
spp = 1
bounces = 4
[camera]
position = [0.0, 1.6, 3.2]
look_at = [0.0, 0.45, 0.0]
fov_y = 40.0
[materials.white]
albedo = [0.7, 0.7, 0.7]
specular = 0.0
[materials.clay]
albedo = [0.8, 0.5, 0.3]
roughness = 0.6
[[objects]]
shape = "plane"
point = [0.0, 0.0, 0.0]
normal = [0.0, 1.0, 0.0]
material = "white"
[[objects]]
shape = "mesh"
file = "{file}"
translate = [0.0, 0.45, 0.0]
scale = 0.7
rotate_y = 20.0
material = "clay"
[[lights]]
kind = "sun"
direction = [0.4, 1.0, 0.6]
irradiance = [3.0, 3.0, 3.0]
angle = 2.0
"""


def torus_sections(triangles: int) -> tuple[int, int]:
    """Major x minor sections (2:1) giving about `triangles` (= 2 * major * minor)."""
    minor = max(3, int(round(np.sqrt(triangles / 4.0))))
    return 2 * minor, minor


def write_torus(folder: Path, triangles: int) -> tuple[Path, int]:
    import trimesh
    major, minor = torus_sections(triangles)
    m = trimesh.creation.torus(major_radius=0.6, minor_radius=0.25, major_sections=major, minor_sections=minor)
    # Lay it flat (ring in XZ): rotate the +Z axis onto +Y.
    m.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))
    f = folder / f"torus_{len(m.faces)}.ply"
    m.export(f, vertex_normal=True)
    return f, len(m.faces)


def median_ms(fn, runs: int) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def bench_size(ctx, folder: Path, triangles: int, args) -> dict:
    import mgl_gi
    from mgl_gi.gl.raycast import RayCaster
    from mgl_gi.passes.prepass import Prepass
    from mgl_gi.scene.gpu import clear_mesh_caches, pack_scene
    from mgl_gi.scene.mesh import mesh_geometry

    out: dict = {}
    f, n = write_torus(folder, triangles)
    out["triangles"] = n
    scene_file = folder / f"scene_{n}.toml"
    scene_file.write_text(SCENE.format(w=args.width, h=args.height, file=f.name))
    clear_mesh_caches()
    t0 = time.perf_counter()
    scene = mgl_gi.load_scene(scene_file)                 # reads the PLY (trimesh)
    out["load_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    geom = mesh_geometry(scene.objects[1])                # placement + BVH
    out["build_s"] = time.perf_counter() - t0
    out["bvh_nodes"], out["bvh_depth"] = len(geom.bvh.nodes), geom.bvh.depth
    t0 = time.perf_counter()
    packed = pack_scene(scene)
    out["pack_s"] = time.perf_counter() - t0
    out["gpu_bytes_per_triangle"] = sum(a.nbytes for a in (packed.mesh_data.nodes, packed.mesh_data.triangles,
                                                           packed.mesh_data.normals)) / n
    if args.memory:
        from mgl_gi.scene import mesh as mesh_module
        mesh_module._GEOMETRY.clear()
        tracemalloc.start()
        mesh_geometry(scene.objects[1])
        out["build_peak_mib"] = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()

    pixels = args.width * args.height
    renderers = {}
    for mode in ("ray", "raster"):
        r = mgl_gi.Renderer(scene, ctx=ctx)
        r.pipeline.passes[0] = Prepass(Prepass.Params(mesh_primary=mode))
        r.render()                                        # compile, upload
        pipe = r.pipeline
        fc = pipe.frame_context(0)
        prepass = pipe.passes[0]

        def run_prepass(fc=fc, prepass=prepass):
            prepass.run(fc)
            ctx.finish()
        out[f"prepass_{mode}_ms"] = median_ms(run_prepass, args.runs)
        renderers[mode] = r
    out["primary_ray_ns"] = out["prepass_ray_ms"] * 1e6 / pixels
    out["raster_over_ray"] = out["prepass_raster_ms"] / out["prepass_ray_ms"]

    # Incoherent rays: from random points around the torus, random directions.
    rc = RayCaster(ctx, scene)
    rng = np.random.default_rng(1)
    k = args.rays
    origins = rng.normal(size=(k, 3)) * [0.8, 0.3, 0.8] + [0.0, 0.45, 0.0]
    dirs = rng.normal(size=(k, 3))
    rc.trace(origins, dirs)                               # compile
    hits = rc.trace(origins, dirs)
    out["incoherent_hit_fraction"] = float(np.isfinite(hits["t"]).mean())
    out["incoherent_ray_ns"] = median_ms(lambda: rc.trace(origins, dirs), args.runs) * 1e6 / k
    rc.release()

    for r in renderers.values():
        r.release()
    # A whole frame with the default prepass ("auto": rays or raster by triangles per pixel).
    r = mgl_gi.Renderer(scene, ctx=ctx)
    r.render()
    out["frame_prepass_rasterized"] = r.pipeline.passes[0]._raster is not None
    frame_ms = []
    for i in range(max(3, args.runs // 4)):
        t0 = time.perf_counter()
        r.pipeline.render_frame(i)
        frame_ms.append((time.perf_counter() - t0) * 1e3)
    out["frame_ms"] = statistics.median(frame_ms)
    out["frame_passes_ms"] = r.pipeline.render_frame(0).passes
    r.release()
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--small", type=int, default=1024)
    ap.add_argument("--large", type=int, default=1 << 20)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=180)
    ap.add_argument("--runs", type=int, default=21)
    ap.add_argument("--rays", type=int, default=65536, help="incoherent rays per run")
    ap.add_argument("--no-memory", dest="memory", action="store_false", help="skip the tracemalloc rebuild")
    ap.add_argument("--json", type=Path, help="write the results here")
    args = ap.parse_args(argv)

    from mgl_gi.gl.context import create_context, context_info
    ctx = create_context()
    info = context_info(ctx)
    results = {"renderer": info.get("GL_RENDERER"), "width": args.width, "height": args.height, "runs": args.runs}
    with tempfile.TemporaryDirectory() as tmp:
        for name, tri in (("small", args.small), ("large", args.large)):
            results[name] = bench_size(ctx, Path(tmp), tri, args)
            print(name, json.dumps(results[name], indent=1, default=float), flush=True)
    s, l = results["small"], results["large"]
    results["ratio_primary_ray"] = l["primary_ray_ns"] / s["primary_ray_ns"]
    results["ratio_incoherent_ray"] = l["incoherent_ray_ns"] / s["incoherent_ray_ns"]
    results["build_s_per_million"] = l["build_s"] / (l["triangles"] / 1e6)
    if "build_peak_mib" in l:
        results["build_peak_mib_per_million"] = l["build_peak_mib"] / (l["triangles"] / 1e6)
    results["peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\n{info.get('GL_RENDERER')}, {args.width}x{args.height}, medians of {args.runs} runs")
    print(f"{'':28s}{'small':>12s}{'large':>12s}")
    for key, fmt in (("triangles", "{:12d}"), ("load_s", "{:12.3f}"), ("build_s", "{:12.3f}"), ("pack_s", "{:12.3f}"),
                     ("build_peak_mib", "{:12.1f}"), ("gpu_bytes_per_triangle", "{:12.1f}"), ("bvh_depth", "{:12d}"),
                     ("primary_ray_ns", "{:12.1f}"), ("incoherent_ray_ns", "{:12.1f}"),
                     ("prepass_ray_ms", "{:12.2f}"), ("prepass_raster_ms", "{:12.2f}"), ("raster_over_ray", "{:12.2f}"),
                     ("frame_ms", "{:12.1f}")):
        if key in s:
            print(f"{key:28s}" + fmt.format(s[key]) + fmt.format(l[key]))
    print(f"per-ray time, large / small: primary {results['ratio_primary_ray']:.2f}x, "
          f"incoherent {results['ratio_incoherent_ray']:.2f}x (aim: within 3x)")
    print(f"build: {results['build_s_per_million']:.2f} s per million triangles"
          + (f", peak {results['build_peak_mib_per_million']:.0f} MiB per million" if "build_peak_mib_per_million" in results else ""))
    print(f"peak resident memory of this process: {results['peak_rss_mib']:.0f} MiB")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())

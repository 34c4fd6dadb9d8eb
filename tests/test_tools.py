"""The benchmark tools run (tiny settings) and write what they promise; their numbers are
measurements, not test assertions (see the tools' docstrings)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import require

ROOT = Path(__file__).resolve().parent.parent


def _run(tool, *args, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / tool), *args, "--out", str(tmp_path)],
                          env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads((tmp_path / "results.json").read_text())


def test_bench_precision_runs(tmp_path):
    res = _run("bench_precision.py", "--size", "16x9", "--frames", "2", "--ref-spp", "2", tmp_path=tmp_path)
    rows = {r["denoise"]: r for r in res["rows"]}
    assert set(rows) == {"none", "svgf"}
    for r in rows.values():
        assert r["ms_full"] > 0 and r["ms_half"] > 0
        # half floats keep ~3 significant digits: the image of the same samples is within 1e-3 relMSE
        assert r["relmse_half_vs_full"] < 1e-3
    assert (tmp_path / "results.md").read_text().startswith("Precision benchmark")


def test_bench_bounces_runs(tmp_path):
    require("matplotlib", "matplotlib is not installed")
    res = _run("bench_bounces.py", "--size", "16x9", "--bounces", "1", "3", "--sizes", "16x9,24x12",
               "--frames", "1", "--denoise", "svgf", "rnlm+ao/do", "--entries", tmp_path=tmp_path)
    assert set(res["figure3"]) == {"none", "svgf", "rnlm+ao/do"} and set(res["figure3"]["none"]) == {"1", "3"}
    stages = {(row["size"], row["denoise"]): row["passes"] for row in res["table2"]}
    assert set(stages) == {(s, d) for s in ("16x9", "24x12") for d in ("none", "svgf", "rnlm+ao/do")}
    assert {"prepass", "pathtrace", "compose"} <= set(stages["16x9", "none"])
    assert {"svgf_temporal", "svgf_variance", "svgf_atrous"} <= set(stages["16x9", "svgf"])
    assert {"ssao", "ssdo", "rnlm_temporal", "rnlm_spatial"} <= set(stages["16x9", "rnlm+ao/do"])
    # --entries: each method timed with both entry points, which really were the ones used
    for d, row in res["entries"]["rows"].items():
        assert row["compute"]["entry"] == "compute" and row["fragment"]["entry"] == "fragment", d
        assert row["compute"]["ms"] > 0 and row["fragment"]["ms"] > 0 and row["fragment_over_compute"] > 0, d
    assert (tmp_path / "figure3.png").stat().st_size > 1000
    assert "Compute against fragment entry" in (tmp_path / "results.md").read_text()


def test_bench_backends_runs(tmp_path):
    res = _run("bench_backends.py", "--sizes", "16x9", "--frames", "2", "--denoise", "none", "rnlm", tmp_path=tmp_path)
    assert [(r["size"], r["denoise"]) for r in res["rows"]] == [("16x9", "none"), ("16x9", "rnlm")]
    same_driver = res["renderers"]["egl"] == res["renderers"]["osmesa"]      # llvmpipe behind both here
    for r in res["rows"]:
        assert r["egl"]["wall_ms"] > 0 and r["osmesa"]["wall_ms"] > 0 and r["osmesa_over_egl"] > 0
        assert r["bit_for_bit"] is True or not same_driver       # same Mesa: tests/test_backends.py
    assert set(res["create_release_ms"]) == {"egl", "osmesa"}
    assert "OSMesa / EGL" in (tmp_path / "results.md").read_text()


def test_bench_bounces_unknown_method_is_one_line(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "bench_bounces.py"), "--denoise", "nlm",
                           "--out", str(tmp_path / "o")], env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0 and "unknown --denoise 'nlm'" in proc.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("tool, extra", [("bench_precision.py", []), ("bench_bounces.py", []), ("bench_backends.py", []),
                                         ("sweep.py", ["--scheduler", "synchronous"])])
def test_bad_scene_is_one_line_exit_2(tmp_path, tool, extra):
    bad = tmp_path / "bad.toml"
    bad.write_text("[camera\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / tool), "--scene", str(bad), "--out",
                           str(tmp_path / "o"), *extra], env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert len(proc.stderr.strip().splitlines()) == 1 and "expected valid TOML" in proc.stderr, proc.stderr
    assert not (tmp_path / "o").exists()                     # nothing written


def test_the_architecture_page_has_the_current_frame_graphs():
    """docs/architecture.md quotes the stage and buffer tables that the passes' reflect()
    declares (tools/frame_graph.py): a pass that changes its buffers must change the page."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "frame_graph.py"), "--check",
                           str(ROOT / "docs" / "architecture.md")], env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr


def test_every_stage_shader_is_named_after_its_pass():
    """One stage = one pass module, its GLSL files (its own and any named <stage>_<part>.glsl)
    and one oracle of the same name; the only other shaders are the viewer's blit and the
    test raycaster."""
    from mgl_gi.passes.oidn import Oidn
    from mgl_gi.pipeline import build_passes
    passes = {type(p) for d in ("rnlm", "svgf") for p in build_passes(d)}
    files = {f for cls in passes for f in cls.__new__(cls).glsl_files}
    assert all(f == f"{cls.name}.glsl" or f.startswith(f"{cls.name}_") for cls in passes
               for f in cls.__new__(cls).glsl_files)
    shipped = {p.name for p in (ROOT / "glsl").glob("*.glsl")}
    assert shipped - files == {"blit.glsl", "raycast.glsl"}, shipped - files
    oracles = {p.stem for p in (ROOT / "mgl_gi" / "oracle").glob("*.py")}
    assert {cls.name for cls in passes} <= oracles and Oidn.name not in oracles


def test_bench_frame_runs_against_a_baseline(tmp_path):
    """Two sides (this checkout as its own baseline) interleaved: every pass timed on both,
    the speed-ups and the size ratio printed, bytes per pixel from the pool."""
    out = tmp_path / "bench_frame.json"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "bench_frame.py"), "--sizes", "16x9", "32x18",
                           "--frames", "2", "--warmup", "0", "--denoise", "none", "--baseline", str(ROOT),
                           "--variants", "--json", str(out)], env=env, capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr[-3000:]
    res = json.loads(out.read_text())
    assert res["sides"] == ["this", "baseline", "generic prepass"]
    for size in ("16x9", "32x18"):
        for side in res["sides"]:
            r = res["results"]["none"][size][side]
            assert {"prepass", "pathtrace", "compose"} <= set(r["passes"]) and r["frame"] > 0
            # lean: the G-buffer (28: the depth in the normal), three path-tracer outputs (emission
            # half; colour in normal's)
            assert r["bytes_per_pixel"] == 88
    assert "speed-up vs baseline" in proc.stdout and "16x9 -> 32x18 (pixels 4x)" in proc.stdout


def test_bench_llvmpipe_runs(tmp_path):
    out = tmp_path / "knobs.json"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "bench_llvmpipe.py"), "--size", "16x9", "--frames", "1",
                           "--warmup", "0", "--denoise", "none", "--configs", "default", "compute, local 4",
                           "--json", str(out)], env=env, capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr[-3000:]
    res = json.loads(out.read_text())["results"]
    assert set(res) == {"default", "compute, local 4"} and all(r["frame"] > 0 for r in res.values())


def test_probe_writes_runs(tmp_path):
    out = tmp_path / "probe.json"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "probe_writes.py"), "--size", "32x18", "--outputs", "1",
                           "2", "--format", "rgba32f", "--rounds", "1", "--json", str(out)],
                          env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    kinds = {(r["outputs"], r["kernel"]) for r in json.loads(out.read_text())}
    assert {(2, "fragment_mrt"), (2, "fragment_image"), (2, "compute_image(local 8)")} <= kinds


def test_probe_reads_and_skips_runs(tmp_path):
    out = tmp_path / "probe.json"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "probe_reads_and_skips.py"), "--size", "32x18",
                           "--rounds", "1", "--json", str(out)], env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    kinds = {(r["group"], r["kernel"]) for r in json.loads(out.read_text())}
    assert {("read", "storage_buffer"), ("read", "texel_fetch"), ("skip", "loop64_half"), ("skip", "vote_half")} <= kinds


def _run_json(tool, *args, tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = tmp_path / "figures.json"
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / tool), *args, "--json", str(out)],
                          env=env, capture_output=True, text=True, timeout=180, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(out.read_text()), proc.stdout


def test_compare_variance_runs(tmp_path):
    """Both references: Mitsuba (the optional dependency; scalar variant unless DRJIT_LIBLLVM_PATH
    is set) and mgl_gi's own; a row per strategy and spp, mean ratios positive and finite (at 16x9
    the lamp is a sub-pixel sphere whose coverage is most of the image's noise: measured 0.8)."""
    require("mitsuba", "mitsuba is not installed")
    common = ["--scene", "scenes/cornell_sphere_light.toml", "--frames", "0-1", "--size", "16x9", "--spp", "2", "4",
              "--ref-spp", "64", "--mean-spp", "64", "--cache", str(tmp_path / "cache")]
    res, text = _run_json("compare_variance.py", *common, "--light-selection", "importance", "uniform",
                          tmp_path=tmp_path)
    assert [(r["light_selection"], r["spp"]) for r in res["rows"]] == [
        ("importance", 2), ("importance", 4), ("uniform", 2), ("uniform", 4)]
    for r in res["rows"]:
        assert r["relmse_mgl_gi"] > 0 and r["relmse_mitsuba"] > 0 and r["relmse_ratio"] > 0
        assert all(0.5 < x < 2.0 for x in r["mean_ratio_rgb"])
    assert "mean / reference per channel" in text
    res, _ = _run_json("compare_variance.py", *common, "--reference", "mgl_gi", tmp_path=tmp_path)
    assert res["reference"].startswith("mgl_gi") and res["rows"][0]["relmse_mgl_gi"] > 0


def test_bench_pathtrace_ab_runs(tmp_path):
    """This checkout against itself: both sides time the pass, their ratio is a number."""
    res, text = _run_json("bench_pathtrace_ab.py", "--baseline", str(ROOT), "--scenes", "scenes/cornell.toml",
                          "--size", "16x9", "--frames", "2", "--rounds", "1", "--light-selection", "uniform",
                          tmp_path=tmp_path)
    (row,) = res["rows"]
    assert row["ms"] > 0 and row["baseline_ms"] > 0 and row["ratio"] > 0 and row["light_selection"] == "uniform"


def test_bench_pathtrace_runs(tmp_path):
    """Both scenes' rows, this checkout against itself as the baseline and its generic variant
    (Mitsuba only where DRJIT_LIBLLVM_PATH is set: --no-mitsuba here), paths/s from the pass's ms."""
    res = _run("bench_pathtrace.py", "--sizes", "16x9", "24x12", "--frames", "2", "--warmup", "1", "--no-mitsuba",
               "--variants", "--baseline", str(ROOT), tmp_path=tmp_path)
    assert res["sides"] == ["this", "generic", "baseline"] and res["spp"] == 1 and res["bounces"] == 4
    assert set(res["results"]) == {"cornell", "paper_room"}
    for scene in res["results"].values():
        assert set(scene) == {"16x9", "24x12"}
        for size, row in scene.items():
            w, h = map(int, size.split("x"))
            for side in res["sides"]:
                r = row[side]
                assert r["ms"] > 0 and abs(r["paths_per_s"] - w * h / (r["ms"] / 1e3)) <= 1e-6 * r["paths_per_s"]
                assert r["first_pass_ms"] > 0 and r["cpu_ms"] >= 0 and r["paths_per_cpu_s"] > 0
    md = (tmp_path / "results.md").read_text()
    assert "this / baseline" in md and "Cost ratio 16x9 -> 24x12" in md and "Compile time" in md
    assert "per CPU second" in md


def test_probe_pathtrace_kernel_runs():
    """The lean kernel's variants render the same image as the constants variant (its mean to the 4
    decimals printed: the same estimator, the same random numbers), but rng3, which draws other
    numbers (within 20% on these 576 pixels: 1.0015 at 1280x720), beside the pass."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "probe_pathtrace_kernel.py"), "--size", "32x18",
                           "--rounds", "1"], env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = {line.split("|")[1].strip(): line.split("|")[2:] for line in proc.stdout.splitlines()
            if line.startswith("| ") and not line.startswith("| kernel")}
    assert set(rows) == {"lean", "lean3", "lean_compute", "lean_ssbo", "lean_rng3", "mgl_gi pathtrace"}
    for name in ("lean3", "lean_compute", "lean_ssbo"):
        assert float(rows[name][3]) == 1.0, name        # the same image as the constants variant
    assert abs(float(rows["lean_rng3"][3]) - 1.0) < 0.2


def test_compare_error_renders_each_side_with_its_own_checkout(tmp_path):
    """tools/compare_error.py against a copy of this checkout (mgl_gi, glsl, scenes) as the
    baseline: each side's worker must import its own mgl_gi (the worker asserts it: a side run
    with the other's code fails the tool), and the same code gives the same errors against the
    same references, exactly."""
    import shutil
    base = tmp_path / "base"
    for part in ("mgl_gi", "glsl", "scenes"):
        shutil.copytree(ROOT / part, base / part, ignore=shutil.ignore_patterns("__pycache__", "_data"))
    res = _run("compare_error.py", "--baseline", str(base), "--scene", "scenes/cornell.toml", "--size", "16x9",
               "--frames", "2", "--ref-spp", "4", "--cache", str(tmp_path / "cache"), tmp_path=tmp_path)
    rows = {r["side"]: r for r in res["rows"]}
    assert set(rows) == {"this", "baseline"} and rows["this"]["relmse"] > 0
    assert rows["this"]["relmse"] == rows["baseline"]["relmse"] and rows["this"]["flip"] == rows["baseline"]["flip"]
    # --set reaches its side's passes (an option on against off, this checkout on both sides),
    # --baseline-set the baseline's: the same parameters on both give the same errors again
    on = _run("compare_error.py", "--scene", "scenes/cornell.toml", "--size", "16x9", "--frames", "2", "--ref-spp",
              "4", "--cache", str(tmp_path / "cache"), "--set", "ssao.enabled=true", tmp_path=tmp_path)
    rows = {r["side"]: r for r in on["rows"]}
    assert rows["baseline"]["relmse"] == res["rows"][0]["relmse"] and rows["this"]["relmse"] != rows["baseline"]["relmse"]
    both = _run("compare_error.py", "--scene", "scenes/cornell.toml", "--size", "16x9", "--frames", "2", "--ref-spp",
                "4", "--cache", str(tmp_path / "cache"), "--set", "ssao.enabled=true", "--baseline-set",
                "ssao.enabled=true", tmp_path=tmp_path)
    assert both["rows"][0]["relmse"] == both["rows"][1]["relmse"] == rows["this"]["relmse"]


def test_error_breakdown_splits_the_whole_error(tmp_path):
    """tools/error_breakdown.py: every table's regions partition the pixels, so their shares of
    the pixels and of the error each sum to 1 (to float rounding, 1e-9), for the full filter
    and the temporal output; the temporal output (spatial filter off) is a different image, and
    --set reaches the passes (lam 0: another temporal output)."""
    def run(*extra):
        out = tmp_path / f"eb{len(extra)}.json"
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        proc = subprocess.run([sys.executable, str(ROOT / "tools" / "error_breakdown.py"), "--scene",
                               str(ROOT / "scenes" / "cornell.toml"), "--size", "16x9", "--frames", "3", "--only", "1",
                               "2", "--ref-spp", "4", "--cache", str(tmp_path / "cache"), "--json", str(out), *extra],
                              env=env, capture_output=True, text=True, timeout=180)
        assert proc.returncode == 0, proc.stderr[-3000:]
        return json.loads(out.read_text())["scenes"]["cornell"]
    res = run()
    assert res["relmse"] > 0 and res["temporal_relmse"] > 0 and res["relmse"] != res["temporal_relmse"]
    for table in ("object id", "reference luminance", "history length (diffuse)", "confidence (diffuse)"):
        rows = res[table]
        for key in ("pixels", "share", "temporal_share"):
            assert abs(sum(r[key] for r in rows) - 1.0) < 1e-9, (table, key)
    assert run("--set", "rnlm_temporal.lam=0")["temporal_relmse"] != res["temporal_relmse"]


def test_eval_paper_claim_runs_every_variant(tmp_path):
    """Its ablation variants are built from the passes' current parameters (a renamed or
    removed parameter broke the tool at import before: inframe_radius, radiance_weight)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = tmp_path / "claim.json"
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "eval_paper_claim.py"), "--width", "16", "--height",
                           "9", "--frames", "2", "--history", "1", "--ref-spp", "8", "--static-frames", "2",
                           "--ablation", "--cache", str(tmp_path / "cache"), "--json", str(out)],
                          env=env, capture_output=True, text=True, timeout=300)
    # exit 1 is "a claim does not hold" (it does not at 16x9 and 2 frames), not a crash
    assert proc.returncode in (0, 1) and "Traceback" not in proc.stderr, proc.stderr[-3000:]
    text = out.read_text()
    for name in ("no_inframe", "no_radiance_test", "no_spatial", "no_fade"):
        assert name in text


def test_radiance_test_stats_counts_what_the_test_rejects(tmp_path):
    """tools/radiance_test_stats.py on moving_object (small): the still-lit pixels it counts are
    rejected at some rate in [0, 1], the shadow front is found, and the rate falls when the test
    is made lenient (reject_z2 1e6: nothing is far enough to fade): it measures the pass it runs."""
    def run(*extra):
        out = tmp_path / f"rts{len(extra)}.json"
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        proc = subprocess.run([sys.executable, str(ROOT / "tools" / "radiance_test_stats.py"), "--scene",
                               str(ROOT / "scenes" / "moving_object.toml"), "--size", "48x27", "--frames", "6",
                               "--ref-spp", "4", "--cache", str(tmp_path / "cache"), "--json", str(out), *extra],
                              env=env, capture_output=True, text=True, timeout=180)
        assert proc.returncode == 0, proc.stderr[-3000:]
        return json.loads(out.read_text())["scenes"]["moving_object"]["all"]
    res = run()
    assert 0.0 < res["rejected"] <= 1.0 and res["front"] > 0, res
    assert run("--set", "rnlm_temporal.reject_z2=1000000")["rejected"] < 0.5 * res["rejected"]


def test_probe_pass_variants_reruns_the_same_frame(tmp_path):
    """tools/probe_pass_variants.py: a variant that is the pass's own file renders exactly the
    base's output (each run replays the frames from a fresh history: a rerun on the frame's
    state took the last run's output as history, 3450-4637 values apart); a variant that
    changes the maths shows up (no false 0)."""
    (ROOT / "glsl" / "_probe_test_copy.glsl").write_text((ROOT / "glsl" / "rnlm_spatial.glsl").read_text()
                                                        .replace("out_d = (yd + fade.x * (sum_d", "out_d = 0.5 * (yd + fade.x * (sum_d"))
    try:
        proc = subprocess.run([sys.executable, str(ROOT / "tools" / "probe_pass_variants.py"), "--scene",
                               str(ROOT / "scenes" / "paper_room.toml"), "--size", "32x18", "--pass", "rnlm_spatial",
                               "--rounds", "1", "--variant", "same=rnlm_spatial.glsl:rnlm_spatial.glsl",
                               "--variant", "half=rnlm_spatial.glsl:_probe_test_copy.glsl"],
                              capture_output=True, text=True, timeout=180)
    finally:
        (ROOT / "glsl" / "_probe_test_copy.glsl").unlink()
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = {line.split("|")[1].strip(): line.split("|") for line in proc.stdout.splitlines() if line.startswith("| ")}
    assert rows["same"][5].strip() == "0", proc.stdout
    assert int(rows["half"][5]) > 0, proc.stdout
    # --set: an option's pass (ssao runs only when enabled) can be probed
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "probe_pass_variants.py"), "--scene",
                           str(ROOT / "scenes" / "paper_room.toml"), "--size", "32x18", "--pass", "ssao", "--rounds", "1",
                           "--set", "ssao.enabled=true", "--variant", "same=ssao.glsl:ssao.glsl"],
                          capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = {line.split("|")[1].strip(): line.split("|") for line in proc.stdout.splitlines() if line.startswith("| ")}
    assert rows["same"][5].strip() == "0", proc.stdout

"""tools/sweep.py: the fastest setting runs end to end through a Dask LocalCluster (so the
sweep cannot rot), and references are cached by scene, size, frame and spp."""
from __future__ import annotations

import importlib.util
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import require

ROOT = Path(__file__).resolve().parent.parent
SWEEP = ROOT / "tools" / "sweep.py"


def _sweep_module():
    spec = importlib.util.spec_from_file_location("mgl_gi_tools_sweep", SWEEP)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_smoke_sweep_runs_through_dask(tmp_path):
    require("distributed", "dask[distributed] is not installed")
    require("matplotlib", "matplotlib is not installed")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = tmp_path / "sweep"
    proc = subprocess.run([sys.executable, str(SWEEP), "--smoke", "--out", str(out), "--cache", str(tmp_path / "cache")],
                          env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads((out / "results.json").read_text())
    from mgl_gi.passes.oidn import oidn_available
    sweep = _sweep_module()
    expected = {"raw1", "raw2"} | {m for m in sweep.METHODS if m != "oidn" or oidn_available()[0]}
    assert {r["method"] for r in result["rows"]} == expected
    assert result["meta"]["scheduler"].startswith("LocalCluster")
    assert result["meta"]["references_rendered"] == 4          # 2 scenes x 2 frames, none cached yet
    for r in result["rows"]:
        assert len(r["per_frame"]) == 2 and r["nonfinite"] == 0
        for k in ("relmse", "psnr", "ssim", "ms_per_frame"):
            assert isinstance(r[k], float) and math.isfinite(r[k]) and r[k] > 0, (r["method"], k)
        assert r["flicker"] is not None
    rows = {r["method"]: r for r in result["rows"]}
    # 2 spp averages two 1-spp estimates: about half the relMSE; 0.8 leaves room for 32x18 noise
    assert rows["raw2"]["relmse"] < 0.8 * rows["raw1"]["relmse"]
    # Each method ran the passes its table entry asks for (an ablation that silently ran the
    # default would look like a measurement of the ablation).
    passes = {m: set(r["passes"]) for m, r in rows.items()}
    assert passes["raw1"].isdisjoint({"rnlm_temporal", "rnlm_spatial", "svgf_temporal"})
    assert {"ssao", "ssdo"} <= passes["rnlm+ao/do"] and passes["rnlm"].isdisjoint({"ssao", "ssdo"})
    assert {"rnlm_temporal", "rnlm_spatial"} <= passes["rnlm-no-spatial"] & passes["rnlm-no-temporal"]
    assert "svgf_atrous" in passes["svgf"]
    # Times come from the interleaved timing job (--smoke: 1 round); the filter's share excludes
    # the passes every method runs, so raw N spp has none.
    assert all(r["timing_samples"] == 1 for r in rows.values())
    assert rows["raw1"]["filter_ms"] == 0 and rows["rnlm"]["filter_ms"] > 0
    assert rows["rnlm"]["filter_ms"] < rows["rnlm"]["ms_per_frame"]
    md = (out / "results.md").read_text()
    assert "| raw1 |" in md and "| svgf |" in md and "| rnlm-no-temporal |" in md
    for name in ("error_vs_time_paper_room.png", "error_per_frame_paper_room.png"):
        assert (out / name).stat().st_size > 1000


def test_seeds_average_the_errors(tmp_path):
    """--seeds 2 renders every method twice (seeds 0 and 1): each row keeps both seeds' mean
    relMSE and FLIP, reports their mean, and the two differ (other random numbers)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = tmp_path / "sweep"
    proc = subprocess.run([sys.executable, str(SWEEP), "--smoke", "--seeds", "2", "--methods", "rnlm",
                           "--scene", str(ROOT / "scenes" / "moving_object.toml"), "--scheduler", "synchronous",
                           "--no-plots", "--out", str(out), "--cache", str(tmp_path / "cache")],
                          env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads((out / "results.json").read_text())
    assert result["meta"]["seeds"] == 2
    for r in result["rows"]:
        assert r["seeds"] == 2 and len(r["relmse_seeds"]) == 2 and len(r["flip_seeds"]) == 2, r["method"]
        assert r["relmse_seeds"][0] != r["relmse_seeds"][1]
        assert r["relmse"] == pytest.approx(np.mean(r["relmse_seeds"]), rel=1e-9)
        assert r["flip"] == pytest.approx(np.mean(r["flip_seeds"]), rel=1e-9)
    md = (out / "results.md").read_text()
    # 2 frames hold no trail (its window is 3 frames) and no cut: no ghosting columns, as with one seed
    assert "over seeds 0-1" in md and "trail relMSE" not in md
    assert all(r["trail_relmse"] is None for r in result["rows"])


def test_reference_cache_is_keyed_and_reused(gl_ctx, tmp_path, monkeypatch):
    sweep = _sweep_module()
    monkeypatch.setattr(sweep, "_LOCAL_CTX", gl_ctx)
    spec = {"scene": str(ROOT / "scenes" / "cornell.toml"), "size": [16, 9], "frames": 2, "orbit": 10.0, "bounces": 2}
    a = sweep.reference_job(spec, 1, 4, str(tmp_path))
    b = sweep.reference_job(spec, 1, 4, str(tmp_path))
    assert not a["cached"] and b["cached"] and a["path"] == b["path"]
    assert np.load(a["path"]).shape == (9, 16, 3)
    other = [sweep.reference_job({**spec, "orbit": 11.0}, 1, 4, str(tmp_path)),
             sweep.reference_job(spec, 0, 4, str(tmp_path)), sweep.reference_job(spec, 1, 8, str(tmp_path)),
             sweep.reference_job({**spec, "size": [16, 10]}, 1, 4, str(tmp_path))]
    assert len({a["path"]} | {o["path"] for o in other}) == 5 and not any(o["cached"] for o in other)
    assert sorted(p.suffix for p in tmp_path.iterdir()) == [".npy"] * 5      # no temporary files left


def test_every_denoiser_is_in_the_method_table():
    """Adding a denoiser to the pipeline without adding it to the sweep would hide it."""
    from mgl_gi.pipeline import DENOISERS
    sweep = _sweep_module()
    assert {d for d, _, _ in sweep.METHODS.values()} == set(DENOISERS) - {"none"}
    assert sweep.method_settings("raw8") == {"spp": 8, "denoise": "none"}
    kw = sweep.renderer_arguments(sweep.method_settings("rnlm-no-spatial"))
    assert kw["pass_params"]["rnlm_spatial"].radius == 0
    assert sweep.method_settings("rnlm+jitter")["frame_jitter"] is True
    with pytest.raises(KeyError, match="unknown method"):
        sweep.method_settings("rnlm-typo")


def test_orbit_moves_the_camera_only_without_keys():
    sweep = _sweep_module()
    spec = {"scene": str(ROOT / "scenes" / "cornell.toml"), "size": [16, 9], "frames": 5, "orbit": 90.0}
    cam = sweep.load_path_scene(spec).camera
    assert cam.animated
    start, end = np.array(cam.at(0).position), np.array(cam.at(4).position)
    look = np.array(cam.look_at)
    # a quarter turn about +Y around look_at: same distance and height, perpendicular offsets
    assert np.linalg.norm(end - look) == pytest.approx(np.linalg.norm(start - look), rel=1e-9)
    assert end[1] == pytest.approx(start[1]) and np.dot(end - look, start - look) == pytest.approx(0.0, abs=1e-9)


def test_ghosting_measures(gl_ctx, monkeypatch):
    """The moving-object scene's cut is found, the frames to recover count from it, and the
    trailing edge is the pixels a moving object left: an image equal to the reference there has
    a trail relMSE of 0, one off by 10% there has (0.1 y)^2 / (y^2 + 0.01)."""
    sweep = _sweep_module()
    monkeypatch.setattr(sweep, "_LOCAL_CTX", gl_ctx)
    spec = {"scene": str(ROOT / "scenes" / "moving_object.toml"), "size": [32, 18], "frames": 12, "orbit": 0.0}
    scene = sweep.load_path_scene(spec)
    assert sweep.camera_cuts(scene, 12) == [8]
    refs = [np.full((18, 32, 3), 0.5) for _ in range(12)]
    errors = [0.01] * 8 + [0.5, 0.1, 0.011, 0.01]          # back within 1.2x of frame 7's at frame 10
    m = sweep.motion_measures(spec, scene, refs, refs, errors)
    assert m["cuts"] == [8] and m["recover_frames"] == [2]
    assert m["trail_pixels"] > 0 and m["trail_relmse"] == 0.0
    off = [r * 1.1 for r in refs]
    m = sweep.motion_measures(spec, scene, off, refs, [0.01] * 8 + [0.5] * 4)
    assert m["recover_frames"] == [None]
    assert m["trail_relmse"] == pytest.approx(0.05 ** 2 / (0.25 + 0.01))


def test_path_speed_runs_the_camera_keys_faster():
    """--path-speed N: paper_room's keys (frames 0, 30, 59) at 0, 8, 15 for N = 4 (rounded, each
    after the one before), the same positions; its references under a key of their own, and
    the path at its own speed under the key it always had."""
    sweep = _sweep_module()
    spec = {"scene": str(ROOT / "scenes" / "paper_room.toml"), "size": [32, 18], "frames": 16, "orbit": 20.0,
            "bounces": None}
    base, fast = sweep.load_path_scene(spec), sweep.load_path_scene({**spec, "path_speed": 4.0})
    assert [k.frame for k in base.camera.keys] == [0, 30, 59]
    assert [k.frame for k in fast.camera.keys] == [0, 8, 15]
    assert [k.position for k in fast.camera.keys] == [k.position for k in base.camera.keys]
    assert [k.frame for k in sweep.faster_keys(base.camera.keys, 100.0)] == [0, 1, 2]
    assert sweep.scene_key({**spec, "path_speed": 4.0}) != sweep.scene_key(spec)
    assert sweep.scene_key({**spec, "path_speed": 1.0}) == sweep.scene_key(spec)

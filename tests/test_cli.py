"""The `mgl-gi` command: outputs, sequences, stats, info, help (small images)."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from mgl_gi import io
from mgl_gi.cli import main

CORNELL = "scenes/cornell.toml"


@pytest.fixture(autouse=True)
def _repo_root(monkeypatch, request):
    monkeypatch.chdir(request.config.rootpath)


def test_render_png(tmp_path):
    out = tmp_path / "c.png"
    assert main(["render", CORNELL, "--width", "32", "--height", "18", "--out", str(out), "-q"]) == 0
    img = io.read_image(out)
    assert img.shape == (18, 32, 3) and img.max() > 0.0


def test_render_exr_has_beauty_and_aovs(tmp_path):
    out = tmp_path / "c.exr"
    assert main(["render", CORNELL, "--width", "32", "--height", "18", "--spp", "2", "--out", str(out), "-q"]) == 0
    layers = io.read_exr(out)
    for name in ("beauty", "albedo", "normal", "depth", "motion", "diffuse", "specular"):
        assert name in layers, name
    assert np.isfinite(layers["beauty"]).all()
    # depth is view-space z: the back wall (z = -1, camera at z = 3.9, looking down -z) is the
    # farthest surface and lies at depth 4.9 across the whole wall; float32 tolerance.
    assert layers["depth"].max() == pytest.approx(4.9, abs=1e-4)
    assert layers["depth"].min() == 0.0          # the open sides of the box see the black sky


def test_frame_sequence_and_stats(tmp_path):
    stats = tmp_path / "s.json"
    pattern = str(tmp_path / "f_{frame:03d}.npy")
    assert main(["render", CORNELL, "--width", "16", "--height", "16", "--frames", "3", "--out", pattern,
                 "--stats", str(stats), "-q"]) == 0
    assert sorted(p.name for p in tmp_path.glob("f_*.npy")) == ["f_000.npy", "f_001.npy", "f_002.npy"]
    doc = json.loads(stats.read_text())
    assert doc["settings"]["width"] == 16 and doc["settings"]["spp"] == 1
    # the still box's warm-up first (frame 0 again, 16 times, other random numbers), then the frames
    assert [(f["frame"], f.get("sample_pass", 0), f.get("warmup", False)) for f in doc["frames"]] == \
        [(0, k, True) for k in range(1, 17)] + [(0, 0, False), (1, 0, False), (2, 0, False)]
    for f in doc["frames"]:
        assert set(f["passes"]) == set(doc["passes_run"])
        assert f["total_ms"] == pytest.approx(sum(f["passes"].values()), abs=1e-2)
    assert "llvmpipe" in doc["renderer"] or doc["renderer"]


def test_several_frames_without_template_are_numbered(tmp_path):
    out = tmp_path / "seq.npy"
    assert main(["render", CORNELL, "--width", "8", "--height", "8", "--frames", "2", "--out", str(out), "-q"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["seq_0000.npy", "seq_0001.npy"]


def test_unknown_extension_is_a_clear_error(tmp_path, capsys):
    assert main(["render", CORNELL, "--out", str(tmp_path / "x.bmp")]) == 2
    err = capsys.readouterr().err
    assert "x.bmp" in err and ".exr" in err
    assert list(tmp_path.iterdir()) == []


def test_default_scene_renders(tmp_path):
    out = tmp_path / "d.png"
    assert main(["render", "--width", "24", "--height", "16", "--out", str(out), "-q"]) == 0
    assert out.is_file()


def test_help_and_info():
    proc = subprocess.run([sys.executable, "-m", "mgl_gi", "render", "--help"], capture_output=True, text=True)
    assert proc.returncode == 0 and "--spp" in proc.stdout and "{frame" in proc.stdout
    proc = subprocess.run([sys.executable, "-m", "mgl_gi", "info", "--json"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0
    info = json.loads(proc.stdout)
    assert info["version_code"] >= 430 and info["backend"]


def test_ssao_ssdo_flags_add_their_passes_and_aovs(tmp_path):
    stats, out = tmp_path / "s.json", tmp_path / "o.exr"
    assert main(["render", "--width", "32", "--height", "18", "--ssao", "--ssdo", "--aov", "--out", str(out),
                 "--stats", str(stats), "-q"]) == 0
    doc = json.loads(stats.read_text())
    assert {"ssao", "ssdo"} <= set(doc["passes_run"])      # paper_room has matte and glossy surfaces
    layers = io.read_exr(out)
    assert "ao" in layers and "do" in layers
    # an estimate in [0, 1], or -1 where there is none (glossy, the sky, a history of
    # Ssao.Params.max_history frames or more: the CLI's warm-up makes most histories long)
    ao = layers["ao"]
    assert np.all((ao == -1.0) | ((0.0 <= ao) & (ao <= 1.0))) and ao.max() >= 0.0


def test_sampler_flag_chooses_the_first_bounce_numbers(tmp_path):
    """--sampler independent renders other numbers than the default blue_noise (the raw 1-spp
    images differ) of the same image (their means within 5%: 576 one-sample pixels); an unknown
    sampler is refused by argparse (exit 2)."""
    outs = {}
    for sampler in ("blue_noise", "independent"):
        outs[sampler] = tmp_path / f"{sampler}.npy"
        assert main(["render", "--width", "32", "--height", "18", "--denoise", "none", "--sampler", sampler,
                     "--out", str(outs[sampler]), "-q"]) == 0
    a, b = (np.load(outs[k])[..., :3] for k in ("blue_noise", "independent"))
    assert not np.array_equal(a, b)
    assert abs(a.mean() - b.mean()) < 0.05 * b.mean()
    assert main(["render", "--sampler", "sobol", "--out", str(tmp_path / "x.png")]) == 2


def test_aov_writes_the_reconstruction_buffers(tmp_path):
    """--aov adds the reconstruction's buffers; its (diffuse, specular) pairs become two layers."""
    pattern = str(tmp_path / "a_{frame}.exr")
    assert main(["render", "--width", "32", "--height", "18", "--frames", "2", "--aov", "--out", pattern, "-q"]) == 0
    layers = io.read_exr(tmp_path / "a_1.exr")
    for name in ("confidence_diffuse", "confidence_specular", "history_length_diffuse", "denoised_diffuse"):
        assert name in layers, sorted(layers)
    assert layers["motion"].shape == (18, 32, 2)        # a true two-channel layer stays one layer
    # frame 1 reuses frame 0: some pixels hold two frames of history
    assert layers["history_length_diffuse"].max() >= 2.0


@pytest.mark.parametrize("text, expected", [("1280x720", (1280, 720)), ("160X90", (160, 90))])
def test_image_size_parses_width_by_height(text, expected):
    from mgl_gi.options import image_size
    assert image_size(text) == expected


@pytest.mark.parametrize("text", ["1280", "1280x", "axb", "0x90", "160x-1", "1x2x3"])
def test_image_size_rejects_what_is_not_a_positive_size(text):
    import argparse
    from mgl_gi.options import image_size
    with pytest.raises(argparse.ArgumentTypeError, match="WIDTHxHEIGHT"):
        image_size(text)


def test_image_sizes_takes_lists_and_comma_separated_words():
    from mgl_gi.options import image_sizes
    assert image_sizes("320x180,1280x720") == [(320, 180), (1280, 720)]
    assert image_sizes(["16x9", "24x12,8x8"]) == [(16, 9), (24, 12), (8, 8)]

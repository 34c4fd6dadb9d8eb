"""The EXR a frame is written to (docs/exr-layers.md): channels, coverage alpha, the noisy
layer, object_id and position, the header (settings, worldToCamera, worldToNDC against the
G-buffer), --half, read back with OpenEXR and with OpenImageIO's oiiotool; `mgl-gi compare
--layer`, and compare without flip-evaluator."""
from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import OpenEXR
import pytest

import mgl_gi
from mgl_gi import io
from mgl_gi.cli import main
from mgl_gi.resources import builtin_scene
from conftest import missing

CORNELL = str(builtin_scene("cornell"))
W, H = 40, 24

# Every channel of a filtered Cornell box frame.
CHANNELS = {"R", "G", "B", "A", "noisy.R", "noisy.G", "noisy.B", "albedo.R", "albedo.G", "albedo.B",
            "normal.X", "normal.Y", "normal.Z", "depth.Z", "motion.X", "motion.Y", "position.X", "position.Y",
            "position.Z", "object_id.X", "diffuse.R", "diffuse.G", "diffuse.B", "specular.R", "specular.G",
            "specular.B", "emission.R", "emission.G", "emission.B"}


def _render(tmp_path, *extra, name="f.exr"):
    out = tmp_path / name
    assert main(["render", CORNELL, "--width", str(W), "--height", str(H), "--seed", "3", "--out", str(out), "-q",
                 *extra]) == 0
    return out


def _channels(path):
    f = OpenEXR.File(str(path), separate_channels=True)
    return {n: np.asarray(c.pixels) for n, c in f.channels().items()}, dict(f.header())


def test_channels_alpha_noisy_and_header(tmp_path):
    """Exactly the documented channels, float32; A is 1 where something is hit and 0 on the sky
    (the open box shows black sky at its sides); noisy is the raw estimate, another image than
    the filtered beauty; object_id -1 on the sky, else an object's index; the header holds
    the software, the settings and both camera matrices."""
    chans, header = _channels(_render(tmp_path))
    assert set(chans) == CHANNELS
    assert all(c.dtype == np.float32 for c in chans.values())
    a, ids, depth = chans["A"], chans["object_id.X"], chans["depth.Z"]
    assert set(np.unique(a)) == {0.0, 1.0}
    np.testing.assert_array_equal(a == 0, ids == -1)
    np.testing.assert_array_equal(a == 0, depth == 0)
    assert set(np.unique(ids[ids >= 0])) <= set(range(8)) and len(np.unique(ids)) >= 4
    noisy = np.stack([chans[f"noisy.{c}"] for c in "RGB"], -1)
    beauty = np.stack([chans[c] for c in "RGB"], -1)
    assert not np.array_equal(noisy, beauty) and noisy.max() > 0
    assert header["software"] == f"mgl_gi {mgl_gi.__version__}"
    assert (header["mgl_gi:spp"], header["mgl_gi:bounces"], header["mgl_gi:seed"]) == (1, 4, 3)
    assert header["mgl_gi:denoiser"] == "rnlm" and header["mgl_gi:frame"] == 0
    assert header["mgl_gi:scene"].endswith("cornell.toml")
    assert header["worldToCamera"].shape == (4, 4) and header["worldToNDC"].shape == (4, 4)


def test_no_noisy_layer_without_a_filter(tmp_path):
    chans, header = _channels(_render(tmp_path, "--denoise", "none"))
    assert set(chans) == CHANNELS - {"noisy.R", "noisy.G", "noisy.B"}
    assert header["mgl_gi:denoiser"] == "none"


def test_noisy_is_the_raw_estimate(gl_ctx, tmp_path):
    """Renderer.save's noisy layer is the `radiance` buffer and the beauty the `color` buffer of
    the frame rendered last, bit for bit."""
    scene = mgl_gi.load_scene(CORNELL).with_render(width=W, height=H)
    r = mgl_gi.Renderer(scene, ctx=gl_ctx)
    out = r.render(0, aovs=("radiance",))
    r.save(tmp_path / "s.exr")
    back = io.read_exr(tmp_path / "s.exr")
    np.testing.assert_array_equal(back["noisy"], out["radiance"])
    np.testing.assert_array_equal(back["beauty"], out["color"])
    r.release()


def test_camera_matrices_match_the_gbuffer(gl_ctx, tmp_path):
    """For every hit pixel, the world position times worldToCamera (row vectors) has z = depth
    (OpenEXR's camera space looks along +Z), and times worldToNDC lands on the pixel's centre:
    ((i + 0.5) / W, (j + 0.5) / H), row 0 at the top. With a camera from code, off-axis and
    tilted, so that no axis convention can pass by symmetry. Tolerances: 1e-4 relative in depth
    and 1e-3 pixels (the G-buffer's float32 positions at ~4 m; the matrices are float32)."""
    scene = mgl_gi.load_scene(CORNELL).with_render(width=W, height=H)
    r = mgl_gi.Renderer(scene, ctx=gl_ctx, denoise="none")
    cam = mgl_gi.Camera((0.6, 1.3, 3.2), (-0.2, 0.8, 0.0), up=(0.15, 1.0, 0.0), fov_y=50.0)
    r.render(0, camera=cam)
    r.save(tmp_path / "c.exr")
    back, header = io.read_exr(tmp_path / "c.exr"), io.read_exr_header(tmp_path / "c.exr")
    hit = back["A"] > 0
    p = np.concatenate([back["position"][hit], np.ones((hit.sum(), 1))], axis=1)
    cam_space = p @ header["worldToCamera"].astype(np.float64)
    np.testing.assert_allclose(cam_space[:, 2], back["depth"][hit], rtol=1e-4)
    ndc = p @ header["worldToNDC"].astype(np.float64)
    j, i = np.nonzero(hit)
    np.testing.assert_allclose(ndc[:, 0] / ndc[:, 3] * W, i + 0.5, atol=1e-3)
    np.testing.assert_allclose(ndc[:, 1] / ndc[:, 3] * H, j + 0.5, atol=1e-3)
    np.testing.assert_allclose(ndc[:, 3], back["depth"][hit], rtol=1e-4)
    r.release()


def test_half_keeps_ids_positions_and_depth_float32(tmp_path):
    """--half: half-float channels but position, depth and object_id; values within half's
    rounding (2^-11 relative) of the float32 file's, which renders the same frame."""
    full, _ = _channels(_render(tmp_path, name="full.exr"))
    half, _ = _channels(_render(tmp_path, "--half", name="half.exr"))
    assert set(half) == set(full)
    for name, px in half.items():
        layer = name.split(".")[0]
        if layer in ("position", "depth", "object_id"):
            assert px.dtype == np.float32, name
            np.testing.assert_array_equal(px, full[name])
        else:
            assert px.dtype == np.float16, name
            np.testing.assert_allclose(px.astype(np.float32), full[name], rtol=2 ** -11, atol=1e-7)


def test_oiiotool_reads_channels_and_attributes(tmp_path):
    """OpenImageIO (another reader than the one that wrote it) lists the same channels with
    their types and the header's attributes, and extracts A and a layer."""
    oiiotool = shutil.which("oiiotool")
    if oiiotool is None:
        missing("oiiotool is not installed (Debian/Ubuntu: apt-get install openimageio-tools)")
    path = _render(tmp_path, "--half")
    info = subprocess.run([oiiotool, "--info", "-v", str(path)], capture_output=True, text=True, timeout=60)
    assert info.returncode == 0, info.stderr
    text = info.stdout
    listed = text.split("channel list:")[1].splitlines()[0]
    names = {c.strip().split(" ")[0] for c in listed.split(",")}
    assert names == CHANNELS
    assert "position.X (float)" in listed and "object_id.X (float)" in listed and "R (half)" in listed
    for attr in ("worldToCamera", "worldToNDC", 'software: "mgl_gi', "mgl_gi:spp: 1", 'mgl_gi:denoiser: "rnlm"'):
        assert attr in text, attr
    out = tmp_path / "alpha.exr"
    res = subprocess.run([oiiotool, str(path), "--ch", "A", "-o", str(out)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    chans, _ = _channels(out)
    np.testing.assert_array_equal(chans["A"], _channels(path)[0]["A"])
    stats = subprocess.run([oiiotool, str(path), "--ch", "noisy.R,noisy.G,noisy.B", "--printstats"],
                           capture_output=True, text=True, timeout=60)
    assert stats.returncode == 0 and "Stats Max" in stats.stdout, stats.stderr


def _blender_like(path, rgb):
    """An EXR as Blender's multilayer output names its combined pass: ViewLayer.Combined.R/G/B/A."""
    ch = {f"ViewLayer.Combined.{c}": np.ascontiguousarray(rgb[..., i], np.float32) for i, c in enumerate("RGB")}
    ch["ViewLayer.Combined.A"] = np.ones(rgb.shape[:2], np.float32)
    OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}, ch).write(str(path))


def test_compare_layer(tmp_path, capsys):
    """--layer scores one layer of both files, --ref-layer one of the reference (a Blender-style
    ViewLayer.Combined holding our beauty: identical, relMSE 0); a layer a file lacks is one
    line naming the layers it has, exit 2."""
    path = _render(tmp_path)
    assert main(["compare", str(path), str(path), "--layer", "noisy", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["relmse"] == 0.0
    blender = tmp_path / "blender.exr"
    _blender_like(blender, io.read_exr(path)["beauty"])
    assert main(["compare", str(path), str(blender), "--ref-layer", "ViewLayer.Combined", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["relmse"] == 0.0
    assert main(["compare", str(path), str(blender), "--json"]) == 2
    assert "has no R,G,B channels" in capsys.readouterr().err
    assert main(["compare", str(path), str(path), "--layer", "Combined"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no layer 'Combined'" in err and "noisy" in err


def test_compare_without_flip_says_so(tmp_path, capsys, monkeypatch):
    """Without flip-evaluator FLIP is reported as not computed, naming the package, not as nan."""
    from mgl_gi import metrics
    path = _render(tmp_path)
    monkeypatch.setattr(metrics, "FLIP_AVAILABLE", False)
    monkeypatch.setattr(metrics, "_flip", None)
    assert main(["compare", str(path), str(path)]) == 0
    res = capsys.readouterr()
    assert "nan" not in res.out
    flip_row = [line for line in res.out.splitlines() if line.startswith("flip")][0]
    assert "n/a" in flip_row and "pip install flip-evaluator" in flip_row
    assert "warning: FLIP not computed" in res.err
    assert main(["compare", str(path), str(path), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["flip"] is None and "flip-evaluator" in doc["flip_unavailable"]


def test_save_before_render_and_unknown_extra_aov(gl_ctx, tmp_path):
    r = mgl_gi.Renderer(mgl_gi.load_scene(CORNELL).with_render(width=8, height=8), ctx=gl_ctx)
    with pytest.raises(mgl_gi.MglGiError, match="nothing rendered yet"):
        r.save(tmp_path / "x.exr")
    r.render()
    with pytest.raises(mgl_gi.MglGiError, match="extra_aovs: unknown buffer"):
        r.save(tmp_path / "x.exr", extra_aovs=("nope",))
    assert not (tmp_path / "x.exr").exists()
    r.release()

"""Tests for mgl_gi.io: EXR/PNG/NPY round trips, atomic writes, sRGB, tone maps."""

import os

import numpy as np
import OpenEXR
import pytest

from mgl_gi import io as gio
from mgl_gi.io import (
    LAYER_CHANNELS,
    OutputError,
    atomic_write,
    format_frame_path,
    read_exr,
    read_image,
    srgb_decode,
    srgb_encode,
    to_display_u8,
    write_exr,
    write_image,
    write_png,
)

H, W = 5, 7  # tiny, non-square so a transposed axis shows up


def _rng():
    return np.random.default_rng(1234)


def _design_layers(rng):
    """Every layer DESIGN.md names, with its channel count."""
    return {
        "albedo": rng.random((H, W, 3), dtype=np.float32),
        "diffuse": rng.random((H, W, 3), dtype=np.float32) * 10,
        "specular": rng.random((H, W, 3), dtype=np.float32) * 100,
        "normal": rng.standard_normal((H, W, 3)).astype(np.float32),
        "depth": (rng.random((H, W), dtype=np.float32) * 50 + 0.1),
        "motion": rng.standard_normal((H, W, 2)).astype(np.float32),
        "emission": rng.random((H, W, 3), dtype=np.float32),
        "position": rng.standard_normal((H, W, 3)).astype(np.float32),
        "confidence": rng.random((H, W), dtype=np.float32),  # fallback -> .Y
        "extra4": rng.random((H, W, 4), dtype=np.float32),  # fallback -> .R.G.B.A
    }


def _no_temp_files(folder):
    return [n for n in os.listdir(folder) if ".tmp" in n]


# ---------------------------------------------------------------- EXR ------

def test_exr_round_trip_all_design_layers(tmp_path):
    rng = _rng()
    beauty = rng.random((H, W, 3), dtype=np.float32) * 4
    beauty[0, 0] = [1e-30, 65504.0 * 10, -3.5]  # beyond half range: FLOAT type must keep it
    layers = _design_layers(rng)
    path = tmp_path / "frame.exr"
    write_exr(path, beauty, layers)

    # Channel names and pixel type, checked with OpenEXR directly.
    f = OpenEXR.File(str(path), separate_channels=True)
    names = set(f.channels())
    expected = {"R", "G", "B",
                "albedo.R", "albedo.G", "albedo.B",
                "diffuse.R", "diffuse.G", "diffuse.B",
                "specular.R", "specular.G", "specular.B",
                "emission.R", "emission.G", "emission.B",
                "normal.X", "normal.Y", "normal.Z",
                "position.X", "position.Y", "position.Z",
                "depth.Z", "motion.X", "motion.Y",
                "confidence.Y",
                "extra4.R", "extra4.G", "extra4.B", "extra4.A"}
    assert names == expected
    for ch in f.channels().values():
        assert ch.type() == OpenEXR.FLOAT
    assert f.header()["compression"] == OpenEXR.ZIP_COMPRESSION
    # Spot check one named channel against its source, bypassing read_exr.
    np.testing.assert_array_equal(f.channels()["normal.Y"].pixels, layers["normal"][:, :, 1])

    # Bit-exact float32 round trip (tolerance 0: FLOAT is lossless, ZIP is lossless).
    back = read_exr(path)
    assert set(back) == {"beauty", *layers}
    np.testing.assert_array_equal(back["beauty"], beauty)
    assert back["beauty"].dtype == np.float32
    for name, arr in layers.items():
        assert back[name].shape == arr.shape, name  # 1-channel layers come back 2-D
        np.testing.assert_array_equal(back[name], arr, err_msg=name)
    # read_image on an EXR gives the beauty.
    np.testing.assert_array_equal(read_image(path), beauty)
    assert _no_temp_files(tmp_path) == []


@pytest.mark.parametrize("name,shape", [
    ("normal", (H, W)),        # 3-letter layer given a 2-D array
    ("motion", (H, W, 3)),     # XY layer given 3 channels
    ("depth", (H, W, 3)),      # Z layer given 3 channels
    ("other", (H, W, 2)),      # fallback has no 2-channel rule
    ("albedo", (H + 1, W, 3)),  # size differs from the beauty
    ("bad.name", (H, W)),      # '.' would break the channel naming
], ids=["normal-2d", "motion-3ch", "depth-3ch", "fallback-2ch", "size", "dot-name"])
def test_exr_bad_layers_raise_and_write_nothing(tmp_path, name, shape):
    path = tmp_path / "bad.exr"
    with pytest.raises(OutputError) as ei:
        write_exr(path, np.zeros((H, W, 3), np.float32), {name: np.zeros(shape, np.float32)})
    assert str(path) in str(ei.value) and "\n" not in str(ei.value)
    assert not path.exists()
    assert _no_temp_files(tmp_path) == []


def test_exr_float64_input_is_stored_as_float32(tmp_path):
    # OpenEXR's binding rejects float64 arrays; write_exr must convert.
    beauty = np.full((H, W, 3), 0.1, dtype=np.float64)
    write_exr(tmp_path / "a.exr", beauty, {"depth": np.full((H, W), 2.0)})
    back = read_exr(tmp_path / "a.exr")
    np.testing.assert_array_equal(back["beauty"], beauty.astype(np.float32))
    np.testing.assert_array_equal(back["depth"], np.full((H, W), 2.0, np.float32))


def test_exr_beauty_orientation_row0_is_top(tmp_path):
    # Row 0 is the top (DESIGN): a ramp along y must survive unflipped.
    beauty = np.zeros((H, W, 3), np.float32)
    beauty[:, :, 0] = np.arange(H, dtype=np.float32)[:, None]
    beauty[:, :, 1] = np.arange(W, dtype=np.float32)[None, :]
    write_exr(tmp_path / "o.exr", beauty)
    np.testing.assert_array_equal(read_exr(tmp_path / "o.exr")["beauty"], beauty)


def test_read_exr_missing_and_corrupt(tmp_path):
    with pytest.raises(OutputError, match="no such file"):
        read_exr(tmp_path / "nope.exr")
    bad = tmp_path / "bad.exr"
    bad.write_bytes(b"not an exr")
    with pytest.raises(OutputError, match="could not read EXR"):
        read_exr(bad)


# ---------------------------------------------------------------- PNG ------

def test_png_round_trip_through_read_image(tmp_path):
    rng = _rng()
    lin = rng.random((H, W, 3), dtype=np.float32)
    path = tmp_path / "x.png"
    write_png(path, lin)
    back = read_image(path)
    assert back.shape == (H, W, 3) and back.dtype == np.float32
    # Tolerance: PNG stores round(srgb(x) * 255), so in sRGB space the error
    # is at most half a code (0.5/255); we compare in sRGB space against 1/255
    # to leave room for float32 rounding in the encode/decode.  (In linear
    # space the error is not uniform: the curve is steepest near 0.)
    assert np.max(np.abs(srgb_encode(back) - srgb_encode(lin))) <= 1.0 / 255.0
    # A uint8 image is written as is: bit-exact codes.
    u8 = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    write_png(path, u8)
    np.testing.assert_array_equal(to_display_u8(read_image(path)), u8)
    assert _no_temp_files(tmp_path) == []


def test_png_bad_shape_raises(tmp_path):
    with pytest.raises(OutputError, match="H x W x 3"):
        write_png(tmp_path / "x.png", np.zeros((H, W, 2), np.uint8))
    assert not (tmp_path / "x.png").exists()


def test_write_image_png_applies_exposure_and_tonemap(tmp_path):
    lin = np.full((2, 2, 3), 0.25, np.float32)
    write_image(tmp_path / "e.png", lin, exposure=2.0)  # 0.25 * 4 = 1.0 -> white
    np.testing.assert_array_equal(to_display_u8(read_image(tmp_path / "e.png")), 255)
    write_image(tmp_path / "r.png", np.ones((2, 2, 3), np.float32), tonemap="reinhard")
    # reinhard(1) = 0.5 -> sRGB 0.735357 -> code round(187.52) = 188; exact integer check.
    from PIL import Image

    with Image.open(tmp_path / "r.png") as im:
        assert np.asarray(im).tolist() == [[[188] * 3] * 2] * 2


# ---------------------------------------------------------------- NPY ------

def test_npy_round_trip(tmp_path):
    rng = _rng()
    a = rng.standard_normal((H, W, 3)).astype(np.float32) * 1e3
    write_image(tmp_path / "a.npy", a)
    back = read_image(tmp_path / "a.npy")
    assert back.dtype == np.float32
    np.testing.assert_array_equal(back, a)  # raw float32: bit-exact
    assert _no_temp_files(tmp_path) == []


def test_write_image_exr_dispatch_with_layers(tmp_path):
    rng = _rng()
    a = rng.random((H, W, 3), dtype=np.float32)
    write_image(tmp_path / "a.exr", a, layers={"depth": a[:, :, 0]}, exposure=3.0)
    back = read_exr(tmp_path / "a.exr")
    np.testing.assert_array_equal(back["beauty"], a)  # EXR stays linear: exposure not applied
    np.testing.assert_array_equal(back["depth"], a[:, :, 0])


# ------------------------------------------------------ paths and errors ---

@pytest.mark.parametrize("template,frame,expected", [
    ("out_{frame:04d}.exr", 7, "out_0007.exr"),
    ("out_{frame:04d}.exr", 12345, "out_12345.exr"),
    ("f{frame}.png", 3, "f3.png"),
    ("still.png", 9, "still.png"),
    ("dir/{frame:03d}/x.npy", 1, "dir/001/x.npy"),
], ids=["pad4", "overflow-pad", "plain", "no-field", "in-dir"])
def test_format_frame_path(template, frame, expected):
    assert format_frame_path(template, frame) == expected


@pytest.mark.parametrize("template", ["out_{frame:q}.exr", "out_{frame}_{name}.exr"],
                         ids=["bad-spec", "other-field"])
def test_format_frame_path_bad_template(template):
    with pytest.raises(OutputError) as ei:
        format_frame_path(template, 1)
    assert template in str(ei.value)


def test_unknown_extension_errors(tmp_path):
    with pytest.raises(OutputError) as ei:
        write_image(tmp_path / "x.tiff", np.zeros((2, 2, 3), np.float32))
    msg = str(ei.value)
    assert "x.tiff" in msg and ".exr" in msg and ".png" in msg and ".npy" in msg
    assert not (tmp_path / "x.tiff").exists()
    p = tmp_path / "y.bmp"
    p.write_bytes(b"BM")
    with pytest.raises(OutputError) as ei:
        read_image(p)
    assert "y.bmp" in str(ei.value) and ".exr" in str(ei.value)


@pytest.mark.parametrize("ext", [".exr", ".png", ".npy"])
def test_read_image_missing_file(tmp_path, ext):
    p = tmp_path / f"missing{ext}"
    with pytest.raises(OutputError) as ei:
        read_image(p)
    assert str(p) in str(ei.value)


# -------------------------------------------------------------- atomic -----

def test_atomic_write_failure_leaves_nothing(tmp_path):
    target = tmp_path / "sub" / "out.exr"
    seen = {}

    def boom(tmp):
        seen["tmp"] = tmp
        with open(tmp, "wb") as fh:
            fh.write(b"half")  # half-written data that must not survive
        raise RuntimeError("disk on fire")

    with pytest.raises(RuntimeError, match="disk on fire"):  # re-raised unchanged
        atomic_write(target, boom)
    assert not target.exists()
    assert os.listdir(target.parent) == []  # no tmp file either (the folder was created)
    # The temporary path was in the same folder and kept the extension.
    assert os.path.dirname(seen["tmp"]) == str(target.parent)
    assert seen["tmp"].endswith(".exr") and os.path.basename(seen["tmp"]).startswith(".out_")


def test_atomic_write_failure_keeps_old_file(tmp_path):
    target = tmp_path / "out.npy"
    target.write_bytes(b"old")

    def boom(tmp):
        open(tmp, "wb").close()
        raise ValueError("nope")

    with pytest.raises(ValueError):
        atomic_write(target, boom)
    assert target.read_bytes() == b"old"
    assert _no_temp_files(tmp_path) == []


def test_atomic_write_success_and_writer_without_file(tmp_path):
    target = tmp_path / "a.txt"
    def write_hi(tmp):
        with open(tmp, "w") as fh:
            fh.write("hi")

    atomic_write(target, write_hi)
    assert target.read_text() == "hi"
    with pytest.raises(OutputError):
        atomic_write(tmp_path / "b.txt", lambda tmp: None)
    assert not (tmp_path / "b.txt").exists()


def test_exr_writer_error_is_one_line_output_error(tmp_path, monkeypatch):
    # A library failure inside the writer becomes OutputError naming the path.
    def broken(*a, **k):
        raise RuntimeError("line one\nline two")

    monkeypatch.setattr(OpenEXR, "File", broken)
    p = tmp_path / "x.exr"
    with pytest.raises(OutputError) as ei:
        write_exr(p, np.zeros((2, 2, 3), np.float32))
    assert str(p) in str(ei.value) and "\n" not in str(ei.value)
    assert os.listdir(tmp_path) == []


# --------------------------------------------------------- sRGB / tone -----

def test_srgb_encode_decode_inverse():
    x = np.concatenate([np.linspace(0.0, 1.0, 1001), [0.0031308, 0.04045, 1e-5]])
    # Tolerance 1e-6: float64 pow/where round trip; the curve is C0 at the
    # knee, so no branch mismatch larger than that.
    np.testing.assert_allclose(srgb_decode(srgb_encode(x)), x, atol=1e-6, rtol=0)
    np.testing.assert_allclose(srgb_encode(srgb_decode(x)), x, atol=1e-6, rtol=0)
    # Known values of the standard curve (exact to 1e-6 from the formula).
    np.testing.assert_allclose(srgb_encode(np.array([0.0, 0.5, 1.0, 0.001])),
                               [0.0, 0.735356983, 1.0, 0.01292], atol=1e-6)
    # Clamping: out-of-range and non-finite inputs land in [0, 1].
    np.testing.assert_array_equal(srgb_encode(np.array([-1.0, 2.0, np.nan, np.inf])),
                                  [0.0, 1.0, 0.0, 1.0])
    assert srgb_encode(np.zeros(2, np.float32)).dtype == np.float32


def test_to_display_u8_nonfinite_is_safe():
    img = np.array([[[np.nan, np.inf, -np.inf], [1e30, -5.0, 0.5]]], np.float32)
    for tm in ("clamp", "reinhard", "aces"):
        with np.errstate(all="raise"):  # no floating-point warnings leak either
            out = to_display_u8(img, exposure=0.0, tonemap=tm)
        assert out.dtype == np.uint8 and out.shape == (1, 2, 3)
        assert out[0, 0, 0] == 0      # NaN -> black
        assert out[0, 0, 1] == 255    # +Inf -> white (every tone map saturates)
        assert out[0, 0, 2] == 0      # -Inf -> black
        assert out[0, 1, 0] == 255    # huge finite -> white
        assert out[0, 1, 1] == 0      # negative -> black
    # Extreme exposure does not overflow into NaN.
    with np.errstate(all="raise"):
        assert to_display_u8(img, exposure=1e4).dtype == np.uint8


@pytest.mark.parametrize("tm,value,expected", [
    # Codes computed independently in float64 from the formulas:
    ("clamp", 0.5, 188),     # srgb(0.5) = 0.735357 -> 187.516 -> 188
    ("clamp", 3.0, 255),     # clamped to 1 -> 255
    ("reinhard", 1.0, 188),  # 1/(1+1) = 0.5 -> 188
    ("reinhard", 3.0, 225),  # 3/4 = 0.75 -> srgb 0.880825 -> 224.61 -> 225
    ("aces", 1.0, 232),      # 2.54/3.16 = 0.803797 -> srgb 0.908230 -> 231.60 -> 232
], ids=["clamp", "clamp-over", "reinhard", "reinhard-3", "aces"])
def test_to_display_u8_tonemaps_known_values(tm, value, expected):
    out = to_display_u8(np.full((1, 1, 3), value, np.float32), tonemap=tm)
    # Exact integer codes: every expected value is >= 0.09 codes away from a
    # rounding boundary, far above float32 error.
    assert out.tolist() == [[[expected] * 3]]


def test_to_display_u8_unknown_tonemap():
    with pytest.raises(ValueError, match="reinhard"):
        to_display_u8(np.zeros((1, 1, 3)), tonemap="filmic")


def test_module_exports():
    assert LAYER_CHANNELS["normal"] == "XYZ" and LAYER_CHANNELS["depth"] == "Z"
    assert issubclass(gio.OutputError, Exception)
    from mgl_gi.errors import MglGiError
    assert issubclass(gio.OutputError, MglGiError)  # the CLI's one-line errors

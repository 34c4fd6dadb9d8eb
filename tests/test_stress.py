"""Stress suite: adversarial inputs through the pipeline as it stands.

Every output finite, every bad input a clear one-line error that names the file and the key,
nothing half written. Scenes are TOML strings written to tmp_path; images are tiny.
Numbered like Mitsuba's parametrized cases; each says what it guards against.
"""
from __future__ import annotations

import os
import re

import warnings

import numpy as np
import pytest

import mgl_gi
from mgl_gi.errors import MglGiError, SceneError

from scenes import cornell_toml

CORNELL = cornell_toml(glossy=True)     # tests/scenes.py; the cases below edit its text


W, H = 32, 18
DENOISERS = ("none", "svgf")


def _write(tmp_path, text, name="scene.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _load(tmp_path, text, name="scene.toml"):
    return mgl_gi.load_scene(_write(tmp_path, text, name))


def _render(scene, ctx, frames=1, **kw):
    kw.setdefault("width", W)
    kw.setdefault("height", H)
    r = mgl_gi.Renderer(scene, ctx=ctx, **kw)
    outs = [r.render(f) for f in range(frames)]
    r.release()
    return outs


def _assert_finite(out: dict):
    for name, arr in out.items():
        assert np.all(np.isfinite(arr)), f"{name} has non-finite values"


def _render_injected(scene, ctx, inject: dict, before: str, denoise="none", frames=3, bad_frame=1, **kw):
    """Renders `frames` frames; in frame `bad_frame` the arrays of `inject` are uploaded with
    pipeline.buffers.write just before the pass named `before` runs. Returns each frame's
    colour and the pipeline (for reading its buffers)."""
    r = mgl_gi.Renderer(scene, width=kw.pop("width", W), height=kw.pop("height", H), denoise=denoise, ctx=ctx, **kw)
    pipe = r.pipeline
    assert before in pipe.pass_names, (before, pipe.pass_names)
    colours = []
    for frame in range(frames):
        fc = pipe.frame_context(frame)
        for p in pipe.passes:
            if frame == bad_frame and p.name == before:
                for name, arr in inject.items():
                    pipe.buffers.write(name, arr)
            p.run(fc)
        colours.append(pipe.read("color"))
    return colours, pipe


def _bad_radiance(kind: str, h=H, w=W) -> np.ndarray:
    a = np.full((h, w, 4), 0.5, np.float32)
    if kind == "nan":
        a[...] = np.nan
    elif kind == "inf":
        a[...] = np.inf
    elif kind == "-inf":
        a[...] = -np.inf
    elif kind == "huge":
        a[...] = 1e30
    elif kind == "mixed":
        a[::2, ::2] = np.nan
        a[1::2, ::3] = np.inf
        a[::3, 1::2] = -1e30
    elif kind == "fireflies":               # a few pixels 1e4 times brighter than the rest
        a[::5, ::7] = 1e4
    return a


# -------------------------------------------------- 1. NaN / Inf / huge radiance ------

@pytest.mark.parametrize("kind", ["nan", "inf", "-inf", "huge", "mixed", "fireflies"])
def test_01_bad_radiance_before_compose(gl_ctx, tmp_path, kind):
    """Compose without a denoiser shows `radiance`: it must never show NaN/Inf."""
    scene = _load(tmp_path, CORNELL)
    colours, pipe = _render_injected(scene, gl_ctx, {"radiance": _bad_radiance(kind)}, "compose", frames=2)
    assert np.all(np.isfinite(colours[1])) and np.all(colours[1] >= 0.0)
    assert np.all(np.isfinite(pipe.read("display")))


@pytest.mark.parametrize("kind", ["nan", "inf", "-inf", "huge", "mixed", "fireflies"])
def test_02_bad_radiance_before_svgf(gl_ctx, tmp_path, kind):
    """NaN/Inf/huge demodulated radiance entering SVGF: the output stays finite, the history is
    not poisoned, and two frames later the image is back (SVGF treats the values as 0 / clamps)."""
    scene = _load(tmp_path, CORNELL)
    bad = _bad_radiance(kind)
    colours, pipe = _render_injected(scene, gl_ctx, {"diffuse": bad, "specular": bad}, "svgf_temporal",
                                     denoise="svgf", frames=4)
    assert all(np.all(np.isfinite(c)) for c in colours)
    for name in ("svgf_history_diffuse", "svgf_history_specular", "svgf_moments", "svgf_diffuse", "svgf_specular"):
        assert np.all(np.isfinite(pipe.read(name))), name
    assert np.all(np.isfinite(pipe.buffers.read("svgf_moments", previous=True)))
    # the clamp keeps even fireflies and 1e30 within SVGF_MAX_VALUE = 6e4
    assert pipe.read("svgf_history_diffuse").max() <= 6e4 * (1 + 1e-6)
    assert colours[3].mean() > 0.3 * colours[0].mean()


def test_03_nan_motion_vectors_before_svgf(gl_ctx, tmp_path):
    """Non-finite or absurd motion vectors: no reprojection for those pixels, nothing poisoned."""
    scene = _load(tmp_path, CORNELL)
    mo = np.zeros((H, W, 2), np.float32)
    mo[::2] = np.nan
    mo[1::2, ::2] = np.inf
    mo[1::2, 1::2] = 3e9
    colours, pipe = _render_injected(scene, gl_ctx, {"motion": mo}, "svgf_temporal", denoise="svgf", frames=3)
    assert all(np.all(np.isfinite(c)) for c in colours)
    length = pipe.read("svgf_history_len")[..., 0]
    assert np.all(length <= 2.0)                       # frame 1 restarted every pixel's history


@pytest.mark.filterwarnings("ignore:overflow encountered in cast")   # the upload overflows on purpose
@pytest.mark.parametrize("denoise", DENOISERS)
def test_04_half_precision_overflow_stays_finite(gl_ctx, tmp_path, denoise):
    """rgba16f holds at most 65504: radiance of 1e5 overflows to Inf in the buffer, and must not
    reach the output."""
    scene = _load(tmp_path, CORNELL)
    target = "compose" if denoise == "none" else "svgf_temporal"
    bad = _bad_radiance("fireflies")
    bad[bad > 1] = 1e5
    colours, pipe = _render_injected(scene, gl_ctx, {"radiance": bad, "diffuse": bad, "specular": bad}, target,
                                     denoise=denoise, frames=3, precision="half")
    assert all(np.all(np.isfinite(c)) for c in colours)


# ------------------------------------------------------------------- 2. lights ------

@pytest.mark.parametrize("edge2, why", [("[0.0, 0.0, 0.0]", "a non-zero vector"),
                                        ("[1.0, 0.0, 0.0]", "zero area"),
                                        ("[1e-14, 0.0, 1e-14]", "zero area")],
                         ids=["zero_edge", "parallel_edges", "degenerate_tiny"])
def test_05_zero_area_light_is_a_scene_error(tmp_path, edge2, why):
    text = CORNELL.replace("edge2 = [0.0, 0.0, 0.4]\nradiance", f"edge2 = {edge2}\nradiance")
    path = _write(tmp_path, text)
    with pytest.raises(SceneError, match=re.escape(str(path)) + r": lights\[0\]\.edge2: expected .*" + why):
        mgl_gi.load_scene(path)


@pytest.mark.parametrize("denoise", DENOISERS)
def test_06_enormous_light_radiance(gl_ctx, tmp_path, denoise):
    """Radiance 1e30 (finite in float32): the image is finite and saturated where lit."""
    scene = _load(tmp_path, CORNELL.replace("radiance = [17.0, 12.0, 4.0]", "radiance = [1e30, 1e30, 1e30]"))
    out = _render(scene, gl_ctx, frames=2, denoise=denoise)[-1]
    _assert_finite(out)
    assert out["display"].max() == 255


def test_07_light_radiance_beyond_float32_is_a_scene_error(tmp_path):
    """1e300 is a finite TOML number but Inf on the GPU: refused at load, not rendered black."""
    path = _write(tmp_path, CORNELL.replace("radiance = [17.0, 12.0, 4.0]", "radiance = [1e300, 1.0, 1.0]"))
    with pytest.raises(SceneError, match=r"lights\[0\]\.radiance: expected .*float32"):
        mgl_gi.load_scene(path)


def test_08_enormous_light_area(gl_ctx, tmp_path):
    """A 2 km x 2 km light just under the ceiling (its edges far outside the box): finite."""
    text = CORNELL.replace("corner = [-0.25, 1.98, -0.2]\nedge1 = [0.5, 0.0, 0.0]\nedge2 = [0.0, 0.0, 0.4]",
                           "corner = [-1e3, 1.98, -1e3]\nedge1 = [2e3, 0.0, 0.0]\nedge2 = [0.0, 0.0, 2e3]")
    assert text != CORNELL
    out = _render(_load(tmp_path, text), gl_ctx)[0]
    _assert_finite(out)
    assert out["color"].mean() > 0.0


# ------------------------------------------------------------------- 3. camera ------

@pytest.mark.parametrize("where", ["[-0.33, 0.6, -0.3]", "[0.35, 0.3, 0.3]"], ids=["inside_box", "inside_sphere"])
@pytest.mark.parametrize("denoise", DENOISERS)
def test_09_camera_inside_an_object(gl_ctx, tmp_path, where, denoise):
    text = CORNELL.replace("position = [0.0, 1.0, 3.9]", f"position = {where}").replace(
        "look_at = [0.0, 1.0, 0.0]", "look_at = [0.0, 1.0, -5.0]")
    out = _render(_load(tmp_path, text), gl_ctx, frames=2, denoise=denoise)[-1]
    _assert_finite(out)


@pytest.mark.parametrize("fov", [1e-3, 0.5, 170.0, 179.9])
def test_10_extreme_field_of_view(gl_ctx, tmp_path, fov):
    out = _render(_load(tmp_path, CORNELL.replace("fov_y = 40.0", f"fov_y = {fov}")), gl_ctx, denoise="svgf",
                  frames=2)[-1]
    _assert_finite(out)
    if fov < 1.0:                       # a sliver of the back wall: lit, nearly uniform
        assert out["color"].mean() > 0.0


@pytest.mark.parametrize("fov", ["0.0", "180.0", "-10.0", "nan", "inf"])
def test_11_impossible_field_of_view_is_a_scene_error(tmp_path, fov):
    path = _write(tmp_path, CORNELL.replace("fov_y = 40.0", f"fov_y = {fov}"))
    with pytest.raises(SceneError, match=re.escape(str(path)) + r": camera\.fov_y: expected "):
        mgl_gi.load_scene(path)


# -------------------------------------------------------------------- 4. scale ------

_SCALED_KEYS = ("corner", "edge1", "edge2", "center", "size", "position", "look_at")


def scaled(text: str, k: float) -> str:
    """The scene with every length multiplied by k (radiance is scale-free: the same image)."""
    out = []
    for line in text.splitlines():
        key = line.split("=")[0].strip()
        if key in _SCALED_KEYS:
            vals = [float(v) for v in line.split("=", 1)[1].strip(" []").split(",")]
            line = f"{key} = [{', '.join(repr(v * k) for v in vals)}]"
        elif key == "radius":
            line = f"radius = {float(line.split('=')[1]) * k!r}"
        out.append(line)
    return "\n".join(out)


@pytest.mark.parametrize("k", [1e-3, 1e5])
def test_12_scene_scale_does_not_change_the_image(gl_ctx, tmp_path, k):
    """The same random numbers drive the same paths at any scale (scale-relative epsilons):
    measured mean |difference| / mean 1e-4..2e-4 at 1e-3 and 1e5; tolerance 2e-3, and under
    0.5% of pixels differ by more than 0.05 (float32 hit points at silhouettes)."""
    ref = _render(_load(tmp_path, scaled(CORNELL, 1.0), "a.toml"), gl_ctx, width=64, height=36)[0]["color"]
    out = _render(_load(tmp_path, scaled(CORNELL, k), "b.toml"), gl_ctx, width=64, height=36)[0]["color"]
    diff = np.abs(out - ref)
    assert diff.mean() / ref.mean() < 2e-3
    assert (diff.max(axis=-1) > 0.05).mean() < 0.005


# ---------------------------------------------------------------- 5. materials ------

@pytest.mark.parametrize("roughness", ["0.0", "1.0"])
@pytest.mark.parametrize("denoise", DENOISERS)
def test_13_roughness_exactly_0_and_1(gl_ctx, tmp_path, roughness, denoise):
    """Roughness 0 is a delta mirror (no division by a zero pdf), 1 the roughest GGX."""
    text = CORNELL.replace("roughness = 0.2", f"roughness = {roughness}").replace(
        "albedo = [0.9, 0.9, 0.9]", "albedo = [0.9, 0.9, 0.9]\nmetallic = 1.0")
    out = _render(_load(tmp_path, text), gl_ctx, frames=2, denoise=denoise)[-1]
    _assert_finite(out)
    assert out["color"].mean() > 0.0


def _furnace(bounces: int) -> str:
    """Six quads facing inwards (emission is one-sided, along edge1 x edge2), each 1% larger than
    the 2 m box so that no ray escapes through a seam."""
    a, e = -1.01, 2.02
    walls = [((a, -1, a), (0, 0, e), (e, 0, 0)), ((a, 1, a), (e, 0, 0), (0, 0, e)),      # floor, ceiling
             ((a, a, -1), (e, 0, 0), (0, e, 0)), ((a, a, 1), (0, e, 0), (e, 0, 0)),      # back, front
             ((-1, a, a), (0, e, 0), (0, 0, e)), ((1, a, a), (0, 0, e), (0, e, 0))]      # left, right
    text = f"""
[render]
bounces = {bounces}
[camera]
position = [0.1, -0.2, 0.3]
look_at = [0.0, 0.0, -1.0]
fov_y = 90.0
[materials.wall]
albedo = [1.0, 1.0, 1.0]
specular = 0.0
emission = [0.25, 0.5, 1.0]
"""
    for corner, e1, e2 in walls:
        text += (f'[[objects]]\nshape = "quad"\ncorner = {list(map(float, corner))}\nedge1 = {list(map(float, e1))}\n'
                 f'edge2 = {list(map(float, e2))}\nmaterial = "wall"\n')
    return text


@pytest.mark.parametrize("bounces", [0, 1, 4, 8])
@pytest.mark.parametrize("denoise", DENOISERS)
@pytest.mark.parametrize("precision", ["full", "half"])
def test_14_albedo_one_closed_box(gl_ctx, tmp_path, bounces, denoise, precision):
    """A furnace: walls of albedo 1 emitting E, seen from inside. The throughput never decays,
    so this guards against blow-up: the image is finite, at least E (seen directly), exactly E
    with 0 bounces (tolerance 1e-4 relative: float32; 2e-3 with half floats, rgba16f keeps 11
    significant bits: 4.9e-4 relative per rounding), and E (bounces + 1) on average.

    The walls are lights for next-event estimation, so one sample is MIS's sum of a light and a
    BSDF estimate, exact only in expectation: no pixel of a 1 spp frame beyond 2 E (bounces + 1)
    (measured up to 1.33x), and the image mean within 5 standard errors (from the pixels' own
    spread: every pixel has the same expectation) + 1e-3 of E (bounces + 1). SVGF averages
    neighbours (the spread no longer measures the mean's error) and remodulates with the
    mirror direction's kd (measured up to 0.75% above): its mean within 2%."""
    scene = _load(tmp_path, _furnace(bounces))
    out = _render(scene, gl_ctx, frames=2, denoise=denoise, precision=precision)[-1]
    _assert_finite(out)
    e = np.float32([0.25, 0.5, 1.0])
    rtol = 2e-3 if precision == "half" else 1e-4
    c = out["color"]
    assert np.all(c >= e * (1 - rtol))
    if bounces == 0:
        np.testing.assert_allclose(c, np.broadcast_to(e, c.shape), rtol=rtol)
        return
    r = c / (e * (bounces + 1))
    assert r.max() <= 2.0, f"a pixel reaches {r.max():.2f} E (bounces + 1)"
    tol = 0.02 if denoise == "svgf" else 5.0 * r.std() / np.sqrt(r.size) + 1e-3
    assert abs(r.mean() - 1.0) <= tol, f"mean {r.mean():.4f} of E (bounces + 1), tolerance {tol:.4f}"


@pytest.mark.parametrize("bounces", [4])
def test_14b_white_furnace_converges(gl_ctx, tmp_path, bounces):
    """DESIGN.md's furnace: radiance E (bounces + 1) everywhere. Every path carries E per vertex,
    so BSDF sampling alone would be noise-free; with the walls as NEE lights each sample is exact
    only in expectation. At 64 spp: the image mean within 5 standard errors (from the pixels'
    spread, noise alone here) + 1e-4 (float32 sums over 5 vertices), each pixel within 8 of
    those spreads (Gaussian tails reach ~3.5 over 576 pixels)."""
    out = _render(_load(tmp_path, _furnace(bounces)), gl_ctx, spp=64)[0]
    r = out["color"] / (np.float32([0.25, 0.5, 1.0]) * (bounces + 1))
    spread = float(r.std())
    assert 0.0 < spread < 0.05
    assert abs(r.mean() - 1.0) <= 5.0 * spread / np.sqrt(r.size) + 1e-4, r.mean()
    assert np.abs(r - 1.0).max() <= 8.0 * spread


# -------------------------------------------------------- 6. degenerate scenes ------

@pytest.mark.parametrize("text, expect", [("", 0.0), ("[environment]\nradiance = [0.5, 0.25, 1.0]", None)],
                         ids=["black", "sky_only"])
@pytest.mark.parametrize("denoise", DENOISERS)
def test_15_empty_scene(gl_ctx, tmp_path, text, expect, denoise):
    """No objects, no lights: the sky everywhere (black without one); nothing to filter. The
    Renderer says what the scene lacks (a SceneWarning per missing part), and renders anyway."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = _render(_load(tmp_path, text), gl_ctx, frames=2, denoise=denoise)[-1]
    said = [str(w.message) for w in caught if issubclass(w.category, mgl_gi.SceneWarning)]
    assert any("no [[objects]]" in m for m in said)
    assert any("nothing emits light" in m for m in said) == (expect is not None)
    _assert_finite(out)
    sky = np.float32([0.5, 0.25, 1.0]) if expect is None else np.zeros(3, np.float32)
    np.testing.assert_allclose(out["color"], np.broadcast_to(sky, out["color"].shape), rtol=1e-6)


@pytest.mark.parametrize("size", [(1, 1), (256, 2), (2, 256), (3, 1)], ids=["1x1", "256x2", "2x256", "3x1"])
@pytest.mark.parametrize("denoise", DENOISERS)
def test_16_tiny_and_very_wide_images(gl_ctx, tmp_path, size, denoise):
    w, h = size
    out = _render(_load(tmp_path, CORNELL), gl_ctx, frames=2, width=w, height=h, denoise=denoise)[-1]
    assert out["color"].shape == (h, w, 3)
    _assert_finite(out)


# -------------------------------------------------------------- 7. bad input ------

MALFORMED = [
    ("toml_syntax", "[camera\nfov_y = 40", r"<toml>: expected valid TOML"),
    ("unknown_key", "[camera]\nfov = 40.0", r"camera\.fov: expected a known key"),
    ("wrong_type", CORNELL.replace("radius = 0.3", 'radius = "big"'), r"objects\[6\]\.radius: expected a finite number"),
    ("missing_key", CORNELL.replace("radius = 0.3\n", ""), r"objects\[6\]\.radius: expected a value \(required key\)"),
    ("nan_literal", CORNELL.replace("radius = 0.3", "radius = nan"), r"objects\[6\]\.radius: expected a finite number"),
    ("negative_radius", CORNELL.replace("radius = 0.3", "radius = -0.3"), r"objects\[6\]\.radius: expected a number > 0"),
    ("unknown_material", CORNELL.replace('material = "glossy"', 'material = "gold"'), r"objects\[6\]\.material: expected the name of a"),
    ("unknown_shape", CORNELL.replace('shape = "sphere"', 'shape = "blob"'), r"objects\[6\]\.shape: expected one of"),
    ("albedo_above_one", CORNELL.replace("albedo = [0.9, 0.9, 0.9]", "albedo = [1.5, 0.9, 0.9]"), r"materials\.glossy\.albedo: expected values in \[0, 1\]"),
    ("short_vector", CORNELL.replace("center = [0.35, 0.3, 0.3]", "center = [0.35, 0.3]"), r"objects\[6\]\.center: expected an array of 3"),
    ("objects_not_array", '[objects]\nshape = "sphere"', r"objects: expected an array of tables"),
    ("look_at_equals_position", CORNELL.replace("look_at = [0.0, 1.0, 0.0]", "look_at = [0.0, 1.0, 3.9]"), r"camera\.look_at: expected a point other than position"),
    ("width_zero", "[render]\nwidth = 0", r"render\.width: expected an integer >= 1"),
    ("not_utf8", None, r"expected a readable UTF-8 file|expected valid TOML"),
]


@pytest.mark.parametrize("case, text, message", MALFORMED, ids=[m[0] for m in MALFORMED])
def test_17_malformed_scene_file_is_one_clear_line(tmp_path, case, text, message):
    path = tmp_path / "bad.toml"
    if text is None:
        path.write_bytes(b"\xff\xfe\x00garbage\x80\x81")
    else:
        path.write_text(text)
    with pytest.raises(SceneError) as info:
        mgl_gi.load_scene(path)
    msg = str(info.value)
    assert msg.startswith(str(path) + ": "), msg            # names the file
    assert re.search(message, msg), msg                       # names the key and what was expected
    assert "\n" not in msg.strip()


def test_18_missing_scene_file(tmp_path):
    with pytest.raises(SceneError, match="no such file"):
        mgl_gi.load_scene(tmp_path / "nope.toml")


@pytest.mark.parametrize("kw, message", [({"denoise": "magic"}, "unknown denoiser 'magic'"),
                                         ({"precision": "quarter"}, "unknown precision 'quarter'"),
                                         ({"tonemap": "filmic"}, "unknown tone map 'filmic'")])
def test_19_unknown_setting_is_a_clear_error(gl_ctx, tmp_path, kw, message):
    with pytest.raises(MglGiError, match=message):
        mgl_gi.Renderer(_load(tmp_path, CORNELL), width=W, height=H, ctx=gl_ctx, **kw)


# ---------------------------------------------------------- 8. nothing half written ------

def test_20_failed_write_leaves_nothing(gl_ctx, tmp_path):
    """An image the writer rejects (5 channels) raises OutputError and leaves no file, not even a temp."""
    from mgl_gi.io import OutputError, write_image
    out = _render(_load(tmp_path, CORNELL), gl_ctx)[0]
    target = tmp_path / "out"
    bad = np.concatenate([out["color"], out["color"][..., :2]], axis=-1)
    for ext in (".png", ".exr"):
        with pytest.raises((OutputError, ValueError)):
            write_image(target / f"frame{ext}", bad)
    assert not target.exists() or os.listdir(target) == []


def test_21_interrupted_write_keeps_the_old_file(tmp_path):
    """A writer that dies half way: the previous file is untouched, no temporary file remains."""
    from mgl_gi.io import atomic_write
    path = tmp_path / "render.exr"
    path.write_bytes(b"old complete file")

    def dies(tmp):
        with open(tmp, "wb") as f:
            f.write(b"half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(path, dies)
    assert path.read_bytes() == b"old complete file"
    assert os.listdir(tmp_path) == ["render.exr"]


def test_22_compare_on_bad_input_writes_nothing(tmp_path, capsys):
    from mgl_gi.compare import main
    (tmp_path / "a.npy").write_bytes(b"not numpy")
    assert main([str(tmp_path / "a.npy"), str(tmp_path / "a.npy"), "--json"]) == 2
    assert capsys.readouterr().out == ""
    assert sorted(os.listdir(tmp_path)) == ["a.npy"]

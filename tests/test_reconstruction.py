"""The reconstruction as a whole: pass selection, AOVs, numerical stability, history recovery,
disocclusion, convergence of a static view."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import mgl_gi
from mgl_gi.metrics import relmse
from mgl_gi.pipeline import DENOISERS, EXTRA_AOVS, build_passes
from mgl_gi.passes.rnlm_temporal import RnlmTemporal
from mgl_gi.passes.ssao import Ssao
from mgl_gi.passes.ssdo import Ssdo
from mgl_gi.scene import model as m
from mgl_gi.scene.features import scene_features

from conftest import SCENES
from recon_util import make_pipeline, render

W, H = 64, 36


@pytest.fixture(scope="module")
def room():
    return mgl_gi.load_scene(SCENES / "paper_room.toml")


@pytest.fixture(scope="module")
def cornell():
    return mgl_gi.load_scene(SCENES / "cornell.toml")


def only_glossy(scene):
    mats = {k: dataclasses.replace(v, roughness=0.1, metallic=1.0) for k, v in scene.materials.items()}
    return dataclasses.replace(scene, materials=mats)


# ---------------------------------------------------------------- pass selection

ON = {"ssao": Ssao.Params(enabled=True), "ssdo": Ssdo.Params(enabled=True)}
RNLM = ["rnlm_temporal", "rnlm_young", "rnlm_spatial"]
SELECTION = [
    # (id, scene builder, denoise, params, expected passes between pathtrace and compose)
    ("paper_room_default", lambda room, cornell: room, "rnlm", None, RNLM),   # SSAO/SSDO are options
    ("paper_room_all", lambda room, cornell: room, "rnlm", ON, ["ssdo"] + RNLM[:2] + ["ssao"] + RNLM[2:]),   # ssao reads the new history
    ("none", lambda room, cornell: room, "none", ON, []),
    ("cornell_no_glossy", lambda room, cornell: cornell, "rnlm", ON, RNLM[:2] + ["ssao"] + RNLM[2:]),
    ("all_glossy_no_matte", lambda room, cornell: only_glossy(room), "rnlm", ON, ["ssdo"] + RNLM),
    ("ssao_off", lambda room, cornell: room, "rnlm", {"ssdo": Ssdo.Params(enabled=True)}, ["ssdo"] + RNLM),
]


@pytest.mark.parametrize("case,build,denoise,params,expected", SELECTION, ids=[c[0] for c in SELECTION])
def test_pass_selection(gl_ctx, room, cornell, case, build, denoise, params, expected):
    pipe = make_pipeline(build(room, cornell), gl_ctx, W, H, params, denoise)
    # resolve: the antialiasing; with rnlm compose is folded into rnlm_spatial (select_passes)
    tail = ["resolve"] if denoise == "rnlm" else ["compose"]
    assert pipe.pass_names == ["prepass", "pathtrace"] + expected + tail
    stats = pipe.render_frame(0)
    assert list(stats.passes) == pipe.pass_names            # --stats: what ran, ms each
    assert all(ms >= 0.0 for ms in stats.passes.values())
    assert np.all(np.isfinite(pipe.read("color")))


def test_static_scene_accumulates_without_search(room, cornell):
    moving, still = scene_features(room), scene_features(room.with_camera_held())
    rt = RnlmTemporal()
    assert moving.has_motion and not still.has_motion
    assert "STATIC" not in rt.defines(moving, None) and rt.defines(still, None)["STATIC"] == 1
    assert rt.defines(scene_features(cornell), None)["STATIC"] == 1


def test_no_specular_lobe_means_no_specular_filtering(gl_ctx, cornell):
    """cornell has specular = 0 everywhere: HAS_SPECULAR is off, the specular buffer stays 0."""
    f = scene_features(cornell)
    assert not f.has_specular and "HAS_SPECULAR" not in f.defines()
    pipe = make_pipeline(cornell, gl_ctx, W, H)
    render(pipe, 0)
    render(pipe, 1)
    np.testing.assert_array_equal(pipe.read("history_specular")[..., :3], 0.0)
    np.testing.assert_array_equal(pipe.read("denoised_specular")[..., :3], 0.0)


def test_denoisers_and_bad_names():
    assert DENOISERS[0] == "rnlm" and {"none", "svgf", "oidn"} <= set(DENOISERS)
    with pytest.raises(mgl_gi.MglGiError, match="unknown denoiser 'nlm'"):
        build_passes("nlm")
    with pytest.raises(mgl_gi.MglGiError, match="unknown pass"):
        build_passes("rnlm", {"ssoa": Ssao.Params()})


def test_renderer_defaults_to_rnlm_and_returns_the_aovs(gl_ctx, room):
    r = mgl_gi.Renderer(room, width=W, height=H, ctx=gl_ctx, pass_params=ON)
    assert r.settings.denoise == "rnlm"
    out = r.render(0, aovs=EXTRA_AOVS)
    for name in EXTRA_AOVS:
        assert name in out and out[name].shape[:2] == (H, W) and np.all(np.isfinite(out[name])), name
    assert out["confidence"].shape == (H, W, 2) and out["ao"].shape == (H, W)


# ---------------------------------------------------------------- numerical stability

def poison(rng, shape, fraction=0.02):
    """A copy-on-write injector: NaN, +Inf, -Inf, -5 and 1e6 each in `fraction` of the pixels."""
    def inject(pipe):
        for name in ("diffuse", "specular"):
            a = pipe.read(name)
            for value in (np.nan, np.inf, -np.inf, -5.0, 1e6):
                mask = rng.random(shape) < fraction
                a[mask, :3] = value
            pipe.buffers.write(name, a)
    return inject


def run(scene, ctx, frames, inject_at=(), seed=3, params=ON):
    """Colour and history of each frame; the poison is injected on the frames in inject_at."""
    pipe = make_pipeline(scene, ctx, W, H, params)
    rng = np.random.default_rng(seed)
    out = []
    for f in frames:
        render(pipe, f, poison(rng, (H, W)) if f in inject_at else None)
        out.append({"color": pipe.read("color")[..., :3], "history": pipe.read("history_diffuse")[..., :3],
                    "spec": pipe.read("history_specular")[..., :3], "variance": pipe.read("variance"),
                    "moments": pipe.read("history_moments")})
    return out


@pytest.mark.parametrize("variant", ["moving", "static"])
def test_poisoned_radiance_never_reaches_the_output_and_history_recovers(gl_ctx, room, variant):
    scene = room if variant == "moving" else room.with_camera_held()
    frames = list(range(12))
    clean = run(scene, gl_ctx, frames)
    bad = run(scene, gl_ctx, frames, inject_at={0, 4, 5})      # frame 0: no history to lean on
    bound = max(c["color"].max() for c in clean)
    for f, (c, b) in enumerate(zip(clean, bad)):
        for key in ("color", "history", "spec", "variance", "moments"):
            assert np.all(np.isfinite(b[key])), f"frame {f}: non-finite {key}"
        assert b["color"].min() >= 0.0
        # Fireflies are clamped to a few times their neighbourhood: nothing near 1e6 gets out,
        # nothing brighter than twice the brightest clean frame.
        assert b["color"].max() <= 2.0 * bound, f"frame {f}: max {b['color'].max()} vs clean {bound}"
    # Recovery: the poisoned run's difference to the clean one (same random numbers) shrinks
    # after the last poisoned frame (5) and is within 1% relMSE of it four frames later; a
    # clean 1 spp frame is ~100% relMSE from the reference, so this is far below the noise.
    diffs = [relmse(b["color"], c["color"]) for c, b in zip(clean, bad)]
    assert diffs[9] < 0.01, diffs
    assert diffs[11] <= diffs[6], diffs


def test_all_nan_frame_keeps_the_history(gl_ctx, room):
    """A frame whose every sample is NaN: all weights are zero, the history carries on unchanged."""
    pipe = make_pipeline(room.with_camera_held(), gl_ctx, W, H)
    for f in range(3):
        render(pipe, f)
    before = pipe.read("history_diffuse")
    length = pipe.read("history_length")

    def all_nan(p):
        p.buffers.write("diffuse", np.full((H, W, 3), np.nan, np.float32))
        p.buffers.write("specular", np.full((H, W, 3), np.nan, np.float32))

    render(pipe, 3, all_nan)
    np.testing.assert_array_equal(pipe.read("history_diffuse"), before)
    np.testing.assert_array_equal(pipe.read("history_length"), length)
    assert np.all(np.isfinite(pipe.read("color")))
    # Without history there is nothing to keep: the output is black, not NaN.
    pipe = make_pipeline(room.with_camera_held(), gl_ctx, W, H)
    render(pipe, 0, all_nan)
    hit = pipe.read("position")[..., 3] > 0
    np.testing.assert_array_equal(pipe.read("denoised_diffuse")[..., :3][hit], 0.0)
    assert np.all(np.isfinite(pipe.read("color")))


def test_mirror_and_grazing_geometry_stay_finite(gl_ctx):
    """Roughness 0 (a delta lobe) and surfaces seen edge-on divide by nothing."""
    mats = (m.Material("mirror", albedo=(0.9, 0.9, 0.9), roughness=0.0, metallic=1.0),
            m.Material("matte", albedo=(0.5, 0.5, 0.5), roughness=1.0, specular=0.04))
    objects = (m.Quad("matte", (-5.0, 0.0, -5.0), (0.0, 0.0, 10.0), (10.0, 0.0, 0.0)),
               m.Sphere("mirror", (0.0, 0.5, 0.0), 0.5),
               m.Quad("mirror", (-1.0, 0.0, -1.5), (2.0, 0.0, 0.0), (0.0, 1.0, 0.0)))
    keys = (m.CameraKey(0, (0.0, 0.02, 3.0), (0.0, 0.02, 0.0)), m.CameraKey(4, (0.3, 0.05, 3.0), (0.0, 0.05, 0.0)))
    scene = m.Scene(render=m.RenderSettings(W, H, 1, 3, 0), camera=m.Camera(keys=keys, fov_y=60.0),
                    environment=m.Environment((0.6, 0.7, 0.9)), materials={x.name: x for x in mats},
                    objects=objects, lights=(m.SunLight((0.3, 1.0, 0.2), (2.0, 2.0, 2.0)),))
    pipe = make_pipeline(scene, gl_ctx, W, H, ON)
    for f in range(4):
        render(pipe, f)
        for name in ("color", "history_diffuse", "history_specular", "variance", "confidence", "ao", "do",
                     "denoised_diffuse", "denoised_specular"):
            assert np.all(np.isfinite(pipe.read(name))), f"frame {f}: {name}"


# ---------------------------------------------------------------- reprojection

def test_disocclusion_restarts_the_history(gl_ctx, room):
    """Pixels whose previous position was off screen have no history: length 1, confidence 0."""
    fast = tuple(m.CameraKey(k.frame // 10, k.position, k.look_at) for k in room.camera.keys)  # 10x faster
    pipe = make_pipeline(dataclasses.replace(room, camera=dataclasses.replace(room.camera, keys=fast)), gl_ctx, W, H)
    for f in range(4):
        render(pipe, f)
    motion, hit = pipe.read("motion"), pipe.read("position")[..., 3] > 0
    y, x = np.mgrid[0:H, 0:W]
    px, py = x + 0.5 - motion[..., 0], y + 0.5 - motion[..., 1]
    off = hit & ((px < -1.0) | (py < -1.0) | (px > W + 1.0) | (py > H + 1.0))  # beyond the search window
    assert off.sum() > 0, "the camera path should uncover the image's edge"
    np.testing.assert_array_equal(pipe.read("history_length")[..., 0][off], 1.0)
    np.testing.assert_array_equal(pipe.read("confidence")[..., 0][off], 0.0)
    # Elsewhere most pixels found their history.
    inside = hit & ~off
    assert np.mean(pipe.read("history_length")[..., 0][inside] > 1.0) > 0.8


# ---------------------------------------------------------------- convergence

def test_static_view_keeps_converging(gl_ctx, room):
    """No filter bias stays: the error keeps falling with frames, and after 32 frames it is
    within 2x of a raw 32 spp frame's (the issue's 256-frame check, small and short). Against a
    box-filtered (jittered) reference: the reconstruction antialiases its silhouettes (resolve).
    Measured err[32] / err[4]: 0.62 (0.0064 / 0.0103) with the blue-noise sampler, which lowers
    the early frames' error most, 0.58 (0.0075 / 0.0130) with independent numbers; the 512-spp
    reference's own noise is ~0.0045 of err[32] (against a 2048-spp one: 0.0053 / 0.0094).
    A bias that stayed would hold the ratio near 1."""
    scene = room.with_camera_held()
    ref = mgl_gi.Renderer(scene, width=W, height=H, spp=512, jitter=True, denoise="none", ctx=gl_ctx).render(0)["color"]
    raw32 = mgl_gi.Renderer(scene, width=W, height=H, spp=32, jitter=True, denoise="none", ctx=gl_ctx).render(0)["color"]
    pipe = make_pipeline(scene, gl_ctx, W, H)
    err = {}
    for f in range(32):
        render(pipe, f)
        if f + 1 in (4, 32):
            err[f + 1] = relmse(pipe.read("color")[..., :3], ref)
    assert err[32] < 0.7 * err[4], err
    assert err[32] <= 2.0 * relmse(raw32, ref), (err, relmse(raw32, ref))

"""Spatial RNLM (display filter): GL against the oracle, footprint, guides, and what it must keep."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import mgl_gi
from mgl_gi.oracle import rnlm_spatial as oracle
from mgl_gi.oracle.compose import remodulate
from mgl_gi.passes.rnlm_spatial import RnlmSpatial
from mgl_gi.passes.rnlm_young import RnlmYoung
from mgl_gi.passes.ssao import Ssao
from mgl_gi.passes.ssdo import Ssdo

from conftest import SCENES
from gl_backends import on_both_backends
from recon_util import close_fraction, make_pipeline, render, run_until, snapshot

from mgl_gi.buffers import guide_contact


@pytest.fixture(scope="module")
def room():
    return mgl_gi.load_scene(SCENES / "paper_room.toml")


def with_material(scene, name, **changes):
    mats = dict(scene.materials)
    mats[name] = dataclasses.replace(mats[name], **changes)
    return dataclasses.replace(scene, materials=mats)


INPUTS = ("history_diffuse", "history_specular", "history_geometry", "rnlm_guide", "position", "material", "ao", "do",
          "diffuse")     # diffuse: the path tracer's shadow codes in .w (SHADOW_STOP)


def spatial_inputs(pipe, names) -> dict:
    """The oracle's inputs: the buffers, and the guide's contact flag (rnlm_guide's depth sign)."""
    return {**snapshot(pipe, names), "contact": guide_contact(pipe.buffers.read_stored("rnlm_guide"))}

# (id, scene file, pass params, frames before)
GUIDES_ON = {"ssao": Ssao.Params(enabled=True), "ssdo": Ssdo.Params(enabled=True)}
CASES = [
    ("guides", "paper_room.toml", GUIDES_ON, [0, 1, 2]),
    ("guides_as_weights", "paper_room.toml", {**GUIDES_ON, "rnlm_spatial": RnlmSpatial.Params(guide_mode="weight")},
     [0, 1, 2]),
    ("no_guides", "paper_room.toml", {}, [0, 1, 2]),       # the default: SSAO and SSDO are options
    ("full_window", "paper_room.toml", {"rnlm_spatial": RnlmSpatial.Params(sparse=False, wide_frames=0.0)}, [0, 1, 2]),
    # the sparse window with its outer ring's corners (16 taps; the default is 12)
    ("outer_corners", "paper_room.toml", {"rnlm_spatial": RnlmSpatial.Params(outer_corners=True)}, [0, 1, 2]),
    ("wide_first_frame", "paper_room.toml", {"rnlm_spatial": RnlmSpatial.Params(sparse=False)}, []),   # taps 3 px apart
    ("first_frame", "paper_room.toml", GUIDES_ON, []),
    ("no_specular_lobe", "cornell.toml", GUIDES_ON, [0]),
    # the shadow stop (lib/shadow.glsl: a sun-lit scene) for histories shorter than 2 frames only
    ("shadow_frames_2", "moving_object.toml", {"rnlm_spatial": RnlmSpatial.Params(shadow_frames=2.0)}, [0, 1, 2]),
]

# float32 against float64: sums of <= 25 weighted terms whose weights are exponentials of
# noise-normalised distances; measured agreement is ~1e-5 relative, 1e-4 leaves margin,
# with 0.5% of pixels allowed beyond it (near-black pixels where the distance is huge).
RTOL, ATOL, MIN_FRACTION = 1e-4, 1e-6, 0.995


def with_young(pipe, fc, inp: dict) -> dict:
    """The spatial filter's inputs as it reads them: on a cold frame (rnlm_young ran: the first
    young_frames frames of a history or from a cut) the young-history filter's output in the
    history's place."""
    if fc.has_run("rnlm_young"):
        lobes = pipe.read("young_lobes").astype(np.float64)     # history_lobes' layout: diffuse, specular
        inp.update(history_diffuse=lobes[..., 0:4], history_specular=lobes[..., 4:8])
    return inp


@on_both_backends
@pytest.mark.parametrize("case,scene_file,params,before", CASES, ids=[c[0] for c in CASES])
def test_spatial_matches_oracle(gl_ctx, case, scene_file, params, before):
    scene = mgl_gi.load_scene(SCENES / scene_file)
    pipe = make_pipeline(scene, gl_ctx, params=params)
    for f in before:
        render(pipe, f)
    fc, sp = run_until(pipe, len(before), "rnlm_spatial")
    use_ao, use_do = sp.guides(fc)
    plain = ("no_guides", "full_window", "wide_first_frame", "shadow_frames_2", "outer_corners")
    assert use_ao == (case not in plain)
    assert use_do == (case not in plain + ("no_specular_lobe",))     # cornell has no glossy surface
    inp = with_young(pipe, fc, spatial_inputs(pipe, [n for n in INPUTS if (n != "ao" or use_ao) and (n != "do" or use_do)]))
    sp.run(fc)
    want = oracle.filter(inp, sp.params, fc.camera_uniforms, fc.features.has_specular, use_ao, use_do,
                         fc.settings.frame_jitter)
    if case == "shadow_frames_2":       # the case has pixels on both sides of the length test
        every = oracle.filter(inp, dataclasses.replace(sp.params, shadow_frames=1e30), fc.camera_uniforms,
                              fc.features.has_specular)
        assert close_fraction(want["denoised_diffuse"], every["denoised_diffuse"], RTOL, ATOL) < 0.99
    if case == "outer_corners":         # the corners change the result: the 12-tap oracle disagrees
        twelve = oracle.filter(inp, dataclasses.replace(sp.params, outer_corners=False), fc.camera_uniforms,
                               fc.features.has_specular)
        assert close_fraction(want["denoised_diffuse"], twelve["denoised_diffuse"], RTOL, ATOL) < 0.9
    for name in ("denoised_diffuse", "denoised_specular"):
        if name == "denoised_specular" and not fc.features.has_specular:
            continue
        frac = close_fraction(pipe.read(name), want[name], RTOL, ATOL)
        assert frac >= MIN_FRACTION, f"{case}: {name} agrees on {frac:.3%} of the pixels"
    # compose folded into the pass (the default): its colour is compose's oracle of the oracle's
    # lobes (same tolerance: the remodulation multiplies by factors <= 1 and adds the emission)
    assert sp.compose is not None and sp.compose.to_resolve
    g = snapshot(pipe, ("emission", "position", "normal", "albedo", "material"))
    lobes = {"diffuse": want["denoised_diffuse"], "specular": want["denoised_specular"]}
    colour = np.maximum(remodulate({**g, **lobes}, scene.camera.at(len(before)).position, fc.features.has_specular), 0.0)
    frac = close_fraction(pipe.read("composed")[..., :3], colour, RTOL, ATOL)
    assert frac >= MIN_FRACTION, f"{case}: composed agrees on {frac:.3%} of the pixels"


def test_the_frame_jitter_hands_over_sooner(gl_ctx, room):
    """With the frame jitter the neighbours fade after fade_frames_jitter frames, not
    fade_frames (the history already averages the pixel's area). The oracle with the right
    fade agrees (tolerances: test_spatial_matches_oracle's); with the other one it does not."""
    pipe = make_pipeline(room, gl_ctx, frame_jitter=True)
    for f in range(4):
        render(pipe, f)
    fc, sp = run_until(pipe, 4, "rnlm_spatial")
    assert fc.settings.frame_jitter and sp.fade_frames(True) != sp.fade_frames(False)
    inp = with_young(pipe, fc, spatial_inputs(pipe, [n for n in INPUTS if n not in ("ao", "do")]))
    sp.run(fc)
    got = pipe.read("denoised_diffuse")
    right = oracle.filter(inp, sp.params, fc.camera_uniforms, fc.features.has_specular, frame_jitter=True)
    wrong = oracle.filter(inp, sp.params, fc.camera_uniforms, fc.features.has_specular, frame_jitter=False)
    assert close_fraction(got, right["denoised_diffuse"], RTOL, ATOL) >= MIN_FRACTION
    assert close_fraction(got, wrong["denoised_diffuse"], RTOL, ATOL) < 0.9


def test_the_frame_jitter_stops_at_shadow_edges_at_every_history_length(gl_ctx):
    """With the frame jitter the shadow stop holds for histories of any length, not only below
    shadow_frames (passes/base.py shadow_frames_for): the oracle told so agrees (tolerances:
    test_spatial_matches_oracle's), the oracle on pixel centres' rule does not."""
    scene = mgl_gi.load_scene(SCENES / "moving_object.toml")
    pipe = make_pipeline(scene, gl_ctx, frame_jitter=True, params={"rnlm_spatial": RnlmSpatial.Params(shadow_frames=2.0)})
    for f in range(3):
        render(pipe, f)
    fc, sp = run_until(pipe, 3, "rnlm_spatial")
    inp = with_young(pipe, fc, spatial_inputs(pipe, [n for n in INPUTS if n not in ("ao", "do")]))
    sp.run(fc)
    got = pipe.read("denoised_diffuse")
    right = oracle.filter(inp, sp.params, fc.camera_uniforms, fc.features.has_specular, frame_jitter=True)
    centres = oracle.filter(inp, dataclasses.replace(sp.params, fade_frames=sp.params.fade_frames_jitter),
                            fc.camera_uniforms, fc.features.has_specular, frame_jitter=False)
    assert close_fraction(got, right["denoised_diffuse"], RTOL, ATOL) >= MIN_FRACTION
    assert close_fraction(got, centres["denoised_diffuse"], RTOL, ATOL) < 0.99


def test_compose_folded_in_renders_what_the_compose_pass_did_and_keeps_the_lobes_as_aovs(gl_ctx, room):
    """With compose folded into the spatial filter (select_passes; fuse_compose, the default) the
    frame is the one the separate compose pass made: the same maths in one dispatch (float32
    rounding of the same expressions: 1e-6 relative, all pixels). Its lobes are written only
    where read: an AOV asked for is the unfused pass's, one not asked for is not allocated."""
    unfused = {"rnlm_spatial": RnlmSpatial.Params(fuse_compose=False)}
    out = {}
    for key, params, aovs in (("fused", None, ("denoised_specular",)), ("unfused", unfused, ("denoised_specular",)),
                              ("lean", None, ())):
        with mgl_gi.Renderer(room, width=48, height=27, ctx=gl_ctx, pass_params=params, aovs=aovs) as r:
            names = r.pipeline.pass_names
            assert ("compose" in names) == (key == "unfused")
            out[key] = [r.render(f) for f in range(3)]
            assert ("denoised_diffuse" in r.pipeline.buffers) == (key == "unfused")
            assert ("denoised_specular" in r.pipeline.buffers) == (key != "lean")
    for a, b, c in zip(out["fused"], out["unfused"], out["lean"]):
        np.testing.assert_allclose(a["color"], b["color"], rtol=1e-6, atol=1e-7)
        assert np.abs(a["display"].astype(int) - b["display"].astype(int)).max() <= 1
        np.testing.assert_allclose(a["denoised_specular"], b["denoised_specular"], rtol=1e-6, atol=1e-7)
        assert np.array_equal(a["color"], c["color"])


def test_radius_0_passes_the_temporal_output_through(gl_ctx, room):
    """radius 0 (the sweep's rnlm-no-spatial) is the identity on the temporal output, exactly:
    one weight, the pixel's own, normalised (the young-history filter left out, as the sweep's
    ablation does: it would be this pass's input on frames 0-5)."""
    pipe = make_pipeline(room, gl_ctx, params={"rnlm_spatial": RnlmSpatial.Params(radius=0),
                                               "rnlm_young": RnlmYoung.Params(levels=0)})
    for f in range(3):
        render(pipe, f)
    for lobe in ("diffuse", "specular"):
        np.testing.assert_array_equal(pipe.read("denoised_" + lobe)[..., :3], pipe.read("history_" + lobe)[..., :3])


def test_mirror_specular_is_not_filtered(gl_ctx, room):
    """The specular footprint follows roughness: at roughness 0 only the pixel itself counts."""
    scene = with_material(room, "glossy_gold", roughness=0.0)
    pipe = make_pipeline(scene, gl_ctx)
    render(pipe, 0)
    mirror = (pipe.read("material")[..., 0] == 0.0) & (pipe.read("position")[..., 3] > 0)
    assert mirror.sum() > 50
    got = pipe.read("denoised_specular")[..., :3][mirror]
    np.testing.assert_array_equal(got, pipe.read("history_specular")[..., :3][mirror])
    assert np.all(np.isfinite(pipe.read("color")))


def test_constant_input_stays_constant(gl_ctx, room):
    """A flat radiance field is a fixed point of the whole reconstruction (weights are normalised)."""
    pipe = make_pipeline(room, gl_ctx)

    def inject(p):
        p.buffers.write("diffuse", np.full((36, 64, 3), 0.7, np.float32))
        p.buffers.write("specular", np.full((36, 64, 3), 0.3, np.float32))

    for f in range(3):
        render(pipe, f, inject)
    hit = pipe.read("position")[..., 3] > 0
    # The history is stored in half floats: 0.7 and 0.3 to the nearest of them (2.5e-4 relative).
    np.testing.assert_allclose(pipe.read("history_diffuse")[..., :3][hit], 0.7, rtol=3e-4)
    np.testing.assert_allclose(pipe.read("history_specular")[..., :3][hit], 0.3, rtol=3e-4)
    # (With the AO/DO ratio guides on, a flat field is not a fixed point: they rescale neighbours.)
    np.testing.assert_allclose(pipe.read("denoised_diffuse")[..., :3][hit], 0.7, rtol=3e-4)
    np.testing.assert_allclose(pipe.read("denoised_specular")[..., :3][hit], 0.3, rtol=3e-4)


def test_the_occluder_tilt_is_applied(gl_ctx, room):
    """Diffuse taps' weights lean towards the occluders (taps 2..8 plane footprints in front of
    the pixel's plane: contact shadows). GL agrees with the oracle with the tilt (tolerances:
    test_spatial_matches_oracle's); without it (occluder_tilt 0, the filter before issue 13's
    change) it does not, on the pixels that have an occluder in their window (more than 10% of
    paper_room's at 64x36, frame 3: its objects on the floor, the walls' corners; measured 39%)."""
    pipe = make_pipeline(room, gl_ctx)
    for f in range(3):
        render(pipe, f)
    fc, sp = run_until(pipe, 3, "rnlm_spatial")
    assert sp.params.occluder_tilt == 1.0
    inp = with_young(pipe, fc, spatial_inputs(pipe, [n for n in INPUTS if n not in ("ao", "do")]))
    sp.run(fc)
    got = pipe.read("denoised_diffuse")
    right = oracle.filter(inp, sp.params, fc.camera_uniforms, fc.features.has_specular)
    wrong = oracle.filter(inp, dataclasses.replace(sp.params, occluder_tilt=0.0), fc.camera_uniforms,
                          fc.features.has_specular)
    assert close_fraction(got, right["denoised_diffuse"], RTOL, ATOL) >= MIN_FRACTION
    assert close_fraction(got, wrong["denoised_diffuse"], RTOL, ATOL) < 0.9


def test_taps_are_narrow_at_contacts(gl_ctx, room):
    """Where the guide flags a contact (an occluder in the pixel's 3x3: rnlm_temporal's
    contact_plane_min / _max) the taps are 1 pixel apart whatever the history length. On the
    first frames (histories < wide_frames: taps 2-3 pixels apart elsewhere) GL agrees with the
    oracle (tolerances: test_spatial_matches_oracle's) and not with the oracle that ignores the
    flag, on the flagged pixels (paper_room at 64x36, frame 1: its furniture on the floor, the
    walls' corners; more than 2% of the pixels flagged)."""
    pipe = make_pipeline(room, gl_ctx)
    render(pipe, 0)
    fc, sp = run_until(pipe, 1, "rnlm_spatial")
    assert sp.params.narrow_at_contacts
    inp = with_young(pipe, fc, spatial_inputs(pipe, [n for n in INPUTS if n not in ("ao", "do")]))
    flagged = inp["contact"]
    assert flagged.mean() > 0.02, f"{flagged.mean():.3%} of the pixels flagged"
    sp.run(fc)
    got = pipe.read("denoised_diffuse")
    right = oracle.filter(inp, sp.params, fc.camera_uniforms, fc.features.has_specular)
    wrong = oracle.filter(inp, dataclasses.replace(sp.params, narrow_at_contacts=False), fc.camera_uniforms,
                          fc.features.has_specular)
    assert close_fraction(got, right["denoised_diffuse"], RTOL, ATOL) >= MIN_FRACTION
    assert close_fraction(got[flagged], wrong["denoised_diffuse"][flagged], RTOL, ATOL) < 0.5

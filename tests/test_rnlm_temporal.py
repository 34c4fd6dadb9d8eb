"""Temporal RNLM (eq. 2): the GL pass against its NumPy oracle, and the recursion's algebra.

Images are 64x36 renders of the paper's study case (or variants of it), so the inputs are
real G-buffers and 1 spp radiance; the oracle gets the very buffers the shader read.
"""
from __future__ import annotations


from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import mgl_gi
from mgl_gi.buffers import guide_contact, unpack_guide_geometry
from mgl_gi.oracle import rnlm_temporal as oracle
from mgl_gi.passes.rnlm_temporal import HISTORY_BUFFERS, RnlmTemporal
from mgl_gi.scene.load import parse_scene
from mgl_gi.scene.model import CameraKey

from conftest import SCENES
from gl_backends import on_both_backends
from recon_util import close_fraction, make_pipeline, render, run_until, snapshot, velocities


@pytest.fixture(scope="module")
def room():
    return mgl_gi.load_scene(SCENES / "paper_room.toml")


def cut_scene(room):
    """paper_room with a cut: frames 0 and 1 see the room from 5 m up (its floor 2 to 3 times as
    far as from the path's first camera, at frame 2), so last frame's pixels cover more of the
    surface than MAX_MAGNIFICATION times this frame's (on 87% of frame 2's hits)."""
    first = room.camera.keys[0]
    keys = (CameraKey(1, (0.0, 5.0, 1.8), (0.0, 0.0, -0.4)), CameraKey(2, first.position, first.look_at))
    return replace(room, camera=replace(room.camera, keys=keys))


def fast_scene(room):
    """paper_room's path 10x faster (its keys at frames 0, 3, 5): the view of a point turns by
    ~10 degrees a frame, about the glossy gold sphere's lobe (roughness 0.2, alpha 0.04: 2 alpha
    is 4.6 degrees), so its specular history's view test is well below 1 there."""
    keys = tuple(CameraKey(k.frame // 10, k.position, k.look_at) for k in room.camera.keys)
    return replace(room, camera=replace(room.camera, keys=keys))


# (case id, scene variant, frames rendered before the checked one, checked frame, Params)
CASES = [
    ("first_frame", "moving", [], 0, {}),        # no history: single-frame NLM (Ali & Hardie's first frame)
    ("moving", "moving", [0, 1, 2], 3, {}),      # block matching around the reprojected position
    ("static", "static", [0, 1, 2], 3, {}),      # progressive accumulation, no search
    ("jump", "moving", [0, 1], 5, {}),           # frames out of order: the history restarts
    ("no_reuse", "moving", [0, 1, 2], 3, {"reuse_history": False}),   # the no-temporal ablation: restarts
    ("cut", "cut", [0, 1], 2, {}),               # a camera cut from high above: footprint_quality < 1, the view test
    ("fast", "fast", [0, 1], 2, {}),             # a fast pan: the specular view test on the glossy sphere
    ("first_frame_drop1", "moving", [], 0, {"ring_drop": 1}),   # the firefly cap's robust mean, other drops
    ("first_frame_drop3", "moving", [], 0, {"ring_drop": 3}),
    # the shadow stop (lib/shadow.glsl) for histories shorter than 2 frames only: both sides of
    # the length test in one frame (the default's 10 is longer than these histories)
    ("shadow_frames_2", "moving", [0, 1, 2], 3, {"shadow_frames": 2.0}),
]
RESTARTS = ("first_frame", "jump", "no_reuse", "first_frame_drop1", "first_frame_drop3")

# Tolerances: the shader runs in float32 and the oracle in float64, and the history buffers
# are half floats (2^-11 relative rounding, 4.9e-4). The NLM weights are exponentials of
# noise-normalised distances, which amplify rounding on near-black pixels, and a texel's
# confidence switches at its tolerances (object, normal cone, 3 plane footprints) where
# float32 and float64 may fall on either side, so 0.5% of the pixels may differ; the rest
# agree to 2e-3 relative on the half-float outputs (4 half ulps), 1e-3 on the float32 ones.
RTOL, ATOL, MIN_FRACTION = 1e-3, 1e-5, 0.995
RTOL_HALF = 2e-3
# history_moments' sigma is sqrt(E[l^2] - E[l]^2): float32 cancellation leaves it an absolute
# error of about sqrt(2^-23 E[l^2]), 3.5e-4 at E[l^2] = 1 (a young history, 2 or 3 nearly equal
# samples, has sigma near 0: the cut case's frame 2 differs there by up to 2e-4).
SIGMA_ATOL = 4e-4
HALF = ("history_diffuse", "history_specular", "history_moments")
FLOAT = ("rnlm_lum", "history_length", "variance")


@on_both_backends
@pytest.mark.parametrize("case,variant,before,frame,params", CASES, ids=[c[0] for c in CASES])
def test_temporal_matches_oracle(gl_ctx, room, case, variant, before, frame, params):
    scene = {"moving": room, "static": room.with_camera_held(), "cut": cut_scene(room), "fast": fast_scene(room)}[variant]
    pipe = make_pipeline(scene, gl_ctx, params={"rnlm_temporal": RnlmTemporal.Params(**params)})
    for f in before:
        render(pipe, f)
    fc, rt = run_until(pipe, frame, "rnlm_temporal")
    names = ("position", "normal", "material", "motion", "object_id", "diffuse", "specular", "rnlm_guide", "history_diffuse", "history_specular") + HISTORY_BUFFERS
    inp = snapshot(pipe, names)
    # last frame's geometry sample, packed with its guide (buffers.unpack_guide_geometry)
    inp["history_geometry"] = unpack_guide_geometry(pipe.buffers.read_stored("rnlm_guide"))[1].astype(np.float64)
    reset = rt.restarts(fc)
    assert reset == (case in RESTARTS)
    rt.run(fc)
    want = oracle.fuse(inp, rt.params, fc.camera_uniforms, velocities(scene, frame), reset,
                       static=not fc.features.has_motion, has_specular=fc.features.has_specular,
                       frame_jitter=fc.settings.frame_jitter)
    if case == "shadow_frames_2":       # the case has pixels on both sides of the length test
        every = oracle.fuse(inp, replace(rt.params, shadow_frames=1e30), fc.camera_uniforms, velocities(scene, frame),
                            reset, static=False, has_specular=fc.features.has_specular)
        assert close_fraction(want["history_diffuse"], every["history_diffuse"], RTOL_HALF, ATOL) < 0.999
    for names_, rtol in ((HALF, RTOL_HALF), (FLOAT, RTOL)):
        for name in names_:
            got = pipe.read(name)
            w = want[name][..., :got.shape[-1]]
            if name == "history_moments":       # (mean, sigma) of each lobe: sigma to SIGMA_ATOL
                ok = np.abs(got - w) <= np.array([ATOL, SIGMA_ATOL, ATOL, SIGMA_ATOL]) + rtol * np.abs(w)
                frac = float(ok.all(-1).mean())
            else:
                frac = close_fraction(got, w, rtol, ATOL)
            assert frac >= MIN_FRACTION, f"{case}: {name} agrees on {frac:.3%} of the pixels"
    frac = close_fraction(pipe.read("confidence"), want["confidence"], RTOL, 1e-4)
    assert frac >= MIN_FRACTION, f"{case}: confidence agrees on {frac:.3%}"
    # history_geometry: octahedral normal and depth to half-float precision, ids exactly.
    geo, want_geo = pipe.read("history_geometry"), want["history_geometry"]
    np.testing.assert_allclose(geo[..., :2], want_geo[..., :2], atol=1e-3)
    np.testing.assert_allclose(geo[..., 2], want_geo[..., 2], rtol=1e-3)
    np.testing.assert_array_equal(geo[..., 3], want_geo[..., 3])
    # The guide (second dispatch) from the new history's luminance and variance (half floats).
    g = oracle.guide(pipe.read("rnlm_lum"), pipe.read("history_geometry"), rt.params.block_radius)
    assert close_fraction(pipe.read("rnlm_guide"), g, RTOL_HALF, 1e-6) >= 0.999
    # ... packed with this frame's geometry sample, bit for bit (the halves are stored as they are):
    # what the next frame's reprojection test and rnlm_spatial's taps read as history_geometry
    np.testing.assert_array_equal(unpack_guide_geometry(pipe.buffers.read_stored("rnlm_guide"))[1],
                                  pipe.read("history_geometry"))
    # ... and the contact flag in the depth's sign (float32 against float64 plane distances: a
    # neighbour within rounding of a band edge may flip; none did in the cases measured)
    flag = guide_contact(pipe.buffers.read_stored("rnlm_guide"))
    want_flag = oracle.contact(pipe.read("history_geometry"), fc.camera_uniforms, rt.params.contact_plane_min,
                               rt.params.contact_plane_max)
    assert np.mean(flag == want_flag) >= 0.999, f"{case}: contact flags agree on {np.mean(flag == want_flag):.3%}"


def test_a_turning_view_drops_the_glossy_history_not_the_matte(gl_ctx, room):
    """The view tests (RnlmTemporal.Params view_tol, spec_view_lobes): along the fast pan the
    glossy sphere's specular history fades (its reflection has moved by more than its lobe) while
    the diffuse history of the same pixels is kept; with the tests opened up it is kept too."""
    scene = fast_scene(room)
    gold = [i for i, o in enumerate(scene.objects) if o.material == "glossy_gold"]
    assert len(gold) == 1, "paper_room's glossy sphere"

    def confidence(params):
        pipe = make_pipeline(scene, gl_ctx, params={"rnlm_temporal": RnlmTemporal.Params(**params)})
        for f in range(3):
            render(pipe, f)
        sphere = pipe.read("object_id")[..., 0] == gold[0]
        assert sphere.sum() > 20, "the sphere should be in view"
        conf = pipe.read("confidence")
        return np.median(conf[..., 0][sphere]), np.median(conf[..., 1][sphere])

    diffuse, specular = confidence({})
    assert diffuse > 0.5, f"the sphere's diffuse history should be kept (median confidence {diffuse:.3f})"
    assert specular < 0.2, f"its specular history should fade (median confidence {specular:.3f})"
    diffuse_open, specular_open = confidence({"spec_view_lobes": 1e3, "view_tol": -0.99})
    assert specular_open > 2.0 * specular + 0.1, (
        f"without the view tests the specular history should be kept ({specular_open:.3f} against {specular:.3f})")
    assert abs(diffuse_open - diffuse) < 0.1


def test_a_mirror_keeps_its_history_along_a_slow_path(gl_ctx, room):
    """The specular view test takes alpha as at least spec_view_min_alpha: the gold sphere
    polished to roughness 0 keeps its specular history along paper_room's own (slow) path
    (median confidence 0.985; with alpha itself, 0: glossy.toml's mirror had lost its history
    so), and loses it along the fast pan (0.05: its reflection has moved)."""
    mats = dict(room.materials)
    mats["glossy_gold"] = replace(mats["glossy_gold"], roughness=0.0)
    gold = [i for i, o in enumerate(room.objects) if o.material == "glossy_gold"][0]

    def specular_confidence(scene):
        pipe = make_pipeline(replace(scene, materials=mats), gl_ctx)
        for f in range(4):
            render(pipe, f)
        sphere = pipe.read("object_id")[..., 0] == gold
        assert sphere.sum() > 20, "the sphere should be in view"
        return float(np.median(pipe.read("confidence")[..., 1][sphere]))

    slow, fast = specular_confidence(room), specular_confidence(fast_scene(room))
    assert slow > 0.5, f"the mirror's specular confidence on the slow path: median {slow:.3f}"
    assert fast < 0.2, f"... and on the fast pan: median {fast:.3f}"


def test_static_recursion_is_the_running_mean(gl_ctx, room):
    """With the in-frame neighbours off, a static view's history is exactly the mean of its inputs."""
    scene = room.with_camera_held()
    params = {"rnlm_temporal": RnlmTemporal.Params(lam=1e-12)}
    pipe = make_pipeline(scene, gl_ctx, params=params)
    rng = np.random.default_rng(1)
    inputs = []

    def inject(p):
        x = rng.uniform(0.0, 2.0, (36, 64, 3)).astype(np.float32)
        inputs.append(x)
        p.buffers.write("diffuse", x)

    for f in range(6):
        render(pipe, f, inject)
    hit = pipe.read("position")[..., 3] > 0
    got = pipe.read("history_diffuse")[..., :3][hit]
    want = np.mean(inputs, axis=0)[hit]
    # The history is half floats: each frame rounds the running mean to 2^-11 relative
    # (4.9e-4); the rounding errors of 6 frames add up to at most 2e-3.
    np.testing.assert_allclose(got, want, rtol=2e-3, atol=1e-5)
    # ... to nearest, so without a bias: the mean relative error stays within 2e-4 (llvmpipe's
    # own conversion truncates: -1.5e-3 after these 6 frames, measured, before half_round).
    assert abs(np.mean((got - want) / want)) < 2e-4
    np.testing.assert_array_equal(pipe.read("history_length")[..., 0][hit], 6.0)
    np.testing.assert_array_equal(pipe.read("history_diffuse")[..., 3][hit], 6.0)


def test_history_cap_under_motion(gl_ctx, room):
    """Under motion the history length never exceeds n_max + 1 (a moving average, not a mean)."""
    params = {"rnlm_temporal": RnlmTemporal.Params(n_max=3.0)}
    pipe = make_pipeline(room, gl_ctx, params=params)
    for f in range(7):
        render(pipe, f)
    assert pipe.read("history_length")[..., 0].max() <= 4.0 + 1e-6


def test_without_reuse_the_history_never_grows(gl_ctx, room):
    """reuse_history=False (the sweep's rnlm-no-temporal): frame 3 after frames 0..2 has the
    history length of a first frame, the same (exactly) as a fresh pipeline's frame 3."""
    params = {"rnlm_temporal": RnlmTemporal.Params(reuse_history=False)}
    pipe, fresh = make_pipeline(room, gl_ctx, params=params), make_pipeline(room, gl_ctx)
    for f in range(4):
        render(pipe, f)
    render(fresh, 3)
    np.testing.assert_array_equal(pipe.read("history_length"), fresh.read("history_length"))
    assert pipe.read("history_length").max() <= 1.0          # one frame, not four


@pytest.mark.parametrize("drop,block,kept", [
    (2, [0.0] * 6 + [10.0] * 3, True),     # a signal in 3 of 9 samples (stratified): kept at 2 ...
    (3, [0.0] * 6 + [10.0] * 3, False),    # ... clipped to the floor at 3 (the mean of the rest is 0)
    (2, [1.0] * 8 + [1000.0], False),      # one firefly among ones: clipped to 8 x 1 either way
    (3, [1.0] * 8 + [1000.0], False),
    (2, [1.0] * 7 + [1000.0] * 2, False),  # two fireflies next to each other: still clipped at 2
    (1, [1.0] * 7 + [1000.0] * 2, True),   # ... not at 1 (the second raises the cap)
])
def test_ring_cap_leaves_out_the_largest(drop, block, kept):
    """The firefly cap without history (oracle; the shader is held to it above): k_ring (8) times
    the 3x3 block's mean without its `ring_drop` largest values. The centre pixel holds the block's
    largest value; `kept`: it is below its cap."""
    values = np.array(sorted(block)).reshape(3, 3)[[0, 2, 1]][:, [0, 2, 1]]    # the largest in the centre
    lum = np.pad(values, 1)
    ok = np.pad(np.ones((3, 3), bool), 1)
    cap = oracle._ring_cap(lum, ok, 8.0, drop)[2, 2]
    assert lum[2, 2] == max(block)
    assert (lum[2, 2] <= cap) == kept, cap


def test_bad_params_are_one_line_errors():
    with pytest.raises(mgl_gi.MglGiError, match="reuse_history"):
        RnlmTemporal.Params(reuse_history=1)
    with pytest.raises(mgl_gi.MglGiError, match="block_radius"):
        RnlmTemporal.Params(block_radius=9)
    with pytest.raises(mgl_gi.MglGiError, match="normal_tol"):
        RnlmTemporal.Params(normal_tol=1.0)


@pytest.mark.parametrize("index", [2049, 2051], ids=["index_2049", "index_2051"])
def test_an_object_past_index_2048_keeps_its_history(gl_ctx, index):
    """The history holds object ids as half floats (exact up to 2048; 2049 rounds to 2048, 2051 to
    2052): the object test compares this frame's id rounded alike, so a still view of an object
    with such an index accumulates (history length = frames) instead of restarting every frame
    (its exact id against the rounded one: length 1, as before the test rounded)."""
    tiny = [{"shape": "sphere", "center": [float(i % 50), -50.0 - i // 50, 0.0], "radius": 0.01, "material": "white"}
            for i in range(index)]                          # far below the view, out of sight
    data = {"camera": {"position": [0.0, 0.0, 3.0], "look_at": [0.0, 0.0, 0.0], "fov_y": 40.0},
            "render": {"bounces": 1},
            "environment": {"radiance": [1.0, 1.0, 1.0]},
            "materials": {"white": {"albedo": [0.7, 0.7, 0.7]}},
            "objects": tiny + [{"shape": "sphere", "center": [0.0, 0.0, 0.0], "radius": 0.8, "material": "white"}]}
    scene = parse_scene(data, Path("many.toml"))
    pipe = make_pipeline(scene, gl_ctx, width=16, height=9)
    for f in range(4):
        render(pipe, f)
    ids = pipe.read("object_id")[..., 0]
    assert (ids == index).mean() > 0.2                      # the sphere fills a quarter of the view
    length = pipe.read("history_length")[..., 0][ids == index]
    assert np.all(length == 4.0), np.unique(length)
    pipe.release()

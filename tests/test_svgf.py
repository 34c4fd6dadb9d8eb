"""SVGF (Schied et al. 2017): each GL pass against its NumPy oracle on the same inputs, and
properties of the whole filter (a constant stays constant, noise goes down, NaN/Inf never
reach the output or the history).

Inputs are synthetic G-buffers (planes with known depth slopes, normals and object ids,
motion with exact binary fractions) so that no pixel sits on a threshold of the
reprojection tests, plus real buffers from the path tracer for the chained passes.
"""
from __future__ import annotations

import dataclasses

from dataclasses import asdict

import numpy as np
import pytest

from mgl_gi.oracle.svgf_atrous import atrous_iteration, svgf_atrous
from mgl_gi.oracle.svgf_common import oct_decode, oct_encode
from mgl_gi.oracle.svgf_temporal import svgf_temporal
from mgl_gi.oracle.svgf_variance import svgf_variance
from mgl_gi.passes.base import FrameSettings
from mgl_gi.passes.svgf_atrous import SvgfAtrous
from mgl_gi.passes.svgf_temporal import SvgfTemporal
from mgl_gi.passes.svgf_variance import SvgfVariance
from mgl_gi.pipeline import Pipeline

from scenes import glossy_sphere

from gl_backends import on_both_backends

H, W = 24, 40


def _pipeline(gl_ctx, scene, width=W, height=H, denoise="svgf", precision="full"):
    settings = FrameSettings(width, height, 1, 2, 0, denoise=denoise, precision=precision)
    return Pipeline(scene, settings, gl_ctx)


def synthetic_gbuffer(seed=0, h=H, w=W):
    """Three planes and a sky band: depth linear in the pixel (known slopes), constant normals."""
    rng = np.random.default_rng(seed)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    oid = np.where(xs < w // 2, 0.0, 1.0).astype(np.float32)
    box = (xs >= 6) & (xs < 16) & (ys >= 8) & (ys < 18)
    oid[box] = 2.0
    oid[ys < 3] = -1.0                                       # sky band at the top
    z = np.where(oid == 0, 3.0 + 0.002 * xs + 0.003 * ys,
                 np.where(oid == 1, 5.0 - 0.004 * xs, 2.0 + 0.001 * ys)).astype(np.float32)
    z[oid < 0] = 0.0
    normals = {0: (0.0, 0.0, 1.0), 1: (0.6, 0.0, 0.8), 2: (0.0, 0.8, 0.6)}
    n = np.zeros((h, w, 3), np.float32)
    for k, v in normals.items():
        n[oid == k] = v
    # A smooth noise-free signal times per-pixel Monte Carlo-like noise.
    base = (0.5 + 0.4 * np.sin(xs / 5.0)[..., None] * np.array([1.0, 0.8, 0.6])).astype(np.float32)
    d = (base * rng.exponential(1.0, (h, w, 1))).astype(np.float32)
    s = (0.3 * rng.exponential(1.0, (h, w, 3))).astype(np.float32)
    d[oid < 0] = 0.0
    s[oid < 0] = 0.0
    return {"depth": z, "normal": n, "object_id": oid, "diffuse": d, "specular": s}


def synthetic_history(g, seed=1):
    """A previous frame: the same planes with patches that the reprojection must reject (another
    object id, flipped normals, normals 30 degrees off, 50% and 20% deeper) or accept (2% deeper,
    normals 15 degrees off), and random moments and history."""
    rng = np.random.default_rng(seed)
    h, w = g["depth"].shape
    oid = g["object_id"].copy()
    z = g["depth"].copy()
    n = g["normal"].copy()
    oid[4:8, 24:30] = 7.0
    n[12:16, 26:32] *= -1.0
    z[18:22, 22:28] *= 1.5
    z[18:22, 32:38] *= 1.02
    z[8:13, 6:11] *= 1.2                        # on the box: beyond its ~10.5% depth tolerance
    c, s_ = np.cos(np.radians(30.0)), np.sin(np.radians(30.0))
    n[12:16, 20:25] = (0.6 * c + 0.8 * s_, 0.0, -0.6 * s_ + 0.8 * c)   # 30 degrees off: rejected (cos < 0.9)
    c, s_ = np.cos(np.radians(15.0)), np.sin(np.radians(15.0))
    n[3:8, 0:6] = (0.0, s_, c)                  # 15 degrees off: accepted
    gb = np.concatenate([oct_encode(n), z[..., None], oid[..., None]], axis=-1)
    gb[oid < 0] = (0.0, 0.0, 0.0, -1.0)
    m1d, m1s = rng.uniform(0.2, 1.0, (h, w)), rng.uniform(0.1, 0.5, (h, w))
    moments = np.stack([m1d, m1d ** 2 * 1.5, m1s, m1s ** 2 * 1.2], axis=-1).astype(np.float32)
    return {"svgf_history_diffuse": rng.uniform(0.0, 1.0, (h, w, 4)).astype(np.float32),
            "svgf_history_specular": rng.uniform(0.0, 0.5, (h, w, 4)).astype(np.float32),
            "svgf_moments": moments,
            "svgf_history_len": rng.integers(1, 40, (h, w)).astype(np.float32),
            "svgf_gbuffer": gb.astype(np.float32)}


def synthetic_motion(h=H, w=W):
    """Motion in pixels (current minus previous) with binary fractions: bilinear weights are exact."""
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    mo = np.zeros((h, w, 2), np.float32)
    mo[..., 0] = 0.25
    mo[..., 1] = -0.5
    mo[:, 30:] = (3.0, 0.0)                     # a whole-pixel shift
    mo[20:, :6] = (-0.75, 0.125)
    mo[10:12, 20:24] = (1e6, 0.0)               # from far off screen: no history
    mo[0:6, 34:40] = (-4.0, 0.0)                # the right border: some taps off screen
    return mo


def _run(pipe, pass_, inputs, frame=0):
    fc = pipe.frame_context(frame)
    for name, arr in inputs.items():
        pipe.buffers.write(name, arr)
    pass_.run(fc)
    return fc


def _close(gl, ref, rtol, atol, what):
    gl, ref = np.asarray(gl, np.float64), np.asarray(ref, np.float64)
    err = np.abs(gl - ref) - (atol + rtol * np.abs(ref))
    bad = np.argwhere(err > 0)
    assert bad.size == 0, (f"{what}: {len(bad)} values off, first at {tuple(bad[0])}: gl {gl[tuple(bad[0])]} "
                           f"oracle {ref[tuple(bad[0])]}")


# ------------------------------------------------------------------ temporal ------

def test_oct_encoding_roundtrip():
    rng = np.random.default_rng(3)
    n = rng.normal(size=(50, 3)).astype(np.float32)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    # float32 encode/decode: ~1e-6 per component; 1e-5 leaves room for the normalisation.
    np.testing.assert_allclose(oct_decode(oct_encode(n)), n, atol=1e-5)


@pytest.mark.parametrize("case", ["first_frame", "with_history", "jump_in_frames", "repeat_in_a_still_scene"])
def test_temporal_matches_oracle(gl_ctx, case):
    """Under motion a jump in frames starts a new history; a scene with no motion at all takes
    any frame as the next, a repeat of the same frame included (a still frame's warm-up)."""
    g = synthetic_gbuffer()
    g["diffuse"][5, 5] = np.nan                  # sanitised to 0
    g["diffuse"][6, 7] = (np.inf, 1.0, 1.0)
    g["specular"][9, 30] = 1e30                  # clamped to SVGF_MAX_VALUE
    hist = synthetic_history(g)
    motion = synthetic_motion()
    pipe = _pipeline(gl_ctx, glossy_sphere())
    p = SvgfTemporal()
    inputs = {**g, "motion": motion}
    frame = 5
    if case != "first_frame":
        # What the pass wrote last frame becomes the previous half of each history pair at the
        # start of this one (the pass's History flips them).
        inputs.update({k: v for k, v in hist.items()})
        pipe.histories["svgf_temporal"].last_frame = {"with_history": frame - 1, "jump_in_frames": frame - 3,
                                                      "repeat_in_a_still_scene": frame}[case]
    if case == "jump_in_frames":
        pipe.features = dataclasses.replace(pipe.features, has_motion=True)   # a moving scene's jump
    _run(pipe, p, inputs, frame)
    use = hist if case in ("with_history", "repeat_in_a_still_scene") else None
    ref = svgf_temporal(g["diffuse"], g["specular"], motion, g["depth"], g["normal"], g["object_id"], use,
                        **asdict(p.params))
    # Tolerances: the same float32 arithmetic in the same order, but the GPU may fuse a*b+c
    # (one rounding less): a few ulp, 1e-5 relative. Variance m2 - m1^2 cancels: its error
    # is an ulp of m2, hence atol 1e-6 (m2 <= ~20 here).
    for name in ("svgf_diffuse", "svgf_specular"):
        out = pipe.buffers.read(name)
        _close(out[..., :3], ref[name][..., :3], 1e-5, 1e-6, name)
        _close(out[..., 3], ref[name][..., 3], 1e-4, 1e-5, name + " variance")
    _close(pipe.buffers.read("svgf_moments"), ref["svgf_moments"], 1e-5, 1e-6, "moments")
    _close(pipe.buffers.read("svgf_history_len")[..., 0], ref["svgf_history_len"], 1e-6, 1e-6, "history length")
    _close(pipe.buffers.read("svgf_gbuffer"), ref["svgf_gbuffer"], 1e-6, 1e-6, "packed G-buffer")
    _close(pipe.buffers.read("svgf_depth_grad"), ref["svgf_depth_grad"], 1e-5, 1e-6, "depth gradient")
    length = ref["svgf_history_len"]
    if case == "with_history":
        # Inside the patches the history rejects (far enough from their edges that the 3x3
        # fallback finds nothing either) the history starts again; the 2%-deeper one is accepted.
        assert np.all(length[4:6, 25:29] == 1.0), "disoccluded (another object id)"
        assert np.all(length[12:14, 27:29] == 1.0), "flipped normals"
        assert np.all(length[18:20, 23:27] == 1.0), "50% deeper"
        assert np.all(length[18:22, 35:40] > 1.0), "2% deeper: within the depth tolerance"
        assert np.all(length[8:11, 7:10] == 1.0), "20% deeper"
        assert np.all(length[12:14, 21:24] == 1.0), "normal 30 degrees off"
        assert np.all(length[3:6, 1:5] > 1.0), "normal 15 degrees off: within the normal tolerance"
        assert np.all(length[10:12, 20:24] == 1.0)           # came from off screen
    elif case == "repeat_in_a_still_scene":
        assert np.all(length[4:6, 25:29] == 1.0) and np.all(length[18:22, 35:40] > 1.0)   # the same tests apply
    else:
        assert np.all(length[g["object_id"] >= 0] == 1.0)
    assert np.all(np.isfinite(pipe.buffers.read("svgf_diffuse")))


def test_temporal_static_history_length_counts_frames(gl_ctx):
    """A static camera: the history grows by one per frame up to max_history."""
    g = synthetic_gbuffer()
    pipe = _pipeline(gl_ctx, glossy_sphere())
    p = SvgfTemporal(SvgfTemporal.Params(max_history=3.0))
    inputs = {**g, "motion": np.zeros((H, W, 2), np.float32)}
    lengths = []
    for frame in range(5):
        fc = pipe.frame_context(frame)
        for name, arr in inputs.items():
            pipe.buffers.write(name, arr)
        p.run(fc)
        # the atrous pass would write the colour history; here the integrated colour stands in
        pipe.buffers.write("svgf_history_diffuse", pipe.buffers.read("svgf_diffuse"))
        pipe.buffers.write("svgf_history_specular", pipe.buffers.read("svgf_specular"))
        lengths.append(pipe.buffers.read("svgf_history_len")[..., 0][g["object_id"] >= 0])
    for frame, l in enumerate(lengths):
        assert np.all(l == min(frame + 1, 3)), frame
    # the same input every frame: the average is the input, the variance 0 (moments of a constant)
    out = pipe.buffers.read("svgf_diffuse")
    d = np.where(np.all(np.isfinite(g["diffuse"]), axis=-1, keepdims=True), g["diffuse"], 0.0)
    np.testing.assert_allclose(out[..., :3], d, rtol=1e-5, atol=1e-6)   # float32 blends of equal values


# ------------------------------------------------------------------ variance ------

def _filter_inputs(seed=0):
    g = synthetic_gbuffer(seed)
    rng = np.random.default_rng(seed + 10)
    hist = synthetic_history(g)
    motion = synthetic_motion()
    t = svgf_temporal(g["diffuse"], g["specular"], motion, g["depth"], g["normal"], g["object_id"], hist)
    t["svgf_history_len"] = rng.integers(1, 7, (H, W)).astype(np.float32)   # both sides of min_history = 4
    t["svgf_history_len"][g["object_id"] < 0] = 0.0
    return g, t


@pytest.mark.parametrize("glossy", [True, False], ids=["diffuse+specular", "diffuse only"])
def test_variance_matches_oracle(gl_ctx, glossy):
    g, t = _filter_inputs()
    pipe = _pipeline(gl_ctx, glossy_sphere() if glossy else glossy_sphere(matte=True))
    assert ("HAS_SPECULAR" in pipe.features.defines()) == glossy
    p = SvgfVariance()
    names = ("svgf_diffuse", "svgf_specular", "svgf_moments", "svgf_history_len", "svgf_depth_grad")
    _run(pipe, p, {**{k: t[k] for k in names}, **{k: g[k] for k in ("depth", "normal", "object_id")}})
    d, s = svgf_variance(*(t[k] for k in names), g["depth"], g["normal"], g["object_id"], has_specular=glossy,
                         **asdict(p.params))
    # 49 weights exp(-x) with x computed in float32 on both sides (GPU exp: a few ulp): 1e-4
    # relative; variance (a difference of moments, then boosted up to 4x): 1e-4 relative + 1e-5.
    for name, ref in (("svgf_diffuse_b", d), ("svgf_specular_b", s)) if glossy else (("svgf_diffuse_b", d),):
        out = pipe.buffers.read(name)
        _close(out[..., :3], ref[..., :3], 1e-4, 1e-6, name)
        _close(out[..., 3], ref[..., 3], 1e-3, 1e-5, name + " variance")
    short = (t["svgf_history_len"] < 4) & (g["object_id"] >= 0)
    assert short.any() and (~short).any()


# -------------------------------------------------------------------- a-trous ------

@pytest.mark.parametrize("step", [1, 2, 4, 8, 16])
def test_atrous_iteration_matches_oracle(gl_ctx, step):
    g, t = _filter_inputs()
    d0, s0 = svgf_variance(t["svgf_diffuse"], t["svgf_specular"], t["svgf_moments"], t["svgf_history_len"],
                           t["svgf_depth_grad"], g["depth"], g["normal"], g["object_id"])
    pipe = _pipeline(gl_ctx, glossy_sphere())
    p = SvgfAtrous()
    common = {"svgf_depth_grad": t["svgf_depth_grad"], **{k: g[k] for k in ("depth", "normal", "object_id")}}
    # One dispatch of the pass's shader at this step (the pass itself always starts at step 1).
    fc = pipe.frame_context(0)
    for name, arr in {**common, "svgf_diffuse_b": d0, "svgf_specular_b": s0}.items():
        pipe.buffers.write(name, arr)
    prog = p.program(fc)
    b = pipe.buffers
    prog.call().read_as("u_src_diffuse", b["svgf_diffuse_b"]).read_as("u_src_specular", b["svgf_specular_b"]) \
        .read_as("u_svgf_depth_grad", b["svgf_depth_grad"]).read_as("u_normal", b["normal"]) \
        .read_as("u_object_id", b["object_id"]) \
        .write_as("img_dst_diffuse", b["diffuse"]).write_as("img_dst_specular", b["specular"]) \
        .write_as("img_svgf_history_diffuse", b["svgf_history_diffuse"]) \
        .write_as("img_svgf_history_specular", b["svgf_history_specular"]) \
        .uniforms(u_step=step, u_sigma_z=1.0, u_sigma_n=128.0, u_sigma_l=4.0).dispatch(W, H)
    rd, rs = atrous_iteration(d0, s0, step, t["svgf_depth_grad"], g["depth"], g["normal"], g["object_id"])
    # 24 weights exp(-x) * (n.n)^128 in float32 (GPU exp/pow: a few ulp, pow's error times
    # 128): 1e-4 relative; the variance is divided by (sum w)^2: 2e-4 relative.
    for name, ref in (("diffuse", rd), ("specular", rs)):
        out = b.read(name)
        _close(out[..., :3], ref[..., :3], 1e-4, 1e-6, f"{name} step {step}")
        _close(out[..., 3], ref[..., 3], 2e-4, 1e-6, f"{name} variance step {step}")


def test_atrous_five_iterations_and_history_match_oracle(gl_ctx):
    g, t = _filter_inputs(seed=4)
    d0, s0 = svgf_variance(t["svgf_diffuse"], t["svgf_specular"], t["svgf_moments"], t["svgf_history_len"],
                           t["svgf_depth_grad"], g["depth"], g["normal"], g["object_id"])
    pipe = _pipeline(gl_ctx, glossy_sphere())
    p = SvgfAtrous()
    _run(pipe, p, {"svgf_diffuse_b": d0, "svgf_specular_b": s0, "svgf_depth_grad": t["svgf_depth_grad"],
                   **{k: g[k] for k in ("depth", "normal", "object_id")}})
    ref = svgf_atrous(d0, s0, t["svgf_depth_grad"], g["depth"], g["normal"], g["object_id"], **asdict(p.params))
    # Five iterations compound the per-iteration 1e-4: 5e-4 relative.
    for name in ("diffuse", "specular", "svgf_history_diffuse", "svgf_history_specular"):
        out = pipe.buffers.read(name)
        _close(out[..., :3], ref[name][..., :3], 5e-4, 1e-6, name)
        _close(out[..., 3], ref[name][..., 3], 1e-3, 1e-6, name + " variance")
    assert p.schedule() == [(1, "b", ""), (2, "", "b"), (4, "b", ""), (8, "", "b"), (16, "b", "out")]


def test_atrous_bad_feedback_tap_is_a_clear_error(gl_ctx):
    from mgl_gi.errors import MglGiError
    pipe = _pipeline(gl_ctx, glossy_sphere())
    with pytest.raises(MglGiError, match="feedback_tap"):
        SvgfAtrous(SvgfAtrous.Params(iterations=2, feedback_tap=2)).run(pipe.frame_context(0))


# ---------------------------------------------------------- the chain, real data ------

@on_both_backends
def test_svgf_chain_on_path_traced_frames_matches_oracle(gl_ctx):
    """Three frames of a moving camera: the GL passes against the oracle chain fed with the
    same noisy path-traced buffers and the G-buffer (real motion vectors and silhouettes)."""
    pipe = _pipeline(gl_ctx, glossy_sphere(orbit=True), width=48, height=32)
    names = [p.name for p in pipe.passes]
    assert names == ["prepass", "pathtrace", "svgf_temporal", "svgf_variance", "svgf_atrous", "compose", "resolve"]
    passes = {p.name: p for p in pipe.passes}
    hist = None
    for frame in range(3):
        fc = pipe.frame_context(frame)
        passes["prepass"].run(fc)
        passes["pathtrace"].run(fc)
        g = {k: pipe.read(k) for k in ("diffuse", "specular", "motion", "depth", "normal", "object_id")}
        for k in ("depth", "object_id"):
            g[k] = g[k][..., 0]
        for k in ("svgf_temporal", "svgf_variance", "svgf_atrous", "compose"):
            passes[k].run(fc)
        t = svgf_temporal(g["diffuse"], g["specular"], g["motion"], g["depth"], g["normal"], g["object_id"], hist,
                          **asdict(passes["svgf_temporal"].params))
        d, s = svgf_variance(t["svgf_diffuse"], t["svgf_specular"], t["svgf_moments"], t["svgf_history_len"],
                             t["svgf_depth_grad"], g["depth"], g["normal"], g["object_id"],
                             **asdict(passes["svgf_variance"].params))
        a = svgf_atrous(d, s, t["svgf_depth_grad"], g["depth"], g["normal"], g["object_id"],
                        **asdict(passes["svgf_atrous"].params))
        hist = {**{k: t[k] for k in ("svgf_moments", "svgf_history_len", "svgf_gbuffer")},
                "svgf_history_diffuse": a["svgf_history_diffuse"], "svgf_history_specular": a["svgf_history_specular"]}
        if frame > 0:
            assert (t["svgf_history_len"] > 1).mean() > 0.5, "most pixels reproject"
        # Real data has pixels near the reprojection thresholds and float32 noise compounds
        # over frames; per pixel 1e-3 relative + 1e-4, and at most 0.5% of pixels beyond it.
        for name in ("diffuse", "specular"):
            out, ref = pipe.read(name)[..., :3].astype(np.float64), a[name][..., :3].astype(np.float64)
            off = np.abs(out - ref) > 1e-4 + 1e-3 * np.abs(ref)
            assert off.any(axis=-1).mean() <= 0.005, f"frame {frame} {name}: {off.any(axis=-1).mean():.4f} off"
            assert np.all(np.isfinite(out))


# ------------------------------------------------------------------ properties ------

def test_constant_input_stays_constant(gl_ctx):
    """A noise-free constant image has zero variance: every weight, whatever it is, averages equal values."""
    from mgl_gi import Renderer
    r = Renderer(glossy_sphere(), width=W, height=H, bounces=1, denoise="svgf", ctx=gl_ctx)
    pipe = r.pipeline
    passes = {p.name: p for p in pipe.passes}
    fc = pipe.frame_context(0)
    passes["prepass"].run(fc)
    oid = pipe.read("object_id")[..., 0]
    c = np.where((oid >= 0)[..., None], np.float32([0.3, 0.5, 0.7]), 0.0).astype(np.float32)
    pipe.buffers.write("diffuse", c)
    pipe.buffers.write("specular", c * 0.5)
    for k in ("svgf_temporal", "svgf_variance", "svgf_atrous"):
        passes[k].run(fc)
    # float32 weighted means of equal values: 1e-6 relative
    np.testing.assert_allclose(pipe.read("diffuse")[..., :3], c, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(pipe.read("specular")[..., :3], c * 0.5, rtol=1e-6, atol=1e-7)


def test_svgf_lowers_the_error_of_one_sample(gl_ctx):
    """Four frames of a static camera: SVGF's relMSE against a 256-spp reference is at least
    4x below raw 1 spp's (measured here: about 7x on this scene). Raw 1 spp's is the mean over 8
    seeds: one frame's is heavy-tailed (the quad light hit by BSDF rays: fireflies), 0.075 to
    0.31 between seeds."""
    from mgl_gi import Renderer
    from mgl_gi.metrics import relmse
    scene = glossy_sphere()
    ref = Renderer(scene, width=64, height=40, spp=256, jitter=False, denoise="none", ctx=gl_ctx).render(3)["color"]
    raw = np.mean([relmse(Renderer(scene, width=64, height=40, denoise="none", seed=seed, ctx=gl_ctx).render(3)["color"],
                          ref) for seed in range(8)])
    r = Renderer(scene, width=64, height=40, denoise="svgf", ctx=gl_ctx)
    for f in range(4):
        out = r.render(f)["color"]
    print("svgf", relmse(out, ref), "raw 1 spp (8 seeds)", raw)
    assert relmse(out, ref) * 4 < raw


def test_nan_frame_does_not_poison_the_history(gl_ctx):
    """A frame whose radiance is all NaN/Inf: the outputs stay finite and later frames recover."""
    from mgl_gi import Renderer
    r = Renderer(glossy_sphere(), width=W, height=H, denoise="svgf", ctx=gl_ctx)
    pipe = r.pipeline
    outs = []
    for frame in range(4):
        fc = pipe.frame_context(frame)
        for p in pipe.passes:
            if p.name == "svgf_temporal" and frame == 1:
                bad = np.full((H, W, 4), np.nan, np.float32)
                bad[::2] = np.inf
                pipe.buffers.write("diffuse", bad)
                pipe.buffers.write("specular", -bad)
            p.run(fc)
        outs.append(pipe.read("color"))
        for name in ("svgf_history_diffuse", "svgf_moments", "diffuse", "specular"):
            assert np.all(np.isfinite(pipe.read(name))), (frame, name)
    assert np.all(np.isfinite(np.stack(outs)))
    assert outs[3].mean() > 0.5 * outs[0].mean()      # the image came back (the NaN frame counted as black)

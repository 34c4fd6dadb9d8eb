"""The frame's subpixel jitter (mgl_gi/jitter.py): the Halton(2, 3) sequence, and the prepass and
the path tracer taking their G-buffer and sample through the jittered film point."""
from __future__ import annotations

import numpy as np
import pytest

import mgl_gi
from mgl_gi.jitter import PERIOD, frame_jitter, jitter_uniforms, radical_inverse
from mgl_gi.oracle.pathtrace import pathtrace
from mgl_gi.oracle.prepass import prepass
from mgl_gi.passes.prepass import Prepass
from mgl_gi.resources import builtin_scene
from mgl_gi.settings import default_frame_jitter

from oracle_support import close_fraction, render_gl, scene

W, H = 64, 36


def test_halton_sequence():
    """Known digits of the radical inverse; offsets in [-0.5, 0.5); the sequence repeats every PERIOD
    frames and negative frames (a warm-up before frame 0) continue it backwards."""
    assert radical_inverse(1, 2) == 0.5 and radical_inverse(6, 2) == 0.375      # 110 -> .011
    assert radical_inverse(5, 3) == pytest.approx(2 / 3 + 1 / 9)                # 12 -> .21
    assert frame_jitter(0) == (0.0, pytest.approx(1 / 3 - 0.5))                # index 1: (1/2, 1/3)
    pts = np.array([frame_jitter(f) for f in range(PERIOD)])
    assert pts.min() >= -0.5 and pts.max() < 0.5
    assert frame_jitter(PERIOD + 3) == frame_jitter(3) and frame_jitter(-1) == frame_jitter(PERIOD - 1)
    # low discrepancy: any 16 consecutive frames put 4 points in each quadrant of the pixel (x) ...
    for start in (0, 37, 500):
        q = pts[start:start + 16]
        assert np.histogram(q[:, 0], bins=2, range=(-0.5, 0.5))[0].tolist() == [8, 8]
    # ... and their mean is within 1/16 px of the centre (a box filter's, not a corner's)
    assert np.all(np.abs(pts[:16].mean(0)) < 1 / 16)
    assert jitter_uniforms(5, False) == {"u_jitter": (0.0, 0.0), "u_prev_jitter": (0.0, 0.0)}
    u = jitter_uniforms(5, True)
    assert u["u_jitter"] == frame_jitter(5) and u["u_prev_jitter"] == frame_jitter(4)


def test_default_rule():
    """Off without a history to accumulate into, and with spp > 1."""
    assert not default_frame_jitter(1, "none") and not default_frame_jitter(1, "oidn")
    assert not default_frame_jitter(4, "rnlm")
    with pytest.raises(mgl_gi.MglGiError, match="frame_jitter"):
        mgl_gi.Renderer(scene("cornell"), width=8, height=8, frame_jitter="yes")


@pytest.mark.parametrize("frame", [0, 3])
def test_prepass_follows_the_jitter(gl_ctx, frame):
    """The G-buffer of a jittered frame is the oracle's through the same film points (same
    tolerances as tests/test_prepass.py: float32 positions 2e-5, motion 2e-3 px), and not the
    pixel centres' (the test would pass without the jitter otherwise)."""
    s = scene("motion")
    _, gl = render_gl(gl_ctx, s, W, H, bounces=0, frame=frame, frame_jitter=True)
    j = frame_jitter(frame)
    ref, centre = prepass(s, W, H, frame, jitter=j), prepass(s, W, H, frame)
    same = (gl["object_id"] == ref["object_id"]) & (ref["object_id"] >= 0)
    assert same.mean() > 0.5
    scale = np.maximum(1.0, ref["depth"])[same][:, None]
    assert np.all(np.abs(gl["position"][same, :3] - ref["position"][same, :3]) <= 2e-5 * scale)
    assert np.all(np.abs(gl["motion"][same] - ref["motion"][same]) <= 2e-3)
    moved = np.abs(centre["position"][same, :3] - ref["position"][same, :3]).max()
    assert moved > 1e-3, "the jitter moved no hit point"


def test_rasterized_meshes_follow_the_jitter(gl_ctx):
    """Meshes drawn by the rasterizer (the hybrid prepass) land where the jittered rays find them:
    the same G-buffer as tracing the meshes' BVH (99% of the pixels; silhouette pixels may round
    to the other side)."""
    s = mgl_gi.load_scene(builtin_scene("mesh_cornell"))
    out = {}
    for mode in ("raster", "ray"):
        r = mgl_gi.Renderer(s, width=W, height=H, ctx=gl_ctx, frame_jitter=True, denoise="none")
        r.pipeline.passes[0] = Prepass(Prepass.Params(mesh_primary=mode))
        out[mode] = r.render(2, aovs=("object_id", "depth"))
        r.release()
    same = out["raster"]["object_id"] == out["ray"]["object_id"]
    assert same.mean() >= 0.99
    assert close_fraction(out["raster"]["depth"], out["ray"]["depth"], 1e-4, 1e-5) >= 0.99


def test_pathtrace_from_the_jittered_gbuffer(gl_ctx):
    """The 1 spp sample starts from the jittered G-buffer, its view direction through the same
    film point: the path tracer's oracle given that G-buffer and the offset agrees (the
    tolerance of tests/test_pathtrace.py: 1e-3 relative on 99.5% of the pixels)."""
    s = scene("cornell")
    _, gl = render_gl(gl_ctx, s, W, H, bounces=2, seed=3, frame=1, frame_jitter=True)
    ref = pathtrace(s, W, H, 2, 3, frame=1, gbuffer=gl, frame_jitter=frame_jitter(1))
    for name in ("diffuse", "radiance"):
        frac = close_fraction(gl[name][..., :3], ref[name], 1e-3, 1e-4)
        assert frac >= 0.995, f"{name}: {frac:.4f}"

"""denoise="oidn": Intel Open Image Denoise on `radiance` with albedo and normal guides (optional pyoidn)."""
from __future__ import annotations

import sys

import numpy as np
import pytest

from mgl_gi.errors import MglGiError
from mgl_gi.passes.oidn import guides, oidn_available

from conftest import needs

OK, WHY = oidn_available()
# A skip where pyoidn is missing, but not in CI (CI=true installs the [test] extras): there the
# tests run and fail.
needs_oidn = needs(OK, f"optional dependency missing: {WHY}")


def test_missing_pyoidn_is_one_clear_line(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyoidn.denoise", None)     # import fails as if not installed
    from mgl_gi.pipeline import build_passes
    with pytest.raises(MglGiError, match=r"denoise='oidn' needs the optional package pyoidn.*pip install pyoidn"):
        build_passes("oidn")


def test_guides_are_what_oidn_accepts():
    rad = np.array([[[np.nan, -1.0, np.inf, 1.0]]], np.float32)
    alb = np.array([[[1.5, -0.2, 0.5, 1.0]]], np.float32)
    nrm = np.array([[[2.0, 0.0, -3.0, 0.0]]], np.float32)
    r, a, n = guides(rad, alb, nrm)
    assert r.shape == a.shape == n.shape == (1, 1, 3) and r.dtype == np.float32
    np.testing.assert_array_equal(r, [[[0.0, 0.0, 0.0]]])      # non-finite and negative -> 0
    np.testing.assert_array_equal(a, [[[1.0, 0.0, 0.5]]])
    np.testing.assert_array_equal(n, [[[1.0, 0.0, -1.0]]])


@needs_oidn
def test_oidn_denoises_cornell(gl_ctx, scenes_dir):
    """OIDN's relMSE against a 256-spp reference is at least 5x below raw 1 spp (measured: ~12x).
    At 80x48 the light is a few pixels wide and OIDN smears its HDR radiance into the ceiling
    (relMSE worse than raw): hence 160x90."""
    import mgl_gi
    from mgl_gi.metrics import relmse
    scene = mgl_gi.load_scene(scenes_dir / "cornell.toml")
    ref = mgl_gi.Renderer(scene, width=160, height=90, spp=256, jitter=False, denoise="none",
                          ctx=gl_ctx).render(0)["color"]
    raw = mgl_gi.Renderer(scene, width=160, height=90, denoise="none", ctx=gl_ctx).render(0)["color"]
    r = mgl_gi.Renderer(scene, width=160, height=90, denoise="oidn", ctx=gl_ctx)
    out = r.render(0)["color"]
    assert [p.name for p in r.pipeline.passes] == ["prepass", "pathtrace", "oidn", "compose"]
    assert "oidn" in r.stats[-1].passes and r.stats[-1].passes["oidn"] > 0.0
    assert np.all(np.isfinite(out))
    assert relmse(out, ref) * 5 < relmse(raw, ref)


@needs_oidn
def test_oidn_survives_nan_radiance(gl_ctx, scenes_dir):
    import mgl_gi
    scene = mgl_gi.load_scene(scenes_dir / "cornell.toml")
    r = mgl_gi.Renderer(scene, width=32, height=18, denoise="oidn", ctx=gl_ctx)
    pipe = r.pipeline
    fc = pipe.frame_context(0)
    for p in pipe.passes:
        if p.name == "oidn":
            bad = np.full((18, 32, 4), np.nan, np.float32)
            bad[::3] = np.inf
            bad[1::3] = 1e30
            pipe.buffers.write("radiance", bad)
        p.run(fc)
    assert np.all(np.isfinite(pipe.read("color")))

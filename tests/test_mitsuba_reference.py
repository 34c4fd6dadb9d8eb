"""The path tracer against Mitsuba 3, an independent unbiased tracer (optional dependency).

The full 4096 spp comparison is tools/compare_mitsuba.py; this is its quick form: the
Cornell box at 64x36, both at 512 spp with a box filter and max_depth = bounces + 1.
Pixels that see the light directly (and their neighbours) are left out: at this size the
light covers ~8 pixels whose partial coverage is the noisiest part of the image, so they
would set the tolerance rather than the light transport being tested.
"""
from __future__ import annotations

import numpy as np
import pytest

import mgl_gi

mitsuba = pytest.importorskip("mitsuba", reason="Mitsuba 3 is not installed (pip install mitsuba)")

from mgl_gi.reference import render_mitsuba  # noqa: E402

W, H, SPP = 64, 36, 512


def _light_mask(scene) -> np.ndarray:
    direct = render_mitsuba(scene, W, H, 64, 0, seed=7).sum(axis=-1) > 0
    grown = direct.copy()
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            grown |= np.roll(np.roll(direct, dy, 0), dx, 1)
    return ~grown


@pytest.mark.parametrize("bounces", [1, 2, 4], ids=lambda b: f"bounces{b}")
def test_cornell_matches_mitsuba(gl_ctx, scenes_dir, bounces):
    scene = mgl_gi.load_scene(scenes_dir / "cornell.toml")
    keep = _light_mask(scene)
    ref = render_mitsuba(scene, W, H, SPP, bounces, seed=1)
    r = mgl_gi.Renderer(scene, width=W, height=H, spp=SPP, bounces=bounces, seed=1, jitter=True, denoise="none",
                        ctx=gl_ctx)
    ours = r.render()["color"]
    r.release()
    ratio = ours[keep].mean(axis=0) / ref[keep].mean(axis=0)
    # 512 spp over ~2200 pixels: each tracer's image mean has a relative standard error of
    # about 0.2% here (measured across seeds); 1% is five of those, and a missing bounce or
    # a wrong BRDF factor shows as 5-30%.
    assert np.all(np.abs(ratio - 1.0) < 0.01), ratio
    # No structure: 6x6 block means agree within the noise of the blocks (~3% at 512 spp).
    def blocks(img):
        return img[:36, :60].reshape(6, 6, 10, 6, 3).mean(axis=(1, 3))
    mk = blocks(keep[..., None].repeat(3, -1).astype(float)) == 1.0
    rel = np.abs(blocks(ours) - blocks(ref)) / np.maximum(blocks(ref), 1e-3)
    assert np.median(rel[mk]) < 0.03 and np.max(rel[mk]) < 0.12, rel[mk].max()

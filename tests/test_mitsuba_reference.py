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

from conftest import require

mitsuba = require("mitsuba", "Mitsuba 3 is not installed (pip install mitsuba)")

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


def _masked_ratio(ours, ref, keep):
    return ours[keep].mean(axis=0) / ref[keep].mean(axis=0)


def _emitters_scene(scenes_dir, tmp_path):
    """cornell_sphere_light.toml (an emissive sphere the only light) with the short box glowing
    and, on the back wall, an emissive quad, and a glowing icosphere mesh: every emitter kind
    NEE samples (cone, faces, area, triangles by area), Lambert throughout."""
    import dataclasses
    import trimesh
    from mgl_gi.scene import model as m
    s = mgl_gi.load_scene(scenes_dir / "cornell_sphere_light.toml")
    mats = dict(s.materials)
    mats["glow_box"] = m.Material("glow_box", albedo=(0.2, 0.2, 0.2), specular=0.0, emission=(0.5, 1.5, 2.5))
    mats["glow_quad"] = m.Material("glow_quad", albedo=(0.0, 0.0, 0.0), specular=0.0, emission=(3.0, 1.0, 0.5))
    mats["glow_mesh"] = m.Material("glow_mesh", albedo=(0.5, 0.5, 0.5), specular=0.0, emission=(1.0, 2.0, 1.0))
    path = tmp_path / "ico.ply"
    trimesh.creation.icosphere(subdivisions=1, radius=0.15).export(path)
    objs = list(s.objects)
    objs[6] = dataclasses.replace(objs[6], material="glow_box")
    objs += [m.Quad("glow_quad", (-0.6, 1.2, -0.999), (0.4, 0.0, 0.0), (0.0, 0.3, 0.0)),
             m.Mesh("glow_mesh", str(path), translate=(0.5, 1.2, -0.5))]
    return dataclasses.replace(s, materials=mats, objects=tuple(objs))


def test_every_emitter_kind_matches_mitsuba(gl_ctx, scenes_dir, tmp_path):
    """Emissive sphere, box, quad and mesh as the only lights (Mitsuba: area emitters, sampled
    uniformly among them, spheres by cone, the rest by area; mgl_gi: per-point importance, box
    faces, mesh triangles by area), 512 spp each, 4 bounces: the mean per channel over the
    pixels that do not see an emitter directly (and their neighbours) within 2%: Mitsuba's own
    estimate varies by 0.15-0.47% per channel from seed to seed here (measured, 4 seeds; its
    uniform choice among four emitters and area sampling are noisier than the Cornell box's
    one quad), so 2% is 4 of those; a missing or doubly counted emitter moves it by 5-40%."""
    scene = _emitters_scene(scenes_dir, tmp_path)
    keep = _light_mask(scene)
    assert keep.mean() > 0.7
    ref = render_mitsuba(scene, W, H, SPP, 4, seed=1)
    r = mgl_gi.Renderer(scene, width=W, height=H, spp=SPP, bounces=4, seed=1, jitter=True, denoise="none",
                        ctx=gl_ctx)
    ours = r.render()["color"]
    r.release()
    ratio = _masked_ratio(ours, ref, keep)
    assert np.all(np.abs(ratio - 1.0) < 0.02), ratio


GLOSSY = """
[camera]
position = [0.0, 0.0, 3.0]
look_at = [0.0, 0.0, 0.0]
fov_y = 40.0
[environment]
radiance = [1.0, 1.0, 1.0]
[materials.metal]
albedo = [0.9, 0.6, 0.3]
roughness = 0.3
metallic = 1.0
[materials.plastic]
albedo = [0.2, 0.4, 0.8]
roughness = 0.5
specular = 0.04
[[objects]]
shape = "sphere"
center = [-0.5, 0.0, 0.0]
radius = 0.45
material = "metal"
[[objects]]
shape = "sphere"
center = [0.5, 0.0, 0.0]
radius = 0.45
material = "plastic"
[[lights]]
kind = "sun"
direction = [0.3, 0.8, 0.5]
irradiance = [1.5, 1.4, 1.2]
"""


def test_glossy_materials_match_mitsuba(gl_ctx):
    """Non-Lambert materials go to Mitsuba as mgl_gi_brdf, the reference's own Python plugin of
    eq. 3 (its value, density and lobe choice written from the formulas, not from the GLSL):
    a rough metal and a plastic sphere under a sky and a delta sun, 2 bounces. The mean per
    channel over each sphere's pixels within 2.5% at 256 spp for Mitsuba (scalar variant: the
    plugin runs in Python per ray, so the image is small; its sphere means vary by 0.4-0.7%
    from seed to seed, measured over 6, and their mean is within 0.4% of mgl_gi's at 4096 spp)
    and 1024 for mgl_gi."""
    from oracle_support import scene_from_toml
    scene = scene_from_toml(GLOSSY)
    w, h = 32, 18
    ref = render_mitsuba(scene, w, h, 256, 2, seed=3)
    r = mgl_gi.Renderer(scene, width=w, height=h, spp=1024, bounces=2, seed=3, jitter=True, denoise="none",
                        ctx=gl_ctx)
    ours = r.render()["color"]
    ids = np.asarray(r.pipeline.read("object_id"))[..., 0]
    r.release()
    for obj in (0, 1):
        keep = ids == obj
        assert keep.sum() > 40
        ratio = _masked_ratio(ours, ref, keep)
        assert np.all(np.abs(ratio - 1.0) < 0.025), (obj, ratio)

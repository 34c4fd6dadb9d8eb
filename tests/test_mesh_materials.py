"""Materials that survive import (issue 12, item 3): one material per part of a GLB, glTF
metallic-roughness factors on the factored BRDF, base-colour textures sampled at the
triangle's UVs on the GPU, per pixel against the NumPy reference (mgl_gi/scene/mesh_reference.py:
float64 watertight hits, the part's material, the shader's bilinear lookup), and the
demodulated radiance carrying no texture (eq. 7-8)."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh
from PIL import Image

import mgl_gi
import mgl_gi.io
from mgl_gi.passes.prepass import Prepass
from mgl_gi.scene.gpu import pack_scene
from mgl_gi.scene.mesh import load_mesh_file
from mgl_gi.scene.mesh_reference import mesh_gbuffer_reference, sample_base_color

W, H = 64, 48
# 4 x 3 texels of distinct colours (8-bit sRGB), row 0 at the top of the image.
TEXELS = np.array([[[250, 20, 20], [20, 250, 20], [20, 20, 250], [250, 250, 20]],
                   [[20, 250, 250], [250, 20, 250], [128, 128, 128], [250, 250, 250]],
                   [[60, 30, 10], [10, 60, 30], [30, 10, 60], [200, 120, 40]]], np.uint8)
RED = dict(baseColorFactor=[0.8, 0.1, 0.1, 1.0], metallicFactor=0.0, roughnessFactor=0.8,
           emissiveFactor=[0.3, 0.05, 0.0])
BLUE = dict(baseColorFactor=[0.1, 0.2, 0.9, 1.0], metallicFactor=0.9, roughnessFactor=0.3)


def _glb(tmp_path, uv_repeat=2.0):
    """A red emissive box, a blue glossy metal sphere and a textured quad behind them (its u
    running 0..uv_repeat: the texture repeats), as one GLB of three nodes."""
    pbr = trimesh.visual.material.PBRMaterial
    box = trimesh.creation.box(extents=(0.5, 0.5, 0.5))
    box.visual = trimesh.visual.TextureVisuals(material=pbr(**RED))
    sphere = trimesh.creation.icosphere(2, radius=0.3)
    sphere.visual = trimesh.visual.TextureVisuals(material=pbr(**BLUE))
    v = np.array([[-1.2, 0.0, -0.6], [1.2, 0.0, -0.6], [1.2, 1.4, -0.6], [-1.2, 1.4, -0.6]])
    uv = np.array([[0.0, 0.0], [uv_repeat, 0.0], [uv_repeat, 1.0], [0.0, 1.0]])
    quad = trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False)
    quad.visual = trimesh.visual.TextureVisuals(uv=uv, material=pbr(
        baseColorFactor=[1.0, 1.0, 1.0, 1.0], metallicFactor=0.0, baseColorTexture=Image.fromarray(TEXELS)))
    s = trimesh.Scene()
    s.add_geometry(box, node_name="box", transform=trimesh.transformations.translation_matrix([-0.45, 0.25, 0.0]))
    s.add_geometry(sphere, node_name="sphere", transform=trimesh.transformations.translation_matrix([0.4, 0.3, 0.1]))
    s.add_geometry(quad, node_name="quad")
    path = tmp_path / "parts.glb"
    s.export(path)
    return path


def _scene(tmp_path, **render):
    path = _glb(tmp_path)
    text = f"""
[render]
width = {W}
height = {H}
bounces = 1
[camera]
position = [0.1, 0.7, 2.6]
look_at = [0.0, 0.5, 0.0]
fov_y = 45.0
[[objects]]
shape = "mesh"
file = "{path.name}"
[[lights]]
kind = "sun"
direction = [0.2, 0.5, 1.0]
irradiance = [3.0, 3.0, 3.0]
"""
    (tmp_path / "s.toml").write_text(text)
    return mgl_gi.load_scene(tmp_path / "s.toml").with_render(**render)


def test_each_part_keeps_its_material(tmp_path):
    """The GLB's three parts give three materials with the files' factors (8-bit colour
    factors: 1/255), the texture decoded from sRGB, and one part index per triangle."""
    data = load_mesh_file(_glb(tmp_path))
    assert len(data.parts) == 3 and len(data.textures) == 1
    by_metal = sorted(data.parts, key=lambda p: p.metallic)
    red = [p for p in data.parts if p.emission[0] > 0][0]
    np.testing.assert_allclose(red.albedo, RED["baseColorFactor"][:3], atol=1 / 255)
    assert (red.roughness, red.metallic) == pytest.approx((0.8, 0.0))
    np.testing.assert_allclose(red.emission, RED["emissiveFactor"], atol=1e-6)
    blue = by_metal[-1]
    np.testing.assert_allclose(blue.albedo, BLUE["baseColorFactor"][:3], atol=1 / 255)
    assert (blue.roughness, blue.metallic, blue.specular) == pytest.approx((0.3, 0.9, 0.04))
    textured = [p for p in data.parts if p.texture is not None][0]
    np.testing.assert_allclose(data.textures[0], mgl_gi.io.srgb_decode(TEXELS), atol=1e-6)
    assert textured.albedo == (1.0, 1.0, 1.0)
    assert sorted(np.bincount(data.face_part).tolist()) == [2, 12, 320]


@pytest.mark.parametrize("mode", ["raster", "ray"])
def test_gbuffer_matches_the_reference_per_pixel(gl_ctx, tmp_path, mode):
    """The prepass's albedo (texture included), material and material_id buffers against the
    reference, pixel by pixel, rasterized and ray traced. Tolerances: coverage and the hit's
    material may differ on 2% of the pixels (silhouettes and part borders, where float32 and
    float64 hits fall on different sides); elsewhere albedo to 2e-3 (the texture's bilinear
    weights in float32 against float64: UVs differ by ~1e-6 of a 4-texel span, colours by
    under 1e-4; 20x margin), the material's factors exactly (the same float32 array)."""
    scene = _scene(tmp_path)
    r = mgl_gi.Renderer(scene, ctx=gl_ctx, denoise="none")
    r.pipeline.passes[0] = Prepass(Prepass.Params(mesh_primary=mode))
    out = r.render(0, aovs=("albedo", "object_id", "material_id"))
    material = r.pipeline.read("material")
    packed = pack_scene(scene, 0)
    ref = mesh_gbuffer_reference(packed, scene.camera.at(0), W, H)
    same = out["material_id"] == ref["material"]
    assert same.mean() >= 0.98, same.mean()
    hit = same & (ref["material"] >= 0)
    assert len(np.unique(ref["material"][hit])) == 3 and hit.mean() > 0.3     # every part in view
    np.testing.assert_allclose(out["albedo"][hit], ref["albedo"][hit], atol=2e-3)
    for k, name in enumerate(("roughness", "metallic", "specular", "glossy")):
        np.testing.assert_array_equal(material[..., k][hit], ref[name][hit].astype(np.float32), err_msg=name)
    layer = np.round(packed.materials["specular_glossy"][:, 2]).astype(int)
    textured = hit & (ref["material"] == int(np.flatnonzero(layer == 1)[0]))
    assert textured.sum() > 200
    assert len(np.unique(np.round(out["albedo"][textured], 2), axis=0)) >= 8      # the texture shows, not its mean
    r.release()


def test_texture_is_upright_and_repeats():
    """The lookup's conventions on their own: v = 1 is the image's top row and v = 0 its bottom;
    texel centres at +0.5 are exact; u = 1.25 repeats u = 0.25."""
    img = mgl_gi.io.srgb_decode(TEXELS).astype(np.float32)
    centres = np.array([[(0.5) / 4, 1 - 0.5 / 3], [(3.5) / 4, 0.5 / 3], [1.25 + 0.5 / 4, 1 - 1.5 / 3]])
    got = sample_base_color(img, centres)
    np.testing.assert_allclose(got, np.asarray(img, np.float16)[[0, 2, 1], [0, 3, 1]], atol=1e-7)


def test_emission_of_a_part_reaches_the_path_tracer(gl_ctx, tmp_path):
    """The emissive part's emissiveFactor is what the path tracer emits at its pixels, from the
    G-buffer's material_id (pixel centres) and from its own jittered primary rays (surface_at on
    a traced hit); the other parts emit nothing. Interior pixels only (3x3 of one material in
    the reference), where a jittered ray stays on the part; exact but for the rounding to
    half (the emission buffer is rgba16f): within half a half ulp, 2^-11 relative (the
    path tracer rounds to nearest)."""
    scene = _scene(tmp_path)
    packed = pack_scene(scene, 0)
    ref = mesh_gbuffer_reference(packed, scene.camera.at(0), W, H)
    mat = np.pad(ref["material"], 1, constant_values=-2)
    interior = np.all([mat[1 + dy:1 + dy + H, 1 + dx:1 + dx + W] == ref["material"]
                       for dy in (-1, 0, 1) for dx in (-1, 0, 1)], axis=0) & (ref["material"] >= 0)
    for jitter in (False, True):
        r = mgl_gi.Renderer(scene, ctx=gl_ctx, denoise="none", jitter=jitter)
        out = r.render(0, aovs=("emission",))
        want = ref["emission"][interior].astype(np.float32)
        np.testing.assert_allclose(out["emission"][interior], want, rtol=2.0 ** -11, atol=0)
        assert np.count_nonzero(out["emission"][interior][:, 0] > 0) > 20
        r.release()


def test_demodulated_diffuse_carries_no_texture(gl_ctx, tmp_path):
    """Eq. 7: the diffuse buffer holds radiance divided by the matte factor kd, which carries the
    albedo; on the textured quad, lit evenly by the sun and unshadowed, it is flat while the
    albedo buffer varies with the texture. Robustly: 90% of the pixels within 2e-3 relative of
    the median (the rest are the one-sample indirect light from the emissive box, noise that
    the texture does not modulate in the demodulated buffer either), against under 30% of the
    albedo's; the beauty follows the albedo (correlation above 0.95)."""
    scene = _scene(tmp_path)
    r = mgl_gi.Renderer(scene, ctx=gl_ctx, denoise="none")
    out = r.render(0, aovs=("albedo", "diffuse", "material_id"))
    packed = pack_scene(scene, 0)
    layer = np.round(packed.materials["specular_glossy"][:, 2]).astype(int)
    quad = out["material_id"] == int(np.flatnonzero(layer == 1)[0])
    top = quad & (np.arange(H)[:, None] < H // 3)               # above the box and the sphere: no shadow
    assert top.sum() > 100

    def flat(v):
        return float(np.mean(np.abs(v - np.median(v)) <= 2e-3 * np.median(v)))
    assert flat(out["diffuse"][top].mean(axis=-1)) >= 0.9
    assert flat(out["albedo"][top].mean(axis=-1)) < 0.3
    assert np.corrcoef(out["color"][top].mean(axis=-1), out["albedo"][top].mean(axis=-1))[0, 1] > 0.95
    r.release()

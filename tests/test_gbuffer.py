"""The packed G-buffer (glsl/lib/gbuffer.glsl and its NumPy twin in mgl_gi/buffers.py): what is
stored, that packing loses next to nothing, and that the GLSL accessors read what Python unpacks."""
from __future__ import annotations

import numpy as np
import pytest

import mgl_gi
from mgl_gi.buffers import OCT_NONE, pack_normal, unpack_normal
from mgl_gi.gl.dispatch import ShaderCache
from mgl_gi.passes.prepass import GBUFFER, gbuffer_views
from mgl_gi.pipeline import Pipeline
from mgl_gi.settings import frame_settings

from oracle_support import scene


def test_the_stored_gbuffer_is_28_bytes_a_pixel():
    """normal (16, the depth in its w), motion (8), object_id (4); the rest is computed."""
    assert sum(s.bytes_per_pixel for s in GBUFFER) == 28
    from mgl_gi.scene.features import scene_features
    assert {v.name for v in gbuffer_views(scene_features(scene("shapes")))} == {"depth", "position", "albedo",
                                                                                 "material"}


def test_normal_and_depth_share_a_texel_and_read_back_apart(gl_ctx):
    """The normal's w holds the depth signed by the face (lib/gbuffer.glsl): the pool reads
    the normal with w = +1 / -1 (0 on the sky) and the depth as |w|, exactly; writing either
    keeps the other, in either order (a back face written before its depth keeps its sign
    as -0.0)."""
    from mgl_gi.buffers import BufferPool, read_depth_in_normal, write_depth_in_normal
    from mgl_gi.buffers import ViewSpec
    rng = np.random.default_rng(1)
    h, w = 4, 8
    n = rng.standard_normal((h, w, 3)).astype(np.float32)
    face = np.where(rng.random((h, w)) < 0.5, 1.0, -1.0).astype(np.float32)
    z = (rng.random((h, w)) * 30 + 0.01).astype(np.float32)
    normal = np.concatenate([n, face[..., None]], axis=-1)
    normal[0, :3], z[0, :3] = 0.0, 0.0                                     # sky
    for order in (("normal", "depth"), ("depth", "normal")):
        spec = GBUFFER[0]
        pool = BufferPool(gl_ctx, w, h, {"normal": spec})
        pool.set_view(ViewSpec("depth", ("normal",), 1, "the depth"), read_depth_in_normal, write_depth_in_normal)
        for name in order:
            pool.write(name, normal if name == "normal" else z)
        assert np.array_equal(pool.read("normal"), normal) and not np.signbit(pool.read("normal")[0, 0]).any()
        assert np.array_equal(pool.read("depth")[..., 0], z)
        raw = np.frombuffer(pool["normal"].read(), np.float32).reshape(h, w, 4)
        assert np.array_equal(raw[..., 3], face * z)
        pool.release()


def test_normal_packing_round_trips_to_float32_precision():
    """The octahedral codec a buffer may be stored with (BufferSpec(packing="octahedral_normal"),
    offered to the history buffers; the G-buffer's normal stays rgba32f: docs/architecture.md):
    2.4e-7 measured, 5e-7 allowed (a few float32 ulps of a unit vector); the face survives
    exactly, and the sky (a zero vector) reads back as zero."""
    rng = np.random.default_rng(0)
    n = rng.standard_normal((40, 50, 3))
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    n[0, :4] = [(0, 0, 1), (0, 0, -1), (1, 0, 0), (0, -1, 0)]          # the folds' edges
    face = np.where(rng.random((40, 50)) < 0.5, 1.0, -1.0)
    normal = np.concatenate([n, face[..., None]], axis=-1).astype(np.float32)
    normal[5:7] = 0.0                                                     # sky
    stored = pack_normal(normal)
    assert stored.shape == (40, 50, 2) and np.all(stored[5:7, :, 0] == OCT_NONE)
    back = unpack_normal(stored)
    assert np.abs(back - normal).max() <= 5e-7
    assert np.array_equal(back[..., 3], normal[..., 3])


_PROBE = """#include "lib/gbuffer.glsl"
#include "lib/outputs.glsl"
OUTPUT(rgba32f, p)
OUTPUT(rgba32f, n)
OUTPUT(rgba32f, a)
OUTPUT(rgba32f, m)
void shade(ivec2 pixel) {
    STORE(p, pixel, gbuffer_position4(pixel));
    STORE(n, pixel, gbuffer_normal4(pixel));
    STORE(a, pixel, vec4(gbuffer_albedo(pixel), gbuffer_depth(pixel)));
    STORE(m, pixel, gbuffer_material(pixel));
}
#include "lib/entry.glsl"
"""


@pytest.mark.parametrize("entry", ["compute", "fragment"])
@pytest.mark.parametrize("name,frame", [("shapes", 0), ("motion", 3)])
def test_the_glsl_accessors_read_what_python_unpacks(gl_ctx, tmp_path, monkeypatch, entry, name, frame):
    """Position within 1e-6 of the scene's size (the same float32 formula, FMA aside); normal,
    albedo, material and depth exactly."""
    s = scene(name)
    pipe = Pipeline(s, frame_settings(s.render.__class__(width=48, height=27), denoise="none"), ctx=gl_ctx)
    pipe.render_frame(frame)
    from mgl_gi.resources import glsl_dir
    (tmp_path / "lib").symlink_to(glsl_dir() / "lib")
    (tmp_path / "probe.glsl").write_text(_PROBE)
    import mgl_gi.gl.preprocess as pre
    monkeypatch.setattr(pre, "glsl_dir", lambda: tmp_path)
    prog = ShaderCache(gl_ctx, entry=entry).get("probe.glsl", dict(pipe.features.defines()))
    fc = pipe.frame_context(frame)
    outs = {k: gl_ctx.texture((48, 27), 4, dtype="f4") for k in "pnam"}
    call = prog.call()
    for b in ("normal", "object_id"):                   # the depth is in the normal's w
        call.read_as(f"u_{b}", pipe.buffers[b])
    for binding, buf in fc.scene_buffers.items():
        call.storage(binding, buf)
    call.uniforms(**fc.scene_uniforms, **fc.camera_uniforms)
    for k, t in outs.items():
        call.write_as(f"img_{k}", t)
    call.dispatch(48, 27)
    gl = {k: np.frombuffer(t.read(), np.float32).reshape(27, 48, 4) for k, t in outs.items()}
    py = {k: pipe.read(k) for k in ("position", "normal", "albedo", "material", "depth")}
    extent = float(np.abs(py["position"][..., :3]).max())
    assert np.abs(gl["p"] - py["position"]).max() <= 1e-6 * max(1.0, extent)
    assert np.array_equal(gl["n"], py["normal"])
    assert np.array_equal(gl["a"][..., :3], py["albedo"][..., :3])
    assert np.array_equal(gl["a"][..., 3], py["depth"][..., 0])
    assert np.array_equal(gl["m"], py["material"])
    assert (py["position"][..., 3] > 0).any() and (py["position"][..., 3] == 0).any()   # hits and sky
    pipe.release()


def test_albedo_and_material_are_the_scene_tables_at_the_object():
    """No storage: a pixel's albedo and material are its object's material, bit for bit."""
    with mgl_gi.Renderer(scene("shapes"), width=32, height=18, bounces=0, denoise="none") as r:
        r.render(0)
        oid = r.pipeline.read("object_id")[..., 0]
        albedo, material = r.pipeline.read("albedo"), r.pipeline.read("material")
    s = scene("shapes")
    names = list(s.materials)
    for i, o in enumerate(s.objects):
        seen = oid == i
        if not seen.any():
            continue
        mat = s.materials[o.material]
        assert np.all(albedo[seen, :3] == np.float32(mat.albedo)), o
        assert np.all(material[seen, 0] == np.float32(mat.roughness)) and np.all(material[seen, 1] == np.float32(mat.metallic))
    assert np.all(albedo[oid < 0] == 0.0) and names


def test_a_packed_buffer_reads_and_writes_unpacked(gl_ctx):
    """BufferSpec(packing=...) is stored packed and read back unpacked, one codec for both ways."""
    from mgl_gi.buffers import BufferPool, BufferSpec
    pool = BufferPool(gl_ctx, 8, 4, {"n": BufferSpec("n", "rg32f", "a packed normal", packing="octahedral_normal")})
    n = np.zeros((4, 8, 4), np.float32)
    n[..., 1], n[..., 3] = 1.0, -1.0
    n[0, 0] = 0.0
    pool.write("n", n)
    assert np.abs(pool.read("n") - n).max() <= 5e-7
    raw = np.frombuffer(pool["n"].read(), np.float32).reshape(4, 8, 2)
    assert raw[0, 0, 0] == OCT_NONE and raw[1, 1, 0] > 2.0        # the sky; a back face (x + 3)
    pool.release()

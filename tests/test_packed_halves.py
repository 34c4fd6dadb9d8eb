"""glsl/lib/packed.glsl: half floats packed two a uint (bit arithmetic, not packHalf2x16 /
unpackHalf2x16) against NumPy's float16, on every half bit pattern and on half_round's output."""
from __future__ import annotations

import numpy as np
import pytest

from mgl_gi.gl.dispatch import ShaderCache

_PROBE = """#include "lib/screen.glsl"
#include "lib/outputs.glsl"
#include "lib/packed.glsl"
uniform usampler2D u_bits;      // 8 halves a texel
uniform sampler2D u_values;     // float32 values
uniform int u_round;            // PACK: 1 pack half_round(u_values), 0 repack u_bits' halves
#ifdef PACK
OUTPUT_UINT(rgba32ui, packed)
#else
OUTPUT(rgba32f, lo)
OUTPUT(rgba32f, hi)
#endif
void shade(ivec2 pixel) {
    uvec4 t = texelFetch(u_bits, pixel, 0);
    vec4 a = unpack_lo(t), b = unpack_hi(t);
#ifdef PACK
    vec4 v = texelFetch(u_values, pixel, 0);
    STORE(packed, pixel, u_round == 1 ? pack_halves(half_round(v), half_round(-v)) : pack_halves(a, b));
#else
    STORE(lo, pixel, a);
    STORE(hi, pixel, b);
#endif
}
#include "lib/entry.glsl"
"""
# (The uint output alone in its dispatch: on the compute entry it is then image unit 0; a
# uimage2D's unit given through moderngl's uniform did not take, 2026-12-22.)

W, H = 128, 64          # 8192 texels: the 65536 half bit patterns, 8 a texel


@pytest.mark.parametrize("entry", ["compute", "fragment"])
def test_packed_halves_are_numpys_float16(gl_ctx, tmp_path, monkeypatch, entry):
    from mgl_gi.resources import glsl_dir
    (tmp_path / "lib").symlink_to(glsl_dir() / "lib")
    (tmp_path / "probe.glsl").write_text(_PROBE)
    import mgl_gi.gl.preprocess as pre
    monkeypatch.setattr(pre, "glsl_dir", lambda: tmp_path)

    halves = np.arange(65536, dtype=np.uint32).astype(np.uint16)
    bits = halves.view(np.uint32).reshape(H, W, 4)
    rng = np.random.default_rng(3)
    values = (rng.choice([-1.0, 1.0], H * W * 4) * 10.0 ** rng.uniform(-9.0, 4.82, H * W * 4)).astype(np.float32)
    special = np.array([0.0, -0.0, 65504.0, 65519.0, 65520.0, 1e6, 2.0 ** -24, 2.0 ** -25, 3 * 2.0 ** -25,
                        2.0 ** -14, 2.0 ** -14 - 2.0 ** -25, 1.0 + 2.0 ** -11, 1.0 + 3 * 2.0 ** -11, 1e-38], np.float32)
    values[:special.size] = special
    values = values.reshape(H, W, 4)

    tex_bits = gl_ctx.texture((W, H), 4, bits.tobytes(), dtype="u4")
    tex_values = gl_ctx.texture((W, H), 4, values.tobytes(), dtype="f4")
    outs = {"lo": gl_ctx.texture((W, H), 4, dtype="f4"), "hi": gl_ctx.texture((W, H), 4, dtype="f4"),
            "repacked": gl_ctx.texture((W, H), 4, dtype="u4"), "rounded": gl_ctx.texture((W, H), 4, dtype="u4")}
    cache = ShaderCache(gl_ctx, entry=entry)
    call = cache.get("probe.glsl", {}).call().read_as("u_bits", tex_bits).read_as("u_values", tex_values)
    call.write_as("img_lo", outs["lo"]).write_as("img_hi", outs["hi"]).dispatch(W, H)
    for name, r in (("repacked", 0), ("rounded", 1)):
        call = cache.get("probe.glsl", {"PACK": 1}).call().read_as("u_bits", tex_bits).read_as("u_values", tex_values)
        call.write_as("img_packed", outs[name]).uniforms(u_round=r).dispatch(W, H)
    got = {k: np.frombuffer(t.read(), np.float32 if k in ("lo", "hi") else np.uint32).reshape(H, W, 4)
           for k, t in outs.items()}

    # unpack: every pattern to its float32 value, bit for bit (signed zeros, subnormals, inf;
    # NaN a NaN)
    want = halves.view(np.float16).astype(np.float32).reshape(H, W, 8)
    unpacked = np.concatenate([got["lo"], got["hi"]], -1)
    nan = np.isnan(want)
    assert np.isnan(unpacked[nan]).all()
    np.testing.assert_array_equal(unpacked[~nan].view(np.uint32), want[~nan].view(np.uint32))
    # pack: every half back to its own bits (a NaN to a NaN)
    again = got["repacked"].view(np.uint16).reshape(-1)
    is_nan = (halves & 0x7C00 == 0x7C00) & (halves & 0x3FF != 0)
    np.testing.assert_array_equal(again[~is_nan], halves[~is_nan])
    assert ((again[is_nan] & 0x7C00 == 0x7C00) & (again[is_nan] & 0x3FF != 0)).all()
    # half_round then pack: NumPy's round to nearest even, clamped to the largest half
    rounded = got["rounded"].view(np.uint16).reshape(H, W, 8)
    v = np.clip(np.concatenate([values, -values], -1), -65504.0, 65504.0)
    np.testing.assert_array_equal(rounded, v.astype(np.float16).view(np.uint16))
    for t in (tex_bits, tex_values, *outs.values()):
        t.release()

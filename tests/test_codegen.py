"""Scene-specialized GLSL (mgl_gi/scene/codegen.py): what is generated, how it is cached,
and that the specialized prepass sees what the generic one sees (the oracle comparisons of
both are in test_prepass.py)."""
from __future__ import annotations

import numpy as np
import pytest

import mgl_gi
from mgl_gi.gl.dispatch import ShaderCache
from mgl_gi.passes.prepass import Prepass
from mgl_gi.pipeline import Pipeline
from mgl_gi.scene.codegen import SCENE_CODE_FILE, _f, scene_code, trace_objects_glsl
from mgl_gi.scene.gpu import pack_scene
from mgl_gi.settings import frame_settings

from oracle_support import scene
from scenes import cornell


def test_literals_parse_back_to_the_same_float32():
    values = np.random.default_rng(0).standard_normal(2000).astype(np.float32) * 10.0 ** np.arange(-6, 6).repeat(
        2000 // 12 + 1)[:2000].astype(np.float32)
    for v in values:
        assert np.float32(float(_f(v))) == v
    assert _f(2.0) == "2.0" and _f(0) == "0.0"


def test_static_objects_are_constants_and_moving_ones_are_read_from_the_buffer():
    s = scene("motion")             # a plane (still), a sphere and a box (moving)
    code = trace_objects_glsl(pack_scene(s, 0.0))
    assert "for (" not in code and "switch" not in code and "info.x" not in code
    assert "hit_plane(ro, rd, vec3(0.0, 0.0, 0.0), vec3(0.0, 1.0, 0.0)" in code
    assert "hit_sphere(ro, rd, objects[1].a," in code and "hit_box(ro, rd, objects[2].a, objects[2].b.xyz" in code
    order = [code.index(f"HIT_OBJECT({i},") for i in range(3)]
    assert order == sorted(order)                            # the generic loop's order: the same ties


def test_too_many_objects_keep_the_generic_loop():
    packed = pack_scene(cornell(), 0.0)
    assert trace_objects_glsl(packed, max_objects=packed.num_objects) is not None
    assert trace_objects_glsl(packed, max_objects=packed.num_objects - 1) is None


def test_the_prepass_compiles_the_generated_code_and_a_second_pipeline_compiles_nothing(gl_ctx):
    s = cornell()
    shaders = ShaderCache(gl_ctx)
    settings = frame_settings(s.render.__class__(width=32, height=18), denoise="none")
    first = Pipeline(s, settings, ctx=gl_ctx, shaders=shaders)
    first.render_frame(0)
    prepass = next(p for p in first.passes if p.name == "prepass")
    program = prepass.program(first.frame_context(0))
    assert "#define SCENE_CODE 1" in program.source and scene_code(s)[SCENE_CODE_FILE] in program.source
    compiled = shaders.compiled
    second = Pipeline(s, settings, ctx=gl_ctx, shaders=shaders)
    second.render_frame(1)
    assert shaders.compiled == compiled
    for p in (first, second):
        p.release()


@pytest.mark.parametrize("name,frame", [("cornell", 0), ("shapes", 0), ("motion", 3), ("torus", 0)])
def test_specialized_and_generic_prepass_see_the_same_objects(gl_ctx, name, frame):
    """The same object through every pixel centre but those on an edge two surfaces share
    (a float32 ulp decides those; at most 1% of the pixels), and the same G-buffer to a few
    float32 ulps: positions 1e-5 m, normals 1e-6 (measured 7e-7 and 6e-8 on Cornell)."""
    s = scene(name)
    out = {}
    for code in (True, False):
        with mgl_gi.Renderer(s, width=64, height=36, bounces=0, denoise="none", ctx=gl_ctx,
                             pass_params={"prepass": Prepass.Params(scene_code=code)}) as r:
            r.render(frame)
            out[code] = {k: r.pipeline.read(k) for k in ("object_id", "position", "normal")}
    same = out[True]["object_id"] == out[False]["object_id"]
    assert same.mean() >= 0.99
    tol = {"position": 1e-5 * max(1.0, float(np.abs(out[False]["position"]).max())), "normal": 1e-6}
    if name == "torus":             # sphere tracing: a ulp in the step moves the hit along the ray
        tol = {"position": 1e-3, "normal": 1e-2}
    for k, t in tol.items():
        err = np.abs(out[True][k] - out[False][k])[same[..., 0]].max()
        assert err <= t, f"{name}: {k} differs by {err:.3g}"

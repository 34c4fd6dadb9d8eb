"""Scene-specialized GLSL (mgl_gi/scene/codegen.py): what is generated, how it is cached,
and that the specialized prepass sees what the generic one sees (the oracle comparisons of
both are in test_prepass.py)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import mgl_gi
from mgl_gi.gl.dispatch import ShaderCache
from mgl_gi.passes.prepass import Prepass
from mgl_gi.pipeline import Pipeline
from mgl_gi.passes.pathtrace import Pathtrace
from mgl_gi.scene.codegen import (SCENE_CODE_FILE, SCENE_TABLES_FILE, _f, _select, scene_code, scene_tables_glsl,
                                  trace_objects_glsl)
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


@pytest.mark.parametrize("pass_name, defines", [("prepass", {"SCENE_CODE": SCENE_CODE_FILE}),
                                                ("pathtrace", {"SCENE_CODE": SCENE_CODE_FILE,
                                                               "SCENE_TABLES": SCENE_TABLES_FILE})])
def test_a_pass_compiles_the_generated_code_and_a_second_pipeline_compiles_nothing(gl_ctx, pass_name, defines):
    """The pass's program carries the scene's generated files (its #defines and their text),
    and a second pipeline of the same scene on the same ShaderCache compiles nothing."""
    s = cornell()
    shaders = ShaderCache(gl_ctx)
    settings = frame_settings(s.render.__class__(width=32, height=18), denoise="none")
    first = Pipeline(s, settings, ctx=gl_ctx, shaders=shaders)
    first.render_frame(0)
    source = next(p for p in first.passes if p.name == pass_name).program(first.frame_context(0)).source
    files = scene_code(s)
    for define, file in defines.items():
        assert f"#define {define} 1" in source and files[file] in source, define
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


def _eval_select(expr: str, i: int) -> str:
    """Evaluates _select's output, `((i == a || i == b) ? value : rest)` nested, for index i."""
    while expr.startswith("(("):
        cond, rest = expr[2:].split(") ? ", 1)
        value, rest = rest.split(" : ", 1)
        if any(int(c.split("==")[1]) == i for c in cond.split("||")):
            return value
        expr = rest[:-1]                       # the chain's closing parenthesis
    return expr


def test_select_chain_picks_each_rows_value():
    """_select's expression gives every row its own value; a repeated value is tested once (its
    rows together) and one value alone needs no select."""
    values = ["1.5", "2.0", "1.5", "7.0", "2.0", "2.0"]
    expr = _select("i", values)
    assert [_eval_select(expr, i) for i in range(len(values))] == values
    assert expr.count("1.5") == 1 and expr.count("2.0") == 1
    assert _select("i", ["3.0"] * 4) == "3.0"


def test_tables_are_constants_and_moving_emitters_are_read_from_the_buffer():
    s = scene("emitters")                      # emissive sphere, box, quad; a quad and a point light
    objs = list(s.objects)
    objs[4] = dataclasses.replace(objs[4], velocity=(0.1, 0.0, 0.0))          # the sphere moves
    packed = pack_scene(dataclasses.replace(s, objects=tuple(objs)), 0.0)
    code = scene_tables_glsl(packed)
    assert f"#define NUM_LIGHTS {packed.num_lights}" in code and f"#define NUM_SUNS {packed.num_suns}" in code
    sphere_light = int(packed.objects[4]["info"][2])
    assert f"lights[{sphere_light}].a.x" in code and f"light_select[{sphere_light}].bound.x" in code
    others = [k for k in range(packed.num_lights) if k != sphere_light]
    assert not any(f"lights[{k}]" in code for k in others)                 # only the moving one is read
    assert "materials[" not in code and "objects[" not in code
    assert "object_light(int i)" in code and f"i == 4) ? {sphere_light}" in code
    many = scene_tables_glsl(packed, max_rows=1)                           # every table over its limit
    assert "return materials[i];" in many and "return lights[i];" in many


def test_the_generic_path_tracer_compiles_no_scene_code(gl_ctx):
    """Pathtrace.Params(scene_code=False): the generic variant, neither generated file."""
    s = cornell()
    settings = frame_settings(s.render.__class__(width=32, height=18), denoise="none")
    generic = Pipeline(s, settings, ctx=gl_ctx, pass_params={"pathtrace": Pathtrace.Params(scene_code=False)})
    g_source = next(p for p in generic.passes if p.name == "pathtrace").program(generic.frame_context(0)).source
    assert "#define SCENE_TABLES" not in g_source and "#define SCENE_CODE" not in g_source
    generic.release()

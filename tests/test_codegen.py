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
from mgl_gi.oracle.lib.shapes import hit_primitive, rotate_y
from mgl_gi.oracle.lib.world import build_world, offset_ray
from mgl_gi.scene import codegen
from mgl_gi.scene.codegen import (SCENE_CODE_FILE, SCENE_TABLES_FILE, _f, _select, scene_code, scene_tables_glsl,
                                  shadow_occluders, trace_objects_glsl)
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


def test_object_velocities_are_constants_of_each_object():
    """object_velocity(i) in the tables is each object's velocity as float32 literals (moving or
    not: a velocity is a constant of the scene), selected by the index, with no buffer read: the
    values the object buffer holds, which the shaders without the tables read; a scene where
    nothing moves gets the zero vector without a select."""
    s = scene("emitters")
    objs = list(s.objects)
    objs[4] = dataclasses.replace(objs[4], velocity=(0.1, 0.0, -0.03))
    objs[1] = dataclasses.replace(objs[1], velocity=(0.0, 0.2, 0.0))
    packed = pack_scene(dataclasses.replace(s, objects=tuple(objs)), 3.0)
    line = next(ln for ln in scene_tables_glsl(packed).splitlines() if ln.startswith("vec3 object_velocity(int i)"))
    body = line.split("return vec3(", 1)[1].rsplit("); }", 1)[0]
    comps = _split_top_level(body)
    assert len(comps) == 3 and "objects[" not in line
    # every object the buffer holds (the scene's, then its quad lights' quads) as the buffer has it
    for i in range(packed.num_objects):
        got = [np.float32(float(_eval_select(c, i))) for c in comps]
        assert got == list(packed.objects["velocity"][i][:3]), i
    assert [float(_eval_select(c, 4)) for c in comps] == [float(np.float32(v)) for v in (0.1, 0.0, -0.03)]
    assert [float(_eval_select(c, 1)) for c in comps] == [0.0, float(np.float32(0.2)), 0.0]
    still = scene_tables_glsl(pack_scene(s, 0.0))
    assert "vec3 object_velocity(int i) { return vec3(0.0, 0.0, 0.0); }" in still


def _split_top_level(text: str) -> list[str]:
    """The comma-separated parts of `text` outside parentheses."""
    parts, depth, start = [], 0, 0
    for k, ch in enumerate(text):
        depth += (ch == "(") - (ch == ")")
        if ch == "," and depth == 0:
            parts.append(text[start:k].strip())
            start = k + 1
    return parts + [text[start:].strip()]


def test_the_generic_path_tracer_compiles_no_scene_code(gl_ctx):
    """Pathtrace.Params(scene_code=False): the generic variant, neither generated file."""
    s = cornell()
    settings = frame_settings(s.render.__class__(width=32, height=18), denoise="none")
    generic = Pipeline(s, settings, ctx=gl_ctx, pass_params={"pathtrace": Pathtrace.Params(scene_code=False)})
    g_source = next(p for p in generic.passes if p.name == "pathtrace").program(generic.frame_context(0)).source
    assert "#define SCENE_TABLES" not in g_source and "#define SCENE_CODE" not in g_source
    generic.release()


def _surface_points(world, rng, per_object: int):
    """Random points on every (still, analytic) object's surface, with their outward normals."""
    pts, nrm = [], []
    for prim in world.objects:
        p = prim.params
        if prim.kind == "quad":
            u = rng.random((per_object, 2))
            n = np.cross(p["edge1"], p["edge2"])
            pts.append(p["corner"] + u[:, :1] * p["edge1"] + u[:, 1:] * p["edge2"])
            nrm.append(np.tile(n / np.linalg.norm(n), (per_object, 1)))
        elif prim.kind == "sphere":
            d = rng.standard_normal((per_object, 3))
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            pts.append(p["center"] + p["radius"] * d)
            nrm.append(d)
        elif prim.kind == "box":
            local = (2.0 * rng.random((per_object, 3)) - 1.0) * p["half"]
            axis = rng.integers(0, 3, per_object)
            side = np.where(rng.random(per_object) < 0.5, -1.0, 1.0)
            local[np.arange(per_object), axis] = side * p["half"][axis]
            n = np.zeros((per_object, 3))
            n[np.arange(per_object), axis] = side
            pts.append(rotate_y(local, p["angle"]) + p["center"])
            nrm.append(rotate_y(n, p["angle"]))
        else:
            raise AssertionError(prim.kind)
    return np.concatenate(pts), np.concatenate(nrm)


@pytest.mark.parametrize("name, kept", [("paper_room", [2, 4, 5, 6, 7]), ("cornell", [5, 6])])
def test_shadow_test_leaves_out_only_walls_no_shadow_ray_can_cross(name, kept):
    """shadow_occluders keeps what may block NEE's shadow rays: in the paper room the walls a
    sun ray can leave through (front, right), the spheres and the box; in the Cornell box (one
    quad light under the ceiling) only the two boxes. Segments from random points on every
    object's surface (the ray offset as the shaders apply it) to random points of every light
    (and along the sun) never meet an object left out; and without the cut a wall kept does
    meet some (the check can fail)."""
    s = scene(name)
    packed = pack_scene(s, 0.0)
    assert shadow_occluders(packed) == kept
    world = build_world(s, 0.0)
    rng = np.random.default_rng(1)
    p, n = _surface_points(world, rng, 400)
    blocked_by = np.zeros(len(world.objects), int)
    for light in world.lights:
        if light.kind == "sun":
            wi = np.tile(light.direction, (len(p), 1))
            ro = offset_ray(world, p, n, wi)
            dist = np.full(len(p), 1e30)
        else:
            if light.kind == "quad":
                u = rng.random((len(p), 2))
                y = light.corner + u[:, :1] * light.edge1 + u[:, 1:] * light.edge2
                nl = np.tile(light.normal, (len(p), 1))
            else:                                        # a box: a face turned towards the point
                assert light.kind == "box", light.kind
                o = rotate_y(p - light.center, -light.angle)
                facing = np.abs(o) > light.half
                axis = np.argmax(facing * rng.random(o.shape), axis=1)
                local = (2.0 * rng.random(o.shape) - 1.0) * light.half
                rows = np.arange(len(p))
                side = np.sign(o[rows, axis])
                local[rows, axis] = side * light.half[axis]
                nl = np.zeros_like(o)
                nl[rows, axis] = side
                y, nl = rotate_y(local, light.angle) + light.center, rotate_y(nl, light.angle)
            d = y - p
            wi = d / np.linalg.norm(d, axis=1, keepdims=True)
            ro = offset_ray(world, p, n, wi)
            # as lib/lights.glsl: up to (1 - 1e-4) of where the ray meets the light's plane
            with np.errstate(divide="ignore", invalid="ignore"):
                dist = np.sum((y - ro) * nl, axis=1) / np.sum(wi * nl, axis=1) * (1.0 - 1e-4)
            front = np.sum(wi * nl, axis=1) < 0.0      # one-sided: NEE skips the others
            if light.kind == "box":
                front &= facing.any(axis=1)             # on the box itself: no face turned to it
            ro, wi, dist = ro[front], wi[front], dist[front]
        for i, prim in enumerate(world.objects):
            blocked_by[i] += int(np.sum(hit_primitive(world, prim, ro, wi, dist)[0]))
    left_out = [i for i in range(len(world.objects)) if i not in kept]
    assert all(blocked_by[i] == 0 for i in left_out), blocked_by
    assert all(blocked_by[i] > 0 for i in kept if world.objects[i].kind == "quad"), blocked_by


def test_shadow_test_keeps_everything_where_the_receivers_are_unbounded_or_move():
    """Planes (the corridor) or a moving object: every object stays in the shadow test."""
    for s in (scene("corridor_lamps"), scene("motion")):
        packed = pack_scene(s, 0.0)
        keep = shadow_occluders(packed)
        assert keep == [i for i in range(packed.num_objects) if int(packed.objects[i]["info"][0]) != 6]


@pytest.mark.parametrize("name", ["paper_room", "cornell_sphere_light"])
def test_shadow_test_without_the_objects_left_out_renders_the_same_image(gl_ctx, name, monkeypatch):
    """The path tracer with the cut shadow test and with every object in it: the same random
    numbers give the same image but for float32 ties (at most 0.2% of the pixels measured
    0 here); the cut leaves out 3 of 8 objects in the paper room and the emissive sphere
    itself (its only light) in the other."""
    s = scene(name)
    out = {}
    for cut in (True, False):
        if not cut:
            monkeypatch.setattr(codegen, "shadow_occluders", lambda packed: list(range(packed.num_objects)))
        with mgl_gi.Renderer(s, width=48, height=27, spp=4, bounces=3, denoise="none", ctx=gl_ctx,
                             aovs=("radiance",)) as r:
            r.render(0)
            out[cut] = r.pipeline.read("radiance")[..., :3]
    assert len(shadow_occluders(pack_scene(s, 0.0))) < pack_scene(s, 0.0).num_objects
    same = np.all(out[True] == out[False], axis=-1)
    assert same.mean() >= 0.998, same.mean()
    assert np.mean(out[True]) > 0.0


def test_tables_say_no_delta_material_only_where_no_material_is_a_mirror():
    """NO_DELTA_MATERIAL (lib/brdf.glsl's is_delta folds to false): the paper room (roughness
    0.2 and up) has it, glossy.toml (a roughness-0 mirror) does not, and neither does the
    paper room with its gold sphere polished to 0.03 (alpha 9e-4, below DELTA_ALPHA 1e-3)."""
    room = scene("paper_room")
    assert "#define NO_DELTA_MATERIAL" in scene_tables_glsl(pack_scene(room, 0.0))
    assert "#define NO_DELTA_MATERIAL" not in scene_tables_glsl(pack_scene(scene("glossy"), 0.0))
    mats = dict(room.materials)
    mats["glossy_gold"] = dataclasses.replace(mats["glossy_gold"], roughness=0.03)
    polished = dataclasses.replace(room, materials=mats)
    assert "#define NO_DELTA_MATERIAL" not in scene_tables_glsl(pack_scene(polished, 0.0))


def test_delta_alpha_is_the_shaders():
    """codegen decides NO_DELTA_MATERIAL (no mirror code in the shaders) with its own copy of
    lib/brdf.glsl's DELTA_ALPHA: were the shader's threshold raised, a material between the two
    would be a mirror in the shader with its mirror code left out. The two must be equal."""
    import re
    from mgl_gi.resources import glsl_dir
    text = (glsl_dir() / "lib" / "brdf.glsl").read_text()
    m = re.search(r"const float DELTA_ALPHA = ([0-9.eE+-]+);", text)
    assert m, "lib/brdf.glsl no longer declares `const float DELTA_ALPHA`"
    assert float(m.group(1)) == codegen.DELTA_ALPHA

"""Scene-specialized GLSL: the scene's objects as straight code instead of a loop over an SSBO.

On llvmpipe the generic `trace_objects` (glsl/lib/intersect.glsl: one loop over every
object with a switch on its shape) pays about every shape kind for every object, and its
SSBO loads keep work a constant would fold away (issue 10's probes; tools/bench_frame.py
measures the prepass both ways). `trace_objects_glsl` writes the same function for one
scene: one test per object, in the generic loop's order (so ties between equal distances
go the same way), each calling the same `hit_*` function of intersect.glsl with the
object's parameters as literal constants when it does not move, or read from the SSBO
when it does (only what moves stays in memory). Meshes stay in their BVH (`trace_meshes`),
sphere-traced shapes call `march_sdf` with a constant Object. The generic loop remains for
what is not specialized: more than `MAX_UNROLLED` objects, or a pass that does not ask.

How a shader gets it (mgl_gi/gl/preprocess.py's generated files): a pass whose class sets
`scene_code = True` compiles with `SCENE_CODE` defined and the file `SCENE_CODE_FILE`
given to the preprocessor; glsl/lib/intersect.glsl includes it in place of the generic
loop. Programs are cached by their source (gl/dispatch.py), so a second pipeline of the
same scene compiles nothing, and a moving camera or object changes no source. Every
function of intersect.glsl that traces the objects is then specialized too: `trace_scene`
through `trace_objects`, `occluded` (NEE's shadow rays) through `occluded_objects`, which tests
only the objects `shadow_occluders` keeps; the path tracer does, for every ray
(Pathtrace.Params.scene_code).

`scene_tables_glsl` writes the scene's tables (SCENE_TABLES_FILE) for the path tracer, which
compiles with SCENE_TABLES (glsl/lib/scene.glsl's accessors): its materials, lights,
light-selection records, each object's material and light index and its velocity as functions
of their index (the other passes that ask for them, RenderPass.scene_tables, compile with the
same file), each component a chain of selects over the distinct literals (one value: the literal
alone), and the light counts as literals, so that NEE's selection folds for the scene (one
light: no selection at all) and a material's unused lobes fold away. Only what moves is read
from the buffers (the records of emitters whose object moves); a table over `MAX_TABLE_ROWS`
rows stays in its buffer (a varying-index read: a gather per lane on llvmpipe, where the
selects of 32 rows still measured faster). The line, measured on llvmpipe (320x180, 4
bounces, the Cornell box plus small spheres and boxes, one run each): with 8, 32 and 63 objects the specialized path tracer compiles in 0.13, 0.33 and 0.8 s and traces 4.3x,
6.6x and 10x faster than the generic loop; 127 objects would compile in 2.9 s and 255 in 14 s
(hence MAX_UNROLLED = 64, quad lights' quads included). Triangle meshes always go through
their BVH, whatever their size.
"""
from __future__ import annotations

import numpy as np

from .gpu import LIGHT_BOX, LIGHT_MESH, LIGHT_POINT, LIGHT_QUAD, LIGHT_SPHERE, LIGHT_SUN, SHAPE_IDS, PackedScene
from . import model as m

SCENE_CODE_FILE = "generated/scene_objects.glsl"
SCENE_TABLES_FILE = "generated/scene_tables.glsl"
MAX_UNROLLED = 64          # more objects: the generic loop (compile time grows with the count)
MAX_TABLE_ROWS = 32        # a table (materials, lights) with more rows is read from its buffer
DELTA_ALPHA = 1e-3         # lib/brdf.glsl's: a GGX alpha below it is a mirror (tests/test_codegen.py checks they agree)

_SPHERE, _BOX, _PLANE, _QUAD = (SHAPE_IDS[k] for k in (m.Sphere, m.Box, m.Plane, m.Quad))
_MESH = SHAPE_IDS[m.Mesh]


def _f(x) -> str:
    """A float32 as a GLSL literal that parses back to the same float32 (its exact value's
    shortest float64 repr: nearer to it than to any other float32)."""
    v = float(np.float32(x))
    text = repr(v)
    return text if ("." in text or "e" in text) else text + ".0"


def _vec(values) -> str:
    return f"vec{len(values)}(" + ", ".join(_f(v) for v in values) + ")"


def _object_test(i: int, rec, moving: bool, tmax: str = "h.t") -> str | None:
    """The GLSL test of object i (a record of OBJECT_DTYPE) for hits nearer than `tmax` (the
    closest hit so far; a shadow ray's length), or None for a mesh."""
    shape = int(rec["info"][0])
    mat = int(rec["info"][1])
    if shape == _MESH:
        return None
    src = f"objects[{i}]"
    a4 = f"{src}.a" if moving else _vec(rec["a"])
    a3 = f"{src}.a.xyz" if moving else _vec(rec["a"][:3])
    b3 = f"{src}.b.xyz" if moving else _vec(rec["b"][:3])
    c3 = f"{src}.c.xyz" if moving else _vec(rec["c"][:3])
    if shape == _SPHERE:
        test = f"hit_sphere(ro, rd, {a4}, {tmax}, t, n)"
    elif shape == _BOX and not moving:          # the rotation's cosine and sine as constants
        angle = float(rec["a"][3])
        test = f"hit_box_cs(ro, rd, {a3}, {_f(np.cos(angle))}, {_f(np.sin(angle))}, {b3}, {tmax}, t, n)"
    elif shape == _BOX:
        test = f"hit_box(ro, rd, {a4}, {b3}, {tmax}, t, n)"
    elif shape == _PLANE:
        return f"    if (hit_plane(ro, rd, {a3}, {b3}, {tmax}, t)) {{ n = {b3}; HIT_OBJECT({i}, {mat}) }}"
    elif shape == _QUAD and not moving:         # its normal and barycentric planes as constants
        e1, e2 = rec["b"][:3].astype(np.float64), rec["c"][:3].astype(np.float64)
        nr = np.cross(e1, e2)
        w = nr / nr.dot(nr)
        unit = nr / np.linalg.norm(nr)
        return (f"    if (hit_quad_planes(ro, rd, {a3}, {_vec(unit)}, {_vec(np.cross(e2, w))}, {_vec(np.cross(w, e1))}, "
                f"{tmax}, t)) {{ n = {_vec(unit)}; HIT_OBJECT({i}, {mat}) }}")
    elif shape == _QUAD:
        test = f"hit_quad(ro, rd, {a3}, {b3}, {c3}, {tmax}, t, n)"
    else:                                  # an SDF shape (torus, mandelbulb): sphere tracing
        if moving:
            obj = src
        else:
            info = ", ".join(str(int(v)) for v in rec["info"])
            obj = (f"Object({_vec(rec['a'])}, {_vec(rec['b'])}, {_vec(rec['c'])}, {_vec(rec['velocity'])}, "
                   f"ivec4({info}))")
        return f"#ifdef HAS_SDF\n    if (march_sdf({obj}, ro, rd, {tmax}, t, n)) HIT_OBJECT({i}, {mat})\n#endif"
    return f"    if ({test}) HIT_OBJECT({i}, {mat})"


def _moving(rec) -> bool:
    return bool(np.any(rec["velocity"][:3] != 0.0))


def _corners(lo, hi) -> np.ndarray:
    return np.array([[(lo, hi)[(k >> a) & 1][a] for a in range(3)] for k in range(8)], np.float64)


def _object_points(rec) -> np.ndarray | None:
    """Points whose convex hull holds a still object (the vertices of its box or quad; a sphere's
    bounding box), or None where that is not known here (planes: unbounded; SDF shapes)."""
    shape = int(rec["info"][0])
    a, b, c = (rec[k].astype(np.float64) for k in "abc")
    if shape == _SPHERE:
        return _corners(a[:3] - a[3], a[:3] + a[3])
    if shape == _BOX:
        local = _corners(-b[:3], b[:3])
        cs, sn = np.cos(float(np.float32(a[3]))), np.sin(float(np.float32(a[3])))
        # lib/intersect.glsl's hit_box_cs: world = R(angle about +y) local
        world = np.stack([cs * local[:, 0] + sn * local[:, 2], local[:, 1], -sn * local[:, 0] + cs * local[:, 2]], 1)
        return world + a[:3]
    if shape == _QUAD:
        return np.array([a[:3], a[:3] + b[:3], a[:3] + c[:3], a[:3] + b[:3] + c[:3]])
    if shape == _MESH:
        return _corners(a[:3], b[:3])
    return None


def shadow_occluders(packed: PackedScene) -> list[int]:
    """The objects that may block a shadow ray of NEE (lib/lights.glsl's direct_light): a ray from
    a point on an object's surface towards a point of a light (or along a sun's directions),
    ending short of the light. The others are left out of the generated shadow test (they
    cannot block any light's shadow ray, in exact arithmetic):

    - a still quad whose plane has every object's surface and the light on one closed side
      (a sun: its directions never lead from that side towards the plane), for every light:
      such a segment cannot cross the plane (the walls of a room, for a light inside it);
    - in a scene of one light, its emissive sphere, box or quad: it never blocks its own
      light's rays (convex, and they end short of the sampled point on its face turned
      towards the origin).

    Every object is kept where any object moves, or is a plane or an SDF shape (the receivers'
    extent is then not known here). Meshes are traced through their BVH, not here."""
    n = packed.num_objects
    objects = packed.objects[:n]
    everything = list(range(n))
    if any(_moving(r) for r in objects):
        return everything
    points = [_object_points(r) for r in objects]
    if not points or any(p is None for p in points):
        return everything                 # (an empty scene: nothing to test)
    receivers = np.concatenate(points)
    extent = float(np.max(receivers.max(0) - receivers.min(0))) if len(receivers) else 1.0
    tol = 1e-6 * max(extent, 1e-6)              # float32 corners of touching shapes (below the ray offset)
    lights = packed.lights[:packed.num_lights]

    def light_side_ok(light, m, c, side: float) -> bool:
        """Whether every shadow ray to this light stays on `side` (+1 / -1) of the plane (c, m)."""
        kind, obj = int(light["info"][0]), int(light["info"][1])
        if kind == LIGHT_SUN:
            sin_half = np.sqrt(max(0.0, 1.0 - float(light["b"][0]) ** 2))
            return side * float(np.dot(light["a"][:3].astype(np.float64), m)) > sin_half + 1e-6
        if kind == LIGHT_POINT:
            pts = light["a"][:3].astype(np.float64)[None]
        elif 0 <= obj < n:
            pts = points[obj]
        else:
            return False
        return bool(np.all(side * ((pts - c) @ m) >= -tol))

    def self_only(i: int) -> bool:       # an emissive convex object that only its own light's rays meet
        li = int(objects[i]["info"][2])
        return (len(lights) == 1 and li == 0 and int(objects[i]["info"][0]) in (_SPHERE, _BOX, _QUAD)
                and int(lights[0]["info"][0]) in (LIGHT_QUAD, LIGHT_SPHERE, LIGHT_BOX))

    keep = []
    for i, rec in enumerate(objects):
        shape = int(rec["info"][0])
        if shape == _MESH:
            continue
        if self_only(i):
            continue
        if shape == _QUAD:
            corner, e1, e2 = (rec[k][:3].astype(np.float64) for k in "abc")
            m = np.cross(e1, e2)
            m /= np.linalg.norm(m)
            d = (receivers - corner) @ m
            blocked = True
            for side in (1.0, -1.0):
                if np.all(side * d >= -tol) and all(
                        light_side_ok(l, m, corner, side) or int(l["info"][1]) == i for l in lights):
                    blocked = False
            if not blocked:
                continue
        keep.append(i)
    return keep


def trace_objects_glsl(packed: PackedScene, max_objects: int = MAX_UNROLLED) -> str | None:
    """GLSL of `trace_objects(ro, rd, h, any_hit)` specialized for a packed scene (module doc),
    or None when the scene has more than `max_objects` objects (the generic loop then)."""
    n = packed.num_objects
    if n > max_objects:
        return None
    lines = ["// Generated by mgl_gi/scene/codegen.py: trace_objects for one scene, its objects in",
             "// index order as constants (SSBO reads for those that move); meshes go through the BVH.",
             "#define HIT_OBJECT(i, mat) { h.t = t; h.object = i; h.material = mat; h.normal = n; h.shading_normal = n; "
             "h.uv = vec2(0.0); "
             "if (any_hit) return; }",
             "void trace_objects(vec3 ro, vec3 rd, inout Hit h, bool any_hit) {",
             "    float t;",
             "    vec3 n;"]
    for i in range(n):
        rec = packed.objects[i]
        test = _object_test(i, rec, _moving(rec))
        if test is not None:
            lines.append(test)
    lines += ["}", "#undef HIT_OBJECT", ""]
    lines += shadow_test_glsl(packed)
    return "\n".join(lines)


def shadow_test_glsl(packed: PackedScene) -> list[str]:
    """`bool occluded_objects(ro, rd, tmax)`: whether one of `shadow_occluders` is hit before tmax,
    as one boolean of their tests (no closest hit to keep, no early return: on llvmpipe every
    test runs anyway, and a return is mask bookkeeping around the rest)."""
    keep = shadow_occluders(packed)
    lines = ["// NEE's shadow test (lib/intersect.glsl's occluded): the objects that may block a shadow ray",
             f"// ({len(keep)} of {packed.num_objects}: mgl_gi/scene/codegen.py's shadow_occluders).",
             "#define HIT_OBJECT(i, mat) { hit = true; }",
             "bool occluded_objects(vec3 ro, vec3 rd, float tmax) {",
             "    bool hit = false;",
             "    float t;",
             "    vec3 n;"]
    for i in keep:
        rec = packed.objects[i]
        test = _object_test(i, rec, _moving(rec), tmax="tmax")
        if test is not None:
            lines.append(test)
    lines += ["    return hit;", "}", "#undef HIT_OBJECT", ""]
    return lines


def _select(index: str, values: list[str]) -> str:
    """A GLSL expression equal to values[index] for index in 0 .. len(values) - 1: the distinct
    values in a chain of selects on the index (one value: that value alone, no select). On
    llvmpipe a select of constants costs a few SIMD instructions where a buffer or a constant
    array read with a varying index is a gather (issue 10's probes)."""
    rows: dict[str, list[int]] = {}
    for i, v in enumerate(values):
        rows.setdefault(v, []).append(i)
    if len(rows) == 1:
        return values[0]
    # the most frequent value last (the default), the others tested in order of first appearance
    ordered = sorted(rows.items(), key=lambda kv: len(kv[1]))
    default = ordered[-1][0]
    chain = default
    for value, idx in reversed(sorted(ordered[:-1], key=lambda kv: kv[1][0])):
        cond = " || ".join(f"{index} == {i}" for i in idx)
        chain = f"(({cond}) ? {value} : {chain})"
    return chain


def _row_values(rec, field: str, kind: str, moving: bool, source: str) -> list[str]:
    """The components of one field of a record: literals, or reads of row `source` when it moves."""
    comps = "xyzw"
    arr = np.atleast_1d(rec[field])
    if moving and kind != "i*":       # padding ("i*") is never read: its literal
        return [f"{source}.{field}" if len(arr) == 1 else f"{source}.{field}.{comps[c]}" for c in range(len(arr))]
    if kind in ("i", "i*"):
        return [str(int(v)) for v in arr]
    return [_f(v) for v in arr]


def _table(struct: str, fname: str, buffer: str, table: np.ndarray, fields: list[tuple[str, str]],
           moving: list[bool], max_rows: int) -> list[str]:
    """`struct fname(int i)`: row i of `table` (a structured array as the std430 buffer `buffer`
    holds it) as selects of constants, rows that move read from the buffer; the buffer itself
    for more than max_rows rows."""
    n = len(table)
    if n > max_rows:
        return [f"{struct} {fname}(int i) {{ return {buffer}[i]; }}"]
    args = []
    for field, kind in fields:
        per_row = [_row_values(table[r], field, kind, moving[r], f"{buffer}[{r}]") for r in range(n)]
        width = len(per_row[0])
        comps = [_select("i", [row[c] for row in per_row]) for c in range(width)]
        if width == 1 or kind == "i*":          # a scalar, or an array of scalars in the GLSL struct
            args.extend(comps)
        else:
            ctor = ("ivec" if kind == "i" else "vec") + str(width)
            args.append(f"{ctor}({', '.join(comps)})")
    return [f"{struct} {fname}(int i) {{", f"    return {struct}(" + ",\n        ".join(args) + ");", "}"]


def scene_tables_glsl(packed: PackedScene, max_rows: int = MAX_TABLE_ROWS) -> str:
    """GLSL of the scene's tables as functions of their index (glsl/lib/scene.glsl's accessors
    under SCENE_TABLES): material_at, light_at, light_select_at, object_material, object_light,
    object_velocity, and NUM_LIGHTS / NUM_SUNS as constants. Only what moves is read from the
    buffers: the light records of emitters whose object moves (their position and bound at this
    frame); a table of more than `max_rows` rows stays in its buffer."""
    n_obj = packed.num_objects
    moving_object = [_moving(packed.objects[i]) for i in range(n_obj)]
    n_lights = packed.num_lights
    lights = packed.lights[:max(1, n_lights)]
    select = packed.light_select[:max(1, n_lights)]
    moving_light = []
    for k in range(len(lights)):
        obj = int(lights[k]["info"][1])
        moving_light.append(k < n_lights and 0 <= obj < n_obj and moving_object[obj])
    lines = ["// Generated by mgl_gi/scene/codegen.py: the scene's materials and lights as constants",
             "// (selects on the index), only what moves read from the buffers.",
             f"#define NUM_LIGHTS {n_lights}",
             f"#define NUM_SUNS {packed.num_suns}"]
    lines += _table("Material", "material_at", "materials", packed.materials,
                    [("albedo_roughness", "f"), ("emission_metallic", "f"), ("specular_glossy", "f")],
                    [False] * len(packed.materials), max_rows)
    lines += _table("Light", "light_at", "lights", lights,
                    [("info", "i"), ("a", "f"), ("b", "f"), ("c", "f"), ("radiance", "f")], moving_light, max_rows)
    lines += _table("LightSelect", "light_select_at", "light_select", select,
                    [("bound", "f"), ("cone", "f"), ("sin_o", "f"), ("phi", "f"), ("pmf", "f"), ("prob", "f"),
                     ("alias", "i"), ("pad", "i*")], moving_light, max_rows)
    # A kind of light with one light of it (that does not move): its row, so that lib/lights.glsl's
    # code for that kind uses the constants of that row rather than selects on the light index.
    kinds = [int(lights[k]["info"][0]) for k in range(n_lights)]
    for kind, name in ((LIGHT_QUAD, "QUAD"), (LIGHT_POINT, "POINT"), (LIGHT_SUN, "SUN"), (LIGHT_SPHERE, "SPHERE"),
                       (LIGHT_BOX, "BOX"), (LIGHT_MESH, "MESH")):
        rows = [k for k in range(n_lights) if kinds[k] == kind]
        if len(rows) == 1 and not moving_light[rows[0]] and n_lights <= max_rows:
            lines.append(f"#define LIGHT_ROW_{name} {rows[0]}")
    # No material is a mirror (alpha = roughness^2 below lib/brdf.glsl's DELTA_ALPHA, in float32 as
    # there): the delta lobe's code folds away.
    rough = packed.materials["albedo_roughness"][:, 3].astype(np.float32)
    if not np.any(rough * rough < np.float32(DELTA_ALPHA)):
        lines.append("#define NO_DELTA_MATERIAL")
    info = packed.objects["info"][:n_obj]              # an empty scene: no object to ask about
    lines.append("int object_material(int i) { return " + (_select("i", [str(int(v[1])) for v in info]) if n_obj else "0")
                 + "; }")
    lines.append("int object_light(int i) { return " + (_select("i", [str(int(v[2])) for v in info]) if n_obj else "-1")
                 + "; }")
    # Each object's velocity (metres per frame: a constant of the scene, moving or not), read per
    # pixel by the passes that reproject (the prepass's motion vectors, rnlm_temporal, resolve):
    # as a buffer read at the pixel's object it was a gather per lane (tools/probe_pass_variants.py,
    # 1280x720, paper_room, the read against the constant: the prepass 26.6 -> 15.1 ms,
    # rnlm_temporal 156.2 -> 151.4 ms over 21 rounds).
    velocity = packed.objects["velocity"][:n_obj]
    comps = [_select("i", [_f(v[c]) for v in velocity]) if n_obj else "0.0" for c in range(3)]
    lines.append("vec3 object_velocity(int i) { return vec3(" + ", ".join(comps) + "); }")
    return "\n".join(lines) + "\n"


def scene_code(scene: m.Scene) -> dict[str, str]:
    """The generated files of a scene ({SCENE_CODE_FILE: trace_objects, SCENE_TABLES_FILE: its
    tables}), empty when it is not specialized (more than MAX_UNROLLED objects)."""
    from .gpu import pack_scene
    packed = pack_scene(scene, 0.0)
    source = trace_objects_glsl(packed)
    if source is None:
        return {}
    return {SCENE_CODE_FILE: source, SCENE_TABLES_FILE: scene_tables_glsl(packed)}

#!/usr/bin/env python
"""The ceiling for the path tracer on this machine: a lean GLSL path tracer (issue 10's probe),
timed beside mgl_gi's path-trace pass in the same rounds.

    PYTHONPATH=. python tools/probe_pathtrace_kernel.py [--scene scenes/cornell.toml] [--size 1280x720]
        [--bounces 4] [--rounds 11] [--variants lean lean3 lean_ssbo ...] [--no-mgl-gi]

The lean kernel does the work of mgl_gi's pass per bounce on a Lambert-only scene with quad
lights (the Cornell box): a primary ray through the pixel centre, then per scattering event one
point on the (first) quad light and its shadow ray, and one cosine-sampled BSDF ray; emission
seen directly or by a BSDF ray is counted at the primary hit only (NEE takes the rest; no MIS:
it is the cheapest unbiased estimator of the same integral, not the same one). One pcg4d call
per event. The scene's objects are generated as GLSL constants from mgl_gi's packed scene
(quads, rotated boxes, spheres; meshes and SDF shapes are refused). Variants:

  lean         fragment entry, 1 colour attachment (rgba32f)
  lean3        fragment entry, 3 colour attachments (the pass's diffuse/specular/emission)
  lean_compute compute entry (local size 8), 1 imageStore
  lean_ssbo    fragment, the objects read from an SSBO in one loop with a shape switch
               (as the generic trace_objects); materials from an SSBO too
  lean_rng3    fragment, 3 pcg4d calls per event (as mgl_gi: light, extra light, BSDF)

mgl_gi's pass (Renderer, 1 spp, denoise none, `aovs=()`; its own per-pass timing, glFinish
bracketed on llvmpipe) renders in the same rounds. Medians over --rounds in ms and M paths/s.
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import moderngl  # noqa: E402
import numpy as np  # noqa: E402

import mgl_gi  # noqa: E402
from mgl_gi.gl.context import context_info, create_context  # noqa: E402
from mgl_gi.options import image_size  # noqa: E402
from mgl_gi.oracle.lib.camera import make_view  # noqa: E402
from mgl_gi.scene.gpu import LIGHT_QUAD, SHAPE_IDS, pack_scene  # noqa: E402
from mgl_gi.scene import model as m  # noqa: E402

_VS = """#version 430
void main() { vec2 p = vec2((gl_VertexID << 1) & 2, gl_VertexID & 2); gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0); }
"""

_COMMON = r"""
uniform ivec2 u_size;
uniform vec3 u_cam_pos, u_cam_right, u_cam_up, u_cam_forward;
uniform float u_tan_half_fov;
uniform uint u_frame;
const float PI = 3.14159265358979;
uvec4 pcg4d(uvec4 v) {
    v = v * 1664525u + 1013904223u;
    v.x += v.y * v.w; v.y += v.z * v.x; v.z += v.x * v.y; v.w += v.y * v.z;
    v ^= v >> 16u;
    v.x += v.y * v.w; v.y += v.z * v.x; v.z += v.x * v.y; v.w += v.y * v.z;
    return v;
}
vec4 rand4(ivec2 p, uint stream) { return vec4(pcg4d(uvec4(uvec2(p), u_frame, stream)) >> 8u) * (1.0 / 16777216.0); }
vec3 rot_y(vec3 v, float c, float s) { return vec3(c * v.x + s * v.z, v.y, -s * v.x + c * v.z); }
void quad(vec3 ro, vec3 rd, vec3 c, vec3 e1, vec3 e2, vec3 n, vec3 w, int id, inout float t, inout int hit, inout vec3 hn) {
    float dn = dot(n, rd);
    float tt = dot(c - ro, n) / dn;
    vec3 q = ro + tt * rd - c;
    float a = dot(w, cross(q, e2)), b = dot(w, cross(e1, q));
    if (tt > 0.0 && tt < t && a >= 0.0 && a <= 1.0 && b >= 0.0 && b <= 1.0) { t = tt; hit = id; hn = n; }
}
void box(vec3 ro, vec3 rd, vec3 c, vec3 h, float co, float si, int id, inout float t, inout int hit, inout vec3 hn) {
    vec3 o = rot_y(ro - c, co, -si), d = rot_y(rd, co, -si);
    vec3 inv = 1.0 / d;
    vec3 t1 = (-h - o) * inv, t2 = (h - o) * inv;
    vec3 tn = min(t1, t2), tf = max(t1, t2);
    float tnear = max(max(tn.x, tn.y), tn.z), tfar = min(min(tf.x, tf.y), tf.z);
    if (tnear <= tfar && tnear > 0.0 && tnear < t) {
        t = tnear; hit = id;
        vec3 nl = tnear == tn.x ? vec3(-sign(d.x), 0, 0) : (tnear == tn.y ? vec3(0, -sign(d.y), 0) : vec3(0, 0, -sign(d.z)));
        hn = rot_y(nl, co, si);
    }
}
void sphere(vec3 ro, vec3 rd, vec3 c, float r, int id, inout float t, inout int hit, inout vec3 hn) {
    vec3 oc = ro - c;
    float b = dot(oc, rd), h = b * b - dot(oc, oc) + r * r;
    float tt = -b - sqrt(max(h, 0.0));
    if (h >= 0.0 && tt > 0.0 && tt < t) { t = tt; hit = id; hn = (oc + tt * rd) / r; }
}
"""

_SHADE = r"""
void basis(vec3 n, out vec3 t, out vec3 b) {
    float s = n.z >= 0.0 ? 1.0 : -1.0, a = -1.0 / (s + n.z), c = n.x * n.y * a;
    t = vec3(1.0 + s * n.x * n.x * a, s * c, -s * n.x); b = vec3(c, s + n.y * n.y * a, -n.y);
}
vec3 shade_pixel(ivec2 pixel) {
    vec2 f = vec2(pixel) + 0.5;
    float aspect = float(u_size.x) / float(u_size.y);
    vec3 rd = normalize(u_cam_forward + (2.0 * f.x / float(u_size.x) - 1.0) * u_tan_half_fov * aspect * u_cam_right
                        + (1.0 - 2.0 * f.y / float(u_size.y)) * u_tan_half_fov * u_cam_up);
    vec3 ro = u_cam_pos;
    float t = 1e30; int id = -1; vec3 n = vec3(0.0);
    trace(ro, rd, t, id, n);
    if (id < 0) return vec3(0.0);
    vec3 L = dot(n, rd) < 0.0 ? emission_of(id) : vec3(0.0);
    vec3 beta = vec3(1.0);
    for (int k = 0; k < BOUNCES; ++k) {
        vec3 p = ro + t * rd;
        if (dot(n, rd) > 0.0) n = -n;
        vec3 alb = albedo_of(id);
        vec4 u = rand4(pixel, uint(k));
#if RNG_CALLS > 1
        vec4 u2 = rand4(pixel, 32u + uint(k));
        vec4 u3 = rand4(pixel, 48u + uint(k));
        u.z = fract(u.z + u2.x); u.w = fract(u.w + u3.y);
#endif
        vec3 po = p + n * 1e-4;
        // NEE: a point on the light, a shadow ray
        vec3 y = LIGHT_CORNER + u.x * LIGHT_E1 + u.y * LIGHT_E2;
        vec3 d = y - po; float d2 = dot(d, d); vec3 wi = d * inversesqrt(d2);
        float cl = -dot(wi, LIGHT_N), cs = dot(n, wi);
        if (cl > 0.0 && cs > 0.0) {
            float ts = sqrt(d2) * 0.9999; int sid = -1; vec3 sn;
            trace(po, wi, ts, sid, sn);
            if (sid < 0) L += beta * alb / PI * LIGHT_RADIANCE * cs * cl * LIGHT_AREA / d2;
        }
        // BSDF ray: cosine-weighted
        vec3 tb, bb; basis(n, tb, bb);
        float phi = 2.0 * PI * u.z, st = sqrt(u.w), ct = sqrt(1.0 - u.w);
        rd = tb * (st * cos(phi)) + bb * (st * sin(phi)) + n * ct;
        beta *= alb;
        ro = po; t = 1e30; id = -1;
        trace(ro, rd, t, id, n);
        if (id < 0) break;
    }
    return L;
}
"""


def _f(x) -> str:
    return repr(float(np.float32(x)))


def _v(xs) -> str:
    return "vec3(" + ", ".join(_f(x) for x in xs[:3]) + ")"


def scene_glsl(scene: m.Scene, ssbo: bool) -> str:
    """The scene's objects, albedos, emissions and first quad light as GLSL (constants, or an SSBO loop)."""
    packed = pack_scene(scene, 0.0)
    objs = packed.objects[:packed.num_objects]
    quads = [l for l in packed.lights[:packed.num_lights] if l["info"][0] == LIGHT_QUAD]
    if not quads:
        raise SystemExit("probe_pathtrace_kernel: the lean kernel needs a quad light")
    lq = quads[0]
    e1, e2 = lq["b"][:3].astype(np.float64), lq["c"][:3].astype(np.float64)
    nl = np.cross(e1, e2)
    area = float(np.linalg.norm(nl))
    out = [f"const vec3 LIGHT_CORNER = {_v(lq['a'])};", f"const vec3 LIGHT_E1 = {_v(e1)};",
           f"const vec3 LIGHT_E2 = {_v(e2)};", f"const vec3 LIGHT_N = {_v(nl / area)};",
           f"const float LIGHT_AREA = {_f(area)};", f"const vec3 LIGHT_RADIANCE = {_v(lq['radiance'])};"]
    mats = packed.materials
    albedo = [mats[int(o["info"][1])]["albedo_roughness"][:3] for o in objs]
    emission = [mats[int(o["info"][1])]["emission_metallic"][:3] for o in objs]
    n = len(objs)
    if ssbo:
        out += ["struct Obj { vec4 a, b, c, n; ivec4 info; };",
                "layout(std430, binding = 0) readonly buffer Objs { Obj objs[]; };",
                "layout(std430, binding = 1) readonly buffer Mats { vec4 mat_albedo[64]; vec4 mat_emission[64]; };",
                "uniform int u_num_objects;",
                "void trace(vec3 ro, vec3 rd, inout float t, inout int id, inout vec3 n) {",
                "    for (int i = 0; i < u_num_objects; ++i) {",
                "        Obj o = objs[i];",
                "        if (o.info.x == 3) quad(ro, rd, o.a.xyz, o.b.xyz, o.c.xyz, o.n.xyz, vec3(o.a.w, o.b.w, o.c.w), i, t, id, n);",
                "        else if (o.info.x == 1) box(ro, rd, o.a.xyz, o.b.xyz, o.c.x, o.c.y, i, t, id, n);",
                "        else if (o.info.x == 0) sphere(ro, rd, o.a.xyz, o.a.w, i, t, id, n);",
                "    }", "}",
                "vec3 albedo_of(int id) { return mat_albedo[id].rgb; }",
                "vec3 emission_of(int id) { return mat_emission[id].rgb; }"]
        return "\n".join(out) + "\n"
    out.append("void trace(vec3 ro, vec3 rd, inout float t, inout int id, inout vec3 n) {")
    for i, o in enumerate(objs):
        shape = int(o["info"][0])
        if shape == SHAPE_IDS[m.Quad]:
            a, b, c = (o[k][:3].astype(np.float64) for k in ("a", "b", "c"))
            nr = np.cross(b, c)
            out.append(f"    quad(ro, rd, {_v(a)}, {_v(b)}, {_v(c)}, {_v(nr / np.linalg.norm(nr))}, "
                       f"{_v(nr / nr.dot(nr))}, {i}, t, id, n);")
        elif shape == SHAPE_IDS[m.Box]:
            ang = float(o["a"][3])
            out.append(f"    box(ro, rd, {_v(o['a'])}, {_v(o['b'])}, {_f(math.cos(ang))}, {_f(math.sin(ang))}, {i}, t, id, n);")
        elif shape == SHAPE_IDS[m.Sphere]:
            out.append(f"    sphere(ro, rd, {_v(o['a'])}, {_f(o['a'][3])}, {i}, t, id, n);")
        else:
            raise SystemExit(f"probe_pathtrace_kernel: object {i}: only quads, boxes and spheres")
    out.append("}")
    out.append(f"const vec3 ALBEDO[{n}] = vec3[](" + ", ".join(_v(a) for a in albedo) + ");")
    out.append(f"const vec3 EMISSION[{n}] = vec3[](" + ", ".join(_v(e) for e in emission) + ");")
    out += ["vec3 albedo_of(int id) { return ALBEDO[id]; }", "vec3 emission_of(int id) { return EMISSION[id]; }"]
    return "\n".join(out) + "\n"


def ssbo_data(scene: m.Scene) -> tuple[bytes, bytes, int]:
    packed = pack_scene(scene, 0.0)
    objs = packed.objects[:packed.num_objects]
    rows = np.zeros((len(objs), 4, 4), np.float32)
    info = np.zeros((len(objs), 4), np.int32)
    albedo = np.zeros((64, 4), np.float32)
    emission = np.zeros((64, 4), np.float32)
    for i, o in enumerate(objs):
        shape = int(o["info"][0])
        info[i, 0] = shape
        mat = packed.materials[int(o["info"][1])]
        albedo[i, :3] = mat["albedo_roughness"][:3]
        emission[i, :3] = mat["emission_metallic"][:3]
        if shape == SHAPE_IDS[m.Quad]:
            a, b, c = (o[k][:3].astype(np.float64) for k in ("a", "b", "c"))
            nr = np.cross(b, c)
            w = nr / nr.dot(nr)
            rows[i, 0] = (*a, w[0])
            rows[i, 1] = (*b, w[1])
            rows[i, 2] = (*c, w[2])
            rows[i, 3, :3] = nr / np.linalg.norm(nr)
        elif shape == SHAPE_IDS[m.Box]:
            rows[i, 0] = o["a"]
            rows[i, 1] = o["b"]
            rows[i, 2, :2] = (math.cos(o["a"][3]), math.sin(o["a"][3]))
        else:
            rows[i, 0] = o["a"]
    buf = b"".join(rows[i].tobytes() + info[i].tobytes() for i in range(len(objs)))
    return buf, albedo.tobytes() + emission.tobytes(), len(objs)


VARIANTS = ("lean", "lean3", "lean_compute", "lean_ssbo", "lean_rng3")


class LeanKernel:
    def __init__(self, ctx, scene, variant: str, size, bounces: int):
        self.ctx, self.size, self.variant = ctx, size, variant
        ssbo = variant == "lean_ssbo"
        outputs = 3 if variant == "lean3" else 1
        head = f"#version 430\n#define BOUNCES {bounces}\n#define RNG_CALLS {3 if variant == 'lean_rng3' else 1}\n"
        body = _COMMON + scene_glsl(scene, ssbo) + _SHADE
        self.textures = [ctx.texture(size, 4, dtype="f4") for _ in range(outputs)]
        t0 = time.perf_counter()
        if variant == "lean_compute":
            src = (head + "layout(local_size_x = 8, local_size_y = 8) in;\n"
                   "layout(rgba32f) uniform writeonly image2D img_out;\n" + body +
                   "void main() { ivec2 p = ivec2(gl_GlobalInvocationID.xy);"
                   " if (p.x >= u_size.x || p.y >= u_size.y) return;"
                   " imageStore(img_out, p, vec4(shade_pixel(p), 1.0)); }\n")
            self.prog = ctx.compute_shader(src)
        else:
            outs = "".join(f"layout(location = {i}) out vec4 out_{i};\n" for i in range(outputs))
            stores = "".join(f" out_{i} = vec4(c * {1.0 + i}, 1.0);" for i in range(outputs))
            src = head + outs + body + f"void main() {{ vec3 c = shade_pixel(ivec2(gl_FragCoord.xy));{stores} }}\n"
            self.prog = ctx.program(vertex_shader=_VS, fragment_shader=src)
            self.vao = ctx.vertex_array(self.prog, [])
            self.fbo = ctx.framebuffer(color_attachments=self.textures)
        self.buffers = []
        if ssbo:
            objs, mats, n = ssbo_data(scene)
            self.buffers = [ctx.buffer(objs), ctx.buffer(mats)]
            self.prog["u_num_objects"].value = n
        self.link_ms = (time.perf_counter() - t0) * 1e3
        view = make_view(scene.camera.at(0), *size)
        values = {"u_size": size, "u_cam_pos": view.position, "u_cam_right": view.right, "u_cam_up": view.up,
                  "u_cam_forward": view.forward, "u_tan_half_fov": view.tan_half_fov, "u_frame": 0}
        for k, v in values.items():
            if k in self.prog:
                self.prog[k].value = tuple(float(x) for x in v) if isinstance(v, np.ndarray) else v

    def run(self):
        for i, b in enumerate(self.buffers):
            b.bind_to_storage_buffer(i)
        if self.variant == "lean_compute":
            self.textures[0].bind_to_image(0, read=False, write=True)
            self.prog["img_out"].value = 0
            w, h = self.size
            self.prog.run((w + 7) // 8, (h + 7) // 8)
        else:
            self.fbo.use()
            self.ctx.viewport = (0, 0) + self.size
            self.vao.render(moderngl.TRIANGLES, vertices=3)

    def image(self) -> np.ndarray:
        return np.frombuffer(self.textures[0].read(), np.float32).reshape(self.size[1], self.size[0], 4)[..., :3]


def timed(ctx, fn) -> float:
    ctx.finish()
    t0 = time.perf_counter()
    fn()
    ctx.finish()
    return (time.perf_counter() - t0) * 1e3


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default=str(ROOT / "scenes" / "cornell.toml"))
    ap.add_argument("--size", type=image_size, default="1280x720")
    ap.add_argument("--bounces", type=int, default=4)
    ap.add_argument("--rounds", type=int, default=11)
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS)
    ap.add_argument("--no-mgl-gi", action="store_true", help="time the lean kernels only")
    args = ap.parse_args(argv)
    size = args.size
    scene = mgl_gi.load_scene(args.scene)
    ctx = create_context()
    kernels = {v: LeanKernel(ctx, scene, v, size, args.bounces) for v in args.variants}
    sides = {v: k.run for v, k in kernels.items()}
    renderer = None
    if not args.no_mgl_gi:
        renderer = mgl_gi.Renderer(scene, width=size[0], height=size[1], spp=1, bounces=args.bounces,
                                   denoise="none", aovs=(), ctx=ctx)
        renderer.pipeline.render_frame(0)
    for fn in sides.values():
        timed(ctx, fn)
    times = {v: [] for v in sides}
    if renderer is not None:
        times["mgl_gi pathtrace"] = []
    for r in range(args.rounds):
        for v, fn in sides.items():
            times[v].append(timed(ctx, fn))
        if renderer is not None:
            times["mgl_gi pathtrace"].append(renderer.pipeline.render_frame(0).passes["pathtrace"])
    images = {v: k.image() for v, k in kernels.items()}
    ref = images.get("lean")
    print(f"{context_info(ctx).get('GL_RENDERER', '?')}, {Path(args.scene).name}, {size[0]}x{size[1]}, "
          f"{args.bounces} bounces, medians of {args.rounds} rounds")
    print("| kernel | ms | M paths/s | link ms | mean (vs lean) |\n|---|---:|---:|---:|---:|")
    for v, ts in times.items():
        ms = statistics.median(ts)
        link = f"{kernels[v].link_ms:.0f}" if v in kernels else ""
        mean = ""
        if v in images and ref is not None:
            mean = f"{images[v].mean() / max(ref.mean(), 1e-30):.4f}"
        print(f"| {v} | {ms:.1f} | {size[0] * size[1] / ms / 1e3:.2f} | {link} | {mean} |")
    if renderer is not None:
        renderer.release()
    return 0


if __name__ == "__main__":
    sys.exit(main())

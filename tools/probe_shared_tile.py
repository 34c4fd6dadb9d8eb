#!/usr/bin/env python
"""Does a compute entry with a shared-memory tile beat the fragment entry's texelFetch per tap
on llvmpipe? (issue 13's probe for rnlm_spatial / rnlm_temporal.)

    PYTHONPATH=. python tools/probe_shared_tile.py [--size 1280x720] [--rounds 15]
        [--textures 4] [--taps 16] [--outputs 1] [--variants ...]

Each kernel reads --textures rgba16f inputs at --taps neighbour offsets (rnlm_spatial's sparse
window: the 3x3 ring and the 5x5's corners and edge centres, times a per-pixel step of 1, 2
or 3 pixels as rnlm_spatial's c_step; --step 1 fixes it at 1), does a few ALU ops per tap
(a weight exp(-dot) and a weighted sum: the same in every variant) and writes --outputs
rgba32f values. Variants:

  frag_fetch        fragment entry, texelFetch per tap, colour attachments (the passes today)
  comp_fetch:L        compute entry (local L x L), texelFetch per tap, imageStore
  frag_packed         fragment entry, two textures' texels as one rgba32ui (unpackHalf2x16)
  comp_shared:L:A     compute entry, the group's tile plus an A-pixel apron loaded once into
                      shared memory (vec4 per texel and texture), barrier(), taps read shared;
                      a tap beyond the apron is clamped into the tile (its value is wrong:
                      the timing is what this probe measures), so A = 2 is exact only with
                      --step 1 and A = 6 covers step 3
  comp_sharedh:L:A    as comp_shared with each texel packed to half floats (uvec2) in shared
  comp_load:L:A       the shared tile's loads and barrier only, taps read the centre from shared
                      (what the load phase costs by itself)
  comp_<mode>nb:L:A   any of the shared modes without the barrier (wrong results: what the
                      barrier costs on llvmpipe, where a group with a barrier runs its
                      invocations as coroutines)

Rounds interleave the variants (the machine's load hits all alike); medians in ms and the
ratio to frag_fetch. Timing: CPU time between two glFinish calls.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import moderngl  # noqa: E402
import numpy as np  # noqa: E402

from mgl_gi.options import image_size  # noqa: E402
from probe_writes import time_ms  # noqa: E402  (CPU ms of a kernel between two glFinish calls)
from mgl_gi.gl.context import context_info, create_context  # noqa: E402

_VS = """#version 430
void main() { vec2 p = vec2((gl_VertexID << 1) & 2, gl_VertexID & 2); gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0); }
"""
SPARSE16 = [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1),
            (-2, -2), (0, -2), (2, -2), (-2, 0), (2, 0), (-2, 2), (0, 2), (2, 2)]


def source(entry, mode, n_tex, taps, n_out, local, apron, fixed_step):
    decl = "".join(f"uniform sampler2D u_t{i};\n" for i in range(n_tex))
    if entry == "frag":
        decl += "".join(f"layout(location={i}) out vec4 out_{i};\n" for i in range(n_out))
    else:
        decl += "".join(f"layout(rgba32f) uniform writeonly image2D img_{i};\n" for i in range(n_out))
    lines = []
    step = "1" if fixed_step else "1 + int(texelFetch(u_t0, pixel, 0).w > 0.6) + int(texelFetch(u_t0, pixel, 0).w > 0.8)"
    if mode == "fetch":
        read = lambda i, q: f"texelFetch(u_t{i}, clamp({q}, ivec2(0), u_size - 1), 0)"  # noqa: E731
    elif mode == "packed":       # two textures' halves in one rgba32ui texel
        decl += "".join(f"uniform usampler2D u_p{i};\n" for i in range((n_tex + 1) // 2))
        decl += ("vec4 lo(uvec4 u) { return vec4(unpackHalf2x16(u.x), unpackHalf2x16(u.y)); }\n"
                 "vec4 hi(uvec4 u) { return vec4(unpackHalf2x16(u.z), unpackHalf2x16(u.w)); }\n")
        read = lambda i, q: (f"{'lo' if i % 2 == 0 else 'hi'}(texelFetch(u_p{i // 2}, "  # noqa: E731
                             f"clamp({q}, ivec2(0), u_size - 1), 0))")
    else:
        T = local + 2 * apron
        nobarrier = mode.endswith("nb")
        mode = mode[:-2] if nobarrier else mode
        packed = mode == "sharedh"
        typ = "uvec2" if packed else "vec4"
        decl += "".join(f"shared {typ} s_t{i}[{T * T}];\n" for i in range(n_tex))
        if packed:
            decl += ("vec4 unpk(uvec2 u) { return vec4(unpackHalf2x16(u.x), unpackHalf2x16(u.y)); }\n"
                     "uvec2 pk(vec4 v) { return uvec2(packHalf2x16(v.xy), packHalf2x16(v.zw)); }\n")
        # the local coordinates of a tap: pixel - origin + apron
        if mode == "load":
            read = lambda i, q: (f"unpk(s_t{i}[(lp.y + {apron}) * {T} + lp.x + {apron}])" if packed  # noqa: E731
                                 else f"s_t{i}[(lp.y + {apron}) * {T} + lp.x + {apron}]")
        else:
            def read(i, q):
                e = f"s_t{i}[idx]"
                return f"unpk({e})" if packed else e
        load = [f"    ivec2 origin = ivec2(gl_WorkGroupID.xy) * {local} - {apron};",
                f"    for (int k = int(gl_LocalInvocationIndex); k < {T * T}; k += {local * local}) {{",
                f"        ivec2 q = clamp(origin + ivec2(k % {T}, k / {T}), ivec2(0), u_size - 1);"]
        for i in range(n_tex):
            v = f"texelFetch(u_t{i}, q, 0)"
            load.append(f"        s_t{i}[k] = {'pk(' + v + ')' if packed else v};")
        load += ["    }", "" if nobarrier else "    barrier();", "    ivec2 lp = ivec2(gl_LocalInvocationID.xy);"]
        lines += load
    lines += ["    vec4 c0 = texelFetch(u_t0, pixel, 0), c1 = texelFetch(u_t1, pixel, 0);",
              f"    int st = {step};",
              "    vec4 sum = vec4(0.0); float wsum = 0.0;"]
    for (dx, dy) in SPARSE16[:taps]:
        lines.append("    {")
        lines.append(f"        ivec2 q = pixel + st * ivec2({dx}, {dy});")
        if mode in ("shared", "sharedh"):
            lines.append(f"        ivec2 lq = clamp(lp + st * ivec2({dx}, {dy}) + {apron}, ivec2(0), ivec2({T - 1}));")
            lines.append(f"        int idx = lq.y * {T} + lq.x;")
        vals = [read(i, "q") for i in range(n_tex)]
        for i, v in enumerate(vals):
            lines.append(f"        vec4 a{i} = {v};")
        lines.append("        float w = exp(-abs(dot(a0.xyz, c0.xyz)) - abs(a1.x - c1.x) * a1.y);")
        lines.append("        bool ok = q.x >= 0 && q.y >= 0 && q.x < u_size.x && q.y < u_size.y;")
        lines.append("        w = ok ? w : 0.0;")
        lines.append("        sum += w * (" + " + ".join(f"a{i}" for i in range(2, n_tex)) + ("" if n_tex > 2 else "a0") + ");")
        lines.append("        wsum += w;")
        lines.append("    }")
    lines.append("    vec4 r = sum / (1.0 + wsum);")
    body = "\n".join(lines)
    if entry == "frag":
        outs = "\n".join(f"    out_{i} = r + float({i});" for i in range(n_out))
        return (f"#version 430\nuniform ivec2 u_size;\n{decl}void main() {{\n    ivec2 pixel = ivec2(gl_FragCoord.xy);\n"
                f"{body}\n{outs}\n}}\n")
    outs = "\n".join(f"    if (inside) imageStore(img_{i}, pixel, r + float({i}));" for i in range(n_out))
    return (f"#version 430\nlayout(local_size_x={local}, local_size_y={local}) in;\nuniform ivec2 u_size;\n{decl}"
            f"void main() {{\n    ivec2 pixel = ivec2(gl_GlobalInvocationID.xy);\n"
            f"    bool inside = pixel.x < u_size.x && pixel.y < u_size.y;\n"
            + ("" if mode != "fetch" else "    if (!inside) return;\n")
            + f"{body}\n{outs}\n}}\n")


class Kernel:
    def __init__(self, ctx, name, size, inputs, n_out, src, entry, local):
        self.ctx, self.name, self.size, self.entry, self.local = ctx, name, size, entry, local
        self.outputs = [ctx.texture(size, 4, dtype="f4") for _ in range(n_out)]
        self.inputs, self.packed = inputs
        if entry == "frag":
            self.prog = ctx.program(vertex_shader=_VS, fragment_shader=src)
            self.vao = ctx.vertex_array(self.prog, [])
            self.fbo = ctx.framebuffer(color_attachments=self.outputs)
        else:
            self.prog = ctx.compute_shader(src)
        self.prog["u_size"].value = size

    def run(self):
        for i, t in enumerate(self.inputs):
            t.use(i)
            if f"u_t{i}" in self.prog:
                self.prog[f"u_t{i}"].value = i
        for i, t in enumerate(self.packed):
            t.use(len(self.inputs) + i)
            if f"u_p{i}" in self.prog:
                self.prog[f"u_p{i}"].value = len(self.inputs) + i
        if self.entry == "frag":
            self.fbo.use()
            self.ctx.viewport = (0, 0) + self.size
            self.vao.render(moderngl.TRIANGLES, vertices=3)
        else:
            for i, t in enumerate(self.outputs):
                t.bind_to_image(i, read=False, write=True)
                self.prog[f"img_{i}"].value = i
            w, h = self.size
            self.prog.run((w + self.local - 1) // self.local, (h + self.local - 1) // self.local)
        self.ctx.memory_barrier()

    def result(self):
        return np.frombuffer(self.outputs[0].read(), dtype=np.float32).reshape(self.size[1], self.size[0], 4)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=image_size, default="1280x720")
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--textures", type=int, default=4)
    ap.add_argument("--taps", type=int, default=16)
    ap.add_argument("--outputs", type=int, default=1)
    ap.add_argument("--step", type=int, default=0, help="1: every pixel's step is 1 (else 1..3 as the pass)")
    ap.add_argument("--variants", nargs="+",
                    default=["frag_fetch", "comp_fetch:8", "comp_shared:8:2", "comp_shared:8:6",
                             "comp_sharedh:8:6", "comp_shared:16:2", "comp_sharedh:16:6", "comp_load:8:6"])
    args = ap.parse_args(argv)
    size = args.size
    ctx = create_context()
    rng = np.random.default_rng(1)
    inputs, halves = [], []
    for i in range(args.textures):
        data = rng.random((size[1], size[0], 4), dtype=np.float32).astype(np.float16)
        inputs.append(ctx.texture(size, 4, data=data.tobytes(), dtype="f2"))
        halves.append(data)
    packed = []
    for i in range(0, len(halves), 2):
        pair = np.concatenate([halves[i], halves[i + 1] if i + 1 < len(halves) else halves[i]], axis=2)
        packed.append(ctx.texture(size, 4, data=pair.view(np.uint32).tobytes(), dtype="u4"))
    inputs = (inputs, packed)
    kernels = []
    for v in args.variants:
        parts = v.split(":")
        entry, mode = parts[0].split("_", 1)
        local = int(parts[1]) if len(parts) > 1 else 8
        apron = int(parts[2]) if len(parts) > 2 else 0
        src = source(entry, mode, args.textures, args.taps, args.outputs, local, apron, args.step == 1)
        kernels.append(Kernel(ctx, v, size, inputs, args.outputs, src, entry, local))
    for k in kernels:
        time_ms(ctx, k)
    ref = kernels[0].result()
    times = {k.name: [] for k in kernels}
    for _ in range(args.rounds):
        for k in kernels:
            times[k.name].append(time_ms(ctx, k))
    med = {n: statistics.median(t) for n, t in times.items()}
    base = med[kernels[0].name]
    print(f"{context_info(ctx).get('GL_RENDERER', '?')}, {size[0]}x{size[1]}, {args.textures} rgba16f inputs, "
          f"{args.taps} taps, {args.outputs} outputs, step {'1' if args.step == 1 else '1..3'}, medians of {args.rounds}")
    print("| variant | ms | / first | max |diff| to first |\n|---|---:|---:|---:|")
    for k in kernels:
        diff = float(np.max(np.abs(k.result() - ref)))
        print(f"| {k.name} | {med[k.name]:.1f} | {med[k.name] / base:.2f} | {diff:.2g} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

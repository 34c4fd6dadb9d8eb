#!/usr/bin/env python
"""What a read costs per way of reading, and which control flow skips work, on llvmpipe (issue 13).

    PYTHONPATH=. python tools/probe_reads_and_skips.py [--size 1280x720] [--rounds 9] [--json PATH]

Reads: full-screen fragment kernels that each read 16 uvec4 values a pixel at the neighbour
offsets of a 5x5 window (the spatial filters' taps) and sum them:
  none            no read (the offsets' arithmetic alone)
  texel_fetch     texelFetch of an rgba32ui texture, the coordinate clamped to the screen (the
                  filters' way)
  texel_fetch_raw texelFetch without the clamp
  storage_buffer  the same values from a std430 storage buffer (uvec4[]) at the pixel's index:
                  what `objects[id]` was in the passes before the scene tables' object_velocity
Skips: the same straight-line work (64 rounds of exp and sin, no loop) behind each kind of
control flow, with the condition true on half of the screen (its left half, so whole SIMD
vectors agree) unless said:
  work            the work on every pixel
  if_uniform_off  `if (u_flag != 0)` around it, u_flag = 0 (no pixel needs it)
  if_half         `if (left half)` around it
  return_half     an early `return` on the left half before it
  discard_half    `discard` on the left half before it
  discard_all     `discard` on every pixel before it
  vote_half       `if (anyInvocationARB(right half))` around it (GL_ARB_shader_group_vote)
  loop_half       the work as the body of a loop of 1 iteration on the right half, 0 on the left
  loop64_half     the work split over a loop of 64 iterations on the right half, 0 on the left
Measured on Mesa 22.3's llvmpipe (issue 13's stop 23): a storage-buffer read ~10x a texelFetch,
and of the skips only the loops end early (after one pass of the body with every lane masked:
loop_half pays the body everywhere, loop64_half one sixty-fourth of it on the left half).
Rounds interleave the kernels (the machine's load hits all alike); medians in ms. Timing: CPU
time between two glFinish calls (tools/probe_writes.py's interleaved_medians).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import moderngl  # noqa: E402
import numpy as np  # noqa: E402

from mgl_gi.gl.context import context_info, create_context  # noqa: E402
from mgl_gi.options import image_size  # noqa: E402
from probe_writes import interleaved_medians  # noqa: E402  (warm-up, interleaved rounds, medians)

_VS = """#version 430
void main() { vec2 p = vec2((gl_VertexID << 1) & 2, gl_VertexID & 2); gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0); }
"""
_HEAD = """#version 430
#extension GL_ARB_shader_group_vote : require
uniform ivec2 u_size;
uniform int u_flag;
uniform usampler2D u_texture;
layout(std430, binding = 0) readonly buffer Values { uvec4 values[]; };
layout(location = 0) out vec4 o;
"""
TAPS = [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1),
        (-2, -2), (0, -2), (2, -2), (-2, 0), (2, 0), (-2, 2), (0, 2), (2, 2)]
READS = ("none", "texel_fetch", "texel_fetch_raw", "storage_buffer")
SKIPS = ("work", "if_uniform_off", "if_half", "return_half", "discard_half", "discard_all", "vote_half",
         "loop_half", "loop64_half")
_ROUND = "    a = exp(-a * b) + sin(a); b = b * 0.99 + a;\n"


def read_source(kind: str) -> str:
    lines = ["void main() {", "    ivec2 p = ivec2(gl_FragCoord.xy);", "    uvec4 acc = uvec4(0u);"]
    for dx, dy in TAPS:
        q = f"p + ivec2({dx}, {dy})"
        clamped = f"clamp({q}, ivec2(0), u_size - 1)"
        lines.append({
            "none": f"    acc += uvec4(({q}).xyxy);",
            "texel_fetch": f"    acc += texelFetch(u_texture, {clamped}, 0);",
            "texel_fetch_raw": f"    acc += texelFetch(u_texture, {q}, 0);",
            "storage_buffer": f"    {{ ivec2 q = {clamped}; acc += values[q.y * u_size.x + q.x]; }}",
        }[kind])
    lines += ["    o = vec4(acc);", "}"]
    return _HEAD + "\n".join(lines) + "\n"


def skip_source(kind: str) -> str:
    work = _ROUND * 64
    left = "p.x < u_size.x / 2"
    start = ["void main() {", "    ivec2 p = ivec2(gl_FragCoord.xy);",
             "    float a = float(p.x) * 1e-3, b = float(p.y) * 1e-3;"]
    body = {
        "work": work,
        "if_uniform_off": f"    if (u_flag != 0) {{\n{work}    }}\n",
        "if_half": f"    if (!({left})) {{\n{work}    }}\n",
        "return_half": f"    if ({left}) {{ o = vec4(0.0); return; }}\n{work}",
        "discard_half": f"    if ({left}) discard;\n{work}",
        "discard_all": f"    if (u_flag == 0) discard;\n{work}",
        "vote_half": f"    if (anyInvocationARB(!({left}))) {{\n{work}    }}\n",
        "loop_half": f"    for (int k = 0; k < ({left} ? 0 : 1); ++k) {{\n{work}    }}\n",
        "loop64_half": f"    for (int k = 0; k < ({left} ? 0 : 64); ++k) {{\n{_ROUND}    }}\n",
    }[kind]
    return _HEAD + "\n".join(start) + "\n" + body + "    o = vec4(a, b, 0.0, 1.0);\n}\n"


class Kernel:
    def __init__(self, ctx, source: str, size, texture, storage):
        self.ctx, self.texture, self.storage = ctx, texture, storage
        self.prog = ctx.program(vertex_shader=_VS, fragment_shader=source)
        for name, value in (("u_size", tuple(size)), ("u_flag", 0), ("u_texture", 0)):
            if name in self.prog:
                self.prog[name] = value
        self.vao = ctx.vertex_array(self.prog, [])
        self.out = ctx.texture(tuple(size), 4, dtype="f4")
        self.fbo = ctx.framebuffer(color_attachments=[self.out])

    def run(self) -> None:
        self.fbo.use()
        self.texture.use(0)
        self.storage.bind_to_storage_buffer(0)
        self.vao.render(moderngl.TRIANGLES, vertices=3)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=image_size, default="1280x720")
    ap.add_argument("--rounds", type=int, default=9)
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    w, h = args.size
    ctx = create_context()
    data = np.random.default_rng(0).integers(0, 2 ** 20, size=(h, w, 4), dtype=np.uint32)
    texture = ctx.texture((w, h), 4, data.tobytes(), dtype="u4")
    texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
    storage = ctx.buffer(data.tobytes())
    kernels = {("read", k): Kernel(ctx, read_source(k), args.size, texture, storage) for k in READS}
    kernels.update({("skip", k): Kernel(ctx, skip_source(k), args.size, texture, storage) for k in SKIPS})
    med = interleaved_medians(ctx, kernels, args.rounds)
    print(f"{context_info(ctx).get('GL_RENDERER', '?')}, {w}x{h}, medians of {args.rounds} rounds")
    for group, base in (("read", "texel_fetch"), ("skip", "work")):
        print(f"\n| {group} | ms | / {base} |\n|---|---:|---:|")
        for (g, kind), ms in med.items():
            if g == group:
                print(f"| {kind} | {ms:.2f} | {ms / med[(group, base)]:.2f} |")
    if args.json:
        Path(args.json).write_text(json.dumps([{"group": g, "kernel": k, "ms": v} for (g, k), v in med.items()],
                                              indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python
"""How much a full-screen pass pays for its outputs, per way of writing them (issue 10's probe).

    PYTHONPATH=. python tools/probe_writes.py [--size 1280x720] [--outputs 1 4 8] [--rounds 21]
        [--format rgba32f rgba16f] [--local-size 8 16] [--json PATH]

Each kernel computes the same cheap value per pixel (a hash of the pixel, a few ALU ops)
and writes it to N textures of one format:
  compute_image    a compute shader, imageStore to N images (local size --local-size)
  fragment_image   a full-screen triangle, imageStore to N images (the fragment entry today)
  fragment_mrt     a full-screen triangle, N `layout(location=i) out` colour attachments
and `fetch1` adds one texelFetch of an rgba32f input to the MRT kernel (what a read costs).
The variants render in turn, round after round (the machine's load hits all alike), and
the medians over --rounds rounds are printed in ms with their ratio to fragment_mrt.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import moderngl  # noqa: E402

from mgl_gi.gl.context import context_info, create_context  # noqa: E402
from mgl_gi.options import image_size  # noqa: E402

_VS = """#version 430
void main() { vec2 p = vec2((gl_VertexID << 1) & 2, gl_VertexID & 2); gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0); }
"""
_BODY = """
uniform ivec2 u_size;
vec4 value(ivec2 p, int i) {
    uint h = uint(p.x) * 1973u + uint(p.y) * 9277u + uint(i) * 26699u;
    h = (h ^ (h >> 13)) * 0x5bd1e995u;
    return vec4(float(h & 255u), float((h >> 8) & 255u), float((h >> 16) & 255u), 1.0) / 255.0;
}
"""


def _sources(kind: str, n: int, fmt: str, local: int, fetch: bool) -> tuple[str, str | None]:
    decl_img = "".join(f"layout({fmt}) uniform writeonly image2D img_{i};\n" for i in range(n))
    fetch_decl = "uniform sampler2D u_in;\n" if fetch else ""
    extra = " + texelFetch(u_in, p, 0)" if fetch else ""
    if kind == "compute_image":
        body = "".join(f"    imageStore(img_{i}, p, value(p, {i}){extra});\n" for i in range(n))
        src = (f"#version 430\nlayout(local_size_x={local}, local_size_y={local}) in;\n{decl_img}{fetch_decl}{_BODY}"
               f"void main() {{\n    ivec2 p = ivec2(gl_GlobalInvocationID.xy);\n"
               f"    if (p.x >= u_size.x || p.y >= u_size.y) return;\n{body}}}\n")
        return src, None
    if kind == "fragment_image":
        body = "".join(f"    imageStore(img_{i}, p, value(p, {i}){extra});\n" for i in range(n))
        return (f"#version 430\n{decl_img}{fetch_decl}{_BODY}void main() {{\n"
                f"    ivec2 p = ivec2(gl_FragCoord.xy);\n{body}}}\n"), _VS
    outs = "".join(f"layout(location={i}) out vec4 out_{i};\n" for i in range(n))
    body = "".join(f"    out_{i} = value(p, {i}){extra};\n" for i in range(n))
    return (f"#version 430\n{outs}{fetch_decl}{_BODY}void main() {{\n"
            f"    ivec2 p = ivec2(gl_FragCoord.xy);\n{body}}}\n"), _VS


class Kernel:
    def __init__(self, ctx, kind, n, fmt, size, local=8, fetch=False):
        self.ctx, self.kind, self.size, self.local = ctx, kind, size, local
        dtype = {"rgba32f": "f4", "rgba16f": "f2", "rgba8": "f1"}[fmt]
        self.textures = [ctx.texture(size, 4, dtype=dtype) for _ in range(n)]
        fs, vs = _sources(kind, n, fmt, local, fetch)
        if vs is None:
            self.prog = ctx.compute_shader(fs)
        else:
            self.prog = ctx.program(vertex_shader=vs, fragment_shader=fs)
            self.vao = ctx.vertex_array(self.prog, [])
            if kind == "fragment_mrt":
                self.fbo = ctx.framebuffer(color_attachments=self.textures)
            else:
                self.fbo = ctx.framebuffer(color_attachments=[ctx.renderbuffer(size, 1, dtype="f1")])
        if "u_size" in self.prog:
            self.prog["u_size"].value = size
        self.fetch = ctx.texture(size, 4, dtype="f4") if fetch else None

    def run(self):
        if self.fetch is not None:
            self.fetch.use(0)
            self.prog["u_in"].value = 0
        if self.kind == "compute_image":
            for i, t in enumerate(self.textures):
                t.bind_to_image(i, read=False, write=True)
                self.prog[f"img_{i}"].value = i
            w, h = self.size
            self.prog.run((w + self.local - 1) // self.local, (h + self.local - 1) // self.local)
        else:
            if self.kind == "fragment_image":
                for i, t in enumerate(self.textures):
                    t.bind_to_image(i, read=False, write=True)
                    self.prog[f"img_{i}"].value = i
            self.fbo.use()
            self.ctx.viewport = (0, 0) + self.size
            self.vao.render(moderngl.TRIANGLES, vertices=3)
        self.ctx.memory_barrier()


def time_ms(ctx, k: Kernel) -> float:
    ctx.finish()
    t0 = time.perf_counter()
    k.run()
    ctx.finish()
    return (time.perf_counter() - t0) * 1e3


def interleaved_medians(ctx, kernels: dict, rounds: int) -> dict:
    """The median ms of each kernel (anything with run()) over `rounds` rounds, the kernels in turn
    within a round (the machine's load hits all alike), after one untimed run each (first-use
    compilation)."""
    for k in kernels.values():
        time_ms(ctx, k)
    times = {key: [] for key in kernels}
    for _ in range(rounds):
        for key, k in kernels.items():
            times[key].append(time_ms(ctx, k))
    return {key: statistics.median(v) for key, v in times.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=image_size, default="1280x720")
    ap.add_argument("--outputs", type=int, nargs="+", default=[1, 4, 8])
    ap.add_argument("--format", nargs="+", default=["rgba32f", "rgba16f"])
    ap.add_argument("--local-size", type=int, nargs="+", default=[8])
    ap.add_argument("--rounds", type=int, default=21)
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    size = args.size
    ctx = create_context()
    kernels = {}
    for fmt in args.format:
        for n in args.outputs:
            for local in args.local_size:
                kernels[(fmt, n, f"compute_image(local {local})")] = Kernel(ctx, "compute_image", n, fmt, size, local)
            kernels[(fmt, n, "fragment_image")] = Kernel(ctx, "fragment_image", n, fmt, size)
            kernels[(fmt, n, "fragment_mrt")] = Kernel(ctx, "fragment_mrt", n, fmt, size)
    kernels[("rgba32f", 1, "fragment_mrt+fetch1")] = Kernel(ctx, "fragment_mrt", 1, "rgba32f", size, fetch=True)
    med = interleaved_medians(ctx, kernels, args.rounds)
    print(f"{context_info(ctx).get('GL_RENDERER', '?')}, {size[0]}x{size[1]}, medians of {args.rounds} rounds, "
          f"GL_MAX_DRAW_BUFFERS {ctx.info.get('GL_MAX_DRAW_BUFFERS')}")
    print("| format | outputs | kernel | ms | / fragment_mrt |\n|---|---:|---|---:|---:|")
    for (fmt, n, kind), ms in med.items():
        base = med.get((fmt, n, "fragment_mrt"))
        print(f"| {fmt} | {n} | {kind} | {ms:.2f} | {ms / base:.2f} |" if base else f"| {fmt} | {n} | {kind} | {ms:.2f} | |")
    if args.json:
        Path(args.json).write_text(json.dumps([{"format": f, "outputs": n, "kernel": k, "ms": v}
                                               for (f, n, k), v in med.items()], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

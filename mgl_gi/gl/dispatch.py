"""Running a per-pixel GLSL stage: program cache, kajiya-style binding, compute or fragment.

A stage shader defines `void shade(ivec2 pixel)` and ends with
`#include "lib/entry.glsl"`, which wraps it in a compute `main` or a fragment
`main` (a full-screen triangle whose fragments write through imageStore).
Which of the two runs is decided here and nowhere else (`default_entry`): the
fragment entry on software renderers, where `tools/bench_bounces.py --entries`
measured it faster than compute on llvmpipe (its fragment path runs whole tiles
per thread; the tool prints the ratio per pass), and compute on GPUs, where compute
is usually the faster and needs no framebuffer. MGL_GI_ENTRY=compute|fragment overrides it.

    stage.call().read(gbuffer, "position", "normal").write(out, "diffuse") \
         .uniforms(frame=3).dispatch(width, height)

reads bind `sampler2D u_<name>`, writes bind `image2D img_<name>`. A stage's
`samplers`, `images` and `image_formats` (its active texture uniforms and their layout
formats) are what mgl_gi/graph.py checks a pass's bindings against.
"""
from __future__ import annotations

import os
import re

import moderngl

from ..errors import ShaderError
from .preprocess import preprocess

ENTRY_COMPUTE, ENTRY_FRAGMENT = "compute", "fragment"
LOCAL_SIZE = 8

# GL types of the texture uniforms a stage binds: 2D samplers (float, int, uint) and images.
_SAMPLER_TYPES = {0x8B5E, 0x8DCA, 0x8DD2}
_IMAGE_TYPES = {0x904D, 0x9058, 0x9063}
_IMAGE_DECL = re.compile(r"layout\s*\(\s*(\w+)\s*\)\s*uniform\s+(?:\w+\s+)*image2D\s+(\w+)\s*;")
_DEFINE = re.compile(r"^\s*#\s*define\s+(\w+)\s+(\w+)\s*$", re.M)


def image_formats(source: str, defines: dict) -> dict[str, str]:
    """{image uniform: its layout format} as declared in a preprocessed source, macros
    (RADIANCE_FORMAT) resolved from `defines` or the source's own #defines."""
    macros = {k: str(v) for k, v in _DEFINE.findall(source)}
    macros.update({k: str(v) for k, v in defines.items()})
    return {name: macros.get(fmt, fmt) for fmt, name in _IMAGE_DECL.findall(source)}

_FULLSCREEN_VS = """#version 430
void main() {
    vec2 p = vec2((gl_VertexID << 1) & 2, gl_VertexID & 2);
    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}
"""


def default_entry(ctx) -> str:
    """fragment on llvmpipe and other software renderers, compute on GPUs, unless MGL_GI_ENTRY says."""
    from .context import is_software_renderer
    chosen = os.environ.get("MGL_GI_ENTRY")
    if chosen:
        if chosen not in (ENTRY_COMPUTE, ENTRY_FRAGMENT):
            from ..errors import MglGiError
            raise MglGiError(f"MGL_GI_ENTRY must be '{ENTRY_COMPUTE}' or '{ENTRY_FRAGMENT}', found '{chosen}'")
        return chosen
    return ENTRY_FRAGMENT if is_software_renderer(ctx) else ENTRY_COMPUTE


class StageProgram:
    """One compiled stage shader (one GLSL file with one set of #defines)."""

    def __init__(self, ctx, stage_file: str, defines: dict, entry: str):
        self.ctx, self.stage_file, self.entry = ctx, stage_file, entry
        defines = dict(defines)
        defines["ENTRY_COMPUTE" if entry == ENTRY_COMPUTE else "ENTRY_FRAGMENT"] = 1
        defines["LOCAL_SIZE"] = LOCAL_SIZE
        self.source, self.source_map = preprocess(stage_file, defines)
        try:
            if entry == ENTRY_COMPUTE:
                self.program = ctx.compute_shader(self.source)
            else:
                self.program = ctx.program(vertex_shader=_FULLSCREEN_VS, fragment_shader=self.source)
                self.vao = ctx.vertex_array(self.program, [])
        except moderngl.Error as e:
            raise ShaderError(f"{stage_file}: GLSL compile/link failed:\n{self.source_map.explain(str(e))}") from None
        self._members = set(self.program)
        types = {n: getattr(self.program[n], "gl_type", None) for n in self._members}
        self.samplers = frozenset(n for n, t in types.items() if t in _SAMPLER_TYPES)   # active ones only
        self.images = frozenset(n for n, t in types.items() if t in _IMAGE_TYPES)
        self.image_formats = image_formats(self.source, defines)

    def call(self) -> "Dispatch":
        return Dispatch(self)

    def release(self) -> None:
        """Frees the GL program (and the fragment entry's vertex array)."""
        vao = getattr(self, "vao", None)
        if vao is not None:
            vao.release()
        self.program.release()


class Dispatch:
    """Binds named textures and uniforms for one run of a stage, then runs it over the image."""

    def __init__(self, stage: StageProgram):
        self.stage = stage
        self._texture_unit = 0
        self._image_unit = 0
        self.bound: set[str] = set()      # the texture uniforms bound so far

    def active(self, uniform: str) -> bool:
        """Whether the compiled program uses this uniform (one compiled out by #ifdef is not)."""
        return uniform in self.stage._members

    def _set(self, name, value):
        if name in self.stage._members:   # uniforms compiled out by #ifdef are skipped
            self.stage.program[name].value = value

    def read(self, buffers, *names) -> "Dispatch":
        """Binds each named buffer as `sampler2D u_<name>`."""
        for name in names:
            if f"u_{name}" not in self.stage._members:
                continue
            self.read_as(f"u_{name}", buffers[name])
        return self

    def read_as(self, uniform: str, texture) -> "Dispatch":
        """Binds a texture to an explicitly named sampler (e.g. a history buffer)."""
        if uniform in self.stage._members:
            texture.use(location=self._texture_unit)
            self._set(uniform, self._texture_unit)
            self._texture_unit += 1
            self.bound.add(uniform)
        return self

    def write(self, buffers, *names) -> "Dispatch":
        """Binds each named buffer as `image2D img_<name>` (read-write image unit)."""
        for name in names:
            self.write_as(f"img_{name}", buffers[name])
        return self

    def write_as(self, uniform: str, texture) -> "Dispatch":
        if uniform in self.stage._members:
            texture.bind_to_image(self._image_unit, read=True, write=True)
            self._set(uniform, self._image_unit)
            self._image_unit += 1
            self.bound.add(uniform)
        return self

    def storage(self, binding: int, buffer) -> "Dispatch":
        buffer.bind_to_storage_buffer(binding)
        return self

    def uniforms(self, **values) -> "Dispatch":
        for k, v in values.items():
            self._set(k, v)
        return self

    def dispatch(self, width: int, height: int):
        self._set("u_size", (width, height))
        ctx, st = self.stage.ctx, self.stage
        if st.entry == ENTRY_COMPUTE:
            st.program.run((width + LOCAL_SIZE - 1) // LOCAL_SIZE, (height + LOCAL_SIZE - 1) // LOCAL_SIZE, 1)
        else:
            fbo = _empty_framebuffer(ctx, width, height)
            fbo.use()
            ctx.viewport = (0, 0, width, height)
            st.vao.render(mode=moderngl.TRIANGLES, vertices=3)
        # Every later stage reads what this one wrote through images.
        ctx.memory_barrier()


def _empty_framebuffer(ctx, width, height):
    """A framebuffer of the image's size for the fragment entry (its colour is never written).
    Cached on the context itself, so a released context's framebuffers go with it."""
    fbos = getattr(ctx, "_mgl_gi_fbos", None)
    if fbos is None:
        fbos = ctx._mgl_gi_fbos = {}
    if (width, height) not in fbos:
        rb = ctx.renderbuffer((width, height), components=1, dtype="f1")
        fbos[(width, height)] = ctx.framebuffer(color_attachments=[rb])
    return fbos[(width, height)]


class ShaderCache:
    """Compiles each (stage file, defines, entry) once per context."""

    def __init__(self, ctx, entry: str | None = None):
        self.ctx = ctx
        self.entry = entry or default_entry(ctx)
        self._programs: dict = {}

    def get(self, stage_file: str, defines: dict | None = None) -> StageProgram:
        key = (stage_file, tuple(sorted((defines or {}).items())))
        if key not in self._programs:
            self._programs[key] = StageProgram(self.ctx, stage_file, defines or {}, self.entry)
        return self._programs[key]

    def release(self) -> None:
        """Frees every compiled program (a context shared by many pipelines would keep them all)."""
        for program in self._programs.values():
            program.release()
        self._programs.clear()

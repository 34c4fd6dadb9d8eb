"""Running a per-pixel GLSL stage: program cache, kajiya-style binding, compute or fragment.

A stage shader defines `void shade(ivec2 pixel)` and ends with
`#include "lib/entry.glsl"`, which wraps it in a compute `main` or a fragment
`main` (a full-screen triangle).
Outputs: a buffer declared `OUTPUT(format, name)` (glsl/lib/outputs.glsl) and written with
`STORE(name, pixel, value)` is an image (`img_<name>`, imageStore) on the compute entry and
a colour attachment of the draw's framebuffer on the fragment entry (locations in the
order of the active declarations; the framebuffer of a set of textures is made once and
cached); `write` binds either the same way. A plain `image2D img_<name>` stays an image on
both entries (scatter, read-modify-write, a store on some paths only).
Which of the two runs is decided here and nowhere else (`default_entry`): the
fragment entry on software renderers, where `tools/bench_bounces.py --entries`
measured it faster than compute on llvmpipe (its fragment path runs whole tiles
per thread; the tool prints the ratio per pass), and compute on GPUs, where compute
is usually the faster and needs no framebuffer. MGL_GI_ENTRY=compute|fragment overrides it.

    stage.call().read_as("u_normal", normal).write_as("img_diffuse", diffuse) \
         .uniforms(frame=3).dispatch(width, height)

reads bind `sampler2D u_<name>`, writes bind `image2D img_<name>` or the output `<name>`
(passes go through mgl_gi/graph.py's PassCall, which binds by buffer name).
A stage's `samplers`, `images`, `attachments` and `image_formats` (its active texture
uniforms, its fragment outputs as `img_<name>`, and their formats) are what
mgl_gi/graph.py checks a pass's bindings against.
"""
from __future__ import annotations

import os
import re

import moderngl

from ..errors import MglGiError, ShaderError
from .preprocess import active_lines, preprocess

ENTRY_COMPUTE, ENTRY_FRAGMENT = "compute", "fragment"
# The compute entry's workgroup is LOCAL_SIZE x LOCAL_SIZE; MGL_GI_LOCAL_SIZE overrides it (read
# once, at import: tools/bench_llvmpipe.py measures 4, 8 and 16 on llvmpipe).
LOCAL_SIZE = int(os.environ.get("MGL_GI_LOCAL_SIZE", "8"))

# GL types of the texture uniforms a stage binds: 2D samplers (float, int, uint) and images.
_SAMPLER_TYPES = {0x8B5E, 0x8DCA, 0x8DD2}
_IMAGE_TYPES = {0x904D, 0x9058, 0x9063}
_IMAGE_DECL = re.compile(r"layout\s*\(\s*(\w+)\s*\)\s*uniform\s+(?:\w+\s+)*[iu]?image2D\s+(\w+)\s*;")
_OUTPUT_DECL = re.compile(r"^\s*OUTPUT(?:_UINT)?\s*\(\s*(\w+)\s*,\s*(\w+)\s*\)", re.M)
# OUTPUT_UINT goes with an unsigned integer format and OUTPUT with any other (an OUTPUT of an
# rgba32ui buffer would write a vec4 into an integer attachment: undefined values)
_OUTPUT_KIND = re.compile(r"^\s*OUTPUT(_UINT)?\s*\(\s*(\w+)\s*,\s*(\w+)\s*\)", re.M)
_DEFINE = re.compile(r"^\s*#\s*define\s+(\w+)\s+(\w+)\s*$", re.M)
MAX_ATTACHMENTS = 8        # GL_MAX_DRAW_BUFFERS on llvmpipe (and the GL 4.3 minimum)


def image_formats(source: str, defines: dict) -> dict[str, str]:
    """{image uniform: its layout format} as declared in a preprocessed source (an
    `OUTPUT(format, name)` counts as `img_<name>`), macros (RADIANCE_FORMAT) resolved from
    `defines` or the source's own #defines."""
    macros = {k: str(v) for k, v in _DEFINE.findall(source)}
    macros.update({k: str(v) for k, v in defines.items()})
    out = {name: macros.get(fmt, fmt) for fmt, name in _IMAGE_DECL.findall(source)}
    out.update({f"img_{name}": macros.get(fmt, fmt) for fmt, name in _OUTPUT_DECL.findall(source)})
    return out


def image_units(source: str, outputs: bool = True) -> dict[str, int]:
    """{image uniform: its image unit}: every image the driver compiles in this source (a plain
    `image2D`, and with `outputs` an `OUTPUT(format, name)`'s `img_<name>`, the compute entry's
    images), numbered in declaration order (conditional directives evaluated)."""
    units: dict[str, int] = {}
    for line in active_lines(source):
        m = _OUTPUT_DECL.match(line)
        if m and not outputs:
            continue
        name = f"img_{m.group(2)}" if m else next((n for _, n in _IMAGE_DECL.findall(line)), None)
        if name is not None and name not in units:
            units[name] = len(units)
    return units


def with_image_units(source: str) -> tuple[str, dict[str, int]]:
    """The compute entry's source with each OUTPUT's unit defined (`#define IMG_UNIT_<name> k`
    after the #version line: lib/outputs.glsl declares it `layout(format, binding = k)`), and
    the units (`image_units`). An OUTPUT's unit is its declaration's, not a uniform's value:
    moderngl 5.13 does not set a uimage2D uniform (it stays 0, so an OUTPUT_UINT after another
    output stored into that one's texture). The #line directives keep the driver's line numbers."""
    units = image_units(source)
    outputs = [f"#define IMG_UNIT_{m.group(2)} {units[f'img_{m.group(2)}']}"
               for line in active_lines(source) if (m := _OUTPUT_DECL.match(line))]
    version, _, rest = source.partition("\n")
    return "\n".join([version, *outputs, rest]), units


def declared_outputs(source: str) -> list[str]:
    """The buffer names of the `OUTPUT(format, name)` declarations the driver compiles in
    this source (conditional directives evaluated), in declaration order."""
    text = "\n".join(active_lines(source))
    for uint, fmt, name in _OUTPUT_KIND.findall(text):
        if bool(uint) != fmt.endswith("ui"):
            raise ShaderError(f"OUTPUT{uint}({fmt}, {name}): an unsigned integer format takes OUTPUT_UINT, "
                              f"any other OUTPUT")
    names = [name for _, name in _OUTPUT_DECL.findall(text)]
    if len(set(names)) != len(names):
        raise ShaderError(f"an OUTPUT is declared twice: {', '.join(sorted(n for n in set(names) if names.count(n) > 1))}")
    return names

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
            raise MglGiError(f"MGL_GI_ENTRY must be '{ENTRY_COMPUTE}' or '{ENTRY_FRAGMENT}', found '{chosen}'")
        return chosen
    return ENTRY_FRAGMENT if is_software_renderer(ctx) else ENTRY_COMPUTE


class StageProgram:
    """One compiled stage shader (one GLSL file with one set of #defines)."""

    def __init__(self, ctx, stage_file: str, defines: dict, entry: str, files: dict | None = None,
                 source=None):
        self.ctx, self.stage_file, self.entry = ctx, stage_file, entry
        defines = dict(defines)
        defines["ENTRY_COMPUTE" if entry == ENTRY_COMPUTE else "ENTRY_FRAGMENT"] = 1
        defines["LOCAL_SIZE"] = LOCAL_SIZE
        self.source, self.source_map = source or preprocess(stage_file, defines, files=files)
        # The fragment entry's colour attachments: `img_<name>` -> location, as declared.
        outputs = declared_outputs(self.source) if entry == ENTRY_FRAGMENT else []
        if len(outputs) > MAX_ATTACHMENTS:
            raise ShaderError(f"{stage_file}: {len(outputs)} OUTPUTs, but a draw has at most {MAX_ATTACHMENTS} "
                              f"colour attachments: split the stage or pack its outputs")
        self.attachment_location = {f"img_{n}": i for i, n in enumerate(outputs)}
        self.attachments = frozenset(self.attachment_location)
        # Image units by declaration (with_image_units); on the compute entry OUTPUTs are bound
        # by their layout, a plain image2D (either entry) by its uniform's value (a float
        # image's is set right).
        self.image_unit: dict[str, int] = image_units(self.source, outputs=False)
        self._unit_in_layout: frozenset = frozenset()
        if entry == ENTRY_COMPUTE:
            self.source, self.image_unit = with_image_units(self.source)
            self._unit_in_layout = frozenset(f"img_{m.group(2)}" for line in active_lines(self.source)
                                             if (m := _OUTPUT_DECL.match(line)))
        try:
            if entry == ENTRY_COMPUTE:
                self.program = ctx.compute_shader(self.source)
            else:
                self.program = ctx.program(vertex_shader=_FULLSCREEN_VS, fragment_shader=self.source,
                                           fragment_outputs={f"out_{n}": i for i, n in enumerate(outputs)})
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
        self.bound: set[str] = set()      # the texture uniforms bound so far
        self._attached: dict[int, object] = {}   # location -> texture (the fragment entry's outputs)
        self._sampled: list = []                 # textures bound to samplers

    def active(self, uniform: str) -> bool:
        """Whether the compiled program uses this uniform or output (one compiled out by #ifdef is not)."""
        return uniform in self.stage._members or uniform in self.stage.attachment_location

    def _set(self, name, value):
        if name in self.stage._members:   # uniforms compiled out by #ifdef are skipped
            self.stage.program[name].value = value

    def read_as(self, uniform: str, texture) -> "Dispatch":
        """Binds a texture to an explicitly named sampler (e.g. a history buffer)."""
        if uniform in self.stage._members:
            texture.use(location=self._texture_unit)
            self._set(uniform, self._texture_unit)
            self._texture_unit += 1
            self.bound.add(uniform)
            self._sampled.append(texture)
        return self

    def write_as(self, uniform: str, texture) -> "Dispatch":
        """Binds a texture to the image `uniform`, or on the fragment entry to the output of
        that name (`img_<name>` -> OUTPUT `<name>`)."""
        location = self.stage.attachment_location.get(uniform)
        if location is not None:
            self._attached[location] = texture
            self.bound.add(uniform)
        elif uniform in self.stage._members:
            unit = self.stage.image_unit[uniform]
            texture.bind_to_image(unit, read=True, write=True)
            if uniform not in self.stage._unit_in_layout:
                self._set(uniform, unit)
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
            if len(self._attached) != len(st.attachment_location):
                missing = sorted(u for u, i in st.attachment_location.items() if i not in self._attached)
                raise MglGiError(f"{st.stage_file}: outputs {', '.join(missing)} have no texture attached")
            if self._attached:
                textures = [self._attached[i] for i in range(len(self._attached))]
                if any(t is s for t in textures for s in self._sampled):
                    raise MglGiError(f"{st.stage_file}: a texture is both read and written by one draw "
                                     f"(a feedback loop): write it as an image, or to another buffer")
                fbo = attachment_framebuffer(ctx, textures)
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


def attachment_framebuffer(ctx, textures: list):
    """The framebuffer with these textures as colour attachments 0..n-1, made once per set
    and cached on the context; an entry whose textures were released is dropped (and its
    framebuffer freed) the next time one is made (`forget_framebuffers` does it at once)."""
    cache = getattr(ctx, "_mgl_gi_attachment_fbos", None)
    if cache is None:
        cache = ctx._mgl_gi_attachment_fbos = {}
    key = tuple(id(t) for t in textures)
    entry = cache.get(key)
    if entry is not None and all(a is b for a, b in zip(entry[1], textures)):
        return entry[0]
    forget_framebuffers(ctx)
    fbo = ctx.framebuffer(color_attachments=list(textures))
    cache[key] = (fbo, tuple(textures))     # the textures are held: their ids stay theirs
    return fbo


def forget_framebuffers(ctx, textures=()) -> None:
    """Frees the cached attachment framebuffers that use one of `textures` or a released texture."""
    cache = getattr(ctx, "_mgl_gi_attachment_fbos", None)
    if not cache:
        return
    doomed = {id(t) for t in textures}
    for key, (fbo, held) in list(cache.items()):
        if any(id(t) in doomed or type(t.mglo).__name__ == "InvalidObject" for t in held):
            fbo.release()
            del cache[key]


class ShaderCache:
    """Compiles each program once per context: looked up by (stage file, defines, generated
    files), and compiled once per distinct preprocessed source (two scenes whose generated
    code is the same share their programs)."""

    def __init__(self, ctx, entry: str | None = None):
        self.ctx = ctx
        self.entry = entry or default_entry(ctx)
        self._programs: dict = {}
        self._by_source: dict[str, StageProgram] = {}
        self.compiled = 0                  # programs compiled so far (tests: a second render compiles none)

    def get(self, stage_file: str, defines: dict | None = None, files: dict | None = None) -> StageProgram:
        """The program of a stage file with these #defines and generated include files."""
        key = (stage_file, tuple(sorted((defines or {}).items())), tuple(sorted((files or {}).items())))
        program = self._programs.get(key)
        if program is None:
            d = dict(defines or {})
            d["ENTRY_COMPUTE" if self.entry == ENTRY_COMPUTE else "ENTRY_FRAGMENT"] = 1
            d["LOCAL_SIZE"] = LOCAL_SIZE
            source = preprocess(stage_file, d, files=files)
            program = self._by_source.get(source[0])
            if program is None:
                program = StageProgram(self.ctx, stage_file, defines or {}, self.entry, source=source)
                self._by_source[source[0]] = program
                self.compiled += 1
            self._programs[key] = program
        return program

    def release(self) -> None:
        """Frees every compiled program (a context shared by many pipelines would keep them all)."""
        for program in self._by_source.values():
            program.release()
        self._programs.clear()
        self._by_source.clear()

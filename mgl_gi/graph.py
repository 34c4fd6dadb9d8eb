"""The pass contract: what each pass declares, and the frame graph that checks it.

Each pass says in `reflect(features, settings)` which buffers it uses (Falcor's reflect()):

    def reflect(self, features, settings):
        return (Reflection(self.name)
                .read("position", "normal", "material", "depth")   # this frame's, written before
                .write(AO_RAW, AO)                                  # a BufferSpec: this pass defines it
                .read("ao_raw"))                                    # its own first dispatch's output

- `read(name)`: this frame's contents, which an earlier pass (or this one, in an earlier
  dispatch) wrote; bound as `sampler2D u_<name>`.
- `read_previous(name)`: last frame's contents, bound as `sampler2D u_<name>_prev`: a
  history buffer's previous half (`BufferSpec(history=True)`, a ping-pong pair), or a plain
  buffer that this frame's passes rewrite only later (SSDO's `color`, the guide of the
  temporal RNLM). Such a buffer persists from frame to frame.
- `write(spec_or_name)`: bound as `image2D img_<name>` (read-write: the path tracer
  accumulates). A BufferSpec declares the buffer; exactly one pass of a graph does.
- `read_optional(name)`: read if some pass of this graph writes it (the spatial filter's
  AO and DO guides exist only with the SSAO / SSDO options).

`FrameGraph` (built by the pipeline from the passes it selected, in order) refuses with
MglGiError a graph where a buffer is read before any pass writes it (unless it is read as
last frame's), a buffer no pass defines or two define, or a history buffer written by a
pass that does not own it. It then gives the pool its specs (`specs`), the histories
(`histories`) and each buffer's lifetime (`lifetimes`: transient within a frame from its
first writer to its last reader, or persistent across frames) and bytes per pixel.

At run time a pass binds buffers through `PassCall` (RenderPass.call), which
refuses a buffer the pass did not declare for that use, a written buffer whose texture
format differs from the shader's layout qualifier, and, at dispatch, any active sampler or
image uniform of the program left unbound (checked against the program's active uniforms).
A dispatch records the facts later passes ask about: which passes ran this frame
(`FrameContext.ran`) and the frame each buffer was last written in (`BufferPool.written_frame`).

Room left for the throughput work: storage is chosen per buffer in its one BufferSpec
(format, half_ok), and `lifetimes()` says which transient buffers never live at the same
time (a pool may let those share one texture; the Renderer's outputs, `color`, `display`
and the AOVs it reads back, must then count as read at the end of the frame).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

from .buffers import BufferPool, BufferSpec, ViewSpec
from .errors import MglGiError

READ, WRITE, PREVIOUS, OPTIONAL = "read", "write", "previous", "optional"


@dataclass(frozen=True)
class Access:
    buffer: str
    mode: str        # READ, WRITE, PREVIOUS (last frame's contents) or OPTIONAL (a READ if written)


class Reflection:
    """The buffers one pass declares for one (features, settings): built with chained calls."""

    def __init__(self, pass_name: str):
        self.pass_name = pass_name
        self.specs: dict[str, BufferSpec] = {}
        self.views: dict[str, ViewSpec] = {}
        self.accesses: list[Access] = []
        self._modes: dict[str, set[str]] = {}     # name -> its declared modes (every dispatch asks)

    def _add(self, mode: str, names: Iterable[str]) -> "Reflection":
        for n in names:
            if not isinstance(n, str):
                raise TypeError(f"{self.pass_name}: a buffer name, not {n!r}")
            if Access(n, mode) not in self.accesses:
                self.accesses.append(Access(n, mode))
                self._modes.setdefault(n, set()).add(mode)
        return self

    def read(self, *names: str) -> "Reflection":
        return self._add(READ, names)

    def read_optional(self, *names: str) -> "Reflection":
        return self._add(OPTIONAL, names)

    def read_previous(self, *names: str) -> "Reflection":
        return self._add(PREVIOUS, names)

    def view(self, *views: ViewSpec) -> "Reflection":
        """Declares quantities computed from this pass's buffers where they are read (the
        G-buffer's position from its depth): others read them by name like buffers; the
        graph counts a read of one as a read of its sources, a dispatch binds the sources."""
        for v in views:
            self.views[v.name] = v
        return self

    def write_if_read(self, *specs: BufferSpec) -> "Reflection":
        """Declares buffers this pass writes only when something reads them: a later pass of
        the graph, or the caller after the frame (Pipeline.keep). The graph leaves the others
        out (`FrameGraph.unread`) and the pass skips them (`name in fc.buffers`)."""
        self.write(*specs)
        self.if_read = getattr(self, "if_read", set()) | {s.name for s in specs}
        return self

    def write(self, *buffers: "str | BufferSpec") -> "Reflection":
        names = []
        for b in buffers:
            if isinstance(b, BufferSpec):
                if b.name in self.specs and self.specs[b.name] != b:
                    raise MglGiError(f"{self.pass_name}: buffer {b.name} declared twice, differently")
                self.specs[b.name] = b
                names.append(b.name)
            else:
                names.append(b)
        return self._add(WRITE, names)

    def names(self, *modes: str) -> tuple[str, ...]:
        """The buffers declared with any of these modes, in declaration order."""
        return tuple(dict.fromkeys(a.buffer for a in self.accesses if a.mode in modes))

    @property
    def reads(self) -> tuple[str, ...]:
        return self.names(READ)

    @property
    def writes(self) -> tuple[str, ...]:
        return self.names(WRITE)

    @property
    def previous_reads(self) -> tuple[str, ...]:
        return self.names(PREVIOUS)

    def allows(self, name: str, mode: str) -> bool:
        """Whether the pass declared `name` for this use (an optional read counts as a read)."""
        declared = self._modes.get(name, ())
        return mode in declared or (mode == READ and OPTIONAL in declared)


@dataclass(frozen=True)
class Lifetime:
    buffer: str
    kind: str            # "history" (ping-pong pair), "persistent" (kept for next frame) or "frame"
    first: int           # index of the first pass that touches it this frame
    last: int            # index of the last pass that touches it this frame


class FrameGraph:
    """The selected passes in frame order with their reflections, checked (module doc)."""

    def __init__(self, passes, features, settings, keep: Iterable[str] | None = None):
        self.passes = list(passes)
        self.reflections = [p.reflect(features, settings) for p in self.passes]
        self.specs: dict[str, BufferSpec] = {}
        self.views: dict[str, ViewSpec] = {}
        self.owner: dict[str, str] = {}
        for p, r in zip(self.passes, self.reflections):
            for name, spec in r.specs.items():
                if name in self.specs:
                    raise MglGiError(f"frame graph: buffer '{name}' is defined by both {self.owner[name]} and {p.name}")
                self.specs[name], self.owner[name] = spec, p.name
            self.views.update(r.views)
        # A read of a view is a read of its sources (the G-buffer's position: its depth).
        for r in self.reflections:
            for a in list(r.accesses):
                if a.buffer in self.views and a.mode in (READ, OPTIONAL):
                    r._add(a.mode, self.views[a.buffer].sources)
        keep = None if keep is None else self.expand_views(keep)
        # Buffers declared write_if_read that no pass reads and the caller does not keep
        # (keep=None: the caller may read anything).
        read = {a.buffer for r in self.reflections for a in r.accesses if a.mode != WRITE}
        self.unread = frozenset() if keep is None else frozenset(
            n for r in self.reflections for n in getattr(r, "if_read", ()) if n not in read and n not in set(keep))
        for n in self.unread:
            del self.specs[n], self.owner[n]
        self._check()

    def _writers(self, name: str) -> list[int]:
        return [i for i, r in enumerate(self.reflections) if name in r.names(WRITE)]

    def _check(self) -> None:
        order = " -> ".join(p.name for p in self.passes)
        for i, (p, r) in enumerate(zip(self.passes, self.reflections)):
            for a in r.accesses:
                if a.buffer in self.views and a.buffer not in self.specs:
                    sources = self.views[a.buffer].sources
                    if a.mode not in (READ, OPTIONAL):
                        raise MglGiError(f"frame graph ({order}): {p.name} uses '{a.buffer}' as a buffer, but it "
                                         f"is computed from {', '.join(sources)}")
                    writers = sorted({w for s in sources for w in self._writers(s)})
                    if not any(w <= i for w in writers):
                        raise MglGiError(f"frame graph ({order}): {p.name} reads '{a.buffer}' before any pass writes "
                                         f"it (computed from {', '.join(sources)}, written by: "
                                         f"{', '.join(self.passes[w].name for w in writers) or 'none'})")
                    continue
                if a.buffer not in self.specs:
                    if a.mode == OPTIONAL or a.buffer in self.unread:
                        continue
                    raise MglGiError(f"frame graph ({order}): {p.name} uses buffer '{a.buffer}', which no pass "
                                     f"of this graph defines")
                writers = self._writers(a.buffer)
                if a.mode in (READ, OPTIONAL) and not any(w <= i for w in writers):
                    raise MglGiError(f"frame graph ({order}): {p.name} reads '{a.buffer}' before any pass writes "
                                     f"it (written by: {', '.join(self.passes[w].name for w in writers) or 'none'})")
                if a.mode == PREVIOUS:            # (defined, so written by its definer)
                    early = [w for w in writers if w < i]
                    if early and not self.specs[a.buffer].history:
                        raise MglGiError(f"frame graph ({order}): {p.name} reads last frame's '{a.buffer}', but "
                                         f"{self.passes[early[0]].name} rewrites it earlier in the frame "
                                         f"(declare it a history buffer)")
                if a.mode == WRITE and self.specs[a.buffer].history and self.owner[a.buffer] != p.name:
                    raise MglGiError(f"frame graph ({order}): {p.name} writes the history buffer '{a.buffer}' "
                                     f"of {self.owner[a.buffer]} (only its owner flips and writes it)")

    def histories(self) -> dict[str, tuple[str, ...]]:
        """{pass name: the history buffers it owns}, for the passes that own any."""
        out: dict[str, list[str]] = {}
        for name, spec in self.specs.items():
            if spec.history:
                out.setdefault(self.owner[name], []).append(name)
        return {k: tuple(v) for k, v in out.items()}

    def lifetimes(self) -> dict[str, Lifetime]:
        """Each buffer's kind and the first and last pass (indices) that touch it in a frame."""
        out = {}
        for name, spec in self.specs.items():
            users = [i for i, r in enumerate(self.reflections) if name in r.names(READ, OPTIONAL, WRITE, PREVIOUS)]
            previous = any(name in r.names(PREVIOUS) for r in self.reflections)
            kind = "history" if spec.history else ("persistent" if previous else "frame")
            out[name] = Lifetime(name, kind, min(users), max(users))
        return out

    def expand_views(self, names: Iterable[str]) -> tuple[str, ...]:
        """The names with each view replaced by its sources (what must be kept to read them)."""
        out: list[str] = []
        for n in names:
            out += list(self.views[n].sources) if n in self.views and n not in self.specs else [n]
        return tuple(dict.fromkeys(out))

    def stored_spec(self, name: str, precision: str = "full") -> BufferSpec:
        """The buffer's spec as the pool stores it in this precision."""
        from .buffers import half_spec
        spec = self.specs[name]
        return half_spec(spec) if precision == "half" and spec.half_ok else spec

    def shared_storage(self, precision: str = "full", keep: Iterable[str] = ()) -> dict[str, str]:
        """{buffer: the buffer whose texture it is stored in} (itself, or an earlier one).

        Transient buffers (lifetime "frame") of one stored format share a texture when their
        lifetimes do not overlap: a buffer may take the texture of one whose last pass comes
        strictly before its first (a pass never reads and writes one texture). Greedy in
        order of first use, which for intervals needs the fewest textures. A buffer in `keep`
        (read after the frame: `color`, `display`, the AOVs a Renderer returns) may take a
        texture the same way but is its last user: nothing written after it in the frame
        shares it, so it still holds the buffer when the caller reads it (the next frame's
        passes overwrite it). Persistent and history buffers keep their own."""
        life = self.lifetimes()
        keep = set(self.expand_views(keep))
        order = list(self.specs)
        transient = sorted((n for n in order if life[n].kind == "frame"),
                           key=lambda n: (life[n].first, order.index(n)))
        out = {n: n for n in order}
        slots: list[list] = []                  # [format, holder buffer, last pass of its latest user]
        for n in transient:
            fmt = self.stored_spec(n, precision).format
            last = float("inf") if n in keep else life[n].last    # a kept buffer closes its texture
            for slot in slots:
                if slot[0] == fmt and slot[2] < life[n].first:
                    out[n], slot[2] = slot[1], last
                    break
            else:
                slots.append([fmt, n, last])
        return out

    def bytes_per_pixel(self, precision: str = "full", keep: Iterable[str] | None = None) -> int:
        """Storage per pixel of the graph's buffers (history pairs twice) in this precision:
        with `keep` given, as the pool allocates it (shared storage, `shared_storage(precision,
        keep)`), else one texture per buffer."""
        shared = self.shared_storage(precision, keep) if keep is not None else {n: n for n in self.specs}
        return sum(self.stored_spec(n, precision).bytes_per_pixel for n, holder in shared.items() if holder == n)

    def readback_bytes_per_pixel(self) -> int:
        """Bytes per pixel of reading every buffer back once (float32, or uint8 for 8-bit ones)."""
        return sum(s.readback_bytes_per_pixel for s in self.specs.values())


def continues(last_frame: int | None, fc) -> bool:
    """Whether what was written at frame `last_frame` may serve frame `fc.frame` (a
    FrameContext) as its previous frame: the frame just before; in a scene with no motion any
    earlier frame; or a repeat of the last render with nothing moved (`fc.repeat`: the warm-up
    of frame 0). The one rule of every temporal pass (rnlm, svgf, TAA, SSDO's last colour)."""
    if last_frame is None:
        return False
    return last_frame == fc.frame - 1 or not fc.features.has_motion or fc.repeat


class History:
    """The frame-to-frame state of one temporal pass: its history buffers (ping-pong pairs in
    the pool), the frame it last ran and for how many frames in a row its history has grown.

    `begin(frame)` starts a frame: the halves flip, so the textures written last frame are
    read as the previous ones (`u_<name>_prev`) while this frame's are written. The pass
    decides whether last frame's contents may be used (`follows`, `last_frame`) and calls
    `restart()` when they may not; `reset()` (Pipeline.reset_history) forgets everything.
    """

    def __init__(self, owner: str, pool: BufferPool, names: tuple[str, ...]):
        self.owner, self.pool, self.names = owner, pool, tuple(names)
        self.last_frame: int | None = None   # the frame the previous halves hold (before begin)
        self.age = 0                         # frames accumulated, this one included (after begin)

    def follows(self, frame: int) -> bool:
        """Whether the previous halves hold the frame just before `frame`."""
        return self.last_frame is not None and self.last_frame == frame - 1

    def continues(self, fc) -> bool:
        """Whether this frame (a FrameContext) may build on the previous halves: `continues`."""
        return continues(self.last_frame, fc)

    def begin(self, frame: int) -> None:
        if self.last_frame is not None:
            for n in self.names:
                self.pool.flip(n)
        self.last_frame = frame
        self.age += 1

    def restart(self) -> None:
        """This frame does not build on the previous ones: the history is one frame old."""
        self.age = 1

    def reset(self) -> None:
        self.last_frame = None
        self.age = 0


class PassCall:
    """A checked dispatch of one pass's shader: buffers by name, from the pool, as declared."""

    def __init__(self, pass_name: str, reflection: Reflection, program, fc):
        self.pass_name, self.reflection, self.fc = pass_name, reflection, fc
        self.program = program
        self.pool: BufferPool = fc.buffers
        self.call = program.call()
        self._written: list[str] = []

    def _require(self, name: str, mode: str) -> None:
        if not self.reflection.allows(name, mode):
            what = {READ: "read", WRITE: "write", PREVIOUS: "read last frame's"}[mode]
            raise MglGiError(f"{self.pass_name} ({self.program.stage_file}): binds '{name}' to {what} it, "
                             f"which the pass does not declare in reflect()")

    def read(self, *names: str) -> "PassCall":
        """Binds this frame's buffer `name` as `sampler2D u_<name>`."""
        for n in names:
            self.read_as(f"u_{n}", n)
        return self

    def read_as(self, uniform: str, name: str) -> "PassCall":
        """Binds this frame's buffer `name` to the sampler `uniform` (skipped where compiled out);
        a computed one (ViewSpec, the G-buffer's position) binds its sources as `u_<source>`."""
        self._require(name, READ)
        if self.pool.is_view(name):
            for source in self.pool.view_sources(name):
                if f"u_{source}" not in self.call.bound and self.call.active(f"u_{source}"):
                    self.call.read_as(f"u_{source}", self.pool[source])
            return self
        if uniform not in self.call.bound and self.call.active(uniform):
            self.call.read_as(uniform, self.pool[name])
        return self

    def read_previous(self, *names: str) -> "PassCall":
        """Binds last frame's contents of each buffer as `sampler2D u_<name>_prev`."""
        for n in names:
            self._require(n, PREVIOUS)
            if self.call.active(f"u_{n}_prev"):
                self.call.read_as(f"u_{n}_prev", self.pool.previous(n))
        return self

    def read_texture(self, uniform: str, texture) -> "PassCall":
        """Binds a texture the pass owns itself, outside the pool (the prepass's visibility buffer)."""
        self.call.read_as(uniform, texture)
        return self

    def write(self, *names: str) -> "PassCall":
        """Binds this frame's buffer `name` as `image2D img_<name>`, or (the fragment entry)
        as the colour attachment of the shader's `OUTPUT(format, name)`."""
        for n in names:
            self.write_as(f"img_{n}", n)
        return self

    def write_as(self, uniform: str, name: str) -> "PassCall":
        """Binds this frame's buffer `name` to the image `uniform` (skipped where compiled out)."""
        self._require(name, WRITE)
        if self.call.active(uniform):
            have, want = self.pool.spec(name).format, self.program.image_formats.get(uniform)
            if want is not None and want != have:
                raise MglGiError(f"{self.pass_name} ({self.program.stage_file}): {uniform} is declared "
                                 f"layout({want}) but buffer '{name}' is {have}")
            self.call.write_as(uniform, self.pool[name])
            self._written.append(name)
        return self

    def storage(self, binding: int, buffer) -> "PassCall":
        self.call.storage(binding, buffer)
        return self

    def uniforms(self, **values) -> "PassCall":
        self.call.uniforms(**values)
        return self

    def dispatch(self, width: int | None = None, height: int | None = None) -> None:
        unbound = sorted((self.program.samplers | self.program.images | self.program.attachments)
                         - self.call.bound)
        if unbound:
            raise MglGiError(f"{self.pass_name} ({self.program.stage_file}): the shader uses {', '.join(unbound)} "
                             f"but the pass bound nothing to it")
        s = self.fc.settings
        self.call.dispatch(s.width if width is None else width, s.height if height is None else height)
        for n in self._written:
            self.pool.mark_written(n, self.fc.frame)
        self.fc.note_ran(self.pass_name)


class HostBuffers:
    """The pool as one CPU pass may use it: declared buffers only (the OIDN step)."""

    def __init__(self, pass_name: str, reflection: Reflection, fc):
        self.pass_name, self.reflection, self.fc = pass_name, reflection, fc

    def read(self, name: str):
        if not self.reflection.allows(name, READ):
            raise MglGiError(f"{self.pass_name}: reads '{name}', which the pass does not declare in reflect()")
        return self.fc.buffers.read(name)

    def write(self, name: str, data) -> None:
        if not self.reflection.allows(name, WRITE):
            raise MglGiError(f"{self.pass_name}: writes '{name}', which the pass does not declare in reflect()")
        self.fc.buffers.write(name, data)
        self.fc.buffers.mark_written(name, self.fc.frame)
        self.fc.note_ran(self.pass_name)


def markdown_tables(graph: FrameGraph) -> str:
    """The graph's stages and buffers as Markdown (docs/architecture.md quotes them)."""
    life = graph.lifetimes()
    lines = ["| # | pass | reads | reads last frame's | writes |", "|---|---|---|---|---|"]
    for i, (p, r) in enumerate(zip(graph.passes, graph.reflections)):
        reads = sorted(set(r.names(READ)) | {n for n in r.names(OPTIONAL) if n in graph.specs})
        cell = lambda names: ", ".join(f"`{n}`" for n in names) or "-"
        lines.append(f"| {i} | {p.name} | {cell(reads)} | {cell(sorted(r.names(PREVIOUS)))} | "
                     f"{cell(sorted(n for n in r.names(WRITE) if n in graph.specs))} |")
    lines += ["", "| buffer | format | defined by | lifetime (passes) | bytes/px | holds |", "|---|---|---|---|---|---|"]
    for name, spec in graph.specs.items():
        lt = life[name]
        span = f"{lt.kind} ({graph.passes[lt.first].name} .. {graph.passes[lt.last].name})"
        fmt = spec.format + (" (half: rgba16f)" if spec.half_ok else "") + (" x2" if spec.history else "")
        lines.append(f"| `{name}` | {fmt} | {graph.owner[name]} | {span} | {spec.bytes_per_pixel} | {spec.doc} |")
    for name, view in graph.views.items():
        if name not in graph.specs:
            lines.append(f"| `{name}` | computed from {', '.join(f'`{s}`' for s in view.sources)} | - | - | 0 | "
                         f"{view.doc} |")
    shared = graph.shared_storage("full", FRAME_OUTPUTS)
    aliases = ", ".join(f"`{n}` in `{h}`'s" for n, h in shared.items() if h != n)
    lines.append(f"\n{graph.bytes_per_pixel(keep=FRAME_OUTPUTS)} bytes per pixel allocated "
                 f"({graph.bytes_per_pixel('half', keep=FRAME_OUTPUTS)} with precision=\"half\"; "
                 f"{graph.bytes_per_pixel()} without shared storage). "
                 + (f"Shared storage: {aliases}." if aliases else "No storage is shared."))
    return "\n".join(lines)


# What every frame's caller reads after it (kept out of shared storage): the beauty.
FRAME_OUTPUTS = ("color", "display")

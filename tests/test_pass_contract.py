"""The pass contract (mgl_gi/graph.py): the frame graph refuses what cannot work before any
GL work, a dispatch refuses a buffer its pass did not declare, an unbound sampler or image,
or a format that differs from the shader's; history pairs flip; facts about a frame."""
from __future__ import annotations

import numpy as np
import pytest

from mgl_gi.buffers import BufferSpec
from mgl_gi.errors import MglGiError
from mgl_gi.graph import FrameGraph, Reflection
from mgl_gi.passes.base import FrameSettings, RenderPass
from mgl_gi.passes.compose import COLOR, DISPLAY, Compose
from mgl_gi.passes.pathtrace import Pathtrace
from mgl_gi.passes.prepass import GBUFFER, gbuffer_views, Prepass
from mgl_gi.passes.rnlm_spatial import RnlmSpatial
from mgl_gi.passes.rnlm_temporal import RnlmTemporal
from mgl_gi.passes.ssao import Ssao
from mgl_gi.passes.ssdo import Ssdo
from mgl_gi.pipeline import DENOISERS, Pipeline, build_passes, select_passes
from mgl_gi.scene.features import scene_features

from scenes import cornell, furnace, glossy_sphere, paper_room


def _settings(denoise="none", width=32, height=18, **kw):
    return FrameSettings(width, height, 1, 2, 0, False, denoise, **kw)


class Fake(RenderPass):
    """A pass made of a reflection alone (graph checks need no shader)."""

    def __init__(self, name, build):
        super().__init__()
        self.name, self._build = name, build

    def reflect(self, features, settings):
        return self._build(Reflection(self.name))


@pytest.fixture(scope="module")
def features():
    return scene_features(cornell())


# ------------------------------------------------------------------ the graph ------

def test_every_shipped_graph_is_accepted(features):
    from mgl_gi.passes.oidn import Oidn
    on = {"ssao": Ssao.Params(enabled=True), "ssdo": Ssdo.Params(enabled=True)}
    for denoise in DENOISERS:
        if denoise == "oidn":            # pyoidn is optional: the pass's reflection without constructing it
            passes = [Prepass(), Pathtrace(), Oidn.__new__(Oidn), Compose()]
            passes[2].params = Oidn.Params()
        else:
            passes = select_passes(build_passes(denoise, on if denoise == "rnlm" else None), features,
                                   _settings(denoise))
        FrameGraph(passes, features, _settings(denoise))
        if denoise in ("rnlm", "svgf"):     # the frame jitter: the temporal antialiasing's graph
            jittered = _settings(denoise, frame_jitter=True)
            FrameGraph(select_passes(build_passes(denoise), features, jittered), features, jittered)


def test_a_read_before_any_write_is_refused(features):
    with pytest.raises(MglGiError, match=r"pathtrace reads 'position' before any pass writes it \(computed from "
                                         r"normal, written by: prepass\)"):
        FrameGraph([Pathtrace(), Prepass(), Compose()], features, _settings())


def test_a_buffer_no_pass_defines_is_refused(features):
    stray = Fake("stray", lambda r: r.read("no_such_buffer"))
    with pytest.raises(MglGiError, match="stray uses buffer 'no_such_buffer', which no pass of this graph defines"):
        FrameGraph([Prepass(), stray], features, _settings())


def test_two_definitions_of_one_buffer_are_refused(features):
    again = Fake("again", lambda r: r.write(BufferSpec("object_id", "r32f", "a second object id")))
    with pytest.raises(MglGiError, match="buffer 'object_id' is defined by both prepass and again"):
        FrameGraph([Prepass(), again], features, _settings())


def test_last_frames_contents_must_survive_until_they_are_read(features):
    late = Fake("late", lambda r: r.read_previous("color"))
    with pytest.raises(MglGiError, match="late reads last frame's 'color', but compose rewrites it earlier"):
        FrameGraph([Prepass(), Pathtrace(), Compose(), late], features, _settings())
    FrameGraph([Prepass(), late, Pathtrace(), Compose()], features, _settings())     # read, then rewritten: fine


def test_only_its_owner_writes_a_history_buffer(features):
    owner = Fake("owner", lambda r: r.write(BufferSpec("h", "r32f", "a history", history=True)))
    intruder = Fake("intruder", lambda r: r.write("h"))
    with pytest.raises(MglGiError, match="intruder writes the history buffer 'h' of owner"):
        FrameGraph([owner, intruder], features, _settings())


def test_optional_reads_need_no_writer(features):
    passes = select_passes(build_passes("rnlm"), features, _settings("rnlm"))   # SSAO, SSDO are off
    g = FrameGraph(passes, features, _settings("rnlm"))                   # rnlm_spatial's guides are absent
    assert "ao" not in g.specs and "do" not in g.specs


def test_lifetimes_say_what_persists(features):
    on = {"ssao": Ssao.Params(enabled=True), "ssdo": Ssdo.Params(enabled=True)}
    glossy = scene_features(cornell(glossy=True))
    passes = select_passes(build_passes("rnlm", on), glossy, _settings("rnlm"))
    g = FrameGraph(passes, glossy, _settings("rnlm"))
    life = g.lifetimes()
    names = [p.name for p in passes]
    assert names == ["prepass", "pathtrace", "ssdo", "rnlm_temporal", "rnlm_young", "ssao", "rnlm_spatial", "resolve"]   # compose folded in
    assert life["history_lobes"].kind == "history" and g.specs["history_lobes"].history
    assert life["color"].kind == "persistent"          # SSDO reads last frame's colour
    assert life["rnlm_guide"].kind == "persistent"     # the next frame's radiance and reprojection tests read it
    assert life["history_geometry"].kind == "frame"    # packed into rnlm_guide by the guide dispatch
    assert life["ao_raw"].kind == "frame" and life["ao_raw"].first == life["ao_raw"].last == names.index("ssao")
    assert (life["ao"].first, life["ao"].last) == (names.index("ssao"), names.index("rnlm_spatial"))
    assert g.histories() == {"rnlm_temporal": tuple(b for b in g.specs if g.specs[b].history)}
    plain = FrameGraph([Prepass(), Pathtrace(), Compose()], features, _settings())
    assert plain.lifetimes()["color"].kind == "frame"
    # bytes per pixel: history pairs count twice, half precision halves the half_ok buffers
    assert plain.bytes_per_pixel() == sum(s.bytes_per_pixel for s in plain.specs.values())
    assert plain.bytes_per_pixel("half") == plain.bytes_per_pixel() - 3 * 8     # 3 radiance buffers x 8 bytes saved (emission is half anyway)
    assert g.specs["history_lobes"].bytes_per_pixel == 2 * 16           # a pair of rgba32ui (both lobes' halves)


def test_transient_buffers_of_one_format_share_storage_when_their_lifetimes_do_not_overlap(features):
    spec = lambda n, fmt="rgba32f", **kw: BufferSpec(n, fmt, n, **kw)
    passes = [Fake("p0", lambda r: r.write(spec("a"), spec("b"), spec("h", history=True))),
              Fake("p1", lambda r: r.read("a").write(spec("c"), spec("r", "r32f"))),
              Fake("p2", lambda r: r.read("b", "c").write(spec("d"), spec("e"))),
              Fake("p3", lambda r: r.read("d", "e", "r", "h").write(spec("f"), spec("kept"))),
              Fake("p4", lambda r: r.read("d", "e", "f").write(spec("g")))]
    g = FrameGraph(passes, features, _settings())
    shared = g.shared_storage(keep=("kept",))
    # a (p0..p1) is free for d (p2..p4); b (p0..p2) for f (p3..p4); e (p2..) finds a taken by
    # d and b, c still in use; kept (read after the frame) takes c (p1..p2) as its last user,
    # so g (p4) finds no texture free; r is another format; h a history
    assert shared["d"] == "a" and shared["f"] == "b" and shared["e"] == "e"
    assert shared["kept"] == "c" and shared["g"] == "g"
    assert {shared[n] for n in ("a", "b", "c", "r", "h")} == {"a", "b", "c", "r", "h"}
    assert g.bytes_per_pixel(keep=("kept",)) == g.bytes_per_pixel() - 3 * 16
    # not kept, its texture is free again after p3: g takes it
    assert g.shared_storage(keep=())["kept"] == "c" and g.shared_storage(keep=())["g"] == "c"
    # without a keep list nothing is shared (every buffer stays readable after the frame)
    assert g.bytes_per_pixel() == sum(s.bytes_per_pixel for s in g.specs.values())


def test_a_buffer_written_only_if_read_is_left_out_when_nothing_reads_it(features):
    full = FrameGraph([Prepass(), Pathtrace(), Compose()], features, _settings("none"), keep=())
    rnlm = select_passes(build_passes("rnlm"), features, _settings("rnlm"))
    lean = FrameGraph(rnlm, features, _settings("rnlm"), keep=())
    assert "radiance" in full.specs                        # compose shows it as it is
    # the temporal RNLM's AOVs too (confidence, history length, variance: only where kept)
    # and the spatial filter's lobes, with compose folded into it (select_passes): only as AOVs
    assert "radiance" not in lean.specs and lean.unread == {"radiance", "confidence", "history_length", "variance",
                                                             "denoised_diffuse", "denoised_specular"}
    kept = FrameGraph(rnlm, features, _settings("rnlm"), keep=("denoised_specular",))
    assert "denoised_specular" in kept.specs and "denoised_diffuse" not in kept.specs
    assert "radiance" in FrameGraph(rnlm, features, _settings("rnlm"), keep=("radiance",)).specs
    assert "radiance" in FrameGraph(rnlm, features, _settings("rnlm")).specs      # keep=None: everything


def test_a_lean_renderer_renders_the_same_images_and_refuses_an_overwritten_buffer(gl_ctx):
    import mgl_gi
    for denoise in ("rnlm", "svgf", "none"):
        images = {}
        for aovs in (None, ()):
            with mgl_gi.Renderer(paper_room(), width=48, height=27, denoise=denoise, ctx=gl_ctx, aovs=aovs) as r:
                images[aovs] = [r.render(f) for f in range(3)]
                if aovs == () and denoise == "rnlm":
                    assert r.pipeline.buffers.shares_with("diffuse") == ("composed",)
                    # the colour, read after the frame, is the last user of a G-buffer texture
                    assert r.pipeline.buffers.shares_with("color") == ("normal",)
                    with pytest.raises(MglGiError, match="'diffuse' shares its storage with 'composed'"):
                        r.pipeline.read("diffuse")
                    lean = r.pipeline.buffers.bytes_per_pixel()[0]
                if aovs is None and denoise == "rnlm":
                    full = r.pipeline.buffers.bytes_per_pixel()[0]
        for a, b in zip(images[None], images[()]):
            assert np.array_equal(a["color"], b["color"]) and np.array_equal(a["display"], b["display"]), denoise
    assert lean < full
    with mgl_gi.Renderer(paper_room(), width=16, height=9, ctx=gl_ctx, aovs=("diffuse",)) as r:
        assert r.render(0)["diffuse"].shape == (9, 16, 3)          # kept: its own storage


# ------------------------------------------------------------------ dispatches ------

class ComposeReadsUndeclared(Compose):
    def reflect(self, features, settings):
        return Reflection(self.name).write(COLOR, DISPLAY)         # forgets `radiance`


class ComposeBindsNothing(Compose):
    def run(self, fc):
        self.call(fc).write("color", "display").uniforms(u_exposure=0.0).dispatch()


class PrepassWrongFormat(Prepass):
    def reflect(self, features, settings):
        specs = [BufferSpec("object_id", "rg32f", "object id declared with two channels") if s.name == "object_id"
                 else s
                 for s in GBUFFER]
        return Reflection(self.name).write(*specs).view(*gbuffer_views(features))


@pytest.mark.parametrize("replace,words", [
    (ComposeReadsUndeclared, "compose (compose.glsl): binds 'radiance' to read it, which the pass does not declare"),
    (ComposeBindsNothing, "compose (compose.glsl): the shader uses u_radiance but the pass bound nothing to it"),
    (PrepassWrongFormat, "prepass (prepass.glsl): img_object_id is declared layout(r32f) but buffer 'object_id' is rg32f"),
], ids=["undeclared", "unbound", "format"])
def test_a_dispatch_checks_its_bindings(gl_ctx, replace, words):
    pipe = _with_pass(Pipeline(cornell(), _settings(), gl_ctx), replace())
    with pytest.raises(MglGiError) as e:
        pipe.render_frame(0)
    assert words in str(e.value) and "\n" not in str(e.value)


def _with_pass(pipe, new):
    """The pipeline with the pass of new's base class replaced, its graph and pool rebuilt."""
    from mgl_gi.buffers import BufferPool
    i = next(i for i, p in enumerate(pipe.passes) if isinstance(new, type(p)) or type(new).__mro__[1] is type(p))
    pipe.passes[i] = new
    pipe.graph = FrameGraph(pipe.passes, pipe.features, pipe.settings)
    pipe.buffers.release()
    pipe.buffers = BufferPool(pipe.ctx, pipe.settings.width, pipe.settings.height, pipe.graph.specs)
    pipe._set_views()
    return pipe


def test_a_cpu_pass_touches_only_declared_buffers(gl_ctx):
    class Peek(RenderPass):
        name = "peek"

        def reflect(self, features, settings):
            return Reflection(self.name).read("radiance")

        def run(self, fc):
            b = self.host_buffers(fc)
            b.read("radiance")
            b.write("radiance", np.zeros((18, 32, 4), np.float32))

    pipe = Pipeline(cornell(), _settings(), gl_ctx)
    pipe.passes.insert(2, Peek())
    with pytest.raises(MglGiError, match="peek: writes 'radiance', which the pass does not declare"):
        pipe.render_frame(0)


# ------------------------------------------------------------------ history and facts ------

def test_history_pairs_flip_and_reset(gl_ctx):
    pipe = Pipeline(paper_room(), _settings("rnlm"), gl_ctx)
    h = pipe.histories["rnlm_temporal"]
    assert h.names == ("history_lobes", "history_moments")   # the lobes packed, the geometry in rnlm_guide
    pipe.render_frame(0)
    first = pipe.read("history_diffuse")
    assert (h.last_frame, h.age) == (0, 1)
    pipe.render_frame(1)
    # the previous half now holds frame 0's output, the current one frame 1's
    np.testing.assert_array_equal(pipe.buffers.read("history_diffuse", previous=True), first)
    assert not np.array_equal(pipe.read("history_diffuse"), first)
    assert (h.last_frame, h.age) == (1, 2)
    assert pipe.read("history_length")[..., 0].max() == 2.0
    rt = next(p for p in pipe.passes if isinstance(p, RnlmTemporal))
    pipe.reset_history()
    assert h.last_frame is None and pipe.buffers.written_frame("color") is None
    fc = pipe.frame_context(2)
    assert rt.restarts(fc)
    pipe.render_frame(2)
    assert pipe.read("history_length")[..., 0].max() == 1.0 and h.age == 1


def test_the_frame_context_says_which_passes_ran(gl_ctx):
    on = {"ssao": Ssao.Params(enabled=True), "ssdo": Ssdo.Params(enabled=True)}
    pipe = Pipeline(cornell(glossy=True), _settings("rnlm"), gl_ctx, on)
    fc = pipe.frame_context(0)
    for p in pipe.passes:
        if p.name == "rnlm_spatial":
            assert fc.ran == ["prepass", "pathtrace", "ssdo", "rnlm_temporal", "rnlm_young", "ssao"]   # frame 0: cold
            assert p.guides(fc) == (True, True)
        p.run(fc)
    assert fc.ran == pipe.pass_names
    assert pipe.buffers.written_frame("color") == 0 and pipe.buffers.written_frame("ao") == 0
    ssdo = next(p for p in pipe.passes if isinstance(p, Ssdo))
    assert ssdo.has_previous_color(pipe.frame_context(1))          # frame 0's colour
    assert ssdo.has_previous_color(pipe.frame_context(7))          # a still scene: any earlier frame


def test_every_params_uniform_exists_in_its_pass_shaders(gl_ctx):
    """A uniform named from a Params field that no shader of the pass declares would be set
    into nothing (Dispatch skips inactive uniforms): each one is used by some program of its pass."""
    on = {"ssao": Ssao.Params(enabled=True), "ssdo": Ssdo.Params(enabled=True)}
    weights = {**on, "rnlm_spatial": RnlmSpatial.Params(guide_mode="weight")}
    members, uniforms = {}, {}
    # every pass and variant: the options on, guides as weights, motion (search), SDF shapes
    for denoise, scene, params, jitter in (("rnlm", cornell(glossy=True), on, False),
                                           ("rnlm", glossy_sphere(orbit=True), weights, False),
                                           ("svgf", glossy_sphere(orbit=True), None, True),   # temporal antialiasing
                                           ("rnlm", cornell(), None, True),                   # ... of a still view
                                           ("none", furnace(0.5, 0.5), None, False)):
        pipe = Pipeline(scene, _settings(denoise, frame_jitter=jitter), gl_ctx, params)
        pipe.render_frame(0)
        pipe.render_frame(1)
        for p in pipe.passes:
            uniforms.setdefault(p.name, set()).update(p.params.uniforms())
            for (file, *_), prog in pipe.shaders._programs.items():
                if file.startswith(p.name):
                    members.setdefault(p.name, set()).update(prog._members)
        pipe.release()
    assert len(uniforms) == 12             # every pass but OIDN (no shader)
    for name, u in uniforms.items():
        assert u <= members[name], (name, u - members[name])


def test_the_history_lobes_are_written_one_lobe_at_a_time(gl_ctx):
    """history_diffuse / history_specular are views of history_lobes (both lobes as half floats
    in one rgba32ui texel): writing one stores it in its half, rounded to half floats, and
    keeps the other lobe; a wrong shape is a clear error."""
    import mgl_gi
    with mgl_gi.Renderer(paper_room(), width=16, height=9, ctx=gl_ctx) as r:
        r.render(0)
        pool = r.pipeline.buffers
        spec_before = pool.read("history_specular")
        value = np.full((9, 16, 4), 0.1, np.float32)
        pool.write("history_diffuse", value)
        np.testing.assert_array_equal(pool.read("history_diffuse"), np.float32(np.float16(0.1)))
        np.testing.assert_array_equal(pool.read("history_specular"), spec_before)
        with pytest.raises(MglGiError, match="H x W x 4 at most"):
            pool.write("history_specular", np.zeros((9, 16, 5)))

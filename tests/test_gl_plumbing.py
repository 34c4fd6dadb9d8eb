"""The GL plumbing: the GLSL preprocessor, compile errors, the context's errors, entry points."""
from __future__ import annotations

import numpy as np
import pytest

import mgl_gi
from mgl_gi.errors import GLContextError, ShaderError
from mgl_gi.gl.context import create_context
from mgl_gi.gl.dispatch import ShaderCache
from mgl_gi.gl.preprocess import preprocess


@pytest.fixture
def glsl_tree(tmp_path):
    (tmp_path / "lib").mkdir()
    (tmp_path / "lib" / "a.glsl").write_text('#include "lib/b.glsl"\nfloat a() { return b(); }\n')
    (tmp_path / "lib" / "b.glsl").write_text("float b() { return 1.0; }\n")
    (tmp_path / "stage.glsl").write_text('#version 430\n#include "lib/a.glsl"\n#include "lib/b.glsl"\nvoid main() {}\n')
    return tmp_path


def test_nested_includes_each_file_once(glsl_tree):
    src, smap = preprocess("stage.glsl", root=glsl_tree)
    assert src.count("float b()") == 1 and src.count("float a()") == 1
    assert src.startswith("#version 430\n") and src.count("#version") == 1
    assert smap.files == ["stage.glsl", "lib/a.glsl", "lib/b.glsl"]
    # b.glsl is spliced inside a.glsl, before a(): the order a stack of includes implies
    assert src.index("float b()") < src.index("float a()")


def test_defines_are_injected_after_version(glsl_tree):
    src, _ = preprocess("stage.glsl", {"HAS_SDF": 1, "SCALE": 0.5}, root=glsl_tree)
    lines = src.splitlines()
    assert lines[0] == "#version 430"
    assert "#define HAS_SDF 1" in lines[:4] and "#define SCALE 0.5" in lines[:4]


def test_line_directives_map_back_to_files(glsl_tree):
    src, smap = preprocess("stage.glsl", root=glsl_tree)
    assert "#line 1 1" in src and "#line 1 2" in src and "#line 3 0" in src
    assert smap.explain("0:12(3): error: x") == "stage.glsl:12: error: x"
    assert smap.explain("2(7) : error C1: y") == "lib/b.glsl:7 : error C1: y"


def test_missing_include_names_the_includer(glsl_tree):
    (glsl_tree / "bad.glsl").write_text('#include "lib/nope.glsl"\n')
    with pytest.raises(ShaderError, match=r"lib/nope.glsl \(included from bad.glsl:1\)"):
        preprocess("bad.glsl", root=glsl_tree)


def test_compile_error_names_file_and_line(gl_ctx, tmp_path, monkeypatch):
    (tmp_path / "lib").mkdir()
    (tmp_path / "lib" / "broken.glsl").write_text("float f() {\n    return undefined_name;\n}\n")
    (tmp_path / "stage.glsl").write_text('#include "lib/broken.glsl"\nvoid shade(ivec2 p) {}\n'
                                          "layout(local_size_x = 8, local_size_y = 8) in;\nvoid main() {}\n")
    import mgl_gi.gl.preprocess as pre
    monkeypatch.setattr(pre, "glsl_dir", lambda: tmp_path)
    with pytest.raises(ShaderError) as info:
        ShaderCache(gl_ctx, entry="compute").get("stage.glsl")
    assert "stage.glsl" in str(info.value) and "lib/broken.glsl:2" in str(info.value)


def test_unknown_backend_is_one_clear_line():
    with pytest.raises(GLContextError) as info:
        create_context(backend="no-such-backend")
    msg = str(info.value)
    assert "\n" not in msg and "no-such-backend" in msg and "egl, osmesa" in msg


def test_too_new_gl_is_a_clear_error():
    with pytest.raises(GLContextError, match="OpenGL 9.9 is required"):
        create_context(require=990)


def test_compute_and_fragment_entries_agree(gl_ctx, scenes_dir, monkeypatch):
    """The entry point is an implementation detail: both give the same image, bit for bit."""
    scene = mgl_gi.load_scene(scenes_dir / "glossy.toml")
    images = {}
    for entry in ("compute", "fragment"):
        monkeypatch.setenv("MGL_GI_ENTRY", entry)
        r = mgl_gi.Renderer(scene, width=40, height=24, spp=2, ctx=gl_ctx)
        images[entry] = r.render()["color"]
        r.release()
    assert np.array_equal(images["compute"], images["fragment"])


def test_a_released_context_does_not_stop_the_others(gl_ctx, scenes_dir):
    """Releasing a context (another Renderer's, or create_context's probe after a refusal)
    leaves no context current in EGL; every Pipeline call makes its own current again."""
    scene = mgl_gi.load_scene(scenes_dir / "cornell.toml")
    before = mgl_gi.Renderer(scene, width=24, height=16, denoise="none", ctx=gl_ctx).render(0)["color"]
    assert before.max() > 0
    other = mgl_gi.Renderer(scene, width=24, height=16, denoise="none")   # its own context, now current
    assert np.array_equal(other.render(0)["color"], before)
    other.release()
    other.ctx.release()                                                  # nothing is current now
    with pytest.raises(GLContextError):                                  # a refused context, and its probe
        create_context(require=990)
    after = mgl_gi.Renderer(scene, width=24, height=16, denoise="none", ctx=gl_ctx).render(0)["color"]
    assert np.array_equal(after, before)


# ---------------------------------------------------------------- outputs (lib/outputs.glsl) ----

from mgl_gi.errors import MglGiError  # noqa: E402
from mgl_gi.gl.preprocess import active_lines  # noqa: E402


def test_active_lines_follow_the_conditional_directives():
    src = "\n".join(["#version 430", "#define A 1", "#define B 0", "#ifdef A", "a", "#else", "not_a", "#endif",
                     "#if B || defined(C)", "b_or_c", "#elif A && !defined(C)", "elif", "#else", "else", "#endif",
                     "#ifndef A", "#ifdef A", "nested", "#endif", "#else", "#undef A", "#endif",
                     "#ifdef A", "a_after_undef", "#endif", "#if (A + 1) == 1", "arith", "#endif"])
    assert active_lines(src) == ["a", "elif", "arith"]


def test_active_lines_refuse_what_they_cannot_evaluate():
    with pytest.raises(ShaderError, match="cannot evaluate"):
        active_lines("#if A ? 1 : 0\nx\n#endif\n")


_OUT_STAGE = """#include "lib/common.glsl"
#include "lib/outputs.glsl"
uniform sampler2D u_src;
OUTPUT(rgba32f, a)
OUTPUT(rgba8, b)
#ifdef WITH_C
OUTPUT(r32f, c)
#endif
void shade(ivec2 pixel) {
    vec4 v = texelFetch(u_src, pixel, 0);
    STORE(a, pixel, v * 2.0 + vec4(pixel, 0.0, 0.0));
    STORE(b, pixel, v);
#ifdef WITH_C
    STORE(c, pixel, vec4(-v.x));
#endif
}
#include "lib/entry.glsl"
"""


@pytest.fixture
def out_stage(tmp_path, monkeypatch):
    from mgl_gi.resources import glsl_dir
    (tmp_path / "lib").symlink_to(glsl_dir() / "lib")
    (tmp_path / "out_stage.glsl").write_text(_OUT_STAGE)
    import mgl_gi.gl.preprocess as pre
    monkeypatch.setattr(pre, "glsl_dir", lambda: tmp_path)
    return "out_stage.glsl"


def _tex(ctx, comps, dtype, data=None):
    t = ctx.texture((7, 5), comps, dtype=dtype)
    if data is not None:
        t.write(data.tobytes())
    return t


@pytest.mark.parametrize("with_c", [False, True])
def test_outputs_are_attachments_on_the_fragment_entry_and_images_on_compute(gl_ctx, out_stage, with_c):
    """The same OUTPUT()/STORE() source writes the same bytes on both entries; on the fragment
    entry the outputs are colour attachments (no image uniform), a compiled-out one is none."""
    rng = np.random.default_rng(1)
    src = rng.uniform(-0.2, 1.2, (5, 7, 4)).astype(np.float32)
    defines = {"WITH_C": 1} if with_c else {}
    results = {}
    for entry in ("compute", "fragment"):
        prog = ShaderCache(gl_ctx, entry=entry).get(out_stage, defines)
        outs = {"a": _tex(gl_ctx, 4, "f4"), "b": _tex(gl_ctx, 4, "f1"), "c": _tex(gl_ctx, 1, "f4")}
        call = prog.call().read_as("u_src", _tex(gl_ctx, 4, "f4", src))
        for name in ("a", "b") + (("c",) if with_c else ()):
            call.write_as(f"img_{name}", outs[name])
        call.dispatch(7, 5)
        results[entry] = {n: t.read() for n, t in outs.items()}
        expected = {"img_a", "img_b"} | ({"img_c"} if with_c else set())
        if entry == "fragment":
            assert prog.attachments == expected and not prog.images
        else:
            assert prog.images == expected and not prog.attachments
        assert prog.image_formats["img_b"] == "rgba8"
    assert results["compute"] == results["fragment"]
    a = np.frombuffer(results["fragment"]["a"], np.float32).reshape(5, 7, 4)
    assert np.allclose(a[2, 3], src[2, 3] * 2 + [3, 2, 0, 0])        # texel (x=3, y=2): really this shader's value


def test_an_unattached_output_and_a_feedback_loop_are_refused(gl_ctx, out_stage):
    prog = ShaderCache(gl_ctx, entry="fragment").get(out_stage)
    a, b = _tex(gl_ctx, 4, "f4"), _tex(gl_ctx, 4, "f1")
    with pytest.raises(MglGiError, match="img_b have no texture attached"):
        prog.call().read_as("u_src", _tex(gl_ctx, 4, "f4")).write_as("img_a", a).dispatch(7, 5)
    with pytest.raises(MglGiError, match="feedback loop"):
        prog.call().read_as("u_src", a).write_as("img_a", a).write_as("img_b", b).dispatch(7, 5)


_UINT_STAGE = """#include "lib/common.glsl"
#include "lib/outputs.glsl"
OUTPUT(rgba32f, a)
OUTPUT_UINT(rgba32ui, u)
OUTPUT_UINT(rgba32ui, v)
void shade(ivec2 pixel) {
    STORE(a, pixel, vec4(pixel, 0.5, 1.0));
    STORE(u, pixel, uvec4(pixel, 7u, 0xFFFFFFFFu));
    STORE(v, pixel, uvec4(9u, pixel.yx, 123456789u));
}
#include "lib/entry.glsl"
"""


def test_unsigned_integer_outputs_after_another_output_land_in_their_own_buffers(gl_ctx, tmp_path, monkeypatch):
    """Two OUTPUT_UINTs after a float OUTPUT: each writes its own texture on both entries. On
    the compute entry an image's unit comes from its declaration (layout binding): moderngl
    5.13 cannot set a uimage2D uniform's unit (it stayed 0, so both uint images stored into
    the float output's texture, unit 0)."""
    from mgl_gi.resources import glsl_dir
    (tmp_path / "lib").symlink_to(glsl_dir() / "lib")
    (tmp_path / "uint_stage.glsl").write_text(_UINT_STAGE)
    import mgl_gi.gl.preprocess as pre
    monkeypatch.setattr(pre, "glsl_dir", lambda: tmp_path)
    w, h = 7, 5
    ys, xs = np.mgrid[0:h, 0:w]
    want_a = np.stack([xs, ys, np.full((h, w), 0.5), np.ones((h, w))], -1).astype(np.float32)
    want_u = np.stack([xs, ys, np.full((h, w), 7), np.full((h, w), 0xFFFFFFFF)], -1).astype(np.uint32)
    want_v = np.stack([np.full((h, w), 9), ys, xs, np.full((h, w), 123456789)], -1).astype(np.uint32)
    for entry in ("compute", "fragment"):
        prog = ShaderCache(gl_ctx, entry=entry).get("uint_stage.glsl")
        a, u, v = _tex(gl_ctx, 4, "f4"), _tex(gl_ctx, 4, "u4"), _tex(gl_ctx, 4, "u4")
        prog.call().write_as("img_a", a).write_as("img_u", u).write_as("img_v", v).dispatch(w, h)
        assert np.array_equal(np.frombuffer(a.read(), np.float32).reshape(h, w, 4), want_a), entry
        assert np.array_equal(np.frombuffer(u.read(), np.uint32).reshape(h, w, 4), want_u), entry
        assert np.array_equal(np.frombuffer(v.read(), np.uint32).reshape(h, w, 4), want_v), entry


def test_more_outputs_than_draw_buffers_is_a_clear_error(gl_ctx, tmp_path, monkeypatch):
    from mgl_gi.resources import glsl_dir
    (tmp_path / "lib").symlink_to(glsl_dir() / "lib")
    decls = "".join(f"OUTPUT(r32f, o{i})\n" for i in range(9))
    stores = "".join(f"STORE(o{i}, pixel, vec4(1.0));\n" for i in range(9))
    (tmp_path / "nine.glsl").write_text(f'#include "lib/common.glsl"\n#include "lib/outputs.glsl"\n{decls}'
                                        f'void shade(ivec2 pixel) {{\n{stores}}}\n#include "lib/entry.glsl"\n')
    import mgl_gi.gl.preprocess as pre
    monkeypatch.setattr(pre, "glsl_dir", lambda: tmp_path)
    with pytest.raises(ShaderError, match="9 OUTPUTs.*at most 8"):
        ShaderCache(gl_ctx, entry="fragment").get("nine.glsl")
    assert ShaderCache(gl_ctx, entry="compute").get("nine.glsl").images == {f"img_o{i}" for i in range(9)}


def test_attachment_framebuffers_are_cached_and_freed_with_their_textures(gl_ctx):
    from mgl_gi.gl.dispatch import attachment_framebuffer, forget_framebuffers
    a, b = _tex(gl_ctx, 4, "f4"), _tex(gl_ctx, 1, "f4")
    fbo = attachment_framebuffer(gl_ctx, [a, b])
    assert attachment_framebuffer(gl_ctx, [a, b]) is fbo and attachment_framebuffer(gl_ctx, [b, a]) is not fbo
    forget_framebuffers(gl_ctx, [a])
    assert not any(a in held for _, held in gl_ctx._mgl_gi_attachment_fbos.values())
    b.release()
    attachment_framebuffer(gl_ctx, [_tex(gl_ctx, 4, "f4")])                # a miss drops released ones
    assert not any(b in held for _, held in gl_ctx._mgl_gi_attachment_fbos.values())


@pytest.mark.parametrize("decl, ok", [("OUTPUT(rgba32f, a)", True), ("OUTPUT_UINT(rgba32ui, a)", True),
                                      ("OUTPUT(rgba32ui, a)", False), ("OUTPUT_UINT(rgba16f, a)", False)])
def test_an_output_macro_matches_its_format(decl, ok):
    """An integer buffer's output is OUTPUT_UINT (a uvec4), every other OUTPUT (a vec4): the
    other way round the attachment receives the wrong type (undefined values), so the
    dispatcher's declaration scan refuses it."""
    from mgl_gi.gl.dispatch import declared_outputs
    from mgl_gi.errors import ShaderError
    if ok:
        assert declared_outputs(decl + "\n") == ["a"]
    else:
        with pytest.raises(ShaderError, match="OUTPUT_UINT"):
            declared_outputs(decl + "\n")

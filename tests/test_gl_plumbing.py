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

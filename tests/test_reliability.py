"""Issue 11: every bad input gets one clear line, nothing a user owns is overwritten or lost.

One section per class of the issue; each test fails without its fix. Images are 8x8 to
32x18; commands run in-process through `mgl_gi.cli.main` (fast) except where a fresh
interpreter matters (the traceback switch through the environment).
"""
from __future__ import annotations

import argparse
import gc
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mgl_gi
from mgl_gi import capacity, io
from mgl_gi.cli import build_parser, main
from mgl_gi.errors import MglGiError, SceneError, SceneWarning

ROOT = Path(__file__).resolve().parent.parent
CORNELL = ROOT / "scenes" / "cornell.toml"
TINY = ["--width", "8", "--height", "8", "-q"]


@pytest.fixture
def scene_copy(tmp_path):
    """The Cornell box copied into tmp_path (a file the user owns)."""
    path = tmp_path / "s.toml"
    shutil.copy(CORNELL, path)
    return path


@pytest.fixture
def no_render(monkeypatch):
    """Makes constructing a Renderer fail loudly: a check that must come before rendering."""
    import mgl_gi.pipeline

    class NoRenderer:
        def __init__(self, *a, **k):
            raise AssertionError("the command started rendering before refusing its arguments")
    monkeypatch.setattr(mgl_gi.pipeline, "Renderer", NoRenderer)


def _one_error_line(capsys, *words) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


# ---------------------------------------------------------- 1. outputs that destroy inputs ------

def test_stats_never_overwrites_the_scene_file(tmp_path, capsys, no_render):
    """A TOML scene named s.json passes the extension rule: the input check must stop it."""
    scene = tmp_path / "s.json"
    shutil.copy(CORNELL, scene)
    before = scene.read_bytes()
    assert main(["render", str(scene), *TINY, "--out", str(tmp_path / "o.png"), "--stats", str(scene)]) == 2
    _one_error_line(capsys, "--stats", "scene file")
    assert scene.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.json"]


def test_stats_through_a_link_to_the_scene_is_refused(scene_copy, tmp_path, capsys, no_render):
    link = tmp_path / "stats.json"
    link.symlink_to(scene_copy)
    before = scene_copy.read_bytes()
    assert main(["render", str(scene_copy), *TINY, "--out", str(tmp_path / "o.png"), "--stats", str(link)]) == 2
    _one_error_line(capsys, "--stats", "scene file")
    assert scene_copy.read_bytes() == before


@pytest.mark.parametrize("stats, words", [("s.toml", "must end in .json"), ("o.png", "must end in .json"),
                                          ("somedir", "is a folder")])
def test_stats_must_be_a_new_json_file(scene_copy, tmp_path, capsys, no_render, stats, words):
    (tmp_path / "somedir").mkdir()
    (tmp_path / "o.png").write_bytes(b"the user's image")
    assert main(["render", str(scene_copy), *TINY, "--out", str(tmp_path / "o.png"),
                 "--stats", str(tmp_path / stats)]) == 2
    _one_error_line(capsys, "--stats", words)
    assert (tmp_path / "o.png").read_bytes() == b"the user's image"


def test_outputs_of_one_command_may_not_share_a_file(tmp_path):
    with pytest.raises(io.OutputError, match="is also the --out file"):
        io.check_outputs([("--out", tmp_path / "a.png", (".png",)), ("--screenshot", tmp_path / "a.png", (".png",))])


def test_viewer_output_may_not_be_the_scene(scene_copy, capsys):
    from mgl_gi.viewer import main as view_main
    before = scene_copy.read_bytes()
    assert view_main([str(scene_copy), "--camera-file", str(scene_copy)]) == 2
    _one_error_line(capsys, "--camera-file", "scene file")
    assert scene_copy.read_bytes() == before


# ---------------------------------------------------------------- 2. sequences that lose frames ------

def test_unknown_template_field_is_named(scene_copy, tmp_path, capsys, no_render):
    assert main(["render", str(scene_copy), *TINY, "--frames", "2", "--out", str(tmp_path / "o_{x}.png")]) == 2
    _one_error_line(capsys, "unknown field {x}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_frames_that_would_share_a_file_are_refused():
    # {frame!s:.1} keeps the first digit: frames 1 and 10 would land in one file
    with pytest.raises(io.OutputError, match="frames 1 and 10 would both be written to o_1.npy"):
        io.sequence_paths("o_{frame!s:.1}.npy", 11)


def test_escaped_braces_are_no_field_and_get_the_suffix(scene_copy, tmp_path):
    """'{{frame}}' is a literal name, not a field: two frames must still be two files."""
    out = str(tmp_path / "o_{{frame}}.npy")
    assert main(["render", str(scene_copy), *TINY, "--frames", "2", "--out", out]) == 0
    assert sorted(p.name for p in tmp_path.glob("o_*")) == ["o_{frame}_0000.npy", "o_{frame}_0001.npy"]


def test_interrupted_sequence_says_what_it_wrote(scene_copy, tmp_path, capsys, monkeypatch):
    import mgl_gi.pipeline
    real = mgl_gi.pipeline.Renderer.render

    def render(self, frame=0, **kw):
        if frame == 2:
            raise KeyboardInterrupt
        return real(self, frame, **kw)
    monkeypatch.setattr(mgl_gi.pipeline.Renderer, "render", render)
    assert main(["render", str(scene_copy), *TINY, "--frames", "4", "--out", str(tmp_path / "f.npy")]) == 130
    line = _one_error_line(capsys, "interrupted", "frames 0..1 of 4 written")
    assert "f_0000.npy" in line and "f_0001.npy" in line
    assert sorted(p.name for p in tmp_path.glob("f_*")) == ["f_0000.npy", "f_0001.npy"]


# ------------------------------------------------------------------ 3. sizes that cannot work ------

@pytest.mark.parametrize("option, value, key", [("--width", "16385", "width"), ("--bounces", "1000", "bounces"),
                                                ("--seed", "4294967296", "seed"), ("--spp", "0", "spp")])
def test_cli_takes_what_the_scene_file_takes(tmp_path, capsys, no_render, option, value, key):
    """The same limit and the same words as the file's `[render]` table."""
    assert main(["render", str(CORNELL), *TINY, option, value]) == 2
    line = _one_error_line(capsys, f"argument {option}")
    bad = tmp_path / "bad.toml"
    bad.write_text(f"[render]\n{key} = {value}\n")
    with pytest.raises(SceneError) as info:
        mgl_gi.load_scene(bad)
    expected = str(info.value).split(f"render.{key}: ", 1)[1]      # "expected an integer <= 16384, found 16385"
    assert expected in line, (expected, line)


def test_memory_is_checked_before_anything_is_allocated(monkeypatch):
    """4096x4096 needs gigabytes; with 1 GiB free it is refused in the constructor, in one line,
    and the context it made is destroyed again."""
    import mgl_gi.pipeline
    made = []
    real = mgl_gi.pipeline.create_context
    monkeypatch.setattr(mgl_gi.pipeline, "create_context", lambda **kw: made.append(real(**kw)) or made[-1])
    monkeypatch.setattr(capacity, "host_memory_available", lambda: 1 << 30)
    with pytest.raises(capacity.CapacityError) as info:
        mgl_gi.Renderer(str(CORNELL), width=4096, height=4096)
    msg = str(info.value)
    assert msg.startswith("4096x4096 needs about") and "1.0 GiB free" in msg and "\n" not in msg
    assert type(made[0].mglo).__name__ == "InvalidObject"


def test_gl_size_limit_is_checked(gl_ctx, monkeypatch):
    info = {"GL_MAX_TEXTURE_SIZE": 8192, "GL_MAX_FRAMEBUFFER_WIDTH": 8192, "GL_MAX_FRAMEBUFFER_HEIGHT": 4096,
            "GL_MAX_VIEWPORT_DIMS": (16384, 16384), "GL_RENDERER": "a small driver"}
    assert capacity.gl_image_limit(info)[:2] == (8192, 4096)
    with pytest.raises(capacity.CapacityError, match=r"8193x10 is larger than this GL driver allows "
                                                     r"\(8192x4096: GL_MAX_TEXTURE_SIZE"):
        capacity.check_image_size(8193, 10, info)
    capacity.check_image_size(8192, 4096, info)
    # the pipeline asks the driver through the same function
    monkeypatch.setattr(capacity, "gl_image_limit", lambda info: (16, 16, ["GL_MAX_TEXTURE_SIZE"]))
    with pytest.raises(capacity.CapacityError, match="17x8 is larger"):
        mgl_gi.Renderer(str(CORNELL), width=17, height=8, ctx=gl_ctx)


def test_gpu_memory_query_reaches_the_driver(gl_ctx):
    """The ctypes path the NVX/ATI memory query takes, checked on a limit moderngl also reads
    (llvmpipe answers neither memory extension, so the query itself says None here)."""
    import ctypes

    from mgl_gi.gl.context import make_current
    from mgl_gi.gl.memory import _get_integerv, gpu_memory_free
    make_current(gl_ctx)
    out = (ctypes.c_int * 1)()
    _get_integerv()(0x0D33, out)                       # GL_MAX_TEXTURE_SIZE
    assert out[0] == gl_ctx.info["GL_MAX_TEXTURE_SIZE"]
    free = gpu_memory_free(gl_ctx)
    assert free is None if not ({"GL_NVX_gpu_memory_info", "GL_ATI_meminfo"} & set(gl_ctx.extensions)) else free > 0


@pytest.mark.parametrize("denoise", ["rnlm", "svgf", "none"])
def test_memory_estimate_covers_the_buffers_made(gl_ctx, denoise):
    """The estimate counts the buffers the selected passes declare, which is the pool they
    make (the frame graph's specs) plus the fragment entry's framebuffer byte; 1.25x bounds
    it, and below 1x would let a render pass the check and fail later."""
    r = mgl_gi.Renderer(str(CORNELL), width=32, height=18, denoise=denoise, ctx=gl_ctx)
    device, _, _ = r.pipeline.memory_needed()
    r.render(0)
    r.render(1)
    stored, _ = r.pipeline.buffers.bytes_per_pixel(r.pipeline.buffers.names())
    actual = stored * 32 * 18
    r.release()
    assert actual <= device <= 1.25 * actual, (actual, device)


# --------------------------------------------------------------- 4. writes that fail after the work ------

def test_output_under_a_file_fails_before_rendering(scene_copy, tmp_path, capsys, no_render):
    (tmp_path / "notes.txt").write_text("the user's notes")
    out = tmp_path / "notes.txt" / "x.png"
    assert main(["render", str(scene_copy), *TINY, "--out", str(out)]) == 2
    line = _one_error_line(capsys, str(out), "is a file, not a folder")
    assert ".tmp" not in line


def test_output_in_a_folder_that_refuses_files(scene_copy, tmp_path, capsys, no_render, monkeypatch):
    ro = tmp_path / "ro"
    ro.mkdir()
    if os.geteuid() != 0:
        ro.chmod(0o555)
    else:                                  # root writes anywhere: make the folder refuse the probe file
        import tempfile
        real = tempfile.mkstemp

        def mkstemp(*a, dir=None, **k):
            if dir is not None and Path(dir) == ro:
                raise PermissionError(13, "Permission denied")
            return real(*a, dir=dir, **k)
        monkeypatch.setattr(tempfile, "mkstemp", mkstemp)
    try:
        assert main(["render", str(scene_copy), *TINY, "--out", str(ro / "x.png")]) == 2
        line = _one_error_line(capsys, str(ro / "x.png"), "Permission denied")
        assert ".tmp" not in line
    finally:
        ro.chmod(0o755)


def test_a_late_write_error_names_the_users_path(tmp_path):
    """A folder that exists but takes no new file (checked only by check_outputs): the writer's
    error must name the path given, not its hidden temporary file."""
    if os.geteuid() == 0 and os.path.isdir("/proc/self"):
        target = Path("/proc/mgl_gi_x.png")            # root may write anywhere but in /proc
    else:
        (tmp_path / "ro").mkdir(mode=0o555)
        target = tmp_path / "ro" / "x.png"
    with pytest.raises(io.OutputError) as info:
        io.write_png(target, np.zeros((2, 2, 3), np.uint8))
    assert str(info.value).startswith(f"{target}: could not write PNG") and ".tmp" not in str(info.value)


def test_a_long_but_legal_name_can_be_written(tmp_path):
    """250 bytes is within the usual 255: the temporary file beside it must fit too."""
    path = tmp_path / ("n" * 246 + ".png")
    io.write_png(path, np.zeros((2, 2, 3), np.uint8))
    assert os.listdir(tmp_path) == [path.name]


# ------------------------------------------------------------- 5. the Python API trusts its arguments ------

@pytest.mark.parametrize("kw, option, value", [
    ({"spp": 0}, "--spp", "0"), ({"width": -1}, "--width", "-1"), ({"bounces": 17}, "--bounces", "17"),
    ({"seed": 2 ** 32}, "--seed", str(2 ** 32)), ({"exposure": float("inf")}, "--exposure", "inf")])
def test_renderer_says_what_the_cli_says(gl_ctx, capsys, kw, option, value, no_render):
    with pytest.raises(MglGiError) as info:
        mgl_gi.Renderer(mgl_gi.load_scene(CORNELL), ctx=gl_ctx, **kw)
    api = str(info.value)
    assert main(["render", str(CORNELL), *TINY, option, value]) == 2
    line = _one_error_line(capsys)
    assert api.split(": ", 1)[1] in line, (api, line)          # "expected an integer >= 1, found 0"


@pytest.mark.parametrize("kw, words", [({"width": 8.5}, "width: expected an integer"),
                                       ({"jitter": "yes"}, "jitter: expected True, False or None"),
                                       ({"pass_params": {"ssao": {"enabled": True}}}, "expected Ssao.Params"),
                                       ({"ctx": "gl"}, "ctx: expected a moderngl.Context")])
def test_renderer_rejects_bad_types(kw, words):
    with pytest.raises(MglGiError, match=words):
        mgl_gi.Renderer(mgl_gi.load_scene(CORNELL), **{"width": 8, "height": 8, "ctx": None, **kw})


def test_renderer_takes_a_path_and_says_what_else_it_wants(gl_ctx):
    with mgl_gi.Renderer(str(CORNELL), width=8, height=8, ctx=gl_ctx) as r:
        assert r.render(0)["color"].shape == (8, 8, 3)
    with pytest.raises(MglGiError, match=r"expected a Scene \(mgl_gi.load_scene\(path\)\) or the path"):
        mgl_gi.Renderer(42)


def test_a_released_renderer_refuses_to_render(gl_ctx):
    r = mgl_gi.Renderer(str(CORNELL), width=8, height=8, ctx=gl_ctx)
    r.render(0)
    r.release()
    r.release()                                # twice is harmless
    with pytest.raises(MglGiError, match="released"):
        r.render(1)
    with pytest.raises(MglGiError, match="released"):
        r.pipeline.render_frame(1)


def test_unknown_aov_name_is_an_error(gl_ctx):
    with mgl_gi.Renderer(str(CORNELL), width=8, height=8, ctx=gl_ctx) as r:
        with pytest.raises(MglGiError, match="unknown buffer.*'albdeo'"):
            r.render(0, aovs=("albdeo",))


# ------------------------------------------------------------------------ 6. resources that leak ------

def _rss_mib() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20


@pytest.mark.parametrize("shared", [False, True], ids=["own_context", "callers_context"])
def test_fifty_render_release_cycles_stay_bounded(gl_ctx, shared):
    """Before the fix a cycle kept ~12.5 MB (its own context never destroyed) or ~8.7 MB (its
    programs left in the caller's context): 45 cycles after a warm-up of 5 grew by 390-560 MB.
    Measured since: 0.06-0.13 MB a cycle. 40 MB over 45 cycles (0.9 MB a cycle) leaves room for
    the allocator's noise and still catches a leak a tenth the size of the old one."""
    scene = mgl_gi.load_scene(CORNELL)
    ctx = gl_ctx if shared else None
    for cycle in range(50):
        r = mgl_gi.Renderer(scene, width=32, height=18, ctx=ctx)
        r.render(0)
        r.release()
        del r
        gc.collect()
        if cycle == 4:
            start = _rss_mib()
    growth = _rss_mib() - start
    assert growth < 40.0, f"RSS grew {growth:.1f} MiB over 45 render/release cycles"


def test_release_destroys_only_the_context_it_made(gl_ctx):
    with mgl_gi.Renderer(str(CORNELL), width=8, height=8) as own:
        own.render(0)
    assert type(own.ctx.mglo).__name__ == "InvalidObject"
    with mgl_gi.Renderer(str(CORNELL), width=8, height=8, ctx=gl_ctx) as borrowed:
        borrowed.render(0)
    assert type(gl_ctx.mglo).__name__ != "InvalidObject"
    with mgl_gi.pipeline.Pipeline(borrowed.scene, borrowed.settings, gl_ctx) as p:   # a context manager too
        p.render_frame(0)
    assert p._released and type(gl_ctx.mglo).__name__ != "InvalidObject"


# ------------------------------------------------------------- 7. values that make garbage silently ------

@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "33"])
def test_exposure_must_be_finite_and_in_range(capsys, no_render, value):
    assert main(["render", str(CORNELL), *TINY, f"--exposure={value}"]) == 2
    _one_error_line(capsys, "--exposure", "found")


def test_an_empty_scene_says_what_is_missing(tmp_path, capsys):
    empty = tmp_path / "empty.toml"
    empty.write_text("")
    assert main(["render", str(empty), *TINY, "--out", str(tmp_path / "e.png")]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "no [[objects]]" in err and "nothing emits light" in err and str(empty) in err
    with pytest.warns(SceneWarning) as caught:
        mgl_gi.Renderer(str(empty), width=8, height=8).release()
    assert ["no [[objects]]" in str(w.message) for w in caught] == [True, False]
    assert "nothing emits light" in str(caught[1].message)


# ------------------------------------------------------------ 8. tracebacks where one line was promised ------

def test_over_long_scene_name_is_one_line(tmp_path, capsys):
    assert main(["render", str(tmp_path / ("a" * 300 + ".toml")), *TINY]) == 2
    _one_error_line(capsys, "<file>", "File name too long")


def test_over_long_mesh_name_is_one_line(tmp_path):
    scene = tmp_path / "m.toml"
    scene.write_text(CORNELL.read_text() + f'\n[[objects]]\nshape = "mesh"\nfile = "{"m" * 300}.obj"\n'
                     'material = "white"\n')
    with pytest.raises(SceneError, match=r"objects\[\d+\]\.file: .*File name too long"):
        mgl_gi.load_scene(scene)


def test_over_long_output_name_is_one_line(capsys, no_render, tmp_path):
    assert main(["render", str(CORNELL), *TINY, "--out", str(tmp_path / ("o" * 300 + ".png"))]) == 2
    _one_error_line(capsys, "longer than the file system allows")


@pytest.fixture
def broken_render(monkeypatch):
    import mgl_gi.cli

    def boom(*a, **k):
        raise RuntimeError("an unforeseen failure")
    monkeypatch.setattr(mgl_gi.cli, "_render_frames", boom)


def test_unexpected_error_is_one_line(capsys, broken_render, monkeypatch, tmp_path):
    monkeypatch.delenv("MGL_GI_DEBUG", raising=False)
    assert main(["render", str(CORNELL), *TINY, "--out", str(tmp_path / "o.png")]) == 1
    _one_error_line(capsys, "unexpected RuntimeError: an unforeseen failure", "--debug")


@pytest.mark.parametrize("how", ["top_level_flag", "command_flag", "environment"])
def test_debug_shows_the_traceback(capsys, broken_render, monkeypatch, tmp_path, how):
    args = ["render", str(CORNELL), *TINY, "--out", str(tmp_path / "o.png")]
    monkeypatch.delenv("MGL_GI_DEBUG", raising=False)
    if how == "top_level_flag":
        args = ["--debug"] + args
    elif how == "command_flag":
        args = args + ["--debug"]
    else:
        monkeypatch.setenv("MGL_GI_DEBUG", "1")
    assert main(args) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err and "an unforeseen failure" in err


def test_bad_arguments_are_one_line_not_the_usage(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "mgl_gi", "render", "--width", "x"], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "argument --width: expected an integer (1..16384), found 'x'" in proc.stderr


# ------------------------------------------------------------------------ 9. a missing dependency ------

def test_a_latin1_comment_in_an_obj_loads(tmp_path):
    from mgl_gi.scene.mesh import load_mesh_file
    path = tmp_path / "latin.obj"
    path.write_bytes(b"# caf\xe9 cr\xe8me\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    assert load_mesh_file(path).num_triangles == 1


@pytest.mark.parametrize("name, data", [("bad.obj", b"v 0 0 0\nv 1 x 0\nf 1 2 9\n\xff\xfe"),
                                        ("bad.stl", bytes(range(256)) * 2)])
def test_a_corrupt_mesh_names_the_file_not_a_module(tmp_path, name, data):
    from mgl_gi.scene.mesh import MeshError, load_mesh_file
    path = tmp_path / name
    path.write_bytes(data)
    with pytest.raises(MeshError) as info:
        load_mesh_file(path)
    assert str(info.value).startswith(str(path)) and "module" not in str(info.value)


def test_a_missing_package_is_named(tmp_path, monkeypatch):
    import trimesh

    from mgl_gi.scene.mesh import MeshError, load_mesh_file

    def missing(*a, **k):
        raise ModuleNotFoundError("No module named 'charset_normalizer'", name="charset_normalizer")
    monkeypatch.setattr(trimesh, "load_scene", missing)
    path = tmp_path / "x.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(MeshError, match="pip install charset_normalizer"):
        load_mesh_file(path)


# ---------------------------------------------------------------- 10. compare on broken references ------

def _npy(tmp_path, name, a):
    path = tmp_path / name
    np.save(path, np.asarray(a, np.float32))
    return str(path)


def test_compare_refuses_two_nan_images(tmp_path, capsys):
    from mgl_gi.compare import main as compare_main
    nan = _npy(tmp_path, "nan.npy", np.full((4, 4, 3), np.nan))
    assert compare_main([nan, nan, "--json"]) == 2
    cap = capsys.readouterr()
    assert cap.out == "" and "16 of 16 pixels are NaN or infinite" in cap.err
    assert len(cap.err.strip().splitlines()) == 1


def test_compare_refuses_a_mostly_infinite_test(tmp_path, capsys):
    from mgl_gi.compare import main as compare_main
    a = np.ones((4, 4, 3))
    a[:3] = np.inf                            # 12 of 16 pixels
    assert compare_main([_npy(tmp_path, "t.npy", a), _npy(tmp_path, "r.npy", np.ones((4, 4, 3)))]) == 2
    assert "12 of 16 pixels" in capsys.readouterr().err


def test_compare_counts_nonfinite_reference_pixels(tmp_path, capsys):
    from mgl_gi.compare import main as compare_main
    ref = np.ones((4, 4, 3))
    ref[0, 0, 1] = np.nan
    ref_path = _npy(tmp_path, "r.npy", ref)
    assert compare_main([_npy(tmp_path, "t.npy", np.ones((4, 4, 3))), ref_path, "--json"]) == 0
    cap = capsys.readouterr()
    doc = json.loads(cap.out)
    assert doc["nonfinite_ref_pixels"] == 1 and doc["nonfinite_test_pixels"] == 0
    assert "warning" in cap.err and ref_path in cap.err


def test_compare_names_both_shapes(tmp_path, capsys):
    from mgl_gi.compare import main as compare_main
    assert compare_main([_npy(tmp_path, "g.npy", np.ones((4, 4))), _npy(tmp_path, "c.npy", np.ones((4, 4, 3)))]) == 2
    err = capsys.readouterr().err
    assert "4x4 (H x W, one channel)" in err and "4x4x3 (H x W x C)" in err


# -------------------------------------------------------------------- built-in names and --help ------

def test_render_takes_a_builtin_scene_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)                 # no file called "cornell" here
    assert main(["render", "cornell", *TINY, "--out", "b.png"]) == 0
    assert (tmp_path / "b.png").is_file()


def test_an_unknown_scene_lists_the_builtin_ones(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["render", "cornel", *TINY]) == 2
    _one_error_line(capsys, "cornel", "built-in scene", "cornell", "paper_room")


def _subparsers():
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return action.choices


@pytest.mark.parametrize("command", ["render", "view"])
def test_help_states_limits_and_defaults_of_every_numeric_option(command):
    p = _subparsers()[command]
    numeric = [a for a in p._actions if a.type in (int, float) or hasattr(a.type, "limit")]
    assert numeric
    for a in numeric:
        assert hasattr(a.type, "limit"), f"{a.option_strings} is not checked against a shared limit"
        assert a.type.limit.range_text() in a.help and "default" in a.help, (a.option_strings, a.help)
    if command == "render":
        out = next(a for a in p._actions if "--out" in a.option_strings)
        assert "_0000" in out.help


def test_render_and_view_share_their_options():
    render, view = _subparsers()["render"], _subparsers()["view"]
    shared = ("scene", "width", "height", "spp", "bounces", "seed", "denoise", "jitter", "exposure", "tonemap")
    for dest in shared:
        a = next(x for x in render._actions if x.dest == dest)
        b = next(x for x in view._actions if x.dest == dest)
        # the scene's help differs only in each command's default scene
        help_a, help_b = (x.help.split("; default")[0] if dest == "scene" else x.help for x in (a, b))
        assert (a.option_strings, help_a, a.choices) == (b.option_strings, help_b, b.choices), dest
        assert getattr(a.type, "limit", a.type) == getattr(b.type, "limit", b.type), dest


@pytest.mark.parametrize("spp", [1, 4])
def test_viewer_and_renderer_apply_the_same_rules(gl_ctx, spp):
    """jitter when spp > 1, rnlm at 1 spp: one function (settings.frame_settings) for both."""
    from mgl_gi.viewer import _settings
    scene = mgl_gi.load_scene(CORNELL).with_render(width=8, height=8, spp=spp)
    with mgl_gi.Renderer(scene, ctx=gl_ctx) as r:
        assert _settings(scene, None, 0.0, "clamp") == r.settings
    assert r.settings.jitter == (spp > 1) and r.settings.denoise == ("rnlm" if spp == 1 else "none")


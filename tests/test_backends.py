"""The headless backends, EGL and OSMesa: the same image from each, switching between live
contexts of both, the choice (argument, MGL_GI_BACKEND, auto's fallback), one-line errors,
and OSMesa contexts in Dask workers."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import mgl_gi
from mgl_gi.errors import GLContextError, MglGiError
from mgl_gi.gl import context as glc
from mgl_gi.gl.context import create_context, make_current, release_context

from conftest import ROOT, SCENES, missing, require
from gl_backends import BACKENDS


def _context(backend):
    try:
        return create_context(backend=backend)
    except GLContextError as e:
        missing(f"no {backend} context on this machine: {e}")


@pytest.fixture(scope="module")
def contexts():
    ctxs = {b: _context(b) for b in BACKENDS}
    yield ctxs
    for c in ctxs.values():
        release_context(c)


# Each configuration runs a different set of passes over several frames (history, motion):
# rnlm with SSAO and SSDO on a moving camera and sphere, SVGF on the glossy scene, a
# jittered 2 spp raw estimate of the mesh Cornell box (BVH traversal), the fragment entry.
CONFIGS = {
    "motion-rnlm-ao-do": ("tests/scenes/motion.toml", dict(spp=1, denoise="rnlm"), "ssao+ssdo", None),
    "glossy-svgf": ("scenes/glossy.toml", dict(spp=1, denoise="svgf"), None, None),
    "mesh-raw-2spp": ("scenes/mesh_cornell.toml", dict(spp=2, denoise="none", bounces=3), None, None),
    "cornell-fragment": ("scenes/cornell.toml", dict(spp=1, denoise="rnlm"), None, "fragment"),
}


@pytest.mark.parametrize("name", list(CONFIGS))
def test_both_backends_give_the_same_image_bit_for_bit(contexts, name, monkeypatch):
    """EGL and OSMesa here are the same Mesa build's llvmpipe (same LLVM, same CPU): the same
    shaders compile to the same code, so every buffer must agree bit for bit, not to a
    tolerance. (On a machine whose EGL is a GPU driver they are different renderers and
    nothing says they agree: the test says so and stops.)"""
    from mgl_gi.passes.ssao import Ssao
    from mgl_gi.passes.ssdo import Ssdo
    path, kw, options, entry = CONFIGS[name]
    infos = {b: glc.context_info(c) for b, c in contexts.items()}       # (makes each current to ask it)
    renderers = {b: f"{i['GL_RENDERER']} / {i['GL_VERSION']}" for b, i in infos.items()}
    if len(set(renderers.values())) > 1:
        pytest.skip(f"the backends are different drivers, bit-for-bit agreement is not expected: {renderers}")
    if entry:
        monkeypatch.setenv("MGL_GI_ENTRY", entry)
    params = {"ssao": Ssao.Params(enabled=True), "ssdo": Ssdo.Params(enabled=True)} if options else None
    scene = mgl_gi.load_scene(ROOT / path)
    images = {}
    for backend, ctx in contexts.items():
        r = mgl_gi.Renderer(scene, width=48, height=27, ctx=ctx, pass_params=params, **kw)
        images[backend] = [r.render(f, aovs=("albedo", "normal", "depth", "motion")) for f in range(3)]
        r.release()
    egl, osmesa = images["egl"], images["osmesa"]
    assert egl[-1]["color"].max() > 0
    for f in range(3):
        assert egl[f].keys() == osmesa[f].keys()
        for key in egl[f]:
            a, b = egl[f][key], osmesa[f][key]
            assert np.array_equal(a, b, equal_nan=True), \
                f"frame {f} {key}: {np.sum(a != b)} values differ, largest by {np.nanmax(np.abs(a - b))}"


def test_make_current_switches_between_live_contexts_of_both_backends():
    """Each context holds a buffer of its own bytes under the same GL name; reading it
    through moderngl (which makes nothing current itself) after make_current must give that
    context's bytes, whatever was current before, also after another context is released.
    (libglvnd skips eglMakeCurrent of the EGL context it thinks current, though OSMesa made
    another current since: without the unbind-and-bind in make_current, E after O reads O's.)"""
    ctxs = {"E": _context("egl"), "O1": _context("osmesa"), "O2": _context("osmesa"), "E2": _context("egl")}
    bufs = {}
    for key, ctx in ctxs.items():
        make_current(ctx)
        bufs[key] = ctx.buffer(key.ljust(16, "-").encode())
    assert len({b.glo for b in bufs.values()}) == 1, "the test needs the same GL name in every context"
    for key in ["E", "O1", "E", "O2", "O1", "E2", "O2", "E", "E2", "E", "O1"]:
        make_current(ctxs[key])
        assert bufs[key].read() == key.ljust(16, "-").encode(), f"after make_current({key})"
    release_context(ctxs.pop("O1"))
    release_context(ctxs.pop("E2"))
    for key in ["E", "O2", "E", "O2"]:
        make_current(ctxs[key])
        assert bufs[key].read() == key.ljust(16, "-").encode(), f"after releases, make_current({key})"
    for ctx in ctxs.values():
        release_context(ctx)


@pytest.mark.parametrize("first,second", [("egl", "osmesa"), ("osmesa", "egl"), ("osmesa", "osmesa")])
def test_a_renderer_on_a_context_that_is_not_current(first, second):
    """A Renderer given a context that another one's creation left not current builds its
    buffers and reads the driver's limits on its own context (it makes it current first)."""
    scene = mgl_gi.load_scene(SCENES / "cornell.toml")
    ref = mgl_gi.Renderer(scene, width=24, height=16, denoise="none", backend=first)
    want = ref.render(0)["color"]
    ref.release()
    release_context(ref.ctx)
    mine, other = _context(first), _context(second)      # `other` is current now; `mine` never asked
    r = mgl_gi.Renderer(scene, width=24, height=16, denoise="none", ctx=mine)
    assert np.array_equal(r.render(0)["color"], want)
    r.release()
    for c in (mine, other):
        release_context(c)


def test_renderer_backend_argument_and_environment(monkeypatch):
    scene = mgl_gi.load_scene(SCENES / "cornell.toml")
    r = mgl_gi.Renderer(scene, width=16, height=9, denoise="none", backend="osmesa")
    assert r.ctx.mgl_gi_backend == "osmesa" and r.render(0)["color"].max() > 0
    with pytest.raises(MglGiError, match="not both"):
        mgl_gi.Renderer(scene, width=16, height=9, ctx=r.ctx, backend="egl")
    native = r.ctx.mgl_gi_native
    r.release()                                                   # the renderer made it: destroys it
    assert native.handle is None
    release_context(r.ctx)                                        # again is harmless
    for backend in BACKENDS:
        monkeypatch.setenv("MGL_GI_BACKEND", backend)
        ctx = create_context()
        assert ctx.mgl_gi_backend == backend and glc.context_info(ctx)["backend"] == backend
        release_context(ctx)
    monkeypatch.setenv("MGL_GI_BACKEND", "vulkan")
    with pytest.raises(GLContextError) as info:
        create_context()
    msg = str(info.value)
    assert "\n" not in msg and "'vulkan' (from MGL_GI_BACKEND)" in msg and "osmesa" in msg


def test_auto_falls_back_to_osmesa_and_says_so_once():
    """No usable libEGL (glcontext loads the one GLCONTEXT_LINUX_LIBEGL names): auto gives
    OSMesa contexts, and one line on stderr says why, however many contexts are made."""
    code = textwrap.dedent("""
        import mgl_gi
        from mgl_gi.gl.context import create_context
        print(create_context().mgl_gi_backend, create_context().mgl_gi_backend)
        r = mgl_gi.Renderer(mgl_gi.load_scene("scenes/cornell.toml"), width=8, height=8, denoise="none")
        print(r.ctx.mgl_gi_backend, float(r.render(0)["color"].max()) > 0)
    """)
    env = {k: v for k, v in os.environ.items() if k != "MGL_GI_BACKEND"}
    env["GLCONTEXT_LINUX_LIBEGL"] = "/nonexistent/libEGL.so.1"
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.split() == ["osmesa", "osmesa", "osmesa", "True"]
    lines = [line for line in proc.stderr.splitlines() if "using OSMesa" in line]
    assert len(lines) == 1 and "/nonexistent/libEGL.so.1" in lines[0], proc.stderr
    env["MGL_GI_BACKEND"] = "egl"                               # asked for EGL: no fallback, one line
    proc = subprocess.run([sys.executable, "-m", "mgl_gi", "info"], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2 and proc.stdout == ""
    assert len(proc.stderr.strip().splitlines()) == 1 and "libegl1" in proc.stderr


def test_no_libosmesa_is_one_line_naming_the_package(monkeypatch, capsys):
    monkeypatch.setattr(glc, "_osmesa_lib", None)
    monkeypatch.setattr(glc, "_OSMESA_NAMES", ("libOSMesa-none.so.8",))
    monkeypatch.setattr(glc.ctypes.util, "find_library", lambda name: None)
    with pytest.raises(GLContextError) as info:
        create_context(backend="osmesa")
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("libOSMesa is not installed") and "apt-get install libosmesa6" in msg
    monkeypatch.setattr(glc, "_osmesa_lib", None)
    monkeypatch.setenv("MGL_GI_OSMESA_LIBRARY", "/nonexistent/libOSMesa.so.8")
    from mgl_gi.cli import main
    assert main(["info", "--backend", "osmesa"]) == 2
    out = capsys.readouterr()
    assert out.out == "" and len(out.err.strip().splitlines()) == 1
    assert "/nonexistent/libOSMesa.so.8" in out.err and "libosmesa6" in out.err
    monkeypatch.setattr(glc, "_osmesa_lib", None)               # the real library again for later tests


def test_too_old_gl_is_the_same_line_on_both_backends():
    lines = {}
    for backend in BACKENDS:
        with pytest.raises(GLContextError) as info:
            create_context(require=990, backend=backend)
        lines[backend] = str(info.value)
        assert "\n" not in lines[backend]
    for backend, line in lines.items():
        head = line.split(";")[0]
        assert head.startswith(f"OpenGL 9.9 is required, the {backend} driver gives 4."), line
    assert "libosmesa6" in lines["osmesa"] and "libegl1" in lines["egl"]
    heads = {b: line.split(";")[0].replace(b, "X") for b, line in lines.items()}
    assert heads["egl"] == heads["osmesa"]                       # same Mesa: same version text too


def test_cli_backend_option(tmp_path):
    from mgl_gi.cli import main
    stats = tmp_path / "s.json"
    assert main(["render", "scenes/cornell.toml", "--width", "16", "--height", "9", "--out", str(tmp_path / "c.npy"),
                 "--stats", str(stats), "--backend", "osmesa", "-q"]) == 0
    assert json.loads(stats.read_text())["backend"] == "osmesa"
    proc = subprocess.run([sys.executable, "-m", "mgl_gi", "info", "--json", "--backend", "osmesa"], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    info = json.loads(proc.stdout)
    assert info["backend"] == "osmesa" and info["version_code"] >= 430
    assert info["GL_VERSION"] and info["GL_RENDERER"]
    proc = subprocess.run([sys.executable, "-m", "mgl_gi", "view", "--help"], capture_output=True, text=True)
    assert proc.returncode == 0 and "OSMesa" in proc.stdout and "do not apply" in proc.stdout


DASK_JOB = textwrap.dedent("""
    import json, sys
    import numpy as np
    import mgl_gi
    from mgl_gi.gl.context import release_context

    def job(frame):
        # two Renderers, one OSMesa context each, alive together in the worker and interleaved
        scene = mgl_gi.load_scene("scenes/cornell.toml")
        rs = [mgl_gi.Renderer(scene, width=16, height=9, denoise="none") for _ in range(2)]
        out = [r.render(frame)["color"] for r in rs] + [rs[0].render(frame)["color"]]
        backends = [r.ctx.mgl_gi_backend for r in rs]
        for r in rs:
            r.release(); release_context(r.ctx)
        return backends, out

    if __name__ == "__main__":
        from distributed import Client, LocalCluster
        with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \\
                Client(cluster) as client:
            results = client.gather([client.submit(job, f, pure=False) for f in (0, 1)])
        here = [job(f)[1][0] for f in (0, 1)]
        print(json.dumps({"backends": [r[0] for r in results],
                          "equal": [all(np.array_equal(img, here[i]) for img in r[1]) for i, r in enumerate(results)]}))
""")


def test_osmesa_contexts_in_dask_workers(tmp_path):
    """The sweep's set-up (a LocalCluster of worker processes) on OSMesa, chosen through
    MGL_GI_BACKEND, which the workers inherit: each job renders with two contexts alive and
    releases them; the images equal the same frames rendered in the parent process."""
    require("distributed", "dask[distributed] is not installed")
    script = tmp_path / "dask_osmesa.py"
    script.write_text(DASK_JOB)
    env = {**os.environ, "MGL_GI_BACKEND": "osmesa", "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, str(script)], cwd=ROOT, env=env, capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result == {"backends": [["osmesa", "osmesa"]] * 2, "equal": [True, True]}

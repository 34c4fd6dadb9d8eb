"""A standalone OpenGL 4.3+ context through EGL (a GPU's driver, or Mesa llvmpipe without one)."""
from __future__ import annotations

import os

from ..errors import GLContextError

REQUIRED_GL = 430

_HOW_TO = ("install Mesa's EGL and GL drivers (Debian/Ubuntu: apt-get install libegl1 libegl-mesa0 "
           "libgl1-mesa-dri) or a GPU driver with EGL; set MGL_GI_BACKEND=default to try the "
           "platform's default backend instead of EGL")


def create_context(require: int = REQUIRED_GL, backend: str | None = None):
    """A standalone moderngl context. Raises GLContextError (one line) when none can be made.

    The backend is EGL unless MGL_GI_BACKEND names another moderngl/glcontext backend
    (`default` lets glcontext choose, e.g. GLX on a desktop).
    """
    try:
        import moderngl
    except ImportError as e:
        raise GLContextError(f"moderngl is not installed ({e}); pip install moderngl") from None
    backend = backend or os.environ.get("MGL_GI_BACKEND", "egl")
    kwargs = {} if backend == "default" else {"backend": backend}
    try:
        ctx = moderngl.create_standalone_context(require=require, **kwargs)
    except Exception as e:  # glcontext raises plain Exceptions with the loader's message
        text = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        offered = _offered_version(moderngl, kwargs)
        if offered is not None and offered[0] < require:
            raise GLContextError(f"OpenGL {require // 100}.{require % 100 // 10} is required, the {backend} "
                                 f"driver gives {offered[1]}; {_HOW_TO}") from None
        raise GLContextError(f"cannot create a headless OpenGL context with backend '{backend}' "
                             f"({text}); {_HOW_TO}") from None
    if ctx.version_code < require:
        version = ctx.info.get("GL_VERSION", "?")
        ctx.release()
        raise GLContextError(f"OpenGL {require // 100}.{require % 100 // 10} is required, the driver gives "
                             f"{version}; {_HOW_TO}")
    ctx.mgl_gi_backend = backend
    ctx.mgl_gi_standalone = True
    return ctx


def make_current(ctx) -> None:
    """Makes a standalone context current (and leaves it so).

    EGL keeps one current context per thread: releasing another context (another
    Renderer's, or the probe in create_context after a refusal) leaves none current, and
    every later GL call is lost. The pipeline's entry points call this first. (Not a
    `with ctx:` block: glcontext's exit makes no context current rather than the previous
    one.) Contexts made by someone else (the viewer's window) are left as their owner set them.
    """
    if getattr(ctx, "mgl_gi_standalone", False):
        ctx.mglo.__enter__()


def release_context(ctx) -> None:
    """Destroys a standalone context made by `create_context`, and every GL object in it
    (textures, programs, buffers: a Pipeline that made its context frees it all this way).
    A context made elsewhere (a window's) is left to its owner; releasing twice is harmless."""
    if getattr(ctx, "mgl_gi_standalone", False) and type(ctx.mglo).__name__ != "InvalidObject":
        ctx.release()


def _offered_version(moderngl, kwargs):
    """(version_code, GL_VERSION) of the context the driver makes when nothing is required, or None."""
    try:
        probe = moderngl.create_standalone_context(**kwargs)
    except Exception:
        return None
    out = (probe.version_code, probe.info.get("GL_VERSION", "?"))
    probe.release()
    return out


def context_info(ctx) -> dict:
    """Renderer, version and the limits the passes depend on (for `mgl-gi info`)."""
    info = ctx.info
    keys = ["GL_VENDOR", "GL_RENDERER", "GL_VERSION", "GL_SHADING_LANGUAGE_VERSION",
            "GL_MAX_TEXTURE_SIZE", "GL_MAX_IMAGE_UNITS", "GL_MAX_COMPUTE_WORK_GROUP_INVOCATIONS",
            "GL_MAX_COMPUTE_WORK_GROUP_SIZE", "GL_MAX_COMPUTE_WORK_GROUP_COUNT",
            "GL_MAX_SHADER_STORAGE_BLOCK_SIZE", "GL_MAX_COMPUTE_SHADER_STORAGE_BLOCKS",
            "GL_MAX_COMBINED_TEXTURE_IMAGE_UNITS"]
    out = {k: info[k] for k in keys if k in info}
    out["backend"] = getattr(ctx, "mgl_gi_backend", "?")
    out["version_code"] = ctx.version_code
    out["software"] = is_software_renderer(ctx)
    return out


def is_software_renderer(ctx) -> bool:
    r = ctx.info.get("GL_RENDERER", "").lower()
    return any(s in r for s in ("llvmpipe", "softpipe", "swrast", "lavapipe"))

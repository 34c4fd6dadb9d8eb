"""Standalone OpenGL 4.3+ contexts: EGL (a GPU's driver, or Mesa llvmpipe) or OSMesa (Mesa in-process).

Backends (the `backend` argument, else the MGL_GI_BACKEND environment variable):

    auto     EGL, and OSMesa when EGL cannot give a context (said once on stderr); the default
    egl      EGL only (glcontext's EGL backend: a GPU driver's EGL, or Mesa's llvmpipe)
    osmesa   Mesa's off-screen library libOSMesa (Debian/Ubuntu: libosmesa6), through ctypes:
             needs no libEGL, no display and no GPU; always software (llvmpipe)
    default  glcontext's platform default (GLX on a Linux desktop with a display)

All rendering goes to the pipeline's own textures and framebuffers, so every backend gives
the same moderngl context to the passes. `create_context` returns a moderngl.Context with
`mgl_gi_backend` (the backend it came from) set; `release_context` frees it (for OSMesa
that is OSMesaDestroyContext). Several contexts of one or both backends may live in one
process: `make_current` switches between them, and the pipeline calls it before GL work.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys
import threading
import weakref

from ..errors import GLContextError

REQUIRED_GL = 430
BACKENDS = ("auto", "egl", "osmesa", "default")
DEFAULT_BACKEND = "auto"

_HOW_TO = {
    "egl": ("install Mesa's EGL and GL drivers (Debian/Ubuntu: apt-get install libegl1 libegl-mesa0 "
            "libgl1-mesa-dri) or a GPU driver with EGL, or use MGL_GI_BACKEND=osmesa (apt-get install libosmesa6)"),
    "osmesa": ("install Mesa's off-screen rendering library (Debian/Ubuntu: apt-get install libosmesa6), "
               "or point MGL_GI_OSMESA_LIBRARY at a libOSMesa.so; or use MGL_GI_BACKEND=egl"),
    "default": ("install a GL driver for your display (Debian/Ubuntu: apt-get install libgl1-mesa-dri libglx-mesa0), "
                "or use MGL_GI_BACKEND=egl or osmesa"),
}

_fallback_said = False           # "EGL failed, using OSMesa" is printed once per process
_auto_choice: str | None = None  # once auto fell back to OSMesa, later contexts go there directly


def requested_backend(backend: str | None = None) -> str:
    """The backend asked for: `backend`, else MGL_GI_BACKEND, else "auto". Unknown names raise GLContextError."""
    name = (backend or os.environ.get("MGL_GI_BACKEND") or DEFAULT_BACKEND).strip().lower()
    if name not in BACKENDS:
        where = "" if backend else " (from MGL_GI_BACKEND)"
        raise GLContextError(f"unknown OpenGL backend '{name}'{where}: choose from {', '.join(BACKENDS)}")
    return name


def create_context(require: int = REQUIRED_GL, backend: str | None = None):
    """A standalone moderngl context of OpenGL `require` (430 = 4.3) or newer.

    `backend` is one of BACKENDS (None: MGL_GI_BACKEND, else "auto"). Raises GLContextError
    (one line: what is missing and how to install it) when none can be made. Free it with
    `release_context` (or its own `release()`).
    """
    global _fallback_said, _auto_choice
    name = requested_backend(backend)
    if name != "auto":
        return _create(name, require)
    if _auto_choice == "osmesa":
        return _create("osmesa", require)
    try:
        return _create("egl", require)
    except GLContextError as egl_error:
        try:
            ctx = _create("osmesa", require)
        except GLContextError as osmesa_error:
            raise GLContextError(f"no headless OpenGL {_version(require)} context: EGL: {_reason(egl_error)}; "
                                 f"OSMesa: {_reason(osmesa_error)}; install Mesa's EGL (Debian/Ubuntu: apt-get "
                                 "install libegl1 libegl-mesa0 libgl1-mesa-dri) or its off-screen library "
                                 "(apt-get install libosmesa6), or a GPU driver with EGL") from None
        _auto_choice = "osmesa"
        if not _fallback_said:
            _fallback_said = True
            print(f"mgl-gi: EGL gave no OpenGL {_version(require)} context ({_reason(egl_error)}), using OSMesa; "
                  "MGL_GI_BACKEND=osmesa skips EGL", file=sys.stderr)
        return ctx


def release_context(ctx) -> None:
    """Destroys a standalone context made by `create_context`, and every GL object in it
    (textures, programs, buffers: a Pipeline that made its context frees it all this way;
    for OSMesa, OSMesaDestroyContext). A context made elsewhere (a window's) is left to its
    owner; releasing twice is harmless."""
    if not getattr(ctx, "mgl_gi_standalone", False):
        return
    if _bound_context() is ctx:
        _bound.ref = None
    if type(ctx.mglo).__name__ != "InvalidObject":
        ctx.release()


def make_current(ctx) -> None:
    """Makes a standalone context current on this thread (and leaves it so).

    EGL and OSMesa keep one current context per thread: making another context current
    (another Renderer's), or releasing one (the probe in create_context after a refusal),
    leaves this one not current, and every later GL call would go elsewhere or be lost. The
    pipeline's entry points call this first. Contexts made by someone else (the viewer's
    window) are left as their owner set them.

    Both backends set the same Mesa dispatch (libglapi), but EGL goes through libglvnd,
    which skips an eglMakeCurrent of the context it believes current, whatever OSMesa
    did since: so an EGL context is unbound and bound again (two cheap calls), and the
    context this thread had before is unbound through its own API first, so that no
    library flushes another's context.
    """
    if not getattr(ctx, "mgl_gi_standalone", False):
        return
    previous = _bound_context()
    if previous is not None and previous is not ctx:
        _unbind(previous)
    if ctx.mgl_gi_backend != "osmesa":
        ctx.mglo.__exit__(None, None, None)      # glcontext: eglMakeCurrent(no context)
    ctx.mglo.__enter__()
    _bound.ref = weakref.ref(ctx)


_bound = threading.local()           # .ref: the standalone context make_current bound last on this thread


def _bound_context():
    ref = getattr(_bound, "ref", None)
    return ref() if ref is not None else None


def _unbind(ctx) -> None:
    """Makes `ctx` (a standalone context, maybe released) not current, through its own backend."""
    try:
        if ctx.mgl_gi_backend == "osmesa":
            native = getattr(ctx, "mgl_gi_native", None)
            if native is not None:
                native.unbind()
        else:
            ctx.mglo.__exit__(None, None, None)
    except Exception:                # a released moderngl context: nothing of it is current
        pass


def _version(code: int) -> str:
    return f"{code // 100}.{code % 100 // 10}"


def _error(backend: str, reason: str) -> GLContextError:
    """GLContextError "<reason>; <how to get the backend>", with the reason kept for auto's messages."""
    e = GLContextError(f"{reason}; {_HOW_TO[backend]}")
    e.reason = reason
    return e


def _reason(e: GLContextError) -> str:
    return getattr(e, "reason", str(e))


def _too_old(backend: str, require: int, offered: str) -> GLContextError:
    """The one line for a driver below the required version (the same for every backend)."""
    return _error(backend, f"OpenGL {_version(require)} is required, the {backend} driver gives {offered}")


def _create(backend: str, require: int):
    try:
        import moderngl
    except ImportError as e:
        raise GLContextError(f"moderngl is not installed ({e}); pip install moderngl") from None
    previous = _bound_context()                  # a new context becomes current: unbind ours first
    if previous is not None:
        _unbind(previous)
        _bound.ref = None
    if backend == "osmesa":
        ctx = _create_osmesa(moderngl, require)
    else:
        ctx = _create_glcontext(moderngl, backend, require)
    if ctx.version_code < require:
        version = ctx.info.get("GL_VERSION", "?")
        ctx.release()
        raise _too_old(backend, require, version)
    ctx.mgl_gi_backend = backend
    ctx.mgl_gi_standalone = True
    _bound.ref = weakref.ref(ctx)
    return ctx


# ------------------------------------------------------------------ EGL, default (glcontext) ----

def _create_glcontext(moderngl, backend: str, require: int):
    kwargs = {} if backend == "default" else {"backend": backend}
    try:
        return moderngl.create_standalone_context(require=require, **kwargs)
    except Exception as e:  # glcontext raises plain Exceptions with the loader's message
        text = _first_line(e)
        offered = _offered_version(moderngl, kwargs)
        if offered is not None and offered[0] < require:
            raise _too_old(backend, require, offered[1]) from None
        raise _error(backend, f"cannot create a headless OpenGL context with backend '{backend}' ({text})") from None


def _offered_version(moderngl, kwargs):
    """(version_code, GL_VERSION) of the context the driver makes when nothing is required, or None."""
    try:
        probe = moderngl.create_standalone_context(**kwargs)
    except Exception:
        return None
    out = (probe.version_code, probe.info.get("GL_VERSION", "?"))
    probe.release()
    return out


def _first_line(e: Exception) -> str:
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__


# ------------------------------------------------------------------------------ OSMesa ----------

# osmesa.h
OSMESA_RGBA = 0x1908
OSMESA_FORMAT = 0x22
OSMESA_DEPTH_BITS = 0x30
OSMESA_STENCIL_BITS = 0x31
OSMESA_ACCUM_BITS = 0x32
OSMESA_PROFILE = 0x33
OSMESA_CORE_PROFILE = 0x34
OSMESA_CONTEXT_MAJOR_VERSION = 0x36
OSMESA_CONTEXT_MINOR_VERSION = 0x37
GL_UNSIGNED_BYTE = 0x1401
GL_VERSION = 0x1F02

# The default framebuffer OSMesa renders into: never drawn to (the passes own their
# framebuffers), but a context is only current on a buffer.
OSMESA_BUFFER_SIZE = (16, 16)
_OSMESA_NAMES = ("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so")
_osmesa_lib = None


def _osmesa_library():
    """libOSMesa through ctypes (MGL_GI_OSMESA_LIBRARY, else the system's), loaded once."""
    global _osmesa_lib
    path = os.environ.get("MGL_GI_OSMESA_LIBRARY")
    if _osmesa_lib is not None and (not path or _osmesa_lib._name == path):
        return _osmesa_lib
    candidates = [path] if path else [n for n in (ctypes.util.find_library("OSMesa"),) + _OSMESA_NAMES if n]
    lib, errors = None, []
    for name in candidates:
        try:
            lib = ctypes.CDLL(name)
            break
        except OSError as e:
            errors.append(_first_line(e))
    if lib is None:
        what = f"MGL_GI_OSMESA_LIBRARY={path} cannot be loaded ({errors[0]})" if path else "libOSMesa is not installed"
        raise _error("osmesa", what)
    if not hasattr(lib, "OSMesaCreateContextAttribs"):
        raise _error("osmesa", f"{lib._name} has no OSMesaCreateContextAttribs (a Mesa older than 11.2 cannot make "
                               "a core-profile context)")
    lib.OSMesaCreateContextAttribs.restype = ctypes.c_void_p
    lib.OSMesaCreateContextAttribs.argtypes = [ctypes.POINTER(ctypes.c_int), ctypes.c_void_p]
    lib.OSMesaMakeCurrent.restype = ctypes.c_ubyte
    lib.OSMesaMakeCurrent.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_uint, ctypes.c_int, ctypes.c_int]
    lib.OSMesaGetCurrentContext.restype = ctypes.c_void_p
    lib.OSMesaGetCurrentContext.argtypes = []
    lib.OSMesaDestroyContext.restype = None
    lib.OSMesaDestroyContext.argtypes = [ctypes.c_void_p]
    lib.OSMesaGetProcAddress.restype = ctypes.c_void_p
    lib.OSMesaGetProcAddress.argtypes = [ctypes.c_char_p]
    _osmesa_lib = lib
    return lib


class OSMesaContext:
    """One OSMesa context and its off-screen buffer, in the shape moderngl drives a context:
    `load_opengl_function(name)` (OSMesaGetProcAddress), `__enter__` (OSMesaMakeCurrent),
    `__exit__` and `release` (OSMesaDestroyContext). Made by `create_context(backend="osmesa")`."""

    def __init__(self, lib, major: int, minor: int):
        self._lib = lib
        attribs = [OSMESA_FORMAT, OSMESA_RGBA, OSMESA_DEPTH_BITS, 0, OSMESA_STENCIL_BITS, 0, OSMESA_ACCUM_BITS, 0,
                   OSMESA_PROFILE, OSMESA_CORE_PROFILE,
                   OSMESA_CONTEXT_MAJOR_VERSION, major, OSMESA_CONTEXT_MINOR_VERSION, minor, 0]
        self.handle = lib.OSMesaCreateContextAttribs((ctypes.c_int * len(attribs))(*attribs), None)
        self.size = OSMESA_BUFFER_SIZE
        self._buffer = ctypes.create_string_buffer(self.size[0] * self.size[1] * 4)

    def load_opengl_function(self, name: str) -> int:
        return self._lib.OSMesaGetProcAddress(name.encode()) or 0

    def __enter__(self):
        if not self.handle:
            raise GLContextError("the OSMesa context was released")
        if not self._lib.OSMesaMakeCurrent(self.handle, self._buffer, GL_UNSIGNED_BYTE, *self.size):
            raise GLContextError("OSMesaMakeCurrent failed")

    def __exit__(self, *exc):
        pass               # like make_current: the context stays current until another is made so

    def unbind(self):
        """Leaves no OSMesa context current on this thread if this one is."""
        if self.handle and self._lib.OSMesaGetCurrentContext() == self.handle:
            self._lib.OSMesaMakeCurrent(None, None, GL_UNSIGNED_BYTE, 0, 0)

    def release(self):
        if not self.handle:
            return
        self.unbind()
        self._lib.OSMesaDestroyContext(self.handle)
        self.handle = None

    def gl_version_string(self) -> str:
        """GL_VERSION of this context (made current), read without moderngl."""
        self.__enter__()
        get_string = ctypes.CFUNCTYPE(ctypes.c_char_p, ctypes.c_uint)(self.load_opengl_function("glGetString"))
        return (get_string(GL_VERSION) or b"?").decode(errors="replace")


def _create_osmesa(moderngl, require: int):
    lib = _osmesa_library()
    native = OSMesaContext(lib, require // 100, require % 100 // 10)
    if not native.handle:
        raise _too_old("osmesa", require, _osmesa_offered(lib))
    try:
        native.__enter__()
        ctx = moderngl.create_context(require=require, standalone=True, context=native)
        ctx.mgl_gi_native = native
        return ctx
    except TypeError as e:
        native.release()
        raise GLContextError(f"this moderngl ({moderngl.__version__}) cannot wrap an OSMesa context ({e}); "
                             "pip install -U moderngl") from None
    except Exception as e:
        native.release()
        raise _error("osmesa", f"cannot create an OSMesa context ({_first_line(e)})") from None


def _osmesa_offered(lib) -> str:
    """GL_VERSION of the newest core context this libOSMesa makes, for the too-old line."""
    for major, minor in ((4, 6), (4, 5), (4, 2), (4, 1), (4, 0), (3, 3), (3, 2)):
        probe = OSMesaContext(lib, major, minor)
        if probe.handle:
            try:
                return probe.gl_version_string()
            finally:
                probe.release()
    return "no core-profile context"


# ------------------------------------------------------------------------------ info ------------

def context_info(ctx) -> dict:
    """Backend, renderer, version and the limits the passes depend on (for `mgl-gi info`)."""
    make_current(ctx)          # moderngl asks whichever context is current
    info = ctx.info
    keys = ["GL_VENDOR", "GL_RENDERER", "GL_VERSION", "GL_SHADING_LANGUAGE_VERSION",
            "GL_MAX_TEXTURE_SIZE", "GL_MAX_IMAGE_UNITS", "GL_MAX_COMPUTE_WORK_GROUP_INVOCATIONS",
            "GL_MAX_COMPUTE_WORK_GROUP_SIZE", "GL_MAX_COMPUTE_WORK_GROUP_COUNT",
            "GL_MAX_SHADER_STORAGE_BLOCK_SIZE", "GL_MAX_COMPUTE_SHADER_STORAGE_BLOCKS",
            "GL_MAX_COMBINED_TEXTURE_IMAGE_UNITS"]
    out = {"backend": getattr(ctx, "mgl_gi_backend", "?")}
    out.update({k: info[k] for k in keys if k in info})
    out["version_code"] = ctx.version_code
    out["software"] = is_software_renderer(ctx)
    return out


def is_software_renderer(ctx) -> bool:
    r = ctx.info.get("GL_RENDERER", "").lower()
    return any(s in r for s in ("llvmpipe", "softpipe", "swrast", "lavapipe"))

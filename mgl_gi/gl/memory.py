"""How much memory a GPU's driver says is free (GL_NVX_gpu_memory_info, GL_ATI_meminfo).

Core OpenGL has no such query; NVIDIA's and AMD's drivers answer these two extensions.
moderngl does not expose glGetIntegerv, so it is called through ctypes on the function
eglGetProcAddress gives; only for the EGL contexts `create_context` makes. Not yet run on
a GPU in this project's tests (llvmpipe has neither extension): a driver that answers
nothing leaves the check to the machine's memory alone.
"""
from __future__ import annotations

import ctypes
import ctypes.util

GL_GPU_MEMORY_INFO_CURRENT_AVAILABLE_VIDMEM_NVX = 0x9049     # one int, KiB
GL_TEXTURE_FREE_MEMORY_ATI = 0x87FC                          # four ints, the first: KiB free


def _get_integerv():
    """glGetIntegerv as EGL hands it out (the headless contexts mgl_gi makes are EGL's)."""
    proto = ctypes.CFUNCTYPE(None, ctypes.c_uint, ctypes.POINTER(ctypes.c_int))
    for lib in ("libEGL.so.1", "libEGL.so", ctypes.util.find_library("EGL")):
        if not lib:
            continue
        try:
            egl = ctypes.CDLL(lib)
        except OSError:
            continue
        egl.eglGetProcAddress.restype = ctypes.c_void_p
        egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
        addr = egl.eglGetProcAddress(b"glGetIntegerv")
        if addr:
            return proto(addr)
    return None


def gpu_memory_free(ctx) -> int | None:
    """Bytes of GPU memory the driver reports free, or None when it does not say (llvmpipe,
    Intel, an extension missing, a context that is not mgl_gi's own EGL context, such as the
    viewer's window). `ctx` must be current (the pipeline makes it so)."""
    if getattr(ctx, "mgl_gi_backend", None) != "egl":
        return None
    extensions = getattr(ctx, "extensions", set())
    if "GL_NVX_gpu_memory_info" in extensions:
        pname, count = GL_GPU_MEMORY_INFO_CURRENT_AVAILABLE_VIDMEM_NVX, 1
    elif "GL_ATI_meminfo" in extensions:
        pname, count = GL_TEXTURE_FREE_MEMORY_ATI, 4
    else:
        return None
    try:
        fn = _get_integerv()
        if fn is None:
            return None
        out = (ctypes.c_int * count)()
        fn(pname, out)
        ctx.error                  # reading it clears a GL_INVALID_ENUM a driver may have raised
    except Exception:              # the query is advice; never let it break a render
        return None
    kib = int(out[0])
    return kib * 1024 if kib > 0 else None

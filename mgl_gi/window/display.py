"""Opening the viewer's glfw window with an OpenGL 4.3 core context, and saying in one line
why one cannot be opened (no display, no glfw, no OpenGL 4.3 for windows) and how to fix it."""
from __future__ import annotations

import os
import re
import sys

from ..errors import MglGiError

REQUIRED_GL = (4, 3)
XVFB_HINT = 'xvfb-run -s "-screen 0 1280x720x24" mgl-gi view ...'
NO_DISPLAY = ("mgl-gi view needs a display: run it on a desktop session, or on a server under Xvfb "
              f"(apt-get install xvfb; {XVFB_HINT}); `mgl-gi render` needs no display")


class DisplayError(MglGiError):
    """No window can be opened (no display, no glfw, no OpenGL 4.3 for windows): one line, how to fix."""



def _import_glfw():
    try:
        import glfw
    except ImportError as e:
        raise DisplayError(f"mgl-gi view needs glfw ({e}): pip install 'mgl_gi[viewer]' (or pip install glfw)") from None
    return glfw


def _glfw_message(e) -> str:
    """glfw's description without pyGLFW's wrapping: '(65550) b'X11: ...'' -> 'X11: ...'."""
    text = str(e).strip().splitlines()[-1] if str(e).strip() else type(e).__name__
    m = re.match(r"^\(\d+\)\s*b?(['\"])(.*)\1$", text)
    return m.group(2) if m else text


def has_display() -> bool:
    """Whether a window system is reachable (X11 or Wayland on Linux; always on macOS and Windows)."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def open_window(width: int, height: int, title: str, visible: bool = True, vsync: bool = False):
    """A glfw window with a current OpenGL 4.3 core context, and that context as moderngl's."""
    if not has_display():
        raise DisplayError(NO_DISPLAY)
    glfw = _import_glfw()
    glfw.ERROR_REPORTING = "raise"           # glfw's failures become exceptions we can word
    try:
        if not glfw.init():
            raise DisplayError(f"{NO_DISPLAY} (glfw could not initialise)")
        glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, REQUIRED_GL[0])
        glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, REQUIRED_GL[1])
        glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
        glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)
        glfw.window_hint(glfw.VISIBLE, bool(visible))
        window = glfw.create_window(width, height, title, None, None)
    except glfw.GLFWError as e:
        text = _glfw_message(e)
        glfw.terminate()
        if "display" in text.lower():
            raise DisplayError(f"{NO_DISPLAY} (glfw: {text})") from None
        raise DisplayError(f"cannot open an OpenGL {REQUIRED_GL[0]}.{REQUIRED_GL[1]} core window ({text}); "
                           f"install Mesa's GLX driver (apt-get install libgl1-mesa-dri libglx-mesa0) or a "
                           f"GPU driver, or run under Xvfb: {XVFB_HINT}") from None
    if not window:
        glfw.terminate()
        raise DisplayError(f"cannot open an OpenGL {REQUIRED_GL[0]}.{REQUIRED_GL[1]} core window; {NO_DISPLAY}")
    glfw.make_context_current(window)
    glfw.swap_interval(1 if vsync else 0)
    import moderngl
    try:
        ctx = moderngl.create_context(require=REQUIRED_GL[0] * 100 + REQUIRED_GL[1] * 10)
    except Exception as e:
        glfw.terminate()
        raise DisplayError(f"the window's OpenGL context is not usable ({str(e).strip().splitlines()[0]})") from None
    return glfw, window, ctx


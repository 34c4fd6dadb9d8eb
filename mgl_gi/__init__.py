"""mgl_gi: real-time approximate global illumination for prototyping.

Path tracing at one sample per pixel on headless OpenGL (moderngl + EGL), with
the reconstruction of Malipatil & Manvi (recursive non-local means, SSAO, SSDO).

    import mgl_gi
    scene = mgl_gi.load_scene("scenes/cornell.toml")
    image = mgl_gi.Renderer(scene, width=160, height=90).render()["color"]
"""
from .errors import GLContextError, MglGiError, SceneError, SceneWarning, ShaderError
from .scene import load_scene, scene_features
from .pipeline import Renderer

__version__ = "0.1.0"
__all__ = ["load_scene", "scene_features", "Renderer", "MglGiError", "SceneError", "GLContextError",
           "ShaderError", "SceneWarning", "__version__"]

"""mgl_gi: real-time approximate global illumination for prototyping.

Path tracing at one sample per pixel on headless OpenGL (moderngl + EGL), with
the reconstruction of Malipatil & Manvi (recursive non-local means, SSAO, SSDO).

    import mgl_gi
    scene = mgl_gi.load_scene("scenes/cornell.toml")
    image = mgl_gi.Renderer(scene, width=160, height=90).render()["color"]
"""
from ._version import __version__
from .errors import GLContextError, MglGiError, SceneError, SceneWarning, ShaderError
from .scene import load_scene, scene_features, scene_from_dict, scene_from_trimesh
from .scene.mesh import mesh_from_arrays
from .camera import Camera
from .pipeline import Renderer

__all__ = ["load_scene", "scene_from_dict", "scene_from_trimesh", "mesh_from_arrays", "scene_features",
           "Renderer", "Camera", "MglGiError", "SceneError", "GLContextError",
           "ShaderError", "SceneWarning", "__version__"]

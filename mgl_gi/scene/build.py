"""Scenes built in code from trimesh objects: `scene_from_trimesh`.

    import trimesh, mgl_gi
    scene = mgl_gi.scene_from_trimesh(trimesh.load("model.glb"))
    image = mgl_gi.Renderer(scene, width=160, height=90, spp=64).render()["color"]
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

if TYPE_CHECKING:
    import numpy.typing as npt

from ..errors import MglGiError
from . import model as m

DEFAULT_SKY = (1.0, 1.0, 1.0)     # a uniform white sky: every surface lit, ambient-occlusion-like
FRAMING_FOV = 45.0                # degrees, the default camera's vertical field of view
FRAMING_DIRECTION = (0.45, 0.35, 1.0)   # from the bounds' centre towards the default camera: front, right, above
FRAMING_MARGIN = 1.1              # the bounding sphere fills 1 / 1.1 of the smaller half field of view


def framing_camera(lo: "npt.ArrayLike", hi: "npt.ArrayLike", fov_y: float = FRAMING_FOV, aspect: float = 16 / 9):
    """A camera looking at the centre of the box (lo, hi) from the front, right and above, far
    enough that the box's bounding sphere fits the image (of `aspect` = width / height, or any
    wider one) with a margin."""
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    centre = 0.5 * (lo + hi)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1e-6)
    half = math.radians(fov_y) / 2.0
    half_x = math.atan(math.tan(half) * min(aspect, 1.0)) if aspect < 1.0 else half
    distance = FRAMING_MARGIN * radius / math.sin(min(half, half_x))
    direction = np.asarray(FRAMING_DIRECTION) / np.linalg.norm(FRAMING_DIRECTION)
    position = centre + distance * direction
    from ..camera import Camera
    return Camera(tuple(map(float, position)), tuple(map(float, centre)), (0.0, 1.0, 0.0), float(fov_y))


def scene_from_trimesh(obj: Any, camera: "m.CameraState | npt.ArrayLike | None" = None,
                       lights: Sequence[dict] | None = None, environment: "Sequence[float] | None" = None,
                       render: dict | None = None, materials: dict | None = None,
                       material: str | None = None) -> m.Scene:
    """A Scene of a `trimesh.Trimesh` or `trimesh.Scene`, ready for `mgl_gi.Renderer`.

    The scene graph's node transforms are applied and every Trimesh node becomes part of one
    mesh object (paths and point clouds are skipped); the file's materials give its surface
    (glTF metallic-roughness, OBJ Kd, vertex and face colours: see mgl_gi/scene/mesh.py).

    `camera`: an `mgl_gi.Camera`, a 4x4 camera-to-world pose (OpenGL convention, -Z forward;
    fov 45 degrees), or None: the trimesh scene's own camera if it has one, else a camera
    framing the bounds from the front, right and above (fov 45 degrees).
    `lights`: [[lights]] tables of the scene format as dicts (e.g. {"kind": "sun", "direction":
    (1, 2, 1), "irradiance": (3, 3, 3)}); None: no lights. `environment`: the sky's radiance
    (3 numbers) or None: a uniform white sky of radiance 1 (give (0, 0, 0) for none).
    `render`: a [render] table (width, height, spp, bounces, seed). `materials` and `material`:
    [materials.NAME] tables and the name of the one the mesh uses instead of its own.
    Everything is checked as `scene_from_dict` checks it: one MglGiError line.
    """
    import trimesh
    from .load import scene_from_dict
    from .mesh import MeshError, mesh_data_from_trimesh
    if not isinstance(obj, (trimesh.Trimesh, trimesh.Scene)):
        raise MglGiError(f"scene_from_trimesh: expected a trimesh.Trimesh or trimesh.Scene, found {type(obj).__name__}")
    try:
        data = mesh_data_from_trimesh(obj, "scene_from_trimesh")
    except MeshError as e:
        raise MglGiError(str(e)) from None
    d: dict[str, Any] = {"environment": {"radiance": DEFAULT_SKY if environment is None else environment}}
    d["camera"] = _camera_table(obj, camera, data, render)
    if render is not None:
        d["render"] = render
    if materials:
        d["materials"] = materials
    mesh: dict[str, Any] = {"shape": "mesh", "mesh": data}
    if material is not None:
        mesh["material"] = material
    d["objects"] = [mesh]
    if lights:
        d["lights"] = list(lights)
    return scene_from_dict(d)


def _camera_table(obj, camera, data, render) -> dict:
    import trimesh
    from ..camera import Camera
    if camera is None and isinstance(obj, trimesh.Scene) and obj.has_camera:
        camera = Camera.from_matrix(obj.camera_transform, fov_y=float(obj.camera.fov[1]))
    if camera is None:
        size = render or {}
        aspect = float(size.get("width", m.RenderSettings.width)) / float(size.get("height", m.RenderSettings.height))
        v = data.vertices
        camera = framing_camera(v.min(axis=0), v.max(axis=0), aspect=aspect)
    elif not isinstance(camera, m.CameraState):
        camera = Camera.from_matrix(camera)
    return {"position": camera.position, "look_at": camera.look_at, "up": camera.up, "fov_y": camera.fov_y}

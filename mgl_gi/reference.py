"""An independent unbiased reference: the same scene rendered by Mitsuba 3 (optional dependency).

Only what converts exactly is converted: Lambert materials (specular = 0, metallic = 0),
spheres, boxes, quads, planes (as large rectangles), quad and point lights, a constant
sky. Anything else raises MglGiError naming what cannot be converted. Mitsuba's `path`
integrator with max_depth = bounces + 1 counts scattering events as mgl_gi does
(DESIGN.md), and a box pixel filter matches mgl_gi's jittered samples.
"""
from __future__ import annotations

import math

import numpy as np

from .errors import MglGiError
from .scene import model as m


def _mitsuba():
    try:
        import mitsuba as mi
    except ImportError as e:
        raise MglGiError(f"the Mitsuba reference needs `pip install mitsuba` ({e})") from None
    if mi.variant() is None:
        mi.set_variant("scalar_rgb")
    return mi


def _lambert(mi, albedo):
    return {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": list(albedo)}}}


def _parallelogram(mi, corner, e1, e2):
    """to_world mapping Mitsuba's rectangle ([-1,1]^2 in z = 0, normal +z) onto corner + [0,1] e1 + [0,1] e2."""
    e1, e2, c = np.asarray(e1, float), np.asarray(e2, float), np.asarray(corner, float)
    n = np.cross(e1, e2)
    n /= np.linalg.norm(n)
    centre = c + 0.5 * (e1 + e2)
    mat = np.eye(4)
    mat[:3, 0], mat[:3, 1], mat[:3, 2], mat[:3, 3] = 0.5 * e1, 0.5 * e2, n, centre
    return mi.ScalarTransform4f(mat.tolist())


def _material(mi, scene: m.Scene, name: str):
    mat = scene.materials[name]
    if mat.has_specular_lobe:
        raise MglGiError(f"material '{name}': only Lambert materials (specular = 0, metallic = 0) convert to Mitsuba exactly")
    return mat


def to_mitsuba_dict(scene: m.Scene, width: int, height: int, spp: int, bounces: int, seed: int = 0, frame: int = 0) -> dict:
    """The Mitsuba 3 scene dictionary equivalent to `scene` at `frame`."""
    mi = _mitsuba()
    cam = scene.camera.at(frame)
    d: dict = {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": bounces + 1, "hide_emitters": False},
        "sensor": {
            "type": "perspective", "fov": cam.fov_y, "fov_axis": "y",
            "to_world": mi.ScalarTransform4f().look_at(origin=list(cam.position), target=list(cam.look_at), up=list(cam.up)),
            "sampler": {"type": "independent", "sample_count": spp, "seed": seed},
            "film": {"type": "hdrfilm", "width": width, "height": height, "pixel_format": "rgb",
                     "rfilter": {"type": "box"}},
        },
    }
    if max(scene.environment.radiance) > 0:
        d["sky"] = {"type": "constant", "radiance": {"type": "rgb", "value": list(scene.environment.radiance)}}
    for i, o in enumerate(scene.objects):
        mat = _material(mi, scene, o.material)
        shape: dict
        if isinstance(o, m.Sphere):
            shape = {"type": "sphere", "center": list(o.center), "radius": o.radius}
        elif isinstance(o, m.Box):
            t = mi.ScalarTransform4f().translate(list(o.center)).rotate([0, 1, 0], o.rotate_y).scale(
                [s / 2 for s in o.size])
            shape = {"type": "cube", "to_world": t}
        elif isinstance(o, m.Quad):
            shape = {"type": "rectangle", "to_world": _parallelogram(mi, o.corner, o.edge1, o.edge2)}
        elif isinstance(o, m.Plane):
            n = np.asarray(o.normal, float) / np.linalg.norm(o.normal)
            a = np.cross(n, [0, 0, 1] if abs(n[2]) < 0.9 else [1, 0, 0])
            a /= np.linalg.norm(a)
            b = np.cross(n, a)
            size = 1e4
            corner = np.asarray(o.point) - size * (a + b)
            shape = {"type": "rectangle", "to_world": _parallelogram(mi, corner, 2 * size * b, 2 * size * a)}
        else:
            raise MglGiError(f"objects[{i}]: shape {type(o).__name__.lower()} has no exact Mitsuba counterpart here")
        shape["bsdf"] = _lambert(mi, mat.albedo)
        if mat.is_emissive:
            shape["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": list(mat.emission)}}
        d[f"object_{i}"] = shape
    for i, light in enumerate(scene.lights):
        if isinstance(light, m.QuadLight):
            d[f"light_{i}"] = {"type": "rectangle", "to_world": _parallelogram(mi, light.corner, light.edge1, light.edge2),
                               "bsdf": _lambert(mi, (0.0, 0.0, 0.0)),
                               "emitter": {"type": "area", "radiance": {"type": "rgb", "value": list(light.radiance)}}}
        elif isinstance(light, m.PointLight):
            d[f"light_{i}"] = {"type": "point", "position": list(light.position),
                               "intensity": {"type": "rgb", "value": list(light.intensity)}}
        elif isinstance(light, m.SunLight) and light.angle == 0.0:
            d[f"light_{i}"] = {"type": "directional", "direction": [-x for x in light.direction],
                               "irradiance": {"type": "rgb", "value": list(light.irradiance)}}
        else:
            raise MglGiError(f"lights[{i}]: a sun with an angle has no exact Mitsuba counterpart here")
    return d


def render_mitsuba(scene: m.Scene, width: int, height: int, spp: int, bounces: int, seed: int = 0,
                   frame: int = 0) -> np.ndarray:
    """Mitsuba 3's image of the scene: H x W x 3 float32 linear radiance (row 0 at the top)."""
    mi = _mitsuba()
    ms = mi.load_dict(to_mitsuba_dict(scene, width, height, spp, bounces, seed, frame))
    img = np.asarray(mi.render(ms, seed=seed), dtype=np.float32)
    return img[..., :3]

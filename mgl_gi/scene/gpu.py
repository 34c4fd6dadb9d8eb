"""Packs a scene into the std430 buffers that glsl/lib/scene.glsl declares (keep both in step)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import MglGiError
from . import model as m

SHAPE_IDS = {m.Sphere: 0, m.Box: 1, m.Plane: 2, m.Quad: 3, m.Torus: 4, m.Mandelbulb: 5}
LIGHT_QUAD, LIGHT_POINT, LIGHT_SUN = 0, 1, 2

OBJECT_DTYPE = np.dtype([("a", "<f4", 4), ("b", "<f4", 4), ("c", "<f4", 4), ("velocity", "<f4", 4), ("info", "<i4", 4)])
MATERIAL_DTYPE = np.dtype([("albedo_roughness", "<f4", 4), ("emission_metallic", "<f4", 4), ("specular_glossy", "<f4", 4)])
LIGHT_DTYPE = np.dtype([("info", "<i4", 4), ("a", "<f4", 4), ("b", "<f4", 4), ("c", "<f4", 4), ("radiance", "<f4", 4)])
assert OBJECT_DTYPE.itemsize == 80 and MATERIAL_DTYPE.itemsize == 48 and LIGHT_DTYPE.itemsize == 80


@dataclass
class PackedScene:
    objects: np.ndarray
    materials: np.ndarray
    lights: np.ndarray
    num_objects: int
    num_lights: int
    scene_eps: float


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def sun_disc(light: m.SunLight) -> tuple[float, float, np.ndarray]:
    """cos of the half angle, solid angle, and the radiance of the disc (irradiance for a delta sun)."""
    if light.angle <= 0.0:
        return 1.0, 0.0, np.asarray(light.irradiance)
    half = math.radians(light.angle) / 2.0
    cos_max = math.cos(half)
    if np.float32(cos_max) >= 1.0:
        # Narrower than float32 can tell from a point (angle below ~0.03 degrees): the
        # shaders would take it for a delta sun and scale its irradiance by 1 / (pi sin^2).
        return 1.0, 0.0, np.asarray(light.irradiance)
    solid = 2.0 * math.pi * (1.0 - cos_max)
    # A disc of uniform radiance L gives E = L pi sin^2(half) on a surface facing it.
    return cos_max, solid, np.asarray(light.irradiance) / (math.pi * math.sin(half) ** 2)


def scene_extent(scene: m.Scene) -> float:
    """Size of the finite part of the scene (objects, lights, camera), for scale-aware epsilons."""
    pts = [scene.camera.position, scene.camera.look_at] + [k.position for k in scene.camera.keys]
    for o in scene.objects:
        if isinstance(o, m.Sphere):
            pts += [tuple(c + s * o.radius for c in o.center) for s in (-1, 1)]
        elif isinstance(o, m.Box):
            r = 0.5 * math.sqrt(sum(s * s for s in o.size))
            pts += [tuple(c + s * r for c in o.center) for s in (-1, 1)]
        elif isinstance(o, m.Quad):
            pts += [o.corner, tuple(a + b + c for a, b, c in zip(o.corner, o.edge1, o.edge2))]
        elif isinstance(o, m.Torus):
            pts += [tuple(c + s * (o.major + o.minor) for c in o.center) for s in (-1, 1)]
        elif isinstance(o, m.Mandelbulb):
            pts += [tuple(c + s * 1.25 * o.scale for c in o.center) for s in (-1, 1)]
    for l in scene.lights:
        if isinstance(l, m.QuadLight):
            pts += [l.corner, tuple(a + b + c for a, b, c in zip(l.corner, l.edge1, l.edge2))]
        elif isinstance(l, m.PointLight):
            pts.append(l.position)
    p = np.asarray(pts, dtype=np.float64)
    return float(max(np.max(p.max(axis=0) - p.min(axis=0)), 1e-6))


def pack_scene(scene: m.Scene, frame: float = 0.0) -> PackedScene:
    """The scene at `frame` (objects moved by velocity * frame), as std430 arrays."""
    mats = list(scene.materials.values())
    n_quad_lights = sum(isinstance(l, m.QuadLight) for l in scene.lights)
    materials = np.zeros(max(1, len(mats) + n_quad_lights), MATERIAL_DTYPE)
    for i, mat in enumerate(mats):
        materials[i] = ((*mat.albedo, mat.roughness), (*mat.emission, mat.metallic),
                        (mat.specular, float(mat.is_glossy(scene.glossy_threshold)), 0, 0))
    analytic = [o for o in scene.objects if not isinstance(o, m.Mesh)]
    if len(analytic) != len(scene.objects):
        raise MglGiError("mesh objects need the BVH tracer, which this build does not have yet")
    objects = np.zeros(max(1, len(analytic) + n_quad_lights), OBJECT_DTYPE)
    for i, o in enumerate(analytic):
        rec = objects[i]
        shift = np.asarray(o.velocity) * frame
        rec["velocity"][:3] = o.velocity
        rec["info"] = (SHAPE_IDS[type(o)], scene.material_index(o.material), -1, 0)
        if isinstance(o, m.Sphere):
            rec["a"] = (*(np.asarray(o.center) + shift), o.radius)
        elif isinstance(o, m.Box):
            rec["a"] = (*(np.asarray(o.center) + shift), math.radians(o.rotate_y))
            rec["b"][:3] = np.asarray(o.size) / 2.0
        elif isinstance(o, m.Plane):
            rec["a"][:3] = np.asarray(o.point) + shift
            rec["b"][:3] = _unit(o.normal)
        elif isinstance(o, m.Quad):
            rec["a"][:3] = np.asarray(o.corner) + shift
            rec["b"][:3] = o.edge1
            rec["c"][:3] = o.edge2
        elif isinstance(o, m.Torus):
            rec["a"] = (*(np.asarray(o.center) + shift), o.major)
            rec["b"][0] = o.minor
        elif isinstance(o, m.Mandelbulb):
            rec["a"] = (*(np.asarray(o.center) + shift), o.scale)
            rec["b"][:2] = (o.power, o.iterations)
    lights = np.zeros(max(1, len(scene.lights)), LIGHT_DTYPE)
    next_object, next_material = len(analytic), len(mats)
    for li, l in enumerate(scene.lights):
        rec = lights[li]
        if isinstance(l, m.QuadLight):
            # A quad light is also geometry: a black quad that emits, so every ray sees it.
            materials[next_material] = ((0, 0, 0, 1.0), (*l.radiance, 0.0), (0, 0, 0, 0))
            objects[next_object] = ((*l.corner, 0), (*l.edge1, 0), (*l.edge2, 0), (0, 0, 0, 0),
                                    (SHAPE_IDS[m.Quad], next_material, li, 0))
            rec["info"] = (LIGHT_QUAD, next_object, 0, 0)
            rec["a"][:3], rec["b"][:3] = l.corner, l.edge1
            rec["c"] = (*l.edge2, l.area)
            rec["radiance"][:3] = l.radiance
            next_object += 1
            next_material += 1
        elif isinstance(l, m.PointLight):
            rec["info"] = (LIGHT_POINT, -1, 0, 0)
            rec["a"][:3] = l.position
            rec["radiance"][:3] = l.intensity
        else:
            cos_max, solid, radiance = sun_disc(l)
            rec["info"] = (LIGHT_SUN, -1, 0, 0)
            rec["a"][:3] = _unit(l.direction)
            rec["b"][:2] = (cos_max, solid)
            rec["radiance"][:3] = radiance
    return PackedScene(objects, materials, lights, next_object, len(scene.lights), 1e-5 * scene_extent(scene))


def camera_basis(state: m.CameraState):
    """forward, right, up (orthonormal, right-handed) and tan(fov_y / 2) of a camera state."""
    pos = np.asarray(state.position, dtype=np.float64)
    forward = _unit(np.asarray(state.look_at) - pos)
    up = _unit(state.up)
    if abs(float(np.dot(forward, up))) > 0.999999:     # looking straight along `up`
        up = np.array([0.0, 0.0, 1.0]) if abs(forward[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    right = _unit(np.cross(forward, up))
    true_up = np.cross(right, forward)
    return forward, right, true_up, math.tan(math.radians(state.fov_y) / 2.0)


def camera_uniforms(state: m.CameraState, previous: m.CameraState) -> dict:
    out = {}
    for prefix, st in (("u_cam", state), ("u_prev_cam", previous)):
        f, r, u, t = camera_basis(st)
        out.update({f"{prefix}_pos": tuple(map(float, st.position)), f"{prefix}_forward": tuple(map(float, f)),
                    f"{prefix}_right": tuple(map(float, r)), f"{prefix}_up": tuple(map(float, u))})
        out["u_tan_half_fov" if prefix == "u_cam" else "u_prev_tan_half_fov"] = float(t)
    return out

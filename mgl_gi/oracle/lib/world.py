"""The scene model at one frame as flat float64 tables the oracles index.

Conventions shared with the GL side (they define object ids and materials):
- Objects are the scene's objects in file order (moved by velocity * frame), then one
  quad per quad light, in the order of [[lights]]: a light is also geometry, seen by
  every ray. Its surface is black (albedo 0, roughness 1, metallic 0, specular 0) and
  emits the light's radiance along edge1 x edge2. `object_id` indexes this list.
- Surface rows: the materials in file order, then one row per quad light.
- The absolute ray epsilon is 1e-5 times the extent of the finite scene (objects,
  quad and point lights, camera position, look_at and keys): the largest side of
  their bounding box; spheres and boxes count as their bounding spheres along the
  diagonal, torus as centre +- (major + minor), mandelbulb centre +- 1.25 scale.
- A sun of apparent diameter `angle` > 0 is a disc of half angle angle/2 with
  uniform radiance irradiance / (pi sin^2(angle/2)) (a disc seen under half angle
  theta gives E = L pi sin^2 theta on a surface facing it); angle 0 is a delta light.
- Lights (World.lights, the list NEE picks from): the suns in file order, then the other
  [[lights]] in file order, then every emissive sphere, box and quad in object order (a
  material with max(emission) > 0; emissive planes and SDF shapes are not lights). Each
  emitting object's Primitive.light is its index in that list.
- Light selection data (lib/lights.py uses it), per light: a bounding sphere (centre,
  radius) and a normal cone (axis, cos of its spread, -1 for all directions), and phi, an
  irradiance-at-unit-distance estimate: point I; quad L A (cone: its normal, cos 1);
  sphere L pi r^2; box L S / 4 (S its surface: a convex body's mean cross-section); sun E
  (its bound: the direction and the cos of the half angle). Luminance = Rec. 709 weights.
  Power (the alias table of "power" selection): point 4 pi I; quad pi L A; sphere
  pi L 4 pi r^2; box pi L S; sun E pi R^2, R half the diagonal of the finite scene's box.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ...scene import model as m
from ...scene.features import scene_features
from ...scene.light_selection import alias_table, resolve_light_selection
from .brdf import Surfaces

LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


def _v(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float64)


def _unit(x) -> np.ndarray:
    x = _v(x)
    return x / np.linalg.norm(x)


@dataclass
class Primitive:
    """One intersectable shape. `kind`: sphere, box, plane, quad, torus, mandelbulb."""
    kind: str
    params: dict
    material: int                 # surface row
    light: int = -1               # index into World.lights for quad lights, else -1
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass
class QuadLightData:
    """A quad light or an emissive quad."""
    corner: np.ndarray
    edge1: np.ndarray
    edge2: np.ndarray
    normal: np.ndarray            # unit, edge1 x edge2
    area: float
    radiance: np.ndarray
    kind: str = "quad"


@dataclass
class SphereEmitterData:
    center: np.ndarray
    radius: float
    radiance: np.ndarray
    kind: str = "sphere"


@dataclass
class BoxEmitterData:
    center: np.ndarray
    angle: float                  # rotate_y, radians
    half: np.ndarray
    radiance: np.ndarray
    kind: str = "box"


@dataclass
class PointLightData:
    position: np.ndarray
    intensity: np.ndarray         # W/sr
    kind: str = "point"


@dataclass
class SunData:
    direction: np.ndarray         # unit, towards the sun
    cos_max: float                # cos of the half angle (1 for a delta sun)
    solid_angle: float            # 0 for a delta sun
    radiance: np.ndarray          # disc radiance, or the irradiance of a delta sun
    kind: str = "sun"

    @property
    def delta(self) -> bool:
        return self.solid_angle <= 0.0


@dataclass
class World:
    objects: list
    surfaces: Surfaces            # one row per material, then one per quad light
    glossy_flags: np.ndarray      # per surface row: roughness < threshold and a specular lobe
    lights: list
    environment: np.ndarray       # (3,) sky radiance
    scene_eps: float
    has_specular: bool            # the HAS_SPECULAR variant
    sdf_max_steps: int = 256
    sdf_rel_eps: float = 2e-4
    num_suns: int = 0             # suns come first in `lights`
    light_selection: str = "uniform"    # resolved: uniform, power or importance
    select_bound: np.ndarray = None     # (L, 4) bounding sphere | sun: direction, cos of the half angle
    select_cone: np.ndarray = None      # (L, 4) axis, cos of the normals' spread (-1: all)
    select_phi: np.ndarray = None       # (L,) relative to the largest
    select_pmf: np.ndarray = None       # (L,) power selection
    select_prob: np.ndarray = None      # (L,) float32 alias probabilities
    select_alias: np.ndarray = None     # (L,) alias entries

    @property
    def object_material(self) -> np.ndarray:
        return np.array([o.material for o in self.objects], dtype=np.int64)

    def surfaces_of(self, obj: np.ndarray) -> Surfaces:
        """Surfaces of the objects hit (obj >= 0)."""
        return self.surfaces.take(self.object_material[obj])


def scene_extent(scene: m.Scene) -> float:
    lo, hi = scene_box(scene)
    return float(max(np.max(hi - lo), 1e-6))


def scene_box(scene: m.Scene) -> tuple[np.ndarray, np.ndarray]:
    """The bounding box of the finite scene (the points scene_extent measures)."""
    pts = [scene.camera.position, scene.camera.look_at] + [k.position for k in scene.camera.keys]
    for o in scene.objects:
        if isinstance(o, m.Sphere):
            pts += [_v(o.center) - o.radius, _v(o.center) + o.radius]
        elif isinstance(o, m.Box):
            r = 0.5 * float(np.linalg.norm(_v(o.size)))
            pts += [_v(o.center) - r, _v(o.center) + r]
        elif isinstance(o, m.Quad):
            pts += [o.corner, _v(o.corner) + _v(o.edge1) + _v(o.edge2)]
        elif isinstance(o, m.Torus):
            pts += [_v(o.center) - (o.major + o.minor), _v(o.center) + (o.major + o.minor)]
        elif isinstance(o, m.Mandelbulb):
            pts += [_v(o.center) - 1.25 * o.scale, _v(o.center) + 1.25 * o.scale]
    for lt in scene.lights:
        if isinstance(lt, m.QuadLight):
            pts += [lt.corner, _v(lt.corner) + _v(lt.edge1) + _v(lt.edge2)]
        elif isinstance(lt, m.PointLight):
            pts.append(lt.position)
    p = np.array([_v(x) for x in pts])
    return p.min(axis=0), p.max(axis=0)


def sun_data(lt: m.SunLight) -> SunData:
    d = _unit(lt.direction)
    if lt.angle <= 0.0:
        return SunData(d, 1.0, 0.0, _v(lt.irradiance))
    half = math.radians(lt.angle) / 2.0
    cos_max = math.cos(half)
    return SunData(d, cos_max, 2.0 * math.pi * (1.0 - cos_max), _v(lt.irradiance) / (math.pi * math.sin(half) ** 2))


def _lum(rgb) -> float:
    return max(float(LUMINANCE @ _v(rgb)), 0.0)


def build_world(scene: m.Scene, frame: float = 0.0, sdf_max_steps: int = 256, sdf_rel_eps: float = 2e-4,
                light_selection: str = "auto") -> World:
    """The scene at `frame` (objects moved by velocity * frame)."""
    mats = list(scene.materials.values())
    n_quad = sum(isinstance(lt, m.QuadLight) for lt in scene.lights)
    rows = len(mats) + n_quad
    albedo, emission = np.zeros((rows, 3)), np.zeros((rows, 3))
    rough, metal, spec, glossy = np.ones(rows), np.zeros(rows), np.zeros(rows), np.zeros(rows, bool)
    for i, mat in enumerate(mats):
        albedo[i], emission[i] = mat.albedo, mat.emission
        rough[i], metal[i], spec[i] = mat.roughness, mat.metallic, mat.specular
        glossy[i] = mat.is_glossy(scene.glossy_threshold)
    objects = []
    for o in scene.objects:
        if isinstance(o, m.Mesh):
            raise NotImplementedError("oracle: mesh objects are not supported (no BVH tracer yet)")
        shift = _v(o.velocity) * frame
        mi = scene.material_index(o.material)
        vel = _v(o.velocity)
        if isinstance(o, m.Sphere):
            objects.append(Primitive("sphere", {"center": _v(o.center) + shift, "radius": float(o.radius)}, mi, -1, vel))
        elif isinstance(o, m.Box):
            objects.append(Primitive("box", {"center": _v(o.center) + shift, "angle": math.radians(o.rotate_y),
                                             "half": _v(o.size) / 2.0}, mi, -1, vel))
        elif isinstance(o, m.Plane):
            objects.append(Primitive("plane", {"point": _v(o.point) + shift, "normal": _unit(o.normal)}, mi, -1, vel))
        elif isinstance(o, m.Quad):
            objects.append(Primitive("quad", {"corner": _v(o.corner) + shift, "edge1": _v(o.edge1),
                                              "edge2": _v(o.edge2)}, mi, -1, vel))
        elif isinstance(o, m.Torus):
            objects.append(Primitive("torus", {"center": _v(o.center) + shift, "major": float(o.major),
                                               "minor": float(o.minor)}, mi, -1, vel))
        elif isinstance(o, m.Mandelbulb):
            objects.append(Primitive("mandelbulb", {"center": _v(o.center) + shift, "scale": float(o.scale),
                                                    "power": float(o.power), "iterations": int(o.iterations)},
                                     mi, -1, vel))
    lo, hi = scene_box(scene)
    scene_radius = 0.5 * float(np.linalg.norm(hi - lo))
    lights, phi, power, bound, cone = [], [], [], [], []

    def add(data, ph, pw, b, c=(0.0, 1.0, 0.0, -1.0)):
        lights.append(data)
        phi.append(ph)
        power.append(pw)
        bound.append(b)
        cone.append(c)
        return len(lights) - 1

    def add_quad(corner, e1, e2, radiance):
        cr = np.cross(e1, e2)
        area = float(np.linalg.norm(cr))
        r = 0.5 * max(np.linalg.norm(e1 + e2), np.linalg.norm(e1 - e2))
        L = _lum(radiance)
        return add(QuadLightData(corner, e1, e2, cr / area, area, _v(radiance)), L * area, math.pi * L * area,
                   (*(corner + 0.5 * (e1 + e2)), r), (*(cr / area), 1.0))

    for lt in scene.lights:
        if isinstance(lt, m.SunLight):
            sd = sun_data(lt)
            e = _lum(lt.irradiance)
            add(sd, e, e * math.pi * scene_radius ** 2, (*sd.direction, sd.cos_max))
    num_suns = len(lights)
    row = len(mats)
    for lt in scene.lights:
        if isinstance(lt, m.QuadLight):
            e1, e2 = _v(lt.edge1), _v(lt.edge2)
            li = add_quad(_v(lt.corner), e1, e2, lt.radiance)
            emission[row] = lt.radiance
            objects.append(Primitive("quad", {"corner": _v(lt.corner), "edge1": e1, "edge2": e2}, row, li))
            row += 1
        elif isinstance(lt, m.PointLight):
            add(PointLightData(_v(lt.position), _v(lt.intensity)), _lum(lt.intensity),
                4.0 * math.pi * _lum(lt.intensity), (*_v(lt.position), 0.0))
    for prim in objects[:len(scene.objects)]:
        e = emission[prim.material]
        if not np.max(e) > 0.0 or prim.kind not in ("sphere", "box", "quad"):
            continue
        prm, L = prim.params, _lum(e)
        if prim.kind == "quad":
            prim.light = add_quad(prm["corner"], prm["edge1"], prm["edge2"], e)
        elif prim.kind == "sphere":
            r = prm["radius"]
            prim.light = add(SphereEmitterData(prm["center"], r, e.copy()), L * math.pi * r * r,
                             math.pi * L * 4.0 * math.pi * r * r, (*prm["center"], r))
        else:
            h = prm["half"]
            surface = 8.0 * (h[0] * h[1] + h[1] * h[2] + h[2] * h[0])
            prim.light = add(BoxEmitterData(prm["center"], prm["angle"], h, e.copy()), L * surface / 4.0,
                             math.pi * L * surface, (*prm["center"], float(np.linalg.norm(h))))
    albedo[len(mats):] = 0.0
    surfaces = Surfaces(albedo, rough, metal, spec, emission)
    phi = np.array(phi, dtype=np.float64)
    top = phi.max() if len(phi) else 0.0
    pmf, prob, alias = alias_table(power)
    return World(objects, surfaces, glossy, lights, _v(scene.environment.radiance), 1e-5 * scene_extent(scene),
                 scene_features(scene).has_specular, sdf_max_steps, sdf_rel_eps, num_suns,
                 resolve_light_selection(light_selection, len(lights)), np.array(bound, np.float64).reshape(-1, 4),
                 np.array(cone, np.float64).reshape(-1, 4), phi / top if top > 0.0 else phi, pmf, prob,
                 alias.astype(np.int64))


def offset_ray(world: World, p: np.ndarray, n_geom: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Ray origins a little off the surface, on the side `d` leaves to: scene_eps plus
    2e-5 max|p_i| (the float32 spacing at |p|) along the geometric normal."""
    eps = world.scene_eps + 2e-5 * np.max(np.abs(p), axis=1)
    side = np.where(np.einsum("ij,ij->i", d, n_geom) >= 0.0, 1.0, -1.0)
    return p + (side * eps)[:, None] * n_geom

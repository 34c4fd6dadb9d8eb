"""The scene as plain data: what a scene file says, validated, nothing GPU-specific.

Units are metres; right-handed, +Y up; colours are linear RGB (DESIGN.md).
Vectors are tuples of floats so that scenes are hashable and immutable.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Union

Vec3 = tuple[float, float, float]


def _lerp(a: Vec3, b: Vec3, t: float) -> Vec3:
    return tuple(x + (y - x) * t for x, y in zip(a, b))  # type: ignore[return-value]


@dataclass(frozen=True)
class RenderSettings:
    width: int = 320
    height: int = 180
    spp: int = 1
    bounces: int = 4          # scattering events: 0 = emission only, 1 = direct light, ...
    seed: int = 0


@dataclass(frozen=True)
class CameraKey:
    frame: int
    position: Vec3
    look_at: Vec3


@dataclass(frozen=True)
class CameraState:
    """The camera at one frame: a pinhole."""
    position: Vec3
    look_at: Vec3
    up: Vec3
    fov_y: float              # degrees


@dataclass(frozen=True)
class Camera:
    position: Vec3 = (0.0, 1.0, 3.5)
    look_at: Vec3 = (0.0, 1.0, 0.0)
    up: Vec3 = (0.0, 1.0, 0.0)
    fov_y: float = 40.0
    keys: tuple[CameraKey, ...] = ()

    @property
    def animated(self) -> bool:
        states = {(k.position, k.look_at) for k in self.keys}
        return len(states) > 1

    def at(self, frame: float) -> CameraState:
        """Position and look_at linear between keys, held outside them."""
        if not self.keys:
            return CameraState(self.position, self.look_at, self.up, self.fov_y)
        keys = sorted(self.keys, key=lambda k: k.frame)
        if frame <= keys[0].frame:
            k = keys[0]
            return CameraState(k.position, k.look_at, self.up, self.fov_y)
        for a, b in zip(keys, keys[1:]):
            if frame <= b.frame:
                t = (frame - a.frame) / (b.frame - a.frame)
                return CameraState(_lerp(a.position, b.position, t), _lerp(a.look_at, b.look_at, t),
                                   self.up, self.fov_y)
        k = keys[-1]
        return CameraState(k.position, k.look_at, self.up, self.fov_y)


@dataclass(frozen=True)
class Environment:
    radiance: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Material:
    name: str
    albedo: Vec3 = (0.8, 0.8, 0.8)
    roughness: float = 1.0
    metallic: float = 0.0
    specular: float = 0.04
    emission: Vec3 = (0.0, 0.0, 0.0)

    @property
    def has_specular_lobe(self) -> bool:
        return self.specular > 0.0 or self.metallic > 0.0

    def is_glossy(self, threshold: float = 0.5) -> bool:
        """Glossy: rough below the threshold and reflecting specularly at all (DESIGN.md)."""
        return self.roughness < threshold and self.has_specular_lobe

    @property
    def is_emissive(self) -> bool:
        return max(self.emission) > 0.0


@dataclass(frozen=True)
class _Object:
    material: str


@dataclass(frozen=True)
class Sphere(_Object):
    center: Vec3
    radius: float
    velocity: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Box(_Object):
    center: Vec3
    size: Vec3
    rotate_y: float = 0.0            # degrees, right-handed about +Y
    velocity: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Plane(_Object):
    point: Vec3
    normal: Vec3
    velocity: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Quad(_Object):
    corner: Vec3
    edge1: Vec3
    edge2: Vec3                      # normal = edge1 x edge2
    velocity: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Torus(_Object):
    center: Vec3
    major: float
    minor: float                     # the ring lies in the XZ plane, axis +Y
    velocity: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Mandelbulb(_Object):
    center: Vec3
    scale: float = 1.0
    power: float = 8.0
    iterations: int = 8
    velocity: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Mesh(_Object):
    file: str                        # the mesh file ("" for a mesh given as arrays)
    translate: Vec3 = (0.0, 0.0, 0.0)
    scale: float = 1.0
    rotate_y: float = 0.0
    velocity: Vec3 = (0.0, 0.0, 0.0)
    data: object = None              # scene.mesh.MeshData given in code (compared by identity), else None


SceneObject = Union[Sphere, Box, Plane, Quad, Torus, Mandelbulb, Mesh]
SDF_SHAPES = (Torus, Mandelbulb)     # intersected by sphere tracing; the rest analytically


@dataclass(frozen=True)
class QuadLight:
    corner: Vec3
    edge1: Vec3
    edge2: Vec3                      # emits along edge1 x edge2, one-sided
    radiance: Vec3

    @property
    def area(self) -> float:
        c = _cross(self.edge1, self.edge2)
        return math.sqrt(sum(x * x for x in c))


@dataclass(frozen=True)
class PointLight:
    position: Vec3
    intensity: Vec3                  # W/sr


@dataclass(frozen=True)
class SunLight:
    direction: Vec3                  # towards the light
    irradiance: Vec3                 # W/m^2 on a surface facing the sun
    angle: float = 0.0               # apparent diameter, degrees; 0 = a delta light


Light = Union[QuadLight, PointLight, SunLight]


def _cross(a: Vec3, b: Vec3) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@dataclass(frozen=True)
class Scene:
    """A whole scene file, validated. `materials` keeps the file's order."""
    render: RenderSettings = RenderSettings()
    camera: Camera = Camera()
    environment: Environment = Environment()
    materials: dict[str, Material] = field(default_factory=dict)
    objects: tuple[SceneObject, ...] = ()
    lights: tuple[Light, ...] = ()
    glossy_threshold: float = 0.5
    path: Optional[Path] = None

    def __hash__(self):  # dict field: hash by identity of the file content we care about
        return hash((self.render, self.camera, self.environment, tuple(self.materials.values()),
                     self.objects, self.lights, self.glossy_threshold))

    def material_index(self, name: str) -> int:
        return list(self.materials).index(name)

    def with_render(self, **changes) -> "Scene":
        """A copy with some render settings replaced (command-line flags override the file)."""
        from dataclasses import replace
        return replace(self, render=replace(self.render, **{k: v for k, v in changes.items() if v is not None}))

    def with_camera_held(self, frame: int = 0) -> "Scene":
        """A copy whose camera stays where its path is at `frame` (no camera keys); moving
        objects keep moving."""
        from dataclasses import replace
        c = self.camera.at(frame)
        return replace(self, camera=replace(self.camera, position=c.position, look_at=c.look_at, keys=()))

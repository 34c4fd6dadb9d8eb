"""What a scene uses, so the pipeline can skip what it does not need."""
from __future__ import annotations

from dataclasses import dataclass

from . import model as m


@dataclass(frozen=True)
class SceneFeatures:
    has_glossy: bool        # any material glossy by the threshold: SSDO runs
    has_matte: bool         # any material matte: SSAO runs
    has_specular: bool      # any specular lobe at all: the specular buffer exists
    has_sdf: bool           # sphere-traced shapes: the marching code is compiled in
    has_mandelbulb: bool
    has_torus: bool
    has_mesh: bool
    has_emissive: bool      # emissive materials or quad lights
    has_motion: bool        # the camera or an object moves: reprojection search runs
    has_quad_light: bool
    has_point_light: bool
    has_sun: bool
    has_environment: bool   # non-black sky
    num_textures: int = 0   # base-colour textures of the meshes (a texture array): HAS_TEXTURES
    # Emissive objects that next-event estimation samples (glsl/lib/lights.glsl): emissive quads
    # are quad lights (has_quad_light), spheres by their cone, boxes by their faces, meshes by area.
    has_sphere_light: bool = False
    has_box_light: bool = False
    has_mesh_light: bool = False
    num_lights: int = 0     # lights NEE picks from: the scene's lights and the emitters above
    # a point light or a sun of angle 0: the path tracer's first-vertex visibility codes (diffuse.w,
    # glsl/lib/shadow.glsl) can be non-zero, and the filters' SHADOW_STOP reads them
    has_delta_light: bool = False

    def defines(self) -> dict[str, int]:
        """The shader #defines that these features switch on."""
        names = {"HAS_SPECULAR": self.has_specular, "HAS_SDF": self.has_sdf,
                 "HAS_MANDELBULB": self.has_mandelbulb, "HAS_TORUS": self.has_torus,
                 "HAS_MESH": self.has_mesh, "HAS_QUAD_LIGHT": self.has_quad_light,
                 "HAS_POINT_LIGHT": self.has_point_light, "HAS_SUN": self.has_sun,
                 "HAS_SPHERE_LIGHT": self.has_sphere_light, "HAS_BOX_LIGHT": self.has_box_light,
                 "HAS_MESH_LIGHT": self.has_mesh_light}
        out = {k: 1 for k, v in names.items() if v}
        if self.num_textures:
            out.update(HAS_TEXTURES=1, NUM_TEXTURES=self.num_textures)
        return out


SAMPLED_EMITTER_SHAPES = (m.Sphere, m.Box, m.Quad, m.Mesh)


def emitter_objects(scene: m.Scene) -> list[int]:
    """Indices of the objects that are lights for next-event estimation: spheres, boxes, quads
    and meshes whose material (the scene's `material`) emits. Emissive planes (infinite), SDF
    shapes (no closed-form sampling) and meshes that emit through their file's own part materials
    (no scene material) are found by BSDF sampling alone."""
    out = []
    for i, o in enumerate(scene.objects):
        if isinstance(o, SAMPLED_EMITTER_SHAPES) and o.material and scene.materials[o.material].is_emissive:
            out.append(i)
    return out


def scene_features(scene: m.Scene) -> SceneFeatures:
    used = {o.material for o in scene.objects if o.material}
    mats = [scene.materials[n] for n in scene.materials if n in used]
    num_textures = 0
    meshes = [o for o in scene.objects if isinstance(o, m.Mesh)]
    if meshes:
        from .gpu import pack_meshes         # the meshes' own part materials (files read once, cached)
        from .mesh import mesh_geometry
        for o in meshes:
            g = mesh_geometry(o)
            if not o.material:
                mats.extend(p.material("<mesh part>") for p in (g.data.parts if g.data is not None else ()))
        num_textures = len(pack_meshes(tuple(meshes)).textures)
        if any(not o.material for o in meshes) and not any(isinstance(x, m.Material) and x.name == "<mesh part>"
                                                           for x in mats):
            mats.append(m.Material("<mesh default>"))
    th = scene.glossy_threshold
    emitters = [scene.objects[i] for i in emitter_objects(scene)]
    return SceneFeatures(
        has_glossy=any(x.is_glossy(th) for x in mats),
        has_matte=any(not x.is_glossy(th) for x in mats),
        has_specular=any(x.has_specular_lobe for x in mats),
        has_sdf=any(isinstance(o, m.SDF_SHAPES) for o in scene.objects),
        has_mandelbulb=any(isinstance(o, m.Mandelbulb) for o in scene.objects),
        has_torus=any(isinstance(o, m.Torus) for o in scene.objects),
        has_mesh=any(isinstance(o, m.Mesh) for o in scene.objects),
        has_emissive=any(x.is_emissive for x in mats) or any(isinstance(l, m.QuadLight) for l in scene.lights),
        has_motion=scene.camera.animated or any(any(v != 0 for v in o.velocity) for o in scene.objects),
        has_quad_light=any(isinstance(l, m.QuadLight) for l in scene.lights)
        or any(isinstance(o, m.Quad) for o in emitters),
        has_point_light=any(isinstance(l, m.PointLight) for l in scene.lights),
        has_sun=any(isinstance(l, m.SunLight) for l in scene.lights),
        has_environment=max(scene.environment.radiance) > 0.0,
        num_textures=num_textures,
        has_sphere_light=any(isinstance(o, m.Sphere) for o in emitters),
        has_box_light=any(isinstance(o, m.Box) for o in emitters),
        has_mesh_light=any(isinstance(o, m.Mesh) for o in emitters),
        num_lights=len(scene.lights) + len(emitters),
        has_delta_light=any(isinstance(l, m.PointLight) or (isinstance(l, m.SunLight) and l.angle == 0.0)
                            for l in scene.lights),
    )

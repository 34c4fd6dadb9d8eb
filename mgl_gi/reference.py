"""An independent unbiased reference: the same scene rendered by Mitsuba 3 (optional dependency).

Only what converts exactly is converted: spheres, boxes, quads, planes (as large rectangles),
triangle meshes (their placed triangles at the frame, flat: Mitsuba's mesh without normals),
quad and point lights, delta suns (directional emitters), a constant sky, and emissive
spheres, boxes, quads and meshes as one-sided area emitters. Lambert materials (specular = 0,
metallic = 0) become Mitsuba's two-sided `diffuse`; any other material becomes `mgl_gi_brdf`,
a Mitsuba BSDF plugin written here from eq. 3 (the factored Lambert + GGX/Smith/Schlick BRDF
of glsl/lib/brdf.glsl, the same lobe-selection sampling), two-sided like mgl_gi's shading.
Anything else (SDF shapes, sun discs, mirror-smooth roughness) raises MglGiError naming it.
Mitsuba's `path` integrator with max_depth = bounces + 1 counts scattering events as mgl_gi
does (DESIGN.md), and a box pixel filter matches mgl_gi's jittered samples. Mitsuba picks
an emitter uniformly for NEE and samples spheres by their cone, other shapes by area.

Variant: whatever is set, else `llvm_ad_rgb` where DRJIT_LIBLLVM_PATH is set (vectorized: the
Python BSDF is traced once), else `scalar_rgb` (the Python BSDF runs per ray: slow).
"""
from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import numpy as np

from .errors import MglGiError
from .scene import model as m


def _mitsuba():
    try:
        import mitsuba as mi
    except ImportError as e:
        raise MglGiError(f"the Mitsuba reference needs `pip install mitsuba` ({e})") from None
    if mi.variant() is None:
        variant = "scalar_rgb"
        if os.environ.get("DRJIT_LIBLLVM_PATH") and "llvm_ad_rgb" in mi.variants():
            variant = "llvm_ad_rgb"
        mi.set_variant(variant)
    _register_brdf(mi)
    return mi


_REGISTERED: set = set()
DELTA_ALPHA = 1e-3          # as glsl/lib/brdf.glsl: below this GGX alpha the lobe is a mirror


def _register_brdf(mi) -> None:
    """Registers `mgl_gi_brdf` for the current variant (once)."""
    if mi.variant() in _REGISTERED:
        return
    import drjit as dr

    class FactoredBrdf(mi.BSDF):
        """eq. 3: m (1 - F(n.wi)) (1 - F(n.wo)) + g F(h.wo), Lambert m, GGX g with separable Smith
        G, Schlick F (F0 = mix(specular, albedo, metallic); F = 0 without a specular lobe).
        Sampling: the glossy lobe with probability lum(ks) / (lum(ks) + lum(kd)) (kd, ks at the
        mirror direction, eq. 7-8), GGX normals, else cosine. Mitsuba's si.wi is mgl_gi's wo."""

        def __init__(self, props):
            mi.BSDF.__init__(self, props)
            self.albedo = mi.Color3f(props["albedo"])
            self.roughness = float(props["roughness"])
            self.metallic = float(props["metallic"])
            self.specular = float(props["specular"])
            self.lobe = self.specular > 0.0 or self.metallic > 0.0
            self.alpha = self.roughness * self.roughness
            flags = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.GlossyReflection | \
                mi.BSDFFlags.FrontSide | mi.BSDFFlags.BackSide
            self.m_components = [flags]
            self.m_flags = flags

        def _fresnel(self, cos_theta):
            if not self.lobe:
                return mi.Color3f(0.0)
            f0 = dr.lerp(mi.Color3f(self.specular), self.albedo, self.metallic)
            k = 1.0 - dr.clip(cos_theta, 0.0, 1.0)
            return f0 + (1.0 - f0) * (k * k * k * k * k)

        def _lum(self, c):
            return 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]

        def _p_glossy(self, cos_o):
            fs = self._fresnel(cos_o)
            kd = (1.0 - fs) * (1.0 - fs) * self.albedo * (1.0 - self.metallic)
            g, m = self._lum(fs), self._lum(kd)
            return dr.select(g + m > 0.0, g / dr.maximum(g + m, 1e-30), 0.0)

        def _d(self, noh):
            a2 = self.alpha * self.alpha
            d = noh * noh * (a2 - 1.0) + 1.0
            return a2 / (dr.pi * d * d)

        def _g1(self, nov):
            a2 = self.alpha * self.alpha
            return 2.0 * nov / (nov + dr.sqrt(a2 + (1.0 - a2) * nov * nov))

        def _local(self, si, wo):
            """mgl_gi's (wo, wi) in the frame whose normal faces the viewer (two-sided shading)."""
            flip = mi.Frame3f.cos_theta(si.wi) < 0.0
            v = mi.Vector3f(si.wi.x, si.wi.y, dr.select(flip, -si.wi.z, si.wi.z))
            l = mi.Vector3f(wo.x, wo.y, dr.select(flip, -wo.z, wo.z))
            return v, l

        def _eval_pdf(self, v, l):
            nol, nov = l.z, v.z
            ok = (nol > 0.0) & (nov > 0.0)
            h = dr.normalize(l + v)
            fm = (1.0 - self._fresnel(nol)) * (1.0 - self._fresnel(nov)) * self.albedo * (1.0 - self.metallic) / dr.pi
            pg = self._p_glossy(nov)
            d = self._d(h.z)
            fg = self._fresnel(dr.dot(v, h)) * (d * self._g1(nol) * self._g1(nov) /
                                                 dr.maximum(4.0 * nol * nov, 1e-30))
            f = (fm + (fg if self.lobe else 0.0)) * nol
            pdf = (1.0 - pg) * nol / dr.pi
            if self.lobe:
                pdf += pg * d * h.z / (4.0 * dr.maximum(dr.dot(v, h), 1e-8))
            return dr.select(ok, f, 0.0), dr.select(nol > 0.0, pdf, 0.0)

        def eval(self, ctx, si, wo, active=True):
            v, l = self._local(si, wo)
            return self._eval_pdf(v, l)[0]

        def pdf(self, ctx, si, wo, active=True):
            v, l = self._local(si, wo)
            return self._eval_pdf(v, l)[1]

        def eval_pdf(self, ctx, si, wo, active=True):
            v, l = self._local(si, wo)
            return self._eval_pdf(v, l)

        def sample(self, ctx, si, sample1, sample2, active=True):
            flip = mi.Frame3f.cos_theta(si.wi) < 0.0
            v = mi.Vector3f(si.wi.x, si.wi.y, dr.abs(si.wi.z))
            pg = self._p_glossy(v.z)
            phi = 2.0 * dr.pi * sample2.x
            glossy = sample1 < pg
            a2 = self.alpha * self.alpha
            cos2_h = (1.0 - sample2.y) / (1.0 + (a2 - 1.0) * sample2.y)
            cos_h, sin_h = dr.sqrt(cos2_h), dr.sqrt(dr.maximum(0.0, 1.0 - cos2_h))
            h = mi.Vector3f(sin_h * dr.cos(phi), sin_h * dr.sin(phi), cos_h)
            l_glossy = 2.0 * dr.dot(v, h) * h - v
            sin_t, cos_t = dr.sqrt(sample2.y), dr.sqrt(dr.maximum(0.0, 1.0 - sample2.y))
            l_matte = mi.Vector3f(sin_t * dr.cos(phi), sin_t * dr.sin(phi), cos_t)
            l = dr.select(glossy, l_glossy, l_matte)
            f, pdf = self._eval_pdf(v, l)
            bs = mi.BSDFSample3f()
            bs.wo = mi.Vector3f(l.x, l.y, dr.select(flip, -l.z, l.z))
            bs.pdf = pdf
            bs.eta = 1.0
            bs.sampled_type = dr.select(glossy, mi.UInt32(+mi.BSDFFlags.GlossyReflection),
                                        mi.UInt32(+mi.BSDFFlags.DiffuseReflection))
            bs.sampled_component = mi.UInt32(0)
            ok = (pdf > 0.0) & (l.z > 0.0)
            return bs, dr.select(ok, f / dr.maximum(pdf, 1e-30), 0.0)

        def traverse(self, callback):
            pass

        def to_string(self):
            return "FactoredBrdf"

    mi.register_bsdf("mgl_gi_brdf", lambda props: FactoredBrdf(props))
    _REGISTERED.add(mi.variant())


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


def _bsdf(mi, scene: m.Scene, mat: m.Material, where: str) -> dict:
    if not mat.has_specular_lobe:
        return _lambert(mi, mat.albedo)
    if mat.roughness ** 2 < DELTA_ALPHA:
        raise MglGiError(f"{where}: material '{mat.name}' is mirror-smooth (a delta lobe): not converted to Mitsuba")
    return {"type": "mgl_gi_brdf", "albedo": mi.ScalarColor3f(*mat.albedo), "roughness": float(mat.roughness),
            "metallic": float(mat.metallic), "specular": float(mat.specular)}


def _mesh_file(o: m.Mesh, frame: int, folder: Path, i: int) -> str:
    """The placed mesh's triangles at `frame` as a PLY file for Mitsuba (flat: no normals)."""
    import trimesh
    from .scene.mesh import mesh_geometry
    tri = mesh_geometry(o).triangles.astype(np.float64) + np.asarray(o.velocity) * frame
    path = folder / f"mesh_{i}.ply"
    trimesh.Trimesh(tri.reshape(-1, 3), np.arange(len(tri) * 3).reshape(-1, 3), process=False).export(path)
    return str(path)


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
    folder = None
    for i, o in enumerate(scene.objects):
        mat = scene.materials[o.material] if o.material else m.Material("<mesh default>")
        shape: dict
        shift = np.asarray(o.velocity, np.float64) * frame       # objects move by velocity * frame
        if isinstance(o, m.Sphere):
            shape = {"type": "sphere", "center": (np.asarray(o.center) + shift).tolist(), "radius": o.radius}
        elif isinstance(o, m.Box):
            t = mi.ScalarTransform4f().translate((np.asarray(o.center) + shift).tolist()).rotate(
                [0, 1, 0], o.rotate_y).scale([s / 2 for s in o.size])
            shape = {"type": "cube", "to_world": t}
        elif isinstance(o, m.Quad):
            shape = {"type": "rectangle", "to_world": _parallelogram(mi, np.asarray(o.corner) + shift, o.edge1, o.edge2)}
        elif isinstance(o, m.Plane):
            n = np.asarray(o.normal, float) / np.linalg.norm(o.normal)
            a = np.cross(n, [0, 0, 1] if abs(n[2]) < 0.9 else [1, 0, 0])
            a /= np.linalg.norm(a)
            b = np.cross(n, a)
            size = 1e4
            corner = np.asarray(o.point) + shift - size * (a + b)
            shape = {"type": "rectangle", "to_world": _parallelogram(mi, corner, 2 * size * b, 2 * size * a)}
        elif isinstance(o, m.Mesh):
            if not o.material:
                raise MglGiError(f"objects[{i}]: a mesh without a material (its file's colour) is not converted")
            folder = folder or Path(tempfile.mkdtemp(prefix="mgl_gi_mitsuba_"))
            shape = {"type": "ply", "filename": _mesh_file(o, frame, folder, i), "face_normals": True}
        else:
            raise MglGiError(f"objects[{i}]: shape {type(o).__name__.lower()} has no exact Mitsuba counterpart here")
        shape["bsdf"] = _bsdf(mi, scene, mat, f"objects[{i}]")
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

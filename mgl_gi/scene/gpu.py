"""Packs a scene into the std430 buffers that glsl/lib/scene.glsl declares (keep both in step)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import model as m
from .bvh import NODE_DTYPE
from .features import emitter_objects
from .light_selection import alias_table
from .mesh import mesh_geometry

SHAPE_IDS = {m.Sphere: 0, m.Box: 1, m.Plane: 2, m.Quad: 3, m.Torus: 4, m.Mandelbulb: 5, m.Mesh: 6}
LIGHT_QUAD, LIGHT_POINT, LIGHT_SUN, LIGHT_SPHERE, LIGHT_BOX, LIGHT_MESH = 0, 1, 2, 3, 4, 5
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])      # as luminance() in glsl/lib/common.glsl

OBJECT_DTYPE = np.dtype([("a", "<f4", 4), ("b", "<f4", 4), ("c", "<f4", 4), ("velocity", "<f4", 4), ("info", "<i4", 4)])
MATERIAL_DTYPE = np.dtype([("albedo_roughness", "<f4", 4), ("emission_metallic", "<f4", 4), ("specular_glossy", "<f4", 4)])
LIGHT_DTYPE = np.dtype([("info", "<i4", 4), ("a", "<f4", 4), ("b", "<f4", 4), ("c", "<f4", 4), ("radiance", "<f4", 4)])
# Meshes (glsl/lib/bvh.glsl): an instance per scene mesh, the BVH nodes and triangles of all of
# them (each mesh's nodes and triangles contiguous), 3 octahedral vertex normals per triangle.
MESH_DTYPE = np.dtype([("offset", "<f4", 4), ("info", "<i4", 4)])
# `part`: the triangle's index into its mesh's part materials (MeshInstance.info.w + part is the
# material, when the scene object names none).
TRIANGLE_DTYPE = np.dtype([("v0", "<f4", 3), ("mesh", "<i4"), ("v1", "<f4", 3), ("has_normals", "<i4"),
                           ("v2", "<f4", 3), ("part", "<i4")])
TRIANGLE_NORMALS_DTYPE = np.dtype([("n", "<u4", 3), ("pad", "<u4")])
# Texture coordinates of the three corners (scenes with textures only: HAS_TEXTURES).
TRIANGLE_UV_DTYPE = np.dtype([("uv01", "<f4", 4), ("uv2", "<f4", 4)])
# Light selection (glsl/lib/lights.glsl): a bound per light for the per-point importance, and the
# power alias table. bound: bounding-sphere centre and radius (suns: unit direction, cos of the
# half angle); cone: emission axis and cos of the normals' spread (-1: every direction).
LIGHT_SELECT_DTYPE = np.dtype([("bound", "<f4", 4), ("cone", "<f4", 4), ("sin_o", "<f4"), ("phi", "<f4"),
                               ("pmf", "<f4"), ("prob", "<f4"), ("alias", "<i4"), ("pad", "<i4", 3)])
# Emissive meshes: per triangle of each, in the mesh's leaf order, its alias-table entry (sampling by area).
EMITTER_TRIANGLE_DTYPE = np.dtype([("prob", "<f4"), ("triangle", "<i4"), ("alias_triangle", "<i4"), ("pad", "<i4")])
assert OBJECT_DTYPE.itemsize == 80 and MATERIAL_DTYPE.itemsize == 48 and LIGHT_DTYPE.itemsize == 80
assert LIGHT_SELECT_DTYPE.itemsize == 64 and EMITTER_TRIANGLE_DTYPE.itemsize == 16
assert MESH_DTYPE.itemsize == 32 and TRIANGLE_DTYPE.itemsize == 48 and TRIANGLE_NORMALS_DTYPE.itemsize == 16
assert TRIANGLE_UV_DTYPE.itemsize == 32

# SSBO bindings, as glsl/lib/scene.glsl and glsl/lib/bvh.glsl declare them.
BIND_OBJECTS, BIND_MATERIALS, BIND_LIGHTS = 0, 1, 2
BIND_MESHES, BIND_BVH_NODES, BIND_TRIANGLES, BIND_TRIANGLE_NORMALS = 3, 4, 5, 6
BIND_LIGHT_SELECT, BIND_EMITTER_TRIANGLES = 7, 8
BIND_TRIANGLE_UVS = 9


@dataclass
class PackedMeshes:
    """The static part of a scene's meshes: built once, uploaded once, moved by `MESH_DTYPE.offset`."""
    nodes: np.ndarray           # NODE_DTYPE, every mesh's BVH, child indices global
    triangles: np.ndarray       # TRIANGLE_DTYPE, in leaf order
    normals: np.ndarray         # TRIANGLE_NORMALS_DTYPE, one per triangle (1 dummy if no mesh is smooth)
    roots: list                 # root node of each mesh
    bounds: list                # (lo, hi) of each mesh at frame 0
    parts: list = None          # each mesh's PartMaterials
    uvs: np.ndarray = None      # TRIANGLE_UV_DTYPE per triangle; None when no mesh has a texture
    textures: list = None       # every mesh's base-colour images (H x W x 3 float32 linear), in order
    texture_offsets: list = None   # each mesh's first texture in `textures`
    first_triangles: list = None   # index of each mesh's first triangle in `triangles`


@dataclass
class PackedScene:
    objects: np.ndarray
    materials: np.ndarray
    lights: np.ndarray
    num_objects: int
    num_lights: int
    scene_eps: float
    meshes: np.ndarray = None       # MESH_DTYPE per mesh at this frame; None without meshes
    mesh_data: PackedMeshes = None
    mesh_bounds: tuple = None       # (lo, hi) of all meshes at this frame
    light_select: np.ndarray = None     # LIGHT_SELECT_DTYPE per light
    num_suns: int = 0                   # suns come first in `lights`
    emitter_triangles: np.ndarray = None    # EMITTER_TRIANGLE_DTYPE; None without emissive meshes

    @property
    def textures(self) -> list:
        """The base-colour texture images of the scene's meshes (layer order), [] without."""
        if self.mesh_data is None or not self.mesh_data.textures:
            return []
        return self.mesh_data.textures

    @property
    def num_meshes(self) -> int:
        return 0 if self.meshes is None else len(self.meshes)

    def storage(self) -> dict:
        """SSBO binding -> array. The mesh arrays are the same objects from frame to frame
        (cached), so an uploader can skip them when they have not changed."""
        out = {BIND_OBJECTS: self.objects, BIND_MATERIALS: self.materials, BIND_LIGHTS: self.lights,
               BIND_LIGHT_SELECT: self.light_select}
        if self.emitter_triangles is not None:
            out[BIND_EMITTER_TRIANGLES] = self.emitter_triangles
        if self.meshes is not None:
            out.update({BIND_MESHES: self.meshes, BIND_BVH_NODES: self.mesh_data.nodes,
                        BIND_TRIANGLES: self.mesh_data.triangles,
                        BIND_TRIANGLE_NORMALS: self.mesh_data.normals})
            if self.mesh_data.uvs is not None:
                out[BIND_TRIANGLE_UVS] = self.mesh_data.uvs
        return out

    def light_uniforms(self) -> dict:
        """The uniforms of light selection (glsl/lib/lights.glsl) besides u_num_lights."""
        return {"u_num_suns": self.num_suns}

    def mesh_uniforms(self) -> dict:
        """The uniforms glsl/lib/bvh.glsl and the rasterized prepass read (empty without meshes)."""
        if self.meshes is None:
            return {}
        lo, hi = self.mesh_bounds
        out = {"u_num_meshes": self.num_meshes, "u_num_triangles": len(self.mesh_data.triangles),
               "u_mesh_bounds_min": tuple(map(float, lo)), "u_mesh_bounds_max": tuple(map(float, hi))}
        if self.textures:
            sizes = [(int(t.shape[1]), int(t.shape[0])) for t in self.textures]
            out["u_texture_sizes"] = sizes if len(sizes) > 1 else sizes[0]   # moderngl: an array of 1 is one value
        return out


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
    lo, hi = scene_bounds(scene)
    return float(max(np.max(hi - lo), 1e-6))


def scene_bounds(scene: m.Scene) -> tuple[np.ndarray, np.ndarray]:
    """Bounding box (lo, hi) of the finite part of the scene (objects, lights, camera)."""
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
        elif isinstance(o, m.Mesh):
            pts += [tuple(map(float, b)) for b in mesh_geometry(o).bounds]
    for l in scene.lights:
        if isinstance(l, m.QuadLight):
            pts += [l.corner, tuple(a + b + c for a, b, c in zip(l.corner, l.edge1, l.edge2))]
        elif isinstance(l, m.PointLight):
            pts.append(l.position)
    p = np.asarray(pts, dtype=np.float64)
    return p.min(axis=0), p.max(axis=0)


def _oct_encode(n: np.ndarray) -> np.ndarray:
    """Unit vectors (... x 3) as octahedral coordinates in one uint32 (GLSL unpackSnorm2x16: x low)."""
    p = n[..., :2] / np.maximum(np.abs(n).sum(axis=-1, keepdims=True), 1e-30)
    sign = np.where(p >= 0.0, 1.0, -1.0)
    folded = (1.0 - np.abs(p[..., ::-1])) * sign
    p = np.where(n[..., 2:3] < 0.0, folded, p)
    q = np.round(np.clip(p, -1.0, 1.0) * 32767.0).astype(np.int32) & 0xFFFF
    return (q[..., 0] | (q[..., 1] << 16)).astype(np.uint32)


_PACKED_MESHES: dict = {}


def clear_mesh_caches() -> None:
    """Forgets every mesh read, built or packed (frees their memory)."""
    from .mesh import clear_caches
    clear_caches()
    _PACKED_MESHES.clear()


def pack_meshes(meshes: tuple) -> PackedMeshes:
    """Every scene mesh's triangles and BVH in one set of arrays (cached for the last scene)."""
    geoms = [mesh_geometry(o) for o in meshes]
    hit = _PACKED_MESHES.get("last")
    if hit is not None and len(hit[0]) == len(geoms) and all(a is b for a, b in zip(hit[0], geoms)):
        return hit[1]
    n_tri = sum(len(g.triangles) for g in geoms)
    n_nodes = sum(len(g.bvh.nodes) for g in geoms)
    nodes = np.zeros(n_nodes, NODE_DTYPE)
    tris = np.zeros(n_tri, TRIANGLE_DTYPE)
    smooth = any(g.normals is not None for g in geoms)
    normals = np.zeros(n_tri if smooth else 1, TRIANGLE_NORMALS_DTYPE)
    textured = any(g.data is not None and g.data.textures and g.uvs is not None for g in geoms)
    uvs = np.zeros(n_tri, TRIANGLE_UV_DTYPE) if textured else None
    textures, texture_offsets = [], []
    roots, firsts, node0, tri0 = [], [], 0, 0
    for mi, g in enumerate(geoms):
        texture_offsets.append(len(textures))
        if textured and g.data is not None:
            textures.extend(g.data.textures)
        if uvs is not None and g.uvs is not None:
            uv = uvs[tri0:tri0 + len(g.triangles)]
            uv["uv01"] = g.uvs[:, :2].reshape(-1, 4)
            uv["uv2"][:, :2] = g.uvs[:, 2]
        nn, nt = len(g.bvh.nodes), len(g.triangles)
        block = g.bvh.nodes.copy()
        block["left_first"] += np.where(block["count"] > 0, tri0, node0)
        nodes[node0:node0 + nn] = block
        t = tris[tri0:tri0 + nt]
        t["v0"], t["v1"], t["v2"] = g.triangles[:, 0], g.triangles[:, 1], g.triangles[:, 2]
        t["mesh"] = mi
        if g.parts is not None:
            t["part"] = g.parts
        if g.normals is not None:
            good = np.all(np.linalg.norm(g.normals, axis=2) > 0.5, axis=1)   # zero normals: flat
            t["has_normals"] = good
            normals["n"][tri0:tri0 + nt] = _oct_encode(g.normals)
        roots.append(node0)
        firsts.append(tri0)
        node0 += nn
        tri0 += nt
    packed = PackedMeshes(nodes, tris, normals, roots, [g.bounds for g in geoms],
                          [g.data.parts if g.data is not None else () for g in geoms], uvs, textures, texture_offsets,
                          firsts)
    _PACKED_MESHES["last"] = (geoms, packed)
    return packed


def pack_scene(scene: m.Scene, frame: float = 0.0) -> PackedScene:
    """The scene at `frame` (objects moved by velocity * frame), as std430 arrays.

    Objects keep the scene file's order (their index is the G-buffer's object_id); the
    quad lights' emitting quads follow. Materials: the file's, then one per quad light,
    then, for each mesh without a `material`, one per part of it (mesh.PartMaterial; its
    MeshInstance.info.w is the first, triangles add their `part`; the material's
    specular_glossy.z is 1 + its texture's layer, 0 for none).
    """
    mats = list(scene.materials.values())
    n_quad_lights = sum(isinstance(l, m.QuadLight) for l in scene.lights)
    meshes = [o for o in scene.objects if isinstance(o, m.Mesh)]
    mesh_data = pack_meshes(tuple(meshes)) if meshes else None
    n_mesh_mats = sum(len(mesh_data.parts[i]) or 1 for i, o in enumerate(meshes) if not o.material)
    materials = np.zeros(max(1, len(mats) + n_quad_lights + n_mesh_mats), MATERIAL_DTYPE)
    for i, mat in enumerate(mats):
        materials[i] = ((*mat.albedo, mat.roughness), (*mat.emission, mat.metallic),
                        (mat.specular, float(mat.is_glossy(scene.glossy_threshold)), 0, 0))
    objects = np.zeros(max(1, len(scene.objects) + n_quad_lights), OBJECT_DTYPE)
    instances = np.zeros(len(meshes), MESH_DTYPE) if meshes else None
    next_mesh_material = len(mats) + n_quad_lights
    bounds_lo, bounds_hi = np.full(3, np.inf), np.full(3, -np.inf)
    for i, o in enumerate(scene.objects):
        rec = objects[i]
        shift = np.asarray(o.velocity) * frame
        rec["velocity"][:3] = o.velocity
        if isinstance(o, m.Mesh):
            mi = len([x for x in scene.objects[:i] if isinstance(x, m.Mesh)])
            first_part = -1
            if o.material:
                mat = scene.material_index(o.material)
            else:
                mat = first_part = next_mesh_material
                parts = mesh_data.parts[mi] or (None,)
                for pi, part in enumerate(parts):
                    d = part.material("<mesh part>") if part is not None else m.Material("<mesh default>")
                    layer = 0 if part is None or part.texture is None else \
                        1 + mesh_data.texture_offsets[mi] + part.texture
                    materials[mat + pi] = ((*d.albedo, d.roughness), (*d.emission, d.metallic),
                                           (d.specular, float(d.is_glossy(scene.glossy_threshold)), layer, 0))
                next_mesh_material += len(parts)
            rec["info"] = (SHAPE_IDS[m.Mesh], mat, -1, mi)
            lo, hi = mesh_data.bounds[mi]
            rec["a"][:3], rec["b"][:3] = lo + shift, hi + shift
            instances[mi] = ((*shift, 0.0), (mesh_data.roots[mi], i, mat, first_part))
            bounds_lo, bounds_hi = np.minimum(bounds_lo, lo + shift), np.maximum(bounds_hi, hi + shift)
            continue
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
    lo, hi = scene_bounds(scene)
    lights, select, num_lights, num_suns, emitter_tris = _pack_lights(scene, frame, objects, materials, len(mats),
                                                                       mesh_data, 0.5 * float(np.linalg.norm(hi - lo)))
    return PackedScene(objects, materials, lights, len(scene.objects) + n_quad_lights, num_lights,
                       1e-5 * float(max(np.max(hi - lo), 1e-6)), instances, mesh_data,
                       (bounds_lo, bounds_hi) if meshes else None, select, num_suns, emitter_tris)


def _luminance(rgb) -> float:
    return max(float(np.dot(LUMINANCE, np.asarray(rgb, np.float64))), 0.0)


def light_order(scene: m.Scene) -> list:
    """The lights next-event estimation picks from, in their packed order: suns first (so that
    escaping rays loop over u_num_suns only), then the other [[lights]] in file order, then the
    emissive objects (features.emitter_objects) in object order. Items: ("light", index into
    scene.lights) or ("object", index into scene.objects)."""
    suns = [("light", i) for i, l in enumerate(scene.lights) if isinstance(l, m.SunLight)]
    rest = [("light", i) for i, l in enumerate(scene.lights) if not isinstance(l, m.SunLight)]
    return suns + rest + [("object", i) for i in emitter_objects(scene)]


_EMITTER_TRIANGLES: dict = {}


def _mesh_emitter_table(mesh_data: PackedMeshes, mi: int) -> tuple[np.ndarray, float, np.ndarray, float, float]:
    """Alias table over mesh mi's triangles by area (EMITTER_TRIANGLE_DTYPE rows), its area, and its
    normal cone (axis, cos of the spread) and projected area along the axis (cached)."""
    key = (id(mesh_data), mi)
    hit = _EMITTER_TRIANGLES.get(key)
    if hit is not None and hit[0] is mesh_data:
        return hit[1]
    t0 = mesh_data.first_triangles[mi]
    n = (mesh_data.first_triangles + [len(mesh_data.triangles)])[mi + 1] - t0
    tri = mesh_data.triangles[t0:t0 + n]
    v0, v1, v2 = (tri[k].astype(np.float64) for k in ("v0", "v1", "v2"))
    cross = np.cross(v1 - v0, v2 - v0)
    areas = 0.5 * np.linalg.norm(cross, axis=1)
    _, prob, alias = alias_table(areas)
    rows = np.zeros(n, EMITTER_TRIANGLE_DTYPE)
    rows["prob"], rows["triangle"], rows["alias_triangle"] = prob, t0 + np.arange(n), t0 + alias
    s_vec = 0.5 * cross.sum(axis=0)                 # sum of area-weighted unit normals
    s_len = float(np.linalg.norm(s_vec))
    axis, cos_o = np.array([0.0, 1.0, 0.0]), -1.0
    if s_len > 1e-6 * areas.sum():
        axis = s_vec / s_len
        unit = cross / np.maximum(2.0 * areas, 1e-30)[:, None]
        cos_o = float(np.min(unit @ axis))
    out = (rows, float(areas.sum()), axis, cos_o, s_len)
    _EMITTER_TRIANGLES.clear()
    _EMITTER_TRIANGLES[key] = (mesh_data, out)
    return out


def _pack_lights(scene: m.Scene, frame: float, objects, materials, n_file_materials: int, mesh_data,
                 scene_radius: float):
    """The light list (light_order) as LIGHT_DTYPE and LIGHT_SELECT_DTYPE rows; makes the quad
    lights' quads (objects after the file's, materials after the file's) and points every emitting
    object at its light (info.z). scene_radius: half the diagonal of scene_bounds (suns' power)."""
    order = light_order(scene)
    n = len(order)
    lights = np.zeros(max(1, n), LIGHT_DTYPE)
    select = np.zeros(max(1, n), LIGHT_SELECT_DTYPE)
    quad_object = {}                                   # scene.lights index -> its quad's object index
    next_object = len(scene.objects)
    for li, l in enumerate(scene.lights):
        if isinstance(l, m.QuadLight):
            quad_object[li] = next_object
            next_object += 1
    phi, power = np.zeros(n), np.zeros(n)
    tables = []
    n_tables = 0
    mesh_index = {i: k for k, i in enumerate(i for i, o in enumerate(scene.objects) if isinstance(o, m.Mesh))}
    for k, (what, idx) in enumerate(order):
        rec, sel = lights[k], select[k]
        sel["cone"] = (0.0, 1.0, 0.0, -1.0)           # every direction unless narrowed below (sin_o 0)
        if what == "light":
            l = scene.lights[idx]
            if isinstance(l, m.QuadLight):
                obj = quad_object[idx]
                mat = n_file_materials + sum(isinstance(x, m.QuadLight) for x in scene.lights[:idx])
                # A quad light is also geometry: a black quad that emits, so every ray sees it.
                materials[mat] = ((0, 0, 0, 1.0), (*l.radiance, 0.0), (0, 0, 0, 0))
                objects[obj] = ((*l.corner, 0), (*l.edge1, 0), (*l.edge2, 0), (0, 0, 0, 0),
                                (SHAPE_IDS[m.Quad], mat, k, 0))
                _quad_light(rec, sel, obj, l.corner, l.edge1, l.edge2, l.radiance)
                phi[k], power[k] = _luminance(l.radiance) * l.area, math.pi * _luminance(l.radiance) * l.area
            elif isinstance(l, m.PointLight):
                rec["info"] = (LIGHT_POINT, -1, 0, 0)
                rec["a"][:3] = l.position
                rec["radiance"][:3] = l.intensity
                sel["bound"] = (*l.position, 0.0)
                phi[k], power[k] = _luminance(l.intensity), 4.0 * math.pi * _luminance(l.intensity)
            else:
                cos_max, solid, radiance = sun_disc(l)
                rec["info"] = (LIGHT_SUN, -1, 0, 0)
                rec["a"][:3] = _unit(l.direction)
                rec["b"][:2] = (cos_max, solid)
                rec["radiance"][:3] = radiance
                sel["bound"] = (*_unit(l.direction), cos_max)
                sel["sin_o"] = math.sqrt(max(0.0, 1.0 - cos_max * cos_max))   # of the half angle
                e = _luminance(l.irradiance)
                phi[k], power[k] = e, e * math.pi * scene_radius ** 2
            continue
        o = scene.objects[idx]
        objects[idx]["info"][2] = k
        a = objects[idx]["a"]                          # already moved to this frame
        emission = scene.materials[o.material].emission
        lum = _luminance(emission)
        rec["radiance"][:3] = emission
        if isinstance(o, m.Quad):
            _quad_light(rec, sel, idx, a[:3], o.edge1, o.edge2, emission)
            area = float(np.linalg.norm(np.cross(o.edge1, o.edge2)))
            phi[k], power[k] = lum * area, math.pi * lum * area
        elif isinstance(o, m.Sphere):
            rec["info"] = (LIGHT_SPHERE, idx, 0, 0)
            rec["a"] = a
            sel["bound"] = a
            phi[k] = lum * math.pi * o.radius ** 2                 # its cross-section
            power[k] = math.pi * lum * 4.0 * math.pi * o.radius ** 2
        elif isinstance(o, m.Box):
            rec["info"] = (LIGHT_BOX, idx, 0, 0)
            rec["a"], rec["b"] = a, objects[idx]["b"]
            angle = float(a[3])
            rec["c"][:2] = (math.cos(angle), math.sin(angle))      # the rotation as lib/lights.glsl applies it
            sx, sy, sz = o.size
            surface = 2.0 * (sx * sy + sy * sz + sz * sx)
            sel["bound"] = (*a[:3], 0.5 * math.sqrt(sx * sx + sy * sy + sz * sz))
            phi[k] = lum * surface / 4.0                           # a convex body's mean cross-section
            power[k] = math.pi * lum * surface
        else:                                                      # a mesh
            mi = mesh_index[idx]
            rows, area, axis, cos_o, projected = _mesh_emitter_table(mesh_data, mi)
            shift = np.asarray(o.velocity) * frame
            rec["info"] = (LIGHT_MESH, idx, n_tables, len(rows))
            rec["a"][:3] = shift
            rec["c"][3] = area
            blo, bhi = mesh_data.bounds[mi]
            sel["bound"] = (*(0.5 * (blo + bhi) + shift), 0.5 * float(np.linalg.norm(bhi - blo)))
            if cos_o > 0.0:             # all its normals within a hemisphere: a one-sided patch
                sel["cone"] = (*axis, cos_o)
                sel["sin_o"] = math.sqrt(max(0.0, 1.0 - cos_o * cos_o))
                phi[k] = lum * projected
            else:
                phi[k] = lum * area / 4.0
            power[k] = math.pi * lum * area
            tables.append(rows)
            n_tables += len(rows)
    # Importance numerators relative to the largest (float32 sums stay finite); power alias table.
    top = phi.max() if n else 0.0
    select["phi"][:n] = phi / top if top > 0.0 else phi
    pmf, prob, alias = alias_table(power)
    select["pmf"][:n], select["prob"][:n], select["alias"][:n] = pmf, prob, alias
    num_suns = sum(isinstance(l, m.SunLight) for l in scene.lights)
    emitter_tris = np.concatenate(tables) if tables else None
    return lights, select, n, num_suns, emitter_tris


def _quad_light(rec, sel, obj: int, corner, edge1, edge2, radiance) -> None:
    corner, e1, e2 = (np.asarray(v, np.float64) for v in (corner, edge1, edge2))
    cr = np.cross(e1, e2)
    area = float(np.linalg.norm(cr))
    rec["info"] = (LIGHT_QUAD, obj, 0, 0)
    rec["a"][:3], rec["b"][:3] = corner, e1
    rec["c"] = (*e2, area)
    rec["radiance"][:3] = radiance
    radius = 0.5 * max(float(np.linalg.norm(e1 + e2)), float(np.linalg.norm(e1 - e2)))
    sel["bound"] = (*(corner + 0.5 * (e1 + e2)), radius)
    sel["cone"] = (*(cr / area), 1.0)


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

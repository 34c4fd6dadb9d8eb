"""Triangle meshes: reading files through trimesh, placing them in the scene, building their BVH.

A mesh file (OBJ, PLY, STL, GLB/glTF) is read once per (path, modification time)
and checked: at least one triangle, finite vertices, face indices in range. Its
scene graph (GLB node transforms) is applied; all its parts become one mesh.
The scene object's `scale`, `rotate_y` (degrees, right-handed about +Y) and
`translate` then place it: p_world = translate + R_y (scale p). Triangles of zero
area (below float32 resolution) are dropped before the BVH is built.

Materials survive import, one per part (a Trimesh node of the file's scene graph; a
face-coloured part gets one per distinct face colour), carried per triangle to the GPU:
a glTF metallic-roughness material maps onto the factored BRDF as albedo = baseColorFactor,
metallic = metallicFactor, roughness = roughnessFactor (glTF's defaults, 1, where the file
gives none), specular = 0.04 (glTF's dielectric F0), emission = emissiveFactor; its
baseColorTexture (sRGB-decoded) is sampled at the triangle's UVs (bilinear, repeating,
texel centres at +0.5, v = 0 at the image's bottom row as trimesh loads UVs). An OBJ
material gives albedo = Kd, and map_Kd as the texture, on the default material (roughness
1, metallic 0, specular 0.04). 8-bit vertex colours give their part their mean (sRGB-decoded
except in glTF files, whose COLOR_0 is linear); face colours one material per colour. A part
without any colour gets the default material's albedo (0.8). Left for later: emissive,
metallic-roughness and normal textures, vertex colours interpolated across a triangle,
KHR material extensions. A scene object that names a `material` replaces all of them.

Vertex normals: used as shading normals where the file has them (OBJ `vn`, PLY
nx/ny/nz, glTF NORMAL); otherwise faces are flat.
"""
from __future__ import annotations

import math
import os
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional

import numpy as np

if TYPE_CHECKING:
    import numpy.typing as npt

from ..errors import MglGiError
from . import model as m
from .bvh import Bvh, build_bvh

MESH_SUFFIXES = (".obj", ".ply", ".stl", ".glb", ".gltf")


class MeshError(MglGiError):
    """A mesh file that cannot be used; the message names the file."""


DEFAULT_ALBEDO = (0.8, 0.8, 0.8)     # = model.Material's default: a part without any colour
MAX_FACE_COLOR_MATERIALS = 256       # a face-coloured part with more distinct colours: their mean
MAX_TEXTURE_SIZE = 4096              # larger base-colour textures are downsampled (Lanczos) to this


@dataclass(frozen=True)
class PartMaterial:
    """The surface of one part of a mesh, on the factored BRDF (model.Material's terms)."""
    albedo: tuple = DEFAULT_ALBEDO    # linear RGB; times the texture where there is one
    roughness: float = 1.0
    metallic: float = 0.0
    specular: float = 0.04
    emission: tuple = (0.0, 0.0, 0.0)
    texture: Optional[int] = None     # index into MeshData.textures

    def __post_init__(self):
        for name in ("albedo", "emission"):
            object.__setattr__(self, name, tuple(float(x) for x in getattr(self, name)))
        for name in ("roughness", "metallic", "specular"):
            object.__setattr__(self, name, float(getattr(self, name)))

    def material(self, name: str):
        """As a model.Material (the texture aside)."""
        return m.Material(name, tuple(map(float, self.albedo)), float(self.roughness), float(self.metallic),
                          float(self.specular), tuple(map(float, self.emission)))


@dataclass(eq=False)
class MeshData:
    """A mesh file as read: all parts in the file's own coordinates, a material per part."""
    path: str
    vertices: np.ndarray            # V x 3 float64
    faces: np.ndarray               # F x 3 int64
    normals: Optional[np.ndarray]   # V x 3 unit vertex normals from the file, or None
    base_color: Optional[tuple]     # linear RGB, the parts' colours averaged by area, or None
    uvs: Optional[np.ndarray] = None  # V x 2 texture coordinates, or None
    parts: tuple = (PartMaterial(),)  # the materials (PartMaterial) of the mesh
    face_part: Optional[np.ndarray] = None   # F int32: each face's index into parts (None: all 0)
    textures: tuple = ()            # base-colour images, H x W x 3 float32 linear (row 0 at the top)

    def face_parts(self) -> np.ndarray:
        return self.face_part if self.face_part is not None else np.zeros(len(self.faces), np.int32)

    @property
    def num_triangles(self) -> int:
        return len(self.faces)


@dataclass(eq=False)
class MeshGeometry:
    """One scene mesh placed in the world (frame 0), degenerate triangles dropped, with its BVH.

    `triangles` (T x 3 x 3 float32), `normals` (T x 3 x 3 float32 or None), `parts` (T int32,
    index into `data.parts`) and `uvs` (T x 3 x 2 float32 or None) are in the BVH's leaf order.
    """
    triangles: np.ndarray
    normals: Optional[np.ndarray]
    bvh: Bvh
    num_dropped: int
    bounds: tuple[np.ndarray, np.ndarray]
    parts: Optional[np.ndarray] = None
    uvs: Optional[np.ndarray] = None
    data: Optional[MeshData] = None


class _Cache:
    """A small LRU cache: meshes are large, so only the last few are kept."""

    def __init__(self, size: int):
        self.size, self.items = size, OrderedDict()

    def get(self, key, make):
        if key in self.items:
            self.items.move_to_end(key)
            return self.items[key]
        value = make()
        self.items[key] = value
        while len(self.items) > self.size:
            self.items.popitem(last=False)
        return value

    def clear(self):
        self.items.clear()


_FILES = _Cache(8)
_GEOMETRY = _Cache(8)


def _file_key(path: str):
    st = os.stat(path)
    return (str(Path(path).resolve()), st.st_mtime_ns, st.st_size)


def load_mesh_file(path) -> MeshData:
    """Reads and checks a mesh file (cached by path and modification time). Raises MeshError."""
    path = str(path)
    try:
        key = _file_key(path)
    except OSError as e:
        raise MeshError(f"{path}: cannot read the mesh file ({e.strerror or e})") from None
    return _FILES.get(key, lambda: _read(path))


def _read(path: str) -> MeshData:
    import trimesh
    suffix = Path(path).suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise MeshError(f"{path}: not a mesh format mgl_gi reads (use {', '.join(MESH_SUFFIXES)})")
    try:
        scene = trimesh.load_scene(path, process=False)
    except ImportError as e:     # a package trimesh needs for this file is missing: say which
        raise MeshError(f"{path}: reading this file needs the Python package '{e.name or e}', which is not "
                        f"installed (pip install {e.name or 'it'})") from None
    except Exception as e:       # trimesh raises many kinds; the user needs one line
        text = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise MeshError(f"{path}: cannot read the mesh file ({text})") from None
    return mesh_data_from_trimesh(scene, path, linear_colors=suffix in (".glb", ".gltf"))


def mesh_data_from_trimesh(obj: Any, label: str = "<trimesh>", linear_colors: bool = False) -> MeshData:
    """A trimesh.Trimesh or trimesh.Scene as MeshData: every Trimesh node of the scene graph with
    its transform applied (other geometry, such as paths and point clouds, is skipped).
    `linear_colors`: 8-bit vertex/face colours are linear (glTF's COLOR_0), else sRGB-decoded
    (OBJ, PLY and trimesh's own colours). `label` names the mesh in messages. Raises MeshError."""
    import trimesh
    path = label
    if isinstance(obj, trimesh.Trimesh):
        scene = trimesh.Scene(obj)
    elif isinstance(obj, trimesh.Scene):
        scene = obj
    else:
        raise MeshError(f"{label}: expected a trimesh.Trimesh or trimesh.Scene, found {type(obj).__name__}")
    gltf = linear_colors
    verts, faces, normals, colors, areas = [], [], [], [], []
    uvs, face_parts, parts, textures, any_uv = [], [], [], [], False
    part_index: dict = {}
    texture_index: dict = {}
    any_normals, base = False, 0
    for node in scene.graph.nodes_geometry:
        transform, name = scene.graph[node]
        g = scene.geometry.get(name)
        if not isinstance(g, trimesh.Trimesh) or len(g.faces) == 0:
            continue
        v = np.asarray(g.vertices, np.float64)
        f = np.asarray(g.faces, np.int64)
        if f.ndim != 2 or f.shape[1] != 3:
            continue
        if f.min() < 0 or f.max() >= len(v):
            raise MeshError(f"{path}: a face refers to a vertex that does not exist")
        if not np.all(np.isfinite(v)):
            bad = int(np.count_nonzero(~np.isfinite(v).all(axis=1)))
            raise MeshError(f"{path}: {bad} {'vertex has' if bad == 1 else 'vertices have'} NaN or infinite coordinates")
        # trimesh keeps a file's normals in the cache and computes them otherwise:
        # only cached normals came from the file.
        has_n = "vertex_normals" in g._cache
        n = np.asarray(g.vertex_normals, np.float64) if has_n else np.zeros_like(v)
        t = np.asarray(transform, np.float64)
        v = v @ t[:3, :3].T + t[:3, 3]
        if has_n:
            n = n @ np.linalg.inv(t[:3, :3])          # normals: inverse transpose
        verts.append(v); faces.append(f + base); normals.append(n)
        any_normals |= has_n
        area = float(g.area) if np.isfinite(g.area) else 0.0
        col = _base_color(g, gltf)
        if col is not None:
            colors.append(col); areas.append(max(area, 1e-30))
        uv = _uvs(g, len(v))
        any_uv |= uv is not None
        uvs.append(uv if uv is not None else np.zeros((len(v), 2)))
        local = _part_materials(g, gltf, uv is not None, textures, texture_index)   # (materials, face -> local)
        ids = []
        for pm in local[0]:
            if pm not in part_index:
                part_index[pm] = len(parts)
                parts.append(pm)
            ids.append(part_index[pm])
        face_parts.append(np.asarray(ids, np.int32)[local[1]])
        base += len(v)
    if not faces:
        raise MeshError(f"{path}: {'the file holds' if label != '<trimesh>' else 'it holds'} no triangles (no faces)")
    n = np.concatenate(normals)
    if any_normals:
        length = np.linalg.norm(n, axis=1, keepdims=True)
        ok = np.isfinite(length) & (length > 1e-12)
        n = np.where(ok, n / np.where(ok, length, 1.0), 0.0)  # zero: the shader falls back to the face normal
    color = None
    if colors:
        color = tuple(float(x) for x in np.clip(np.average(np.asarray(colors), axis=0, weights=areas), 0.0, 1.0))
    return MeshData(path, np.concatenate(verts), np.concatenate(faces), n if any_normals else None, color,
                    np.concatenate(uvs) if any_uv else None, tuple(parts), np.concatenate(face_parts),
                    tuple(textures))


def _uvs(g, count: int) -> Optional[np.ndarray]:
    uv = getattr(g.visual, "uv", None) if getattr(g.visual, "kind", None) == "texture" else None
    if uv is None:
        return None
    uv = np.asarray(uv, np.float64)
    if uv.shape != (count, 2) or not np.all(np.isfinite(uv)):
        return None
    return uv


def _factor(value, default, n, colour: bool = True):
    """A material factor as float64; trimesh stores colour factors as 8-bit (integers, or
    floats above 1 for a colour, which glTF keeps in [0, 1])."""
    if value is None:
        return np.asarray(default, np.float64)
    raw = np.asarray(value)
    a = raw.astype(np.float64).ravel()[:n]
    if raw.dtype.kind in "iu" or (colour and a.size and a.max() > 1.0):
        a = a / 255.0
    return a


def _texture(image, textures: list, index: dict) -> Optional[int]:
    """The index of a base-colour image in `textures` (sRGB-decoded, linear float32), added once."""
    if image is None:
        return None
    key = id(image)
    if key in index:
        return index[key]
    try:
        from PIL import Image
        rgb = image.convert("RGB")
        if max(rgb.size) > MAX_TEXTURE_SIZE:
            scale = MAX_TEXTURE_SIZE / max(rgb.size)
            rgb = rgb.resize((max(1, round(rgb.size[0] * scale)), max(1, round(rgb.size[1] * scale))),
                             Image.LANCZOS)
        arr = srgb_to_linear(np.asarray(rgb, np.float64) / 255.0).astype(np.float32)
    except Exception:
        return None
    index[key] = len(textures)
    textures.append(arr)
    return index[key]


def _part_materials(g, gltf: bool, has_uv: bool, textures: list, tex_index: dict):
    """(the PartMaterials of one Trimesh, each face's index into them)."""
    visual = g.visual
    kind = getattr(visual, "kind", None)
    nf = len(g.faces)
    one = np.zeros(nf, np.int64)
    if kind == "texture":
        mat = visual.material
        if hasattr(mat, "baseColorFactor") or type(mat).__name__ == "PBRMaterial":
            albedo = _factor(getattr(mat, "baseColorFactor", None), (1.0, 1.0, 1.0), 3)
            image = getattr(mat, "baseColorTexture", None)
            emission = _factor(getattr(mat, "emissiveFactor", None), (0.0, 0.0, 0.0), 3, colour=False)
            metallic = getattr(mat, "metallicFactor", None)
            rough = getattr(mat, "roughnessFactor", None)
            pm = PartMaterial(tuple(np.clip(albedo, 0.0, 1.0)), float(np.clip(1.0 if rough is None else rough, 0, 1)),
                              float(np.clip(1.0 if metallic is None else metallic, 0, 1)), 0.04,
                              tuple(np.maximum(emission, 0.0)),
                              _texture(image, textures, tex_index) if has_uv else None)
            if pm.texture is None and image is not None:      # no UVs: the texture's mean colour
                pm = PartMaterial(tuple(np.clip(albedo * _texture_mean(image), 0, 1)), pm.roughness, pm.metallic,
                                  pm.specular, pm.emission)
            return [pm], one
        diffuse = getattr(mat, "diffuse", None)
        image = getattr(mat, "image", None)
        albedo = _factor(diffuse, (1.0, 1.0, 1.0), 3) if (diffuse is not None or image is not None) \
            else np.asarray(DEFAULT_ALBEDO)
        tex = _texture(image, textures, tex_index) if has_uv else None
        if tex is None and image is not None:
            albedo = albedo * _texture_mean(image)
        return [PartMaterial(tuple(np.clip(albedo, 0.0, 1.0)), texture=tex)], one
    if kind == "face":
        c = np.asarray(visual.face_colors, np.float64)[:, :3] / 255.0
        c = c if gltf else srgb_to_linear(c)
        unique, inverse = np.unique(np.round(c, 9), axis=0, return_inverse=True)
        if len(unique) <= MAX_FACE_COLOR_MATERIALS:
            return [PartMaterial(tuple(map(float, u))) for u in unique], inverse.ravel()
    col = _base_color(g, gltf)
    return [PartMaterial(tuple(map(float, col)) if col is not None else DEFAULT_ALBEDO)], one


def mesh_from_arrays(vertices: "npt.ArrayLike", faces: "npt.ArrayLike", normals: "npt.ArrayLike | None" = None,
                     uvs: "npt.ArrayLike | None" = None, colors: "npt.ArrayLike | None" = None,
                     name: str = "<arrays>") -> MeshData:
    """A triangle mesh from NumPy arrays, for `scene_from_dict` (`{"shape": "mesh", "mesh": ...}`).

    `vertices` V x 3 (metres, the scene's +Y-up frame), `faces` F x 3 vertex indices
    (counter-clockwise seen from outside: the winding gives the geometric normal),
    `normals` V x 3 vertex normals (smooth shading; left out: flat faces), `uvs` V x 2
    texture coordinates (kept with the mesh), `colors` V x 3 or V x 4 vertex colours: floats
    in [0, 1] are linear RGB, uint8 sRGB-encoded (alpha ignored). The vertex colours give the
    mesh's base colour (their mean, weighted by the area around each vertex) when its object
    names no material. Every array is checked: one MeshError line naming `name` and the array.
    """
    def arr(what, a, cols, dtype):
        try:
            out = np.asarray(a, dtype=dtype)
        except (TypeError, ValueError):
            raise MeshError(f"{name}: {what}: expected a numeric array, found {type(a).__name__}") from None
        if out.ndim != 2 or out.shape[1] not in cols or len(out) == 0:
            want = " or ".join(f"N x {c}" for c in cols)
            raise MeshError(f"{name}: {what}: expected an {want} array, found shape {out.shape}")
        return out
    v = arr("vertices", vertices, (3,), np.float64)
    if not np.all(np.isfinite(v)):
        raise MeshError(f"{name}: vertices: {int(np.count_nonzero(~np.isfinite(v).all(axis=1)))} rows hold NaN or inf")
    f_raw = np.asarray(faces)
    if f_raw.dtype.kind not in "iu" and not (f_raw.dtype.kind == "f" and np.all(f_raw == np.round(f_raw))):
        raise MeshError(f"{name}: faces: expected integer vertex indices, found dtype {f_raw.dtype}")
    f = arr("faces", f_raw, (3,), np.int64)
    if f.min() < 0 or f.max() >= len(v):
        raise MeshError(f"{name}: faces: indices must lie in 0..{len(v) - 1}, found {int(f.min())}..{int(f.max())}")
    n = None
    if normals is not None:
        n = arr("normals", normals, (3,), np.float64)
        if len(n) != len(v):
            raise MeshError(f"{name}: normals: expected one per vertex ({len(v)}), found {len(n)}")
        length = np.linalg.norm(n, axis=1, keepdims=True)
        ok = np.isfinite(length) & (length > 1e-12)
        n = np.where(ok, n / np.where(ok, length, 1.0), 0.0)
    uv = None
    if uvs is not None:
        uv = arr("uvs", uvs, (2,), np.float64)
        if len(uv) != len(v) or not np.all(np.isfinite(uv)):
            raise MeshError(f"{name}: uvs: expected one finite (u, v) per vertex ({len(v)}), found {len(uv)} rows")
    color = None
    if colors is not None:
        c_raw = np.asarray(colors)
        c = arr("colors", c_raw, (3, 4), np.float64)[:, :3]
        if len(c) != len(v):
            raise MeshError(f"{name}: colors: expected one per vertex ({len(v)}), found {len(c)}")
        if c_raw.dtype == np.uint8:
            c = srgb_to_linear(c / 255.0)
        elif not (np.all(np.isfinite(c)) and c.min() >= 0.0 and c.max() <= 1.0):
            raise MeshError(f"{name}: colors: expected linear values in [0, 1] (or uint8 sRGB), "
                            f"found {np.nanmin(c):.3g}..{np.nanmax(c):.3g}")
        tri_area = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
        weight = np.bincount(f.ravel(), weights=np.repeat(tri_area, 3), minlength=len(v))
        color = tuple(float(x) for x in (np.average(c, axis=0, weights=weight) if weight.sum() > 0 else c.mean(axis=0)))
    return MeshData(name, v, f, n, color, uv, (PartMaterial(color if color is not None else DEFAULT_ALBEDO),))


def srgb_to_linear(c):
    c = np.asarray(c, np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _texture_mean(image) -> np.ndarray:
    """Mean linear RGB of a texture image (PIL), or 1 where there is none."""
    if image is None:
        return np.ones(3)
    try:
        arr = np.asarray(image.convert("RGB"), np.float64) / 255.0
    except Exception:
        return np.ones(3)
    return srgb_to_linear(arr).reshape(-1, 3).mean(axis=0)


def _base_color(g, gltf: bool) -> Optional[np.ndarray]:
    visual = g.visual
    kind = getattr(visual, "kind", None)
    if kind == "texture":
        mat = visual.material
        factor = getattr(mat, "baseColorFactor", None)
        image = getattr(mat, "baseColorTexture", None)
        if factor is None:
            factor = getattr(mat, "diffuse", None)
            image = getattr(mat, "image", None)
        if factor is None and image is None:
            return None
        f = np.ones(3) if factor is None else np.asarray(factor, np.float64)[:3]
        if f.max() > 1.0:                  # trimesh stores factors as 8-bit
            f = f / 255.0
        return f * _texture_mean(image)
    if kind == "vertex":
        c = np.asarray(visual.vertex_colors, np.float64)[:, :3] / 255.0
        c = c if gltf else srgb_to_linear(c)
        return c.mean(axis=0)
    if kind == "face":
        c = np.asarray(visual.face_colors, np.float64)[:, :3] / 255.0
        c = c if gltf else srgb_to_linear(c)
        return np.average(c, axis=0, weights=np.maximum(g.area_faces, 1e-30))
    return None


def placement(obj: m.Mesh) -> tuple[np.ndarray, np.ndarray]:
    """The 3x3 linear part (rotate_y * scale) and translation of a scene mesh at frame 0."""
    a = math.radians(obj.rotate_y)
    c, s = math.cos(a), math.sin(a)
    rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])   # as hit_box_cs in lib/intersect.glsl rotates
    return rot * obj.scale, np.asarray(obj.translate, np.float64)


def drop_degenerate(tri: np.ndarray) -> np.ndarray:
    """Mask of triangles (T x 3 x 3) worth keeping: finite, with an area above float32 resolution."""
    t = tri.astype(np.float64)
    e1, e2, e3 = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0], t[:, 2] - t[:, 1]
    cross = np.linalg.norm(np.cross(e1, e2), axis=1)
    longest = np.max(np.stack([np.einsum("ij,ij->i", e, e) for e in (e1, e2, e3)]), axis=0)
    # |e1 x e2| = 2 * area = longest edge * height: a height below 1e-9 of the longest edge
    # is far below float32's resolution (6e-8); such a sliver can never be hit reliably.
    return np.isfinite(cross) & (cross > 1e-9 * longest) & (longest > 0)


def mesh_data(obj: m.Mesh) -> MeshData:
    """The mesh an object places: its in-memory arrays, else its file (read once, cached)."""
    return obj.data if obj.data is not None else load_mesh_file(obj.file)


def mesh_geometry(obj: m.Mesh) -> MeshGeometry:
    """The scene mesh placed at frame 0, with its BVH (cached by file, or arrays, and placement)."""
    data = mesh_data(obj)
    source = obj.data if obj.data is not None else _file_key(obj.file)   # MeshData hashes by identity
    key = (source, obj.translate, obj.scale, obj.rotate_y)
    return _GEOMETRY.get(key, lambda: _place(data, obj))


def _place(data: MeshData, obj: m.Mesh) -> MeshGeometry:
    lin, shift = placement(obj)
    world = (data.vertices @ lin.T + shift).astype(np.float32)
    tri = world[data.faces]                                    # T x 3 x 3
    keep = drop_degenerate(tri)
    if not np.any(keep):
        raise MeshError(f"{data.path}: every triangle has zero area")
    tri = tri[keep]
    lo, hi = tri.min(axis=1), tri.max(axis=1)
    bvh = build_bvh(lo, hi)
    tri = tri[bvh.order]
    normals = None
    kept_faces = data.faces[keep][bvh.order]
    if data.normals is not None:
        rot = lin / obj.scale
        vn = (data.normals @ rot.T).astype(np.float32)
        normals = vn[kept_faces]
    parts = data.face_parts()[keep][bvh.order].astype(np.int32)
    uvs = data.uvs.astype(np.float32)[kept_faces] if data.uvs is not None else None
    return MeshGeometry(tri, normals, bvh, int(np.count_nonzero(~keep)),
                        (lo.min(axis=0), hi.max(axis=0)), parts, uvs, data)


def clear_caches() -> None:
    """Forgets every mesh read or built (tests; freeing memory)."""
    _FILES.clear()
    _GEOMETRY.clear()

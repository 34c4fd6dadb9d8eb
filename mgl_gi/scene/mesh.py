"""Triangle meshes: reading files through trimesh, placing them in the scene, building their BVH.

A mesh file (OBJ, PLY, STL, GLB/glTF) is read once per (path, modification time)
and checked: at least one triangle, finite vertices, face indices in range. Its
scene graph (GLB node transforms) is applied; all its parts become one mesh.
The scene object's `scale`, `rotate_y` (degrees, right-handed about +Y) and
`translate` then place it: p_world = translate + R_y (scale p). Triangles of zero
area (below float32 resolution) are dropped before the BVH is built.

Base colour, as linear RGB: a glTF material's baseColorFactor, an OBJ material's Kd
(both already linear), each times the mean of its texture (sRGB-decoded) if it has
one; else 8-bit vertex or face colours, sRGB-decoded except in glTF files (COLOR_0
is linear there). Parts with different colours are averaged, weighted by area.
A file without any colour gives None (the default material's albedo).

Vertex normals: used as shading normals where the file has them (OBJ `vn`, PLY
nx/ny/nz, glTF NORMAL); otherwise faces are flat.
"""
from __future__ import annotations

import math
import os
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from ..errors import MglGiError
from . import model as m
from .bvh import Bvh, build_bvh

MESH_SUFFIXES = (".obj", ".ply", ".stl", ".glb", ".gltf")


class MeshError(MglGiError):
    """A mesh file that cannot be used; the message names the file."""


@dataclass(eq=False)
class MeshData:
    """A mesh file as read: all parts in the file's own coordinates."""
    path: str
    vertices: np.ndarray            # V x 3 float64
    faces: np.ndarray               # F x 3 int64
    normals: Optional[np.ndarray]   # V x 3 unit vertex normals from the file, or None
    base_color: Optional[tuple]     # linear RGB, or None

    @property
    def num_triangles(self) -> int:
        return len(self.faces)


@dataclass(eq=False)
class MeshGeometry:
    """One scene mesh placed in the world (frame 0), degenerate triangles dropped, with its BVH.

    `triangles` (T x 3 x 3 float32) and `normals` (T x 3 x 3 float32 or None) are in
    the BVH's leaf order.
    """
    triangles: np.ndarray
    normals: Optional[np.ndarray]
    bvh: Bvh
    base_color: Optional[tuple]
    num_dropped: int
    bounds: tuple[np.ndarray, np.ndarray]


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
    gltf = suffix in (".glb", ".gltf")
    verts, faces, normals, colors, areas = [], [], [], [], []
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
        base += len(v)
    if not faces:
        raise MeshError(f"{path}: the file holds no triangles (no faces)")
    n = np.concatenate(normals)
    if any_normals:
        length = np.linalg.norm(n, axis=1, keepdims=True)
        ok = np.isfinite(length) & (length > 1e-12)
        n = np.where(ok, n / np.where(ok, length, 1.0), 0.0)  # zero: the shader falls back to the face normal
    color = None
    if colors:
        color = tuple(float(x) for x in np.clip(np.average(np.asarray(colors), axis=0, weights=areas), 0.0, 1.0))
    return MeshData(path, np.concatenate(verts), np.concatenate(faces), n if any_normals else None, color)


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
    rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])   # as rotate_y() in intersect.glsl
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


def mesh_geometry(obj: m.Mesh) -> MeshGeometry:
    """The scene mesh placed at frame 0, with its BVH (cached by file and placement)."""
    data = load_mesh_file(obj.file)
    key = (_file_key(obj.file), obj.translate, obj.scale, obj.rotate_y)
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
    if data.normals is not None:
        rot = lin / obj.scale
        vn = (data.normals @ rot.T).astype(np.float32)
        normals = vn[data.faces[keep][bvh.order]]
    return MeshGeometry(tri, normals, bvh, data.base_color, int(np.count_nonzero(~keep)),
                        (lo.min(axis=0), hi.max(axis=0)))


def clear_caches() -> None:
    """Forgets every mesh read or built (tests; freeing memory)."""
    _FILES.clear()
    _GEOMETRY.clear()
